"""semtrack.pipeline: the run loop's contract with sources, predictors, the tracker and sinks."""

from __future__ import annotations

import numpy as np
import pytest

from semtrack.errors import ReplayError
from semtrack.pipeline import RunContext, Sink, Step, observation_of, run
from semtrack.types import Frame, Observation


class Log:
    """A sink that records what it was told."""

    def __init__(self, fail_at: int | None = None):
        self.events: list[str] = []
        self.steps: list[Step] = []
        self.context: RunContext | None = None
        self.fail_at = fail_at

    def open(self, context: RunContext) -> None:
        self.events.append("open")
        self.context = context

    def write(self, step: Step) -> None:
        if step.index == self.fail_at:
            raise RuntimeError("disk full")
        self.events.append(f"write {step.index}")
        self.steps.append(step)

    def close(self) -> dict[str, object]:
        self.events.append("close")
        return {"log_frames": len(self.steps)}

    def abort(self) -> None:
        self.events.append("abort")


class Sensor:
    """A predictor that counts its calls and returns exact rays."""

    def __init__(self, plan):
        from semtrack.localize.sensor import SimulatedSensor

        self.inner = SimulatedSensor(plan, "oracle")
        self.calls = 0

    def predict(self, frame):
        self.calls += 1
        return self.inner.predict(frame)


@pytest.fixture(scope="module")
def walk(house):
    from semtrack.sim.source import walk_frames

    return walk_frames(house, seed=4, num_frames=12).frames


@pytest.fixture()
def tracker(house):
    from semtrack.localize.localizer import Localizer
    from semtrack.track.tracker import Tracker

    return Tracker(house, Localizer(house), {"method": "particle"}, seed=0)


def test_every_step_reaches_every_sink_in_order_and_the_predictor_fills_missing_rays(house, walk, tracker):
    a, b, sensor = Log(), Log(), Sensor(house)
    assert isinstance(a, Sink)
    result = run(walk, tracker, RunContext(house, name="walk", total=len(walk)), predictor=sensor, sinks=[a, b])
    assert a.events == ["open"] + [f"write {k}" for k in range(12)] + ["close"] == b.events
    assert sensor.calls == 12 and all(s.observation is not None for s in a.steps)
    assert a.context is not None and a.context.grid is tracker.grid and a.context.total == 12
    # the estimate a sink sees is the tracker's, frame for frame
    assert np.array_equal(result.estimates, np.stack([s.estimate.pose for s in a.steps]))
    assert np.array_equal(result.ground_truth, np.stack([f.ground_truth for f in walk]))
    assert result.frames == 12 and result.summary == {"log_frames": 12}
    assert tracker.hooks == []  # the loop unsubscribes when it ends


def test_recorded_rays_are_kept_and_wrong_ray_counts_dropped(house, walk, tracker):
    sensor = Sensor(house)
    frames = [Frame(f.index, f.stamp_ns, f.odometry, None, None, f.ground_truth) for f in walk]
    exact = Sensor(house)
    for f in frames:
        f.observation = observation_of(f, exact)
    short = frames[5].observation
    frames[5].observation = Observation(short.depth[:30], short.sem_probs[:30], short.room_probs)
    log = Log()
    result = run(frames, tracker, RunContext(house), predictor=sensor, sinks=[log])
    assert sensor.calls == 0  # every frame carried rays
    assert result.observations_dropped == {"observation_30_rays_not_40": 1}
    assert log.steps[5].observation is None and log.steps[4].observation is not None


def test_a_failing_sink_aborts_every_opened_sink(house, walk, tracker):
    a, b = Log(), Log(fail_at=3)
    with pytest.raises(RuntimeError, match="disk full"):
        run(walk, tracker, RunContext(house), predictor=Sensor(house), sinks=[a, b])
    assert a.events[-1] == "abort" and b.events[-1] == "abort" and "close" not in a.events
    assert tracker.hooks == []


def test_a_tracker_error_names_the_source_and_the_frame(house, walk, tracker):
    from semtrack.errors import TrackingError

    step = tracker.step

    def failing_step(odometry, observation=None, log_volume=None):
        if len(tracker.estimates) == 2:
            raise TrackingError("odometry delta: not finite")
        return step(odometry, observation, log_volume=log_volume)

    tracker.step = failing_step
    c = Log()
    with pytest.raises(ReplayError, match=r"x\.mcap: the tracker failed at frame 2 \(t = \d+ ns\): odometry delta"):
        run(walk, tracker, RunContext(house, name="x.mcap"), predictor=Sensor(house), sinks=[c])
    assert c.events == ["open", "write 0", "write 1", "abort"]


def test_shared_volumes_give_the_same_track(house, walk):
    """``volumes=`` (eval track shares them between trackers) is the same as the tracker asking,
    to float32 rounding: the tracker alone fuses the volume into its update (``update_energies``),
    a shared volume goes through ``update``."""
    from semtrack.localize.localizer import Localizer
    from semtrack.track.tracker import Tracker

    loc = Localizer(house)
    sensor = Sensor(house)
    frames = [Frame(f.index, f.stamp_ns, f.odometry, None, None, f.ground_truth) for f in walk]
    for f in frames:
        f.observation = observation_of(f, sensor)
    vols = [loc.log_likelihood(f.observation, use_room_mask=False, normalize=False) for f in frames]
    a = run(frames, Tracker(house, loc, {"method": "histogram"}, seed=1), RunContext(house))
    b = run(frames, Tracker(house, loc, {"method": "histogram"}, seed=1), RunContext(house), volumes=vols)
    np.testing.assert_allclose(a.estimates, b.estimates, rtol=0, atol=1e-6)
