"""Reading Indoor Location Competition 2.0 phone traces (``path_data_files/*.txt``).

A trace is UTF-8 text, one record a line, tab-separated:

* header lines start with ``#`` and hold ``key:value`` pairs (``startTime``, ``SiteID``,
  ``SiteName``, ``FloorId``, ``FloorName``, ``Brand``, ``Model``, ``AndroidName``, ``APILevel``,
  ``VersionName``...), and one line per sensor (``type:1 name:... vendor:... resolution:...``),
  kept in ``IlcTrace.sensors`` by Android sensor type; a trailing ``#\\tendTime:...`` too;
* data lines are ``unix_ms TYPE values...``. Read here (others are counted in ``other_types``):

  ==================================  ==================================================
  ``TYPE_WAYPOINT x y``               surveyed ground truth, metres in the floor-image
                                      frame (x right from the left edge, y up from the
                                      bottom edge)
  ``TYPE_ACCELEROMETER x y z [acc]``  m/s^2, device frame, gravity included
  ``TYPE_GYROSCOPE x y z [acc]``      rad/s, device frame
  ``TYPE_ROTATION_VECTOR x y z [acc]`` Android rotation vector (unit quaternion's vector
                                      part; w = sqrt(1 - x^2 - y^2 - z^2)): device ->
                                      world East-North-Up
  ``TYPE_MAGNETIC_FIELD x y z [acc]`` microtesla
  ``TYPE_*_UNCALIBRATED`` (6 values)  raw reading and bias estimate; read (accelerometer,
                                      gyroscope), not used by semtrack's dead reckoning
  ==================================  ==================================================

The trailing accuracy column is ignored. A line that cannot be read (too few columns, a number
that does not parse, NaN or infinity, a time that goes backwards) is skipped and reported in
``IlcTrace.bad_lines`` as (line number, reason), not fatal; a trace that has no waypoints, no
accelerometer or no rotation vector, or in which more than ``MAX_BAD_FRACTION`` of the data lines
are bad, raises one ``ReplayError`` naming the file and the first bad line.
"""

from __future__ import annotations

import logging
import math
import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ReplayError
from ..floorplan.model import Floorplan
from ..types import Odometry
from . import foxglove as fx
from .mcap_writer import RecordingWriter

logger = logging.getLogger(__name__)

#: Streams read, by line type: (field name of ``IlcTrace``, number of values).
STREAMS: dict[str, tuple[str, int]] = {
    "TYPE_WAYPOINT": ("waypoints", 2),
    "TYPE_ACCELEROMETER": ("accelerometer", 3),
    "TYPE_GYROSCOPE": ("gyroscope", 3),
    "TYPE_ROTATION_VECTOR": ("rotation_vector", 3),
    "TYPE_MAGNETIC_FIELD": ("magnetic_field", 3),
    "TYPE_ACCELEROMETER_UNCALIBRATED": ("accelerometer_uncalibrated", 6),
    "TYPE_GYROSCOPE_UNCALIBRATED": ("gyroscope_uncalibrated", 6),
}
#: Streams a trace must have to be dead-reckoned and scored.
REQUIRED = ("waypoints", "accelerometer", "rotation_vector")
#: More bad data lines than this fraction makes the trace unreadable.
MAX_BAD_FRACTION = 0.01
#: Largest trace read (bytes): the competition's longest walks are ~30 MB.
MAX_TRACE_BYTES = 512 * 2**20


@dataclass(frozen=True)
class Stream:
    """One sensor's samples: ``t_ms`` (N,) int64 unix milliseconds, ``values`` (N, K) float64."""

    t_ms: np.ndarray
    values: np.ndarray

    def __len__(self) -> int:
        return len(self.t_ms)

    @property
    def t_s(self) -> np.ndarray:
        """Seconds since the first sample of this stream, (N,) float64."""
        return (self.t_ms - self.t_ms[0]) * 1e-3 if len(self.t_ms) else np.zeros(0)


def _empty(k: int) -> Stream:
    return Stream(np.zeros(0, np.int64), np.zeros((0, k)))


