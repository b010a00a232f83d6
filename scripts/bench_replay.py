#!/usr/bin/env python
"""Benchmark: replay throughput on one core (simulated sensor, particle filter), and the reader alone.

With ``--images`` the recording holds rendered JPEG images and odometry but no rays, as a phone's
would: every frame is decoded, run through the ray networks (``--model``, default the shipped
one), localised and filtered (target: 25 frames/s end to end).

Prints one JSON line. Pinned to one CPU (affinity + 1 thread for numba/BLAS) before numpy loads.
A first replay warms up (numba compilation, ray bank cache); the median of the next ``--repeats``
runs is reported. ``replay_fps`` counts the tracking loop with the output writing (what the 50
frames/s target is about); ``end_to_end_fps`` adds reading the input and building the tracker.

    .venv/bin/python scripts/bench_replay.py --frames 200 --repeats 3
    .venv/bin/python scripts/bench_replay.py --images --frames 200 --repeats 3
"""

from __future__ import annotations

import argparse
import sys

from benchcommon import pin_one_core  # noqa: E402

pin_one_core()

import json  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--method", default="particle")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--recording", default=None, help="replay this file instead of recording a new walk")
    ap.add_argument("--images", action="store_true", help="a recording of images (no rays): the networks run")
    ap.add_argument("--model", default=None, help="ray networks for --images (default: the shipped model)")
    args = ap.parse_args()

    from semtrack.floorplan.generator import generate_house
    from semtrack.io.mcap_reader import read_recording
    from semtrack.runs import record, replay

    with tempfile.TemporaryDirectory() as tmp:
        src = Path(args.recording) if args.recording else Path(tmp) / "walk.mcap"
        if not args.recording:
            record(
                src,
                plan=generate_house(args.seed),
                seed=args.seed,
                num_frames=args.frames,
                images=args.images,
                rays=not args.images,
            )
        read_s = []
        for _ in range(max(3, args.repeats)):
            t0 = time.perf_counter()
            rec = read_recording(src)
            read_s.append(time.perf_counter() - t0)
        frames = len(rec.frames)
        loop_fps, e2e_fps, out_bytes = [], [], 0
        for i in range(args.repeats + 1):  # run 0 warms up
            out = Path(tmp) / f"out{i}.mcap"
            t0 = time.perf_counter()
            m = replay(
                src, out, method=args.method, seed=args.seed, progress=False, model=args.model if args.images else None
            )
            total = time.perf_counter() - t0
            if i:
                loop_fps.append(m["frames"] / m["seconds"])
                e2e_fps.append(m["frames"] / total)
                out_bytes = out.stat().st_size
        # the tracker alone on the same frames (no output): what the MCAP writing costs
        from semtrack.runs import make_tracker

        track_s = []
        for _ in range(0 if args.images else args.repeats):
            tr = make_tracker(rec.plan, args.method, None, args.seed)
            t0 = time.perf_counter()
            for f in rec.frames:
                tr.step(f.odometry, f.observation)
            track_s.append(time.perf_counter() - t0)
        target = 25 if args.images else 50
        result = {
            "benchmark": "replay_images" if args.images else "replay",
            "method": args.method,
            "frames": frames,
            "cores": 1,
            "replay_fps": round(statistics.median(loop_fps), 1),
            "replay_fps_runs": [round(v, 1) for v in loop_fps],
            "end_to_end_fps": round(statistics.median(e2e_fps), 1),
            "tracker_only_fps": round(frames / statistics.median(track_s), 1) if track_s else None,
            "reader_fps": round(frames / statistics.median(read_s), 1),
            "reader_ms": round(1e3 * statistics.median(read_s), 2),
            "recording_bytes": src.stat().st_size,
            "output_bytes": out_bytes,
            "target_fps": target,
            "meets_target": statistics.median(e2e_fps if args.images else loop_fps) >= target,
        }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
