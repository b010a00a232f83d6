"""Network commands: train (the ray networks), predict (rays of an image), localize (poses of
images in a plan)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from . import PoseAction, add_config_options, add_force_option, check_output, command_inputs


def register(sub) -> None:
    from . import HelpFormatter

    p = sub.add_parser(
        "train",
        formatter_class=HelpFormatter,
        help="train the depth and semantic ray networks",
        description="Train the ray networks (depth rays, semantic rays, room type) on a dataset made by\n"
        "'semtrack dataset make' or on views rendered on the fly. Writes RUN/log.csv,\n"
        "RUN/log.jsonl, RUN/last.ckpt (resumable), RUN/best.ckpt and, at the end, RUN/model.ckpt\n"
        "with calibrated temperatures (the file 'semtrack predict --model' takes). Network and\n"
        "training settings: --set net.KEY=VALUE and --set train.KEY=VALUE (semtrack.nets.config).\n"
        "Uses one GPU when torch sees one; several processes with torchrun (DDP, gloo on CPUs).\n\n"
        "examples:\n"
        "  semtrack train --data data/renders --backbone small -o runs/small --epochs 30\n"
        "  semtrack train --data render --homes 3000 --views 8 --backbone efficientnet_lite0 \\\n"
        "      --set net.depth_spread=true -o runs/lite0     # ImageNet weights from their wheel\n"
        "  torchrun --nproc_per_node 2 --no-python semtrack train --data data/renders -o runs/ddp\n"
        "  semtrack train --data data/renders -o runs/small --resume\n"
        "  semtrack train --data data/renders -o runs/more --init runs/small/model.ckpt --set train.lr=5e-4",
    )
    p.add_argument(
        "--data", required=True, help="dataset folder (semtrack dataset make), or 'render' to render on the fly"
    )
    from ..nets.config import BACKBONES

    p.add_argument(
        "--backbone",
        choices=BACKBONES,
        default="small",
        help="net.backbone: the small CPU net, the paper's ResNet-50, or a pretrained mobile encoder",
    )
    p.add_argument("-o", "--output", required=True, help="run folder")
    p.add_argument("--epochs", type=int, default=None, help="epochs (train.epochs; default 30)")
    p.add_argument(
        "--batch-size", type=int, default=None, help="images per step and process (train.batch_size; default 32)"
    )
    p.add_argument("--seed", type=int, default=None, help="seed of initialisation, order and augmentation (train.seed)")
    p.add_argument("--resume", action="store_true", help="continue the run in the output folder from last.ckpt")
    p.add_argument(
        "--pretrained",
        default=None,
        metavar="PATH|none",
        help="ImageNet weights of the backbone: a torchvision .pth for resnet50; efficientnet_lite0 and "
        "mobilenet_v2 load their wheel's weights unless given a file or 'none' (from scratch)",
    )
    p.add_argument(
        "--init",
        default=None,
        metavar="CKPT",
        help="start from the weights of a semtrack checkpoint (fine-tuning: a new run, new optimizer and schedule)",
    )
    p.add_argument("--homes", type=int, default=100, help="with --data render: generated homes (all splits)")
    p.add_argument("--views", type=int, default=20, help="with --data render: views per home and epoch")
    p.add_argument("--data-seed", type=int, default=0, help="with --data render: base seed of the homes")
    p.add_argument("--limit", type=int, default=0, help="use only the first N training views (0: all; for tests)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_config_options(p)
    p.set_defaults(func=_train)

    p = sub.add_parser(
        "predict",
        formatter_class=HelpFormatter,
        help="predict the rays and room type of images",
        description="Run the ray networks on images: 40 depth rays (metres, ray 0 = leftmost column), their\n"
        "classes with calibrated probabilities (wall, window, door) and the room type.\n"
        "--model is a checkpoint of 'semtrack train' (default: the model shipped with semtrack)\n"
        "or the paper's published weights as reference:DEPTH.ckpt,SEMANTIC.ckpt (640x360 images).\n"
        "The JSON's ms_per_image is timed after one warm-up call, reported apart as warmup_ms.\n\n"
        "examples:\n"
        "  semtrack predict photo.jpg --json\n"
        "  semtrack predict --model reference:depth_net.ckpt,semantic_net.ckpt view.png --json",
    )
    p.add_argument(
        "images",
        nargs="+",
        metavar="IMAGE",
        help="image files of any size and orientation (EXIF orientation applied); warped to the network's "
        "level view of its field of view (what was done is printed)",
    )
    p.add_argument(
        "--fov",
        type=float,
        default=None,
        metavar="DEG",
        help="horizontal field of view of the photos when their EXIF has no focal length (default: the network's)",
    )
    p.add_argument("--pitch", type=float, default=0.0, metavar="DEG", help="camera pitch to remove (up positive)")
    p.add_argument("--roll", type=float, default=0.0, metavar="DEG", help="camera roll to remove (right side down)")
    p.add_argument("--model", default=None, help="checkpoint PATH or reference:DEPTH.ckpt,SEMANTIC.ckpt")
    p.add_argument(
        "--json", nargs="?", const="-", default=None, metavar="PATH", help="write JSON (to stdout without PATH)"
    )
    p.add_argument("--raw", action="store_true", help="also write the raw outputs (logits, depth-bin probabilities)")
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    add_force_option(p, "an existing --json file")
    p.set_defaults(func=_predict)

    p = sub.add_parser(
        "eval-nets",
        formatter_class=HelpFormatter,
        help="ray metrics of a model on a dataset split",
        description="Median relative depth error, ray-class accuracy, per-class recall and precision, the\n"
        "confusion matrix (rows: truth) and room-type accuracy of a model on one split of a\n"
        "dataset made by 'semtrack dataset make' (test = held-out homes).\n\n"
        "example:  semtrack eval-nets --data data/renders --split test --json test.json",
    )
    p.add_argument("--data", required=True, help="dataset folder")
    p.add_argument("--split", default="test", choices=("train", "val", "test", "all"))
    p.add_argument("--model", default=None, help="checkpoint PATH or reference:DEPTH.ckpt,SEMANTIC.ckpt")
    p.add_argument("--max-views", type=int, default=0, help="evaluate at most this many views (0: all)")
    p.add_argument(
        "--json", nargs="?", const="-", default=None, metavar="PATH", help="write JSON (to stdout without PATH)"
    )
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    add_force_option(p, "an existing --json file")
    p.set_defaults(func=_eval_nets)

    p = sub.add_parser(
        "adapt",
        formatter_class=HelpFormatter,
        help="adapt the ray networks to a camera from unlabelled images",
        description="Adapt a model to your camera without labels: the batch-norm statistics are\n"
        "re-estimated on your photos (or a recording's camera frames), and with --entropy-steps N\n"
        "a short entropy minimisation tunes the batch-norm scales (test-time adaptation).\n"
        "Prints the predicted rays' statistics before and after (depth histogram, class shares,\n"
        "confidence); the new checkpoint records its base model, data and method ('origin'),\n"
        "and works wherever --model takes a checkpoint (replay, predict, localize, eval).\n\n"
        "examples:\n"
        "  semtrack adapt --images photos/ -o mine.ckpt\n"
        "  semtrack adapt --model runs/lite0/model.ckpt --images walk.mcap --entropy-steps 50 -o walk.ckpt --json\n"
        "  semtrack replay walk.mcap --model walk.ckpt -o walk.replay.mcap",
    )
    p.add_argument("--model", default=None, help="checkpoint to adapt (default: the shipped model)")
    p.add_argument(
        "--images",
        required=True,
        metavar="DIR|REC.mcap",
        help="a folder of photos, a recording, or a dataset folder (its --split)",
    )
    p.add_argument("--split", default="val", choices=("train", "val", "test"), help="with a dataset folder")
    p.add_argument("-o", "--output", required=True, help="the adapted checkpoint")
    p.add_argument("--entropy-steps", type=int, default=0, help="entropy-minimisation steps after the re-estimation")
    p.add_argument("--lr", type=float, default=1e-3, help="learning rate of the entropy minimisation")
    p.add_argument("--limit", type=int, default=0, help="use at most N images (0: all)")
    p.add_argument("--fov", type=float, default=None, metavar="DEG", help="field of view of photos without EXIF")
    p.add_argument("--seed", type=int, default=0, help="seed of the entropy minimisation's batches")
    p.add_argument(
        "--json",
        nargs="?",
        const="-",
        default=None,
        metavar="PATH",
        help="write the report as JSON (stdout without PATH)",
    )
    add_force_option(p, "an existing output checkpoint or --json file")
    p.set_defaults(func=_adapt)

    p = sub.add_parser(
        "localize",
        formatter_class=HelpFormatter,
        help="localise photos in a floorplan",
        description="Predict the rays of each image with the networks and localise it in the plan: the best\n"
        "poses (x, y metres, heading radians) with their scores, lower is better. With --truth\n"
        "(one pose for all images, or one per image) the position and heading errors too.\n\n"
        "examples:\n"
        "  semtrack localize plan.json photo1.jpg photo2.jpg --top-k 5 --json\n"
        "  semtrack localize plan.json view.png --truth 2.0 1.5 0.3 --json out.json",
    )
    p.add_argument("plan", help="plan JSON")
    p.add_argument("images", nargs="+", metavar="IMAGE", help="image files")
    p.add_argument("--model", default=None, help="checkpoint PATH or reference:DEPTH.ckpt,SEMANTIC.ckpt")
    p.add_argument("--top-k", type=int, default=5, help="poses reported per image")
    p.add_argument(
        "--truth",
        nargs=3,
        type=float,
        action=PoseAction,
        const="append",
        default=None,
        metavar=("X", "Y", "THETA"),
        help="true pose, THETA wrapped to [-pi, pi) (repeat once per image, or give one for all)",
    )
    p.add_argument(
        "--json", nargs="?", const="-", default=None, metavar="PATH", help="write JSON (to stdout without PATH)"
    )
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    add_force_option(p, "an existing --json file")
    add_config_options(p)
    p.set_defaults(func=_localize, uses_cache=True)


def split_settings(args) -> tuple[dict, dict, list[str]]:
    """``--set net.*`` and ``--set train.*`` as nested mappings; the other overrides for the
    root configuration (render.*, ...)."""
    import yaml

    from ..config import parse_value
    from ..errors import ConfigError

    net: dict[str, object] = {}
    train: dict[str, object] = {}
    rest: list[str] = []
    for item in getattr(args, "set", None) or []:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected SECTION.KEY=VALUE")
        key, value = item.split("=", 1)
        section, _, name = key.partition(".")
        if section in ("net", "train"):
            if not name:
                raise ConfigError(f"--set {item!r}: expected {section}.KEY=VALUE")
            try:
                parsed = parse_value(value)
            except yaml.YAMLError as exc:
                raise ConfigError(f"--set {key}: cannot parse {value!r} ({exc})") from None
            (net if section == "net" else train)[name] = parsed
        else:
            rest.append(item)
    return net, train, rest


def _train(args) -> int:
    from ..config import coerce, load_config
    from ..nets.config import NetConf, TrainConf
    from ..nets.train import train

    check_output(args.output, True, inputs=command_inputs(args, args.pretrained, args.init), folder=True)
    if args.data != "render":
        check_output(args.output, True, inputs=[args.data], folder=True)
    net, tr, rest = split_settings(args)
    net.setdefault("backbone", args.backbone)
    if args.backbone == "resnet50":
        net.setdefault("input_width", 320)
        net.setdefault("input_height", 180)
        net.setdefault("neck_kernel", 3)
        net.setdefault("shared_trunk", True)
    for flag, key in (("epochs", "epochs"), ("batch_size", "batch_size"), ("seed", "seed")):
        if getattr(args, flag) is not None:
            tr[key] = getattr(args, flag)
    net_conf, train_conf = coerce(NetConf, net, "net"), coerce(TrainConf, tr, "train")
    root = load_config(getattr(args, "config", None), rest)
    command = "semtrack " + " ".join(getattr(args, "argv", []) or [])
    summary = train(
        args.data,
        args.output,
        net_conf,
        train_conf,
        resume=args.resume,
        render_conf=root.render,
        homes=args.homes,
        views=args.views,
        data_seed=args.data_seed,
        pretrained=args.pretrained,
        init=args.init,
        progress=not args.no_progress,
        limit=args.limit,
        command=command,
    )
    if "model" in summary:
        print(json.dumps({k: v for k, v in summary.items() if k != "history"}))
    return 0


def _emit(doc: dict, target) -> None:
    text = json.dumps(doc, indent=None if target == "-" else 1)
    if target == "-":
        print(text)
    else:
        from ..atomic import write_atomic

        write_atomic(Path(target), (text + "\n").encode())


def _prediction_json(obs, raw: dict | None, index: int, image: str) -> dict:
    from ..semantics import ROOM_TYPES, RayClass

    names = [RayClass(k).name.lower() for k in range(3)]
    labels = obs.sem_labels
    rays = [
        {
            "index": i,
            "angle": float(a),
            "depth": float(d),
            "class": int(c),
            "label": names[int(c)],
            "probs": [float(v) for v in p],
        }
        for i, (a, d, c, p) in enumerate(zip(obs.angles, obs.depth, labels, obs.sem_probs))
    ]
    if obs.depth_b is not None:  # a spread head: the log depth's Laplace scale per ray
        for r, b in zip(rays, obs.depth_b):
            r["depth_b"] = float(b)
    room = int(obs.room_probs.argmax())
    doc = {
        "image": image,
        "rays": rays,
        "room_type": ROOM_TYPES[room],
        "room_prob": float(obs.room_probs[room]),
        "room_probs": {t: float(v) for t, v in zip(ROOM_TYPES, obs.room_probs)},
    }
    if raw is not None:
        doc["raw"] = {k: v[index].tolist() for k, v in raw.items()}
    return doc


def _predict(args) -> int:
    import time

    from ..nets.camera import photo_view
    from ..nets.predictor import NetworkPredictor
    from ..provenance import command_line, provenance

    if args.json not in (None, "-"):
        check_output(args.json, args.force, inputs=command_inputs(args, *args.images, args.model))
    pred = NetworkPredictor.load(args.model, threads=args.threads)
    images, notes = [], []
    for path in args.images:
        view, done = photo_view(path, pred.conf, args.fov, args.pitch, args.roll)
        images.append(view)
        notes.append(done)
        if done:
            print(f"{path}: " + "; ".join(done), file=sys.stderr)
    t0 = time.perf_counter()
    pred.run(images[:1])  # the first call sets up the backend (seconds): timed on its own
    warmup_ms = (time.perf_counter() - t0) * 1e3
    t0 = time.perf_counter()
    raw = pred.run(images)
    ms = (time.perf_counter() - t0) * 1e3 / len(images)
    obs = pred.observations(raw)
    items = [_prediction_json(o, raw if args.raw else None, i, p) for i, (o, p) in enumerate(zip(obs, args.images))]
    for it, n in zip(items, notes):
        it["view"] = n
    if args.json is not None:
        _emit(
            {
                "format": "semtrack.predict",
                "version": 1,
                "model": pred.describe(),
                "ms_per_image": round(ms, 2),
                "warmup_ms": round(warmup_ms, 2),
                "images": items,
                "provenance": provenance(None, seed=None, plan=None, command=command_line(getattr(args, "argv", None))),
            },
            args.json,
        )
        if args.json != "-":
            print(f"wrote {args.json}: {len(items)} image(s)")
        return 0
    for it in items:
        d = [r["depth"] for r in it["rays"]]
        cls = "".join("WID"[r["class"]] for r in it["rays"])
        print(
            f"{it['image']}: depth {min(d):.2f}-{max(d):.2f} m (median {sorted(d)[len(d) // 2]:.2f}), "
            f"rays {cls}, room {it['room_type']} ({it['room_prob']:.2f})"
        )
    return 0


def _localize(args) -> int:
    import numpy as np

    from ..errors import SemtrackError
    from ..floorplan.io import load_floorplan
    from ..geometry import wrap_angle
    from ..localize.localizer import Localizer
    from ..nets.predictor import NetworkPredictor, read_image
    from . import command_config, command_provenance

    if args.top_k < 1:
        raise SemtrackError(f"--top-k must be at least 1, got {args.top_k}")
    truths = args.truth or []
    if truths and len(truths) not in (1, len(args.images)):
        raise SemtrackError(
            f"--truth given {len(truths)} times for {len(args.images)} images (give it once or per image)"
        )
    if args.json not in (None, "-"):
        check_output(args.json, args.force, inputs=command_inputs(args, args.plan, *args.images, args.model))
    conf = command_config(args)
    loc_conf = conf.localizer
    if args.top_k > loc_conf.top_k:
        import dataclasses

        loc_conf = dataclasses.replace(loc_conf, top_k=args.top_k)
        conf = dataclasses.replace(conf, localizer=loc_conf)
    plan = load_floorplan(args.plan)
    pred = NetworkPredictor.load(args.model, threads=args.threads)
    loc = Localizer(plan, loc_conf)
    items = []
    for k, path in enumerate(args.images):
        obs = pred.predict_image(read_image(path))
        res = loc.localize(obs)
        n = min(args.top_k, len(res.candidates))
        poses = [
            {
                "rank": i + 1,
                "x": float(c[0]),
                "y": float(c[1]),
                "theta": float(c[2]),
                "score": float(res.candidate_scores[i]),
            }
            for i, c in enumerate(res.candidates[:n])
        ]
        item = {
            "image": path,
            "poses": poses,
            "room_mask": None if res.room is None else int(res.room),
            "timings_ms": {key: round(float(v), 2) for key, v in res.timings_ms.items()},
        }
        if truths:
            t = np.asarray(truths[0] if len(truths) == 1 else truths[k], float)
            best = res.pose
            item["truth"] = {"x": t[0], "y": t[1], "theta": t[2]}
            item["error"] = {
                "position_m": float(np.hypot(best[0] - t[0], best[1] - t[1])),
                "heading_deg": float(abs(np.degrees(wrap_angle(best[2] - t[2])))),
            }
            errs = [float(np.hypot(p["x"] - t[0], p["y"] - t[1])) for p in poses]
            item["error"]["best_of_top_k_m"] = min(errs)
        items.append(item)
    doc = {
        "format": "semtrack.localize",
        "version": 1,
        "plan": args.plan,
        "model": pred.describe(),
        "images": items,
        "provenance": command_provenance(args, conf, plan),
    }
    if args.json is not None:
        _emit(doc, args.json)
        if args.json != "-":
            print(f"wrote {args.json}: {len(items)} image(s)")
        return 0
    for it in items:
        b = it["poses"][0]
        err = f", error {it['error']['position_m']:.2f} m {it['error']['heading_deg']:.0f} deg" if "error" in it else ""
        print(f"{it['image']}: x {b['x']:.2f} y {b['y']:.2f} theta {b['theta']:.2f} (score {b['score']:.3f}){err}")
    return 0


def _eval_nets(args) -> int:
    import time

    import torch

    from ..nets.data import ShardViews, manifest_hash
    from ..nets.metrics import confusion_table
    from ..nets.predictor import NetworkPredictor
    from ..nets.train import evaluate
    from ..provenance import command_line, provenance

    if args.json not in (None, "-"):
        check_output(args.json, args.force, inputs=command_inputs(args, args.data, args.model))
    if args.threads:
        torch.set_num_threads(args.threads)
    pred = NetworkPredictor.load(args.model)
    ds = ShardViews(args.data, args.split, pred.conf)
    t0 = time.perf_counter()
    res = evaluate(pred.model, ds, torch.device("cpu"), max_views=args.max_views, calibration=pred.calibration)
    res = {k: v for k, v in res.items() if not k.startswith("val_")}
    doc = {
        "format": "semtrack.eval_nets",
        "version": 1,
        "data": args.data,
        "manifest_hash": manifest_hash(args.data),
        "split": args.split,
        "homes": int(len(set(ds.homes.tolist()))),
        "model": pred.describe(),
        "seconds": round(time.perf_counter() - t0, 1),
        "metrics": res,
        "provenance": provenance(None, seed=None, plan=None, command=command_line(getattr(args, "argv", None))),
    }
    if args.json is not None:
        _emit(doc, args.json)
    if args.json != "-":
        print(
            f"{args.split}: {res['views']} views of {doc['homes']} homes: depth median rel error "
            f"{res['depth_median_rel_error'] * 100:.1f}%, ray accuracy {res['ray_accuracy']:.3f} (window recall "
            f"{res['window_recall']:.3f}, door recall {res['door_recall']:.3f}), room accuracy "
            f"{res.get('room_accuracy', float('nan')):.3f}"
        )
        if "depth_coverage_50" in res:
            print(
                f"depth intervals: {res['depth_coverage_50'] * 100:.1f} % of true depths inside the predicted 50 %, "
                f"{res['depth_coverage_90'] * 100:.1f} % inside the 90 % (calibrated spreads)"
            )
        for name in ("floor_true_h", "floor_prior_h", "fused_true_h"):
            if f"depth_{name}" in res:
                g = res[f"depth_{name}"]
                print(f"depth from {name.replace('_', ' ')}: median rel error {g['depth_median_rel_error'] * 100:.1f}%")
        print(confusion_table(res["confusion"]))
    return 0


def _adapt(args) -> int:
    from ..config import coerce
    from ..nets.adapt import adapt, load_images
    from ..nets.checkpoint import load_model, save_checkpoint
    from ..nets.config import TrainConf
    from ..nets.predictor import default_model_path
    from ..provenance import command_line, file_sha256, provenance

    base = Path(args.model) if args.model else default_model_path()
    check_output(args.output, args.force, inputs=command_inputs(args, args.images, base))
    if args.json not in (None, "-"):
        check_output(args.json, args.force, inputs=command_inputs(args, args.images, base), outputs=[args.output])
    model, conf, doc = load_model(base)
    images, data = load_images(args.images, conf, args.limit, args.fov, args.split)
    adapted, report = adapt(model, images, args.entropy_steps, args.lr, args.seed)
    step = {
        "method": "batch-norm re-estimation" + (f" + {args.entropy_steps} entropy steps" if args.entropy_steps else ""),
        "base_model": {"path": str(base.resolve()), "sha256": file_sha256(base)},
        "data": data,
        "entropy_steps": args.entropy_steps,
    }
    save_checkpoint(
        args.output,
        adapted,
        conf,
        coerce(TrainConf, doc.get("train"), "train"),
        epoch=int(doc.get("epoch", 0)),
        step=int(doc.get("step", 0)),
        dataset=doc.get("dataset"),
        metrics=doc.get("metrics"),
        calibration=doc.get("calibration"),
        origin=[*doc.get("origin", []), step],
    )
    out = {
        "format": "semtrack.adapt",
        "version": 1,
        "model": str(args.output),
        **step,
        **report,
        "provenance": provenance(None, seed=args.seed, plan=None, command=command_line(getattr(args, "argv", None))),
    }
    if args.json is not None:
        _emit(out, args.json)
    if args.json != "-":
        b, a = report["before"], report["after"]
        print(
            f"adapted {data['images']} images ({data['kind']}) -> {args.output}; "
            f"{report['batch_norm_layers']} batch-norm layers"
        )
        print(f"  depth median {b['depth_median_m']:.2f} -> {a['depth_median_m']:.2f} m")
        print(
            "  depth shares  "
            + ", ".join(f"{k} {b['depth_histogram'][k]:.2f}->{v:.2f}" for k, v in a["depth_histogram"].items())
        )
        print(
            "  class shares  "
            + ", ".join(f"{k} {b['class_shares'].get(k, 0):.2f}->{v:.2f}" for k, v in a["class_shares"].items())
        )
        print(f"  confidence {b['mean_confidence']:.3f} -> {a['mean_confidence']:.3f}")
    return 0