@dataclass(frozen=True)
class IlcTrace:
    """An ILC 2.0 trace (see the module docstring). Waypoint values are (x, y) metres."""

    path: Path
    header: dict[str, str]
    sensors: dict[str, dict[str, str]]
    waypoints: Stream
    accelerometer: Stream
    gyroscope: Stream
    rotation_vector: Stream
    magnetic_field: Stream = field(default_factory=lambda: _empty(3))
    accelerometer_uncalibrated: Stream = field(default_factory=lambda: _empty(6))
    gyroscope_uncalibrated: Stream = field(default_factory=lambda: _empty(6))
    other_types: dict[str, int] = field(default_factory=dict)
    bad_lines: list[tuple[int, str]] = field(default_factory=list)
    data_lines: int = 0

    @property
    def start_ms(self) -> int:
        """The header's ``startTime``, else the first sample's time."""
        s = self.header.get("startTime", "")
        if s.isdigit():
            return int(s)
        firsts = [int(st.t_ms[0]) for st in (self.waypoints, self.accelerometer) if len(st)]
        return min(firsts) if firsts else 0

    def summary(self) -> dict[str, object]:
        """Counts per stream, the header, bad lines (count and the first five)."""
        return {
            "file": str(self.path),
            "header": dict(self.header),
            "samples": {name: len(getattr(self, name)) for name, _ in STREAMS.values()},
            "other_types": dict(self.other_types),
            "bad_lines": len(self.bad_lines),
            "first_bad_lines": [f"line {n}: {why}" for n, why in self.bad_lines[:5]],
        }


