"""Procedural apartments: rectilinear floorplans with typed rooms, doors and windows.

``generate_house(seed)`` draws a room programme (types and target areas), lays it out by
recursive splitting of a rectangle, an L-shape, a corridor plan or a mirror-symmetric plan,
derives every physical wall once from the room boundaries, connects all rooms through doors,
puts one closed entrance door and the windows on exterior walls, and returns a validated
``Floorplan``.

All layout work is done in integer decimetres ("dm" below): shared edges, T-junctions and
mirror images then compare exactly, and metres (floats) appear only when the Floorplan is
built. All randomness comes from one ``numpy.random.default_rng(seed)``, so a seed always gives
the same plan.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from .model import Floorplan, Opening, Room, Wall

Rect = tuple[int, int, int, int]  # (x0, y0, x1, y1) in dm, x0 < x1, y0 < y1
IPoint = tuple[int, int]  # (x, y) in dm

#: Layout units (dm) per metre.
DM_PER_M = 10
MIN_ROOMS, MAX_ROOMS = 2, 8
#: The plan's footprint must lie in this range (m²); targets stay a little inside it so that
#: rounding to decimetres cannot push a plan out.
AREA_LIMITS_M2 = (40.0, 250.0)
_AREA_TARGET_M2 = (43.0, 240.0)
MIN_ROOM_SIDE = 22  # dm, the short side of every room but corridors
MIN_CORRIDOR_SIDE = 12  # dm
MAX_ROOM_ASPECT = 3.0  # long side / short side, corridors exempt
MAX_SERVICE_AREA_M2 = 10.0  # bathrooms, toilets and storage rooms are no bigger
EXTERIOR_THICKNESS = 0.2  # m
INTERIOR_THICKNESS = 0.1  # m
DOOR_WIDTHS = (8, 9)  # dm
ENTRANCE_WIDTH = 9  # dm (8 where the wall or the mirror axis needs it)
DOOR_END_CLEARANCE = 2  # dm of wall kept between a door and its wall's ends (>= 0.15 m)
WINDOW_END_CLEARANCE = 3  # dm between a window and its wall's ends
OPENING_GAP = 3  # dm between two openings on one wall
MIN_WINDOW_WIDTH = 6  # dm
MAX_ATTEMPTS = 500

#: Target room areas (m²) drawn uniformly; the 2.2 m minimum side puts a floor of ~5 m² on all.
_ROOM_AREA_M2 = {
    "living_room": (18.0, 38.0),
    "kitchen": (8.0, 15.0),
    "bedroom": (9.0, 17.0),
    "office": (7.0, 12.0),
    "dining_room": (9.0, 15.0),
    "bathroom": (5.2, 8.0),
    "toilet": (5.2, 6.5),
    "storage": (5.2, 7.0),
    "corridor": (5.0, 8.0),
}
#: Rooms that get one door where the plan allows (leaves of the door tree) and few, small windows.
_SERVICE_ROOMS = frozenset({"bathroom", "toilet", "storage"})
#: Rooms that people walk through; doors to them are preferred when connecting the plan.
_HUB_ROOMS = frozenset({"corridor", "living_room"})
#: Extra rooms beyond the core programme, with their probabilities.
_EXTRA_ROOMS = (
    ("bedroom", 0.45),
    ("office", 0.15),
    ("dining_room", 0.12),
    ("toilet", 0.10),
    ("storage", 0.10),
    ("bathroom", 0.08),
)
_AT_MOST_ONE = frozenset({"toilet", "storage", "dining_room", "office"})
#: (min, max) window count and (min, max) window width in dm, per room type.
_WINDOWS = {
    "living_room": ((1, 3), (12, 20)),
    "kitchen": ((1, 2), (8, 14)),
    "bedroom": ((1, 2), (10, 18)),
    "office": ((1, 2), (8, 16)),
    "dining_room": ((1, 2), (10, 18)),
    "bathroom": ((0, 1), (6, 8)),
    "toilet": ((0, 1), (6, 7)),
    "storage": ((0, 1), (6, 7)),
    "corridor": ((0, 1), (6, 10)),
}
#: Where the front door goes, best first.
_ENTRANCE_PREFERENCE = (
    "corridor",
    "living_room",
    "dining_room",
    "kitchen",
    "office",
    "bedroom",
    "storage",
    "toilet",
    "bathroom",
)


@dataclass
class _Layout:
    """Rooms (dm) with types, the footprint outline and, for symmetric plans, the mirror map.

    Each room is a list of rectangles: one for most rooms, two for an L-shaped room.
    """

    parts: list[list[Rect]]
    types: list[str]
    outline: list[IPoint]
    width: int  # footprint extent along x (dm); the footprint spans [0, width] x [0, height]
    height: int
    mirror: list[int] | None = None  # mirror[i]: index of room i's mirror image about x = width/2


@dataclass(frozen=True)
class _WallPiece:
    """A wall (dm) from a to b (a < b) between rooms[0] and rooms[1] (None: the outside)."""

    a: IPoint
    b: IPoint
    rooms: tuple[int, int | None]

    @property
    def horizontal(self) -> bool:
        return self.a[1] == self.b[1]

    @property
    def length(self) -> int:
        return abs(self.b[0] - self.a[0]) + abs(self.b[1] - self.a[1])

    @property
    def exterior(self) -> bool:
        return self.rooms[1] is None


@dataclass(frozen=True)
class _Hole:
    """An opening on wall ``wall`` from ``lo`` to ``hi`` dm along it, measured from its end a."""

    kind: str
    wall: int
    lo: int
    hi: int
    is_open: bool = True


# ====================================================================== public entry point
def generate_house(seed: int, num_rooms: int | None = None, symmetric: bool = False) -> Floorplan:
    """A procedural apartment of 2-8 typed rooms (40-250 m²), deterministic in ``seed``.

    :param seed: non-negative integer seeding ``numpy.random.default_rng``.
    :param num_rooms: rooms in the plan, corridors included (2..8); drawn from the seed if None.
    :param symmetric: walls, rooms and doors mirror-symmetric about the vertical line through
        the house's centre, windows deliberately not (so only semantics tell a pose from its mirror).
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {seed!r}")
    if num_rooms is not None and (
        isinstance(num_rooms, bool)
        or not isinstance(num_rooms, (int, np.integer))
        or not MIN_ROOMS <= num_rooms <= MAX_ROOMS
    ):
        raise ConfigError(f"num_rooms must be an integer in {MIN_ROOMS}..{MAX_ROOMS} or None, got {num_rooms!r}")
    rng = np.random.default_rng(int(seed))
    n = int(num_rooms) if num_rooms is not None else int(rng.integers(MIN_ROOMS, MAX_ROOMS + 1))
    source = f"generate_house(seed={int(seed)}, num_rooms={num_rooms}, symmetric={bool(symmetric)})"
    # Layouts are drawn until one meets every constraint; a failed draw just moves the stream on,
    # so the result is still a pure function of the seed.
    for _ in range(MAX_ATTEMPTS):
        layout = _draw_layout(rng, n, symmetric)
        if layout is None or not _layout_ok(layout):
            continue
        walls = _extract_walls(layout.parts)
        holes = _place_openings(rng, layout, walls)
        if holes is None:
            continue
        return _to_floorplan(layout, walls, holes, name=f"house-{int(seed)}", source=source)
    raise RuntimeError(f"{source}: no valid layout in {MAX_ATTEMPTS} attempts")  # pragma: no cover


