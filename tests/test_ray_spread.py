"""Per-ray depth spreads (``Observation.depth_b``): weights in the volume kernels, the histogram
filter's fused update, the refinement and ``score_poses``; without spreads nothing changes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from semtrack.errors import ObservationError
from semtrack.localize import ray_angles
from semtrack.localize.extract import ray_scores
from semtrack.localize.sensor import SensorConf, SimulatedSensor
from semtrack.localize.volume import (
    SPREAD_WEIGHT_ONE,
    CoarseSampler,
    Fusion,
    VolumeBuilder,
    VolumeParams,
    coarse_angles,
    cost_volumes_reference,
    log_volume_reference,
    semantic_cost_table,
    spread_weights,
)
from semtrack.rays import build_raybank
from semtrack.track.histogram import HistogramFilter
from semtrack.types import Observation


@pytest.fixture(scope="module")
def bank(plan):
    return build_raybank(plan, 0.1, 10.0, cache_dir=False)


def _pose_inside(loc, k: int = 2) -> np.ndarray:
    ij = np.argwhere(loc.bank.inside)
    i, j = ij[len(ij) // k]
    x, y = loc.grid.ij_to_xy(np.array([[i, j]]))[0]
    return np.array([x + 0.03, y - 0.02, 0.7])


def _with_b(obs: Observation, b: np.ndarray | None) -> Observation:
    return dataclasses.replace(obs, depth_b=b)


def test_spread_weights_are_clipped_eighths():
    w = spread_weights([0.01, 0.08, 0.16, 0.3, 0.64, 1e9], 0.08)
    np.testing.assert_array_equal(w, [1.0, 1.0, 0.5, 0.25, 0.125, 0.0])
    assert np.all(w * SPREAD_WEIGHT_ONE == np.rint(w * SPREAD_WEIGHT_ONE))
    assert spread_weights([1e9], 0.08, w_min=0.25)[0] == 0.25
    # a coarse ray's spread is the larger of the two rays it is interpolated from
    s = CoarseSampler(ray_angles(), coarse_angles())
    b = np.full(40, 0.05)
    b[s._i1[4]] = 2.0
    cb = s.spread(b)
    assert cb[4] == 2.0 and np.all(np.delete(cb, 4) == 0.05)


def test_bad_spreads_are_refused():
    d, p = np.ones(40), np.full((40, 3), 1 / 3)
    for bad in (
        np.full(40, -0.1),
        np.zeros(40),
        np.r_[np.full(39, 0.1), np.nan],
        np.full(39, 0.1),
        np.r_[np.full(39, 0.1), np.inf],
    ):
        with pytest.raises(ObservationError, match="depth_b"):
            Observation(d, p, depth_b=bad)
    assert Observation(d, p, depth_b=np.full(40, 0.1)).depth_b.dtype == np.float64


@pytest.mark.parametrize("num_coarse", [9, 7])
def test_weighted_energies_are_the_numpy_sums(bank, num_coarse):
    """The kernel's integer energies with weights in eighths are sum_v round(w_v |d_v - bank|)
    in quanta (plain numpy on the quantised inputs), also with 7 coarse rays, where the
    quantiser is coarsened so that 8 x the largest depth error fits a uint16; unit weights give
    the unweighted energies bit for bit; a ray of weight 0 is a ray without a depth term."""
    builder = VolumeBuilder(bank)
    rng = np.random.default_rng(5)
    table = semantic_cost_table("l1")
    sampler = CoarseSampler(ray_angles(), coarse_angles(num_coarse))
    rays = sampler(rng.uniform(0.3, 60.0, 40), rng.integers(0, 3, 40))  # some beyond the range
    w = rng.integers(0, SPREAD_WEIGHT_ONE + 1, num_coarse) / SPREAD_WEIGHT_ONE
    w[0], w[1] = 0.0, 1.0
    wr = dataclasses.replace(rays, weights=w)
    d, s = builder.costs(wr, table)
    qz = builder.quantiser(np.array([1.0, 0.0]), num_coarse, 2, weighted=True)
    assert qz.depth.max() * SPREAD_WEIGHT_ONE + SPREAD_WEIGHT_ONE // 2 <= 65535
    dq = qz.quantise(rays.depth).astype(np.int64)
    n_o = bank.num_headings
    ref = np.zeros(bank.depth.shape, np.int64)
    w8 = np.rint(w * SPREAD_WEIGHT_ONE).astype(np.int64)
    for v in range(num_coarse):
        idx = (np.arange(n_o) + int(rays.bin_offsets[v])) % n_o
        ref += (w8[v] * np.abs(dq[v] - qz.depth[idx].astype(np.int64)) + SPREAD_WEIGHT_ONE // 2) >> 3
    m = np.broadcast_to(bank.inside, d.shape)
    np.testing.assert_array_equal(np.rint(d[m] / qz.quantum).astype(np.int64), ref[m])
    assert np.array_equal(s[m], builder.costs(rays, table)[1][m])
    # unit weights through the weighted loops: the unweighted volume, bit for bit
    params = VolumeParams(Fusion.LOGLINEAR, 0.6, 0.7, 0.8, 0.9)
    ones = dataclasses.replace(rays, weights=np.ones(num_coarse))
    if num_coarse == 9:  # (with 7 rays the weighted quantiser is a coarser one)
        a = builder.build(rays, params, table).log_volume
        b = builder.build(ones, params, table).log_volume
        assert np.array_equal(a, b)


def test_a_hopeless_ray_is_a_ray_without_depth(bank, plan):
    """A ray with a huge spread (weight 0): the volume is the numpy reference with that ray's
    depth term removed (and its semantic term kept), and it no longer depends on that depth."""
    from semtrack.floorplan.raster import room_type_masks

    builder = VolumeBuilder(bank, room_type_masks(plan, bank.grid))
    rng = np.random.default_rng(2)
    table = semantic_cost_table("l1")
    sampler = CoarseSampler(ray_angles(), coarse_angles())
    depth, labels = rng.uniform(0.5, 4.0, 40), rng.integers(0, 3, 40)
    b = np.full(40, 0.05)
    b[10:12] = 1e6
    rays = sampler(depth, labels)
    w = spread_weights(sampler.spread(b), 0.08)
    assert set(w.tolist()) == {0.0, 1.0} and (w == 0).sum() >= 1
    wr = dataclasses.replace(rays, weights=w)
    params = VolumeParams(Fusion.LOGLINEAR, 0.6, 0.7, 0.8, 0.9)
    res = builder.build(wr, params, table)
    rb, rr = builder.rounded_inputs(wr, params, table)
    # the reference without the weighted rays' depth: D over the trusted rays, S over all
    keep = w > 0
    sub = dataclasses.replace(
        rr,
        angles_rad=rr.angles_rad[keep],
        depth=rr.depth[keep],
        labels=rr.labels[keep],
        bin_offsets=rr.bin_offsets[keep],
        weights=None,
    )
    d_ref, _ = cost_volumes_reference(rb, sub, table)
    _, s_ref = cost_volumes_reference(rb, dataclasses.replace(rr, weights=None), table)
    coef = params.components()[0][0]
    e = coef[0] * d_ref + coef[1] * s_ref
    m = np.broadcast_to(bank.inside, e.shape)
    x = np.where(m, -e, -np.inf)
    mx = x[m].max()
    ref = x - (mx + np.log(np.exp(x[m] - mx).sum()))
    fin = np.isfinite(ref)
    assert np.array_equal(np.isfinite(res.log_volume), fin)
    np.testing.assert_allclose(res.log_volume[fin], ref[fin], atol=2e-5, rtol=1e-5)
    np.testing.assert_allclose(
        res.log_volume[fin], log_volume_reference(rb, rr, params, table)[fin], atol=2e-5, rtol=1e-5
    )
    # the hopeless rays' depths do not matter
    depth2 = depth.copy()
    depth2[10:12] = 7.5
    other = dataclasses.replace(sampler(depth2, labels), weights=w)
    assert not np.array_equal(sampler(depth2, labels).depth, rays.depth)
    assert np.array_equal(builder.build(other, params, table).log_volume, res.log_volume)


def test_without_spreads_every_path_is_unchanged(loc, plan):
    """depth_b None, spreads switched off, or every ray at or below b_ref: the same volume,
    candidates, normalisers, particle scores and energies, bit for bit."""
    sen = SimulatedSensor(plan, "noisy", seed=4)
    obs = sen.observe(_pose_inside(loc))
    assert obs.depth_b is None
    off = dataclasses.replace(loc.conf, use_depth_spread=False)
    poses = np.array([_pose_inside(loc, k) for k in (2, 3, 5)])
    base = loc.localize(obs)
    base_ll = loc.log_likelihood(obs, use_room_mask=False).copy()
    base_sp = loc.score_poses(obs, poses)
    base_e = loc.energy_rows(obs)
    assert base_e is not None and base_e.w_q.size == 0
    for b in (np.full(40, 0.5 * loc.conf.spread_b_ref), None):
        o = _with_b(obs, b)
        r = loc.localize(o)
        assert np.array_equal(r.log_volume, base.log_volume)
        assert np.array_equal(r.candidates, base.candidates) and np.array_equal(
            r.candidate_scores, base.candidate_scores
        )
        assert np.array_equal(loc.log_likelihood(o, use_room_mask=False), base_ll)
        assert np.array_equal(loc.score_poses(o, poses), base_sp)
        assert loc.energy_rows(o).w_q.size == 0
    # spreads present but switched off
    noisy_b = np.full(40, 0.05)
    noisy_b[::7] = 3.0
    o = _with_b(obs, noisy_b)
    assert loc.ray_weights(o, off) is None
    assert np.array_equal(loc.localize(o, use_depth_spread=False).log_volume, base.log_volume)
    assert loc.energy_rows(o).w_q.size > 0  # and on: weighted


def _corrupted(loc, plan, ray: int = 20):
    """An exact observation at a pose with ray ``ray``'s depth read at 40 %, the spread of that
    ray large and the others small."""
    pose = _pose_inside(loc)
    clean = SimulatedSensor(plan, "oracle").observe(pose)
    depth = clean.depth.copy()
    depth[ray] *= 0.4
    b = np.full(40, 0.05)
    b[ray] = 50.0
    bad = Observation(depth, clean.sem_probs, clean.room_probs, clean.fov_deg)
    return pose, clean, bad, b


def test_particle_scores_use_the_weights(loc, plan):
    pose, clean, bad, b = _corrupted(loc, plan)
    poses = np.array([pose, pose + [0.3, 0.0, 0.0], pose + [0.0, 0.0, 0.2]])
    with_b = _with_b(bad, b)
    ll_off = loc.score_poses(bad, poses, normalize=False)
    ll_on = loc.score_poses(with_b, poses, normalize=False)
    assert ll_on[0] > ll_off[0]
    # the low-trust ray's depth no longer counts: the clean observation with the same spreads scores the same
    np.testing.assert_allclose(ll_on, loc.score_poses(_with_b(clean, b), poses, normalize=False), rtol=1e-6)
    # the true pose wins with spreads
    assert np.argmax(ll_on) == 0
    # normalised: the log Z of the weighted volume (score_poses and the volume agree)
    lz = loc.log_normalizers(with_b)
    np.testing.assert_allclose(loc.score_poses(with_b, poses), ll_on - lz[0], rtol=1e-9)


def test_refinement_uses_the_weights(loc, plan):
    pose, clean, bad, b = _corrupted(loc, plan)
    with_b = _with_b(bad, b)
    w = loc.ray_weights(with_b)
    assert w is not None and w[20] == 0 and np.all(np.delete(w, 20) == 1)
    res = loc.localize(with_b)
    hits = loc.caster.cast(res.candidates[:, :2], res.candidates[:, 2:3] + with_b.angles[None])
    s_w = ray_scores(with_b.depth, with_b.sem_labels, hits.depth, hits.cls, loc.conf.alpha, w)
    np.testing.assert_allclose(res.candidate_scores, s_w, rtol=1e-9, atol=1e-12)
    # at the truth the corrupted ray no longer costs anything
    h = loc.caster.cast(pose[None, :2], pose[None, 2:3] + with_b.angles[None])
    s_true_on = ray_scores(with_b.depth, with_b.sem_labels, h.depth, h.cls, loc.conf.alpha, w)[0]
    s_true_off = ray_scores(bad.depth, bad.sem_labels, h.depth, h.cls, loc.conf.alpha)[0]
    assert s_true_on < 1e-6 < s_true_off
    assert np.hypot(*(res.pose[:2] - pose[:2])) < 0.1


def test_histogram_update_uses_the_weights(loc, plan):
    """The fused update with weighted energies is the update with the weighted volume, and a
    ray of weight 0 leaves the belief as if its depth were right."""
    pose, clean, bad, b = _corrupted(loc, plan)
    with_b = _with_b(bad, b)
    e = loc.energy_rows(with_b, use_room_mask=False)
    assert e is not None and e.w_q.size == 9
    ll = loc.log_likelihood(with_b, use_room_mask=False, normalize=False)
    a = HistogramFilter(loc.grid, loc.num_headings, loc.bank.inside, {"temperature": 0.3})
    h = HistogramFilter(loc.grid, loc.num_headings, loc.bank.inside, {"temperature": 0.3})
    assert h.update_energies(e) == pytest.approx(a.update(ll), abs=1e-3)
    np.testing.assert_allclose(h.belief, a.belief, rtol=2e-3, atol=1e-8)
    # the low-trust ray's depth no longer counts: the clean rays with the same spreads, the same belief
    c = HistogramFilter(loc.grid, loc.num_headings, loc.bank.inside, {"temperature": 0.3})
    c.update_energies(loc.energy_rows(_with_b(clean, b), use_room_mask=False))
    assert np.array_equal(c.belief, h.belief)
    off = HistogramFilter(loc.grid, loc.num_headings, loc.bank.inside, {"temperature": 0.3})
    off.update_energies(loc.energy_rows(bad, use_room_mask=False))
    assert not np.array_equal(off.belief, h.belief)


def test_sensor_reports_honest_spreads_on_the_same_rays(plan, loc):
    """``emit_depth_b``: the same rays as without (the same random draws), the occluder's spread
    on the rays an occluder segment replaced, the nominal one elsewhere; off by default."""
    pose = _pose_inside(loc)
    exact = SimulatedSensor(plan, "oracle").observe(pose).depth
    on = SimulatedSensor(plan, SensorConf(emit_depth_b=True, outlier_fraction=0.3), seed=9)
    off = SimulatedSensor(plan, SensorConf(outlier_fraction=0.3), seed=9)
    nominal = np.hypot(0.05, 0.10) / np.sqrt(2)
    n_occ = 0
    for _ in range(5):
        a, b = on.observe(pose), off.observe(pose)
        assert b.depth_b is None
        assert np.array_equal(a.depth, b.depth) and np.array_equal(a.sem_probs, b.sem_probs)
        assert np.array_equal(a.room_probs, b.room_probs)
        occ = np.abs(a.depth_b - 0.556) < 1e-3  # E|log f|, f ~ U(0.3, 0.9)
        assert np.all(occ | (np.abs(a.depth_b - nominal) < 1e-12))
        ratio = a.depth[occ] / exact[occ]
        assert np.all((ratio > 0.3 - 1e-9) & (ratio < 0.9 + 1e-9))
        n_occ += int(occ.sum())
    assert n_occ > 0
    assert SimulatedSensor(plan, "noisy").observe(pose).depth_b is None
    assert np.all(SimulatedSensor(plan, SensorConf(exact=True, emit_depth_b=True)).observe(pose).depth_b < 0.01)


def test_metric_spreads_weigh_far_rays_less(loc):
    """``spread_d_ref``: the weights read b d / d_ref, so of two rays of one b the farther one
    weighs less; 0 (default): b alone."""
    d = np.linspace(0.5, 8.0, 40)
    o = Observation(d, np.full((40, 3), 1 / 3), depth_b=np.full(40, 0.1))
    np.testing.assert_array_equal(loc.ray_weights(o), spread_weights(np.full(40, 0.1), loc.conf.spread_b_ref))
    conf = dataclasses.replace(loc.conf, spread_d_ref=2.0)
    w = loc.ray_weights(o, conf)
    np.testing.assert_array_equal(w, spread_weights(0.1 * d / 2.0, conf.spread_b_ref))
    assert w[0] == 1.0 and w[-1] < w[20] < 1.0
    with pytest.raises(Exception, match="spread_d_ref"):
        dataclasses.replace(loc.conf, spread_d_ref=-1.0)
