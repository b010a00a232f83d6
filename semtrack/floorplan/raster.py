"""Rasters of a floorplan on a ``Grid``: semantic classes, inside-home, room types, free space."""

from __future__ import annotations

import cv2
import numpy as np

from ..geometry import Grid
from ..semantics import ROOM_TYPES, RayClass
from .model import Floorplan

#: Value of free cells in the semantic raster (obstacle cells hold their RayClass id).
FREE = 255
_SHIFT = 4  # cv2 fixed-point bits: sub-cell precision of polygon vertices


def plan_grid(plan: Floorplan, resolution: float) -> Grid:
    """The grid a plan's banks and volumes use: its bounds plus one cell, at ``resolution``."""
    return Grid.covering(plan.bounds, resolution, margin=resolution)


def _to_px(grid: Grid, xy) -> np.ndarray:
    """Fixed-point (col, row) pixel coordinates of world points for cv2 (integers = centres)."""
    ij = grid.xy_to_ij_float(np.asarray(xy, dtype=np.float64))
    return np.round(ij[..., ::-1] * (1 << _SHIFT)).astype(np.int32)


def _fill(mask: np.ndarray, grid: Grid, polygon, value) -> None:
    cv2.fillPoly(mask, [_to_px(grid, polygon).reshape(-1, 1, 2)], value, lineType=cv2.LINE_8, shift=_SHIFT)


def rasterize_semantics(plan: Floorplan, grid: Grid) -> np.ndarray:
    """uint8 (H, W): RayClass id of the obstacle covering a cell (WALL, WINDOW, DOOR for closed
    doors), FREE elsewhere. Open doorways are free. Windows and doors are drawn over walls."""
    from .segments import plan_segments

    seg = plan_segments(plan)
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


def polygon_mask(grid: Grid, polygon) -> np.ndarray:
    """bool (H, W): cells whose centre is inside ``polygon`` ((N, 2) metres)."""
    out = np.zeros(grid.shape, np.uint8)
    _fill(out, grid, polygon, 1)
    return out.astype(bool)


def room_type_masks(plan: Floorplan, grid: Grid) -> np.ndarray:
    """bool (T, H, W) with T = len(ROOM_TYPES): cells inside a room of each type."""
    out = np.zeros((len(ROOM_TYPES), *grid.shape), np.uint8)
    for room in plan.rooms:
        _fill(out[ROOM_TYPES.index(room.type)], grid, room.polygon, 1)
    return out.astype(bool)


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