# ====================================================================== room programme
def _programme(rng: np.random.Generator, n: int) -> list[str]:
    """Room types of an n-room apartment: living room first, then kitchen, bathroom, bedrooms..."""
    if n == 2:
        return ["living_room", "bathroom"]  # a studio
    types = ["living_room", "kitchen", "bathroom"]
    if n >= 4:
        types.append("bedroom")
    names = [t for t, _ in _EXTRA_ROOMS]
    probs = np.array([p for _, p in _EXTRA_ROOMS])
    while len(types) < n:
        t = names[int(rng.choice(len(names), p=probs / probs.sum()))]
        if (t in _AT_MOST_ONE and t in types) or (t == "bathroom" and types.count("bathroom") >= 2):
            continue
        types.append(t)
    return types


def _room_areas(
    rng: np.random.Generator, types: list[str], copies: list[int] | None = None, fixed_m2: float = 0.0
) -> list[float]:
    """Target areas (dm²) per room, living spaces rescaled so the plan's total fits the range.

    :param copies: how often each room occurs in the plan (2 for a room and its mirror image).
    :param fixed_m2: area of the plan not in these rooms (a corridor sized by the layout).
    """
    areas = np.array([rng.uniform(*_ROOM_AREA_M2[t]) for t in types])
    mult = np.ones(len(types)) if copies is None else np.asarray(copies, dtype=np.float64)
    flexible = np.array([t not in _SERVICE_ROOMS for t in types])
    lo, hi = _AREA_TARGET_M2[0] - fixed_m2, _AREA_TARGET_M2[1] - fixed_m2
    total = float((areas * mult).sum())
    if total < lo or total > hi:
        target = min(max(total, lo), hi)
        fixed = float((areas * mult)[~flexible].sum())
        areas[flexible] *= (target - fixed) / float((areas * mult)[flexible].sum())
    return [float(a) * DM_PER_M**2 for a in areas]


# ====================================================================== layouts
def _draw_layout(rng: np.random.Generator, n: int, symmetric: bool) -> _Layout | None:
    if symmetric:
        layout = _symmetric_layout(rng, n)
        flips = (False, False, bool(rng.random() < 0.5))  # only a flip in y keeps the x mirror
    else:
        r = rng.random()
        if n >= 4 and r < 0.35:
            layout = _corridor_layout(rng, n)
        elif n >= 3 and r < 0.65:
            layout = _l_layout(rng, n)
        else:
            layout = _rect_layout(rng, n)
        transpose, flip_x, flip_y = (bool(v) for v in rng.random(3) < 0.5)
        flips = (transpose, flip_x, flip_y)
    if layout is None:
        return None
    return _transform(layout, *flips)


def _footprint(
    rng: np.random.Generator, area_dm2: float, aspect_range: tuple[float, float] = (1.0, 1.7)
) -> tuple[int, int]:
    """(width, height) in dm of a rectangle of about ``area_dm2``, width >= height."""
    aspect = rng.uniform(*aspect_range)
    w = max(1, round(math.sqrt(area_dm2 * aspect)))
    return w, max(1, round(area_dm2 / w))


def _rect_layout(rng: np.random.Generator, n: int) -> _Layout | None:
    """A rectangle split recursively into the programme's rooms."""
    types = _programme(rng, n)
    areas = _room_areas(rng, types)
    w, h = _footprint(rng, sum(areas))
    parts = _filled(_split_into_rooms(rng, (0, 0, w, h), [(int(i), areas[i]) for i in rng.permutation(n)], n))
    if parts is None:
        return None
    return _Layout(parts, types, [(0, 0), (w, 0), (w, h), (0, h)], w, h)


