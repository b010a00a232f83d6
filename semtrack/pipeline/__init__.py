"""The run loop and only it: a source of frames, a predictor, the tracker, and sinks.

``base.py`` holds the vocabulary (``RunContext``, ``Step``, ``Sink``), ``run.py`` the loop
(``run``), ``sinks.py`` the sinks that write no files (progress bar, trajectory collector).
File sinks live with their formats in ``semtrack.io.sinks``; the commands wire sources, sinks and
trackers together in ``semtrack.runs``.
"""

from .base import RunContext, Sink, Step
from .run import RunResult, observation_of, run
from .sinks import ProgressSink

__all__ = ["ProgressSink", "RunContext", "RunResult", "Sink", "Step", "observation_of", "run"]
