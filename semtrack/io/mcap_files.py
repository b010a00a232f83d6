"""semtrack recordings in MCAP: an atomic writer and a tolerant, data-only reader.

Recording layout (documented for users in ``logs/README.md``); every message of frame k has
``log_time = publish_time = stamp_ns(k)`` and ``sequence = k``:

==========================  ===========================  ==========================================
topic                       schema (jsonschema / json)   content
==========================  ===========================  ==========================================
``/odom``                   ``semtrack.Odometry``        motion since the previous frame (previous
                                                         camera frame) + covariance + integrated
                                                         pose in ``odom``
``/rays``                   ``semtrack.RayObservation``  the (simulated) ray predictor's output
``/camera/image``           ``foxglove.CompressedImage`` JPEG (when images exist)
``/camera/calibration``     ``foxglove.CameraCalibration`` pinhole K from the field of view
``/ground_truth``           ``foxglove.PoseInFrame``     true camera pose in ``map`` (optional)
``/tf``                     ``foxglove.FrameTransform``  map -> odom -> camera (-> camera_optical)
``/floorplan``              ``foxglove.SceneUpdate``     the plan's walls, windows, doors (first frame)
attachment ``floorplan.json``                            the plan (semtrack floorplan JSON v1)
==========================  ===========================  ==========================================

The writer flushes a chunk every ``frames_per_chunk`` frames, so a recorder that crashes loses at
most that many frames; the attachment and a metadata record come first, right after the header.
A path is written through a temporary file and a rename.

The reader (``read_recording``) never uses the summary section to find data: it walks the records
in file order itself (``scan_mcap``), so a truncated file yields every complete chunk; chunk CRCs
are checked and a damaged chunk is skipped and reported, with a resynchronisation on the next
valid chunk if the damage hit a record length. Messages are decoded as JSON only (never pickle,
never eval). Frames are assembled per log time; bad frames are dropped and counted by reason.
"""

from __future__ import annotations

import io
import logging
import math
import mmap
import os
import struct
import zlib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import AtomicOutput
from ..errors import ReplayError
from ..geometry import between, compose, inverse
from ..types import Frame
from . import foxglove as fx

log = logging.getLogger(__name__)

MAGIC = b"\x89MCAP0\r\n"

#: role -> default topic of a semtrack recording.
DEFAULT_TOPICS = {
    "odometry": "/odom",
    "rays": "/rays",
    "image": "/camera/image",
    "calibration": "/camera/calibration",
    "ground_truth": "/ground_truth",
    "tf": "/tf",
}
#: role -> schema name a semtrack recording uses on it.
ROLE_SCHEMAS = {
    "odometry": "semtrack.Odometry",
    "rays": "semtrack.RayObservation",
    "image": "foxglove.CompressedImage",
    "calibration": "foxglove.CameraCalibration",
    "ground_truth": "foxglove.PoseInFrame",
    "tf": "foxglove.FrameTransform",
}
FLOORPLAN_ATTACHMENT = "floorplan.json"
RECORDING_FORMAT = "semtrack.recording"
RECORDING_VERSION = "1"

#: Frames are rejected when the camera moves more than this between two frames (metres),
#: plus MAX_SPEED_MPS times the time between them (long gaps after lost chunks).
MAX_STEP_M = 5.0
MAX_SPEED_MPS = 3.0
#: Largest chunk (uncompressed) and attachment a reader accepts, bytes.
MAX_CHUNK_BYTES = 512 * 2**20


def _library_id() -> str:
    try:
        from importlib.metadata import version

        return f"semtrack {version('semtrack')}; mcap-python {version('mcap')}"
    except Exception:  # pragma: no cover - metadata missing in odd installs
        return "semtrack"


class _CloseOrAbort:
    """``with`` support for writers: ``close()`` on success, ``abort()`` on an exception."""

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False


class JsonMcapWriter(_CloseOrAbort):
    """An MCAP writer of JSON messages with Foxglove/semtrack JSON Schemas, to a path (atomic) or a
    binary stream. Channels are registered on first use or up front with ``channel``."""

    def __init__(self, output, *, profile: str = "", chunk_size: int = 4 * 2**20, compression: str = "zstd"):
        from mcap.writer import CompressionType, Writer

        self._atomic = None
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

    def metadata(self, name: str, data: dict[str, str]) -> None:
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



