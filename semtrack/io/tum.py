"""TUM trajectory files (``timestamp tx ty tz qx qy qz qw``) and their projection to SE(2).

Format (Sturm et al. 2012, also evo's ``tum`` format): one pose per line, eight numbers separated
by white space: a timestamp in seconds, a position in metres and an orientation quaternion in
(x, y, z, w) order; lines starting with ``#`` and blank lines are comments. A malformed row stops
reading with a ``TumFormatError`` that names the file, the line and what is wrong with it.

SE(2) helpers: ``project_to_se2`` turns a 3-D trajectory into (x, y, yaw) on its floor plane
(robust to a world frame whose z is only roughly up, as in TUM RGB-D), ``se2_to_tum`` writes
planar poses back (z = 0, yaw about +z, body x forward), ``associate`` pairs two trajectories'
timestamps.
"""

from __future__ import annotations

import io as _io
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from ..errors import SemtrackError
from ..geometry import wrap_angle

#: Columns of a TUM row.
TUM_COLUMNS = ("timestamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw")


class TumFormatError(SemtrackError, ValueError):
    """A TUM trajectory file is malformed; the message names the file and the line."""


@dataclass(frozen=True)
class TumTrajectory:
    """A 3-D trajectory.

    :param stamps_s: (N,) timestamps, seconds (float64).
    :param positions_xyz: (N, 3) positions, metres.
    :param quats_xyzw: (N, 4) unit orientation quaternions in TUM's (x, y, z, w) order.
    """

    stamps_s: np.ndarray
    positions_xyz: np.ndarray
    quats_xyzw: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.stamps_s)
        if self.positions_xyz.shape != (n, 3) or self.quats_xyzw.shape != (n, 4):
            raise TumFormatError(
                f"TumTrajectory: shapes stamps {self.stamps_s.shape}, positions {self.positions_xyz.shape}, "
                f"quaternions {self.quats_xyzw.shape} do not agree (expected (N,), (N, 3), (N, 4))"
            )

    def __len__(self) -> int:
        return len(self.stamps_s)

    @property
    def rotations(self) -> np.ndarray:
        """(N, 3, 3) rotation matrices body -> world."""
        return quat_xyzw_to_rotmat(self.quats_xyzw)

    def path_length_m(self) -> float:
        """Summed 3-D step length, metres."""
        return float(np.linalg.norm(np.diff(self.positions_xyz, axis=0), axis=1).sum()) if len(self) > 1 else 0.0

    def subset(self, index: slice | Sequence[int] | np.ndarray) -> TumTrajectory:
        """The poses at ``index`` (a slice, integer indices or a boolean mask)."""
        return TumTrajectory(self.stamps_s[index], self.positions_xyz[index], self.quats_xyzw[index])


