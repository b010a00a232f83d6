"""``semtrack demo``: the whole pipeline on a generated house, with pictures."""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

    from ..floorplan.model import Floorplan

#: A demo stage after the plan and its bank: (plan, args, output folder, summary) -> None.
Stage = Callable[["Floorplan", argparse.Namespace, Path, dict], None]


def register(sub: argparse._SubParsersAction) -> None:
    from . import HelpFormatter, add_config_options

    p = sub.add_parser(
        "demo",
        formatter_class=HelpFormatter,
        help="run the pipeline end to end on a generated house",
        description="Generate a house, build its ray bank, draw the plan with a fan of cast rays,\n"
        "localise single frames and track a simulated walk (simulated rays); then record a\n"
        "camera walk of rendered images, run the ray networks on it, and track it. Writes\n"
        "plan.json, plan.png, track.png, walk.mcap (images and odometry, as a phone records),\n"
        "walk.replay.mcap (opens in Foxglove), camera.png and summary.json to OUT.\n\n"
        "example:  semtrack demo -o out/",
    )
    p.add_argument("-o", "--output", default="out", help="output folder")
    p.add_argument("--seed", type=int, default=0, help="random seed (house, poses, walk)")
    p.add_argument("--frames", type=int, default=60, help="frames of the simulated walks")
    p.add_argument(
        "--model",
        default=None,
        metavar="PATH",
        help="ray networks for the camera walk (default: the model shipped in semtrack/models/)",
    )
    from .tracking import add_live_options

    add_live_options(p)  # --live streams the camera walk's tracking
    from . import add_force_option

    add_force_option(p, "the files of an earlier demo in OUT")
    add_config_options(p)
    p.set_defaults(func=run, uses_cache=True)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..atomic import write_atomic
    from ..eval.single import sample_poses
    from ..floorplan.generator import generate_house
    from ..floorplan.io import save_floorplan
    from ..rays.bank import build_raybank
    from ..types import ray_angles
    from ..viz import save_plan_figure
    from . import command_config, command_provenance, command_settings, sensor_choice

    args.settings = command_settings(args)
    args.sensor_name, args.sensor_preset, args.conf = sensor_choice(args, command_config(args), args.settings)
    loc = args.conf.localizer
    from . import check_output, command_inputs

    out = check_output(args.output, args.force, inputs=command_inputs(args, args.model), folder=True)
    for name in ("plan.json", "plan.png", "track.png", "walk.mcap", "walk.replay.mcap", "camera.png", "summary.json"):
        check_output(out / name, args.force, inputs=command_inputs(args, args.model))
    out.mkdir(parents=True, exist_ok=True)
    summary: dict = {"seed": args.seed}
    plan = generate_house(args.seed)
    save_floorplan(plan, out / "plan.json")
    summary["plan"] = {
        "rooms": len(plan.rooms),
        "area_m2": round(plan.outline_polygon().area, 1),
        "walls": len(plan.walls),
        "doors": len(plan.doors),
        "windows": len(plan.windows),
    }
    print(f"1. house: {summary['plan']['rooms']} rooms, {summary['plan']['area_m2']} m2 -> {out / 'plan.json'}")

    t0 = time.perf_counter()
    bank = build_raybank(plan, loc.resolution, loc.heading_step_deg, loc.max_range, loc.door_min_dist)
    summary["raybank"] = {"shape": list(bank.depth.shape), "seconds": round(time.perf_counter() - t0, 2)}
    print(f"2. ray bank {bank.depth.shape} (headings, rows, cols) in {summary['raybank']['seconds']} s, cached")

    pose = tuple(float(v) for v in sample_poses(plan, 1, np.random.default_rng(args.seed), clearance=0.5)[0])
    save_plan_figure(
        plan, out / "plan.png", pose, pose[2] + ray_angles(), title=f"{plan.name}: 40 rays, 80 deg field of view"
    )
    print(f"3. plan with the rays seen from {tuple(round(v, 2) for v in pose)} -> {out / 'plan.png'}")

    for step in _later_stages():
        step(plan, args, out, summary)
    summary["provenance"] = command_provenance(args, args.conf, plan)
    write_atomic(out / "summary.json", json.dumps(summary, indent=1).encode())
    print(f"summary -> {out / 'summary.json'}")
    return 0