def _l_layout(rng: np.random.Generator, n: int) -> _Layout | None:
    """An L: a main rectangle and a narrower wing on top of it, each split into rooms."""
    types = _programme(rng, n)
    areas = _room_areas(rng, types)
    order = [int(i) for i in rng.permutation(n)]
    total = sum(areas)
    # The wing takes the rooms after position j; it should hold 20-45 % of the area.
    cuts = [j for j in range(1, n) if 0.2 <= sum(areas[i] for i in order[j:]) / total <= 0.45]
    if not cuts:
        return None
    j = int(rng.choice(cuts))
    main_area = sum(areas[i] for i in order[:j])
    w, h_main = _footprint(rng, main_area, (1.2, 1.9))
    w_wing = round(w * rng.uniform(0.45, 0.75))
    h_wing = round((total - main_area) / max(w_wing, 1))
    if w - w_wing < 15 or h_main < MIN_ROOM_SIDE or h_wing < MIN_ROOM_SIDE:
        return None
    h = h_main + h_wing
    main = _split_into_rooms(rng, (0, 0, w, h_main), [(i, areas[i]) for i in order[:j]], n)
    wing = _split_into_rooms(rng, (0, h_main, w_wing, h), [(i, areas[i]) for i in order[j:]], n)
    if main is None or wing is None:
        return None
    parts = _filled([m if m is not None else g for m, g in zip(main, wing)])
    if parts is None:
        return None
    outline = [(0, 0), (w, 0), (w, h_main), (w_wing, h_main), (w_wing, h), (0, h)]
    return _Layout(parts, types, outline, w, h)


def _corridor_layout(rng: np.random.Generator, n: int) -> _Layout | None:
    """A corridor with a row of rooms on each side, often with the living room across one end."""
    types = _programme(rng, n - 1)
    areas = _room_areas(rng, types, fixed_m2=10.0)  # leave room for the corridor's own area
    living = types.index("living_room")
    end_block = bool(rng.random() < 0.6)
    side = [i for i in range(len(types)) if not (end_block and i == living)]
    # Balance the two rows: largest rooms first, each into the row with less area so far.
    rows: tuple[list[int], list[int]] = ([], [])
    for i in sorted(side, key=lambda i: -areas[i]):
        rows[0 if sum(areas[k] for k in rows[0]) <= sum(areas[k] for k in rows[1]) else 1].append(i)
    if not rows[0] or not rows[1]:
        return None
    row_area = [sum(areas[k] for k in r) for r in rows]
    corridor_w = int(rng.integers(MIN_CORRIDOR_SIDE, 17))
    length = round(max(row_area) / rng.uniform(28.0, 42.0))
    depth = [max(round(a / length), MIN_ROOM_SIDE) for a in row_area]
    h = depth[0] + corridor_w + depth[1]
    # The end block spans the plan's depth; it grows past its target rather than become a slit.
    x_start = max(round(areas[living] / h), math.ceil(h / (MAX_ROOM_ASPECT - 0.5))) if end_block else 0
    parts: list[list[Rect] | None] = [None] * n
    if end_block:
        parts[living] = [(0, 0, x_start, h)]
    bands = ((0, depth[0]), (depth[0] + corridor_w, h))
    for row, (y0, y1) in zip(rows, bands):
        order = [row[k] for k in rng.permutation(len(row))]
        xs = _row_cuts(x_start, length, [areas[i] for i in order])
        for i, xa, xb in zip(order, xs[:-1], xs[1:]):
            parts[i] = [(xa, y0, xb, y1)]
    parts[n - 1] = [(x_start, depth[0], x_start + length, depth[0] + corridor_w)]
    w = x_start + length
    rooms = _filled(parts)
    if rooms is None:
        return None
    return _Layout(rooms, types + ["corridor"], [(0, 0), (w, 0), (w, h), (0, h)], w, h)


def _symmetric_layout(rng: np.random.Generator, n: int) -> _Layout | None:
    """A central strip (1-2 rooms, spanning the axis) between a left half and its mirror image.

    Odd n: one central room; even n: two stacked central rooms. The left half holds
    (n - central) / 2 rooms and the right half mirrors it, types included.
    """
    central_n = 1 if n % 2 else 2
    k = (n - central_n) // 2
    central = (
        ["living_room"]
        if central_n == 1
        else [["kitchen", "dining_room", "corridor"][int(rng.integers(3))], "living_room"]
    )
    # Each half gets a bedroom, then mostly a bathroom, then one more room: twin-suite flats.
    pool = ["bathroom", "office", "kitchen", "storage", "bedroom", "toilet"]
    extra = [pool[int(i)] for i in rng.choice(len(pool), size=2, replace=False, p=[0.5, 0.15, 0.1, 0.1, 0.1, 0.05])]
    side = (["bedroom"] + extra)[:k]
    areas = _room_areas(rng, central + side, copies=[1] * central_n + [2] * k)
    c_areas, s_areas = areas[:central_n], areas[central_n:]
    total = sum(c_areas) + 2 * sum(s_areas)
    h = _symmetric_height(total / math.sqrt(total * rng.uniform(1.1, 1.7)), central, c_areas, sum(s_areas), k)
    if h is None:
        return None
    strip_w = round(sum(c_areas) / h)
    half_w = round(sum(s_areas) / h) if k else 0
    w = 2 * half_w + strip_w
    if central_n == 1:
        parts = [[(half_w, 0, half_w + strip_w, h)]]
    else:
        # Each stacked room at least its minimum side and a third of the strip's width tall.
        low = [max(_min_side(t), 0 if t == "corridor" else math.ceil(strip_w / MAX_ROOM_ASPECT)) for t in central]
        y_cut = min(max(round(h * c_areas[0] / sum(c_areas)), low[0]), h - low[1])
        parts = [[(half_w, 0, half_w + strip_w, y_cut)], [(half_w, y_cut, half_w + strip_w, h)]]
    left: list[list[Rect]] | None = []
    if k:
        left = _filled(_split_into_rooms(rng, (0, 0, half_w, h), [(int(i), s_areas[i]) for i in rng.permutation(k)], k))
    if left is None:
        return None
    right = [[(w - x1, y0, w - x0, y1) for x0, y0, x1, y1 in room] for room in left]
    mirror = list(range(central_n)) + [central_n + k + i for i in range(k)] + [central_n + i for i in range(k)]
    return _Layout(parts + left + right, central + side + side, [(0, 0), (w, 0), (w, h), (0, h)], w, h, mirror)


