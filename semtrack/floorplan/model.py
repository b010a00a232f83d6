"""The floorplan model: walls with thickness, windows and doors on walls, typed rooms, outline.

All coordinates are metres in the world frame (x right, y up). A ``Floorplan`` is validated
when it is built (``Floorplan.validate`` is called by ``__post_init__``): a bad element fails
with a ``FloorplanError`` that names the element and the field.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..errors import FloorplanError
from ..semantics import ROOM_TYPES

if TYPE_CHECKING:
    from shapely.geometry.base import BaseGeometry

Point = tuple[float, float]

#: How far (metres) an opening's end may lie from its wall's centreline, beyond half the thickness.
ON_WALL_TOLERANCE = 0.02
#: How far (metres) a room polygon may reach beyond the walls' extent (their bounding box, padded by
#: half the thickest wall): annotations draw rooms to wall faces, never metres outside.
ROOM_OUTSIDE_TOLERANCE_M = 1.0
#: Limit on a plan's extent (metres along x or y), documented in the README: every command reads
#: and writes plans within it. ``Floorplan(max_extent_m=...)`` lets an importer build a larger plan
#: in memory, which ``save_floorplan`` then refuses.
DEFAULT_MAX_EXTENT_M = 500.0
#: Limits on a plan's size (README, "The floorplan format"): a plan beyond them is refused before
#: any command spends minutes on it.
MAX_WALLS = 20_000
MAX_OPENINGS = 20_000
MAX_ROOMS = 5_000
#: Points of one polygon (a room or the outline).
MAX_POLYGON_POINTS = 10_000
#: Characters of the plan's and a room's name, and of the plan's ``source``.
MAX_NAME_CHARS = 256
MAX_SOURCE_CHARS = 4096
#: Largest magnitude of a coordinate or thickness (metres) before the extent check.
MAX_COORDINATE = 1e9


@dataclass(frozen=True)
class Wall:
    """A straight wall: centreline from ``a`` to ``b`` (metres) and its ``thickness`` (metres)."""

    a: Point
    b: Point
    thickness: float = 0.1

    @property
    def length(self) -> float:
        return math.dist(self.a, self.b)


@dataclass(frozen=True)
class Opening:
    """A window or door lying on wall ``wall`` (its index), spanning ``a``..``b`` on the centreline.

    Doors may be open (rays pass through, labelled DOOR) or closed (rays stop, DOOR).
    Windows always stop rays.
    """

    kind: str  # "window" | "door"
    wall: int
    a: Point
    b: Point
    is_open: bool = True

    @property
    def width(self) -> float:
        return math.dist(self.a, self.b)


@dataclass(frozen=True)
class Room:
    """A room: simple polygon (metres, any orientation, not closed) and its type from ROOM_TYPES."""

    polygon: tuple[Point, ...]
    type: str
    name: str = ""


@dataclass(frozen=True)
class Floorplan:
    """One floor of a home. ``outline`` is the home's footprint polygon (metres)."""

    walls: tuple[Wall, ...]
    openings: tuple[Opening, ...] = ()
    rooms: tuple[Room, ...] = ()
    outline: tuple[Point, ...] = ()
    name: str = ""
    source: str = ""
    max_extent_m: float = field(default=DEFAULT_MAX_EXTENT_M, compare=False)

    def __post_init__(self) -> None:
        # Normalise containers to tuples so the plan is hashable and immutable.
        object.__setattr__(self, "walls", tuple(self.walls))
        object.__setattr__(self, "openings", tuple(self.openings))
        object.__setattr__(self, "rooms", tuple(self.rooms))
        object.__setattr__(self, "outline", tuple(tuple(p) for p in self.outline))
        self.validate()

    # ------------------------------------------------------------------ queries
    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) over walls, rooms and outline, metres."""
        pts = [p for w in self.walls for p in (w.a, w.b)]
        pts += [p for r in self.rooms for p in r.polygon] + list(self.outline)
        arr = np.asarray(pts, dtype=np.float64)
        pad = max((w.thickness for w in self.walls), default=0.0) / 2
        return (arr[:, 0].min() - pad, arr[:, 1].min() - pad, arr[:, 0].max() + pad, arr[:, 1].max() + pad)

    @property
    def doors(self) -> tuple[Opening, ...]:
        return tuple(o for o in self.openings if o.kind == "door")

    @property
    def windows(self) -> tuple[Opening, ...]:
        return tuple(o for o in self.openings if o.kind == "window")

    def outline_polygon(self) -> BaseGeometry:
        """The outline as a shapely Polygon (the union of rooms when no outline is given)."""
        from shapely.geometry import Polygon
        from shapely.ops import unary_union

        if self.outline:
            return Polygon(self.outline)
        return unary_union([Polygon(r.polygon) for r in self.rooms])

    def content_hash(self) -> str:
        """A stable hash of the plan's geometry and labels (keys caches such as the ray bank)."""
        from .io import floorplan_to_dict

        d = floorplan_to_dict(self)
        d.pop("name", None)
        d.pop("source", None)
        blob = json.dumps(d, sort_keys=True, separators=(",", ":")).encode()
        return hashlib.sha256(blob).hexdigest()[:16]

    # --------------------------------------------------------------- validation
    def _check_rooms_in_building(self) -> None:
        """Rooms must lie within the walls' extent (``ROOM_OUTSIDE_TOLERANCE_M``) and no two may
        have the same polygon. Rooms may overlap otherwise (open-plan annotations do): a point in
        several rooms is in each, and the room-type mask of the localizer allows every such type."""
        pts = np.asarray([p for w in self.walls for p in (w.a, w.b)], dtype=np.float64)
        pad = max(w.thickness for w in self.walls) / 2 + ROOM_OUTSIDE_TOLERANCE_M
        lo, hi = pts.min(axis=0) - pad, pts.max(axis=0) + pad
        seen: dict[tuple, int] = {}
        for i, r in enumerate(self.rooms):
            poly = np.asarray(r.polygon, dtype=np.float64)
            if (poly < lo).any() or (poly > hi).any():
                far = poly[((poly < lo) | (poly > hi)).any(axis=1)][0]
                raise FloorplanError(
                    f"rooms[{i}].polygon: vertex {tuple(round(float(v), 3) for v in far)} lies outside the walls' "
                    f"extent ({lo[0]:.2f}, {lo[1]:.2f}) - ({hi[0]:.2f}, {hi[1]:.2f}) m "
                    "(a room must be inside the building)"
                )
            key = tuple(sorted({(round(float(x), 6), round(float(y), 6)) for x, y in poly}))
            if key in seen:
                raise FloorplanError(f"rooms[{i}].polygon: the same polygon as rooms[{seen[key]}] (a room twice)")
            seen[key] = i

    def validate(self) -> None:
        """Raise FloorplanError naming the element and field of the first problem found."""
        if not self.walls:
            raise FloorplanError("floorplan has no walls (empty plan)")
        for what, items, limit in (
            ("walls", self.walls, MAX_WALLS),
            ("openings", self.openings, MAX_OPENINGS),
            ("rooms", self.rooms, MAX_ROOMS),
        ):
            if len(items) > limit:
                raise FloorplanError(f"{what}: {len(items)} elements exceed the limit of {limit}")
        _check_text(self.name, "name", MAX_NAME_CHARS)
        _check_text(self.source, "source", MAX_SOURCE_CHARS)
        for i, w in enumerate(self.walls):
            _check_point(w.a, f"walls[{i}].a")
            _check_point(w.b, f"walls[{i}].b")
            _check_number(w.thickness, f"walls[{i}].thickness", minimum=0.0)
            if w.length < 1e-6:
                raise FloorplanError(f"walls[{i}]: zero length (a == b == {tuple(w.a)})")
        for i, o in enumerate(self.openings):
            where = f"openings[{i}]"
            if o.kind not in ("window", "door"):
                raise FloorplanError(f"{where}.kind: expected 'window' or 'door', got {o.kind!r}")
            if (
                isinstance(o.wall, bool)
                or not isinstance(o.wall, (int, np.integer))
                or not 0 <= o.wall < len(self.walls)
            ):
                raise FloorplanError(f"{where}.wall: no wall with index {o.wall!r} ({len(self.walls)} walls)")
            _check_point(o.a, f"{where}.a")
            _check_point(o.b, f"{where}.b")
            if o.width < 1e-6:
                raise FloorplanError(f"{where}: zero width (a == b)")
            wall = self.walls[o.wall]
            tol = wall.thickness / 2 + ON_WALL_TOLERANCE
            for end in ("a", "b"):
                d, t = _point_segment(getattr(o, end), wall.a, wall.b)
                if d > tol or t < -1e-6 or t > 1 + 1e-6:
                    raise FloorplanError(
                        f"{where}.{end}: {o.kind} end {tuple(getattr(o, end))} is not on walls[{o.wall}] "
                        f"(distance {d:.3f} m from its centreline, tolerance {tol:.3f} m)"
                    )
        for i, r in enumerate(self.rooms):
            _check_polygon(r.polygon, f"rooms[{i}].polygon")
            _check_text(r.name, f"rooms[{i}].name", MAX_NAME_CHARS)
            if not isinstance(r.type, str) or r.type not in ROOM_TYPES:
                raise FloorplanError(f"rooms[{i}].type: unknown room type {r.type!r}; known: {', '.join(ROOM_TYPES)}")
        if self.outline:
            _check_polygon(self.outline, "outline")
        self._check_rooms_in_building()
        xmin, ymin, xmax, ymax = self.bounds
        extent = max(xmax - xmin, ymax - ymin)
        if extent > self.max_extent_m:
            raise FloorplanError(
                f"floorplan extent {extent:.1f} m exceeds the limit of {self.max_extent_m:.1f} m "
                "(wrong units or --scale?)"
            )


