"""Sequential tracking: motion model statistics, histogram-filter exactness and numerical safety,
particle-filter pitfalls, seeded determinism, GTSAM smoothing, and end-to-end convergence."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semtrack.errors import TrackingError
from semtrack.geometry import Grid, between, compose, heading_bins, wrap_angle
from semtrack.track.histogram import HistogramFilter, gaussian_taps, predict_reference, shift_blur_taps
from semtrack.track.motion import MotionConf, compose_motion, decompose, diffusion_sigmas, sample_motion
from semtrack.track.particle import (ParticleFilter, filterpy_resample, kld_count, systematic_resample)
from semtrack.track.smoother import IncrementalSmoother, smooth_batch
from semtrack.types import Odometry

NO_DIFFUSION = {"diffusion": dict(sigma_xy0=0, sigma_yaw0=0, k_trans=0, k_rot_xy=0, k_yaw_rot=0, k_yaw_trans=0,
                                  bin_spread=False), "mix_uniform": 0.0, "mix_uniform_lost": 0.0}


def _grid(h=80, w=90, res=0.1):
    return Grid((0.0, 0.0), res, (h, w))


def _support(grid, margin=2):
    s = np.zeros(grid.shape, bool)
    s[margin:-margin, margin:-margin] = True
    return s


def _gauss_ll(grid, O, pose, sxy=0.3, syaw=0.3, floor=-12.0):
    """A synthetic log-likelihood volume peaked at ``pose``."""
    c = grid.cell_centers()
    d2 = ((c[..., 0] - pose[0]) ** 2 + (c[..., 1] - pose[1]) ** 2) / sxy ** 2
    dyaw = wrap_angle(heading_bins(O) - pose[2])
    ll = -0.5 * (d2[None] + (dyaw ** 2 / syaw ** 2)[:, None, None])
    return np.maximum(ll, floor).astype(np.float32)


def _belief_moments(hf):
    B = hf.belief.astype(np.float64)
    c = hf.grid.cell_centers()
    m = B.sum()
    pxy = B.sum(axis=0) / m
    mx, my = (pxy * c[..., 0]).sum(), (pxy * c[..., 1]).sum()
    ph = B.sum(axis=(1, 2)) / m
    yaws = heading_bins(hf.num_headings)
    myaw = math.atan2(ph @ np.sin(yaws), ph @ np.cos(yaws))
    vx = (pxy * (c[..., 0] - mx) ** 2).sum()
    return mx, my, myaw, vx


# ----------------------------------------------------------------------------- motion model
def test_decompose_compose_round_trip():
    rng = np.random.default_rng(0)
    d = np.column_stack([rng.normal(0, 1, 50), rng.normal(0, 1, 50), rng.uniform(-3, 3, 50)])
    np.testing.assert_allclose(compose_motion(*decompose(d)), np.column_stack([d[:, :2], wrap_angle(d[:, 2])]),
                               atol=1e-12)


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


# ----------------------------------------------------------------------------- histogram filter
def test_shift_blur_taps_moments():
    for shift in (-7.3, -0.5, 0.0, 0.25, 2.9, 31.6):
        for sigma in (0.0, 0.3, 0.7, 2.5):
            o0, w = shift_blur_taps(shift, sigma)
            q = o0 + np.arange(len(w))
            assert np.all(w >= -1e-12) and abs(w.sum() - 1) < 1e-12
            mean = w @ q
            np.testing.assert_allclose(mean, shift, atol=1e-9)
            f = shift - math.floor(shift + 0.5)
            var_min = abs(f) * (1 - abs(f))
            np.testing.assert_allclose(w @ (q - mean) ** 2, max(sigma ** 2, var_min), rtol=0.02, atol=1e-9)
    g = gaussian_taps(4.0)
    assert abs(g @ (np.arange(len(g)) - (len(g) - 1) / 2) ** 2 - 4.0) < 0.01


@pytest.mark.parametrize("delta", [(0.6, 0.05, 0.1), (-1.3, 0.8, -2.0), (5.0, -2.5, 3.0), (0.0, 0.0, 0.0)])
def test_delta_belief_moves_by_the_odometry(delta):
    """A belief concentrated on one cell and heading bin moves exactly by the odometry rotated into
    that heading's frame, for small and large motions (no kernel cap)."""
    g = _grid(120, 120)
    hf = HistogramFilter(g, 36, _support(g), NO_DIFFUSION)
    lb = np.full((36, *g.shape), -np.inf, np.float32)
    k, i, j = 7, 60, 55
    lb[k, i, j] = 0.0
    hf.set_log_belief(lb)
    hf.predict(Odometry(np.array(delta)))
    start = np.array([*g.ij_to_xy(np.array([i, j], float)), heading_bins(36)[k]])
    expect = compose(start, delta)
    mx, my, myaw, _ = _belief_moments(hf)
    np.testing.assert_allclose([mx, my], expect[:2], atol=1e-4)
    np.testing.assert_allclose(wrap_angle(myaw - expect[2]), 0.0, atol=2e-3)
    assert abs(hf.belief.sum() - 1) < 1e-5


