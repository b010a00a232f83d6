"""Import one floor of a Zillow Indoor Dataset home (``zind_data.json``), and its panorama poses.

ZInD stores, per floor, ``merger -> complete_room -> partial_room -> pano``; each pano carries
its room's ``layout_complete`` (``vertices``; ``doors``, ``windows`` and ``openings`` as flat lists
of point triplets whose first two points are the ends; ``internal``, polygons not joined to the
room's outline such as a kitchen island or a partition) in its own local frame, and a
``floor_plan_transformation`` {rotation (degrees), scale, translation} into the floor frame.
Points go local -> floor as ZInD's ``Transformation2D.to_global`` does (row vector times
[[cos, sin], [-sin, cos]], times scale, plus translation), then to metres with
``scale_meters_per_coordinate[floor]``. ``redraw -> floor -> room`` is the final, cleaned-up
plan in the same floor frame (``vertices``, ``doors``, ``windows`` and ``pins`` with labels); it
includes rooms no panorama saw.

**Chirality.** ZInD's floor frame read as x right / y up is the mirror image of the house (its
panoramas' azimuth is ``atan2(-x, y)`` in the local frame, ZInD's ``cartesian_to_sphere``: local
+x is on the panorama's *left*; REFERENCE.md §2 measured it on the sample tour). The importer
negates y, so the plan is right-handed: a door a panorama shows on its left lies on its left.

**Geometry.** Rooms come from ``redraw`` when the floor has one (``geometry="auto"``), else
from each complete room's primary pano's ``layout_complete``. Layouts trace the room side of
each wall, so a wall between two rooms is two parallel edges with a gap (0.07-0.17 m on the
sample tour): facing edges of different rooms up to ``WALL_PAIR_MAX_GAP_M`` apart are closed
into one wall on the gap's centreline with the gap as its thickness (the gap is wall, not
floor); edges shared exactly, and edges with nothing facing them, are walls of thickness 0.
``openings`` (passages without a door) cut their walls: rays and walkers pass. ``internal``
polygons become walls of thickness 0. Doors and windows go on the wall under them; a door
listed once per side of a wall is one door.

**Room types** come from the labels by area: in ``merger``, a complete room's partial rooms vote
for the type of their label with their area (the largest share wins, so an open-plan
living/kitchen/dining room with four labels is typed by its largest part); a ``redraw`` room
takes the majority of its pins' labels, else the area-weighted vote of the merger rooms it
overlaps.

**Poses** (``read_zind(...).poses``; ``semtrack import zind ... --poses poses.json``): every
panorama's position (its local origin) in the plan's frame, metres, and the heading of its
centre column, radians counter-clockwise from +x: ``-(rotation + 90°)`` after the y flip
(``rotation + 90°`` in ZInD's own frame). Columns to the right of the centre turn clockwise, as
in any photo; the azimuth grows with the column index, 360° across the width.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, TypedDict

import numpy as np
from shapely.geometry import Point as ShapelyPoint
from shapely.geometry import Polygon
from shapely.validation import explain_validity

from ...errors import FloorplanError
from ...geometry import wrap_angle
from ...semantics import zind_room_type
from ..model import Floorplan, Opening, Room, Wall
from ._common import JsonFields, distance_to_segments, footprint, place_opening, read_json

logger = logging.getLogger(__name__)

#: A door or window may lie this far (metres) from the centreline of its wall; ZInD's own loader
#: rejects elements 1 coordinate unit (about 1.5 m) away, this is stricter.
MAX_OPENING_OFFSET_M = 0.5
#: ... and be this far from parallel to the wall it is put on.
MAX_OPENING_ANGLE_DEG = 20.0
#: Rooms closer than this (metres) are one footprint in the outline.
OUTLINE_GAP_M = 0.5
#: Facing room edges at most this far apart (metres) are the two sides of one wall.
WALL_PAIR_MAX_GAP_M = 0.3
#: ... when parallel within this many degrees and overlapping by at least ``WALL_PAIR_MIN_OVERLAP_M``.
WALL_PAIR_MAX_ANGLE_DEG = 5.0
WALL_PAIR_MIN_OVERLAP_M = 0.05
#: An ``openings`` passage cuts walls parallel to it (``WALL_PAIR_MAX_ANGLE_DEG``) whose centreline
#: is within half the wall's thickness plus this (metres) of both its ends.
OPENING_CUT_TOLERANCE_M = 0.15
#: Wall pieces shorter than this (metres) are dropped.
MIN_WALL_M = 0.01
#: Two doors (or windows) are one when parallel, at most this far apart (metres) and overlapping
#: by at least half the shorter.
DUPLICATE_MAX_DISTANCE_M = 0.35

#: How the heading of ``ZindPose`` is defined (also written into the poses JSON).
HEADING_CONVENTION = (
    "heading: radians, counter-clockwise from +x in the plan's frame (x right, y up, metres), wrapped to "
    "[-pi, pi): the direction of the panorama's centre column, -(rotation + 90 deg) with rotation its "
    "floor_plan_transformation.rotation (the importer negates ZInD's y). Columns right of the centre turn "
    "clockwise (the azimuth grows with the column index, 360 deg across the width); x, y: the panorama's "
    "position (its local origin) in metres."
)

_KIND = "zind"
Geometry = Literal["auto", "redraw", "merger"]


class ZindTransformation(TypedDict):
    """A pano's ``floor_plan_transformation``, checked: rotation (degrees), scale, translation (2,)."""

    rotation: float
    scale: float
    translation: np.ndarray


