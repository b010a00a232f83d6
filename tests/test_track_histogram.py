"""semtrack.track.histogram: shift-blur exactness, prediction against the scipy reference, configured
diffusion, log-space safety, restarts, and tracking a synthetic walk through a kidnap."""

from __future__ import annotations

import copy
import math

import cv2
import numpy as np
import pytest

from builders import gauss_log_volume, inner_support, make_grid
from semtrack.errors import TrackingError
from semtrack.geometry import compose, heading_bins, wrap_angle
from semtrack.track.histogram import HistogramFilter, gaussian_taps, predict_reference, shift_blur_taps
from semtrack.types import Odometry

NO_DIFFUSION = {
    "diffusion": dict(sigma_xy0=0, sigma_yaw0=0, k_trans=0, k_rot_xy=0, k_yaw_rot=0, k_yaw_trans=0, bin_spread=False),
    "mix_uniform": 0.0,
    "mix_uniform_lost": 0.0,
}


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
            np.testing.assert_allclose(w @ (q - mean) ** 2, max(sigma**2, var_min), rtol=0.02, atol=1e-9)
    g = gaussian_taps(4.0)
    assert abs(g @ (np.arange(len(g)) - (len(g) - 1) / 2) ** 2 - 4.0) < 0.01


@pytest.mark.parametrize("delta", [(0.6, 0.05, 0.1), (-1.3, 0.8, -2.0), (5.0, -2.5, 3.0), (0.0, 0.0, 0.0)])
def test_delta_belief_moves_by_the_odometry(delta):
    """A belief concentrated on one cell and heading bin moves exactly by the odometry rotated into
    that heading's frame, for small and large motions (no kernel cap)."""
    g = make_grid(120, 120)
    hf = HistogramFilter(g, 36, inner_support(g), NO_DIFFUSION)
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
    g = make_grid(60, 70)
    rng = np.random.default_rng(0)
    P = rng.random((36, *g.shape)).astype(np.float32)
    for delta in [(2.37, -0.55, 0.4), (-3.3, 1.1, -2.9), (0.03, 0.0, 0.0)]:
        hf = HistogramFilter(g, 36, inner_support(g), NO_DIFFUSION)
        hf.set_log_belief(np.log(P))
        hf.predict(np.array(delta))
        ref = predict_reference(P, delta, g, 0.0, 0.0)
        np.testing.assert_allclose(hf.belief, ref / ref.sum(), atol=1e-7 * 1)


def test_diffusion_variance_is_as_configured():
    g = make_grid(120, 120)
    conf = dict(NO_DIFFUSION)
    conf["diffusion"] = dict(NO_DIFFUSION["diffusion"], sigma_xy0=0.25)
    hf = HistogramFilter(g, 36, inner_support(g), conf)
    lb = np.full((36, *g.shape), -np.inf, np.float32)
    lb[0, 60, 60] = 0.0
    hf.set_log_belief(lb)
    hf.predict(np.array([0.33, 0.0, 0.0]))
    _, _, _, vx = _belief_moments(hf)
    np.testing.assert_allclose(vx, 0.25**2, rtol=0.03)


def test_log_space_safety():
    g = make_grid(50, 60)
    hf = HistogramFilter(g, 36, inner_support(g))
    true = np.array([3.0, 2.5, 0.7])
    peaked = gauss_log_volume(g, 36, true, sxy=0.05, syaw=0.05, floor=-1e6)  # a million nats of contrast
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
    g = make_grid(40, 40)
    support = np.zeros(g.shape, bool)
    support[5:15, 5:15] = True
    hf = HistogramFilter(g, 36, support, {"mix_uniform": 0.0})
    ll = np.full((36, *g.shape), -np.inf, np.float32)
    ll[:, 30, 30] = 0.0  # only possible outside the support: nothing survives the product
    hf.update(ll)
    assert hf.num_resets == 1 and np.all(np.isfinite(hf.belief))


def test_histogram_tracks_a_synthetic_walk_and_recovers_from_a_kidnap():
    g = make_grid(80, 100)
    hf = HistogramFilter(g, 36, inner_support(g, 4))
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
        ll = gauss_log_volume(g, 36, pose + rng.normal(0, [0.1, 0.1, 0.05]), sxy=0.6, syaw=0.5)
        # A decoy mode, weaker, elsewhere.
        ll = np.maximum(ll, gauss_log_volume(g, 36, [7.0, 1.5, 1.0], sxy=0.6, syaw=0.5) - 1.0)
        hf.update(ll)
        errs.append(np.hypot(*(hf.estimate()["pose"][:2] - pose[:2])))
    errs = np.array(errs)
    assert errs[10:25].max() < 0.3
    assert errs[36:].max() < 0.3  # re-converged within ~10 frames of the kidnap


@pytest.mark.parametrize("delta", [(0.04, 0.01, 0.02), (2.37, -0.55, 0.4), (-30.0, 12.0, 1.0), (0.0, 25.0, 0.0)])
def test_three_tap_shift_matches_the_cv2_slices(delta):
    """The predict's kernel for 3-tap blurs (``_shift_filter_3tap``) is the per-slice
    ``cv2.sepFilter2D`` (``_shift_filter_slice``), shifts beyond the grid included."""
    from semtrack.track.histogram import _shift_filter_3tap, _shift_filter_slice

    g = make_grid(50, 61)
    conf = {"diffusion": dict(NO_DIFFUSION["diffusion"], sigma_xy0=0.02)}
    hf = HistogramFilter(g, 36, inner_support(g), conf)
    (co, cw), (ro, rw), _ = hf.motion_kernels(delta)
    assert cw.shape[1] == 3 and rw.shape[1] == 3
    P = np.random.default_rng(1).random((36, *g.shape)).astype(np.float32)
    a, b = np.full_like(P, np.nan), np.full_like(P, np.nan)
    _shift_filter_3tap(P, a, co, cw, ro, rw)
    for k in range(36):
        _shift_filter_slice(P[k], b[k], int(co[k]), cw[k], int(ro[k]), rw[k])
    np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7)
    assert (a.sum() > 0) == (math.hypot(delta[0], delta[1]) < 5)  # beyond the grid nothing is left


