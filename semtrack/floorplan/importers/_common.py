"""Helpers shared by the importers: error messages, checked JSON access, walls, openings, outlines.

Every importer error reads ``"<kind>: <reason>: <file>: <detail>"``, for example
``"r2v: no walls: plan.txt: the file has no 'wall' rows"``; ``reason_of`` recovers
``"<kind>: <reason>"`` for tallies such as the R2V acceptance script's.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from types import EllipsisType
from typing import TypeVar, overload

import numpy as np
from shapely.geometry import LineString, MultiPolygon, Polygon
from shapely.geometry import Point as ShapelyPoint
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from ...errors import FloorplanError
from ..model import Opening, Point, Wall

#: A 2-D point as the importers pass it around: a pair of numbers or a row of an array.
PointLike = Sequence[float] | np.ndarray
#: A wall segment (end a, end b).
Segment = tuple[Point, Point]
#: The accepted Python types of a JSON field (``JsonFields.check``): a type or a tuple of types.
JsonTypes = type | tuple[type, ...]

_T = TypeVar("_T")
_U = TypeVar("_U")


def importer_error(kind: str, reason: str, path: str | os.PathLike[str], detail: str) -> FloorplanError:
    """A FloorplanError whose message starts with the importer and a short reason category."""
    return FloorplanError(f"{kind}: {reason}: {path}: {detail}")


def reason_of(exc: FloorplanError) -> str:
    """The ``"<kind>: <reason>"`` head of an importer error message."""
    return ":".join(str(exc).split(":")[:2])


def read_text(kind: str, path: str | os.PathLike[str]) -> str:
    """The file's text; a missing or unreadable file is a FloorplanError naming it."""
    file = Path(path)
    try:
        return file.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise importer_error(kind, "cannot read", file, "no such file") from None
    except IsADirectoryError:
        raise importer_error(kind, "cannot read", file, "is a folder, expected a file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise importer_error(kind, "cannot read", file, str(exc)) from None


def read_json(kind: str, path: str | os.PathLike[str]) -> object:
    """The parsed JSON of a file; bad JSON is a FloorplanError with line and column."""
    text = read_text(kind, path)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise importer_error(kind, "invalid JSON", path, f"line {exc.lineno}, column {exc.colno}: {exc.msg}") from None


class JsonFields:
    """Checked access to a parsed JSON document: errors name the file and the field's path.

    ``get`` and ``check`` return the value typed as what they checked it to be: ``dict`` gives
    ``dict[Any, Any]``, ``(int, float)`` gives ``int | float``, no types gives ``object``.
    """

    def __init__(self, kind: str, path: str | os.PathLike[str]) -> None:
        self.kind = kind
        self.path = Path(path)

    def error(self, reason: str, detail: str) -> FloorplanError:
        return importer_error(self.kind, reason, self.path, detail)

    @overload
    def get(self, obj: object, key: str, where: str, types: type[_T], default: _T | EllipsisType = ...) -> _T: ...

    @overload
    def get(
        self, obj: object, key: str, where: str, types: tuple[type[_T], type[_U]], default: _T | _U | EllipsisType = ...
    ) -> _T | _U: ...

    @overload
    def get(self, obj: object, key: str, where: str, types: None = None, default: object = ...) -> object: ...

    def get(self, obj: object, key: str, where: str, types: JsonTypes | None = None, default: object = ...) -> object:
        """``obj[key]``, checked to be of ``types`` (a type or tuple); ``where`` names ``obj``."""
        d = self.check(obj, where, dict)
        if key not in d:
            if default is not ...:
                return default
            raise self.error("missing field", f"{where} has no field '{key}'")
        return self._check(d[key], f"{where}.{key}", types)

    @overload
    def check(self, value: object, where: str, types: type[_T]) -> _T: ...

    @overload
    def check(self, value: object, where: str, types: tuple[type[_T], type[_U]]) -> _T | _U: ...

    @overload
    def check(self, value: object, where: str, types: None = None) -> object: ...

    def check(self, value: object, where: str, types: JsonTypes | None = None) -> object:
        """``value`` itself, checked to be of ``types`` (None: anything)."""
        return self._check(value, where, types)

    def _check(self, value: object, where: str, types: JsonTypes | None) -> object:
        # JSON true/false are Python bools, which are ints: accept them only where asked for.
        is_bool = isinstance(value, bool) and bool not in _tuple(types or ())
        if types is not None and (not isinstance(value, types) or is_bool):
            raise self.error("bad field", f"{where} must be {_type_names(types)}, got {value!r:.80}")
        return value

    def number(self, obj: object, key: str, where: str, default: float | EllipsisType = ...) -> float:
        value = self.get(obj, key, where, (int, float), default)
        if value is not None and not math.isfinite(value):
            raise self.error("bad field", f"{where}.{key} is not finite ({value})")
        return value

    def points(self, value: object, where: str, dims: int = 2) -> np.ndarray:
        """A list of points (each ``dims`` numbers, extra coordinates ignored) as an (N, dims) array."""
        if not isinstance(value, list):
            raise self.error("bad coordinates", f"{where} must be a list of points, got {type(value).__name__}")
        for k, p in enumerate(value):
            if (
                not isinstance(p, list)
                or len(p) < dims
                or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in p[:dims])
            ):
                raise self.error("bad coordinates", f"{where}[{k}] must be a point of {dims} numbers, got {p!r:.80}")
        arr = np.asarray([p[:dims] for p in value], dtype=np.float64).reshape(-1, dims)
        if not np.isfinite(arr).all():
            raise self.error("bad coordinates", f"{where} has a coordinate that is not finite")
        return arr