@dataclass(frozen=True)
class ZindPose:
    """A panorama's pose in the imported plan's frame (see ``HEADING_CONVENTION``)."""

    pano: str  # "complete_room_01/partial_room_01/pano_1"
    x: float
    y: float
    heading: float
    image_path: str = ""
    label: str = ""
    is_primary: bool = False
    is_inside: bool | None = None


@dataclass(frozen=True)
class ZindImport:
    """One imported floor: the plan, its panoramas' poses and what it was built from."""

    plan: Floorplan
    poses: tuple[ZindPose, ...]
    floor: str
    geometry: Literal["redraw", "merger"]
    metres_per_coordinate: float


class ZindPosesDict(TypedDict):
    """The JSON written beside a plan by ``semtrack import zind ... --poses``."""

    format: str
    version: int
    units: str
    plan: str
    floor: str
    geometry: str
    heading_convention: str
    poses: list[dict[str, object]]


@dataclass
class _Layout:
    """One room's geometry in plan metres (y already negated), before walls are built."""

    where: str
    polygon: np.ndarray  # (N, 2)
    type: str
    name: str
    doors: list[np.ndarray] = field(default_factory=list)  # each (2, 2): the two ends
    windows: list[np.ndarray] = field(default_factory=list)
    openings: list[np.ndarray] = field(default_factory=list)
    internal: list[np.ndarray] = field(default_factory=list)  # polylines / polygons (N, 2)


@dataclass
class _Piece:
    """A wall being built: centreline a-b, thickness, and the rooms (indices) it bounds."""

    a: np.ndarray
    b: np.ndarray
    thickness: float
    rooms: frozenset[int]


# ------------------------------------------------------------------------------------ public API
def import_zind(path: str | os.PathLike[str], scale: float | None = None, floor: str | int | None = None) -> Floorplan:
    """Import one floor of a ZInD home as a right-handed plan (``read_zind(...).plan``).

    :param path: the home's ``zind_data.json``.
    :param scale: metres per ZInD floor coordinate, overriding ``scale_meters_per_coordinate``
        (``--scale`` on the command line).
    :param floor: the floor key (``"floor_01"``), number (1 or ``"1"``); None takes the first floor
        (``--floor``).
    :raises FloorplanError: "zind: <reason>: <file>: <detail>" (no scale, no such floor, door on
        no wall, missing field, ...).
    """
    return read_zind(path, scale=scale, floor=floor).plan


def zind_floors(path: str | os.PathLike[str]) -> list[str]:
    """The floor keys of a ZInD file (``merger`` and ``redraw`` together), sorted."""
    doc = JsonFields(_KIND, path)
    data = read_json(_KIND, path)
    merger = doc.get(data, "merger", "the file", dict)
    redraw = doc.get(data, "redraw", "the file", dict, default={})
    return sorted(set(merger) | set(redraw))


