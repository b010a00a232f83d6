"""Import a Structured3D scene (``annotation_3d.json``).

The file is a planar graph: ``junctions`` (3D points, millimetres), ``lines``, ``planes``
(floor / ceiling / wall), with ``planeLineMatrix`` (plane x line) and ``lineJunctionMatrix``
(line x junction) linking them by list position, and ``semantics`` naming groups of planes by
``planeID``: a room type ("living room", ...), "door", "window" or "outwall".

A room is the polygon of its floor plane: the plane's lines, their two junctions each, chained
into a ring at floor level. Walls are the rooms' edges (near-identical edges once), thickness 0,
since each traces the room side of a wall. A door or window is the extent of its planes'
junctions along their main direction, put on the wall it overlaps most. Room types go through
``S3D_ROOM_MAP`` (unknown types become "other").
"""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path

import numpy as np
from shapely.geometry import Polygon
from shapely.validation import explain_validity

from ...errors import FloorplanError
from ...semantics import S3D_ROOM_MAP
from ..model import Floorplan, Opening, Room
from ._common import JsonFields, WallSet, footprint, place_opening, read_json

logger = logging.getLogger(__name__)

#: Structured3D coordinates are millimetres.
DEFAULT_SCALE_M_PER_UNIT = 0.001
#: Walls are the floor polygons' edges: the room side of each wall, so no thickness.
WALL_THICKNESS_M = 0.0
#: Edges whose ends agree to this (metres) are one wall.
WALL_DEDUPE_M = 0.01
#: A junction within this height (metres) of a floor's lowest junction is at floor level.
FLOOR_LEVEL_TOLERANCE_M = 0.01
#: An opening's centre line may lie this far (metres) from its wall: half a thick wall.
MAX_OPENING_OFFSET_M = 0.5
MAX_OPENING_ANGLE_DEG = 20.0
#: Rooms separated by walls up to this thick (metres) are one footprint in the outline.
OUTLINE_GAP_M = 0.5

_KIND = "s3d"
_OPENING_TYPES = ("door", "window")
_NON_ROOM_TYPES = _OPENING_TYPES + ("outwall",)


class _Scene:
    """The checked graph of an annotation_3d.json: coordinates and incidence matrices."""

    def __init__(self, doc: JsonFields, data: object) -> None:
        self.doc = doc
        junctions = doc.get(data, "junctions", "the file", list)
        coords = [doc.get(j, "coordinate", f"junctions[{k}]", list) for k, j in enumerate(junctions)]
        self.xyz = doc.points(coords, "junctions[].coordinate", dims=3)  # J, 3
        self.planes = doc.get(data, "planes", "the file", list)
        self.plane_index: dict[int, int] = {}
        for k, plane in enumerate(self.planes):
            self.plane_index[doc.get(plane, "ID", f"planes[{k}]", int)] = k
            doc.get(plane, "type", f"planes[{k}]", str)
        n_lines = len(doc.get(data, "lines", "the file", list))
        self.plane_lines = self._matrix(data, "planeLineMatrix", len(self.planes), n_lines)
        self.line_junctions = self._matrix(data, "lineJunctionMatrix", n_lines, len(self.xyz))
        self.semantics = doc.get(data, "semantics", "the file", list)

    def _matrix(self, data: object, key: str, rows: int, cols: int) -> np.ndarray:
        value = self.doc.get(data, key, "the file", list)
        try:
            matrix = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise self.doc.error("bad field", f"'{key}' must be a {rows} x {cols} matrix of numbers") from None
        if matrix.shape != (rows, cols):
            raise self.doc.error("bad field", f"'{key}' has shape {matrix.shape}, expected ({rows}, {cols})")
        return matrix != 0

    def semantic_planes(self, k: int) -> tuple[str, list[int]]:
        """(type, plane list positions) of semantics[k]; a missing plane is an error."""
        where = f"semantics[{k}]"
        semantic = self.semantics[k]
        kind = self.doc.get(semantic, "type", where, str)
        ids = self.doc.get(semantic, "planeID", where, list)
        positions: list[int] = []
        for pid in ids:
            if isinstance(pid, bool) or not isinstance(pid, int) or pid not in self.plane_index:
                sid = semantic.get("ID", "?")
                raise self.doc.error(
                    "missing plane",
                    f"{where} (ID {sid}, type {kind!r}) refers to plane {pid!r}, which is not in 'planes'",
                )
            positions.append(self.plane_index[pid])
        return kind, positions

    def line_ends(self, line: int) -> tuple[int, int]:
        ends = np.flatnonzero(self.line_junctions[line])
        if len(ends) != 2:
            raise self.doc.error("bad line", f"lineJunctionMatrix row {line} has {len(ends)} junctions, expected 2")
        return int(ends[0]), int(ends[1])

    def plane_junctions(self, plane: int) -> np.ndarray:
        """Positions of the junctions on the plane's lines."""
        lines = np.flatnonzero(self.plane_lines[plane])
        return np.flatnonzero(self.line_junctions[lines].any(axis=0)) if len(lines) else np.zeros(0, int)

    def floor_ring(self, plane: int, where: str, level_tolerance: float) -> list[int]:
        """Junction positions around the floor plane's polygon (the largest loop its lines form)."""
        pairs = [self.line_ends(int(line)) for line in np.flatnonzero(self.plane_lines[plane])]
        if pairs:
            z = self.xyz[:, 2]
            floor_z = min(min(z[a], z[b]) for a, b in pairs)
            pairs = [
                (a, b)
                for a, b in pairs
                if abs(z[a] - floor_z) <= level_tolerance and abs(z[b] - floor_z) <= level_tolerance
            ]
        loops = _loops(pairs)
        if loops is None or not loops:
            raise self.doc.error("open room polygon", f"{where}: the floor plane's lines do not form closed loops")
        return max(loops, key=lambda loop: Polygon(self.xyz[loop, :2]).area if len(loop) >= 3 else 0.0)


