"""Simulated walks as a pipeline source: frames with ground truth and drifting odometry.

Observations are not made here: the pipeline's predictor (``SimulatedSensor`` for simulated
rays, a renderer and a network for images) turns each frame's ground-truth pose into one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..floorplan.model import Floorplan
from ..maps import PlanMaps
from ..types import Frame, Odometry
from .odometry import DriftConf, DriftModel
from .walk import WalkConf, simulate_walk

#: Log time of a simulated walk's first frame (1 s: some tools treat 0 as "no stamp").
FIRST_STAMP_NS = 1_000_000_000


@dataclass(frozen=True)
class SimulatedWalk:
    """A simulated walk as the pipeline sees it, and what a renderer needs besides.

    :param frames: one ``Frame`` per step: stamp, odometry (None first), ground-truth pose.
    :param pitch_roll: (T, 2) camera pitch and roll, radians (the walk's gait and jitter).
    """

    frames: list[Frame]
    pitch_roll: np.ndarray


def walk_frames(
    plan: Floorplan | PlanMaps,
    seed: int = 0,
    num_frames: int = 200,
    walk: WalkConf | dict[str, object] | None = None,
    drift: DriftConf | dict[str, object] | None = None,
    fps: float | None = None,
) -> SimulatedWalk:
    """A human-like walk of ``num_frames`` (``simulate_walk``) with the drift model's odometry
    (``DriftModel``, same seed), as frames stamped from ``FIRST_STAMP_NS``: at the walk's own
    times, or every ``1 / fps`` seconds when ``fps`` is given. Frame 0 has no odometry."""
    w = simulate_walk(plan, num_frames, seed, walk)
    odometry: list[Odometry | None] = [None, *DriftModel(drift, seed=seed).odometry(w.poses, w.stamps_s)]
    stamps = np.asarray(w.stamps_s, dtype=np.float64)
    stamps_ns = np.rint((stamps - stamps[0]) * 1e9).astype(np.int64) + FIRST_STAMP_NS
    if fps:
        stamps_ns = FIRST_STAMP_NS + np.arange(len(w.poses), dtype=np.int64) * int(round(1e9 / fps))
    poses = np.asarray(w.poses, dtype=np.float64)
    frames = [Frame(k, int(stamps_ns[k]), odometry[k], ground_truth=poses[k]) for k in range(len(poses))]
    return SimulatedWalk(frames, np.asarray(w.pitch_roll, dtype=np.float64))
