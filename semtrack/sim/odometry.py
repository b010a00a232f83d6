"""Odometry for simulated walks: a drift model of phone visual-inertial odometry, odometry taken
from recorded trajectories, and the drift model's calibration against real estimator vs
ground-truth pairs.

Drift model (``DriftModel``), per frame step k with true relative motion (dx, dy, dyaw) in the
previous camera frame and step length t = |(dx, dy)|, duration dt:

* scale error: (dx, dy) *= 1 + s, with s ~ N(0, scale_std^2) drawn once per walk (monocular
  VIO's scale is off by a roughly constant factor);
* heading-bias drift: dyaw += b_k dt, the yaw-rate bias b_0 ~ N(0, yaw_bias_std^2) random-walking
  with b_k = b_{k-1} + N(0, yaw_bias_walk^2 dt) (gyro bias the VIO does not fully observe);
* white noise: dx, dy += N(0, trans_noise^2 t + trans_noise0^2) each, dyaw += N(0,
  yaw_noise^2 t + yaw_noise0^2 + (yaw_scale_noise dyaw)^2).

The defaults give a median end-point error of about 2 % of the distance travelled over 10-50 m
of walking (``drift_stats``), the usual figure for phone VIO (ARKit / ARCore); ``calibrate_drift``
measures the same statistics on real pairs (see ``semtrack eval track`` documentation and the
module's ``__main__``-less helpers for numbers) and fits the parameters.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import ClassVar, TypedDict

import numpy as np
from numpy.typing import ArrayLike

from ..config import NON_NEGATIVE, Range, check_ranges
from ..errors import SemtrackError
from ..geometry import between, compose, interpolate_poses, wrap_angle
from ..types import Odometry


@dataclass(frozen=True)
class DriftConf:
    """Parameters of ``DriftModel`` (see the module docstring).

    :param scale_std: per-walk scale error std (fraction).
    :param yaw_bias_std: initial yaw-rate bias std, rad/s.
    :param yaw_bias_walk: bias random walk, rad/s per sqrt(s).
    :param trans_noise: white translation noise, m per sqrt(m) travelled.
    :param trans_noise0: white translation noise per step, m.
    :param yaw_noise: white heading noise, rad per sqrt(m) travelled.
    :param yaw_noise0: white heading noise per step, rad.
    :param yaw_scale_noise: heading noise per radian turned (gyro scale error), rad/rad.
    """

    scale_std: float = 0.012
    yaw_bias_std: float = 0.0015
    yaw_bias_walk: float = 0.0003
    trans_noise: float = 0.008
    trans_noise0: float = 0.002
    yaw_noise: float = 0.003
    yaw_noise0: float = 0.001
    yaw_scale_noise: float = 0.01

    #: Every parameter is a non-negative noise level (``config.check_ranges``).
    RANGES: ClassVar[dict[str, Range]] = dict.fromkeys(
        ("scale_std", "yaw_bias_std", "yaw_bias_walk", "trans_noise", "trans_noise0", "yaw_noise", "yaw_noise0",
         "yaw_scale_noise"),
        NON_NEGATIVE,
    )  # fmt: skip

    def __post_init__(self) -> None:
        check_ranges(self)

    def scaled(self, factor: float) -> DriftConf:
        """Every noise parameter multiplied by ``factor`` (0 = perfect odometry)."""
        return DriftConf(*(float(getattr(self, f.name)) * factor for f in dataclasses.fields(self)))


class DriftModel:
    """Noisy odometry increments from ground-truth poses.

    :param conf: ``DriftConf`` or dict of overrides.
    :param seed: seed of the model's numpy Generator (per-walk scale and bias are drawn at
        construction; use one model per walk).
    """

    def __init__(self, conf: DriftConf | dict[str, object] | None = None, seed: int = 0) -> None:
        from ..config import coerce

        self.conf = coerce(DriftConf, conf, "drift")
        self.rng = np.random.default_rng(seed)
        self.scale = 1.0 + self.rng.standard_normal() * self.conf.scale_std
        self.bias = self.rng.standard_normal() * self.conf.yaw_bias_std

    def step_cov(self, delta: Sequence[float] | np.ndarray, dt: float) -> np.ndarray:
        """(3, 3) diagonal covariance of one increment under this model (for the filters)."""
        c = self.conf
        t = float(np.hypot(delta[0], delta[1]))
        vx = (c.scale_std * delta[0]) ** 2 + c.trans_noise**2 * t + c.trans_noise0**2
        vy = (c.scale_std * delta[1]) ** 2 + c.trans_noise**2 * t + c.trans_noise0**2
        vyaw = (c.yaw_bias_std * dt) ** 2 + c.yaw_noise**2 * t + c.yaw_noise0**2 + (c.yaw_scale_noise * delta[2]) ** 2
        return np.diag([vx, vy, vyaw])

    def corrupt(self, delta: ArrayLike, dt: float) -> np.ndarray:
        """One noisy increment for a true increment ``delta`` (3,) taking ``dt`` seconds."""
        c, rng = self.conf, self.rng
        d = np.asarray(delta, dtype=np.float64)
        t = float(np.hypot(d[0], d[1]))
        self.bias += rng.standard_normal() * c.yaw_bias_walk * math.sqrt(max(dt, 0.0))
        sxy = math.sqrt(c.trans_noise**2 * t + c.trans_noise0**2)
        syaw = math.sqrt(c.yaw_noise**2 * t + c.yaw_noise0**2 + (c.yaw_scale_noise * d[2]) ** 2)
        out = np.empty(3)
        out[:2] = d[:2] * self.scale + rng.standard_normal(2) * sxy
        out[2] = wrap_angle(d[2] + self.bias * dt + rng.standard_normal() * syaw)
        return out

    def odometry(self, poses: ArrayLike, stamps_s: ArrayLike | None = None, with_cov: bool = True) -> list[Odometry]:
        """Noisy ``Odometry`` increments between consecutive ground-truth poses (T, 3) -> T - 1.

        :param stamps_s: (T,) times (default 0.5 s apart), for the bias drift.
        """
        p = np.asarray(poses, dtype=np.float64)
        T = len(p)
        stamps = np.arange(T) * 0.5 if stamps_s is None else np.asarray(stamps_s, dtype=np.float64)
        out: list[Odometry] = []
        for k in range(1, T):
            true = between(p[k - 1], p[k])
            dt = float(stamps[k] - stamps[k - 1])
            noisy = self.corrupt(true, dt)
            out.append(Odometry(noisy, self.step_cov(true, dt) if with_cov else None))
        return out


def integrate(start: ArrayLike, increments: Iterable[Odometry | ArrayLike]) -> np.ndarray:
    """Dead reckoning: poses (T, 3) from a start pose and T - 1 increments (arrays or Odometry)."""
    out = [np.asarray(start, dtype=np.float64)]
    for inc in increments:
        d = inc.delta if isinstance(inc, Odometry) else inc
        out.append(compose(out[-1], d))
    return np.stack(out)


def odometry_from_poses(poses: ArrayLike, cov: np.ndarray | None = None) -> list[Odometry]:
    """Exact increments between consecutive SE(2) poses (T, 3) (e.g. a recorded VIO track)."""
    p = np.asarray(poses, dtype=np.float64)
    return [Odometry(between(p[k - 1], p[k]), cov) for k in range(1, len(p))]


def resample_se2(stamps_s: ArrayLike, poses: ArrayLike, new_stamps_s: ArrayLike) -> np.ndarray:
    """SE(2) poses (N, 3) at times ``new_stamps_s`` by linear interpolation (heading unwrapped)."""
    stamps = np.asarray(stamps_s, dtype=np.float64)
    if len(stamps) < 2:
        raise SemtrackError("resample_se2: need at least two poses")
    return interpolate_poses(stamps, poses, np.asarray(new_stamps_s, dtype=np.float64))


def odometry_from_tum(
    path: str | os.PathLike[str],
    frame_dt_s: float = 0.5,
    up: str | ArrayLike = "auto",
    forward: str | ArrayLike = "z",
    body_up: str | ArrayLike = "-y",
    max_frames: int | None = None,
) -> tuple[np.ndarray, list[Odometry]]:
    """Odometry every ``frame_dt_s`` from a recorded TUM trajectory, projected on its floor plane.

    :returns: (stamps_s (T,), T - 1 increments). For TUM-VI VIO estimates pass ``up="z"``
        (gravity-aligned world) and ``forward="x"``.
    """
    from ..io.tum import project_to_se2, read_tum

    stamps, poses = project_to_se2(read_tum(path), up=up, forward=forward, body_up=body_up)
    new = np.arange(stamps[0], stamps[-1], frame_dt_s)
    if max_frames:
        new = new[:max_frames]
    return new - new[0], odometry_from_poses(resample_se2(stamps, poses, new))


# ----------------------------------------------------------------------------- calibration
class RelativeErrors(TypedDict):
    """``relative_errors``' result: the number of segments and an array per error kind."""

    count: int
    trans_err_pct: np.ndarray
    yaw_err_deg_per_m: np.ndarray
    yaw_rate_err_deg_s: np.ndarray
    scale_err: np.ndarray