def _localize_stage(plan: Floorplan, args: argparse.Namespace, out: Path, summary: dict) -> None:
    """Single-frame localisation of random poses with the noisy simulated sensor."""
    from ..eval.single import evaluate_single, format_table

    rows = ("depth", "fused", "fused+room+refine")
    table = evaluate_single([plan], 30, args.sensor_preset, seed=args.seed, conf=args.conf.localizer, rows=rows)
    summary["single_frame"] = table
    print(f"4. single-frame localisation, 30 random poses, {args.sensor_name} simulated rays:")
    print("   " + format_table(table, args.sensor_name).replace("\n", "\n   "))


def _track_stage(plan: Floorplan, args: argparse.Namespace, out: Path, summary: dict) -> None:
    """Track one simulated walk with every method and plot it."""
    from ..eval.track import evaluate_tracking, format_table, plot_walk

    table, runs = evaluate_tracking(
        1,
        args.frames,
        plans=[plan],
        sensor=args.sensor_preset,
        seed=args.seed,
        conf=args.settings,
        progress=False,
        keep_runs=1,
    )
    summary["tracking"] = table
    plot_walk(runs[0], out / "track.png")
    print(f"5. tracking a {args.frames}-frame walk (0.5 s a frame), noisy rays, drifting odometry:")
    print("   " + format_table(table).replace("\n", "\n   "))
    print(f"   plot -> {out / 'track.png'}")


def _camera_stage(plan: Floorplan, args: argparse.Namespace, out: Path, summary: dict) -> None:
    """Record a walk of rendered images, localise it through the ray networks, track it, draw it."""
    import numpy as np

    from ..io.mcap_reader import read_recording
    from ..provenance import command_line
    from ..runs import record, replay
    from ..viz import save_camera_walk_figure

    walk, replayed = out / "walk.mcap", out / "walk.replay.mcap"
    for p in (walk, replayed):
        p.unlink(missing_ok=True)
    record(
        walk,
        plan=plan,
        seed=args.seed,
        num_frames=args.frames,
        images=True,
        rays=False,
        command=command_line(getattr(args, "argv", None)),
    )
    from ..nets.predictor import NetworkPredictor
    from .tracking import live_sinks

    net = NetworkPredictor.load(args.model, threads=1)  # one load for the replay and the figure
    m = replay(
        walk,
        replayed,
        method="particle",
        seed=args.seed,
        progress=False,
        model=net,
        command=command_line(getattr(args, "argv", None)),
        sinks=live_sinks(args),
    )
    seq = m.get("sequential") or {}
    assert isinstance(seq, dict)
    summary["camera_walk"] = {k: m[k] for k in ("frames", "fps", "method") if k in m} | {"sequential": seq}
    print(
        f"6. a {args.frames}-frame camera walk: rendered images + odometry -> {walk}; ray networks + particle "
        f"filter -> {replayed} ({m['fps']} frames/s)"
    )
    print(
        f"   last 10 frames RMSE {seq.get('rmse_last_m', float('nan')):.2f} m, trajectory RMSE "
        f"{seq.get('ate_rmse_m', float('nan')):.2f} m, within 1 m & 30 deg {seq.get('within_1m_30deg', 0):.2f}"
    )
    rec = read_recording(walk)
    truth = np.array([f.ground_truth for f in rec.frames])
    est = _estimates(replayed)
    shown = []
    for k in np.linspace(0, len(rec.frames) - 1, 4).astype(int):
        image = rec.frames[k].image
        assert image is not None
        obs = net.predict_image(image)
        shown.append((image, obs.depth, obs.sem_labels))
    save_camera_walk_figure(
        plan,
        out / "camera.png",
        truth,
        est,
        shown,
        title=f"{plan.name}: tracked from {len(rec.frames)} rendered images",
    )
    print(f"   plot -> {out / 'camera.png'}")


def _estimates(path: Path) -> np.ndarray:
    """The /estimate track of a replay output."""
    import numpy as np
    from mcap.reader import make_reader

    from ..io.foxglove import quaternion_to_yaw
    from ..io.foxglove_sdk import ProtobufDecoder

    poses = []
    decoder = ProtobufDecoder()  # the output's messages are foxglove-sdk protobuf
    with open(path, "rb") as f:
        for schema, _, msg in make_reader(f).iter_messages(topics=["/estimate"]):
            assert schema is not None  # the replay output's channels all have schemas
            p = decoder.decode(schema.name, schema.data, msg.data).pose  # type: ignore[attr-defined]
            q = p.orientation
            poses.append((p.position.x, p.position.y, quaternion_to_yaw(q.x, q.y, q.z, q.w)))
    return np.array(poses)


def _later_stages() -> list[Stage]:
    """Demo stages after the plan and its bank: localisation, tracking, then the camera walk."""
    return [_localize_stage, _track_stage, _camera_stage]