def _tuple(types: JsonTypes) -> tuple[type, ...]:
    return types if isinstance(types, tuple) else (types,)


def _type_names(types: JsonTypes) -> str:
    names = {
        dict: "an object",
        list: "a list",
        str: "a string",
        int: "a number",
        float: "a number",
        bool: "true or false",
    }
    return " or ".join(dict.fromkeys(names.get(t, t.__name__) for t in _tuple(types)))


class WallSet:
    """Walls collected from polygon edges; an edge equal to an earlier one (either direction,
    endpoints equal after rounding to ``tolerance`` metres) gets the earlier wall's index."""

    def __init__(self, thickness: float, tolerance: float = 1e-6, min_length: float = 1e-6) -> None:
        self.thickness = thickness
        self.tolerance = tolerance
        self.min_length = min_length
        self.segments: list[Segment] = []
        self._index: dict[tuple[tuple[int, int], tuple[int, int]], int] = {}

    def add(self, a: PointLike, b: PointLike) -> int | None:
        """Add segment a-b; return its wall index (None when shorter than ``min_length``)."""
        pa, pb = (float(a[0]), float(a[1])), (float(b[0]), float(b[1]))
        if math.dist(pa, pb) < self.min_length:
            return None
        ka, kb = self._key(pa), self._key(pb)
        key = (ka, kb) if ka <= kb else (kb, ka)
        if key not in self._index:
            self._index[key] = len(self.segments)
            self.segments.append((pa, pb))
        return self._index[key]

    def add_ring(self, ring: Iterable[PointLike]) -> list[int]:
        """Add the edges of a closed ring (points without the closing repeat); return their indices."""
        pts = list(ring)
        indices = [self.add(pts[k], pts[(k + 1) % len(pts)]) for k in range(len(pts))]
        return [i for i in indices if i is not None]

    def walls(self) -> tuple[Wall, ...]:
        return tuple(Wall(a, b, self.thickness) for a, b in self.segments)

    def _key(self, p: Point) -> tuple[int, int]:
        return (round(p[0] / self.tolerance), round(p[1] / self.tolerance))


