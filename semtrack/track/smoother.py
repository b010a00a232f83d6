"""GTSAM pose-graph smoothing of a tracked run: odometry between-factors + robust priors from the
filter's per-frame estimates.

Graph: one ``Pose2`` per frame; ``BetweenFactorPose2`` for every odometry increment (noise from
the odometry's covariance, or a drift model growing with the motion); ``PriorFactorPose2`` from
the filter's estimate with its covariance (floored, rotated into the pose's body frame, which is
the frame of a Pose2 prior's error), wrapped in a robust Cauchy (default) or Huber kernel so that
the frames where the filter had not converged, or followed a wrong mode, are outliers rather than
anchors. ``smooth_batch`` optimises a whole run with Levenberg-Marquardt, from an initial guess
made by chaining the odometry out of the most confident frame (a guess made of the filter's
early, scattered estimates can trap LM). ``IncrementalSmoother`` does the same online with iSAM2,
giving each ``update`` only the frame's new factors and new value (iSAM2 keeps the old ones;
passing them again would count them twice), optionally as a fixed-lag smoother
(``gtsam.IncrementalFixedLagSmoother``) that marginalises frames older than ``lag_frames``.

gtsam is imported inside the functions: it is heavy and only smoothing needs it.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..errors import TrackingError
from ..geometry import compose, wrap_angle

if TYPE_CHECKING:
    import gtsam

#: Per-step values between consecutive frames: T - 1 odometry increments (3,) or covariances
#: (3, 3), None where there is none; a list or an array.
Increments = Sequence[ArrayLike | None] | np.ndarray

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class SmootherConf:
    """Settings of the pose-graph smoother.

    :param robust: ``cauchy``, ``huber`` or ``none`` (kernel on the priors).
    :param robust_k: the kernel's scale in whitened units (Cauchy 1.0; Huber's usual 1.345).
    :param robust_odometry: kernel on the odometry factors (``cauchy``, ``huber``, ``none``), with
        scale ``robust_odometry_k`` (3): near-quadratic for normal drift; for a jump the odometry
        did not see (a kidnap, a VIO reset) a redescending kernel lets that one link break
        instead of dragging half of the run's priors (a Huber link's linear cost can outweigh
        a whole segment of Cauchy priors).
    :param prior_min_sigma_xy: floor on a prior's position sigma, metres.
    :param prior_min_sigma_yaw: floor on a prior's heading sigma, radians.
    :param odo_sigma_xy0: odometry sigma per step without motion, metres (when the odometry has
        no covariance).
    :param odo_k_trans: odometry sigma per metre travelled (m / m).
    :param odo_sigma_yaw0: odometry heading sigma per step, radians.
    :param odo_k_yaw_trans: heading sigma per metre travelled (rad / m).
    :param odo_k_yaw_rot: heading sigma per radian turned.
    :param max_iterations: Levenberg-Marquardt iterations.
    :param trust_last_m: batch: prefer optima that keep the last frame within this distance of the
        filter's last estimate (0 = off; see ``smooth_batch``).
    :param lag_frames: incremental mode: 0 keeps every frame in iSAM2; > 0 uses a fixed-lag
        smoother over that many frames.
    """

    robust: str = "cauchy"
    robust_k: float = 1.0
    robust_odometry: str = "cauchy"
    robust_odometry_k: float = 3.0
    prior_min_sigma_xy: float = 0.05
    prior_min_sigma_yaw: float = 0.03
    odo_sigma_xy0: float = 0.01
    odo_k_trans: float = 0.03
    odo_sigma_yaw0: float = 0.005
    odo_k_yaw_trans: float = 0.01
    odo_k_yaw_rot: float = 0.03
    max_iterations: int = 100
    lag_frames: int = 0
    trust_last_m: float = 1.0

    def __post_init__(self) -> None:
        for name in ("robust", "robust_odometry"):
            if getattr(self, name) not in ("cauchy", "huber", "none"):
                from ..config import invalid

                raise invalid(self, name, f"expected cauchy, huber or none, got {getattr(self, name)!r}")


def _conf(conf: SmootherConf | dict[str, object] | None) -> SmootherConf:
    from ..config import coerce

    return coerce(SmootherConf, conf, "smoother")


# ----------------------------------------------------------------------------- noise models
def odometry_cov(delta: ArrayLike, conf: SmootherConf) -> np.ndarray:
    """Default (3, 3) covariance of an odometry increment (diagonal, growing with the motion)."""
    d = np.asarray(delta, dtype=np.float64)
    t = float(np.hypot(d[0], d[1]))
    r = abs(float(wrap_angle(d[2])))
    s_xy = conf.odo_sigma_xy0 + conf.odo_k_trans * t
    s_yaw = conf.odo_sigma_yaw0 + conf.odo_k_yaw_trans * t + conf.odo_k_yaw_rot * r
    return np.diag([s_xy * s_xy, s_xy * s_xy, s_yaw * s_yaw])


def prior_cov_body(pose: ArrayLike, cov_world: ArrayLike, conf: SmootherConf) -> np.ndarray:
    """A world-frame (x, y, yaw) covariance rotated into the pose's body frame, floored, PD."""
    c = np.asarray(cov_world, dtype=np.float64).copy()
    if c.shape != (3, 3) or not np.all(np.isfinite(c)):
        c = np.diag([1e4, 1e4, 1e2])
    c = 0.5 * (c + c.T)
    th = float(np.asarray(pose, dtype=np.float64)[2])
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    out = np.zeros((3, 3))
    out[:2, :2] = R.T @ c[:2, :2] @ R
    out[:2, 2] = out[2, :2] = R.T @ c[:2, 2]
    out[2, 2] = c[2, 2]
    out += np.diag([conf.prior_min_sigma_xy**2] * 2 + [conf.prior_min_sigma_yaw**2])
    w, v = np.linalg.eigh(out)
    return (v * np.maximum(w, 1e-9)) @ v.T


