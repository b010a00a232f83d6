"""File sinks of the pipeline: the replay output MCAP and TUM trajectories.

Each implements ``semtrack.pipeline.base.Sink`` (``open`` / ``write`` / ``close`` / ``abort``)
and writes atomically: an aborted run leaves no file.

``McapSink`` writes, per frame:

=================  ==========================  ==============================================
topic              schema                      content
=================  ==========================  ==============================================
``/estimate``      ``foxglove.PoseInFrame``    the tracker's pose estimate (map)
``/particles``     ``foxglove.PosesInFrame``   particles, thinned to ``max_particles``
``/belief``        ``foxglove.Grid``           position belief (max over heading), float32,
                                               every ``belief_every`` frames
``/floorplan``     ``foxglove.SceneUpdate``    entity ``floorplan``: walls, windows, doors, room
                                               labels (once, at the first frame)
``/scene``         ``foxglove.SceneUpdate``    entity ``rays``: the observed rays drawn from
                                               the estimate, every frame with an observation
``/tf``            ``foxglove.FrameTransform`` map -> odom (estimate) -> camera / base_link
``/ground_truth``  ``foxglove.PoseInFrame``    copied from the input, when present
``/reference``     ``foxglove.PoseInFrame``    ROS 2: the reference track (e.g. /amcl_pose)
=================  ==========================  ==============================================

Every message is the Foxglove SDK's (``semtrack.io.foxglove_sdk``): protobuf under the schema
``foxglove-sdk`` defines for it (``foxglove.messages.X.get_schema()``), so the file opens in
Foxglove and decodes with the SDK's own definitions.

plus the plan as the ``floorplan.json`` attachment and the metadata records it is given, then
``semtrack.provenance`` (the run's ``RunContext.metadata``). The bytes depend only on the
messages: the same input and seed give the same file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from ..config import NON_NEGATIVE_INT, Range, check_ranges
from ..floorplan.io import floorplan_to_dict
from ..geometry import compose, inverse
from ..pipeline.base import RunContext, Step
from . import foxglove as fx
from . import foxglove_sdk as sdk
from .foxglove_sdk import SdkMcapWriter, SdkMessage
from .recording_format import FLOORPLAN_ATTACHMENT
from .tum import se2_to_tum, write_tum


@dataclass(frozen=True)
class OutputConf:
    """What the replay output MCAP carries.

    :param belief_every: publish ``/belief`` every N frames (0: never).
    :param max_particles: particles published per frame (thinned evenly; 0: none).
    """

    belief_every: int = 5
    max_particles: int = 500

    #: Each setting's range (``config.check_ranges``).
    RANGES: ClassVar[dict[str, Range]] = {"belief_every": NON_NEGATIVE_INT, "max_particles": NON_NEGATIVE_INT}

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass(frozen=True)
class Track:
    """A time-stamped pose track (a reference estimate such as ``/amcl_pose``)."""

    stamps_ns: np.ndarray
    poses: np.ndarray


class McapSink:
    """The replay output MCAP (topics in the module docstring).

    :param path: output file (written atomically on ``close``).
    :param conf: ``OutputConf``.
    :param child_frame: the tracked body's frame in ``/tf`` (``camera``; ``base_link`` for robots).
    :param records: metadata records written before the provenance, name -> key/values.
    :param reference: a track written to ``/reference`` interleaved by time, or None.
    """

    def __init__(
        self,
        path: str | Path,
        conf: OutputConf = OutputConf(),
        *,
        child_frame: str = "camera",
        records: dict[str, dict[str, str]] | None = None,
        reference: Track | None = None,
    ) -> None:
        self.path = Path(path)
        self.conf = conf
        self.child_frame = child_frame
        self.records = dict(records or {})
        self.reference = reference
        self._out: SdkMcapWriter | None = None
        self._context: RunContext | None = None
        self._ref_i = 0

    def open(self, context: RunContext) -> None:
        self._context = context
        self._out = out = SdkMcapWriter(self.path)
        for name, data in self.records.items():
            out.metadata(name, data)
        if context.metadata:
            out.metadata("semtrack.provenance", context.metadata)
        out.attach(
            FLOORPLAN_ATTACHMENT,
            "application/json",
            json.dumps(floorplan_to_dict(context.plan), separators=(",", ":")).encode(),
        )

    def write(self, step: Step) -> None:
        out, ctx = self._out, self._context
        assert out is not None and ctx is not None, "McapSink.write before open"
        t = step.frame.stamp_ns
        ref = self.reference
        if ref is not None:
            while self._ref_i < len(ref.stamps_ns) and ref.stamps_ns[self._ref_i] <= t:
                rt = int(ref.stamps_ns[self._ref_i])
                out.write_message("/reference", rt, sdk.pose_in_frame(rt, "map", ref.poses[self._ref_i]))
                self._ref_i += 1
        for topic, stamp, msg in step_messages(step, ctx, self.conf, self.child_frame):
            out.write_message(topic, stamp, msg)

    def close(self) -> dict[str, object]:
        if self._out is not None:
            self._out.close()
            self._out = None
        return {"output": str(self.path)}

    def abort(self) -> None:
        if self._out is not None:
            self._out.abort()
            self._out = None


def step_messages(
    step: Step,
    ctx: RunContext,
    conf: OutputConf,
    child_frame: str = "camera",
    *,
    images: bool = False,
    floorplan_every: int = 0,
) -> list[tuple[str, int, SdkMessage]]:
    """The Foxglove SDK messages of one step, as (topic, stamp ns, message), in the order written:
    ``/estimate``, ``/particles``, ``/belief``, ``/floorplan`` (first step, and every
    ``floorplan_every`` steps when > 0), ``/scene`` (rays), ``/tf`` (map -> odom -> child),
    ``/ground_truth``, and with ``images`` the frame's JPEG on ``/camera/image``."""
    f, est, t = step.frame, step.estimate, step.frame.stamp_ns
    out: list[tuple[str, int, SdkMessage]] = []
    pose = np.asarray(est.pose, dtype=np.float64)
    out.append(("/estimate", t, sdk.pose_in_frame(t, "map", pose)))
    if est.particles is not None and conf.max_particles > 0:
        P = np.asarray(est.particles)
        if len(P) > conf.max_particles:
            P = P[np.linspace(0, len(P) - 1, conf.max_particles).astype(np.int64)]
        out.append(("/particles", t, sdk.poses_in_frame(t, "map", P)))
    every = conf.belief_every
    if every and step.index % every == 0 and est.belief_xy is not None and ctx.grid is not None:
        out.append(("/belief", t, sdk.grid(t, "map", est.belief_xy, ctx.grid, z=-0.01)))
    if step.index == 0 or (floorplan_every > 0 and step.index % floorplan_every == 0):
        out.append(("/floorplan", t, sdk.scene_update([fx.floorplan_entity(t, ctx.plan)])))
    if step.observation is not None:
        o = step.observation
        out.append(("/scene", t, sdk.scene_update([fx.rays_entity(t, pose, o.depth, o.angles, o.sem_labels)])))
    odom_pose = f.odom_pose if f.odom_pose is not None else pose
    map_odom = compose(pose, inverse(odom_pose))
    out.append(("/tf", t, sdk.frame_transform(t, "map", "odom", map_odom)))
    out.append(("/tf", t, sdk.frame_transform(t, "odom", child_frame, odom_pose)))
    if f.ground_truth is not None:
        out.append(("/ground_truth", t, sdk.pose_in_frame(t, "map", f.ground_truth)))
    if images and f.image is not None:
        out.append(("/camera/image", t, sdk.compressed_image(t, "camera", _jpeg(f.image))))
    return out


