"""Import one floor of a Zillow Indoor Dataset home (``zind_data.json``).

ZInD stores, per floor, ``merger -> complete_room -> partial_room -> pano``; each pano carries
the room's ``layout_complete`` (``vertices``; ``doors`` and ``windows`` as flat lists of point
triplets whose first two points are the ends) in its own local frame, and a
``floor_plan_transformation`` {rotation (degrees), scale, translation} into the floor frame.
Points go local -> floor as ZInD's ``Transformation2D.to_global`` does (row vector times
[[cos, sin], [-sin, cos]], times scale, plus translation), then to metres with
``scale_meters_per_coordinate[floor]``. The floor frame is kept as is (no mirroring).

One room per complete room, from its primary pano's complete layout; walls are the room
polygons' edges (edges shared exactly by two rooms appear once) with thickness 0, since the
layout traces the room side of each wall; doors and windows go on the nearest edge of their
own room. ZInD's "openings" (passages without a door) and "internal" polygons are not imported.
"""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path
from typing import TypedDict

import numpy as np
from shapely.geometry import Polygon
from shapely.validation import explain_validity

from ...errors import FloorplanError
from ...semantics import zind_room_type
from ..model import Floorplan, Opening, Room
from ._common import JsonFields, WallSet, distance_to_segments, footprint, place_opening, read_json

logger = logging.getLogger(__name__)

#: Walls are the layout polygons' edges: the room side of each wall, so no thickness.
WALL_THICKNESS_M = 0.0
#: A door or window may lie this far (metres) from its room's polygon; ZInD's own loader
#: rejects elements 1 coordinate unit (about 1.5 m) away, this is stricter.
MAX_OPENING_OFFSET_M = 0.5
#: ... and be this far from parallel to the edge it is put on.
MAX_OPENING_ANGLE_DEG = 20.0
#: Rooms closer than this (metres) are one footprint in the outline.
OUTLINE_GAP_M = 0.5

_KIND = "zind"
_OPENING_FIELDS = (("doors", "door"), ("windows", "window"))


class ZindTransformation(TypedDict):
    """A pano's ``floor_plan_transformation``, checked: rotation (degrees), scale, translation (2,)."""

    rotation: float
    scale: float
    translation: np.ndarray


def import_zind(path: str | os.PathLike[str], scale: float | None = None, floor: str | int | None = None) -> Floorplan:
    """Import one floor of a ZInD home.

    :param path: the home's ``zind_data.json``.
    :param scale: metres per ZInD floor coordinate, overriding ``scale_meters_per_coordinate``.
    :param floor: the floor key (``"floor_01"``) or number (1); None takes the first floor.
    :return: the validated plan, metres in the ZInD floor frame.
    :raises FloorplanError: "zind: <reason>: <file>: <detail>" (no scale, no such floor, door on
        no wall, missing field, ...).
    """
    path = Path(path)
    doc = JsonFields(_KIND, path)
    data = read_json(_KIND, path)
    merger = doc.get(data, "merger", "the file", dict)
    floor_id = _floor_key(doc, merger, floor)
    metres = _metres_per_coordinate(doc, data, floor_id, scale)
    complete_rooms = doc.get(merger, floor_id, "merger", dict)

    walls = WallSet(WALL_THICKNESS_M)
    rooms: list[Room] = []
    openings: list[Opening] = []
    for room_id in sorted(complete_rooms):
        where = f"merger.{floor_id}.{room_id}"
        found = _primary_pano(doc, complete_rooms[room_id], where)
        if found is None:
            logger.info("%s: %s has no pano with a layout_complete; skipped", path, where)
            continue
        where, pano = found
        room, room_openings = _import_room(doc, pano, where, metres, walls)
        rooms.append(room)
        openings.extend(room_openings)
    if not rooms:
        raise doc.error("no rooms", f"floor {floor_id!r} has no room with a complete layout")
    outline = footprint([Polygon(r.polygon) for r in rooms], OUTLINE_GAP_M)
    try:
        return Floorplan(
            walls.walls(),
            tuple(openings),
            tuple(rooms),
            outline,
            name=f"{path.parent.name}/{floor_id}",
            source=f"zind:{path}#{floor_id}",
        )
    except FloorplanError as exc:
        raise doc.error("invalid plan", str(exc)) from None


def zind_to_floor(points: np.ndarray, transformation: ZindTransformation) -> np.ndarray:
    """Local pano-frame points (N, 2) into the floor frame, as ZInD's ``to_global``."""
    angle = math.radians(transformation["rotation"])
    rotation = np.array([[math.cos(angle), math.sin(angle)], [-math.sin(angle), math.cos(angle)]])
    return points @ rotation * transformation["scale"] + np.asarray(transformation["translation"])