def test_predict_matches_scipy_reference():
    g = _grid(60, 70)
    rng = np.random.default_rng(0)
    P = rng.random((36, *g.shape)).astype(np.float32)
    for delta in [(2.37, -0.55, 0.4), (-3.3, 1.1, -2.9), (0.03, 0.0, 0.0)]:
        hf = HistogramFilter(g, 36, _support(g), NO_DIFFUSION)
        hf.set_log_belief(np.log(P))
        hf.predict(np.array(delta))
        ref = predict_reference(P, delta, g, 0.0, 0.0)
        np.testing.assert_allclose(hf.belief, ref / ref.sum(), atol=1e-7 * 1)


def test_diffusion_variance_is_as_configured():
    g = _grid(120, 120)
    conf = dict(NO_DIFFUSION)
    conf["diffusion"] = dict(NO_DIFFUSION["diffusion"], sigma_xy0=0.25)
    hf = HistogramFilter(g, 36, _support(g), conf)
    lb = np.full((36, *g.shape), -np.inf, np.float32)
    lb[0, 60, 60] = 0.0
    hf.set_log_belief(lb)
    hf.predict(np.array([0.33, 0.0, 0.0]))
    _, _, _, vx = _belief_moments(hf)
    np.testing.assert_allclose(vx, 0.25 ** 2, rtol=0.03)


def test_log_space_safety():
    g = _grid(50, 60)
    hf = HistogramFilter(g, 36, _support(g))
    true = np.array([3.0, 2.5, 0.7])
    peaked = _gauss_ll(g, 36, true, sxy=0.05, syaw=0.05, floor=-1e6)  # a million nats of contrast
    for _ in range(200):
        hf.predict(np.array([0.0, 0.0, 0.0]))
        hf.update(peaked)
    b = hf.belief
    assert np.all(np.isfinite(b)) and abs(b.sum() - 1) < 1e-4
    est = hf.estimate()
    assert np.hypot(*(est["pose"][:2] - true[:2])) < 0.1
    # Extreme offsets, -inf cells and NaN cells never produce NaN.
    ll = peaked - 1e30
    ll[:, :5] = -np.inf
    ll[0, 10, 10] = np.nan
    hf.predict(np.array([0.1, 0.0, 0.0]))
    hf.update(ll)
    assert np.all(np.isfinite(hf.belief))
    # A volume with no finite value is ignored; +inf is an error.
    hf.update(np.full((36, *g.shape), -np.inf, np.float32))
    assert np.all(np.isfinite(hf.belief))
    with pytest.raises(TrackingError, match=r"\+inf"):
        hf.update(np.full((36, *g.shape), np.inf, np.float32))
    with pytest.raises(TrackingError, match="shape"):
        hf.update(np.zeros((10, 5, 5), np.float32))
    with pytest.raises(TrackingError, match="temperature"):
        hf.update(peaked, temperature=0.0)


def test_empty_posterior_restarts_from_the_likelihood():
    g = _grid(40, 40)
    support = np.zeros(g.shape, bool)
    support[5:15, 5:15] = True
    hf = HistogramFilter(g, 36, support, {"mix_uniform": 0.0})
    ll = np.full((36, *g.shape), -np.inf, np.float32)
    ll[:, 30, 30] = 0.0  # only possible outside the support: nothing survives the product
    hf.update(ll)
    assert hf.num_resets == 1 and np.all(np.isfinite(hf.belief))


