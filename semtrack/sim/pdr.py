"""Pedestrian dead reckoning: a phone's IMU as ``Odometry``.

Here because ``sim`` is the layer of odometry sources (``sim.odometry`` simulates a phone's, this
module computes one from real sensors); it imports only the data layer, numpy and scipy, never
``io`` (the trace reader hands it plain arrays), ``eval`` or ``cli``.

The three parts, each a plain function over arrays:

1. **Steps** (``detect_steps``): the accelerometer magnitude ``|a|`` resampled to ``rate_hz``,
   band-passed (Butterworth, ``band_hz``, zero phase) and searched for peaks above
   ``min_peak_mps2`` at least ``min_step_interval_s`` apart (a human does not step faster than
   ~3.3 steps/s). Each peak is one step.
2. **Step length** (Weinberg 2002): ``L = K * (a_max - a_min) ** 0.25`` with ``a_max``/``a_min``
   the extremes of the band-passed magnitude between the step's neighbouring troughs (its own
   half periods on either side), clipped to ``step_length_m``. ``K = 0.4`` metres per
   (m/s^2)^0.25, the Weinberg constant of the competition's own baseline
   (``compute_f.compute_stride_length`` in ``location-competition/indoor-location-competition-20``);
   it is not fitted to the walks semtrack is evaluated on.
3. **Heading** (``device_heading``): the Android rotation vector (device -> East-North-Up) gives
   the yaw of the phone's long axis (+y, the top edge, which points forward when the phone is
   held flat in front of the body): ``atan2(R[1,1], R[0,1])``, counter-clockwise from East, the
   convention of semtrack's world frame when the map's x is East and y North. The fused rotation
   vector drifts slowly indoors (magnetic disturbance); the constant part of the offset between
   this heading and the map is *not* corrected here: an odometry-only replay starts its filter
   with a uniform heading at the first position and lets the map select it (see ``runs.replay``).
   ``heading_source="gyroscope"`` integrates the gyroscope's rate about the world's vertical
   instead (the gravity direction from the accelerometer, low-passed), which has no magnetic
   disturbance but drifts with the gyroscope's bias.

``pdr_track`` puts it together: positions at the step times (each step moves ``L`` along the
heading at that step), linear in time in between, the heading continuous; ``frames_odometry``
samples that track at given frame times and returns one ``Odometry`` per frame (motion since the
previous frame, in the previous frame's body frame, with a covariance from ``PdrConf``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..config import coerce
from ..errors import TrackingError
from ..geometry import between
from ..types import Odometry

GRAVITY_MPS2 = 9.80665


@dataclass(frozen=True)
class PdrConf:
    """Settings of the dead reckoning (see the module docstring).

    :param rate_hz: the accelerometer magnitude is resampled to this rate before filtering.
    :param band_hz: band-pass of the magnitude (low, high), Hz: walking cadence is 1.4-2.3 Hz.
    :param filter_order: Butterworth order (applied forwards and backwards).
    :param min_peak_mps2: a step's band-passed peak must exceed this, m/s^2.
    :param min_step_interval_s: minimum time between two steps, seconds.
    :param weinberg_k: Weinberg's K, metres per (m/s^2)^(1/4).
    :param step_length_m: (min, max) clip of a step's length, metres.
    :param heading_source: ``rotation_vector`` or ``gyroscope``.
    :param sigma_step_m: odometry covariance: standard deviation of the distance walked per
        metre, as a fraction (step-length model error).
    :param sigma_xy_floor_m: its floor per frame, metres.
    :param sigma_yaw_rad_per_s: heading noise per second (rotation-vector jitter and slow drift).
    :param sigma_turn_m: position error per sqrt(radian) turned, metres: steps detected while the
        walker turns on the spot are counted as walking forward (about two false steps of
        0.4-0.5 m in a half turn); the odometry-only tracker's ``DriftMotionConf.sigma_xy_rot``.
    """

    rate_hz: float = 50.0
    band_hz: tuple[float, float] = (0.5, 3.0)
    filter_order: int = 2
    min_peak_mps2: float = 0.6
    min_step_interval_s: float = 0.3
    weinberg_k: float = 0.4
    step_length_m: tuple[float, float] = (0.3, 1.2)
    heading_source: str = "rotation_vector"
    sigma_step_m: float = 0.1
    sigma_xy_floor_m: float = 0.02
    sigma_yaw_rad_per_s: float = 0.02
    sigma_turn_m: float = 0.3

    def __post_init__(self) -> None:
        lo, hi = self.band_hz
        if not (0 < lo < hi < self.rate_hz / 2):
            raise TrackingError(f"PdrConf.band_hz: need 0 < low < high < rate_hz / 2, got {self.band_hz}")
        if self.heading_source not in ("rotation_vector", "gyroscope"):
            raise TrackingError(
                f"PdrConf.heading_source: 'rotation_vector' or 'gyroscope', got {self.heading_source!r}"
            )
        if not (self.weinberg_k > 0 and self.min_step_interval_s > 0 and self.step_length_m[0] > 0):
            raise TrackingError("PdrConf: weinberg_k, min_step_interval_s and step lengths must be positive")


@dataclass(frozen=True)
class Steps:
    """Detected steps: ``t_s`` (S,) seconds (the accelerometer's clock), ``length_m`` (S,),
    ``peak_mps2`` (S,) and ``range_mps2`` (S,) = a_max - a_min of the band-passed magnitude."""

    t_s: np.ndarray
    length_m: np.ndarray
    peak_mps2: np.ndarray
    range_mps2: np.ndarray


def _check_samples(t_s: ArrayLike, values: ArrayLike, k: int, what: str) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t_s, dtype=np.float64).reshape(-1)
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 2 or v.shape[0] != len(t) or v.shape[1] < k:
        raise TrackingError(f"pdr: {what}: expected ({len(t)}, {k}) samples, got {v.shape}")
    if len(t) < 2:
        raise TrackingError(f"pdr: {what}: at least 2 samples needed, got {len(t)}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v[:, :k]))):
        raise TrackingError(f"pdr: {what}: NaN or infinite samples")
    if np.any(np.diff(t) < 0):
        raise TrackingError(f"pdr: {what}: times go backwards")
    return t, v[:, :k]


def detect_steps(t_s: ArrayLike, acc: ArrayLike, conf: PdrConf | dict[str, object] | None = None) -> Steps:
    """Steps in an accelerometer stream (``t_s`` (N,) seconds, ``acc`` (N, 3) m/s^2)."""
    from scipy.signal import butter, find_peaks, sosfiltfilt

    conf = coerce(PdrConf, conf, "pdr")
    t, a = _check_samples(t_s, acc, 3, "accelerometer")
    if t[-1] - t[0] < 1.0:
        return Steps(*(np.zeros(0) for _ in range(4)))
    grid = np.arange(t[0], t[-1], 1.0 / conf.rate_hz)
    mag = np.interp(grid, t, np.linalg.norm(a, axis=1)) - GRAVITY_MPS2
    sos = butter(conf.filter_order, conf.band_hz, btype="bandpass", fs=conf.rate_hz, output="sos")
    padlen = min(len(grid) - 1, 3 * (2 * len(sos) + 1))
    f = sosfiltfilt(sos, mag, padlen=padlen)
    distance = max(1, int(round(conf.min_step_interval_s * conf.rate_hz)))
    peaks, _ = find_peaks(f, height=conf.min_peak_mps2, distance=distance)
    if len(peaks) == 0:
        return Steps(*(np.zeros(0) for _ in range(4)))
    # a_max - a_min over the step: from the middle between the previous peak and this one to the
    # middle between this one and the next (one step period around the peak).
    edges = np.concatenate([[max(0, peaks[0] - distance)], (peaks[1:] + peaks[:-1]) // 2, [peaks[-1] + distance]])
    rng = np.array([np.ptp(f[edges[k] : min(len(f), edges[k + 1] + 1)]) for k in range(len(peaks))])
    lo, hi = conf.step_length_m
    length = np.clip(conf.weinberg_k * np.maximum(rng, 0.0) ** 0.25, lo, hi)
    return Steps(grid[peaks], length, f[peaks], rng)


def rotation_matrices(rv: ArrayLike) -> np.ndarray:
    """(N, 3, 3) device -> world rotations of Android rotation vectors (N, 3) (x, y, z of a unit
    quaternion, w >= 0 implied) or (N, 4) with w."""
    q = np.asarray(rv, dtype=np.float64)
    x, y, z = q[:, 0], q[:, 1], q[:, 2]
    w = q[:, 3] if q.shape[1] >= 4 else np.sqrt(np.clip(1.0 - x * x - y * y - z * z, 0.0, 1.0))
    n = np.sqrt(w * w + x * x + y * y + z * z)
    n[n == 0] = 1.0
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=-2,
    )


def device_heading(rv: ArrayLike) -> np.ndarray:
    """(N,) yaw of the phone's +y axis in East-North-Up, radians CCW from East (unwrapped)."""
    r = rotation_matrices(rv)
    return np.unwrap(np.arctan2(r[:, 1, 1], r[:, 0, 1]))


def gyro_heading(t_s: ArrayLike, gyro: ArrayLike, t_acc: ArrayLike, acc: ArrayLike, start: float = 0.0) -> np.ndarray:
    """(N,) heading at the gyroscope's times from its rate about the vertical (the gravity
    direction, the accelerometer low-passed to 0.3 Hz), integrated from ``start``; unwrapped."""
    from scipy.signal import butter, sosfiltfilt

    t, g = _check_samples(t_s, gyro, 3, "gyroscope")
    ta, a = _check_samples(t_acc, acc, 3, "accelerometer")
    fs = max(1.0, (len(ta) - 1) / max(ta[-1] - ta[0], 1e-9))
    sos = butter(2, min(0.3, 0.45 * fs), btype="low", fs=fs, output="sos")
    grav = sosfiltfilt(sos, a, axis=0, padlen=min(len(ta) - 1, 15))
    up = np.column_stack([np.interp(t, ta, grav[:, k]) for k in range(3)])
    up /= np.maximum(np.linalg.norm(up, axis=1, keepdims=True), 1e-9)
    rate = np.einsum("ij,ij->i", g, up)  # rad/s about world up (counter-clockwise seen from above)
    dt = np.diff(t, prepend=t[0])
    return start + np.cumsum(0.5 * (rate + np.concatenate([[rate[0]], rate[:-1]])) * dt)


@dataclass(frozen=True)
class PdrTrack:
    """A dead-reckoned track in the heading source's frame (East-North-Up for the rotation
    vector), starting at (0, 0): ``t_s`` (M,) knots (start, each step, end), ``xy`` (M, 2),
    the heading function's samples ``heading_t_s`` (K,), ``heading`` (K,) unwrapped, and the
    ``steps``."""

    t_s: np.ndarray
    xy: np.ndarray
    heading_t_s: np.ndarray
    heading: np.ndarray
    steps: Steps

    def poses(self, t_s: ArrayLike) -> np.ndarray:
        """(T, 3) poses at times ``t_s`` (clamped to the track's span): position linear between
        step knots, heading interpolated."""
        t = np.asarray(t_s, dtype=np.float64).reshape(-1)
        x = np.interp(t, self.t_s, self.xy[:, 0])
        y = np.interp(t, self.t_s, self.xy[:, 1])
        yaw = np.interp(t, self.heading_t_s, self.heading)
        return np.column_stack([x, y, yaw])

    @property
    def distance_m(self) -> float:
        return float(self.steps.length_m.sum())


def pdr_track(
    t_acc: ArrayLike,
    acc: ArrayLike,
    t_rv: ArrayLike | None = None,
    rv: ArrayLike | None = None,
    conf: PdrConf | dict[str, object] | None = None,
    *,
    t_gyro: ArrayLike | None = None,
    gyro: ArrayLike | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
) -> PdrTrack:
    """Dead-reckon: steps from the accelerometer, heading from the rotation vector (or the
    gyroscope, ``conf.heading_source``). Times in seconds on one clock. The track starts at (0, 0)
    at ``start_s`` (default: the first accelerometer sample) and ends at ``end_s``."""
    conf = coerce(PdrConf, conf, "pdr")
    ta, a = _check_samples(t_acc, acc, 3, "accelerometer")
    steps = detect_steps(ta, a, conf)
    if conf.heading_source == "gyroscope":
        if t_gyro is None or gyro is None:
            raise TrackingError("pdr: heading_source 'gyroscope' needs gyroscope samples")
        th, _ = _check_samples(t_gyro, gyro, 3, "gyroscope")
        start = float(device_heading(np.asarray(rv, dtype=np.float64)[:1])[0]) if rv is not None else 0.0
        heading = gyro_heading(th, gyro, ta, a, start)
    else:
        if t_rv is None or rv is None:
            raise TrackingError("pdr: heading_source 'rotation_vector' needs rotation-vector samples")
        th, q = _check_samples(t_rv, rv, 3, "rotation vector")
        heading = device_heading(q)
    t0 = float(ta[0] if start_s is None else start_s)
    t1 = float(ta[-1] if end_s is None else end_s)
    keep = (steps.t_s > t0) & (steps.t_s <= t1)
    st = Steps(steps.t_s[keep], steps.length_m[keep], steps.peak_mps2[keep], steps.range_mps2[keep])
    yaw = np.interp(st.t_s, th, heading)
    d = np.column_stack([np.cos(yaw), np.sin(yaw)]) * st.length_m[:, None]
    xy = np.vstack([[0.0, 0.0], np.cumsum(d, axis=0)])
    knots = np.concatenate([[t0], st.t_s])
    if t1 > knots[-1]:
        knots = np.concatenate([knots, [t1]])
        xy = np.vstack([xy, xy[-1:]])
    return PdrTrack(knots, xy, th, heading, st)


def frames_odometry(
    track: PdrTrack, frame_t_s: ArrayLike, conf: PdrConf | dict[str, object] | None = None
) -> list[Odometry | None]:
    """One ``Odometry`` per frame time (None for the first): the track's motion since the
    previous frame in that frame's body frame (dx forward, dy left, dyaw), with a diagonal
    covariance ``(sigma_step_m * d + floor)^2`` in x and y and ``sigma_yaw_rad_per_s^2 * dt`` in yaw."""
    conf = coerce(PdrConf, conf, "pdr")
    t = np.asarray(frame_t_s, dtype=np.float64).reshape(-1)
    if len(t) and (not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0)):
        raise TrackingError("pdr: frame times must be finite and increasing")
    poses = track.poses(t)
    out: list[Odometry | None] = [None] if len(t) else []
    for k in range(1, len(t)):
        delta = between(poses[k - 1], poses[k])
        dist = math.hypot(float(delta[0]), float(delta[1]))
        s_xy = conf.sigma_step_m * dist + conf.sigma_xy_floor_m
        s_yaw2 = conf.sigma_yaw_rad_per_s**2 * max(float(t[k] - t[k - 1]), 1e-3)
        out.append(Odometry(delta, np.diag([s_xy**2, s_xy**2, s_yaw2])))
    return out
