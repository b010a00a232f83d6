"""Conventions and the one world <-> cell mapping.

World frame: metres, x right, y up. Heading (yaw) counter-clockwise from +x, radians,
wrapped to [-pi, pi). Heading bin k of a volume with O bins is yaw = k * 2*pi / O.

Rasters, banks and volumes are arrays indexed ``[..., row, col]`` = ``[..., i, j]``: row i
grows with y (row 0 is the bottom of the plan), column j grows with x. ``Grid`` is the only
place that multiplies by the resolution.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import TypedDict

import numpy as np
from numpy.typing import ArrayLike

TWO_PI = 2.0 * np.pi


def wrap_angle(yaw_rad: ArrayLike) -> np.ndarray:
    """Wrap angles (scalar or array, radians) to [-pi, pi)."""
    return (np.asarray(yaw_rad) + np.pi) % TWO_PI - np.pi


def angle_diff(a_rad: ArrayLike, b_rad: ArrayLike) -> np.ndarray:
    """Signed smallest difference a - b, in [-pi, pi)."""
    return wrap_angle(np.asarray(a_rad) - np.asarray(b_rad))


def heading_bins(num_headings: int) -> np.ndarray:
    """Yaw of each heading bin, shape (O,), radians: bin k is k * 2*pi / O."""
    return np.arange(num_headings) * (TWO_PI / num_headings)


def compose(pose_a: ArrayLike, delta: ArrayLike) -> np.ndarray:
    """SE(2) composition a (+) delta for poses (..., 3) = (x, y, yaw); delta in a's frame."""
    a = np.asarray(pose_a, dtype=np.float64)
    d = np.asarray(delta, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * d[..., 0] - s * d[..., 1]
    y = a[..., 1] + s * d[..., 0] + c * d[..., 1]
    return np.stack([x, y, wrap_angle(a[..., 2] + d[..., 2])], axis=-1)


def between(pose_a: ArrayLike, pose_b: ArrayLike) -> np.ndarray:
    """Relative SE(2) motion from a to b, expressed in a's frame (a^-1 (+) b), shape (..., 3)."""
    a = np.asarray(pose_a, dtype=np.float64)
    b = np.asarray(pose_b, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[..., 2] - a[..., 2])], axis=-1)


def inverse(pose: ArrayLike) -> np.ndarray:
    """SE(2) inverse of poses (..., 3): inverse(a) (+) a = identity."""
    a = np.asarray(pose, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack([-(c * a[..., 0] + s * a[..., 1]), s * a[..., 0] - c * a[..., 1], wrap_angle(-a[..., 2])], axis=-1)


def interpolate_poses(stamps: ArrayLike, poses: ArrayLike, query: ArrayLike) -> np.ndarray:
    """Poses (Q, 3) of a track (stamps (N,), increasing; poses (N, 3)) at ``query`` times (Q,):
    linear in position and in yaw the short way round between neighbours; clamped to the first
    and last pose outside the track's time span. Stamps in any unit (integer ns are exact)."""
    t = np.asarray(stamps)
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    q = np.atleast_1d(np.asarray(query))
    if len(t) == 0:
        raise ValueError("interpolate_poses: empty track")
    # Relative to the first stamp, so float64 keeps integer nanoseconds exact.
    tr = (t - t[0]).astype(np.float64)
    qr = (q - t[0]).astype(np.float64)
    yaw = np.unwrap(p[:, 2])
    return np.column_stack([np.interp(qr, tr, p[:, 0]), np.interp(qr, tr, p[:, 1]), wrap_angle(np.interp(qr, tr, yaw))])


class GridDict(TypedDict):
    """``Grid.to_dict``'s JSON form."""

    origin_xy: list[float]
    resolution: float
    shape: list[int]


@dataclass(frozen=True)
class Grid:
    """A regular grid of square cells over the world frame.

    :param origin_xy: world (x, y) of the outer corner of cell (row 0, col 0), metres.
    :param resolution: cell size, metres.
    :param shape: (rows H, cols W).
    """

    origin_xy: tuple[float, float]
    resolution: float
    shape: tuple[int, int]

    def __post_init__(self) -> None:
        if not (self.resolution > 0 and np.isfinite(self.resolution)):
            raise ValueError(f"Grid resolution must be positive, got {self.resolution}")
        if len(self.shape) != 2 or min(self.shape) < 1:
            raise ValueError(f"Grid shape must be (rows, cols) >= 1, got {self.shape}")

    @classmethod
    def covering(cls, bounds_xy: Iterable[float], resolution: float, margin: float = 0.0) -> Grid:
        """The grid of cells of size ``resolution`` covering bounds (xmin, ymin, xmax, ymax)."""
        xmin, ymin, xmax, ymax = (float(v) for v in bounds_xy)
        xmin, ymin, xmax, ymax = xmin - margin, ymin - margin, xmax + margin, ymax + margin
        cols = max(1, int(np.ceil((xmax - xmin) / resolution - 1e-9)))
        rows = max(1, int(np.ceil((ymax - ymin) / resolution - 1e-9)))
        return cls((xmin, ymin), float(resolution), (rows, cols))

    @property
    def extent_xy(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the grid's area, metres."""
        x0, y0 = self.origin_xy
        return (x0, y0, x0 + self.shape[1] * self.resolution, y0 + self.shape[0] * self.resolution)

    @property
    def num_cells(self) -> int:
        return self.shape[0] * self.shape[1]

    def xy_to_ij(self, xy: ArrayLike) -> np.ndarray:
        """Integer cell index (row, col) of world points (..., 2); may lie outside the grid."""
        return np.floor(self.xy_to_ij_float(xy) + 0.5).astype(np.int64)

    def xy_to_ij_float(self, xy: ArrayLike) -> np.ndarray:
        """Continuous index (row, col) of world points (..., 2): integers at cell centres."""
        p = np.asarray(xy, dtype=np.float64)
        col = (p[..., 0] - self.origin_xy[0]) / self.resolution - 0.5
        row = (p[..., 1] - self.origin_xy[1]) / self.resolution - 0.5
        return np.stack([row, col], axis=-1)

    def ij_to_xy(self, ij: ArrayLike) -> np.ndarray:
        """World (x, y) of (possibly fractional) cell indices (..., 2) = (row, col)."""
        a = np.asarray(ij, dtype=np.float64)
        x = self.origin_xy[0] + (a[..., 1] + 0.5) * self.resolution
        y = self.origin_xy[1] + (a[..., 0] + 0.5) * self.resolution
        return np.stack([x, y], axis=-1)

    def contains_ij(self, ij: ArrayLike) -> np.ndarray:
        a = np.asarray(ij)
        return (a[..., 0] >= 0) & (a[..., 0] < self.shape[0]) & (a[..., 1] >= 0) & (a[..., 1] < self.shape[1])

    def cell_centers(self) -> np.ndarray:
        """World (x, y) of every cell centre, shape (H, W, 2)."""
        ii, jj = np.meshgrid(np.arange(self.shape[0]), np.arange(self.shape[1]), indexing="ij")
        return self.ij_to_xy(np.stack([ii, jj], axis=-1))

    def to_dict(self) -> GridDict:
        return {"origin_xy": list(self.origin_xy), "resolution": self.resolution, "shape": list(self.shape)}

    @classmethod
    def from_dict(cls, d: GridDict) -> Grid:
        (x0, y0), (rows, cols) = d["origin_xy"], d["shape"]
        return cls((float(x0), float(y0)), float(d["resolution"]), (int(rows), int(cols)))
