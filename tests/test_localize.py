"""Single-frame localizer: coarse rays, volumes vs brute force, conventions, extraction, sensor."""

from __future__ import annotations

import json

import numpy as np
import pytest

from semtrack.config import from_dict
from semtrack.errors import ConfigError, ObservationError
from semtrack.floorplan import save_floorplan
from semtrack.geometry import angle_diff
from semtrack.localize import Observation, ray_angles
from semtrack.localize.extract import nms_peaks, ray_scores, topk_candidates
from semtrack.localize.localizer import Localizer, LocalizerConf
from semtrack.localize.sensor import RayPredictor, SensorFrame, SimulatedSensor
from semtrack.localize.volume import (CoarseSampler, Fusion, VolumeBuilder, VolumeParams, coarse_angles,
                                      coarse_rays, exp_f32, interpolate_depth, log1p_unit_f32,
                                      log_volume_reference, majority_vote, semantic_cost_table)
from semtrack.rays import build_raybank
from semtrack.semantics import ROOM_INDEX, ROOM_TYPES, RayClass

from builders import asymmetric_plan, tiny_plan


@pytest.fixture(scope="module")
def plan():
    return asymmetric_plan()


@pytest.fixture(scope="module")
def loc(plan):
    return Localizer(plan, cache_dir=False)


@pytest.fixture(scope="module")
def oracle(plan, loc):
    return SimulatedSensor(loc.maps, "oracle", seed=0)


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
            ref = log_volume_reference(bank, rays, params, table, mask)
            fin = np.isfinite(ref)
            assert np.array_equal(np.isfinite(res.log_volume), fin)
            assert res.log_volume.dtype == np.float32
            np.testing.assert_allclose(res.log_volume[fin], ref[fin], atol=2e-5, rtol=1e-5)
            assert abs(np.exp(ref[fin]).sum() - 1) < 1e-9
            np.testing.assert_allclose(res.max_xy, np.max(np.where(fin, ref, -np.inf), axis=0), atol=2e-5)
            assert res.masked_room == r


def test_costs_are_sums_over_rays(plan):
    bank = build_raybank(plan, 0.1, 10.0, cache_dir=False)
    builder = VolumeBuilder(bank)
    rays = CoarseSampler(ray_angles(), coarse_angles())(np.full(40, 2.0), np.zeros(40, int))
    d, s = builder.costs(rays, semantic_cost_table("mismatch"))
    k, i, j = 7, 20, 30
    assert bank.inside[i, j]
    idx = (k + rays.bin_offsets) % 36
    assert d[k, i, j] == pytest.approx(np.abs(2.0 - bank.depth[idx, i, j]).sum(), rel=1e-5)
    assert s[k, i, j] == (bank.cls[idx, i, j] != 0).sum()


def test_log_likelihood_is_normalised_and_masked(loc, oracle):
    obs = oracle.observe([2.0, 2.5, 0.3])
    lv = loc.log_likelihood(obs, use_room_mask=False)
    assert lv.shape == (loc.num_headings, *loc.grid.shape) and lv.dtype == np.float32
    fin = np.isfinite(lv)
    assert np.array_equal(fin.all(axis=0), loc.bank.inside)
    assert abs(np.exp(lv[fin].astype(np.float64)).sum() - 1) < 1e-4


def test_room_mask(loc, oracle, plan):
    pose = np.array([6.5, 1.5, 2.0])  # kitchen
    obs = oracle.observe(pose)
    assert ROOM_TYPES[int(np.argmax(obs.room_probs))] == "kitchen"
    res = loc.localize(obs, refine=False)
    assert res.room == ROOM_INDEX["kitchen"]
    finite = np.isfinite(res.log_volume).any(axis=0)
    assert finite.sum() < loc.bank.inside.sum() and np.all(loc.room_masks[res.room][finite])
    # not confident: no mask
    room = np.full(len(ROOM_TYPES), 0.3 / (len(ROOM_TYPES) - 1))
    room[ROOM_INDEX["kitchen"]] = 0.7
    weak = Observation(obs.depth, obs.sem_probs, room)
    assert loc.localize(weak, refine=False).room is None
    # confident about a type the plan does not have: no mask
    room = np.zeros(len(ROOM_TYPES))
    room[ROOM_INDEX["garage" if "garage" in ROOM_INDEX else "balcony"]] = 1.0
    assert loc.localize(Observation(obs.depth, obs.sem_probs, room), refine=False).room is None


