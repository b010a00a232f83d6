"""The sequential tracker: odometry + per-frame observations -> a pose estimate per frame.

This is the API replay, the CLI and the evaluation use::

    from semtrack.localize.localizer import Localizer
    from semtrack.track.tracker import Tracker, TrackerConf

    loc = Localizer(plan)
    tracker = Tracker(plan, loc, {"method": "particle"}, seed=0, hooks=[print_estimate])
    for odo, obs in frames:                 # odo: Odometry | None, obs: Observation | None
        est = tracker.step(odo, obs)        # semtrack.types.Estimate
    trajectory = tracker.smooth()           # (T, 3) GTSAM batch smoothing of the whole run

``step(odometry, observation)``

* ``odometry`` is the motion since the previous ``step`` (``Odometry``: (dx, dy, dyaw) in the
  previous camera frame, optional covariance). It is ignored on the first call. ``None`` after the
  first call means "motion unknown" (a gap in the odometry): the belief is diffused by
  ``gap_sigma_xy`` / ``gap_sigma_yaw`` and the smoother gets no odometry link there.
* ``observation`` is the frame's predicted rays (``Observation``) or ``None`` (no image: motion
  update only). Its log-likelihood volume comes from ``localizer.log_likelihood`` (computed once
  per frame and only when the method needs it); pass ``log_volume=`` to reuse one you have.
* The first call with an observation initialises the filter (histogram: uniform prior over the
  free space x the volume; particles: sampled from the volume). Steps before any observation
  return a uniform-belief estimate. ``start_at(pose, cov)`` initialises at a known pose instead.
* Returns an ``Estimate``: ``pose`` (x, y, yaw), ``cov`` (3 x 3, inflated when the belief is
  spread), ``modes`` (K x 4: x, y, yaw, mass; first = the estimate), ``belief_xy`` (histogram
  and hybrid: (H, W) max over heading on ``tracker.grid``, when ``store_belief``), ``particles``
  and ``weights`` (particle and hybrid). Every estimate is appended to ``tracker.estimates`` and
  passed to each hook (``hooks``: callables taking the Estimate; the MCAP writer subscribes this
  way, filters never write files).

Methods (``TrackerConf.method``):

* ``histogram``: ``HistogramFilter`` on the localizer's grid x heading bins.
* ``particle``: ``ParticleFilter`` weighted by ``localizer.score_poses`` at each particle's exact
  pose; initialised from, and recovering with, samples of the observation volume.
* ``hybrid``: both; the histogram filter keeps the global, multi-modal belief and recovers from
  kidnaps, the particle filter is (re)initialised from the histogram posterior whenever the two
  disagree and gives the continuous estimate; its recovery particles are drawn from the
  histogram posterior.

Smoothing: ``smooth()`` runs ``smoother.smooth_batch`` over the stored estimates and odometry at
any time; with ``smoothing: true`` an ``IncrementalSmoother`` (iSAM2, optionally fixed-lag) is
also updated at every step and ``tracker.smoothed`` holds its poses.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..config import coerce
from ..errors import TrackingError
from ..floorplan.model import Floorplan
from ..geometry import angle_diff, wrap_angle
from ..maps import PlanMaps
from ..types import Estimate, Observation, Odometry
from .histogram import HistogramConf, HistogramFilter
from .particle import ParticleConf, ParticleFilter
from .smoother import IncrementalSmoother, SmootherConf, smooth_batch

if TYPE_CHECKING:
    from ..localize.localizer import Localizer

logger = logging.getLogger(__name__)


class Method(str, Enum):
    HISTOGRAM = "histogram"
    PARTICLE = "particle"
    HYBRID = "hybrid"


@dataclass(frozen=True)
class TrackerConf:
    """Settings of ``Tracker`` (nested sections take dicts in ``coerce`` / config files).

    :param method: ``histogram``, ``particle`` or ``hybrid``.
    :param histogram: ``HistogramConf`` of the histogram filter.
    :param particle: ``ParticleConf`` of the particle filter.
    :param smoother: ``SmootherConf`` for ``smooth()`` and online smoothing.
    :param smoothing: also smooth online (iSAM2) at every step.
    :param support_clearance_m: the filters' support is the free space this far from obstacles.
    :param use_room_mask: let the localizer's hard room mask restrict the volume (off: a
        confidently wrong room head would zero the true pose).
    :param room_weight: soft room evidence instead: log-likelihood += room_weight *
        log(room_probs[room type of the cell] + room_floor) (0 = off).
    :param room_floor: floor of that room probability.
    :param gap_sigma_xy: diffusion when the odometry of a step is missing, metres.
    :param gap_sigma_yaw: the same for heading, radians.
    :param store_belief: put the (H, W) belief in each Estimate (histogram, hybrid).
    :param hybrid_disagree_m: hybrid: re-initialise the particles from the histogram posterior
        when the two estimates are further apart than this ...
    :param hybrid_disagree_frames: ... for this many consecutive frames ...
    :param hybrid_min_mass: ... and the histogram's mode holds at least this mass.
    """

    method: Method = Method.HISTOGRAM
    histogram: HistogramConf = field(default_factory=HistogramConf)
    particle: ParticleConf = field(default_factory=ParticleConf)
    smoother: SmootherConf = field(default_factory=SmootherConf)
    smoothing: bool = False
    support_clearance_m: float = 0.1
    use_room_mask: bool = False
    room_weight: float = 0.0
    room_floor: float = 0.05
    gap_sigma_xy: float = 1.0
    gap_sigma_yaw: float = 0.5
    store_belief: bool = True
    hybrid_disagree_m: float = 1.0
    hybrid_disagree_frames: int = 3
    hybrid_min_mass: float = 0.3

    def __post_init__(self) -> None:
        object.__setattr__(self, "method", Method(self.method))


Hook = Callable[[Estimate], None]


class Tracker:
    """Tracks a camera through ``plan`` with ``localizer``'s observation model.

    :param plan: the localizer's ``PlanMaps`` (``localizer.maps``) or its ``Floorplan``: either
        way the tracker uses ``localizer.maps``, so the free space (the filters' support, at
        ``support_clearance_m``) and the room of each cell come from the same rasters as the
        localizer's bank and room masks. Other maps or another plan raise ``TrackingError``.
    :param localizer: a ``semtrack.localize.localizer.Localizer`` (its ``maps``, ``grid``,
        ``num_headings``, ``log_likelihood`` and ``score_poses`` are used).
    :param conf: ``TrackerConf`` or a dict of overrides (e.g. ``{"method": "particle",
        "particle": {"max_particles": 1000}}``).
    :param seed: seed of all the tracker's randomness (particles).
    :param hooks: callables called with every ``Estimate`` (in frame order).
    """

    default_conf = TrackerConf()

    def __init__(
        self,
        plan: PlanMaps | Floorplan,
        localizer: Localizer,
        conf: TrackerConf | dict[str, object] | None = None,
        seed: int = 0,
        hooks: Sequence[Hook] | None = None,
    ) -> None:
        self.conf = coerce(TrackerConf, conf, "tracker")
        self.maps = _localizer_maps(plan, localizer)
        self.plan = self.maps.plan
        self.localizer = localizer
        self.grid = localizer.grid
        self.num_headings = int(localizer.num_headings)
        self.seed = int(seed)
        self.hooks = list(hooks or [])
        support = self.maps.free_space(self.conf.support_clearance_m)
        if not support.any():
            support = self.maps.free_space(0.0)
        self.support = support
        self._room_index = self.maps.room_type_index if self.conf.room_weight > 0 else None
        m = self.conf.method
        self.hf = (
            HistogramFilter(self.grid, self.num_headings, support, self.conf.histogram)
            if m in (Method.HISTOGRAM, Method.HYBRID)
            else None
        )
        self.pf = (
            ParticleFilter(self.grid, support, self.num_headings, conf=self.conf.particle, seed=self.seed)
            if m in (Method.PARTICLE, Method.HYBRID)
            else None
        )
        self.estimates: list[Estimate] = []
        self.odometry: list[Odometry | None] = []  # odometry[i] links frame i and i + 1
        self.smoothed: list[np.ndarray] = []
        self._inc = IncrementalSmoother(self.conf.smoother) if self.conf.smoothing else None
        self._initialized = False
        self._disagree = 0
        self.timings_ms: list[dict[str, float]] = []

    # ------------------------------------------------------------------ helpers
    @property
    def num_frames(self) -> int:
        return len(self.estimates)

    def _volume(self, obs: Observation, log_volume: np.ndarray | None) -> np.ndarray:
        if log_volume is not None:
            return np.asarray(log_volume, dtype=np.float32)
        ll = self.localizer.log_likelihood(obs, use_room_mask=self.conf.use_room_mask)
        if self._room_index is not None and obs.room_probs is not None:
            rp = np.log(np.asarray(obs.room_probs, dtype=np.float64) + self.conf.room_floor)
            rp -= rp.max()
            room_ll = np.where(self._room_index >= 0, rp[np.maximum(self._room_index, 0)], 0.0)
            ll = ll + (self.conf.room_weight * room_ll).astype(np.float32)[None]
        return ll

    def _gap_odometry(self) -> Odometry:
        c = self.conf
        return Odometry(np.zeros(3), np.diag([c.gap_sigma_xy**2, c.gap_sigma_xy**2, c.gap_sigma_yaw**2]))

    # ------------------------------------------------------------------ API
    def step(
        self,
        odometry: Odometry | ArrayLike | None,
        observation: Observation | None = None,
        log_volume: np.ndarray | None = None,
    ) -> Estimate:
        """Advance one frame: motion update by ``odometry``, observation update by
        ``observation`` (see the module docstring). Returns the frame's ``Estimate``.

        :param odometry: motion since the previous step (``Odometry`` or a (3,) delta), or None.
        :param observation: the frame's ``Observation``, or None (motion update only).
        :param log_volume: the observation's (O, H, W) log-likelihood volume if already computed
            (e.g. shared between trackers); used as is (no room evidence is added to it).
        """
        import time

        if odometry is not None and not isinstance(odometry, Odometry):
            odometry = Odometry(np.asarray(odometry, dtype=np.float64))
        t0 = time.perf_counter()
        frame = self.num_frames
        if frame > 0:
            self.odometry.append(odometry)
        # Motion.
        if self._initialized:
            odo = odometry if odometry is not None else self._gap_odometry()
            if self.hf is not None:
                self.hf.predict(odo)
            if self.pf is not None and self.pf.initialized:
                self.pf.predict(odo)
        t1 = time.perf_counter()
        # Observation.
        if observation is not None:
            obs = observation
            cache: dict[str, np.ndarray] = {}

            def vol_fn() -> np.ndarray:
                if "v" not in cache:
                    cache["v"] = self._volume(obs, log_volume)
                return cache["v"]

            if self.hf is not None:
                vol = vol_fn()
                self.hf.update(vol)
            if self.pf is not None:
                self._update_pf(self.pf, observation, vol_fn)
            self._initialized = True
        t2 = time.perf_counter()
        est = self._estimate(frame)
        t3 = time.perf_counter()
        self.timings_ms.append({"predict": (t1 - t0) * 1e3, "update": (t2 - t1) * 1e3, "estimate": (t3 - t2) * 1e3})
        self.estimates.append(est)
        if self._inc is not None:
            link = odometry if frame > 0 else None
            self.smoothed.append(
                self._inc.update(
                    est.pose, est.cov, link.delta if link is not None else None, link.cov if link is not None else None
                )
            )
        for h in self.hooks:
            h(est)
        return est

    def _update_pf(self, pf: ParticleFilter, observation: Observation, vol_fn: Callable[[], np.ndarray]) -> None:
        def loglik(poses: np.ndarray) -> np.ndarray:
            return self.localizer.score_poses(observation, poses)

        hf = self.hf
        if hf is None:  # pure particle filter: volume for init / recovery
            if not pf.initialized:
                pf.initialize(vol_fn)
            pf.update(loglik, volume=vol_fn)
            return
        # Hybrid: the histogram posterior seeds and rescues the particles.
        hf_vol = lambda: hf.log_belief  # noqa: E731
        if not pf.initialized:
            pf.initialize(hf_vol)
        pf.update(loglik, volume=hf_vol, temperature=None)

    def _estimate(self, frame: int) -> Estimate:
        c = self.conf
        if not self._initialized:
            # No observation yet: the uniform belief's "estimate" is the support's centre.
            ij = np.argwhere(self.support).mean(axis=0)
            xy = self.grid.ij_to_xy(ij)
            ext = self.grid.extent_xy
            var = ((ext[2] - ext[0]) ** 2 + (ext[3] - ext[1]) ** 2) / 12
            return Estimate(frame, np.array([xy[0], xy[1], 0.0]), np.diag([var, var, np.pi**2 / 3]))
        hf, pf = self.hf, self.pf
        h = hf.estimate(with_modes=True, with_belief=c.store_belief) if hf is not None else None
        p = pf.estimate() if (pf is not None and pf.initialized) else None
        # Once initialised (an observation or ``start_at``), the method's filters exist and the
        # particles are initialised: the checks below only narrow the Optionals.
        if c.method is Method.HISTOGRAM:
            assert h is not None
            return Estimate(frame, h["pose"], h["cov"], h["modes"], h["belief_xy"])
        assert pf is not None and p is not None
        if c.method is Method.PARTICLE:
            return Estimate(frame, p["pose"], p["cov"], p["modes"], None, pf.poses.copy(), pf.weights)
        # Hybrid: particles unless they disagree with a confident histogram for a while.
        assert hf is not None and h is not None
        d = float(np.hypot(*(p["pose"][:2] - h["pose"][:2])))
        far = d > c.hybrid_disagree_m or abs(float(angle_diff(p["pose"][2], h["pose"][2]))) > np.pi / 4
        self._disagree = self._disagree + 1 if (far and h["mass"] >= c.hybrid_min_mass) else 0
        if self._disagree >= c.hybrid_disagree_frames:
            logger.info("hybrid: particles re-initialised from the histogram posterior at frame %d", frame)
            pf.initialize(hf.log_belief)
            self._disagree = 0
            p = pf.estimate()
        use = h if far else p
        return Estimate(frame, use["pose"], use["cov"], p["modes"], h["belief_xy"], pf.poses.copy(), pf.weights)

    def start_at(self, pose: ArrayLike, cov: ArrayLike | None = None) -> None:
        """Initialise the filters at a known pose with a Gaussian spread ``cov`` (3 x 3, default
        0.2 m / 0.1 rad): for runs that begin at a known place, or odometry-only replays where no
        observation initialises the filters. The next ``step`` predicts from there."""
        from ..geometry import angle_diff, heading_bins

        pose = np.asarray(pose, dtype=np.float64)
        cov = np.diag([0.04, 0.04, 0.01]) if cov is None else np.asarray(cov, dtype=np.float64)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)) or cov.shape != (3, 3):
            raise TrackingError(f"start_at: expected a finite (3,) pose and a (3, 3) covariance, got {pose!r}")
        if self.pf is not None:
            rng = np.random.default_rng(self.seed)
            n = int(self.pf.conf.max_particles)
            w, v = np.linalg.eigh(0.5 * (cov + cov.T))
            samples = pose + (rng.standard_normal((n, 3)) * np.sqrt(np.maximum(w, 0))) @ v.T
            samples[:, 2] = wrap_angle(samples[:, 2])
            self.pf.initialize(poses=samples)
        if self.hf is not None:
            g = self.grid
            xy = g.cell_centers()
            sxy = np.sqrt(max(cov[0, 0], cov[1, 1], g.resolution**2 / 4))
            syaw = np.sqrt(max(cov[2, 2], 1e-4))
            d2 = ((xy[..., 0] - pose[0]) ** 2 + (xy[..., 1] - pose[1]) ** 2) / sxy**2
            dyaw = angle_diff(heading_bins(self.num_headings), pose[2]) / syaw
            logb = -0.5 * (dyaw[:, None, None] ** 2 + d2[None])
            logb = np.where(self.support[None], logb, -np.inf).astype(np.float32)
            if not np.isfinite(logb).any():
                raise TrackingError(f"start_at: pose {pose.round(3).tolist()} is outside the plan's free space")
            self.hf.set_log_belief(logb)
        self._initialized = True

    def smooth(self, conf: SmootherConf | dict[str, object] | None = None) -> np.ndarray:
        """(T, 3) GTSAM batch smoothing (Levenberg-Marquardt) of every frame so far: odometry
        between-factors and robust priors from the estimates (see ``track.smoother``)."""
        if not self.estimates:
            return np.zeros((0, 3))
        poses = np.stack([e.pose for e in self.estimates])
        covs = np.stack([e.cov for e in self.estimates])
        deltas = [o.delta if o is not None else None for o in self.odometry]
        odo_covs = [o.cov if o is not None else None for o in self.odometry]
        return smooth_batch(poses, covs, deltas, odo_covs, conf if conf is not None else self.conf.smoother)

    def trajectory(self) -> np.ndarray:
        """(T, 3) the filter's per-frame poses."""
        return np.stack([e.pose for e in self.estimates]) if self.estimates else np.zeros((0, 3))


def _localizer_maps(plan: PlanMaps | Floorplan, localizer: Localizer) -> PlanMaps:
    """``localizer.maps``, after checking that ``plan`` names the same maps or plan."""
    maps = localizer.maps
    if isinstance(plan, PlanMaps):
        if plan is not maps:
            raise TrackingError(
                f"Tracker: {plan!r} are not the localizer's maps {maps!r}; pass localizer.maps "
                "(or build the localizer from these maps) so both share one set"
            )
    elif plan is not maps.plan and plan.content_hash() != maps.plan.content_hash():
        raise TrackingError(f"Tracker: plan {plan.name!r} is not the localizer's plan {maps.plan.name!r}")
    return maps


__all__ = ["Tracker", "TrackerConf", "Method"]
