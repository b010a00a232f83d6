"""``semtrack eval track``: sequential tracking over simulated walks, per method.

For each of N walks (walk w uses seed ``seed * 1000 + w``): a generated home
(``generate_house``, or the given plans in turn), a human-like walk of T frames
(``sim.walk.simulate_walk``), odometry from the drift model (``sim.odometry.DriftModel``, default
about 2 % of distance), and the simulated ray sensor's observation of every frame. Each frame's
log-likelihood volume is computed once and shared by the methods:

* ``single``: the single-frame localizer on each frame alone (``Localizer.localize``);
* ``histogram``: ``Tracker`` with the histogram filter;
* ``particle``: ``Tracker`` with the particle filter;
* ``particle+smoothing``: the particle run smoothed by GTSAM (``Tracker.smooth``).

Metrics (``eval.metrics``): success@{1, 0.5, 0.3, 0.2} m (all of the last 10 frames within the
threshold, as F3Loc), RMSE of the last 10 frames (succeeded walks and all), full-trajectory RMSE
(unaligned, map frame), median frames to converge (first frame from which the error stays below
1 m; T when never), fraction of frames within 1 m and 30 deg. ``--json`` writes
``{method: {success_1m, success_0.5m, success_0.3m, success_0.2m, rmse_last10_succeeded_m,
rmse_last10_all_m, ate_rmse_m, converge_frames_median, frames_within_1m_30deg}}``; ``--kidnap``
adds ``kidnap_reconverged_20`` (fraction of walks re-converged within 20 frames of the teleport:
the error stays below 1 m from at most 20 frames after it to the end) and
``kidnap_reconverge_frames_median`` to each method; ``--symmetric`` adds the tracker methods run
with a depth-only likelihood (``LocalizerConf.fusion = "depth"``), keyed ``histogram/depth-only``,
``particle/depth-only``, ``particle+smoothing/depth-only``. ``--symmetric`` (= ``mirror``) walks
``generate_house(seed, symmetric=True)``; ``--symmetric rotational`` walks point-symmetric twins
(``twin_house``), the case where depth alone is truly ambiguous.

The tracker's volumes skip the localizer's hard room mask (``TrackerConf.use_room_mask``), the
single-frame rows use the localizer's defaults (room mask on).
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import SemtrackError
from ..parallel import RayTarget, failures, map_tasks
from ..types import Frame, Observation, Odometry
from .metrics import position_errors, reconverge_frames, summarize, walk_metrics

if TYPE_CHECKING:
    from ..floorplan.model import Floorplan
    from ..geometry import Grid
    from ..localize.localizer import Localizer
    from ..maps import PlanMaps
    from ..nets.predictor import NetworkPredictor
    from ..sim.walk import Walk, WalkConf, WalkPlanner

logger = logging.getLogger(__name__)

METHODS = ("single", "histogram", "particle", "particle+smoothing")
KIDNAP_WINDOW = 20


@dataclass
class WalkRun:
    """Everything about one evaluated walk (for plots and tests)."""

    plan: Floorplan
    gt: np.ndarray
    estimates: dict[str, np.ndarray]  # method -> (T, 3)
    beliefs: list[np.ndarray | None] | None  # histogram belief_xy per frame
    grid: Grid
    kidnap_frame: int | None
    metrics: dict[str, dict[str, bool | int | float]]  # method -> walk_metrics


def twin_house(seed: int, drop_windows: float = 0.5) -> Floorplan:
    """A point-symmetric home: ``generate_house(seed)`` and its copy rotated by 180 deg about the
    middle of its right wall, joined by a pair of doors placed symmetrically on the shared wall.

    A rotation is a rigid motion, so with depth alone a pose and its rotated twin are
    indistinguishable at every frame and the odometry fits both: only semantics can tell the two
    halves apart. Room types are copied (the room head cannot help); ``drop_windows`` of the
    copy's windows (every other one) are left out, so windows differ between the halves.
    (Mirror-symmetric plans do not make depth ambiguous for a camera with a heading: a mirrored
    pose sees the mirrored scan, and mirrored motion contradicts the odometry.)
    """
    from ..floorplan.generator import generate_house
    from ..floorplan.model import Floorplan, Opening, Room, Wall

    for attempt in range(50):
        P = generate_house(seed + 100_003 * attempt)
        xs = [p[0] for p in P.outline]
        ys = [p[1] for p in P.outline]
        if min(xs) != 0 or min(ys) != 0 or len(P.outline) != 4:
            continue
        W, h = max(xs), max(ys)

        def rot(p: tuple[float, float], W: float = W, h: float = h) -> tuple[float, float]:
            return (round(2 * W - p[0], 6), round(h - p[1], 6))

        on_line = {i for i, w in enumerate(P.walls) if abs(w.a[0] - W) < 1e-6 and abs(w.b[0] - W) < 1e-6}
        junctions = [
            pt[1] for i, w in enumerate(P.walls) if i not in on_line for pt in (w.a, w.b) if abs(pt[0] - W) < 0.2
        ]
        junctions += [h - y for y in junctions]
        d_ok = None
        for d in np.arange(0.0, h / 2 - 0.7, 0.1):
            if 0 < d < 0.5:
                continue
            spans = [(h / 2 + d - 0.45, h / 2 + d + 0.45), (h / 2 - d - 0.45, h / 2 - d + 0.45)]
            if all(
                lo >= 0.3 and hi <= h - 0.3 and all(y < lo - 0.25 or y > hi + 0.25 for y in junctions)
                for lo, hi in spans
            ):
                d_ok = float(d)
                break
        if d_ok is None:
            continue
        keep = [i for i in range(len(P.walls)) if i not in on_line]
        index = {i: k for k, i in enumerate(keep)}
        walls = [P.walls[i] for i in keep]
        n = len(walls)
        walls += [Wall(rot(w.a), rot(w.b), w.thickness) for w in walls[:n]]
        walls.append(Wall((W, 0.0), (W, h), 0.2))
        shared = len(walls) - 1
        openings = []
        win_k = 0
        for o in P.openings:
            if o.wall in on_line:
                continue
            openings.append(Opening(o.kind, index[o.wall], o.a, o.b, o.is_open))
            keep_copy = True
            if o.kind == "window":
                keep_copy = (win_k % 2 == 1) if drop_windows > 0 else True
                win_k += 1
            if keep_copy:
                openings.append(Opening(o.kind, n + index[o.wall], rot(o.a), rot(o.b), o.is_open))
        centres = [h / 2] if d_ok == 0 else [h / 2 + d_ok, h / 2 - d_ok]
        for c in centres:
            openings.append(Opening("door", shared, (W, round(c - 0.45, 6)), (W, round(c + 0.45, 6)), True))
        rooms = list(P.rooms) + [
            Room(tuple(rot(p) for p in r.polygon), r.type, (r.name or r.type) + "-twin") for r in P.rooms
        ]
        return Floorplan(
            tuple(walls),
            tuple(openings),
            tuple(rooms),
            outline=((0, 0), (2 * W, 0), (2 * W, h), (0, h)),
            name=f"twin-{seed}",
            source=f"twin_house({seed}) from {P.source}",
        )
    raise SemtrackError(f"twin_house({seed}): no layout with a free spot for the connecting doors")


def make_walk(
    plan: Floorplan | PlanMaps,
    num_frames: int,
    seed: int,
    kidnap: bool = False,
    walk_conf: WalkConf | dict[str, object] | None = None,
    planner: WalkPlanner | None = None,
) -> tuple[np.ndarray, np.ndarray, int | None, Walk]:
    """Ground truth (T, 3), true-motion increments (T - 1, 3) the odometry sees, and the kidnap
    frame (or None). With ``kidnap`` the camera is teleported at T // 2 to a pose of another walk
    at least 3 m away, while the increments continue the first walk (odometry unaware)."""
    from ..geometry import between
    from ..sim.walk import simulate_walk

    w = simulate_walk(plan, num_frames, seed=seed, conf=walk_conf, planner=planner)
    gt = w.poses.copy()
    motion = between(w.poses[:-1], w.poses[1:])
    k = None
    if kidnap and num_frames >= 4:
        k = num_frames // 2
        for attempt in range(20):
            w2 = simulate_walk(plan, num_frames, seed=seed + 7919 * (attempt + 1), conf=walk_conf, planner=planner)
            if np.hypot(*(w2.poses[k, :2] - gt[k - 1, :2])) >= 3.0:
                break
        gt[k:] = w2.poses[k:]
        motion[k:] = between(w2.poses[k:-1], w2.poses[k + 1 :])
        # motion[k - 1] (frame k-1 -> k) stays the first walk's: the teleport is not in the odometry.
    return gt, motion, k, w


def evaluate_tracking(
    num_walks: int = 20,
    num_frames: int = 100,
    plans: Sequence[Floorplan] | None = None,
    sensor: str = "noisy",
    seed: int = 0,
    *,
    kidnap: bool = False,
    symmetric: bool | str = False,
    methods: Sequence[str] = METHODS,
    conf: Mapping[str, Mapping[str, object]] | None = None,
    cache_dir: str | Path | None = None,
    progress: bool = True,
    model: str | None = None,
    keep_runs: int = 0,
    workers: int | None = None,
    ray: RayTarget = None,
) -> tuple[dict[str, dict[str, float | None]], list[WalkRun]]:
    """Run the evaluation; returns ({method: summary}, the first ``keep_runs`` WalkRuns).

    Each walk's frames (ground truth, drifting odometry, the simulated sensor's observations)
    run through ``semtrack.pipeline.run`` once per tracker method, sharing the frames'
    log-likelihood volumes.

    :param plans: Floorplans to walk in turn (default: ``generate_house(seed * 1000 + w,
        symmetric=...)``).
    :param symmetric: False; ``"mirror"`` (or True): mirror-symmetric generated homes;
        ``"rotational"``: point-symmetric twins (``twin_house``). Either way the trackers also
        run with a depth-only likelihood.
    :param sensor: ``noisy``, ``oracle`` (the simulated sensor), or ``model``: every frame rendered
        (``semtrack.render``, section ``render``) and its rays predicted by the networks ``model``
        (a checkpoint; None: the shipped model).
    :param workers: walks on a local pool of this many processes (default: serially).
    :param ray: walks as Ray tasks (``semtrack.parallel``): True for a local cluster, or an
        address. Each walk is seeded by its index, so the table is the serial run's, bit for bit.
    :param conf: configuration sections: ``tracker`` (overrides applied to every tracker; the
        method is set per run), ``localizer`` (the fused likelihood), ``drift``, ``walk``, ``render``.
    """
    from ..config import coerce
    from ..localize.localizer import LocalizerConf

    predictor = None
    if sensor == "model":
        from ..nets.predictor import NetworkPredictor

        predictor = NetworkPredictor.load(model, threads=1)  # one frame at a time: 1 thread is fastest
    conf = dict(conf or {})
    methods = tuple(methods)
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise SemtrackError(f"unknown method(s) {', '.join(unknown)}; known: {', '.join(METHODS)}")
    localizer_conf = dict(conf.get("localizer") or {})
    variants = [("", localizer_conf)]
    if symmetric:
        variants.append(("/depth-only", {**localizer_conf, "fusion": "depth"}))
    per_method: dict[str, list[dict[str, float]]] = {}
    reconv: dict[str, list[int | None]] = {}
    runs: list[WalkRun] = []
    resolution = coerce(LocalizerConf, localizer_conf, "localizer").resolution
    t_start = time.perf_counter()
    _CACHE.clear()
    if predictor is not None:
        _CACHE[("predictor", model)] = predictor  # the serial run (and forked workers) reuse it
    tasks = [
        _WalkTask(
            w,
            seed * 1000 + w,
            plans[w % len(plans)] if plans else None,
            w % len(plans) if plans else None,
            num_frames,
            kidnap,
            symmetric,
            sensor,
            model,
            conf,
            methods,
            tuple(variants),
            cache_dir,
            resolution,
            w < keep_runs,
        )
        for w in range(num_walks)
    ]
    results = map_tasks(
        _evaluate_walk,
        tasks,
        workers=workers,
        ray=ray,
        desc="walks",
        unit="walk",
        progress=progress,
        describe=lambda t: f"walk {t.w}, seed {t.wseed}",
    )
    failed = failures(results, "walk")
    if failed:
        for line in failed:
            logger.error("eval track: %s", line)
        if len(failed) == num_walks:
            raise SemtrackError("eval track: every walk failed; the first: " + failed[0])
    for res in results:
        if res.value is None:
            continue
        outcome = res.value
        for name, traj in outcome.estimates.items():
            per_method.setdefault(name, []).append(outcome.metrics[name])
            if outcome.kidnap_frame is not None:
                reconv.setdefault(name, []).append(
                    reconverge_frames(position_errors(traj, outcome.gt), outcome.kidnap_frame)
                )
        if outcome.run is not None:
            runs.append(outcome.run)
    order = [m + suffix for suffix, _ in variants for m in METHODS if m + suffix in per_method]
    table = {m: summarize(per_method[m]) for m in order}
    for m, r in reconv.items():
        ok = [x is not None and x <= KIDNAP_WINDOW for x in r]
        table[m]["kidnap_reconverged_20"] = float(np.mean(ok))
        fr = [x if x is not None else num_frames for x in r]
        table[m]["kidnap_reconverge_frames_median"] = float(np.median(fr))
    logger.info(
        "evaluate_tracking: %d walks x %d frames in %.1f s", num_walks, num_frames, time.perf_counter() - t_start
    )
    return table, runs


#: This process's deterministic, reusable pieces (the maps and localizers of given plans, the
#: networks): a walk's result never depends on whether they were built for it or reused.
_CACHE: dict[tuple[object, ...], object] = {}


@dataclass(frozen=True)
class _WalkTask:
    """Everything one walk depends on (``_evaluate_walk`` is a pure function of it)."""

    w: int
    wseed: int
    plan: Floorplan | None  # a given plan, or None: generated from wseed
    key: int | None  # index of the given plan (shares maps and localizers), None for generated
    num_frames: int
    kidnap: bool
    symmetric: bool | str
    sensor: str
    model: str | None
    conf: dict[str, Mapping[str, object]]
    methods: tuple[str, ...]
    variants: tuple[tuple[str, dict[str, object]], ...]
    cache_dir: str | Path | None
    resolution: float
    keep: bool


@dataclass(frozen=True)
class _WalkOutcome:
    estimates: dict[str, np.ndarray]
    metrics: dict[str, dict[str, bool | int | float]]
    gt: np.ndarray
    kidnap_frame: int | None
    run: WalkRun | None


def _cached(key: tuple[object, ...], make: Callable[[], object]) -> object:
    if key not in _CACHE:
        _CACHE[key] = make()
    return _CACHE[key]


def _evaluate_walk(t: _WalkTask) -> _WalkOutcome:
    """One walk: its plan, frames, every method's estimates and metrics."""
    from ..localize.localizer import Localizer
    from ..maps import PlanMaps

    predictor = None
    if t.sensor == "model":
        from ..nets.predictor import NetworkPredictor

        predictor = _cached(("predictor", t.model), lambda: NetworkPredictor.load(t.model, threads=1))
    if t.plan is not None:
        plan = t.plan
        maps = _cached(
            ("maps", plan.content_hash(), t.resolution, str(t.cache_dir)),
            lambda: PlanMaps(plan, t.resolution, t.cache_dir),
        )
    else:
        plan, _ = _walk_plan(t.w, t.wseed, None, t.symmetric)
        maps = PlanMaps(plan, t.resolution, t.cache_dir)
    assert isinstance(maps, PlanMaps)
    frames, k_kid = _walk_frames(maps, t.num_frames, t.wseed, t.kidnap, t.sensor, t.conf, predictor)  # type: ignore[arg-type]
    gt = np.array([f.ground_truth for f in frames])
    run_est: dict[str, np.ndarray] = {}
    beliefs, grid = None, None
    for suffix, lconf in t.variants:
        key = ("localizer", plan.content_hash(), t.resolution, str(t.cache_dir), suffix, repr(lconf))
        loc = _CACHE.get(key) if t.plan is not None else None
        if loc is None:
            loc = Localizer(maps, lconf or None)
            if t.plan is not None:
                _CACHE[key] = loc
        assert isinstance(loc, Localizer)
        grid = loc.grid if grid is None else grid
        est, b = _track_walk(
            plan, loc, frames, t.methods, suffix, dict(t.conf.get("tracker") or {}), t.wseed, keep_beliefs=t.keep
        )
        run_est.update(est)
        beliefs = beliefs if b is None else b
    metrics = {name: walk_metrics(traj, gt) for name, traj in run_est.items()}
    assert grid is not None  # variants is never empty
    walk_run = WalkRun(plan, gt, run_est, beliefs, grid, k_kid, metrics) if t.keep else None
    return _WalkOutcome(run_est, metrics, gt, k_kid, walk_run)


