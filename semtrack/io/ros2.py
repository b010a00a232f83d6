"""Odometry, images and reference poses from ROS 2 recordings (rosbag2 MCAP, CDR messages).

Reads ``nav_msgs/msg/Odometry`` (positions and yaw from the quaternion; consecutive poses give
SE(2) increments in the earlier base frame, the convention of ``semtrack.types.Odometry``),
``sensor_msgs/msg/CompressedImage`` and a reference track from
``geometry_msgs/msg/PoseWithCovarianceStamped`` (e.g. AMCL's ``/amcl_pose``; ``PoseStamped`` and
``Odometry`` work too), plus the first ``map -> odom`` transform of ``/tf``. Topic names are
parameters. Messages are decoded with ``mcap_ros2``'s CDR decoder (generated from the file's own
``ros2msg`` schema text, no code from the file is executed); the file is walked with the same
tolerant scanner as semtrack recordings (``semtrack.io.mcap_scan.scan_mcap``), so truncated or
damaged bags yield what is intact.

ROS odometry reports a pose covariance of the absolute pose, not of increments, so the increments
carry no covariance (the tracker's default motion noise applies).
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Callable
from types import SimpleNamespace

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ReplayError
from ..floorplan.model import Floorplan
from ..geometry import between, interpolate_poses
from ..types import Frame, Odometry
from .foxglove import quaternion_to_yaw
from .mcap_reader import Recording, check_topic_schema, decode_image_bytes, max_step, source_name
from .mcap_scan import RawChannel, RawMessage, ScanResult, Source, scan_mcap

logger = logging.getLogger(__name__)

ODOMETRY_SCHEMAS = ("nav_msgs/msg/Odometry",)
REFERENCE_SCHEMAS = (
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "geometry_msgs/msg/PoseStamped",
    "nav_msgs/msg/Odometry",
)
IMAGE_SCHEMAS = ("sensor_msgs/msg/CompressedImage",)
TF_SCHEMAS = ("tf2_msgs/msg/TFMessage",)


def is_ros2(scan: ScanResult) -> bool:
    """True for rosbag2 files (profile ``ros2`` or any ``ros2msg`` schema)."""
    return scan.profile == "ros2" or any(s.encoding in ("ros2msg", "ros2idl") for s in scan.schemas.values())


# Decoded CDR messages are ``SimpleNamespace`` objects built from the file's own schema text
# (``mcap_ros2``): nothing about their fields is trusted, every access is inside a try/except.
def _yaw(q: SimpleNamespace) -> float:
    return quaternion_to_yaw(float(q.x), float(q.y), float(q.z), float(q.w))


def _stamp_ns(header: SimpleNamespace) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _pose2(pose: SimpleNamespace) -> np.ndarray:
    p, q = pose.position, pose.orientation
    return np.array([float(p.x), float(p.y), _yaw(q)])


class _Decoders:
    """CDR decoders per schema id; a schema that does not parse raises ReplayError naming the topic."""

    def __init__(self, scan: ScanResult, where: str) -> None:
        from mcap_ros2.decoder import DecoderFactory

        self.factory, self.scan, self.where = DecoderFactory(), scan, where
        self.cache: dict[int, Callable[[bytes], SimpleNamespace]] = {}

    def __call__(self, channel: RawChannel) -> Callable[[bytes], SimpleNamespace]:
        if channel.id not in self.cache:
            from mcap.records import Schema

            schema = self.scan.schemas[channel.schema_id]
            try:
                dec = self.factory.decoder_for(
                    channel.message_encoding,
                    Schema(id=schema.id, data=schema.data, encoding=schema.encoding, name=schema.name),
                )
            except Exception as exc:  # McapROS2DecodeError, parse errors of a hostile schema
                raise ReplayError(
                    f"{self.where}: cannot parse schema {schema.name!r} of topic {channel.topic!r} ({exc})"
                ) from None
            if dec is None:
                raise ReplayError(
                    f"{self.where}: topic {channel.topic!r}: no CDR decoder for schema "
                    f"{schema.name!r} ({schema.encoding})"
                )
            self.cache[channel.id] = dec
        return self.cache[channel.id]


def _messages(scan: ScanResult, topic: str) -> list[RawMessage]:
    ids = {c.id for c in scan.channels.values() if c.topic == topic}
    msgs = [m for m in scan.messages if m.channel_id in ids]
    msgs.sort(key=lambda m: m.log_time)
    return msgs


def _decode_all(
    scan: ScanResult, ch: RawChannel | None, decoders: _Decoders, bad: Counter
) -> list[tuple[RawMessage, SimpleNamespace]]:
    if ch is None:
        return []
    dec = decoders(ch)
    out: list[tuple[RawMessage, SimpleNamespace]] = []
    for m in _messages(scan, ch.topic):
        try:
            out.append((m, dec(m.data)))
        except Exception:  # truncated or hostile CDR: IndexError, struct.error, UnicodeDecodeError...
            bad[ch.topic] += 1
    return out


def odometry_summary(stamps_ns: ArrayLike, poses: ArrayLike, header_ns: ArrayLike | None = None) -> dict[str, object]:
    """Message count, distance travelled (summed planar steps), duration and extent of a track."""
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    n = len(p)
    out: dict[str, object] = {"messages": int(n)}
    if n:
        stamps = np.asarray(stamps_ns)
        steps = np.hypot(np.diff(p[:, 0]), np.diff(p[:, 1]))
        out.update(
            distance_m=round(float(steps.sum()), 4),
            duration_s=round((int(stamps[-1]) - int(stamps[0])) * 1e-9, 4),
            x_range_m=[round(float(p[:, 0].min()), 3), round(float(p[:, 0].max()), 3)],
            y_range_m=[round(float(p[:, 1].min()), 3), round(float(p[:, 1].max()), 3)],
        )
        header = None if header_ns is None else np.asarray(header_ns)
        if header is not None and len(header):
            out["header_duration_s"] = round((int(header[-1]) - int(header[0])) * 1e-9, 4)
    return out


def read_ros2(
    source: Source,
    *,
    odom_topic: str = "/odom",
    reference_topic: str | None = "/amcl_pose",
    image_topic: str | None = None,
    tf_topic: str | None = "/tf",
    plan: Floorplan | None = None,
    scan: ScanResult | None = None,
    decode_images: bool = True,
    validate_crcs: bool = True,
    frame_interval_s: float = 0.0,
) -> Recording:
    """Frames (odometry increments, images) and the reference track of a ROS 2 recording.

    Without an image topic every odometry message is a frame (or, with ``frame_interval_s`` > 0,
    the first message at least that long after the previous frame, and the last one: the
    increments in between are composed); with one, frames are the images and the odometry pose is
    interpolated at each image's log time.

    ``Recording.reference`` = ``{"topic", "stamps_ns" (log), "header_ns", "poses" (N, 3),
    "map_to_odom" (3,) or None (first map->odom TF), "map_to_odom_stamp_ns"}``;
    ``report["odometry"]`` = ``odometry_summary`` of the accepted odometry messages.

    :raises ReplayError: not MCAP, the odometry topic missing, an unexpected schema on a topic used.
    """
    where = source_name(source)
    scan = scan if scan is not None else scan_mcap(source, validate_crcs=validate_crcs)
    decoders = _Decoders(scan, where)
    odom_ch, ref_ch, img_ch, tf_ch = _channels(scan, where, odom_topic, reference_topic, image_topic, tf_topic)

    bad: Counter = Counter()
    skipped: Counter = Counter()
    warnings: list[str] = []
    # Optional topics whose schema text does not parse are dropped with a warning, not fatal.
    ref_ch = _optional(decoders, ref_ch, warnings)
    tf_ch = _optional(decoders, tf_ch, warnings)

    stamps_a, header, poses_a = _odometry_track(scan, odom_ch, decoders, bad, skipped)
    if img_ch is None:
        frames = _odometry_frames(stamps_a, header, poses_a, frame_interval_s)
    else:
        frames = _image_frames(scan, img_ch, decoders, bad, skipped, warnings, stamps_a, poses_a, decode_images)
    reference = _reference_track(scan, ref_ch, reference_topic, decoders, bad, skipped)
    map_odom, map_odom_t = _first_map_to_odom(scan, tf_ch, decoders, bad)
    if reference is None and map_odom is not None:
        reference = {
            "topic": None,
            "stamps_ns": np.zeros(0, np.int64),
            "header_ns": np.zeros(0, np.int64),
            "poses": np.zeros((0, 3)),
        }
    if reference is not None:
        reference["map_to_odom"] = map_odom
        reference["map_to_odom_stamp_ns"] = map_odom_t

    topics = {odom_topic: len(stamps_a)}
    report: dict[str, object] = {
        "source": where,
        "scan": scan.report,
        "kind": "ros2",
        "frames": len(frames),
        "skipped": dict(sorted(skipped.items())),
        "frames_skipped": int(sum(skipped.values())),
        "warnings": warnings,
        "floorplan": "given" if plan is not None else "none",
        "odometry": odometry_summary(stamps_a, poses_a, np.asarray(header, dtype=np.int64)),
        "topics": topics,
        "frame_interval_s": frame_interval_s,
    }
    if bad:
        report["undecodable_messages"] = dict(bad)
    if reference is not None and reference["topic"]:
        topics[reference["topic"]] = int(len(reference["poses"]))
    for w in warnings[:20]:
        logger.warning(w)
    return Recording(frames, plan, report, {}, kind="ros2", reference=reference)


def _channels(
    scan: ScanResult,
    where: str,
    odom_topic: str,
    reference_topic: str | None,
    image_topic: str | None,
    tf_topic: str | None,
) -> tuple[RawChannel, RawChannel | None, RawChannel | None, RawChannel | None]:
    """The odometry, reference, image and TF channels (None: not asked for or, but for the required
    odometry and a named image topic, absent), their schemas checked."""
    cdr = ("cdr",)
    odom_ch = check_topic_schema(scan, odom_topic, ODOMETRY_SCHEMAS, cdr, where)
    if odom_ch is None:
        raise ReplayError(
            f"{where}: required odometry topic {odom_topic!r} (nav_msgs/msg/Odometry) is missing; "
            f"topics in the file: {', '.join(sorted(scan.topic_channels())) or 'none readable'}"
        )
    ref_ch = check_topic_schema(scan, reference_topic, REFERENCE_SCHEMAS, cdr, where) if reference_topic else None
    img_ch = check_topic_schema(scan, image_topic, IMAGE_SCHEMAS, cdr, where) if image_topic else None
    if image_topic and img_ch is None:
        raise ReplayError(f"{where}: image topic {image_topic!r} (sensor_msgs/msg/CompressedImage) is missing")
    tf_ch = check_topic_schema(scan, tf_topic, TF_SCHEMAS, cdr, where) if tf_topic else None
    return odom_ch, ref_ch, img_ch, tf_ch


def _odometry_track(
    scan: ScanResult, odom_ch: RawChannel, decoders: _Decoders, bad: Counter, skipped: Counter
) -> tuple[np.ndarray, list[int], np.ndarray]:
    """The accepted odometry poses: log stamps (N,), header stamps (N,), poses (N, 3); messages
    that do not parse, are not finite, repeat the last one or jump are skipped and counted."""
    stamps, header, poses = [], [], []
    last = None
    for m, msg in _decode_all(scan, odom_ch, decoders, bad):
        try:
            pose = _pose2(msg.pose.pose)
            hs = _stamp_ns(msg.header)
        except Exception:
            skipped["odometry_invalid"] += 1
            continue
        if not np.all(np.isfinite(pose)):
            skipped["odometry_not_finite"] += 1
            continue
        if last is not None:
            if m.log_time == stamps[-1] and hs == header[-1] and np.array_equal(pose, last):
                skipped["duplicate_message"] += 1
                continue
            if math.hypot(*(pose[:2] - last[:2])) > max_step(m.log_time - stamps[-1]):
                skipped["odometry_jump"] += 1
                continue
        stamps.append(m.log_time)
        header.append(hs)
        poses.append(pose)
        last = pose
    return np.asarray(stamps, dtype=np.int64), header, np.asarray(poses, dtype=np.float64).reshape(-1, 3)


def _odometry_frames(
    stamps_a: np.ndarray, header: list[int], poses_a: np.ndarray, frame_interval_s: float
) -> list[Frame]:
    """One frame per kept odometry message (see ``_decimate``), odometry since the previous one."""
    frames: list[Frame] = []
    keep = _decimate(stamps_a, frame_interval_s)
    for n, k in enumerate(keep):
        odo = None if n == 0 else Odometry(between(poses_a[keep[n - 1]], poses_a[k]))
        frames.append(Frame(n, int(stamps_a[k]), odo, None, None, None, poses_a[k], int(header[k])))
    return frames


def _image_frames(
    scan: ScanResult,
    img_ch: RawChannel,
    decoders: _Decoders,
    bad: Counter,
    skipped: Counter,
    warnings: list[str],
    stamps_a: np.ndarray,
    poses_a: np.ndarray,
    decode_images: bool,
) -> list[Frame]:
    """One frame per image inside the odometry's time span, the odometry pose interpolated at it."""
    frames: list[Frame] = []
    prev = None
    for m, msg in _decode_all(scan, img_ch, decoders, bad):
        t = m.log_time
        if len(stamps_a) == 0 or t < stamps_a[0] or t > stamps_a[-1]:
            skipped["no_odometry"] += 1
            continue
        pose = interpolate_poses(stamps_a, poses_a, t)[0]
        image = None
        if decode_images:
            try:
                data = bytes(msg.data)
            except Exception:
                data = b""
            reason, image = decode_image_bytes(data)
            if reason is not None:
                skipped[reason] += 1
                warnings.append(f"image at {t} ns: {reason.replace('_', ' ')}; frame skipped")
                continue
        odo = None if prev is None else Odometry(between(prev, pose))
        try:
            hs = _stamp_ns(msg.header)
        except Exception:
            hs = None
        frames.append(Frame(len(frames), int(t), odo, None, image, None, pose, hs))
        prev = pose
    return frames


