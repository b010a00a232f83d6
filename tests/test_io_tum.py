"""TUM trajectory files: round trip, malformed rows, atomic writes, SE(2) projection, association."""

from __future__ import annotations

import os

import numpy as np
import pytest

from builders import DATA
from semtrack.errors import SemtrackError
from semtrack.geometry import between
from semtrack.io.tum import (
    TumFormatError,
    TumTrajectory,
    associate,
    parse_tum,
    project_to_se2,
    quat_xyzw_to_rotmat,
    read_tum,
    se2_to_tum,
    write_tum,
)

TUM_RGBD = DATA / "tum_rgbd_trajectories"


def _random_traj(n=20, seed=0) -> TumTrajectory:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return TumTrajectory(1.5e9 + np.cumsum(rng.uniform(0.01, 0.1, n)), rng.normal(size=(n, 3)), q)


def test_round_trip(tmp_path):
    traj = _random_traj()
    path = write_tum(tmp_path / "t.txt", traj)
    back = read_tum(path)
    np.testing.assert_allclose(back.stamps_s, traj.stamps_s, atol=1e-9, rtol=0)
    np.testing.assert_allclose(back.positions_xyz, traj.positions_xyz, atol=1e-9)
    np.testing.assert_allclose(back.quats_xyzw, traj.quats_xyzw, atol=1e-8)
    assert path.read_text().startswith("# timestamp tx ty tz qx qy qz qw\n")


def test_comments_blank_lines_and_sorting():
    text = "# header\n\n2.0 0 0 0 0 0 0 1\n  # indented comment\n1.0 1 2 3 0 0 0 1\n"
    t = parse_tum(text)
    assert t.stamps_s.tolist() == [1.0, 2.0]
    assert t.positions_xyz[0].tolist() == [1, 2, 3]
    assert parse_tum(text, sort=False).stamps_s.tolist() == [2.0, 1.0]


@pytest.mark.parametrize(
    "row, words",
    [
        ("1.0 0 0 0 0 0 1", ["line 2", "expected 8 values", "found 7"]),
        ("1.0 0 0 0 0 0 0 1 5", ["line 2", "found 9"]),
        ("1.0 0 zero 0 0 0 0 1", ["line 2", "ty is not a number", "'zero'"]),
        ("1.0 0 0 nan 0 0 0 1", ["line 2", "tz is nan"]),
        ("1.0 0 0 0 0 0 0 inf", ["line 2", "qw is inf"]),
        ("1.0 0 0 0 0 0 0 0", ["line 2", "unit quaternion"]),
    ],
)
def test_malformed_rows_name_file_and_line(tmp_path, row, words):
    path = tmp_path / "bad.txt"
    path.write_text("0.5 0 0 0 0 0 0 1\n" + row + "\n")
    with pytest.raises(TumFormatError) as exc:
        read_tum(path)
    msg = str(exc.value)
    assert str(path) in msg
    for w in words:
        assert w in msg
    assert isinstance(exc.value, SemtrackError)


def test_empty_and_missing_files(tmp_path):
    (tmp_path / "empty.txt").write_text("# nothing\n\n")
    with pytest.raises(TumFormatError, match="no poses"):
        read_tum(tmp_path / "empty.txt")
    with pytest.raises(TumFormatError, match="no such"):
        read_tum(tmp_path / "missing.txt")
    (tmp_path / "bin.txt").write_bytes(b"\xff\xfe\x00\x01")
    with pytest.raises(TumFormatError, match="not a text file"):
        read_tum(tmp_path / "bin.txt")


def test_atomic_write_replaces_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "out.txt"
    write_tum(path, _random_traj(5))
    write_tum(path, _random_traj(7, seed=1))
    assert len(read_tum(path)) == 7
    assert os.listdir(tmp_path) == ["out.txt"]
    bad = _random_traj(3)
    bad.positions_xyz[1, 0] = np.nan
    with pytest.raises(TumFormatError, match="NaN"):
        write_tum(path, bad)
    assert len(read_tum(path)) == 7  # the good file survives a refused write


def _rot(axis, ang):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(ang) * K + (1 - np.cos(ang)) * K @ K


def _mat_to_quat(R):
    # Shepperd's method, (x, y, z, w)
    w = np.sqrt(max(0.0, 1 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = np.copysign(np.sqrt(max(0.0, 1 + R[0, 0] - R[1, 1] - R[2, 2])) / 2, R[2, 1] - R[1, 2])
    y = np.copysign(np.sqrt(max(0.0, 1 - R[0, 0] + R[1, 1] - R[2, 2])) / 2, R[0, 2] - R[2, 0])
    z = np.copysign(np.sqrt(max(0.0, 1 - R[0, 0] - R[1, 1] + R[2, 2])) / 2, R[1, 0] - R[0, 1])
    return np.array([x, y, z, w])


def test_projection_recovers_planar_motion_in_a_tilted_world():
    """A planar walk seen by an optical-frame camera (z forward, y down), in a world frame tilted
    by 20 deg: the projection recovers the walk's relative SE(2) motions."""
    rng = np.random.default_rng(3)
    n = 50
    yaw = np.cumsum(rng.normal(0, 0.2, n))
    xy = np.cumsum(np.column_stack([np.cos(yaw), np.sin(yaw)]) * 0.3, axis=0)
    poses2 = np.column_stack([xy, yaw])
    tilt = _rot([1, 2, 0.5], np.deg2rad(20))
    # Camera optical frame -> planar body: forward z_cam = x_body, right x_cam = -y_body, down y_cam = -z_body.
    cam_to_body = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)
    pos, quats = [], []
    for x, y, th in poses2:
        R_body = _rot([0, 0, 1], th)
        pos.append(tilt @ np.array([x, y, 1.4]))
        quats.append(_mat_to_quat(tilt @ R_body @ cam_to_body))
    traj = TumTrajectory(np.arange(n) * 0.1, np.array(pos), np.array(quats))
    np.testing.assert_allclose(
        quat_xyzw_to_rotmat(traj.quats_xyzw[0]), tilt @ _rot([0, 0, 1], yaw[0]) @ cam_to_body, atol=1e-9
    )
    _, p = project_to_se2(traj)
    np.testing.assert_allclose(between(p[:-1], p[1:]), between(poses2[:-1], poses2[1:]), atol=1e-9)


def test_se2_to_tum_round_trip(tmp_path):
    poses = np.array([[0, 0, 0], [1, 0.5, 1.0], [2, -1, -2.5]])
    traj = se2_to_tum([0, 1, 2], poses)
    back = read_tum(write_tum(tmp_path / "p.txt", traj))
    _, p = project_to_se2(back, up="z", forward="x", origin="world")
    np.testing.assert_allclose(p, poses, atol=1e-8)


def test_associate_nearest_one_to_one():
    a = np.array([0.0, 0.1, 0.2, 0.3, 1.0])
    b = np.array([0.005, 0.095, 0.101, 0.31, 0.5])
    ia, ib = associate(a, b, max_diff_s=0.02)
    assert ia.tolist() == [0, 1, 3] and ib.tolist() == [0, 2, 3]


def test_reads_real_tum_rgbd_file():
    t = read_tum(TUM_RGBD / "freiburg1_xyz-groundtruth.txt")
    assert len(t) == 3000
    assert 1.0 < t.path_length_m() < 20.0