def _walk_plan(
    w: int, wseed: int, plans: Sequence[Floorplan] | None, symmetric: bool | str
) -> tuple[Floorplan, int | None]:
    """The plan of walk ``w`` and its key for sharing localizers (None: a plan of its own)."""
    from ..floorplan.generator import generate_house

    if plans:
        return plans[w % len(plans)], w % len(plans)
    if symmetric == "rotational":
        return twin_house(wseed), None
    return generate_house(wseed, symmetric=bool(symmetric)), None


def _walk_frames(
    maps: PlanMaps,
    num_frames: int,
    wseed: int,
    kidnap: bool,
    sensor: str,
    conf: Mapping[str, Mapping[str, object] | None],
    predictor: NetworkPredictor | None = None,
) -> tuple[list[Frame], int | None]:
    """A walk's frames: ground truth, drifting odometry of the true motion (0.5 s a frame) and the
    sensor's observations; and the kidnap frame (or None). The walk is planned on ``maps`` when
    its grid has the walk's resolution. With ``predictor`` (``sensor == "model"``) every frame is
    rendered (one home scene per walk, one camera height per walk, the walk's pitch and roll) and
    its rays predicted by the networks; the frames keep their images."""
    from ..config import coerce
    from ..localize.sensor import SimulatedSensor
    from ..pipeline import observation_of
    from ..sim.odometry import DriftModel
    from ..sim.walk import WalkConf

    walk_conf = coerce(WalkConf, dict(conf.get("walk") or {}), "walk")
    on = maps if walk_conf.resolution == maps.resolution else maps.plan
    gt, motion, k_kid, walk = make_walk(on, num_frames, wseed, kidnap, walk_conf)
    drift = DriftModel(dict(conf.get("drift") or {}), seed=wseed)
    odo = [None] + [Odometry(drift.corrupt(m, 0.5), drift.step_cov(m, 0.5)) for m in motion]
    frames = [Frame(t, int(t * 500_000_000), odo[t], ground_truth=gt[t]) for t in range(num_frames)]
    if predictor is not None:
        from ..nets.sensor import RenderedSensor

        camera = RenderedSensor(maps, predictor, wseed, dict(conf.get("render") or {}))
        height = camera.camera()[0]
        pitch_roll = np.degrees(walk.pitch_roll)
        for f in frames:
            f.image = camera.image(gt[f.index], (height, float(pitch_roll[f.index, 0]), float(pitch_roll[f.index, 1])))
            f.observation = observation_of(f, predictor)
        return frames, k_kid
    sensor_ = SimulatedSensor(maps, sensor, seed=wseed)
    for f in frames:
        f.observation = observation_of(f, sensor_)
    return frames, k_kid


