"""Particle filter over continuous poses (x, y, yaw), AMCL-style.

One step (``predict`` then ``update``):

1. Motion: every particle moves by the odometry with AMCL's sampled (rot1, trans, rot2) noise
   (``motion.sample_motion``).
2. Observation: log weights += temperature * log-likelihood of each particle's exact pose (the
   caller's ``loglik_fn(poses) -> (N,)``, e.g. ``Localizer.score_poses``); a particle off the
   free space gets -inf. Weights are validated every step: NaN and +inf scores count as
   impossible, and an empty belief (every weight zero) re-initialises the filter from the
   current observation volume (or uniformly), so NaN, inf or all-zero weights never crash.
3. Recovery: AMCL's w_slow / w_fast averages of the predictive likelihood
   ``sum_i w_i exp(tau * ll_i)`` (kept in log space, start-up bias corrected); when the
   short-term average falls below the long-term one, a fraction ``max(0, 1 - w_fast / w_slow)``
   of the particles is replaced at resampling by poses drawn from the current observation volume
   ("sensor resetting", far more effective than AMCL's uniform draw in a whole home) or uniformly
   over the free space. Injection is gated by a scale-free "lost" test (``evidence_gate``).
4. Resampling on a low effective sample size (ESS < ``resample_ess`` * N), systematic, with a
   KLD-sampling particle count (Fox 2003): the smallest n >= ``min_particles`` such that n exceeds
   the KLD bound for the number of 0.5 m x 0.5 m x 10 deg bins the first n resampled particles
   occupy, capped at ``max_particles``.

Without observations (``Tracker`` odometry-only tracking): ``predict_drift`` moves the particles
with per-particle odometry error states (``motion.DriftMotionConf``; ``drift`` holds them and is
resampled with the poses) and ``constrain`` applies a hard constraint (walls): disallowed
particles get no weight, and resampling happens on a low ESS only, with no injection and no
change to the recovery statistics.

Initialisation samples the first observation's volume (cells and heading bins, jittered inside)
and then weights the samples by that observation's exact-pose likelihood, which counts the first
frame twice (an importance-corrected weight, likelihood / proposal, is the textbook choice): on
10 validation walks the double count converged faster (ATE 0.14 vs 0.26 m) and was kept.

Resampler and randomness. ``filterpy.monte_carlo.systematic_resample`` draws its offset from the
*global* ``numpy.random`` state, raises IndexError when the weights sum slightly below one, and
runs a Python loop (~1.5 ms for 2,000 particles, a third of the step budget). The default,
``Resampling.SYSTEMATIC``, is the same algorithm (positions ``(u + arange(N)) / N`` searched in
the float64 cumulative sum, its last entry forced to 1) vectorised with ``searchsorted`` and fed
from this filter's own seeded Generator; a test checks it returns filterpy's indices for the same
offset. ``Resampling.FILTERPY`` calls filterpy's function itself, with the weights renormalised in
float64 and the global RNG seeded from the filter's Generator and restored afterwards.

Estimate: the weighted circular mean of the heaviest cluster (connected occupied 0.5 m cells of
the weighted position histogram; within it, the heaviest heading sector), with the cluster's
weighted covariance inflated by the inverse of its mass.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from typing import TYPE_CHECKING, ClassVar, overload

import cv2
import numba
import numpy as np
from numpy.typing import ArrayLike

from ..errors import TrackingError
from ..geometry import Grid, wrap_angle
from .motion import DriftMotionConf, MotionConf, drift_states, sample_drift_motion, sample_motion

if TYPE_CHECKING:
    from ..types import Odometry
    from .histogram import FilterEstimate

#: An observation's log-likelihood volume (O, H, W), a function computing it when it is needed,
#: or None (sample uniformly).
VolumeSource = np.ndarray | Callable[[], np.ndarray] | None
#: Log-likelihoods (N,) of the particles, or a function ``poses (N, 3) -> (N,)``.
LogLikelihoods = np.ndarray | Callable[[np.ndarray], np.ndarray]

logger = logging.getLogger(__name__)


class Resampling(str, Enum):
    SYSTEMATIC = "systematic"  # vectorised, own Generator (default)
    FILTERPY = "filterpy"  # filterpy.monte_carlo.systematic_resample, guarded


class Injection(str, Enum):
    VOLUME = "volume"  # sample the current observation volume
    UNIFORM = "uniform"  # uniformly over the free space (AMCL)


@dataclass(frozen=True)
class ParticleConf:
    """Settings of ``ParticleFilter``.

    :param min_particles: KLD lower bound on the particle count.
    :param max_particles: KLD upper bound, and the count of a (re)initialisation.
    :param temperature: multiplies the pose log-likelihoods.
    :param init_temperature: multiplies the volume's log-likelihood when sampling it.
    :param resample_ess: resample when ESS < this fraction of N.
    :param resampling: ``systematic`` or ``filterpy`` (see the module docstring).
    :param kld_bin_m: KLD bin size in x and y, metres.
    :param kld_bin_deg: KLD bin size in heading, degrees.
    :param kld_err: KLD epsilon (AMCL pf_err).
    :param kld_z: upper standard normal quantile of 1 - delta (AMCL pf_z = 0.99 -> 2.326).
    :param alpha_slow: long-term averaging rate of the likelihood (AMCL recovery_alpha_slow).
    :param alpha_fast: short-term rate (recovery_alpha_fast).
    :param max_injection: cap on the fraction replaced in one resampling.
    :param evidence_gate: inject only while the filter is lost: the averaged log evidence ratio
        log [sum_i w_i L_i / mean_x L(x)] (how much better the particles explain the observation
        than a uniform belief; L normalised over ``evidence_offset`` poses) is below
        ``lost_log_evidence``. The raw likelihood level AMCL averages varies by a few nats with
        how distinctive the view is, so without the gate w_fast < w_slow also happens while
        tracking well, and the injected particles cost accuracy.
    :param lost_log_evidence: that threshold (nats).
    :param evidence_smoothing: weight of the newest frame in the evidence average.
    :param injection: ``volume`` or ``uniform``.
    :param cluster_m: cell size of the clustering histogram, metres.
    :param cov_min_mass: the covariance is divided by max(cluster mass, this).
    :param num_modes: clusters reported as modes.
    :param motion: the AMCL motion noise.
    """

    min_particles: int = 500
    max_particles: int = 2000
    temperature: float = 1.0
    init_temperature: float = 1.0
    resample_ess: float = 0.5
    resampling: Resampling = Resampling.SYSTEMATIC
    kld_bin_m: float = 0.5
    kld_bin_deg: float = 10.0
    kld_err: float = 0.01
    kld_z: float = 2.326
    alpha_slow: float = 0.001
    alpha_fast: float = 0.1
    max_injection: float = 0.25
    evidence_gate: bool = True
    lost_log_evidence: float = 1.0
    #: Settings of either sign (``config``: the others, defaulting positive, are non-negative).
    SIGNED: ClassVar[tuple[str, ...]] = ("lost_log_evidence",)
    evidence_smoothing: float = 0.3
    injection: Injection = Injection.VOLUME
    cluster_m: float = 0.5
    cov_min_mass: float = 0.05
    num_modes: int = 5
    motion: MotionConf = field(default_factory=MotionConf)

    def __post_init__(self) -> None:
        object.__setattr__(self, "resampling", Resampling(self.resampling))
        object.__setattr__(self, "injection", Injection(self.injection))
        if not 1 <= self.min_particles <= self.max_particles:
            from ..config import invalid

            raise invalid(
                self,
                "min_particles",
                f"need 1 <= min_particles ({self.min_particles}) <= max_particles ({self.max_particles})",
            )


# ----------------------------------------------------------------------------- resampling
def systematic_resample(weights: np.ndarray, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """Indices of a systematic resampling of ``weights`` (any non-negative, not all zero).

    Same algorithm as ``filterpy.monte_carlo.systematic_resample`` (positions (u + arange(n)) / n,
    particle j chosen where the cumulative sum first exceeds the position) but vectorised, with
    the offset u from ``rng``, float64 normalisation and the last cumulative entry set to 1 (so a
    sum slightly below one cannot run off the end)."""
    w = np.asarray(weights, dtype=np.float64)
    n = len(w) if n is None else int(n)
    c = np.cumsum(w)
    if not (c[-1] > 0 and np.isfinite(c[-1])):
        raise TrackingError("systematic_resample: weights sum to zero or are not finite")
    c /= c[-1]
    c[-1] = 1.0
    positions = (rng.random() + np.arange(n)) / n
    return np.minimum(np.searchsorted(c, positions, side="right"), len(w) - 1)


def filterpy_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``filterpy.monte_carlo.systematic_resample`` guarded: weights renormalised in float64 with
    the last cumulative entry exact, the global numpy RNG seeded from ``rng`` and restored."""
    from filterpy.monte_carlo import systematic_resample as fp_systematic

    w = np.asarray(weights, dtype=np.float64)
    w = w / w.sum()
    # filterpy compares against cumsum(w); make its last entry >= every position.
    w[-1] += max(0.0, 1.0 - float(np.cumsum(w)[-1])) + 1e-12
    state = np.random.get_state()
    try:
        np.random.seed(int(rng.integers(0, 2**32 - 1)))
        return np.asarray(fp_systematic(w), dtype=np.int64)
    finally:
        np.random.set_state(state)


