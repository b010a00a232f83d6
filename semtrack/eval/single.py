"""``semtrack eval single``: single-frame localisation recall, as the paper's Table 1 and ablation.

N generated homes (``generate_house(seed + h)``) or given plan files x M random poses per home
(camera inside a room, >= 0.3 m from any obstacle, uniform heading), observed by the simulated
sensor (``noisy`` or ``oracle``) and localised six ways:

==================  ==========================================================================
row                 what
==================  ==========================================================================
depth               argmax of the depth volume alone
semantic            argmax of the semantic volume alone
fused               argmax of the fused volume (``LocalizerConf.fusion``)
fused+refine        best of the top-K fused candidates after refinement with all rays
fused+room          argmax of the fused volume masked to the predicted room (if confident)
fused+room+refine   the full method
==================  ==========================================================================

Recall at 0.1 m, 0.5 m, 1 m (position only) and at 1 m and 30 deg; median position (m) and
heading (deg) errors. Same seed, same table.

With ``strata`` (``--strata``) the same rows are also reported per *pose stratum*
(``STRATA``): ``open`` (the default table's poses, >= 0.3 m from obstacles), ``near_wall``
(0.05-0.3 m from the nearest obstacle, inside a room) and ``doorway`` (in a door opening, >= 0.05 m
from the jambs); each stratum draws its own poses (its own seed), so the default table does not
change. Every failure of the full method (``FAILURE_ROW``: not within 1 m and 30 deg) is then
classified against the exact rays: a *true ambiguity* when the estimate's 40 rays match the
truth's within ``AMBIGUITY_DEPTH_M`` with the same labels, a *method failure* otherwise.

``calibrate_temperatures`` fits the volume's temperatures on simulated validation poses
(``--calibrate``).
"""

from __future__ import annotations

import argparse
import json
import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..errors import SemtrackError
from ..parallel import RayTarget, failures, map_tasks

if TYPE_CHECKING:
    from collections.abc import Iterable, Sequence

    from ..floorplan.model import Floorplan
    from ..localize.localizer import Localizer, LocalizerConf
    from ..localize.sensor import SensorConf
    from ..maps import PlanMaps
    from ..rays.bank import CacheDir
    from ..rays.cast import RayCaster
    from ..render import RenderConf
    from ..types import Observation

logger = logging.getLogger(__name__)

ROWS = ("depth", "semantic", "fused", "fused+refine", "fused+room", "fused+room+refine")
#: With ``--sensor model``: the simulated sensors' rows localised on the same poses, for comparison.
COMPARE_ROWS = {"noisy": ("depth", "fused+room+refine"), "oracle": ("fused+room+refine",)}
COLUMNS = ("recall_0.1m", "recall_0.5m", "recall_1m", "recall_1m_30deg", "median_err_m", "median_err_deg")
POSE_CLEARANCE_M = 0.3
#: The pose strata of ``--strata``: open floor, near a wall, in a doorway.
STRATA = ("open", "near_wall", "doorway")
#: Least distance (m) of a near-wall or doorway camera from any obstacle.
NEAR_WALL_CLEARANCE_M = 0.05
#: The row whose failures are classified, and the depth tolerance of a true ambiguity (m).
FAILURE_ROW = "fused+room+refine"
AMBIGUITY_DEPTH_M = 0.01
#: How far (m, deg) from a failed estimate its exact twin of the truth may lie (``ambiguity_twin``),
#: and the steps (m, deg) of the search for it.
TWIN_REACH_M = 0.1
TWIN_REACH_DEG = 2.0
TWIN_STAGES = ((0.02, 1.0), (0.01, 0.5), (0.005, 0.25), (0.0025, 0.1))
#: Cell size, metres, of the grid poses are drawn on (finer than the localizer's 0.1 m).
POSE_RESOLUTION_M = 0.05