def test_update_energies_is_the_update_from_the_volume():
    """``update_energies`` (the volume fused into the update) gives the belief and evidence of
    ``update(ll + extra)`` with ll the unnormalised volume: after predicts with a 3-tap and with
    a wide heading blur, without a predict, with a room mask and with room evidence; a frame
    whose energies lie far from the reference (the last frame's minimum) runs again with its own."""
    from builders import asymmetric_plan
    from semtrack.floorplan.raster import room_type_masks
    from semtrack.localize import ray_angles
    from semtrack.localize.volume import (
        CoarseSampler,
        Fusion,
        VolumeBuilder,
        VolumeParams,
        coarse_angles,
        semantic_cost_table,
    )
    from semtrack.rays import build_raybank
    from semtrack.semantics import ROOM_INDEX

    p = asymmetric_plan()
    bank = build_raybank(p, 0.1, 10.0, cache_dir=False)
    builder = VolumeBuilder(bank, room_type_masks(p, bank.grid))
    table = semantic_cost_table("l1")
    params = VolumeParams(Fusion.LOGLINEAR, 0.6, 0.6, 0.7, 0.7)
    sampler = CoarseSampler(ray_angles(), coarse_angles())
    rng = np.random.default_rng(3)
    a = HistogramFilter(bank.grid, 36, bank.inside, {"temperature": 0.3})
    b = HistogramFilter(bank.grid, 36, bank.inside, {"temperature": 0.3})
    room = ROOM_INDEX[p.rooms[0].type]
    steps = [(None, None, None), ((0.1, 0.02, 0.05), None, None), ((0.2, 0.0, 0.1), room, None)]
    steps += [((0.0, 0.1, 0.0), None, "extra"), ("wide", None, None), ((0.05, 0.0, 0.0), None, None)]
    refs = []
    for n, (delta, r, extra) in enumerate(steps):
        if n in (1, 4):  # a reference far off: exp would overflow (1) or underflow (4)
            b._energy_ref = 1e3 if n == 1 else -1e3
        rays = sampler(rng.uniform(0.5, 5.0, 40), rng.integers(0, 3, 40))
        ex = (-rng.random(bank.grid.shape) * 2).astype(np.float32) if extra else None
        if delta is not None:
            odo = Odometry(np.array([0.1, 0.0, 0.3]), np.diag([1e-4, 1e-4, 0.5])) if delta == "wide" else delta
            a.predict(odo)
            b.predict(odo)
            if delta == "wide":
                assert len(a._pending[2]) > 3
        ll = builder.build(rays, params, table, room=r, normalize=False).log_volume
        ev_a = a.update(ll if ex is None else ll + ex[None])
        ev_b = b.update_energies(builder.energy_rows(rays, params, table, room=r), ex)
        refs.append(b._energy_ref)
        assert ev_b == pytest.approx(ev_a, abs=1e-3)
        np.testing.assert_allclose(b.belief, a.belief, rtol=2e-3, atol=1e-8)
        assert np.all(b.belief[np.isneginf(ll)] == 0)
        # the reference is this frame's minimum energy: the volume's maximum
        assert refs[-1] == pytest.approx(-float(ll.max()), abs=1e-4)
    assert builder.energy_rows(rays, VolumeParams(Fusion.LINEAR, 0.6, 0.6, 0.7, 0.7), table) is None
    with pytest.raises(TrackingError, match="extra_xy"):
        b.update_energies(builder.energy_rows(rays, params, table), np.zeros((3, 3)))
    # A belief with all its mass where the observation is impossible (another room than the
    # mask's): both updates restart from a uniform prior, into the same belief.
    mask = builder.build(rays, params, table, room=room, normalize=False).log_volume[0] > -np.inf
    far = bank.inside & (cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, 3) > 3)
    out = np.argwhere(far)[0]
    lb = np.full((36, *bank.grid.shape), -np.inf, np.float32)
    lb[:, out[0], out[1]] = 0.0
    rays = sampler(rng.uniform(0.5, 5.0, 40), rng.integers(0, 3, 40))
    ll = builder.build(rays, params, table, room=room, normalize=False).log_volume
    a, b = (HistogramFilter(bank.grid, 36, bank.inside, {"temperature": 0.3, "mix_uniform": 0.0}) for _ in "ab")
    for n in (1, 2):  # after a predict (the update works in place on the shifted belief), without
        for f in (a, b):
            f.set_log_belief(lb)
            if n == 1:
                f.predict((0.0, 0.0, 0.0))
        a.update(ll)
        b.update_energies(builder.energy_rows(rays, params, table, room=room))
        assert a.num_resets == b.num_resets == n
        np.testing.assert_allclose(b.belief, a.belief, rtol=2e-3, atol=1e-8)
        assert b.belief[:, out[0], out[1]].max() == 0 and b.belief.max() > 0
    # An observation with no possible cell is ignored and keeps the pending predict.
    b.predict((0.1, 0.0, 0.05))
    before = copy.deepcopy(b)
    none = builder.energy_rows(rays, params, table)._replace(spans=np.zeros((0, 3), np.int64))
    assert b.update_energies(none) == 0.0
    np.testing.assert_array_equal(b.belief, before.belief)
