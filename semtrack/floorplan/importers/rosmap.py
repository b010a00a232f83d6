"""Import a ROS map_server occupancy map (a ``.yaml`` beside its ``.pgm``/``.png`` image).

Cells are classified as ROS does: occupancy p = (255 - value) / 255 (p = value / 255 when
``negate``), occupied when p > occupied_thresh, free when p < free_thresh, unknown otherwise.
The boundaries of the occupied regions become walls of thickness 0 (polylines through the
boundary cells' centres, simplified to about one cell); the largest free region becomes one
room of type "other"; the outline is the bounding rectangle of the known cells. Image row 0 is
the top of the map (largest y); ``origin`` [x, y, yaw] is the pose of the lower-left corner.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import TypedDict, TypeGuard

import cv2
import numpy as np
import yaml
from shapely.geometry import Polygon

from ...errors import FloorplanError
from ..model import Floorplan, Room
from ._common import WallSet, importer_error, largest_polygon, read_text, ring_points

#: Polyline simplification tolerance, in cells.
APPROX_TOLERANCE_CELLS = 1.0
#: Occupancy maps can cover a whole building or a warehouse.
MAX_EXTENT_M = 1000.0

_KIND = "rosmap"
_SUPPORTED_MODES = ("trinary", "scale")


class MapMeta(TypedDict):
    """The checked keys of a map_server yaml (``origin`` is x, y metres and yaw radians)."""

    image: str
    resolution: float
    origin: tuple[float, float, float]
    negate: bool
    occupied_thresh: float
    free_thresh: float


def import_rosmap(yaml_path: str | os.PathLike[str], scale: float | None = None) -> Floorplan:
    """Import a ROS map_server map.

    :param yaml_path: the map's ``.yaml`` (keys image, resolution, origin, occupied_thresh,
        free_thresh, negate, mode); ``image`` is relative to the yaml's folder.
    :param scale: metres per cell, overriding ``resolution``; None keeps it.
    :return: the validated plan, metres in the map frame.
    :raises FloorplanError: "rosmap: <reason>: <file>: <detail>".
    """
    yaml_path = Path(yaml_path)
    meta = _read_meta(yaml_path)
    resolution = meta["resolution"] if scale is None else _positive(yaml_path, "scale", scale)
    image_path = yaml_path.parent / meta["image"]
    occupied, free, known = classify_cells(_read_image(yaml_path, image_path), meta)
    if not known.any():
        raise importer_error(_KIND, "empty map", image_path, "every cell is unknown")
    height = occupied.shape[0]
    ox, oy, yaw = meta["origin"]
    c, s = math.cos(yaw), math.sin(yaw)

    def to_m(col: float, row: float) -> tuple[float, float]:
        # Cell (row, col) has its centre at (col + 0.5, height - row - 0.5) cells from the corner.
        x, y = float(col) * resolution, (height - float(row)) * resolution
        return (ox + c * x - s * y, oy + s * x + c * y)

    def centre(col: float, row: float) -> tuple[float, float]:
        return to_m(col + 0.5, row + 0.5)

    walls = WallSet(thickness=0.0)
    for contour in _contours(occupied, cv2.RETR_LIST):
        points = [centre(col, row) for col, row in contour]
        if len(points) == 2:  # a straight one-cell-wide run
            walls.add(*points)
        elif len(points) > 2:
            walls.add_ring(points)
    if not walls.segments:
        raise importer_error(_KIND, "no walls", image_path, "the map has no occupied cells")

    rooms: tuple[Room, ...] = ()
    room = _largest_region_polygon(free, centre)
    if room is not None:
        rooms = (Room(ring_points(room), "other", "free space"),)
    rows, cols = np.nonzero(known)
    r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
    outline = (to_m(c0, r1), to_m(c1, r1), to_m(c1, r0), to_m(c0, r0))
    try:
        return Floorplan(
            walls.walls(),
            (),
            rooms,
            outline,
            name=yaml_path.stem,
            source=f"rosmap:{yaml_path}",
            max_extent_m=MAX_EXTENT_M,
        )
    except FloorplanError as exc:
        raise importer_error(_KIND, "invalid plan", yaml_path, str(exc)) from None


def classify_cells(image: np.ndarray, meta: MapMeta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(occupied, free, known) boolean masks, shape (rows, cols), from an 8-bit map image."""
    value = image.astype(np.float64)
    p = value / 255.0 if meta["negate"] else (255.0 - value) / 255.0
    occupied = p > meta["occupied_thresh"]
    free = p < meta["free_thresh"]
    return occupied, free, occupied | free