def test_histogram_tracks_a_synthetic_walk_and_recovers_from_a_kidnap():
    g = _grid(80, 100)
    hf = HistogramFilter(g, 36, _support(g, 4))
    rng = np.random.default_rng(4)
    pose = np.array([2.0, 2.0, 0.3])
    errs = []
    for t in range(40):
        if t:
            d = np.array([0.4, 0.0, rng.normal(0, 0.2)])
            nxt = compose(pose, d)
            if not (0.6 < nxt[0] < 9.4 and 0.6 < nxt[1] < 7.4):
                d = np.array([0.0, 0.0, 1.2])
                nxt = compose(pose, d)
            pose = nxt
            if t == 25:  # kidnap: the odometry does not see it
                pose = np.array([8.0, 6.0, -2.0])
            hf.predict(d + rng.normal(0, [0.01, 0.01, 0.005]))
        ll = _gauss_ll(g, 36, pose + rng.normal(0, [0.1, 0.1, 0.05]), sxy=0.6, syaw=0.5)
        # A decoy mode, weaker, elsewhere.
        ll = np.maximum(ll, _gauss_ll(g, 36, [7.0, 1.5, 1.0], sxy=0.6, syaw=0.5) - 1.0)
        hf.update(ll)
        errs.append(np.hypot(*(hf.estimate()["pose"][:2] - pose[:2])))
    errs = np.array(errs)
    assert errs[10:25].max() < 0.3
    assert errs[36:].max() < 0.3  # re-converged within ~10 frames of the kidnap


# ----------------------------------------------------------------------------- particle filter
def test_systematic_resample_is_filterpys_algorithm():
    from filterpy.monte_carlo import systematic_resample as fp

    rng = np.random.default_rng(0)
    w = rng.random(500)
    w /= w.sum()
    for seed in range(5):
        np.random.seed(seed)
        u = np.random.random()
        np.random.seed(seed)
        ref = fp(w)

        class FixedU:
            def random(self):
                return u

        np.testing.assert_array_equal(systematic_resample(w, FixedU()), ref)


def test_resampling_pitfalls_are_guarded():
    rng = np.random.default_rng(1)
    w = np.full(1000, 1.0 / 1000) * (1 - 1e-9)  # sums slightly below one: filterpy raises IndexError
    idx = systematic_resample(w, rng)
    assert idx.min() >= 0 and idx.max() < 1000
    state = np.random.get_state()[1].copy()
    idx2 = filterpy_resample(w, np.random.default_rng(2))
    idx3 = filterpy_resample(w, np.random.default_rng(2))
    np.testing.assert_array_equal(idx2, idx3)  # seeded from our Generator
    np.testing.assert_array_equal(np.random.get_state()[1], state)  # global RNG untouched
    assert idx2.max() < 1000
    with pytest.raises(TrackingError):
        systematic_resample(np.zeros(10), rng)


def test_kld_count():
    assert kld_count(1, 0.01, 2.326) == kld_count(2, 0.01, 2.326)
    assert kld_count(100, 0.01, 2.326) > kld_count(10, 0.01, 2.326) > 0
    np.testing.assert_array_equal(kld_count(np.array([5, 50]), 0.01, 2.326),
                                  [kld_count(5, 0.01, 2.326), kld_count(50, 0.01, 2.326)])


def _pf(seed=0, **conf):
    g = _grid(60, 80)
    return ParticleFilter(g, _support(g), 36, conf={"max_particles": 600, "min_particles": 200, **conf}, seed=seed), g


def _gauss_loglik(true, sxy=0.3, syaw=0.3):
    def fn(poses):
        d2 = ((poses[:, 0] - true[0]) ** 2 + (poses[:, 1] - true[1]) ** 2) / sxy ** 2
        return -0.5 * (d2 + wrap_angle(poses[:, 2] - true[2]) ** 2 / syaw ** 2)
    return fn


def test_particle_weights_never_crash():
    pf, g = _pf()
    pf.initialize()
    n = pf.num_particles
    for bad in (np.full(n, np.nan), np.full(n, np.inf), np.full(n, -np.inf), np.zeros(n), -1e300 * np.ones(n)):
        pf.predict(np.array([0.1, 0.0, 0.0]))
        pf.update(bad[: pf.num_particles] if len(bad) >= pf.num_particles else np.resize(bad, pf.num_particles))
        w = pf.weights
        assert np.all(np.isfinite(w)) and abs(w.sum() - 1) < 1e-9
        pf.estimate()
    assert pf.num_reinit >= 3  # NaN, +inf and -inf everywhere: empty belief -> re-initialised
    mixed = np.where(np.arange(pf.num_particles) % 3 == 0, np.nan, 0.0)
    pf.update(mixed)
    assert np.all(pf.weights[np.arange(pf.num_particles) % 3 == 0] == 0) or pf.last_resampled


