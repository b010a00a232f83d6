"""semtrack.floorplan.importers.zind: built ZInD files (documented fields only, tests/builders.py):
chirality against ZInD's own panorama azimuth, a two-floor home (redraw and merger, wall pairs
closed, one door per doorway, passages, internal walls, room types by area), poses, the CLI, bad
input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from shapely.geometry import Polygon

from builders import (
    ZIND_SCALES,
    assert_round_trip,
    write_text,
    zind_local,
    zind_pano,
    zind_pano_column,
    zind_two_floor_home,
)
from semtrack.errors import FloorplanError
from semtrack.floorplan.importers.zind import import_zind, read_zind, zind_floors


# Two rooms on one floor, floor units of 2 m: a kitchen (0,0)-(2,1.5) seen from a pano rotated
# by 90 deg, scaled 0.5 and translated to (1, 0.75), and a living room (2,0)-(3.5,1.5) with an
# identity transform. The kitchen has a door on the shared wall x = 2 and a window on x = 0.
# Local points were worked out by hand from ZInD's to_global: floor = local @ [[c, s], [-s, c]]
# * scale + translation, i.e. (x, y) -> 0.5 * (-y, x) + (1, 0.75) here. The importer negates y.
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
    np.testing.assert_allclose(Polygon(by_name["Kitchen"].polygon).bounds, (0, -3, 4, 0), atol=1e-9)
    np.testing.assert_allclose(Polygon(by_name["Living Room"].polygon).bounds, (4, -3, 7, 0), atol=1e-9)
    assert len(plan.walls) == 7  # the shared wall x = 4 m once
    door, window = plan.doors[0], plan.windows[0]
    for opening, x, ys in ((door, 4.0, (-1.9, -1.0)), (window, 0.0, (-2.0, -0.5))):
        wall = plan.walls[opening.wall]
        assert wall.a[0] == pytest.approx(x) and wall.b[0] == pytest.approx(x)
        assert opening.a[0] == pytest.approx(x) and sorted([opening.a[1], opening.b[1]]) == pytest.approx(ys)
    assert door.is_open and not window.is_open
    np.testing.assert_allclose(Polygon(plan.outline).bounds, (0, -3, 7, 0), atol=1e-6)
    assert_round_trip(plan)


def test_zind_without_scale_is_rejected(tmp_path):
    path = write_text(
        tmp_path / "zind_data.json", json.dumps(zind_data(scale_meters_per_coordinate={"floor_01": None}))
    )
    with pytest.raises(
        FloorplanError, match=r"^zind: no scale: .*scale_meters_per_coordinate\['floor_01'\].*pass --scale"
    ):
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
    with pytest.raises(FloorplanError, match=r"^zind: no such floor: .*--floor 'floor_02'.*floors: floor_01"):
        import_zind(path, floor=2)
    data = zind_data()
    del data["merger"]["floor_01"]["complete_room_01"]["partial_room_01"]["pano_01"]["floor_plan_transformation"]
    path = write_text(tmp_path / "zind_data.json", json.dumps(data))
    with pytest.raises(
        FloorplanError, match=r"^zind: missing field: .*pano_01 has no field 'floor_plan_transformation'"
    ):
        import_zind(path)


# ------------------------------------------------------------------------------ chirality
def _bearing(pose, point) -> float:
    """The direction of ``point`` from a pose, relative to its heading: > 0 is to its left (CCW)."""
    d = math.atan2(point[1] - pose.y, point[0] - pose.x) - pose.heading
    return (d + math.pi) % (2 * math.pi) - math.pi


@pytest.mark.parametrize("rotation", [0.0, 30.0, 135.0, -100.0])
@pytest.mark.parametrize("side", ["left", "right"])
def test_a_door_on_the_panoramas_left_is_on_its_left(tmp_path, rotation, side):
    # A 6 x 6 room (ZInD coordinates, 1 m each) seen from a pano at (1, -0.5); one door on the
    # wall y = 3, its side of the panorama worked out by ZInD's own azimuth (zind_pano_column).
    pose = (1.0, -0.5, rotation, 1.0)
    x_door = -1.5 if (side == "left") == (math.cos(math.radians(rotation)) > 0) else 2.5
    door = ([x_door - 0.45, 3.0], [x_door + 0.45, 3.0])
    if rotation in (135.0, -100.0):  # put the door on another wall so every rotation sees it off-centre
        door = ([-3.0, x_door - 0.45], [-3.0, x_door + 0.45])
    centre = np.mean(door, axis=0)
    column = zind_pano_column(zind_local([centre], rotation, 1.0, pose[:2])[0])
    seen_left = column < (1024 - 1) / 2
    pano = zind_pano("Bedroom", pose, [[-3, -3], [3, -3], [3, 3], [-3, 3]], doors=[door])
    data = {
        "scale_meters_per_coordinate": {"floor_01": 1.0},
        "merger": {"floor_01": {"complete_room_01": {"partial_room_01": {"pano_1": pano}}}},
    }
    result = read_zind(write_text(tmp_path / "zind_data.json", json.dumps(data)))
    (p,) = result.poses
    (d,) = result.plan.doors
    bearing = _bearing(p, np.mean([d.a, d.b], axis=0))
    assert (bearing > 0) == seen_left, (rotation, side, math.degrees(bearing), column)
    # ... and by exactly the angle the panorama shows it at: column offset * 360 / width, left positive
    shown = ((1024 - 1) / 2 - column) / (1024 - 1) * 2 * math.pi
    assert bearing == pytest.approx(shown, abs=1e-6)


def test_pose_heading_is_minus_rotation_plus_90_and_position_is_flipped(tmp_path):
    path = write_text(tmp_path / "zind_data.json", json.dumps(zind_two_floor_home()))
    data = json.loads(path.read_text())
    for floor in ("floor_01", "floor_02"):
        result = read_zind(path, floor=floor)
        panos = {
            f"{r}/{p}/{k}": v for r, rd in data["merger"][floor].items() for p, pd in rd.items() for k, v in pd.items()
        }
        assert sorted(panos) == sorted(p.pano for p in result.poses)
        for pose in result.poses:
            t = panos[pose.pano]["floor_plan_transformation"]
            want = math.radians(-(t["rotation"] + 90.0))
            assert math.cos(pose.heading - want) == pytest.approx(1.0) and -math.pi <= pose.heading < math.pi
            metres = ZIND_SCALES[floor]
            assert (pose.x, pose.y) == pytest.approx((t["translation"][0] * metres, -t["translation"][1] * metres))
            assert pose.image_path == panos[pose.pano]["image_path"]


def test_every_door_every_panorama_sees_is_where_it_sees_it(tmp_path):
    # For each pano of the two-floor home and each door of its layout: the panorama's own azimuth
    # (ZInD's documented formula on the stored local coordinates) and distance put the door at one
    # point of the plan; an imported door is there, and none at the mirror image.
    path = write_text(tmp_path / "zind_data.json", json.dumps(zind_two_floor_home()))
    data = json.loads(path.read_text())
    checked = left = 0
    for floor in ("floor_01", "floor_02"):
        result = read_zind(path, floor=floor, geometry="merger")
        centres = np.array([np.mean([d.a, d.b], axis=0) for d in result.plan.doors])
        poses = {p.pano: p for p in result.poses}
        for r, rd in data["merger"][floor].items():
            for pid, pd in rd.items():
                for k, pano in pd.items():
                    pose = poses[f"{r}/{pid}/{k}"]
                    doors = np.asarray(pano["layout_complete"]["doors"], float).reshape(-1, 3, 2)[:, :2]
                    scale = pano["floor_plan_transformation"]["scale"] * ZIND_SCALES[floor]
                    for local in doors.mean(axis=1):
                        column = zind_pano_column(local)
                        shown = ((1024 - 1) / 2 - column) / (1024 - 1) * 2 * math.pi  # left > 0
                        dist = float(np.linalg.norm(local)) * scale
                        want = np.array([math.cos(pose.heading + shown), math.sin(pose.heading + shown)])
                        mirror = np.array([math.cos(pose.heading - shown), math.sin(pose.heading - shown)])
                        here = np.linalg.norm(centres - (np.array([pose.x, pose.y]) + dist * want), axis=1)
                        there = np.linalg.norm(centres - (np.array([pose.x, pose.y]) + dist * mirror), axis=1)
                        assert here.min() < 0.1, (floor, pose.pano, math.degrees(shown))
                        if abs(math.sin(shown)) > 0.2:
                            assert there.min() > 0.3
                        checked += 1
                        left += shown > 0
    assert checked == 18 and 0 < left < checked  # doors on both sides of the panoramas


# ------------------------------------------------------------------------------ two floors
@pytest.fixture(scope="module")
def two_floors(tmp_path_factory):
    path = tmp_path_factory.mktemp("zind") / "zind_data.json"
    return write_text(path, json.dumps(zind_two_floor_home()))


def _free(plan, points):
    from semtrack.floorplan.raster import free_space_mask, plan_grid

    grid = plan_grid(plan, 0.01)
    free = free_space_mask(plan, grid)
    return [bool(free[tuple(grid.xy_to_ij(p))]) for p in points]


def test_two_floors_are_listed_and_an_unknown_one_names_them(two_floors):
    assert zind_floors(two_floors) == ["floor_01", "floor_02"]
    assert read_zind(two_floors, floor="2").floor == "floor_02"
    assert read_zind(two_floors, floor="floor_02").floor == read_zind(two_floors, floor=2).floor
    with pytest.raises(FloorplanError, match=r"--floor 'floor_07' is not in the file; floors: floor_01, floor_02"):
        read_zind(two_floors, floor=7)


def test_first_floor_is_the_redraw_plan_with_its_unseen_room(two_floors):
    result = read_zind(two_floors, floor=1)
    assert result.geometry == "redraw"
    plan = result.plan
    types = sorted(r.type for r in plan.rooms)
    assert types == ["bathroom", "bedroom", "corridor", "living_room", "storage"]  # the closet no pano saw
    merger = read_zind(two_floors, floor=1, geometry="merger").plan
    assert sorted(r.type for r in merger.rooms) == ["bathroom", "bedroom", "corridor", "living_room"]
    assert_round_trip(plan)


def test_open_plan_room_is_typed_by_area_not_by_its_first_or_most_frequent_label(two_floors):
    # partial rooms: Kitchen 4 m2, Living Room 16 m2, Kitchen 4 m2, Entry 0.36 m2
    for geometry in ("redraw", "merger"):
        plan = read_zind(two_floors, floor=1, geometry=geometry).plan  # type: ignore[arg-type]
        (room,) = [r for r in plan.rooms if Polygon(r.polygon).contains(Polygon([(2, -2), (2.1, -2), (2, -2.1)]))]
        assert room.type == "living_room" and room.name.startswith("Living Room")


@pytest.mark.parametrize("floor, geometry, doors", [(1, "redraw", 4), (1, "merger", 3), (2, "merger", 3)])
def test_one_door_per_doorway(two_floors, floor, geometry, doors):
    # every door between two rooms is listed by both rooms; redraw adds the closet's door
    plan = read_zind(two_floors, floor=floor, geometry=geometry).plan
    assert len(plan.doors) == doors
    for d in plan.doors:
        wall = plan.walls[d.wall]
        assert 0.1 - 1e-9 <= wall.thickness <= 0.15 + 1e-9  # on the closed wall, not one side of it
        assert 0.78 <= d.width <= 0.95


@pytest.mark.parametrize("floor, geometry", [(1, "redraw"), (1, "merger"), (2, "merger")])
def test_wall_pairs_are_closed_into_walls_with_thickness(two_floors, floor, geometry):
    plan = read_zind(two_floors, floor=floor, geometry=geometry).plan
    thick = sorted({round(w.thickness, 3) for w in plan.walls if w.thickness > 0})
    assert thick == ([0.1] if floor == 2 else [0.1, 0.12, 0.15])
    # the gaps between rooms are wall, not floor; the rooms are floor (plan y = -ZInD y)
    gaps = [(6.05, -3.0), (2.5, -4.06), (3.075, -5.5), (8.5, -4.075)] if floor == 1 else [(4.05, -2.5), (3.0, -3.55)]
    rooms = [(3.0, -3.0), (7.5, -2.5), (1.5, -5.0)] if floor == 1 else [(2.0, -2.0), (6.0, -2.0), (4.0, -4.5)]
    assert _free(plan, gaps) == [False] * len(gaps)
    assert _free(plan, rooms) == [True] * len(rooms)


def test_openings_are_passable_and_internal_walls_imported(two_floors):
    from semtrack.rays.cast import RayCaster

    for geometry in ("redraw", "merger"):
        plan = read_zind(two_floors, floor=1, geometry=geometry).plan  # type: ignore[arg-type]
        # the passage x 4-5.5 between the open-plan room and the hallway: free, beside it wall
        assert _free(plan, [(4.75, -4.075), (3.6, -4.075)]) == [True, False]
        # a ray from the living room down through the passage ends on the hallway's far wall (y = -6)
        hits = RayCaster(plan).cast([4.75, -3.0], [-math.pi / 2])
        assert float(hits.depth[0, 0]) == pytest.approx(3.0, abs=0.02) and int(hits.cls[0, 0]) == 0
        # the kitchen island (4.5-5.5, 1-1.6 in ZInD metres) is four walls
        island = {(4.5, -1.0), (5.5, -1.0), (5.5, -1.6), (4.5, -1.6)}
        ends = {(round(x, 6), round(y, 6)) for w in plan.walls for x, y in (w.a, w.b)}
        assert island <= ends


def test_cli_imports_a_floor_and_writes_poses(two_floors, tmp_path, capsys):
    from semtrack.cli import main

    out, poses = tmp_path / "plan.json", tmp_path / "poses.json"
    assert main(["import", "zind", str(two_floors), "-o", str(out), "--floor", "2", "--poses", str(poses)]) == 0
    doc = json.loads(poses.read_text())
    assert doc["format"] == "semtrack.zind_poses" and doc["floor"] == "floor_02" and len(doc["poses"]) == 3
    assert "-(rotation + 90 deg)" in doc["heading_convention"] and "clockwise" in doc["heading_convention"]
    assert {"x", "y", "heading", "pano", "image_path"} <= set(doc["poses"][0])
    assert main(["import", "zind", str(two_floors), "-o", str(tmp_path / "x.json"), "--floor", "9"]) == 1
    assert "--floor 'floor_09' is not in the file; floors: floor_01, floor_02" in capsys.readouterr().err
    assert main(["import", "r2v", str(two_floors), "-o", str(tmp_path / "y.json"), "--floor", "1"]) == 1
    assert "--floor applies to 'import zind' only" in capsys.readouterr().err


def test_show_draws_zero_thickness_walls(two_floors):
    from semtrack.viz import MIN_WALL_POINTS, plot_floorplan

    plan = read_zind(two_floors, floor=1).plan
    assert any(w.thickness == 0 for w in plan.walls)
    ax = plot_floorplan(plan)
    walls = ax.collections[0]
    assert len(walls.get_segments()) == len(plan.walls)
    assert min(walls.get_linewidths()) >= MIN_WALL_POINTS > 0
    import matplotlib.pyplot as plt

    plt.close(ax.figure)