@overload
def kld_count(num_bins: float, err: float, z: float) -> int: ...


@overload
def kld_count(num_bins: np.ndarray, err: float, z: float) -> np.ndarray: ...


def kld_count(num_bins: float | np.ndarray, err: float, z: float) -> int | np.ndarray:
    """Fox's KLD bound: particles needed for ``num_bins`` occupied bins (scalar or array)."""
    k = np.asarray(num_bins, dtype=np.float64)
    n = np.array([_kld_bound(float(v), err, z) for v in k.ravel()], np.int64).reshape(k.shape)
    return int(n) if n.ndim == 0 else n


@numba.njit(cache=True)
def _kld_bound(num_bins: float, err: float, z: float) -> float:
    """Fox's KLD bound for one bin count (``kld_count``; also inside ``_kld_prefix``)."""
    k = max(num_bins, 2.0)
    a = 2.0 / (9.0 * (k - 1.0))
    return np.ceil((k - 1.0) / (2.0 * err) * (1.0 - a + np.sqrt(a) * z) ** 3)


# ----------------------------------------------------------------------------- the filter
class ParticleFilter:
    """Particle filter with AMCL's motion model, KLD sampling and w_slow/w_fast recovery.

    :param grid: grid of the free-space mask and of observation volumes.
    :param support: (H, W) bool free space; particles elsewhere are impossible.
    :param num_headings: heading bins of the observation volumes (for sampling them).
    :param loglik_fn: ``poses (N, 3) -> (N,)`` log-likelihood of the current observation at each
        pose (may be given per call to ``update`` instead).
    :param conf: ``ParticleConf`` or dict of overrides.
    :param seed: seed of the filter's own ``numpy.random.Generator`` (all its randomness).
    """

    default_conf = ParticleConf()

    def __init__(
        self,
        grid: Grid,
        support: np.ndarray,
        num_headings: int = 36,
        loglik_fn: Callable[[np.ndarray], np.ndarray] | None = None,
        conf: ParticleConf | dict[str, object] | None = None,
        seed: int = 0,
    ) -> None:
        from ..config import coerce

        self.conf = coerce(ParticleConf, conf, "particle")
        self.grid = grid
        self.support = np.asarray(support, dtype=bool)
        if self.support.shape != tuple(grid.shape):
            raise TrackingError(
                f"ParticleFilter: support mask {self.support.shape} does not match the grid {grid.shape}"
            )
        if not self.support.any():
            raise TrackingError("ParticleFilter: the support (free space) mask is empty")
        self._support_flat = np.flatnonzero(self.support.ravel())
        self.num_headings = int(num_headings)
        self.loglik_fn = loglik_fn
        self.rng = np.random.default_rng(seed)
        self.poses = np.zeros((0, 3))
        self.log_w = np.zeros(0)
        #: (N, 3) per-particle odometry error states of odometry-only tracking (``predict_drift``:
        #: translation scale, rotation scale, curvature), or None; resampled with the poses.
        self.drift: np.ndarray | None = None
        self.num_constrained = 0
        self.num_constraint_rescues = 0
        self._l_slow: float | None = None  # log of AMCL's w_slow / w_fast
        self._l_fast: float | None = None
        self._n_avg = 0
        self._evidence_avg: float | None = None
        self.last_log_evidence = 0.0
        #: log of the number of poses the log-likelihoods are normalised over (cells x headings):
        #: added to log sum_i w_i L_i it gives the evidence ratio against a uniform belief.
        self.evidence_offset = math.log(float(self.support.sum()) * self.num_headings)
        self.num_reinit = 0
        self.num_invalid = 0
        self.last_injected = 0
        self.last_resampled = False

    # ------------------------------------------------------------------ state
    @property
    def initialized(self) -> bool:
        return len(self.poses) > 0

    @property
    def num_particles(self) -> int:
        return len(self.poses)

    @property
    def weights(self) -> np.ndarray:
        """Normalised weights (N,) float64."""
        return _normalise(self.log_w)

    @property
    def needs_likelihood_level(self) -> bool:
        """Whether ``update`` reads the level of the log-likelihoods, not only their differences.

        A constant c added to every particle's log-likelihood cancels in the weights:
        log w_i' = log w_i + tau (ll_i + c) - log sum_j exp(log w_j + tau (ll_j + c)) =
        log w_i + tau ll_i - log sum_j exp(log w_j + tau ll_j) (the exp(tau c) factors out of the
        sum), so the weights, the ESS, the resampling and the estimate are the same. Only the
        recovery statistics (the predictive likelihood's w_slow / w_fast and the evidence ratio
        of the ``lost`` gate) read the level, and they act only through injection. So an
        observation model's per-observation normaliser (``Localizer.score_poses``'s volume
        log-normaliser under log-linear fusion, a full coarse volume) can be skipped when no
        particle can be injected (``max_injection`` 0); the statistics are then relative."""
        return self.conf.max_injection > 0

    @property
    def ess(self) -> float:
        w = self.weights
        return float(1.0 / np.sum(w * w)) if len(w) else 0.0

    def initialize(self, volume: VolumeSource = None, n: int | None = None, poses: np.ndarray | None = None) -> None:
        """(Re)initialise: from explicit ``poses``, by sampling a log-likelihood ``volume``
        (O, H, W) (or a callable returning it), or uniformly over the free space."""
        n = int(n or self.conf.max_particles)
        if poses is not None:
            p = np.asarray(poses, dtype=np.float64)
            if p.ndim != 2 or p.shape[1] != 3 or not np.all(np.isfinite(p)):
                raise TrackingError(f"initialize: poses must be a finite (N, 3) array, got {p.shape}")
            self.poses = p.copy()
        else:
            v = volume() if callable(volume) else volume
            self.poses = (
                self.sample_volume(v, n, self.conf.init_temperature) if v is not None else self.sample_uniform(n)
            )
        self.log_w = np.full(len(self.poses), -math.log(len(self.poses)))
        self.drift = None
        self._l_slow = self._l_fast = None

    def sample_uniform(self, n: int) -> np.ndarray:
        """n poses uniform over the free space (position jittered in the cell) and heading."""
        cells = self.rng.choice(self._support_flat, size=n)
        return self._cells_to_poses(cells, self.rng.uniform(-np.pi, np.pi, n))

    def sample_volume(self, log_volume: np.ndarray, n: int, temperature: float = 1.0) -> np.ndarray:
        """n poses drawn from exp(temperature * log_volume) restricted to the free space: cell and
        heading bin by inverse-CDF, then uniform within the cell and the bin."""
        lv = np.asarray(log_volume, dtype=np.float32)
        O = lv.shape[0]
        if lv.shape[1:] != tuple(self.grid.shape):
            raise TrackingError(f"sample_volume: volume {lv.shape} does not match the grid {self.grid.shape}")
        flat = lv.reshape(O, -1)[:, self._support_flat].astype(np.float64)  # O, S
        flat = np.where(np.isfinite(flat), flat, -np.inf)
        m = flat.max()
        if not np.isfinite(m):
            logger.warning("particle filter: volume without finite value; sampling uniformly")
            return self.sample_uniform(n)
        p = np.exp(temperature * (flat - m)).ravel()
        idx = systematic_resample(p, self.rng, n)
        self.rng.shuffle(idx)
        k, s = np.divmod(idx, len(self._support_flat))
        step = 2 * np.pi / O
        yaw = k * step + self.rng.uniform(-step / 2, step / 2, n)
        return self._cells_to_poses(self._support_flat[s], yaw)

    def _cells_to_poses(self, flat_cells: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        H, W = self.grid.shape
        i, j = np.divmod(flat_cells, W)
        ij = np.stack([i, j], axis=1) + self.rng.uniform(-0.5, 0.5, (len(flat_cells), 2))
        xy = self.grid.ij_to_xy(ij)
        return np.column_stack([xy, wrap_angle(yaw)])

    # ------------------------------------------------------------------ motion
    def predict(self, odometry: Odometry | ArrayLike) -> None:
        """Move every particle by the odometry (``Odometry`` or a (3,) delta) with AMCL noise."""
        from .histogram import _delta_cov

        if not self.initialized:
            return
        delta, cov = _delta_cov(odometry)
        self.poses = sample_motion(self.poses, delta, self.conf.motion, self.rng, cov)

    def predict_drift(self, odometry: Odometry | ArrayLike, conf: DriftMotionConf) -> None:
        """Odometry-only motion (``motion.sample_drift_motion``): every particle moves by the
        odometry with its own systematic error states (drawn from ``conf``'s priors the first
        time) and a white random walk."""
        from .histogram import _delta_cov

        if not self.initialized:
            return
        delta, cov = _delta_cov(odometry)
        if self.drift is None or len(self.drift) != self.num_particles:
            self.drift = drift_states(self.num_particles, conf, self.rng)
        self.poses, self.drift = sample_drift_motion(self.poses, self.drift, delta, conf, self.rng, cov)

    def constrain(self, allowed: np.ndarray) -> bool:
        """A hard constraint without an observation: particles not ``allowed`` (N,) bool get no
        weight; resampled (no injection: there is no observation to draw from) when the effective
        sample size falls below ``resample_ess``. The recovery statistics are not touched (no
        likelihood was observed). When no particle is allowed nothing changes and False is
        returned (the caller decides what to do with an impossible belief)."""
        ok = np.asarray(allowed, dtype=bool)
        if ok.shape != (self.num_particles,):
            raise TrackingError(f"constrain: expected {self.num_particles} flags, got shape {ok.shape}")
        if not ok.any():
            self.num_constraint_rescues += 1
            return False
        self.last_resampled = False
        self.last_injected = 0
        if ok.all():
            return True
        self.num_constrained += int((~ok).sum())
        log_w = np.where(ok, self.log_w, -np.inf)
        self.log_w = log_w - _logsumexp(log_w)
        if self.ess < self.conf.resample_ess * self.num_particles:
            idx = self._resample_indices(self.weights, self.conf.max_particles)
            self.rng.shuffle(idx)
            poses = self.poses[idx]
            n = self._kld_size(poses)
            self.poses = poses[:n]
            if self.drift is not None:
                self.drift = self.drift[idx[:n]]
            self.log_w = np.full(n, -math.log(n))
            self.last_resampled = True
        return True

    def on_support(self, poses: np.ndarray | None = None) -> np.ndarray:
        """(N,) bool: the particles (or ``poses``) on the free space."""
        return self._on_support(self.poses if poses is None else np.asarray(poses, dtype=np.float64))

    # ------------------------------------------------------------------ observation
    def update(
        self, loglik: LogLikelihoods | None = None, volume: VolumeSource = None, temperature: float | None = None
    ) -> float:
        """Weight the particles by the observation, then resample if needed.

        :param loglik: (N,) log-likelihoods of the current particles, or a callable
            ``poses -> (N,)``; default the constructor's ``loglik_fn``.
        :param volume: the observation's log-likelihood volume (O, H, W), or a callable returning
            it (evaluated only if needed: initialisation, injection, an empty belief).
        :returns: log of the predictive likelihood sum_i w_i exp(tau * ll_i) (the recovery statistic).
        """
        if not self.initialized:
            self.initialize(volume)
        fn = loglik if loglik is not None else self.loglik_fn
        if fn is None:
            raise TrackingError("ParticleFilter.update: no log-likelihood given (loglik or loglik_fn)")
        ll = np.asarray(fn(self.poses) if callable(fn) else fn, dtype=np.float64)
        if ll.shape != (self.num_particles,):
            raise TrackingError(
                f"ParticleFilter.update: expected {self.num_particles} log-likelihoods, got shape {ll.shape}"
            )
        tau = self.conf.temperature if temperature is None else float(temperature)
        bad = ~np.isfinite(ll) & ~(ll == -np.inf)  # NaN and +inf
        if bad.any():
            self.num_invalid += int(bad.sum())
            logger.warning("particle filter: %d NaN/+inf log-likelihoods treated as impossible", int(bad.sum()))
            ll = np.where(bad, -np.inf, ll)
        ll = np.where(self._on_support(self.poses), ll, -np.inf)
        prior = self.log_w - _logsumexp(self.log_w)
        log_w = prior + tau * ll
        lse = _logsumexp(log_w)
        if not np.isfinite(lse):
            # Empty belief: no particle explains the observation (or all left the free space).
            self.num_reinit += 1
            logger.warning("particle filter: empty belief; re-initialising from the observation")
            self.initialize(volume)
            self._l_slow = self._l_fast = None
            return -np.inf
        self.log_w = log_w - lse
        self.last_log_evidence = lse + self.evidence_offset
        a = self.conf.evidence_smoothing
        self._evidence_avg = (
            self.last_log_evidence
            if self._evidence_avg is None
            else (1 - a) * self._evidence_avg + a * self.last_log_evidence
        )
        self._update_recovery(lse)
        self._maybe_resample(volume)
        return float(lse)

    def _on_support(self, poses: np.ndarray) -> np.ndarray:
        ij = self.grid.xy_to_ij(poses[:, :2])
        ok = self.grid.contains_ij(ij)
        out = np.zeros(len(poses), bool)
        out[ok] = self.support[ij[ok, 0], ij[ok, 1]]
        return out

    def _update_recovery(self, log_avg: float) -> None:
        """AMCL's w_slow += a_slow (w_avg - w_slow), w_fast likewise, in log space, with the
        start-up bias of the exponential averages corrected (divided by 1 - (1 - a)^n): without
        it w_slow stays near the first, pre-convergence likelihood for ~1 / a_slow = 1000 frames,
        longer than a walk, and a kidnap after convergence would never trigger injection."""
        c = self.conf
        if self._l_slow is None or self._l_fast is None:  # set together: both or neither
            self._l_slow = self._l_fast = -np.inf
            self._n_avg = 0
        self._n_avg += 1
        self._l_slow = np.logaddexp(math.log1p(-c.alpha_slow) + self._l_slow, math.log(c.alpha_slow) + log_avg)
        self._l_fast = np.logaddexp(math.log1p(-c.alpha_fast) + self._l_fast, math.log(c.alpha_fast) + log_avg)

    def _corrected(self, l_avg: float, alpha: float) -> float:
        return l_avg - math.log1p(-((1.0 - alpha) ** self._n_avg)) if self._n_avg > 0 else l_avg

    @property
    def lost(self) -> bool:
        """True while the averaged evidence ratio is below ``lost_log_evidence``."""
        return self._evidence_avg is not None and self._evidence_avg < self.conf.lost_log_evidence

    @property
    def injection_fraction(self) -> float:
        """AMCL's max(0, 1 - w_fast / w_slow), capped at ``max_injection``; 0 unless ``lost``
        (when ``evidence_gate``)."""
        if self._l_slow is None or self._l_fast is None or self._n_avg < 2:
            return 0.0
        if self.conf.evidence_gate and not self.lost:
            return 0.0
        ls = self._corrected(self._l_slow, self.conf.alpha_slow)
        lf = self._corrected(self._l_fast, self.conf.alpha_fast)
        return float(min(self.conf.max_injection, max(0.0, 1.0 - math.exp(min(0.0, lf - ls)))))

    def _maybe_resample(self, volume: VolumeSource) -> None:
        c = self.conf
        frac = self.injection_fraction
        n_now = self.num_particles
        self.last_injected = 0
        self.last_resampled = False
        if self.ess >= c.resample_ess * n_now and frac <= 0.0:
            return
        w = self.weights
        idx = self._resample_indices(w, c.max_particles)
        self.rng.shuffle(idx)  # a random prefix is then a fair resample (KLD below)
        poses = self.poses[idx]
        n = self._kld_size(poses)
        poses = poses[:n]
        if self.drift is not None:
            self.drift = self.drift[idx[:n]]
        n_inj = int(round(frac * n))
        if n_inj > 0:
            v = volume() if callable(volume) else volume
            if c.injection == Injection.VOLUME and v is not None:
                new = self.sample_volume(v, n_inj, c.init_temperature)
            else:
                new = self.sample_uniform(n_inj)
            poses[n - n_inj :] = new
            if self.drift is not None:  # injected poses have no error history: back to the mean
                self.drift[n - n_inj :] = (1.0, 1.0, 0.0)
            self.last_injected = n_inj
        self.poses = poses
        self.log_w = np.full(n, -math.log(n))
        self.last_resampled = True

    def _resample_indices(self, w: np.ndarray, n: int) -> np.ndarray:
        if self.conf.resampling == Resampling.FILTERPY:
            idx = filterpy_resample(w, self.rng)
            if n != len(idx):  # filterpy resamples N from N: draw the rest the same way
                reps = int(math.ceil(n / len(idx)))
                idx = np.concatenate([filterpy_resample(w, self.rng) for _ in range(reps)])[:n]
            return idx
        return systematic_resample(w, self.rng, n)

    def _kld_size(self, poses: np.ndarray) -> int:
        """Smallest prefix length n of ``poses`` (in random order) satisfying the KLD bound."""
        c = self.conf
        n = _kld_prefix(np.ascontiguousarray(poses), c.kld_bin_m, np.deg2rad(c.kld_bin_deg), c.kld_err, c.kld_z)
        return int(np.clip(n, c.min_particles, c.max_particles))

    # ------------------------------------------------------------------ estimate
    def estimate(self) -> FilterEstimate:
        """Weighted circular mean of the heaviest cluster.

        :returns: dict with ``pose`` (3,), ``cov`` (3, 3), ``mass`` (cluster weight), ``modes``
            (K, 4) = x, y, yaw, mass of the heaviest clusters (first = the estimate)."""
        if not self.initialized:
            raise TrackingError("ParticleFilter.estimate: not initialised")
        w = self.weights
        p = self.poses
        cell = self.conf.cluster_m
        x0, y0 = p[:, 0].min(), p[:, 1].min()
        ci = np.floor((p[:, 1] - y0) / cell).astype(np.int64)
        cj = np.floor((p[:, 0] - x0) / cell).astype(np.int64)
        shape = (int(ci.max()) + 1, int(cj.max()) + 1)
        hist = np.bincount(ci * shape[1] + cj, weights=w, minlength=shape[0] * shape[1]).reshape(shape)
        occ = (hist > 0).astype(np.uint8)
        nlab, lab = cv2.connectedComponents(occ, connectivity=8)
        plab = lab[ci, cj]
        masses = np.bincount(plab, weights=w, minlength=nlab)
        masses[0] = 0.0  # background label
        order = np.argsort(-masses)
        modes: list[list[float]] = []
        best: tuple[np.ndarray, np.ndarray, float] | None = None
        for li in order[: max(1, self.conf.num_modes)]:
            if masses[li] <= 0:
                break
            sel = plab == li
            pose, cov = _cluster_mean(p[sel], w[sel])
            modes.append([*pose, masses[li]])
            if best is None:
                best = (pose, cov, float(masses[li]))
        if best is None:  # the weights are normalised, so some cluster has mass unless they are NaN
            raise TrackingError("ParticleFilter.estimate: no cluster has any weight")
        pose, cov, mass = best
        cov = cov / max(mass, self.conf.cov_min_mass)
        return {"pose": pose, "cov": cov, "mass": mass, "modes": np.array(modes)}


@numba.njit(cache=True)
def _cluster_mean(p: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean (circular in yaw, restricted to the heaviest +-45 deg heading sector) and
    covariance of one cluster's particles (p (N, 3), w (N,)). The heaviest sector: 36 heading
    bins, the heaviest window of three (30 deg), its centre +-45 deg; all particles where that
    holds none. One compiled pass per step instead of a dozen numpy calls (0.3 ms -> 0.02 ms for
    2,000 particles)."""
    n = p.shape[0]
    two_pi = 2.0 * np.pi
    total = 0.0
    for q in range(n):
        total += w[q]
    hb = np.zeros(36)
    for q in range(n):
        b = int(np.floor((p[q, 2] + np.pi) / two_pi * 36)) % 36
        hb[b] += w[q] / total
    best, arg = -1.0, 0
    for b in range(36):
        v = hb[b] + hb[(b - 1) % 36] + hb[(b + 1) % 36]
        if v > best:
            best, arg = v, b
    centre = (arg + 0.5) * (two_pi / 36) - np.pi
    keep = np.empty(n, np.bool_)
    kept = 0
    for q in range(n):
        keep[q] = abs((p[q, 2] - centre + np.pi) % two_pi - np.pi) <= np.pi / 4
        kept += keep[q]
    if kept == 0:
        keep[:] = True
    sw = sx = sy = ss = sc = 0.0
    for q in range(n):
        if keep[q]:
            sw += w[q]
    for q in range(n):
        if keep[q]:
            wq = w[q] / sw
            sx += wq * p[q, 0]
            sy += wq * p[q, 1]
            ss += wq * np.sin(p[q, 2])
            sc += wq * np.cos(p[q, 2])
    myaw = np.arctan2(ss, sc)
    cov = np.zeros((3, 3))
    for q in range(n):
        if keep[q]:
            wq = w[q] / sw
            d0, d1 = p[q, 0] - sx, p[q, 1] - sy
            d2 = (p[q, 2] - myaw + np.pi) % two_pi - np.pi
            cov[0, 0] += wq * d0 * d0
            cov[0, 1] += wq * d0 * d1
            cov[0, 2] += wq * d0 * d2
            cov[1, 1] += wq * d1 * d1
            cov[1, 2] += wq * d1 * d2
            cov[2, 2] += wq * d2 * d2
    cov[1, 0], cov[2, 0], cov[2, 1] = cov[0, 1], cov[0, 2], cov[1, 2]
    for c in range(3):
        cov[c, c] += 1e-4  # never singular (one particle)
    return np.array([sx, sy, myaw]), cov


@numba.njit(cache=True)
def _kld_prefix(poses: np.ndarray, bin_m: float, bin_rad: float, err: float, z: float) -> int:
    """The smallest n such that the first n particles satisfy Fox's KLD bound (``kld_count`` of
    the bins they occupy), or N: one pass over the particles, a bin's first particle found by
    a stable sort of the bin keys."""
    n_all = poses.shape[0]
    if n_all == 0:
        return 0
    bx = np.floor(poses[:, 0] / bin_m).astype(np.int64)
    by = np.floor(poses[:, 1] / bin_m).astype(np.int64)
    bt = np.floor((poses[:, 2] + np.pi) / bin_rad).astype(np.int64)
    key = (bx - bx.min()) * 1_000_003 + (by - by.min()) * 1009 + bt
    order = np.argsort(key, kind="mergesort")  # stable: a bin's first particle leads its run
    new_bin = np.zeros(n_all, np.int64)
    for r in range(n_all):
        if r == 0 or key[order[r]] != key[order[r - 1]]:
            new_bin[order[r]] = 1
    k = 0
    for q in range(n_all):
        k += new_bin[q]  # bins occupied by the first q + 1 particles
        if q + 1 >= _kld_bound(float(k), err, z):
            return q + 1
    return n_all


def _logsumexp(a: np.ndarray) -> float:
    if len(a) == 0:
        return -np.inf
    m = np.max(a)
    if not np.isfinite(m):
        return float(m) if m == np.inf else -np.inf
    return float(m + np.log(np.sum(np.exp(a - m))))


def _normalise(log_w: np.ndarray) -> np.ndarray:
    if len(log_w) == 0:
        return np.zeros(0)
    lse = _logsumexp(log_w)
    if not np.isfinite(lse):
        return np.full(len(log_w), 1.0 / len(log_w))
    return np.exp(log_w - lse)
