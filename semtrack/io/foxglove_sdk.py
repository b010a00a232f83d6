"""Foxglove messages through the official SDK (``foxglove-sdk``): builders from numpy data, and
an MCAP writer that stores them under the SDK's own schemas.

The replay output MCAP (``semtrack.io.sinks.McapSink``) and the live view
(``semtrack.io.live.LiveSink``) publish the same messages, built here once per step as
``foxglove.messages`` objects: ``PoseInFrame``, ``PosesInFrame``, ``Grid``, ``SceneUpdate``,
``FrameTransform``, ``CompressedImage``. Each is stored as protobuf (message encoding
``protobuf``) under the schema the SDK defines for it (``Message.get_schema()``: schema name
``foxglove.X``, encoding ``protobuf``, the SDK's ``FileDescriptorSet``), so Foxglove and any
protobuf reader decode it with nothing of semtrack's. semtrack's own messages
(``semtrack.Odometry``, ``semtrack.RayObservation``) have no SDK schema and stay JSON in
recordings (``semtrack.io.foxglove``); recordings keep their JSON Schemas, so every recording
written before stays readable.

Poses are planar ``(x, y, yaw)`` at ``z = 0``; geometry (plan lines, ray fans) comes from the
builders of ``semtrack.io.foxglove``, converted here.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from ..errors import SemtrackError
from . import foxglove as fx
from .mcap_writer import Destination, JsonMcapWriter

if TYPE_CHECKING:
    from foxglove import Schema
    from foxglove.messages import (
        Color,
        CompressedImage,
        FrameTransform,
        Grid,
        LinePrimitive,
        Point3,
        Pose,
        PoseInFrame,
        PosesInFrame,
        SceneEntity,
        SceneUpdate,
        TextPrimitive,
        Timestamp,
    )

    from ..geometry import Grid as SemtrackGrid

#: The message encoding and schema encoding of every SDK message semtrack writes.
SDK_ENCODING = "protobuf"


class SdkMessage(Protocol):
    """What the SDK's message classes have in common."""

    @staticmethod
    def get_schema() -> Schema: ...

    def encode(self) -> bytes: ...


def require_sdk() -> None:
    """Raise one clear error when the Foxglove SDK is missing."""
    import importlib.util

    if importlib.util.find_spec("foxglove") is None or importlib.util.find_spec("foxglove.messages") is None:
        raise SemtrackError("the Foxglove SDK is not installed: pip install 'foxglove-sdk==0.30.3'")


# --------------------------------------------------------------------------- builders


def timestamp(stamp_ns: int) -> Timestamp:
    from foxglove.messages import Timestamp

    stamp_ns = int(stamp_ns)
    return Timestamp(sec=stamp_ns // 1_000_000_000, nsec=stamp_ns % 1_000_000_000)


def pose(p: fx.PoseLike, z: float = 0.0) -> Pose:
    """Planar pose (x, y, yaw) -> ``foxglove.Pose`` at height ``z``."""
    from foxglove.messages import Pose, Quaternion, Vector3

    x, y, yaw = (float(v) for v in p[:3])
    h = 0.5 * yaw
    return Pose(
        position=Vector3(x=x, y=y, z=float(z)), orientation=Quaternion(x=0.0, y=0.0, z=math.sin(h), w=math.cos(h))
    )


def pose_in_frame(stamp_ns: int, frame_id: str, p: fx.PoseLike) -> PoseInFrame:
    from foxglove.messages import PoseInFrame

    return PoseInFrame(timestamp=timestamp(stamp_ns), frame_id=frame_id, pose=pose(p))


def poses_in_frame(stamp_ns: int, frame_id: str, poses: ArrayLike) -> PosesInFrame:
    """(N, 3) planar poses -> ``foxglove.PosesInFrame`` (non-finite poses dropped)."""
    from foxglove.messages import Pose, PosesInFrame, Quaternion, Vector3

    P = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    P = P[np.all(np.isfinite(P), axis=1)]
    qz, qw = np.sin(0.5 * P[:, 2]), np.cos(0.5 * P[:, 2])
    out = [
        Pose(position=Vector3(x=x, y=y, z=0.0), orientation=Quaternion(x=0.0, y=0.0, z=z, w=w))
        for x, y, z, w in zip(P[:, 0].tolist(), P[:, 1].tolist(), qz.tolist(), qw.tolist())
    ]
    return PosesInFrame(timestamp=timestamp(stamp_ns), frame_id=frame_id, poses=out)


def frame_transform(stamp_ns: int, parent: str, child: str, p: fx.PoseLike) -> FrameTransform:
    """Transform placing ``child`` at planar pose ``p`` in ``parent``."""
    from foxglove.messages import FrameTransform, Quaternion, Vector3

    x, y, yaw = (float(v) for v in p[:3])
    return FrameTransform(
        timestamp=timestamp(stamp_ns),
        parent_frame_id=parent,
        child_frame_id=child,
        translation=Vector3(x=x, y=y, z=0.0),
        rotation=Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw)),
    )


