"""Reading semtrack recordings: frames assembled from a tolerant scan, checked, images decoded.

``read_recording`` walks the file with ``semtrack.io.mcap_scan.scan_mcap`` (so a truncated or
damaged file yields what is intact), checks the schema of every topic it uses, decodes messages
as JSON only (never pickle, never eval) and assembles frames per log time; bad frames are dropped
and counted by reason. The layout it reads is in ``semtrack.io.recording_format``.
"""

from __future__ import annotations

import json
import logging
from collections import Counter
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field
from typing import TypeGuard

import numpy as np

from ..errors import ReplayError, SemtrackError
from ..floorplan.io import floorplan_from_dict
from ..floorplan.model import Floorplan
from ..geometry import between
from ..types import Frame, Odometry
from . import foxglove as fx
from .mcap_scan import RawChannel, RawMessage, ScanResult, Source, scan_mcap
from .recording_format import DEFAULT_TOPICS, FLOORPLAN_ATTACHMENT, ROLE_SCHEMAS

logger = logging.getLogger(__name__)

#: Frames are rejected when the camera moves more than this between two frames (metres),
#: plus MAX_SPEED_MPS times the time between them (long gaps after lost chunks).
MAX_STEP_M = 5.0
MAX_SPEED_MPS = 3.0

#: The roles whose messages make a frame (ground truth alone does not).
_FRAME_ROLES = ("odometry", "rays", "image")


@dataclass
class Recording:
    """Frames of a recording, its plan (attachment or given) and the reader's report.

    ``report["skipped"]`` counts frames dropped, by reason; ``report["scan"]`` what the file walk
    lost (truncation, damaged chunks); ``report["warnings"]`` human-readable notes.
    """

    frames: list[Frame]
    plan: Floorplan | None
    report: dict
    metadata: dict[str, str] = field(default_factory=dict)
    kind: str = "semtrack"
    reference: dict | None = None  # ROS 2 inputs: {"stamps_ns", "poses", "topic"} of a reference track

    @property
    def has_ground_truth(self) -> bool:
        return bool(self.frames) and all(f.ground_truth is not None for f in self.frames)


def max_step(dt_ns: int | None) -> float:
    """The largest plausible camera motion between two frames ``dt_ns`` apart, metres."""
    dt = 0.0 if dt_ns is None else max(0.0, dt_ns * 1e-9)
    return MAX_STEP_M + MAX_SPEED_MPS * dt


def check_topic_schema(
    scan: ScanResult, topic: str, expected: tuple[str, ...], encodings: tuple[str, ...], where: str
) -> RawChannel | None:
    """The channel of ``topic`` (None if absent); ReplayError if its schema is not one of ``expected``."""
    ch = scan.topic_channels().get(topic)
    if ch is None:
        return None
    s = scan.schemas.get(ch.schema_id)
    name = s.name if s else f"<schema id {ch.schema_id} missing>"
    if s is None or name not in expected:
        raise ReplayError(
            f"{where}: topic {topic!r} has unknown schema {name!r}; semtrack reads {' or '.join(expected)} there"
        )
    if ch.message_encoding not in encodings:
        raise ReplayError(
            f"{where}: topic {topic!r} uses message encoding {ch.message_encoding!r}; "
            f"semtrack reads {' or '.join(encodings)}"
        )
    return ch


def source_name(source: Source) -> str:
    """How messages name a source: its path, or ``<bytes>``."""
    return "<bytes>" if isinstance(source, (bytes, bytearray, memoryview)) else str(source)


