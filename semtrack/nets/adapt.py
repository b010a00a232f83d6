"""Adapting the ray networks to a camera without labels (``semtrack adapt``).

* **Batch-norm re-estimation** (Schneider et al. 2020): every batch-norm layer's running mean and
  variance are recomputed as the plain average over the user's images (the network in eval
  mode otherwise; no weight changes). Renders and photos differ most in low-level statistics,
  which is what these hold.
* **Entropy minimisation** (optional, ``entropy_steps`` > 0; Wang et al. 2021, TENT): a few Adam
  steps on the batch-norm scales and shifts only, lowering the entropy of the ray-class and
  depth-bin distributions on the same images; the statistics are re-estimated after it.

``adapt(model, images)`` returns the adapted model and a report of the predicted rays before
and after: a depth histogram, class shares, the mean top-class probability and, with a spread
head, the median spread. Images come from a folder of photos (``nets.camera``: any size, EXIF
orientation and field of view), or a recording's camera frames; they are brought to the
network's level view as ``predict`` does.
"""

from __future__ import annotations

import copy
import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from .config import NetError

logger = logging.getLogger(__name__)

#: depth histogram edges of the report, metres
DEPTH_EDGES = (0.0, 1.0, 2.0, 3.0, 5.0, 8.0, float("inf"))
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".webp", ".tif", ".tiff")


def load_images(
    source: str | Path, conf, limit: int = 0, fov_deg: float | None = None, split: str = "val"
) -> tuple[np.ndarray, dict]:
    """(N, H, W, 3) uint8 images at the network's input size from a folder of photos, an MCAP
    recording's camera frames, or a dataset folder's ``split``, and a description of the data
    (path, kind, count, notes)."""
    from .camera import level_view, photo_view

    src = Path(source)
    out: list[np.ndarray] = []
    notes: set[str] = set()
    if (src / "manifest.json").is_file():  # a dataset folder (semtrack dataset make): one split's views
        from ..render.dataset import decode_jpeg, load_shard, split_shards
        from .data import to_input

        for path in split_shards(src, split):
            shard = load_shard(path)
            for i in range(len(shard["offsets"]) - 1):
                out.append(to_input(decode_jpeg(shard, i), conf))
                if limit and len(out) >= limit:
                    break
            if limit and len(out) >= limit:
                break
        kind = f"dataset ({split} split)"
    elif src.is_dir():
        files = sorted(p for p in src.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if limit:
            files = files[:limit]
        for path in files:
            view, done = photo_view(path, conf, fov_deg)
            out.append(view)
            notes.update(done)
        kind = "photos"
    elif src.is_file():
        from ..io.mcap_reader import read_recording

        rec = read_recording(src, require=("image",), max_frames=limit or None)
        for frame in rec.frames:
            if frame.image is None:
                continue
            view, done = level_view(frame.image, conf, fov_deg)
            out.append(view)
            notes.update(done)
        kind = "recording"
    else:
        raise NetError(f"--images {src}: no such folder or recording")
    if not out and kind.startswith("dataset"):
        raise NetError(f"--images {src}: no views in its {split} split")
    if not out:
        raise NetError(f"--images {src}: no images in it (a folder of photos or a recording with camera frames)")
    return np.stack(out), {"path": str(src.resolve()), "kind": kind, "images": len(out), "notes": sorted(notes)}


def _tensor(images: np.ndarray) -> torch.Tensor:
    """(N, H, W, 3) uint8 images as the network's (N, 3, H, W) float input in [0, 1]."""
    return torch.from_numpy(images).permute(0, 3, 1, 2).float().div(255.0)


@torch.no_grad()
def ray_statistics(model: nn.Module, images: np.ndarray, batch: int = 32) -> dict:
    """What the network predicts on ``images`` (N, H, W, 3 uint8): depth histogram (shares),
    class shares (wall, window, door), mean top-class probability, median spread."""
    was = model.training
    model.eval()
    depth, cls, conf, spread = [], [], [], []
    for i in range(0, len(images), batch):
        out = model(_tensor(images[i : i + batch]))
        p = F.softmax(out["ray_logits"], -1)
        depth.append(out["depth"].flatten())
        cls.append(p.argmax(-1).flatten())
        conf.append(p.max(-1).values.flatten())
        if "depth_b" in out:
            spread.append(out["depth_b"].flatten())
    model.train(was)
    d, c = torch.cat(depth).numpy(), torch.cat(cls).numpy()
    hist, _ = np.histogram(d, bins=np.array(DEPTH_EDGES))
    res = {
        "rays": int(d.size),
        "depth_median_m": float(np.median(d)),
        "depth_histogram": {
            f"{lo:g}-{hi:g} m": round(float(h) / d.size, 4) for lo, hi, h in zip(DEPTH_EDGES, DEPTH_EDGES[1:], hist)
        },
        "class_shares": {
            name: round(float((c == k).mean()), 4)
            for k, name in enumerate(("wall", "window", "door")[: int(c.max()) + 1])
        },
        "mean_confidence": float(torch.cat(conf).mean()),
    }
    if spread:
        res["median_spread"] = float(torch.cat(spread).median())
    return res


def _norm_layers(model: nn.Module) -> list[nn.modules.batchnorm._BatchNorm]:
    return [m for m in model.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm)]


