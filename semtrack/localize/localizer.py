"""The single-frame localizer: observation -> calibrated log-volume -> top-K -> refined pose.

``Localizer(maps)`` takes the plan's 10-degree ray bank at 0.1 m (built or loaded from the cache),
its exact ray caster and room-type masks from a ``semtrack.maps.PlanMaps`` (or wraps a bare
``Floorplan`` in maps of its own); ``localize(obs)`` returns the pose, the refined candidates and the
volume with per-stage timings; ``log_likelihood(obs)`` is the tracker's observation model (the
same volume); ``score_poses(obs, poses)`` scores particles with all 40 rays at their exact poses
on a 1-degree bank (built lazily).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field
from typing import Any, ClassVar, cast

import numba
import numpy as np
from numpy.typing import ArrayLike

from ..config import ANGLE_DEG, Range, check_ranges, coerce, invalid
from ..errors import ObservationError
from ..floorplan.model import Floorplan
from ..geometry import Grid, heading_bins
from ..maps import PlanMaps
from ..rays.bank import DEFAULT_HEADING_STEP_DEG, DEFAULT_RESOLUTION, CacheDir, RayBank
from ..rays.cast import DEFAULT_DOOR_MIN_DIST, DEFAULT_MAX_RANGE
from ..types import DEFAULT_NUM_RAYS, Observation
from .extract import converge_candidates, default_stages, refine_candidates, sweep_headings, topk_candidates
from .volume import (
    CoarseRays,
    CoarseSampler,
    EnergyRows,
    Fusion,
    SemanticScore,
    VolumeBuilder,
    VolumeParams,
    VolumeResult,
    coarse_angles,
    semantic_cost_table,
    spread_weights,
)

logger = logging.getLogger(__name__)

#: ``refine_heading_sweep`` skips the headings this close to the cell's own (the stages search those).
SWEEP_EXCLUDE_DEG = 30.0


#: Volume entries (inside cells x headings) scored per second on one core when the bank does
#: not fit in cache (the ILC mall floor: 150 M entries in 6.4 s), and the wait past which a
#: frame's volume is announced (a user sees output within 2 s).
VOLUME_ENTRIES_PER_S = 25e6
LONG_VOLUME_SECONDS = 2.0


@dataclass(frozen=True)
class LocalizerConf:
    """Settings of the single-frame localizer.

    Defaults were chosen on validation homes with seeds disjoint from the reported tables:
    temperatures fitted by ``semtrack eval single --calibrate --homes 20 --poses 25 --seed 2000``
    (noisy sensor; maximum mean log-probability of the true cell, 500 poses: b_d 0.596 m,
    b_s 0.734, log-linear 0.668; mean log P(true cell) -7.12 nats, against -12.4 for a uniform
    volume over those homes),
    choices compared on ``--seed 1000`` (20 x 25) and ``--seed 3000`` (50 x 25):
    ``semantic_score`` l1 (+~1 point R@1 m 30 deg over mismatch), ``fusion`` loglinear (fused
    volume 57.8 % vs 40.1 % R@1 m 30 deg for linear), w_depth 0.4 / 0.5 / 0.6 / 0.7 equal within
    0.2 points (the paper's 0.6 kept), ``min_sep_m`` 0.1 better than 0.3 / 0.5 / 1.0, three
    refinement stages (0.1 / 0.05 / 0.025 m) over two (oracle R@0.1 m 74 % vs 63 %), keeping
    5 / 3 / 2 candidates per stage costs nothing in recall, polishing adds 3 points oracle
    R@0.1 m. See ``semtrack.localize.volume`` for the reasons behind l1 and loglinear.

    Grid and bank:
    :param resolution: cell size of the volume, metres (paper: 0.1).
    :param heading_step_deg: degrees between heading bins (paper: 10 -> 36 bins).
    :param max_range: ray range, metres; :param door_min_dist: open-door labelling distance (m).
    :param num_rays: rays per observation (paper l = 40); observations must have this many.

    Coarse volume:
    :param num_coarse_rays: V coarse rays (paper: 7 in the text, 9 in supplement and code).
    :param coarse_step_deg: degrees between coarse rays (must be a multiple of heading_step_deg).
    :param vote_window: rays in the semantic majority vote (paper: 3).
    :param semantic_score: ``l1`` (class-id L1, reference code; default by validation) or
        ``mismatch`` (paper text).
    :param fusion: ``loglinear`` (default by validation) or ``linear`` (P = w_d P_d + w_s P_s,
        the paper); ``depth`` and ``semantic`` give one cue alone (the ablation rows).
    :param w_depth: w_d (w_s = 1 - w_d); paper's validation on S3D: 0.6.
    :param temp_depth: b_d, metres of summed |depth error| per nat: log P_d = -D / b_d - log Z_d.
    :param temp_semantic: b_s, semantic cost per nat: log P_s = -S / b_s - log Z_s.
    :param temp_loglinear: temperature of the log-linear fusion:
        log P_c = (w_d log P_d + w_s log P_s) / temp_loglinear - log Z.

    Room mask:
    :param use_room_mask: restrict the volume to the predicted room type's cells.
    :param room_threshold: T_room, minimum top room probability (paper, S3D: 0.8).

    Extraction and refinement:
    :param top_k: K candidates (paper: 5). 30, each refined in the first stage, the best 10 of
        them through the later ones (``refine_keep``): on oracle rays the coarse lattice (cell
        centres, 10 deg bins) ranks the truth low near walls and in doorways, where the rays
        change fastest with the pose, and R2V homes hold dozens of near-alike doorways; the
        candidates ranked 16-30 came to the truth in the contenders' search
        (``refine_converge_all_below``). Chosen on generated homes 4711-4750 and 40 R2V plans
        other than the reported ones (oracle method failures near walls / in doorways of 1000,
        K = 15 with 15 / 15 / 15 kept -> 30 with 30 / 10 / 10: generated 6 / 17 -> 6 / 13, R2V
        11 / 12 -> 10 / 9; K = 20: R2V 10 / 12, 25: 10 / 9, 45: 12 / 9; 30 with 30 / 6 / 4:
        12 / 9; noisy rays, validation seed 3000, R@1 m 30 deg within +0.5 points). Earlier, with
        every candidate through every stage: K = 10 -> 15 -> 20, R2V doorways 2.7 -> 2.2 ->
        2.1 %. The reported tables are on unseen homes (README). :param min_sep_m: delta_res,
        NMS separation (0.1 m: no two candidates in one 3 x 3 cell window).
    :param min_sep_deg: ... and in heading: the candidates are peaks of the volume over cells
        and headings (``topk_candidates``), so one cell can be a candidate at two headings more
        than this apart; 180: one per cell at its best heading (the paper's suppression of the
        max over heading). 10 (one bin either way): in a doorway the coarse rays from a cell
        centre can favour a wrong heading, and that cell then shadowed the truth's cell beside it
        at the truth's heading. Tuning sets, oracle method failures, R2V near walls / doorways
        (40 plans ``files[12::25]``; 80 more at ``files[3::25]`` and ``files[9::25]``, per 1000 /
        2000) and generated open / near walls / doorways (homes 4711-4750, per 1000): 180:
        10 / 9, 17 / 27, 1 / 6 / 13; 10: 9 / 6, 15 / 21, 1 / 5 / 13; 20: 11 / 8, 16 / 25,
        1 / 6 / 13; 0 (every local maximum): 10 / 4, 15 / 24, 0 / 7 / 16.
    :param refine_heading_sweep: the best this many cells (with refinement on) also get, as
        one more candidate each, the heading bin that scores best with all rays at the cell
        centre, at least 30 deg from the cell's own (``sweep_headings``): where the coarse rays
        from the cell centre favour the opposite view (a camera in a doorway), the right
        position came out with the wrong heading. Tuning sets, oracle method failures in
        doorways: R2V 13 -> 11, generated 19 -> 18 of 1000 (the best 5 cells: 11, at three times
        the cost; 2 of the 15 cells swapped for them: 16); about 1 ms per localisation.
    :param refine: refine the candidates with all rays.
    :param delta_ang_deg, delta_max_deg: paper's heading perturbations (5, 5 -> -5, 0, +5 deg),
        used in the first stage. Finer ones (2.5 to 5 or to 10 deg) reach the narrow valley of
        a camera in a doorway more often (tuning sets, oracle method failures over the three
        strata: R2V 61 -> 55 / 52 of 9000 poses, generated 19 -> 17 / 17 of 3000) at 25 % / 70 % more
        localisation time (in one process); not kept.
    :param refine_xy_steps_m: position step of each stage (3 x 3 offsets each): beyond the paper,
        which refines the heading only.
    :param refine_fine_yaw_deg: heading steps of the stages after the first.
    :param refine_keep: candidates still refined in each stage after the first (the best so
        far; the first stage refines all of them, its entry is not read).
    :param refine_polish: repeats of the last stage around the best candidate while it moves.
    :param refine_converge_m: after the stages, the contenders (refinement score <=
        ``refine_contend[0]`` x the best + ``refine_contend[1]``) are refined further by a
        pattern search with halving steps down to this position step (``converge_candidates``;
        0: off). On oracle rays near walls it separates the truth from near-twins that the
        stages' last step (2.5 cm, 1.25 deg) leaves tied; 0.4 mm (from 1.5 mm): a camera 8 cm
        from a wall and its mirror twin, whose rays differ by 1.2 cm on one ray, tied at 1.5 mm
        (generated homes 4711-4750, near walls: method failures 2.2 -> 1.6 %).
    :param refine_contend: (factor, margin) of that selection; margin 0.02 (from 0.005): the
        truth's candidate, left at 0.008 by the stages, now contends with a twin at 0.001.
    :param refine_converge_repeats: the search's moves per step size, at most (it goes on while
        a candidate still moves): 12 (from 6): candidates left 4-10 cm off by the stages travel
        to the truth (tuning sets, oracle method failures near walls / in doorways: generated
        11 / 18 -> 6 / 18, R2V 12 / 17 -> 10 / 13 of 1000; 30 repeats: 4 / 18, 11 / 13).
    :param refine_converge_rtol: a move of that search must lower the score by more than this
        fraction of it: with noisy rays (scores ~0.1) the search otherwise kept moving through
        noise, 12 times per step (noisy frames of the benchmark home, in one process: p90
        39 -> 25 ms, mean 18 -> 16 ms); on oracle rays, whose scores fall towards 0, it changes
        little (tuning sets, method failures near walls / in doorways: generated 6 / 18 ->
        6 / 17, R2V 10 / 11 -> 11 / 12; 0.03: 11 / 17, 14 / 16).
    :param refine_converge_below: ... and only when the best score is below this: where the rays
        match some pose almost exactly, the stages' leftover decides between near-twins (0.03
        left candidates that refined only to 0.06-0.08 near the truth undecided). 0.1 (from
        0.15): noisy rays score ~0.08-0.15 at best, where the search moves through noise and
        every candidate contends; at 0.15 the 26-neighbour, 12-repeat search doubled the mean
        localisation time on noisy frames, at 0.1 it costs what the previous search did (oracle
        tuning failures: generated open / doorway 0 / 18 -> 1 / 19, the rest unchanged).
    :param refine_converge_all_below: the candidates that ``refine_keep`` dropped after the
        first stage contend too when the best score is below this (otherwise only those refined
        through every stage do): on oracle rays the truth was among them, 4-10 cm off, where
        a near-twin had won the later stages (tuning sets, R2V doorways: 18 method failures of
        1000 with them left out, 9 with them in; 0.03: 10). With noisy rays (best ~0.05-0.1)
        they would all contend, at twice the mean localisation time, for under half a point.
    :param refine_alpha: alpha of the refinement score; None = w_depth (the paper).

    Particle scoring:
    :param fine_heading_step_deg: heading step of the ``score_poses`` bank (1 degree).

    Per-ray depth spreads (``Observation.depth_b``, the Laplace scale of each ray's log depth;
    observations without them score exactly as before):
    :param use_depth_spread: weight each depth ray by its spread where the observation has one.
    :param spread_b_ref: the spread at and below which a ray counts fully; a ray of spread b
        weighs ``clip(spread_b_ref / b, spread_w_min, 1)`` (``volume.spread_weights``, eighths)
        in the volume, the histogram filter's fused update, the refinement and ``score_poses``.
    :param spread_w_min: the smallest weight (0: a hopeless ray drops out).
        ``spread_b_ref`` 0.08 is the noisy sensor's nominal spread (the temperatures were fitted
        on its rays); on ``--seed 3000`` (50 x 25, ``sensor.emit_depth_b``, full method R@1 m
        30 deg, 67.5 % without spreads): 0.04 / 0.08 / 0.15 / 0.3 -> 68.2 / 68.6 / 67.8 /
        67.7 %. For a network, the median of its calibrated spreads on validation images.
    :param spread_d_ref: > 0: a ray's spread in metres counts, b d / spread_d_ref in place of b
        (a Laplace of scale b in log depth is one of scale b d in metres, so a far ray of the
        same b is less sure in metres); 0: b alone. Seed 3000 as above: 2 / 4 m -> 68.8 / 68.6 %,
        within two poses of b alone: off.
    """

    resolution: float = DEFAULT_RESOLUTION
    heading_step_deg: float = DEFAULT_HEADING_STEP_DEG
    max_range: float = DEFAULT_MAX_RANGE
    door_min_dist: float = DEFAULT_DOOR_MIN_DIST
    num_rays: int = DEFAULT_NUM_RAYS
    num_coarse_rays: int = 9
    coarse_step_deg: float = 10.0
    vote_window: int = 3
    semantic_score: str = "l1"
    fusion: str = "loglinear"
    w_depth: float = 0.6
    temp_depth: float = 0.596
    temp_semantic: float = 0.734
    temp_loglinear: float = 0.668
    use_room_mask: bool = True
    room_threshold: float = 0.8
    top_k: int = 30
    min_sep_m: float = 0.1
    min_sep_deg: float = 10.0
    refine_heading_sweep: int = 2
    refine: bool = True
    delta_ang_deg: float = 5.0
    delta_max_deg: float = 5.0
    refine_xy_steps_m: tuple[float, ...] = (0.1, 0.05, 0.025)
    refine_fine_yaw_deg: tuple[float, ...] = (2.5, 1.25)
    refine_keep: tuple[int, ...] = (30, 10, 10)
    refine_polish: int = 3
    refine_converge_m: float = 0.0004
    refine_contend: tuple[float, float] = (2.0, 0.02)
    refine_converge_repeats: int = 12
    refine_converge_rtol: float = 0.01
    refine_converge_below: float = 0.1
    refine_converge_all_below: float = 0.05
    refine_alpha: float | None = None
    fine_heading_step_deg: float = 1.0
    use_depth_spread: bool = True
    spread_b_ref: float = 0.08
    spread_w_min: float = 0.0
    spread_d_ref: float = 0.0

    #: Ranges of the settings the commands' flags set too (``config.check_ranges``).
    RANGES: ClassVar[dict[str, Range]] = {
        "resolution": Range(0.01, 10.0, "a cell size in [0.01, 10] metres"),
        "heading_step_deg": ANGLE_DEG,
        "fine_heading_step_deg": ANGLE_DEG,
        "max_range": Range(0.0, 1000.0, "a range in (0, 1000] metres", low_open=True),
        "top_k": Range(1, 10_000, "a positive integer (at most 10000)", integer=True),
    }

    def __post_init__(self) -> None:
        check_ranges(self)
        for name, kind in (("semantic_score", SemanticScore), ("fusion", Fusion)):
            try:
                kind(getattr(self, name))
            except ValueError:
                raise invalid(
                    self, name, f"expected one of {', '.join(m.value for m in kind)}, got {getattr(self, name)!r}"
                ) from None
        for name in (
            "resolution",
            "heading_step_deg",
            "temp_depth",
            "temp_semantic",
            "temp_loglinear",
            "fine_heading_step_deg",
            "max_range",
            "spread_b_ref",
        ):
            if not getattr(self, name) > 0:
                raise invalid(self, name, f"must be > 0, got {getattr(self, name)}")
        if not 0.0 <= self.w_depth <= 1.0:
            raise invalid(self, "w_depth", f"must be in [0, 1], got {self.w_depth}")
        for name in ("min_sep_m", "min_sep_deg"):
            if not (getattr(self, name) >= 0 and np.isfinite(getattr(self, name))):
                raise invalid(self, name, f"must be >= 0, got {getattr(self, name)}")
        if not (self.spread_d_ref >= 0 and np.isfinite(self.spread_d_ref)):
            raise invalid(self, "spread_d_ref", f"must be >= 0 (0: off), got {self.spread_d_ref}")
        if not 0.0 <= self.spread_w_min <= 1.0:
            raise invalid(self, "spread_w_min", f"must be in [0, 1], got {self.spread_w_min}")
        if self.top_k < 1:
            raise invalid(self, "top_k", f"must be >= 1, got {self.top_k}")
        object.__setattr__(self, "refine_xy_steps_m", tuple(float(v) for v in self.refine_xy_steps_m))
        object.__setattr__(self, "refine_fine_yaw_deg", tuple(float(v) for v in self.refine_fine_yaw_deg))
        object.__setattr__(self, "refine_keep", tuple(int(v) for v in self.refine_keep))
        if not (self.refine_converge_m >= 0 and np.isfinite(self.refine_converge_m)):
            raise invalid(self, "refine_converge_m", f"must be >= 0 (0: off), got {self.refine_converge_m}")
        if not 0.0 <= self.refine_converge_rtol < 1.0:
            raise invalid(self, "refine_converge_rtol", f"must be in [0, 1), got {self.refine_converge_rtol}")
        if self.refine_converge_repeats < 1:
            raise invalid(self, "refine_converge_repeats", f"must be >= 1, got {self.refine_converge_repeats}")
        if not self.refine_converge_below >= 0:
            raise invalid(self, "refine_converge_below", f"must be >= 0, got {self.refine_converge_below}")
        if not self.refine_converge_all_below >= 0:
            raise invalid(self, "refine_converge_all_below", f"must be >= 0, got {self.refine_converge_all_below}")
        contend = tuple(float(v) for v in self.refine_contend)
        if len(contend) != 2 or not all(v >= 0 and np.isfinite(v) for v in contend):
            raise invalid(self, "refine_contend", f"must be (factor, margin), both >= 0, got {self.refine_contend}")
        object.__setattr__(self, "refine_contend", contend)

    @property
    def volume_params(self) -> VolumeParams:
        return VolumeParams(Fusion(self.fusion), self.w_depth, self.temp_depth, self.temp_semantic, self.temp_loglinear)

    @property
    def alpha(self) -> float:
        return self.w_depth if self.refine_alpha is None else float(self.refine_alpha)


@dataclass
class LocalizationResult:
    """The outcome of ``Localizer.localize``.

    :param pose: (3,) x, y metres, yaw radians: the best refined candidate (or the volume's
        argmax when refinement is off).
    :param candidates: (K, 3) candidate poses, best first (refined when refinement is on); K =
        ``top_k`` + ``refine_heading_sweep`` (the best cells again, at their swept headings).
    :param candidate_scores: (K,) refinement scores (lower is better), or the negated coarse
        log-probabilities when refinement is off.
    :param coarse_candidates: (K, 3) the candidates at their cell centres and heading bins.
    :param coarse_log_probs: (K,) their log-probabilities in the volume.
    :param log_volume: (O, H, W) float32 normalised log-volume on ``grid`` x headings.
    :param timings_ms: per stage: ``interpolate``, ``volume``, ``topk``, ``refine``, ``total``.
    :param room: room type index used as a mask, or None.
    """

    pose: np.ndarray
    candidates: np.ndarray
    candidate_scores: np.ndarray
    coarse_candidates: np.ndarray
    coarse_log_probs: np.ndarray
    log_volume: np.ndarray
    timings_ms: dict[str, float] = field(default_factory=dict)
    room: int | None = None

    @property
    def coarse_pose(self) -> np.ndarray:
        """The volume's argmax (top-1 coarse candidate), (3,)."""
        return self.coarse_candidates[0]