def _track_walk(
    plan: Floorplan,
    loc: Localizer,
    frames: list[Frame],
    methods: tuple[str, ...],
    suffix: str,
    tconf: dict[str, object],
    wseed: int,
    keep_beliefs: bool,
) -> tuple[dict[str, np.ndarray], list[np.ndarray | None] | None]:
    """Every method's estimates (T, 3) on one walk with one localizer (``suffix`` names its
    variant), each tracker run through the pipeline on volumes computed once; and the
    histogram's beliefs when ``keep_beliefs``."""
    from ..pipeline import RunContext, run
    from ..track.tracker import Tracker

    obs = [_observation(f) for f in frames]
    # As the histogram tracker asks for them (without the normaliser, which it cancels); the
    # particle filter only samples them (initialisation, injection), which a constant leaves alone.
    mask = bool(tconf.get("use_room_mask", False))
    vols = [loc.log_likelihood(o, use_room_mask=mask, normalize=False) for o in obs]
    out: dict[str, np.ndarray] = {}
    beliefs = None
    if "single" in methods and not suffix:
        out["single"] = np.stack([loc.localize(o).pose for o in obs])
    for method in ("histogram", "particle"):
        if method not in methods and not (method == "particle" and "particle+smoothing" in methods):
            continue
        tr = Tracker(plan, loc, {**tconf, "method": method}, seed=wseed)
        run(frames, tr, RunContext(plan, name=f"walk seed {wseed}", total=len(frames)), volumes=vols)
        if method in methods:
            out[method + suffix] = tr.trajectory()
        if method == "histogram" and not suffix and keep_beliefs:
            beliefs = [e.belief_xy for e in tr.estimates]
        if method == "particle" and "particle+smoothing" in methods:
            out["particle+smoothing" + suffix] = tr.smooth()
    return out, beliefs