# ----------------------------------------------------------------------------- reading / writing
def read_tum(path: str | os.PathLike[str], sort: bool = True, unit_tolerance: float = 1e-2) -> TumTrajectory:
    """Read a TUM trajectory file.

    :param path: file path.
    :param sort: sort the poses by timestamp (stable); files written by recorders are sometimes
        out of order. With ``sort=False`` the file order is kept.
    :param unit_tolerance: quaternions whose norm is within this of 1 are renormalised; others
        (e.g. all zeros) are an error.
    :raises TumFormatError: naming the file and the 1-based line for a row with the wrong number
        of columns, a value that is not a number, a NaN or infinite value, a quaternion that is not
        a unit quaternion, or a file without any pose.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except FileNotFoundError:
        raise TumFormatError(f"{path}: no such TUM trajectory file") from None
    except UnicodeDecodeError as exc:
        raise TumFormatError(f"{path}: not a text file ({exc.reason} at byte {exc.start})") from None
    return parse_tum(text, name=str(path), sort=sort, unit_tolerance=unit_tolerance)


def parse_tum(text: str, name: str = "<string>", sort: bool = True, unit_tolerance: float = 1e-2) -> TumTrajectory:
    """Parse the text of a TUM trajectory file; ``name`` is used in error messages."""
    rows: list[list[float]] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.replace(",", " ").split()
        if len(parts) != 8:
            raise TumFormatError(
                f"{name}, line {lineno}: expected 8 values (timestamp tx ty tz qx qy qz qw), "
                f"found {len(parts)}: {_clip(s)!r}"
            )
        vals = []
        for col, tok in zip(TUM_COLUMNS, parts):
            try:
                v = float(tok)
            except ValueError:
                raise TumFormatError(f"{name}, line {lineno}: {col} is not a number: {tok!r}") from None
            if not math.isfinite(v):
                raise TumFormatError(f"{name}, line {lineno}: {col} is {tok} (must be finite)")
            vals.append(v)
        qn = math.sqrt(sum(v * v for v in vals[4:]))
        if abs(qn - 1.0) > unit_tolerance:
            raise TumFormatError(
                f"{name}, line {lineno}: quaternion (qx qy qz qw) has norm {qn:.4g}, expected a unit quaternion"
            )
        rows.append(vals)
    if not rows:
        raise TumFormatError(f"{name}: no poses (only comments or blank lines)")
    arr = np.asarray(rows, dtype=np.float64)
    if sort:
        arr = arr[np.argsort(arr[:, 0], kind="stable")]
    quats = arr[:, 4:8] / np.linalg.norm(arr[:, 4:8], axis=1, keepdims=True)
    return TumTrajectory(arr[:, 0].copy(), arr[:, 1:4].copy(), quats)


def format_tum(traj: TumTrajectory, header: str | None = None) -> str:
    """The text of a TUM file for ``traj`` (timestamps with 9 decimals: nanoseconds survive)."""
    buf = _io.StringIO()
    if header:
        for line in header.splitlines():
            buf.write(f"# {line}\n")
    for t, p, q in zip(traj.stamps_s, traj.positions_xyz, traj.quats_xyzw):
        buf.write(f"{t:.9f} {p[0]:.9f} {p[1]:.9f} {p[2]:.9f} {q[0]:.9f} {q[1]:.9f} {q[2]:.9f} {q[3]:.9f}\n")
    return buf.getvalue()


def write_tum(
    path: str | os.PathLike[str], traj: TumTrajectory, header: str | None = "timestamp tx ty tz qx qy qz qw"
) -> Path:
    """Write ``traj`` to ``path`` atomically (temporary file in the same folder, then a rename)."""
    from ..atomic import write_atomic

    if not (
        np.all(np.isfinite(traj.stamps_s))
        and np.all(np.isfinite(traj.positions_xyz))
        and np.all(np.isfinite(traj.quats_xyzw))
    ):
        raise TumFormatError(f"{path}: refusing to write a trajectory with NaN or infinite values")
    path = Path(path)
    write_atomic(path, format_tum(traj, header).encode())
    return path


def _clip(s: str, n: int = 80) -> str:
    return s if len(s) <= n else s[: n - 3] + "..."


# ----------------------------------------------------------------------------- rotations
def quat_xyzw_to_rotmat(q: ArrayLike) -> np.ndarray:
    """(..., 4) quaternions (x, y, z, w) -> (..., 3, 3) rotation matrices."""
    qa = np.asarray(q, dtype=np.float64)
    qn = qa / np.linalg.norm(qa, axis=-1, keepdims=True)
    x, y, z, w = qn[..., 0], qn[..., 1], qn[..., 2], qn[..., 3]
    r = np.empty(qn.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - z * w)
    r[..., 0, 2] = 2 * (x * z + y * w)
    r[..., 1, 0] = 2 * (x * y + z * w)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - x * w)
    r[..., 2, 0] = 2 * (x * z - y * w)
    r[..., 2, 1] = 2 * (y * z + x * w)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def yaw_to_quat_xyzw(yaw_rad: ArrayLike) -> np.ndarray:
    """(...,) yaw about +z -> (..., 4) quaternions (x, y, z, w)."""
    h = np.asarray(yaw_rad, dtype=np.float64) / 2
    z = np.zeros_like(h)
    return np.stack([z, z, np.sin(h), np.cos(h)], axis=-1)


# ----------------------------------------------------------------------------- SE(2)
#: Body axes by name, for ``project_to_se2``.
_AXES = {"x": (1, 0, 0), "-x": (-1, 0, 0), "y": (0, 1, 0), "-y": (0, -1, 0), "z": (0, 0, 1), "-z": (0, 0, -1)}


def _axis(a: str | ArrayLike) -> np.ndarray:
    if isinstance(a, str):
        if a not in _AXES:
            raise SemtrackError(f"unknown axis {a!r}; expected one of {', '.join(_AXES)} or a 3-vector")
        return np.asarray(_AXES[a], dtype=np.float64)
    v = np.asarray(a, dtype=np.float64).reshape(3)
    n = np.linalg.norm(v)
    if not n > 0:
        raise SemtrackError(f"axis {a!r} has zero length")
    return v / n


def floor_up_vector(traj: TumTrajectory, up: str | ArrayLike = "auto", body_up: str | ArrayLike = "-y") -> np.ndarray:
    """The world 'up' direction (unit 3-vector) of a trajectory's floor plane.

    :param up: ``"auto"``: the mean over the trajectory of the body's ``body_up`` axis in the
        world (a handheld or head-worn camera is held roughly upright, so this is the floor normal
        even when the world frame's z is not vertical, as in TUM RGB-D); an axis name such as
        ``"z"`` (gravity-aligned VIO world frames) or a 3-vector.
    :param body_up: the body axis that points roughly up (``"-y"`` for camera optical frames:
        x right, y down, z forward).
    """
    if isinstance(up, str) and up == "auto":
        u = (traj.rotations @ _axis(body_up)).mean(axis=0)
        n = np.linalg.norm(u)
        if n < 0.3:
            raise SemtrackError(
                "cannot estimate the floor normal: the body's up axis varies too much; "
                "pass up='z' or an explicit vector"
            )
        return u / n
    return _axis(up)


def project_to_se2(
    traj: TumTrajectory,
    up: str | ArrayLike = "auto",
    forward: str | ArrayLike = "z",
    body_up: str | ArrayLike = "-y",
    origin: str = "first",
) -> tuple[np.ndarray, np.ndarray]:
    """Project a 3-D trajectory onto its floor plane as SE(2) poses.

    The floor plane is normal to ``floor_up_vector(traj, up, body_up)``; its x axis is the first
    pose's ``forward`` axis projected onto the plane (so the first pose has yaw 0 when
    ``origin="first"``), its y axis completes a right-handed frame with 'up'. The heading is the
    direction of the body's ``forward`` axis projected onto the plane.

    :param forward: body axis that looks forward (``"z"`` for camera optical frames, ``"x"`` for
        robot/IMU body frames).
    :param origin: ``"first"`` puts the first pose at (0, 0, 0); ``"world"`` keeps the world
        origin (positions projected on the plane through the world origin).
    :returns: (stamps_s (N,), poses (N, 3) = x, y metres, yaw radians).
    """
    u = floor_up_vector(traj, up, body_up)
    f = traj.rotations @ _axis(forward)  # N, 3 forward directions in the world
    f0 = f[0] - (f[0] @ u) * u
    if np.linalg.norm(f0) < 1e-6:  # first pose looks straight up/down: use any direction
        f0 = np.cross(u, [1.0, 0, 0]) if abs(u[0]) < 0.9 else np.cross(u, [0, 1.0, 0])
    e1 = f0 / np.linalg.norm(f0)
    e2 = np.cross(u, e1)
    p = traj.positions_xyz - (traj.positions_xyz[0] if origin == "first" else 0.0)
    xy = np.stack([p @ e1, p @ e2], axis=1)
    yaw = np.arctan2(f @ e2, f @ e1)
    if origin == "first":
        yaw = wrap_angle(yaw - yaw[0])
    return traj.stamps_s.copy(), np.column_stack([xy, yaw])


def se2_to_tum(stamps_s: ArrayLike, poses: ArrayLike, z: float = 0.0) -> TumTrajectory:
    """Planar poses (N, 3) as a TUM trajectory: position (x, y, z), yaw about +z, body x forward."""
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise SemtrackError(f"se2_to_tum: poses must be (N, 3), got {p.shape}")
    stamps = np.asarray(stamps_s, dtype=np.float64)
    xyz = np.column_stack([p[:, :2], np.full(len(p), float(z))])
    return TumTrajectory(stamps, xyz, yaw_to_quat_xyzw(p[:, 2]))


def associate(
    stamps_a: ArrayLike, stamps_b: ArrayLike, max_diff_s: float = 0.02, offset_s: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Pair timestamps of two sorted trajectories: for each stamp of ``a`` the nearest stamp of
    ``b`` (shifted by ``offset_s``) within ``max_diff_s``, one-to-one (TUM's ``associate.py`` rule).

    :returns: index arrays (ia, ib) of equal length, increasing.
    """
    a = np.asarray(stamps_a, dtype=np.float64)
    b = np.asarray(stamps_b, dtype=np.float64) + offset_s
    if len(a) == 0 or len(b) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    j = np.clip(np.searchsorted(b, a), 1, len(b) - 1)
    j = np.where(np.abs(b[j - 1] - a) <= np.abs(b[j] - a), j - 1, j)
    if len(b) == 1:
        j = np.zeros_like(j)
    d = np.abs(b[j] - a)
    ok = d <= max_diff_s
    ia, ib, d = np.flatnonzero(ok), j[ok], d[ok]
    # One-to-one: when several a's share a b, keep the closest.
    order = np.lexsort((d, ib))
    first = np.ones(len(order), bool)
    first[1:] = ib[order][1:] != ib[order][:-1]
    keep = np.sort(order[first])
    return ia[keep], ib[keep]