@torch.no_grad()
def reestimate_batch_norm(model: nn.Module, images: np.ndarray, batch: int = 32) -> int:
    """Recompute every batch-norm layer's running statistics as the average over ``images``
    (nothing else changes); returns the number of layers. Batches of the same size are averaged
    with equal weight (PyTorch's cumulative average, ``momentum=None``)."""
    layers = _norm_layers(model)
    if not layers:
        raise NetError("the network has no batch-norm layers to re-estimate (a group-norm model?)")
    model.eval()
    saved = [(m, m.momentum) for m in layers]
    for m in layers:
        m.reset_running_stats()
        m.momentum = None
        m.train()
    try:
        for i in range(0, len(images), batch):
            chunk = images[i : i + batch]
            if len(chunk) < 2:  # a batch of one has no variance
                continue
            model(_tensor(chunk))
    finally:
        for m, mom in saved:
            m.momentum = mom
        model.eval()
    return len(layers)


def minimise_entropy(
    model: nn.Module, images: np.ndarray, steps: int, lr: float = 1e-3, batch: int = 16, seed: int = 0
):
    """TENT: ``steps`` Adam steps on the batch-norm affine parameters, minimising the mean
    entropy of the ray-class and depth-bin distributions (batch statistics while stepping)."""
    layers = _norm_layers(model)
    params = [p for m in layers for p in (m.weight, m.bias) if p is not None]
    for p in model.parameters():
        p.requires_grad_(False)
    for p in params:
        p.requires_grad_(True)
    opt = torch.optim.Adam(params, lr=lr)
    rng = np.random.default_rng(seed)
    model.eval()
    for m in layers:
        m.train()
    losses = []
    for _ in range(steps):
        idx = rng.choice(len(images), size=min(batch, len(images)), replace=False)
        out = model(_tensor(images[idx]))
        ent = -(F.softmax(out["ray_logits"], -1) * F.log_softmax(out["ray_logits"], -1)).sum(-1).mean()
        p = out["depth_prob"].clamp_min(1e-8)
        ent = ent + -(p * p.log()).sum(-1).mean() / np.log(p.shape[-1])
        opt.zero_grad(set_to_none=True)
        ent.backward()
        opt.step()
        losses.append(float(ent.detach()))
    for p in model.parameters():
        p.requires_grad_(False)
    model.eval()
    return losses


def adapt(
    model: nn.Module, images: np.ndarray, entropy_steps: int = 0, lr: float = 1e-3, seed: int = 0
) -> tuple[nn.Module, dict]:
    """A copy of ``model`` adapted to ``images`` (batch-norm re-estimation, then optionally
    entropy minimisation and a second re-estimation) and the report (before / after)."""
    if len(images) < 2:
        raise NetError(f"adapt needs at least 2 images, got {len(images)}")
    before = ray_statistics(model, images)
    new = copy.deepcopy(model)
    layers = reestimate_batch_norm(new, images)
    entropy: Sequence[float] = ()
    if entropy_steps:
        torch.manual_seed(seed)
        entropy = minimise_entropy(new, images, entropy_steps, lr, seed=seed)
        reestimate_batch_norm(new, images)
    after = ray_statistics(new, images)
    report = {
        "batch_norm_layers": layers,
        "entropy_steps": entropy_steps,
        "entropy": [round(entropy[0], 4), round(entropy[-1], 4)] if entropy else None,
        "before": before,
        "after": after,
    }
    return new, report
