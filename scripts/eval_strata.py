"""Single-frame oracle tables by pose stratum, on generated homes and on R2V development plans.

For each plan set, ``evaluate_single(..., strata=STRATA)`` with the ``oracle`` sensor (exact
rays, confident true room) localises poses of each stratum (open floor >= 0.3 m from obstacles,
near a wall 0.05-0.3 m, in a doorway) with the full method (``fused+room+refine``) and splits its
failures (not within 1 m and 30 deg) into true ambiguities (the estimate, or its exact twin of
the truth within 0.1 m / 2 deg of it, sees the truth's 40 rays within 1 cm with the same labels)
and method failures. Prints a Markdown table per plan set and the comparison; ``--json`` writes
everything::

    .venv/bin/python scripts/eval_strata.py --homes 40 --r2v 40 --poses 25 --seed 9100 --json strata.json
    .venv/bin/python scripts/eval_strata.py --localizer '{"refine_polish": 10}'   # a localizer variant

R2V plans come from the development folders 00-07 only (08, 09, 0a, 0c are held out and never
read), every k-th file of the sorted list so that ``--r2v N`` spreads over all eight folders,
imported at the importer's default scale (a median door of 0.8 m); ``--r2v-offset`` picks which
file of every k-th (the localizer's settings were chosen on offset 0.5, with a warning).
Generated homes are ``generate_house(seed + h)``; the defaults were tuned on seeds 1000, 2000,
3000 and 4711 (homes 4711-4750), which warn, so report an unseen seed (default 9100).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from semtrack.errors import FloorplanError  # noqa: E402
from semtrack.eval.single import FAILURE_ROW, STRATA, evaluate_single  # noqa: E402
from semtrack.floorplan.generator import generate_house  # noqa: E402
from semtrack.floorplan.importers.r2v import import_r2v  # noqa: E402
from semtrack.floorplan.model import Floorplan  # noqa: E402

SHARED = Path(__file__).resolve().parents[2] / "shared"
R2V_DIR = SHARED / "data" / "external" / "r2v_floorplans" / "floorplan_representation"
DEV_FOLDERS = ("00", "01", "02", "03", "04", "05", "06", "07")
TUNING_SEEDS = (1000, 2000, 3000, 4711)


def r2v_plans(num: int, offset: float = 0.0) -> tuple[list[Floorplan], int]:
    """``num`` R2V development plans spread over the sorted file list (every step-th file from
    ``offset`` x step on: 0, the reported set; 0.5, the set that tuned the localizer), and how
    many files were skipped because the importer rejected them."""
    files = sorted(f for d in DEV_FOLDERS for f in (R2V_DIR / d).rglob("*.txt"))
    step = max(1, len(files) // max(num, 1))
    plans: list[Floorplan] = []
    skipped = 0
    for f in files[int(offset * step) % step :: step]:
        if len(plans) == num:
            break
        try:
            plans.append(import_r2v(f))
        except FloorplanError:
            skipped += 1
    return plans, skipped


def markdown(name: str, strata: dict[str, dict]) -> str:
    head = (
        f"**{name}**\n\n| stratum | poses | R@1m30° | failures | true ambiguities | (estimate's own rays) "
        "| method failures |\n|---|---:|---:|---:|---:|---:|---:|"
    )
    lines = [head]
    for st, res in strata.items():
        f = res["failures"]
        if not f["poses"]:
            lines.append(f"| {st} | 0 | – | – | – | – | – |")
            continue
        r = res["rows"][FAILURE_ROW]["recall_1m_30deg"]
        lines.append(
            f"| {st} | {f['poses']} | {100 * r:.1f} % | {f['failures']} ({100 * f['failure_rate']:.1f} %) "
            f"| {f['true_ambiguities']} ({100 * f['ambiguity_rate']:.1f} %) "
            f"| {f['true_ambiguities_strict']} ({100 * f['ambiguity_strict_rate']:.1f} %) "
            f"| {f['method_failures']} ({100 * f['method_failure_rate']:.1f} %) |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--homes", type=int, default=40, help="generated homes (0: none)")
    p.add_argument("--r2v", type=int, default=40, help="R2V development plans (0: none)")
    p.add_argument(
        "--r2v-offset",
        type=float,
        default=0.0,
        help="which file of every step-th to take, as a fraction of the step: 0 the reported plans, "
        "0.5 those that tuned the localizer (a warning), 0.25 a third, disjoint set",
    )
    p.add_argument("--poses", type=int, default=25, help="poses per plan and stratum")
    p.add_argument("--seed", type=int, default=9100, help="seed of the generated homes and of every pose")
    p.add_argument("--sensor", default="oracle", help="sensor preset (oracle: the classification is exact)")
    p.add_argument(
        "--localizer",
        default=None,
        metavar="JSON",
        help="LocalizerConf overrides as a JSON object, e.g. '{\"refine_polish\": 10}' (default: none)",
    )
    p.add_argument("--workers", type=int, default=None, help="plans on a local pool of this many processes")
    p.add_argument("--json", default=None, metavar="PATH", help="write the tables as JSON")
    args = p.parse_args(argv)
    if not 0.0 <= args.r2v_offset < 1.0:
        p.error(f"--r2v-offset must be in [0, 1), got {args.r2v_offset}")
    if args.r2v > 0 and args.r2v_offset == 0.5:
        print("warning: --r2v-offset 0.5 picks the R2V plans that tuned the defaults", file=sys.stderr)
    if args.seed in TUNING_SEEDS:
        print(f"warning: seed {args.seed} tuned the defaults; the table is not a held-out one", file=sys.stderr)
    sets: dict[str, list[Floorplan]] = {}
    conf = json.loads(args.localizer) if args.localizer else None
    info: dict[str, object] = {
        "seed": args.seed,
        "poses_per_plan_and_stratum": args.poses,
        "sensor": args.sensor,
        "localizer": conf or {},
    }
    if args.homes > 0:
        sets[f"generated homes (seeds {args.seed}..{args.seed + args.homes - 1})"] = [
            generate_house(args.seed + h) for h in range(args.homes)
        ]
    if args.r2v > 0:
        plans, skipped = r2v_plans(args.r2v, args.r2v_offset)
        sets[f"R2V development plans ({len(plans)}, folders 00-07, offset {args.r2v_offset:g})"] = plans
        info["r2v_skipped"] = skipped
        info["r2v_offset"] = args.r2v_offset
    out: dict[str, object] = {"info": info, "sets": {}}
    for name, plans in sets.items():
        t0 = time.perf_counter()
        res = evaluate_single(
            plans,
            args.poses,
            args.sensor,
            args.seed,
            conf=conf,
            rows=(FAILURE_ROW,),
            strata=STRATA,
            workers=args.workers,
        )
        strata = res["_strata"]
        out["sets"][name] = {"plans": len(plans), "strata": strata, "seconds": time.perf_counter() - t0}  # type: ignore[index]
        print(markdown(name, strata))
        print()
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