def read_zind(
    path: str | os.PathLike[str],
    scale: float | None = None,
    floor: str | int | None = None,
    geometry: Geometry = "auto",
) -> ZindImport:
    """Import one floor of a ZInD home and the poses of its panoramas (module docstring).

    :param geometry: ``"auto"`` (``redraw`` where the floor has one, else ``merger``),
        ``"redraw"`` or ``"merger"``.
    :raises FloorplanError: as ``import_zind``; ``geometry="redraw"`` on a floor without one.
    """
    path = Path(path)
    doc = JsonFields(_KIND, path)
    data = read_json(_KIND, path)
    merger = doc.get(data, "merger", "the file", dict)
    redraw = doc.get(data, "redraw", "the file", dict, default={})
    floor_id = _floor_key(doc, sorted(set(merger) | set(redraw)), floor)
    metres = _metres_per_coordinate(doc, data, floor_id, scale)
    complete_rooms = doc.get(merger, floor_id, "merger", dict, default={})

    merger_rooms, poses = _read_merger(doc, path, complete_rooms, f"merger.{floor_id}", metres)
    redraw_floor = doc.get(redraw, floor_id, "redraw", dict, default=None)
    if geometry == "redraw" and redraw_floor is None:
        raise doc.error("no redraw", f"floor {floor_id!r} has no 'redraw' geometry; floors with one: {sorted(redraw)}")
    use_redraw = redraw_floor is not None and geometry != "merger"
    if use_redraw:
        assert redraw_floor is not None
        layouts = _read_redraw(doc, redraw_floor, f"redraw.{floor_id}", metres, merger_rooms)
        # redraw has no passages or internal polygons: take them from merger
        passages = [o for r in merger_rooms for o in r.openings]
        internal = [p for r in merger_rooms for p in r.internal]
    else:
        layouts = merger_rooms
        passages = [o for r in layouts for o in r.openings]
        internal = [p for r in layouts for p in r.internal]
    if not layouts:
        raise doc.error("no rooms", f"floor {floor_id!r} has no room with a complete layout or redraw polygon")

    pieces = _close_wall_pairs([r.polygon for r in layouts])
    pieces = _cut_passages(pieces, passages)
    pieces += [
        _Piece(a, b, 0.0, frozenset())
        for poly in internal
        for a, b in _ring_edges(poly, closed=len(poly) >= 3)
        if np.linalg.norm(b - a) >= MIN_WALL_M
    ]
    walls = tuple(Wall(_pt(p.a), _pt(p.b), float(p.thickness)) for p in pieces)
    segments = [(w.a, w.b) for w in walls]
    openings: list[Opening] = []
    for k, layout in enumerate(layouts):
        own = [i for i, p in enumerate(pieces) if k in p.rooms]
        for kind, ends_list in (("door", layout.doors), ("window", layout.windows)):
            for n, (a, b) in enumerate(ends_list):
                opening = _place(kind, a, b, segments, own)
                if opening is None:
                    offset = distance_to_segments(a, b, segments, own or range(len(segments)))
                    raise doc.error(
                        f"{kind} on no wall",
                        f"{layout.where}.{kind}s[{n}] is not along any wall of its room (its centre is "
                        f"{offset:.2f} m from the nearest; at most {MAX_OPENING_OFFSET_M} m)",
                    )
                openings.append(opening)
    openings = _dedupe_openings(openings, walls)
    rooms = tuple(Room(_ring(r.polygon), r.type, r.name) for r in layouts)
    outline = footprint([Polygon(r.polygon) for r in rooms], OUTLINE_GAP_M)
    try:
        plan = Floorplan(
            walls,
            tuple(openings),
            rooms,
            outline,
            name=f"{path.resolve().parent.name}/{floor_id}",
            source=f"zind:{path}#{floor_id}",
        )
    except FloorplanError as exc:
        raise doc.error("invalid plan", str(exc)) from None
    return ZindImport(plan, tuple(poses), floor_id, "redraw" if use_redraw else "merger", metres)


def zind_poses_to_dict(result: ZindImport) -> ZindPosesDict:
    """The JSON of an import's panorama poses (``--poses``), with the heading convention."""
    return {
        "format": "semtrack.zind_poses",
        "version": 1,
        "units": "m",
        "plan": result.plan.name,
        "floor": result.floor,
        "geometry": result.geometry,
        "heading_convention": HEADING_CONVENTION,
        "poses": [
            {
                "pano": p.pano,
                "x": p.x,
                "y": p.y,
                "heading": p.heading,
                "heading_deg": math.degrees(p.heading),
                "image_path": p.image_path,
                "label": p.label,
                "is_primary": p.is_primary,
                "is_inside": p.is_inside,
            }
            for p in result.poses
        ],
    }


