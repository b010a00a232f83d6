"""Foxglove message schemas (JSON Schema) and builders from numpy data.

Encoding: schemas are written with MCAP schema encoding ``jsonschema`` and messages with message
encoding ``json`` (UTF-8, compact). Byte fields (image data, grid cells) are base64 strings whose
JSON Schema says ``"contentEncoding": "base64"``, which is how Foxglove knows to decode them.

Why JSON and not protobuf (``foxglove-schemas-protobuf`` is installed): JSON keeps semtrack's
recordings readable with nothing but ``json`` (a reader never needs generated code, and decoding
a hostile file is ``json.loads`` and nothing else), files are inspectable with ``mcap cat``, and
semtrack's own schemas (``semtrack.Odometry``, ``semtrack.RayObservation``) need no ``.proto``
compilation. The cost is size and speed on large messages, measured on the replay output
(``scripts/bench_replay.py``, one core, particle filter, 200 frames): writing every output frame
(estimate, 500 particles, scene rays, frame tree, a belief grid every 5th frame) costs about
1.5-2 ms per frame (152 frames/s with writing vs 206 for the tracker alone), so JSON is not what
limits the 50 frames/s target. The one heavy message, 500 particles, is built as a formatted string
(``encode_poses_in_frame``, ~0.5 ms); building the same ``PosesInFrame`` with the protobuf
classes took ~3.6 ms in Python (the wire size is ~2.4x smaller: 21 kB vs 49 kB before zstd).

Schema names are exactly Foxglove's (``foxglove.PoseInFrame``, ``foxglove.PosesInFrame``,
``foxglove.Grid``, ``foxglove.SceneUpdate``, ``foxglove.FrameTransform``,
``foxglove.CompressedImage``, ``foxglove.CameraCalibration``) so the files open in Foxglove's
3D and Image panels. Field names follow Foxglove's schema definitions.

Conventions: poses are planar ``(x, y, yaw)`` in metres and radians (``semtrack.geometry``);
3-D poses put them at ``z = 0`` with the quaternion of a rotation by ``yaw`` about +z. Times
are integer nanoseconds; Foxglove times are ``{"sec", "nsec"}``.
"""

from __future__ import annotations

import base64
import json
import math
from collections.abc import Iterable, Sequence
from typing import overload

import numpy as np
from numpy.typing import ArrayLike

from ..floorplan.model import Floorplan
from ..geometry import Grid
from ..types import Observation

#: What a JSON document decodes to.
JsonValue = dict | list | str | int | float | bool | None
#: A planar pose (x, y, yaw) as the message builders take it: a sequence or an array (first 3 used).
PoseLike = Sequence[float] | np.ndarray

# --------------------------------------------------------------------------- JSON Schema parts

_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}
_DURATION = {
    "type": "object",
    "title": "duration",
    "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
}
_VECTOR2 = {
    "type": "object",
    "title": "foxglove.Vector2",
    "properties": {"x": {"type": "number"}, "y": {"type": "number"}},
}
_VECTOR3 = {
    "type": "object",
    "title": "foxglove.Vector3",
    "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}},
}
_POINT3 = {
    "type": "object",
    "title": "foxglove.Point3",
    "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}},
}
_QUATERNION = {
    "type": "object",
    "title": "foxglove.Quaternion",
    "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}},
}
_POSE = {"type": "object", "title": "foxglove.Pose", "properties": {"position": _VECTOR3, "orientation": _QUATERNION}}
_COLOR = {
    "type": "object",
    "title": "foxglove.Color",
    "properties": {"r": {"type": "number"}, "g": {"type": "number"}, "b": {"type": "number"}, "a": {"type": "number"}},
}
_BYTES = {"type": "string", "contentEncoding": "base64"}
_NUMBERS = {"type": "array", "items": {"type": "number"}}


def _obj(title: str, description: str, **props: object) -> dict:
    return {"title": title, "description": description, "type": "object", "properties": props}