def _observation(frame: Frame) -> Observation:
    if frame.observation is None:  # _walk_frames gives every frame the simulated sensor's rays
        raise SemtrackError(f"eval track: frame {frame.index} has no observation")
    return frame.observation


# ----------------------------------------------------------------------------- output
#: The table's columns: (metric key, header, format, what it is: the legend under the table).
COLUMNS = (
    ("success_1m", "S@1m", "{:.2f}", "share of walks whose last 10 frames are all within 1 m"),
    ("success_0.5m", "S@.5m", "{:.2f}", "... within 0.5 m"),
    ("success_0.3m", "S@.3m", "{:.2f}", "... within 0.3 m"),
    ("success_0.2m", "S@.2m", "{:.2f}", "... within 0.2 m"),
    (
        "rmse_last10_succeeded_m",
        "RMSE(S)",
        "{:.3f}",
        "position RMSE of the last 10 frames, m, walks that succeeded at 1 m",
    ),
    ("rmse_last10_all_m", "RMSE(A)", "{:.3f}", "the same over all walks, m"),
    ("ate_rmse_m", "ATE", "{:.3f}", "position RMSE over the whole walk (unaligned), m"),
    ("converge_frames_median", "conv", "{:.1f}", "median frame from which the error stays below 1 m"),
    ("frames_within_1m_30deg", "1m30", "{:.2f}", "share of frames within 1 m and 30 deg"),
    ("kidnap_reconverged_20", "kid<=20", "{:.2f}", "share of walks re-converged within 20 frames of the kidnap"),
    ("kidnap_reconverge_frames_median", "kid.fr", "{:.1f}", "median frames to re-converge after the kidnap"),
)