@numba.njit(cache=True, fastmath=True)
def _score_poses_kernel(
    depth_hwo: np.ndarray,
    cls_hwo: np.ndarray,
    inside: np.ndarray,
    x0: float,
    y0: float,
    res: float,
    step: float,
    poses: np.ndarray,
    angles: np.ndarray,
    d_obs: np.ndarray,
    w_obs: np.ndarray,
    lab: np.ndarray,
    cost: np.ndarray,
    out_d: np.ndarray,
    out_s: np.ndarray,
    ok: np.ndarray,
) -> None:
    """Summed |depth error| and semantic cost of the rays of each pose, on a cell-major bank
    (H, W, O): nearest cell, depth linear between the two heading bins, class of the nearer bin.
    ``w_obs`` (R,) float32: each ray's depth weight, or empty (unweighted)."""
    h, w, n_o = depth_hwo.shape
    n_r = angles.shape[0]
    use_w = w_obs.shape[0] > 0
    inv_step = 1.0 / step
    ray_bins = np.empty(n_r)
    for r in range(n_r):
        ray_bins[r] = angles[r] * inv_step
    cost_r = np.empty((n_r, cost.shape[1]), np.float32)  # cost of each ray's label per bank class
    for r in range(n_r):
        for c in range(cost.shape[1]):
            cost_r[r, c] = cost[lab[r], c]
    for p in range(poses.shape[0]):
        col = int(np.floor((poses[p, 0] - x0) / res))
        row = int(np.floor((poses[p, 1] - y0) / res))
        if row < 0 or row >= h or col < 0 or col >= w or not inside[row, col]:
            ok[p] = False
            out_d[p] = 0.0
            out_s[p] = 0.0
            continue
        ok[p] = True
        dcell = depth_hwo[row, col]
        ccell = cls_hwo[row, col]
        base = poses[p, 2] * inv_step
        base -= n_o * np.floor(base / n_o)  # [0, O)
        sd = np.float32(0.0)
        ss = np.float32(0.0)
        for r in range(n_r):
            f = base + ray_bins[r]
            if f < 0.0:
                f += n_o
            elif f >= n_o:
                f -= n_o
            k0 = int(f)
            if k0 >= n_o:  # f rounded up to O
                k0 = n_o - 1
            t = np.float32(f - k0)
            k1 = k0 + 1
            if k1 == n_o:
                k1 = 0
            d = dcell[k0] + t * (dcell[k1] - dcell[k0])
            kn = k1 if t >= 0.5 else k0
            if use_w:
                sd += w_obs[r] * abs(np.float32(d_obs[r]) - d)
            else:
                sd += abs(np.float32(d_obs[r]) - d)
            ss += cost_r[r, ccell[kn]]
        out_d[p] = sd
        out_s[p] = ss


