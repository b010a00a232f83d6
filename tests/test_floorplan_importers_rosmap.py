"""semtrack.floorplan.importers.rosmap: the Nav2 depot map, safe YAML, missing fields."""

from __future__ import annotations

import shutil

import pytest
from shapely.geometry import Polygon

from builders import DATA, assert_round_trip, plan_extent, write_text
from semtrack.errors import FloorplanError
from semtrack.floorplan.importers.rosmap import import_rosmap

DEPOT_YAML = DATA / "nav2_turtlebot_depot" / "depot.yaml"


def test_rosmap_depot_bounds_walls_and_free_room():
    plan = import_rosmap(DEPOT_YAML)
    assert plan_extent(plan) == pytest.approx((30.2, 15.35), abs=0.06)
    assert plan.bounds[:2] == pytest.approx((0.0, 0.0), abs=0.06)  # origin [0, 0, 0]
    assert len(plan.walls) > 100 and all(w.thickness == 0.0 for w in plan.walls)
    assert len(plan.rooms) == 1 and plan.rooms[0].type == "other"
    assert Polygon(plan.rooms[0].polygon).area > 0.7 * 30.2 * 15.35  # most of the depot is free
    assert_round_trip(plan)


def test_rosmap_yaml_is_never_executed(tmp_path):
    shutil.copy(DEPOT_YAML.with_suffix(".pgm"), tmp_path / "depot.pgm")
    path = write_text(
        tmp_path / "evil.yaml", "image: depot.pgm\nresolution: !!python/object/apply:os.system ['true']\n"
    )
    with pytest.raises(FloorplanError, match=r"^rosmap: invalid YAML: .*evil\.yaml"):
        import_rosmap(path)


def test_rosmap_missing_resolution(tmp_path):
    shutil.copy(DEPOT_YAML.with_suffix(".pgm"), tmp_path / "depot.pgm")
    text = DEPOT_YAML.read_text().replace("resolution: 0.05\n", "")
    with pytest.raises(FloorplanError, match=r"^rosmap: missing field: .*: no 'resolution' key"):
        import_rosmap(write_text(tmp_path / "depot.yaml", text))
