"""Record simulated walks and replay recordings through the tracker, offline, as fast as it can.

``record`` simulates a walk (``semtrack.sim``), the simulated ray sensor's observations and the
drifting odometry, and writes a recording (``semtrack.io.mcap_files.RecordingWriter``).

``replay`` reads a semtrack recording or a ROS 2 bag tolerantly, runs the ``Tracker`` frame by
frame and writes an output MCAP (atomically: a failed replay leaves no file, and never touches
the input):

=================  ==========================  ==============================================
topic              schema                      content
=================  ==========================  ==============================================
``/estimate``      ``foxglove.PoseInFrame``    the tracker's pose estimate (map)
``/particles``     ``foxglove.PosesInFrame``   particles, thinned to ``max_particles``
``/belief``        ``foxglove.Grid``           position belief (max over heading), float32,
                                               every ``belief_every`` frames
``/floorplan``     ``foxglove.SceneUpdate``    entity ``floorplan``: walls, windows, doors, room
                                               labels (once, at the first frame)
``/scene``         ``foxglove.SceneUpdate``    entity ``rays``: the observed rays drawn from
                                               the estimate, every frame with an observation
``/tf``            ``foxglove.FrameTransform`` map -> odom (estimate) -> camera / base_link
``/ground_truth``  ``foxglove.PoseInFrame``    copied from the input, when present
``/reference``     ``foxglove.PoseInFrame``    ROS 2: the reference track (e.g. /amcl_pose)
=================  ==========================  ==============================================

Determinism: the output holds no wall-clock times, the tracker is seeded, the writer's bytes
depend only on the messages: the same input and seed give the same output bytes.
"""

from __future__ import annotations

import hashlib
import logging
from collections import Counter
import math
import time
from pathlib import Path

import numpy as np

from ..errors import ReplayError, SemtrackError
from ..geometry import angle_diff, between, compose, interpolate_poses, inverse
from . import foxglove as fx
from .mcap_files import FLOORPLAN_ATTACHMENT, JsonMcapWriter, Recording, RecordingWriter, read_recording, scan_mcap

log = logging.getLogger(__name__)

#: Frames per second of ``record`` stamps when the walk has none.
DEFAULT_FPS = 10.0


# =========================================================================== record

def simulate(plan, seed: int = 0, num_frames: int = 200, sensor: str = "noisy", conf: dict | None = None):
    """A simulated walk with odometry and observations: (stamps_ns (T,), poses (T, 3),
    odometry list (T,) with None first, observations list (T,))."""
    from ..localize.sensor import SimulatedSensor
    from ..sim.odometry import DriftModel
    from ..sim.walk import simulate_walk

    conf = conf or {}
    walk = simulate_walk(plan, num_frames, seed, conf.get("walk"))
    odometry = [None] + DriftModel(conf.get("drift"), seed=seed).odometry(walk.poses, walk.stamps_s)
    sens = SimulatedSensor(plan, sensor, seed)
    observations = [sens.observe(p) for p in walk.poses]
    stamps = np.asarray(walk.stamps_s, dtype=np.float64)
    stamps_ns = np.rint((stamps - stamps[0]) * 1e9).astype(np.int64) + 1_000_000_000
    return stamps_ns, np.asarray(walk.poses, dtype=np.float64), odometry, observations


def record(out_path, plan=None, seed: int = 0, num_frames: int = 200, sensor: str = "noisy",
           fps: float | None = None, conf: dict | None = None, frames_per_chunk: int = 10) -> dict:
    """Simulate a walk and write it as a recording. Returns {frames, bytes, plan, path}."""
    if plan is None:
        from ..floorplan.generator import generate_house

        plan = generate_house(seed)
    stamps_ns, poses, odometry, observations = simulate(plan, seed, num_frames, sensor, conf)
    if fps:
        stamps_ns = 1_000_000_000 + np.arange(len(poses), dtype=np.int64) * int(round(1e9 / fps))
    meta = {"frames": len(poses), "seed": seed, "sensor": sensor, "plan": plan.name, "generator": "semtrack record"}
    with RecordingWriter(out_path, plan, frames_per_chunk=frames_per_chunk, metadata=meta) as w:
        for k in range(len(poses)):
            w.write_frame(int(stamps_ns[k]), odometry=odometry[k] if k else None, observation=observations[k],
                          ground_truth=poses[k])
    return {"frames": len(poses), "bytes": Path(out_path).stat().st_size, "plan": plan.name, "path": str(out_path)}