class Localizer:
    """Single-frame localisation on one floorplan.

    :param plan: the plan's ``PlanMaps`` at ``conf.resolution`` (shared with the tracker and the
        simulated sensor), or a ``Floorplan`` to build maps for (``PlanMaps.of``).
    :param conf: LocalizerConf, a dict of overrides, or None.
    :param cache_dir: ray-bank cache folder of new maps (None: ``$SEMTRACK_CACHE`` or
        ``~/.cache/semtrack``; False: no cache); maps passed in keep their own.
    """

    default_conf = LocalizerConf()

    def __init__(
        self,
        plan: Floorplan | PlanMaps,
        conf: LocalizerConf | dict[str, object] | None = None,
        cache_dir: CacheDir = None,
    ) -> None:
        conf = coerce(LocalizerConf, conf, "localizer")
        self.conf = conf
        from ..rays.bank import BANK_BYTES_PER_CELL_HEADING, VOLUME_BYTES_PER_CELL_HEADING, check_memory

        check_memory(
            plan if isinstance(plan, Floorplan) else plan.plan,
            conf.resolution,
            round(360 / conf.heading_step_deg),
            BANK_BYTES_PER_CELL_HEADING + VOLUME_BYTES_PER_CELL_HEADING,
            "the localizer's ray bank and score volumes",
        )  # before any work: a plan too large for this machine says so at once
        self.maps = PlanMaps.of(plan, conf.resolution, cache_dir)
        self.plan = self.maps.plan
        logger.info("Localizer conf: %s", dataclasses.asdict(conf))
        self.caster = self.maps.caster(conf.max_range, conf.door_min_dist)
        self.bank = self.maps.bank(conf.heading_step_deg, conf.max_range, conf.door_min_dist)
        # The rooms grown through their doorways and wall gaps: a camera in a doorway, or in a gap
        # between room polygons (type ``other``), keeps its true cell under the mask.
        self.room_masks = self.maps.room_type_masks_open
        self.builder = VolumeBuilder(self.bank, self.room_masks)
        cells = int(self.bank.inside.sum())
        entries = cells * self.bank.num_headings
        if entries > LONG_VOLUME_SECONDS * VOLUME_ENTRIES_PER_S:  # say so before a long wait with no output
            logger.warning(
                "plan %s: a frame's volume is %d inside cells x %d headings: about %.0f s a frame on one "
                "core (coarser cells or headings are faster: --set localizer.resolution=..., "
                "localizer.heading_step_deg=...)",
                self.plan.name or "(unnamed)",
                cells,
                self.bank.num_headings,
                entries / VOLUME_ENTRIES_PER_S,
            )
        self._fine: tuple[np.ndarray, np.ndarray, RayBank] | None = None
        self._norm_cache: tuple[Observation, tuple[float, float]] | None = None
        self._conf_flipped: tuple[LocalizerConf, LocalizerConf] | None = None  # (conf, its room-mask flip)
        self._sub_norm_cache: tuple[Observation, int, tuple[float, float]] | None = None
        self._samplers: dict[tuple[int, float, int, float, int], CoarseSampler] = {}
        self._coarse(_dummy_observation(conf.num_rays), conf)  # validates the coarse-ray geometry

    # ------------------------------------------------------------------ properties
    @property
    def grid(self) -> Grid:
        return self.bank.grid

    @property
    def num_headings(self) -> int:
        return self.bank.num_headings

    def headings(self) -> np.ndarray:
        """Yaw of each heading bin, (O,) radians."""
        return heading_bins(self.num_headings)

    # ------------------------------------------------------------------ helpers
    def _check(self, obs: Observation) -> None:
        if not isinstance(obs, Observation):
            raise ObservationError(f"expected an Observation, got {type(obs).__name__}")
        obs.validate(expected_rays=self.conf.num_rays)

    def _coarse(self, obs: Observation, conf: LocalizerConf) -> CoarseRays:
        key = (obs.num_rays, obs.fov_deg, conf.num_coarse_rays, conf.coarse_step_deg, conf.vote_window)
        sampler = self._samplers.get(key)
        if sampler is None:
            sampler = CoarseSampler(
                obs.angles,
                coarse_angles(conf.num_coarse_rays, conf.coarse_step_deg),
                conf.vote_window,
                self.bank.heading_step_rad,
            )
            self._samplers[key] = sampler
        rays = sampler(obs.depth, obs.sem_labels)
        if obs.depth_b is not None and conf.use_depth_spread:
            w = spread_weights(
                _metric(sampler.spread(obs.depth_b), rays.depth, conf), conf.spread_b_ref, conf.spread_w_min
            )
            if np.any(w < 1.0):  # all 1: the unweighted energies, bit for bit, on the faster loops
                rays = dataclasses.replace(rays, weights=w)
        return rays

    def ray_weights(self, obs: Observation, conf: LocalizerConf | None = None) -> np.ndarray | None:
        """The weight of each of the observation's rays (R,) in the refinement and
        ``score_poses`` (``spread_weights`` of ``depth_b``), or None where every ray weighs 1."""
        conf = conf or self.conf
        if obs.depth_b is None or not conf.use_depth_spread:
            return None
        w = spread_weights(_metric(obs.depth_b, obs.depth, conf), conf.spread_b_ref, conf.spread_w_min)
        return w if np.any(w < 1.0) else None

    def room_of(self, obs: Observation, conf: LocalizerConf | None = None) -> int | None:
        """The room type to mask with: the room head's argmax if its probability reaches
        T_room and the plan has cells of that type; else None."""
        conf = conf or self.conf
        if not conf.use_room_mask or obs.room_probs is None:
            return None
        t = int(np.argmax(obs.room_probs))
        if obs.room_probs[t] < conf.room_threshold:
            return None
        return t if self.builder.room_spans(t) is not None else None

    def _volume(
        self, obs: Observation, conf: LocalizerConf, out: np.ndarray | None = None, normalize: bool = True
    ) -> tuple[VolumeResult, CoarseRays, float]:
        t0 = time.perf_counter()
        rays = self._coarse(obs, conf)
        t1 = time.perf_counter()
        vol = self.builder.build(
            rays,
            conf.volume_params,
            semantic_cost_table(conf.semantic_score),
            room=self.room_of(obs, conf),
            out=out,
            normalize=normalize,
        )
        return vol, rays, (t1 - t0) * 1e3

    # ------------------------------------------------------------------ API
    def localize(self, obs: Observation, out: np.ndarray | None = None, **overrides: object) -> LocalizationResult:
        """Localise one observation.

        :param obs: the predicted rays (``conf.num_rays`` of them).
        :param out: optional (O, H, W) float32 buffer for the volume (reuse avoids an allocation).
        :param overrides: LocalizerConf fields to change for this call (e.g. ``fusion="depth"``,
            ``refine=False``, ``use_room_mask=False``: the ablation rows).
        """
        t_start = time.perf_counter()
        self._check(obs)
        # (the fields' types cannot be spelt for **overrides; replace() rejects unknown names)
        conf = dataclasses.replace(self.conf, **cast(dict[str, Any], overrides)) if overrides else self.conf
        t_checked = time.perf_counter()
        vol, rays, t_interp = self._volume(obs, conf, out)
        t_interp += (t_checked - t_start) * 1e3  # validation counts with interpolation
        t1 = time.perf_counter()
        r = int(round(conf.min_sep_m / self.grid.resolution))
        hr = int(round(conf.min_sep_deg * self.num_headings / 360.0))
        ij, kbin, logp = topk_candidates(vol.max_xy, vol.log_volume, conf.top_k, r, hr)
        if ij.shape[0] == 0:
            raise ObservationError("localize: the volume has no finite cell (empty home mask?)")
        xy = self.grid.ij_to_xy(ij)
        coarse = np.column_stack([xy, self.headings()[kbin]])
        weights = self.ray_weights(obs, conf) if conf.refine else None
        t2 = time.perf_counter()
        if conf.refine and conf.refine_heading_sweep > 0:  # the best cells' other headings
            n = min(conf.refine_heading_sweep, ij.shape[0])
            swept, _ = sweep_headings(
                self.caster,
                coarse[:n],
                obs.angles,
                obs.depth,
                obs.sem_labels,
                conf.alpha,
                self.num_headings,
                np.deg2rad(SWEEP_EXCLUDE_DEG),
                weights,
            )
            k_sw = np.round(swept[:, 2] / self.bank.heading_step_rad).astype(np.int64) % self.num_headings
            coarse = np.concatenate([coarse, np.column_stack([coarse[:n, :2], self.headings()[k_sw]])])
            logp = np.concatenate([logp, vol.log_volume[k_sw, ij[:n, 0], ij[:n, 1]]])
        if conf.refine:
            stages = default_stages(
                conf.delta_ang_deg, conf.delta_max_deg, conf.refine_xy_steps_m, conf.refine_fine_yaw_deg
            )
            poses, scores, complete = refine_candidates(
                self.caster,
                coarse,
                obs.angles,
                obs.depth,
                obs.sem_labels,
                stages,
                conf.alpha,
                conf.refine_keep,
                conf.refine_polish,
                weights,
            )
            order = np.argsort(scores, kind="stable")
            poses, scores, complete = poses[order], scores[order], complete[order]
            if conf.refine_converge_m > 0 and stages and scores[0] < conf.refine_converge_below:
                factor, margin = conf.refine_contend
                contend = scores <= factor * scores[0] + margin
                if scores[0] >= conf.refine_converge_all_below:  # only those refined through every stage
                    contend &= complete
                sel = np.flatnonzero(contend)
                last = stages[-1]
                yaw = float(np.max(np.abs(last.yaw_offsets_rad))) if len(last.yaw_offsets_rad) else 0.0
                poses[sel], scores[sel] = converge_candidates(
                    self.caster,
                    poses[sel],
                    scores[sel],
                    obs.angles,
                    obs.depth,
                    obs.sem_labels,
                    conf.alpha,
                    last.xy_step_m / 2,
                    yaw / 2,
                    conf.refine_converge_m,
                    conf.refine_converge_repeats,
                    conf.refine_converge_rtol,
                    weights,
                )
                order = np.argsort(scores, kind="stable")
                poses, scores = poses[order], scores[order]
        else:
            poses, scores = coarse.copy(), -logp.astype(np.float64)
        t3 = time.perf_counter()
        timings = {
            "interpolate": t_interp,
            "volume": (t1 - t_start) * 1e3 - t_interp,  # stages sum to total
            "topk": (t2 - t1) * 1e3,
            "refine": (t3 - t2) * 1e3,
            "total": (t3 - t_start) * 1e3,
        }
        return LocalizationResult(
            poses[0].copy(), poses, scores, coarse, logp, vol.log_volume, timings, vol.masked_room
        )

    def log_likelihood(
        self,
        obs: Observation,
        use_room_mask: bool | None = None,
        out: np.ndarray | None = None,
        normalize: bool = True,
    ) -> np.ndarray:
        """The tracker's observation model: the calibrated, normalised log-volume (O, H, W)
        float32 on ``grid`` x ``num_headings`` (-inf outside the home, and outside the predicted
        room when the room mask applies; pass ``use_room_mask=False`` to keep every room).

        ``normalize=False``: for log-linear fusion (one component), the same up to the
        observation's constant log Z, which a Bayes filter's normalisation cancels, at about
        two thirds of the cost (``VolumeBuilder.build``); a linear mixture is normalised anyway."""
        self._check(obs)
        conf = self._with_room_mask(use_room_mask)
        vol = self._volume(obs, conf, out, normalize)[0]
        if vol.masked_room is None and vol.normalized:  # the unmasked volume: score_poses' normalisers
            self._norm_cache = (obs, vol.log_norms)
        return vol.log_volume

    def _with_room_mask(self, use_room_mask: bool | None) -> LocalizerConf:
        """``conf`` with ``use_room_mask`` overridden (None: as configured), made once per value."""
        if use_room_mask is None or bool(use_room_mask) == self.conf.use_room_mask:
            return self.conf
        if self._conf_flipped is None or self._conf_flipped[0] is not self.conf:
            self._conf_flipped = (self.conf, dataclasses.replace(self.conf, use_room_mask=not self.conf.use_room_mask))
        return self._conf_flipped[1]

    def energy_rows(self, obs: Observation, use_room_mask: bool | None = None) -> EnergyRows | None:
        """``log_likelihood(obs, use_room_mask, normalize=False)`` as the inputs of its integer
        energies (``VolumeBuilder.energy_rows``), for a filter that fuses the volume into its
        update; None where the fusion has two components (``linear``)."""
        self._check(obs)
        conf = self._with_room_mask(use_room_mask)
        return self.builder.energy_rows(
            self._coarse(obs, conf),
            conf.volume_params,
            semantic_cost_table(conf.semantic_score),
            room=self.room_of(obs, conf),
        )

    def _fine_bank(self) -> tuple[np.ndarray, np.ndarray, RayBank]:
        """The fine bank of ``score_poses`` (from the maps, built on first use), with its depth
        and classes cell-major."""
        if self._fine is None:
            c = self.conf
            bank = self.maps.bank(c.fine_heading_step_deg, c.max_range, c.door_min_dist)
            # Cell-major (H, W, O): a particle's 40 rays read ~80 adjacent bins, a few cache lines.
            self._fine = (
                np.ascontiguousarray(bank.depth.transpose(1, 2, 0)),
                np.ascontiguousarray(bank.cls.transpose(1, 2, 0)),
                bank,
            )
        return self._fine

    def log_normalizers(self, obs: Observation, stride: int = 1) -> tuple[float, float]:
        """log Z of the volume's components for ``obs``, over every inside cell (no room mask):
        the same numbers as ``log_likelihood(obs, use_room_mask=False)``'s volume, without
        writing a volume. Kept for the last observation (``score_poses`` calls it once per call,
        a tracker once per frame; ``log_likelihood`` of an unmasked volume leaves its own).

        ``stride`` n > 1: the estimate from every n-th cell in x and y and every n-th heading
        (``VolumeBuilder.log_norms``), at ~1 / n^3 of the cost, unless the exact numbers are
        already kept for ``obs``."""
        c = self._norm_cache
        if c is not None and c[0] is obs:
            return c[1]
        conf = self.conf
        if stride > 1:
            sc = self._sub_norm_cache
            if sc is None or sc[0] is not obs or sc[1] != stride:
                rays, table = self._coarse(obs, conf), semantic_cost_table(conf.semantic_score)
                lz_sub = self.builder.log_norms(rays, conf.volume_params, table, stride)
                sc = self._sub_norm_cache = (obs, stride, lz_sub)
            return sc[2]
        lz = self.builder.log_norms(
            self._coarse(obs, conf), conf.volume_params, semantic_cost_table(conf.semantic_score)
        )
        self._norm_cache = (obs, lz)
        return lz

    def score_poses(self, obs: Observation, poses: ArrayLike, normalize: bool = True) -> np.ndarray:
        """Log-likelihood of each pose (N, 3) with all rays cast at its exact pose (1-degree bank,
        nearest cell, depth interpolated between heading bins): the particle filter's weights.

        Same form and calibration as the volume: the per-ray temperatures are the volume's times
        R / V (R = 40 rays, V = 9 coarse rays), so the summed energies have the same scale (each
        ray's depth term weighted by its spread, ``ray_weights``, as the volume's are), and
        with ``normalize`` the volume's log-normalisers are subtracted (computed once per
        observation; pass ``normalize=False`` for relative weights only, which for log-linear
        fusion differ by a constant). Poses outside the home get -inf.

        :returns: (N,) float64.
        """
        self._check(obs)
        p = np.ascontiguousarray(np.atleast_2d(np.asarray(poses, dtype=np.float64)))
        if p.ndim != 2 or p.shape[1] != 3:
            raise ObservationError(f"score_poses: poses must have shape (N, 3), got {p.shape}")
        depth_hwo, cls_hwo, bank = self._fine_bank()
        conf = self.conf
        n = p.shape[0]
        weights = self.ray_weights(obs, conf)
        out_d, out_s, ok = np.empty(n), np.empty(n), np.empty(n, np.bool_)
        g = bank.grid
        _score_poses_kernel(
            depth_hwo,
            cls_hwo,
            bank.inside,
            g.origin_xy[0],
            g.origin_xy[1],
            g.resolution,
            bank.heading_step_rad,
            p,
            obs.angles,
            obs.depth,
            np.empty(0, np.float32) if weights is None else weights.astype(np.float32),
            obs.sem_labels.astype(np.int64),
            semantic_cost_table(conf.semantic_score).astype(np.float64),
            out_d,
            out_s,
            ok,
        )
        params = conf.volume_params
        coef, logw = params.components()
        coef = coef * (conf.num_coarse_rays / obs.num_rays)
        lz = self.log_normalizers(obs) if normalize else (0.0, 0.0)
        e = coef @ np.stack([out_d, out_s])  # 2, N
        if params.num_components == 2:
            ll = np.logaddexp(logw[0] - e[0] - lz[0], logw[1] - e[1] - lz[1])
        elif Fusion(params.fusion) is Fusion.LINEAR:  # w_d in {0, 1}
            c = 0 if params.w_depth >= 1 else 1
            ll = -e[c] - (lz[0] if normalize else 0.0)
        else:
            ll = -e[0] - lz[0]
        return np.where(ok, ll, -np.inf)


def _metric(b: np.ndarray, depth: np.ndarray, conf: LocalizerConf) -> np.ndarray:
    """The spreads the weights read: b, or b d / d_ref with ``spread_d_ref`` (a floor of 1e-9
    keeps a zero depth finite)."""
    if conf.spread_d_ref <= 0:
        return b
    return np.maximum(b * np.asarray(depth, np.float64) / conf.spread_d_ref, 1e-9)


def _dummy_observation(num_rays: int) -> Observation:
    probs = np.zeros((num_rays, 3))
    probs[:, 0] = 1.0
    return Observation(np.ones(num_rays), probs)


__all__ = ["Localizer", "LocalizerConf", "LocalizationResult"]