def grid(stamp_ns: int, frame_id: str, values: ArrayLike, g: SemtrackGrid, z: float = 0.0) -> Grid:
    """(H, W) cell values on a ``semtrack.geometry.Grid`` -> ``foxglove.Grid`` of float32 cells
    (row 0 = smallest y in both, so no flip)."""
    from foxglove.messages import Grid, PackedElementField, PackedElementFieldNumericType, Vector2

    v = np.ascontiguousarray(np.asarray(values, dtype="<f4"))
    if v.ndim != 2 or tuple(v.shape) != tuple(g.shape):
        raise ValueError(f"grid values of shape {v.shape} do not match the grid's {tuple(g.shape)}")
    h, w = v.shape
    return Grid(
        timestamp=timestamp(stamp_ns),
        frame_id=frame_id,
        pose=pose((g.origin_xy[0], g.origin_xy[1], 0.0), z),
        column_count=int(w),
        cell_size=Vector2(x=float(g.resolution), y=float(g.resolution)),
        row_stride=int(4 * w),
        cell_stride=4,
        fields=[PackedElementField(name="belief", offset=0, type=PackedElementFieldNumericType.Float32)],
        data=v.tobytes(),
    )


def compressed_image(stamp_ns: int, frame_id: str, data: bytes, fmt: str = "jpeg") -> CompressedImage:
    from foxglove.messages import CompressedImage

    return CompressedImage(timestamp=timestamp(stamp_ns), frame_id=frame_id, data=bytes(data), format=fmt)


def _color(c: Mapping[str, float]) -> Color:
    from foxglove.messages import Color

    return Color(r=float(c["r"]), g=float(c["g"]), b=float(c["b"]), a=float(c["a"]))


def _point(p: Mapping[str, float]) -> Point3:
    from foxglove.messages import Point3

    return Point3(x=float(p["x"]), y=float(p["y"]), z=float(p["z"]))


def _pose_of(d: Mapping[str, Mapping[str, float]]) -> Pose:
    from foxglove.messages import Pose, Quaternion, Vector3

    pos, q = d["position"], d["orientation"]
    return Pose(
        position=Vector3(x=float(pos["x"]), y=float(pos["y"]), z=float(pos["z"])),
        orientation=Quaternion(x=float(q["x"]), y=float(q["y"]), z=float(q["z"]), w=float(q["w"])),
    )


def _line(d: Mapping[str, Any]) -> LinePrimitive:
    from foxglove.messages import LinePrimitive, LinePrimitiveLineType

    kinds = (LinePrimitiveLineType.LineStrip, LinePrimitiveLineType.LineLoop, LinePrimitiveLineType.LineList)
    return LinePrimitive(
        type=kinds[int(d["type"])],
        pose=_pose_of(d["pose"]),
        thickness=float(d["thickness"]),
        scale_invariant=bool(d["scale_invariant"]),
        points=[_point(p) for p in d["points"]],
        color=_color(d["color"]),
    )


def _text(d: Mapping[str, Any]) -> TextPrimitive:
    from foxglove.messages import TextPrimitive

    return TextPrimitive(
        pose=_pose_of(d["pose"]),
        billboard=bool(d["billboard"]),
        font_size=float(d["font_size"]),
        scale_invariant=bool(d["scale_invariant"]),
        color=_color(d["color"]),
        text=str(d["text"]),
    )


def scene_entity(d: Mapping[str, object]) -> SceneEntity:
    """A ``foxglove.SceneEntity`` dict of ``semtrack.io.foxglove`` (``floorplan_entity``,
    ``rays_entity``: lines and texts) as the SDK's message."""
    from foxglove.messages import Duration, SceneEntity

    lines, texts = d.get("lines") or [], d.get("texts") or []
    assert isinstance(lines, list) and isinstance(texts, list)
    ts = d["timestamp"]
    assert isinstance(ts, Mapping)
    return SceneEntity(
        timestamp=timestamp(fx.parse_time(dict(ts))),
        frame_id=str(d["frame_id"]),
        id=str(d["id"]),
        lifetime=Duration(sec=0, nsec=0),
        frame_locked=bool(d.get("frame_locked", False)),
        lines=[_line(x) for x in lines],
        texts=[_text(x) for x in texts],
    )


def scene_update(entities: Iterable[Mapping[str, object]]) -> SceneUpdate:
    from foxglove.messages import SceneUpdate

    return SceneUpdate(entities=[scene_entity(e) for e in entities])


