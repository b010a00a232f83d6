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

Odometry-only tracking (``start_at`` and no observation since, e.g. a ROS 2 bag with odometry
only or a phone's dead reckoning; ``TrackerConf.odometry``, ``OdometryOnlyConf``):

* the particles move with ``motion.DriftMotionConf``, the odometry's real error (per-particle
  scale, turn scale and curvature states plus a white random walk) instead of AMCL's wider white
  noise, which the observations' heading bins need but dead reckoning does not;
* walls are hard constraints on every step without an observation: a particle whose move
  crosses a wall (a ray cast from its old position along the move, ``PlanMaps.caster``, hits
  something closer than the move's length; open doors let it through) or that ends off the free
  space gets no weight, and the particles are resampled only when the effective sample size
  falls below ``particle.resample_ess``. If no particle moved legally, the belief is kept, with
  the particles that would have crossed a wall left where they were (never beyond it);
* the estimate follows the odometry: the previous estimate moved by this step's odometry and by
  the shift the walls gave the belief around it (the kernel-weighted mean of the particles near
  it, ``follow_sigma_*``, after the constraint minus before). Where the belief is
  ``follow_jump_ratio`` times thinner there than at the heaviest cluster's mode, the estimate is
  pulled (mean shift) to the nearest mode, and moved to the heaviest cluster's only when that
  mode is thin too (the belief clearly disagrees). With a map that adds no information the
  estimate is dead reckoning exactly, not the mean of a curved particle cloud (which lies off
  the track) nor a heaviest cluster that jumps between hypotheses.

Runs with observations never enter that mode (their first observation ends it), so their numbers
do not change; steps without an observation in such runs get the wall constraint only.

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

from ..config import coerce, invalid
from ..errors import TrackingError
from ..floorplan.model import Floorplan
from ..geometry import angle_diff, compose, wrap_angle
from ..maps import PlanMaps
from ..types import Estimate, Observation, Odometry
from .histogram import HistogramConf, HistogramFilter
from .motion import DriftMotionConf
from .particle import ParticleConf, ParticleFilter
from .smoother import IncrementalSmoother, SmootherConf, smooth_batch

if TYPE_CHECKING:
    from ..localize.localizer import Localizer

logger = logging.getLogger(__name__)


class Method(str, Enum):
    HISTOGRAM = "histogram"
    PARTICLE = "particle"
    HYBRID = "hybrid"


Hook = Callable[[Estimate], None]


@dataclass(frozen=True)
class OdometryOnlyConf:
    """Tracking without observations (see the module docstring).

    :param motion: the particles' motion model while no observation has been seen since
        ``start_at`` (``DriftMotionConf``).
    :param walls: steps without an observation: particles whose move crosses a wall or ends off
        the free space get no weight.
    :param follow: odometry-only: the estimate follows the odometry from the previous estimate
        to the nearest particle mode (False: the heaviest cluster's mean, as with observations).
    :param follow_sigma_xy: mean-shift kernel, metres: the resolution the particle set is sized
        for (KLD bins of 0.5 m): narrower than the belief, so that the shift finds its mode, not
        its mean (a curved cloud's mean lies off the odometry's track).
    :param follow_sigma_yaw: mean-shift kernel, radians (the KLD bins' 10 deg).
    :param follow_jump_ratio: leave the followed pose when the heaviest cluster's kernel density
        is this many times the density there.
    :param follow_mode: ``shift`` (the odometry plus the walls' shift of the belief, see the
        module docstring) or ``mode`` (the odometry, then mean shift to the nearest mode at every
        step: follows the belief more closely, and its bias in open space).
    """

    motion: DriftMotionConf = field(default_factory=DriftMotionConf)
    walls: bool = True
    follow: bool = True
    follow_sigma_xy: float = 0.5
    follow_sigma_yaw: float = 0.175
    follow_jump_ratio: float = 10.0
    follow_mode: str = "shift"

    def __post_init__(self) -> None:
        if self.follow_mode not in ("shift", "mode"):
            from ..config import invalid

            raise invalid(self, "follow_mode", f"'shift' or 'mode', got {self.follow_mode!r}")
        if not (self.follow_sigma_xy > 0 and self.follow_sigma_yaw > 0 and self.follow_jump_ratio >= 1):
            from ..config import invalid

            raise invalid(self, "follow_sigma_xy", "need follow_sigma_xy, follow_sigma_yaw > 0, follow_jump_ratio >= 1")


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
    :param odometry: ``OdometryOnlyConf``: steps without an observation, tracking from
        ``start_at`` with odometry only.
    :param normaliser_stride: the particle filter's likelihood level (log-linear fusion, recovery
        statistics only): the volume's log-normaliser from every n-th cell in x and y and every
        n-th heading, ~1 / n^3 of its cost (``VolumeBuilder.log_norms``; 1: every cell, exact).
        Stride 2 is off by p90 0.25-0.53 nats, max 1.4, on 40-frame walks (see there); it is
        read only through the smoothed recovery averages, and on 20 kidnapped walks (validation
        seed 3000) the particle filter re-converged as with the exact level (all 20 within 20
        frames, median 3; frames within 1 m & 30 deg 0.964 against 0.967 exact, 0.965 for the
        earlier x, y-only sub-lattice at 1.7x the cost).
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
    odometry: OdometryOnlyConf = field(default_factory=OdometryOnlyConf)
    normaliser_stride: int = 2

    def __post_init__(self) -> None:
        object.__setattr__(self, "method", Method(self.method))
        if isinstance(self.normaliser_stride, bool) or not isinstance(self.normaliser_stride, int):
            raise invalid(self, "normaliser_stride", f"must be an integer >= 1, got {self.normaliser_stride!r}")
        if self.normaliser_stride < 1:
            raise invalid(self, "normaliser_stride", f"must be >= 1, got {self.normaliser_stride}")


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
        #: started by ``start_at`` and no observation since (see the module docstring)
        self.odometry_only = False
        self._follow: np.ndarray | None = None  # odometry-only: the previous estimate's pose
        self._map_shift = np.zeros(3)  # odometry-only: how far the walls moved the belief this step
        self._disagree = 0
        self.timings_ms: list[dict[str, float]] = []

    # ------------------------------------------------------------------ helpers
    @property
    def num_frames(self) -> int:
        return len(self.estimates)

    def _volume(self, obs: Observation, log_volume: np.ndarray | None) -> np.ndarray:
        if log_volume is not None:
            return np.asarray(log_volume, dtype=np.float32)
        # The histogram update, its evidence ratio and volume sampling are invariant to a constant
        # per observation, so the volume's normaliser (an exp per cell and an output pass) is
        # needed only where the particles read the likelihood level: there it is score_poses'
        # normaliser too (left for it by log_likelihood), so it costs no extra pass.
        normalize = self.pf is not None and self.pf.needs_likelihood_level
        ll = self.localizer.log_likelihood(obs, use_room_mask=self.conf.use_room_mask, normalize=normalize)
        room = self._room_evidence(obs)
        return ll if room is None else ll + room[None]

    def _room_evidence(self, obs: Observation) -> np.ndarray | None:
        """(H, W) float32 log-evidence of the cells' room types from the room head (<= 0), or
        None where the tracker weighs no room evidence or the observation has none."""
        if self._room_index is None or obs.room_probs is None:
            return None
        rp = np.log(np.asarray(obs.room_probs, dtype=np.float64) + self.conf.room_floor)
        rp -= rp.max()
        room_ll = np.where(self._room_index >= 0, rp[np.maximum(self._room_index, 0)], 0.0)
        return (self.conf.room_weight * room_ll).astype(np.float32)

    def _update_hf(self, hf: HistogramFilter, obs: Observation, vol_fn: Callable[[], np.ndarray], shared: bool) -> None:
        """The histogram's observation update. Where no volume is given (``step(log_volume=)``),
        straight from the volume's energies (``update_energies``: the volume is never written);
        otherwise from the volume. A hybrid's particles need no volume either: they are seeded
        and rescued from the histogram's belief, and read the likelihood level from the
        sub-lattice normaliser (``_update_pf``)."""
        energy_rows = getattr(self.localizer, "energy_rows", None)  # a Localizer's, not any model's
        if not shared and energy_rows is not None:
            rows = energy_rows(obs, use_room_mask=self.conf.use_room_mask)
            if rows is not None:
                hf.update_energies(rows, self._room_evidence(obs))
                return
        hf.update(vol_fn())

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
        if observation is not None and self.odometry_only:
            self._end_odometry_only()
        # Motion (none on the first frame: a start_at belief is the first frame's).
        if self._initialized and frame > 0:
            odo = odometry if odometry is not None else self._gap_odometry()
            if self.hf is not None:
                self.hf.predict(odo)
            pf = self.pf
            if pf is not None and pf.initialized:
                before = pf.poses
                if self.odometry_only and odometry is not None:
                    pf.predict_drift(odo, self.conf.odometry.motion)
                else:
                    pf.predict(odo)
                if observation is None and self.conf.odometry.walls:
                    guess = self._follow_guess(odometry)
                    m_before = self._kernel_mean(guess)
                    self._constrain(pf, before)
                    m_after = self._kernel_mean(guess)
                    if m_before is not None and m_after is not None:
                        self._map_shift = np.array([*(m_after[:2] - m_before[:2]), angle_diff(m_after[2], m_before[2])])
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
                self._update_hf(self.hf, obs, vol_fn, log_volume is not None)
            if self.pf is not None:
                self._update_pf(self.pf, observation, vol_fn)
            self._initialized = True
        t2 = time.perf_counter()
        est = self._estimate(frame)
        if self.odometry_only:
            est = self._follow_estimate(est, odometry if frame > 0 else None)
        self._map_shift = np.zeros(3)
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

    # ------------------------------------------------------------------ odometry only
    def _end_odometry_only(self) -> None:
        self.odometry_only = False
        self._follow = None
        if self.pf is not None:
            self.pf.drift = None

    def crosses_walls(self, start_xy: ArrayLike, end_xy: ArrayLike) -> np.ndarray:
        """(N,) bool: the straight move from each ``start_xy`` (N, 2) to ``end_xy`` (N, 2) hits a
        wall, window or closed door of the plan (open doorways let it through)."""
        a = np.asarray(start_xy, dtype=np.float64).reshape(-1, 2)
        b = np.asarray(end_xy, dtype=np.float64).reshape(-1, 2)
        d = b - a
        length = np.hypot(d[:, 0], d[:, 1])
        out = np.zeros(len(a), dtype=bool)
        moved = np.flatnonzero(length > 1e-9)
        if len(moved) == 0:
            return out
        caster = self.maps.caster()
        ang = np.arctan2(d[moved, 1], d[moved, 0])[:, None]
        hits = caster.cast(a[moved], ang)
        # A hit closer than the move's end; a move longer than the caster's range is checked
        # only over that range.
        out[moved] = hits.depth[:, 0] < np.minimum(length[moved], caster.max_range)
        return out

    def _constrain(self, pf: ParticleFilter, before: np.ndarray) -> None:
        """Walls as hard constraints on a step without an observation (see the module docstring)."""
        if before.shape != pf.poses.shape:
            return
        crossed = self.crosses_walls(before[:, :2], pf.poses[:, :2])
        if not pf.constrain(pf.on_support() & ~crossed):
            # No particle moved legally: keep the belief, but nothing goes through a wall.
            logger.info("odometry-only: no particle moved legally; kept, stopped at the walls")
            pf.poses[crossed, :2] = before[crossed, :2]

    def _follow_guess(self, odometry: Odometry | None) -> np.ndarray | None:
        """Odometry-only: the previous estimate moved by this step's odometry (None: not following)."""
        if not self.odometry_only or not self.conf.odometry.follow or self._follow is None:
            return None
        return compose(self._follow, odometry.delta) if odometry is not None else self._follow.copy()

    def _kernel_mean(self, at: np.ndarray | None) -> np.ndarray | None:
        """Kernel-weighted mean of the particles around ``at`` (None where no particle is near)."""
        pf = self.pf
        if at is None or pf is None or not pf.initialized:
            return None
        c = self.conf.odometry
        mean, dens = _mean_shift(at, pf.poses, pf.weights, c.follow_sigma_xy, c.follow_sigma_yaw, iterations=1)
        return mean if dens > 1e-12 else None

    def _follow_estimate(self, est: Estimate, odometry: Odometry | None) -> Estimate:
        """Odometry-only estimate (see the module docstring): the previous one moved by the
        odometry and by the shift the walls gave the belief around it this step; pulled to the
        nearest particle mode when the belief there is ``follow_jump_ratio`` times thinner than at
        the heaviest cluster's mode, and moved to that mode when the nearest one is too."""
        c = self.conf.odometry
        pf = self.pf
        guess = self._follow_guess(odometry)
        if guess is None or pf is None or not pf.initialized:
            return est
        w, p = pf.weights, pf.poses
        pose = guess + self._map_shift
        pose[2] = wrap_angle(pose[2])
        glob, gdens = _mean_shift(est.pose, p, w, c.follow_sigma_xy, c.follow_sigma_yaw)
        if c.follow_mode == "shift":
            _, dens = _mean_shift(pose, p, w, c.follow_sigma_xy, c.follow_sigma_yaw, iterations=0)
            if gdens > c.follow_jump_ratio * dens:
                pose, dens = _mean_shift(pose, p, w, c.follow_sigma_xy, c.follow_sigma_yaw)
        else:
            pose, dens = _mean_shift(pose, p, w, c.follow_sigma_xy, c.follow_sigma_yaw)
        if gdens > c.follow_jump_ratio * dens:
            pose = glob
        self._follow = pose
        return Estimate(est.frame, pose, est.cov, est.modes, est.belief_xy, est.particles, est.weights)

    def _update_pf(self, pf: ParticleFilter, observation: Observation, vol_fn: Callable[[], np.ndarray]) -> None:
        # score_poses' normaliser (a full coarse volume per observation) is one constant per
        # observation when the volume has one component (log-linear fusion, or one cue): it
        # cancels in the weights, and is skipped where nothing reads the level (no injection;
        # ParticleFilter.needs_likelihood_level). A linear mixture's two normalisers do not cancel.
        # With injection on, the level is read only through the recovery statistics (a smoothed
        # average against a 1-nat threshold), so a one-component normaliser is estimated on a
        # sub-lattice of cells (``normaliser_stride``; exact when a volume left it anyway).
        one_component = self.localizer.conf.volume_params.num_components == 1
        stride = self.conf.normaliser_stride
        if one_component and pf.needs_likelihood_level and stride > 1:

            def loglik(poses: np.ndarray) -> np.ndarray:
                # after the volume of an initialisation, if any: then it holds the exact level
                lz = self.localizer.log_normalizers(observation, stride=stride)[0]
                return self.localizer.score_poses(observation, poses, normalize=False) - lz

        else:
            normalize = pf.needs_likelihood_level or not one_component

            def loglik(poses: np.ndarray) -> np.ndarray:
                return self.localizer.score_poses(observation, poses, normalize=normalize)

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
        self.odometry_only = True
        self._follow = pose.copy()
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


