"""Odometry-only tracking (semtrack.track.tracker, ``start_at`` and no observation): walls are hard
constraints, an open room gives dead reckoning, the drift motion model is exact without noise and
does not depend on how a motion is split into frames."""

from __future__ import annotations

import json

import numpy as np
import pytest

from builders import DATA, box_floorplan, two_room_floorplan
from semtrack.geometry import compose
from semtrack.track.motion import DriftMotionConf, drift_states, sample_drift_motion
from semtrack.types import Odometry


def _tracker(plan, tmp_path, conf=None, seed=0):
    from semtrack.localize.localizer import Localizer
    from semtrack.track.tracker import Tracker

    loc = Localizer(plan, cache_dir=tmp_path)
    return Tracker(plan, loc, {"method": "particle", **(conf or {})}, seed=seed)


def _dead_reckoning(start, deltas):
    out = [np.asarray(start, dtype=np.float64)]
    for d in deltas:
        out.append(compose(out[-1], d))
    return np.array(out)


def test_drift_motion_without_noise_is_dead_reckoning():
    zero = DriftMotionConf(0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    rng = np.random.default_rng(0)
    poses = np.array([[1.0, 2.0, 0.3], [-1.0, 0.5, -2.0]])
    states = drift_states(2, zero, rng)
    for d in ([0.4, 0.1, 0.2], [0.0, 0.0, 1.0], [-0.3, 0.0, 0.0]):
        new, states = sample_drift_motion(poses, states, d, zero, rng)
        np.testing.assert_allclose(new, compose(poses, d), atol=1e-12)
        poses = new


def test_drift_motion_spread_does_not_depend_on_the_frame_rate():
    conf = DriftMotionConf(scale_sigma=0.0, rot_scale_sigma=0.0, curvature_sigma=0.0, min_sigma_xy=0, min_sigma_yaw=0)
    rng = np.random.default_rng(1)
    n = 20000
    one, _ = sample_drift_motion(np.zeros((n, 3)), np.tile([1.0, 1.0, 0.0], (n, 1)), [2.0, 0, 0], conf, rng)
    many, st = np.zeros((n, 3)), np.tile([1.0, 1.0, 0.0], (n, 1))
    for _ in range(20):
        many, st = sample_drift_motion(many, st, [0.1, 0, 0], conf, rng)
    # position spread along the motion, and heading spread: the same for 1 x 2 m and 20 x 0.1 m
    assert np.std(many[:, 0]) == pytest.approx(np.std(one[:, 0]), rel=0.1)
    assert np.std(many[:, 2]) == pytest.approx(np.std(one[:, 2]), rel=0.1)


def test_a_particle_cannot_pass_through_a_wall(tmp_path):
    plan = two_room_floorplan()  # 0.1 m wall at x = 6, open door at y 1.0-1.9
    tr = _tracker(plan, tmp_path)
    tr.start_at([5.6, 3.0, 0.0], np.diag([0.01, 0.01, 0.001]))
    tr.step(None)
    for _ in range(6):  # 0.5 m steps: the wall is thinner than a step, every end point is free space
        tr.step(Odometry(np.array([0.5, 0.0, 0.0])))
        assert np.all(tr.pf.poses[:, 0] < 6.0), "a particle went through the wall"
    # through the open door the particles pass
    tr = _tracker(plan, tmp_path)
    tr.start_at([5.4, 1.45, 0.0], np.diag([0.003, 0.003, 0.0005]))
    tr.step(None)
    for _ in range(4):
        tr.step(Odometry(np.array([0.3, 0.0, 0.0])))
    assert np.average(tr.pf.poses[:, 0], weights=tr.pf.weights) > 6.3
    assert tr.estimates[-1].pose[0] > 6.3


def test_odometry_only_in_an_open_room_is_dead_reckoning(tmp_path):
    plan = box_floorplan(20.0, 20.0)
    tr = _tracker(plan, tmp_path, seed=3)
    start = np.array([10.0, 10.0, 0.0])
    tr.start_at(start)
    deltas = [np.array([0.2, 0.0, 0.15 if 10 <= k < 30 else 0.0]) for k in range(60)]
    tr.step(None)
    first = tr.pf.poses.copy()
    for d in deltas:
        tr.step(Odometry(d))
        assert tr.pf.num_particles == 2000 and tr.pf.ess == pytest.approx(2000)  # nothing pruned or resampled
    np.testing.assert_array_equal(first.shape, tr.pf.poses.shape)
    np.testing.assert_allclose(tr.trajectory(), _dead_reckoning(start, deltas), atol=1e-9)
    # the cloud is spread by the odometry's error, about DR: no collapse, no blow-up
    spread = np.std(tr.pf.poses[:, :2], axis=0)
    assert 0.1 < spread.max() < 1.0


def test_walls_pull_a_drifting_track_back_into_a_corridor(tmp_path):
    plan = box_floorplan(30.0, 2.0)
    tr = _tracker(plan, tmp_path, seed=1)
    start = np.array([1.0, 1.0, 0.08])  # the odometry's heading is 0.08 rad off the corridor's
    tr.start_at(start, np.diag([0.01, 0.01, 0.01]))
    deltas = [np.array([0.3, 0.0, 0.0])] * 80
    tr.step(None)
    for d in deltas:
        tr.step(Odometry(d))
    dr = _dead_reckoning(start, deltas)
    est = tr.trajectory()
    assert dr[-1, 1] > 2.5  # dead reckoning leaves the corridor
    assert np.all((est[:, 1] > 0.05) & (est[:, 1] < 1.95))  # the filter stays in it
    assert est[-1, 0] > 20.0 and np.all(np.isfinite(est))


def test_start_at_is_the_first_frame_and_observations_end_odometry_only(tmp_path):
    plan = box_floorplan(6.0, 6.0)
    tr = _tracker(plan, tmp_path)
    tr.start_at([3.0, 3.0, 0.0])
    before = tr.pf.poses.copy()
    tr.step(None)  # the first frame: no motion, no gap diffusion
    np.testing.assert_array_equal(tr.pf.poses, before)
    assert tr.odometry_only
    from semtrack.localize.sensor import SimulatedSensor

    obs = SimulatedSensor(plan, "noisy", seed=0).observe(np.array([3.2, 3.0, 0.0]))
    tr.step(Odometry(np.array([0.2, 0.0, 0.0])), obs)
    assert not tr.odometry_only and tr.pf.drift is None


_NAV2 = DATA / "nav2_turtlebot_depot"
_ILC = DATA / "ilc2020_site1_F1"


@pytest.mark.slow
@pytest.mark.skipif(not (_NAV2 / "nav2_turtlebot.mcap").exists(), reason="no nav2 data")
def test_nav2_odometry_only_replay_is_no_worse_than_dead_reckoning(tmp_path):
    from semtrack.floorplan.importers.rosmap import import_rosmap
    from semtrack.runs import replay

    plan = import_rosmap(_NAV2 / "depot.yaml")
    m = replay(
        _NAV2 / "nav2_turtlebot.mcap",
        tmp_path / "out.mcap",
        plan=plan,
        progress=False,
        conf={"input": {"frame_interval_s": 0.5}},
    )
    ref = m["reference"]
    assert ref["mean_distance_m"] <= ref["dead_reckoning_mean_distance_m"] + 0.05


@pytest.mark.slow
@pytest.mark.skipif(not (_ILC / "geojson_map.json").exists(), reason="no ILC data")
def test_ilc_phone_walks_filter_beats_pdr_alone(tmp_path):
    from semtrack.cli import main

    floor = tmp_path / "floor.json"
    assert (
        main(
            [
                "import",
                "geojson",
                str(_ILC / "geojson_map.json"),
                "--floor-info",
                str(_ILC / "floor_info.json"),
                "-o",
                str(floor),
            ]
        )
        == 0
    )
    for walk in sorted((_ILC / "path_data_files").glob("*.txt")):
        rec, js = tmp_path / f"{walk.stem}.mcap", tmp_path / f"{walk.stem}.json"
        assert main(["import", "ilc", str(walk), "-o", str(rec)]) == 0
        assert (
            main(
                [
                    "replay",
                    str(rec),
                    "--plan",
                    str(floor),
                    "-o",
                    str(tmp_path / "o.mcap"),
                    "--json",
                    str(js),
                    "--no-progress",
                    "--force",
                ]
            )
            == 0
        )
        m = json.loads(js.read_text())
        assert m["waypoint_error_m"]["mean"] < m["pdr_waypoint_error_m"]["mean"], walk.stem