# =========================================================================== tracker glue

CONFIG_SECTIONS = ("tracker", "localizer", "drift", "walk")


def make_tracker(plan, method: str | None = None, conf: dict | None = None, seed: int = 0, cache_dir=None):
    """The Tracker of the config dict ``conf`` (sections ``tracker``, ``localizer``; ``drift`` and
    ``walk`` are for ``record``), with ``method`` overriding ``tracker.method``."""
    from ..localize.localizer import Localizer
    from ..track.tracker import Tracker

    conf = dict(conf or {})
    unknown = sorted(set(conf) - set(CONFIG_SECTIONS))
    if unknown:
        from ..errors import ConfigError

        raise ConfigError(f"unknown config section(s) {', '.join(unknown)}; known: {', '.join(CONFIG_SECTIONS)}")
    tconf = dict(conf.get("tracker") or {})
    if method:
        tconf["method"] = method
    localizer = Localizer(plan, conf.get("localizer") or None, cache_dir=cache_dir)
    return Tracker(plan, localizer, tconf, seed=seed)


def start_at(tracker, pose, sigma_xy: float = 0.2, sigma_yaw: float = 0.1) -> None:
    """Start ``tracker`` at a known pose with a Gaussian spread (odometry-only replays, where no
    observation ever initialises the filters)."""
    from ..errors import TrackingError

    cov = np.diag([sigma_xy ** 2, sigma_xy ** 2, sigma_yaw ** 2])
    try:
        tracker.start_at(np.asarray(pose, dtype=np.float64), cov)
    except TrackingError as exc:
        raise ReplayError(f"cannot start the replay at the recording's first pose: {exc}") from None


def sequential_metrics(est_poses, gt_poses) -> dict:
    """Sequential metrics of an estimated track against ground truth (``eval.metrics.walk_metrics``:
    success@{1, 0.5, 0.3, 0.2} m over the last 10 frames, RMSE, ATE, convergence frame)."""
    from ..eval.metrics import walk_metrics

    return walk_metrics(np.asarray(est_poses), np.asarray(gt_poses))


# =========================================================================== replay

def read_input(in_path, plan=None, topics: dict | None = None, reference_topic: str | None = "/amcl_pose",
               image_topic: str | None = None, frame_interval_s: float = 0.0) -> Recording:
    """Read a semtrack recording or a ROS 2 bag (told apart by their schemas)."""
    from .ros2 import is_ros2, read_ros2

    scan = scan_mcap(in_path)
    if is_ros2(scan):
        odom = (topics or {}).get("odometry") or "/odom"
        return read_ros2(in_path, odom_topic=odom, reference_topic=reference_topic, image_topic=image_topic,
                         plan=plan, scan=scan, frame_interval_s=frame_interval_s)
    return read_recording(in_path, topics=topics, plan=plan, scan=scan)