def zind_to_floor(points: np.ndarray, transformation: ZindTransformation) -> np.ndarray:
    """Local pano-frame points (N, 2) into ZInD's floor frame, as ZInD's ``to_global`` (no flip)."""
    angle = math.radians(transformation["rotation"])
    rotation = np.array([[math.cos(angle), math.sin(angle)], [-math.sin(angle), math.cos(angle)]])
    return points @ rotation * transformation["scale"] + np.asarray(transformation["translation"])


def floor_to_plan(points: np.ndarray, metres: float) -> np.ndarray:
    """ZInD floor-frame points (N, 2) into the plan's frame: metres, y negated (right-handed)."""
    return np.asarray(points, dtype=np.float64).reshape(-1, 2) * np.array([metres, -metres])


def pano_heading(rotation_deg: float) -> float:
    """The plan-frame heading (radians, CCW from +x, in [-pi, pi)) of a panorama's centre column."""
    return float(wrap_angle(-math.radians(rotation_deg + 90.0)))


# ------------------------------------------------------------------------------------ reading
def _read_merger(
    doc: JsonFields, path: Path, complete_rooms: dict[str, object], where: str, metres: float
) -> tuple[list[_Layout], list[ZindPose]]:
    """Every complete room with a complete layout (primary pano's), and every pano's pose."""
    layouts: list[_Layout] = []
    poses: list[ZindPose] = []
    for room_id in sorted(complete_rooms):
        rwhere = f"{where}.{room_id}"
        complete = doc.get(complete_rooms, room_id, where, dict)
        votes: list[tuple[str, str, float | None]] = []  # (type, label, area m2 or None)
        chosen: tuple[bool, str, dict[str, object]] | None = None
        for partial_id in sorted(complete):
            pwhere = f"{rwhere}.{partial_id}"
            partial = doc.get(complete, partial_id, rwhere, dict)
            labels: list[str] = []
            area: float | None = None
            for pano_id in sorted(partial):
                awhere = f"{pwhere}.{pano_id}"
                pano = doc.get(partial, pano_id, pwhere, dict)
                t = _transformation(doc, pano, awhere)
                label = doc.get(pano, "label", awhere, str, default="")
                if label:
                    labels.append(label)
                primary = doc.get(pano, "is_primary", awhere, bool, default=False)
                centre = floor_to_plan(t["translation"], metres)[0]
                poses.append(
                    ZindPose(
                        f"{room_id}/{partial_id}/{pano_id}",
                        float(centre[0]),
                        float(centre[1]),
                        pano_heading(t["rotation"]),
                        doc.get(pano, "image_path", awhere, str, default=""),
                        label,
                        primary,
                        doc.get(pano, "is_inside", awhere, bool, default=None),
                    )
                )
                if area is None and isinstance(pano.get("layout_raw"), dict):
                    raw = doc.points(doc.get(pano["layout_raw"], "vertices", f"{awhere}.layout_raw", list), awhere)
                    if len(raw) >= 3:
                        area = abs(_signed_area(raw)) * (t["scale"] * metres) ** 2
                if "layout_complete" in pano:
                    candidate = (not primary, awhere, pano)
                    if chosen is None or candidate[:2] < chosen[:2]:
                        chosen = candidate
            if labels:
                label = max(set(labels), key=lambda s: (labels.count(s), -labels.index(s)))
                votes.append((zind_room_type(label), label, area))
        if chosen is None:
            logger.info("%s: %s has no pano with a layout_complete; skipped", path, rwhere)
            continue
        _, pano_where, pano = chosen
        room_type, name = _vote(votes)
        layouts.append(_read_layout(doc, pano, pano_where, metres, room_type, name))
    return layouts, poses