# --------------------------------------------------------------------------- MCAP


class SdkMcapWriter(JsonMcapWriter):
    """``JsonMcapWriter`` that also writes SDK messages (``write_message``): protobuf under the
    SDK's schema, registered on first use. Same atomic output and determinism (the bytes depend
    only on the messages)."""

    def __init__(
        self, output: Destination, *, profile: str = "", chunk_size: int = 4 * 2**20, compression: str = "zstd"
    ) -> None:
        super().__init__(output, profile=profile, chunk_size=chunk_size, compression=compression)
        self._sdk_schemas: dict[str, int] = {}
        self._sdk_channels: dict[str, int] = {}

    def write_message(self, topic: str, stamp_ns: int, msg: SdkMessage) -> None:
        cid = self._sdk_channels.get(topic)
        if cid is None:
            if topic in self._channels:
                raise ValueError(f"topic {topic} already carries JSON messages")
            schema = msg.get_schema()
            sid = self._sdk_schemas.get(schema.name)
            if sid is None:
                sid = self._w.register_schema(schema.name, schema.encoding, bytes(schema.data))
                self._sdk_schemas[schema.name] = sid
            cid = self._w.register_channel(topic, SDK_ENCODING, sid)
            self._sdk_channels[topic] = cid
        seq = self._seq[topic]
        self._seq[topic] += 1
        self._w.add_message(cid, int(stamp_ns), msg.encode(), int(stamp_ns), sequence=seq & 0xFFFFFFFF)


def sdk_message_classes() -> dict[str, type]:
    """Schema name -> the SDK's message class, for every SDK schema semtrack writes."""
    from foxglove import messages as m

    classes: Sequence[type] = (
        m.PoseInFrame,
        m.PosesInFrame,
        m.Grid,
        m.SceneUpdate,
        m.FrameTransform,
        m.CompressedImage,
        m.CameraCalibration,
    )
    return {c.get_schema().name: c for c in classes}  # type: ignore[attr-defined]


# --------------------------------------------------------------------------- reading back


class ProtobufDecoder:
    """Decodes protobuf messages by the ``FileDescriptorSet`` of their MCAP schema record (one
    message class per schema, built once). Raises ValueError on a message that does not parse
    under its schema or carries bytes its schema does not define."""

    def __init__(self) -> None:
        self._classes: dict[tuple[str, bytes], type] = {}

    def message_class(self, name: str, data: bytes) -> type:
        key = (name, bytes(data))
        cls = self._classes.get(key)
        if cls is None:
            from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

            fds = descriptor_pb2.FileDescriptorSet.FromString(bytes(data))
            pool = descriptor_pool.DescriptorPool()
            for f in fds.file:
                pool.Add(f)
            cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(name))
            self._classes[key] = cls
        return cls

    def decode(self, name: str, schema_data: bytes, data: bytes) -> object:
        from google.protobuf.message import DecodeError

        cls = self.message_class(name, schema_data)
        msg = cls()
        try:
            msg.ParseFromString(bytes(data))
        except DecodeError as exc:
            raise ValueError(f"does not parse as {name}: {exc}") from None
        from google.protobuf.unknown_fields import UnknownFieldSet

        if len(UnknownFieldSet(msg)):
            raise ValueError(f"carries fields {name} does not define")
        if msg.SerializeToString(deterministic=True) != bytes(data):
            raise ValueError(f"does not round-trip through {name}")
        return msg


def validate_sdk_mcap(path: str | os.PathLike[str]) -> dict[str, int]:
    """Check an MCAP written with SDK messages: every protobuf channel's schema is byte for byte
    the SDK's own definition of that name, and every message decodes under it (and re-encodes to
    the same bytes). Returns messages per topic; raises ValueError naming the first bad one."""
    from mcap.reader import make_reader

    sdk_schemas = {name: bytes(cls.get_schema().data) for name, cls in sdk_message_classes().items()}  # type: ignore[attr-defined]
    decoder = ProtobufDecoder()
    counts: dict[str, int] = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if channel.message_encoding != SDK_ENCODING:
                continue
            if schema is None or schema.name not in sdk_schemas:
                raise ValueError(f"{path}: {channel.topic}: schema {getattr(schema, 'name', None)!r} is not the SDK's")
            if bytes(schema.data) != sdk_schemas[schema.name]:
                raise ValueError(f"{path}: {channel.topic}: schema {schema.name} differs from foxglove-sdk's")
            try:
                decoder.decode(schema.name, schema.data, message.data)
            except ValueError as exc:
                raise ValueError(f"{path}: {channel.topic} message {message.sequence}: {exc}") from None
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts
