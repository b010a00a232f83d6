"""semtrack.io.ilc: the ILC 2.0 trace reader (real walks, bad lines, fatal damage) and the recording."""

from __future__ import annotations

import numpy as np
import pytest

from builders import DATA
from semtrack.errors import ReplayError
from semtrack.io.ilc import frame_times_ms, parse_ilc, read_ilc, waypoint_poses

WALKS = sorted((DATA / "ilc2020_site1_F1" / "path_data_files").glob("*.txt"))

HEAD = "#\tstartTime:1000\n#\tSiteID:s\tFloorName:F1\n#\ttype:1\tname:Acc\tvendor:V\n"


def _trace(lines: list[str]) -> str:
    return HEAD + "\n".join(lines) + "\n"


def _samples(n: int = 200) -> list[str]:
    out = ["1000\tTYPE_WAYPOINT\t1.0\t2.0"]
    for k in range(n):
        t = 1000 + 20 * k
        out += [
            f"{t}\tTYPE_ACCELEROMETER\t0.1\t0.2\t9.8\t3",
            f"{t}\tTYPE_ROTATION_VECTOR\t0.0\t0.0\t0.1\t3",
            f"{t}\tTYPE_GYROSCOPE\t0.0\t0.0\t0.01\t3",
            f"{t}\tTYPE_WIFI\tssid\tbssid\t-50\t2412\t0",
        ]
    return out + [f"{1000 + 20 * n}\tTYPE_WAYPOINT\t3.0\t2.0"]


@pytest.mark.parametrize("path", WALKS, ids=lambda p: p.stem)
def test_real_walks_read_whole(path):
    t = read_ilc(path)
    assert not t.bad_lines and t.header["FloorName"] == "F1" and t.header["Model"] == "PBCM10"
    assert len(t.waypoints) >= 13 and len(t.accelerometer) == len(t.rotation_vector) >= 3000
    assert t.accelerometer_uncalibrated.values.shape[1] == 6 and "1" in t.sensors and "TYPE_WIFI" in t.other_types
    assert np.all(np.diff(t.accelerometer.t_ms) >= 0)
    g = np.linalg.norm(t.accelerometer.values, axis=1).mean()
    assert 9.0 < g < 10.6  # m/s^2, gravity included
    x, y = t.waypoints.values.T
    assert (0 < x).all() and (x < 240).all() and (0 < y).all() and (y < 177).all()


def test_bad_lines_are_reported_not_fatal():
    lines = _samples()
    lines[3] = "1060\tTYPE_ACCELEROMETER\tnan\t0.2\t9.8\t3"
    lines[7] = "1080\tTYPE_ACCELEROMETER\t0.1"
    lines[11] = "abc\tTYPE_GYROSCOPE\t0.0\t0.0\t0.0\t3"
    t = parse_ilc(_trace(lines), "walk.txt")
    reasons = dict(t.bad_lines)
    assert len(t.bad_lines) == 3 and len(t.accelerometer) == 200 and len(t.gyroscope) == 197 and t.start_ms == 1000
    assert "not finite" in next(iter(reasons.values()))
    assert t.summary()["bad_lines"] == 3 and t.summary()["first_bad_lines"][0].startswith("line ")


def test_fatal_damage_is_one_error_naming_file_and_line():
    with pytest.raises(ReplayError, match=r"^walk\.txt: no TYPE_WAYPOINT line"):
        parse_ilc(_trace([s for s in _samples() if "WAYPOINT" not in s]), "walk.txt")
    lines = _samples()
    lines[1:40] = [f"{2000 + k}\tTYPE_ACCELEROMETER\tNaN\t0\t0\t3" for k in range(39)]
    with pytest.raises(ReplayError, match=r"^walk\.txt: line \d+: TYPE_ACCELEROMETER: values .* not finite .* bad"):
        parse_ilc(_trace(lines), "walk.txt")


def test_binary_and_missing_files(tmp_path):
    p = tmp_path / "b.txt"
    p.write_bytes(b"#\tstartTime:1\n\xff\xfe\x00")
    with pytest.raises(ReplayError, match=r"b\.txt: line 2: not UTF-8"):
        read_ilc(p)
    with pytest.raises(ReplayError, match=r"nope\.txt: cannot read"):
        read_ilc(tmp_path / "nope.txt")


def test_frames_hold_every_waypoint_and_poses_face_the_next_leg():
    t = parse_ilc(_trace(_samples()), "walk.txt")
    f = frame_times_ms(t, 300)
    assert f[0] == 1000 and f[-1] == 5000 and set(t.waypoints.t_ms) <= set(f) and np.all(np.diff(f) > 0)
    assert waypoint_poses(t)[:, 2] == pytest.approx([0.0, 0.0])
