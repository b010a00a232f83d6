"""The run loop: frames from a source, observations from a predictor, the tracker, and sinks.

One loop serves ``record``-then-``replay``, ``replay``, ``eval track`` and ``demo``::

    from semtrack.pipeline import RunContext, run
    result = run(frames, tracker, RunContext(plan, name="walk.mcap"), predictor=sensor,
                 sinks=[McapSink("out.mcap"), ProgressSink()])
    result.estimates            # (T, 3) the tracker's poses

* A **source** is any iterable of ``semtrack.types.Frame`` (a recording's frames, a ROS 2 bag's,
  a simulated walk's, a camera recording with images).
* A **predictor** (``RayPredictor``: the simulated sensor, the learned networks) turns a frame
  without recorded rays into an ``Observation``; a frame that carries rays keeps them.
* The ``Tracker`` steps once a frame; each ``Estimate`` reaches the sinks through the tracker's
  hooks, together with the frame and observation it came from (a ``Step``).
* A **sink** (``Sink``) is opened before the first frame, gets every step, and is closed at the
  end (its summary merged into ``RunResult.summary``) or aborted when the run fails, so a file
  sink never leaves a half-written output.
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ReplayError, SemtrackError
from ..types import Estimate, Frame, Observation
from .base import RunContext, Sink, Step

if TYPE_CHECKING:
    from ..localize.sensor import RayPredictor
    from ..track.tracker import Tracker

logger = logging.getLogger(__name__)


@dataclass
class RunResult:
    """What a run produced: the estimates, the ground truth when every frame had one, counts,
    timing, and the sinks' summaries (merged)."""

    estimates: np.ndarray
    ground_truth: np.ndarray | None
    frames: int
    seconds: float
    observations_dropped: dict[str, int]
    summary: dict[str, object]

    @property
    def fps(self) -> float | None:
        return round(self.frames / self.seconds, 2) if self.seconds > 0 else None


def observation_of(frame: Frame, predictor: RayPredictor | None) -> Observation | None:
    """The frame's observation: the rays it carries, else the predictor's (from the frame's
    image, or from its ground-truth pose for the simulated sensor), else None."""
    if frame.observation is not None or predictor is None:
        return frame.observation
    from ..localize.sensor import SensorFrame

    return predictor.predict(SensorFrame(image=frame.image, pose=frame.ground_truth))


def run(
    source: Iterable[Frame],
    tracker: Tracker,
    context: RunContext,
    *,
    predictor: RayPredictor | None = None,
    sinks: Sequence[Sink] = (),
    volumes: Sequence[np.ndarray | None] | None = None,
) -> RunResult:
    """Run ``tracker`` over ``source``; every sink sees every step. See the module docstring.

    :param volumes: precomputed log-likelihood volumes, one per frame (None: the tracker asks its
        localizer), so that several trackers over the same frames share them (``eval track``).
    :raises ReplayError: the tracker failed on a frame (the message names the frame); every sink
        is aborted first.
    """
    context = RunContext(context.plan, context.name, context.total, dict(context.metadata), tracker.grid)
    expected_rays = int(tracker.localizer.conf.num_rays)
    dropped: Counter[str] = Counter()
    estimates: list[np.ndarray] = []
    truths: list[np.ndarray | None] = []
    current: list[tuple[int, Frame, Observation | None]] = []

    def to_sinks(est: Estimate) -> None:
        k, frame, obs = current[-1]
        step = Step(k, frame, obs, est)
        for sink in sinks:
            sink.write(step)

    opened: list[Sink] = []
    tracker.hooks.append(to_sinks)
    t0 = time.perf_counter()
    try:
        for sink in sinks:
            sink.open(context)
            opened.append(sink)
        for k, frame in enumerate(source):
            obs = observation_of(frame, predictor)
            if obs is not None and obs.num_rays != expected_rays:
                dropped[f"observation_{obs.num_rays}_rays_not_{expected_rays}"] += 1
                obs = None  # the frame still moves the belief; its rays cannot be scored
            current.append((k, frame, obs))
            try:
                est = tracker.step(frame.odometry, obs, log_volume=None if volumes is None else volumes[k])
            except SemtrackError as exc:
                raise ReplayError(
                    f"{context.name}: the tracker failed at frame {k} (t = {frame.stamp_ns} ns): {exc}"
                ) from exc
            current.pop()
            estimates.append(np.asarray(est.pose, dtype=np.float64))
            truths.append(frame.ground_truth)
        summary: dict[str, object] = {}
        for sink in sinks:
            summary.update(sink.close() or {})
    except BaseException:
        for sink in opened:
            sink.abort()
        raise
    finally:
        tracker.hooks.remove(to_sinks)
    seconds = time.perf_counter() - t0
    est_arr = np.array(estimates, dtype=np.float64).reshape(-1, 3)
    gt = None
    if truths and all(t is not None for t in truths):
        gt = np.array(truths, dtype=np.float64).reshape(-1, 3)
    logger.debug("run %s: %d frames in %.2f s", context.name, len(estimates), seconds)
    return RunResult(est_arr, gt, len(estimates), seconds, dict(dropped), summary)
