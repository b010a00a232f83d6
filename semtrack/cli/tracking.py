"""``semtrack record`` and ``semtrack replay``: MCAP recordings in, tracked MCAP out."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from . import add_config_options, add_sensor_option, add_setting, check_output, command_inputs


def register(sub: argparse._SubParsersAction) -> None:
    from . import HelpFormatter

    p = sub.add_parser(
        "record",
        formatter_class=HelpFormatter,
        help="simulate a walk in a plan and write it as an MCAP recording",
        description="Simulate a camera walking through a plan (drifting odometry, simulated ray sensor)\n"
        "and write it as a self-contained MCAP recording: /odom (semtrack.Odometry), /rays\n"
        "(semtrack.RayObservation), /ground_truth (foxglove.PoseInFrame), /tf (map -> odom\n"
        "-> camera) and the plan as the attachment floorplan.json. The file opens in\n"
        "Foxglove; layout in logs/README.md. The same plan and seed give the same file.\n\n"
        "examples:\n"
        "  semtrack generate-house --seed 7 -o house.json\n"
        "  semtrack record --plan house.json --seed 7 --frames 200 -o logs/walk.mcap\n"
        "  semtrack record --seed 7 -o logs/walk.mcap            (generated house of that seed)\n"
        "  semtrack record --seed 7 --frames 60 --images -o logs/walk_images.mcap",
    )
    p.add_argument("--plan", default=None, help="plan JSON; without it, a generated house of seed --seed")
    p.add_argument("--seed", type=int, default=0, help="seed of the walk, odometry drift and sensor noise")
    p.add_argument("--frames", type=int, default=200, help="number of frames")
    add_sensor_option(p)
    p.add_argument(
        "--fps", type=float, default=None, help="frame rate of the stamps; without it, the walk's (2 frames/s)"
    )
    p.add_argument(
        "--images",
        action="store_true",
        help="also render every frame (semtrack.render, the 'render' section) into /camera/image "
        "(foxglove.CompressedImage, JPEG) and /camera/calibration, as a phone would record",
    )
    p.add_argument(
        "--no-rays",
        action="store_true",
        help="with --images: leave the simulated rays out, as in a phone's recording (replay then "
        "localises through the ray networks)",
    )
    p.add_argument("-o", "--output", required=True, help="output .mcap")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    add_live_options(p)
    add_config_options(p)
    p.set_defaults(func=_record)

    p = sub.add_parser(
        "replay",
        formatter_class=HelpFormatter,
        help="track a recording offline and write a Foxglove-ready MCAP",
        description="Run the tracker over a recording as fast as it can and write an MCAP with\n"
        "/estimate (foxglove.PoseInFrame), /particles (foxglove.PosesInFrame), /belief\n"
        "(foxglove.Grid, max over heading), /scene (foxglove.SceneUpdate: plan and predicted\n"
        "rays), /tf and /ground_truth. Inputs: semtrack recordings (semtrack record) and\n"
        "ROS 2 bags (nav_msgs/msg/Odometry on --odom-topic; odometry-only tracking started at\n"
        "the first --reference-topic pose, compared with that track, which is a reference\n"
        "estimate, not ground truth). Damaged files replay what is intact; the --json file\n"
        "always holds `frames` and the frames skipped by reason. The input is never\n"
        "overwritten; the output is written atomically. Same input and seed: same bytes.\n\n"
        "examples:\n"
        "  semtrack replay logs/sample_walk.mcap -o logs/sample_walk.replay.mcap \\\n"
        "      --json logs/sample_walk.metrics.json\n"
        "  semtrack import rosmap depot.yaml -o depot.json\n"
        "  semtrack replay nav2_turtlebot.mcap --plan depot.json -o nav2.replay.mcap \\\n"
        "      --odom-topic /odom --reference-topic /amcl_pose --json nav2.json",
    )
    p.add_argument(
        "input",
        nargs="+",
        help="input .mcap (semtrack recording or ROS 2 bag); several, or a quoted glob ('logs/*.mcap'), "
        "replay them all into the folder -o OUTDIR/ (one task each: --workers N, --ray)",
    )
    p.add_argument(
        "-o",
        "--output",
        required=True,
        help="output .mcap; with several inputs (or a name ending in /) a folder: OUTDIR/<name>.replay.mcap "
        "and <name>.metrics.json per input",
    )
    p.add_argument("--plan", default=None, help="plan JSON; without it, the recording's floorplan.json attachment")
    p.add_argument("--json", default=None, help="write the metrics and skip counts to this JSON file")
    p.add_argument(
        "--method",
        default=None,
        choices=("histogram", "particle", "hybrid"),
        help="tracking method; without it, the config's (histogram), particle for ROS 2 odometry-only",
    )
    p.add_argument("--seed", type=int, default=0, help="tracker seed")
    add_setting(p, "--odom-topic", key="input.odometry_topic", help="odometry topic; none: /odom")
    add_setting(
        p,
        "--reference-topic",
        key="input.reference_topic",
        help="ROS 2: reference pose topic the track is compared with and started from",
    )
    add_setting(
        p, "--image-topic", key="input.image_topic", help="ROS 2: sensor_msgs/msg/CompressedImage topic, if any"
    )
    p.add_argument(
        "--model",
        default=None,
        metavar="PATH",
        help="ray networks for the recording's /camera/image: a checkpoint of semtrack train or "
        "reference:DEPTH.ckpt,SEMANTIC.ckpt (default: the shipped model, when the recording has "
        "images but no rays); with a model, images are used instead of recorded rays",
    )
    p.add_argument(
        "--tum",
        nargs="?",
        const="",
        default=None,
        metavar="PREFIX",
        help="also write TUM trajectories PREFIXestimate.tum (+ groundtruth.tum, reference.tum)",
    )
    add_setting(
        p,
        "--frame-interval",
        key="input.frame_interval_s",
        type=float,
        metavar="SEC",
        help="ROS 2 odometry-only: one tracker frame per SEC seconds, odometry in between composed "
        "(0: a frame per odometry message)",
    )
    add_setting(
        p, "--belief-every", key="output.belief_every", type=int, help="publish /belief every N frames (0: never)"
    )
    add_setting(
        p, "--max-particles", key="output.max_particles", type=int, help="particles published per frame (thinned)"
    )
    p.add_argument(
        "--ros2",
        nargs="?",
        const="",
        default=None,
        metavar="PATH",
        help="also write /estimate (and /ground_truth, /reference) as geometry_msgs/msg/PoseStamped CDR "
        "to this MCAP, for ROS 2 tools and `evo_ape mcap PATH /ground_truth /estimate` "
        "(default path: OUTPUT with .ros2.mcap)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    add_live_options(p)
    from ..parallel import add_parallel_options

    add_parallel_options(p.add_argument_group("batch replay (several inputs: one task each)"))
    add_config_options(p)
    p.set_defaults(func=_replay, uses_cache=True)


def add_live_options(p: argparse.ArgumentParser) -> None:
    """``--live [PORT]`` and ``--live-wait SEC``: the Foxglove live view (``io.live.LiveSink``)."""
    g = p.add_argument_group("live view (Foxglove app: Open connection, ws://localhost:PORT)")
    g.add_argument(
        "--live",
        nargs="?",
        type=int,
        const=8765,
        default=None,
        metavar="PORT",
        help="stream the run to the Foxglove app over WebSocket as it is computed (default port 8765)",
    )
    g.add_argument(
        "--live-wait",
        type=float,
        default=0.0,
        metavar="SEC",
        help="with --live, wait up to SEC seconds for the app to subscribe before the run starts",
    )


def live_sinks(args: argparse.Namespace, child_frame: str = "camera") -> list:
    """The live-view sink the command's ``--live`` asks for (none without it)."""
    if getattr(args, "live", None) is None:
        return []
    from ..io.live import LiveSink

    return [LiveSink(port=args.live, wait_s=args.live_wait, child_frame=child_frame)]