def _reference_track(
    scan: ScanResult,
    ref_ch: RawChannel | None,
    reference_topic: str | None,
    decoders: _Decoders,
    bad: Counter,
    skipped: Counter,
) -> dict | None:
    """``{"topic", "stamps_ns", "header_ns", "poses"}`` of the finite reference poses, or None."""
    if ref_ch is None:
        return None
    r_t, r_h, r_p = [], [], []
    for m, msg in _decode_all(scan, ref_ch, decoders, bad):
        try:
            p = msg.pose.pose if hasattr(msg.pose, "pose") else msg.pose
            pose, hs = _pose2(p), _stamp_ns(msg.header)
        except Exception:
            skipped["reference_invalid"] += 1
            continue
        if np.all(np.isfinite(pose)):
            r_t.append(m.log_time)
            r_h.append(hs)
            r_p.append(pose)
    return {
        "topic": reference_topic,
        "stamps_ns": np.asarray(r_t, dtype=np.int64),
        "header_ns": np.asarray(r_h, dtype=np.int64),
        "poses": np.asarray(r_p).reshape(-1, 3),
    }


def _first_map_to_odom(
    scan: ScanResult, tf_ch: RawChannel | None, decoders: _Decoders, bad: Counter
) -> tuple[np.ndarray | None, int | None]:
    """The first finite ``map -> odom`` transform of the TF topic and its log time, or (None, None)."""
    if tf_ch is None:
        return None, None
    dec = decoders(tf_ch)
    for m in _messages(scan, tf_ch.topic):
        try:
            msg = dec(m.data)
            for tr in msg.transforms:
                if tr.header.frame_id.lstrip("/") == "map" and tr.child_frame_id.lstrip("/") == "odom":
                    t3, q = tr.transform.translation, tr.transform.rotation
                    cand = np.array([float(t3.x), float(t3.y), _yaw(q)])
                    if np.all(np.isfinite(cand)):
                        return cand, m.log_time
        except Exception:
            bad[tf_ch.topic] += 1
    return None, None


