"""The runs the commands start, each wiring a source, a predictor, a tracker and sinks through
``semtrack.pipeline``:

* ``record``: a simulated walk (``sim.source.walk_frames``) and the simulated ray sensor's
  observations (``pipeline.observation_of``), written as a recording (``RecordingWriter``);
* ``replay``: a semtrack recording or a ROS 2 bag, read tolerantly (``read_input``), tracked
  (``pipeline.run``), written as a Foxglove-ready MCAP (``io.sinks.McapSink``) and optionally
  TUM files (``io.sinks.TumSink``), with metrics against the ground truth or the reference track.

A replay is a pure function of (recording, configuration, seed): the same input and seed give the
same output bytes; the output holds no wall-clock time, and its metadata records what produced it
(``semtrack.provenance``). The input is never overwritten; outputs are written atomically.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from .config import SECTIONS, Range, SemtrackConf, check_ranges, coerce, resolve
from .errors import ConfigError, ReplayError, TrackingError
from .geometry import angle_diff, between, compose, interpolate_poses
from .io.mcap_reader import Recording, read_recording
from .io.mcap_scan import scan_mcap
from .io.mcap_writer import RecordingWriter
from .io.sinks import McapSink, OutputConf, Track, TumSink
from .pipeline import ProgressSink, RunContext, RunResult, Sink, Step, observation_of, run
from .provenance import file_sha256, provenance, provenance_metadata

if TYPE_CHECKING:
    from .floorplan.model import Floorplan
    from .localize.sensor import SensorConf
    from .nets.predictor import NetworkPredictor
    from .track.tracker import Tracker
    from .types import Frame, Observation

#: Configuration sections: the root schema's (``semtrack.config.SECTIONS``). A run reads
#: ``tracker``, ``localizer`` (the tracker), ``drift``, ``walk`` (``record``), ``input`` (how
#: recordings are read) and ``output`` (what replay writes).
CONFIG_SECTIONS = tuple(SECTIONS)

Config = Mapping[str, Mapping[str, object]]


@dataclass(frozen=True)
class InputConf:
    """How ``replay`` reads its input.

    :param odometry_topic: odometry topic (default: ``/odom``).
    :param reference_topic: ROS 2: reference pose topic the track starts from and is compared with.
    :param image_topic: ROS 2: ``sensor_msgs/msg/CompressedImage`` topic, if any.
    :param frame_interval_s: ROS 2 odometry-only inputs: one frame per this many seconds (the
        odometry in between composed); 0 = a frame per odometry message.
    """

    odometry_topic: str | None = None
    reference_topic: str | None = "/amcl_pose"
    image_topic: str | None = None
    frame_interval_s: float = 0.0

    #: Each setting's range (``config.check_ranges``).
    RANGES: ClassVar[dict[str, Range]] = {"frame_interval_s": Range(0.0, 3600.0, "an interval in [0, 3600] seconds")}

    def __post_init__(self) -> None:
        check_ranges(self)


def _sections(conf: Config | SemtrackConf | None) -> dict[str, dict[str, object]]:
    """The settings given, by section, validated against the root schema (``config.resolve``:
    an unknown section or key, or a bad value, raises ``ConfigError`` naming it)."""
    if isinstance(conf, SemtrackConf):
        conf = conf.to_dict()
    conf = dict(conf or {})
    resolve(conf)
    return {k: dict(v or {}) for k, v in conf.items()}


# =========================================================================== record


def record(
    out_path: str | Path,
    plan: Floorplan | None = None,
    seed: int = 0,
    num_frames: int = 200,
    sensor: str | SensorConf = "noisy",
    fps: float | None = None,
    conf: Config | None = None,
    frames_per_chunk: int = 10,
    images: bool = False,
    rays: bool = True,
    command: str | None = None,
    sinks: Sequence[Sink] = (),
) -> dict[str, object]:
    """Simulate a walk and write it as a recording. Returns {frames, bytes, plan, path}.

    :param sinks: sinks that see every frame as it is simulated (``io.live.LiveSink``): a
        recording has no tracker, so each step's estimate is the walk's true pose.

    :param sensor: the simulated sensor: a preset name (``noisy``, ``oracle``) or a ``SensorConf``.
    :param command: the command line recorded in the provenance (the CLI's; default: this call).
    :param images: also render every frame (``semtrack.render``, settings from the ``render``
        section) and write ``/camera/image`` (JPEG) and ``/camera/calibration``, as a phone
        would record; the rays are still the simulated sensor's.
    :param rays: write the simulated sensor's rays (``/rays``); False with ``images`` makes a
        recording like a phone's, which ``replay`` localises through the networks.
    """
    from .localize.sensor import SimulatedSensor
    from .maps import PlanMaps
    from .sim.source import walk_frames

    if not rays and not images:
        raise ConfigError("record: a recording without rays needs images (images=True, --images)")
    sections = _sections(conf)
    if plan is None:
        from .floorplan.generator import generate_house

        plan = generate_house(seed)
    maps = PlanMaps(plan)  # shared by the walk planner and the sensor
    walk = walk_frames(maps, seed, num_frames, sections.get("walk"), sections.get("drift"), fps)
    predictor = SimulatedSensor(maps, sensor, seed)
    camera = _FrameCamera(plan, seed, sections.get("render"), walk.pitch_roll) if images else None
    meta: dict[str, object] = {
        "frames": len(walk.frames),
        "seed": seed,
        "sensor": sensor if isinstance(sensor, str) else "custom",
        "plan": plan.name,
        "generator": "semtrack record",
    }
    used = {**sections, "sensor": dataclasses.asdict(predictor.conf)}  # the sensor actually simulated
    prov = provenance(used, seed=seed, plan=plan, command=command or "semtrack.runs.record()")
    meta.update(provenance_metadata(prov))
    live = _StepFeed(sinks, plan, len(walk.frames), provenance_metadata(prov))
    with RecordingWriter(out_path, plan, frames_per_chunk=frames_per_chunk, metadata=meta) as w, live:
        for f in walk.frames:
            jpeg = camera.jpeg(f) if camera is not None else None
            obs = observation_of(f, predictor) if rays else None
            w.write_frame(
                f.stamp_ns,
                odometry=f.odometry,
                observation=obs,
                image=jpeg,
                ground_truth=f.ground_truth,
                fov_deg=camera.fov_deg if camera is not None else None,
            )
            live.write(f, obs, jpeg)
    return {
        "frames": len(walk.frames),
        "bytes": Path(out_path).stat().st_size,
        "plan": plan.name,
        "path": str(out_path),
    }


class _StepFeed:
    """Feeds a recording's frames to sinks as steps whose estimate is the true pose (``record``
    has no tracker); opened and closed by ``with`` (aborted on an exception)."""

    def __init__(self, sinks: Sequence[Sink], plan: Floorplan, total: int, metadata: dict[str, str]) -> None:
        self.sinks = list(sinks)
        self.context = RunContext(plan, name="record", total=total, metadata=metadata)
        self.opened: list[Sink] = []

    def __enter__(self) -> _StepFeed:
        for s in self.sinks:
            s.open(self.context)
            self.opened.append(s)
        return self

    def write(self, frame: Frame, obs: Observation | None, jpeg: bytes | None) -> None:
        if not self.sinks or frame.ground_truth is None:
            return
        from .types import Estimate

        image = None
        if jpeg is not None:
            import cv2

            bgr = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
            image = None if bgr is None else np.ascontiguousarray(bgr[..., ::-1])
        f = dataclasses.replace(frame, observation=obs, image=image)
        est = Estimate(frame.index, np.asarray(frame.ground_truth, dtype=np.float64), np.zeros((3, 3)))
        for s in self.sinks:
            s.write(Step(frame.index, f, obs, est))

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: object) -> None:
        for s in self.opened:
            if exc_type is None:
                s.close()
            else:
                s.abort()


class _FrameCamera:
    """Renders the frames of a simulated walk: one scene (heights, materials, furniture) per
    recording, a camera height per walk drawn from the render settings, the walk's pitch and
    roll per frame, and seeded camera effects per frame."""

    def __init__(
        self, plan: Floorplan, seed: int, render_conf: Mapping[str, object] | None, pitch_roll: np.ndarray
    ) -> None:
        from .config import coerce
        from .render import RenderConf, Renderer, build_scene

        conf = coerce(RenderConf, render_conf, "render")
        self.renderer = Renderer(conf)
        self.scene = build_scene(plan, seed, conf)
        self.seed = seed
        self.height = float(np.random.default_rng([seed, 0xCA3E]).uniform(*conf.camera_height))
        self.pitch_roll_deg = np.degrees(pitch_roll)
        self.fov_deg = float(conf.camera.hfov_deg)

    def jpeg(self, frame: Frame) -> bytes:
        from .render import View

        assert frame.ground_truth is not None  # a simulated walk's frames carry their true poses
        x, y, yaw = (float(v) for v in frame.ground_truth)
        pitch, roll = (float(v) for v in self.pitch_roll_deg[frame.index])
        sample = self.renderer.render(
            self.scene, View(x, y, yaw, self.height, pitch, roll), seed=self.seed * 100_003 + frame.index
        )
        assert sample.jpeg is not None
        return sample.jpeg


# =========================================================================== tracker glue


def make_tracker(
    plan: Floorplan,
    method: str | None = None,
    conf: Config | None = None,
    seed: int = 0,
    cache_dir: str | Path | None = None,
) -> Tracker:
    """The Tracker of the configuration ``conf`` (sections ``tracker``, ``localizer``), with
    ``method`` overriding ``tracker.method``."""
    from .localize.localizer import Localizer
    from .track.tracker import Tracker

    sections = _sections(conf)
    tconf = dict(sections.get("tracker") or {})
    if method:
        tconf["method"] = method
    localizer = Localizer(plan, sections.get("localizer") or None, cache_dir=cache_dir)
    return Tracker(plan, localizer, tconf, seed=seed)


def start_at(tracker: Tracker, pose: np.ndarray, sigma_xy: float = 0.2, sigma_yaw: float = 0.1) -> None:
    """Start ``tracker`` at a known pose with a Gaussian spread (odometry-only replays, where no
    observation ever initialises the filters)."""
    cov = np.diag([sigma_xy**2, sigma_xy**2, sigma_yaw**2])
    try:
        tracker.start_at(np.asarray(pose, dtype=np.float64), cov)
    except TrackingError as exc:
        raise ReplayError(f"cannot start the replay at the recording's first pose: {exc}") from None


# =========================================================================== replay


def read_input(in_path: str | Path, plan: Floorplan | None = None, conf: InputConf = InputConf()) -> Recording:
    """Read a semtrack recording or a ROS 2 bag (told apart by their schemas)."""
    from .io.ros2 import is_ros2, read_ros2

    scan = scan_mcap(in_path)
    if is_ros2(scan):
        return read_ros2(
            in_path,
            odom_topic=conf.odometry_topic or "/odom",
            reference_topic=conf.reference_topic,
            image_topic=conf.image_topic,
            plan=plan,
            scan=scan,
            frame_interval_s=conf.frame_interval_s,
        )
    topics = {"odometry": conf.odometry_topic} if conf.odometry_topic else None
    return read_recording(in_path, topics=topics, plan=plan, scan=scan)


def replay(
    in_path: str | Path,
    out_path: str | Path,
    plan: Floorplan | None = None,
    method: str | None = None,
    conf: Config | None = None,
    seed: int = 0,
    progress: bool = True,
    *,
    recording: Recording | None = None,
    tum_prefix: str | Path | None = None,
    command: str | None = None,
    model: str | NetworkPredictor | None = None,
    sinks: Sequence[Sink] = (),
    ros2_path: str | Path | None = None,
) -> dict[str, object]:
    """Replay a recording through the tracker and write the output MCAP; returns the metrics dict.

    :param sinks: more sinks that see every step (e.g. ``io.live.LiveSink``, the live view).
    :param ros2_path: also write ``/estimate`` (and ``/ground_truth``, ``/reference``) as
        ``geometry_msgs/msg/PoseStamped`` CDR to this MCAP (``io.ros2_out.Ros2PoseSink``), for
        ROS 2 tools and ``evo_ape mcap``.

    :param plan: Floorplan replacing the recording's attachment (required for ROS 2 bags).
    :param method: ``histogram``, ``particle`` or ``hybrid`` (default: the config's; ``particle``
        for ROS 2 odometry-only inputs).
    :param conf: configuration sections (``CONFIG_SECTIONS``): ``tracker``, ``localizer``,
        ``input`` (``InputConf``), ``output`` (``io.sinks.OutputConf``).
    :param recording: an already read input (benchmarks), instead of reading ``in_path``.
    :param model: the ray networks for the recording's images (``/camera/image``): a checkpoint,
        ``reference:DEPTH,SEMANTIC``, an already loaded ``NetworkPredictor`` (a caller that also
        uses it, like the demo), or None: the shipped model when the recording has images but no
        rays. With a model, frames with an image get the networks' rays, not recorded ones.
    :param command: the command line recorded in the provenance (the CLI's; default: this call).
    :param tum_prefix: also write TUM trajectories ``<prefix>estimate.tum`` (and
        ``groundtruth.tum`` / ``reference.tum`` when present) for evo and other tools.
    :returns: ``frames`` (replayed), ``skipped`` (by reason), ``frames_skipped``, ``damage`` (what the
        reader lost), ``sequential`` (metrics vs ground truth, when present), ``reference`` (ROS 2:
        distances to the reference track), ``seconds`` and ``fps`` (replay alone), ``provenance``.
    :raises ReplayError: unreadable input, no plan, no frames, output path == input path.
    """
    in_path, out_path = Path(in_path), Path(out_path)
    if out_path.exists() and in_path.exists() and out_path.resolve() == in_path.resolve():
        raise ReplayError(f"output {out_path} is the input file; refusing to overwrite it")
    sections = _sections(conf)
    in_conf = coerce(InputConf, sections.pop("input", None), "input")
    out_conf = coerce(OutputConf, sections.pop("output", None), "output")
    rec = recording if recording is not None else read_input(in_path, plan, in_conf)
    plan = _check_replayable(rec, in_path, in_conf)
    ros = rec.kind == "ros2"
    predictor = None
    has_images = any(f.image is not None for f in rec.frames)
    if has_images and (model is not None or not any(f.observation is not None for f in rec.frames)):
        from .nets.predictor import NetworkPredictor

        if isinstance(model, NetworkPredictor):
            predictor = model
        else:
            predictor = NetworkPredictor.load(model, threads=1)  # one frame at a time: 1 thread is fastest
        for f in rec.frames:
            if f.image is not None:
                f.observation = None  # the networks see the image
    pdr = starts_at_ground_truth(rec)
    if (ros or pdr) and method is None and not (sections.get("tracker") or {}).get("method"):
        method = "particle"  # odometry only: no volume to update a histogram with; particles are cheap
    if pdr:  # odometry only on a large floor (a mall): no rays are scored, a coarser bank will do
        sections.setdefault("localizer", {}).setdefault("resolution", PDR_RESOLUTION_M)
        _pdr_motion_defaults(sections)
    tracker = make_tracker(plan, method, sections, seed)
    start_pose = None
    if ros:
        start_pose = _ros_start_pose(rec)
        if start_pose is None:
            raise ReplayError(
                f"{in_path}: odometry-only replay needs a start pose: no {in_conf.reference_topic!r} "
                "pose and no map -> odom transform in the file"
            )
        start_at(tracker, start_pose)
    if pdr:
        start_pose = start_at_ground_truth(rec, tracker, in_path)
    reference = (
        Track(np.asarray(rec.reference["stamps_ns"]), np.asarray(rec.reference["poses"]))
        if ros and rec.reference is not None
        else None
    )

    method_name = str(getattr(tracker.conf.method, "value", tracker.conf.method))
    used = {**sections, "input": dataclasses.asdict(in_conf), "output": dataclasses.asdict(out_conf)}
    prov = provenance(used, seed=seed, plan=plan, command=command or "semtrack.runs.replay()")
    input_hash = file_sha256(in_path) if in_path.exists() else ""
    record_meta = {
        "input_sha256": input_hash,
        "method": str(method or "config"),
        "seed": str(seed),
        "frames": str(len(rec.frames)),
    }
    all_sinks: list[Sink] = [
        McapSink(
            out_path,
            out_conf,
            child_frame="base_link" if ros else "camera",
            records={"semtrack.replay": record_meta},
            reference=reference,
        )
    ]
    if tum_prefix is not None:
        all_sinks.append(TumSink(tum_prefix, reference))
    if ros2_path is not None:
        from .io.ros2_out import Ros2PoseSink

        all_sinks.append(Ros2PoseSink(ros2_path, reference=reference))
    all_sinks += list(sinks)
    all_sinks.append(ProgressSink("replay", enabled=progress))
    context = RunContext(plan, name=str(in_path), total=len(rec.frames), metadata=provenance_metadata(prov))
    result = run(rec.frames, tracker, context, predictor=predictor, sinks=all_sinks)

    return _replay_metrics(rec, result, in_path, out_path, method_name, seed, start_pose) | {"provenance": prov}


def _replay_metrics(
    rec: Recording,
    result: RunResult,
    in_path: Path,
    out_path: Path,
    method: str,
    seed: int,
    start_pose: np.ndarray | None,
) -> dict[str, object]:
    """The replay's metrics dict (see ``replay``), without its provenance."""
    metrics: dict[str, object] = {
        "frames": result.frames,
        "skipped": dict(rec.report.get("skipped", {})),
        "frames_skipped": int(rec.report.get("frames_skipped", 0)),
        "damage": _damage(rec.report),
        "input": str(in_path),
        "output": str(out_path),
        "kind": rec.kind,
        "method": method,
        "seed": seed,
        "seconds": round(result.seconds, 3),
        "fps": result.fps,
        "warnings": list(rec.report.get("warnings", []))[:50],
    }
    if result.observations_dropped:
        metrics["observations_dropped"] = result.observations_dropped
    for key in (
        "frames_expected",
        "frames_lost",
        "odometry_bridged",
        "odometry_gap_unbridged",
        "out_of_order_messages",
        "undecodable_messages",
    ):
        if rec.report.get(key):
            metrics[key] = rec.report[key]
    if rec.kind != "ros2" and result.ground_truth is not None:
        from .eval.metrics import walk_metrics

        metrics["sequential"] = _jsonable(walk_metrics(result.estimates, result.ground_truth))
    if starts_at_ground_truth(rec):
        metrics.update(waypoint_errors(rec, result.estimates))
    if "tum" in result.summary:
        metrics["tum"] = result.summary["tum"]
    if rec.kind == "ros2":
        metrics["odometry"] = rec.report.get("odometry")
        if start_pose is not None:
            metrics["start_pose"] = [round(float(v), 4) for v in start_pose]
        if rec.reference is not None and len(rec.reference["poses"]):
            metrics["reference"] = reference_distances(rec, result.estimates, start_pose)
    return metrics


def _check_replayable(rec: Recording, in_path: Path, in_conf: InputConf) -> Floorplan:
    """The recording's plan, or a ReplayError saying why the recording cannot be replayed."""
    if rec.plan is None:
        why = rec.report.get("floorplan_error")
        raise ReplayError(
            f"{in_path}: no floorplan: "
            + (
                f"its floorplan.json attachment is unusable ({why}); "
                if why
                else "the recording has no floorplan.json attachment; "
            )
            + "pass --plan"
        )
    if not rec.frames:
        raise ReplayError(
            f"{in_path}: no replayable frames (skipped: {rec.report.get('skipped') or 'none'}; "
            f"damage: {_damage(rec.report)})"
        )
    if (
        rec.kind != "ros2"
        and not starts_at_ground_truth(rec)
        and not any(f.observation is not None or f.image is not None for f in rec.frames)
    ):
        raise ReplayError(
            f"{in_path}: nothing to localise with: neither rays ('/rays', semtrack.RayObservation) "
            "nor images ('/camera/image', foxglove.CompressedImage) in the recording"
        )
    return rec.plan


def _damage(report: Mapping[str, object]) -> dict[str, object]:
    s = report.get("scan", {})
    assert isinstance(s, Mapping)
    from .io.mcap_scan import is_complete

    out: dict[str, object] = {
        k: s[k]
        for k in (
            "truncated",
            "chunks_damaged",
            "bytes_unreadable",
            "messages_lost",
            "messages_lost_estimate",
            "footer_reached",
        )
        if k in s
    }
    out["damaged_records"] = [{k: d[k] for k in ("offset", "bytes", "reason")} for d in s.get("damaged", [])][:20]
    out["complete"] = is_complete(dict(s))  # never true when anything was lost, whatever the scan said
    return out


# =========================================================================== ROS 2 reference track


def _ros_start_pose(rec: Recording) -> np.ndarray | None:
    """Map pose of the first frame: first reference pose moved along the odometry to the first
    frame (reference = ``/amcl_pose``), else the first map -> odom transform composed with the first
    odometry pose."""
    ref = rec.reference
    f0 = rec.frames[0]
    if ref is None:
        return None
    assert f0.odom_pose is not None  # the ROS 2 reader gives every frame its odometry pose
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


def _track_times(rec: Recording) -> tuple[np.ndarray, np.ndarray]:
    """(frame times, reference times): the producers' header stamps when every frame and reference
    pose has one (they share the robot's clock), else MCAP log times."""
    ref = rec.reference
    assert ref is not None
    hdr = [f.sensor_stamp_ns for f in rec.frames]
    if all(h is not None for h in hdr) and len(ref.get("header_ns", [])) == len(ref["poses"]):
        return np.array(hdr, dtype=np.int64), np.asarray(ref["header_ns"], dtype=np.int64)
    return np.array([f.stamp_ns for f in rec.frames], dtype=np.int64), np.asarray(ref["stamps_ns"], dtype=np.int64)


def reference_distances(
    rec: Recording, estimates: np.ndarray, start_pose: np.ndarray | None = None
) -> dict[str, object]:
    """Distances between the tracker's track and the reference track at the reference's times
    (the track interpolated in log time; reference poses outside the replayed span are left out),
    and the same for plain odometry carried from the start pose (dead reckoning)."""
    from .io.ros2 import interp_track

    clock = "header" if all(f.sensor_stamp_ns is not None for f in rec.frames) else "log"
    ref = rec.reference
    assert ref is not None
    stamps, ref_t = _track_times(rec)
    ok, est = interp_track(stamps, estimates, ref_t)
    d = np.hypot(*(est[ok, :2] - ref["poses"][ok, :2]).T)
    yaw = np.abs(angle_diff(est[ok, 2], ref["poses"][ok, 2]))
    odom = np.array([f.odom_pose for f in rec.frames])
    dead = compose(estimates[0] if start_pose is None else np.asarray(start_pose), between(odom[0], odom))
    _, dr = interp_track(stamps, dead, ref_t)
    dd = np.hypot(*(dr[ok, :2] - ref["poses"][ok, :2]).T)

    def r(v: float) -> float:
        return round(float(v), 4)

    out: dict[str, object] = {
        "topic": ref["topic"],
        "note": "reference estimate (e.g. AMCL), not ground truth",
        "clock": clock,
        "compared": int(ok.sum()),
        "reference_poses": int(len(ref["poses"])),
    }
    if ok.any():
        out.update(
            mean_distance_m=r(d.mean()),
            median_distance_m=r(np.median(d)),
            max_distance_m=r(d.max()),
            final_distance_m=r(d[-1]),
            mean_yaw_diff_deg=r(np.degrees(yaw.mean())),
            dead_reckoning_mean_distance_m=r(dd.mean()),
            dead_reckoning_final_distance_m=r(dd[-1]),
        )
    return out


def _jsonable(v: object) -> object:
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else None
    return v


# =========================================================================== batch replay


@dataclass(frozen=True)
class ReplayTask:
    """One recording of a batch replay and where its outputs go (``replay_one`` runs it)."""

    input: str
    output: str
    json: str
    plan: Floorplan | None = None
    method: str | None = None
    conf: dict[str, dict[str, object]] | None = None
    seed: int = 0
    tum_prefix: str | None = None
    ros2_path: str | None = None
    model: str | None = None
    command: str | None = None


def replay_one(task: ReplayTask) -> dict[str, object]:
    """Replay one recording of a batch and write its metrics JSON; returns a short summary
    (frames, fps, outputs, ATE when there is ground truth)."""
    import json

    from .atomic import write_atomic

    m = replay(
        task.input,
        task.output,
        plan=task.plan,
        method=task.method,
        conf=task.conf,
        seed=task.seed,
        progress=False,
        tum_prefix=task.tum_prefix,
        ros2_path=task.ros2_path,
        model=task.model,
        command=task.command,
    )
    write_atomic(Path(task.json), (json.dumps(m, indent=1, sort_keys=True) + "\n").encode())
    seq = m.get("sequential")
    out: dict[str, object] = {
        "input": task.input,
        "output": task.output,
        "json": task.json,
        "frames": m["frames"],
        "fps": m["fps"],
    }
    if isinstance(seq, Mapping) and "ate_rmse_m" in seq:
        out["ate_rmse_m"] = seq["ate_rmse_m"]
    return out


def batch_tasks(
    inputs: Sequence[str | Path], out_dir: str | Path, *, tum: bool = False, ros2: bool = False, **common: object
) -> list[ReplayTask]:
    """A ``ReplayTask`` per input: ``OUTDIR/<stem>.replay.mcap``, ``<stem>.metrics.json`` and, when
    asked, ``<stem>.estimate.tum`` (...) and ``<stem>.ros2.mcap``. Two inputs of the same file name
    are an error (their outputs would collide)."""
    out = Path(out_dir)
    stems: dict[str, str] = {}
    for p in inputs:
        stem = Path(p).stem
        if stem in stems:
            raise ReplayError(f"{p} and {stems[stem]} would write the same outputs in {out}/ ({stem}.*)")
        stems[stem] = str(p)
    return [
        ReplayTask(
            str(p),
            str(out / f"{Path(p).stem}.replay.mcap"),
            str(out / f"{Path(p).stem}.metrics.json"),
            tum_prefix=str(out / f"{Path(p).stem}.") if tum else None,
            ros2_path=str(out / f"{Path(p).stem}.ros2.mcap") if ros2 else None,
            **common,  # type: ignore[arg-type]
        )
        for p in inputs
    ]


# =========================================================================== odometry-only phone walks

#: Odometry-only recordings that start at their first ground-truth pose (``semtrack import ilc``):
#: the localizer's grid (the filter's free space) unless ``localizer.resolution`` is set.
PDR_RESOLUTION_M = 0.2
#: Their start: the first waypoint with this position spread (the survey's accuracy, metres) ...
PDR_START_SIGMA_XY_M = 0.5
#: ... and this heading spread around the phone's own heading (radians): the offset between the
#: phone's rotation-vector heading and the map is left to the filter, which keeps the headings
#: whose particles stay in the free space.
PDR_START_SIGMA_YAW_RAD = 0.25


def _pdr_motion_defaults(sections: dict[str, dict[str, object]]) -> None:
    """The odometry-only motion model of a phone's dead reckoning (``sim.pdr.PdrConf``'s error
    model), where not configured: the step-length model's error (``sigma_step_m``, a fraction of
    the distance walked) is a per-walker constant, so it is each particle's translation scale
    spread (``DriftMotionConf.scale_sigma``); steps counted while turning on the spot are
    ``sigma_xy_rot`` (``sigma_turn_m``). The recording's per-frame covariance restates the same
    step-length error as white noise, so it is not added on top (``use_odometry_cov``)."""
    from .sim.pdr import PdrConf

    pdr = PdrConf()
    odo = sections.setdefault("tracker", {}).setdefault("odometry", {})
    assert isinstance(odo, dict)
    motion = odo.setdefault("motion", {})
    assert isinstance(motion, dict)
    motion.setdefault("scale_sigma", pdr.sigma_step_m)
    motion.setdefault("sigma_xy_rot", pdr.sigma_turn_m)
    motion.setdefault("use_odometry_cov", False)


def starts_at_ground_truth(rec: Recording) -> bool:
    """An odometry-only semtrack recording that starts at its first ground-truth pose (metadata
    ``start=ground_truth``, as ``semtrack import ilc`` writes): tracked with the map alone."""
    return rec.kind != "ros2" and rec.metadata.get("start") == "ground_truth"


def start_at_ground_truth(rec: Recording, tracker: Tracker, in_path: Path) -> np.ndarray:
    """Start ``tracker`` at the first frame's ground-truth position and the recording's
    ``start_heading_rad`` (the phone's heading, not the survey's), spread by ``PDR_START_SIGMA_*``.
    From there the tracker is odometry-only (``track.tracker``: walls as hard constraints, the
    estimate following the odometry). Returns the start pose."""
    gt = rec.frames[0].ground_truth
    if gt is None:
        raise ReplayError(
            f"{in_path}: an odometry-only recording must have ground truth on its first frame "
            "(the first waypoint) to start from"
        )
    try:
        heading = float(rec.metadata.get("start_heading_rad", "0"))
    except ValueError:
        raise ReplayError(
            f"{in_path}: metadata start_heading_rad is not a number: {rec.metadata.get('start_heading_rad')!r}"
        ) from None
    pose = np.array([gt[0], gt[1], heading if math.isfinite(heading) else 0.0])
    start_at(tracker, pose, PDR_START_SIGMA_XY_M, PDR_START_SIGMA_YAW_RAD)
    return pose


def waypoint_errors(rec: Recording, estimates: np.ndarray) -> dict[str, object]:
    """``waypoint_error_m`` (the track) and ``pdr_waypoint_error_m`` (the odometry alone, dead
    reckoned from the first waypoint with the recording's ``start_heading_rad``): distances at the
    frames that carry ground truth (the waypoints), each ``{mean, median, p90, n}``, and the
    per-waypoint errors."""
    idx = [k for k, f in enumerate(rec.frames) if f.ground_truth is not None]
    if not idx or any(f.odom_pose is None for f in rec.frames):
        return {}
    gt = np.array([rec.frames[k].ground_truth for k in idx], dtype=np.float64)
    heading = float(rec.metadata.get("start_heading_rad", "0") or 0)
    start = np.array([gt[0, 0], gt[0, 1], heading])
    odom = np.array([f.odom_pose for f in rec.frames], dtype=np.float64)
    dead = compose(start, between(odom[0], odom))

    def stats(track: np.ndarray) -> tuple[dict[str, float], list[float]]:
        d = np.hypot(*(track[idx, :2] - gt[:, :2]).T)
        return (
            {
                "mean": round(float(d.mean()), 3),
                "median": round(float(np.median(d)), 3),
                "p90": round(float(np.percentile(d, 90)), 3),
                "n": len(d),
            },
            [round(float(v), 3) for v in d],
        )

    est, est_all = stats(np.asarray(estimates, dtype=np.float64))
    pdr, pdr_all = stats(dead)
    return {
        "waypoint_error_m": est,
        "pdr_waypoint_error_m": pdr,
        "waypoints": {
            "frames": idx,
            "error_m": est_all,
            "pdr_error_m": pdr_all,
            "start_pose": [round(float(v), 4) for v in start],
        },
    }