def _import_room(
    doc: JsonFields, pano: dict[str, object], where: str, metres: float, walls: WallSet
) -> tuple[Room, list[Opening]]:
    """The room of one pano's complete layout; its edges are added to ``walls``."""
    transformation = _transformation(doc, pano, where)
    layout = doc.get(pano, "layout_complete", where, dict)
    lwhere = f"{where}.layout_complete"

    def to_m(points: np.ndarray) -> np.ndarray:
        return zind_to_floor(points, transformation) * metres

    ring = to_m(doc.points(doc.get(layout, "vertices", lwhere, list), f"{lwhere}.vertices"))
    shape = Polygon(ring) if len(ring) >= 3 else None
    if shape is None or not shape.is_valid or shape.area <= 0:
        why = f"{len(ring)} vertices" if shape is None else explain_validity(shape)
        raise doc.error("bad room polygon", f"{lwhere}.vertices is not a simple polygon ({why})")
    label = doc.get(pano, "label", where, str, default="")
    edge_ids = walls.add_ring([tuple(p) for p in ring])
    openings: list[Opening] = []
    for field, kind in _OPENING_FIELDS:
        fwhere = f"{lwhere}.{field}"
        points = doc.points(doc.get(layout, field, lwhere, list, default=[]), fwhere)
        if len(points) % 3:
            raise doc.error("bad opening", f"{fwhere} has {len(points)} points, not a multiple of 3 (triplets)")
        ends = to_m(points).reshape(-1, 3, 2)[:, :2]  # K openings, (left, right) ends, xy
        for k, (a, b) in enumerate(ends):
            opening = place_opening(
                kind,
                a,
                b,
                walls.segments,
                edge_ids,
                MAX_OPENING_OFFSET_M,
                MAX_OPENING_ANGLE_DEG,
                is_open=kind == "door",
            )
            if opening is None:
                offset = distance_to_segments(a, b, walls.segments, edge_ids)
                raise doc.error(
                    f"{kind} on no wall",
                    f"{fwhere}[{k}] is not along any edge of its room (its centre is "
                    f"{offset:.2f} m from the nearest; at most {MAX_OPENING_OFFSET_M} m)",
                )
            openings.append(opening)
    room = Room(tuple((float(x), float(y)) for x, y in ring), zind_room_type(label), label)
    return room, openings


def _floor_key(doc: JsonFields, merger: dict[str, object], floor: str | int | None) -> str:
    if not merger:
        raise doc.error("no floors", "'merger' is empty")
    if floor is None:
        return sorted(merger)[0]
    key = f"floor_{floor:02d}" if isinstance(floor, int) and not isinstance(floor, bool) else str(floor)
    if key not in merger:
        raise doc.error("no such floor", f"{key!r} is not in 'merger'; floors: {', '.join(sorted(merger))}")
    return key


def _metres_per_coordinate(doc: JsonFields, data: object, floor_id: str, scale: object) -> float:
    if scale is not None:
        if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not math.isfinite(scale) or scale <= 0:
            raise doc.error("bad scale", f"scale must be a positive number of metres per coordinate, got {scale!r}")
        return float(scale)
    scales = doc.get(data, "scale_meters_per_coordinate", "the file", dict, default={})
    value = scales.get(floor_id)
    if value is None:
        raise doc.error(
            "no scale",
            f"scale_meters_per_coordinate[{floor_id!r}] is missing or null "
            "(ZInD could not calibrate this floor); pass scale= to import it anyway",
        )
    value = doc.number(scales, floor_id, "scale_meters_per_coordinate")
    if value <= 0:
        raise doc.error("bad scale", f"scale_meters_per_coordinate[{floor_id!r}] is {value}, not positive")
    return float(value)


def _primary_pano(doc: JsonFields, complete_room: object, where: str) -> tuple[str, dict[str, object]] | None:
    """(where, pano) of the complete room's first primary pano with a complete layout, else of
    its first pano with one; None when no pano has one."""
    candidates: list[tuple[bool, str, dict[str, object]]] = []
    for partial_id in sorted(doc.check(complete_room, where, dict)):
        partial = doc.get(complete_room, partial_id, where, dict)
        for pano_id in sorted(partial):
            pano = doc.get(partial, pano_id, f"{where}.{partial_id}", dict)
            if "layout_complete" in pano:
                primary = doc.get(pano, "is_primary", f"{where}.{partial_id}.{pano_id}", bool, default=False)
                candidates.append((not primary, f"{where}.{partial_id}.{pano_id}", pano))
    if not candidates:
        return None
    _, pano_where, pano = min(candidates, key=lambda c: (c[0], c[1]))
    return pano_where, pano


def _transformation(doc: JsonFields, pano: dict[str, object], where: str) -> ZindTransformation:
    twhere = f"{where}.floor_plan_transformation"
    t = doc.get(pano, "floor_plan_transformation", where, dict)
    translation = doc.points([doc.get(t, "translation", twhere, list)], f"{twhere}.translation")[0]
    scale = doc.number(t, "scale", twhere)
    if scale <= 0:
        raise doc.error("bad field", f"{twhere}.scale must be positive, got {scale}")
    return {"rotation": doc.number(t, "rotation", twhere), "scale": scale, "translation": translation}
