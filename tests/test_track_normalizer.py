"""The per-observation normaliser of the particle weights: it cancels (the weights after
normalisation are the same), the tracker skips it only where nothing reads the level, and the
normaliser-only pass gives the volume's normalisers bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from builders import inner_support, make_grid
from semtrack.geometry import wrap_angle
from semtrack.track.particle import ParticleFilter


def _gauss_loglik(true, sxy=0.3, syaw=0.3):
    def fn(poses):
        d2 = ((poses[:, 0] - true[0]) ** 2 + (poses[:, 1] - true[1]) ** 2) / sxy**2
        return -0.5 * (d2 + wrap_angle(poses[:, 2] - true[2]) ** 2 / syaw**2)

    return fn


@pytest.mark.parametrize("resample_ess", [0.5, 1.01])  # resampling on low ESS, and every step
def test_a_constant_per_observation_cancels_in_the_weights(resample_ess):
    """Adding c_t (a different constant every frame, as a normaliser is) to every particle's
    log-likelihood leaves the normalised weights, the resampling and the particles the same."""
    g = make_grid(60, 80)
    conf = {"max_particles": 600, "min_particles": 200, "max_injection": 0.0, "resample_ess": resample_ess}
    a = ParticleFilter(g, inner_support(g), 36, conf=conf, seed=3)
    b = ParticleFilter(g, inner_support(g), 36, conf=conf, seed=3)
    assert not a.needs_likelihood_level
    rng = np.random.default_rng(0)
    true = np.array([3.0, 2.5, 0.4])
    a.initialize()
    b.initialize()
    for _ in range(15):
        delta = np.array([0.2, 0.0, 0.05])
        true = true + [0.2 * np.cos(true[2]), 0.2 * np.sin(true[2]), 0.05]
        a.predict(delta)
        b.predict(delta)
        fn = _gauss_loglik(true)
        c = float(rng.uniform(-80.0, 80.0))
        a.update(fn)
        b.update(lambda p, fn=fn, c=c: fn(p) + c)
        np.testing.assert_array_equal(a.poses, b.poses)
        np.testing.assert_allclose(a.weights, b.weights, rtol=1e-9, atol=1e-15)
        assert a.last_resampled == b.last_resampled
    np.testing.assert_allclose(a.estimate()["pose"], b.estimate()["pose"], atol=1e-12)


def test_the_level_is_read_only_by_the_recovery_statistics():
    g = make_grid(60, 80)
    pf = ParticleFilter(g, inner_support(g), 36, seed=0)
    assert pf.needs_likelihood_level  # default: injection on
    pf.initialize()
    fn = _gauss_loglik(np.array([3.0, 2.5, 0.4]))
    ev0 = pf.update(fn)
    pf2 = ParticleFilter(g, inner_support(g), 36, seed=0)
    pf2.initialize()
    ev1 = pf2.update(lambda p: fn(p) + 5.0)
    assert ev1 == pytest.approx(ev0 + 5.0)  # the evidence (w_slow / w_fast, lost gate) moves with c


def test_score_poses_normaliser_is_one_constant(loc):
    """Log-linear fusion: normalised and unnormalised scores differ by log Z of the observation,
    so the weights after normalisation are the same."""
    from semtrack.localize.sensor import SimulatedSensor

    sen = SimulatedSensor(loc.maps, "noisy", seed=1)
    rng = np.random.default_rng(1)
    free = np.argwhere(loc.maps.free_space(0.1))
    ij = free[rng.integers(0, len(free), 300)] + rng.uniform(-0.5, 0.5, (300, 2))
    poses = np.column_stack([loc.grid.ij_to_xy(ij), rng.uniform(-np.pi, np.pi, 300)])
    obs = sen.observe(poses[0])
    n = loc.score_poses(obs, poses)
    u = loc.score_poses(obs, poses, normalize=False)
    fin = np.isfinite(n)
    assert fin.sum() > 250
    np.testing.assert_array_equal(fin, np.isfinite(u))
    np.testing.assert_allclose(u[fin] - n[fin], loc.log_normalizers(obs)[0], rtol=0, atol=1e-9)

    def weights(ll):
        w = np.exp(ll[fin] - ll[fin].max())
        return w / w.sum()

    np.testing.assert_allclose(weights(n), weights(u), rtol=1e-9)


def test_normaliser_pass_is_the_volumes_bit_for_bit(loc):
    import dataclasses

    from semtrack.localize.sensor import SimulatedSensor
    from semtrack.localize.volume import semantic_cost_table

    sen = SimulatedSensor(loc.maps, "noisy", seed=2)
    free = np.argwhere(loc.maps.free_space(0.1))
    for k, fusion in enumerate(["loglinear", "linear", "depth"]):
        conf = dataclasses.replace(loc.conf, fusion=fusion)
        xy = loc.grid.ij_to_xy(free[(37 * k) % len(free)].astype(float))
        obs = sen.observe(np.array([xy[0], xy[1], 0.3 + k]))
        rays = loc._coarse(obs, conf)
        table = semantic_cost_table(conf.semantic_score)
        built = loc.builder.build(rays, conf.volume_params, table).log_norms
        assert loc.builder.log_norms(rays, conf.volume_params, table) == built
    obs = sen.observe(np.array([*loc.grid.ij_to_xy(free[0].astype(float)), 1.0]))
    vol = loc.builder.build(loc._coarse(obs, loc.conf), loc.conf.volume_params, table)
    assert loc.log_normalizers(obs) == vol.log_norms
    obs2 = sen.observe(np.array([*loc.grid.ij_to_xy(free[5].astype(float)), 2.0]))
    loc.log_likelihood(obs2, use_room_mask=False)  # leaves its normalisers for score_poses
    assert loc._norm_cache is not None and loc._norm_cache[0] is obs2
    lz = loc._norm_cache[1]
    loc._norm_cache = None
    assert loc.log_normalizers(obs2) == lz


def test_tracker_skips_the_normaliser_only_without_injection(loc, monkeypatch):
    """Default particle filter: one normaliser per frame. Without injection: none, and the same
    trajectory and weights as with it."""
    from semtrack.localize.sensor import SimulatedSensor
    from semtrack.sim.source import walk_frames
    from semtrack.track.tracker import Tracker

    walk = walk_frames(loc.maps, seed=4, num_frames=12)
    sen = SimulatedSensor(loc.maps, "noisy", seed=4)
    frames = [(f.odometry, sen.observe(f.ground_truth)) for f in walk.frames]
    calls = []
    real = loc.builder.log_norms
    monkeypatch.setattr(loc.builder, "log_norms", lambda *a: calls.append(1) or real(*a))

    def run(conf, force_level=False):
        tr = Tracker(loc.maps, loc, {"method": "particle", "particle": conf}, seed=5)
        calls.clear()
        with pytest.MonkeyPatch.context() as mp:
            if force_level:
                mp.setattr(ParticleFilter, "needs_likelihood_level", property(lambda self: True))
            for odo, obs in frames:
                tr.step(odo, obs)
        return tr, len(calls)

    conf = {"max_particles": 400, "min_particles": 100}
    _, n_default = run(conf)
    assert n_default == len(frames) - 1  # the first frame's volume (initialisation) leaves its own
    skip, n_skip = run({**conf, "max_injection": 0.0})
    assert n_skip == 0
    full, n_full = run({**conf, "max_injection": 0.0}, force_level=True)
    assert n_full == len(frames) - 1
    np.testing.assert_allclose(skip.trajectory(), full.trajectory(), atol=1e-9)
    np.testing.assert_allclose(skip.pf.weights, full.pf.weights, rtol=1e-9, atol=1e-15)


def test_histogram_tracker_fuses_the_volume_into_its_update(loc):
    """The histogram tracker alone never writes the volume: it updates from the volume's
    energies (``update_energies``), which gives the estimates and evidence of the update from
    the normalised volume (the normaliser cancels), room evidence included."""
    from semtrack.localize.sensor import SimulatedSensor
    from semtrack.sim.source import walk_frames
    from semtrack.track.tracker import Tracker

    walk = walk_frames(loc.maps, seed=6, num_frames=10)
    sen = SimulatedSensor(loc.maps, "noisy", seed=6)
    frames = [(f.odometry, sen.observe(f.ground_truth)) for f in walk.frames]
    conf = {"method": "histogram", "room_weight": 0.5}
    calls = []
    with pytest.MonkeyPatch.context() as mp:
        real = loc.energy_rows
        mp.setattr(loc, "log_likelihood", lambda *a, **k: calls.append("volume"))
        mp.setattr(loc, "energy_rows", lambda *a, **k: calls.append("energies") or real(*a, **k))
        fused = Tracker(loc.maps, loc, conf, seed=0)
        ev_fused = []
        for odo, obs in frames:
            fused.step(odo, obs)
            ev_fused.append(fused.hf.last_log_evidence)
    assert calls == ["energies"] * len(frames)
    assert frames[0][1].room_probs is not None  # the room evidence is part of both updates
    full = Tracker(loc.maps, loc, conf, seed=0)
    ev_full = []
    for odo, obs in frames:
        vol = loc.log_likelihood(obs, use_room_mask=full.conf.use_room_mask) + full._room_evidence(obs)[None]
        full.step(odo, obs, log_volume=vol)
        ev_full.append(full.hf.last_log_evidence)
    np.testing.assert_allclose(fused.trajectory(), full.trajectory(), atol=1e-5)
    np.testing.assert_allclose(ev_fused, ev_full, atol=1e-3)
    np.testing.assert_allclose(fused.hf.belief, full.hf.belief, rtol=1e-3, atol=1e-9)


def test_particle_level_comes_from_the_sub_lattice(loc, monkeypatch):
    """Default particle filter: the likelihood level from every 2nd cell and heading (close to the exact
    level); normaliser_stride 1 gives the exact one; bad strides are configuration errors."""
    from semtrack.errors import ConfigError
    from semtrack.localize.sensor import SimulatedSensor
    from semtrack.sim.source import walk_frames
    from semtrack.track.tracker import Tracker

    walk = walk_frames(loc.maps, seed=7, num_frames=8)
    sen = SimulatedSensor(loc.maps, "noisy", seed=7)
    frames = [(f.odometry, sen.observe(f.ground_truth)) for f in walk.frames]
    strides = []
    real = loc.builder.log_norms
    monkeypatch.setattr(loc.builder, "log_norms", lambda *a: strides.append(a[3] if len(a) > 3 else 1) or real(*a))

    def run(stride):
        particle = {"max_particles": 400, "min_particles": 100}
        conf = {"method": "particle", "normaliser_stride": stride, "particle": particle}
        tr = Tracker(loc.maps, loc, conf, seed=5)
        strides.clear()
        evidence = []
        for odo, obs in frames:
            tr.step(odo, obs)
            evidence.append(tr.pf.last_log_evidence)
        return list(strides), np.array(evidence)

    s2, ev2 = run(2)
    s1, ev1 = run(1)
    assert s2 == [2] * (len(frames) - 1) and s1 == [1] * (len(frames) - 1)
    assert ev2[0] == ev1[0]  # the first frame's volume leaves the exact level
    assert np.max(np.abs(ev2 - ev1)) < 0.7 and np.any(ev2 != ev1)
    for bad in (0, 1.5, True):
        with pytest.raises(ConfigError, match="normaliser_stride"):
            Tracker(loc.maps, loc, {"normaliser_stride": bad})
