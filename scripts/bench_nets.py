"""Benchmark: the ray networks per image on one core (torch single-threaded), medians.

* ``small_ms``: the shipped small model (semtrack/models/small.ckpt, or --model), image decode
  excluded, resize to its input size included (from a 320 x 180 render), batch of one;
  through ``NetworkPredictor.forward`` (the frozen, inference-optimised copy, as every command
  runs it); ``small_eager_ms``: the same with the eager network (``optimize=False``);
* ``small_net_only_ms``: the network's forward pass alone (frozen copy, the same image);
* ``predict_ms``: ``NetworkPredictor.predict_image`` end to end (resize, network, calibrated
  softmax, Observation);
* ``reference_ms``: the simple reference: the paper's two networks (ResNet-50, 640 x 360, two
  trunks; random weights, same arithmetic) timed on the same core in the same run.

Prints one JSON line. Usage:  python scripts/bench_nets.py [--repeats 50 --reference-repeats 3]
"""

from __future__ import annotations

import argparse
import itertools
import json

from benchcommon import median_ms, pin_one_core  # noqa: E402

pin_one_core()

import numpy as np  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default=None, help="checkpoint (default: the shipped model)")
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--reference-repeats", type=int, default=3)
    args = ap.parse_args()

    from semtrack.nets.model import RayNet
    from semtrack.nets.predictor import NetworkPredictor
    from semtrack.nets.reference import reference_conf

    pred = NetworkPredictor.load(args.model)
    img = np.random.default_rng(0).integers(0, 255, (180, 320, 3), dtype=np.uint8)
    x = pred.to_batch([img])
    with torch.no_grad():
        for _ in range(5):
            pred.forward(x)
            pred.model(x)
        net_ms = median_ms(lambda: pred.forward(x), args.repeats)
        # a new image every call, as every frame of a real run brings one
        frames = itertools.cycle(np.random.default_rng(1).integers(0, 255, (16, 180, 320, 3), dtype=np.uint8))
        small_ms = median_ms(lambda: pred.forward(pred.to_batch([next(frames)])), args.repeats)
        eager_ms = median_ms(lambda: pred.model(pred.to_batch([next(frames)])), args.repeats)
    predict_ms = median_ms(lambda: pred.predict_image(next(frames)), args.repeats)
    ref = RayNet(reference_conf()).eval()
    xr = torch.rand(1, 3, 360, 640)
    with torch.no_grad():
        ref(xr)
        ref_ms = median_ms(lambda: ref(xr), args.reference_repeats)
    print(
        json.dumps(
            {
                "benchmark": "nets",
                "threads": torch.get_num_threads(),
                "model": pred.source,
                "input": f"{pred.conf.input_width}x{pred.conf.input_height}",
                "parameters": sum(p.numel() for p in pred.model.parameters()),
                "small_ms": round(small_ms, 2),
                "small_eager_ms": round(eager_ms, 2),
                "optimized_speedup": round(eager_ms / small_ms, 2),
                "small_net_only_ms": round(net_ms, 2),
                "predict_ms": round(predict_ms, 2),
                "reference_ms": round(ref_ms, 1),
                "reference": "paper's ResNet-50 depth + semantic nets at 640x360",
                "speedup": round(ref_ms / small_ms, 1),
                "target_ms": 10.0,
                "meets_target": small_ms <= 10.0,
            }
        )
    )


if __name__ == "__main__":
    main()
