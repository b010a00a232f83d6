"""Small synthetic plans for unit tests (shared builders; real data tests use ../shared/data)."""

from __future__ import annotations

from pathlib import Path

from semtrack.floorplan import Floorplan, Opening, Room, Wall

SHARED = Path(__file__).resolve().parents[2] / "shared"
DATA = SHARED / "data" / "external"
R2V_DIR = DATA / "r2v_floorplans" / "floorplan_representation"
#: R2V folders we may develop and test on; 08, 09, 0a, 0c are held out.
R2V_DEV_FOLDERS = ("00", "01", "02", "03", "04", "05", "06", "07")


def box_floorplan(width: float = 4.0, height: float = 3.0, thickness: float = 0.1) -> Floorplan:
    """One rectangular room with an open door in the bottom wall and a window in the right wall."""
    w, h = width, height
    walls = [Wall((0, 0), (w, 0), thickness), Wall((w, 0), (w, h), thickness),
             Wall((w, h), (0, h), thickness), Wall((0, h), (0, 0), thickness)]
    openings = [Opening("door", 0, (1.0, 0.0), (1.8, 0.0), True), Opening("window", 1, (w, 1.0), (w, 2.0))]
    rooms = [Room(((0, 0), (w, 0), (w, h), (0, h)), "bedroom")]
    return Floorplan(walls, openings, rooms, outline=((0, 0), (w, 0), (w, h), (0, h)), name="box")


def two_room_floorplan() -> Floorplan:
    """An asymmetric two-room plan: a 6 x 4 m living room and a 3 x 4 m kitchen to its right,
    joined by an open door; a closed entrance, and windows on outer walls."""
    walls = [
        Wall((0, 0), (9, 0), 0.2), Wall((9, 0), (9, 4), 0.2), Wall((9, 4), (0, 4), 0.2),
        Wall((0, 4), (0, 0), 0.2), Wall((6, 0), (6, 4), 0.1),
    ]
    openings = [
        Opening("door", 4, (6, 1.0), (6, 1.9), True),
        Opening("door", 0, (2.0, 0), (2.9, 0), False),
        Opening("window", 2, (4.5, 4), (2.5, 4)),
        Opening("window", 1, (9, 2.5), (9, 3.3)),
        Opening("window", 3, (0, 1.0), (0, 2.0)),
    ]
    rooms = [Room(((0, 0), (6, 0), (6, 4), (0, 4)), "living_room", "living"),
             Room(((6, 0), (9, 0), (9, 4), (6, 4)), "kitchen", "kitchen")]
    return Floorplan(walls, openings, rooms, outline=((0, 0), (9, 0), (9, 4), (0, 4)), name="two-room")


def r2v_dev_files(limit: int | None = None) -> list[Path]:
    """R2V annotation files from the development folders only, sorted."""
    files = sorted(p for f in R2V_DEV_FOLDERS for p in (R2V_DIR / f).rglob("*.txt"))
    return files[:limit] if limit else files


# --------------------------------------------------------------------------- recordings (tests/test_io_*)

import io  # noqa: E402

import numpy as np  # noqa: E402

from semtrack.geometry import compose  # noqa: E402
from semtrack.io.mcap_writer import RecordingWriter  # noqa: E402
from semtrack.types import Observation, Odometry  # noqa: E402


def random_observation(rng: np.random.Generator, rays: int = 40) -> Observation:
    """Random depths, class and room-type probabilities."""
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
            obs = random_observation(rng)
            stamp = 1_000_000_000 + k * 100_000_000
            kwargs = dict(odometry=odo, observation=obs, ground_truth=pose.copy())
            if images:
                kwargs["image"] = np.full((24, 32, 3), (k * 5) % 255, np.uint8)
            if hook is not None:
                kwargs = hook(k, kwargs)
            w.write_frame(stamp, **kwargs)
            truth.append((stamp, odo, obs, pose.copy()))
    return (buf.getvalue() if output is None else output), truth