# ----------------------------------------------------------------------------- conventions
def test_cell_pose_on_bins_is_recovered_exactly(loc, oracle):
    """A camera at a cell centre, on a heading bin, seeing doors or windows: the coarse argmax is
    that cell (or its neighbour: the 9 coarse rays are interpolated) and exactly that bin. This
    pins the bank heading index (k + o_v) mod O and the left-positive ray order."""
    g = loc.grid
    for ij, k in [((25, 20), 3), ((15, 65), 27), ((48, 62), 31), ((15, 65), 9), ((50, 30), 18)]:
        xy = g.ij_to_xy(np.array(ij))
        pose = np.array([xy[0], xy[1], np.deg2rad(10 * k)])
        obs = oracle.observe(pose)
        assert len(np.unique(obs.sem_labels)) > 1
        res = loc.localize(obs, refine=False, use_room_mask=False)
        assert np.max(np.abs(res.pose[:2] - xy)) <= g.resolution + 1e-9, (ij, k, res.pose)
        assert abs(angle_diff(res.pose[2], pose[2])) < 1e-9, (ij, k, res.pose)
        # ray v of the camera at bin k reads bank bin (k + o_v) mod O, o_v = +4 .. -4 (left first)
        rays = loc._coarse(obs, loc.conf)
        bank_rays = loc.bank.depth[(k + rays.bin_offsets) % loc.num_headings, ij[0], ij[1]]
        close = np.isclose(rays.depth, bank_rays, rtol=0.03, atol=0.02)
        assert close.sum() >= 8, (rays.depth, bank_rays)  # one ray may straddle a corner
        bank_cls = loc.bank.cls[(k + rays.bin_offsets) % loc.num_headings, ij[0], ij[1]]
        assert (rays.labels == bank_cls).sum() >= 8
        kf = (k - rays.bin_offsets) % loc.num_headings  # the opposite sign convention
        flip_d, flip_c = loc.bank.depth[kf, ij[0], ij[1]], loc.bank.cls[kf, ij[0], ij[1]]
        assert (np.isclose(rays.depth, flip_d, rtol=0.03, atol=0.02) & (rays.labels == flip_c)).sum() < 8


def test_off_grid_poses_recovered_with_refinement(loc, oracle):
    rng = np.random.default_rng(3)
    poses = [[3.62, 1.14, -2.2], [6.33, 1.92, 2.9], [7.1, 4.6, -0.7], [2.55, 2.48, -1.3], [1.2, 1.3, -0.9],
             [4.1, 3.3, 2.2], [6.8, 2.6, -1.7], [5.9, 4.3, 1.4]]
    for pose in poses:
        pose = np.asarray(pose) + np.r_[rng.uniform(-0.03, 0.03, 2), 0.0]
        res = loc.localize(oracle.observe(pose))
        assert np.hypot(*(res.pose[:2] - pose[:2])) < 0.1, (pose, res.pose)
        assert abs(np.rad2deg(angle_diff(res.pose[2], pose[2]))) < 5.0


def test_subcell_refinement_beats_cell_quantisation(loc, oracle, plan):
    from semtrack.eval.single import pose_errors, sample_poses

    poses = sample_poses(plan, 40, np.random.default_rng(7))
    coarse, fine = [], []
    for pose in poses:
        res = loc.localize(oracle.observe(pose), use_room_mask=False)
        coarse.append(pose_errors(res.coarse_pose, pose)[0][0])
        fine.append(pose_errors(res.pose, pose)[0][0])
    coarse, fine = np.array(coarse), np.array(fine)
    ok = coarse < 0.5  # where the coarse stage found the place
    assert ok.mean() > 0.6
    # cells are 0.1 m: a cell centre is within 0.025 m of a uniform pose ~20 % of the time
    assert np.mean(fine[ok] < 0.025) > 0.5 > np.mean(coarse[ok] < 0.025)
    assert np.median(fine[ok]) < 0.5 * np.median(coarse[ok])


def test_score_poses_peaks_at_truth(loc, oracle):
    pose = np.array([3.3, 4.1, 0.6])
    obs = oracle.observe(pose)
    rng = np.random.default_rng(0)
    particles = np.vstack([pose, pose + rng.normal(0, [0.5, 0.5, 0.4], (500, 3))])
    ll = loc.score_poses(obs, particles)
    assert ll.shape == (501,)
    best = particles[np.argmax(ll)]
    assert np.hypot(*(best[:2] - pose[:2])) < 0.15 and abs(angle_diff(best[2], pose[2])) < np.deg2rad(3)
    assert ll[0] >= np.quantile(ll, 0.99)
    out = loc.score_poses(obs, [[-5.0, -5.0, 0.0], [20.0, 1.0, 0.0]])
    assert np.all(out == -np.inf)


