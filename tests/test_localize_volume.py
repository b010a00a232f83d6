"""localize.volume: coarse ray angles, depth interpolation, majority vote, the coarse sampler,
fast math, likelihood volumes against brute force, per-pose costs and ``coarse_rays``."""

from __future__ import annotations

import numpy as np
import pytest

from builders import asymmetric_plan, tiny_plan
from semtrack.errors import ConfigError
from semtrack.localize import Observation, ray_angles
from semtrack.localize.volume import (
    CoarseSampler,
    Fusion,
    VolumeBuilder,
    VolumeParams,
    coarse_angles,
    coarse_rays,
    exp_f32,
    interpolate_depth,
    log1p_unit_f32,
    log_volume_reference,
    majority_vote,
    semantic_cost_table,
)
from semtrack.rays import build_raybank
from semtrack.semantics import ROOM_INDEX


def _obs(depth, labels, room=None):
    return Observation(np.asarray(depth, float), np.eye(3)[np.asarray(labels)], room)


# ----------------------------------------------------------------------------- coarse rays
def test_coarse_angles_left_first_and_on_bins():
    t = np.rad2deg(coarse_angles(9, 10.0))
    assert np.allclose(t, [40, 30, 20, 10, 0, -10, -20, -30, -40])
    a = np.rad2deg(ray_angles())
    assert a[0] > 39 and a[-1] < -39 and np.all(np.diff(a) < 0)  # ray 0 is the left column


def test_interpolate_depth_is_exact_for_linear_profiles_even_beyond_outer_rays():
    a = ray_angles()
    t = coarse_angles()
    depth = 2.0 + 1.5 * a  # linear in angle
    assert np.allclose(interpolate_depth(depth, a, t), 2.0 + 1.5 * t)
    # a kink between rays: linear interpolation between the two bracketing rays
    d = np.where(a > 0, 1.0, 3.0)
    out = interpolate_depth(d, a, np.array([0.0]))
    assert 1.0 < out[0] < 3.0


def test_majority_vote_cases():
    a = ray_angles()
    t = np.array([a[10]])  # nearest ray 10, window rays 9..11
    lab = np.zeros(40, int)
    lab[[9, 11]] = 2
    assert majority_vote(lab, a, t)[0] == 2  # two doors outvote the centre
    lab[:] = 0
    lab[9], lab[10], lab[11] = 1, 2, 0
    assert majority_vote(lab, a, t)[0] == 2  # all differ: the nearest ray's label
    lab[:] = 1
    lab[0] = 2
    assert majority_vote(lab, a, np.deg2rad([40.0]))[0] == 2  # border: rays 0, 1 tie -> nearest
    with pytest.raises(ConfigError):
        majority_vote(lab, a, t, window=2)


def test_sampler_matches_reference_functions():
    a, t = ray_angles(), coarse_angles()
    sampler = CoarseSampler(a, t)
    rng = np.random.default_rng(0)
    for _ in range(200):
        d, lab = rng.uniform(0.3, 9, 40), rng.integers(0, 3, 40)
        r = sampler(d, lab)
        assert np.allclose(r.depth, interpolate_depth(d, a, t))
        assert np.array_equal(r.labels, majority_vote(lab, a, t))
    assert np.array_equal(sampler.offsets, [4, 3, 2, 1, 0, -1, -2, -3, -4])


def test_fast_math_accuracy():
    import numba

    x = -np.linspace(0, 87, 20001).astype(np.float32)
    u = np.linspace(0, 1, 20001).astype(np.float32)
    e = numba.njit(lambda v: np.array([exp_f32(q) for q in v]))(x)
    l1p = numba.njit(lambda v: np.array([log1p_unit_f32(q) for q in v]))(u)
    ref = np.exp(x.astype(np.float64))
    assert np.max(np.abs(e - ref) / ref) < 5e-6
    assert np.max(np.abs(l1p - np.log1p(u.astype(np.float64)))) < 3e-7