# =========================================================================== recording writer

class RecordingWriter(_CloseOrAbort):
    """Writes a semtrack recording (layout in the module docstring).

    >>> with RecordingWriter("logs/walk.mcap", plan) as rec:          # doctest: +SKIP
    ...     rec.write_frame(stamp_ns, odometry=odo, observation=obs, ground_truth=pose)

    :param output: a path (written atomically) or a binary stream.
    :param plan: the Floorplan, stored as the ``floorplan.json`` attachment (or None).
    :param frames_per_chunk: frames per MCAP chunk; a truncated file loses at most one chunk.
    :param metadata: extra key/values for the ``semtrack`` metadata record (provenance).
    """

    def __init__(self, output, plan=None, *, frames_per_chunk: int = 10, compression: str = "zstd",
                 metadata: dict | None = None, topics: dict | None = None, jpeg_quality: int = 90):
        self.topics = {**DEFAULT_TOPICS, **(topics or {})}
        self.frames_per_chunk = max(1, int(frames_per_chunk))
        self.jpeg_quality = int(jpeg_quality)
        self._out = JsonMcapWriter(output, profile="", chunk_size=64 * 2**20, compression=compression)
        try:
            # All channels first, so the first chunk carries every channel definition.
            for role in ("odometry", "rays", "ground_truth", "tf", "image", "calibration"):
                self._out.channel(self.topics[role], ROLE_SCHEMAS[role])
            self._out.channel("/floorplan", "foxglove.SceneUpdate")
            meta = {"format": RECORDING_FORMAT, "version": RECORDING_VERSION}
            meta.update({str(k): str(v) for k, v in (metadata or {}).items()})
            self._out.metadata("semtrack", meta)
            if plan is not None:
                import json

                from ..floorplan.io import floorplan_to_dict

                blob = json.dumps(floorplan_to_dict(plan), separators=(",", ":")).encode()
                self._out.attach(FLOORPLAN_ATTACHMENT, "application/json", blob)
            self._plan = plan
        except BaseException:
            self._out.abort()
            raise
        self.num_frames = 0
        self._prev_stamp: int | None = None
        self._odom_pose = np.zeros(3)

    def write_frame(self, stamp_ns: int, *, odometry=None, observation=None, image=None, image_format: str = "jpeg",
                    ground_truth=None, fov_deg: float | None = None) -> None:
        """Write one frame.

        :param stamp_ns: frame time, integer nanoseconds (>= 0).
        :param odometry: ``Odometry`` since the previous frame (None for the first frame = no motion).
            Non-finite values are written as ``null`` (the reader rejects that frame).
        :param observation: ``Observation`` of the frame's rays, or None.
        :param image: HxWx3 uint8 BGR array (encoded as JPEG) or already-encoded bytes, or None.
        :param ground_truth: true (x, y, yaw) in the map frame, or None.
        """

        t = int(stamp_ns)
        k = self.num_frames
        topics = self.topics
        if odometry is not None:
            delta = np.asarray(odometry.delta, dtype=np.float64)
            cov = odometry.cov
        else:
            delta, cov = np.zeros(3), None
        if np.all(np.isfinite(delta)):
            self._odom_pose = compose(self._odom_pose, delta)
        self._out.write(topics["odometry"], "semtrack.Odometry", t,
                        fx.odometry_msg(t, delta, cov, self._odom_pose, self._prev_stamp), k)
        if observation is not None:
            self._out.write(topics["rays"], "semtrack.RayObservation", t, fx.ray_observation_msg(t, observation), k)
        if image is not None:
            data, (h, w) = self._encode_image(image, image_format)
            self._out.write(topics["image"], "foxglove.CompressedImage", t,
                            fx.compressed_image(t, "camera_optical", data, image_format), k)
            if w and h:
                fov = fov_deg if fov_deg is not None else (observation.fov_deg if observation is not None else 80.0)
                self._out.write(topics["calibration"], "foxglove.CameraCalibration", t,
                                fx.camera_calibration(t, "camera_optical", w, h, fov), k)
        if ground_truth is not None:
            gt = np.asarray(ground_truth, dtype=np.float64)
            self._out.write(topics["ground_truth"], "foxglove.PoseInFrame", t, fx.pose_in_frame(t, "map", gt), k)
            map_odom = compose(gt, inverse(self._odom_pose)) if np.all(np.isfinite(gt)) else np.zeros(3)
        else:
            map_odom = np.zeros(3)
        self._out.write(topics["tf"], "foxglove.FrameTransform", t, fx.frame_transform(t, "map", "odom", map_odom))
        self._out.write(topics["tf"], "foxglove.FrameTransform", t,
                        fx.frame_transform(t, "odom", "camera", self._odom_pose))
        if image is not None:
            self._out.write(topics["tf"], "foxglove.FrameTransform", t,
                            fx.frame_transform(t, "camera", "camera_optical", rotation=fx.OPTICAL_ROTATION))
        if k == 0 and self._plan is not None:
            self._out.write("/floorplan", "foxglove.SceneUpdate", t, fx.scene_update([fx.floorplan_entity(t, self._plan)]))
        self._prev_stamp = t
        self.num_frames += 1
        if self.num_frames % self.frames_per_chunk == 0:
            self._out.flush_chunk()

    def _encode_image(self, image, fmt: str):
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
        ok, buf = cv2.imencode(ext, arr, params)
        if not ok:
            raise ReplayError(f"could not encode a {arr.shape} image as {fmt}")
        return buf.tobytes(), arr.shape[:2]

    def close(self):
        return self._out.close()

    def abort(self):
        self._out.abort()