def _noise(cov: ArrayLike, robust: str, k: float) -> gtsam.noiseModel.Base:
    import gtsam

    base = gtsam.noiseModel.Gaussian.Covariance(np.asarray(cov, dtype=np.float64))
    if robust == "cauchy":
        return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Cauchy.Create(k), base)
    if robust == "huber":
        return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(k), base)
    return base


def _factors(
    i: int, pose: ArrayLike | None, cov: ArrayLike, odo: ArrayLike | None, odo_cov: ArrayLike | None, conf: SmootherConf
) -> gtsam.NonlinearFactorGraph:
    """New factors for frame i: its prior (if pose is not None) and the between factor from
    frame i - 1 (if odo is not None)."""
    import gtsam

    graph = gtsam.NonlinearFactorGraph()
    if odo is not None:
        oc = odometry_cov(odo, conf) if odo_cov is None else np.asarray(odo_cov, dtype=np.float64)
        oc = oc + np.diag([1e-8, 1e-8, 1e-10])
        noise = _noise(oc, conf.robust_odometry, conf.robust_odometry_k)
        graph.add(gtsam.BetweenFactorPose2(i - 1, i, gtsam.Pose2(*map(float, np.asarray(odo))), noise))
    if pose is not None:
        pc = prior_cov_body(pose, cov, conf)
        graph.add(
            gtsam.PriorFactorPose2(
                i, gtsam.Pose2(*map(float, np.asarray(pose))), _noise(pc, conf.robust, conf.robust_k)
            )
        )
    return graph


def _check_inputs(
    poses: ArrayLike, covs: ArrayLike, odometry: Increments, odo_covs: Increments | None
) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(poses, dtype=np.float64)
    T = len(p)
    if p.ndim != 2 or p.shape[1] != 3:
        raise TrackingError(f"smoother: poses must be (T, 3), got {p.shape}")
    c = np.asarray(covs, dtype=np.float64)
    if c.shape != (T, 3, 3):
        raise TrackingError(f"smoother: covariances must be (T, 3, 3), got {c.shape}")
    if len(odometry) != T - 1:
        raise TrackingError(f"smoother: expected {T - 1} odometry increments for {T} frames, got {len(odometry)}")
    if odo_covs is not None and len(odo_covs) != T - 1:
        raise TrackingError(f"smoother: expected {T - 1} odometry covariances, got {len(odo_covs)}")
    return p, c