# ----------------------------------------------------------------------------- poses
def sample_poses(
    plan: Floorplan | PlanMaps,
    num: int,
    rng: np.random.Generator,
    clearance: float = POSE_CLEARANCE_M,
    resolution: float = POSE_RESOLUTION_M,
    allowed: Callable[[float, float], bool] | None = None,
) -> np.ndarray:
    """``num`` random poses (num, 3): position uniform over cells inside a room polygon and at
    least ``clearance`` metres from any obstacle (``PlanMaps.free_space`` at ``resolution``,
    jittered within the cell), heading uniform in [-pi, pi).

    :param plan: the plan's ``PlanMaps`` at ``resolution``, or a ``Floorplan`` to build maps for
        (``PlanMaps.of``).
    :param allowed: keep only positions where ``allowed(x, y)`` (e.g. a camera not inside
        furniture), drawing more until there are ``num``.
    """
    from ..errors import FloorplanError
    from ..maps import PlanMaps

    maps = PlanMaps.of(plan, resolution)
    ok = maps.free_space(clearance)
    if maps.plan.rooms:
        ok = ok & maps.room_type_masks.any(axis=0)
    cells = np.argwhere(ok)
    if cells.shape[0] == 0:
        raise FloorplanError(f"plan {maps.plan.name!r}: no free cell {clearance} m away from walls inside a room")
    if allowed is None:
        ij = cells[rng.integers(0, cells.shape[0], num)]
        xy = maps.grid.ij_to_xy(ij) + rng.uniform(-resolution / 2, resolution / 2, (num, 2))
        return np.column_stack([xy, rng.uniform(-np.pi, np.pi, num)])
    kept: list[np.ndarray] = []
    for _ in range(100):
        batch = sample_poses(maps, num, rng, clearance, resolution)
        kept += [p for p in batch if allowed(float(p[0]), float(p[1]))]
        if len(kept) >= num:
            return np.array(kept[:num])
    raise FloorplanError(f"plan {maps.plan.name!r}: fewer than {num} allowed poses in {100 * num} draws")


def sample_stratum(
    plan: Floorplan | PlanMaps, stratum: str, num: int, rng: np.random.Generator, resolution: float = POSE_RESOLUTION_M
) -> np.ndarray:
    """``num`` random poses (num, 3) of one stratum of ``STRATA`` (position uniform over the
    stratum's cells, jittered within the cell; heading uniform); (0, 3) when the plan has none.

    ``open``: ``sample_poses`` (inside a room, >= ``POSE_CLEARANCE_M`` from obstacles).
    ``near_wall``: inside a room, >= ``NEAR_WALL_CLEARANCE_M`` and < ``POSE_CLEARANCE_M`` from obstacles.
    ``doorway``: in a door opening (``PlanMaps.doorway_cells``), >= ``NEAR_WALL_CLEARANCE_M`` from obstacles.
    """
    from ..maps import PlanMaps

    maps = PlanMaps.of(plan, resolution)
    if stratum == "open":
        return sample_poses(maps, num, rng, resolution=resolution)
    # The clearance mask keeps cells whose centre is >= clearance + resolution / 2 from an
    # obstacle, so the jittered position stays >= clearance away.
    near = maps.free_space(NEAR_WALL_CLEARANCE_M)
    if stratum == "near_wall":
        ok = near & ~maps.free_space(POSE_CLEARANCE_M)
        if maps.plan.rooms:
            ok = ok & maps.room_type_masks.any(axis=0)
    elif stratum == "doorway":
        ok = near & maps.doorway_cells
    else:
        raise ValueError(f"unknown pose stratum {stratum!r}; expected one of {', '.join(STRATA)}")
    cells = np.argwhere(ok)
    if cells.shape[0] == 0:
        return np.zeros((0, 3))
    ij = cells[rng.integers(0, cells.shape[0], num)]
    xy = maps.grid.ij_to_xy(ij) + rng.uniform(-resolution / 2, resolution / 2, (num, 2))
    return np.column_stack([xy, rng.uniform(-np.pi, np.pi, num)])


def rays_match(
    caster: RayCaster, est: ArrayLike, gt: ArrayLike, angles: ArrayLike, tol_m: float = AMBIGUITY_DEPTH_M
) -> bool:
    """Whether a camera at ``est`` sees the rays (exact depth and class) of a camera at ``gt``:
    every depth within ``tol_m`` and every label the same (a true ambiguity of the plan)."""
    est, gt = np.asarray(est, np.float64), np.asarray(gt, np.float64)
    ang = np.asarray(angles, np.float64)
    hits = caster.cast(np.stack([est[:2], gt[:2]]), np.stack([est[2] + ang, gt[2] + ang]))
    return bool(np.all(np.abs(hits.depth[0] - hits.depth[1]) <= tol_m) and np.array_equal(hits.cls[0], hits.cls[1]))