def format_table(table: Mapping[str, Mapping[str, float | None]]) -> str:
    """The tracking table (markdown), with a legend of its columns under it."""
    cols = [c[:3] for c in COLUMNS if any(c[0] in row for row in table.values())]
    w0 = max([len("method")] + [len(m) for m in table])
    text = {
        m: ["-" if row.get(key) is None else fmt.format(row.get(key)) for key, _, fmt in cols]
        for m, row in table.items()
    }
    widths = [max([len(head)] + [len(t[i]) for t in text.values()]) for i, (_, head, _) in enumerate(cols)]
    lines = [
        "| " + "method".ljust(w0) + " | " + " | ".join(c[1].rjust(w) for c, w in zip(cols, widths)) + " |",
        "|" + "-" * (w0 + 2) + "|" + "|".join("-" * (w + 2) for w in widths) + "|",
    ]
    for m in table:
        lines.append("| " + m.ljust(w0) + " | " + " | ".join(t.rjust(w) for t, w in zip(text[m], widths)) + " |")
    shown = {c[0] for c in cols}
    lines += [f"  {head}: {what}" for key, head, _, what in COLUMNS if key in shown]
    return "\n".join(lines)


#: Colour, line style and width of each method in ``plot_walk``: told apart without colour too.
METHOD_STYLES = {
    "single": ("#777777", ":", 1.0),
    "histogram": ("#1f77b4", "--", 1.4),
    "particle": ("#2ca02c", "-.", 1.4),
    "particle+smoothing": ("#d62728", "-", 1.6),
}