def test_empty_belief_when_particles_leave_the_free_space():
    pf, g = _pf()
    pf.initialize()
    pf.predict(np.array([50.0, 0.0, 0.0]))  # everyone walks out of the plan
    pf.update(np.zeros(pf.num_particles), volume=_gauss_ll(g, 36, [3.0, 3.0, 0.0]))
    assert pf.num_reinit == 1
    assert np.all(pf._on_support(pf.poses))
    assert np.hypot(*(pf.estimate()["pose"][:2] - [3.0, 3.0])) < 0.5  # re-initialised from the volume


def test_particle_filter_is_seeded():
    runs = []
    for _ in range(2):
        pf, g = _pf(seed=7)
        pf.initialize(_gauss_ll(g, 36, [4.0, 3.0, 1.0], sxy=1.0, syaw=1.0))
        for t in range(5):
            pf.predict(np.array([0.3, 0.0, 0.1]))
            pf.update(_gauss_loglik([4.0 + 0.3 * t, 3.0, 1.0]))
        runs.append(pf.poses.copy())
    np.testing.assert_array_equal(runs[0], runs[1])


def test_particle_filter_converges_and_recovers():
    pf, g = _pf(seed=3)
    rng = np.random.default_rng(5)
    pose = np.array([2.0, 3.0, 0.0])
    errs = []
    for t in range(45):
        if t:
            d = np.array([0.25, 0.0, 0.25])  # a 1 m circle around (2, 4)
            pose = compose(pose, d)
            if t == 25:
                pose = np.array([6.0, 2.0, 2.5])  # kidnap
            pf.predict(d + rng.normal(0, [0.01, 0.01, 0.005]))
        vol = _gauss_ll(g, 36, pose, sxy=0.4, syaw=0.4)
        pf.update(_gauss_loglik(pose, 0.4, 0.4), volume=vol)
        errs.append(np.hypot(*(pf.estimate()["pose"][:2] - pose[:2])))
    errs = np.array(errs)
    assert errs[5:25].max() < 0.25
    assert errs[40:].max() < 0.3
    assert 200 <= pf.num_particles <= 600


# ----------------------------------------------------------------------------- smoother
def _synthetic_run(T=150, seed=0, outliers=15):
    rng = np.random.default_rng(seed)
    gt = np.zeros((T, 3))
    for i in range(1, T):
        gt[i] = compose(gt[i - 1], [0.6, 0, rng.normal(0, 0.15)])
    odo = [between(gt[i - 1], gt[i]) + rng.normal(0, [0.01, 0.01, 0.005]) for i in range(1, T)]
    est = gt + rng.normal(0, [0.15, 0.15, 0.05], (T, 3))
    est[rng.choice(T, outliers, replace=False), :2] += rng.normal(0, 4, (outliers, 2))
    covs = np.tile(np.diag([0.15 ** 2, 0.15 ** 2, 0.05 ** 2]), (T, 1, 1))
    return gt, est, covs, odo


def _rmse(a, b):
    return float(np.sqrt(np.mean(np.sum((a[:, :2] - b[:, :2]) ** 2, axis=1))))


def test_smoother_lowers_trajectory_error():
    gt, est, covs, odo = _synthetic_run()
    sm = smooth_batch(est, covs, odo)
    assert _rmse(sm, gt) < 0.1 < _rmse(est, gt) / 5
    # Missing priors (NaN rows) and a missing odometry link are allowed.
    est2 = est.copy()
    est2[10:20] = np.nan
    odo2 = list(odo)
    odo2[50] = None
    assert _rmse(smooth_batch(est2, covs, odo2), gt) < 0.15


def test_smoother_keeps_the_filters_converged_end():
    """A filter that followed a look-alike place for most of the run and then switched to the
    true one: the smoother must not drag the converged end into the wrong mode, and a teleport
    the odometry did not see (a kidnap) must not bend either side."""
    gt, est, covs, odo = _synthetic_run(T=100, seed=2, outliers=0)
    wrong = est.copy()
    wrong[:60, :2] += [5.0, 0.0]  # consistent wrong mode, then the switch at frame 60
    sm = smooth_batch(wrong, covs, odo)
    assert np.hypot(*(sm[-1, :2] - gt[-1, :2])) < 0.2
    assert _rmse(sm[60:], gt[60:]) < 0.1
    kid = gt.copy()
    kid[50:, :2] += [4.0, 3.0]  # teleported at 50
    est_k = kid + np.random.default_rng(3).normal(0, [0.1, 0.1, 0.03], kid.shape)
    sm = smooth_batch(est_k, covs, odo)
    assert _rmse(sm[:45], kid[:45]) < 0.1 and _rmse(sm[55:], kid[55:]) < 0.1