def ambiguity_twin(caster: RayCaster, est: ArrayLike, gt: ArrayLike, angles: ArrayLike) -> np.ndarray:
    """The pose near ``est`` (within ``TWIN_REACH_M`` and ``TWIN_REACH_DEG``) whose exact rays are
    closest to those of a camera at ``gt``: a local search from ``est`` against the truth's exact
    rays, to steps of 2.5 mm and 0.1 deg. The localizer's refinement stops at 2.5 cm steps, so
    an estimate that found the plan's twin of the truth matches it only to about 2 cm; its twin
    matches it exactly. Returns ``est`` when the search leaves the reach."""
    from ..localize.extract import RefineStage, refine_candidates

    est, gt = np.asarray(est, np.float64), np.asarray(gt, np.float64)
    ang = np.asarray(angles, np.float64)
    truth = caster.cast(gt[None, :2], (gt[2] + ang)[None])
    stages = [RefineStage(step, np.deg2rad([-yaw, 0.0, yaw])) for step, yaw in TWIN_STAGES]
    twin = refine_candidates(caster, est[None], ang, truth.depth[0], truth.cls[0], stages, 1.0, polish=40).poses[0]
    moved_deg = abs(np.rad2deg(np.angle(np.exp(1j * (twin[2] - est[2])))))
    if np.hypot(*(twin[:2] - est[:2])) > TWIN_REACH_M or moved_deg > TWIN_REACH_DEG:
        return est
    return twin


