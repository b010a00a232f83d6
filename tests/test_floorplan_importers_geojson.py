"""semtrack.floorplan.importers.geojson: the ILC mall floor in metres, a local projection, bad input."""

from __future__ import annotations

import json
import shutil

import pytest

from builders import DATA, assert_round_trip, plan_extent, write_text
from semtrack.errors import FloorplanError
from semtrack.floorplan.importers.geojson import import_geojson

ILC_GEOJSON = DATA / "ilc2020_site1_F1" / "geojson_map.json"


def test_geojson_ilc_mall_floor_in_metres():
    plan = import_geojson(ILC_GEOJSON)
    width, height = plan_extent(plan)
    assert width == pytest.approx(239.82, abs=0.5) and height == pytest.approx(176.44, abs=0.5)
    xmin, ymin, _, _ = plan.bounds
    assert (xmin, ymin) == pytest.approx((-0.05, -0.05), abs=0.01)  # floor_info frame: [0, W] x [0, H]
    # two buildings: no single outline; each floor part is a corridor room, then the 172 shops
    assert len(plan.rooms) == 174 and not plan.outline
    assert [r.type for r in plan.rooms[:2]] == ["corridor"] * 2 and {r.type for r in plan.rooms[2:]} == {"other"}
    assert "STARBUCKS COFFEE" in {r.name for r in plan.rooms}
    assert plan.outline_polygon().area > 20_000
    assert min(w.length for w in plan.walls) >= 0.05
    keys = {tuple(sorted((w.a, w.b))) for w in plan.walls}
    assert len(keys) == len(plan.walls)  # shared shop edges appear once
    assert_round_trip(plan)


def test_geojson_without_floor_info_uses_a_local_projection(tmp_path):
    shutil.copy(ILC_GEOJSON, tmp_path / "map.json")
    plan = import_geojson(tmp_path / "map.json")
    width, height = plan_extent(plan)
    assert width == pytest.approx(239.82, abs=1.0) and height == pytest.approx(176.44, abs=1.0)
    cx, cy = (plan.bounds[0] + plan.bounds[2]) / 2, (plan.bounds[1] + plan.bounds[3]) / 2
    assert abs(cx) < 1 and abs(cy) < 1  # about the centroid


def test_geojson_that_is_not_a_feature_collection(tmp_path):
    path = write_text(tmp_path / "f.json", json.dumps({"type": "Feature", "features": []}))
    with pytest.raises(FloorplanError, match=r"^geojson: not a FeatureCollection"):
        import_geojson(path)


def test_geojson_shops_have_one_door_on_a_front_and_walks_start_on_free_floor(tmp_path):
    from semtrack.io.ilc import read_ilc
    from semtrack.maps import PlanMaps

    shutil.copy(ILC_GEOJSON, tmp_path / "map.json")  # no floor_info beside it: given explicitly
    plan = import_geojson(tmp_path / "map.json", floor_info=ILC_GEOJSON.with_name("floor_info.json"))
    assert plan.bounds[0] == pytest.approx(-0.05, abs=0.01)
    assert 150 <= len(plan.doors) <= 172 and all(d.is_open and d.width <= 2.0 + 1e-9 for d in plan.doors)
    assert len({d.wall for d in plan.doors}) == len(plan.doors)
    maps = PlanMaps(plan, 0.2)
    free = maps.free_space(0.0)
    for walk in sorted((ILC_GEOJSON.parent / "path_data_files").glob("*.txt")):
        xy = read_ilc(walk).waypoints.values
        ij = maps.grid.xy_to_ij(xy[:1])
        assert free[ij[0, 0], ij[0, 1]], walk.name  # the first waypoint: where a replay starts
    closed = import_geojson(ILC_GEOJSON, shop_doors=False)
    assert not closed.doors


def test_geojson_floor_info_that_is_missing(tmp_path):
    with pytest.raises(FloorplanError, match=r"^geojson: no floor info: .*nope\.json"):
        import_geojson(ILC_GEOJSON, floor_info=tmp_path / "nope.json")
