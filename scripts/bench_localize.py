#!/usr/bin/env python
"""Benchmark of single-frame localisation on one core; prints ONE JSON line.

A 20 m x 20 m home (4 x 4 rooms of 5 m, doors in the interior walls, windows on the outer ones)
at 0.1 m / 10 deg (203 x 203 cells x 36 headings), the default LocalizerConf (K = 30), noisy
simulated observations at random poses. The room mask is switched off for the timed runs so the
volume always covers the whole home (the worst case; with a confident room the volume covers one
room and is several times cheaper).

Reported:
- ``median_ms``: per stage (validation + interpolate/vote, coarse volume, top-K, refinement,
  total) over ``--runs`` localisations (>= 50);
- ``baseline_median_ms`` and ``speedup``: a straightforward implementation of the same steps on
  the same observations: Python loops for interpolation and voting, the float64 numpy volume
  over all cells (``log_volume_reference``), a full sort with a Python loop for top-K (the
  local-maximum check in the window of cells and headings, and the separation), and Python
  loops over candidates and offsets (the stages, then the contenders' converging search)
  casting each ray with ``semtrack.rays.cast_reference``; ``results_agree`` checks volumes (the
  baseline's volume on the depths rounded as the fast volume's integer energies round them,
  ``VolumeBuilder.rounded_inputs``), the top-K candidates' log-probabilities (twin cells of the
  16 identical rooms tie, and either may be chosen), and, refined from the fast path's cells,
  poses and candidates (the same scores, and the same pose wherever no other candidate shares
  the score);
- ``bandwidth``: bytes the coarse stage moves (bank depth uint16 + semantic cost plane uint8
  read once per cell and heading, the volume written, then read and written once more) over its
  median time, against a numpy copy of a 256 MB array measured in the same run (read + write).

usage:  python scripts/bench_localize.py [--runs 60] [--baseline-runs 5]
"""

from __future__ import annotations

from benchcommon import benchmark_plan, pin_one_core  # noqa: E402

pin_one_core()

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402
import numba  # noqa: E402
import numpy as np  # noqa: E402