# =========================================================================== low-level scan

class _Bad(Exception):
    """A record's bytes do not parse."""


class _Cur:
    """Bounds-checked little-endian reads from ``buf[pos:end]``."""

    __slots__ = ("buf", "pos", "end")

    def __init__(self, buf, pos: int = 0, end: int | None = None):
        self.buf, self.pos, self.end = buf, pos, len(buf) if end is None else end

    def take(self, n: int) -> bytes:
        if n < 0 or self.pos + n > self.end:
            raise _Bad(f"record field runs past its record ({n} bytes at {self.pos})")
        b = self.buf[self.pos:self.pos + n]
        self.pos += n
        return bytes(b)

    def u16(self) -> int:
        return struct.unpack("<H", self.take(2))[0]

    def u32(self) -> int:
        return struct.unpack("<I", self.take(4))[0]

    def u64(self) -> int:
        return struct.unpack("<Q", self.take(8))[0]

    def string(self) -> str:
        try:
            return self.take(self.u32()).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise _Bad(f"string is not UTF-8 ({exc})") from None

    def string_map(self) -> dict[str, str]:
        n = self.u32()
        end = self.pos + n
        if end > self.end:
            raise _Bad("map runs past its record")
        out = {}
        while self.pos < end:
            k = self.string()
            out[k] = self.string()
        return out

    @property
    def left(self) -> int:
        return self.end - self.pos


@dataclass
class RawSchema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass
class RawChannel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict


@dataclass
class RawMessage:
    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


@dataclass
class ScanResult:
    """Everything a file-order walk of an MCAP file recovered, and what it could not."""

    profile: str = ""
    library: str = ""
    schemas: dict[int, RawSchema] = field(default_factory=dict)
    channels: dict[int, RawChannel] = field(default_factory=dict)
    messages: list[RawMessage] = field(default_factory=list)
    attachments: dict[str, bytes] = field(default_factory=dict)
    metadata: dict[str, dict] = field(default_factory=dict)
    report: dict = field(default_factory=dict)

    def topic_channels(self) -> dict[str, RawChannel]:
        out = {}
        for c in sorted(self.channels.values(), key=lambda c: c.id):
            out.setdefault(c.topic, c)
        return out


_KNOWN = {0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07, 0x08, 0x09, 0x0A, 0x0B, 0x0C, 0x0D, 0x0E, 0x0F}


def _decompress(comp: str, data: bytes, size: int) -> bytes:
    if size > MAX_CHUNK_BYTES:
        raise _Bad(f"chunk claims {size} uncompressed bytes (limit {MAX_CHUNK_BYTES})")
    if comp == "":
        out = data
    elif comp == "zstd":
        import zstandard

        # A stream reader bounds the output by the size the chunk claims, whatever the frame says.
        with zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data), read_across_frames=True) as r:
            out = r.read(size + 1)
    elif comp == "lz4":
        import lz4.frame

        out = lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size + 1)
    else:
        raise _Bad(f"unsupported chunk compression {comp!r}")
    if len(out) != size:
        raise _Bad(f"chunk decompressed to {len(out)} bytes, header says {size}")
    return out


