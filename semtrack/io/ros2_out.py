"""ROS 2 output: the tracker's poses as ``geometry_msgs/msg/PoseStamped`` in CDR (mcap-ros2-support).

``Ros2PoseSink`` writes an MCAP with profile ``ros2`` that ROS 2 tools (``ros2 bag play``, Foxglove,
rosbags) and evo read directly::

    semtrack replay walk.mcap -o out.mcap --ros2 out.ros2.mcap
    evo_ape mcap out.ros2.mcap /ground_truth /estimate        # APE of the estimate, no alignment

=================  ===================================  ===============================
topic              type                                 content
=================  ===================================  ===============================
``/estimate``      ``geometry_msgs/msg/PoseStamped``    the tracker's pose (``map``)
``/ground_truth``  ``geometry_msgs/msg/PoseStamped``    the true pose, when frames have it
``/reference``     ``geometry_msgs/msg/PoseStamped``    ROS 2 input: the reference track
=================  ===================================  ===============================

Header stamps and log times are the frames' stamps (nanoseconds); planar poses are at ``z = 0``
with the quaternion of a rotation by yaw about +z. Written atomically on ``close``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..atomic import AtomicOutput
from ..pipeline.base import RunContext, Step

if TYPE_CHECKING:
    from mcap.records import Schema
    from mcap_ros2.writer import Writer

    from .sinks import Track

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
#: The ROS 2 message definition of PoseStamped with its dependencies (``ros2msg`` schema text).
POSE_STAMPED_MSGDEF = """std_msgs/Header header
geometry_msgs/Pose pose
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Pose
Point position
Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1
"""


def pose_stamped(stamp_ns: int, frame_id: str, pose: np.ndarray) -> dict[str, object]:
    """A planar pose (x, y, yaw) as a PoseStamped message dict (mcap-ros2-support's encoder input)."""
    x, y, yaw = (float(v) for v in np.asarray(pose, dtype=np.float64)[:3])
    stamp_ns = int(stamp_ns)
    return {
        "header": {
            "stamp": {"sec": stamp_ns // 1_000_000_000, "nanosec": stamp_ns % 1_000_000_000},
            "frame_id": frame_id,
        },
        "pose": {
            "position": {"x": x, "y": y, "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(0.5 * yaw), "w": math.cos(0.5 * yaw)},
        },
    }


class Ros2PoseSink:
    """Writes ``/estimate``, ``/ground_truth`` and ``/reference`` as PoseStamped CDR (see the
    module docstring) to ``path``.

    :param reference: a reference track (ROS 2 inputs), written interleaved by time.
    """

    def __init__(self, path: str | Path, *, reference: Track | None = None, frame_id: str = "map") -> None:
        self.path = Path(path)
        self.reference = reference
        self.frame_id = frame_id
        self._atomic: AtomicOutput | None = None
        self._w: Writer | None = None
        self._schema: Schema | None = None
        self._seq: dict[str, int] = {}
        self._ref_i = 0

    def open(self, context: RunContext) -> None:
        from mcap_ros2.writer import Writer

        self._atomic = AtomicOutput(self.path)
        self._w = Writer(self._atomic.stream)
        self._schema = self._w.register_msgdef(POSE_STAMPED, POSE_STAMPED_MSGDEF)
        self._seq, self._ref_i = {}, 0

    def _write(self, topic: str, stamp_ns: int, pose: np.ndarray) -> None:
        assert self._w is not None and self._schema is not None
        seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + 1
        self._w.write_message(
            topic,
            self._schema,
            pose_stamped(stamp_ns, self.frame_id, pose),
            log_time=int(stamp_ns),
            publish_time=int(stamp_ns),
            sequence=seq,
        )

    def write(self, step: Step) -> None:
        t = int(step.frame.stamp_ns)
        ref = self.reference
        if ref is not None:
            while self._ref_i < len(ref.stamps_ns) and ref.stamps_ns[self._ref_i] <= t:
                self._write("/reference", int(ref.stamps_ns[self._ref_i]), ref.poses[self._ref_i])
                self._ref_i += 1
        self._write("/estimate", t, np.asarray(step.estimate.pose))
        if step.frame.ground_truth is not None:
            self._write("/ground_truth", t, np.asarray(step.frame.ground_truth))

    def close(self) -> dict[str, object]:
        if self._w is None or self._atomic is None:
            return {}
        try:
            self._w.finish()
        except BaseException:
            self.abort()
            raise
        self._atomic.commit()
        self._w, self._atomic = None, None
        return {"ros2": str(self.path)}

    def abort(self) -> None:
        if self._atomic is not None:
            self._atomic.discard()
        self._w, self._atomic = None, None