def _read_layout(
    doc: JsonFields, pano: dict[str, object], where: str, metres: float, room_type: str, name: str
) -> _Layout:
    transformation = _transformation(doc, pano, where)
    layout = doc.get(pano, "layout_complete", where, dict)
    lwhere = f"{where}.layout_complete"

    def to_m(points: np.ndarray) -> np.ndarray:
        return floor_to_plan(zind_to_floor(points, transformation), metres)

    ring = to_m(doc.points(doc.get(layout, "vertices", lwhere, list), f"{lwhere}.vertices"))
    _check_polygon(doc, ring, f"{lwhere}.vertices")
    room = _Layout(lwhere, ring, room_type, name)
    for fld, target in (("doors", room.doors), ("windows", room.windows), ("openings", room.openings)):
        fwhere = f"{lwhere}.{fld}"
        points = doc.points(doc.get(layout, fld, lwhere, list, default=[]), fwhere)
        if len(points) % 3:
            raise doc.error("bad opening", f"{fwhere} has {len(points)} points, not a multiple of 3 (triplets)")
        target.extend(to_m(points).reshape(-1, 3, 2)[:, :2])  # K openings, (left, right) ends, xy
    for k, poly in enumerate(doc.get(layout, "internal", lwhere, list, default=[])):
        pts = doc.points(poly, f"{lwhere}.internal[{k}]")
        if len(pts) >= 2:
            room.internal.append(to_m(pts))
    return room


def _read_redraw(
    doc: JsonFields, redraw_floor: dict[str, object], where: str, metres: float, merger_rooms: Sequence[_Layout]
) -> list[_Layout]:
    merger_shapes = [(Polygon(r.polygon), r.type, r.name) for r in merger_rooms]
    layouts: list[_Layout] = []
    for room_id in sorted(redraw_floor):
        rwhere = f"{where}.{room_id}"
        room = doc.get(redraw_floor, room_id, where, dict)
        ring = floor_to_plan(doc.points(doc.get(room, "vertices", rwhere, list), f"{rwhere}.vertices"), metres)
        _check_polygon(doc, ring, f"{rwhere}.vertices")
        shape = Polygon(ring)
        pins = doc.get(room, "pins", rwhere, (list, dict), default=[])
        labels: list[str] = []
        for k, pin in enumerate(pins.values() if isinstance(pins, dict) else pins):
            pwhere = f"{rwhere}.pins[{k}]"
            label = doc.get(pin, "label", pwhere, str, default="")
            pos = floor_to_plan(doc.points([doc.get(pin, "position", pwhere, list)], f"{pwhere}.position"), metres)
            if label and shape.buffer(0.05).contains(ShapelyPoint(pos[0])):
                labels.append(label)
        if labels:  # the majority of its pins; ties go to the first pin
            room_type, name = _vote([(zind_room_type(s), s, None) for s in labels])
        else:  # the merger rooms it overlaps, by area
            overlaps = [(t, n, shape.intersection(p).area) for p, t, n in merger_shapes if p.intersects(shape)]
            room_type, name = _vote([o for o in overlaps if o[2] > 0.01 * shape.area])
        layout = _Layout(rwhere, ring, room_type, name)
        for fld, target in (("doors", layout.doors), ("windows", layout.windows)):
            for item in _redraw_items(doc, doc.get(room, fld, rwhere, list, default=[]), f"{rwhere}.{fld}"):
                target.append(floor_to_plan(item, metres))
        layouts.append(layout)
    return layouts


def _redraw_items(doc: JsonFields, value: list[object], where: str) -> list[np.ndarray]:
    """A redraw ``doors``/``windows`` list as (2, 2) ends: each item a list of points (its two
    extremes along its main direction), or the list itself flat points taken in pairs."""
    if not value:
        return []
    if all(isinstance(v, list) and v and not isinstance(v[0], list) for v in value):  # flat points
        pts = doc.points(value, where)
        if len(pts) % 2:
            raise doc.error("bad opening", f"{where} has {len(pts)} points, not a multiple of 2 (pairs)")
        return list(pts.reshape(-1, 2, 2))
    items = []
    for k, item in enumerate(value):
        pts = doc.points(item, f"{where}[{k}]")
        if len(pts) < 2:
            raise doc.error("bad opening", f"{where}[{k}] has {len(pts)} points, needs 2 (its ends)")
        centre = pts.mean(axis=0)
        _, _, vt = np.linalg.svd(pts - centre)
        t = (pts - centre) @ vt[0]
        items.append(np.array([centre + t.min() * vt[0], centre + t.max() * vt[0]]))
    return items