def _optional(decoders: _Decoders, channel: RawChannel | None, warnings: list[str]) -> RawChannel | None:
    """``channel`` if its decoder builds, else None with a warning."""
    if channel is None:
        return None
    try:
        decoders(channel)
        return channel
    except ReplayError as exc:
        warnings.append(f"{exc}; topic ignored")
        return None


def _decimate(stamps_ns: np.ndarray, interval_s: float) -> list[int]:
    """Indices of the frames kept: all, or one per ``interval_s`` (plus the last)."""
    if interval_s <= 0 or len(stamps_ns) < 2:
        return list(range(len(stamps_ns)))
    step = int(round(interval_s * 1e9))
    keep, nxt = [0], int(stamps_ns[0]) + step
    for k in range(1, len(stamps_ns)):
        if stamps_ns[k] >= nxt:
            keep.append(k)
            nxt = int(stamps_ns[k]) + step
    if keep[-1] != len(stamps_ns) - 1:
        keep.append(len(stamps_ns) - 1)
    return keep


def interp_track(stamps_ns: ArrayLike, poses: ArrayLike, query_ns: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Poses of a track at query times (inside its time span only): (mask (Q,), poses (Q, 3))."""
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    q = np.asarray(query_ns, dtype=np.int64)
    ok = (q >= stamps[0]) & (q <= stamps[-1]) if len(stamps) else np.zeros(len(q), bool)
    out = np.full((len(q), 3), np.nan)
    if ok.any():
        out[ok] = interpolate_poses(stamps, poses, q[ok])
    return ok, out