def _enum(title: str, *names: str) -> dict:
    return {"title": title, "oneOf": [{"title": n, "const": i} for i, n in enumerate(names)]}


_PACKED_ELEMENT_FIELD = _obj(
    "foxglove.PackedElementField",
    "A field present within each element in a byte array of packed elements.",
    name={"type": "string"},
    offset={"type": "integer", "minimum": 0},
    type=_enum(
        "foxglove.NumericType", "UNKNOWN", "UINT8", "INT8", "UINT16", "INT16", "UINT32", "INT32", "FLOAT32", "FLOAT64"
    ),
)
_LINE_PRIMITIVE = _obj(
    "foxglove.LinePrimitive",
    "A primitive representing a series of points connected by lines",
    type=_enum("foxglove.LineType", "LINE_STRIP", "LINE_LOOP", "LINE_LIST"),
    pose=_POSE,
    thickness={"type": "number", "minimum": 0},
    scale_invariant={"type": "boolean"},
    points={"type": "array", "items": _POINT3},
    color=_COLOR,
    colors={"type": "array", "items": _COLOR},
    indices={"type": "array", "items": {"type": "integer", "minimum": 0}},
)
_TEXT_PRIMITIVE = _obj(
    "foxglove.TextPrimitive",
    "A primitive representing a text label",
    pose=_POSE,
    billboard={"type": "boolean"},
    font_size={"type": "number"},
    scale_invariant={"type": "boolean"},
    color=_COLOR,
    text={"type": "string"},
)
_ARROW_PRIMITIVE = _obj(
    "foxglove.ArrowPrimitive",
    "A primitive representing an arrow",
    pose=_POSE,
    shaft_length={"type": "number"},
    shaft_diameter={"type": "number"},
    head_length={"type": "number"},
    head_diameter={"type": "number"},
    color=_COLOR,
)
_KEY_VALUE = _obj(
    "foxglove.KeyValuePair", "A key with its associated value", key={"type": "string"}, value={"type": "string"}
)
_SCENE_ENTITY = _obj(
    "foxglove.SceneEntity",
    "A visual element in a 3D scene",
    timestamp=_TIME,
    frame_id={"type": "string"},
    id={"type": "string"},
    lifetime=_DURATION,
    frame_locked={"type": "boolean"},
    metadata={"type": "array", "items": _KEY_VALUE},
    arrows={"type": "array", "items": _ARROW_PRIMITIVE},
    cubes={"type": "array", "items": {"type": "object"}},
    spheres={"type": "array", "items": {"type": "object"}},
    cylinders={"type": "array", "items": {"type": "object"}},
    lines={"type": "array", "items": _LINE_PRIMITIVE},
    triangles={"type": "array", "items": {"type": "object"}},
    texts={"type": "array", "items": _TEXT_PRIMITIVE},
    models={"type": "array", "items": {"type": "object"}},
)
_SCENE_ENTITY_DELETION = _obj(
    "foxglove.SceneEntityDeletion",
    "Command to remove previously published entities",
    timestamp=_TIME,
    type=_enum("foxglove.SceneEntityDeletionType", "MATCHING_ID", "ALL"),
    id={"type": "string"},
)