def read_recording(
    source: Source,
    topics: Mapping[str, str] | None = None,
    plan: Floorplan | None = None,
    *,
    require: Collection[str] = ("odometry",),
    decode_images: bool = True,
    validate_crcs: bool = True,
    scan: ScanResult | None = None,
    max_frames: int | None = None,
) -> Recording:
    """Read a semtrack recording tolerantly (see the module docstring).

    :param source: path or bytes of an MCAP file.
    :param topics: role -> topic overrides of ``DEFAULT_TOPICS``.
    :param plan: a Floorplan that replaces the ``floorplan.json`` attachment.
    :param require: roles whose topic must exist (ReplayError naming the topic otherwise).
    :param scan: the file's ``scan_mcap`` result, when the caller has it already.
    :param max_frames: stop after this many accepted frames.
    :raises ReplayError: not MCAP, a required topic missing, an unknown schema on a used topic.
    """
    where = source_name(source)
    topics = {**DEFAULT_TOPICS, **(topics or {})}
    scan = scan if scan is not None else scan_mcap(source, validate_crcs=validate_crcs)
    roles = _channel_roles(scan, topics, require, where)

    skipped: Counter = Counter()
    warnings: list[str] = []
    report = {"scan": scan.report, "skipped": skipped, "warnings": warnings, "source": where}
    groups = _group_messages(scan, roles, topics, report, skipped)
    frames = _FrameAssembler(decode_images, warnings)
    for t in sorted(groups):
        g = groups[t]
        if not any(r in g for r in _FRAME_ROLES):
            continue
        if max_frames is not None and len(frames.frames) >= max_frames:
            break
        reason = frames.add(t, g)
        if reason is not None:
            skipped[reason] += 1

    attached = _attached_plan(scan, where, report, warnings)
    report["floorplan"] = "given" if plan is not None else ("attachment" if attached is not None else "none")
    meta = scan.metadata.get("semtrack", {})
    _finish_report(report, scan, frames, skipped, meta, where)
    return Recording(frames.frames, plan if plan is not None else attached, report, meta)


def _channel_roles(scan: ScanResult, topics: Mapping[str, str], require: Collection[str], where: str) -> dict[int, str]:
    """Channel id -> role of every channel on a topic the reader uses, after checking its schema."""
    chans: dict[str, RawChannel] = {}
    for role in ("odometry", "rays", "image", "calibration", "ground_truth"):
        ch = check_topic_schema(scan, topics[role], (ROLE_SCHEMAS[role],), ("json",), where)
        if ch is None and role in require:
            present = sorted(scan.topic_channels())
            raise ReplayError(
                f"{where}: required topic {topics[role]!r} ({ROLE_SCHEMAS[role]}) is missing; "
                f"topics in the file: {', '.join(present) or 'none readable'}"
            )
        if ch is not None:
            chans[role] = ch
    by_cid = {}
    for role, ch in chans.items():
        for c in scan.channels.values():  # every channel id of that topic
            if c.topic == ch.topic:
                by_cid[c.id] = role
    return by_cid


def _group_messages(
    scan: ScanResult, roles: Mapping[int, str], topics: Mapping[str, str], report: dict, skipped: Counter
) -> dict[int, dict[str, dict]]:
    """Log time -> role -> decoded JSON message, in log time order (stable: file order breaks
    ties); counts messages out of order, undecodable and duplicated."""
    msgs: list[RawMessage] = [m for m in scan.messages if m.channel_id in roles]
    out_of_order = sum(1 for a, b in zip(msgs, msgs[1:]) if b.log_time < a.log_time)
    msgs.sort(key=lambda m: m.log_time)
    report["out_of_order_messages"] = out_of_order
    undecodable: Counter = Counter()
    groups: dict[int, dict[str, dict]] = {}
    for m in msgs:
        role = roles[m.channel_id]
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
    return groups


def _attached_plan(scan: ScanResult, where: str, report: dict, warnings: list[str]) -> Floorplan | None:
    """The ``floorplan.json`` attachment, or None (an unusable one is reported, not trusted)."""
    blob = scan.attachments.get(FLOORPLAN_ATTACHMENT)
    if blob is None:
        if "attachments_damaged" in scan.report:
            report["floorplan_error"] = "attachment damaged"
        return None
    try:
        return floorplan_from_dict(json.loads(blob.decode("utf-8")), where=f"{where}:{FLOORPLAN_ATTACHMENT}")
    except Exception as exc:  # FloorplanError, JSON errors
        report["floorplan_error"] = str(exc)
        warnings.append(f"the floorplan attachment is unusable: {exc}")
        return None