def _symmetric_height(
    h_wanted: float, central: list[str], c_areas: list[float], half_area: float, k: int
) -> int | None:
    """The plan's height (dm) nearest h_wanted at which the central rooms and the halves fit.

    Every room of the strip and a single-room half spans the full height or width, so the
    minimum side and the maximum aspect bound the height from both sides; None if they conflict.
    """
    strip = sum(c_areas)
    lo, hi = 0.0, strip / MIN_ROOM_SIDE  # the strip's width >= the minimum side
    if len(central) == 1:  # one room as wide as the strip and as tall as the plan
        lo, hi = max(lo, math.sqrt(strip / MAX_ROOM_ASPECT)), min(hi, math.sqrt(strip * MAX_ROOM_ASPECT))
    else:  # two stacked rooms, each as wide as the strip; the cut between them moves to fit
        lo = max(lo, sum(_min_side(t) for t in central), math.sqrt(2 * strip / MAX_ROOM_ASPECT))
    if k:
        hi = min(hi, half_area / MIN_ROOM_SIDE)
        if k == 1:
            hi = min(hi, math.sqrt(half_area * MAX_ROOM_ASPECT))
    lo, hi = math.ceil(lo + 1), math.floor(hi - 1)  # a decimetre of slack for the rounding
    return None if lo > hi else int(min(max(round(h_wanted), lo), hi))


def _min_side(room_type: str) -> int:
    return MIN_CORRIDOR_SIDE if room_type == "corridor" else MIN_ROOM_SIDE


def _row_cuts(start: int, span: int, weights: list[float]) -> list[int]:
    """Cut positions start..start+span: widths in proportion to weights, none below MIN_ROOM_SIDE.

    Rooms whose share would be too narrow get the minimum; the others share the rest
    in proportion (repeated, as shrinking the others can push one more below the minimum).
    """
    w = np.asarray(weights, dtype=np.float64)
    fixed = np.zeros(len(w), dtype=bool)
    for _ in range(len(w)):
        free = span - MIN_ROOM_SIDE * fixed.sum()
        widths = np.where(fixed, MIN_ROOM_SIDE, free * w / max(w[~fixed].sum(), 1e-9))
        newly = ~fixed & (widths < MIN_ROOM_SIDE)
        if not newly.any():
            break
        fixed |= newly
    cum = np.concatenate([[0.0], np.cumsum(widths)])
    return [start + round(c * span / cum[-1]) for c in cum]


def _split_into_rooms(
    rng: np.random.Generator, rect: Rect, items: list[tuple[int, float]], n: int
) -> list[list[Rect] | None] | None:
    """Give each (room index, target area) of items a part of rect by recursive two-way splits.

    Returns n entries (None for rooms not in items), each room's list of rectangles, or None
    when no split keeps every part at least MIN_ROOM_SIDE wide.
    """
    out: list[list[Rect] | None] = [None] * n
    return out if _split(rng, rect, items, out) else None


def _filled(parts: list[list[Rect] | None] | None) -> list[list[Rect]] | None:
    """The rooms' rectangles when every room has some, else None."""
    if parts is None or any(room is None for room in parts):
        return None
    return [room for room in parts if room is not None]


def _split(rng: np.random.Generator, rect: Rect, items: list[tuple[int, float]], out: list[list[Rect] | None]) -> bool:
    """Fill out[room] for the items in rect (see _split_into_rooms); False if they do not fit."""
    if len(items) == 1:
        out[items[0][0]] = [rect]
        return True
    weights = np.array([a for _, a in items])
    cum = np.cumsum(weights)[:-1] / weights.sum()
    if len(items) == 2 and min(cum[0], 1 - cum[0]) < 0.3 and rng.random() < 0.3 and _carve(rng, rect, items, out):
        return True  # a small room tucked into a corner of a big one, which becomes an L
    # Mostly the most balanced cuts first (compact rooms), sometimes a random order (variety).
    ks = np.argsort(np.abs(cum - 0.5), kind="stable") + 1 if rng.random() < 0.7 else rng.permutation(len(cum)) + 1
    x0, y0, x1, y1 = rect
    for k in (int(k) for k in ks[:3]):
        for vertical in ((x1 - x0 >= y1 - y0), (x1 - x0 < y1 - y0)):  # across the long side first
            span = (x1 - x0) if vertical else (y1 - y0)
            if _split_at(rng, rect, items, out, k, vertical, round(span * float(cum[k - 1]))):
                return True
    # Two rooms too unequal to slice (a bathroom beside a living room): carve a corner instead.
    if len(items) == 2 and _carve(rng, rect, items, out):
        return True
    # Last resort: the thinner part as thin as allowed, if that at most doubles its area.
    k = int(ks[0])
    frac = float(cum[k - 1])
    for vertical in ((x1 - x0 >= y1 - y0), (x1 - x0 < y1 - y0)):
        span = (x1 - x0) if vertical else (y1 - y0)
        cut = min(max(round(span * frac), MIN_ROOM_SIDE), span - MIN_ROOM_SIDE)
        at_most_doubled = min(cut, span - cut) <= 2 * span * min(frac, 1 - frac)
        if at_most_doubled and _split_at(rng, rect, items, out, k, vertical, cut):
            return True
    return False


