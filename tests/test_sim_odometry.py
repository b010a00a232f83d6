"""semtrack.sim.odometry: the drift model, relative errors, its calibration on real TUM pairs, and
odometry from a recorded walk. The ``house`` fixture is in conftest.py."""

from __future__ import annotations

import numpy as np

from builders import DATA
from semtrack.sim.odometry import (
    DriftConf,
    DriftModel,
    calibrate_drift,
    drift_stats,
    integrate,
    odometry_from_tum,
    relative_errors,
)
from semtrack.sim.walk import simulate_walk


def test_drift_model_seeded_and_exact_without_noise(house):
    w = simulate_walk(house, 40, seed=2)
    a = DriftModel(seed=3).odometry(w.poses)
    b = DriftModel(seed=3).odometry(w.poses)
    assert len(a) == 39
    np.testing.assert_array_equal(np.stack([o.delta for o in a]), np.stack([o.delta for o in b]))
    exact = DriftModel(DriftConf().scaled(0.0), seed=3).odometry(w.poses)
    np.testing.assert_allclose(integrate(w.poses[0], exact), w.poses, atol=1e-9)
    assert all(o.cov.shape == (3, 3) for o in a)


def test_default_drift_is_about_two_percent():
    stats = drift_stats(trials=80)
    assert 0.8 < stats[10.0] < 2.5
    assert 1.2 < stats[20.0] < 3.0
    assert stats[50.0] < 4.0


def test_relative_errors_of_a_scaled_estimate():
    gt = integrate(np.zeros(3), np.tile([0.1, 0.0, 0.02], (300, 1)))
    est = gt.copy()
    est[:, :2] *= 1.05  # 5 % scale error
    r = relative_errors(gt, est, np.arange(len(gt)) * 0.1, 2.0)
    np.testing.assert_allclose(np.median(r["scale_err"]), 0.05, atol=2e-3)
    np.testing.assert_allclose(np.median(r["trans_err_pct"]), 5.0, atol=0.3)


def test_calibrate_drift_on_real_pairs():
    d = DATA / "tum_rgbd_trajectories"
    r = calibrate_drift(d / "fr2_desk_ORB.txt", d / "fr2_desk_groundtruth.txt")
    assert r["pairs"] > 2000 and 10 < r["gt_length_m"] < 30
    seg = r["segments"][1.0]
    assert 0.1 < seg["trans_err_pct_median"] < 10
    assert set(r["fit"]) == {"scale_std", "yaw_bias_std", "trans_noise"}


def test_odometry_from_a_recorded_walk():
    stamps, odo = odometry_from_tum(
        DATA / "tumvi_walks" / "tum_corridor1_512_16_okvis.txt", frame_dt_s=0.5, up="z", forward="x", max_frames=200
    )
    assert len(odo) == 199 and np.allclose(np.diff(stamps), 0.5)
    step = np.array([np.hypot(*o.delta[:2]) for o in odo])
    assert 0.2 < np.median(step) < 1.0  # a person walking, frames 0.5 s apart