def chain_initial(poses: np.ndarray, covs: np.ndarray, odometry: Increments, anchor: int | None = None) -> np.ndarray:
    """Initial guess: the odometry chained forwards and backwards from frame ``anchor`` (default:
    the frame whose prior is the most confident, smallest position covariance determinant, in the
    second half of the run, where a filter has usually converged). ``None`` increments restart at
    that frame's prior."""
    from ..geometry import between

    T = len(poses)
    finite = np.all(np.isfinite(poses), axis=1)
    dets = np.array(
        [np.linalg.det(c[:2, :2]) if (np.all(np.isfinite(c)) and f) else np.inf for c, f in zip(covs, finite)]
    )
    start = T // 2
    if anchor is not None:
        a = int(anchor)
    else:
        a = start + int(np.argmin(dets[start:])) if T > 1 else 0
    out = np.array(poses, dtype=np.float64)
    for i in range(a + 1, T):
        step = odometry[i - 1]
        if step is not None:
            out[i] = compose(out[i - 1], step)
    for i in range(a - 1, -1, -1):
        step = odometry[i]
        if step is not None:
            inv = between(step, np.zeros(3))  # odometry^-1
            out[i] = compose(out[i + 1], inv)
    return out


def smooth_batch(
    poses: ArrayLike,
    covs: ArrayLike,
    odometry: Increments,
    odo_covs: Increments | None = None,
    conf: SmootherConf | dict[str, object] | None = None,
    initial: ArrayLike | None = None,
) -> np.ndarray:
    """Smooth a whole run with Levenberg-Marquardt.

    :param poses: (T, 3) filter estimates (x, y, yaw), map frame; a row of NaN = no prior.
    :param covs: (T, 3, 3) their covariances (world-frame x, y, yaw).
    :param odometry: T - 1 increments (3,) in the earlier frame (None: no constraint).
    :param odo_covs: T - 1 (3, 3) covariances or None (then ``odometry_cov``).
    :param initial: (T, 3) initial guess. Default: three starts, the odometry chained out of the
        most confident frame and out of the last frame (``chain_initial``; robust to a filter's
        scattered early estimates) and the filter estimates themselves (robust to a jump the
        odometry did not see, which a chain carries across). The optimum with the lowest graph
        error wins among those that keep the last frame within ``trust_last_m`` of the filter's
        last estimate (the filter's best-informed one; where an early wrong-mode segment outnumbers
        the converged end, the lowest error alone would move the end into the wrong mode);
        if none does, the lowest error overall.
    :returns: (T, 3) smoothed poses.
    """
    import gtsam

    c = _conf(conf)
    p, covs_w = _check_inputs(poses, covs, odometry, odo_covs)
    T = len(p)
    if T == 0:
        return np.zeros((0, 3))
    graph = gtsam.NonlinearFactorGraph()
    has_prior = np.all(np.isfinite(p), axis=1)
    for i in range(T):
        odo = odometry[i - 1] if i > 0 else None
        oc = odo_covs[i - 1] if (i > 0 and odo_covs is not None) else None
        graph.push_back(_factors(i, p[i] if has_prior[i] else None, covs_w[i], odo, oc, c))
    if initial is not None:
        starts = [np.asarray(initial, dtype=np.float64)]
    else:
        chain = chain_initial(p, covs_w, odometry)
        starts = [chain, np.where(has_prior[:, None], p, chain)]
        last = int(np.flatnonzero(has_prior)[-1]) if has_prior.any() else T - 1
        if has_prior.any():
            starts.append(chain_initial(p, covs_w, odometry, anchor=last))
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(c.max_iterations)
    results: list[tuple[float, np.ndarray]] = []
    for init in starts:
        values = gtsam.Values()
        for i in range(T):
            values.insert(i, gtsam.Pose2(*map(float, init[i])))
        result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
        results.append((graph.error(result), _values_to_array(result, range(T))))
    if initial is None and has_prior.any() and c.trust_last_m > 0:
        keep = [r for r in results if np.hypot(*(r[1][last, :2] - p[last, :2])) <= c.trust_last_m]
        results = keep or results
    return min(results, key=lambda r: r[0])[1]