def _split_at(
    rng: np.random.Generator,
    rect: Rect,
    items: list[tuple[int, float]],
    out: list[list[Rect] | None],
    k: int,
    vertical: bool,
    cut: int,
) -> bool:
    """Cut rect at ``cut`` dm from its low side, items[:k] on the low side, and recurse."""
    x0, y0, x1, y1 = rect
    span = (x1 - x0) if vertical else (y1 - y0)
    if cut < MIN_ROOM_SIDE or span - cut < MIN_ROOM_SIDE:
        return False
    if vertical:
        first, second = (x0, y0, x0 + cut, y1), (x0 + cut, y0, x1, y1)
    else:
        first, second = (x0, y0, x1, y0 + cut), (x0, y0 + cut, x1, y1)
    return _split(rng, first, items[:k], out) and _split(rng, second, items[k:], out)


def _carve(rng: np.random.Generator, rect: Rect, items: list[tuple[int, float]], out: list[list[Rect] | None]) -> bool:
    """Put the smaller of two rooms in a corner of rect; the larger one gets the L around it."""
    (big, _), (small, area) = sorted(items, key=lambda it: -it[1])
    x0, y0, x1, y1 = rect
    w, h = x1 - x0, y1 - y0
    sizes = [(a, round(area / a)) for a in range(MIN_ROOM_SIDE, w - MIN_ROOM_SIDE + 1)]
    sizes = [(a, b) for a, b in sizes if MIN_ROOM_SIDE <= b <= h - MIN_ROOM_SIDE and 0.6 <= a / b <= 1.7]
    if not sizes:
        return False
    a, b = sizes[int(rng.integers(len(sizes)))]
    left, bottom = (bool(v) for v in rng.random(2) < 0.5)
    cx = (x0, x0 + a) if left else (x1 - a, x1)
    cy = (y0, y0 + b) if bottom else (y1 - b, y1)
    beside = (x0 + a, x1) if left else (x0, x1 - a)
    band = (y0 + b, y1) if bottom else (y0, y1 - b)
    out[small] = [(cx[0], cy[0], cx[1], cy[1])]
    out[big] = [(x0, band[0], x1, band[1]), (beside[0], cy[0], beside[1], cy[1])]
    return True


def _transform(layout: _Layout, transpose: bool, flip_x: bool, flip_y: bool) -> _Layout:
    """The layout swapped in x/y and/or mirrored, so wings, corridors and doors face all ways."""
    w, h = (layout.height, layout.width) if transpose else (layout.width, layout.height)

    def tp(p: IPoint) -> IPoint:
        x, y = (p[1], p[0]) if transpose else p
        return (w - x if flip_x else x, h - y if flip_y else y)

    def tr(r: Rect) -> Rect:
        (ax, ay), (bx, by) = tp(r[:2]), tp(r[2:])
        return (min(ax, bx), min(ay, by), max(ax, bx), max(ay, by))

    parts = [[tr(r) for r in room] for room in layout.parts]
    outline = [tp(p) for p in layout.outline]
    if _signed_area(outline) < 0:  # an odd number of reflections reverses the winding
        outline.reverse()
    return _Layout(parts, layout.types, outline, w, h, layout.mirror)


def _signed_area(poly: list[IPoint]) -> float:
    return 0.5 * sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(poly, poly[1:] + poly[:1]))


def _bbox(room: list[Rect]) -> Rect:
    return (min(r[0] for r in room), min(r[1] for r in room), max(r[2] for r in room), max(r[3] for r in room))


def _layout_ok(layout: _Layout) -> bool:
    """Every room wide enough, not too elongated, service rooms small; the footprint's area in range."""
    if any(room is None for room in layout.parts):
        return False
    for room, t in zip(layout.parts, layout.types):
        x0, y0, x1, y1 = _bbox(room)
        short, long_ = sorted((x1 - x0, y1 - y0))
        thinnest = min(min(r[2] - r[0], r[3] - r[1]) for r in room)
        if thinnest < _min_side(t) or (t != "corridor" and long_ > MAX_ROOM_ASPECT * short):
            return False
        if t in _SERVICE_ROOMS and sum((r[2] - r[0]) * (r[3] - r[1]) for r in room) > MAX_SERVICE_AREA_M2 * DM_PER_M**2:
            return False  # a slice of 2.2 m x 6 m is no bathroom
    area_m2 = abs(_signed_area(layout.outline)) / DM_PER_M**2
    return AREA_LIMITS_M2[0] <= area_m2 <= AREA_LIMITS_M2[1]


# ====================================================================== walls
def _extract_walls(parts: list[list[Rect]]) -> list[_WallPiece]:
    """Every physical wall once: room edges on each grid line, cut where the rooms beside change.

    On a line, each elementary interval (between consecutive room-corner coordinates) has at
    most one room on each side; neighbouring intervals with the same pair of rooms are merged.
    A T-junction always changes the pair on one side, so junctions end up as wall endpoints.
    The seam between two rectangles of one L-shaped room has that room on both sides: no wall.
    """
    horizontal: dict[int, list[tuple[int, int, int, int]]] = {}
    vertical: dict[int, list[tuple[int, int, int, int]]] = {}
    for r, (x0, y0, x1, y1) in ((r, rect) for r, room in enumerate(parts) for rect in room):
        horizontal.setdefault(y0, []).append((x0, x1, r, +1))  # room above its bottom edge
        horizontal.setdefault(y1, []).append((x0, x1, r, -1))
        vertical.setdefault(x0, []).append((y0, y1, r, +1))  # room right of its left edge
        vertical.setdefault(x1, []).append((y0, y1, r, -1))
    walls: list[_WallPiece] = []
    for coord in sorted(horizontal):
        walls += [_WallPiece((lo, coord), (hi, coord), rooms) for lo, hi, rooms in _line_pieces(horizontal[coord])]
    for coord in sorted(vertical):
        walls += [_WallPiece((coord, lo), (coord, hi), rooms) for lo, hi, rooms in _line_pieces(vertical[coord])]
    return walls


