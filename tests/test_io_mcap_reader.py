"""Reading recordings: round trip, order, schemas, absurd values, bad images and attachments, fuzzing,
the sample recording in logs/."""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
import pytest

from builders import make_recording, two_room_floorplan
from semtrack.errors import ReplayError
from semtrack.io import foxglove as fx
from semtrack.io.mcap_reader import read_recording
from semtrack.io.mcap_scan import scan_mcap
from semtrack.io.mcap_writer import JsonMcapWriter
from semtrack.types import Odometry


@pytest.fixture(scope="module")
def small():
    return make_recording()


def test_round_trip_in_memory(small):
    data, truth = small
    rec = read_recording(data)
    assert len(rec.frames) == len(truth) and rec.report["frames_skipped"] == 0
    assert rec.plan == two_room_floorplan() and rec.report["floorplan"] == "attachment"
    for f, (stamp, odo, obs, gt) in zip(rec.frames, truth):
        assert f.stamp_ns == stamp
        assert np.array_equal(f.ground_truth[:2], gt[:2]) and abs(f.ground_truth[2] - gt[2]) < 1e-12
        assert np.array_equal(f.observation.depth, obs.depth)  # JSON keeps float64 exactly
        assert np.array_equal(f.observation.sem_probs, obs.sem_probs)
        assert np.array_equal(f.observation.room_probs, obs.room_probs)
        if odo is None:
            assert f.odometry is None
        else:
            assert np.array_equal(f.odometry.delta, odo.delta) and np.array_equal(f.odometry.cov, odo.cov)
    assert rec.report["scan"]["complete"] and rec.report["scan"]["messages_lost"] == 0


def test_out_of_order_messages_are_sorted(small):
    from mcap.writer import Writer

    data, truth = small
    scan = scan_mcap(data)
    out = io.BytesIO()
    w = Writer(out)
    w.start()
    for s in sorted(scan.schemas.values(), key=lambda s: s.id):
        w.register_schema(s.name, s.encoding, s.data)
    for c in sorted(scan.channels.values(), key=lambda c: c.id):
        w.register_channel(c.topic, c.message_encoding, c.schema_id)
    w.add_attachment(0, 0, "floorplan.json", "application/json", scan.attachments["floorplan.json"])
    order = np.random.default_rng(3).permutation(len(scan.messages))
    for i in order:
        m = scan.messages[i]
        w.add_message(m.channel_id, m.log_time, m.data, m.publish_time, m.sequence)
    w.finish()
    rec = read_recording(out.getvalue())
    assert rec.report["out_of_order_messages"] > 0
    assert [f.stamp_ns for f in rec.frames] == [t[0] for t in truth]
    ref = read_recording(data)
    for a, b in zip(rec.frames, ref.frames):
        assert np.array_equal(a.observation.depth, b.observation.depth)


def test_missing_topic_and_unknown_schema_are_named(small):
    data, _ = small
    with pytest.raises(ReplayError, match="required topic '/vio/odom'"):
        read_recording(data, topics={"odometry": "/vio/odom"})
    out = io.BytesIO()
    with JsonMcapWriter(out) as w:
        w.write("/odom", "foxglove.PoseInFrame", 1, fx.pose_in_frame(1, "odom", (0, 0, 0)))
    with pytest.raises(ReplayError, match="unknown schema 'foxglove.PoseInFrame'"):
        read_recording(out.getvalue())
    with pytest.raises(ReplayError, match="not an MCAP file"):
        read_recording(b"hello world, not mcap")