def _parse_chunk(body, validate_crcs: bool):
    c = _Cur(body)
    c.u64(), c.u64()  # message start / end time (not trusted)
    size = c.u64()
    crc = c.u32()
    comp = c.string()
    n = c.u64()
    data = c.take(n)
    raw = _decompress(comp, data, size)
    if validate_crcs and crc != 0 and zlib.crc32(raw) != crc:
        raise _Bad(f"chunk CRC mismatch (stored {crc:#010x}, computed {zlib.crc32(raw):#010x})")
    return raw, crc != 0


def _records(buf):
    """(opcode, body) of each record of a chunk's records section; raises _Bad on overrun."""
    pos, n = 0, len(buf)
    while pos < n:
        if n - pos < 9:
            raise _Bad("chunk records end mid-record")
        op = buf[pos]
        length = struct.unpack_from("<Q", buf, pos + 1)[0]
        end = pos + 9 + length
        if end > n:
            raise _Bad("chunk record runs past the chunk")
        yield op, buf[pos + 9:end]
        pos = end


def _schema(body) -> RawSchema:
    c = _Cur(body)
    sid = c.u16()
    name = c.string()
    enc = c.string()
    data = c.take(c.u32())
    return RawSchema(sid, name, enc, data)


def _channel(body) -> RawChannel:
    c = _Cur(body)
    cid, sid = c.u16(), c.u16()
    topic = c.string()
    enc = c.string()
    meta = c.string_map()
    return RawChannel(cid, sid, topic, enc, meta)


#: Log times at or above this (2^63 ns, year 2262) are damage, not time.
_MAX_TIME = 2**63


def _message(body) -> RawMessage:
    if len(body) < 22:
        raise _Bad("message record shorter than its header")
    cid, seq, lt, pt = struct.unpack_from("<HIQQ", body, 0)
    if lt >= _MAX_TIME:
        raise _Bad(f"message log time {lt} ns is out of range")
    return RawMessage(cid, seq, lt, min(pt, _MAX_TIME - 1), bytes(body[22:]))


def _attachment(body, validate_crcs: bool) -> tuple[str, str, bytes]:
    c = _Cur(body)
    c.u64(), c.u64()
    name = c.string()
    media = c.string()
    data = c.take(c.u64())
    crc = c.u32()
    if validate_crcs and crc != 0 and zlib.crc32(bytes(body[:c.pos - 4])) != crc:
        raise _Bad(f"attachment {name!r} CRC mismatch")
    return name, media, data


def _statistics(body) -> dict:
    c = _Cur(body)
    msg_count = c.u64()
    c.u16(), c.u32(), c.u32(), c.u32()
    chunk_count = c.u32()
    return {"message_count": msg_count, "chunk_count": chunk_count}


def _find_next_chunk(buf, start: int, n: int, validate_crcs: bool) -> int | None:
    """Offset of the next record at or after ``start`` that is a chunk parsing cleanly (with a
    matching CRC), or None. Used to resynchronise after a damaged record length."""
    pos = start
    while True:
        pos = buf.find(b"\x06", pos, n - 9)
        if pos < 0:
            return None
        length = struct.unpack_from("<Q", buf, pos + 1)[0]
        if 40 <= length <= n - pos - 9 and length <= MAX_CHUNK_BYTES:
            try:
                _, had_crc = _parse_chunk(buf[pos + 9:pos + 9 + length], validate_crcs)
                if had_crc or not validate_crcs:
                    return pos
            except Exception:
                pass
        pos += 1


def scan_mcap(source, validate_crcs: bool = True, resync: bool = True) -> ScanResult:
    """Walk an MCAP file's records in file order and recover what is intact.

    ``source`` is a path or bytes. Never raises on damage after the magic: a truncated tail, a chunk
    that fails to decompress or whose CRC does not match, a record that does not parse are skipped
    and described in ``result.report``. Raises ReplayError if the source is not MCAP at all.
    """
    if isinstance(source, (bytes, bytearray, memoryview)):
        buf, closer, where = bytes(source), None, "<bytes>"
    else:
        where = str(source)
        try:
            f = open(source, "rb")
        except OSError as exc:
            raise ReplayError(f"{where}: cannot open ({exc.strerror or exc})") from None
        try:
            size = os.fstat(f.fileno()).st_size
            buf = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) if size else b""
        except (OSError, ValueError) as exc:
            f.close()
            raise ReplayError(f"{where}: cannot read ({exc})") from None
        closer = f
    try:
        return _scan(buf, where, validate_crcs, resync)
    finally:
        if closer is not None:
            if isinstance(buf, mmap.mmap):
                buf.close()
            closer.close()


