"""Benchmark: rendered images per second at 320 x 180 on one core, ground truth (40 rays, room
type, furniture occlusion), camera effects and JPEG encoding included, against the plain numpy
reference renderer (``semtrack.render.reference``: same geometry, no furniture or lighting)
timed on the same views in the same run.

Prints one JSON line. Usage:  python scripts/bench_render.py [--homes 3 --views 100] [--config photo]
(``--config``: a preset or YAML file whose ``render:`` section is used, e.g. the render styles
``photo`` and ``heldout``; default: ``RenderConf()``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from benchcommon import pin_one_core  # noqa: E402

pin_one_core()

import numpy as np  # noqa: E402

from semtrack.floorplan.generator import generate_house  # noqa: E402
from semtrack.render import Renderer, build_scene  # noqa: E402
from semtrack.render.reference import render_reference  # noqa: E402
from semtrack.render.views import ViewSampler  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--homes", type=int, default=3, help="generated homes (seeds 0..N-1)")
    ap.add_argument("--views", type=int, default=100, help="timed views per home")
    ap.add_argument("--reference-views", type=int, default=10, help="views per home timed with the reference")
    ap.add_argument("--config", default=None, help="preset or YAML file (its render: section), e.g. photo, heldout")
    args = ap.parse_args()

    from semtrack.config import load_config

    conf = load_config(args.config).render if args.config else None
    renderer = Renderer(conf)
    fast, ref, build = [], [], []
    for seed in range(args.homes):
        plan = generate_house(seed)
        t0 = time.perf_counter()
        scene = build_scene(plan, seed, conf)
        build.append(time.perf_counter() - t0)
        rng = np.random.default_rng(seed)
        sampler = ViewSampler(scene, conf)
        views = [sampler.sample(rng)[0] for _ in range(args.views)]
        renderer.render(scene, views[0], seed=0)  # compile outside the timing
        for i, v in enumerate(views):
            t0 = time.perf_counter()
            s = renderer.render(scene, v, seed=i)
            fast.append(time.perf_counter() - t0)
            assert s.jpeg and s.depth.shape == (40,)
        for v in views[: args.reference_views]:
            t0 = time.perf_counter()
            render_reference(scene, v)
            ref.append(time.perf_counter() - t0)
    fast_ms = 1e3 * statistics.median(fast)
    ref_ms = 1e3 * statistics.median(ref)
    out = {
        "benchmark": "render",
        "config": args.config or "default",
        "size": "320x180",
        "threads": 1,
        "homes": args.homes,
        "images": len(fast),
        "median_ms_per_image": round(fast_ms, 3),
        "images_per_s": round(1e3 / fast_ms, 1),
        "p90_ms": round(1e3 * float(np.percentile(fast, 90)), 3),
        "includes": "geometry+furniture+lighting+effects+ground truth+JPEG",
        "reference_median_ms": round(ref_ms, 2),
        "speedup_vs_reference": round(ref_ms / fast_ms, 1),
        "scene_build_ms": round(1e3 * statistics.median(build), 1),
        "target_images_per_s": 100,
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