def relative_errors(gt: ArrayLike, est: ArrayLike, stamps_s: ArrayLike, segment_m: float) -> RelativeErrors:
    """Relative-pose errors of ``est`` against ``gt`` (both (N, 3), associated row by row) over
    segments of ``segment_m`` metres of ground-truth travel (KITTI-style drift metric).

    :returns: dict with arrays per segment: ``trans_err_pct`` (|position error| / segment length,
        %), ``yaw_err_deg_per_m``, ``scale_err`` (|est displacement| / |gt displacement| - 1),
        ``yaw_rate_err_deg_s`` (heading error / segment duration), and ``count``.
    """
    g = np.asarray(gt, dtype=np.float64)
    e = np.asarray(est, dtype=np.float64)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(g[:, :2], axis=0), axis=1))])
    j = np.searchsorted(s, s + segment_m)
    i = np.flatnonzero(j < len(s))
    # One segment start every ~segment_m / 4 of travel, so segments overlap but are not all alike.
    step = max(1, int(len(i) / max(1.0, 4 * s[-1] / segment_m)))
    i = i[::step]
    j = j[i]
    rg = between(g[i], g[j])
    re = between(e[i], e[j])
    err = between(rg, re)
    seg_len = s[j] - s[i]
    disp_g = np.linalg.norm(rg[:, :2], axis=1)
    disp_e = np.linalg.norm(re[:, :2], axis=1)
    ok = disp_g > 0.25 * segment_m  # skip segments that come back to their start
    dur = np.maximum(np.asarray(stamps_s, dtype=np.float64)[j] - np.asarray(stamps_s, dtype=np.float64)[i], 1e-9)
    return {
        "count": int(len(i)),
        "trans_err_pct": 100 * np.linalg.norm(err[:, :2], axis=1) / seg_len,
        "yaw_err_deg_per_m": np.degrees(np.abs(err[:, 2])) / seg_len,
        "yaw_rate_err_deg_s": np.degrees(np.abs(err[:, 2])) / dur,
        "scale_err": (disp_e[ok] / disp_g[ok]) - 1.0,
    }