def _scan(buf, where: str, validate_crcs: bool, resync: bool) -> ScanResult:
    n = len(buf)
    if n < 8 or bytes(buf[:8]) != MAGIC:
        raise ReplayError(f"{where}: not an MCAP file (missing the MCAP magic bytes)")
    res = ScanResult()
    rep = {"file_bytes": n, "chunks_read": 0, "chunks_damaged": 0, "damaged": [], "truncated": False,
           "bytes_unreadable": 0, "complete": False, "summary_schemas_used": 0}
    res.report = rep
    in_summary = False
    summary_schemas: dict[int, RawSchema] = {}
    summary_channels: dict[int, RawChannel] = {}
    stats = None
    good_chunk_bytes = 0
    pos = 8

    def damage(at: int, length: int, what: str, reason: str):
        rep["damaged_records"] = rep.get("damaged_records", 0) + 1
        if len(rep["damaged"]) < 100:  # the first hundred in detail, all counted
            rep["damaged"].append({"offset": at, "bytes": length, "record": what, "reason": reason})

    while pos < n:
        if n - pos < 9:
            rep["truncated"] = True
            rep["bytes_unreadable"] += n - pos
            break
        op = buf[pos]
        length = struct.unpack_from("<Q", buf, pos + 1)[0]
        end = pos + 9 + length
        if (op not in _KNOWN and op < 0x80) or end > n:
            nxt = _find_next_chunk(buf, pos + 1, n, validate_crcs) if resync and not in_summary else None
            if nxt is None:
                # The rest cannot be read: a cut file (the usual case) or damage we cannot skip.
                rep["truncated"] = True
                rep["bytes_unreadable"] += n - pos
                if op in _KNOWN and end > n:
                    damage(pos, n - pos, _opname(op), "record cut off by the end of the file")
                else:
                    damage(pos, n - pos, f"opcode {op:#04x}", "unreadable record header; no valid chunk after it")
                break
            damage(pos, nxt - pos, f"opcode {op:#04x}", "damaged record header; resynchronised on the next chunk")
            rep["bytes_unreadable"] += nxt - pos
            rep["chunks_damaged"] += 1
            pos = nxt
            continue
        body = buf[pos + 9:end]
        try:
            if op == 0x06:  # chunk
                try:
                    raw, _ = _parse_chunk(body, validate_crcs)
                except Exception as exc:  # zstd errors, CRC mismatch, bad header fields
                    rep["chunks_damaged"] += 1
                    rep["bytes_unreadable"] += end - pos
                    damage(pos, end - pos, "chunk", str(exc) or type(exc).__name__)
                    pos = end
                    continue
                inner = []
                try:
                    for rec in _records(raw):
                        inner.append(rec)
                except _Bad as exc:
                    # Only possible when no CRC vouched for the chunk: keep the records before the
                    # damage (a CRC-checked chunk never gets here).
                    rep["chunks_damaged"] += 1
                    damage(pos, end - pos, "chunk", f"{exc}; {len(inner)} records before it kept")
                rep["chunks_read"] += 1
                good_chunk_bytes += end - pos
                for iop, ibody in inner:
                    try:
                        if iop == 0x05:
                            res.messages.append(_message(ibody))
                        elif iop == 0x03:
                            s = _schema(ibody)
                            res.schemas.setdefault(s.id, s)
                        elif iop == 0x04:
                            ch = _channel(ibody)
                            res.channels.setdefault(ch.id, ch)
                    except _Bad as exc:  # cannot happen with a good CRC; possible without one
                        damage(pos, end - pos, f"{_opname(iop)} in chunk", str(exc))
            elif op == 0x05:
                res.messages.append(_message(body))
            elif op == 0x03:
                s = _schema(body)
                (summary_schemas if in_summary else res.schemas).setdefault(s.id, s)
            elif op == 0x04:
                ch = _channel(body)
                (summary_channels if in_summary else res.channels).setdefault(ch.id, ch)
            elif op == 0x01:
                c = _Cur(body)
                res.profile, res.library = c.string(), c.string()
            elif op == 0x09:
                try:
                    name, _media, data = _attachment(body, validate_crcs)
                    res.attachments.setdefault(name, data)
                except _Bad as exc:
                    damage(pos, end - pos, "attachment", str(exc))
                    rep.setdefault("attachments_damaged", []).append(str(exc))
            elif op == 0x0C:
                c = _Cur(body)
                name = c.string()
                res.metadata.setdefault(name, c.string_map())
            elif op == 0x0B:
                stats = _statistics(body)
            elif op == 0x0F:
                in_summary = True
            elif op == 0x02:
                rep["complete"] = True
                pos = end
                break
        except _Bad as exc:
            damage(pos, end - pos, _opname(op), str(exc))
        pos = end

    # Schemas and channels repeated in the summary fill what damaged chunks took away.
    for sid, s in summary_schemas.items():
        if sid not in res.schemas:
            res.schemas[sid] = s
            rep["summary_schemas_used"] += 1
    for cid, ch in summary_channels.items():
        res.channels.setdefault(cid, ch)
    rep["messages_read"] = len(res.messages)
    if stats is not None and rep["complete"]:
        rep["messages_expected"] = stats["message_count"]
        rep["messages_lost"] = max(0, stats["message_count"] - len(res.messages))
    elif res.messages and good_chunk_bytes:
        per = good_chunk_bytes / len(res.messages)
        rep["messages_lost_estimate"] = int(round(rep["bytes_unreadable"] / per)) if rep["bytes_unreadable"] else 0
    return res