def _record(args: argparse.Namespace) -> int:
    from ..floorplan.io import load_floorplan
    from ..provenance import command_line
    from ..runs import record
    from . import command_config, command_settings, sensor_choice

    out = Path(args.output)
    check_output(out, args.force, command_inputs(args, args.plan))
    plan = load_floorplan(args.plan) if args.plan else None
    settings = command_settings(args)
    _, sensor, _ = sensor_choice(args, command_config(args), settings)
    settings.pop("sensor", None)
    info = record(
        out,
        plan=plan,
        seed=args.seed,
        num_frames=args.frames,
        sensor=sensor,
        fps=args.fps,
        conf=settings,
        images=args.images,
        rays=not args.no_rays,
        command=command_line(getattr(args, "argv", None)),
        sinks=live_sinks(args),
    )
    print(f"recorded {info['frames']} frames ({info['bytes']} bytes, plan {info['plan']!r}) -> {out}")
    return 0


def _replay(args: argparse.Namespace) -> int:
    from ..floorplan.io import load_floorplan
    from ..provenance import command_line
    from ..runs import replay
    from . import command_settings

    inputs = _expand_inputs(args.input)
    if len(inputs) > 1 or args.output.endswith(("/", "\\")) or Path(args.output).is_dir():
        return _replay_batch(args, inputs)
    args.input = inputs[0]
    out = Path(args.output)
    reads = command_inputs(args, args.input, args.plan, args.model)
    check_output(out, args.force, reads, outputs=[args.json])
    outs: list[str | Path] = [out]
    if args.json:
        outs.append(check_output(args.json, args.force, reads, outputs=outs))
    ros2 = None if args.ros2 is None else (args.ros2 or str(out.with_suffix("")) + ".ros2.mcap")
    if ros2 is not None:
        outs.append(check_output(ros2, args.force, reads, outputs=outs))
    tum = None if args.tum is None else (args.tum or str(out.with_suffix("")) + ".")
    if tum is not None:
        for name in ("estimate", "groundtruth", "reference"):
            outs.append(check_output(f"{tum}{name}.tum", args.force, reads, outputs=outs))
    conf = command_settings(args)  # --config, --set, and the flags: sugar for input.* and output.*
    plan = load_floorplan(args.plan) if args.plan else None
    metrics = replay(
        args.input,
        out,
        plan=plan,
        method=args.method,
        conf=conf,
        seed=args.seed,
        progress=not args.no_progress,
        tum_prefix=tum,
        command=command_line(getattr(args, "argv", None)),
        model=args.model,
        sinks=live_sinks(args),
        ros2_path=ros2,
    )
    text = json.dumps(metrics, indent=1, sort_keys=True)
    if args.json:
        from ..atomic import write_atomic

        write_atomic(Path(args.json), (text + "\n").encode())
    _print_summary(metrics, out, args.json)
    return 0