#: name -> JSON Schema of every schema semtrack writes.
SCHEMAS: dict[str, dict] = {
    "foxglove.CompressedImage": _obj(
        "foxglove.CompressedImage",
        "A compressed image",
        timestamp=_TIME,
        frame_id={"type": "string"},
        data=_BYTES,
        format={"type": "string", "description": "jpeg, png, webp or avif"},
    ),
    "foxglove.CameraCalibration": _obj(
        "foxglove.CameraCalibration",
        "Camera calibration parameters",
        timestamp=_TIME,
        frame_id={"type": "string"},
        width={"type": "integer", "minimum": 0},
        height={"type": "integer", "minimum": 0},
        distortion_model={"type": "string"},
        D=_NUMBERS,
        K=dict(_NUMBERS, minItems=9, maxItems=9),
        R=dict(_NUMBERS, minItems=9, maxItems=9),
        P=dict(_NUMBERS, minItems=12, maxItems=12),
    ),
    "foxglove.PoseInFrame": _obj(
        "foxglove.PoseInFrame",
        "A timestamped pose for an object or reference frame in 3D space",
        timestamp=_TIME,
        frame_id={"type": "string"},
        pose=_POSE,
    ),
    "foxglove.PosesInFrame": _obj(
        "foxglove.PosesInFrame",
        "An array of timestamped poses for an object or reference frame in 3D space",
        timestamp=_TIME,
        frame_id={"type": "string"},
        poses={"type": "array", "items": _POSE},
    ),
    "foxglove.FrameTransform": _obj(
        "foxglove.FrameTransform",
        "A transform between two reference frames in 3D space",
        timestamp=_TIME,
        parent_frame_id={"type": "string"},
        child_frame_id={"type": "string"},
        translation=_VECTOR3,
        rotation=_QUATERNION,
    ),
    "foxglove.Grid": _obj(
        "foxglove.Grid",
        "A 2D grid of data",
        timestamp=_TIME,
        frame_id={"type": "string"},
        pose=_POSE,
        column_count={"type": "integer", "minimum": 0},
        cell_size=_VECTOR2,
        row_stride={"type": "integer", "minimum": 0},
        cell_stride={"type": "integer", "minimum": 0},
        fields={"type": "array", "items": _PACKED_ELEMENT_FIELD},
        data=dict(_BYTES, description="Grid cell data, interpreted using `fields`, in row-major (y-major) order"),
    ),
    "foxglove.SceneUpdate": _obj(
        "foxglove.SceneUpdate",
        "An update to the entities displayed in a 3D scene",
        deletions={"type": "array", "items": _SCENE_ENTITY_DELETION},
        entities={"type": "array", "items": _SCENE_ENTITY},
    ),
    "semtrack.Odometry": _obj(
        "semtrack.Odometry",
        "Relative planar motion of the camera since the previous frame, expressed in the previous camera "
        "frame (dx forward, dy left, dyaw counter-clockwise), with its covariance, plus the integrated pose "
        "in the odometry frame (lets a reader bridge frames lost from a damaged file).",
        timestamp=_TIME,
        previous_timestamp={"oneOf": [_TIME, {"type": "null"}]},
        frame_id={"type": "string", "description": "odometry frame of `pose` (odom)"},
        child_frame_id={"type": "string", "description": "moving frame (camera)"},
        delta=_obj(
            "semtrack.Pose2",
            "dx, dy metres, dyaw radians",
            x={"type": ["number", "null"]},
            y={"type": ["number", "null"]},
            yaw={"type": ["number", "null"]},
        ),
        covariance={
            "oneOf": [dict(_NUMBERS, minItems=9, maxItems=9), {"type": "null"}],
            "description": "row-major 3x3 covariance of delta (x, y, yaw), or null for the default",
        },
        pose=_obj(
            "semtrack.Pose2",
            "x, y metres, yaw radians in frame_id",
            x={"type": ["number", "null"]},
            y={"type": ["number", "null"]},
            yaw={"type": ["number", "null"]},
        ),
    ),
    "semtrack.RayObservation": _obj(
        "semtrack.RayObservation",
        "One image's predicted rays: ray 0 is the image's left column; ray angles follow "
        "semtrack.types.ray_angles(num_rays, fov_deg).",
        timestamp=_TIME,
        frame_id={"type": "string"},
        fov_deg={"type": "number"},
        depth=dict(_NUMBERS, description="(R,) metres, Euclidean along each ray"),
        classes={"type": "array", "items": {"type": "string"}},
        sem_probs=dict(_NUMBERS, description="(R, C) row-major class probabilities"),
        room_types={"type": "array", "items": {"type": "string"}},
        room_probs={"oneOf": [_NUMBERS, {"type": "null"}]},
    ),
}

