#!/usr/bin/env python
"""Benchmark the sequential tracker on one core, a new observation every frame; one JSON line.

Every frame of the tracker benchmarks is a frame of a simulated walk (``sim.source.walk_frames``,
seed 0, through the 20 m x 20 m home of 16 rooms at 0.1 m x 36 headings) with its own noisy
simulated observation (``SimulatedSensor``; the rays are computed before timing: they stand in
for the networks) and its odometry: what ``Tracker.step`` gets in a real run. Nothing computed
from one observation is reused for another. Medians over ``--frames`` timed frames after
``--warmup`` frames (the filter has converged by then).

* ``histogram_step_ms``: ``Tracker.step`` of the ``histogram`` method without its estimate:
  motion update + the frame's log-likelihood volume (``Localizer.log_likelihood``, default
  tracker conf: no room mask; without its normaliser, which the filter's normalisation
  cancels) + observation update. ``histogram_volume_ms`` is the volume's part (as the tracker
  asks for it), ``histogram_normalised_volume_ms`` the normalised volume,
  ``histogram_estimate_ms`` the estimate (mode, covariance, modes, belief) on top.
  Reference: the same frame written plainly, on the same frames (float64 numpy volume
  ``log_volume_reference``, ``scipy.ndimage`` motion update ``predict_reference``, numpy
  log-sum-exp update).
* ``particle_step_ms``: ``Tracker.step`` of the ``particle`` method with 2,000 particles held
  (AMCL motion sampling, ``Localizer.score_poses`` at every particle's exact pose with whatever
  per-observation work it needs, weights, recovery statistics, ESS, systematic resampling,
  estimate). ``particle_score_poses_ms``: ``score_poses`` alone on a new observation.
  Reference: the same per particle in a Python loop, with the per-observation normaliser from
  the float64 numpy volume, on the same frames. The recovery statistics read the likelihood
  level, whose normaliser the tracker estimates from every 2nd cell in x and y and every 2nd
  heading (``TrackerConf.normaliser_stride`` 2); ``particle_step_exact_level_ms``: the same with the
  exact normaliser over every cell (stride 1). ``particle_step_no_injection_ms``: with
  ``max_injection`` 0, where nothing reads the level and the tracker skips the normaliser
  (``ParticleFilter.needs_likelihood_level``).
* ``*_frame_ms``: the whole ``Tracker.step`` (estimate included), wall time; ``*_frame_cpu_ms``
  its CPU time (the process's thread), which other processes on a shared machine inflate less.
* ``*_speedup``: reference / fast, medians of the same frames in the same run.
* ``smooth_500_s``: GTSAM batch smoothing (robust priors + odometry, two LM starts) of a
  500-frame run. Reference: ``scipy.optimize.least_squares`` (Cauchy loss, finite-difference
  Jacobian with its sparsity pattern) on the same residuals.

Pinned to one CPU (affinity, 1 thread for numba / OpenCV / BLAS) before numpy loads.

    .venv/bin/python scripts/bench_track.py [--frames 60 --warmup 15 --ref-frames 3]
"""

from __future__ import annotations

import argparse
import os
import sys

from benchcommon import benchmark_plan, pin_one_core  # noqa: E402

pin_one_core()

import json  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def walk_inputs(loc, n_frames, spreads=False):
    """(odometry, observation, true pose) of every frame of a simulated walk, observations new
    (``spreads``: with per-ray depth spreads, ``SensorConf.emit_depth_b``)."""
    from semtrack.localize.sensor import SensorConf, SimulatedSensor
    from semtrack.sim.source import walk_frames

    walk = walk_frames(loc.maps, seed=0, num_frames=n_frames)
    sensor = SimulatedSensor(loc.maps, SensorConf(emit_depth_b=True) if spreads else "noisy", seed=0)
    return [(f.odometry, sensor.observe(f.ground_truth), f.ground_truth) for f in walk.frames]


def _ms(times):
    return 1e3 * statistics.median(times)


