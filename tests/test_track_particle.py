"""semtrack.track.particle: resampling (filterpy's algorithm and its pitfalls), KLD counts, weights
that never crash, re-initialisation, seeded determinism, convergence and recovery."""

from __future__ import annotations

import numpy as np
import pytest

from builders import gauss_log_volume, inner_support, make_grid
from semtrack.errors import TrackingError
from semtrack.geometry import compose, wrap_angle
from semtrack.track.particle import ParticleFilter, filterpy_resample, kld_count, systematic_resample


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
            def __init__(self, u: float) -> None:
                self.u = u

            def random(self):
                return self.u

        np.testing.assert_array_equal(systematic_resample(w, FixedU(u)), ref)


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
    np.testing.assert_array_equal(
        kld_count(np.array([5, 50]), 0.01, 2.326), [kld_count(5, 0.01, 2.326), kld_count(50, 0.01, 2.326)]
    )


def _pf(seed=0, **conf):
    g = make_grid(60, 80)
    conf = {"max_particles": 600, "min_particles": 200, **conf}
    return ParticleFilter(g, inner_support(g), 36, conf=conf, seed=seed), g


def _gauss_loglik(true, sxy=0.3, syaw=0.3):
    def fn(poses):
        d2 = ((poses[:, 0] - true[0]) ** 2 + (poses[:, 1] - true[1]) ** 2) / sxy**2
        return -0.5 * (d2 + wrap_angle(poses[:, 2] - true[2]) ** 2 / syaw**2)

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
    pf.update(np.zeros(pf.num_particles), volume=gauss_log_volume(g, 36, [3.0, 3.0, 0.0]))
    assert pf.num_reinit == 1
    assert np.all(pf._on_support(pf.poses))
    assert np.hypot(*(pf.estimate()["pose"][:2] - [3.0, 3.0])) < 0.5  # re-initialised from the volume


def test_particle_filter_is_seeded():
    runs = []
    for _ in range(2):
        pf, g = _pf(seed=7)
        pf.initialize(gauss_log_volume(g, 36, [4.0, 3.0, 1.0], sxy=1.0, syaw=1.0))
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
        vol = gauss_log_volume(g, 36, pose, sxy=0.4, syaw=0.4)
        pf.update(_gauss_loglik(pose, 0.4, 0.4), volume=vol)
        errs.append(np.hypot(*(pf.estimate()["pose"][:2] - pose[:2])))
    errs = np.array(errs)
    assert errs[5:25].max() < 0.25
    assert errs[40:].max() < 0.3
    assert 200 <= pf.num_particles <= 600
