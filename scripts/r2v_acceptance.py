"""Run the R2V importer over every R2V file and print one JSON line of acceptance counts.

    python scripts/r2v_acceptance.py              # all 1,279 files (counts only)
    python scripts/r2v_acceptance.py --dev-only   # folders 00-07, the ones we may develop on

Output: {"files", "accepted", "accept_rate", "rejected_by_reason", "unhandled", "seconds"}.
A FloorplanError counts under its reason ("r2v: no closed rooms"); any other exception is a bug
and counts as "unhandled: <type>". The target is an accept rate >= 0.95 and no unhandled error;
the exit status is 0 when it is met, 1 otherwise. Folders 08, 09, 0a and 0c are held out: only
their counts are printed, never per-file details.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from pathlib import Path

from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from semtrack.errors import FloorplanError  # noqa: E402
from semtrack.floorplan.importers._common import reason_of  # noqa: E402
from semtrack.floorplan.importers.r2v import import_r2v  # noqa: E402

SHARED = Path(__file__).resolve().parents[2] / "shared"
R2V_DIR = SHARED / "data" / "external" / "r2v_floorplans" / "floorplan_representation"
DEV_FOLDERS = ("00", "01", "02", "03", "04", "05", "06", "07")
TARGET_ACCEPT_RATE = 0.95


def r2v_files(root: Path, dev_only: bool) -> list[Path]:
    folders = DEV_FOLDERS if dev_only else sorted(p.name for p in root.iterdir() if p.is_dir())
    return sorted(f for d in folders for f in (root / d).rglob("*.txt"))


def run(files: list[Path], progress: bool = True) -> dict:
    """Import every file; tally acceptances and rejection reasons."""
    start = time.perf_counter()
    reasons: Counter[str] = Counter()
    accepted = unhandled = 0
    for path in tqdm(files, desc="r2v", unit="file", disable=not progress):
        try:
            import_r2v(path)
            accepted += 1
        except FloorplanError as exc:
            reasons[reason_of(exc)] += 1
        except Exception as exc:  # noqa: BLE001 -- a bug in the importer: count it, keep going
            reasons[f"unhandled: {type(exc).__name__}"] += 1
            unhandled += 1
    return {
        "files": len(files),
        "accepted": accepted,
        "accept_rate": round(accepted / len(files), 4) if files else 0.0,
        "rejected_by_reason": dict(reasons.most_common()),
        "unhandled": unhandled,
        "seconds": round(time.perf_counter() - start, 2),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    parser.add_argument("--dev-only", action="store_true", help="only folders 00-07")
    parser.add_argument("--root", type=Path, default=R2V_DIR, help="the floorplan_representation folder")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    if not args.root.is_dir():
        parser.error(f"{args.root}: no such folder (R2V floorplan_representation)")
    result = run(r2v_files(args.root, args.dev_only), progress=not args.no_progress)
    print(json.dumps(result))
    return 0 if result["accept_rate"] >= TARGET_ACCEPT_RATE and result["unhandled"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