def _vote(votes: Sequence[tuple[str, str, float | None]]) -> tuple[str, str]:
    """(room type, name) from (type, label, weight) votes: the type with the largest total weight
    (area; each vote counts 1 when any weight is missing), ties to the earliest; the name lists
    the distinct labels, largest share first."""
    if not votes:
        return "other", ""
    use_area = all(w is not None and w > 0 for _, _, w in votes)
    score: dict[str, float] = {}
    label_score: dict[str, float] = {}
    for t, label, w in votes:
        weight = float(w) if use_area and w is not None else 1.0
        score[t] = score.get(t, 0.0) + weight
        label_score[label] = label_score.get(label, 0.0) + weight
    order = [t for t, _, _ in votes]
    best = max(score, key=lambda t: (score[t], -order.index(t)))
    labels = [s for _, s, _ in votes]
    names = sorted(label_score, key=lambda s: (-label_score[s], labels.index(s)))
    return best, " / ".join(names)


def _floor_key(doc: JsonFields, floors: list[str], floor: str | int | None) -> str:
    if not floors:
        raise doc.error("no floors", "'merger' and 'redraw' are empty")
    if floor is None:
        return floors[0]
    if isinstance(floor, str) and floor.strip().isdigit():
        floor = int(floor)
    key = f"floor_{floor:02d}" if isinstance(floor, int) and not isinstance(floor, bool) else str(floor)
    if key not in floors:
        raise doc.error("no such floor", f"--floor {key!r} is not in the file; floors: {', '.join(floors)}")
    return key


def _metres_per_coordinate(doc: JsonFields, data: object, floor_id: str, scale: object) -> float:
    if scale is not None:
        if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not math.isfinite(scale) or scale <= 0:
            raise doc.error("bad scale", f"--scale must be a positive number of metres per coordinate, got {scale!r}")
        return float(scale)
    scales = doc.get(data, "scale_meters_per_coordinate", "the file", dict, default={})
    value = scales.get(floor_id)
    if value is None:
        raise doc.error(
            "no scale",
            f"scale_meters_per_coordinate[{floor_id!r}] is missing or null "
            "(ZInD could not calibrate this floor); pass --scale M_PER_COORDINATE to import it anyway",
        )
    value = doc.number(scales, floor_id, "scale_meters_per_coordinate")
    if value <= 0:
        raise doc.error(
            "bad scale", f"scale_meters_per_coordinate[{floor_id!r}] is {value}, not positive; pass --scale"
        )
    return float(value)


def _transformation(doc: JsonFields, pano: dict[str, object], where: str) -> ZindTransformation:
    twhere = f"{where}.floor_plan_transformation"
    t = doc.get(pano, "floor_plan_transformation", where, dict)
    translation = doc.points([doc.get(t, "translation", twhere, list)], f"{twhere}.translation")[0]
    scale = doc.number(t, "scale", twhere)
    if scale <= 0:
        raise doc.error("bad field", f"{twhere}.scale must be positive, got {scale}")
    return {"rotation": doc.number(t, "rotation", twhere), "scale": scale, "translation": translation}


def _check_polygon(doc: JsonFields, ring: np.ndarray, where: str) -> None:
    shape = Polygon(ring) if len(ring) >= 3 else None
    if shape is None or not shape.is_valid or shape.area <= 0:
        why = f"{len(ring)} vertices" if shape is None else explain_validity(shape)
        raise doc.error("bad room polygon", f"{where} is not a simple polygon ({why})")


