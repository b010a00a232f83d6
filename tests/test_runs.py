"""semtrack.runs: record -> replay through the pipeline: every frame back, same metrics as the tracker run directly,
deterministic output, damaged inputs, the ROS 2 nav2 run end to end, the CLI."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest

from builders import DATA
from semtrack.errors import ReplayError, SemtrackError
from semtrack.io.mcap_reader import read_recording
from semtrack.io.mcap_writer import JsonMcapWriter
from semtrack.runs import make_tracker, record, replay

NAV2_DIR = DATA / "nav2_turtlebot_depot"
SEED = 3
FRAMES = 60


@pytest.fixture(scope="module")
def plan():
    from semtrack.floorplan.generator import generate_house

    return generate_house(SEED)


def simulate(plan, seed, frames):
    """The frames ``record`` writes, observations included (simulated walk + noisy sensor)."""
    from semtrack.localize.sensor import SimulatedSensor
    from semtrack.pipeline import observation_of
    from semtrack.sim.source import walk_frames

    out = walk_frames(plan, seed, frames).frames
    sensor = SimulatedSensor(plan, "noisy", seed)
    for f in out:
        f.observation = observation_of(f, sensor)
    return out


@pytest.fixture(scope="module")
def walk_file(tmp_path_factory, plan):
    path = tmp_path_factory.mktemp("rec") / "walk.mcap"
    info = record(path, plan=plan, seed=SEED, num_frames=FRAMES)
    assert info["frames"] == FRAMES
    return path


def _valid_mcap(path: Path) -> int:
    """Read every message with mcap's own (seeking, strict) reader; returns the message count."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        r = make_reader(f, validate_crcs=True)
        n = sum(1 for _ in r.iter_messages())
        assert r.get_summary() is not None
    return n


@pytest.mark.parametrize("method", ["particle", "histogram"])
def test_replay_equals_direct_tracking(tmp_path, plan, walk_file, method):
    out = tmp_path / "out.mcap"
    m = replay(walk_file, out, method=method, seed=0, progress=False)
    assert m["frames"] == FRAMES and m["skipped"] == {} and m["frames_skipped"] == 0
    assert m["method"] == method
    # the tracker run directly on the same simulated walk
    from semtrack.eval.metrics import walk_metrics
    from semtrack.runs import _jsonable

    frames = simulate(plan, SEED, FRAMES)
    tracker = make_tracker(plan, method, None, 0)
    for f in frames:
        tracker.step(f.odometry, f.observation)
    direct = _jsonable(walk_metrics(tracker.trajectory(), np.array([f.ground_truth for f in frames])))
    assert m["sequential"] == json.loads(json.dumps(direct))
    assert _valid_mcap(out) > 3 * FRAMES


def test_output_topics_schemas_and_determinism(tmp_path, walk_file):
    from mcap.reader import make_reader

    a, b, c = tmp_path / "a.mcap", tmp_path / "b.mcap", tmp_path / "c.mcap"
    replay(walk_file, a, method="particle", seed=5, progress=False)
    replay(walk_file, b, method="particle", seed=5, progress=False)
    assert a.read_bytes() == b.read_bytes()
    replay(walk_file, c, method="particle", seed=6, progress=False)
    assert a.read_bytes() != c.read_bytes()
    with open(a, "rb") as f:
        r = make_reader(f)
        s = r.get_summary()
        topics = {ch.topic: s.schemas[ch.schema_id].name for ch in s.channels.values()}
        assert topics == {
            "/estimate": "foxglove.PoseInFrame",
            "/particles": "foxglove.PosesInFrame",
            "/scene": "foxglove.SceneUpdate",
            "/floorplan": "foxglove.SceneUpdate",
            "/tf": "foxglove.FrameTransform",
            "/ground_truth": "foxglove.PoseInFrame",
        }
        assert [x.name for x in r.iter_attachments()] == ["floorplan.json"]
    # every message is protobuf under foxglove-sdk's own schema and decodes under it
    from semtrack.io.foxglove_sdk import ProtobufDecoder, validate_sdk_mcap

    assert set(validate_sdk_mcap(a)) == set(topics)
    h = tmp_path / "h.mcap"
    replay(walk_file, h, method="histogram", conf={"output": {"belief_every": 10}}, seed=0, progress=False)
    decoder = ProtobufDecoder()
    with open(h, "rb") as f:
        r = make_reader(f)
        grids = [decoder.decode(s.name, s.data, m.data) for s, _, m in r.iter_messages(topics=["/belief"])]
    assert len(grids) == FRAMES // 10 and grids[0].fields[0].type == 7


