"""The MCAP writers: files that mcap's own reader opens, images and calibration, atomic output."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from builders import make_recording, two_room_floorplan
from semtrack.geometry import compose
from semtrack.io import foxglove as fx
from semtrack.io.mcap_reader import read_recording
from semtrack.io.mcap_writer import RecordingWriter


@pytest.fixture(scope="module")
def small():
    return make_recording()


def test_file_opens_with_mcap_reader(small):
    from mcap.reader import make_reader

    data, truth = small
    r = make_reader(io.BytesIO(data))
    summary = r.get_summary()
    names = {s.name for s in summary.schemas.values()}
    assert {"semtrack.Odometry", "semtrack.RayObservation", "foxglove.PoseInFrame", "foxglove.FrameTransform"} <= names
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


def test_images_are_rgb_in_and_out():
    """One channel order: an RGB array written is the RGB array read (OpenCV's BGR stays inside io)."""
    import io

    import numpy as np

    from semtrack.io.mcap_reader import read_recording
    from semtrack.io.mcap_writer import RecordingWriter
    from semtrack.types import Odometry

    img = np.zeros((16, 16, 3), np.uint8)
    img[..., 0] = 200  # red
    buf = io.BytesIO()
    with RecordingWriter(buf, None) as w:
        for k in range(2):
            w.write_frame(
                1_000_000_000 + k, odometry=Odometry(np.zeros(3)) if k else None, image=img, image_format="png"
            )
    rec = read_recording(buf.getvalue())
    out = rec.frames[0].image
    assert out is not None and out[..., 0].min() == 200 and out[..., 2].max() == 0
    # and the file holds a red image for every other tool (OpenCV reads it as BGR)
    import base64
    import json

    import cv2
    from mcap.reader import make_reader

    msg = next(make_reader(io.BytesIO(buf.getvalue())).iter_messages(topics=["/camera/image"]))[2]
    bgr = cv2.imdecode(np.frombuffer(base64.b64decode(json.loads(msg.data)["data"]), np.uint8), cv2.IMREAD_COLOR)
    assert bgr[..., 2].min() == 200 and bgr[..., 0].max() == 0
