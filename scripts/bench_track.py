#!/usr/bin/env python
"""Benchmark the sequential tracker on one core; prints one JSON line.

* ``histogram_step_ms``: one histogram-filter step (motion update + observation update with a
  precomputed log-likelihood volume, i.e. excluding the networks and the volume) on a 20 m x 20 m
  home at 0.1 m x 36 headings; ``histogram_estimate_ms`` the estimate (mode, covariance, modes,
  belief) on top. Reference: the same step written plainly (``scipy.ndimage.shift`` +
  ``gaussian_filter`` per heading slice, ``np.roll`` over headings, numpy log-sum-exp update).
* ``particle_step_ms``: one particle-filter step with 2,000 particles (AMCL motion sampling,
  ``Localizer.score_poses`` at every particle's exact pose, weights, ESS, systematic resampling,
  estimate), the particle count held at 2,000. Reference: the same per particle in a Python loop.
* ``smooth_500_s``: GTSAM batch smoothing (robust priors + odometry, two LM starts) of a
  500-frame run. Reference: ``scipy.optimize.least_squares`` (Cauchy loss, finite-difference
  Jacobian with its sparsity pattern) on the same residuals.

Pinned to one CPU (affinity, 1 thread for numba / OpenCV / BLAS) before numpy loads. Medians
over ``--repeats`` after a warm-up.

    .venv/bin/python scripts/bench_track.py
"""

from __future__ import annotations

import argparse
import os
import sys

from benchcommon import benchmark_plan, median_ms, pin_one_core  # noqa: E402

pin_one_core()

import json  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def bench_histogram(loc, plan, obs, true_pose, repeats):
    from semtrack.floorplan.raster import free_space_mask
    from semtrack.track.histogram import HistogramFilter, predict_reference
    from semtrack.track.motion import diffusion_sigmas

    grid = loc.grid
    ll = loc.log_likelihood(obs, use_room_mask=False)
    hf = HistogramFilter(grid, loc.num_headings, free_space_mask(plan, grid, 0.1))
    hf.update(ll)
    delta = np.array([0.6, 0.05, 0.12])
    for _ in range(3):
        hf.predict(delta)
        hf.update(ll)

    def step():
        hf.predict(delta)
        hf.update(ll)

    step_ms = median_ms(step, repeats)
    est_ms = median_ms(lambda: hf.estimate(), repeats)

    sig_xy, sig_yaw = diffusion_sigmas(delta, hf.conf.diffusion, hf.heading_step)
    logb = hf.log_belief.astype(np.float64)

    def ref_step():
        b = np.exp(logb - logb.max())
        p = predict_reference(b, delta, grid, sig_xy, sig_yaw)
        p = 0.99 * p / p.sum() + 0.01 * hf._unif[None]
        with np.errstate(divide="ignore"):
            a = np.log(p) + ll
        m = a.max()
        a -= m + np.log(np.exp(a - m).sum())
        return a

    ref_ms = median_ms(ref_step, max(3, repeats // 10))
    return {
        "histogram_step_ms": round(step_ms, 3),
        "histogram_estimate_ms": round(est_ms, 3),
        "histogram_grid": [loc.num_headings, *grid.shape],
        "histogram_reference_ms": round(ref_ms, 1),
        "histogram_speedup": round(ref_ms / step_ms, 1),
    }


def bench_particle(loc, plan, obs, true_pose, repeats):
    from semtrack.floorplan.raster import free_space_mask
    from semtrack.geometry import wrap_angle
    from semtrack.track.motion import MotionConf, motion_sigmas
    from semtrack.track.particle import ParticleFilter

    n = 2000
    pf = ParticleFilter(
        loc.grid,
        free_space_mask(plan, loc.grid, 0.1),
        loc.num_headings,
        conf={"min_particles": n, "max_particles": n, "resample_ess": 1.01},
        seed=0,
    )
    rng = np.random.default_rng(0)
    start = true_pose + rng.normal(0, [0.3, 0.3, 0.1], (n, 3))
    delta = np.array([0.6, 0.05, 0.12])

    def loglik(p):
        return loc.score_poses(obs, p)

    def setup():
        pf.initialize(poses=start)

    def step():
        pf.predict(delta)
        pf.update(loglik)
        pf.estimate()

    setup()
    step()
    step_ms = median_ms(step, repeats, setup)
    score_ms = median_ms(lambda: loglik(start), repeats)

    conf = MotionConf()

    def ref_step():  # the same work, one particle at a time
        poses = start.copy()
        s1, st, s2 = motion_sigmas(delta, conf)
        rot1, trans = np.arctan2(delta[1], delta[0]), np.hypot(delta[0], delta[1])
        rot2 = delta[2] - rot1
        logw = np.empty(n)
        for i in range(n):
            r1 = rot1 + rng.normal() * s1
            t = trans + rng.normal() * st
            r2 = rot2 + rng.normal() * s2
            x, y, th = poses[i]
            poses[i] = (
                x + t * np.cos(th + r1) + rng.normal() * conf.min_sigma_xy,
                y + t * np.sin(th + r1) + rng.normal() * conf.min_sigma_xy,
                wrap_angle(th + r1 + r2 + rng.normal() * conf.min_sigma_yaw),
            )
            logw[i] = loc.score_poses(obs, poses[i])[0]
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
        return poses[idx].mean(axis=0)

    ref_ms = median_ms(ref_step, 3)
    return {
        "particle_step_ms": round(step_ms, 3),
        "particle_score_poses_ms": round(score_ms, 3),
        "particles": n,
        "particle_reference_ms": round(ref_ms, 1),
        "particle_speedup": round(ref_ms / step_ms, 1),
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
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--cache-dir", default=None, help="ray-bank cache folder")
    args = ap.parse_args()

    import cv2
    import numba

    numba.set_num_threads(1)
    cv2.setNumThreads(1)
    if "torch" in sys.modules:  # pragma: no cover - only if something imported it
        sys.modules["torch"].set_num_threads(1)

    from semtrack.localize.localizer import Localizer
    from semtrack.localize.sensor import SimulatedSensor

    plan = benchmark_plan()
    loc = Localizer(plan, cache_dir=args.cache_dir)
    true_pose = np.array([7.3, 11.6, 0.8])
    obs = SimulatedSensor(plan, "noisy", seed=0).observe(true_pose)
    out = {"cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None}
    out.update(bench_histogram(loc, plan, obs, true_pose, args.repeats))
    out.update(bench_particle(loc, plan, obs, true_pose, args.repeats))
    out.update(bench_smoother(args.repeats))
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