def _line_pieces(edges: list[tuple[int, int, int, int]]) -> list[tuple[int, int, tuple[int, int | None]]]:
    """Merged (lo, hi, (room, room-or-None)) wall pieces of the room edges on one line."""
    cuts = sorted({e[0] for e in edges} | {e[1] for e in edges})
    pieces: list[tuple[int, int, tuple[int, int | None]]] = []
    for lo, hi in zip(cuts[:-1], cuts[1:]):
        side: dict[int, int | None] = {+1: None, -1: None}
        for a, b, r, s in edges:
            if a <= lo and hi <= b:
                side[s] = r
        if side[+1] == side[-1]:
            continue  # a gap along the line (beside an L's notch) or the seam inside an L-shaped room
        pair = tuple(sorted(r for r in side.values() if r is not None))
        rooms = (pair[0], pair[1] if len(pair) == 2 else None)
        if pieces and pieces[-1][1] == lo and pieces[-1][2] == rooms:
            pieces[-1] = (pieces[-1][0], hi, rooms)
        else:
            pieces.append((lo, hi, rooms))
    return pieces


# ====================================================================== openings
def _place_openings(rng: np.random.Generator, layout: _Layout, walls: list[_WallPiece]) -> list[_Hole] | None:
    """Entrance, interior doors (every room reachable) and windows; None if impossible."""
    mirror_wall = _mirror_walls(layout, walls) if layout.mirror is not None else None
    entrance = _place_entrance(rng, layout, walls, mirror_wall)
    if entrance is None:
        return None
    doors = _place_interior_doors(rng, layout, walls, mirror_wall)
    if doors is None:
        return None
    holes = [entrance] + doors
    windows = _place_windows(rng, layout, walls, holes)
    if mirror_wall is not None:  # a symmetric layout
        unmirrored = _break_window_symmetry(rng, layout, walls, holes, windows, mirror_wall)
        if unmirrored is None:
            return None
        windows = unmirrored
    return holes + windows


def _mirror_walls(layout: _Layout, walls: list[_WallPiece]) -> list[int]:
    """mirror_wall[i]: index of the wall that is wall i mirrored about x = width/2."""
    w = layout.width
    index = {(p.a, p.b): i for i, p in enumerate(walls)}
    out: list[int] = []
    for p in walls:
        if p.horizontal:  # mirroring swaps the ends of a horizontal wall
            key = ((w - p.b[0], p.b[1]), (w - p.a[0], p.a[1]))
        else:
            key = ((w - p.a[0], p.a[1]), (w - p.b[0], p.b[1]))
        out.append(index[key])
    return out


def _mirror_hole(h: _Hole, walls: list[_WallPiece], mirror_wall: list[int]) -> _Hole:
    """The hole mirrored about the axis; offsets along horizontal walls run the other way."""
    p = walls[h.wall]
    lo, hi = (p.length - h.hi, p.length - h.lo) if p.horizontal else (h.lo, h.hi)
    return _Hole(h.kind, mirror_wall[h.wall], lo, hi, h.is_open)


def _self_mirror(i: int, walls: list[_WallPiece], mirror_wall: list[int] | None) -> bool:
    return mirror_wall is not None and mirror_wall[i] == i and walls[i].horizontal


def _centred_width(length: int, widths: Iterable[int]) -> int | None:
    """A width from widths with the parity of length, so a centred opening lies on whole dm."""
    fits = [w for w in widths if (length - w) % 2 == 0 and w + 2 * DOOR_END_CLEARANCE <= length]
    return fits[0] if fits else None


def _place_entrance(
    rng: np.random.Generator, layout: _Layout, walls: list[_WallPiece], mirror_wall: list[int] | None
) -> _Hole | None:
    """The closed front door: on an exterior wall of the best-placed room (hall, living...)."""
    by_room: dict[int, list[int]] = {}
    for i, p in enumerate(walls):
        if p.exterior and (mirror_wall is None or _self_mirror(i, walls, mirror_wall)):
            if p.length >= min(DOOR_WIDTHS) + 2 * DOOR_END_CLEARANCE:
                by_room.setdefault(p.rooms[0], []).append(i)
    if not by_room:
        return None
    room = min(by_room, key=lambda r: (_ENTRANCE_PREFERENCE.index(layout.types[r]), r))
    i = by_room[room][int(rng.integers(len(by_room[room])))]
    length = walls[i].length
    if mirror_wall is not None:  # on the mirror axis, so it is its own mirror image
        width = _centred_width(length, (ENTRANCE_WIDTH, ENTRANCE_WIDTH - 1))
        if width is None:
            return None
        lo = (length - width) // 2
    else:
        width = min(ENTRANCE_WIDTH, length - 2 * DOOR_END_CLEARANCE)
        lo = int(rng.integers(DOOR_END_CLEARANCE, length - width - DOOR_END_CLEARANCE + 1))
    return _Hole("door", i, lo, lo + width, is_open=False)


def _door_on(rng: np.random.Generator, i: int, walls: list[_WallPiece], mirror_wall: list[int] | None) -> _Hole | None:
    """An open interior door on wall i, often near one end as in real flats; None if it won't fit."""
    length = walls[i].length
    if _self_mirror(i, walls, mirror_wall):
        width = _centred_width(length, DOOR_WIDTHS)
        if width is None:
            return None
        lo = (length - width) // 2
        return _Hole("door", i, lo, lo + width)
    width = int(rng.choice(DOOR_WIDTHS))
    free = length - width - 2 * DOOR_END_CLEARANCE
    if free < 0:
        return None
    r = rng.random()
    if r < 0.35:
        lo = DOOR_END_CLEARANCE + int(rng.integers(0, min(free, 3) + 1))
    elif r < 0.7:
        lo = length - width - DOOR_END_CLEARANCE - int(rng.integers(0, min(free, 3) + 1))
    else:
        lo = DOOR_END_CLEARANCE + int(rng.integers(0, free + 1))
    return _Hole("door", i, lo, lo + width)


