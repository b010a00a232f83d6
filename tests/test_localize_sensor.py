"""localize.sensor: the simulated sensor (exact ray angles, noise statistics, seeding)."""

from __future__ import annotations

import numpy as np
import pytest

from semtrack.errors import ObservationError
from semtrack.localize import ray_angles
from semtrack.localize.sensor import RayPredictor, SensorFrame, SimulatedSensor
from semtrack.semantics import RayClass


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