def _contours(mask: np.ndarray, mode: int) -> list[np.ndarray]:
    """Simplified boundary polylines of the mask's regions, each (N, 2) as (col, row) cells."""
    found, _ = cv2.findContours(mask.astype(np.uint8), mode, cv2.CHAIN_APPROX_SIMPLE)
    return [cv2.approxPolyDP(c, APPROX_TOLERANCE_CELLS, True).reshape(-1, 2) for c in found]


def _largest_region_polygon(free: np.ndarray, centre: Callable[[float, float], tuple[float, float]]) -> Polygon | None:
    """The outer boundary of the largest 4-connected free region, as a valid polygon (metres)."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(free.astype(np.uint8), connectivity=4)
    if count < 2:
        return None
    biggest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    contours = _contours(labels == biggest, cv2.RETR_EXTERNAL)
    ring = max(contours, key=len)
    if len(ring) < 3:
        return None
    shape = Polygon([centre(col, row) for col, row in ring])
    if not shape.is_valid:
        shape = largest_polygon(shape.buffer(0))
    return None if shape is None or shape.area <= 0 else Polygon(shape.exterior)


def _read_meta(yaml_path: Path) -> MapMeta:
    """The map yaml, checked; parsed with ``yaml.safe_load`` (plain data, nothing executed)."""
    try:
        meta = yaml.safe_load(read_text(_KIND, yaml_path))
    except yaml.YAMLError as exc:
        raise importer_error(_KIND, "invalid YAML", yaml_path, str(exc).replace("\n", " ")) from None
    if not isinstance(meta, dict):
        raise importer_error(_KIND, "invalid YAML", yaml_path, "expected a mapping of map_server keys")

    def need(key: str) -> object:
        if key not in meta:
            raise importer_error(_KIND, "missing field", yaml_path, f"no '{key}' key")
        return meta[key]

    image = need("image")
    if not isinstance(image, str) or not image:
        raise importer_error(_KIND, "bad field", yaml_path, f"'image' must be a file name, got {image!r}")
    origin = need("origin")
    if not isinstance(origin, list) or len(origin) != 3 or not all(_is_number(v) and math.isfinite(v) for v in origin):
        raise importer_error(_KIND, "bad field", yaml_path, f"'origin' must be [x, y, yaw], got {origin!r}")
    mode = meta.get("mode", "trinary")
    if mode not in _SUPPORTED_MODES:
        raise importer_error(
            _KIND, "unsupported mode", yaml_path, f"mode {mode!r}; supported: {', '.join(_SUPPORTED_MODES)}"
        )
    negate = meta.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise importer_error(_KIND, "bad field", yaml_path, f"'negate' must be 0 or 1, got {negate!r}")
    occupied_thresh = _fraction(yaml_path, "occupied_thresh", need("occupied_thresh"))
    free_thresh = _fraction(yaml_path, "free_thresh", need("free_thresh"))
    if free_thresh > occupied_thresh:
        raise importer_error(
            _KIND, "bad field", yaml_path, f"free_thresh {free_thresh} exceeds occupied_thresh {occupied_thresh}"
        )
    return {
        "image": image,
        "resolution": _positive(yaml_path, "resolution", need("resolution")),
        "origin": (float(origin[0]), float(origin[1]), float(origin[2])),
        "negate": bool(negate),
        "occupied_thresh": occupied_thresh,
        "free_thresh": free_thresh,
    }


def _read_image(yaml_path: Path, image_path: Path) -> np.ndarray:
    if not image_path.is_file():
        raise importer_error(_KIND, "cannot read", yaml_path, f"its image {image_path} does not exist")
    image = cv2.imread(str(image_path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise importer_error(_KIND, "cannot read", image_path, "not an image OpenCV can decode")
    if image.ndim == 3:  # colour or grey + alpha: map_server uses the colour channels' mean
        image = image[..., :3].mean(axis=2)
    if image.dtype != np.uint8 and image.max() > 255:
        raise importer_error(_KIND, "unsupported image", image_path, f"{image.dtype} pixels; expected 8-bit")
    return image


def _is_number(v: object) -> TypeGuard[float]:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _positive(path: Path, key: str, value: object) -> float:
    if not _is_number(value) or not math.isfinite(value) or value <= 0:
        raise importer_error(_KIND, "bad field", path, f"'{key}' must be a positive number, got {value!r}")
    return float(value)


def _fraction(path: Path, key: str, value: object) -> float:
    if not _is_number(value) or not 0 <= value <= 1:
        raise importer_error(_KIND, "bad field", path, f"'{key}' must be a number in [0, 1], got {value!r}")
    return float(value)
