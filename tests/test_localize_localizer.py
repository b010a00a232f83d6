"""localize.localizer: the log-likelihood volume, the room mask, pose recovery (heading and ray
conventions, refinement), ``score_poses``, observation errors, the strict config, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from semtrack.config import from_dict
from semtrack.errors import ConfigError, ObservationError
from semtrack.geometry import angle_diff
from semtrack.localize import Observation
from semtrack.localize.localizer import LocalizerConf
from semtrack.localize.sensor import SimulatedSensor
from semtrack.semantics import ROOM_INDEX, ROOM_TYPES


@pytest.fixture(scope="module")
def oracle(plan, loc):
    return SimulatedSensor(loc.maps, "oracle", seed=0)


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


def test_candidates_share_a_cell_only_at_headings_further_apart_than_min_sep_deg(loc, oracle):
    """The candidates are peaks in cells x headings: at 180 deg each cell comes once, at its best
    heading (the paper's suppression); at the default 10 deg a cell may come back at a heading
    more than one bin away, and the top-K differs from the 2-D one on some views."""
    differs = 0
    for pose in ([2.0, 2.5, 0.3], [6.5, 1.5, 2.0], [4.2, 3.1, -1.2], [1.1, 1.2, 2.8]):
        obs = oracle.observe(pose)
        per_cell = loc.localize(obs, refine=False, min_sep_deg=180.0)
        cells = {tuple(np.round(c[:2], 6)) for c in per_cell.coarse_candidates}
        assert len(cells) == per_cell.coarse_candidates.shape[0]
        res = loc.localize(obs, refine=False)
        key = [
            (tuple(np.round(c[:2], 6)), round(float(np.rad2deg(c[2]) / loc.conf.heading_step_deg)))
            for c in res.coarse_candidates
        ]
        for a, (ca, ka) in enumerate(key):
            for cb, kb in key[a + 1 :]:
                if ca == cb:
                    assert min((ka - kb) % loc.num_headings, (kb - ka) % loc.num_headings) > 1
        differs += len({c for c, _ in key}) < len(key)
    assert differs >= 1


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
    poses = [
        [3.62, 1.14, -2.2],
        [6.33, 1.92, 2.9],
        [7.1, 4.6, -0.7],
        [2.55, 2.48, -1.3],
        [1.2, 1.3, -0.9],
        [4.1, 3.3, 2.2],
        [6.8, 2.6, -1.7],
        [5.9, 4.3, 1.4],
    ]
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


def test_converging_the_contenders_reaches_the_exact_pose(loc, oracle):
    """converge_candidates: from 1-2 cm and 1 deg off, oracle rays are matched to a millimetre;
    no score ever rises. The localizer runs it on its contenders: off, its poses stay at the
    stages' last step."""
    from semtrack.localize.extract import converge_candidates, ray_scores

    rng = np.random.default_rng(11)
    truth = np.array([[3.62, 1.14, -2.2], [5.9, 4.3, 1.4], [2.55, 2.48, -1.3]])
    obs = [oracle.observe(p) for p in truth]
    for p, o in zip(truth, obs):
        start = p + np.r_[rng.uniform(-0.02, 0.02, 2), np.deg2rad(1.0)]
        hits = loc.caster.cast(start[None, :2], start[2] + o.angles[None])
        s0 = ray_scores(o.depth, o.sem_labels, hits.depth, hits.cls, loc.conf.alpha)
        args = (o.angles, o.depth, o.sem_labels, loc.conf.alpha, 0.0125, np.deg2rad(0.625), 0.0015)
        pose, score = converge_candidates(loc.caster, start[None], s0, *args)
        assert score[0] <= s0[0] and score[0] < 2e-3
        assert np.hypot(*(pose[0, :2] - p[:2])) < 0.004 and abs(np.rad2deg(angle_diff(pose[0, 2], p[2]))) < 0.15
    fine = [loc.localize(o).pose for o in obs]
    staged = [loc.localize(o, refine_converge_m=0.0).pose for o in obs]
    err = lambda est: [np.hypot(*(e[:2] - p[:2])) for e, p in zip(est, truth)]  # noqa: E731
    assert max(err(fine)) < 0.005 and np.mean(err(fine)) < np.mean(err(staged))
    for bad in ({"refine_converge_m": -0.1}, {"refine_contend": [2.0]}, {"refine_contend": [1.0, -1.0]}):
        with pytest.raises(ConfigError, match="refine_con"):
            from_dict(LocalizerConf, bad)


def test_converging_follows_a_valley_that_couples_heading_and_position():
    """In a doorway (R2V development plan, camera 0.6 m from a jamb), the score's valley runs
    obliquely in (x, y, heading): from 5 cm and 4 deg off, moves in heading alone or position
    alone all score worse (the pattern search with those ten moves stopped at 4.4 cm and
    3.8 deg); with the heading steps combined with the position steps it reaches the pose."""
    from builders import R2V_DIR
    from semtrack.floorplan.importers.r2v import import_r2v
    from semtrack.localize.extract import converge_candidates, ray_scores
    from semtrack.localize.localizer import Localizer

    plan = import_r2v(R2V_DIR / "00" / "e7" / "1cffc986a2d2b2e4162aa052f6d7" / "0002.txt")
    loc = Localizer(plan)
    truth, start = np.array([3.4655, 2.3458, 2.0730]), np.array([3.412, 2.34, 1.995])
    o = SimulatedSensor(loc.maps, "oracle", seed=0).observe(truth)
    hits = loc.caster.cast(start[None, :2], start[2] + o.angles[None])
    s0 = ray_scores(o.depth, o.sem_labels, hits.depth, hits.cls, loc.conf.alpha)
    args = (o.angles, o.depth, o.sem_labels, loc.conf.alpha, 0.0125, np.deg2rad(0.625), 0.0004)
    pose, score = converge_candidates(loc.caster, start[None], s0, *args)
    assert score[0] < 1e-3 < 0.02 < s0[0]
    assert np.hypot(*(pose[0, :2] - truth[:2])) < 0.002 and abs(np.rad2deg(angle_diff(pose[0, 2], truth[2]))) < 0.2


def test_refine_reports_which_candidates_went_through_every_stage(loc, oracle):
    """refine_candidates with keep: the candidates dropped after the first stage keep the pose
    and score that stage gave them, and only the kept ones are marked complete."""
    from semtrack.localize.extract import default_stages, refine_candidates

    truth = np.array([3.3, 4.1, 0.6])
    o = oracle.observe(truth)
    start = truth + np.array([[0.04, -0.03, 0.05], [1.5, 0.5, 2.0], [-1.0, 1.2, -1.0], [0.5, -1.5, 3.0]])
    stages = default_stages(5.0, 5.0, (0.1, 0.05, 0.025), (2.5, 1.25))
    args = (loc.caster, start, o.angles, o.depth, o.sem_labels)
    full = refine_candidates(*args, stages[:1], loc.conf.alpha)  # the first stage alone
    out = refine_candidates(*args, stages, loc.conf.alpha, keep=(4, 2, 2))
    assert out.complete.sum() == 2 and out.complete[0]  # the candidate near the truth is kept
    dropped = ~out.complete
    assert np.array_equal(out.poses[dropped], full.poses[dropped])
    assert np.array_equal(out.scores[dropped], full.scores[dropped])
    assert out.scores[0] < full.scores[0]  # the kept one went on improving


def test_dropped_candidates_contend_when_the_rays_match_closely():
    """In a doorway of an R2V development plan the truth's cell ranks low among look-alike
    doorways: its candidate is dropped after the first stage (a near-twin 2.2 m away wins the
    later stages, at 0.003). With refine_converge_all_below it contends anyway, and the search
    brings it to the camera; without (0: only completely refined candidates contend) the twin
    stays the estimate."""
    from builders import R2V_DIR
    from semtrack.floorplan.importers.r2v import import_r2v
    from semtrack.localize.localizer import Localizer

    plan = import_r2v(R2V_DIR / "01" / "59" / "c89f708979861221229d05df4a4c" / "0002.txt")
    loc = Localizer(plan)
    truth = np.array([5.6727, 2.1343, -1.5899])
    o = SimulatedSensor(loc.maps, "oracle", seed=0).observe(truth)
    assert loc.conf.refine_converge_all_below > 0.01
    est = loc.localize(o).pose
    assert np.hypot(*(est[:2] - truth[:2])) < 0.01 and abs(np.rad2deg(angle_diff(est[2], truth[2]))) < 0.5
    twin = loc.localize(o, refine_converge_all_below=0.0).pose
    assert np.hypot(*(twin[:2] - truth[:2])) > 1.0


def test_heading_sweep_finds_the_cameras_heading_at_its_position(loc, oracle):
    """sweep_headings: at the camera's position with its heading turned 180 deg (the coarse
    volume's mistake in doorways), the best heading bin at least 30 deg away is the camera's
    own (within half a bin), and its score is the best of all bins; no heading within 30 deg of
    the start is returned."""
    from semtrack.localize.extract import ray_scores, sweep_headings

    truth = np.array([[3.62, 1.14, -2.2], [5.9, 4.3, 1.4], [2.55, 2.48, -1.3]])
    for p in truth:
        o = oracle.observe(p)
        start = p + np.array([0.0, 0.0, np.pi])
        out, score = sweep_headings(
            loc.caster, start[None], o.angles, o.depth, o.sem_labels, loc.conf.alpha, 36, np.deg2rad(30)
        )
        assert abs(np.rad2deg(angle_diff(out[0, 2], p[2]))) <= 5.0 + 1e-9
        assert abs(np.rad2deg(angle_diff(out[0, 2], start[2]))) >= 30.0
        yaws = start[2] + np.arange(36) * np.deg2rad(10)
        hits = loc.caster.cast(np.repeat(p[None, :2], 36, axis=0), yaws[:, None] + o.angles[None])
        assert score[0] == pytest.approx(ray_scores(o.depth, o.sem_labels, hits.depth, hits.cls, loc.conf.alpha).min())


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
    for bad, message in (({"min_sep_deg": -10.0}, "must be >= 0"), ({"min_sep_m": float("nan")}, "must be a finite")):
        with pytest.raises(ConfigError, match=f"{next(iter(bad))}: {message}"):
            from_dict(LocalizerConf, bad)
    conf = from_dict(LocalizerConf, {"refine_xy_steps_m": [0.05], "semantic_score": "mismatch"})
    assert conf.refine_xy_steps_m == (0.05,) and conf.alpha == conf.w_depth


def test_localize_is_deterministic(plan, loc):
    s1 = SimulatedSensor(loc.maps, "noisy", seed=3)
    s2 = SimulatedSensor(loc.maps, "noisy", seed=3)
    for p in [[2.0, 2.0, 0.4], [6.0, 5.0, -2.0]]:
        r1, r2 = loc.localize(s1.observe(p)), loc.localize(s2.observe(p))
        assert np.array_equal(r1.pose, r2.pose) and np.array_equal(r1.candidates, r2.candidates)
        assert set(r1.timings_ms) == {"interpolate", "volume", "topk", "refine", "total"}
        k = loc.conf.top_k + loc.conf.refine_heading_sweep  # the swept headings of the best cells
        assert r1.candidates.shape == (k, 3) and np.all(np.diff(r1.candidate_scores) >= 0)
        assert np.array_equal(r1.coarse_candidates[loc.conf.top_k :, :2], r1.coarse_candidates[:2, :2])


def _gap_floorplan():
    """Two rooms whose polygons stop at the faces of a 0.2 m wall, a 0.9 m door in it, and a
    storage strip of type ``other`` (as ``tests/test_maps.py::gap_floorplan``)."""
    from semtrack.floorplan.model import Floorplan, Opening, Room, Wall

    walls = (
        Wall((0, 0), (6, 0), 0.2),
        Wall((6, 0), (6, 4), 0.2),
        Wall((6, 4), (0, 4), 0.2),
        Wall((0, 4), (0, 0), 0.2),
        Wall((3, 0), (3, 3), 0.2),
        Wall((0, 3), (6, 3), 0.2),
    )
    rooms = (
        Room(((0.1, 0.1), (2.9, 0.1), (2.9, 2.9), (0.1, 2.9)), "living_room"),
        Room(((3.1, 0.1), (5.9, 0.1), (5.9, 2.9), (3.1, 2.9)), "bedroom"),
        Room(((0.1, 3.1), (5.9, 3.1), (5.9, 3.9), (0.1, 3.9)), "other"),
    )
    door = (Opening("door", 4, (3, 1.0), (3, 1.9), True),)
    return Floorplan(walls, door, rooms, outline=((0, 0), (6, 0), (6, 4), (0, 4)), name="gap")


def test_room_mask_keeps_the_true_cell_of_a_camera_in_a_doorway():
    """A camera in a doorway (in no room: type ``other``; or just inside a room, its nearest cell
    in the wall's gap) is masked to its room type, and its true cell stays in the volume."""
    from semtrack.eval.single import sample_stratum
    from semtrack.localize.localizer import Localizer

    loc = Localizer(_gap_floorplan(), cache_dir=False)
    oracle = SimulatedSensor(loc.maps, "oracle", seed=0)
    masked = set()
    for gt in sample_stratum(loc.plan, "doorway", 40, np.random.default_rng(3)):
        res = loc.localize(oracle.observe(gt), refine=False)
        assert res.room is not None  # the oracle's room head is confident
        masked.add(ROOM_TYPES[res.room])
        i, j = loc.grid.xy_to_ij(gt[:2])
        assert np.isfinite(res.log_volume[:, i, j]).all()
    assert "other" in masked and masked & {"living_room", "bedroom"}