def _finish_report(
    report: dict, scan: ScanResult, frames: _FrameAssembler, skipped: Counter, meta: Mapping[str, str], where: str
) -> None:
    """Frame counts, odometry bridging, damage warnings (logged) and frames lost against the
    count the ``semtrack`` metadata record promises."""
    info = frames.info
    report["frames"] = len(frames.frames)
    report["odometry_bridged"] = info["odometry_bridged"]
    if info["odometry_gap_unbridged"]:
        report["odometry_gap_unbridged"] = info["odometry_gap_unbridged"]
    report["skipped"] = dict(sorted(skipped.items()))
    report["frames_skipped"] = int(sum(skipped.values()) - skipped.get("duplicate_message", 0))
    warnings = report["warnings"]
    if scan.report.get("truncated") or scan.report.get("chunks_damaged"):
        warnings.append(
            f"{where}: damaged file: {scan.report['chunks_damaged']} damaged chunk(s), "
            f"{scan.report['bytes_unreadable']} bytes unreadable"
            + (" (truncated)" if scan.report.get("truncated") else "")
        )
    for w in warnings:
        logger.warning(w)
    if "frames" in meta and str(meta["frames"]).isdigit():
        report["frames_expected"] = int(meta["frames"])
        report["frames_lost"] = max(0, report["frames_expected"] - len(frames.frames) - report["frames_skipped"])


def _finite(a: np.ndarray | None) -> TypeGuard[np.ndarray]:
    return a is not None and bool(np.all(np.isfinite(a)))