def plot_walk(run: WalkRun, path: str | Path, frame_belief: int | None = None) -> None:
    """PNG of one walk: the plan, ground truth, each method's estimates, and the histogram
    belief (max over heading) at an early frame and at the last frame."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ..floorplan.io import write_atomic

    plot_floorplan: Callable[..., object] | None
    try:
        from ..viz import plot_floorplan
    except ImportError:  # pragma: no cover - viz is optional
        plot_floorplan = None
    fig = Figure(figsize=(16, 5.2), layout="constrained")
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(1, 3, i + 1) for i in range(3)]
    ext = run.grid.extent_xy
    T = len(run.gt)
    fb = 0 if frame_belief is None else min(T - 1, frame_belief)
    for ax, title in zip(axes, ("trajectories", f"histogram belief, frame {fb}", f"histogram belief, frame {T - 1}")):
        if plot_floorplan is not None:
            plot_floorplan(run.plan, ax=ax, show_labels=False, legend=None)  # one legend, in the first panel
        ax.set_title(title)
        ax.set_aspect("equal")
    ax = axes[0]
    ax.plot(run.gt[:, 0], run.gt[:, 1], "k-", lw=3, alpha=0.35, label="ground truth")
    ax.plot(run.gt[0, 0], run.gt[0, 1], "ko", label="start")
    for m, est in run.estimates.items():
        colour, style, width = METHOD_STYLES.get(m, (None, "-", 1.2))
        marker = "." if m == "single" else None
        ls = "none" if m == "single" else style
        ax.plot(est[:, 0], est[:, 1], ls=ls, marker=marker, color=colour, lw=width, ms=3, label=m)
    if run.kidnap_frame is not None:
        ax.plot(*run.gt[run.kidnap_frame, :2], "m*", ms=14, label="kidnap")
    ax.legend(loc="best", fontsize=7, framealpha=0.85)
    image = None
    if run.beliefs:
        for ax, f in ((axes[1], fb), (axes[2], T - 1)):
            b = run.beliefs[f]
            if b is not None:
                v = np.sqrt(b / max(float(b.max()), 1e-30))  # sqrt: secondary modes stay visible
                image = ax.imshow(
                    np.ma.masked_less(v, 0.03),
                    origin="lower",
                    extent=(ext[0], ext[2], ext[1], ext[3]),
                    cmap="viridis",
                    vmin=0,
                    vmax=1,
                    alpha=0.9,
                    zorder=5,
                    interpolation="nearest",
                )
                ax.plot(*run.gt[f, :2], "c+", ms=14, mew=2, zorder=6, label="true position")
                ax.legend(loc="upper right", fontsize=7, framealpha=0.85)
    if plot_floorplan is not None:
        from ..viz import plan_legend_handles

        fig.legend(handles=plan_legend_handles(), loc="outside lower center", ncol=4, fontsize=8, frameon=False)
    if image is not None:
        bar = fig.colorbar(image, ax=axes[1:], shrink=0.8, pad=0.01)
        bar.set_label("belief, max over heading (sqrt, peak = 1)", fontsize=8)
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    write_atomic(path, buf.getvalue())


# ----------------------------------------------------------------------------- CLI
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The evaluation's own options; ``semtrack.cli.eval_cmd`` adds ``--sensor``, ``--config``
    and ``--set`` and resolves them into ``args.conf`` (``SemtrackConf``), ``args.settings`` (the
    settings given), ``args.sensor_name``, ``args.sensor_preset`` and ``args.provenance``."""
    parser.epilog = (
        "example:  semtrack eval track --walks 20 --frames 100 --seed 1 --methods histogram particle "
        "--set tracker.histogram.temperature=0.5 --json track.json"
    )
    g = parser.add_argument_group("data")
    g.add_argument("--walks", type=int, default=20, help="number of walks (one generated home each)")
    g.add_argument("--frames", type=int, default=100, help="frames per walk (0.5 s apart)")
    g.add_argument(
        "--plans", nargs="+", default=None, metavar="FILE", help="plan JSON files to walk instead of generated homes"
    )
    g.add_argument("--seed", type=int, default=0, help="seed of homes, walks, odometry and sensor noise")
    g.add_argument(
        "--kidnap",
        action="store_true",
        help="teleport the camera mid-walk (odometry unaware) and report re-convergence",
    )
    g.add_argument(
        "--symmetric",
        nargs="?",
        const="mirror",
        default=None,
        choices=("mirror", "rotational"),
        help="symmetric homes: mirror-symmetric generated ones (default), or point-symmetric twins "
        "(depth alone truly ambiguous); also runs the trackers with a depth-only likelihood",
    )
    g = parser.add_argument_group("tracker options")
    g.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS, help="methods to evaluate")
    g.add_argument("--cache-dir", default=None, help="ray-bank cache folder")
    g = parser.add_argument_group("output options")
    g.add_argument(
        "--json", default=None, metavar="PATH", help="write {method: metrics, ..., provenance: {...}} as JSON"
    )
    g.add_argument("--plot", default=None, metavar="PATH", help="PNG of the first walk")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    from ..parallel import add_parallel_options

    add_parallel_options(parser.add_argument_group("scale-out (one task per walk, same table as serial)"))


