"""semtrack.sim.walk: simulated walks, human-like, seeded, inside the free space. The ``house``
fixture is in conftest.py."""

from __future__ import annotations

import numpy as np

from builders import two_room_floorplan
from semtrack.geometry import between
from semtrack.sim.walk import WalkPlanner, simulate_walk


def test_walk_is_seeded_and_shaped(house):
    a = simulate_walk(house, 60, seed=5)
    b = simulate_walk(house, 60, seed=5)
    c = simulate_walk(house, 60, seed=6)
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.pitch_roll, b.pitch_roll)
    assert not np.allclose(a.poses, c.poses)
    assert a.poses.shape == (60, 3) and a.pitch_roll.shape == (60, 2) and a.stamps_s.shape == (60,)
    np.testing.assert_allclose(np.diff(a.stamps_s), 0.5)


def test_walk_is_human_like(house):
    planner = WalkPlanner(house)
    rooms_visited, speeds = set(), []
    for seed in range(4):
        w = simulate_walk(house, 100, seed=seed, planner=planner)
        step = np.linalg.norm(np.diff(w.poses[:, :2], axis=0), axis=1)
        moving = step > 0.45 * 0.8  # frames not in a pause at a goal
        speeds.append(step[moving] / 0.5)
        # Inside the free space, clear of walls.
        ij = planner.grid.xy_to_ij(w.poses[:, :2])
        assert planner.dist_m[ij[:, 0], ij[:, 1]].min() >= 0.15
        # Heading changes like a person's (look-around and turns, no flips between frames).
        dyaw = np.abs(between(w.poses[:-1], w.poses[1:])[:, 2])
        assert np.degrees(dyaw).max() < 100
        assert np.degrees(np.std(dyaw)) > 2  # it does look around
        for p in w.poses[::5, :2]:
            for r, room in enumerate(house.rooms):
                from shapely.geometry import Point, Polygon

                if Polygon(room.polygon).contains(Point(*p)):
                    rooms_visited.add(r)
        assert np.abs(w.pitch_roll).max() < np.deg2rad(15)
    s = np.concatenate(speeds)
    assert s.min() >= 0.7 and s.max() <= 1.55  # 0.8-1.5 m/s (frames straddling a pause are slower)
    assert 0.9 < np.median(s) < 1.5
    assert len(rooms_visited) >= 3


def test_walk_on_a_small_plan():
    w = simulate_walk(two_room_floorplan(), 30, seed=1)
    assert np.all(np.isfinite(w.poses)) and w.length_m > 5