#: What replay itself writes: a glob's matches among these are not inputs (``replay 'logs/*.mcap'``
#: after ``replay logs/walk.mcap -o logs/walk.replay.mcap``).
OWN_OUTPUTS = (".replay.mcap", ".ros2.mcap")


def _expand_inputs(patterns: list[str]) -> list[str]:
    """Inputs as given, a quoted glob expanded (sorted) less replay's own outputs
    (``OWN_OUTPUTS``); a pattern matching nothing else is an error."""
    import glob

    from ..errors import ReplayError

    out: list[str] = []
    for p in patterns:
        if glob.has_magic(p):
            hits = sorted(glob.glob(p, recursive=True))
            own = [h for h in hits if h.endswith(OWN_OUTPUTS)]
            hits = [h for h in hits if not h.endswith(OWN_OUTPUTS)]
            if not hits:
                more = f" (only replay outputs: {', '.join('*' + s for s in OWN_OUTPUTS)})" if own else ""
                raise ReplayError(f"no input matches {p!r}{more}")
            if own:
                print(f"semtrack replay: {p!r}: skipped {len(own)} replay output(s) (*.replay.mcap)", file=sys.stderr)
            out += hits
        else:
            out.append(p)
    return out


def _replay_batch(args: argparse.Namespace, inputs: list[str]) -> int:
    """Several recordings into the folder ``-o``: one task each (serial, --workers, --ray); a
    failed input is reported with its name and the others finish (exit 1 if any failed)."""
    from ..errors import ReplayError
    from ..floorplan.io import load_floorplan
    from ..parallel import map_tasks, report_failures
    from ..provenance import command_line
    from ..runs import batch_tasks, replay_one
    from . import command_settings

    if args.live is not None:
        raise ReplayError("--live streams one run: give one input")
    if args.json and not args.json.endswith(".json"):
        raise ReplayError(f"--json {args.json}: with several inputs, a .json file for the batch summary")
    out_dir = Path(args.output)
    if out_dir.exists() and not out_dir.is_dir():
        raise ReplayError(f"-o {out_dir}: with several inputs, the output is a folder")
    out_dir.mkdir(parents=True, exist_ok=True)
    plan = load_floorplan(args.plan) if args.plan else None
    tasks = batch_tasks(
        inputs,
        out_dir,
        tum=args.tum is not None,
        ros2=args.ros2 is not None,
        plan=plan,
        method=args.method,
        conf=command_settings(args),
        seed=args.seed,
        model=args.model,
        command=command_line(getattr(args, "argv", None)),
    )
    reads = command_inputs(args, *inputs, args.plan, args.model)
    outs: list[str | Path] = []
    for t in tasks:
        outs.append(check_output(t.output, args.force, reads, outputs=outs))
        outs.append(check_output(t.json, args.force, reads, outputs=outs))
        if t.ros2_path:
            outs.append(check_output(t.ros2_path, args.force, reads, outputs=outs))
        for name in ("estimate", "groundtruth", "reference") if t.tum_prefix else ():
            outs.append(check_output(f"{t.tum_prefix}{name}.tum", args.force, reads, outputs=outs))
    if args.json:
        check_output(args.json, args.force, reads, outputs=outs)
    results = map_tasks(
        replay_one,
        tasks,
        workers=args.workers,
        ray=args.ray,
        desc="replay",
        unit="recording",
        progress=not args.no_progress,
        describe=lambda t: t.input,
    )
    for r in results:
        if r.ok and r.value is not None:
            v = r.value
            ate = f", ATE {v['ate_rmse_m']:.3f} m" if "ate_rmse_m" in v else ""
            print(f"{v['input']}: {v['frames']} frames{ate} -> {v['output']}, {v['json']}")
    failed = report_failures(results, "recording")
    if args.json:
        from ..atomic import write_atomic

        doc = {
            "inputs": len(tasks),
            "failed": failed,
            "results": [r.value for r in results if r.ok],
            "failures": [{"input": r.input, "error": r.error} for r in results if not r.ok],
        }
        write_atomic(Path(args.json), (json.dumps(doc, indent=1) + "\n").encode())
    print(f"replayed {len(tasks) - failed} of {len(tasks)} recordings -> {out_dir}/")
    return 1 if failed else 0


