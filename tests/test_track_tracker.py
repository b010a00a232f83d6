"""semtrack.track.tracker: every method converges on a simulated walk, missing inputs, seeded (slow)."""

from __future__ import annotations

import numpy as np
import pytest

from builders import rmse_xy
from semtrack.types import Odometry


@pytest.fixture(scope="module")
def walk_setup(tmp_path_factory):
    from semtrack.eval.track import make_walk
    from semtrack.floorplan.generator import generate_house
    from semtrack.localize.localizer import Localizer
    from semtrack.localize.sensor import SimulatedSensor
    from semtrack.sim.odometry import DriftModel

    plan = generate_house(11)
    gt, motion, _, _ = make_walk(plan, 40, seed=11)
    drift = DriftModel(seed=11)
    odo = [None] + [Odometry(drift.corrupt(m, 0.5), drift.step_cov(m, 0.5)) for m in motion]
    sen = SimulatedSensor(plan, "noisy", seed=11)
    obs = [sen.observe(p) for p in gt]
    loc = Localizer(plan, cache_dir=tmp_path_factory.mktemp("cache"))
    return plan, loc, gt, odo, obs


@pytest.mark.slow
@pytest.mark.parametrize("method", ["histogram", "particle", "hybrid"])
def test_tracker_converges_on_a_walk(walk_setup, method):
    from semtrack.track.tracker import Tracker

    plan, loc, gt, odo, obs = walk_setup
    seen = []
    tr = Tracker(plan, loc, {"method": method}, seed=1, hooks=[seen.append])
    for t in range(len(gt)):
        tr.step(odo[t], obs[t])
    err = np.hypot(*(tr.trajectory()[:, :2] - gt[:, :2]).T)
    assert err[-10:].max() < 0.5
    assert len(seen) == len(gt) and seen[-1] is tr.estimates[-1]
    sm = tr.smooth()
    assert sm.shape == (len(gt), 3)
    assert rmse_xy(sm, gt) <= rmse_xy(tr.trajectory(), gt) + 0.02


@pytest.mark.slow
def test_tracker_handles_missing_inputs_and_is_seeded(walk_setup):
    from semtrack.track.tracker import Tracker

    plan, loc, gt, odo, obs = walk_setup
    out = []
    for _ in range(2):
        tr = Tracker(plan, loc, {"method": "particle", "smoothing": True}, seed=3)
        tr.step(odo[1], None)  # odometry before any observation: ignored
        for t in range(1, 20):
            o = None if t == 7 else odo[t]  # a gap in the odometry
            tr.step(o, None if t in (5, 6) else obs[t])  # frames without an image
        out.append(tr.trajectory())
        assert len(tr.smoothed) == 20 and np.all(np.isfinite(tr.trajectory()))
    np.testing.assert_array_equal(out[0], out[1])