def replay(in_path, out_path, plan=None, method: str | None = None, conf: dict | None = None, seed: int = 0,
           progress: bool = True, *, topics: dict | None = None, reference_topic: str | None = "/amcl_pose",
           image_topic: str | None = None, belief_every: int = 5, max_particles: int = 500,
           recording: Recording | None = None, tum_prefix=None, frame_interval_s: float = 0.0) -> dict:
    """Replay a recording through the tracker and write the output MCAP; returns the metrics dict.

    :param plan: Floorplan replacing the recording's attachment (required for ROS 2 bags).
    :param method: ``histogram``, ``particle`` or ``hybrid`` (default: the config's).
    :param conf: config dict (sections ``tracker``, ``localizer``), e.g. ``load_config(name)``.
    :param frame_interval_s: ROS 2 odometry-only inputs: one frame per this many seconds (the
        odometry in between composed); 0 = a frame per odometry message.
    :param tum_prefix: also write TUM trajectories ``<prefix>estimate.tum`` (and
        ``groundtruth.tum`` / ``reference.tum`` when present) for evo and other tools.
    :returns: ``frames`` (replayed), ``skipped`` (by reason), ``frames_skipped``, ``damage`` (what the
        reader lost), ``sequential`` (metrics vs ground truth, when present), ``reference`` (ROS 2:
        distances to the reference track), ``seconds`` and ``fps`` (replay alone).
    :raises ReplayError: unreadable input, no plan, no frames, output path == input path.
    """
    in_path, out_path = Path(in_path), Path(out_path)
    if out_path.exists() and in_path.exists() and out_path.resolve() == in_path.resolve():
        raise ReplayError(f"output {out_path} is the input file; refusing to overwrite it")
    rec = recording if recording is not None else read_input(in_path, plan, topics, reference_topic, image_topic,
                                                             frame_interval_s)
    if rec.plan is None:
        why = rec.report.get("floorplan_error")
        raise ReplayError(f"{in_path}: no floorplan: " + (f"its floorplan.json attachment is unusable ({why}); "
                          if why else "the recording has no floorplan.json attachment; ") + "pass --plan")
    if not rec.frames:
        raise ReplayError(f"{in_path}: no replayable frames (skipped: {rec.report.get('skipped') or 'none'}; "
                          f"damage: {_damage(rec.report)})")
    plan = rec.plan
    ros = rec.kind == "ros2"
    if not ros and not any(f.observation is not None for f in rec.frames):
        rays = (topics or {}).get("rays", "/rays")
        raise ReplayError(f"{in_path}: no observations: topic {rays!r} (semtrack.RayObservation) is missing or "
                          "empty, and semtrack has no image-based ray predictor yet")
    if ros and method is None and not ((conf or {}).get("tracker") or {}).get("method"):
        method = "particle"  # odometry only: no volume to update a histogram with; particles are cheap
    tracker = make_tracker(plan, method, conf, seed)
    start_pose = None
    if ros:
        start_pose = _ros_start_pose(rec)
        if start_pose is None:
            raise ReplayError(f"{in_path}: odometry-only replay needs a start pose: no {reference_topic!r} pose "
                              "and no map -> odom transform in the file")
        start_at(tracker, start_pose)
    child = "base_link" if ros else "camera"

    input_hash = hashlib.sha256(in_path.read_bytes()).hexdigest() if in_path.exists() else ""
    out = JsonMcapWriter(out_path)
    estimates = np.zeros((len(rec.frames), 3))
    dropped: Counter = Counter()
    t_start = time.perf_counter()
    try:
        from ..floorplan.io import floorplan_to_dict
        import json

        out.metadata("semtrack.replay", {"input_sha256": input_hash, "method": str(method or "config"),
                                         "seed": str(seed), "frames": str(len(rec.frames))})
        out.attach(FLOORPLAN_ATTACHMENT, "application/json",
                   json.dumps(floorplan_to_dict(plan), separators=(",", ":")).encode())
        ref = rec.reference if ros else None
        ref_i = 0
        frames = rec.frames
        it = frames
        if progress:
            from tqdm import tqdm

            it = tqdm(frames, desc="replay", unit="frame", leave=False, mininterval=0.5)
        expected_rays = int(tracker.localizer.conf.num_rays)
        for k, f in enumerate(it):
            obs = f.observation
            if obs is not None and obs.num_rays != expected_rays:
                dropped[f"observation_{obs.num_rays}_rays_not_{expected_rays}"] += 1
                obs = None  # the frame still moves the belief; its rays cannot be scored
            try:
                est = tracker.step(f.odometry, obs)
            except SemtrackError as exc:
                raise ReplayError(f"{in_path}: the tracker failed at frame {k} (t = {f.stamp_ns} ns): {exc}") from exc
            pose = np.asarray(est.pose, dtype=np.float64)
            estimates[k] = pose
            t = f.stamp_ns
            if ref is not None:
                while ref_i < len(ref["stamps_ns"]) and ref["stamps_ns"][ref_i] <= t:
                    rt = int(ref["stamps_ns"][ref_i])
                    out.write("/reference", "foxglove.PoseInFrame", rt, fx.pose_in_frame(rt, "map", ref["poses"][ref_i]))
                    ref_i += 1
            _write_frame(out, k, t, f, est, pose, plan, child, belief_every, max_particles, getattr(tracker, "grid", None))
        out.close()
    except BaseException:
        out.abort()
        raise
    seconds = time.perf_counter() - t_start

    metrics = {
        "frames": len(rec.frames),
        "skipped": dict(rec.report.get("skipped", {})),
        "frames_skipped": int(rec.report.get("frames_skipped", 0)),
        "damage": _damage(rec.report),
        "input": str(in_path), "output": str(out_path), "kind": rec.kind,
        "method": str(getattr(tracker.conf.method, "value", tracker.conf.method)), "seed": seed,
        "seconds": round(seconds, 3), "fps": round(len(rec.frames) / seconds, 2) if seconds > 0 else None,
        "warnings": list(rec.report.get("warnings", []))[:50],
    }
    if dropped:
        metrics["observations_dropped"] = dict(dropped)
    for key in ("frames_expected", "frames_lost", "odometry_bridged", "odometry_gap_unbridged", "out_of_order_messages",
                "undecodable_messages"):
        if rec.report.get(key):
            metrics[key] = rec.report[key]
    if not ros and rec.has_ground_truth:
        gt = np.array([f.ground_truth for f in rec.frames])
        metrics["sequential"] = _jsonable(sequential_metrics(estimates, gt))
    if tum_prefix is not None:
        metrics["tum"] = write_tum_files(tum_prefix, rec, estimates)
    if ros:
        metrics["odometry"] = rec.report.get("odometry")
        metrics["start_pose"] = [round(float(v), 4) for v in start_pose]
        if rec.reference is not None and len(rec.reference["poses"]):
            metrics["reference"] = reference_distances(rec, estimates, start_pose)
    return metrics