FOXGLOVE_SCHEMAS = tuple(n for n in SCHEMAS if n.startswith("foxglove."))
SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"

#: Byte cap on one JSON message a reader will parse (a hostile length cannot exhaust memory).
MAX_MESSAGE_BYTES = 64 * 2**20


def schema_bytes(name: str) -> bytes:
    """The JSON Schema of ``name`` as the bytes stored in an MCAP schema record (deterministic)."""
    return json.dumps(SCHEMAS[name], separators=(",", ":")).encode()


# --------------------------------------------------------------------------- encode / decode


@overload
def _clean(v: dict) -> dict: ...


@overload
def _clean(v: object) -> object: ...


def _clean(v: object) -> object:
    """Numpy scalars/arrays to JSON types; non-finite floats to None (JSON has no NaN)."""
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, np.ndarray):
        return _clean(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else None
    return v


def encode(msg: dict) -> bytes:
    """A message dict as compact JSON bytes. NaN and infinities become ``null``."""
    try:
        return json.dumps(msg, separators=(",", ":"), allow_nan=False).encode()
    except (TypeError, ValueError):
        return json.dumps(_clean(msg), separators=(",", ":"), allow_nan=False).encode()


def decode(data: bytes) -> JsonValue:
    """Parse one JSON message. Raises ValueError on anything that is not a JSON document."""
    if len(data) > MAX_MESSAGE_BYTES:
        raise ValueError(f"message of {len(data)} bytes exceeds {MAX_MESSAGE_BYTES}")
    return json.loads(bytes(data).decode("utf-8"))


def b64(data: bytes) -> str:
    return base64.b64encode(bytes(data)).decode("ascii")


def unb64(text: str) -> bytes:
    if not isinstance(text, str):
        raise ValueError("expected a base64 string")
    return base64.b64decode(text, validate=True)


# --------------------------------------------------------------------------- small parts


def time_msg(stamp_ns: int) -> dict:
    """Integer nanoseconds -> Foxglove time ``{"sec", "nsec"}`` (stamps are >= 0)."""
    stamp_ns = int(stamp_ns)
    return {"sec": stamp_ns // 1_000_000_000, "nsec": stamp_ns % 1_000_000_000}


def parse_time(t: object) -> int:
    """Foxglove time -> integer nanoseconds; raises ValueError if malformed."""
    if not isinstance(t, dict):
        raise ValueError(f"time must be an object, got {type(t).__name__}")
    sec, nsec = t.get("sec"), t.get("nsec", 0)
    if not (isinstance(sec, int) and isinstance(nsec, int)) or isinstance(sec, bool) or not 0 <= nsec < 10**9:
        raise ValueError(f"malformed time {t!r}")
    return sec * 1_000_000_000 + nsec


def yaw_to_quaternion(yaw: float) -> dict:
    """Quaternion of a rotation by ``yaw`` radians about +z."""
    h = 0.5 * float(yaw)
    return {"x": 0.0, "y": 0.0, "z": math.sin(h), "w": math.cos(h)}


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rotation about +z, radians in [-pi, pi)) of a quaternion; tilt is ignored."""
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (yaw + math.pi) % (2 * math.pi) - math.pi


def pose_msg(pose: PoseLike, z: float = 0.0, ndigits: int | None = None) -> dict:
    """Planar pose (x, y, yaw) -> ``foxglove.Pose`` at height ``z``."""
    x, y, yaw = (float(v) for v in pose[:3])
    q = yaw_to_quaternion(yaw)
    if ndigits is not None:
        x, y = round(x, ndigits), round(y, ndigits)
        q = {k: round(v, ndigits) for k, v in q.items()}
    return {"position": {"x": x, "y": y, "z": float(z)}, "orientation": q}


def parse_pose(p: dict) -> np.ndarray:
    """``foxglove.Pose`` dict -> (x, y, yaw); raises ValueError if malformed (values may be NaN)."""
    pos, q = p["position"], p["orientation"]
    vals = [
        _num(pos.get("x")),
        _num(pos.get("y")),
        _num(q.get("x", 0.0)),
        _num(q.get("y", 0.0)),
        _num(q.get("z")),
        _num(q.get("w")),
    ]
    if not all(math.isfinite(v) for v in vals):
        return np.array([vals[0], vals[1], math.nan])
    return np.array([vals[0], vals[1], quaternion_to_yaw(*vals[2:])])


def _num(v: object) -> float:
    """A JSON number (or null -> NaN); raises ValueError on anything else."""
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"expected a number, got {v!r:.40}")
    try:
        return float(v)
    except OverflowError:  # an integer beyond float range
        raise ValueError("number out of range") from None


# --------------------------------------------------------------------------- Foxglove messages


def pose_in_frame(stamp_ns: int, frame_id: str, pose: PoseLike, ndigits: int | None = None) -> dict:
    return {"timestamp": time_msg(stamp_ns), "frame_id": frame_id, "pose": pose_msg(pose, ndigits=ndigits)}


def poses_in_frame(stamp_ns: int, frame_id: str, poses: ArrayLike, ndigits: int | None = 4) -> dict:
    """(N, 3) planar poses -> ``foxglove.PosesInFrame`` (coordinates rounded to ``ndigits``)."""
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    xs = np.round(p[:, 0], ndigits) if ndigits is not None else p[:, 0]
    ys = np.round(p[:, 1], ndigits) if ndigits is not None else p[:, 1]
    qz, qw = np.sin(0.5 * p[:, 2]), np.cos(0.5 * p[:, 2])
    if ndigits is not None:
        qz, qw = np.round(qz, ndigits), np.round(qw, ndigits)
    out = [
        {"position": {"x": x, "y": y, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": z, "w": w}}
        for x, y, z, w in zip(xs.tolist(), ys.tolist(), qz.tolist(), qw.tolist())
    ]
    return {"timestamp": time_msg(stamp_ns), "frame_id": frame_id, "poses": out}


#: One pose in units of 1e-4 (JSON numbers such as ``12345e-4``: integer formatting is ~4x faster
#: than float formatting, and 0.1 mm is far below anything drawn).
_POSE_FMT = '{"position":{"x":%de-4,"y":%de-4,"z":0},"orientation":{"x":0,"y":0,"z":%de-4,"w":%de-4}}'


def encode_poses_in_frame(stamp_ns: int, frame_id: str, poses: ArrayLike) -> bytes:
    """The JSON bytes of a ``foxglove.PosesInFrame`` of planar poses (N, 3), coordinates rounded to
    0.1 mm, built several times faster than ``encode(poses_in_frame(...))`` (for many particles).
    Non-finite poses are dropped."""
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1) & np.all(np.abs(p[:, :2]) < 1e9, axis=1)]
    rows = np.column_stack([p[:, 0], p[:, 1], np.sin(0.5 * p[:, 2]), np.cos(0.5 * p[:, 2])])
    q = np.rint(rows * 1e4).astype(np.int64)
    body = ",".join([_POSE_FMT] * len(q)) % tuple(q.ravel().tolist()) if len(q) else ""
    head = json.dumps({"timestamp": time_msg(stamp_ns), "frame_id": frame_id}, separators=(",", ":"))[:-1]
    return (head + ',"poses":[' + body + "]}").encode()


def frame_transform(
    stamp_ns: int,
    parent: str,
    child: str,
    pose: PoseLike = (0.0, 0.0, 0.0),
    z: float = 0.0,
    rotation: dict | None = None,
) -> dict:
    """Transform placing ``child`` at planar ``pose`` in ``parent`` (or an explicit ``rotation``)."""
    p = pose_msg(pose, z=z)
    return {
        "timestamp": time_msg(stamp_ns),
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": p["position"],
        "rotation": rotation if rotation is not None else p["orientation"],
    }


#: Rotation from a camera body frame (x forward, y left, z up) to its optical frame
#: (z forward, x right, y down), as Foxglove's Image panel and calibration expect.
OPTICAL_ROTATION = {"x": -0.5, "y": 0.5, "z": -0.5, "w": 0.5}


def grid_msg(stamp_ns: int, frame_id: str, values: ArrayLike, grid: Grid, z: float = 0.0) -> dict:
    """(H, W) cell values on a ``semtrack.geometry.Grid`` -> ``foxglove.Grid`` of float32 cells.

    Row 0 of ``values`` is the bottom of the grid (smallest y), as in semtrack; Foxglove's grid
    data is row-major with rows along +y from ``pose``, so the layouts agree and no flip is needed.
    """
    v = np.ascontiguousarray(np.asarray(values, dtype="<f4"))
    if v.ndim != 2 or tuple(v.shape) != tuple(grid.shape):
        raise ValueError(f"grid values of shape {v.shape} do not match the grid's {tuple(grid.shape)}")
    h, w = v.shape
    return {
        "timestamp": time_msg(stamp_ns),
        "frame_id": frame_id,
        "pose": pose_msg((grid.origin_xy[0], grid.origin_xy[1], 0.0), z=z),
        "column_count": int(w),
        "cell_size": {"x": float(grid.resolution), "y": float(grid.resolution)},
        "row_stride": int(4 * w),
        "cell_stride": 4,
        "fields": [{"name": "belief", "offset": 0, "type": 7}],  # FLOAT32
        "data": b64(v.tobytes()),
    }


def compressed_image(stamp_ns: int, frame_id: str, data: bytes, fmt: str = "jpeg") -> dict:
    return {"timestamp": time_msg(stamp_ns), "frame_id": frame_id, "data": b64(data), "format": fmt}


def camera_calibration(stamp_ns: int, frame_id: str, width: int, height: int, fov_deg: float) -> dict:
    """A distortion-free pinhole calibration of horizontal field of view ``fov_deg``."""
    fx = width / (2.0 * math.tan(math.radians(fov_deg) / 2.0))
    cx, cy = width / 2.0, height / 2.0
    return {
        "timestamp": time_msg(stamp_ns),
        "frame_id": frame_id,
        "width": int(width),
        "height": int(height),
        "distortion_model": "plumb_bob",
        "D": [0.0] * 5,
        "K": [fx, 0.0, cx, 0.0, fx, cy, 0.0, 0.0, 1.0],
        "R": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        "P": [fx, 0.0, cx, 0.0, 0.0, fx, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    }


def _color(r: float, g: float, b: float, a: float = 1.0) -> dict:
    return {"r": float(r), "g": float(g), "b": float(b), "a": float(a)}


#: Colours of ray classes WALL, WINDOW, DOOR (and UNKNOWN), and of plan elements.
CLASS_COLORS = (_color(0.85, 0.85, 0.85), _color(0.2, 0.6, 1.0), _color(1.0, 0.55, 0.1), _color(0.5, 0.5, 0.5))


def _line(points: list[dict], color: dict, thickness: float = 0.05, kind: int = 2) -> dict:
    return {
        "type": kind,
        "pose": pose_msg((0.0, 0.0, 0.0)),
        "thickness": thickness,
        "scale_invariant": False,
        "points": points,
        "color": color,
        "colors": [],
        "indices": [],
    }


def _entity(
    stamp_ns: int,
    frame_id: str,
    eid: str,
    lines: Iterable[dict] = (),
    texts: Iterable[dict] = (),
    frame_locked: bool = False,
) -> dict:
    return {
        "timestamp": time_msg(stamp_ns),
        "frame_id": frame_id,
        "id": eid,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": frame_locked,
        "metadata": [],
        "arrows": [],
        "cubes": [],
        "spheres": [],
        "cylinders": [],
        "lines": list(lines),
        "triangles": [],
        "texts": list(texts),
        "models": [],
    }


def _p3(x: float, y: float, z: float = 0.0) -> dict:
    return {"x": round(float(x), 4), "y": round(float(y), 4), "z": float(z)}


def floorplan_entity(stamp_ns: int, plan: Floorplan, frame_id: str = "map") -> dict:
    """The plan as one ``foxglove.SceneEntity``: walls grey, windows blue, doors orange (LINE_LIST)."""
    walls = [p for w in plan.walls for p in (_p3(*w.a), _p3(*w.b))]
    lines = [_line(walls, CLASS_COLORS[0], 0.1)]
    wins = [p for o in plan.openings if o.kind == "window" for p in (_p3(*o.a, 0.01), _p3(*o.b, 0.01))]
    doors = [p for o in plan.openings if o.kind == "door" for p in (_p3(*o.a, 0.01), _p3(*o.b, 0.01))]
    if wins:
        lines.append(_line(wins, CLASS_COLORS[1], 0.14))
    if doors:
        lines.append(_line(doors, CLASS_COLORS[2], 0.14))
    texts: list[dict] = []
    for r in plan.rooms:
        c = np.mean(np.asarray(r.polygon, dtype=np.float64), axis=0)
        texts.append(
            {
                "pose": pose_msg((c[0], c[1], 0.0), z=0.05),
                "billboard": True,
                "font_size": 14.0,
                "scale_invariant": True,
                "color": _color(1, 1, 1, 0.8),
                "text": r.name or r.type,
            }
        )
    return _entity(stamp_ns, frame_id, "floorplan", lines, texts)


def rays_entity(
    stamp_ns: int,
    pose: PoseLike,
    depth: ArrayLike,
    angles: ArrayLike,
    labels: ArrayLike,
    frame_id: str = "map",
    eid: str = "rays",
) -> dict:
    """Rays from planar ``pose`` along ``angles`` (relative to the heading) with lengths ``depth``,
    coloured by class ``labels`` (one LINE_LIST per class)."""
    x, y, yaw = (float(v) for v in pose[:3])
    a = yaw + np.asarray(angles, dtype=np.float64)
    d = np.asarray(depth, dtype=np.float64)
    ex, ey = x + d * np.cos(a), y + d * np.sin(a)
    lab = np.asarray(labels)
    lines: list[dict] = []
    origin = _p3(x, y, 0.02)
    for k, color in enumerate(CLASS_COLORS):
        idx = np.flatnonzero(lab == k)
        if idx.size:
            pts: list[dict] = []
            for i in idx.tolist():
                pts += [origin, _p3(ex[i], ey[i], 0.02)]
            lines.append(_line(pts, color, 0.02))
    return _entity(stamp_ns, frame_id, eid, lines)


def scene_update(entities: Iterable[dict] = (), deletions: Iterable[dict] = ()) -> dict:
    return {"deletions": list(deletions), "entities": list(entities)}


# --------------------------------------------------------------------------- semtrack messages


def odometry_msg(
    stamp_ns: int,
    delta: ArrayLike,
    cov: ArrayLike | None = None,
    pose: ArrayLike = (0.0, 0.0, 0.0),
    previous_stamp_ns: int | None = None,
    frame_id: str = "odom",
    child_frame_id: str = "camera",
) -> dict:
    """``semtrack.Odometry``: ``delta`` (dx, dy, dyaw) since ``previous_stamp_ns`` in the previous
    camera frame, its (3, 3) covariance or None, and the integrated ``pose`` in ``frame_id``."""
    d = [float(v) for v in np.asarray(delta, dtype=np.float64).reshape(3)]
    p = [float(v) for v in np.asarray(pose, dtype=np.float64).reshape(3)]
    c = None if cov is None else [float(v) for v in np.asarray(cov, dtype=np.float64).reshape(9)]
    return _clean(
        {
            "timestamp": time_msg(stamp_ns),
            "previous_timestamp": None if previous_stamp_ns is None else time_msg(previous_stamp_ns),
            "frame_id": frame_id,
            "child_frame_id": child_frame_id,
            "delta": {"x": d[0], "y": d[1], "yaw": d[2]},
            "covariance": c,
            "pose": {"x": p[0], "y": p[1], "yaw": p[2]},
        }
    )


def parse_odometry(msg: dict) -> tuple[np.ndarray, np.ndarray | None, np.ndarray, int | None]:
    """``semtrack.Odometry`` -> (delta (3,), cov (3, 3) or None, pose (3,), previous stamp ns or None).
    Values may be NaN (null); structural problems raise ValueError."""
    d, p = msg["delta"], msg["pose"]
    delta = np.array([_num(d.get("x")), _num(d.get("y")), _num(d.get("yaw"))])
    pose = np.array([_num(p.get("x")), _num(p.get("y")), _num(p.get("yaw"))])
    c = msg.get("covariance")
    cov = None
    if c is not None:
        if not isinstance(c, list) or len(c) != 9:
            raise ValueError("covariance must be a list of 9 numbers or null")
        cov = np.array([_num(v) for v in c]).reshape(3, 3)
    prev = msg.get("previous_timestamp")
    return delta, cov, pose, (None if prev is None else parse_time(prev))


def ray_observation_msg(stamp_ns: int, obs: Observation, frame_id: str = "camera") -> dict:
    """``semtrack.RayObservation`` of a ``semtrack.types.Observation``."""
    from ..semantics import NUM_SEMANTIC_CLASSES, ROOM_TYPES, RayClass

    return {
        "timestamp": time_msg(stamp_ns),
        "frame_id": frame_id,
        "fov_deg": float(obs.fov_deg),
        "depth": obs.depth.tolist(),
        "classes": [RayClass(k).name.lower() for k in range(NUM_SEMANTIC_CLASSES)],
        "sem_probs": obs.sem_probs.reshape(-1).tolist(),
        "room_types": list(ROOM_TYPES),
        "room_probs": None if obs.room_probs is None else obs.room_probs.tolist(),
    }


def parse_ray_observation(msg: dict, max_rays: int = 4096) -> Observation:
    """``semtrack.RayObservation`` -> Observation. Raises ValueError / ObservationError if invalid."""
    from ..semantics import NUM_SEMANTIC_CLASSES, ROOM_TYPES

    depth, sem = msg["depth"], msg["sem_probs"]
    if not isinstance(depth, list) or not isinstance(sem, list) or not 2 <= len(depth) <= max_rays:
        raise ValueError("depth and sem_probs must be lists (2 to max_rays rays)")
    classes = msg.get("classes")
    if classes is not None and len(classes) != NUM_SEMANTIC_CLASSES:
        raise ValueError(f"expected {NUM_SEMANTIC_CLASSES} classes, got {len(classes)}")
    if len(sem) != len(depth) * NUM_SEMANTIC_CLASSES:
        raise ValueError(f"sem_probs has {len(sem)} values for {len(depth)} rays")
    room = msg.get("room_probs")
    room_types = msg.get("room_types")
    if room is not None:
        if room_types is not None and list(room_types) != list(ROOM_TYPES):
            raise ValueError("room_types differ from semtrack's ROOM_TYPES")
        room = np.array([_num(v) for v in room])
    fov = _num(msg.get("fov_deg"))
    return Observation(
        np.array([_num(v) for v in depth]),
        np.array([_num(v) for v in sem]).reshape(len(depth), NUM_SEMANTIC_CLASSES),
        room,
        fov,
    )