# ----------------------------------------------------------------------------- volumes
@pytest.mark.parametrize("plan_fn", [tiny_plan, asymmetric_plan])
@pytest.mark.parametrize("score", ["l1", "mismatch"])
def test_volume_matches_brute_force(plan_fn, score):
    p = plan_fn()
    bank = build_raybank(p, 0.1, 10.0, cache_dir=False)
    from semtrack.floorplan.raster import room_type_masks

    masks = room_type_masks(p, bank.grid)
    builder = VolumeBuilder(bank, masks)
    rng = np.random.default_rng(1)
    table = semantic_cost_table(score)
    sampler = CoarseSampler(ray_angles(), coarse_angles())
    for fusion in Fusion:
        rays = sampler(rng.uniform(0.3, 4.0, 40), rng.integers(0, 3, 40))
        params = VolumeParams(fusion, 0.6, 0.7, 0.8, 0.9)
        room = ROOM_INDEX[p.rooms[0].type]
        for r in (None, room):
            res = builder.build(rays, params, table, room=r)
            mask = bank.inside if r is None else bank.inside & masks[r]
            ref = log_volume_reference(*builder.rounded_inputs(rays, params, table), params, table, mask)
            fin = np.isfinite(ref)
            assert np.array_equal(np.isfinite(res.log_volume), fin)
            assert res.log_volume.dtype == np.float32
            np.testing.assert_allclose(res.log_volume[fin], ref[fin], atol=2e-5, rtol=1e-5)
            assert abs(np.exp(ref[fin]).sum() - 1) < 1e-9
            np.testing.assert_allclose(res.max_xy, np.max(np.where(fin, ref, -np.inf), axis=0), atol=2e-5)
            assert res.masked_room == r
            # Against the unrounded depths: each ray's cost is off by at most one quantum, so a
            # normalised cell by at most 2 V quanta.
            exact = log_volume_reference(bank, rays, params, table, mask)
            coef, _, ncomp = builder._components(params)
            quantum = max(builder.quantiser(c, rays.num_rays, int(table.max())).quantum for c in coef[:ncomp])
            err = np.abs(res.log_volume[fin] - exact[fin]).max()
            assert err <= 2 * rays.num_rays * quantum + 2e-5
            assert fusion is Fusion.SEMANTIC or err > 0  # the depths were rounded


def test_unnormalised_volume_differs_by_the_normaliser_only():
    """build(normalize=False): one component, the volume plus its log Z (the same -inf cells,
    the same max over heading plus log Z); a linear mixture is normalised anyway."""
    from semtrack.floorplan.raster import room_type_masks

    p = asymmetric_plan()
    bank = build_raybank(p, 0.1, 10.0, cache_dir=False)
    builder = VolumeBuilder(bank, room_type_masks(p, bank.grid))
    rng = np.random.default_rng(4)
    table = semantic_cost_table("l1")
    rays = CoarseSampler(ray_angles(), coarse_angles())(rng.uniform(0.3, 4.0, 40), rng.integers(0, 3, 40))
    room = ROOM_INDEX[p.rooms[0].type]
    for fusion in Fusion:
        params = VolumeParams(fusion, 0.6, 0.7, 0.8, 0.9)
        for r in (None, room):
            norm = builder.build(rays, params, table, room=r)
            raw = builder.build(rays, params, table, room=r, normalize=False)
            fin = np.isfinite(norm.log_volume)
            assert np.array_equal(np.isfinite(raw.log_volume), fin)
            if params.num_components == 2:
                assert raw.normalized and np.array_equal(raw.log_volume, norm.log_volume)
                continue
            assert not raw.normalized and np.isnan(raw.log_norms[0])
            lz = np.logaddexp.reduce(raw.log_volume[fin].astype(np.float64))
            np.testing.assert_allclose(raw.log_volume[fin] - lz, norm.log_volume[fin], atol=2e-5)
            cells = fin.any(0)
            np.testing.assert_allclose(raw.max_xy[cells] - lz, norm.max_xy[cells], atol=2e-5)
            assert np.all(raw.max_xy[~cells] == -np.inf)


def test_sub_lattice_normaliser_estimates_log_z():
    """log_norms(stride=n): every n-th cell, rescaled; close to the exact log Z on a real-sized
    home, exact (all cells) where the sub-lattice has no inside cell."""
    from semtrack.floorplan.generator import generate_grid_house

    bank = build_raybank(generate_grid_house(seed=0, size_m=10.0, rooms_per_side=3), 0.1, 10.0, cache_dir=False)
    builder = VolumeBuilder(bank)
    rng = np.random.default_rng(5)
    table = semantic_cost_table("l1")
    sampler = CoarseSampler(ray_angles(), coarse_angles())
    params = VolumeParams(Fusion.LOGLINEAR, 0.6, 0.7, 0.8, 0.9)
    errors = []
    for _ in range(8):
        rays = sampler(rng.uniform(0.3, 4.0, 40), rng.integers(0, 3, 40))
        exact = builder.log_norms(rays, params, table)[0]
        errors.append(builder.log_norms(rays, params, table, stride=2)[0] - exact)
        assert builder.log_norms(rays, params, table, stride=1)[0] == exact
    assert 0 < np.max(np.abs(errors)) < 0.7  # an estimate, not the exact number, and a close one
    # ... and by definition the log-sum-exp over every 2nd cell in x and y and every 2nd heading
    # of the volume's energies, rescaled to the number of cells x headings
    neg_e = builder.build(rays, params, table, normalize=False).log_volume.astype(np.float64)
    sub_e = neg_e[::2, ::2, ::2][:, bank.inside[::2, ::2]]
    ratio = bank.inside.sum() * neg_e.shape[0] / (bank.inside[::2, ::2].sum() * sub_e.shape[0])
    m = sub_e.max()
    expected = m + np.log(np.exp(sub_e - m).sum()) + np.log(ratio)
    assert builder.log_norms(rays, params, table, stride=2)[0] == pytest.approx(expected, abs=1e-4)
    sub, log_ratio = builder._sub_lattice(2)
    assert sub.shape == bank.inside[::2, ::2].shape
    assert log_ratio == pytest.approx(np.log(bank.inside.sum() / bank.inside[::2, ::2].sum()))
    np.testing.assert_allclose(sub.bank.grid.ij_to_xy([1, 2]), bank.grid.ij_to_xy([2, 4]))
    tiny = build_raybank(tiny_plan(), 0.1, 10.0, cache_dir=False)
    tb = VolumeBuilder(tiny)
    rays = sampler(rng.uniform(0.3, 4.0, 40), rng.integers(0, 3, 40))
    big = max(tiny.inside.shape) + 1  # one sub-lattice cell, outside the home
    assert tb.log_norms(rays, params, table, stride=big) == tb.log_norms(rays, params, table)


