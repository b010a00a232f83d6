"""semtrack.io.live: the Foxglove live view during a replay, read by a WebSocket client that
speaks Foxglove's protocol (subprotocol foxglove.sdk.v1, the SDK's): advertise, subscribe, binary
message data, decoded with the advertised protobuf schema."""

from __future__ import annotations

import base64
import json
import struct
import threading
import time

import numpy as np
import pytest

websocket = pytest.importorskip("websocket")  # websocket-client, a test dependency


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    from builders import asymmetric_plan
    from semtrack.runs import record

    path = tmp_path_factory.mktemp("live") / "walk.mcap"
    record(path, plan=asymmetric_plan(), seed=4, num_frames=30)
    return path


def _wait_for(cond, timeout=20.0):
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > timeout:
            raise TimeoutError("condition not met")
        time.sleep(0.02)


def test_live_server_streams_the_estimate_to_a_foxglove_client(tmp_path, walk):
    from semtrack.io.foxglove_sdk import ProtobufDecoder
    from semtrack.io.live import LiveSink
    from semtrack.runs import replay

    sink = LiveSink(port=0, wait_s=30)
    result: dict = {}

    def run():
        result["metrics"] = replay(
            walk, tmp_path / "out.mcap", method="histogram", seed=0, progress=False, sinks=[sink]
        )

    th = threading.Thread(target=run, daemon=True)
    th.start()
    _wait_for(lambda: sink._server is not None and sink.port != 0)
    ws = websocket.create_connection(f"ws://127.0.0.1:{sink.port}", subprotocols=["foxglove.sdk.v1"], timeout=20)
    try:
        channels: dict[str, dict] = {}
        while "/estimate" not in channels:
            op = json.loads(ws.recv())
            if op["op"] == "advertise":
                channels.update({c["topic"]: c for c in op["channels"]})
        est = channels["/estimate"]
        assert est["encoding"] == "protobuf" and est["schemaName"] == "foxglove.PoseInFrame"
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": est["id"]}]}))
        decoder = ProtobufDecoder()
        schema = base64.b64decode(est["schema"])
        poses = []
        while len(poses) < 30:
            data = ws.recv()
            if isinstance(data, str):
                continue
            assert data[0] == 0x01  # MessageData
            sub, log_time = struct.unpack_from("<IQ", data, 1)
            assert sub == 7
            msg = decoder.decode("foxglove.PoseInFrame", schema, data[13:])
            assert msg.frame_id == "map" and msg.timestamp.seconds * 10**9 + msg.timestamp.nanos == log_time
            poses.append([msg.pose.position.x, msg.pose.position.y])
    finally:
        ws.close()
    th.join(60)
    assert not th.is_alive() and result["metrics"]["frames"] == 30
    assert "/estimate" in sink.listener.topics
    # what the client saw is the replay's estimate, frame by frame
    from mcap.reader import make_reader

    with open(tmp_path / "out.mcap", "rb") as f:
        written = [
            decoder.decode(s.name, s.data, m.data) for s, _, m in make_reader(f).iter_messages(topics=["/estimate"])
        ]
    assert np.allclose(poses, [[m.pose.position.x, m.pose.position.y] for m in written])


def test_a_port_in_use_is_one_clear_error(walk):
    import socket

    from semtrack.errors import SemtrackError
    from semtrack.floorplan.generator import generate_house
    from semtrack.io.live import LiveSink
    from semtrack.pipeline import RunContext

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        with pytest.raises(SemtrackError, match=f"cannot listen on 127.0.0.1:{port}"):
            LiveSink(port=port).open(RunContext(generate_house(0)))


def test_record_streams_its_frames(tmp_path):
    from builders import asymmetric_plan
    from semtrack.io.live import LiveSink
    from semtrack.runs import record

    sink = LiveSink(port=0)
    record(tmp_path / "w.mcap", plan=asymmetric_plan(), seed=1, num_frames=5, sinks=[sink])
    assert sink.messages >= 5 * 4 and sink._server is None  # estimate, floorplan/scene, tf x2 per frame; stopped