def _place_interior_doors(
    rng: np.random.Generator, layout: _Layout, walls: list[_WallPiece], mirror_wall: list[int] | None
) -> list[_Hole] | None:
    """Doors on shared walls along a random spanning tree of the rooms, plus a few extra ones.

    Kruskal over shuffled walls: walls between hubs (corridor, living room) first, then walls
    to a hub, then the rest, walls of service rooms (bathroom, toilet, storage) last. So the hall
    opens onto the living room, bedrooms open onto a hub where they can, and service rooms get a
    single door. In symmetric plans each door comes with its mirror image.
    """
    types = layout.types
    parent = list(range(len(types)))

    def find(r: int) -> int:
        while parent[r] != r:
            parent[r] = parent[parent[r]]
            r = parent[r]
        return r

    def rooms(i: int) -> tuple[int, int]:
        a, b = walls[i].rooms
        assert b is not None, "doors go on interior walls, which have a room on each side"
        return a, b

    def priority(i: int) -> tuple[int, int]:
        a, b = rooms(i)
        service = types[a] in _SERVICE_ROOMS or types[b] in _SERVICE_ROOMS
        hubs = (types[a] in _HUB_ROOMS) + (types[b] in _HUB_ROOMS)
        return (3 if service else 2 - hubs, -hubs)  # hall-living first, bedroom-bedroom last

    candidates = [
        i for i, p in enumerate(walls) if not p.exterior and p.length >= min(DOOR_WIDTHS) + 2 * DOOR_END_CLEARANCE
    ]
    order = [candidates[k] for k in rng.permutation(len(candidates))]
    order.sort(key=priority)  # stable: random within each priority class
    doors: list[_Hole] = []
    used: set[int] = set()

    def add(i: int) -> bool:
        door = _door_on(rng, i, walls, mirror_wall)
        if door is None:
            return False
        pair = [door] if mirror_wall is None else [door, _mirror_hole(door, walls, mirror_wall)]
        for d in pair:
            if d.wall not in used:
                used.add(d.wall)
                doors.append(d)
                a, b = rooms(d.wall)
                parent[find(a)] = find(b)
        return True

    for i in order:
        a, b = rooms(i)
        if find(a) != find(b):
            add(i)
    if len({find(r) for r in range(len(types))}) != 1:
        return None
    # A few loops between living spaces make the plan less tree-like, as real flats are.
    extras = [i for i in order if i not in used and priority(i)[0] < 3]
    for i in extras[: int(rng.integers(0, 3))]:
        if i not in used:
            add(i)
    return doors


def _free_offsets(length: int, width: int, taken: list[tuple[int, int]]) -> list[int]:
    """Offsets lo where a window [lo, lo+width] keeps its clearances on a wall of this length."""
    lo_min, lo_max = WINDOW_END_CLEARANCE, length - width - WINDOW_END_CLEARANCE
    return [
        lo
        for lo in range(lo_min, lo_max + 1)
        if all(lo + width + OPENING_GAP <= a or b + OPENING_GAP <= lo for a, b in taken)
    ]


def _window_on_room(
    rng: np.random.Generator,
    room: int,
    layout: _Layout,
    walls: list[_WallPiece],
    taken: dict[int, list[tuple[int, int]]],
    exclude_centred: bool = False,
) -> _Hole | None:
    """One window on a random exterior wall of room, clear of the wall's other openings."""
    options = [i for i, p in enumerate(walls) if p.exterior and p.rooms[0] == room]
    (_, _), (w_min, w_max) = _WINDOWS[layout.types[room]]
    for i in (options[k] for k in rng.permutation(len(options))):
        length = walls[i].length
        width = min(int(rng.integers(w_min, w_max + 1)), length - 2 * WINDOW_END_CLEARANCE)
        if width < MIN_WINDOW_WIDTH:
            continue
        offsets = _free_offsets(length, width, taken.get(i, []))
        if exclude_centred:  # a centred window on an axis wall would be its own mirror image
            offsets = [lo for lo in offsets if 2 * lo + width != length]
        if offsets:
            lo = offsets[int(rng.integers(len(offsets)))]
            taken.setdefault(i, []).append((lo, lo + width))
            return _Hole("window", i, lo, lo + width)
    return None


def _place_windows(
    rng: np.random.Generator, layout: _Layout, walls: list[_WallPiece], holes: list[_Hole]
) -> list[_Hole]:
    """Windows on exterior walls only, per room type; in symmetric plans the right half gets fewer."""
    taken: dict[int, list[tuple[int, int]]] = {}
    for h in holes:
        taken.setdefault(h.wall, []).append((h.lo, h.hi))
    windows: list[_Hole] = []
    for room, t in enumerate(layout.types):
        (c_min, c_max), _ = _WINDOWS[t]
        count = int(rng.integers(c_min, c_max + 1))
        x0, _, x1, _ = _bbox(layout.parts[room])
        if layout.mirror is not None and x0 + x1 > layout.width:
            count = min(count, 1) if rng.random() < 0.5 else 0  # the right half: breaks the mirror tie
        for _ in range(count):
            hole = _window_on_room(rng, room, layout, walls, taken)
            if hole is not None:
                windows.append(hole)
    return windows


