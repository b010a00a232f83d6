"""Renderer commands: render (one view of a plan), dataset make (sharded image datasets)."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from . import add_config_options, add_force_option, add_pose_option, add_setting, check_output, command_inputs


def _size(text: str) -> tuple[int, int]:
    """``WxH``, checked by the camera's own dataclass (``render.config.CameraConf``), the one
    range of an image size whether it comes from ``--size`` or ``--set render.camera.width``."""
    from ..config import ConfigFieldError
    from ..render.config import CameraConf

    m = re.fullmatch(r"(\d{1,9})[xX](\d{1,9})", text.strip())
    if not m:
        raise argparse.ArgumentTypeError(f"size must look like 320x180, got {text!r}")
    w, h = int(m.group(1)), int(m.group(2))
    try:
        CameraConf(width=w, height=h)
    except ConfigFieldError as exc:
        raise argparse.ArgumentTypeError(f"size {text}: {exc.key} {exc.detail}") from None
    return w, h


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from . import HelpFormatter

    p = sub.add_parser(
        "render",
        formatter_class=HelpFormatter,
        help="render a camera image of a plan with its ground-truth rays",
        description="Render a perspective image of a floorplan (walls to a per-home ceiling height, doors,\n"
        "windows, materials, furniture, lights, camera effects) from a pose. The JSON holds the\n"
        "40 ground-truth rays (ray 0 = leftmost column), the room type and the camera.\n"
        "The seed draws the home's materials and furniture and the camera effects.\n\n"
        "example:  semtrack render plan.json --pose 2.0 1.5 0.3 --height 1.5 -o view.png --json rays.json",
    )
    p.add_argument("plan", help="plan JSON")
    add_pose_option(p)
    p.add_argument("--height", type=float, default=1.55, help="camera height above the floor, metres")
    p.add_argument("--pitch", type=float, default=0.0, help="pitch, degrees (positive looks up)")
    p.add_argument("--roll", type=float, default=0.0, help="roll, degrees (positive: right side down)")
    p.add_argument(
        "--size",
        type=_size,
        default=None,
        help="image size WxH, pixels (default: render.camera.width x render.camera.height, 320x180)",
    )
    add_setting(p, "--fov", key="render.camera.hfov_deg", type=float, help="horizontal field of view, degrees")
    p.add_argument("--seed", type=int, default=0, help="seed of the home's look and of the camera effects")
    p.add_argument("--no-effects", action="store_true", help="no noise, blur, white-balance or exposure jitter")
    p.add_argument("--no-furniture", action="store_true", help="leave the rooms empty")
    p.add_argument("-o", "--output", required=True, help="output image (.png, or .jpg for the JPEG itself)")
    p.add_argument("--json", default=None, help="also write the ground truth as JSON here")
    p.add_argument("--depth", default=None, help="also write the per-pixel depth map (.npy, metres)")
    add_force_option(p)
    add_config_options(p)
    p.set_defaults(func=_render)

    p = sub.add_parser(
        "dataset",
        formatter_class=HelpFormatter,
        help="make image datasets from floorplans",
        description="Image datasets rendered from generated or given floorplans.",
    )
    dsub = p.add_subparsers(dest="dataset_command", metavar="ACTION")
    m = dsub.add_parser(
        "make",
        formatter_class=HelpFormatter,
        help="render a sharded dataset (resumable)",
        description="Render M views of each of N homes (generated from seeds, or the given plans) into\n"
        "one shard per home, with a manifest (versions, seeds, camera, split). The split is\n"
        "fixed by home: a home's split depends only on its seed. Rerunning the same\n"
        "command resumes: finished shards are kept.\n\n"
        "example:  semtrack dataset make --homes 100 --views 50 -o data/renders --workers 2",
    )
    m.add_argument("--homes", type=int, default=None, help="number of generated homes (default: 10, or the plans)")
    m.add_argument("--views", type=int, default=50, help="views per home")
    m.add_argument("-o", "--output", required=True, help="output folder")
    m.add_argument("--seed", type=int, default=0, help="base seed (home k uses seed * 1000003 + k)")
    m.add_argument("--plans", nargs="*", default=None, help="plan JSON files to use instead of generated homes")
    m.add_argument("--workers", type=int, default=1, help="worker processes")
    m.add_argument(
        "--ray",
        nargs="?",
        const=True,
        default=None,
        metavar="ADDRESS",
        help="render homes as Ray tasks (pip install 'semtrack[ray]'): a local cluster, or the one at ADDRESS",
    )
    m.add_argument("--size", type=_size, default=(320, 180), help="image size WxH, pixels")
    m.add_argument("--fov", type=float, default=80.0, help="horizontal field of view, degrees")
    m.add_argument("--depth-maps", action="store_true", help="also store per-pixel depth (float16) and class maps")
    m.add_argument("--stats", default=None, help="write dataset statistics (JSON) here when done")
    m.add_argument(
        "--splits",
        type=lambda t: [v for v in t.split(",") if v],
        default=None,
        metavar="S[,S]",
        help="render only the homes of these splits (train, val, test), e.g. a test set alone",
    )
    add_config_options(m)  # its render: section, e.g. --config photo (the camera is --size / --fov)
    add_force_option(m, "an existing --stats file (finished shards in OUT are always kept and resumed)")
    m.set_defaults(func=_dataset_make)
    s = dsub.add_parser(
        "stats",
        formatter_class=HelpFormatter,
        help="statistics of a dataset split",
        description="Class frequencies per ray, depth histogram, room types, furniture occlusion.\n\n"
        "example:  semtrack dataset stats data/renders --split train",
    )
    s.add_argument("root", help="dataset folder")
    s.add_argument("--split", default="train", choices=("train", "val", "test", "all"))
    s.add_argument("--json", default=None, help="write the statistics here")
    add_force_option(s)
    s.set_defaults(func=_dataset_stats)
    dataset_parser = p

    def dataset_help(args: argparse.Namespace) -> int:  # "semtrack dataset" without an action
        dataset_parser.print_help()
        return 2

    p.set_defaults(func=dataset_help)


def _render(args: argparse.Namespace) -> int:
    import dataclasses

    import cv2
    import numpy as np

    from ..floorplan.io import load_floorplan
    from ..render import Renderer, View, build_scene
    from ..render.config import RenderError
    from . import command_config, command_provenance

    inputs = command_inputs(args, args.plan)
    out = check_output(args.output, args.force, inputs=inputs)
    if out.suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise RenderError(f"output {out}: expected a .png or .jpg file name")
    outs = [out]
    for p in (args.json, args.depth):
        if p:
            outs.append(check_output(p, args.force, inputs=inputs, outputs=outs))
    outs = outs[1:]
    plan = load_floorplan(args.plan)
    settings = command_config(args)
    conf = settings.render
    if args.size:
        width, height = args.size
        conf = dataclasses.replace(conf, camera=dataclasses.replace(conf.camera, width=width, height=height))
    if args.no_furniture:
        conf = dataclasses.replace(conf, furniture=False)
    settings = dataclasses.replace(settings, render=conf)
    scene = build_scene(plan, args.seed, conf)
    x, y, theta = args.pose
    view = View(x, y, theta, height=args.height, pitch_deg=args.pitch, roll_deg=args.roll)
    sample = Renderer(conf).render(scene, view, seed=args.seed, effects=not args.no_effects, depth_map=bool(args.depth))
    from ..atomic import write_atomic

    assert sample.jpeg is not None  # rendered with jpeg=True
    if out.suffix.lower() in (".jpg", ".jpeg"):
        write_atomic(out, sample.jpeg)
    else:
        img = cv2.imdecode(np.frombuffer(sample.jpeg, np.uint8), cv2.IMREAD_COLOR)
        assert img is not None  # the renderer's own JPEG
        write_atomic(out, cv2.imencode(".png", img)[1].tobytes())
    if args.json:
        doc = sample.to_json()
        doc["plan"] = str(args.plan)
        doc["scene"] = scene.describe()
        doc["provenance"] = command_provenance(args, settings, plan)
        write_atomic(Path(args.json), (json.dumps(doc, indent=1) + "\n").encode())
    if args.depth:
        import io

        assert sample.depth_map is not None  # rendered with depth_map=True
        buf = io.BytesIO()
        np.save(buf, sample.depth_map)
        write_atomic(Path(args.depth), buf.getvalue())
    print(
        f"wrote {out}: {conf.camera.width}x{conf.camera.height}, room {sample.room_type}, "
        f"rays {float(sample.depth.min()):.2f}-{float(sample.depth.max()):.2f} m" + "".join(f", {p}" for p in outs)
    )
    return 0


def _dataset_make(args: argparse.Namespace) -> int:
    from ..render.dataset import make_dataset
    from . import command_config

    inputs = command_inputs(args, *(args.plans or []))
    check_output(args.output, True, inputs=inputs, folder=True)
    if args.stats:
        check_output(args.stats, args.force, inputs=[*inputs, args.output], outputs=[args.output])

    summary = make_dataset(
        args.output,
        homes=args.homes,
        views=args.views,
        seed=args.seed,
        plans=args.plans,
        workers=args.workers,
        size=args.size,
        fov=args.fov,
        depth_maps=args.depth_maps,
        conf=command_config(args).render,
        progress=True,
        ray=args.ray,
        splits=args.splits,
    )
    print(json.dumps(summary))
    if args.stats:
        from ..atomic import write_atomic
        from ..render.dataset import dataset_stats

        stats = dataset_stats(args.output, "train")
        write_atomic(Path(args.stats), (json.dumps(stats, indent=1) + "\n").encode())
    return 0


def _dataset_stats(args: argparse.Namespace) -> int:
    from ..render.dataset import dataset_stats

    if args.json:
        check_output(args.json, args.force, inputs=[args.root])
    stats = dataset_stats(args.root, args.split)
    text = json.dumps(stats, indent=1)
    if args.json:
        from ..atomic import write_atomic

        write_atomic(Path(args.json), (text + "\n").encode())
    print(text)
    return 0