def _check_text(v: object, where: str, limit: int) -> None:
    if not isinstance(v, str):
        raise FloorplanError(f"{where}: expected a string, got {type(v).__name__}")
    if len(v) > limit:
        raise FloorplanError(f"{where}: {len(v)} characters exceed the limit of {limit}")


def _check_number(v: object, where: str, minimum: float | None = None) -> None:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
        raise FloorplanError(f"{where}: expected a number, got {_short(v)}")
    if isinstance(v, (int, np.integer)) and abs(int(v)) > MAX_COORDINATE:  # also ints no float holds
        raise FloorplanError(f"{where}: {_short(v)} exceeds the limit of {MAX_COORDINATE:g}")
    if not math.isfinite(v):
        raise FloorplanError(f"{where}: not finite ({v})")
    if abs(v) > MAX_COORDINATE:
        raise FloorplanError(f"{where}: {v!r} exceeds the limit of {MAX_COORDINATE:g}")
    if minimum is not None and v < minimum:
        raise FloorplanError(f"{where}: must be >= {minimum}, got {v}")


def _check_point(p: object, where: str) -> None:
    if not isinstance(p, (tuple, list, np.ndarray)) or len(p) != 2:
        raise FloorplanError(f"{where}: expected a point [x, y], got {_short(p)}")
    _check_number(p[0], f"{where}[0] (x)")
    _check_number(p[1], f"{where}[1] (y)")