def _opname(op: int) -> str:
    try:
        from mcap.opcode import Opcode

        return Opcode(op).name.lower()
    except ValueError:
        return f"opcode {op:#04x}"


# =========================================================================== frames


@dataclass
class Recording:
    """Frames of a recording, its plan (attachment or given) and the reader's report.

    ``report["skipped"]`` counts frames dropped, by reason; ``report["scan"]`` what the file walk
    lost (truncation, damaged chunks); ``report["warnings"]`` human-readable notes.
    """

    frames: list[Frame]
    plan: Any
    report: dict
    metadata: dict = field(default_factory=dict)
    kind: str = "semtrack"
    reference: dict | None = None  # ROS 2 inputs: {"stamps_ns", "poses", "topic"} of a reference track

    @property
    def has_ground_truth(self) -> bool:
        return bool(self.frames) and all(f.ground_truth is not None for f in self.frames)


def _max_step(dt_ns: int | None) -> float:
    dt = 0.0 if dt_ns is None else max(0.0, dt_ns * 1e-9)
    return MAX_STEP_M + MAX_SPEED_MPS * dt


def check_topic_schema(scan: ScanResult, topic: str, expected: tuple[str, ...], encodings: tuple[str, ...],
                       where: str) -> RawChannel | None:
    """The channel of ``topic`` (None if absent); ReplayError if its schema is not one of ``expected``."""
    ch = scan.topic_channels().get(topic)
    if ch is None:
        return None
    s = scan.schemas.get(ch.schema_id)
    name = s.name if s else f"<schema id {ch.schema_id} missing>"
    if s is None or name not in expected:
        raise ReplayError(f"{where}: topic {topic!r} has unknown schema {name!r}; semtrack reads "
                          f"{' or '.join(expected)} there")
    if ch.message_encoding not in encodings:
        raise ReplayError(f"{where}: topic {topic!r} uses message encoding {ch.message_encoding!r}; "
                          f"semtrack reads {' or '.join(encodings)}")
    return ch