def place_opening(
    kind: str,
    a: PointLike,
    b: PointLike,
    segments: Sequence[tuple[PointLike, PointLike]],
    candidates: Iterable[int] | None = None,
    max_offset: float = 0.1,
    max_angle_deg: float = 15.0,
    min_width: float = 1e-3,
    is_open: bool = True,
) -> Opening | None:
    """The opening a-b projected onto the wall it overlaps most, clipped to that wall.

    A wall qualifies when it is parallel to a-b within ``max_angle_deg`` and both ends lie within
    ``max_offset`` of its line. Overlaps are compared to 1 mm (lengths in metres or pixels); on a
    tie the nearer wall wins, then the lower index. Returns None when no wall overlaps the
    opening by at least ``min_width``.
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    length = float(np.linalg.norm(b - a))
    if length < min_width:
        return None
    direction = (b - a) / length
    best: tuple[tuple[float, float], int, np.ndarray, np.ndarray, float, float] | None = None
    for i in range(len(segments)) if candidates is None else candidates:
        p, q = np.asarray(segments[i][0], dtype=np.float64), np.asarray(segments[i][1], dtype=np.float64)
        wall_length = float(np.linalg.norm(q - p))
        if wall_length < min_width:
            continue
        u = (q - p) / wall_length
        if abs(float(np.dot(direction, u))) < math.cos(math.radians(max_angle_deg)):
            continue
        normal = np.array([-u[1], u[0]])
        offset = max(abs(float(np.dot(a - p, normal))), abs(float(np.dot(b - p, normal))))
        if offset > max_offset:
            continue
        ta, tb = sorted((float(np.dot(a - p, u)), float(np.dot(b - p, u))))
        lo, hi = max(ta, 0.0), min(tb, wall_length)
        if hi - lo < min_width:
            continue
        key = (round(hi - lo, 3), -round(offset, 3))  # mm ties keep the lower wall index
        if best is None or key > best[0]:
            best = (key, i, p, u, lo, hi)
    if best is None:
        return None
    _, i, p, u, lo, hi = best
    end_a, end_b = p + lo * u, p + hi * u
    return Opening(kind, int(i), (float(end_a[0]), float(end_a[1])), (float(end_b[0]), float(end_b[1])), is_open)


def distance_to_segments(
    a: PointLike, b: PointLike, segments: Sequence[tuple[PointLike, PointLike]], candidates: Iterable[int]
) -> float:
    """The smallest distance (segments' units) from the midpoint of a-b to any candidate segment."""
    mid = ShapelyPoint((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)
    return min((LineString(segments[i]).distance(mid) for i in candidates), default=math.inf)


def ring_points(polygon: Polygon) -> tuple[Point, ...]:
    """The exterior of a polygon as points without the closing repeat (holes are dropped)."""
    coords = list(polygon.exterior.coords)[:-1]
    return tuple((float(x), float(y)) for x, y in coords)


def largest_polygon(geometry: BaseGeometry) -> Polygon | None:
    """The largest polygon of a (Multi)Polygon or collection, None when it has no area."""
    if isinstance(geometry, Polygon):
        parts = [geometry]
    elif isinstance(geometry, MultiPolygon):
        parts = list(geometry.geoms)
    else:
        parts = [g for g in getattr(geometry, "geoms", []) if isinstance(g, Polygon)]
    parts = [p for p in parts if not p.is_empty and p.area > 0]
    return max(parts, key=lambda p: p.area) if parts else None


def footprint(polygons: list[Polygon], gap: float) -> tuple[Point, ...]:
    """The outline of rooms that are separated by walls up to ``gap`` thick: the largest part of
    their union after a morphological closing by ``gap`` / 2 (mitred, so square corners stay square).
    Holes are dropped; returns () when the rooms have no area."""
    if not polygons:
        return ()
    half = gap / 2
    closed = unary_union([p.buffer(half, join_style="mitre") for p in polygons]).buffer(-half, join_style="mitre")
    shape = largest_polygon(closed)
    if shape is None:
        return ()
    shape = Polygon(shape.exterior).simplify(gap / 100)
    return ring_points(shape) if shape.is_valid and shape.area > 0 else ()
