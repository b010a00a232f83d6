"""The plain data that flows between semtrack's stages, below every package that uses it.

* ``Observation``: what a ray predictor (learned networks or the simulated sensor) outputs for
  one image. Ray order: ray 0 is the image's left column, ray R-1 its right column. Left to right
  in the image is *decreasing* angle relative to the heading (angles are counter-clockwise).
  Columns are spaced by arctan, as the paper's pinhole cameras are: the offset of column i is
  ``-arctan((i - (R-1)/2) / (R * F_W))`` with ``F_W = 1 / (2 tan(fov/2))``.
* ``Odometry``: relative SE(2) motion between two frames, into the tracker.
* ``Estimate``: the tracker's output for one frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import ObservationError, TrackingError
from .semantics import NUM_SEMANTIC_CLASSES, ROOM_TYPES

DEFAULT_NUM_RAYS = 40
DEFAULT_FOV_DEG = 80.0


def ray_angles(num_rays: int = DEFAULT_NUM_RAYS, fov_deg: float = DEFAULT_FOV_DEG) -> np.ndarray:
    """Angle of each ray relative to the heading, radians, shape (R,), left (positive) to right."""
    f_w = 1.0 / (2.0 * np.tan(np.deg2rad(fov_deg) / 2))
    i = np.arange(num_rays)
    return -np.arctan((i - (num_rays - 1) / 2) / (num_rays * f_w))


@dataclass(frozen=True)
class Observation:
    """One image's predicted rays.

    :param depth: (R,) metres, Euclidean along each ray (not planar depth).
    :param sem_probs: (R, C) class probabilities over WALL, WINDOW, DOOR; rows sum to one.
    :param room_probs: (T,) probabilities over ROOM_TYPES, or None.
    :param fov_deg: horizontal field of view; ray angles follow ``ray_angles``.
    :param depth_b: (R,) the spread of each depth ray: the scale b of a Laplace distribution of
        its log depth (a network's spread head, calibrated), or None.
    """

    depth: np.ndarray
    sem_probs: np.ndarray
    room_probs: np.ndarray | None = None
    fov_deg: float = DEFAULT_FOV_DEG
    depth_b: np.ndarray | None = None

    def __post_init__(self) -> None:
        depth = np.asarray(self.depth, dtype=np.float64)
        sem = np.asarray(self.sem_probs, dtype=np.float64)
        object.__setattr__(self, "depth", depth)
        object.__setattr__(self, "sem_probs", sem)
        if self.room_probs is not None:
            object.__setattr__(self, "room_probs", np.asarray(self.room_probs, dtype=np.float64))
        if self.depth_b is not None:
            object.__setattr__(self, "depth_b", np.asarray(self.depth_b, dtype=np.float64))
        self.validate()

    @property
    def num_rays(self) -> int:
        return self.depth.shape[0]

    @property
    def angles(self) -> np.ndarray:
        """Ray angles relative to the heading, (R,) radians."""
        return ray_angles(self.num_rays, self.fov_deg)

    @property
    def sem_labels(self) -> np.ndarray:
        """Deterministic argmax class per ray (ties go to the lower class id), (R,) int."""
        return np.argmax(self.sem_probs, axis=1)

    def validate(self, expected_rays: int | None = None) -> None:
        """Raise ObservationError naming the field that is wrong."""
        d, s = self.depth, self.sem_probs
        if d.ndim != 1 or d.shape[0] < 2:
            raise ObservationError(f"depth: expected shape (R,) with R >= 2 rays, got {d.shape}")
        if expected_rays is not None and d.shape[0] != expected_rays:
            raise ObservationError(f"depth: expected {expected_rays} rays, got {d.shape[0]}")
        bad = np.flatnonzero(~np.isfinite(d) | (d < 0))
        if bad.size:
            raise ObservationError(f"depth: ray {int(bad[0])} is {d[bad[0]]} (must be finite and >= 0 m)")
        if s.shape != (d.shape[0], NUM_SEMANTIC_CLASSES):
            raise ObservationError(f"sem_probs: expected shape ({d.shape[0]}, {NUM_SEMANTIC_CLASSES}), got {s.shape}")
        _check_distribution(s, "sem_probs")
        if self.room_probs is not None:
            r = self.room_probs
            if r.shape != (len(ROOM_TYPES),):
                raise ObservationError(f"room_probs: expected shape ({len(ROOM_TYPES)},), got {r.shape}")
            _check_distribution(r[None], "room_probs")
        if not (0 < self.fov_deg < 180):
            raise ObservationError(f"fov_deg: must be in (0, 180), got {self.fov_deg}")
        if self.depth_b is not None:
            b = self.depth_b
            if b.shape != d.shape:
                raise ObservationError(f"depth_b: expected shape {d.shape}, got {b.shape}")
            bad = np.flatnonzero(~np.isfinite(b) | (b <= 0))
            if bad.size:
                raise ObservationError(f"depth_b: ray {int(bad[0])} is {b[bad[0]]} (must be finite and > 0)")


def _check_distribution(p: np.ndarray, name: str, tol: float = 1e-3) -> None:
    if not np.all(np.isfinite(p)):
        raise ObservationError(f"{name}: contains NaN or infinite values")
    if np.any(p < -1e-9):
        raise ObservationError(f"{name}: negative probability {p.min():.4g}")
    sums = p.sum(axis=-1)
    bad = np.flatnonzero(np.abs(sums - 1) > tol)
    if bad.size:
        where = f"row {int(bad[0])} " if p.shape[0] > 1 else ""
        raise ObservationError(f"{name}: {where}sums to {sums[bad[0]]:.4f}, not 1")


@dataclass(frozen=True)
class Odometry:
    """Relative SE(2) motion between two frames, in the earlier frame's camera frame.

    :param delta: (3,) = (dx forward metres, dy left metres, dyaw radians).
    :param cov: (3, 3) covariance of delta, or None for the tracker's default noise model.
    """

    delta: np.ndarray
    cov: np.ndarray | None = None

    def __post_init__(self) -> None:
        d = np.asarray(self.delta, dtype=np.float64)
        object.__setattr__(self, "delta", d)
        if d.shape != (3,):
            raise TrackingError(f"odometry delta: expected shape (3,) = (dx, dy, dyaw), got {d.shape}")
        if not np.all(np.isfinite(d)):
            raise TrackingError(f"odometry delta: not finite ({d.tolist()})")
        if self.cov is not None:
            c = np.asarray(self.cov, dtype=np.float64)
            object.__setattr__(self, "cov", c)
            if c.shape != (3, 3) or not np.all(np.isfinite(c)):
                raise TrackingError(f"odometry cov: expected a finite (3, 3) matrix, got shape {c.shape}")


@dataclass
class Estimate:
    """The tracker's output for one frame.

    :param pose: (3,) x, y metres, yaw radians (map frame).
    :param cov: (3, 3) covariance of the pose (yaw in radians).
    :param modes: (K, 4) other hypotheses: x, y, yaw, probability mass.
    :param belief_xy: (H, W) belief over position (max over heading, normalised) on ``grid``,
        or None (particle filter without a raster).
    :param particles: (N, 3) particle poses, or None.
    :param weights: (N,) normalised particle weights, or None.
    """

    frame: int
    pose: np.ndarray
    cov: np.ndarray
    modes: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    belief_xy: np.ndarray | None = None
    particles: np.ndarray | None = None
    weights: np.ndarray | None = None


@dataclass
class Frame:
    """One step of a run, as a source yields it (a recording, a ROS 2 bag, a simulated walk).

    :param index: position in the recording's accepted frames (0, 1, ...).
    :param stamp_ns: log time of the frame, nanoseconds.
    :param odometry: ``Odometry`` since the previous *accepted* frame; None for the first.
    :param observation: ``Observation`` (rays) or None.
    :param image: decoded image (H, W, 3) uint8 **RGB** (semtrack's one channel order), or None.
    :param ground_truth: true (x, y, yaw) in the map frame, or None.
    :param odom_pose: integrated pose in the odometry frame, or None.
    :param sensor_stamp_ns: the producer's own stamp (ROS header stamp), or None.
    """

    index: int
    stamp_ns: int
    odometry: Odometry | None = None
    observation: Observation | None = None
    image: np.ndarray | None = None
    ground_truth: np.ndarray | None = None
    odom_pose: np.ndarray | None = None
    sensor_stamp_ns: int | None = None