def write_tum_files(prefix, rec: Recording, estimates: np.ndarray) -> list[str]:
    """TUM files of the estimates, the ground truth and the reference track (time: log time, s)."""
    from .tum import se2_to_tum, write_tum

    prefix = str(prefix)
    stamps = np.array([f.stamp_ns for f in rec.frames], dtype=np.int64) * 1e-9
    written = [str(write_tum(prefix + "estimate.tum", se2_to_tum(stamps, estimates)))]
    if rec.has_ground_truth:
        gt = np.array([f.ground_truth for f in rec.frames])
        written.append(str(write_tum(prefix + "groundtruth.tum", se2_to_tum(stamps, gt))))
    ref = rec.reference
    if ref is not None and len(ref["poses"]):
        written.append(str(write_tum(prefix + "reference.tum",
                                     se2_to_tum(np.asarray(ref["stamps_ns"]) * 1e-9, ref["poses"]))))
    return written


def _damage(report: dict) -> dict:
    s = report.get("scan", {})
    out = {k: s[k] for k in ("truncated", "chunks_damaged", "bytes_unreadable", "messages_lost",
                             "messages_lost_estimate", "complete") if k in s}
    out["damaged_records"] = [{k: d[k] for k in ("offset", "bytes", "reason")} for d in s.get("damaged", [])][:20]
    return out


def _write_frame(out, k, t, f, est, pose, plan, child, belief_every, max_particles, grid):
    out.write("/estimate", "foxglove.PoseInFrame", t, fx.pose_in_frame(t, "map", pose))
    if est.particles is not None and max_particles > 0:
        P = np.asarray(est.particles)
        if len(P) > max_particles:
            P = P[np.linspace(0, len(P) - 1, max_particles).astype(np.int64)]
        out.write_raw("/particles", "foxglove.PosesInFrame", t, fx.encode_poses_in_frame(t, "map", P))
    if belief_every and k % belief_every == 0 and est.belief_xy is not None:
        g = getattr(est, "grid", None) or grid
        if g is not None:
            out.write("/belief", "foxglove.Grid", t, fx.grid_msg(t, "map", est.belief_xy, g, z=-0.01))
    if k == 0:
        out.write("/floorplan", "foxglove.SceneUpdate", t, fx.scene_update([fx.floorplan_entity(t, plan)]))
    if f.observation is not None:
        o = f.observation
        out.write("/scene", "foxglove.SceneUpdate", t,
                  fx.scene_update([fx.rays_entity(t, pose, o.depth, o.angles, o.sem_labels)]))
    odom_pose = f.odom_pose if f.odom_pose is not None else pose
    map_odom = compose(pose, inverse(odom_pose))
    out.write("/tf", "foxglove.FrameTransform", t, fx.frame_transform(t, "map", "odom", map_odom))
    out.write("/tf", "foxglove.FrameTransform", t, fx.frame_transform(t, "odom", child, odom_pose))
    if f.ground_truth is not None:
        out.write("/ground_truth", "foxglove.PoseInFrame", t, fx.pose_in_frame(t, "map", f.ground_truth))