def import_s3d(path: str | os.PathLike[str], scale: float | None = None) -> Floorplan:
    """Import a Structured3D ``annotation_3d.json``.

    :param path: the scene's annotation file.
    :param scale: metres per coordinate unit; None = 0.001 (millimetres).
    :return: the validated plan, metres, x and y of the scene (z up dropped).
    :raises FloorplanError: "s3d: <reason>: <file>: <detail>" (missing plane, open room polygon,
        bad room polygon, missing field, ...).
    """
    path = Path(path)
    doc = JsonFields(_KIND, path)
    metres = DEFAULT_SCALE_M_PER_UNIT if scale is None else _check_scale(doc, scale)
    scene = _Scene(doc, read_json(_KIND, path))
    walls = WallSet(WALL_THICKNESS_M, tolerance=WALL_DEDUPE_M)
    rooms: list[Room] = []
    opening_semantics: list[tuple[int, str, list[int]]] = []
    for k in range(len(scene.semantics)):
        kind, planes = scene.semantic_planes(k)
        if kind in _OPENING_TYPES:
            opening_semantics.append((k, kind, planes))
        elif kind != "outwall":
            room = _room(scene, k, kind, planes, metres)
            if room is not None:
                walls.add_ring(room.polygon)
                rooms.append(room)
    if not rooms:
        raise doc.error("no rooms", "no semantic of a room type has a floor plane")
    openings: list[Opening] = []
    for k, kind, planes in opening_semantics:
        opening = _opening(scene, k, kind, planes, metres, walls)
        if opening is not None:
            openings.append(opening)
    try:
        return Floorplan(
            walls.walls(),
            tuple(dict.fromkeys(openings)),
            tuple(rooms),
            footprint([Polygon(r.polygon) for r in rooms], OUTLINE_GAP_M),
            name=path.parent.name,
            source=f"s3d:{path}",
        )
    except FloorplanError as exc:
        raise doc.error("invalid plan", str(exc)) from None


def _room(scene: _Scene, k: int, kind: str, planes: list[int], metres: float) -> Room | None:
    where = f"semantics[{k}] ({kind!r})"
    floors = [p for p in planes if scene.planes[p]["type"] == "floor"]
    if not floors:
        logger.info("%s: %s has no floor plane; skipped", scene.doc.path, where)
        return None
    ring = scene.floor_ring(floors[0], where, FLOOR_LEVEL_TOLERANCE_M / metres)
    xy = scene.xyz[ring, :2] * metres
    shape = Polygon(xy) if len(xy) >= 3 else None
    if shape is None or not shape.is_valid or shape.area <= 0:
        why = f"{len(xy)} corners" if shape is None else explain_validity(shape)
        raise scene.doc.error("bad room polygon", f"{where}: the floor polygon is not simple ({why})")
    if kind not in S3D_ROOM_MAP:
        logger.info("%s: %s: unknown room type, imported as 'other'", scene.doc.path, where)
    return Room(tuple((float(x), float(y)) for x, y in xy), S3D_ROOM_MAP.get(kind, "other"), kind)


def _opening(scene: _Scene, k: int, kind: str, planes: list[int], metres: float, walls: WallSet) -> Opening | None:
    """The door or window of semantics[k] on its wall; None (logged) when it lies on none."""
    junctions = np.unique(np.concatenate([scene.plane_junctions(p) for p in planes] or [np.zeros(0, int)]))
    xy = scene.xyz[junctions, :2] * metres  # J, 2
    opening = None
    if len(xy) >= 2:
        centre = xy.mean(axis=0)
        _, _, vt = np.linalg.svd(xy - centre)
        t = (xy - centre) @ vt[0]  # positions along the main direction
        a, b = centre + t.min() * vt[0], centre + t.max() * vt[0]
        opening = place_opening(
            kind,
            a,
            b,
            walls.segments,
            None,
            MAX_OPENING_OFFSET_M,
            MAX_OPENING_ANGLE_DEG,
            min_width=0.01,
            is_open=kind == "door",
        )
    if opening is None:
        logger.info("%s: semantics[%d] (%s) lies on no wall; dropped", scene.doc.path, k, kind)
    return opening


def _loops(pairs: list[tuple[int, int]]) -> list[list[int]] | None:
    """The closed loops of an undirected edge list, or None when a vertex is not of degree 2."""
    neighbours: dict[int, list[int]] = {}
    for a, b in pairs:
        if a != b:
            neighbours.setdefault(a, []).append(b)
            neighbours.setdefault(b, []).append(a)
    if any(len(n) != 2 for n in neighbours.values()):
        return None
    loops: list[list[int]] = []
    seen: set[int] = set()
    for start in neighbours:
        if start in seen:
            continue
        loop: list[int] = [start]
        prev: int | None = None
        cur = start
        seen.add(start)
        while True:
            a, b = neighbours[cur]
            nxt = b if a == prev else a
            if nxt == start:
                break
            loop.append(nxt)
            seen.add(nxt)
            prev, cur = cur, nxt
        loops.append(loop)
    return loops


def _check_scale(doc: JsonFields, scale: object) -> float:
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not math.isfinite(scale) or scale <= 0:
        raise doc.error("bad scale", f"scale must be a positive number of metres per unit, got {scale!r}")
    return float(scale)
