"""evo (a test dependency) agrees with semtrack: APE of the exported TUM files, and ``evo_ape mcap`` on
the ROS 2 output (``/estimate`` and ``/ground_truth`` as geometry_msgs/msg/PoseStamped CDR), both
equal semtrack's trajectory RMSE (ATE, unaligned, map frame) within 1e-3 m."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

evo = pytest.importorskip("evo")  # evo needs Python >= 3.11; the test extra installs it there

EVO_APE = Path(sys.executable).parent / "evo_ape"


@pytest.fixture(scope="module")
def replayed(tmp_path_factory):
    from builders import asymmetric_plan
    from semtrack.runs import record, replay

    d = tmp_path_factory.mktemp("evo")
    record(d / "walk.mcap", plan=asymmetric_plan(), seed=2, num_frames=60)
    m = replay(
        d / "walk.mcap",
        d / "out.mcap",
        method="particle",
        seed=0,
        progress=False,
        tum_prefix=d / "run.",
        ros2_path=d / "out.ros2.mcap",
    )
    return d, m


def _evo_ape(home: Path, *args: str) -> float:
    """RMSE printed by the evo_ape command (no alignment: evo's default, and right for map-frame
    localisation)."""
    env = {**os.environ, "HOME": str(home)}  # evo writes its settings under ~/.evo
    out = subprocess.run(
        [str(EVO_APE), *args, "--no_warnings"], capture_output=True, text=True, env=env, timeout=120, check=True
    ).stdout
    assert "(not aligned)" in out
    return float(re.search(r"rmse\s+([0-9.eE+-]+)", out).group(1))


def test_evo_python_api_on_the_tum_files(replayed):
    from evo.core import metrics, sync
    from evo.tools import file_interface

    d, m = replayed
    ate = m["sequential"]["ate_rmse_m"]
    ref = file_interface.read_tum_trajectory_file(str(d / "run.groundtruth.tum"))
    est = file_interface.read_tum_trajectory_file(str(d / "run.estimate.tum"))
    ref, est = sync.associate_trajectories(ref, est)
    assert ref.num_poses == est.num_poses == m["frames"]
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    assert abs(ape.get_statistic(metrics.StatisticsType.rmse) - ate) < 1e-3


@pytest.mark.skipif(not EVO_APE.exists(), reason="evo_ape not installed beside this Python")
def test_evo_ape_tum_and_mcap_match_semtracks_ate(replayed, tmp_path):
    d, m = replayed
    ate = m["sequential"]["ate_rmse_m"]
    assert m["frames"] == 60 and ate > 0
    tum = _evo_ape(tmp_path, "tum", str(d / "run.groundtruth.tum"), str(d / "run.estimate.tum"))
    ros = _evo_ape(tmp_path, "mcap", str(d / "out.ros2.mcap"), "/ground_truth", "/estimate")
    assert abs(tum - ate) < 1e-3 and abs(ros - ate) < 1e-3


def test_the_ros2_output_is_pose_stamped_cdr(replayed):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    d, m = replayed
    with open(d / "out.ros2.mcap", "rb") as f:
        r = make_reader(f, decoder_factories=[DecoderFactory()])
        assert r.get_header().profile == "ros2"
        seen = {}
        for schema, channel, _, msg in r.iter_decoded_messages():
            assert schema.name == "geometry_msgs/msg/PoseStamped" and channel.message_encoding == "cdr"
            assert msg.header.frame_id == "map"
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
    assert seen == {"/estimate": 60, "/ground_truth": 60}