# ------------------------------------------------------------------------------------ walls
def _close_wall_pairs(rings: Sequence[np.ndarray]) -> list[_Piece]:
    """Walls from room outlines: facing parallel edges of two rooms up to ``WALL_PAIR_MAX_GAP_M``
    apart become one wall on the gap's centreline, as thick as the gap, over their overlap (closest
    pairs first); edges shared exactly are one wall of thickness 0; the rest of every edge is a
    wall of thickness 0."""
    edges: list[tuple[np.ndarray, np.ndarray, int, np.ndarray, float, np.ndarray]] = []  # a, b, room, u, L, out
    for k, ring in enumerate(rings):
        ccw = _signed_area(ring) > 0
        for a, b in _ring_edges(ring, closed=True):
            length = float(np.linalg.norm(b - a))
            if length < MIN_WALL_M:
                continue
            u = (b - a) / length
            left = np.array([-u[1], u[0]])
            edges.append((a, b, k, u, length, -left if ccw else left))
    cos_max = math.cos(math.radians(WALL_PAIR_MAX_ANGLE_DEG))
    candidates: list[tuple[float, int, int]] = []
    for i, (ai, _, ri, ui, li, oi) in enumerate(edges):
        for j in range(i + 1, len(edges)):
            aj, bj, rj, uj, lj, oj = edges[j]
            if rj == ri or abs(float(ui @ uj)) < cos_max:
                continue
            da, db = float((aj - ai) @ oi), float((bj - ai) @ oi)  # j's ends, outward of room i
            gap = (da + db) / 2
            if max(abs(da), abs(db)) > WALL_PAIR_MAX_GAP_M:
                continue
            if gap > 1e-3 and (min(da, db) < -1e-3 or float(oi @ oj) > -cos_max):
                continue  # j must lie outside room i, facing it
            if gap <= 1e-3 and max(abs(da), abs(db)) > 1e-3:
                continue
            t0, t1 = sorted((float((aj - ai) @ ui), float((bj - ai) @ ui)))
            if min(t1, li) - max(t0, 0.0) < WALL_PAIR_MIN_OVERLAP_M:
                continue
            candidates.append((max(gap, 0.0), i, j))
    covered: list[list[tuple[float, float]]] = [[] for _ in edges]
    pieces: list[_Piece] = []
    for gap, i, j in sorted(candidates):
        ai, _, ri, ui, li, oi = edges[i]
        aj, bj, rj, uj, lj, _ = edges[j]
        t0, t1 = sorted((float((aj - ai) @ ui), float((bj - ai) @ ui)))
        free = _subtract([(max(t0, 0.0), min(t1, li))], covered[i])
        for lo, hi in covered[j]:  # what j has given already, in i's parameter
            s0, s1 = sorted((float((aj + lo * uj - ai) @ ui), float((aj + hi * uj - ai) @ ui)))
            free = _subtract(free, [(s0, s1)])
        for lo, hi in free:
            if hi - lo < WALL_PAIR_MIN_OVERLAP_M:
                continue
            shift = oi * (gap / 2)
            pieces.append(_Piece(ai + lo * ui + shift, ai + hi * ui + shift, gap, frozenset((ri, rj))))
            covered[i].append((lo, hi))
            s0, s1 = sorted((float((ai + lo * ui - aj) @ uj), float((ai + hi * ui - aj) @ uj)))
            covered[j].append((max(s0, 0.0), min(s1, lj)))
    for k, (a, _, r, u, length, _) in enumerate(edges):
        for lo, hi in _subtract([(0.0, length)], covered[k]):
            if hi - lo >= MIN_WALL_M:
                pieces.append(_Piece(a + lo * u, a + hi * u, 0.0, frozenset((r,))))
    return pieces


def _cut_passages(pieces: list[_Piece], passages: Sequence[np.ndarray]) -> list[_Piece]:
    """Remove each passage's span from the walls under it (parallel, centreline within half the
    thickness plus ``OPENING_CUT_TOLERANCE_M`` of both ends). A thick wall is cut half its thickness
    wider on each side, since its pieces reach that far past their ends (``plan_segments``)."""
    cos_max = math.cos(math.radians(WALL_PAIR_MAX_ANGLE_DEG))
    for a, b in passages:
        width = float(np.linalg.norm(b - a))
        if width < MIN_WALL_M:
            continue
        d = (b - a) / width
        out: list[_Piece] = []
        for p in pieces:
            length = float(np.linalg.norm(p.b - p.a))
            u = (p.b - p.a) / length
            n = np.array([-u[1], u[0]])
            reach = p.thickness / 2 + OPENING_CUT_TOLERANCE_M
            if abs(float(u @ d)) < cos_max or max(abs(float((a - p.a) @ n)), abs(float((b - p.a) @ n))) > reach:
                out.append(p)
                continue
            h = p.thickness / 2
            t0, t1 = sorted((float((a - p.a) @ u), float((b - p.a) @ u)))
            if min(t1, length) - max(t0, 0.0) < MIN_WALL_M:
                out.append(p)
                continue
            for lo, hi in _subtract([(0.0, length)], [(t0 - h, t1 + h)]):
                if hi - lo >= MIN_WALL_M:
                    out.append(_Piece(p.a + lo * u, p.a + hi * u, p.thickness, p.rooms))
        pieces = out
    return pieces


