"""Furniture that is not in the floorplan, placed per room type, as boxes.

Each item is a few axis-aligned boxes in its own frame (x along the wall it stands against,
y away from the wall, z up), placed against a room's wall or in the room's middle, never in a
door's swing zone, tall items never in front of a window. Ground-truth rays ignore furniture
(the paper's rays are the plan's walls); the renderer draws it, and the dataset records which
rays it hides.

A placed box is a row of ``BOX_FIELDS``: centre x, y, axis direction ux, uy (unit; the other
axis is (-uy, ux)), half extents hx (along u) and hy, bottom and top heights z0, z1, then a
material index and the room index.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient
from shapely.ops import unary_union

from ..floorplan.model import Floorplan

#: Column layout of the box array.
BOX_FIELDS = ("cx", "cy", "ux", "uy", "hx", "hy", "z0", "z1", "material", "room")
#: Materials furniture uses (the scene draws one texture and tint for each, per home).
MATERIALS = (
    "wood",
    "wood2",
    "fabric",
    "fabric2",
    "white",
    "dark",
    "metal",
    "plant",
    "bedding",
    "stone",
    "ceramic",
    "door_leaf",
)
M = {name: i for i, name in enumerate(MATERIALS)}

Part = tuple[float, float, float, float, float, float, str]  # x0, y0, x1, y1, z0, z1, material


def _legs(w: float, d: float, z_top: float, mat: str, t: float = 0.045, inset: float = 0.03) -> list[Part]:
    xs = (-w / 2 + inset, w / 2 - inset - t)
    ys = (inset, d - inset - t)
    return [(x, y, x + t, y + t, 0.0, z_top, mat) for x in xs for y in ys]


def _table(rng: np.random.Generator, w: float, d: float, z_top: float, mat: str) -> list[Part]:
    return [(-w / 2, 0, w / 2, d, z_top - 0.04, z_top, mat)] + _legs(w, d, z_top - 0.04, mat)


def _chair(rng: np.random.Generator, mat: str) -> list[Part]:
    w = rng.uniform(0.42, 0.5)
    seat = rng.uniform(0.43, 0.48)
    return (
        [(-w / 2, 0, w / 2, w, seat - 0.04, seat, mat)]
        + _legs(w, w, seat - 0.04, mat, t=0.035, inset=0.01)
        + [(-w / 2, 0, w / 2, 0.04, seat, seat + rng.uniform(0.35, 0.5), mat)]
    )


def _sofa(rng: np.random.Generator, w: float, d: float, mat: str) -> list[Part]:
    arm = rng.uniform(0.1, 0.22)
    return [
        (-w / 2, 0, w / 2, d, 0.05, rng.uniform(0.4, 0.46), mat),
        (-w / 2, 0, w / 2, 0.22, 0.05, rng.uniform(0.78, 0.9), mat),
        (-w / 2, 0, -w / 2 + arm, d, 0.05, 0.62, mat),
        (w / 2 - arm, 0, w / 2, d, 0.05, 0.62, mat),
        (-w / 2 + 0.05, 0.05, w / 2 - 0.05, d - 0.05, 0.0, 0.05, "dark"),
    ]


def _bed(rng: np.random.Generator, w: float, d: float, frame: str, bedding: str) -> list[Part]:
    top = rng.uniform(0.45, 0.6)
    return [
        (-w / 2, 0, w / 2, d, 0.0, top - 0.2, frame),
        (-w / 2 + 0.03, 0.05, w / 2 - 0.03, d - 0.03, top - 0.2, top, bedding),
        (-w / 2 - 0.03, 0, w / 2 + 0.03, 0.06, 0.0, rng.uniform(0.9, 1.2), frame),
        (-w / 2 + 0.1, 0.1, w / 2 - 0.1, 0.45, top, top + 0.12, bedding),
    ]


def _box(w: float, d: float, z0: float, z1: float, mat: str) -> list[Part]:
    return [(-w / 2, 0, w / 2, d, z0, z1, mat)]


def _plant(rng: np.random.Generator, w: float) -> list[Part]:
    pot = rng.uniform(0.25, 0.4)
    return [
        (-w / 2 + 0.05, 0.05, w / 2 - 0.05, w - 0.05, 0.0, pot, "dark"),
        (-w / 2, 0, w / 2, w, pot, pot + rng.uniform(0.5, 1.2), "plant"),
    ]


def _tv_stand(rng: np.random.Generator, w: float, d: float, wood: str) -> list[Part]:
    tv_w = min(w * 0.85, rng.uniform(0.9, 1.5))
    z = rng.uniform(0.45, 0.55)
    return [
        (-w / 2, 0, w / 2, d, 0.0, z, wood),
        (-tv_w / 2, 0.1, tv_w / 2, 0.16, z + 0.05, z + 0.05 + tv_w * 0.58, "dark"),
    ]


def _toilet(rng: np.random.Generator) -> list[Part]:
    return [(-0.19, 0.0, 0.19, 0.2, 0.0, 0.8, "ceramic"), (-0.18, 0.2, 0.18, 0.68, 0.0, 0.42, "ceramic")]


def _kitchen_run(rng: np.random.Generator, length: float, upper_z1: float, with_upper: bool) -> list[Part]:
    d = 0.62
    parts: list[Part] = [
        (-length / 2, 0, length / 2, d - 0.02, 0.1, 0.88, "white" if rng.random() < 0.6 else "wood"),
        (-length / 2, 0, length / 2, d - 0.06, 0.0, 0.1, "dark"),
        (-length / 2, 0, length / 2, d, 0.88, 0.92, "stone"),
    ]
    if with_upper:
        parts.append((-length / 2, 0, length / 2, 0.35, 1.45, upper_z1, "white" if rng.random() < 0.7 else "wood"))
    return parts


@dataclass
class _Item:
    parts: list[Part]
    width: float
    depth: float
    tall: float  # top height of the item, for the window rule


def _item(parts: list[Part]) -> _Item:
    x0 = min(p[0] for p in parts)
    x1 = max(p[2] for p in parts)
    y1 = max(p[3] for p in parts)
    return _Item(parts, x1 - x0, y1, max(p[5] for p in parts))


def _catalogue(rng: np.random.Generator, room_type: str, ceiling: float) -> tuple[list[_Item], list[str]]:
    """Items against walls for a room of this type, and the centre pieces wanted."""
    u = rng.uniform
    wood = "wood" if rng.random() < 0.5 else "wood2"
    wall: list[_Item] = []
    centre: list[str] = []
    cab_top = min(ceiling - 0.1, u(1.9, 2.3))
    if room_type == "living_room":
        wall.append(_item(_sofa(rng, u(1.6, 2.4), u(0.85, 0.98), "fabric")))
        wall.append(_item(_tv_stand(rng, u(1.2, 1.9), u(0.38, 0.48), wood)))
        wall.append(_item(_box(u(0.7, 1.1), u(0.28, 0.38), 0.0, u(1.6, 2.0), wood)))  # bookshelf
        wall.append(_item(_sofa(rng, u(0.75, 0.95), u(0.8, 0.9), "fabric2")))  # armchair
        wall.append(_item(_plant(rng, u(0.35, 0.55))))
        wall.append(_item(_box(u(0.8, 1.6), u(0.4, 0.5), 0.0, u(0.75, 0.95), "white" if rng.random() < 0.5 else wood)))
        centre += ["rug", "coffee_table"]
    elif room_type == "bedroom":
        bw = u(0.9, 1.8)
        wall.append(_item(_bed(rng, bw, u(1.95, 2.1), wood, "bedding")))
        wall.append(_item(_box(u(1.0, 2.0), u(0.55, 0.62), 0.0, cab_top, "white" if rng.random() < 0.5 else wood)))
        wall.append(_item(_box(u(0.4, 0.5), u(0.35, 0.45), 0.0, u(0.45, 0.6), wood)))  # nightstand
        wall.append(_item(_box(u(0.8, 1.2), u(0.42, 0.5), 0.0, u(0.75, 0.9), wood)))  # dresser
        wall.append(_item(_table(rng, u(1.0, 1.3), u(0.55, 0.65), u(0.72, 0.76), wood)))  # desk
        centre += ["rug"]
    elif room_type == "kitchen":
        wall.append(_item(_kitchen_run(rng, u(1.6, 3.4), min(ceiling - 0.05, u(2.1, 2.35)), rng.random() < 0.8)))
        wall.append(_item(_kitchen_run(rng, u(1.0, 2.4), min(ceiling - 0.05, u(2.1, 2.35)), rng.random() < 0.5)))
        wall.append(
            _item(_box(u(0.6, 0.75), u(0.62, 0.72), 0.0, u(1.7, 1.95), "metal" if rng.random() < 0.5 else "white"))
        )  # fridge
        centre += ["dining_table"]
    elif room_type == "dining_room":
        wall.append(_item(_box(u(1.2, 1.8), u(0.4, 0.5), 0.0, u(0.8, 0.95), wood)))  # sideboard
        wall.append(_item(_box(u(0.8, 1.2), u(0.4, 0.5), 0.0, u(1.7, 2.0), wood)))  # cabinet
        wall.append(_item(_plant(rng, u(0.35, 0.5))))
        centre += ["dining_table", "rug"]
    elif room_type == "office":
        wall.append(_item(_table(rng, u(1.1, 1.7), u(0.6, 0.8), u(0.72, 0.76), wood)))
        wall.append(_item(_box(u(0.7, 1.0), u(0.3, 0.38), 0.0, u(1.6, 2.0), wood)))
        wall.append(_item(_box(u(0.7, 1.0), u(0.3, 0.38), 0.0, u(1.6, 2.0), "white")))
        wall.append(_item(_box(u(0.45, 0.8), u(0.5, 0.6), 0.0, u(0.6, 1.3), "metal")))
        centre += ["chair"]
    elif room_type in ("bathroom",):
        wall.append(_item(_box(u(1.5, 1.75), u(0.7, 0.8), 0.0, u(0.5, 0.6), "ceramic")))  # bathtub
        wall.append(_item(_box(u(0.6, 1.0), u(0.45, 0.55), 0.0, u(0.8, 0.9), "white")))  # vanity
        wall.append(_item(_toilet(rng)))
        wall.append(_item(_box(u(0.58, 0.62), u(0.58, 0.62), 0.0, 0.85, "white")))  # washing machine
    elif room_type == "toilet":
        wall.append(_item(_toilet(rng)))
        wall.append(_item(_box(u(0.4, 0.6), u(0.3, 0.4), 0.0, u(0.8, 0.9), "white")))
    elif room_type in ("corridor", "entrance"):
        wall.append(_item(_box(u(0.7, 1.2), u(0.28, 0.36), 0.0, u(0.8, 1.1), wood)))  # shoe cabinet
        wall.append(_item(_box(u(0.8, 1.2), u(0.35, 0.45), 0.0, cab_top, "white")))  # coat closet
        wall.append(_item(_plant(rng, u(0.3, 0.45))))
    elif room_type in ("storage", "laundry"):
        wall.append(_item(_box(u(0.8, 1.4), u(0.35, 0.5), 0.0, u(1.6, 2.1), "metal" if rng.random() < 0.5 else wood)))
        wall.append(_item(_box(u(0.8, 1.4), u(0.35, 0.5), 0.0, u(1.6, 2.1), wood)))
        wall.append(_item(_box(u(0.4, 0.7), u(0.35, 0.5), 0.0, u(0.3, 0.8), "fabric2")))  # boxes
        wall.append(_item(_box(u(0.58, 0.62), u(0.58, 0.62), 0.0, 0.85, "white")))
    else:  # balcony, other
        wall.append(_item(_box(u(0.6, 1.2), u(0.4, 0.6), 0.0, u(0.5, 1.0), wood)))
        wall.append(_item(_plant(rng, u(0.35, 0.55))))
    return wall, centre


def _footprint(cx: float, cy: float, ux: float, uy: float, hx: float, hy: float) -> Polygon:
    vx, vy = -uy, ux
    pts = [
        (cx + sx * hx * ux + sy * hy * vx, cy + sx * hx * uy + sy * hy * vy)
        for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))
    ]
    return Polygon(pts)


def _place_parts(parts: list[Part], origin: np.ndarray, u: np.ndarray, n: np.ndarray, room: int) -> list[list[float]]:
    """Boxes of an item whose frame is at ``origin`` with x along ``u`` and y along ``n``."""
    out: list[list[float]] = []
    for x0, y0, x1, y1, z0, z1, mat in parts:
        xc, yc = (x0 + x1) / 2, (y0 + y1) / 2
        c = origin + u * xc + n * yc
        # A box is symmetric about its centre, so the sign of its second axis does not matter.
        out.append([c[0], c[1], u[0], u[1], (x1 - x0) / 2, (y1 - y0) / 2, z0, z1, M[mat], room])
    return out


def _item_footprint(item: _Item, origin: np.ndarray, u: np.ndarray, n: np.ndarray) -> Polygon:
    x0 = min(p[0] for p in item.parts)
    x1 = max(p[2] for p in item.parts)
    y0 = min(p[1] for p in item.parts)
    y1 = max(p[3] for p in item.parts)
    c = origin + u * (x0 + x1) / 2 + n * (y0 + y1) / 2
    return _footprint(c[0], c[1], u[0], u[1], (x1 - x0) / 2, (y1 - y0) / 2)


def place_furniture(
    plan: Floorplan,
    rng: np.random.Generator,
    ceiling: float,
    sill: float,
    door_height: float,
    density: float = 0.7,
    open_leaf_prob: float = 0.7,
) -> tuple[np.ndarray, list[Polygon]]:
    """Boxes (N, 10) of furniture and open door leaves for a plan, and their footprints.

    :returns: (boxes float64 (N, len(BOX_FIELDS)), list of shapely footprints of whole items).
    """
    wall_lines = np.array([[*w.a, *w.b, w.thickness] for w in plan.walls], dtype=np.float64)
    door_zones: list[Polygon] = []
    window_zones: list[Polygon] = []
    leaves: list[Polygon] = []
    boxes: list[list[float]] = []
    for o in plan.openings:
        wall = plan.walls[o.wall]
        a, b = np.asarray(o.a, float), np.asarray(o.b, float)
        u = (b - a) / max(np.linalg.norm(b - a), 1e-9)
        n = np.array([-u[1], u[0]])
        mid = (a + b) / 2
        if o.kind == "door":
            zone = _footprint(mid[0], mid[1], u[0], u[1], o.width / 2 + 0.15, wall.thickness / 2 + 1.0)
            door_zones.append(zone)
            if o.is_open and rng.random() < open_leaf_prob:
                hinge_end = a if rng.random() < 0.5 else b
                side = 1.0 if rng.random() < 0.5 else -1.0
                toward = (b - a) / np.linalg.norm(b - a) * (1 if hinge_end is a else -1)
                ang = math.radians(rng.uniform(75, 105))
                # the leaf turns from the doorway line (toward) by ang into the side of n
                nn = n * side
                lu = toward * math.cos(ang) + nn * math.sin(ang)
                hinge = hinge_end + nn * (wall.thickness / 2)
                length = o.width - 0.03
                c = hinge + lu * (length / 2)
                t = 0.02
                boxes.append([c[0], c[1], lu[0], lu[1], length / 2, t, 0.0, door_height - 0.01, M["door_leaf"], -1])
                leaves.append(_footprint(c[0], c[1], lu[0], lu[1], length / 2, t))
        else:
            window_zones.append(_footprint(mid[0], mid[1], u[0], u[1], o.width / 2 + 0.1, wall.thickness / 2 + 0.45))
    forbidden_all = unary_union(door_zones) if door_zones else Polygon()
    windows_all = unary_union(window_zones) if window_zones else Polygon()
    footprints: list[Polygon] = list(leaves)
    taken = unary_union(leaves) if leaves else Polygon()
    for ri, room, _poly, half, inner, edges in _room_interiors(plan, wall_lines):
        wall_items, centre = _catalogue(rng, room.type, ceiling)
        placed_front: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, _Item]] = {}
        for idx, item in enumerate(wall_items):
            if rng.random() > density:
                continue
            for _ in range(25):
                p0, p1 = edges[int(rng.integers(len(edges)))]
                L = float(np.linalg.norm(p1 - p0))
                if L < item.width + 0.1:
                    continue
                u = (p1 - p0) / L
                n = np.array([-u[1], u[0]])  # inward for a counter-clockwise room
                pos = rng.uniform(item.width / 2 + 0.03, L - item.width / 2 - 0.03)
                origin = p0 + u * pos + n * (half + rng.uniform(0.01, 0.05))
                fp = _item_footprint(item, origin, u, n)
                if not inner.contains(fp) or fp.intersects(forbidden_all) or fp.buffer(0.02).intersects(taken):
                    continue
                if item.tall > sill - 0.03 and fp.intersects(windows_all):
                    continue
                boxes.extend(_place_parts(item.parts, origin, u, n, ri))
                footprints.append(fp)
                taken = taken.union(fp)
                placed_front[idx] = (origin, u, n, item)
                break
        for what in centre:
            if rng.random() > density + 0.15:
                continue
            c = np.asarray(inner.centroid.coords[0]) + rng.uniform(-0.3, 0.3, 2)
            ang = 0.0 if rng.random() < 0.8 else rng.uniform(0, np.pi)
            u = np.array([math.cos(ang), math.sin(ang)])
            n = np.array([-u[1], u[0]])
            if what == "rug":
                w, d = rng.uniform(1.4, 2.6), rng.uniform(1.0, 1.8)
                parts: list[Part] = [(-w / 2, 0, w / 2, d, 0.0, 0.012, "fabric2")]
                item = _item(parts)
                origin = c - n * d / 2
                fp = _item_footprint(item, origin, u, n)
                if inner.contains(fp) and not fp.intersects(forbidden_all):
                    boxes.extend(_place_parts(parts, origin, u, n, ri))  # rugs may lie under furniture
                continue
            if what == "coffee_table" and 0 in placed_front:
                so, su, sn, sofa = placed_front[0]
                w, d = rng.uniform(0.8, 1.2), rng.uniform(0.5, 0.7)
                parts = _table(rng, w, d, rng.uniform(0.38, 0.46), "wood")
                origin, u, n = so + sn * (sofa.depth + rng.uniform(0.35, 0.55)), su, sn
                groups: list[tuple[list[Part], np.ndarray, np.ndarray, np.ndarray]] = [(parts, origin, u, n)]
            elif what == "dining_table":
                w, d = rng.uniform(1.1, 1.8), rng.uniform(0.75, 1.0)
                origin = c - n * d / 2
                groups = [(_table(rng, w, d, rng.uniform(0.72, 0.77), "wood"), origin, u, n)]
                chair_mat = "wood2" if rng.random() < 0.6 else "dark"
                for k in range(int(rng.integers(2, 5))):
                    side = -1 if k % 2 == 0 else 1
                    x = -w / 4 if k < 2 else w / 4
                    ch = _chair(rng, chair_mat)
                    if side < 0:  # in front of the near side, facing the table
                        groups.append((ch, origin + u * x - n * 0.15, -u, -n))
                    else:
                        groups.append((ch, origin + u * x + n * (d + 0.15), u, n))
            elif what == "chair":
                groups = [(_chair(rng, "dark"), c, u, n)]
            else:
                continue
            fps = [_item_footprint(_item(p), go, uu, nn) for p, go, uu, nn in groups]
            if all(inner.contains(fp) and not fp.intersects(forbidden_all) and not fp.intersects(taken) for fp in fps):
                for (p, go, uu, nn), fp in zip(groups, fps):
                    boxes.extend(_place_parts(p, go, uu, nn, ri))
                    footprints.append(fp)
                    taken = taken.union(fp)
    arr = np.asarray(boxes, dtype=np.float64).reshape(-1, len(BOX_FIELDS))
    return arr, footprints


def _room_interiors(plan: Floorplan, wall_lines: np.ndarray) -> Iterator[tuple]:
    """Each room with room left inside its walls: (index, room, counter-clockwise polygon, the
    walls' half thickness, the interior polygon, the polygon's edges as point pairs)."""
    for ri, room in enumerate(plan.rooms):
        poly = orient(Polygon(room.polygon), 1.0)
        half = _room_wall_half(poly, wall_lines)
        inner = poly.buffer(-half - 0.005, join_style=2)
        if inner.is_empty:
            continue
        coords = np.asarray(poly.exterior.coords)[:-1]
        edges = [(coords[k], coords[(k + 1) % len(coords)]) for k in range(len(coords))]
        yield ri, room, poly, half, inner, edges


def _room_wall_half(poly: Polygon, wall_lines: np.ndarray) -> float:
    """Half the thickness of the thickest wall along a room's outline (room polygons of
    generated plans run along wall centrelines; imported ones along the wall faces, thickness 0)."""
    coords = np.asarray(poly.exterior.coords)[:-1]
    best = 0.0
    for k in range(len(coords)):
        m = (coords[k] + coords[(k + 1) % len(coords)]) / 2
        a, b = wall_lines[:, :2], wall_lines[:, 2:4]
        ab = b - a
        t = np.clip(np.einsum("ij,ij->i", m - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0, 1)
        d = np.hypot(*(m - a - t[:, None] * ab).T)
        j = int(np.argmin(d))
        if d[j] < 0.05:
            best = max(best, wall_lines[j, 4] / 2)
    return best


# ----------------------------------------------------------------------------- clutter
#: Materials of clutter (``RenderConf.clutter_set``), numbered after ``MATERIALS``; the scene
#: draws their textures from its style stream, so the default homes are unchanged.
CLUTTER_MATERIALS = (
    "picture",
    "frame",
    "book",
    "skin",
    "clothes",
    "trousers",
    "pot",
    "vase",
    "cardboard",
    "lampshade",
    "mirror",
    "radiator",
)
M.update({name: len(MATERIALS) + i for i, name in enumerate(CLUTTER_MATERIALS)})
#: Clutter that lies flat on a wall (pictures, mirrors, clocks, radiators): drawn, but not
#: counted in ``Sample.occluded`` (it is within a few centimetres of the wall's depth).
FLAT_DECOR = ("picture", "frame", "mirror", "radiator")


@dataclass
class Clutter:
    """What ``place_clutter`` adds: box rows (``BOX_FIELDS``), an RGB tint per box, the rows that
    carry their own picture texture, and the footprints of things standing on the floor."""

    boxes: np.ndarray
    tints: np.ndarray
    art: list[int]
    footprints: list[Polygon]


def _opening_zones(plan: Floorplan) -> tuple[Polygon, Polygon, list[tuple[np.ndarray, np.ndarray, float]]]:
    """Door swing zones, window zones (as ``place_furniture``) and the windows (a, u, width)."""
    doors: list[Polygon] = []
    windows: list[Polygon] = []
    wins: list[tuple[np.ndarray, np.ndarray, float]] = []
    for o in plan.openings:
        wall = plan.walls[o.wall]
        a, b = np.asarray(o.a, float), np.asarray(o.b, float)
        u = (b - a) / max(float(np.linalg.norm(b - a)), 1e-9)
        mid = (a + b) / 2
        if o.kind == "door":
            doors.append(_footprint(mid[0], mid[1], u[0], u[1], o.width / 2 + 0.15, wall.thickness / 2 + 1.0))
        else:
            windows.append(_footprint(mid[0], mid[1], u[0], u[1], o.width / 2 + 0.1, wall.thickness / 2 + 0.45))
            wins.append((a, u, float(o.width)))
    return (
        unary_union(doors) if doors else Polygon(),
        unary_union(windows) if windows else Polygon(),
        wins,
    )


def _person(rng: np.random.Generator) -> list[Part]:
    """A standing person as boxes (legs, torso, arms, head), facing +y, 1.55-1.92 m tall."""
    s = rng.uniform(0.86, 1.06)
    hip, shoulder, top = 0.88 * s, 1.45 * s, 1.78 * s
    return [
        (-0.16, 0.04, -0.03, 0.18, 0.0, hip, "trousers"),
        (0.03, 0.04, 0.16, 0.18, 0.0, hip, "trousers"),
        (-0.2, 0.0, 0.2, 0.24, hip, shoulder, "clothes"),
        (-0.27, 0.05, -0.2, 0.17, hip + 0.05, shoulder - 0.02, "clothes"),
        (0.2, 0.05, 0.27, 0.17, hip + 0.05, shoulder - 0.02, "clothes"),
        (-0.05, 0.07, 0.05, 0.16, shoulder, shoulder + 0.08, "skin"),
        (-0.09, 0.03, 0.09, 0.21, shoulder + 0.08, top, "skin"),
    ]


class _Spots:
    """Free spots of one room for clutter: against a wall (``wall``), or on the floor where
    nothing else stands (``floor``, which then marks the spot taken)."""

    def __init__(
        self,
        rng: np.random.Generator,
        inner: Polygon,
        edges: list[tuple[np.ndarray, np.ndarray]],
        half: float,
        doors: Polygon,
        windows: Polygon,
        taken: Polygon,
    ) -> None:
        self.rng, self.inner, self.edges, self.half = rng, inner, edges, half
        self.doors, self.windows, self.taken = doors, windows, taken
        self.footprints: list[Polygon] = []

    def wall(self, width: float, depth: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, Polygon] | None:
        """(origin on the wall face, u along the wall, n into the room, footprint) or None."""
        rng = self.rng
        for _ in range(12):
            p0, p1 = self.edges[int(rng.integers(len(self.edges)))]
            L = float(np.linalg.norm(p1 - p0))
            if L < width + 0.3:
                continue
            u = (p1 - p0) / L
            n = np.array([-u[1], u[0]])
            origin = p0 + u * rng.uniform(width / 2 + 0.1, L - width / 2 - 0.1) + n * (self.half + 0.005)
            c = origin + n * depth / 2
            fp = _footprint(c[0], c[1], u[0], u[1], width / 2, depth / 2)
            if self.inner.contains(fp) and not fp.intersects(self.doors):
                return origin, u, n, fp
        return None

    def floor(self, width: float, depth: float, against_wall: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(origin, u, n) of a free floor spot, against a wall or anywhere, or None."""
        rng = self.rng
        for _ in range(15):
            if against_wall:
                got = self.wall(width, depth)
                if got is None:
                    return None
                origin, u, n, fp = got
            else:
                x0, y0, x1, y1 = self.inner.bounds
                c = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
                a = rng.uniform(0, 2 * math.pi)
                u, n = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
                origin = c - n * depth / 2
                fp = _footprint(c[0], c[1], u[0], u[1], width / 2, depth / 2)
            if self.inner.contains(fp) and not fp.intersects(self.doors) and not fp.buffer(0.05).intersects(self.taken):
                self.taken = self.taken.union(fp)
                self.footprints.append(fp)
                return origin, u, n
        return None

    def decor_ok(self, fp: Polygon) -> bool:
        """Whether wall decor with footprint ``fp`` stays clear of the windows."""
        return not fp.buffer(0.05).intersects(self.windows)