def read_recording(source, topics: dict | None = None, plan=None, *, require=("odometry",),
                   decode_images: bool = True, validate_crcs: bool = True, scan: ScanResult | None = None,
                   max_frames: int | None = None) -> Recording:
    """Read a semtrack recording tolerantly (see the module docstring).

    :param source: path or bytes of an MCAP file.
    :param topics: role -> topic overrides of ``DEFAULT_TOPICS``.
    :param plan: a Floorplan that replaces the ``floorplan.json`` attachment.
    :param require: roles whose topic must exist (ReplayError naming the topic otherwise).
    :raises ReplayError: not MCAP, a required topic missing, an unknown schema on a used topic.
    """
    where = "<bytes>" if isinstance(source, (bytes, bytearray, memoryview)) else str(source)
    topics = {**DEFAULT_TOPICS, **(topics or {})}
    scan = scan if scan is not None else scan_mcap(source, validate_crcs=validate_crcs)
    chans: dict[str, RawChannel] = {}
    for role in ("odometry", "rays", "image", "calibration", "ground_truth"):
        ch = check_topic_schema(scan, topics[role], (ROLE_SCHEMAS[role],), ("json",), where)
        if ch is None and role in require:
            present = sorted(scan.topic_channels())
            raise ReplayError(f"{where}: required topic {topics[role]!r} ({ROLE_SCHEMAS[role]}) is missing; "
                              f"topics in the file: {', '.join(present) or 'none readable'}")
        if ch is not None:
            chans[role] = ch
    by_cid = {}
    for role, ch in chans.items():
        for c in scan.channels.values():  # every channel id of that topic
            if c.topic == ch.topic:
                by_cid[c.id] = role

    skipped: Counter = Counter()
    info: Counter = Counter()
    warnings: list[str] = []
    report = {"scan": scan.report, "skipped": skipped, "warnings": warnings, "source": where}

    # Sort by log time (stable: file order breaks ties) and count messages that came out of order.
    msgs = [m for m in scan.messages if m.channel_id in by_cid]
    out_of_order = sum(1 for a, b in zip(msgs, msgs[1:]) if b.log_time < a.log_time)
    msgs.sort(key=lambda m: m.log_time)
    report["out_of_order_messages"] = out_of_order
    undecodable: Counter = Counter()
    groups: dict[int, dict[str, Any]] = {}
    for m in msgs:
        role = by_cid[m.channel_id]
        try:
            payload = fx.decode(m.data)
            if not isinstance(payload, dict):
                raise ValueError("not a JSON object")
        except (ValueError, UnicodeDecodeError, RecursionError):
            undecodable[topics[role]] += 1
            continue
        g = groups.setdefault(m.log_time, {})
        if role in g:
            skipped["duplicate_message"] += 1
            continue
        g[role] = payload
    if undecodable:
        report["undecodable_messages"] = dict(undecodable)

    frame_roles = ("odometry", "rays", "image")
    frames: list[Frame] = []
    last_t = last_pose = last_gt = last_gt_t = None
    step_dt: list[int] = []
    for t in sorted(groups):
        g = groups[t]
        if not any(r in g for r in frame_roles):
            continue
        if max_frames is not None and len(frames) >= max_frames:
            break
        reason, fr = _assemble(t, g, frames, last_t, last_pose, last_gt, last_gt_t, step_dt, decode_images,
                               warnings, info)
        if reason is not None:
            skipped[reason] += 1
            continue
        if last_t is not None:
            step_dt.append(t - last_t)
        frames.append(fr)
        last_t = t
        if fr.odom_pose is not None:
            last_pose = fr.odom_pose
        if fr.ground_truth is not None:
            last_gt, last_gt_t = fr.ground_truth, t

    # Plan: given > attachment.
    attached = None
    blob = scan.attachments.get(FLOORPLAN_ATTACHMENT)
    if blob is not None:
        try:
            import json

            from ..floorplan.io import floorplan_from_dict

            attached = floorplan_from_dict(json.loads(blob.decode("utf-8")), where=f"{where}:{FLOORPLAN_ATTACHMENT}")
        except Exception as exc:  # FloorplanError, JSON errors
            report["floorplan_error"] = str(exc)
            warnings.append(f"the floorplan attachment is unusable: {exc}")
    elif "attachments_damaged" in scan.report:
        report["floorplan_error"] = "attachment damaged"
    report["floorplan"] = "given" if plan is not None else ("attachment" if attached is not None else "none")
    report["frames"] = len(frames)
    report["odometry_bridged"] = info["odometry_bridged"]
    if info["odometry_gap_unbridged"]:
        report["odometry_gap_unbridged"] = info["odometry_gap_unbridged"]
    report["skipped"] = dict(sorted(skipped.items()))
    report["frames_skipped"] = int(sum(skipped.values()) - skipped.get("duplicate_message", 0))
    if scan.report.get("truncated") or scan.report.get("chunks_damaged"):
        warnings.append(f"{where}: damaged file: {scan.report['chunks_damaged']} damaged chunk(s), "
                        f"{scan.report['bytes_unreadable']} bytes unreadable"
                        + (" (truncated)" if scan.report.get("truncated") else ""))
    for w in warnings:
        log.warning(w)
    meta = scan.metadata.get("semtrack", {})
    if "frames" in meta and str(meta["frames"]).isdigit():
        report["frames_expected"] = int(meta["frames"])
        report["frames_lost"] = max(0, report["frames_expected"] - len(frames) - report["frames_skipped"])
    return Recording(frames, plan if plan is not None else attached, report, meta)