def pose_errors(est: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position error (m) and absolute heading error (deg) of poses (N, 3) or (3,)."""
    from .metrics import heading_errors_deg, position_errors

    est, gt = np.atleast_2d(est), np.atleast_2d(gt)
    return position_errors(est, gt), heading_errors_deg(est, gt)


def recall_metrics(err_m: ArrayLike, err_deg: ArrayLike) -> dict[str, float]:
    """The table's columns for one row (recalls as fractions)."""
    err_m, err_deg = np.asarray(err_m), np.asarray(err_deg)
    return {
        "recall_0.1m": float(np.mean(err_m < 0.1)),
        "recall_0.5m": float(np.mean(err_m < 0.5)),
        "recall_1m": float(np.mean(err_m < 1.0)),
        "recall_1m_30deg": float(np.mean((err_m < 1.0) & (err_deg < 30.0))),
        "median_err_m": float(np.median(err_m)),
        "median_err_deg": float(np.median(err_deg)),
    }


def _plan_seed(seed: int, h: int) -> np.random.SeedSequence:
    return np.random.SeedSequence([int(seed), int(h), 0x5EED])


def _stratum_seed(seed: int, h: int, stratum: str) -> np.random.SeedSequence:
    """A stratum's own seed: the default poses and noise (``_plan_seed``) stay as they are."""
    return np.random.SeedSequence([int(seed), int(h), 0x5EED, 1 + STRATA.index(stratum)])


def failure_summary(
    err_m: ArrayLike, err_deg: ArrayLike, ambiguous: ArrayLike, strict: ArrayLike | None = None
) -> dict[str, float]:
    """Poses, failures (not within 1 m and 30 deg), true ambiguities and method failures among
    them, as counts and fractions of the poses.

    :param ambiguous: per pose, whether the estimate, or its twin of the truth near it
        (``ambiguity_twin``), sees the truth's rays (``rays_match``): a true ambiguity.
    :param strict: per pose, whether the estimate itself does (``true_ambiguities_strict``).
    """
    em, ed, amb = np.asarray(err_m), np.asarray(err_deg), np.asarray(ambiguous, bool)
    fail = ~((em < 1.0) & (ed < 30.0))
    n = int(em.shape[0])
    amb_n, meth_n = int(np.sum(fail & amb)), int(np.sum(fail & ~amb))
    strict_n = int(np.sum(fail & np.asarray(strict, bool))) if strict is not None else amb_n

    def rate(k: int) -> float:
        return k / n if n else float("nan")

    return {
        "poses": n,
        "failures": int(fail.sum()),
        "true_ambiguities": amb_n,
        "true_ambiguities_strict": strict_n,
        "method_failures": meth_n,
        "failure_rate": rate(int(fail.sum())),
        "ambiguity_rate": rate(amb_n),
        "ambiguity_strict_rate": rate(strict_n),
        "method_failure_rate": rate(meth_n),
    }


# ----------------------------------------------------------------------------- evaluation
def evaluate_single(
    plans: Iterable[Floorplan],
    poses_per_plan: int,
    sensor_preset: str | SensorConf = "noisy",
    seed: int = 0,
    conf: LocalizerConf | dict[str, object] | None = None,
    cache_dir: CacheDir = None,
    progress: bool = False,
    rows: Sequence[str] = ROWS,
    return_errors: bool = False,
    model: str | None = None,
    render: RenderConf | dict[str, object] | None = None,
    workers: int | None = None,
    ray: RayTarget = None,
    strata: Sequence[str] = (),
) -> dict:
    """Localise ``poses_per_plan`` simulated observations per plan, every way in ``rows``.

    :param plans: Floorplans. :param sensor_preset: ``noisy``, ``oracle``, a SensorConf, or
        ``model``: each pose's view rendered (``semtrack.render``, settings ``render``) and its rays
        predicted by the networks ``model`` (a checkpoint; None: the shipped model). Poses are then
        drawn only where a camera can stand (not inside the rendered furniture), and the same
        poses are also localised with the ``noisy`` and ``oracle`` sensors, reported as rows
        ``noisy ROW`` and ``oracle ROW`` (``COMPARE_ROWS``) beside the model's.
    :param seed: seeds poses and sensor noise (per plan: SeedSequence([seed, plan index])).
    :param conf: LocalizerConf or dict of overrides. :param cache_dir: ray-bank cache.
    :param workers: homes on a local pool of this many processes; ``ray``: homes as Ray tasks
        (``semtrack.parallel``). Each home is seeded by its index: the table is the serial one.
    :param strata: pose strata of ``STRATA`` to evaluate too, each on poses of its own
        (``sample_stratum``, seeded apart from the default poses, which do not change); not
        with ``model``.
    :returns: {row: metrics} (see ``recall_metrics``); with ``return_errors`` also
        ``{"_errors": {row: (err_m, err_deg)}}``; with ``strata`` also ``{"_strata": {stratum:
        {"rows": {row: metrics}, "failures": failure_summary of FAILURE_ROW}}}``.
    """
    strata = tuple(strata)
    for st in strata:
        if st not in STRATA:
            raise SemtrackError(f"eval single: unknown stratum {st!r}; expected one of {', '.join(STRATA)}")
    plans = list(plans)
    learned = isinstance(sensor_preset, str) and sensor_preset == "model"
    predictor = None
    if learned:
        if strata:
            raise SemtrackError("eval single: --strata works with the simulated sensors, not --sensor model")
        from ..nets.predictor import NetworkPredictor

        predictor = NetworkPredictor.load(model, threads=1)  # one frame at a time: 1 thread is fastest
    # (row label, sensor key, localizer row)
    table = [(r, "main", r) for r in rows]
    if learned:
        table += [(f"{s} {r}", s, r) for s, rs in COMPARE_ROWS.items() for r in rs]
    errors: dict[str, tuple[list[float], list[float]]] = {label: ([], []) for label, _, _ in table}
    _PREDICTORS.clear()
    if predictor is not None:
        _PREDICTORS[model] = predictor  # the serial run (and forked workers) reuse it
    tasks = [
        _HomeTask(h, plan, poses_per_plan, sensor_preset, seed, conf, cache_dir, tuple(table), model, render, strata)
        for h, plan in enumerate(plans)
    ]
    results = map_tasks(
        _evaluate_home,
        tasks,
        workers=workers,
        ray=ray,
        desc="eval single",
        unit="home",
        progress=progress,
        describe=lambda t: f"home {t.h} ({t.plan.name})",
    )
    bad = failures(results, "home")
    for line in bad:
        logger.error("eval single: %s", line)
    if bad and len(bad) == len(tasks):
        raise SemtrackError("eval single: every home failed; the first: " + bad[0])
    extra: dict[str, tuple[list[float], list[float]]] = {}
    for res in results:
        for label, (em, ed) in (res.value or {}).items():
            dest = errors[label] if label in errors else extra.setdefault(label, ([], []))
            dest[0].extend(em)
            dest[1].extend(ed)
    out: dict[str, dict] = {label: recall_metrics(*errors[label]) for label, _, _ in table}
    if strata:
        out["_strata"] = {st: _stratum_table(st, extra, [label for label, _, _ in table]) for st in strata}
    if return_errors:
        out["_errors"] = {label: (np.asarray(errors[label][0]), np.asarray(errors[label][1])) for label, _, _ in table}
    return out


def _stratum_table(
    stratum: str, errors: dict[str, tuple[list[float], list[float]]], labels: Sequence[str]
) -> dict[str, object]:
    """One stratum's rows and failure summary from the homes' ``stratum/label`` errors."""
    none: tuple[list[float], list[float]] = ([], [])
    rows = {
        lab: recall_metrics(*errors[f"{stratum}/{lab}"]) for lab in labels if errors.get(f"{stratum}/{lab}", none)[0]
    }
    key = f"{stratum}/{FAILURE_ROW}" if FAILURE_ROW in labels else f"{stratum}/{labels[-1]}"
    em, ed = errors.get(key, none)
    amb, strict = errors.get(f"{stratum}/_ambiguous", none)
    return {"rows": rows, "failures": failure_summary(em, ed, amb, strict)}


#: This process's networks by checkpoint (deterministic; loaded once per process).
_PREDICTORS: dict[str | None, object] = {}


@dataclass(frozen=True)
class _HomeTask:
    """Everything one home's poses depend on (``_evaluate_home`` is a pure function of it)."""

    h: int
    plan: Floorplan
    poses: int
    sensor_preset: str | SensorConf
    seed: int
    conf: LocalizerConf | dict[str, object] | None
    cache_dir: CacheDir
    table: tuple[tuple[str, str, str], ...]  # (row label, sensor key, localizer row)
    model: str | None
    render: RenderConf | dict[str, object] | None
    strata: tuple[str, ...] = ()


def _evaluate_home(t: _HomeTask) -> dict[str, tuple[list[float], list[float]]]:
    """One home: its poses (seeded by the home's index), observed and localised every way in the
    table; per row label, the position (m) and heading (deg) errors in pose order."""
    from ..localize.localizer import Localizer
    from ..localize.sensor import SimulatedSensor

    table, plan = t.table, t.plan
    errors: dict[str, tuple[list[float], list[float]]] = {label: ([], []) for label, _, _ in table}
    pose_ss, sensor_ss = _plan_seed(t.seed, t.h).spawn(2)
    pose_rng = np.random.default_rng(pose_ss)
    loc = Localizer(plan, t.conf, cache_dir=t.cache_dir)
    buf = np.empty((loc.num_headings, *loc.grid.shape), np.float32)
    if isinstance(t.sensor_preset, str) and t.sensor_preset == "model":
        from ..nets.predictor import NetworkPredictor
        from ..nets.sensor import RenderedSensor

        if t.model not in _PREDICTORS:
            _PREDICTORS[t.model] = NetworkPredictor.load(t.model, threads=1)
        predictor = _PREDICTORS[t.model]
        assert isinstance(predictor, NetworkPredictor)
        camera = RenderedSensor(loc.maps, predictor, sensor_ss, t.render)
        sensors: dict[str, SimulatedSensor | RenderedSensor] = {
            "main": camera,
            **{s: SimulatedSensor(loc.maps, s, seed=sensor_ss) for s in COMPARE_ROWS},
        }
        poses = sample_poses(plan, t.poses, pose_rng, allowed=camera.can_stand)
    else:
        sensors = {"main": SimulatedSensor(loc.maps, t.sensor_preset, seed=sensor_ss)}
        poses = sample_poses(plan, t.poses, pose_rng)
    for gt in poses:
        for key, sensor in sensors.items():
            wanted = [r for _, s, r in table if s == key]
            est = _estimates(loc, sensor.observe(gt), wanted, buf)
            for label, s, r in table:
                if s == key:
                    em, ed = pose_errors(est[r], gt)
                    errors[label][0].append(float(em[0]))
                    errors[label][1].append(float(ed[0]))
    for st in t.strata:
        _evaluate_stratum(t, st, loc, buf, errors)
    return errors


def _evaluate_stratum(
    t: _HomeTask, stratum: str, loc: Localizer, buf: np.ndarray, errors: dict[str, tuple[list[float], list[float]]]
) -> None:
    """One home's poses of one stratum (own seed), observed by the simulated sensor and
    localised every way in the table; errors under ``stratum/label``, and under
    ``stratum/_ambiguous`` (twin, strict) flags: 1.0 where the full method failed and its
    estimate's twin (``ambiguity_twin``), or the estimate itself, sees the truth's exact rays."""
    from ..localize.sensor import SimulatedSensor

    pose_ss, sensor_ss = _stratum_seed(t.seed, t.h, stratum).spawn(2)
    poses = sample_stratum(loc.maps.plan, stratum, t.poses, np.random.default_rng(pose_ss))
    sensor = SimulatedSensor(loc.maps, t.sensor_preset, seed=sensor_ss)
    labels = [(label, r) for label, s, r in t.table if s == "main"]
    wanted = [r for _, r in labels]
    judged = FAILURE_ROW if FAILURE_ROW in wanted else wanted[-1]
    for gt in poses:
        est = _estimates(loc, sensor.observe(gt), wanted, buf)
        for label, r in labels:
            em, ed = pose_errors(est[r], gt)
            dest = errors.setdefault(f"{stratum}/{label}", ([], []))
            dest[0].append(float(em[0]))
            dest[1].append(float(ed[0]))
        em, ed = pose_errors(est[judged], gt)
        failed = not (em[0] < 1.0 and ed[0] < 30.0)
        strict = failed and rays_match(sensor.caster, est[judged], gt, sensor.angles)
        twin = strict or (
            failed
            and rays_match(
                sensor.caster, ambiguity_twin(sensor.caster, est[judged], gt, sensor.angles), gt, sensor.angles
            )
        )
        dest = errors.setdefault(f"{stratum}/_ambiguous", ([], []))
        dest[0].append(1.0 if twin else 0.0)  # the estimate or its twin sees the truth's rays
        dest[1].append(1.0 if strict else 0.0)  # the estimate itself does


def _estimates(loc: Localizer, obs: Observation, rows: Sequence[str], buf: np.ndarray) -> dict[str, np.ndarray]:
    """The pose estimate of each requested row for one observation."""
    est: dict[str, np.ndarray] = {}
    if "depth" in rows:
        est["depth"] = loc.localize(obs, buf, fusion="depth", use_room_mask=False, refine=False).pose
    if "semantic" in rows:
        est["semantic"] = loc.localize(obs, buf, fusion="semantic", use_room_mask=False, refine=False).pose
    if {"fused", "fused+refine"} & set(rows):
        res = loc.localize(obs, buf, use_room_mask=False, refine="fused+refine" in rows)
        est["fused"], est["fused+refine"] = res.coarse_pose, res.pose
    if {"fused+room", "fused+room+refine"} & set(rows):
        res = loc.localize(obs, buf, use_room_mask=True, refine="fused+room+refine" in rows)
        est["fused+room"], est["fused+room+refine"] = res.coarse_pose, res.pose
    return est


# ----------------------------------------------------------------------------- calibration
def calibrate_temperatures(
    plans: Iterable[Floorplan],
    poses_per_plan: int,
    sensor_preset: str | SensorConf = "noisy",
    seed: int = 0,
    conf: LocalizerConf | dict[str, object] | None = None,
    cache_dir: CacheDir = None,
    progress: bool = False,
) -> dict:
    """Fit the volume temperatures on simulated validation poses: each maximises the mean
    log-probability of the true cell (nearest cell centre, nearest heading bin) under its own
    normalised distribution. b_d for the depth volume, b_s for the semantic volume, then the
    log-linear temperature with b_d, b_s fixed. (Maximum likelihood of a softmax temperature:
    the mean log-probability is concave in 1/b, so a golden-section search on log b suffices.)

    :returns: {"temp_depth", "temp_semantic", "temp_loglinear", "mean_logp_*", "samples"}.
    """
    from tqdm import tqdm

    from ..localize.localizer import Localizer
    from ..localize.sensor import SimulatedSensor
    from ..localize.volume import semantic_cost_table

    # Per observation: the true cell's (D, S) and a sparse joint histogram of (D, S) over the
    # inside cells x headings (D in 0.02 m bins, S integer): exact enough for temperatures > 0.1
    # and ~100x smaller than the volumes.
    bin_m = 0.02
    samples = []
    plans = list(plans)
    bar = tqdm(total=len(plans) * poses_per_plan, desc="calibrate", unit="pose", disable=not progress)
    loc = None
    for h, plan in enumerate(plans):
        pose_ss, sensor_ss = _plan_seed(seed, h).spawn(2)
        pose_rng = np.random.default_rng(pose_ss)
        loc = Localizer(plan, conf, cache_dir=cache_dir)
        sensor = SimulatedSensor(loc.maps, sensor_preset, seed=sensor_ss)
        table = semantic_cost_table(loc.conf.semantic_score)
        inside = loc.bank.inside
        for gt in sample_poses(plan, poses_per_plan, pose_rng):
            bar.update(1)
            obs = sensor.observe(gt)
            rays = loc._coarse(obs, loc.conf)
            d, s = loc.builder.costs(rays, table)
            i, j = loc.grid.xy_to_ij(gt[:2])
            k = int(np.rint(gt[2] / loc.bank.heading_step_rad)) % loc.num_headings
            if not inside[i, j]:
                continue
            sel = np.broadcast_to(inside, d.shape)
            nsem = int(table.max()) * rays.num_rays + 1
            q = np.floor(d[sel] / bin_m).astype(np.int64) * nsem + np.rint(s[sel]).astype(np.int64)
            uq, cnt = np.unique(q, return_counts=True)
            samples.append(
                (
                    float(d[k, i, j]),
                    float(s[k, i, j]),
                    (uq // nsem + 0.5) * bin_m,
                    (uq % nsem).astype(np.float64),
                    np.log(cnt),
                )
            )
    bar.close()
    if not samples:
        raise ValueError("calibrate_temperatures: no samples")
    assert loc is not None  # the samples came from a plan's localizer

    def mean_logp(energy):  # energy(D, S) -> E; mean over samples of log P(true cell)
        tot = 0.0
        for dt, st, dc, sc, lc in samples:
            e = energy(dc, sc)
            m = e.min()
            tot += -(energy(dt, st) - m) - np.log(np.exp(lc - (e - m)).sum())
        return tot / len(samples)

    def fit(make):  # maximise mean_logp(make(b)) over log b by golden-section search
        lo, hi = np.log(1e-2), np.log(1e3)
        g = (np.sqrt(5) - 1) / 2
        cache = {}

        def val(x):
            if x not in cache:
                cache[x] = mean_logp(make(np.exp(x)))
            return cache[x]

        a, b = hi - g * (hi - lo), lo + g * (hi - lo)
        for _ in range(30):
            if val(a) > val(b):
                hi, b = b, a
                a = hi - g * (hi - lo)
            else:
                lo, a = a, b
                b = lo + g * (hi - lo)
        x = (lo + hi) / 2
        return float(np.exp(x)), float(val(x))

    b_d, lp_d = fit(lambda b: lambda d, s: d / b)
    b_s, lp_s = fit(lambda b: lambda d, s: s / b)
    w = loc.conf.w_depth
    tau, lp_ll = fit(lambda t: lambda d, s: (w * d / b_d + (1 - w) * s / b_s) / t)
    return {
        "temp_depth": b_d,
        "temp_semantic": b_s,
        "temp_loglinear": tau,
        "mean_logp_depth": lp_d,
        "mean_logp_semantic": lp_s,
        "mean_logp_loglinear": lp_ll,
        "samples": len(samples),
        "semantic_score": loc.conf.semantic_score,
        "sensor": str(sensor_preset),
        "seed": seed,
    }


# ----------------------------------------------------------------------------- CLI
def format_strata(strata: dict, sensor: str) -> str:
    """Per stratum: its table (``format_table``) and the failures of the full method, split into
    true ambiguities and method failures."""
    out = []
    for st, res in strata.items():
        f = res["failures"]
        out.append(f"stratum {st}: {f['poses']} poses")
        if f["poses"]:
            out.append(format_table(res["rows"], sensor))
            out.append(
                f"{FAILURE_ROW} failures (not within 1 m and 30°): {f['failures']} "
                f"({100 * f['failure_rate']:.1f} %) = true ambiguities {f['true_ambiguities']} "
                f"({100 * f['ambiguity_rate']:.1f} %; the estimate's own rays: {f['true_ambiguities_strict']}) "
                f"+ method failures {f['method_failures']} "
                f"({100 * f['method_failure_rate']:.1f} %)"
            )
        out.append("")
    return "\n".join(out)


def format_table(results: dict, sensor: str) -> str:
    """The paper-style table: recalls in %, medians in m and degrees."""
    head = f"{'method':<26}{'R@0.1m':>8}{'R@0.5m':>8}{'R@1m':>8}{'R@1m30°':>9}{'med m':>8}{'med °':>8}"
    lines = [head, "-" * len(head)]
    for row, m in results.items():
        if row.startswith("_") or row == "strata":
            continue
        label = f"oracle {row}" if sensor == "oracle" else row
        lines.append(
            f"{label:<26}{100 * m['recall_0.1m']:>8.2f}{100 * m['recall_0.5m']:>8.2f}"
            f"{100 * m['recall_1m']:>8.2f}{100 * m['recall_1m_30deg']:>9.2f}"
            f"{m['median_err_m']:>8.3f}{m['median_err_deg']:>8.2f}"
        )
    lines.append(
        "  R@D: share of poses localised within D (R@1m30°: within 1 m and 30°); med m, med °: median "
        "position and heading errors"
    )
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The evaluation's own options; ``semtrack.cli.eval_cmd`` adds ``--sensor``, ``--config``
    and ``--set`` and resolves them into ``args.conf`` (``SemtrackConf``), ``args.sensor_name``,
    ``args.sensor_preset`` and ``args.provenance`` before ``run``."""
    parser.epilog = (
        "example:  semtrack eval single --homes 20 --poses 25 --seed 1 --set localizer.fusion=linear --json single.json"
    )
    g = parser.add_argument_group("data")
    g.add_argument("--homes", type=int, default=20, help="number of generated homes (seeds seed .. seed+N-1)")
    g.add_argument("--poses", type=int, default=25, help="random poses per home")
    g.add_argument(
        "--plans", nargs="+", default=None, metavar="FILE", help="plan JSON files to use instead of generated homes"
    )
    g.add_argument("--seed", type=int, default=0, help="seed of homes, poses and sensor noise")
    g.add_argument("--cache-dir", default=None, help="ray-bank cache folder")
    g.add_argument(
        "--strata",
        nargs="*",
        default=None,
        choices=STRATA,
        metavar="STRATUM",
        help="also a table per pose stratum (open, near_wall, doorway; all when none is named), "
        "on poses of their own, with the full method's failures split into true ambiguities "
        "and method failures",
    )
    g = parser.add_argument_group("output options")
    g.add_argument("--json", default=None, metavar="PATH", help="write {row: metrics, ..., provenance: {...}} as JSON")
    g.add_argument(
        "--calibrate",
        action="store_true",
        help="fit the volume temperatures on these poses and print them instead of the table",
    )
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    from ..parallel import add_parallel_options

    add_parallel_options(parser.add_argument_group("scale-out (one task per home, same table as serial)"))


def _strata_arg(args: argparse.Namespace) -> tuple[str, ...]:
    strata = getattr(args, "strata", None)
    if strata is None:
        return ()
    return tuple(strata) or STRATA


def _plans(args):
    if args.plans:
        from ..floorplan import load_floorplan

        return [load_floorplan(p) for p in args.plans]
    from ..floorplan.generator import generate_house

    return [generate_house(args.seed + h) for h in range(args.homes)]


def run(args) -> int:
    from ..atomic import write_atomic

    name, sensor, conf = args.sensor_name, args.sensor_preset, args.conf
    plans = _plans(args)
    progress = not args.no_progress
    if args.calibrate:
        fit = calibrate_temperatures(plans, args.poses, sensor, args.seed, conf.localizer, args.cache_dir, progress)
        print(json.dumps(fit, indent=1))
        if args.json:
            fit = {**fit, "provenance": args.provenance}
            write_atomic(Path(args.json), (json.dumps(fit, indent=1) + "\n").encode())
        return 0
    results = evaluate_single(
        plans,
        args.poses,
        sensor,
        args.seed,
        conf.localizer,
        args.cache_dir,
        progress,
        model=getattr(args, "model", None),
        render=conf.render,
        workers=args.workers,
        ray=args.ray,
        strata=_strata_arg(args),
    )
    strata = results.pop("_strata", None)
    print(
        f"single-frame localisation: {len(plans)} plans x {args.poses} poses, sensor {name}, "
        f"seed {args.seed}, fusion {conf.localizer.fusion}, semantic score {conf.localizer.semantic_score}"
    )
    print(format_table(results, name))
    if strata is not None:
        print()
        print(format_strata(strata, name))
    if args.json:
        out = {**results, **({"strata": strata} if strata is not None else {}), "provenance": args.provenance}
        write_atomic(Path(args.json), (json.dumps(out, indent=1) + "\n").encode())
    return 0