def _break_window_symmetry(
    rng: np.random.Generator,
    layout: _Layout,
    walls: list[_WallPiece],
    holes: list[_Hole],
    windows: list[_Hole],
    mirror_wall: list[int],
) -> list[_Hole] | None:
    """Make sure the windows are not mirror-symmetric (the right half's draw could match the left)."""

    def key(hs: Iterable[_Hole]) -> set[tuple[int, int, int]]:
        return {(h.wall, h.lo, h.hi) for h in hs}

    windows = list(windows)
    while key(_mirror_hole(h, walls, mirror_wall) for h in windows) == key(windows):
        right = [k for k, h in enumerate(windows) if _hole_centre2(h, walls)[0] > layout.width]
        if right:
            windows.pop(right[-1])
            continue
        taken: dict[int, list[tuple[int, int]]] = {}
        for h in holes + windows:
            taken.setdefault(h.wall, []).append((h.lo, h.hi))
        left = [r for r, room in enumerate(layout.parts) if _bbox(room)[0] + _bbox(room)[2] <= layout.width]
        added: _Hole | None = None
        for r in left:
            added = _window_on_room(rng, r, layout, walls, taken, exclude_centred=True)
            if added is not None:
                windows.append(added)
                break
        if added is None:
            return None
    return windows


def _hole_centre2(h: _Hole, walls: list[_WallPiece]) -> tuple[int, int]:
    """Twice the centre of a hole (dm), to stay in integers."""
    p = walls[h.wall]
    dx, dy = (1, 0) if p.horizontal else (0, 1)
    mid2 = h.lo + h.hi
    return (2 * p.a[0] + dx * mid2, 2 * p.a[1] + dy * mid2)


# ====================================================================== output
def _to_floorplan(layout: _Layout, walls: list[_WallPiece], holes: list[_Hole], name: str, source: str) -> Floorplan:
    def m(p: IPoint) -> tuple[float, float]:
        # Dividing (not multiplying by 0.1) gives the nearest floats: 2.3, not 2.3000000000000003.
        return (p[0] / DM_PER_M, p[1] / DM_PER_M)

    def along(p: _WallPiece, t: int) -> tuple[float, float]:
        return m((p.a[0] + t, p.a[1]) if p.horizontal else (p.a[0], p.a[1] + t))

    out_walls = tuple(Wall(m(p.a), m(p.b), EXTERIOR_THICKNESS if p.exterior else INTERIOR_THICKNESS) for p in walls)
    openings = tuple(
        Opening(h.kind, h.wall, along(walls[h.wall], h.lo), along(walls[h.wall], h.hi), h.is_open) for h in holes
    )
    counts: dict[str, int] = {}
    rooms: list[Room] = []
    for room, t in zip(layout.parts, layout.types):
        counts[t] = counts.get(t, 0) + 1
        rooms.append(Room(tuple(m(p) for p in _room_polygon(room)), t, f"{t}-{counts[t]}"))
    return Floorplan(out_walls, openings, tuple(rooms), tuple(m(p) for p in layout.outline), name, source)


def _room_polygon(room: list[Rect]) -> list[IPoint]:
    """The room's outline (dm), counter-clockwise, starting at its lowest-leftmost corner."""
    if len(room) == 1:
        x0, y0, x1, y1 = room[0]
        return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    from shapely.geometry import box
    from shapely.geometry.polygon import orient
    from shapely.ops import unary_union

    # simplify(0) drops the collinear vertex the seam between the rectangles leaves behind.
    shape = orient(unary_union([box(*r) for r in room]).simplify(0), 1.0)
    pts = [(round(x), round(y)) for x, y in shape.exterior.coords[:-1]]
    start = pts.index(min(pts, key=lambda p: (p[1], p[0])))
    return pts[start:] + pts[:start]


def generate_grid_house(seed: int = 0, size_m: float = 20.0, rooms_per_side: int = 4) -> Floorplan:
    """A size_m x size_m home of rooms_per_side^2 square rooms: an open door at a random place in
    every interior wall (every room reachable), windows on most outer room sides, random room
    types. The plan the speed targets name (20 m x 20 m), and a stress test of look-alike rooms
    for tracking."""
    from ..semantics import ROOM_TYPES

    rng = np.random.default_rng(seed)
    n, s = rooms_per_side, size_m / rooms_per_side
    kinds = [t for t in ROOM_TYPES if t not in ("other", "balcony", "entrance")]
    walls: list[Wall] = []
    openings: list[Opening] = []
    rooms: list[Room] = []
    corners = [(0.0, 0.0), (size_m, 0.0), (size_m, size_m), (0.0, size_m)]
    for a, b in zip(corners, corners[1:] + corners[:1]):
        walls.append(Wall(a, b, EXTERIOR_THICKNESS))
        pa, pb = np.asarray(a), np.asarray(b)
        u = (pb - pa) / size_m
        for r in range(n):
            if rng.random() < 0.75:
                t0, width = r * s + rng.uniform(0.5, s - 2.2), rng.uniform(0.6, 1.6)
                openings.append(Opening("window", len(walls) - 1, tuple(pa + u * t0), tuple(pa + u * (t0 + width))))
    for k in range(1, n):
        for r in range(n):
            walls.append(Wall((k * s, r * s), (k * s, (r + 1) * s), INTERIOR_THICKNESS))
            y0 = r * s + rng.uniform(0.3, s - 1.2)
            openings.append(Opening("door", len(walls) - 1, (k * s, y0), (k * s, y0 + 0.9)))
            walls.append(Wall((r * s, k * s), ((r + 1) * s, k * s), INTERIOR_THICKNESS))
            x0 = r * s + rng.uniform(0.3, s - 1.2)
            openings.append(Opening("door", len(walls) - 1, (x0, k * s), (x0 + 0.9, k * s)))
    for i in range(n):
        for j in range(n):
            x0, y0 = j * s, i * s
            rooms.append(
                Room(((x0, y0), (x0 + s, y0), (x0 + s, y0 + s), (x0, y0 + s)), kinds[int(rng.integers(len(kinds)))])
            )
    return Floorplan(
        tuple(walls),
        tuple(openings),
        tuple(rooms),
        outline=tuple(corners),
        name=f"grid{n}x{n}-{size_m:g}m-{seed}",
        source=f"generate_grid_house(seed={seed}, size_m={size_m}, rooms_per_side={n})",
    )
