"""Import a GeoJSON floor map in WGS84 lon/lat (Indoor Location Competition 2.0 style).

The FeatureCollection holds the floor outline (a feature whose ``properties.type`` or
``properties.category`` is ``"floor"``) and shop polygons (``properties.name``). Lon/lat become
metres in one of two ways:

* a ``floor_info.json`` beside the file (``{"map_info": {"height": H, "width": W}}``, metres):
  the floor outline's lon/lat bounding box maps onto [0, W] x [0, H], x right (east), y up
  (north); this is the frame of the competition's waypoints;
* otherwise a local equirectangular projection about the centroid of the features' bounding box.

Walls are the edges of the floor outline and of every shop (shared edges once); shops become
rooms of type "other" named by the shop. Walkers enter shops, so a shop is not a closed box: its
longest edge that faces the floor's open space (an edge no other shop and no floor outline shares,
at least ``SHOP_DOOR_MIN_EDGE_M`` long) gets an open door in its middle, ``SHOP_DOOR_M`` wide
(less on short edges, keeping ``SHOP_DOOR_MARGIN_M`` of wall at either end); walls between two
shops and the floor's outer walls stay solid. A floor of one polygon is the plan's outline; a
floor of several (the ILC site1 F1 floor is two buildings) has no single outline: each part
becomes a room of type "corridor" (named "<floor name> part k"), whose union is the plan's inside.
"""

from __future__ import annotations

import logging
import math
import os
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from shapely.geometry import MultiPolygon, Polygon

from ...errors import FloorplanError
from ..model import Floorplan, Opening, Room
from ._common import JsonFields, WallSet, largest_polygon, read_json, ring_points

logger = logging.getLogger(__name__)

#: Wall thickness (metres) given to every shop and outline edge.
WALL_THICKNESS_M = 0.1
#: Ring clean-up: edges shorter than this (metres) are merged away ...
MIN_EDGE_M = 0.05
#: ... and a vertex closer than this (metres) to the line through its neighbours is dropped.
COLLINEAR_TOLERANCE_M = 0.01
#: A shop front (an edge facing open floor) this long or longer gets a door ...
SHOP_DOOR_MIN_EDGE_M = 1.0
#: ... this wide ...
SHOP_DOOR_M = 2.0
#: ... leaving at least this much wall at either end of the edge.
SHOP_DOOR_MARGIN_M = 0.25
#: A mall is much larger than a home.
MAX_EXTENT_M = 1000.0
#: WGS84 semi-major axis (metres). With it the ILC site1 F1 outline's lon/lat box is
#: 239.8 x 176.4 m, the size its floor_info.json gives.
EARTH_RADIUS_M = 6378137.0

_KIND = "geojson"


def import_geojson(
    path: str | os.PathLike[str],
    scale: float | None = None,
    floor_info: str | os.PathLike[str] | None = None,
    shop_doors: bool = True,
) -> Floorplan:
    """Import a GeoJSON FeatureCollection of floor and shop polygons in lon/lat.

    :param path: the ``.json``/``.geojson`` file.
    :param scale: a factor on the resulting metres (None = 1), for maps whose size is known
        better than their georeferencing.
    :param floor_info: the ``floor_info.json`` that fixes the frame (the floor outline's lon/lat
        box onto [0, width] x [0, height] metres, the ILC waypoints' frame); default: the one
        beside ``path`` if there is one, else a local projection.
    :param shop_doors: open doors in the shop fronts (see the module docstring).
    :return: the validated plan (``max_extent_m`` = 1000).
    :raises FloorplanError: "geojson: <reason>: <file>: <detail>".
    """
    path = Path(path)
    doc = JsonFields(_KIND, path)
    factor = 1.0 if scale is None else _check_scale(doc, scale)
    floors, shops, floor_names = _read_features(doc, read_json(_KIND, path))
    if not floors and not shops:
        raise doc.error("no polygons", "the collection has no Polygon or MultiPolygon feature")
    info = Path(floor_info) if floor_info is not None else path.with_name("floor_info.json")
    if floor_info is not None and not info.is_file():
        raise doc.error("no floor info", f"--floor-info {info} is not a file")
    lonlat_to_xy = _projection(doc, info if info.is_file() else None, floors or [ring for _, ring in shops])

    def to_m(ring_lonlat: np.ndarray) -> list[tuple[float, float]]:
        return clean_ring(lonlat_to_xy(ring_lonlat) * factor)

    walls = WallSet(WALL_THICKNESS_M, tolerance=1e-3)
    floor_polygons: list[Polygon] = []
    floor_edges: set[int] = set()
    for ring in floors:
        points = to_m(ring)
        if len(points) >= 3:
            floor_edges.update(walls.add_ring(points))
            floor_polygons.append(Polygon(points))
    rooms: list[Room] = []
    shop_edges: Counter[int] = Counter()
    shop_rings: list[list[int]] = []
    for name, ring in shops:
        points = to_m(ring)
        if len(points) < 3:
            logger.info("%s: shop %r collapses to fewer than 3 points; skipped", path, name)
            continue
        ring_walls = walls.add_ring(points)
        shop_edges.update(set(ring_walls))
        shop_rings.append(ring_walls)
        room = _room_polygon(points)
        if room is None:
            logger.info("%s: shop %r is not a simple polygon; kept as walls only", path, name)
        else:
            rooms.append(Room(ring_points(room), "other", name))
    parts = list(_valid_parts(floor_polygons).geoms)
    outline = largest_polygon(_valid_parts(floor_polygons)) if len(parts) == 1 else None
    if len(parts) > 1:
        floor_name = floor_names[0] if floor_names else "floor"
        parts.sort(key=lambda p: (p.bounds[0], p.bounds[1]))
        rooms[:0] = [
            Room(ring_points(Polygon(p.exterior)), "corridor", f"{floor_name} part {k + 1}")
            for k, p in enumerate(parts)
        ]
    fronts = _shop_fronts(walls, shop_rings, shop_edges, floor_edges) if shop_doors else []
    openings = tuple(d for d in (_shop_door(i, walls.segments[i]) for i in fronts) if d is not None)
    try:
        return Floorplan(
            walls.walls(),
            openings,
            tuple(rooms),
            ring_points(outline) if outline else (),
            name=path.stem,
            source=f"geojson:{path}",
            max_extent_m=MAX_EXTENT_M,
        )
    except FloorplanError as exc:
        raise doc.error("invalid plan", str(exc)) from None


