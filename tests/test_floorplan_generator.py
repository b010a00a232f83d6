"""semtrack.floorplan.generator: procedural apartments and the benchmark grid house.

Every property is checked with an independent computation (shapely geometry, our own graph
search), never by re-running the generator's own bookkeeping.
"""

from __future__ import annotations

import json
import math

import pytest
from shapely.geometry import LineString, Point, Polygon
from shapely.ops import unary_union

from builders import generated_house
from semtrack.errors import ConfigError
from semtrack.floorplan import Floorplan, floorplan_from_dict, floorplan_to_dict
from semtrack.floorplan.generator import generate_house
from semtrack.semantics import ROOM_TYPES

SEEDS = range(30)


SYMMETRIC_SEEDS = range(100, 115)


TOL = 1e-6


#: (seed, symmetric) of every plan the per-plan checks run on.
PLANS = [(s, False) for s in SEEDS] + [(s, True) for s in SYMMETRIC_SEEDS]


def _on_boundary(poly: Polygon, xy) -> bool:
    return poly.exterior.distance(Point(xy)) < TOL


def _mid(o):
    return ((o.a[0] + o.b[0]) / 2, (o.a[1] + o.b[1]) / 2)


def _exterior_walls(plan: Floorplan) -> set[int]:
    outline = Polygon(plan.outline)
    return {i for i, w in enumerate(plan.walls) if _on_boundary(outline, _mid(w))}


def _along(wall, p) -> float:
    """Position of point p along the wall from its end a, metres."""
    dx, dy = wall.b[0] - wall.a[0], wall.b[1] - wall.a[1]
    return ((p[0] - wall.a[0]) * dx + (p[1] - wall.a[1]) * dy) / math.hypot(dx, dy)


# ------------------------------------------------------------------ one plan at a time
@pytest.mark.parametrize("seed,symmetric", PLANS)
def test_plan_is_valid_and_sized(seed, symmetric):
    plan = generated_house(seed, symmetric)
    plan.validate()
    assert 2 <= len(plan.rooms) <= 8
    outline = Polygon(plan.outline)
    assert outline.is_valid and 40.0 <= outline.area <= 250.0
    assert all(r.type in ROOM_TYPES for r in plan.rooms)
    assert plan.name == f"house-{seed}"
    assert plan.source == f"generate_house(seed={seed}, num_rooms=None, symmetric={symmetric})"
    # The rooms tile the outline: no overlaps, no holes.
    polys = [Polygon(r.polygon) for r in plan.rooms]
    assert sum(p.area for p in polys) == pytest.approx(outline.area, abs=1e-6)
    assert unary_union(polys).symmetric_difference(outline).area < 1e-6
    # Every room is rectilinear and at least 2.2 m wide everywhere (corridors 1.2 m): the
    # morphological opening by a square of that size gives the room back.
    for room, poly in zip(plan.rooms, polys):
        xs, ys = zip(*room.polygon)
        for (x0, y0), (x1, y1) in zip(room.polygon, room.polygon[1:] + room.polygon[:1]):
            assert x0 == x1 or y0 == y1, f"{room.name} has a slanted edge"
        half = (0.6 if room.type == "corridor" else 1.1) - 1e-3
        opened = poly.buffer(-half, join_style="mitre").buffer(half, join_style="mitre")
        assert opened.area == pytest.approx(poly.area, abs=1e-3), f"{room.name} is thinner than allowed"


