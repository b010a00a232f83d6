"""ROS 2 bags: the nav2 recording's odometry, truncation, hostile CDR."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

from builders import DATA
from semtrack.errors import ReplayError
from semtrack.io.mcap_scan import scan_mcap

NAV2 = DATA / "nav2_turtlebot_depot" / "nav2_turtlebot.mcap"


@pytest.mark.skipif(not NAV2.exists(), reason="nav2 recording not available")
def test_nav2_odometry_counts_distance_duration():
    from semtrack.io.ros2 import read_ros2

    rec = read_ros2(NAV2)
    odo = rec.report["odometry"]
    assert odo["messages"] == 2639 and len(rec.frames) == 2639
    assert abs(odo["distance_m"] - 34.3) < 0.1
    assert abs(odo["duration_s"] - 97.4) < 0.1
    assert len(rec.reference["poses"]) == 135
    assert rec.reference["map_to_odom"] is not None
    assert rec.frames[0].odometry is None and rec.frames[1].odometry is not None
    steps = np.array([np.hypot(*f.odometry.delta[:2]) for f in rec.frames[1:]])
    assert abs(steps.sum() - odo["distance_m"]) < 1e-3
    with pytest.raises(ReplayError, match="'/wheel_odom'"):
        read_ros2(NAV2, odom_topic="/wheel_odom")
    with pytest.raises(ReplayError, match="unknown schema 'tf2_msgs/msg/TFMessage'"):
        read_ros2(NAV2, odom_topic="/tf")


@pytest.mark.skipif(not NAV2.exists(), reason="nav2 recording not available")
def test_nav2_truncated_is_an_error_or_partial():
    from semtrack.io.ros2 import read_ros2

    data = Path(NAV2).read_bytes()
    # the bag is one single chunk: cut it and nothing of /odom is readable
    with pytest.raises(ReplayError, match="/odom"):
        read_ros2(data[: len(data) // 2])


@pytest.mark.skipif(not NAV2.exists(), reason="nav2 recording not available")
def test_fuzz_ros2_cdr_decoding_without_crcs():
    """Hostile CDR: the bag rewritten without compression or CRCs, then bytes flipped, so damaged
    messages reach mcap_ros2's decoder. It returns or raises ReplayError, nothing else."""
    from mcap.writer import CompressionType, Writer

    from semtrack.io.ros2 import read_ros2

    scan = scan_mcap(NAV2)
    out = io.BytesIO()
    w = Writer(out, compression=CompressionType.NONE, enable_crcs=False, chunk_size=32 * 1024)
    w.start(profile="ros2")
    sid, cid = {}, {}
    keep = {c.id for c in scan.channels.values() if c.topic in ("/odom", "/amcl_pose", "/tf")}
    for c in sorted(scan.channels.values(), key=lambda c: c.id):
        if c.id in keep:
            s = scan.schemas[c.schema_id]
            if s.id not in sid:
                sid[s.id] = w.register_schema(s.name, s.encoding, s.data)
            cid[c.id] = w.register_channel(c.topic, c.message_encoding, sid[s.id])
    n = 0
    for m in scan.messages:
        if m.channel_id in cid and n < 1500:
            w.add_message(cid[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence)
            n += 1
    w.finish()
    data = out.getvalue()
    rng = np.random.default_rng(11)
    ok = 0
    for _ in range(10):
        bad = bytearray(data)
        for _ in range(int(rng.integers(1, 100))):
            bad[int(rng.integers(0, len(bad)))] ^= int(rng.integers(1, 256))
        try:
            rec = read_ros2(bytes(bad), validate_crcs=False)
        except ReplayError:
            continue
        ok += 1
        for f in rec.frames:
            assert f.odometry is None or np.all(np.isfinite(f.odometry.delta))
    assert ok >= 5