class _FrameAssembler:
    """Builds frames from the messages of one log time each, checking each frame against the last
    accepted one (odometry since it, plausible motion, plausible ground truth)."""

    def __init__(self, decode_images: bool, warnings: list[str]):
        self.decode_images = decode_images
        self.warnings = warnings
        self.info: Counter = Counter()  # odometry_bridged, odometry_gap_unbridged
        self.frames: list[Frame] = []
        self.last_t: int | None = None
        self.last_pose: np.ndarray | None = None
        self.last_gt: np.ndarray | None = None
        self.last_gt_t: int | None = None
        self.step_dt: list[int] = []

    def add(self, t: int, g: Mapping[str, dict]) -> str | None:
        """Accept the frame of log time ``t`` (None) or give the reason it is rejected."""
        fr = self._assemble(t, g)
        if isinstance(fr, str):
            return fr
        if self.last_t is not None:
            self.step_dt.append(t - self.last_t)
        self.frames.append(fr)
        self.last_t = t
        if fr.odom_pose is not None:
            self.last_pose = fr.odom_pose
        if fr.ground_truth is not None:
            self.last_gt, self.last_gt_t = fr.ground_truth, t
        return None

    def _assemble(self, t: int, g: Mapping[str, dict]) -> Frame | str:
        """The frame, or the reason it is rejected."""
        first = not self.frames
        odometry = odom_pose = observation = image = gt = None
        if "odometry" in g:
            reason, odometry, odom_pose = self._odometry(t, g["odometry"], first)
            if reason is not None:
                return reason
        elif not first:
            return "odometry_missing"
        if "rays" in g:
            try:
                observation = fx.parse_ray_observation(g["rays"])
            except (ValueError, KeyError, TypeError, AttributeError, SemtrackError):
                return "observation_invalid"
        if "image" in g and self.decode_images:
            reason, image = _decode_image(g["image"])
            if reason is not None:
                self.warnings.append(f"frame at {t} ns: {reason.replace('_', ' ')}; frame skipped")
                return reason
        if "ground_truth" in g:
            reason, gt = self._ground_truth(t, g["ground_truth"])
            if reason is not None:
                return reason
        return Frame(len(self.frames), t, odometry, observation, image, gt, odom_pose)

    def _odometry(self, t: int, msg: dict, first: bool) -> tuple[str | None, Odometry | None, np.ndarray | None]:
        """(reason, None, None) or (None, the odometry since the last accepted frame — None for the
        first frame —, the integrated odometry pose or None)."""
        try:
            delta, cov, parsed_pose, prev = fx.parse_odometry(msg)
        except (ValueError, KeyError, TypeError, AttributeError):
            return "odometry_invalid", None, None
        odom_pose = parsed_pose if _finite(parsed_pose) else None
        last_t = self.last_t
        if first or last_t is None:  # last_t is set once a frame is accepted
            return None, None, odom_pose
        limit = max_step(t - last_t)

        def sane(d: np.ndarray | None) -> bool:
            return _finite(d) and float(np.hypot(d[0], d[1])) <= limit

        if prev is not None and prev == self.last_t:
            if not (_finite(delta) and (cov is None or _finite(cov))):
                return "odometry_not_finite", None, None
            if not sane(delta):
                return "odometry_jump", None, None
        else:
            reason, delta, cov = self._bridge(t - last_t, delta, cov, odom_pose, sane)
            if reason is not None:
                return reason, None, None
        try:
            return None, Odometry(delta, cov if (cov is None or _finite(cov)) else None), odom_pose
        except SemtrackError:
            return "odometry_invalid", None, None

    def _bridge(
        self,
        dt: int,
        delta: np.ndarray,
        cov: np.ndarray | None,
        odom_pose: np.ndarray | None,
        sane: Callable[[np.ndarray | None], bool],
    ) -> tuple[str | None, np.ndarray, np.ndarray | None]:
        """The frame before this one was lost or rejected: bridge the gap with the integrated
        odometry poses; if that is impossible or absurd (the lost frame carried the absurd motion),
        keep this frame's own increment and drop the lost frame's motion.
        Returns (reason or None, delta, cov)."""
        last_pose = self.last_pose
        bridged = between(last_pose, odom_pose) if (odom_pose is not None and last_pose is not None) else None
        if bridged is not None and sane(bridged):
            if cov is not None and _finite(cov) and self.step_dt:
                cov = cov * max(1.0, dt / float(np.median(self.step_dt[:50])))
            self.info["odometry_bridged"] += 1
            return None, bridged, cov
        if sane(delta):
            self.info["odometry_gap_unbridged"] += 1
            return None, delta, cov
        return ("odometry_jump" if _finite(delta) else "odometry_not_finite"), delta, cov

    def _ground_truth(self, t: int, msg: dict) -> tuple[str | None, np.ndarray | None]:
        """(reason, None) or (None, the true pose), rejecting a jump from the last accepted one."""
        try:
            gt = fx.parse_pose(msg["pose"])
        except (ValueError, KeyError, TypeError, AttributeError):
            return "ground_truth_invalid", None
        if not _finite(gt):
            return "ground_truth_not_finite", None
        if (
            self.last_gt is not None
            and self.last_gt_t is not None
            and float(np.hypot(*(gt[:2] - self.last_gt[:2]))) > max_step(t - self.last_gt_t)
        ):
            return "ground_truth_jump", None
        return None, gt


def _decode_image(msg: dict) -> tuple[str | None, np.ndarray | None]:
    """(reason, None) or (None, image) for a ``foxglove.CompressedImage`` message dict."""
    try:
        data = fx.unb64(msg["data"])
    except (ValueError, KeyError, TypeError):
        return "image_undecodable", None
    return decode_image_bytes(data)


def decode_image_bytes(data: bytes) -> tuple[str | None, np.ndarray | None]:
    """(reason, None) or (None, RGB image) for compressed image bytes (JPEG, PNG, WebP)."""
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
    return None, np.ascontiguousarray(img[..., ::-1])  # OpenCV decodes to BGR