def _values_to_array(values: gtsam.Values, keys: Iterable[int]) -> np.ndarray:
    out: list[list[float]] = []
    for k in keys:
        p = values.atPose2(k)
        out.append([p.x(), p.y(), p.theta()])
    return np.asarray(out, dtype=np.float64).reshape(-1, 3)


class IncrementalSmoother:
    """Online smoothing with iSAM2: ``update`` adds only the frame's new factors and value.

    :param conf: ``SmootherConf``; ``lag_frames > 0`` marginalises frames older than the lag
        (``gtsam.IncrementalFixedLagSmoother``), 0 keeps all frames (then the result after the
        last frame matches ``smooth_batch`` on the same inputs, up to convergence).
    """

    def __init__(self, conf: SmootherConf | dict[str, object] | None = None) -> None:
        import gtsam

        self.conf = _conf(conf)
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(0.01)
        params.relinearizeSkip = 1
        self._fixed_lag = self.conf.lag_frames > 0
        self._isam: gtsam.IncrementalFixedLagSmoother | gtsam.ISAM2
        if self._fixed_lag:
            self._isam = gtsam.IncrementalFixedLagSmoother(float(self.conf.lag_frames), params)
        else:
            self._isam = gtsam.ISAM2(params)
        self._n = 0
        self._last: np.ndarray | None = None  # latest smoothed pose
        self._final: dict[int, np.ndarray] = {}  # frame -> last estimate of frames that left the fixed-lag window

    @property
    def num_frames(self) -> int:
        return self._n

    def update(
        self,
        pose: ArrayLike | None,
        cov: ArrayLike,
        odometry: ArrayLike | None = None,
        odo_cov: ArrayLike | None = None,
        extra_iterations: int = 0,
    ) -> np.ndarray:
        """Add frame ``num_frames``: its prior (``pose`` (3,) and ``cov`` (3, 3); pose None = no
        prior) and the odometry from the previous frame (None for the first frame or a gap).

        :returns: the smoothed pose of the new frame (3,)."""
        import gtsam

        i = self._n
        if i == 0:
            odometry = None
        if odometry is None and pose is None:
            raise TrackingError("IncrementalSmoother.update: a frame needs a prior or an odometry link")
        graph = _factors(i, pose, cov, odometry, odo_cov, self.conf)
        if odometry is not None and self._last is not None:
            guess = compose(self._last, odometry)
        else:
            guess = np.asarray(pose, dtype=np.float64)
        values = gtsam.Values()
        values.insert(i, gtsam.Pose2(*map(float, guess)))
        if isinstance(self._isam, gtsam.IncrementalFixedLagSmoother):  # lag_frames > 0
            self._isam.update(graph, values, {i: float(i)})
            est = self._isam.calculateEstimate()
            self._remember(est)
        else:
            self._isam.update(graph, values)
            for _ in range(extra_iterations):
                self._isam.update()
            est = self._isam.calculateEstimate()
        p = est.atPose2(i)
        self._last = np.array([p.x(), p.y(), p.theta()])
        self._n += 1
        return self._last.copy()

    def _remember(self, est: gtsam.Values) -> None:
        for k in est.keys():
            p = est.atPose2(k)
            self._final[int(k)] = np.array([p.x(), p.y(), p.theta()])

    def estimates(self, extra_iterations: int = 2) -> np.ndarray:
        """(T, 3) smoothed poses of every frame so far (fixed-lag: a frame's last estimate
        before it left the window)."""
        if self._n == 0:
            return np.zeros((0, 3))
        if self._fixed_lag:
            self._remember(self._isam.calculateEstimate())
            return np.stack([self._final[k] for k in range(self._n)])
        for _ in range(extra_iterations):
            self._isam.update()
        return _values_to_array(self._isam.calculateEstimate(), range(self._n))
