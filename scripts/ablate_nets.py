"""The perception ablation from one run: backbones x boundary heads x render randomisation,
each trained the same number of steps on views rendered on the fly, then measured on held-out
homes (the test split of ``dataset make`` shard folders) in the default and the held-out style.

    # test shards (home seeds 0..249, test split never trained on), once:
    semtrack dataset make --homes 250 --views 20 --seed 0 -o data/default20
    semtrack dataset make --homes 250 --views 20 --seed 0 --config heldout -o data/heldout20
    python scripts/ablate_nets.py --steps 2000 --eval default=data/default20 heldout=data/heldout20 \\
        --out runs/ablation     # a GPU runs the whole table in minutes; 2 CPU cores take hours

Variants (``--variants``, comma-separated; default all 12): ``{small,lite0,mnv2}`` x
``{,+boundary}`` x ``{default,photo}`` (the render style of the training views; ``photo`` is the
new randomisation; ``heldout`` is never trained on). Every variant has the spread head; the
pretrained backbones start from their wheels' ImageNet weights with the stride-4 levels frozen.
Prints one JSON line per variant (``OUT/ablation.jsonl``) and a Markdown table at the end.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

BACKBONES = {"small": "small", "lite0": "efficientnet_lite0", "mnv2": "mobilenet_v2"}
COLUMNS = (
    ("depth", "depth_median_rel_error"),
    ("<1 m", ("depth_median_rel_error_by_range", "under_1m")),
    (">3 m", ("depth_median_rel_error_by_range", "over_3m")),
    ("rays", "ray_accuracy"),
    ("window", "window_recall"),
    ("door", "door_recall"),
    ("room", "room_accuracy"),
    ("cov50", "depth_coverage_50"),
    ("cov90", "depth_coverage_90"),
)


def variants(spec: str | None) -> list[str]:
    every = [f"{b}{h}/{s}" for b, h, s in itertools.product(BACKBONES, ("", "+boundary"), ("default", "photo"))]
    if not spec:
        return every
    chosen = [v.strip() for v in spec.split(",") if v.strip()]
    bad = [v for v in chosen if v not in every]
    if bad:
        sys.exit(f"unknown variant(s) {', '.join(bad)}; choose from {', '.join(every)}")
    return chosen


def run_variant(name: str, args) -> dict:
    from semtrack.nets.config import NetConf, TrainConf
    from semtrack.nets.predictor import NetworkPredictor
    from semtrack.nets.train import evaluate, train
    from semtrack.render.config import style_conf

    net_name, style = name.split("/")
    backbone = BACKBONES[net_name.split("+")[0]]
    net = NetConf(backbone=backbone, depth_spread=True, boundary_head="+boundary" in net_name)
    tc = TrainConf(
        epochs=1,
        max_steps_per_epoch=args.steps,
        batch_size=args.batch_size,
        lr=args.lr,
        seed=args.seed,
        workers=args.workers,
        freeze_encoder_levels=0 if backbone == "small" else 1,
        ray_class_weights=(1.0, 1.5, 1.5),
        max_val_views=args.val_views,
        log_every=100,
    )
    out = Path(args.out) / name.replace("/", "_").replace("+", "_")
    t0 = time.perf_counter()
    homes = max(200, args.steps * args.batch_size // 8 + 100)  # about 8 views a home, no home twice
    train(
        "render", out, net, tc, render_conf=style_conf(style), homes=homes, views=8, data_seed=args.seed, progress=False
    )
    row: dict = {"variant": name, "steps": args.steps, "train_s": round(time.perf_counter() - t0, 1)}
    import torch

    from semtrack.nets.data import ShardViews

    pred = NetworkPredictor.load(out / "model.ckpt")
    for label, root in args.eval:
        ds = ShardViews(root, "test", pred.conf)
        res = evaluate(pred.model, ds, torch.device(args.device), calibration=pred.calibration)
        row[label] = {col: _get(res, key) for col, key in COLUMNS}
    return row


def _get(res: dict, key):
    if isinstance(key, tuple):
        return res.get(key[0], {}).get(key[1])
    return res.get(key)


def table(rows: list[dict], labels: list[str]) -> str:
    head = "| variant | " + " | ".join(f"{lab} {c}" for lab in labels for c, _ in COLUMNS) + " |"
    lines = [head, "|---" * (1 + len(labels) * len(COLUMNS)) + "|"]
    for r in rows:
        cells = []
        for lab in labels:
            for c, _ in COLUMNS:
                v = r.get(lab, {}).get(c)
                pct = c in ("depth", "<1 m", ">3 m")
                cells.append("-" if v is None else (f"{100 * v:.1f} %" if pct else f"{v:.3f}"))
        lines.append(f"| {r['variant']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=2000, help="training steps per variant")
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--lr", type=float, default=5e-4)
    p.add_argument("--seed", type=int, default=0, help="seed of weights, order and the training homes")
    p.add_argument("--workers", type=int, default=1, help="DataLoader processes rendering the views")
    p.add_argument("--val-views", type=int, default=480)
    p.add_argument("--device", default="cpu", help="device of the evaluation (training picks a GPU itself)")
    p.add_argument(
        "--eval",
        nargs="+",
        required=True,
        metavar="LABEL=DIR",
        help="test shard folders, e.g. default=data/default20 heldout=data/heldout20",
    )
    p.add_argument("--variants", default=None, help="comma-separated subset (default: all 12)")
    p.add_argument("--out", required=True, help="folder of the runs and ablation.jsonl")
    args = p.parse_args(argv)
    pairs = [e.split("=", 1) for e in args.eval]
    if any(len(pr) != 2 for pr in pairs):
        p.error("--eval takes LABEL=DIR pairs")
    args.eval = [(a, b) for a, b in pairs]
    Path(args.out).mkdir(parents=True, exist_ok=True)
    rows = []
    for name in variants(args.variants):
        row = run_variant(name, args)
        rows.append(row)
        line = json.dumps(row)
        print(line, flush=True)
        with open(Path(args.out) / "ablation.jsonl", "a") as f:
            f.write(line + "\n")
    print(table(rows, [lab for lab, _ in args.eval]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