# ----------------------------------------------------------------------------- extraction
def test_nms_separation_and_determinism():
    m = np.full((30, 30), -np.inf, np.float32)
    m[5:25, 5:25] = 0.0
    m[10, 10], m[10, 11], m[11, 10] = 5.0, 4.9, 4.8  # one mode with close neighbours
    m[20, 20] = 4.0
    m[20, 21] = 4.0  # a plateau of two cells
    m[14, 22] = 3.0
    vol = np.repeat(m[None], 4, axis=0)
    vol[2] += 0.5  # best heading bin 2
    for r in (1, 2):
        ij, k, v = topk_candidates(m + 0.5, vol, 3, r)
        assert len(ij) == 3
        d = np.abs(ij[:, None, :] - ij[None, :, :]).max(axis=2)
        assert np.all(d[~np.eye(3, dtype=bool)] > r)
        assert tuple(ij[0]) == (10, 10) and np.all(k == 2) and np.all(np.diff(v) <= 0)
        assert np.array_equal(ij, topk_candidates(m + 0.5, vol, 3, r)[0])
    peaks = nms_peaks(m, 1)
    assert peaks[10, 10] and not peaks[10, 11] and not peaks[0, 0]
    ij, _, _ = topk_candidates(m, vol, 2, 0)  # r = 0: the best cells, neighbours allowed
    assert [tuple(x) for x in ij] == [(10, 10), (10, 11)]


def test_ray_scores():
    d = np.array([1.0, 2.0, 3.0, 4.0])
    lab = np.array([0, 1, 2, 0])
    assert ray_scores(d, lab, d, lab, 0.6) == 0
    s = ray_scores(d, lab, d + 0.5, np.array([0, 1, 0, 0]), 0.6)
    assert s == pytest.approx(0.6 * 0.5 + 0.4 * 0.25)


# ----------------------------------------------------------------------------- errors
def test_bad_observations_raise_clear_errors(loc):
    good = np.full(40, 2.0)
    probs = np.eye(3)[np.zeros(40, int)]
    with pytest.raises(ObservationError, match="depth: ray 3"):
        Observation(np.where(np.arange(40) == 3, np.nan, good), probs)
    with pytest.raises(ObservationError, match="sem_probs: row 5 sums to"):
        p = probs.copy()
        p[5] = [0.5, 0.2, 0.1]
        Observation(good, p)
    with pytest.raises(ObservationError, match="room_probs"):
        Observation(good, probs, np.full(len(ROOM_TYPES), 0.5))
    with pytest.raises(ObservationError, match="expected 40 rays, got 39"):
        loc.localize(Observation(good[:39], probs[:39]))
    with pytest.raises(ObservationError, match="expected 40 rays"):
        loc.score_poses(Observation(good[:39], probs[:39]), [[1, 1, 0]])
    with pytest.raises(ObservationError, match="expected an Observation"):
        loc.localize({"depth": good})
    obs = Observation(good, probs)
    object.__setattr__(obs, "depth", np.where(np.arange(40) == 7, np.inf, good))  # corrupted later
    with pytest.raises(ObservationError, match="depth: ray 7"):
        loc.log_likelihood(obs)
    with pytest.raises(ObservationError, match=r"poses must have shape \(N, 3\)"):
        loc.score_poses(Observation(good, probs), np.zeros((4, 2)))


def test_conf_is_strict():
    with pytest.raises(ConfigError, match="unknown key"):
        from_dict(LocalizerConf, {"temp_dpeth": 1.0})
    with pytest.raises(ConfigError):
        from_dict(LocalizerConf, {"fusion": "average"})
    with pytest.raises(ConfigError):
        from_dict(LocalizerConf, {"w_depth": 1.5})
    conf = from_dict(LocalizerConf, {"refine_xy_steps_m": [0.05], "semantic_score": "mismatch"})
    assert conf.refine_xy_steps_m == (0.05,) and conf.alpha == conf.w_depth