def test_truncated_half_replays_and_converges(tmp_path, plan):
    src = tmp_path / "walk80.mcap"
    record(src, plan=plan, seed=SEED + 1, num_frames=80)
    data = src.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    m = replay(cut, tmp_path / "out.mcap", method="particle", seed=0, progress=False)
    assert m["frames"] >= 0.45 * 80
    assert m["damage"]["truncated"] and m["damage"]["bytes_unreadable"] > 0
    assert m["frames_lost"] == 80 - m["frames"]
    seq = m["sequential"]
    assert seq["success_1m"] and seq["converge_frame"] < m["frames"] - 10
    _valid_mcap(tmp_path / "out.mcap")


def test_fuzzed_inputs_never_leave_a_corrupt_output(tmp_path, plan):
    src = tmp_path / "small.mcap"
    record(src, plan=plan, seed=SEED, num_frames=24, frames_per_chunk=3)
    data = src.read_bytes()
    rng = np.random.default_rng(7)
    results = []
    for i in range(8):
        bad = bytearray(data)
        if i % 2 == 0:
            bad = bad[: int(rng.integers(0, len(data)))]
        else:
            for _ in range(int(rng.integers(1, 6))):
                bad[int(rng.integers(0, len(bad)))] ^= int(rng.integers(1, 256))
        inp, out = tmp_path / f"in{i}.mcap", tmp_path / f"out{i}.mcap"
        inp.write_bytes(bytes(bad))
        try:
            m = replay(inp, out, method="particle", seed=0, progress=False)
        except ReplayError:
            assert not out.exists()
            results.append("error")
            continue
        assert m["frames"] >= 1
        _valid_mcap(out)
        results.append("ok")
    assert "ok" in results
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_replay_refusals(tmp_path, walk_file):
    with pytest.raises(ReplayError, match="input file"):
        replay(walk_file, walk_file, progress=False)
    # no plan anywhere
    out = io.BytesIO()
    from semtrack.io import foxglove as fx

    with JsonMcapWriter(out) as w:
        w.write("/odom", "semtrack.Odometry", 1, fx.odometry_msg(1, (0, 0, 0)))
    p = tmp_path / "noplan.mcap"
    p.write_bytes(out.getvalue())
    with pytest.raises(ReplayError, match="pass --plan"):
        replay(p, tmp_path / "o.mcap", progress=False)
    assert not (tmp_path / "o.mcap").exists()
    from semtrack.floorplan.generator import generate_house

    with pytest.raises(ReplayError, match="'/rays'"):
        replay(p, tmp_path / "o.mcap", plan=generate_house(SEED), progress=False)
    assert not (tmp_path / "o.mcap").exists()
    with pytest.raises(ReplayError, match="not an MCAP file"):
        (tmp_path / "junk.mcap").write_bytes(b"junk" * 10)
        replay(tmp_path / "junk.mcap", tmp_path / "o.mcap", progress=False)


