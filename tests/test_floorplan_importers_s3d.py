"""semtrack.floorplan.importers.s3d: a built Structured3D annotation in metres, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from shapely.geometry import Polygon

from builders import assert_round_trip, s3d_two_rooms, write_text
from semtrack.errors import FloorplanError
from semtrack.floorplan.importers.s3d import import_s3d


def test_s3d_two_rooms_door_and_window_in_metres(tmp_path):
    path = write_text(tmp_path / "annotation_3d.json", json.dumps(s3d_two_rooms()))
    plan = import_s3d(path)
    assert [(r.type, r.name) for r in plan.rooms] == [("bedroom", "bedroom"), ("office", "study")]
    np.testing.assert_allclose(Polygon(plan.rooms[0].polygon).bounds, (0, 0, 4, 3))
    np.testing.assert_allclose(Polygon(plan.rooms[1].polygon).bounds, (4.1, 0, 7, 3))
    assert len(plan.walls) == 8
    door, window = plan.doors[0], plan.windows[0]
    for opening, x, ys in ((door, 4.0, (1.0, 1.9)), (window, 7.0, (1.0, 2.0))):
        wall = plan.walls[opening.wall]
        assert wall.a[0] == pytest.approx(x) and wall.b[0] == pytest.approx(x)
        assert opening.a[0] == pytest.approx(x) and sorted([opening.a[1], opening.b[1]]) == pytest.approx(ys)
    np.testing.assert_allclose(Polygon(plan.outline).bounds, (0, 0, 7, 3), atol=1e-6)
    assert_round_trip(plan)


def test_s3d_semantic_with_a_missing_plane(tmp_path):
    data = s3d_two_rooms()
    data["semantics"][1]["planeID"] = [99]
    path = write_text(tmp_path / "annotation_3d.json", json.dumps(data))
    with pytest.raises(
        FloorplanError, match=r"^s3d: missing plane: .*semantics\[1\] \(ID 1, type 'study'\) refers to plane 99"
    ):
        import_s3d(path)


def test_s3d_open_floor_polygon(tmp_path):
    data = s3d_two_rooms()
    data["planeLineMatrix"][0][0] = 0  # drop one edge of the bedroom floor
    path = write_text(tmp_path / "annotation_3d.json", json.dumps(data))
    with pytest.raises(FloorplanError, match=r"^s3d: open room polygon: .*semantics\[0\] \('bedroom'\)"):
        import_s3d(path)