def _ros_start_pose(rec: Recording):
    """Map pose of the first frame: first reference pose moved along the odometry to the first
    frame (reference = ``/amcl_pose``), else the first map -> odom transform composed with the first
    odometry pose."""

    ref = rec.reference
    f0 = rec.frames[0]
    if ref is None:
        return None
    odom_t, ref_t = _track_times(rec)
    odom_p = np.array([f.odom_pose for f in rec.frames])
    if len(ref["poses"]):
        rt = int(ref_t[0])
        # the reference pose at its own time, carried by the odometry from then to frame 0
        odo_at_ref = interpolate_poses(odom_t, odom_p, rt)[0]
        return compose(ref["poses"][0], between(odo_at_ref, f0.odom_pose))
    if ref.get("map_to_odom") is not None:
        return compose(ref["map_to_odom"], f0.odom_pose)
    return None


def _track_times(rec: Recording):
    """(frame times, reference times): the producers' header stamps when every frame and reference
    pose has one (they share the robot's clock), else MCAP log times."""
    ref = rec.reference
    hdr = [f.sensor_stamp_ns for f in rec.frames]
    if all(h is not None for h in hdr) and len(ref.get("header_ns", [])) == len(ref["poses"]):
        return np.array(hdr, dtype=np.int64), np.asarray(ref["header_ns"], dtype=np.int64)
    return np.array([f.stamp_ns for f in rec.frames], dtype=np.int64), np.asarray(ref["stamps_ns"], dtype=np.int64)


def reference_distances(rec: Recording, estimates: np.ndarray, start_pose=None) -> dict:
    """Distances between the tracker's track and the reference track at the reference's times
    (the track interpolated in log time; reference poses outside the replayed span are left out),
    and the same for plain odometry carried from the start pose (dead reckoning)."""
    from .ros2 import interp_track

    clock = "header" if all(f.sensor_stamp_ns is not None for f in rec.frames) else "log"
    ref = rec.reference
    stamps, ref_t = _track_times(rec)
    ok, est = interp_track(stamps, estimates, ref_t)
    d = np.hypot(*(est[ok, :2] - ref["poses"][ok, :2]).T)
    yaw = np.abs(angle_diff(est[ok, 2], ref["poses"][ok, 2]))
    odom = np.array([f.odom_pose for f in rec.frames])
    dead = compose(estimates[0] if start_pose is None else np.asarray(start_pose), between(odom[0], odom))
    _, dr = interp_track(stamps, dead, ref_t)
    dd = np.hypot(*(dr[ok, :2] - ref["poses"][ok, :2]).T)
    r = lambda v: round(float(v), 4)  # noqa: E731
    out = {"topic": ref["topic"], "note": "reference estimate (e.g. AMCL), not ground truth",
           "clock": clock,
           "compared": int(ok.sum()), "reference_poses": int(len(ref["poses"]))}
    if ok.any():
        out.update(mean_distance_m=r(d.mean()), median_distance_m=r(np.median(d)), max_distance_m=r(d.max()),
                   final_distance_m=r(d[-1]), mean_yaw_diff_deg=r(np.degrees(yaw.mean())),
                   dead_reckoning_mean_distance_m=r(dd.mean()), dead_reckoning_final_distance_m=r(dd[-1]))
    return out


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else None
    return v