# ----------------------------------------------------------------------------- baseline
def baseline_localize(loc, obs, start=None):
    """The same steps written plainly (what the reference implementation does, in numpy/Python).

    ``start``: (K, 3) cells (centre, heading bin) to refine instead of the baseline's own top-K
    (which is still computed and timed). In the benchmark's home of 16 identical rooms many cells
    tie in the volume, and the float64 baseline and the float32 fast volume break those ties
    differently; from the same cells the refinement must agree exactly. Returns (candidates,
    scores, the top-K cells' log-probabilities, volume, timings)."""
    from semtrack.geometry import wrap_angle
    from semtrack.localize.extract import default_stages
    from semtrack.localize.localizer import SWEEP_EXCLUDE_DEG
    from semtrack.localize.volume import (
        CoarseRays,
        coarse_angles,
        heading_offsets,
        log_volume_reference,
        semantic_cost_table,
    )
    from semtrack.rays import cast_reference

    conf = loc.conf
    t0 = time.perf_counter()
    obs.validate(expected_rays=conf.num_rays)  # the fast path validates too (its "interpolate" stage)
    angles, depth, labels = obs.angles, obs.depth, obs.sem_labels
    target = coarse_angles(conf.num_coarse_rays, conf.coarse_step_deg)
    cd, cl = [], []
    for t in target:  # interpolation and vote, ray by ray
        best, nearest = None, 0
        for r in range(len(angles) - 1):
            lo, hi = min(angles[r], angles[r + 1]), max(angles[r], angles[r + 1])
            if lo <= t <= hi:
                best = r
        if best is None:  # beyond the outer rays: extrapolate from the outermost pair
            best = 0 if t > angles[0] else len(angles) - 2
        w = (t - angles[best]) / (angles[best + 1] - angles[best])
        cd.append(max(0.0, depth[best] + w * (depth[best + 1] - depth[best])))
        for r in range(len(angles)):
            if abs(angles[r] - t) < abs(angles[nearest] - t):
                nearest = r
        counts = {}
        for r in range(max(0, nearest - 1), min(len(angles), nearest + 2)):
            counts[int(labels[r])] = counts.get(int(labels[r]), 0) + 1
        top = max(counts.values())
        cl.append(
            int(labels[nearest])
            if counts.get(int(labels[nearest])) == top
            else min(c for c, v in counts.items() if v == top)
        )
    rays = CoarseRays(target, np.array(cd), np.array(cl), heading_offsets(target, loc.bank.heading_step_rad))
    t1 = time.perf_counter()
    table = semantic_cost_table(conf.semantic_score)
    # the volume's definition: depths rounded to the integer energies' quantum
    vol = log_volume_reference(*loc.builder.rounded_inputs(rays, conf.volume_params, table), conf.volume_params, table)
    t2 = time.perf_counter()
    n_o, _, w_cols = vol.shape
    r = int(round(conf.min_sep_m / loc.grid.resolution))
    hr = int(round(conf.min_sep_deg * loc.num_headings / 360.0))
    every = 2 * hr + 1 >= n_o  # the heading window spans every bin
    flat = vol.ravel()
    cell, o_all = np.arange(flat.size) % (flat.size // n_o), np.arange(flat.size) // (flat.size // n_o)
    order = np.lexsort((cell * n_o + o_all, -flat))  # by value desc, then (cell, heading) asc
    chosen = []
    for idx in order:  # a Python loop down the full sort, with a local-maximum check
        o, rem = divmod(int(idx), flat.size // n_o)
        i, j = divmod(rem, w_cols)
        if not np.isfinite(vol[o, i, j]):
            break
        bins = list(range(n_o)) if every else [(o + d) % n_o for d in range(-hr, hr + 1)]
        win = vol[bins][:, max(0, i - r) : i + r + 1, max(0, j - r) : j + r + 1]
        if vol[o, i, j] < win.max():
            continue
        if all(
            max(abs(i - a), abs(j - b)) > r or (not every and min((o - c) % n_o, (c - o) % n_o) > hr)
            for a, b, c in chosen
        ):
            chosen.append((i, j, o))
            if len(chosen) == conf.top_k:
                break
    cand = []
    for i, j, k in chosen:
        x, y = loc.grid.ij_to_xy(np.array([i, j]))
        cand.append([x, y, loc.headings()[k]])
    topk_logp = np.array([vol[k, i, j] for i, j, k in chosen])
    t3 = time.perf_counter()
    if start is not None:
        cand = [list(c) for c in np.asarray(start, float)]
    seg = loc.caster.segments

    def score(pose):
        d = np.empty(len(angles))
        c = np.empty(len(angles), int)
        for q, a in enumerate(angles):
            d[q], c[q] = cast_reference(seg, pose[:2], pose[2] + a, conf.max_range, conf.door_min_dist)
        return conf.alpha * np.mean(np.abs(d - depth)) + (1 - conf.alpha) * np.mean(c != labels)

    # the best cells' swept headings (``sweep_headings``): every other heading bin at least
    # SWEEP_EXCLUDE_DEG from the cell's own, scored with all rays, the best one (the first on ties) a candidate
    step = 2 * np.pi / loc.num_headings
    for c in cand[: conf.refine_heading_sweep]:
        offs = [h for h in range(loc.num_headings) if abs(wrap_angle(h * step)) >= np.deg2rad(SWEEP_EXCLUDE_DEG)]
        sc = [score(np.array([c[0], c[1], c[2] + h * step])) for h in offs]
        m = min(range(len(sc)), key=lambda z: sc[z])
        k = int(round(wrap_angle(c[2] + offs[m] * step) / step)) % loc.num_headings
        cand.append([c[0], c[1], loc.headings()[k]])
    stages = default_stages(conf.delta_ang_deg, conf.delta_max_deg, conf.refine_xy_steps_m, conf.refine_fine_yaw_deg)
    poses = [np.array(c, float) for c in cand]
    best = [np.inf] * len(poses)
    active = list(range(len(poses)))
    for s, stage in enumerate(stages):
        if 0 < s < len(conf.refine_keep) and conf.refine_keep[s] < len(active):
            active = sorted(active, key=lambda q: best[q])[: conf.refine_keep[s]]
        for q in active:
            base = poses[q]
            scores = [(score(base + off), off) for off in stage.offsets()]
            m = min(range(len(scores)), key=lambda z: scores[z][0])
            poses[q], best[q] = base + scores[m][1], scores[m][0]
    top = int(np.argmin(best))
    for _ in range(conf.refine_polish):
        scores = [(score(poses[top] + off), off) for off in stages[-1].offsets()]
        m = min(range(len(scores)), key=lambda z: scores[z][0])
        if m == 0 or scores[m][0] >= best[top]:
            break
        poses[top], best[top] = poses[top] + scores[m][1], scores[m][0]
    order = sorted(range(len(poses)), key=lambda q: best[q])
    if conf.refine_converge_m > 0 and best[order[0]] < conf.refine_converge_below:
        # the contenders' pattern search (``converge_candidates``), one candidate at a time
        factor, margin = conf.refine_contend
        lim = factor * best[order[0]] + margin
        step0 = stages[-1].xy_step_m / 2
        yaw0 = float(np.max(np.abs(stages[-1].yaw_offsets_rad))) / 2
        # the candidates dropped after the first stage contend only below refine_converge_all_below
        every = best[order[0]] < conf.refine_converge_all_below
        for q in [q for q in order if best[q] <= lim and (every or q in active)]:
            step, yaw = step0, yaw0
            while step >= conf.refine_converge_m:
                around = [
                    np.array([dx, dy, dh])
                    for dx in (-step, 0.0, step)
                    for dy in (-step, 0.0, step)
                    for dh in (-yaw, 0.0, yaw)
                    if dx or dy or dh
                ]  # the 26 neighbours in (x, y, heading)
                offs = [np.zeros(3), *around]  # the zero offset first
                for _ in range(conf.refine_converge_repeats):
                    scores = [score(poses[q] + o) for o in offs]
                    m = min(range(len(scores)), key=lambda z: scores[z])
                    if not scores[m] < best[q] * (1.0 - conf.refine_converge_rtol):
                        break
                    poses[q], best[q] = poses[q] + offs[m], scores[m]
                step, yaw = step / 2, yaw / 2
        order = sorted(range(len(poses)), key=lambda q: best[q])
    out = np.array([poses[q] for q in order])
    out[:, 2] = wrap_angle(out[:, 2])
    out_scores = np.array([best[q] for q in order])
    t4 = time.perf_counter()
    ms = {
        "interpolate": (t1 - t0) * 1e3,
        "volume": (t2 - t1) * 1e3,
        "topk": (t3 - t2) * 1e3,
        "refine": (t4 - t3) * 1e3,
        "total": (t4 - t0) * 1e3,
    }
    return out, out_scores, topk_logp, vol, ms


def _cpu_name() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def copy_bandwidth_gbps(nbytes: int = 256 * 2**20, reps: int = 5) -> float:
    src = np.ones(nbytes // 4, np.float32)
    dst = np.empty_like(src)
    np.copyto(dst, src)
    best = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        np.copyto(dst, src)
        best = min(best, time.perf_counter() - t)
    return 2 * src.nbytes / best / 1e9


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=60, help="timed localisations (>= 50)")
    ap.add_argument("--baseline-runs", type=int, default=5, help="observations run through the baseline too")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--spreads",
        action="store_true",
        help="observations with per-ray depth spreads (SensorConf.emit_depth_b): the weighted kernels; "
        "no baseline (it has no weights)",
    )
    args = ap.parse_args()
    if args.spreads:
        args.baseline_runs = 0
    numba.set_num_threads(1)
    cv2.setNumThreads(1)

    from semtrack.eval.single import sample_poses
    from semtrack.localize.localizer import Localizer
    from semtrack.localize.sensor import SensorConf, SimulatedSensor

    plan = benchmark_plan()
    with tempfile.TemporaryDirectory() as cache:
        loc = Localizer(plan, cache_dir=cache)
    sensor = SimulatedSensor(loc.maps, SensorConf(emit_depth_b=True) if args.spreads else "noisy", seed=args.seed)
    poses = sample_poses(plan, max(args.runs, args.baseline_runs), np.random.default_rng(args.seed))
    observations = [sensor.observe(p) for p in poses]
    for obs in observations[:3]:  # warm-up (numba kernels are cached on disk, first calls page in)
        loc.localize(obs, use_room_mask=False)
    stages = ("interpolate", "volume", "topk", "refine", "total")
    timings = {k: [] for k in stages}
    results = []  # kept for the baseline comparison only: holding 60 volumes (6 MB each) alive
    for q, obs in enumerate(observations[: args.runs]):  # would make every allocation page-fault
        res = loc.localize(obs, use_room_mask=False)
        if q < args.baseline_runs:
            results.append(res)
        for k in stages:
            timings[k].append(res.timings_ms[k])
        del res
    median = {k: float(np.median(v)) for k, v in timings.items()}

    base_t = {k: [] for k in stages}
    agree = True
    max_vol_err = 0.0
    for obs, res in zip(observations[: args.baseline_runs], results):
        start = res.coarse_candidates[: loc.conf.top_k]
        cand, cand_scores, topk_logp, vol, ms = baseline_localize(loc, obs, start)
        for k in stages:
            base_t[k].append(ms[k])
        fin = np.isfinite(vol)
        agree &= bool(np.array_equal(fin, np.isfinite(res.log_volume)))
        max_vol_err = max(max_vol_err, float(np.max(np.abs(vol[fin] - res.log_volume[fin]))))
        # top-K: cells of the same log-probabilities (twin cells tie; either may be chosen)
        agree &= bool(np.allclose(topk_logp, res.coarse_log_probs[: loc.conf.top_k], rtol=0, atol=1e-4))
        # refined from the same cells: the same candidates, in any order among equal scores (the
        # same scores, and the same pose for every score no other candidate shares)
        agree &= bool(np.allclose(np.sort(cand_scores), np.sort(res.candidate_scores), rtol=0, atol=1e-9))
        gap = np.abs(cand[:, None, :] - res.candidates[None, :, :]).max(axis=2)
        fs = res.candidate_scores
        unique = np.array([np.sum(np.abs(fs - v) < 1e-9) == 1 for v in fs])
        agree &= bool(np.all(gap.min(axis=0)[unique] < 1e-6))
        agree &= bool(
            np.allclose(cand[0], res.candidates[0], atol=1e-6)
            or res.candidate_scores[1] - res.candidate_scores[0] < 1e-9
        )
    agree &= max_vol_err < 1e-4
    base_median = {k: float(np.median(v)) if v else float("nan") for k, v in base_t.items()}

    n_cells = int(loc.bank.inside.sum())
    o = loc.num_headings
    bytes_moved = o * n_cells * (2 + 1 + 4 + 4 + 4)  # bank depth (uint16) + plane read; volume w, r, w
    bw = bytes_moved / (median["volume"] * 1e-3) / 1e9
    copy_bw = copy_bandwidth_gbps()
    out = {
        "bench": "localize",
        "plan": f"{plan.name}: {len(plan.rooms)} rooms, 20 m x 20 m",
        "grid_hw": list(loc.grid.shape),
        "headings": o,
        "inside_cells": n_cells,
        "top_k": loc.conf.top_k,
        "rays": loc.conf.num_rays,
        "coarse_rays": loc.conf.num_coarse_rays,
        "fusion": loc.conf.fusion,
        "room_mask": False,
        "threads": 1,
        "runs": args.runs,
        "spreads": args.spreads,
        "median_ms": {k: round(v, 3) for k, v in median.items()},
        "p90_total_ms": round(float(np.percentile(timings["total"], 90)), 3),
        "baseline_runs": args.baseline_runs,
        "baseline_median_ms": {k: round(v, 2) for k, v in base_median.items()} if args.baseline_runs else None,
        "speedup": {k: round(base_median[k] / median[k], 1) for k in stages} if args.baseline_runs else None,
        "results_agree": agree,
        "max_volume_abs_err": max_vol_err,
        "coarse_bytes_moved_mb": round(bytes_moved / 1e6, 2),
        "coarse_bandwidth_gbps": round(bw, 2),
        "copy_bandwidth_gbps": round(copy_bw, 2),
        "bandwidth_fraction": round(bw / copy_bw, 3),
        "cpu": _cpu_name(),
        "numba": numba.__version__,
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
