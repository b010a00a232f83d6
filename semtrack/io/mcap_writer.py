"""Writing MCAP files: JSON messages under Foxglove/semtrack JSON Schemas, and semtrack recordings.

``JsonMcapWriter`` writes any JSON message with its schema (registered on first use);
``RecordingWriter`` writes the frames of a semtrack recording (layout in
``semtrack.io.recording_format``). The writer flushes a chunk every ``frames_per_chunk`` frames,
so a recorder that crashes loses at most that many frames; the attachment and a metadata record
come first, right after the header. A path is written through a temporary file and a rename.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import IO, BinaryIO, Literal, TypeVar

import numpy as np

from ..atomic import AtomicOutput
from ..errors import ReplayError
from ..floorplan.io import floorplan_to_dict
from ..floorplan.model import Floorplan
from ..geometry import compose, inverse
from ..types import DEFAULT_FOV_DEG, Observation, Odometry
from . import foxglove as fx
from .recording_format import (
    DEFAULT_TOPICS,
    FLOORPLAN_ATTACHMENT,
    FLOORPLAN_TOPIC,
    RECORDING_FORMAT,
    RECORDING_VERSION,
    ROLE_SCHEMAS,
)

#: Where a writer writes: a path (written atomically) or an open binary stream.
Destination = str | os.PathLike[str] | BinaryIO


def _library_id() -> str:
    try:
        from importlib.metadata import version

        return f"semtrack {version('semtrack')}; mcap-python {version('mcap')}"
    except Exception:  # pragma: no cover - metadata missing in odd installs
        return "semtrack"


_W = TypeVar("_W", bound="_CloseOrAbort")


class _CloseOrAbort:
    """``with`` support for writers: ``close()`` on success, ``abort()`` on an exception."""

    def close(self) -> Path | None:
        raise NotImplementedError

    def abort(self) -> None:
        raise NotImplementedError

    def __enter__(self: _W) -> _W:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> Literal[False]:
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False


class JsonMcapWriter(_CloseOrAbort):
    """An MCAP writer of JSON messages with Foxglove/semtrack JSON Schemas, to a path (atomic) or a
    binary stream. Channels are registered on first use or up front with ``channel``."""

    def __init__(
        self, output: Destination, *, profile: str = "", chunk_size: int = 4 * 2**20, compression: str = "zstd"
    ) -> None:
        from mcap.writer import CompressionType, Writer

        self._atomic: AtomicOutput | None = None
        stream: IO[bytes]
        if isinstance(output, (str, os.PathLike)):
            self._atomic = AtomicOutput(output)
            stream = self._atomic.stream
        else:
            stream = output
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
        self._w = Writer(stream, chunk_size=chunk_size, compression=comp)
        self._w.start(profile=profile, library=_library_id())
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq: Counter = Counter()
        self.closed = False

    def channel(self, topic: str, schema: str) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            sid = self._schemas.get(schema)
            if sid is None:
                sid = self._w.register_schema(schema, fx.SCHEMA_ENCODING, fx.schema_bytes(schema))
                self._schemas[schema] = sid
            cid = self._w.register_channel(topic, fx.MESSAGE_ENCODING, sid)
            self._channels[topic] = cid
        return cid

    def write(self, topic: str, schema: str, stamp_ns: int, msg: dict, sequence: int | None = None) -> None:
        cid = self.channel(topic, schema)
        seq = self._seq[topic] if sequence is None else sequence
        self._seq[topic] += 1
        self._w.add_message(cid, int(stamp_ns), fx.encode(msg), int(stamp_ns), sequence=int(seq) & 0xFFFFFFFF)

    def write_raw(self, topic: str, schema: str, stamp_ns: int, data: bytes) -> None:
        """Write already-encoded JSON bytes (see ``foxglove.encode_poses_in_frame``)."""
        cid = self.channel(topic, schema)
        seq = self._seq[topic]
        self._seq[topic] += 1
        self._w.add_message(cid, int(stamp_ns), data, int(stamp_ns), sequence=seq & 0xFFFFFFFF)

    def attach(self, name: str, media_type: str, data: bytes, log_time: int = 0) -> None:
        self._w.add_attachment(create_time=0, log_time=int(log_time), name=name, media_type=media_type, data=data)

    def metadata(self, name: str, data: Mapping[str, object]) -> None:
        self._w.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def flush_chunk(self) -> None:
        self._w.flush()

    def close(self) -> Path | None:
        """Finish the file (summary, footer) and, for a path, rename it into place."""
        if self.closed:
            return None
        self.closed = True
        try:
            self._w.finish()
        except BaseException:
            self.abort()
            raise
        return self._atomic.commit() if self._atomic else None

    def abort(self) -> None:
        """Drop everything written so far (a path target is left as it was)."""
        self.closed = True
        if self._atomic:
            self._atomic.discard()


class RecordingWriter(_CloseOrAbort):
    """Writes a semtrack recording (layout in ``semtrack.io.recording_format``).

    >>> with RecordingWriter("logs/walk.mcap", plan) as rec:          # doctest: +SKIP
    ...     rec.write_frame(stamp_ns, odometry=odo, observation=obs, ground_truth=pose)

    :param output: a path (written atomically) or a binary stream.
    :param plan: the Floorplan, stored as the ``floorplan.json`` attachment (or None).
    :param frames_per_chunk: frames per MCAP chunk; a truncated file loses at most one chunk.
    :param metadata: extra key/values for the ``semtrack`` metadata record (provenance).
    :param topics: role -> topic overrides of ``DEFAULT_TOPICS``.
    """

    def __init__(
        self,
        output: Destination,
        plan: Floorplan | None = None,
        *,
        frames_per_chunk: int = 10,
        compression: str = "zstd",
        metadata: Mapping[str, object] | None = None,
        topics: Mapping[str, str] | None = None,
        jpeg_quality: int = 90,
    ):
        self.topics = {**DEFAULT_TOPICS, **(topics or {})}
        self.frames_per_chunk = max(1, int(frames_per_chunk))
        self.jpeg_quality = int(jpeg_quality)
        self._out = JsonMcapWriter(output, profile="", chunk_size=64 * 2**20, compression=compression)
        try:
            self._write_head(plan, metadata)
            self._plan = plan
        except BaseException:
            self._out.abort()
            raise
        self.num_frames = 0
        self._prev_stamp: int | None = None
        self._odom_pose = np.zeros(3)

    def _write_head(self, plan: Floorplan | None, metadata: Mapping[str, object] | None) -> None:
        """Every channel (so the first chunk carries every channel definition), the ``semtrack``
        metadata record and the plan attachment."""
        for role in ("odometry", "rays", "ground_truth", "tf", "image", "calibration"):
            self._out.channel(self.topics[role], ROLE_SCHEMAS[role])
        self._out.channel(FLOORPLAN_TOPIC, "foxglove.SceneUpdate")
        meta = {"format": RECORDING_FORMAT, "version": RECORDING_VERSION}
        meta.update({str(k): str(v) for k, v in (metadata or {}).items()})
        self._out.metadata("semtrack", meta)
        if plan is not None:
            blob = json.dumps(floorplan_to_dict(plan), separators=(",", ":")).encode()
            self._out.attach(FLOORPLAN_ATTACHMENT, "application/json", blob)

    def write_frame(
        self,
        stamp_ns: int,
        *,
        odometry: Odometry | None = None,
        observation: Observation | None = None,
        image: np.ndarray | bytes | None = None,
        image_format: str = "jpeg",
        ground_truth: np.ndarray | None = None,
        fov_deg: float | None = None,
    ) -> None:
        """Write one frame.

        :param stamp_ns: frame time, integer nanoseconds (>= 0).
        :param odometry: ``Odometry`` since the previous frame (None for the first frame = no motion).
            Non-finite values are written as ``null`` (the reader rejects that frame).
        :param observation: ``Observation`` of the frame's rays, or None.
        :param image: HxWx3 uint8 RGB array (encoded as JPEG) or already-encoded bytes, or None.
        :param ground_truth: true (x, y, yaw) in the map frame, or None.
        """
        t = int(stamp_ns)
        k = self.num_frames
        self._write_odometry(t, k, odometry)
        if observation is not None:
            self._out.write(self.topics["rays"], ROLE_SCHEMAS["rays"], t, fx.ray_observation_msg(t, observation), k)
        if image is not None:
            self._write_image(t, k, image, image_format, fov_deg, observation)
        map_odom = self._write_ground_truth(t, k, ground_truth)
        self._write_transforms(t, map_odom, optical=image is not None)
        if k == 0 and self._plan is not None:
            self._out.write(
                FLOORPLAN_TOPIC, "foxglove.SceneUpdate", t, fx.scene_update([fx.floorplan_entity(t, self._plan)])
            )
        self._prev_stamp = t
        self.num_frames += 1
        if self.num_frames % self.frames_per_chunk == 0:
            self._out.flush_chunk()

    def _write_odometry(self, t: int, k: int, odometry: Odometry | None) -> None:
        """The increment, its covariance and the integrated pose (non-finite increments are written
        as they are and not integrated)."""
        if odometry is not None:
            delta = np.asarray(odometry.delta, dtype=np.float64)
            cov = odometry.cov
        else:
            delta, cov = np.zeros(3), None
        if np.all(np.isfinite(delta)):
            self._odom_pose = compose(self._odom_pose, delta)
        self._out.write(
            self.topics["odometry"],
            ROLE_SCHEMAS["odometry"],
            t,
            fx.odometry_msg(t, delta, cov, self._odom_pose, self._prev_stamp),
            k,
        )

    def _write_image(
        self,
        t: int,
        k: int,
        image: np.ndarray | bytes,
        image_format: str,
        fov_deg: float | None,
        observation: Observation | None,
    ) -> None:
        """The compressed image and, when its size is known, a pinhole calibration."""
        data, (h, w) = self._encode_image(image, image_format)
        self._out.write(
            self.topics["image"],
            ROLE_SCHEMAS["image"],
            t,
            fx.compressed_image(t, "camera_optical", data, image_format),
            k,
        )
        if w and h:
            fov = (
                fov_deg
                if fov_deg is not None
                else (observation.fov_deg if observation is not None else DEFAULT_FOV_DEG)
            )
            self._out.write(
                self.topics["calibration"],
                ROLE_SCHEMAS["calibration"],
                t,
                fx.camera_calibration(t, "camera_optical", w, h, fov),
                k,
            )

    def _write_ground_truth(self, t: int, k: int, ground_truth: np.ndarray | None) -> np.ndarray:
        """The true pose, if any; returns the ``map -> odom`` transform it implies (zero without it)."""
        if ground_truth is None:
            return np.zeros(3)
        gt = np.asarray(ground_truth, dtype=np.float64)
        self._out.write(self.topics["ground_truth"], ROLE_SCHEMAS["ground_truth"], t, fx.pose_in_frame(t, "map", gt), k)
        return compose(gt, inverse(self._odom_pose)) if np.all(np.isfinite(gt)) else np.zeros(3)

    def _write_transforms(self, t: int, map_odom: np.ndarray, optical: bool) -> None:
        """The frame tree map -> odom -> camera (-> camera_optical with images)."""
        tf, schema = self.topics["tf"], ROLE_SCHEMAS["tf"]
        self._out.write(tf, schema, t, fx.frame_transform(t, "map", "odom", map_odom))
        self._out.write(tf, schema, t, fx.frame_transform(t, "odom", "camera", self._odom_pose))
        if optical:
            self._out.write(
                tf, schema, t, fx.frame_transform(t, "camera", "camera_optical", rotation=fx.OPTICAL_ROTATION)
            )

    def _encode_image(self, image: np.ndarray | bytes, fmt: str) -> tuple[bytes, tuple[int, int]]:
        if isinstance(image, (bytes, bytearray, memoryview)):
            data = bytes(image)
            shape = (0, 0)
            try:
                import cv2

                arr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED) if data else None
                if arr is not None:
                    shape = arr.shape[:2]
            except Exception:
                pass
            return data, shape
        import cv2

        arr = np.asarray(image)
        ext = {"jpeg": ".jpg", "png": ".png", "webp": ".webp"}.get(fmt)
        if ext is None:
            raise ReplayError(f"cannot encode images as {fmt!r}; use jpeg, png or webp")
        params = [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality] if fmt == "jpeg" else []
        ok, buf = cv2.imencode(
            ext, np.ascontiguousarray(arr[..., ::-1]) if arr.ndim == 3 else arr, params
        )  # RGB -> BGR
        if not ok:
            raise ReplayError(f"could not encode a {arr.shape} image as {fmt}")
        return buf.tobytes(), arr.shape[:2]

    def close(self) -> Path | None:
        return self._out.close()

    def abort(self) -> None:
        self._out.abort()