def run_tracker(loc, frames, method, warmup, conf=None):
    """Tracker.step over ``frames``; per-frame (predict + update) and estimate times after warm-up."""
    from semtrack.track.tracker import Tracker

    tr = Tracker(loc.maps, loc, {"method": method, **(conf or {})}, seed=0)
    step, est, total, cpu = [], [], [], []
    for k, (odo, obs, _) in enumerate(frames):
        c0 = time.thread_time()
        t0 = time.perf_counter()
        tr.step(odo, obs)
        t1 = time.perf_counter()
        c1 = time.thread_time()
        if k >= warmup:
            t = tr.timings_ms[-1]
            step.append((t["predict"] + t["update"]) / 1e3)
            est.append(t["estimate"] / 1e3)
            total.append(t1 - t0)
            cpu.append(c1 - c0)
    err = [float(np.hypot(*(e.pose[:2] - f[2][:2]))) for e, f in zip(tr.estimates[warmup:], frames[warmup:])]
    # CPU time of the whole step: waiting for a shared core does not inflate it
    return tr, _ms(step), _ms(est), _ms(total), float(np.median(err)), _ms(cpu)


def reference_volume(loc, obs):
    """Float64 numpy log-volume of ``obs`` (no room mask) and its log-normaliser (reference)."""
    from semtrack.localize.volume import cost_volumes_reference, semantic_cost_table

    conf = loc.conf
    rays = loc._coarse(obs, conf)
    d, s = cost_volumes_reference(loc.bank, rays, semantic_cost_table(conf.semantic_score))
    coef, _ = conf.volume_params.components()
    inside = np.broadcast_to(loc.bank.inside, d.shape)
    x = np.where(inside, -(coef[0, 0] * d + coef[0, 1] * s), -np.inf)
    m = x.max()
    lz = float(m + np.log(np.exp(x - m).sum()))
    return x - lz, lz


def bench_histogram(loc, frames, warmup, ref_frames):
    from semtrack.track.histogram import predict_reference
    from semtrack.track.motion import diffusion_sigmas

    tr, step_ms, est_ms, total_ms, err, cpu_ms = run_tracker(loc, frames, "histogram", warmup)
    vol_t, norm_t = [], []
    for _, obs, _ in frames[warmup:]:
        t0 = time.perf_counter()
        loc.log_likelihood(obs, use_room_mask=tr.conf.use_room_mask, normalize=False)
        t1 = time.perf_counter()
        loc.log_likelihood(obs, use_room_mask=tr.conf.use_room_mask)
        vol_t.append(t1 - t0)
        norm_t.append(time.perf_counter() - t1)

    hf = tr.hf
    grid = loc.grid
    tau = hf.conf.temperature
    logb = hf.log_belief.astype(np.float64)
    ref_t = []
    for odo, obs, _ in frames[warmup : warmup + ref_frames]:  # the same work, plainly
        t0 = time.perf_counter()
        sig_xy, sig_yaw = diffusion_sigmas(odo.delta, hf.conf.diffusion, hf.heading_step, odo.cov)
        ll, _ = reference_volume(loc, obs)
        b = np.exp(logb - logb.max())
        p = predict_reference(b, odo.delta, grid, sig_xy, sig_yaw)
        p = 0.99 * p / p.sum() + 0.01 * hf._unif[None]
        with np.errstate(divide="ignore"):
            a = np.log(p) + tau * ll
        m = a.max()
        logb = a - (m + np.log(np.exp(a - m).sum()))
        ref_t.append(time.perf_counter() - t0)
    ref_ms = _ms(ref_t)
    return {
        "histogram_step_ms": round(step_ms, 3),
        "histogram_volume_ms": round(_ms(vol_t), 3),
        "histogram_normalised_volume_ms": round(_ms(norm_t), 3),
        "histogram_estimate_ms": round(est_ms, 3),
        "histogram_frame_ms": round(total_ms, 3),
        "histogram_frame_cpu_ms": round(cpu_ms, 3),
        "histogram_grid": [loc.num_headings, *grid.shape],
        "histogram_median_error_m": round(err, 3),
        "histogram_reference_ms": round(ref_ms, 1),
        "histogram_speedup": round(ref_ms / step_ms, 1),
    }


def bench_particle(loc, frames, warmup, ref_frames):
    from semtrack.geometry import wrap_angle
    from semtrack.track.motion import MotionConf, motion_sigmas

    n = 2000
    conf = {"particle": {"min_particles": n, "max_particles": n}}
    tr, step_ms, est_ms, total_ms, err, cpu_ms = run_tracker(loc, frames, "particle", warmup, conf)
    assert tr.pf is not None and tr.pf.num_particles == n
    poses = tr.pf.poses.copy()
    score_t = []
    for _, obs, _ in frames[warmup:]:
        t0 = time.perf_counter()
        loc.score_poses(obs, poses)
        score_t.append(time.perf_counter() - t0)

    mconf = MotionConf()
    rng = np.random.default_rng(0)

    def ref_step(delta, obs, poses):  # the same work, one particle at a time
        _, lz = reference_volume(loc, obs)
        s1, st, s2 = motion_sigmas(delta, mconf)
        rot1, trans = np.arctan2(delta[1], delta[0]), np.hypot(delta[0], delta[1])
        rot2 = delta[2] - rot1
        logw = np.empty(n)
        for i in range(n):
            r1 = rot1 + rng.normal() * s1
            t = trans + rng.normal() * st
            r2 = rot2 + rng.normal() * s2
            x, y, th = poses[i]
            poses[i] = (
                x + t * np.cos(th + r1) + rng.normal() * mconf.min_sigma_xy,
                y + t * np.sin(th + r1) + rng.normal() * mconf.min_sigma_xy,
                wrap_angle(th + r1 + r2 + rng.normal() * mconf.min_sigma_yaw),
            )
            logw[i] = loc.score_poses(obs, poses[i], normalize=False)[0] - lz
        w = np.exp(logw - logw.max())
        w /= w.sum()
        c = np.cumsum(w)
        u = rng.random()
        idx = []
        j = 0
        for i in range(n):
            pos = (u + i) / n
            while c[j] < pos and j < n - 1:
                j += 1
            idx.append(j)
        return poses[idx]

    ref_t = []
    for odo, obs, _ in frames[warmup : warmup + ref_frames]:
        t0 = time.perf_counter()
        poses = ref_step(odo.delta, obs, poses)
        poses.mean(axis=0)
        ref_t.append(time.perf_counter() - t0)
    ref_ms = _ms(ref_t)
    # The exact level (the normaliser over every cell) instead of the sub-lattice's.
    exact = {**conf, "normaliser_stride": 1}
    _, exact_ms, exact_est_ms, _, exact_err, _ = run_tracker(loc, frames, "particle", warmup, exact)
    # Without injection nothing reads the likelihoods' level: the tracker skips the normaliser.
    conf["particle"]["max_injection"] = 0.0
    _, skip_ms, skip_est_ms, _, skip_err, _ = run_tracker(loc, frames, "particle", warmup, conf)
    return {
        "particle_step_ms": round(step_ms + est_ms, 3),
        "particle_estimate_ms": round(est_ms, 3),
        "particle_score_poses_ms": round(_ms(score_t), 3),
        "particle_frame_ms": round(total_ms, 3),
        "particle_frame_cpu_ms": round(cpu_ms, 3),
        "particles": n,
        "particle_median_error_m": round(err, 3),
        "particle_reference_ms": round(ref_ms, 1),
        "particle_speedup": round(ref_ms / (step_ms + est_ms), 1),
        "particle_step_exact_level_ms": round(exact_ms + exact_est_ms, 3),
        "particle_exact_level_median_error_m": round(exact_err, 3),
        "particle_step_no_injection_ms": round(skip_ms + skip_est_ms, 3),
        "particle_no_injection_median_error_m": round(skip_err, 3),
    }


def bench_smoother(repeats):
    from scipy.optimize import least_squares

    from semtrack.geometry import between, compose, wrap_angle
    from semtrack.track.smoother import smooth_batch

    rng = np.random.default_rng(0)
    T = 500
    gt = np.zeros((T, 3))
    for i in range(1, T):
        gt[i] = compose(gt[i - 1], [0.6, 0, rng.normal(0, 0.15)])
    odo = [between(gt[i - 1], gt[i]) + rng.normal(0, [0.01, 0.01, 0.005]) for i in range(1, T)]
    est = gt + rng.normal(0, [0.1, 0.1, 0.05], (T, 3))
    est[:15] += rng.normal(0, 3, (15, 3))  # unconverged start
    covs = np.tile(np.diag([0.1**2, 0.1**2, 0.05**2]), (T, 1, 1))
    smooth_batch(est, covs, odo)
    times = []
    for _ in range(max(1, repeats // 10)):
        t0 = time.perf_counter()
        out = smooth_batch(est, covs, odo)
        times.append(time.perf_counter() - t0)
    s = statistics.median(times)
    rmse = float(np.sqrt(np.mean(np.sum((out[:, :2] - gt[:, :2]) ** 2, axis=1))))

    odo_a = np.array(odo)
    sp = np.array([0.1, 0.1, 0.05])
    so = np.array([0.01 + 0.03 * 0.6, 0.01 + 0.03 * 0.6, 0.005 + 0.01 * 0.6])

    def residuals(x):
        p = x.reshape(T, 3)
        rp = (p - est) / sp
        rp[:, 2] = wrap_angle(p[:, 2] - est[:, 2]) / sp[2]
        rb = between(p[:-1], p[1:]) - odo_a
        rb[:, 2] = wrap_angle(rb[:, 2])
        return np.concatenate([rp.ravel(), (rb / so).ravel()])

    from scipy.sparse import lil_matrix

    sparsity = lil_matrix((3 * T + 3 * (T - 1), 3 * T), dtype=int)
    for i in range(T):
        sparsity[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] = 1
    for i in range(T - 1):
        sparsity[3 * T + 3 * i : 3 * T + 3 * i + 3, 3 * i : 3 * i + 6] = 1
    t0 = time.perf_counter()
    least_squares(residuals, est.ravel(), loss="cauchy", jac_sparsity=sparsity, max_nfev=100)
    ref_s = time.perf_counter() - t0
    return {
        "smooth_500_s": round(s, 4),
        "smooth_500_rmse_m": round(rmse, 4),
        "smooth_reference_s": round(ref_s, 2),
        "smooth_speedup": round(ref_s / s, 1),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=60, help="timed frames per tracker benchmark")
    ap.add_argument("--warmup", type=int, default=15, help="untimed frames first (convergence, compilation)")
    ap.add_argument("--ref-frames", type=int, default=3, help="frames of the plain references")
    ap.add_argument("--repeats", type=int, default=30, help="smoother repeats (/ 10)")
    ap.add_argument("--cache-dir", default=None, help="ray-bank cache folder")
    ap.add_argument("--spreads", action="store_true", help="observations with per-ray depth spreads (weighted kernels)")
    args = ap.parse_args()

    import cv2
    import numba

    numba.set_num_threads(1)
    cv2.setNumThreads(1)
    if "torch" in sys.modules:  # pragma: no cover - only if something imported it
        sys.modules["torch"].set_num_threads(1)

    from semtrack.localize.localizer import Localizer

    loc = Localizer(benchmark_plan(), cache_dir=args.cache_dir)
    loc.score_poses(walk_inputs(loc, 2)[0][1], np.zeros((1, 3)))  # fine bank built outside timing
    frames = walk_inputs(loc, args.warmup + args.frames, args.spreads)
    out = {
        "cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "load_avg_1min": round(os.getloadavg()[0], 2),  # other processes share the machine
        "new_observation_every_frame": True,
        "frames": args.frames,
        "spreads": args.spreads,
    }
    out.update(bench_histogram(loc, frames, args.warmup, args.ref_frames))
    out.update(bench_particle(loc, frames, args.warmup, args.ref_frames))
    out.update(bench_smoother(args.repeats))
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