def calibrate_drift(
    estimate_tum: str | os.PathLike[str],
    groundtruth_tum: str | os.PathLike[str],
    segments_m: Sequence[float] = (0.5, 1.0, 2.0, 4.0),
    max_diff_s: float = 0.02,
    forward: str = "z",
    body_up: str = "-y",
) -> dict[str, object]:
    """Measure an estimator's drift against ground truth and fit ``DriftConf`` to it.

    Both TUM files are read, associated by timestamp (``max_diff_s``), projected on their own
    floor planes (``project_to_se2``: the floor normal is the mean of the camera's up axis, so
    the estimator's arbitrary world frame does not matter) and compared with ``relative_errors``
    over segments of each length in ``segments_m``.

    :returns: dict: ``pairs``, ``duration_s``, ``gt_length_m``, ``segments`` {length: {median and
        mean of trans_err_pct, yaw_err_deg_per_m, yaw_rate_err_deg_s, scale_err std, count}},
        and ``fit`` (a dict of DriftConf fields: scale_std from the spread of the scale error over
        the longest segments, yaw_bias_std from the heading-rate error, trans_noise from the
        shortest segments' translation error).
    """
    from ..io.tum import associate, project_to_se2, read_tum

    est3 = read_tum(estimate_tum)
    gt3 = read_tum(groundtruth_tum)
    ia, ib = associate(est3.stamps_s, gt3.stamps_s, max_diff_s)
    if len(ia) < 10:
        raise SemtrackError(f"calibrate_drift: only {len(ia)} timestamps of {estimate_tum} match {groundtruth_tum}")
    est3, gt3 = est3.subset(ia), gt3.subset(ib)
    _, est = project_to_se2(est3, forward=forward, body_up=body_up)
    stamps, gt = project_to_se2(gt3, forward=forward, body_up=body_up)
    length = float(np.linalg.norm(np.diff(gt[:, :2], axis=0), axis=1).sum())
    segs: dict[float, dict[str, float]] = {}
    out: dict[str, object] = {
        "pairs": int(len(ia)),
        "duration_s": float(stamps[-1] - stamps[0]),
        "gt_length_m": length,
        "segments": segs,
    }
    for d in segments_m:
        if d >= length:
            continue
        r = relative_errors(gt, est, stamps, d)
        if r["count"] < 3:
            continue
        segs[float(d)] = {
            "count": r["count"],
            "trans_err_pct_median": float(np.median(r["trans_err_pct"])),
            "trans_err_pct_mean": float(np.mean(r["trans_err_pct"])),
            "yaw_err_deg_per_m_median": float(np.median(r["yaw_err_deg_per_m"])),
            "yaw_rate_err_deg_s_median": float(np.median(r["yaw_rate_err_deg_s"])),
            "scale_err_std": float(np.std(r["scale_err"])) if len(r["scale_err"]) > 2 else float("nan"),
        }
    if segs:
        longest, shortest = segs[max(segs)], segs[min(segs)]
        with_scale = [d for d in sorted(segs) if np.isfinite(segs[d]["scale_err_std"])]
        out["fit"] = {
            # scale: the longest segments with enough out-and-away travel to measure it
            "scale_std": segs[with_scale[-1]]["scale_err_std"] if with_scale else float("nan"),
            # median |heading error| / duration of a zero-mean Gaussian rate: std = median / 0.674
            "yaw_bias_std": math.radians(longest["yaw_rate_err_deg_s_median"]) / 0.674,
            # white translation noise per sqrt(m): error over d metres ~ noise * sqrt(d)
            "trans_noise": shortest["trans_err_pct_median"] / 100 * math.sqrt(min(segs)) / 1.18,
        }
    return out