def run(args) -> int:
    from ..floorplan.io import write_atomic

    plans = None
    if args.plans:
        from ..floorplan import load_floorplan

        plans = [load_floorplan(p) for p in args.plans]
    t0 = time.perf_counter()
    table, runs = evaluate_tracking(
        args.walks,
        args.frames,
        plans,
        args.sensor_preset,
        args.seed,
        kidnap=args.kidnap,
        symmetric=args.symmetric or False,
        methods=args.methods,
        conf=args.settings,
        cache_dir=args.cache_dir,
        progress=not args.no_progress,
        keep_runs=1 if args.plot else 0,
        model=getattr(args, "model", None),
        workers=args.workers,
        ray=args.ray,
    )
    print(
        f"semtrack eval track: {args.walks} walks x {args.frames} frames, sensor {args.sensor_name}, seed {args.seed}"
        f"{', kidnap' if args.kidnap else ''}{f', {args.symmetric}-symmetric homes' if args.symmetric else ''}"
        f" ({time.perf_counter() - t0:.1f} s)"
    )
    print(format_table(table))
    if args.json:
        write_atomic(args.json, (json.dumps({**table, "provenance": args.provenance}, indent=1) + "\n").encode())
    if args.plot and runs:
        plot_walk(runs[0], args.plot)
    return 0