def _place(
    kind: str,
    a: np.ndarray,
    b: np.ndarray,
    segments: Sequence[tuple[tuple[float, float], tuple[float, float]]],
    own: list[int],
) -> Opening | None:
    """The opening on the best wall of its own room, else on any wall."""
    for candidates in (own, None):
        opening = place_opening(
            kind, a, b, segments, candidates, MAX_OPENING_OFFSET_M, MAX_OPENING_ANGLE_DEG, is_open=kind == "door"
        )
        if opening is not None:
            return opening
    return None


def _dedupe_openings(openings: list[Opening], walls: Sequence[Wall]) -> list[Opening]:
    """One opening where the rooms on both sides of a wall list the same door (or window): same
    kind, parallel, at most ``DUPLICATE_MAX_DISTANCE_M`` apart, overlapping by half the shorter.
    The one on the thicker wall is kept, spanning both (clipped to its wall)."""
    order = sorted(range(len(openings)), key=lambda k: (-walls[openings[k].wall].thickness, k))
    kept: list[tuple[int, Opening]] = []
    for k in order:
        o = openings[k]
        for m, (first, q) in enumerate(kept):
            span = _duplicate_span(q, o, walls[q.wall])
            if span is not None:
                kept[m] = (min(first, k), Opening(q.kind, q.wall, span[0], span[1], q.is_open or o.is_open))
                break
        else:
            kept.append((k, o))
    return [o for _, o in sorted(kept, key=lambda item: item[0])]


def _duplicate_span(q: Opening, o: Opening, wall: Wall) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """The union of ``o`` with ``q`` along ``q``'s wall when ``o`` duplicates it, else None."""
    if q.kind != o.kind:
        return None
    p, end = np.asarray(wall.a), np.asarray(wall.b)
    length = float(np.linalg.norm(end - p))
    u = (end - p) / length
    oa, ob = np.asarray(o.a), np.asarray(o.b)
    if o.width < 1e-9 or abs(float((ob - oa) @ u)) / o.width < math.cos(math.radians(MAX_OPENING_ANGLE_DEG)):
        return None
    n = np.array([-u[1], u[0]])
    if max(abs(float((oa - p) @ n)), abs(float((ob - p) @ n))) > DUPLICATE_MAX_DISTANCE_M:
        return None
    q0, q1 = sorted((float((np.asarray(q.a) - p) @ u), float((np.asarray(q.b) - p) @ u)))
    o0, o1 = sorted((float((oa - p) @ u), float((ob - p) @ u)))
    if min(q1, o1) - max(q0, o0) < 0.5 * min(q1 - q0, o1 - o0):
        return None
    lo, hi = max(min(q0, o0), 0.0), min(max(q1, o1), length)
    return _pt(p + lo * u), _pt(p + hi * u)


# ------------------------------------------------------------------------------------ small helpers
def _subtract(intervals: list[tuple[float, float]], remove: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """``intervals`` minus the union of ``remove`` (1-D, closed intervals)."""
    out = list(intervals)
    for r0, r1 in remove:
        nxt: list[tuple[float, float]] = []
        for lo, hi in out:
            if r1 <= lo or r0 >= hi:
                nxt.append((lo, hi))
                continue
            if r0 > lo:
                nxt.append((lo, r0))
            if r1 < hi:
                nxt.append((r1, hi))
        out = nxt
    return out


def _ring_edges(points: np.ndarray, closed: bool) -> list[tuple[np.ndarray, np.ndarray]]:
    n = len(points)
    count = n if closed and n >= 3 else n - 1
    return [(points[k], points[(k + 1) % n]) for k in range(count)]


def _signed_area(points: np.ndarray) -> float:
    x, y = points[:, 0], points[:, 1]
    return float(0.5 * (x @ np.roll(y, -1) - y @ np.roll(x, -1)))


def _pt(p: np.ndarray) -> tuple[float, float]:
    return (float(p[0]), float(p[1]))


def _ring(points: np.ndarray) -> tuple[tuple[float, float], ...]:
    return tuple(_pt(p) for p in points)