def _jpeg(image: np.ndarray) -> bytes:
    """A decoded RGB frame as JPEG bytes (for viewing)."""
    import cv2

    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(np.asarray(image)[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, 85])
    if not ok:
        raise ValueError("cannot encode the frame's image as JPEG")
    return bytes(buf.tobytes())


class TumSink:
    """TUM trajectories ``<prefix>estimate.tum``, plus ``groundtruth.tum`` when every frame has
    ground truth and ``reference.tum`` for a reference track (time: log time in seconds), for evo
    and other tools. Written on ``close``; ``close`` returns ``{"tum": [paths]}``."""

    def __init__(self, prefix: str | Path, reference: Track | None = None) -> None:
        self.prefix = str(prefix)
        self.reference = reference
        self._stamps: list[int] = []
        self._poses: list[np.ndarray] = []
        self._truth: list[np.ndarray | None] = []

    def open(self, context: RunContext) -> None:
        self._stamps, self._poses, self._truth = [], [], []

    def write(self, step: Step) -> None:
        self._stamps.append(step.frame.stamp_ns)
        self._poses.append(np.asarray(step.estimate.pose, dtype=np.float64))
        self._truth.append(step.frame.ground_truth)

    def close(self) -> dict[str, object]:
        stamps = np.array(self._stamps, dtype=np.int64) * 1e-9
        written = [str(write_tum(self.prefix + "estimate.tum", se2_to_tum(stamps, np.array(self._poses))))]
        if self._truth and all(g is not None for g in self._truth):
            written.append(str(write_tum(self.prefix + "groundtruth.tum", se2_to_tum(stamps, np.array(self._truth)))))
        ref = self.reference
        if ref is not None and len(ref.poses):
            written.append(
                str(write_tum(self.prefix + "reference.tum", se2_to_tum(np.asarray(ref.stamps_ns) * 1e-9, ref.poses)))
            )
        return {"tum": written}

    def abort(self) -> None:
        self._stamps, self._poses, self._truth = [], [], []
