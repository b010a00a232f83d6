"""Benchmark: ``semtrack eval track`` serially vs ``--ray`` on a local Ray cluster (and optionally
``--workers``), through the command line, with ``--json``.

Prints one JSON line: the serial seconds, Ray's start-up seconds (``ray.init`` of a local
cluster, reported separately), the seconds of the Ray run itself (tasks: worker start-up, imports,
every walk), the speed-up serial / Ray run, and whether the two JSON files are identical (but
for the command line in their provenance). Each run
gets a fresh ray-bank cache folder, so both build the same banks::

    .venv/bin/python scripts/bench_parallel.py                       # 20 walks x 100 frames, 2 CPUs
    .venv/bin/python scripts/bench_parallel.py --walks 6 --frames 30 --pool --warm
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import platform
import tempfile
import time
from pathlib import Path


def _warm(_: int) -> float:
    """One Ray worker's warm-up: import semtrack and run a tiny walk (loads the numba kernels)."""
    import time

    from semtrack.eval.track import evaluate_tracking

    time.sleep(0.5)  # hold the CPU a moment, so that every worker gets one of these tasks
    t0 = time.perf_counter()
    evaluate_tracking(1, 3, seed=12345, progress=False)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--walks", type=int, default=20)
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--cpus", type=int, default=2, help="CPUs of the local Ray cluster (and pool processes)")
    ap.add_argument("--pool", action="store_true", help="also time a local process pool of --cpus processes")
    ap.add_argument(
        "--warm",
        action="store_true",
        help="before the timed Ray run, let every worker import semtrack and load its compiled kernels "
        "(timed as ray_worker_warmup_s), as on a long-running cluster",
    )
    args = ap.parse_args()

    from semtrack.cli import main as semtrack
    from semtrack.eval.track import evaluate_tracking
    from semtrack.parallel import map_tasks, ray_init, ray_shutdown

    work = Path(tempfile.mkdtemp(prefix="bench_parallel."))

    def timed(name: str, *extra: str) -> tuple[float, dict]:
        """``semtrack eval track ... --json`` (a fresh ray-bank cache each), its seconds and JSON
        without the command line (the only field that differs between the runs)."""
        path = work / f"{name}.json"
        argv = [
            "eval",
            "track",
            "--walks",
            str(args.walks),
            "--frames",
            str(args.frames),
            "--seed",
            str(args.seed),
            "--no-progress",
            "--cache-dir",
            str(work / f"cache-{name}"),
            "--json",
            str(path),
            *extra,
        ]
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):
            assert semtrack(argv) == 0
        seconds = time.perf_counter() - t0
        doc = json.loads(path.read_text())
        doc["provenance"].pop("command")
        return seconds, doc

    evaluate_tracking(1, 5, seed=args.seed + 999, progress=False)  # compile / load the numba kernels once
    serial_s, serial = timed("serial")
    out: dict[str, object] = {
        "benchmark": "semtrack eval track",
        "walks": args.walks,
        "frames": args.frames,
        "seed": args.seed,
        "cpus": args.cpus,
        "machine_cpus": os.cpu_count(),
        "python": platform.python_version(),
        "serial_s": round(serial_s, 2),
    }
    if args.pool:
        pool_s, pool = timed("pool", "--workers", str(args.cpus))
        out.update(pool_s=round(pool_s, 2), pool_speedup=round(serial_s / pool_s, 2), pool_identical=pool == serial)
    ray_startup_s = ray_init(True, num_cpus=args.cpus)  # --ray then finds it running
    warm_s = 0.0
    try:
        if args.warm:  # a running cluster's workers have imported semtrack already: do it up front
            t0 = time.perf_counter()
            map_tasks(_warm, list(range(args.cpus)), ray=True, progress=False)
            warm_s = time.perf_counter() - t0
        ray_s, on_ray = timed("ray", "--ray")
    finally:
        ray_shutdown()
    out.update(
        ray_startup_s=round(ray_startup_s, 2),
        ray_worker_warmup_s=round(warm_s, 2),
        ray_run_s=round(ray_s, 2),
        ray_speedup=round(serial_s / ray_s, 2),
        ray_speedup_with_startup=round(serial_s / (ray_s + ray_startup_s + warm_s), 2),
        ray_json_identical=on_ray == serial,
        json=str(work),
    )
    print(json.dumps(out))


if __name__ == "__main__":
    main()