def read_ilc(path: str | os.PathLike[str], require: tuple[str, ...] = REQUIRED) -> IlcTrace:
    """Read an ILC 2.0 trace tolerantly (see the module docstring).

    :param require: streams that must have at least one sample (``ReplayError`` otherwise).
    :raises ReplayError: "<file>: <reason>" (with ``line N`` when a line is to blame).
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_TRACE_BYTES:
            raise ReplayError(f"{path}: {size} bytes, more than the {MAX_TRACE_BYTES} an ILC trace may have")
        raw = path.read_bytes()
    except OSError as exc:
        raise ReplayError(f"{path}: cannot read the trace: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ReplayError(f"{path}: line {line}: not UTF-8 text (an ILC trace is tab-separated text)") from None
    return parse_ilc(text, path, require)


def parse_ilc(text: str, path: str | os.PathLike[str] = "<trace>", require: tuple[str, ...] = REQUIRED) -> IlcTrace:
    """Parse the text of a trace; ``path`` only names it in messages (see ``read_ilc``)."""
    path = Path(path)
    header: dict[str, str] = {}
    sensors: dict[str, dict[str, str]] = {}
    times: dict[str, list[int]] = {name: [] for name, _ in STREAMS.values()}
    values: dict[str, list[list[float]]] = {name: [] for name, _ in STREAMS.values()}
    other: Counter[str] = Counter()
    bad: list[tuple[int, str]] = []
    data_lines = 0
    for n, line in enumerate(text.splitlines(), start=1):
        line = line.strip("\r\n")
        if not line.strip():
            continue
        if line.startswith("#"):
            _header_line(line, header, sensors)
            continue
        data_lines += 1
        cols = line.split("\t")
        if len(cols) < 2:
            bad.append((n, "not 'unix_ms<TAB>TYPE<TAB>values'"))
            continue
        kind = cols[1].strip()
        stream = STREAMS.get(kind)
        if stream is None:
            other[kind] += 1
            continue
        name, k = stream
        why = _data_line(cols, k, times[name], values[name])
        if why is not None:
            bad.append((n, f"{kind}: {why}"))
    st = {name: _stream(times[name], values[name], k) for name, k in STREAMS.values()}
    trace = IlcTrace(
        path,
        header,
        sensors,
        st["waypoints"],
        st["accelerometer"],
        st["gyroscope"],
        st["rotation_vector"],
        st["magnetic_field"],
        st["accelerometer_uncalibrated"],
        st["gyroscope_uncalibrated"],
        other_types=dict(sorted(other.items())),
        bad_lines=bad,
        data_lines=data_lines,
    )
    _check(trace, require)
    return trace


def _header_line(line: str, header: dict[str, str], sensors: dict[str, dict[str, str]]) -> None:
    pairs = {}
    for item in line.lstrip("#").split("\t"):
        key, sep, value = item.strip().partition(":")
        if sep and key:
            pairs[key] = value.strip()
    if "type" in pairs:
        sensors[pairs["type"]] = pairs
    else:
        header.update(pairs)


def _data_line(cols: list[str], k: int, times: list[int], values: list[list[float]]) -> str | None:
    """Append one sample; the reason when the line is bad."""
    if len(cols) < 2 + k:
        return f"expected {k} values, got {len(cols) - 2}"
    try:
        t = int(cols[0])
    except ValueError:
        return f"time {cols[0][:40]!r} is not an integer (unix milliseconds)"
    try:
        v = [float(c) for c in cols[2 : 2 + k]]
    except ValueError:
        return f"a value in {cols[2 : 2 + k]!r} is not a number"
    if not all(math.isfinite(x) for x in v):
        return f"values {v} are not finite"
    if times and t < times[-1]:
        return f"time {t} goes back from {times[-1]}"
    times.append(t)
    values.append(v)
    return None


def _stream(times: list[int], values: list[list[float]], k: int) -> Stream:
    if not times:
        return _empty(k)
    return Stream(np.asarray(times, dtype=np.int64), np.asarray(values, dtype=np.float64).reshape(-1, k))


def _check(trace: IlcTrace, require: tuple[str, ...]) -> None:
    bad = trace.bad_lines
    first = f"; first bad line {bad[0][0]}: {bad[0][1]}" if bad else ""
    if trace.data_lines and len(bad) > MAX_BAD_FRACTION * trace.data_lines:
        raise ReplayError(
            f"{trace.path}: line {bad[0][0]}: {bad[0][1]} ({len(bad)} of {trace.data_lines} data lines are bad, "
            f"more than {MAX_BAD_FRACTION:.0%}; not an intact ILC trace)"
        )
    for name in require:
        if not len(getattr(trace, name)):
            kind = next(key for key, (n, _) in STREAMS.items() if n == name)
            raise ReplayError(f"{trace.path}: no {kind} line{first or ' (is this an ILC 2.0 trace?)'}")
    if bad:
        logger.warning("%s: %d bad line(s) skipped%s", trace.path, len(bad), first)


# --------------------------------------------------------------------------- recording

#: The topic and schema of the IMU samples in a recording made from a trace.
IMU_TOPIC = "/imu"
IMU_SCHEMA = "semtrack.ImuSamples"
#: The metadata record's ``source`` in a recording made from a trace.
ILC_SOURCE = "ilc"

fx.SCHEMAS.setdefault(
    IMU_SCHEMA,
    {
        "title": IMU_SCHEMA,
        "description": "The phone's IMU samples since the previous frame (raw, device frame): accelerometer "
        "m/s^2 (gravity included), gyroscope rad/s, Android rotation vector (x, y, z of the device -> "
        "East-North-Up quaternion); each sample's time is `t_ms` milliseconds after `timestamp`.",
        "type": "object",
        "properties": {
            "timestamp": {"type": "object", "title": "time"},
            "frame_id": {"type": "string"},
            **{
                name: {
                    "type": "object",
                    "properties": {
                        "t_ms": {"type": "array", "items": {"type": "integer"}},
                        "values": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
                    },
                }
                for name in ("accelerometer", "gyroscope", "rotation_vector")
            },
        },
    },
)


def imu_message(trace: IlcTrace, stamp_ns: int, t0_ms: int, t1_ms: int) -> dict[str, object]:
    """``semtrack.ImuSamples`` of the samples with ``t0_ms < t <= t1_ms`` (unix ms), times relative
    to ``stamp_ns`` (the frame's time, unix ns)."""
    msg: dict[str, object] = {"timestamp": fx.time_msg(stamp_ns), "frame_id": "phone"}
    for name in ("accelerometer", "gyroscope", "rotation_vector"):
        s: Stream = getattr(trace, name)
        lo, hi = np.searchsorted(s.t_ms, [t0_ms, t1_ms], side="right")
        msg[name] = {
            "t_ms": [int(t) - stamp_ns // 1_000_000 for t in s.t_ms[lo:hi]],
            "values": [[round(float(v), 6) for v in row] for row in s.values[lo:hi]],
        }
    return msg


def waypoint_poses(trace: IlcTrace) -> np.ndarray:
    """(W, 3) waypoints as poses: (x, y) and, since the survey gives no heading, the direction of
    the leg towards the next waypoint (the last: of the leg that reaches it; 0 for one waypoint)."""
    xy = trace.waypoints.values
    d = np.diff(xy, axis=0)
    if len(d) == 0:
        return np.column_stack([xy, np.zeros(len(xy))])
    yaw = np.arctan2(d[:, 1], d[:, 0])
    return np.column_stack([xy, np.concatenate([yaw, yaw[-1:]])])


class IlcRecordingWriter(RecordingWriter):
    """A semtrack recording (``RecordingWriter``) with a ``/imu`` topic (``semtrack.ImuSamples``)."""

    def write_imu(self, stamp_ns: int, msg: dict[str, object]) -> None:
        """Write one ``semtrack.ImuSamples`` message (before the frame of the same time)."""
        self._out.write(IMU_TOPIC, IMU_SCHEMA, stamp_ns, msg, self.num_frames)


def write_ilc_recording(
    out: str | os.PathLike[str],
    trace: IlcTrace,
    frame_ms: np.ndarray,
    odometry: list[Odometry | None],
    plan: Floorplan | None = None,
    metadata: dict[str, object] | None = None,
) -> int:
    """Write a trace as a recording: one frame per ``frame_ms`` (unix ms, increasing) with its
    ``odometry``, ``/imu`` samples since the previous frame, and the waypoints as sparse ground
    truth (``/ground_truth`` on the frames at the waypoints' times, which must be among
    ``frame_ms``; heading as ``waypoint_poses``). Returns the number of frames."""
    frame_ms = np.asarray(frame_ms, dtype=np.int64)
    if len(frame_ms) != len(odometry) or len(frame_ms) == 0:
        raise ReplayError(f"{trace.path}: {len(frame_ms)} frame times for {len(odometry)} odometry increments")
    if np.any(np.diff(frame_ms) <= 0):
        raise ReplayError(f"{trace.path}: frame times must increase")
    wp = waypoint_poses(trace)
    wp_at = {int(t): k for k, t in enumerate(trace.waypoints.t_ms)}
    meta = {"source": ILC_SOURCE, "frames": len(frame_ms), "waypoints": len(wp), **(metadata or {})}
    with IlcRecordingWriter(out, plan, metadata=meta) as w:
        prev = int(frame_ms[0]) - 1
        for t, odo in zip(frame_ms, odometry):
            stamp = int(t) * 1_000_000
            w.write_imu(stamp, imu_message(trace, stamp, prev, int(t)))
            k = wp_at.get(int(t))
            w.write_frame(stamp, odometry=odo, ground_truth=wp[k] if k is not None else None)
            prev = int(t)
    return len(frame_ms)


def frame_times_ms(trace: IlcTrace, interval_ms: int = 200) -> np.ndarray:
    """Frame times (unix ms) of a recording made from ``trace``: every ``interval_ms`` from the
    first waypoint to the last, and every waypoint's time (so that each waypoint has its frame)."""
    if interval_ms <= 0:
        raise ReplayError(f"{trace.path}: the frame interval must be positive, got {interval_ms} ms")
    wt = trace.waypoints.t_ms
    if len(wt) == 0:
        raise ReplayError(f"{trace.path}: no TYPE_WAYPOINT line: nothing to start from or score against")
    grid = np.arange(int(wt[0]), int(wt[-1]) + 1, int(interval_ms), dtype=np.int64)
    return np.unique(np.concatenate([grid, wt]))