class _Boxes:
    """The clutter boxes being placed: rows, a tint per row, the rows with their own picture."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.rows: list[list[float]] = []
        self.tints: list[np.ndarray] = []
        self.art: list[int] = []

    def add(
        self, parts: list[Part], origin: np.ndarray, u: np.ndarray, n: np.ndarray, room: int, tint: np.ndarray
    ) -> None:
        for r in _place_parts(parts, origin, u, n, room):
            self.rows.append(r)
            self.tints.append(tint)

    def colour(self) -> np.ndarray:
        """A muted random colour (tints multiply near-grey textures)."""
        grey = self.rng.uniform(0.3, 1.3)
        return np.clip(grey * (0.55 + 0.45 * self.rng.uniform(0.3, 1.7, 3)), 0.15, 1.6)


def _photo_walls(b: _Boxes, spots: _Spots, ri: int, ceiling: float, density: float) -> None:
    """Framed pictures and a wall shelf with books."""
    rng, u_ = b.rng, b.rng.uniform
    for _ in range(int(rng.binomial(3, density * 0.6))):
        w = u_(0.3, 1.0)
        h = w * u_(0.6, 1.3)
        got = spots.wall(w + 0.06, 0.03)
        if got is None or not spots.decor_ok(got[3]):
            continue
        origin, u, n, _fp = got
        zc = min(u_(1.3, 1.7), ceiling - h / 2 - 0.2)
        frame = np.asarray(rng.choice([[0.3, 0.3, 0.3], [1.0, 1.0, 1.0], [0.8, 0.6, 0.4]]))
        b.add(
            [(-w / 2 - 0.03, 0, w / 2 + 0.03, 0.02, zc - h / 2 - 0.03, zc + h / 2 + 0.03, "frame")],
            origin,
            u,
            n,
            ri,
            frame,
        )
        b.art.append(len(b.rows))
        b.add([(-w / 2, 0, w / 2, 0.025, zc - h / 2, zc + h / 2, "picture")], origin, u, n, ri, np.ones(3))
    if rng.random() < density * 0.45:
        w = u_(0.6, 1.2)
        got = spots.wall(w, 0.24)
        if got is not None and spots.decor_ok(got[3]):
            origin, u, n, _fp = got
            z = u_(1.0, 1.7)
            b.add([(-w / 2, 0, w / 2, 0.24, z - 0.03, z, "white")], origin, u, n, ri, np.asarray([0.9, 0.85, 0.8]))
            x = -w / 2 + 0.03
            while x < w / 2 - 0.1 and rng.random() < 0.93:
                bw, bh, bd = u_(0.02, 0.06), u_(0.15, 0.28), u_(0.12, 0.2)
                b.add([(x, 0.01, x + bw, bd, z, z + bh, "book")], origin, u, n, ri, b.colour())
                x += bw + (0.0 if rng.random() < 0.8 else u_(0.05, 0.2))


def _heldout_walls(
    b: _Boxes,
    spots: _Spots,
    ri: int,
    ceiling: float,
    sill: float,
    wins: list[tuple[np.ndarray, np.ndarray, float]],
    density: float,
) -> None:
    """Mirrors, wall clocks and radiators under the windows."""
    rng, u_ = b.rng, b.rng.uniform
    for _ in range(int(rng.binomial(3, density * 0.6))):
        if rng.random() < 0.6:  # a mirror
            w, h = u_(0.4, 0.8), u_(0.6, 1.2)
            got = spots.wall(w + 0.04, 0.03)
            if got is None or not spots.decor_ok(got[3]):
                continue
            origin, u, n, _fp = got
            zc = min(u_(1.2, 1.5), ceiling - h / 2 - 0.2)
            rim = (-w / 2 - 0.02, 0, w / 2 + 0.02, 0.02, zc - h / 2 - 0.02, zc + h / 2 + 0.02, "dark")
            b.add([rim], origin, u, n, ri, np.ones(3))
            glass = (-w / 2, 0, w / 2, 0.025, zc - h / 2, zc + h / 2, "mirror")
            b.add([glass], origin, u, n, ri, np.full(3, u_(0.5, 0.9)))
        else:  # a clock
            w = u_(0.25, 0.4)
            got = spots.wall(w, 0.04)
            if got is None or not spots.decor_ok(got[3]):
                continue
            origin, u, n, _fp = got
            zc = u_(1.7, min(2.1, ceiling - 0.3))
            b.add([(-w / 2, 0, w / 2, 0.04, zc - w / 2, zc + w / 2, "frame")], origin, u, n, ri, np.ones(3))
    for a, uu, width in wins:
        if rng.random() > density:
            continue
        nrm = np.array([-uu[1], uu[0]])
        mid = a + uu * width / 2
        for side in (1.0, -1.0):
            probe = mid + nrm * side * 0.4
            if not spots.inner.contains(_footprint(probe[0], probe[1], 1, 0, 0.01, 0.01)):
                continue
            w = min(width * 0.8, u_(0.6, 1.2))
            n = nrm * side
            z1 = min(sill - 0.08, u_(0.55, 0.7))
            if z1 > 0.3:
                b.add(
                    [(-w / 2, 0, w / 2, 0.1, 0.15, z1, "radiator")],
                    mid + n * (spots.half + 0.03),
                    uu,
                    n,
                    ri,
                    np.ones(3),
                )
            break


def _photo_floor(b: _Boxes, spots: _Spots, ri: int, room_type: str, density: float) -> None:
    """A potted plant against a wall and, in some rooms, a rug."""
    rng, u_ = b.rng, b.rng.uniform
    if rng.random() < density * 0.7:
        got = spots.floor(0.45, 0.45, True)
        if got is not None:
            origin, u, n = got
            pot, tall = u_(0.2, 0.35), u_(0.4, 1.1)
            green = np.asarray([u_(0.7, 1.2), u_(0.8, 1.3), u_(0.6, 1.0)])
            b.add([(-0.12, 0.1, 0.12, 0.34, 0.0, pot, "pot")], origin, u, n, ri, np.ones(3))
            b.add([(-0.03, 0.19, 0.03, 0.25, pot, pot + tall * 0.5, "plant")], origin, u, n, ri, green * 0.6)
            for _k in range(3):  # an irregular crown of leaves
                w, z = u_(0.12, 0.24), pot + tall * u_(0.3, 0.75)
                dx, dy = u_(-0.1, 0.1), u_(-0.08, 0.08)
                leaf = (dx - w, 0.22 + dy - w, dx + w, 0.22 + dy + w, z, z + tall * u_(0.2, 0.45), "plant")
                b.add([leaf], origin, u, n, ri, green * u_(0.8, 1.2))
    if room_type in ("bedroom", "corridor", "office", "entrance", "kitchen") and rng.random() < density * 0.6:
        w, d = u_(0.8, 1.8), u_(0.5, 1.2)
        x0, y0, x1, y1 = spots.inner.bounds
        c = np.array([u_(x0, x1), u_(y0, y1)])
        fp = _footprint(c[0], c[1], 1.0, 0.0, w / 2, d / 2)
        if spots.inner.contains(fp) and not fp.intersects(spots.doors):  # rugs may lie under things
            rug = (-w / 2, -d / 2, w / 2, d / 2, 0.0, 0.01, "clothes")
            b.add([rug], c, np.array([1.0, 0.0]), np.array([0.0, 1.0]), ri, b.colour())


def _heldout_floor(b: _Boxes, spots: _Spots, ri: int, room_type: str, density: float) -> None:
    """A floor lamp, stacked cardboard boxes and, in some rooms, a coat rack."""
    rng, u_ = b.rng, b.rng.uniform
    if rng.random() < density * 0.6:
        got = spots.floor(0.4, 0.4, True)
        if got is not None:
            top = u_(1.4, 1.75)
            lamp: list[Part] = [
                (-0.12, 0.08, 0.12, 0.32, 0.0, 0.03, "dark"),
                (-0.015, 0.185, 0.015, 0.215, 0.03, top, "dark"),
                (-0.18, 0.02, 0.18, 0.38, top, top + 0.3, "lampshade"),
            ]
            b.add(lamp, *got, ri, np.ones(3))
    if rng.random() < density * 0.6:
        w = u_(0.35, 0.6)
        got = spots.floor(w, w, True)
        if got is not None:
            z = 0.0
            for _ in range(int(rng.integers(1, 4))):
                h = u_(0.25, 0.45)
                s = w * u_(0.75, 1.0) / 2
                b.add([(-s, w / 2 - s, s, w / 2 + s, z, z + h, "cardboard")], *got, ri, np.full(3, u_(0.85, 1.1)))
                z += h
    if room_type in ("entrance", "corridor", "bedroom") and rng.random() < density * 0.5:
        got = spots.floor(0.4, 0.4, True)
        if got is not None:
            rack: list[Part] = [
                (-0.02, 0.18, 0.02, 0.22, 0.0, 1.75, "dark"),
                (-0.18, 0.1, 0.18, 0.3, 1.2, 1.65, "clothes"),
            ]
            b.add(rack, *got, ri, b.colour())


def _people(b: _Boxes, spots: _Spots, ri: int) -> None:
    """A person standing somewhere free in the room."""
    got = spots.floor(0.55, 0.3, False)
    if got is None:
        return
    rng = b.rng
    shirt, trousers = b.colour(), np.full(3, rng.uniform(0.2, 0.9))
    skin = np.asarray(rng.choice([[1.0, 0.85, 0.75], [0.8, 0.6, 0.45], [0.5, 0.35, 0.25], [0.95, 0.75, 0.6]]))
    for part in _person(rng):
        b.add([part], *got, ri, {"clothes": shirt, "trousers": trousers, "skin": skin}[part[6]])


def _on_tops(b: _Boxes, furniture: np.ndarray, photo: bool, density: float) -> None:
    """Small objects (vases, books or boxes) on free furniture tops: tables, counters, dressers."""
    rng, u_ = b.rng, b.rng.uniform
    for k in range(furniture.shape[0]):
        cx, cy, ux, uy, hx, hy, _z0, z1, m, room_i = furniture[k]
        if not 0.4 <= z1 <= 1.2 or hx * hy < 0.03 or int(m) == M["door_leaf"] or rng.random() > density * 0.5:
            continue
        above = (
            (furniture[:, 6] >= z1 - 1e-3) & (np.abs(furniture[:, 0] - cx) < hx) & (np.abs(furniture[:, 1] - cy) < hy)
        )
        if above.any():
            continue  # something (a TV, a wall cabinet) already stands on it
        u, n = np.array([ux, uy]), np.array([-uy, ux])
        for _ in range(int(rng.integers(1, 4))):
            s = u_(0.04, 0.12)
            if hx - s <= -hx + s or hy - s <= -hy + s:
                break
            px, py = u_(-hx + s, hx - s), u_(-hy + s, hy - s)
            kind = "vase" if rng.random() < 0.4 else "book" if photo else "cardboard"
            o = np.array([cx, cy]) + u * px + n * py
            b.add([(-s, -s, s, s, z1, z1 + u_(0.05, 0.3), kind)], o, u, n, int(room_i), b.colour())


def place_clutter(
    plan: Floorplan,
    rng: np.random.Generator,
    furniture: np.ndarray,
    footprints: list[Polygon],
    ceiling: float,
    sill: float,
    clutter_set: str,
    density: float,
    people_prob: float,
) -> Clutter:
    """Small things on walls, floors and furniture tops, and people, for ``clutter_set``
    ("photo" or "heldout"; see ``RenderConf``). Never in door swing zones; floor items never on
    furniture; ground truth ignores all of it.

    :param furniture: the furniture boxes already placed (objects go on their tops).
    """
    wall_lines = np.array([[*w.a, *w.b, w.thickness] for w in plan.walls], dtype=np.float64)
    doors, windows, wins = _opening_zones(plan)
    b = _Boxes(rng)
    fps: list[Polygon] = []
    taken = unary_union(footprints) if footprints else Polygon()
    photo = clutter_set == "photo"
    for ri, room, poly, half, inner, edges in _room_interiors(plan, wall_lines):
        spots = _Spots(rng, inner, edges, half, doors, windows, taken)
        if photo:
            _photo_walls(b, spots, ri, ceiling, density)
            _photo_floor(b, spots, ri, room.type, density)
        else:
            _heldout_walls(b, spots, ri, ceiling, sill, wins, density)
            _heldout_floor(b, spots, ri, room.type, density)
        if poly.area > 6 and rng.random() < people_prob:
            _people(b, spots, ri)
        taken = spots.taken
        fps += spots.footprints
    _on_tops(b, furniture, photo, density)
    arr = np.asarray(b.rows, dtype=np.float64).reshape(-1, len(BOX_FIELDS))
    return Clutter(arr, np.asarray(b.tints, np.float64).reshape(-1, 3), b.art, fps)
