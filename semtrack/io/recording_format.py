"""What a semtrack recording is: its topics, their schemas, the plan attachment and the version.

Recording layout (documented for users in ``logs/README.md``); every message of frame k has
``log_time = publish_time = stamp_ns(k)`` and ``sequence = k``:

==========================  ===========================  ==========================================
topic                       schema (jsonschema / json)   content
==========================  ===========================  ==========================================
``/odom``                   ``semtrack.Odometry``        motion since the previous frame (previous
                                                         camera frame) + covariance + integrated
                                                         pose in ``odom``
``/rays``                   ``semtrack.RayObservation``  the (simulated) ray predictor's output
``/camera/image``           ``foxglove.CompressedImage`` JPEG (when images exist)
``/camera/calibration``     ``foxglove.CameraCalibration`` pinhole K from the field of view
``/ground_truth``           ``foxglove.PoseInFrame``     true camera pose in ``map`` (optional)
``/tf``                     ``foxglove.FrameTransform``  map -> odom -> camera (-> camera_optical)
``/floorplan``              ``foxglove.SceneUpdate``     the plan's walls, windows, doors (first frame)
attachment ``floorplan.json``                            the plan (semtrack floorplan JSON v1)
==========================  ===========================  ==========================================

The writer is ``semtrack.io.mcap_writer.RecordingWriter``, the reader
``semtrack.io.mcap_reader.read_recording`` (over the tolerant scanner of ``semtrack.io.mcap_scan``).
"""

from __future__ import annotations

#: role -> default topic of a semtrack recording.
DEFAULT_TOPICS = {
    "odometry": "/odom",
    "rays": "/rays",
    "image": "/camera/image",
    "calibration": "/camera/calibration",
    "ground_truth": "/ground_truth",
    "tf": "/tf",
}
#: role -> schema name a semtrack recording uses on it.
ROLE_SCHEMAS = {
    "odometry": "semtrack.Odometry",
    "rays": "semtrack.RayObservation",
    "image": "foxglove.CompressedImage",
    "calibration": "foxglove.CameraCalibration",
    "ground_truth": "foxglove.PoseInFrame",
    "tf": "foxglove.FrameTransform",
}
#: The topic of the plan drawing (one ``foxglove.SceneUpdate`` with the first frame).
FLOORPLAN_TOPIC = "/floorplan"
FLOORPLAN_ATTACHMENT = "floorplan.json"
#: The ``semtrack`` metadata record's ``format`` and ``version``.
RECORDING_FORMAT = "semtrack.recording"
RECORDING_VERSION = "1"
