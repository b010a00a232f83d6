"""``semtrack demo``: the whole pipeline on a generated house, with pictures."""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..floorplan.model import Floorplan

#: A demo stage after the plan and its bank: (plan, args, output folder, summary) -> None.
Stage = Callable[["Floorplan", argparse.Namespace, Path, dict], None]


def register(sub: argparse._SubParsersAction) -> None:
    from . import HelpFormatter, add_config_options

    p = sub.add_parser(
        "demo", formatter_class=HelpFormatter, help="run the pipeline end to end on a generated house",
        description="Generate a house, build its ray bank, draw the plan with a fan of cast rays,\n"
                    "localise single frames and track a simulated walk. Writes plan.json, plan.png\n"
                    "and summary.json (plus the tracking plot when the tracker is available) to OUT.\n\n"
                    "example:  semtrack demo -o out/")
    p.add_argument("-o", "--output", default="out", help="output folder")
    p.add_argument("--seed", type=int, default=0, help="random seed (house, poses, walk)")
    p.add_argument("--frames", type=int, default=60, help="frames of the simulated walk")
    add_config_options(p)
    p.set_defaults(func=run)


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
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict = {"seed": args.seed}
    plan = generate_house(args.seed)
    save_floorplan(plan, out / "plan.json")
    summary["plan"] = {"rooms": len(plan.rooms), "area_m2": round(plan.outline_polygon().area, 1),
                       "walls": len(plan.walls), "doors": len(plan.doors), "windows": len(plan.windows)}
    print(f"1. house: {summary['plan']['rooms']} rooms, {summary['plan']['area_m2']} m2 -> {out / 'plan.json'}")

    t0 = time.perf_counter()
    bank = build_raybank(plan, loc.resolution, loc.heading_step_deg, loc.max_range, loc.door_min_dist)
    summary["raybank"] = {"shape": list(bank.depth.shape), "seconds": round(time.perf_counter() - t0, 2)}
    print(f"2. ray bank {bank.depth.shape} (headings, rows, cols) in {summary['raybank']['seconds']} s, cached")

    pose = tuple(float(v) for v in sample_poses(plan, 1, np.random.default_rng(args.seed), clearance=0.5)[0])
    save_plan_figure(plan, out / "plan.png", pose, pose[2] + ray_angles(),
                     title=f"{plan.name}: 40 rays, 80 deg field of view")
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

    table, runs = evaluate_tracking(1, args.frames, plans=[plan], sensor=args.sensor_preset, seed=args.seed,
                                    conf=args.settings, progress=False, keep_runs=1)
    summary["tracking"] = table
    plot_walk(runs[0], out / "track.png")
    print(f"5. tracking a {args.frames}-frame walk (0.5 s a frame), noisy rays, drifting odometry:")
    print("   " + format_table(table).replace("\n", "\n   "))
    print(f"   plot -> {out / 'track.png'}")


def _later_stages() -> list[Stage]:
    """Demo stages after the plan and its bank: localisation, then tracking."""
    return [_localize_stage, _track_stage]