def _check_polygon(poly: Sequence[object], where: str) -> None:
    from shapely.geometry import Polygon
    from shapely.validation import explain_validity

    if len(poly) < 3:
        raise FloorplanError(f"{where}: a polygon needs at least 3 points, got {len(poly)}")
    if len(poly) > MAX_POLYGON_POINTS:
        raise FloorplanError(f"{where}: {len(poly)} points exceed the limit of {MAX_POLYGON_POINTS}")
    for k, p in enumerate(poly):
        _check_point(p, f"{where}[{k}]")
    shape = Polygon(poly)
    if not shape.is_valid:
        raise FloorplanError(f"{where}: invalid polygon ({explain_validity(shape)})")
    if shape.area < 1e-6:
        raise FloorplanError(f"{where}: zero area")


def _short(v: object, limit: int = 60) -> str:
    """``repr(v)`` cut to ``limit`` characters (an error message never carries a huge value)."""
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) > 10**limit:
        return f"an integer of about {int(v.bit_length() * 0.30103) + 1} digits"
    text = repr(v)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _point_segment(p: Sequence[float], a: Sequence[float], b: Sequence[float]) -> tuple[float, float]:
    """Distance of p from segment ab and the parameter t of its projection on the line ab."""
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    L2 = dx * dx + dy * dy
    t = ((p[0] - ax) * dx + (p[1] - ay) * dy) / L2
    tc = min(1.0, max(0.0, t))
    return math.hypot(p[0] - ax - tc * dx, p[1] - ay - tc * dy), t
