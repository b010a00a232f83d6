"""Import R2V vector floor plans (Liu et al., "Raster-to-Vector", ICCV 2017).

An R2V file has one tab-separated row per element, ``x_min y_min x_max y_max category dump1
dump2``, in pixels of the (absent) source image, image y pointing down. ``wall`` and ``door``
rows are segments from (x_min, y_min) to (x_max, y_max); doors lie on top of walls. Room-type
rows (``bedroom``, ``kitchen``, ...; see ``R2V_ROOM_MAP``) are small boxes inside their room;
icon rows (``toilet``, ``bathtub``, ``PS``, ...) are ignored.

Rooms are the faces of the wall graph: wall ends that nearly touch another wall are snapped
onto it, the walls are noded and polygonised, and each face takes the type of the label boxes
inside it ("other" when none). The outline is the union of the faces. Everything is computed
in pixels and converted at the end: x right, y flipped to point up, times the scale.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon, box

from ...errors import FloorplanError
from ...semantics import R2V_ROOM_MAP
from ..model import Floorplan, Opening, Room, Wall
from ._common import PointLike, Segment, importer_error, largest_polygon, place_opening, read_text, ring_points

logger = logging.getLogger(__name__)

#: Metres per pixel. R2V has no metric scale; measured over folders 00-07 (1,002 files,
#: 10,891 door rows): the median door segment is 47.0 px long, and a typical door is taken as
#: 0.8 m wide, so the scale is 0.8 / 47 = 0.01702 m/px (a 1,000 px plan is about 17 m).
DEFAULT_SCALE_M_PER_PX = 0.8 / 47.0
#: The source images have different resolutions (a file's median door is 24 px in some files
#: and 121 px in others, 5th to 95th percentile), so one global scale makes some homes tiny and
#: others huge. By default each file is scaled so that ITS median door is this wide (metres);
#: files with fewer than MIN_DOORS_FOR_OWN_SCALE doors use DEFAULT_SCALE_M_PER_PX.
TYPICAL_DOOR_WIDTH_M = 0.8
MIN_DOORS_FOR_OWN_SCALE = 3
#: Thickness given to every wall (metres); R2V walls are centrelines without thickness.
WALL_THICKNESS_M = 0.1
#: A wall end this close (px) to another wall is moved onto it, so that the faces close.
SNAP_TOLERANCE_PX = 4.0
#: A door belongs to a wall when both its ends are this close (px) to the wall's line.
DOOR_WALL_TOLERANCE_PX = 4.0
#: ... and it is parallel to the wall within this angle.
DOOR_WALL_MAX_ANGLE_DEG = 10.0
#: Faces smaller than this (px^2), or thinner than MIN_FACE_WIDTH_PX (2 * area / perimeter),
#: are slivers between nearly coincident walls, not rooms.
MIN_FACE_AREA_PX2 = 100.0
MIN_FACE_WIDTH_PX = 3.0
#: R2V coordinates are image pixels (at most about 1,900); far larger values are corrupt.
MAX_COORDINATE_PX = 1e6
#: Noding precision (px): wall ends snapped onto a wall are noded robustly at this grid.
NODING_GRID_PX = 0.01
#: When a face holds several labels, the first in this order names it: the room's main use
#: wins over what sits inside it (a closet or entrance area in a bedroom or corridor, a kitchen
#: corner of a living room).
LABEL_PRIORITY = (
    "living_room",
    "bedroom",
    "kitchen",
    "corridor",
    "bathroom",
    "restroom",
    "washing_room",
    "balcony",
    "entrance",
    "closet",
)

_KIND = "r2v"


@dataclass(frozen=True)
class R2VRow:
    """One element of an R2V file, in source pixels."""

    line: int
    category: str
    x_min: float
    y_min: float
    x_max: float
    y_max: float

    @property
    def segment(self) -> tuple[tuple[float, float], tuple[float, float]]:
        return (self.x_min, self.y_min), (self.x_max, self.y_max)


@dataclass(frozen=True)
class R2VReport:
    """What the import kept and dropped (counts)."""

    walls: int
    doors: int
    doors_dropped: int
    rooms: int
    rooms_unlabelled: int
    labels_unplaced: int
    outline_parts: int


def import_r2v(path: str | os.PathLike[str], scale: float | None = None) -> Floorplan:
    """Import an R2V ``.txt`` floor plan.

    :param path: the R2V file.
    :param scale: metres per source pixel; None scales the file so that its median door is
        ``TYPICAL_DOOR_WIDTH_M`` wide (``DEFAULT_SCALE_M_PER_PX`` if it has fewer than 3 doors).
    :return: the validated plan, metres, x right and y up.
    :raises FloorplanError: "r2v: <reason>: <file>: <detail>", reasons: cannot read, malformed
        row, no walls, no closed rooms, bad scale, invalid plan.
    """
    plan, report = import_r2v_with_report(path, scale)
    if report.doors_dropped:
        logger.info(
            "%s: dropped %d of %d doors that lie on no wall",
            path,
            report.doors_dropped,
            report.doors + report.doors_dropped,
        )
    return plan


def import_r2v_with_report(path: str | os.PathLike[str], scale: float | None = None) -> tuple[Floorplan, R2VReport]:
    """``import_r2v`` and the counts of what it kept and dropped."""
    path = Path(path)
    rows = read_r2v_rows(path)
    scale = _check_scale(path, scale) if scale is not None else _own_scale(rows)
    wall_rows = [r for r in rows if r.category == "wall"]
    walls_px = _unique_segments(snap_wall_ends(_segments(wall_rows), SNAP_TOLERANCE_PX))
    if not walls_px:
        detail = "the file has no 'wall' rows" if not wall_rows else "every wall has zero length"
        raise importer_error(_KIND, "no walls", path, detail)

    faces = wall_faces(walls_px)
    if not faces:
        raise importer_error(
            _KIND, "no closed rooms", path, f"the {len(walls_px)} walls enclose no face (open wall graph)"
        )
    labels = [r for r in rows if r.category in R2V_ROOM_MAP]
    face_labels, unplaced = label_faces(faces, labels)

    door_rows = [r for r in rows if r.category == "door"]
    placed = place_doors(_segments(door_rows), walls_px)
    dropped = len(door_rows) - sum(o is not None for o in placed)
    openings = list(dict.fromkeys(o for o in placed if o is not None))

    union = shapely.unary_union(faces)
    outline_px = largest_polygon(union)
    outline_parts = len(shapely.get_parts(union))
    y_ref = max(max(a[1], b[1]) for a, b in walls_px)

    def to_m(p: PointLike) -> tuple[float, float]:
        return (float(p[0]) * scale, (y_ref - float(p[1])) * scale)

    rooms = [
        Room(tuple(to_m(p) for p in ring_points(face)), _room_type(names), "+".join(names))
        for face, names in zip(faces, face_labels)
    ]
    try:
        plan = Floorplan(
            walls=tuple(Wall(to_m(a), to_m(b), WALL_THICKNESS_M) for a, b in walls_px),
            openings=tuple(Opening("door", o.wall, to_m(o.a), to_m(o.b), True) for o in openings),
            rooms=tuple(rooms),
            outline=tuple(to_m(p) for p in ring_points(outline_px)),
            name=f"{path.parent.name}/{path.stem}",
            source=f"r2v:{path}",
        )
    except FloorplanError as exc:
        raise importer_error(_KIND, "invalid plan", path, str(exc)) from None
    report = R2VReport(
        walls=len(plan.walls),
        doors=len(plan.openings),
        doors_dropped=dropped,
        rooms=len(rooms),
        rooms_unlabelled=sum(not n for n in face_labels),
        labels_unplaced=unplaced,
        outline_parts=outline_parts,
    )
    return plan, report


def read_r2v_rows(path: str | os.PathLike[str]) -> list[R2VRow]:
    """The rows of an R2V file; a row without 4 finite coordinates and a category is an error."""
    rows: list[R2VRow] = []
    for number, line in enumerate(read_text(_KIND, path).splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) < 5:
            raise importer_error(
                _KIND,
                "malformed row",
                path,
                f"line {number}: expected 'x_min y_min x_max y_max category ...', got {line!r:.80}",
            )
        try:
            coords = [float(v) for v in fields[:4]]
        except ValueError:
            raise importer_error(
                _KIND, "malformed row", path, f"line {number}: coordinates must be numbers, got {fields[:4]}"
            ) from None
        if not all(math.isfinite(c) and abs(c) <= MAX_COORDINATE_PX for c in coords):
            raise importer_error(
                _KIND,
                "malformed row",
                path,
                f"line {number}: coordinates must be finite and within +-{MAX_COORDINATE_PX:g} px, got {fields[:4]}",
            )
        rows.append(R2VRow(number, fields[4], *coords))
    return rows


def snap_wall_ends(segments: np.ndarray, tolerance: float) -> np.ndarray:
    """Move each wall end that lies within ``tolerance`` of another wall onto its nearest point.

    :param segments: walls, shape (N, 2, 2): N x (end a, end b) x (x, y), pixels.
    :return: the snapped walls, same shape (ends move one at a time, in order).
    """
    out = np.array(segments, dtype=np.float64).reshape(-1, 2, 2)
    for i in range(len(out)):
        for end in (0, 1):
            q, dist = _nearest_point_on_others(out, i, out[i, end])
            if 0.0 < dist <= tolerance:
                out[i, end] = q
    return out


def wall_faces(segments: Sequence[Segment]) -> list[Polygon]:
    """The bounded faces of the noded wall graph (slivers dropped), pixels."""
    lines = [LineString(s) for s in segments]
    noded = shapely.unary_union(lines, grid_size=NODING_GRID_PX)
    faces = []
    for face in shapely.get_parts(shapely.polygonize([noded])):
        if face.area < MIN_FACE_AREA_PX2 or 2 * face.area / face.length < MIN_FACE_WIDTH_PX:
            continue
        face = Polygon(face.exterior).simplify(0.0)  # drop holes and collinear noding points
        if face.is_valid and face.area > 0:
            faces.append(face)
    return faces


def label_faces(faces: list[Polygon], labels: list[R2VRow]) -> tuple[list[tuple[str, ...]], int]:
    """The R2V label categories in each face (ordered by LABEL_PRIORITY) and the number of labels
    in no face. A label box belongs to the face holding its centre, else to the face it overlaps most."""
    found: list[set[str]] = [set() for _ in faces]
    unplaced = 0
    for row in labels:
        rect = box(
            min(row.x_min, row.x_max), min(row.y_min, row.y_max), max(row.x_min, row.x_max), max(row.y_min, row.y_max)
        )
        centre = rect.centroid
        k = next((k for k, f in enumerate(faces) if f.contains(centre)), None)
        if k is None and rect.area > 0:
            overlaps = [f.intersection(rect).area for f in faces]
            k = int(np.argmax(overlaps)) if max(overlaps) > 0 else None
        if k is None:
            unplaced += 1
        else:
            found[k].add(row.category)
    order = {name: i for i, name in enumerate(LABEL_PRIORITY + tuple(R2V_ROOM_MAP))}
    return [tuple(sorted(s, key=lambda n: (order[n], n))) for s in found], unplaced


def place_doors(doors: np.ndarray, walls: Sequence[Segment]) -> list[Opening | None]:
    """Each door on the wall it overlaps most (pixels), or None when it lies on no wall."""
    return [
        place_opening(
            "door", a, b, walls, max_offset=DOOR_WALL_TOLERANCE_PX, max_angle_deg=DOOR_WALL_MAX_ANGLE_DEG, min_width=1.0
        )
        for a, b in doors
    ]


def _room_type(names: tuple[str, ...]) -> str:
    return R2V_ROOM_MAP[names[0]] if names else "other"


def _segments(rows: list[R2VRow]) -> np.ndarray:
    return np.array([r.segment for r in rows], dtype=np.float64).reshape(-1, 2, 2)  # N, 2 ends, xy


def _unique_segments(segments: np.ndarray) -> list[Segment]:
    """Segments without zero-length ones and exact duplicates (either direction), in order."""
    seen: set[Segment] = set()
    out: list[Segment] = []
    for ea, eb in segments:
        a, b = (float(ea[0]), float(ea[1])), (float(eb[0]), float(eb[1]))
        if a == b or (a, b) in seen or (b, a) in seen:
            continue
        seen.add((a, b))
        out.append((a, b))
    return out


def _nearest_point_on_others(segments: np.ndarray, i: int, p: np.ndarray) -> tuple[np.ndarray, float]:
    """The nearest point to p on any segment but the i-th, and its distance (inf if none)."""
    a, d = segments[:, 0], segments[:, 1] - segments[:, 0]  # N, 2
    length2 = np.einsum("nk,nk->n", d, d)
    t = np.einsum("nk,nk->n", p - a, d) / np.where(length2 > 0, length2, 1.0)
    q = a + np.clip(t, 0.0, 1.0)[:, None] * d  # N, 2
    dist = np.linalg.norm(q - p, axis=1)
    dist[i] = np.inf
    if len(dist) == 0 or not np.isfinite(dist.min()):
        return p, math.inf
    k = int(np.argmin(dist))
    return q[k], float(dist[k])


def _own_scale(rows: list[R2VRow]) -> float:
    """Metres per pixel that make this file's median door TYPICAL_DOOR_WIDTH_M wide."""
    widths = [math.dist(*r.segment) for r in rows if r.category == "door"]
    widths = [w for w in widths if w > 0]
    if len(widths) < MIN_DOORS_FOR_OWN_SCALE:
        return DEFAULT_SCALE_M_PER_PX
    return TYPICAL_DOOR_WIDTH_M / float(np.median(widths))


def _check_scale(path: Path, scale: float | None) -> float:
    if scale is None:
        return DEFAULT_SCALE_M_PER_PX
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not math.isfinite(scale) or scale <= 0:
        raise importer_error(
            _KIND, "bad scale", path, f"scale must be a positive number of metres per pixel, got {scale!r}"
        )
    return float(scale)