@pytest.mark.parametrize("seed,symmetric", PLANS)
def test_walls_once_thickness_and_junctions(seed, symmetric):
    plan = generated_house(seed, symmetric)
    exterior = _exterior_walls(plan)
    lines = [LineString([w.a, w.b]) for w in plan.walls]
    for i, w in enumerate(plan.walls):
        assert w.a[0] == w.b[0] or w.a[1] == w.b[1], "walls are axis-aligned"
        assert w.thickness == (0.2 if i in exterior else 0.1)
    for i in range(len(lines)):
        for j in range(i + 1, len(lines)):
            shared = lines[i].intersection(lines[j])
            assert shared.length < TOL, f"walls {i} and {j} overlap collinearly: {plan.walls[i]} {plan.walls[j]}"
    # T-junctions are wall ends: no wall's end lies inside another wall.
    for i, w in enumerate(plan.walls):
        for end in (w.a, w.b):
            for j, line in enumerate(lines):
                if j != i and line.distance(Point(end)) < TOL:
                    assert end in (plan.walls[j].a, plan.walls[j].b), f"walls[{i}] ends inside walls[{j}]"
    # Every room edge is covered by walls (rooms are closed).
    walls = unary_union(lines)
    for room in plan.rooms:
        assert Polygon(room.polygon).exterior.difference(walls.buffer(TOL)).length < TOL


@pytest.mark.parametrize("seed,symmetric", PLANS)
def test_doors_connect_every_room(seed, symmetric):
    plan = generated_house(seed, symmetric)
    polys = [Polygon(r.polygon) for r in plan.rooms]
    outline = Polygon(plan.outline)
    interior = [d for d in plan.doors if d.is_open]
    entrances = [d for d in plan.doors if not d.is_open]
    assert len(entrances) == 1, "exactly one closed front door"
    assert _on_boundary(outline, _mid(entrances[0]))
    assert sum(_on_boundary(p, _mid(entrances[0])) for p in polys) == 1
    # Rooms joined by a door: both polygons have the door's midpoint on their boundary.
    neighbours = {i: set() for i in range(len(polys))}
    for d in interior:
        assert 0.8 - TOL <= d.width <= 0.9 + TOL
        assert not _on_boundary(outline, _mid(d)), "interior doors are not on the outline"
        rooms = [i for i, p in enumerate(polys) if _on_boundary(p, _mid(d))]
        assert len(rooms) == 2, f"door {d} touches rooms {rooms}"
        neighbours[rooms[0]].add(rooms[1])
        neighbours[rooms[1]].add(rooms[0])
    seen, todo = {0}, [0]
    while todo:
        for j in neighbours[todo.pop()] - seen:
            seen.add(j)
            todo.append(j)
    assert seen == set(range(len(polys))), f"rooms {set(range(len(polys))) - seen} cannot be reached"
    for d in plan.doors:
        wall = plan.walls[d.wall]
        lo, hi = sorted((_along(wall, d.a), _along(wall, d.b)))
        assert lo >= 0.15 - TOL and hi <= wall.length - 0.15 + TOL, "doors keep 0.15 m from wall ends"


@pytest.mark.parametrize("seed,symmetric", PLANS)
def test_windows_on_exterior_walls_without_overlaps(seed, symmetric):
    plan = generated_house(seed, symmetric)
    outline = Polygon(plan.outline)
    exterior = _exterior_walls(plan)
    for w in plan.windows:
        assert w.wall in exterior and _on_boundary(outline, _mid(w))
        assert 0.6 - TOL <= w.width <= 2.0 + TOL
    for i in range(len(plan.openings)):
        for j in range(i + 1, len(plan.openings)):
            a, b = plan.openings[i], plan.openings[j]
            gap = LineString([a.a, a.b]).distance(LineString([b.a, b.b]))
            assert gap > 0.1, f"openings {i} and {j} overlap or touch"
    rooms_with_windows = sum(any(_on_boundary(Polygon(r.polygon), _mid(w)) for w in plan.windows) for r in plan.rooms)
    assert rooms_with_windows >= 1


@pytest.mark.parametrize("seed,symmetric", PLANS)
def test_json_round_trip(seed, symmetric):
    plan = generated_house(seed, symmetric)
    d = floorplan_to_dict(plan)
    assert floorplan_from_dict(json.loads(json.dumps(d))) == plan
    assert floorplan_from_dict(d) == plan


# ------------------------------------------------------------------ across plans
def test_same_seed_same_plan_and_json():
    for seed in SEEDS:
        a, b = generate_house(seed), generate_house(seed)
        assert a == b
        assert json.dumps(floorplan_to_dict(a), sort_keys=True) == json.dumps(floorplan_to_dict(b), sort_keys=True)
    assert generate_house(7, symmetric=True) == generate_house(7, symmetric=True)


