"""Floorplan commands: generate-house, import, raybank, cast, show."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from . import (
    add_config_options,
    add_force_option,
    add_pose_option,
    add_setting,
    check_output,
    command_config,
    command_inputs,
    command_provenance,
)

IMPORT_KINDS = ("r2v", "geojson", "zind", "s3d", "rosmap", "ilc")


def register(sub: argparse._SubParsersAction) -> None:
    from . import HelpFormatter

    p = sub.add_parser(
        "generate-house",
        formatter_class=HelpFormatter,
        help="generate a procedural apartment",
        description="Generate an apartment of 2-8 typed rooms (40-250 m2) with interior doors, an\n"
        "entrance and windows on outer walls. The same seed gives the same plan.\n\n"
        "example:  semtrack generate-house --seed 3 -o house.json",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument("--rooms", type=int, default=None, help="number of rooms (default: random 2-8)")
    p.add_argument(
        "--symmetric",
        action="store_true",
        help="mirror-symmetric walls and doors (windows differ): depth alone is ambiguous",
    )
    p.add_argument("-o", "--output", required=True, help="output plan JSON")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.set_defaults(func=_generate)

    p = sub.add_parser(
        "import",
        formatter_class=HelpFormatter,
        help="convert a floorplan from another format",
        description="Import a floorplan into semtrack's JSON format (metres).\n\n"
        "kinds:  r2v      Raster-to-Vector annotation .txt (pixels; --scale m/px)\n"
        "        geojson  GeoJSON floor (lon/lat; floor_info.json beside it gives metres)\n"
        "        zind     ZInD zind_data.json (--floor NAME; --poses PATH writes the panoramas' poses)\n"
        "        s3d      Structured3D annotation_3d.json\n"
        "        rosmap   ROS map_server map .yaml (+ .pgm): occupied cells become walls\n"
        "        ilc      an Indoor Location Competition 2.0 phone trace (.txt) -> a recording (.mcap):\n"
        "                 /imu, pedestrian dead reckoning as /odom, waypoints as /ground_truth\n\n"
        "example:  semtrack import r2v 0001.txt -o plan.json\n"
        "          semtrack import geojson geojson_map.json --floor-info floor_info.json -o floor.json\n"
        "          semtrack import ilc WALK.txt --plan floor.json -o walk.mcap",
    )
    p.add_argument("kind", choices=IMPORT_KINDS, help="input format")
    p.add_argument("input", help="input file")
    p.add_argument("-o", "--output", required=True, help="output plan JSON")
    p.add_argument(
        "--scale",
        type=float,
        default=None,
        help="metres per input unit (default: the importer's own, e.g. R2V ~0.8 m doors)",
    )
    p.add_argument(
        "--floor",
        default=None,
        metavar="NAME",
        help="zind: the floor to import, e.g. floor_02 or 2 (default: the first; an unknown one lists the floors)",
    )
    p.add_argument(
        "--poses",
        default=None,
        metavar="PATH",
        help="zind: also write the panoramas' poses (x, y, heading in the plan's frame) as JSON",
    )
    p.add_argument(
        "--floor-info",
        default=None,
        metavar="JSON",
        help="geojson: floor_info.json with the floor's width and height in metres (the frame of the ILC "
        "waypoints; default: the one beside the input, if any)",
    )
    p.add_argument("--plan", default=None, metavar="JSON", help="ilc: a plan to attach to the recording")
    p.add_argument(
        "--frame-interval",
        type=float,
        default=0.2,
        metavar="SEC",
        help="ilc: seconds between frames (each waypoint also gets a frame)",
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.set_defaults(func=_import)

    p = sub.add_parser(
        "raybank",
        formatter_class=HelpFormatter,
        help="build (or reuse) the cached ray bank of a plan",
        description="Cast a ray from every cell centre at every heading and cache the result, keyed\n"
        "by the plan's content and the parameters (the localizer section's: the bank a\n"
        "Localizer with the same configuration uses). Prints the bank's size and build time.\n\n"
        "example:  semtrack raybank plan.json --resolution 0.1 --heading-step 10",
    )
    p.add_argument("plan", help="plan JSON")
    add_setting(p, "--resolution", key="localizer.resolution", type=float, help="cell size, metres")
    add_setting(
        p, "--heading-step", key="localizer.heading_step_deg", type=float, help="degrees between headings (divides 360)"
    )
    add_setting(p, "--max-range", key="localizer.max_range", type=float, help="maximum ray length, metres")
    p.add_argument("--cache-dir", default=None, help="cache folder (default: $SEMTRACK_CACHE or ~/.cache/semtrack)")
    p.add_argument("--rebuild", action="store_true", help="rebuild even if a cached bank exists")
    add_config_options(p)
    p.set_defaults(func=_raybank, uses_cache=True)

    p = sub.add_parser(
        "cast",
        formatter_class=HelpFormatter,
        help="cast rays from a pose (the plan as a camera sees it)",
        description="Cast N rays spread evenly over FOV degrees centred on THETA (N = 1 casts along\n"
        "THETA) and print depth and class of each. Classes: 0 wall, 1 window, 2 door,\n"
        "3 unknown (no hit within range).\n\n"
        "example:  semtrack cast plan.json --pose 2.0 1.5 0.0 --rays 9 --fov 80 --json",
    )
    p.add_argument("plan", help="plan JSON")
    add_pose_option(p)
    p.add_argument("--rays", type=int, default=1, help="number of rays")
    add_setting(p, "--fov", key="sensor.fov_deg", type=float, help="field of view, degrees")
    add_setting(p, "--max-range", key="localizer.max_range", type=float, help="maximum ray length, metres")
    p.add_argument(
        "--json", action="store_true", help='print JSON instead of a table: {"rays": [...], "provenance": {...}}'
    )
    add_config_options(p)
    p.set_defaults(func=_cast)

    p = sub.add_parser(
        "show",
        formatter_class=HelpFormatter,
        help="draw a plan (walls, windows, doors, rooms) as PNG",
        description="Draw a plan: rooms coloured and labelled by type, walls, windows (blue), doors\n"
        "(red; dashed when open). With --pose, also a fan of cast rays.\n\n"
        "example:  semtrack show plan.json -o plan.png --pose 2 1.5 0",
    )
    p.add_argument("plan", help="plan JSON")
    p.add_argument("-o", "--output", required=True, help="output PNG")
    add_pose_option(p, required=False, help="also draw rays cast from this pose")
    add_setting(p, "--rays", key="sensor.num_rays", type=int, help="number of rays with --pose")
    add_setting(p, "--fov", key="sensor.fov_deg", type=float, help="field of view with --pose, degrees")
    add_force_option(p, "an existing output file")
    add_config_options(p)
    p.set_defaults(func=_show)


def _generate(args: argparse.Namespace) -> int:
    from ..floorplan.generator import generate_house
    from ..floorplan.io import save_floorplan

    out = check_output(args.output, args.force, inputs=command_inputs(args))
    plan = generate_house(args.seed, num_rooms=args.rooms, symmetric=args.symmetric)
    save_floorplan(plan, out)
    area = plan.outline_polygon().area
    print(
        f"wrote {out}: {len(plan.rooms)} rooms, {area:.0f} m2, {len(plan.walls)} walls, "
        f"{len(plan.doors)} doors, {len(plan.windows)} windows"
    )
    return 0


def _import(args: argparse.Namespace) -> int:
    from ..errors import SemtrackError
    from ..floorplan.importers import import_plan
    from ..floorplan.io import save_floorplan

    inputs = command_inputs(args, args.input, args.floor_info, args.plan)
    out = check_output(args.output, args.force, inputs=inputs)
    if args.kind == "ilc":
        from .ilc import import_ilc

        return import_ilc(args, out)
    for flag, value, kind in (("--floor-info", args.floor_info, "geojson"), ("--plan", args.plan, "ilc")):
        if value is not None and args.kind != kind:
            raise SemtrackError(f"{flag} applies to 'import {kind}' only, not {args.kind}")
    poses = None
    if args.kind == "zind":
        from ..atomic import write_atomic
        from ..floorplan.importers.zind import read_zind, zind_poses_to_dict

        if args.poses is not None:
            poses = check_output(args.poses, args.force, inputs=inputs, outputs=[out])
        result = read_zind(args.input, scale=args.scale, floor=args.floor)
        plan = result.plan
        save_floorplan(plan, out)
        if poses is not None:
            write_atomic(poses, (json.dumps(zind_poses_to_dict(result), indent=1) + "\n").encode())
            print(f"wrote {poses}: {len(result.poses)} panorama poses ({result.floor}, {result.geometry} geometry)")
    else:
        for flag, value in (("--floor", args.floor), ("--poses", args.poses)):
            if value is not None:
                raise SemtrackError(f"{flag} applies to 'import zind' only, not {args.kind}")
        if args.kind == "geojson":
            from ..floorplan.importers.geojson import import_geojson

            plan = import_geojson(args.input, scale=args.scale, floor_info=args.floor_info)
        else:
            plan = import_plan(args.kind, args.input, scale=args.scale)
        save_floorplan(plan, out)
    x0, y0, x1, y1 = plan.bounds
    print(
        f"wrote {out}: {len(plan.walls)} walls, {len(plan.doors)} doors, {len(plan.windows)} windows, "
        f"{len(plan.rooms)} rooms, {x1 - x0:.1f} x {y1 - y0:.1f} m"
    )
    return 0


def _raybank(args: argparse.Namespace) -> int:
    from ..floorplan.io import load_floorplan
    from ..rays.bank import bank_filename, build_raybank
    from . import check_cache_dir

    c = command_config(args).localizer
    plan = load_floorplan(args.plan)
    num = round(360 / c.heading_step_deg)
    cache = check_cache_dir(args.cache_dir)
    path = cache / bank_filename(plan, c.resolution, num, c.max_range)
    cached = path.exists() and not args.rebuild
    t0 = time.perf_counter()
    bank = build_raybank(
        plan,
        c.resolution,
        c.heading_step_deg,
        c.max_range,
        c.door_min_dist,
        cache_dir=cache,
        overwrite=args.rebuild,
        progress=True,
    )
    dt = time.perf_counter() - t0
    h, w = bank.grid.shape
    print(
        f"{'loaded' if cached else 'built'} {path} in {dt:.2f} s: {h} x {w} cells "
        f"({int(bank.inside.sum())} inside) x {bank.num_headings} headings, {bank.nbytes / 1e6:.1f} MB"
    )
    return 0


def _cast(args: argparse.Namespace) -> int:
    import numpy as np

    from ..floorplan.io import load_floorplan
    from ..rays.cast import RayCaster
    from ..semantics import RayClass

    conf = command_config(args)
    plan = load_floorplan(args.plan)
    caster = RayCaster(plan, max_range=conf.localizer.max_range, door_min_dist=conf.localizer.door_min_dist)
    angles, hits = caster.cast_fan(args.pose, args.rays, np.deg2rad(conf.sensor.fov_deg))
    rays = [{"angle": float(a), "depth": float(d), "class": int(c)} for a, d, c in zip(angles, hits.depth, hits.cls)]
    if args.json:
        print(json.dumps({"rays": rays, "provenance": command_provenance(args, conf, plan)}))
    else:
        print(f"{'angle deg':>10} {'depth m':>8}  class")
        for r in rays:
            print(f"{np.rad2deg(r['angle']):10.2f} {r['depth']:8.3f}  {RayClass(int(r['class'])).name.lower()}")
    return 0


def _show(args: argparse.Namespace) -> int:
    import numpy as np

    from ..floorplan.io import load_floorplan
    from ..rays.cast import fan_angles
    from ..viz import save_plan_figure

    out = check_output(args.output, args.force, inputs=command_inputs(args, args.plan))
    sensor = command_config(args).sensor
    plan = load_floorplan(args.plan)
    angles = None if args.pose is None else fan_angles(args.pose[2], sensor.num_rays, np.deg2rad(sensor.fov_deg))
    save_plan_figure(plan, out, args.pose, angles, title=plan.name or Path(args.plan).name)
    print(f"wrote {out}")
    return 0
