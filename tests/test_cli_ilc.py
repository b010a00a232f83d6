"""semtrack import ilc / import geojson --floor-info / replay of a phone walk, end to end."""

from __future__ import annotations

import json

import pytest

from builders import DATA
from semtrack.cli import main
from semtrack.io.mcap_reader import read_recording
from semtrack.io.mcap_scan import scan_mcap

ILC = DATA / "ilc2020_site1_F1"
WALK = ILC / "path_data_files" / "5dd9efa7c5b77e0006b17367.txt"


@pytest.mark.slow
def test_import_floor_and_walk_then_replay(tmp_path, capsys):
    floor, walk, out, m = (tmp_path / n for n in ("floor.json", "walk.mcap", "out.mcap", "m.json"))
    assert (
        main(
            [
                "import",
                "geojson",
                str(ILC / "geojson_map.json"),
                "--floor-info",
                str(ILC / "floor_info.json"),
                "-o",
                str(floor),
            ]
        )
        == 0
    )
    assert main(["import", "ilc", str(WALK), "-o", str(walk)]) == 0
    assert "13 waypoints" in capsys.readouterr().out
    scan = scan_mcap(walk)
    assert {"/imu", "/odom", "/ground_truth"} <= set(scan.topic_channels())
    rec = read_recording(walk)
    assert rec.metadata["start"] == "ground_truth" and sum(f.ground_truth is not None for f in rec.frames) == 13
    assert main(["replay", str(walk), "--plan", str(floor), "-o", str(out), "--json", str(m)]) == 0
    metrics = json.loads(m.read_text())
    for key in ("waypoint_error_m", "pdr_waypoint_error_m"):
        assert set(metrics[key]) >= {"mean", "median", "p90"} and metrics[key]["n"] == 13


def test_import_ilc_bad_trace_is_one_error(tmp_path, capsys):
    bad = tmp_path / "walk.txt"
    bad.write_text("#\tstartTime:1\n1\tTYPE_ACCELEROMETER\t0\t0\t9.8\n")
    assert main(["import", "ilc", str(bad), "-o", str(tmp_path / "w.mcap")]) != 0
    err = capsys.readouterr().err
    assert "walk.txt: no TYPE_WAYPOINT line" in err and "Traceback" not in err