def test_cli_record_and_replay(tmp_path, capsys):
    from semtrack.cli import main

    rec, out, js = tmp_path / "w.mcap", tmp_path / "w.replay.mcap", tmp_path / "m.json"
    assert main(["record", "--seed", str(SEED), "--frames", "20", "-o", str(rec)]) == 0
    assert main(["record", "--seed", str(SEED), "--frames", "20", "-o", str(rec)]) == 1  # exists
    assert (
        main(
            [
                "replay",
                str(rec),
                "-o",
                str(out),
                "--json",
                str(js),
                "--method",
                "particle",
                "--no-progress",
                "--tum",
                str(tmp_path / "t_"),
            ]
        )
        == 0
    )
    m = json.loads(js.read_text())
    assert m["frames"] == 20 and m["skipped"] == {} and "sequential" in m
    assert (tmp_path / "t_estimate.tum").exists() and (tmp_path / "t_groundtruth.tum").exists()
    assert main(["replay", str(rec), "-o", str(rec), "--force", "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "input file" in err
    assert len(read_recording(rec).frames) == 20  # input untouched


def test_cli_help_has_examples(capsys):
    from semtrack.cli import main

    for cmd in ("record", "replay"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        text = capsys.readouterr().out
        assert "example" in text and f"semtrack {cmd}" in text


@pytest.mark.slow
@pytest.mark.skipif(not (NAV2_DIR / "nav2_turtlebot.mcap").exists(), reason="nav2 data not available")
def test_nav2_rosmap_odometry_replay_end_to_end(tmp_path):
    from semtrack.floorplan.importers.rosmap import import_rosmap

    plan = import_rosmap(NAV2_DIR / "depot.yaml")
    out = tmp_path / "nav2.replay.mcap"
    m = replay(
        NAV2_DIR / "nav2_turtlebot.mcap", out, plan=plan, conf={"input": {"frame_interval_s": 0.5}}, progress=False
    )
    assert m["kind"] == "ros2" and m["method"] == "particle"
    assert m["odometry"]["messages"] == 2639
    assert abs(m["odometry"]["distance_m"] - 34.3) < 0.1 and abs(m["odometry"]["duration_s"] - 97.4) < 0.1
    assert 150 < m["frames"] < 250
    ref = m["reference"]
    assert ref["topic"] == "/amcl_pose" and ref["compared"] >= 130
    assert np.isfinite(ref["mean_distance_m"]) and ref["mean_distance_m"] < 10.0  # runs; no tuning to AMCL
    assert np.allclose(m["start_pose"][:2], [4.365, 7.579], atol=0.01)
    from mcap.reader import make_reader

    with open(out, "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    assert {"/estimate", "/particles", "/reference", "/tf", "/floorplan"} <= topics


SAMPLE = Path(__file__).resolve().parent.parent / "logs" / "sample_walk.mcap"


@pytest.mark.skipif(not SAMPLE.exists(), reason="logs/sample_walk.mcap not generated")
def test_sample_recording_replays(tmp_path):
    """The README's replay example."""
    m = replay(SAMPLE, tmp_path / "sample_walk.replay.mcap", method="particle", seed=0, progress=False)
    assert m["frames"] == 200 and m["frames_skipped"] == 0 and "sequential" in m
    _valid_mcap(tmp_path / "sample_walk.replay.mcap")


def test_observation_with_wrong_ray_count_is_dropped_not_fatal(tmp_path, plan):
    from semtrack.io.mcap_writer import RecordingWriter
    from semtrack.types import Observation

    src = tmp_path / "odd.mcap"
    with RecordingWriter(src, plan) as w:
        for k, f in enumerate(simulate(plan, SEED, 20)):
            obs = f.observation
            if k == 7:
                obs = Observation(obs.depth[:30], obs.sem_probs[:30], obs.room_probs)
            w.write_frame(f.stamp_ns, odometry=f.odometry, observation=obs, ground_truth=f.ground_truth)
    m = replay(src, tmp_path / "out.mcap", method="particle", progress=False)
    assert m["frames"] == 20 and m["observations_dropped"] == {"observation_30_rays_not_40": 1}


def test_record_with_images_writes_jpeg_and_calibration(tmp_path, plan):
    """``record --images``: every frame gets a rendered JPEG of the true pose and a pinhole
    calibration; the reader decodes them; the same seed gives the same bytes."""
    from mcap.reader import make_reader

    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    record(a, plan=plan, seed=SEED, num_frames=6, images=True)
    record(b, plan=plan, seed=SEED, num_frames=6, images=True)
    assert a.read_bytes() == b.read_bytes()
    with open(a, "rb") as f:
        r = make_reader(f)
        msgs = {}
        for schema, ch, m in r.iter_messages(topics=["/camera/image", "/camera/calibration"]):
            msgs.setdefault(ch.topic, []).append((schema.name, json.loads(m.data)))
    assert [s for s, _ in msgs["/camera/image"]] == ["foxglove.CompressedImage"] * 6
    assert msgs["/camera/image"][0][1]["format"] == "jpeg"
    cal = msgs["/camera/calibration"][0][1]
    assert (cal["width"], cal["height"]) == (320, 180)
    assert abs(cal["K"][0] - 160 / np.tan(np.radians(40))) < 0.5  # fx of an 80 deg HFOV
    rec = read_recording(a)
    assert len(rec.frames) == 6 and all(f.image is not None and f.image.shape == (180, 320, 3) for f in rec.frames)
    # consecutive frames of a walk differ (the camera moves), and images are not blank
    assert np.abs(rec.frames[0].image.astype(int) - rec.frames[5].image.astype(int)).mean() > 1.0
    assert rec.frames[0].image.std() > 5.0


def test_a_phone_like_recording_replays_through_the_networks(tmp_path, plan):
    """Images and odometry but no rays: replay localises with the ray networks (here a tiny
    untrained one) and writes the predicted rays; a recording with neither is refused by name."""
    from mcap.reader import make_reader

    from builders import tiny_checkpoint

    src, out = tmp_path / "phone.mcap", tmp_path / "out.mcap"
    record(src, plan=plan, seed=SEED, num_frames=6, images=True, rays=False)
    assert all(f.observation is None and f.image is not None for f in read_recording(src).frames)
    m = replay(src, out, method="particle", progress=False, model=str(tiny_checkpoint(tmp_path / "m.ckpt")))
    assert m["frames"] == 6 and "sequential" in m
    with open(out, "rb") as f:
        scenes = [1 for _, ch, _ in make_reader(f).iter_messages(topics=["/scene"])]
    assert len(scenes) == 6  # every frame's predicted rays drawn
    with pytest.raises(SemtrackError, match="needs images"):
        record(tmp_path / "x.mcap", plan=plan, seed=SEED, num_frames=3, rays=False)