def test_isam2_gives_the_batch_answer():
    gt, est, covs, odo = _synthetic_run(T=100, seed=1)
    batch = smooth_batch(est, covs, odo)
    inc = IncrementalSmoother()
    for i in range(len(est)):
        inc.update(est[i], covs[i], odo[i - 1] if i else None)
    np.testing.assert_allclose(inc.estimates(extra_iterations=5), batch, atol=0.02)
    lag = IncrementalSmoother({"lag_frames": 10})
    for i in range(len(est)):
        lag.update(est[i], covs[i], odo[i - 1] if i else None)
    assert _rmse(lag.estimates(), gt) < 0.1


def test_smoother_input_errors():
    with pytest.raises(TrackingError, match="odometry increments"):
        smooth_batch(np.zeros((5, 3)), np.tile(np.eye(3), (5, 1, 1)), [np.zeros(3)] * 3)


# ----------------------------------------------------------------------------- tracker, end to end
@pytest.fixture(scope="module")
def walk_setup(tmp_path_factory):
    from semtrack.eval.track import make_walk
    from semtrack.floorplan.generator import generate_house
    from semtrack.localize.localizer import Localizer
    from semtrack.localize.sensor import SimulatedSensor
    from semtrack.sim.odometry import DriftModel

    plan = generate_house(11)
    gt, motion, _, _ = make_walk(plan, 40, seed=11)
    drift = DriftModel(seed=11)
    odo = [None] + [Odometry(drift.corrupt(m, 0.5), drift.step_cov(m, 0.5)) for m in motion]
    sen = SimulatedSensor(plan, "noisy", seed=11)
    obs = [sen.observe(p) for p in gt]
    loc = Localizer(plan, cache_dir=tmp_path_factory.mktemp("cache"))
    return plan, loc, gt, odo, obs


@pytest.mark.slow
@pytest.mark.parametrize("method", ["histogram", "particle", "hybrid"])
def test_tracker_converges_on_a_walk(walk_setup, method):
    from semtrack.track.tracker import Tracker

    plan, loc, gt, odo, obs = walk_setup
    seen = []
    tr = Tracker(plan, loc, {"method": method}, seed=1, hooks=[seen.append])
    for t in range(len(gt)):
        tr.step(odo[t], obs[t])
    err = np.hypot(*(tr.trajectory()[:, :2] - gt[:, :2]).T)
    assert err[-10:].max() < 0.5
    assert len(seen) == len(gt) and seen[-1] is tr.estimates[-1]
    sm = tr.smooth()
    assert sm.shape == (len(gt), 3)
    assert _rmse(sm, gt) <= _rmse(tr.trajectory(), gt) + 0.02


@pytest.mark.slow
def test_tracker_handles_missing_inputs_and_is_seeded(walk_setup):
    from semtrack.track.tracker import Tracker

    plan, loc, gt, odo, obs = walk_setup
    out = []
    for _ in range(2):
        tr = Tracker(plan, loc, {"method": "particle", "smoothing": True}, seed=3)
        tr.step(odo[1], None)  # odometry before any observation: ignored
        for t in range(1, 20):
            o = None if t == 7 else odo[t]  # a gap in the odometry
            tr.step(o, None if t in (5, 6) else obs[t])  # frames without an image
        out.append(tr.trajectory())
        assert len(tr.smoothed) == 20 and np.all(np.isfinite(tr.trajectory()))
    np.testing.assert_array_equal(out[0], out[1])


@pytest.mark.slow
def test_eval_track_json_keys(tmp_path):
    import json

    from semtrack.cli import main

    path = tmp_path / "t.json"
    assert main(["eval", "track", "--walks", "1", "--frames", "12", "--seed", "3", "--no-progress",
                 "--json", str(path), "--plot", str(tmp_path / "t.png"), "--cache-dir", str(tmp_path / "c")]) == 0
    table = json.loads(path.read_text())
    assert table.pop("provenance")["seed"] == 3
    assert list(table) == ["single", "histogram", "particle", "particle+smoothing"]
    keys = ["success_1m", "success_0.5m", "success_0.3m", "success_0.2m", "rmse_last10_succeeded_m",
            "rmse_last10_all_m", "ate_rmse_m", "converge_frames_median", "frames_within_1m_30deg"]
    for row in table.values():
        assert list(row) == keys
    assert (tmp_path / "t.png").stat().st_size > 10_000