def _mean_shift(
    start: np.ndarray, poses: np.ndarray, w: np.ndarray, sigma_xy: float, sigma_yaw: float, iterations: int = 8
) -> tuple[np.ndarray, float]:
    """The mode of the weighted particles nearest ``start`` by mean shift with a Gaussian kernel
    (x, y, circular yaw), and the kernel density there (sum of w * kernel)."""
    x = np.asarray(start, dtype=np.float64).copy()
    dens = 0.0
    for it in range(iterations + 1):
        d2 = ((poses[:, 0] - x[0]) ** 2 + (poses[:, 1] - x[1]) ** 2) / sigma_xy**2
        d2 += (angle_diff(poses[:, 2], x[2]) / sigma_yaw) ** 2
        k = w * np.exp(-0.5 * d2)
        dens = float(k.sum())
        if it == iterations or dens <= 1e-300:
            break
        k = k / dens
        new = np.array([k @ poses[:, 0], k @ poses[:, 1], np.arctan2(k @ np.sin(poses[:, 2]), k @ np.cos(poses[:, 2]))])
        if np.hypot(*(new[:2] - x[:2])) < 1e-4 and abs(float(angle_diff(new[2], x[2]))) < 1e-4:
            x = new
            continue
        x = new
    return x, dens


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


__all__ = ["Tracker", "TrackerConf", "OdometryOnlyConf", "Method"]
