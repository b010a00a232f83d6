"""Foxglove schemas and message builders: exact names, valid against their JSON Schemas, round trips."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from builders import random_observation, two_room_floorplan
from semtrack.geometry import Grid
from semtrack.io import foxglove as fx


def test_schema_names_are_foxglove_names():
    for name in (
        "foxglove.CompressedImage",
        "foxglove.CameraCalibration",
        "foxglove.PoseInFrame",
        "foxglove.PosesInFrame",
        "foxglove.FrameTransform",
        "foxglove.Grid",
        "foxglove.SceneUpdate",
        "semtrack.Odometry",
        "semtrack.RayObservation",
    ):
        assert fx.SCHEMAS[name]["title"] == name
        json.loads(fx.schema_bytes(name))


def test_builders_validate_against_their_schemas():
    jsonschema = pytest.importorskip("jsonschema")
    rng = np.random.default_rng(1)
    plan = two_room_floorplan()
    grid = Grid((0.0, 0.0), 0.25, (16, 36))
    obs = random_observation(rng)
    msgs = {
        "foxglove.PoseInFrame": fx.pose_in_frame(5, "map", (1, 2, 0.5)),
        "foxglove.PosesInFrame": fx.poses_in_frame(5, "map", rng.random((7, 3))),
        "foxglove.FrameTransform": fx.frame_transform(5, "map", "odom", (1, 2, 3)),
        "foxglove.Grid": fx.grid_msg(5, "map", rng.random((16, 36)), grid),
        "foxglove.SceneUpdate": fx.scene_update(
            [fx.floorplan_entity(5, plan), fx.rays_entity(5, (1, 1, 0), obs.depth, obs.angles, obs.sem_labels)]
        ),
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