def test_different_seeds_different_plans():
    hashes = {generated_house(s).content_hash() for s in SEEDS}
    assert len(hashes) == len(SEEDS)


@pytest.mark.parametrize("n", range(2, 9))
def test_num_rooms_honoured(n):
    for seed in range(5):
        for symmetric in (False, True):
            plan = generate_house(seed, num_rooms=n, symmetric=symmetric)
            assert len(plan.rooms) == n
            assert plan.source == f"generate_house(seed={seed}, num_rooms={n}, symmetric={symmetric})"


def test_room_types_are_sensible():
    living_largest = 0
    for seed in SEEDS:
        plan = generated_house(seed)
        areas = {r.name: Polygon(r.polygon).area for r in plan.rooms}
        largest = max(plan.rooms, key=lambda r: areas[r.name])
        living_largest += largest.type == "living_room"
        for r in plan.rooms:
            if r.type in ("bathroom", "toilet", "storage"):
                assert areas[r.name] <= 10.0 + 1e-6, f"{r.name} of {areas[r.name]:.1f} m² is too big"
    assert living_largest >= 0.8 * len(SEEDS)


@pytest.mark.parametrize(
    "bad",
    [dict(seed=-1), dict(seed=1.5), dict(seed=0, num_rooms=1), dict(seed=0, num_rooms=9), dict(seed=0, num_rooms=3.0)],
)
def test_bad_arguments(bad):
    with pytest.raises(ConfigError):
        generate_house(**bad)


# ------------------------------------------------------------------ symmetric plans
def _mirror_set(segments, axis_x: float, mirror: bool):
    """Segments as rounded, order-free keys; mirrored about x = axis_x when asked."""
    out = set()
    for (ax, ay), (bx, by), *rest in segments:
        if mirror:
            ax, bx = 2 * axis_x - ax, 2 * axis_x - bx
        ends = tuple(sorted(((round(ax, 6), round(ay, 6)), (round(bx, 6), round(by, 6)))))
        out.add((ends, *rest))
    return out


@pytest.mark.parametrize("seed", SYMMETRIC_SEEDS)
def test_symmetric_plan_mirrors_walls_rooms_doors_not_windows(seed):
    plan = generated_house(seed, True)
    xmin, _, xmax, _ = Polygon(plan.outline).bounds
    axis = (xmin + xmax) / 2
    walls = [(w.a, w.b, w.thickness) for w in plan.walls]
    assert _mirror_set(walls, axis, True) == _mirror_set(walls, axis, False)
    doors = [(d.a, d.b, d.is_open) for d in plan.doors]
    assert _mirror_set(doors, axis, True) == _mirror_set(doors, axis, False)
    rooms = {(frozenset((round(x, 6), round(y, 6)) for x, y in r.polygon), r.type) for r in plan.rooms}
    mirrored = {(frozenset((round(2 * axis - x, 6), round(y, 6)) for x, y in r.polygon), r.type) for r in plan.rooms}
    assert rooms == mirrored
    windows = [(w.a, w.b) for w in plan.windows]
    assert _mirror_set(windows, axis, True) != _mirror_set(windows, axis, False)


# ------------------------------------------------------------------ grid house
def test_grid_house_is_20m_valid_connected_and_seeded():
    from semtrack.floorplan.generator import generate_grid_house

    plan = generate_grid_house(seed=3)
    assert plan == generate_grid_house(seed=3) and plan != generate_grid_house(seed=4)
    x0, y0, x1, y1 = plan.outline_polygon().bounds
    assert (x1 - x0, y1 - y0) == (20.0, 20.0) and len(plan.rooms) == 16
    # every interior wall has an open door: 2 * 3 * 4 = 24 doors joining 16 rooms
    assert len(plan.doors) == 24 and all(d.is_open for d in plan.doors)
    assert floorplan_from_dict(floorplan_to_dict(plan)) == plan
