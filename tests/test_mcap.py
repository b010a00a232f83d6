"""MCAP recordings: Foxglove schemas, writer/reader round trip, damaged and hostile input, ROS 2."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from builders import DATA, two_room_floorplan
from semtrack.errors import ReplayError
from semtrack.geometry import Grid, compose
from semtrack.io import foxglove as fx
from semtrack.io.mcap_files import (
    JsonMcapWriter,
    RecordingWriter,
    read_recording,
    scan_mcap,
)
from semtrack.types import Observation
from semtrack.types import Odometry

NAV2 = DATA / "nav2_turtlebot_depot" / "nav2_turtlebot.mcap"


def _obs(rng, rays=40):
    s = rng.random((rays, 3)) + 0.05
    s /= s.sum(axis=1, keepdims=True)
    room = rng.random(13)
    return Observation(rng.random(rays) * 5 + 0.2, s, room / room.sum())


def make_recording(num_frames=40, seed=0, plan=None, frames_per_chunk=4, compression="zstd", images=False,
                   hook=None, output=None):
    """A synthetic recording: a camera walking a gentle arc with random rays. Returns (bytes or
    path, list of (stamp, odometry, observation, ground truth))."""
    rng = np.random.default_rng(seed)
    plan = plan if plan is not None else two_room_floorplan()
    buf = output if output is not None else io.BytesIO()
    truth = []
    pose = np.array([1.0, 1.0, 0.3])
    with RecordingWriter(buf, plan, frames_per_chunk=frames_per_chunk, compression=compression,
                         metadata={"frames": num_frames}) as w:
        for k in range(num_frames):
            odo = None
            if k:
                delta = np.array([0.1, 0.01 * rng.standard_normal(), 0.05])
                pose = compose(pose, delta)
                odo = Odometry(delta + 0.001 * rng.standard_normal(3), np.diag([1e-4, 1e-4, 1e-4]))
            obs = _obs(rng)
            stamp = 1_000_000_000 + k * 100_000_000
            kwargs = dict(odometry=odo, observation=obs, ground_truth=pose.copy())
            if images:
                kwargs["image"] = np.full((24, 32, 3), (k * 5) % 255, np.uint8)
            if hook is not None:
                kwargs = hook(k, kwargs)
            w.write_frame(stamp, **kwargs)
            truth.append((stamp, odo, obs, pose.copy()))
    return (buf.getvalue() if output is None else output), truth


@pytest.fixture(scope="module")
def small():
    return make_recording()


# --------------------------------------------------------------------------- schemas / builders

def test_schema_names_are_foxglove_names():
    for name in ("foxglove.CompressedImage", "foxglove.CameraCalibration", "foxglove.PoseInFrame",
                 "foxglove.PosesInFrame", "foxglove.FrameTransform", "foxglove.Grid", "foxglove.SceneUpdate",
                 "semtrack.Odometry", "semtrack.RayObservation"):
        assert fx.SCHEMAS[name]["title"] == name
        json.loads(fx.schema_bytes(name))


def test_builders_validate_against_their_schemas():
    jsonschema = pytest.importorskip("jsonschema")
    rng = np.random.default_rng(1)
    plan = two_room_floorplan()
    grid = Grid((0.0, 0.0), 0.25, (16, 36))
    obs = _obs(rng)
    msgs = {
        "foxglove.PoseInFrame": fx.pose_in_frame(5, "map", (1, 2, 0.5)),
        "foxglove.PosesInFrame": fx.poses_in_frame(5, "map", rng.random((7, 3))),
        "foxglove.FrameTransform": fx.frame_transform(5, "map", "odom", (1, 2, 3)),
        "foxglove.Grid": fx.grid_msg(5, "map", rng.random((16, 36)), grid),
        "foxglove.SceneUpdate": fx.scene_update([fx.floorplan_entity(5, plan),
                                                 fx.rays_entity(5, (1, 1, 0), obs.depth, obs.angles, obs.sem_labels)]),
        "foxglove.CompressedImage": fx.compressed_image(5, "camera_optical", b"\xff\xd8abc"),
        "foxglove.CameraCalibration": fx.camera_calibration(5, "camera_optical", 640, 480, 80.0),
        "semtrack.Odometry": fx.odometry_msg(5, (0.1, 0, 0.2), np.eye(3), (1, 2, 3), 4),
        "semtrack.RayObservation": fx.ray_observation_msg(5, obs),
    }
    for name, msg in msgs.items():
        schema = fx.SCHEMAS[name]
        jsonschema.Draft202012Validator.check_schema(schema)
        jsonschema.validate(json.loads(fx.encode(msg)), schema)


def test_pose_quaternion_and_time_round_trip():
    for yaw in np.linspace(-3.1, 3.1, 13):
        p = fx.parse_pose(fx.pose_msg((1.5, -2.0, yaw)))
        assert np.allclose(p, [1.5, -2.0, yaw])
    assert fx.time_msg(12_345_678_901) == {"sec": 12, "nsec": 345_678_901}
    assert fx.parse_time(fx.time_msg(12_345_678_901)) == 12_345_678_901
    # The optical frame rotation maps optical z (forward) to body x and optical y (down) to -z.
    q = fx.OPTICAL_ROTATION
    from semtrack.io.tum import quat_xyzw_to_rotmat

    r = quat_xyzw_to_rotmat([q["x"], q["y"], q["z"], q["w"]])
    assert np.allclose(r @ [0, 0, 1], [1, 0, 0]) and np.allclose(r @ [0, 1, 0], [0, 0, -1])


def test_grid_message_cells_and_origin():
    grid = Grid((-1.0, 2.0), 0.5, (3, 4))
    values = np.arange(12, dtype=np.float64).reshape(3, 4) / 11
    m = fx.grid_msg(0, "map", values, grid)
    cells = np.frombuffer(fx.unb64(m["data"]), "<f4").reshape(3, 4)
    assert np.allclose(cells, values)  # row 0 = smallest y in both semtrack and Foxglove
    assert m["pose"]["position"] == {"x": -1.0, "y": 2.0, "z": 0.0}
    assert m["column_count"] == 4 and m["row_stride"] == 16 and m["cell_size"] == {"x": 0.5, "y": 0.5}
    assert m["fields"] == [{"name": "belief", "offset": 0, "type": 7}]


def test_encode_writes_null_for_nan():
    assert json.loads(fx.encode(fx.odometry_msg(0, (math.nan, 0, 0))))["delta"]["x"] is None


# --------------------------------------------------------------------------- round trip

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


def test_file_opens_with_mcap_reader(small):
    from mcap.reader import make_reader

    data, truth = small
    r = make_reader(io.BytesIO(data))
    summary = r.get_summary()
    names = {s.name for s in summary.schemas.values()}
    assert {"semtrack.Odometry", "semtrack.RayObservation", "foxglove.PoseInFrame",
            "foxglove.FrameTransform"} <= names
    assert all(s.encoding == "jsonschema" for s in summary.schemas.values())
    topics = {c.topic for c in summary.channels.values()}
    assert {"/odom", "/rays", "/ground_truth", "/tf"} <= topics
    tf = [json.loads(m.data) for _, c, m in r.iter_messages(topics=["/tf"])]
    assert {(t["parent_frame_id"], t["child_frame_id"]) for t in tf} == {("map", "odom"), ("odom", "camera")}
    # map -> odom -> camera composes to the ground truth
    t0 = [t for t in tf if t["timestamp"] == tf[-1]["timestamp"]]
    mo = fx.parse_pose({"position": t0[0]["translation"], "orientation": t0[0]["rotation"]})
    oc = fx.parse_pose({"position": t0[1]["translation"], "orientation": t0[1]["rotation"]})
    assert np.allclose(compose(mo, oc), truth[-1][3])
    atts = list(r.iter_attachments())
    assert [a.name for a in atts] == ["floorplan.json"]


def test_images_and_calibration_round_trip():
    data, truth = make_recording(num_frames=6, images=True)
    rec = read_recording(data)
    assert len(rec.frames) == 6 and rec.frames[3].image.shape == (24, 32, 3)
    assert abs(int(rec.frames[3].image.mean()) - 15) <= 2
    from mcap.reader import make_reader

    r = make_reader(io.BytesIO(data))
    cal = [json.loads(m.data) for _, _, m in r.iter_messages(topics=["/camera/calibration"])]
    assert len(cal) == 6 and cal[0]["width"] == 32 and cal[0]["frame_id"] == "camera_optical"


def test_writer_is_atomic(tmp_path):
    target = tmp_path / "walk.mcap"
    target.write_bytes(b"previous good file")
    with pytest.raises(RuntimeError):
        with RecordingWriter(target, two_room_floorplan()) as w:
            w.write_frame(0, observation=None)
            raise RuntimeError("recorder crashed")
    assert target.read_bytes() == b"previous good file"
    assert [p.name for p in tmp_path.iterdir()] == ["walk.mcap"]
    make_recording(num_frames=3, output=target)
    assert len(read_recording(target).frames) == 3


# --------------------------------------------------------------------------- damaged files

def test_truncated_recording_keeps_complete_chunks(small):
    data, truth = small
    rec = read_recording(data[: len(data) // 2])
    assert len(rec.frames) >= 0.45 * len(truth)
    scan = rec.report["scan"]
    assert scan["truncated"] and scan["bytes_unreadable"] > 0 and not scan["complete"]
    assert rec.report["frames_lost"] == len(truth) - len(rec.frames)
    assert rec.plan is not None  # the attachment comes first
    for f, t in zip(rec.frames, truth):
        assert f.stamp_ns == t[0]


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_crc_mismatch_skips_only_that_chunk(compression):
    data, truth = make_recording(compression=compression)
    scan = scan_mcap(data)
    assert scan.report["chunks_damaged"] == 0
    # flip one byte near the end of the 5th chunk's data
    chunks = []
    pos = 8
    while pos < len(data):
        op, length = data[pos], int.from_bytes(data[pos + 1:pos + 9], "little")
        if op == 0x06:
            chunks.append((pos, length))
        if op == 0x02:
            break
        pos += 9 + length
    at, length = chunks[4]
    bad = bytearray(data)
    bad[at + 9 + length - 20] ^= 0x5A
    rec = read_recording(bytes(bad))
    sc = rec.report["scan"]
    assert sc["chunks_damaged"] == 1 and len(sc["damaged"]) == 1
    if compression == "none":
        assert "CRC mismatch" in sc["damaged"][0]["reason"]
    assert len(rec.frames) == len(truth) - 4
    assert rec.report["odometry_bridged"] == 1
    # without CRC checks the flipped byte in an uncompressed chunk may pass unnoticed
    assert len(read_recording(bytes(bad), validate_crcs=False).frames) >= len(truth) - 5


def test_damaged_record_length_resynchronises(small):
    data, truth = small
    scan = scan_mcap(data)
    # corrupt the length field of the 3rd chunk: the reader must find the 4th one
    pos, chunks = 8, []
    while True:
        op, length = data[pos], int.from_bytes(data[pos + 1:pos + 9], "little")
        if op == 0x06:
            chunks.append(pos)
        if op == 0x02 or len(chunks) > 3:
            break
        pos += 9 + length
    bad = bytearray(data)
    bad[chunks[2] + 8] = 0x7F  # length becomes enormous
    rec = read_recording(bytes(bad))
    assert scan.report["chunks_damaged"] == 0
    assert rec.report["scan"]["chunks_damaged"] >= 1
    assert len(rec.frames) == len(truth) - 4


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
            bad[a:a + int(rng.integers(1, 64))] = bytes(rng.integers(0, 256, 64, dtype=np.uint8))[: len(bad[a:a + 64])]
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


# --------------------------------------------------------------------------- ROS 2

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


SAMPLE = Path(__file__).resolve().parent.parent / "logs" / "sample_walk.mcap"


@pytest.mark.skipif(not SAMPLE.exists(), reason="logs/sample_walk.mcap not generated")
def test_sample_recording_in_logs():
    assert SAMPLE.stat().st_size <= 5 * 2**20
    rec = read_recording(SAMPLE)
    assert len(rec.frames) == 200 and rec.report["frames_skipped"] == 0
    assert rec.plan is not None and rec.has_ground_truth
    assert rec.metadata["generator"] == "semtrack record" and rec.metadata["seed"] == "3"
    assert all(f.observation is not None and f.observation.num_rays == 40 for f in rec.frames)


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
    for i in range(10):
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