def test_costs_are_sums_over_rays(plan):
    bank = build_raybank(plan, 0.1, 10.0, cache_dir=False)
    builder = VolumeBuilder(bank)
    rays = CoarseSampler(ray_angles(), coarse_angles())(np.full(40, 2.0), np.zeros(40, int))
    d, s = builder.costs(rays, semantic_cost_table("mismatch"))
    k, i, j = 7, 20, 30
    assert bank.inside[i, j]
    idx = (k + rays.bin_offsets) % 36
    qz = builder.quantiser(np.array([1.0, 0.0]), rays.num_rays, 1)
    assert qz.quantum == pytest.approx(9 * bank.max_range / (65535 - 9))
    assert qz.per_metre == pytest.approx(1 / qz.quantum)
    # D: the sum of whole quanta between the rounded depths; within a quantum a ray of the exact sum
    quanta = np.abs(qz.quantise(np.full(9, 2.0)).astype(int) - qz.depth[idx, i, j].astype(int)).sum()
    assert d[k, i, j] == pytest.approx(quanta * qz.quantum, rel=1e-6)
    assert abs(d[k, i, j] - np.abs(2.0 - bank.depth[idx, i, j]).sum()) <= 9 * qz.quantum
    assert s[k, i, j] == (bank.cls[idx, i, j] != 0).sum()


def test_quantiser_fits_the_largest_energy_and_keeps_semantics_exact(plan):
    """Every energy fits a uint16 lane (depths clipped to the bank's range); the semantic cost
    is a whole number of quanta (exact); a semantic weight below one quantum is dropped."""
    bank = build_raybank(plan, 0.1, 10.0, cache_dir=False)
    builder = VolumeBuilder(bank)
    for coef in ([0.95, 0.556], [1.3, 0.0], [0.0, 0.7], [1.0, 1e-9]):
        qz = builder.quantiser(np.array(coef), 9, 2)
        largest = 9 * (int(qz.quantise([1e9])[0]) + qz.semantic * 2)
        assert largest <= 65535
        assert qz.quantise([-1.0, np.inf])[0] == 0 and qz.quantise([np.inf])[0] == qz.quantise([bank.max_range])[0]
        if coef[0] > 0:
            assert qz.depth.max() <= qz.quantise([bank.max_range])[0]
            assert qz.per_metre * qz.quantum == pytest.approx(coef[0])
        if coef[1] >= qz.quantum:
            assert qz.semantic * qz.quantum == pytest.approx(coef[1], rel=1e-12)
        else:
            assert qz.semantic == 0
    # the energies of the extreme observation: every ray at the range, every label the costliest
    rays = CoarseSampler(ray_angles(), coarse_angles())(np.full(40, 50.0), np.full(40, 2))
    params = VolumeParams(Fusion.LOGLINEAR, 0.6, 0.7, 0.8, 0.9)
    res = builder.build(rays, params, semantic_cost_table("l1"), normalize=False)
    exact = log_volume_reference(bank, rays, params, semantic_cost_table("l1"))
    lz = np.logaddexp.reduce(res.log_volume[bank.inside[None].repeat(36, 0)].astype(np.float64))
    fin = np.isfinite(exact)
    assert np.abs(res.log_volume[fin] - lz - exact[fin]).max() < 0.05  # no lane wrapped around


def test_coarse_rays_function_matches_sampler():
    obs = _obs(np.linspace(1, 3, 40), np.arange(40) % 3)
    r1 = coarse_rays(obs)
    r2 = CoarseSampler(obs.angles, coarse_angles())(obs.depth, obs.sem_labels)
    assert np.allclose(r1.depth, r2.depth) and np.array_equal(r1.labels, r2.labels)