def test_absurd_values_rejected_per_frame():
    def hook(k, kw):
        if k == 5:
            kw["odometry"] = _NanOdometry()
        if k == 9:
            kw["ground_truth"] = kw["ground_truth"] + np.array([1000.0, 0, 0])
        if k == 13:
            kw["odometry"] = Odometry(np.array([1000.0, 0.0, 0.0]))
        return kw

    data, truth = make_recording(hook=hook)
    rec = read_recording(data)
    sk = rec.report["skipped"]
    assert sk == {"odometry_not_finite": 1, "ground_truth_jump": 1, "odometry_jump": 1}
    assert len(rec.frames) == len(truth) - 3
    stamps = [f.stamp_ns for f in rec.frames]
    assert truth[5][0] not in stamps and truth[9][0] not in stamps and truth[13][0] not in stamps
    # the frame after the NaN frame is bridged from the integrated odometry poses
    after = rec.frames[stamps.index(truth[6][0])]
    assert after.odometry is not None and np.all(np.isfinite(after.odometry.delta))


class _NanOdometry:
    delta = np.array([math.nan, 0.0, 0.0])
    cov = None


def test_bad_images_skip_frames_with_a_count():
    def hook(k, kw):
        if k == 2:
            kw["image"] = b"definitely not a jpeg"
        if k == 4:
            kw["image"] = b""
        return kw

    data, truth = make_recording(num_frames=8, images=True, hook=hook)
    rec = read_recording(data)
    assert rec.report["skipped"] == {"image_undecodable": 1, "image_empty": 1}
    assert len(rec.frames) == 6
    assert any("image undecodable" in w for w in rec.report["warnings"])


def test_bad_attachment_is_reported_not_trusted():
    out = io.BytesIO()
    with JsonMcapWriter(out) as w:
        w.attach("floorplan.json", "application/json", b"\x80\x04\x95 pickle-ish bytes")
        w.write("/odom", "semtrack.Odometry", 1, fx.odometry_msg(1, (0, 0, 0)))
    rec = read_recording(out.getvalue())
    assert rec.plan is None and "floorplan_error" in rec.report and len(rec.frames) == 1


def test_fuzz_reader_never_raises_unhandled():
    """>= 200 seeded truncations and byte flips: the reader returns or raises ReplayError."""
    data, truth = make_recording(num_frames=24, frames_per_chunk=3)
    rng = np.random.default_rng(12345)
    outcomes = {"ok": 0, "replay_error": 0}
    for i in range(260):
        bad = bytearray(data)
        kind = i % 4
        if kind == 0:
            bad = bad[: int(rng.integers(0, len(data)))]
        elif kind == 1:
            for _ in range(int(rng.integers(1, 9))):
                bad[int(rng.integers(0, len(bad)))] ^= int(rng.integers(1, 256))
        elif kind == 2:
            a = int(rng.integers(0, len(bad)))
            bad[a : a + int(rng.integers(1, 64))] = bytes(rng.integers(0, 256, 64, dtype=np.uint8))[
                : len(bad[a : a + 64])
            ]
        else:
            bad = bad[: int(rng.integers(len(data) // 2, len(data)))]
            bad[int(rng.integers(0, len(bad)))] ^= 0xFF
        try:
            rec = read_recording(bytes(bad))
        except ReplayError:
            outcomes["replay_error"] += 1
            continue
        outcomes["ok"] += 1
        assert len(rec.frames) <= len(truth)
        for f in rec.frames:
            assert f.odometry is None or np.all(np.isfinite(f.odometry.delta))
            assert f.ground_truth is None or np.all(np.isfinite(f.ground_truth))
    assert outcomes["ok"] > 100


SAMPLE = Path(__file__).resolve().parent.parent / "logs" / "sample_walk.mcap"


@pytest.mark.skipif(not SAMPLE.exists(), reason="logs/sample_walk.mcap not generated")
def test_sample_recording_in_logs():
    assert SAMPLE.stat().st_size <= 5 * 2**20
    rec = read_recording(SAMPLE)
    assert len(rec.frames) == 200 and rec.report["frames_skipped"] == 0
    assert rec.plan is not None and rec.has_ground_truth
    assert rec.metadata["generator"] == "semtrack record" and rec.metadata["seed"] == "3"
    assert all(f.observation is not None and f.observation.num_rays == 40 for f in rec.frames)