def _shop_fronts(
    walls: WallSet, shop_rings: list[list[int]], shop_edges: Counter[int], floor_edges: set[int]
) -> list[int]:
    """Per shop, the longest of its edges that faces open floor (no other shop, no floor outline
    shares it): the wall its one door goes in."""
    out: set[int] = set()
    for ring in shop_rings:
        fronts = [i for i in ring if shop_edges[i] == 1 and i not in floor_edges]
        if fronts:
            out.add(max(fronts, key=lambda i: math.dist(*walls.segments[i])))
    return sorted(out)


def _shop_door(wall: int, segment: tuple[tuple[float, float], tuple[float, float]]) -> Opening | None:
    """An open door centred on a shop front, or None when the edge is too short."""
    (ax, ay), (bx, by) = segment
    length = math.hypot(bx - ax, by - ay)
    if length < SHOP_DOOR_MIN_EDGE_M:
        return None
    width = min(SHOP_DOOR_M, length - 2 * SHOP_DOOR_MARGIN_M)
    if width <= 0:
        return None
    f0, f1 = 0.5 - width / (2 * length), 0.5 + width / (2 * length)
    a = (ax + f0 * (bx - ax), ay + f0 * (by - ay))
    b = (ax + f1 * (bx - ax), ay + f1 * (by - ay))
    return Opening("door", wall, a, b, True)


def clean_ring(points: np.ndarray) -> list[tuple[float, float]]:
    """A closed ring (metres, closing repeat optional) without edges shorter than MIN_EDGE_M and
    without vertices collinear with their neighbours (within COLLINEAR_TOLERANCE_M)."""
    pts = [(float(x), float(y)) for x, y in points]
    if len(pts) > 1 and math.dist(pts[0], pts[-1]) < MIN_EDGE_M:
        pts = pts[:-1]
    kept: list[tuple[float, float]] = []
    for p in pts:
        if not kept or math.dist(p, kept[-1]) >= MIN_EDGE_M:
            kept.append(p)
    changed = True
    while changed and len(kept) >= 3:
        changed = False
        for k in range(len(kept)):
            prev, cur, nxt = kept[k - 1], kept[k], kept[(k + 1) % len(kept)]
            if _line_distance(cur, prev, nxt) < COLLINEAR_TOLERANCE_M or math.dist(cur, nxt) < MIN_EDGE_M:
                del kept[k]
                changed = True
                break
    return kept


