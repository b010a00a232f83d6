"""Rasters of a floorplan on a ``Grid``: semantic classes, inside-home, rooms, free space.

Each function rasterises afresh. A run that needs several masks of one plan on one grid takes
them from ``semtrack.maps.PlanMaps``, which calls these functions once each and shares the
arrays; call them directly for a one-off picture or test.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike

from ..geometry import Grid
from ..semantics import ROOM_TYPES, RayClass
from .model import Floorplan
from .segments import Segments, plan_segments

#: Value of free cells in the semantic raster (obstacle cells hold their RayClass id).
FREE = 255
_SHIFT = 4  # cv2 fixed-point bits: sub-cell precision of polygon vertices


def plan_grid(plan: Floorplan, resolution: float) -> Grid:
    """The grid a plan's banks and volumes use: its bounds plus one cell, at ``resolution``."""
    return Grid.covering(plan.bounds, resolution, margin=resolution)


def _to_px(grid: Grid, xy: ArrayLike) -> np.ndarray:
    """Fixed-point (col, row) pixel coordinates of world points for cv2 (integers = centres)."""
    ij = grid.xy_to_ij_float(np.asarray(xy, dtype=np.float64))
    return np.round(ij[..., ::-1] * (1 << _SHIFT)).astype(np.int32)


def _fill(mask: np.ndarray, grid: Grid, polygon: ArrayLike, value: int) -> None:
    """Set the cells of ``mask`` whose centre is inside ``polygon`` ((N, 2) metres) to ``value``."""
    cv2.fillPoly(mask, [_to_px(grid, polygon).reshape(-1, 1, 2)], value, lineType=cv2.LINE_8, shift=_SHIFT)


def rasterize_semantics(plan: Floorplan | Segments, grid: Grid) -> np.ndarray:
    """uint8 (H, W): RayClass id of the obstacle covering a cell (WALL, WINDOW, DOOR for closed
    doors), FREE elsewhere. Open doorways are free. Windows and doors are drawn over walls.

    :param plan: the floorplan, or its ``plan_segments`` when already compiled.
    """
    seg = plan if isinstance(plan, Segments) else plan_segments(plan)
    out = np.full(grid.shape, FREE, dtype=np.uint8)
    for cls in (RayClass.WALL, RayClass.WINDOW, RayClass.DOOR):
        for quad in seg.pieces[seg.piece_class == cls]:
            _fill(out, grid, quad, int(cls))
            px = _to_px(grid, quad[[0, 1]]).reshape(-1, 1, 2)  # zero-thickness walls: a line
            cv2.polylines(out, [px], False, int(cls), 1, cv2.LINE_8, _SHIFT)
    return out


def inside_mask(plan: Floorplan, grid: Grid) -> np.ndarray:
    """bool (H, W): cell centre inside the home's outline (or the union of rooms)."""
    poly = plan.outline_polygon()
    out = np.zeros(grid.shape, np.uint8)
    for p in getattr(poly, "geoms", [poly]):
        if p.is_empty:
            continue
        _fill(out, grid, np.asarray(p.exterior.coords), 1)
        for hole in p.interiors:
            _fill(out, grid, np.asarray(hole.coords), 0)
    return out.astype(bool)


def polygon_mask(grid: Grid, polygon: ArrayLike) -> np.ndarray:
    """bool (H, W): cells whose centre is inside ``polygon`` ((N, 2) metres)."""
    out = np.zeros(grid.shape, np.uint8)
    _fill(out, grid, polygon, 1)
    return out.astype(bool)


def room_masks(plan: Floorplan, grid: Grid) -> np.ndarray:
    """bool (R, H, W) with R = len(plan.rooms): cells whose centre is inside each room, in the
    order of ``plan.rooms``. Rooms that share a wall may share the cells on it."""
    out = np.zeros((len(plan.rooms), *grid.shape), np.uint8)
    for r, room in enumerate(plan.rooms):
        _fill(out[r], grid, room.polygon, 1)
    return out.astype(bool)


def rooms_by_type(plan: Floorplan, masks: np.ndarray) -> np.ndarray:
    """bool (T, H, W) with T = len(ROOM_TYPES): the union, per room type, of the per-room masks
    ``masks`` (R, H, W) of ``plan.rooms`` (``room_masks``); no rasterising."""
    out = np.zeros((len(ROOM_TYPES), *masks.shape[1:]), bool)
    for room, mask in zip(plan.rooms, masks):
        out[ROOM_TYPES.index(room.type)] |= mask
    return out


def room_type_masks(plan: Floorplan, grid: Grid) -> np.ndarray:
    """bool (T, H, W) with T = len(ROOM_TYPES): cells inside a room of each type."""
    return rooms_by_type(plan, room_masks(plan, grid))


def obstacle_distance(free: np.ndarray, grid: Grid) -> np.ndarray:
    """float32 (H, W): metres from each free cell to the nearest cell that is not free."""
    return cv2.distanceTransform(free.astype(np.uint8), cv2.DIST_L2, 5) * np.float32(grid.resolution)


def with_clearance(free: np.ndarray, dist_m: np.ndarray, clearance: float, grid: Grid) -> np.ndarray:
    """The free cells at least ``clearance`` metres from any obstacle (``dist_m`` from
    ``obstacle_distance``)."""
    if clearance <= 0:
        return free
    return free & (dist_m >= clearance + grid.resolution / 2)


def free_space_mask(plan: Floorplan, grid: Grid, clearance: float = 0.0) -> np.ndarray:
    """bool (H, W): inside the home and at least ``clearance`` metres from any obstacle."""
    free = (rasterize_semantics(plan, grid) == FREE) & inside_mask(plan, grid)
    if clearance <= 0:
        return free
    return with_clearance(free, obstacle_distance(free, grid), clearance, grid)