# ----------------------------------------------------------------------------- sensor
def test_sensor_casts_rays_at_exact_angles(plan, loc):
    sensor = SimulatedSensor(loc.maps, "oracle")
    pose = np.array([2.0, 3.0, 0.7])
    obs = sensor.observe(pose)
    hits = loc.caster.cast(pose[None, :2], (pose[2] + ray_angles())[None])
    assert np.array_equal(obs.depth, hits.depth[0])
    assert np.array_equal(obs.sem_labels, np.where(hits.cls[0] == RayClass.UNKNOWN, 0, hits.cls[0]))
    assert isinstance(sensor, RayPredictor)
    assert np.array_equal(sensor.predict(SensorFrame(pose=pose)).depth, obs.depth)
    with pytest.raises(ObservationError, match="no ground-truth pose"):
        sensor.predict(SensorFrame())


def test_noisy_sensor_statistics_and_determinism(plan, loc):
    from semtrack.eval.single import sample_poses

    poses = sample_poses(plan, 300, np.random.default_rng(5))
    exact = SimulatedSensor(loc.maps, "oracle")
    a = SimulatedSensor(loc.maps, "noisy", seed=11)
    b = SimulatedSensor(loc.maps, "noisy", seed=11)
    rel, right, acc = [], [], []
    for p in poses:
        o, ob, ex = a.observe(p), b.observe(p), exact.observe(p)
        assert np.array_equal(o.depth, ob.depth) and np.array_equal(o.sem_probs, ob.sem_probs)
        assert np.array_equal(o.room_probs, ob.room_probs)
        rel.append(np.abs(o.depth / ex.depth - 1))
        acc.append(np.mean(o.sem_labels == ex.sem_labels))
        right.append(np.argmax(o.room_probs) == a.room_type_at(p[:2]))
        assert abs(o.sem_probs.sum(axis=1) - 1).max() < 1e-9
    rel = np.concatenate(rel)
    assert 0.05 < np.median(rel) < 0.12  # ~10 % relative error (+ scale), plus outliers
    assert 0.03 < np.mean(rel > 0.3) < 0.12
    assert 0.62 < np.mean(right) < 0.82  # room accuracy 0.72
    assert 0.8 < np.mean(acc) < 0.97
    c = SimulatedSensor(loc.maps, "noisy", seed=12)
    d = SimulatedSensor(loc.maps, "noisy", seed=11)
    assert not np.array_equal(c.observe(poses[0]).depth, d.observe(poses[0]).depth)


def test_localize_is_deterministic(plan, loc):
    s1 = SimulatedSensor(loc.maps, "noisy", seed=3)
    s2 = SimulatedSensor(loc.maps, "noisy", seed=3)
    for p in [[2.0, 2.0, 0.4], [6.0, 5.0, -2.0]]:
        r1, r2 = loc.localize(s1.observe(p)), loc.localize(s2.observe(p))
        assert np.array_equal(r1.pose, r2.pose) and np.array_equal(r1.candidates, r2.candidates)
        assert set(r1.timings_ms) == {"interpolate", "volume", "topk", "refine", "total"}
        assert r1.candidates.shape == (5, 3) and np.all(np.diff(r1.candidate_scores) >= 0)


def test_eval_single_runs_and_is_seeded(tmp_path, plan):
    from semtrack.cli import main
    from semtrack.eval.single import ROWS, evaluate_single

    path = save_floorplan(plan, tmp_path / "plan.json")
    a = evaluate_single([plan], 4, "noisy", seed=2, cache_dir=tmp_path)
    b = evaluate_single([plan], 4, "noisy", seed=2, cache_dir=tmp_path)
    assert a == b and tuple(a) == ROWS
    assert main(["eval", "single", "--poses", "3", "--sensor", "oracle", "--seed", "0", "--set", "localizer.top_k=3",
                 "--cache-dir", str(tmp_path), "--json", str(tmp_path / "r.json"), "--no-progress",
                 "--plans", str(path)]) == 0
    out = json.loads((tmp_path / "r.json").read_text())
    assert out.pop("provenance")["config"]["localizer"]["top_k"] == 3
    assert set(out) == set(ROWS)
    assert set(out["fused"]) == {"recall_0.1m", "recall_0.5m", "recall_1m", "recall_1m_30deg",
                                 "median_err_m", "median_err_deg"}
    assert out["fused+room+refine"]["recall_1m"] == 1.0


def test_coarse_rays_function_matches_sampler():
    obs = _obs(np.linspace(1, 3, 40), np.arange(40) % 3)
    r1 = coarse_rays(obs)
    r2 = CoarseSampler(obs.angles, coarse_angles())(obs.depth, obs.sem_labels)
    assert np.allclose(r1.depth, r2.depth) and np.array_equal(r1.labels, r2.labels)