def drift_stats(
    conf: DriftConf | dict[str, object] | None = None,
    distances_m: Sequence[float] = (10.0, 20.0, 50.0),
    trials: int = 200,
    step_m: float = 0.6,
    turn_std_rad: float = 0.15,
    dt_s: float = 0.5,
    seed: int = 0,
) -> dict[float, float]:
    """Median end-point error (% of distance) of ``DriftModel(conf)`` on random walks of
    ``step_m`` steps (walking at ~1.2 m/s, frames every 0.5 s)."""
    from ..config import coerce

    c = coerce(DriftConf, conf, "drift")
    rng = np.random.default_rng(seed)
    out: dict[float, float] = {}
    for D in distances_m:
        n = int(round(D / step_m))
        errs = []
        for _ in range(trials):
            turns = rng.normal(0, turn_std_rad, n)
            deltas = np.column_stack([np.full(n, step_m), np.zeros(n), turns])
            gt = integrate(np.zeros(3), deltas)
            model = DriftModel(c, seed=int(rng.integers(2**31)))
            est = integrate(np.zeros(3), [model.corrupt(d, dt_s) for d in deltas])
            errs.append(np.hypot(*(est[-1, :2] - gt[-1, :2])) / D * 100)
        out[float(D)] = float(np.median(errs))
    return out
