"""semtrack.floorplan.importers.zind: a built two-room ZInD file in metres, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from shapely.geometry import Polygon

from builders import assert_round_trip, write_text
from semtrack.errors import FloorplanError
from semtrack.floorplan.importers.zind import import_zind

# Two rooms on one floor, floor units of 2 m: a kitchen (0,0)-(2,1.5) seen from a pano rotated
# by 90 deg, scaled 0.5 and translated to (1, 0.75), and a living room (2,0)-(3.5,1.5) with an
# identity transform. The kitchen has a door on the shared wall x = 2 and a window on x = 0.
# Local points were worked out by hand from ZInD's to_global: floor = local @ [[c, s], [-s, c]]
# * scale + translation, i.e. (x, y) -> 0.5 * (-y, x) + (1, 0.75) here.


# Two rooms on one floor, floor units of 2 m: a kitchen (0,0)-(2,1.5) seen from a pano rotated
# by 90 deg, scaled 0.5 and translated to (1, 0.75), and a living room (2,0)-(3.5,1.5) with an
# identity transform. The kitchen has a door on the shared wall x = 2 and a window on x = 0.
# Local points were worked out by hand from ZInD's to_global: floor = local @ [[c, s], [-s, c]]
# * scale + translation, i.e. (x, y) -> 0.5 * (-y, x) + (1, 0.75) here.
def zind_data(**overrides) -> dict:
    kitchen = {
        "label": "Kitchen",
        "is_primary": True,
        "floor_plan_transformation": {"rotation": 90.0, "scale": 0.5, "translation": [1.0, 0.75]},
        "layout_complete": {
            "vertices": [[-1.5, 2.0], [-1.5, -2.0], [1.5, -2.0], [1.5, 2.0]],
            "doors": [[-0.5, -2.0], [0.4, -2.0], [-0.6, 1.2]],
            "windows": [[-1.0, 2.0], [0.5, 2.0], [0.2, 0.9]],
            "openings": [],
        },
    }
    identity = {"rotation": 0.0, "scale": 1.0, "translation": [0.0, 0.0]}
    living_secondary = {
        "label": "Living Room",
        "is_primary": False,
        "floor_plan_transformation": identity,
        "layout_complete": {"vertices": [[9, 9], [10, 9], [10, 10]], "doors": [], "windows": []},
    }
    living = {
        "label": "Living Room",
        "is_primary": True,
        "floor_plan_transformation": identity,
        "layout_complete": {"vertices": [[2, 0], [3.5, 0], [3.5, 1.5], [2, 1.5]], "doors": [], "windows": []},
    }
    data = {
        "scale_meters_per_coordinate": {"floor_01": 2.0},
        "merger": {
            "floor_01": {
                "complete_room_01": {"partial_room_01": {"pano_01": kitchen}},
                "complete_room_02": {"partial_room_02": {"pano_02": living_secondary, "pano_03": living}},
            }
        },
    }
    data.update(overrides)
    return data


def test_zind_two_rooms_door_and_window_in_metres(tmp_path):
    path = write_text(tmp_path / "zind_data.json", json.dumps(zind_data()))
    plan = import_zind(path)
    by_name = {r.name: r for r in plan.rooms}
    assert {r.name: r.type for r in plan.rooms} == {"Kitchen": "kitchen", "Living Room": "living_room"}
    np.testing.assert_allclose(Polygon(by_name["Kitchen"].polygon).bounds, (0, 0, 4, 3), atol=1e-9)
    np.testing.assert_allclose(Polygon(by_name["Living Room"].polygon).bounds, (4, 0, 7, 3), atol=1e-9)
    assert len(plan.walls) == 7  # the shared wall x = 4 m once
    door, window = plan.doors[0], plan.windows[0]
    for opening, x, ys in ((door, 4.0, (1.0, 1.9)), (window, 0.0, (0.5, 2.0))):
        wall = plan.walls[opening.wall]
        assert wall.a[0] == pytest.approx(x) and wall.b[0] == pytest.approx(x)
        assert opening.a[0] == pytest.approx(x) and sorted([opening.a[1], opening.b[1]]) == pytest.approx(ys)
    assert door.is_open and not window.is_open
    np.testing.assert_allclose(Polygon(plan.outline).bounds, (0, 0, 7, 3), atol=1e-6)
    assert_round_trip(plan)


def test_zind_without_scale_is_rejected(tmp_path):
    path = write_text(
        tmp_path / "zind_data.json", json.dumps(zind_data(scale_meters_per_coordinate={"floor_01": None}))
    )
    with pytest.raises(FloorplanError, match=r"^zind: no scale: .*scale_meters_per_coordinate\['floor_01'\]"):
        import_zind(path)
    assert len(import_zind(path, scale=1.0).rooms) == 2  # an explicit scale imports it anyway


def test_zind_door_on_no_wall_is_rejected(tmp_path):
    data = zind_data()
    data["merger"]["floor_01"]["complete_room_01"]["partial_room_01"]["pano_01"]["layout_complete"]["doors"] = [
        [0.0, 0.0],
        [0.5, 0.0],
        [0.0, 1.0],
    ]  # in the middle of the kitchen
    path = write_text(tmp_path / "zind_data.json", json.dumps(data))
    with pytest.raises(FloorplanError, match=r"^zind: door on no wall: .*complete_room_01.*doors\[0\]"):
        import_zind(path)


def test_zind_unknown_floor_and_missing_field(tmp_path):
    path = write_text(tmp_path / "zind_data.json", json.dumps(zind_data()))
    with pytest.raises(FloorplanError, match=r"^zind: no such floor: .*'floor_02'.*floors: floor_01"):
        import_zind(path, floor=2)
    data = zind_data()
    del data["merger"]["floor_01"]["complete_room_01"]["partial_room_01"]["pano_01"]["floor_plan_transformation"]
    path = write_text(tmp_path / "zind_data.json", json.dumps(data))
    with pytest.raises(
        FloorplanError, match=r"^zind: missing field: .*pano_01 has no field 'floor_plan_transformation'"
    ):
        import_zind(path)