def _finite(a) -> bool:
    return a is not None and bool(np.all(np.isfinite(a)))


def _assemble(t, g, frames, last_t, last_pose, last_gt, last_gt_t, step_dt, decode_images, warnings, info):
    """(reason, None) for a rejected frame, (None, Frame) for an accepted one."""
    from ..errors import SemtrackError
    from ..types import Odometry

    first = not frames
    odometry = odom_pose = observation = image = gt = None
    if "odometry" in g:
        try:
            delta, cov, odom_pose, prev = fx.parse_odometry(g["odometry"])
        except (ValueError, KeyError, TypeError, AttributeError):
            return "odometry_invalid", None
        if not _finite(odom_pose):
            odom_pose = None
        if not first:
            limit = _max_step(t - last_t)

            def sane(d):
                return _finite(d) and float(np.hypot(d[0], d[1])) <= limit

            if prev is not None and prev == last_t:
                if not (_finite(delta) and (cov is None or _finite(cov))):
                    return "odometry_not_finite", None
                if not sane(delta):
                    return "odometry_jump", None
            else:
                # The frame before this one was lost or rejected: bridge the gap with the integrated
                # odometry poses; if that is impossible or absurd (the lost frame carried the absurd
                # motion), keep this frame's own increment and drop the lost frame's motion.
                bridged = between(last_pose, odom_pose) if (odom_pose is not None and last_pose is not None) else None
                if bridged is not None and sane(bridged):
                    delta = bridged
                    if cov is not None and _finite(cov) and step_dt:
                        cov = cov * max(1.0, (t - last_t) / float(np.median(step_dt[:50])))
                    info["odometry_bridged"] += 1
                elif sane(delta):
                    info["odometry_gap_unbridged"] += 1
                else:
                    return ("odometry_jump" if _finite(delta) else "odometry_not_finite"), None
            try:
                odometry = Odometry(delta, cov if (cov is None or _finite(cov)) else None)
            except SemtrackError:
                return "odometry_invalid", None
    elif not first:
        return "odometry_missing", None
    if "rays" in g:
        try:
            observation = fx.parse_ray_observation(g["rays"])
        except (ValueError, KeyError, TypeError, AttributeError, SemtrackError):
            return "observation_invalid", None
    if "image" in g and decode_images:
        reason, image = _decode_image(g["image"])
        if reason is not None:
            warnings.append(f"frame at {t} ns: {reason.replace('_', ' ')}; frame skipped")
            return reason, None
    if "ground_truth" in g:
        try:
            gt = fx.parse_pose(g["ground_truth"]["pose"])
        except (ValueError, KeyError, TypeError, AttributeError):
            return "ground_truth_invalid", None
        if not _finite(gt):
            return "ground_truth_not_finite", None
        if last_gt is not None and float(np.hypot(*(gt[:2] - last_gt[:2]))) > _max_step(t - last_gt_t):
            return "ground_truth_jump", None
    return None, Frame(len(frames), t, odometry, observation, image, gt, odom_pose)


def _decode_image(msg) -> tuple[str | None, np.ndarray | None]:
    """(reason, None) or (None, image) for a ``foxglove.CompressedImage`` message dict."""
    try:
        data = fx.unb64(msg["data"])
    except (ValueError, KeyError, TypeError):
        return "image_undecodable", None
    return _decode_image_bytes(data)


def _decode_image_bytes(data: bytes) -> tuple[str | None, np.ndarray | None]:
    """(reason, None) or (None, BGR image) for compressed image bytes (JPEG, PNG, WebP)."""
    if not data:
        return "image_empty", None
    import cv2

    try:
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    except cv2.error:
        img = None
    if img is None:
        return "image_undecodable", None
    if img.size == 0 or min(img.shape[:2]) == 0:
        return "image_empty", None
    return None, img