def _read_features(doc: JsonFields, data: object) -> tuple[list[np.ndarray], list[tuple[str, np.ndarray]], list[str]]:
    """Floor rings, (name, ring) shops, each ring an (N, 2) lon/lat array (outer rings only), and
    the floors' names."""
    top = doc.check(data, "the file", dict)
    if doc.get(top, "type", "the file", str) != "FeatureCollection":
        raise doc.error("not a FeatureCollection", f"'type' is {top['type']!r}")
    features = doc.get(top, "features", "the file", list)
    floors: list[np.ndarray] = []
    shops: list[tuple[str, np.ndarray]] = []
    floor_names: list[str] = []
    for i, feature in enumerate(features):
        where = f"features[{i}]"
        geometry = doc.get(feature, "geometry", where, (dict, type(None)))
        if geometry is None:
            continue
        props = doc.get(feature, "properties", where, (dict, type(None)), default=None) or {}
        kind = doc.get(geometry, "type", f"{where}.geometry", str)
        coords = doc.get(geometry, "coordinates", f"{where}.geometry", list)
        if kind == "Polygon":
            polygons = [coords]
        elif kind == "MultiPolygon":
            polygons = coords
        else:
            logger.debug("%s: %s is a %s; skipped", doc.path, where, kind)
            continue
        rings: list[np.ndarray] = []
        for k, polygon in enumerate(polygons):
            if not isinstance(polygon, list) or not polygon:
                raise doc.error("bad coordinates", f"{where}.geometry polygon {k} has no rings")
            rings.append(_lonlat(doc, polygon[0], f"{where}.geometry.coordinates[{k}][0]"))
        if "floor" in (props.get("type"), props.get("category")):
            floors.extend(rings)
            floor_names.append(str(props.get("name") or ""))
        else:
            name = str(props.get("name") or props.get("display") or "")
            shops.extend((name, ring) for ring in rings)
    return floors, shops, [n for n in floor_names if n]


def _lonlat(doc: JsonFields, ring: object, where: str) -> np.ndarray:
    arr = doc.points(ring, where)
    if (np.abs(arr[:, 0]) > 180).any() or (np.abs(arr[:, 1]) > 90).any():
        raise doc.error("bad coordinates", f"{where} is not lon/lat in degrees (|lon| <= 180, |lat| <= 90)")
    return arr


def _projection(
    doc: JsonFields, info: Path | None, frame_rings: list[np.ndarray]
) -> Callable[[np.ndarray], np.ndarray]:
    """lon/lat (N, 2) -> metres (N, 2): the floor_info box when given, else equirectangular."""
    allpts = np.concatenate(frame_rings)
    lon0, lat0 = allpts.min(axis=0)
    lon1, lat1 = allpts.max(axis=0)
    if info is not None:
        width, height = _floor_size(info)
        if lon1 - lon0 <= 0 or lat1 - lat0 <= 0:
            raise doc.error("bad coordinates", "the floor outline's lon/lat box has no area")
        return lambda p: np.column_stack(
            ((p[:, 0] - lon0) / (lon1 - lon0) * width, (p[:, 1] - lat0) / (lat1 - lat0) * height)
        )
    lon_c, lat_c = (lon0 + lon1) / 2, (lat0 + lat1) / 2
    k = math.pi / 180 * EARTH_RADIUS_M
    return lambda p: np.column_stack(((p[:, 0] - lon_c) * k * math.cos(math.radians(lat_c)), (p[:, 1] - lat_c) * k))


def _floor_size(info: Path) -> tuple[float, float]:
    doc = JsonFields(_KIND, info)
    map_info = doc.get(read_json(_KIND, info), "map_info", "the file", dict)
    width = doc.number(map_info, "width", "map_info")
    height = doc.number(map_info, "height", "map_info")
    if width <= 0 or height <= 0:
        raise doc.error("bad field", f"map_info width and height must be positive, got {width} x {height}")
    return float(width), float(height)


def _room_polygon(points: list[tuple[float, float]]) -> Polygon | None:
    shape = Polygon(points)
    if not shape.is_valid:
        shape = largest_polygon(shape.buffer(0))
    if shape is None or shape.area < 1e-6:
        return None
    return Polygon(shape.exterior)


def _valid_parts(polygons: list[Polygon]) -> MultiPolygon:
    parts = [p if p.is_valid else largest_polygon(p.buffer(0)) for p in polygons]
    return MultiPolygon([p for p in parts if p is not None and p.area > 0])


def _line_distance(p: Sequence[float], a: Sequence[float], b: Sequence[float]) -> float:
    """Distance from p to the line through a and b (to a when a == b)."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    length = math.hypot(dx, dy)
    if length == 0:
        return math.dist(p, a)
    return abs(dx * (p[1] - a[1]) - dy * (p[0] - a[0])) / length


def _check_scale(doc: JsonFields, scale: object) -> float:
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not math.isfinite(scale) or scale <= 0:
        raise doc.error("bad scale", f"scale must be a positive factor, got {scale!r}")
    return float(scale)
