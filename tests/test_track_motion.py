"""semtrack.track.motion: SE(2) increments, AMCL motion statistics, diffusion growth."""

from __future__ import annotations

import math

import numpy as np

from semtrack.geometry import between, wrap_angle
from semtrack.track.histogram import HistogramFilter
from semtrack.track.motion import MotionConf, compose_motion, decompose, diffusion_sigmas, sample_motion


def test_decompose_compose_round_trip():
    rng = np.random.default_rng(0)
    d = np.column_stack([rng.normal(0, 1, 50), rng.normal(0, 1, 50), rng.uniform(-3, 3, 50)])
    np.testing.assert_allclose(
        compose_motion(*decompose(d)), np.column_stack([d[:, :2], wrap_angle(d[:, 2])]), atol=1e-12
    )


def test_amcl_motion_statistics():
    conf = MotionConf(alpha1=0.01, alpha2=0.0025, alpha3=0.01, alpha4=0.0025, min_sigma_xy=0.0, min_sigma_yaw=0.0)
    rng = np.random.default_rng(1)
    start = np.tile([1.0, 2.0, 0.5], (100_000, 1))
    delta = np.array([1.0, 0.0, 0.0])
    out = sample_motion(start, delta, conf, rng)
    rel = between(start, out)
    # Straight motion: trans std = sqrt(alpha3) * 1 m, rot1 std = sqrt(alpha2) * 1 m (lateral ~ that).
    np.testing.assert_allclose(rel[:, 0].mean(), 1.0, atol=2e-3)
    np.testing.assert_allclose(rel[:, 0].std(), math.sqrt(conf.alpha3), rtol=0.03)
    np.testing.assert_allclose(rel[:, 1].std(), math.sqrt(conf.alpha2), rtol=0.05)
    np.testing.assert_allclose(rel[:, 2].std(), math.sqrt(2 * conf.alpha2), rtol=0.05)
    # A pure rotation: rotation noise ~ sqrt(alpha1) |rot|.
    out = sample_motion(start, np.array([0.0, 0.0, 1.0]), conf, rng)
    np.testing.assert_allclose(wrap_angle(out[:, 2] - 0.5).mean(), 1.0, atol=3e-3)
    np.testing.assert_allclose(wrap_angle(out[:, 2] - 0.5).std(), math.sqrt(conf.alpha1), rtol=0.05)


def test_backward_motion_is_not_a_half_turn():
    conf = MotionConf(min_sigma_xy=0.0, min_sigma_yaw=0.0)
    out = sample_motion(np.zeros((20_000, 3)), np.array([-0.5, 0.0, 0.0]), conf, np.random.default_rng(2))
    assert np.std(wrap_angle(out[:, 2])) < 0.1  # AMCL's min(|rot1|, |rot1 - pi|) rule


def test_diffusion_grows_without_cap():
    s_small = diffusion_sigmas([0.5, 0, 0], HistogramFilter.default_conf.diffusion, np.deg2rad(10))
    s_big = diffusion_sigmas([8.0, 0, 0], HistogramFilter.default_conf.diffusion, np.deg2rad(10))
    assert s_big[0] > 10 * s_small[0] / 2 and s_big[1] > s_small[1]