def _print_summary(m: dict, out: Path, json_path) -> None:
    parts = [f"{m['frames']} frames replayed"]
    if m.get("frames_skipped"):
        parts.append(f"{m['frames_skipped']} skipped ({', '.join(f'{k} {v}' for k, v in m['skipped'].items())})")
    if m.get("fps"):
        parts.append(f"{m['fps']:.1f} frames/s")
    print("; ".join(parts) + f" -> {out}")
    seq = m.get("sequential")
    if seq:
        keys = [
            k
            for k in ("success_1m", "success_0.5m", "rmse_last_m", "ate_rmse_m", "converge_frame", "within_1m_30deg")
            if k in seq
        ]
        print(
            "  ground truth: "
            + ", ".join(f"{k} {round(seq[k], 3) if isinstance(seq[k], float) else seq[k]}" for k in keys)
        )
    ref = m.get("reference")
    if ref:
        print(
            f"  vs {ref['topic']} (reference estimate, not ground truth): mean {ref['mean_distance_m']} m, "
            f"median {ref['median_distance_m']} m, max {ref['max_distance_m']} m over {ref['compared']} poses"
        )
    if json_path:
        print(f"  metrics -> {json_path}")
    for w in m.get("warnings", [])[:5]:
        print(f"  warning: {w}", file=sys.stderr)
