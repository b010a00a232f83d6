"""Training of the ray networks: ``train(data, out, net, train_conf)`` (``semtrack train``).

* Adam at ``lr`` (1e-3) with warm-up and a cosine decay; loss = L1(depth, m) +
  ``shape_loss_weight`` (1 - cos(depth, true depth)) + ``log_depth_weight`` L1(log depth) +
  CE(ray classes) + ``room_loss_weight`` CE(room type).
* Augmentations: flip, virtual roll-pitch (``data.py``), photometric on the batch.
* Every ``val_every`` epochs: validation metrics (``metrics.RayMetrics``) on the val split; a
  row in ``log.csv`` and ``log.jsonl``; ``last.ckpt`` (with optimizer state, for ``--resume``)
  and ``best.ckpt`` (lowest validation loss). At the end the temperatures of the ray and room
  logits are fitted on the validation split and written with the best weights to
  ``model.ckpt`` (no optimizer state): the file ``semtrack predict --model`` takes.
* Devices: one GPU when torch sees one (``cuda:LOCAL_RANK``), else the CPU. Under ``torchrun``
  (``WORLD_SIZE`` > 1) the model is wrapped in DistributedDataParallel (NCCL on GPUs, gloo on
  CPUs); each process reads its share of every epoch (``DistributedSampler``); rank 0 validates
  and writes.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import os
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import IterableDataset

from .config import NetConf, NetError, TrainConf
from .encoders import ENCODERS, load_pretrained, pretrained_path
from .metrics import RayMetrics
from .model import CAMERA_HEIGHT_PRIOR, calibrated_depth, fuse_log_depth, geometric_depths

logger = logging.getLogger(__name__)

#: NetConf switches that ``--init`` may turn on for a trained model (their heads start anew).
ADDABLE_HEADS = ("depth_spread", "boundary_head")


# ---------------------------------------------------------------------------- distributed
def distributed_env() -> tuple[int, int, int]:
    """(rank, world size, local rank) from torchrun's environment (0, 1, 0 without it)."""
    return int(os.environ.get("RANK", 0)), int(os.environ.get("WORLD_SIZE", 1)), int(os.environ.get("LOCAL_RANK", 0))


def setup_distributed() -> tuple[int, int, torch.device]:
    """Initialise the process group under torchrun; returns (rank, world, device)."""
    rank, world, local = distributed_env()
    cuda = torch.cuda.is_available()
    device = torch.device(f"cuda:{local}" if cuda else "cpu")
    if cuda:
        torch.cuda.set_device(device)
    if world > 1 and not torch.distributed.is_initialized():
        torch.distributed.init_process_group("nccl" if cuda else "gloo")
    return rank, world, device


def wrap_ddp(model, device):
    """DistributedDataParallel around ``model`` when a process group is up, else ``model``."""
    dist = torch.distributed
    if dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1:
        from torch.nn.parallel import DistributedDataParallel as DDP

        if device.type == "cuda":
            model = torch.nn.SyncBatchNorm.convert_sync_batchnorm(model)
            return DDP(model, device_ids=[device.index])
        return DDP(model)
    return model


# ---------------------------------------------------------------------------- loss
def compute_losses(out: dict, batch: dict, tc: TrainConf) -> dict[str, torch.Tensor]:
    """The training loss and its parts (see the module docstring)."""
    d, t = out["depth"], batch["depth"]
    l1 = F.l1_loss(d, t)
    shape = 1 - F.cosine_similarity(d, t, dim=-1).mean()
    logl1 = log_depth_error(d, t).mean()
    c = out["ray_logits"].shape[-1]
    w = torch.tensor(tc.ray_class_weights[:c], dtype=d.dtype, device=d.device) if tc.ray_class_weights else None
    ray_ce = F.cross_entropy(out["ray_logits"].reshape(-1, c), batch["classes"].reshape(-1), weight=w)
    room_ce = F.cross_entropy(out["room_logits"], batch["room"])
    loss = l1 + tc.shape_loss_weight * shape + tc.log_depth_weight * logl1 + ray_ce + tc.room_loss_weight * room_ce
    parts = {"depth_l1": l1, "shape": shape, "log_l1": logl1, "ray_ce": ray_ce, "room_ce": room_ce}
    if "depth_b" in out:
        parts["spread_nll"] = laplace_nll(out["depth_b"], d.detach(), t)
        loss = loss + tc.spread_loss_weight * parts["spread_nll"]
    if "floor_ratio" in out:
        h, ceiling = batch["heights"][:, :1], batch["heights"][:, 1:]
        for name, true in (("floor", t / h), ("ceil", t / (ceiling - h).clamp_min(0.05))):
            r = out[f"{name}_ratio"]
            parts[f"{name}_l1"] = log_depth_error(r, true).mean()
            loss = loss + tc.boundary_loss_weight * parts[f"{name}_l1"]
            if f"{name}_b" in out:
                parts[f"{name}_nll"] = laplace_nll(out[f"{name}_b"], r.detach(), true)
                loss = loss + tc.spread_loss_weight * parts[f"{name}_nll"]
    return {"loss": loss, **parts}


def laplace_nll(b: torch.Tensor, depth: torch.Tensor, true: torch.Tensor) -> torch.Tensor:
    """Mean negative log-likelihood of the true log depths under Laplace(log depth, b) (the
    constant log 2 left out)."""
    return (log_depth_error(depth, true) / b + torch.log(b)).mean()


def log_depth_error(depth: torch.Tensor, true: torch.Tensor) -> torch.Tensor:
    """|log depth - log true depth| per ray (both clamped at 1 mm): the relative error every
    depth loss, spread and calibration here reads."""
    return (torch.log(depth.clamp_min(1e-3)) - torch.log(true.clamp_min(1e-3))).abs()


def prepare(batch: dict, device, tc: TrainConf | None = None, generator: torch.Generator | None = None) -> dict:
    """A loader batch on ``device``: images as float in [0, 1], photometric augmentation when
    ``tc`` and ``generator`` are given."""
    img = batch["image"].float().div_(255.0)
    if tc is not None and generator is not None:
        img = photometric_batch(img, tc, generator)
    out = {k: v.to(device) for k, v in batch.items() if k != "image"}
    out["image"] = img.to(device)
    return out


def photometric_batch(img, tc, generator):
    from .data import photometric

    return photometric(img, tc.photometric, generator)


# ---------------------------------------------------------------------------- data
def make_datasets(
    data: str,
    net: NetConf,
    tc: TrainConf,
    rank: int = 0,
    world: int = 1,
    render_conf=None,
    homes: int = 100,
    views: int = 20,
    data_seed: int = 0,
    limit: int = 0,
):
    """(train dataset, val dataset, description for the checkpoint). ``data`` is a dataset
    folder (``semtrack dataset make``) or ``render`` (views rendered on the fly from generated
    homes ``data_seed * 1000003 + k``, k < ``homes``)."""
    from .data import RenderedOnTheFly, ShardViews, manifest_hash

    tr: Any
    va: Any
    if data == "render":
        tr = RenderedOnTheFly("train", net, tc, True, homes, views, data_seed, render_conf, rank, world)
        va = RenderedOnTheFly("val", net, tc, False, homes, views, data_seed, render_conf)
        from ..config import to_dict

        desc = {
            "source": "render",
            "homes": homes,
            "views_per_home": views,
            "seed": data_seed,
            "render": to_dict(tr.rc),
            "camera": tr.camera,
        }
        return tr, va, desc
    root = Path(data)
    if not (root / "manifest.json").exists():
        raise NetError(f"--data {data}: not a dataset folder (no manifest.json) and not 'render'")
    tr = ShardViews(root, "train", net, tc, True, limit)
    va = ShardViews(root, "val", net, tc, False, limit // 4 if limit else 0)
    from ..render.dataset import read_manifest

    doc = read_manifest(root)
    desc = {
        "source": "shards",
        "root": str(root.resolve()),
        "manifest_hash": manifest_hash(root),
        "seed": doc.get("seed"),
        "views": doc.get("views"),
        "camera": doc.get("camera"),
        "renderer_version": doc.get("renderer_version"),
    }
    return tr, va, desc


def _loader(ds, tc: TrainConf, shuffle: bool, rank: int, world: int, batch_size: int | None = None):
    from torch.utils.data import DataLoader, DistributedSampler, IterableDataset

    bs = batch_size or tc.batch_size
    kw: dict[str, Any] = {"num_workers": tc.workers, "persistent_workers": False}
    if tc.workers:
        kw["prefetch_factor"] = 4
    if isinstance(ds, IterableDataset):
        return DataLoader(ds, batch_size=bs, **kw), None
    if world > 1 and shuffle:
        sampler: DistributedSampler = DistributedSampler(
            ds, num_replicas=world, rank=rank, shuffle=True, seed=tc.seed, drop_last=True
        )
        return DataLoader(ds, batch_size=bs, sampler=sampler, drop_last=True, **kw), sampler
    if shuffle:
        g = torch.Generator().manual_seed(tc.seed)
        return DataLoader(ds, batch_size=bs, shuffle=True, generator=g, drop_last=True, **kw), g
    return DataLoader(ds, batch_size=bs, shuffle=False, **kw), None


# ---------------------------------------------------------------------------- evaluation
@torch.no_grad()
def evaluate(
    model,
    ds,
    device,
    tc: TrainConf | None = None,
    max_views: int = 0,
    batch_size: int = 64,
    keep_logits: bool = False,
    calibration: dict | None = None,
) -> dict:
    """Metrics and mean losses of ``model`` on dataset ``ds`` (no augmentation). With
    ``calibration`` (a checkpoint's), the spreads are calibrated and ``depth`` is what the
    predictor gives (``model.calibrated_depth``: fused with the floor head's depth at the
    height prior); the losses are always the raw outputs'."""
    from torch.utils.data import IterableDataset, Subset

    tc = tc or TrainConf()
    net = model.module if hasattr(model, "module") else model
    conf = net.conf
    was = net.training
    net.eval()
    if max_views and not isinstance(ds, IterableDataset) and len(ds) > max_views:
        idx = np.linspace(0, len(ds) - 1, max_views).round().astype(int)
        ds = Subset(ds, idx.tolist())
    loader, _ = _loader(ds, replace(tc, workers=min(tc.workers, 1)), False, 0, 1, batch_size)
    m = RayMetrics(conf.num_ray_classes, conf.num_room_types)
    sums: dict[str, float] = {}
    n = 0
    ray_logits, room_logits, ray_y, room_y = [], [], [], []
    spread: dict[str, list[torch.Tensor]] = {}
    geo: dict[str, RayMetrics] = {}
    for batch in loader:
        if max_views and n >= max_views:  # an iterable dataset (rendered on the fly) stops here
            break
        b = prepare(batch, device)
        out = net(b["image"])
        parts = compute_losses(out, b, tc)
        if calibration is not None:
            out = calibrated_depth(out, calibration)
        k = b["image"].shape[0]
        for key, v in parts.items():
            sums[key] = sums.get(key, 0.0) + float(v) * k
        n += k
        m.add(
            out["depth"],
            b["depth"],
            out["ray_logits"].argmax(-1),
            b["classes"],
            out["room_logits"].argmax(-1),
            b["room"],
            out.get("depth_b"),
        )
        if "floor_ratio" in out:
            _boundary_metrics(geo, out, b)
        if keep_logits:
            if "depth_b" in out:
                spread.setdefault("depth", []).append(torch.stack((out["depth_b"], out["depth"], b["depth"])).cpu())
            if "floor_b" in out:
                true = b["depth"] / b["heights"][:, :1]
                spread.setdefault("floor", []).append(torch.stack((out["floor_b"], out["floor_ratio"], true)).cpu())
            ray_logits.append(out["ray_logits"].cpu())
            room_logits.append(out["room_logits"].cpu())
            ray_y.append(b["classes"].cpu())
            room_y.append(b["room"].cpu())
    net.train(was)
    res = {**m.summary(), **{f"val_{k}": v / max(n, 1) for k, v in sums.items()}, "views": n}
    for name, gm in geo.items():  # the boundary heads' metric depths (see _boundary_metrics)
        g = gm.summary()
        res[f"depth_{name}"] = {k: g[k] for k in g if k.startswith("depth_")}
    if keep_logits:
        res["_logits"] = (torch.cat(ray_logits), torch.cat(room_logits), torch.cat(ray_y), torch.cat(room_y))
        res["_spread"] = {k: torch.cat(v, dim=1) for k, v in spread.items()}
    return res


def _boundary_metrics(geo: dict, out: dict, batch: dict) -> None:
    """Depth errors of the floor head with the true camera height (``floor_true_h``), with the
    height prior (``floor_prior_h``), and of its fusion with the learned depth (``fused_prior_h``)."""
    t, zeros = batch["depth"], torch.zeros_like(batch["classes"])
    h_prior, s_prior = CAMERA_HEIGHT_PRIOR
    true_h = geometric_depths(out, batch["heights"][:, :1])
    prior = geometric_depths(out, torch.full_like(batch["heights"][:, :1], h_prior), s_prior)
    rows = {"floor_true_h": true_h, "floor_prior_h": prior}
    if "floor_b" in out and "depth_b" in out:
        learned = (out.get("depth_learned", out["depth"]), out["depth_b"])
        rows["fused_true_h"] = fuse_log_depth([learned, (true_h[0], out["floor_b"])])
        if "depth_learned" not in out:  # (with a calibration, "depth" is this fusion already)
            rows["fused_prior_h"] = fuse_log_depth([learned, prior])
    for name, (d, b) in rows.items():
        geo.setdefault(name, RayMetrics(1, 1)).add(d, t, zeros, zeros, spread=b if "floor_b" in out else None)


def fit_temperature(logits: torch.Tensor, labels: torch.Tensor, steps: int = 100) -> float:
    """The temperature T minimising the NLL of softmax(logits / T) (calibration on held-out data)."""
    logits = logits.reshape(-1, logits.shape[-1]).double()
    labels = labels.reshape(-1)
    log_t = torch.zeros(1, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.LBFGS([log_t], lr=0.5, max_iter=steps, line_search_fn="strong_wolfe")

    def closure():
        opt.zero_grad()
        loss = F.cross_entropy(logits / log_t.exp(), labels)
        loss.backward()
        return loss

    opt.step(closure)
    t = float(log_t.detach().exp())
    return float(min(max(t, 0.05), 20.0))


# ---------------------------------------------------------------------------- training
def lr_factor(step: int, total: int, tc: TrainConf) -> float:
    if tc.warmup_steps and step < tc.warmup_steps:
        return (step + 1) / tc.warmup_steps
    if tc.lr_schedule == "constant":
        return 1.0
    p = min(1.0, (step - tc.warmup_steps) / max(1, total - tc.warmup_steps))
    return tc.lr_min_factor + (1 - tc.lr_min_factor) * 0.5 * (1 + math.cos(math.pi * p))


def freeze_encoder(model, levels: int) -> list[torch.nn.Module]:
    """Freeze the stem and the first ``levels`` stride levels of a mobile encoder (parameters
    and batch-norm statistics); returns the frozen modules (to keep in eval mode)."""
    if not levels:
        return []
    net = model.module if hasattr(model, "module") else model
    if net.conf.backbone not in ENCODERS:
        raise NetError(f"train.freeze_encoder_levels: the {net.conf.backbone} backbone is not a pretrained encoder")
    frozen: list[torch.nn.Module] = []
    for tr in net.trunks:
        enc = tr.backbone.encoder
        frozen += [enc.stem, *enc.blocks[: enc.taps[levels - 1] + 1]]
    for m in frozen:
        m.requires_grad_(False)
        m.eval()
    return frozen


def seed_everything(seed: int) -> None:
    import random

    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def train(
    data: str,
    out,
    net: NetConf | dict | None = None,
    tc: TrainConf | dict | None = None,
    *,
    resume: bool = False,
    render_conf=None,
    homes: int = 100,
    views: int = 20,
    data_seed: int = 0,
    pretrained: str | None = None,
    init: str | None = None,
    progress: bool = True,
    limit: int = 0,
    command: str | None = None,
) -> dict:
    """Train a model into folder ``out`` (see the module docstring); returns a summary."""
    from ..config import coerce, to_dict
    from .checkpoint import load_model, read_checkpoint, save_checkpoint
    from .model import RayNet

    net = coerce(NetConf, net, "net")
    tc = coerce(TrainConf, tc, "train")
    rank, world, device = setup_distributed()
    if tc.threads:
        torch.set_num_threads(tc.threads)
    out = Path(out)
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    last = out / "last.ckpt"
    start_epoch, step, best = 0, 0, math.inf
    state = None
    if resume:
        if not last.exists():
            raise NetError(f"--resume: {last} does not exist (nothing to resume)")
        state = read_checkpoint(last)
        old_net, old_tc = coerce(NetConf, state["net"], "net"), coerce(TrainConf, state["train"], "train")
        if old_net != net:
            diff = [k for k in to_dict(net) if to_dict(net)[k] != to_dict(old_net)[k]]
            raise NetError(f"--resume: {last} was trained with other net settings ({', '.join(diff)})")
        keep = ("epochs", "max_steps_per_epoch", "workers", "threads", "log_every", "val_every", "max_val_views")
        if replace(old_tc, **{k: getattr(tc, k) for k in keep}) != tc:
            diff = [k for k in to_dict(tc) if to_dict(tc)[k] != to_dict(old_tc)[k] and k not in keep]
            raise NetError(f"--resume: {last} was trained with other train settings ({', '.join(diff)})")
        start_epoch, step = int(state["epoch"]), int(state["step"])
        best = float(state.get("metrics", {}).get("best_val_loss", math.inf))
    elif last.exists():
        raise NetError(f"{out} holds a training run (last.ckpt); pass --resume to continue it or use another folder")
    start = None
    if init:
        if resume:
            raise NetError("--init starts a new run from a model's weights; --resume continues a run: pass one")
        start = read_checkpoint(init)
        init_net = coerce(NetConf, start["net"], "net")
        if init_net != net:
            diff = [k for k in to_dict(net) if to_dict(net)[k] != to_dict(init_net)[k]]
            # a head may be added to a trained model (it starts from scratch), nothing else changed
            if any(k not in ADDABLE_HEADS or getattr(init_net, k) for k in diff):
                raise NetError(
                    f"--init: {init} has other net settings ({', '.join(diff)}); pass the same --set net.* "
                    f"(only {', '.join(ADDABLE_HEADS)} may be switched on)"
                )

    seed_everything(tc.seed + rank)
    train_ds, val_ds, desc = make_datasets(data, net, tc, rank, world, render_conf, homes, views, data_seed, limit)
    if state is not None and state.get("dataset", {}).get("manifest_hash") != desc.get("manifest_hash"):
        raise NetError(
            f"--resume: {last} was trained on another dataset (manifest hash "
            f"{state.get('dataset', {}).get('manifest_hash')}, now {desc.get('manifest_hash')})"
        )
    torch.manual_seed(tc.seed)  # the same initial weights in every process
    model = RayNet(net)
    trunks = model.trunks
    imagenet = None
    if net.backbone in ENCODERS and start is None and state is None and pretrained != "none":
        imagenet = str(pretrained or pretrained_path(net.backbone))  # the wheel's weights unless a file is given
        for tr in trunks:
            load_pretrained(tr.backbone.encoder, imagenet, classifier=False)  # type: ignore[arg-type]
    elif pretrained and pretrained != "none":
        from .resnet import load_torchvision_weights

        if net.backbone != "resnet50":
            raise NetError(f"--pretrained: the {net.backbone} backbone has no ImageNet weights")
        for tr in trunks:
            load_torchvision_weights(tr.backbone, pretrained)  # type: ignore[arg-type]
    if start is not None:
        weights = {k: v.float() if v.is_floating_point() else v for k, v in start["state_dict"].items()}
        missing, unexpected = model.load_state_dict(weights, strict=False)
        new_heads = ("floor_head.", "ceil_head.", "depth_head.spread.")
        if unexpected or any(not k.startswith(new_heads) for k in missing):
            raise NetError(
                f"--init: {init} does not fit the network (missing {missing[:3]}, unexpected {unexpected[:3]})"
            )
        if missing:
            logger.info("--init: %d tensors of the added heads start from scratch", len(missing))
    if state is not None:
        model.load_state_dict(state["state_dict"])
    frozen = freeze_encoder(model, tc.freeze_encoder_levels)
    model.to(device)
    ddp = wrap_ddp(model, device)
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=tc.lr, weight_decay=tc.weight_decay)
    n_views = len(train_ds)  # (an on-the-fly dataset's length is already this process's share)
    per_process = n_views if isinstance(train_ds, IterableDataset) else n_views // world
    if per_process < 1:
        raise NetError(f"{n_views} training views are too few for one step on {world} process(es)")
    bs = min(tc.batch_size, per_process)  # a short last batch is dropped: shrink it to fit the data
    if bs < tc.batch_size:  # (the settings keep the batch size asked for: --resume compares them)
        print(
            f"semtrack train: batch size {tc.batch_size} shrunk to {bs}: only {n_views} training views",
            file=sys.stderr,
        )
    loader, sampler = _loader(train_ds, tc, True, rank, world, batch_size=bs)
    steps_per_epoch = max(1, n_views // bs) if isinstance(train_ds, IterableDataset) else len(loader)
    if tc.max_steps_per_epoch:
        steps_per_epoch = min(steps_per_epoch, tc.max_steps_per_epoch)
    total = steps_per_epoch * tc.epochs
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: lr_factor(s, total, tc))
    gen = torch.Generator().manual_seed(tc.seed * 7919 + rank)
    if state is not None:
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        rng = state.get("rng") or {}
        if "photometric" in rng:
            gen.set_state(rng["photometric"])
    log_csv, log_jsonl, steps_csv = out / "log.csv", out / "log.jsonl", out / "steps.csv"
    meta = {
        "net": to_dict(net),
        "train": to_dict(tc),
        "dataset": desc,
        "world_size": world,
        "device": str(device),
        "parameters": model.num_parameters(),
        "train_views": len(train_ds),
        "val_views": len(val_ds),
        "command": command,
        "imagenet_weights": imagenet,
        "init": None if start is None else {"path": str(init), **{k: start.get(k) for k in ("epoch", "step")}},
        "torch": str(torch.__version__),
        "threads": torch.get_num_threads(),
    }
    if rank == 0:
        (out / "run.json").write_text(json.dumps(meta, indent=1) + "\n")
        logger.info(
            "training %s parameters on %s views (%s), %d steps/epoch",
            meta["parameters"],
            len(train_ds),
            device,
            steps_per_epoch,
        )
    t_start = time.perf_counter()
    elapsed0 = float(state.get("metrics", {}).get("train_seconds", 0.0)) if state is not None else 0.0
    history = []
    metrics: dict = dict(state.get("metrics", {})) if state is not None else {}
    for epoch in range(start_epoch, tc.epochs):
        if hasattr(train_ds, "set_epoch"):
            train_ds.set_epoch(epoch)
        if sampler is not None and hasattr(sampler, "set_epoch"):
            sampler.set_epoch(epoch)
        elif isinstance(sampler, torch.Generator):
            sampler.manual_seed(tc.seed * 1000 + epoch)
        ddp.train()
        for m in frozen:
            m.eval()  # frozen levels keep their batch-norm statistics
        bar = _bar(steps_per_epoch, f"epoch {epoch + 1}/{tc.epochs}", progress and rank == 0)
        sums: dict[str, float] = {}
        n, t_ep = 0, time.perf_counter()
        for i, batch in enumerate(loader):
            if i >= steps_per_epoch:
                break
            b = prepare(batch, device, tc, gen)
            parts = compute_losses(ddp(b["image"]), b, tc)
            if not torch.isfinite(parts["loss"].detach()):
                raise NetError(
                    f"loss is {float(parts['loss'].detach())} at step {step + 1} (epoch {epoch + 1}); training "
                    f"stopped, no model.ckpt written (lower --set train.lr=..., or check the data)"
                )
            opt.zero_grad(set_to_none=True)
            parts["loss"].backward()
            opt.step()
            sched.step()
            step += 1
            for k, v in parts.items():
                sums[k] = sums.get(k, 0.0) + float(v.detach())
            n += 1
            if bar is not None:
                bar.update(1)
                bar.set_postfix(loss=f"{sums['loss'] / n:.3f}", refresh=False)
            if rank == 0 and step % tc.log_every == 0:
                _append_csv(
                    steps_csv,
                    {
                        "epoch": epoch + 1,
                        "step": step,
                        "lr": sched.get_last_lr()[0],
                        **{k: round(float(v.detach()), 5) for k, v in parts.items()},
                        "seconds": round(elapsed0 + time.perf_counter() - t_start, 1),
                    },
                )
        if bar is not None:
            bar.close()
        train_means = {f"train_{k}": v / max(n, 1) for k, v in sums.items()}
        done = epoch + 1
        if (done % tc.val_every == 0 or done == tc.epochs) and rank == 0:
            val = evaluate(model, val_ds, device, tc, tc.max_val_views)
            elapsed = elapsed0 + time.perf_counter() - t_start
            row = {
                "epoch": done,
                "step": step,
                "lr": sched.get_last_lr()[0],
                "seconds": round(elapsed, 1),
                "epoch_seconds": round(time.perf_counter() - t_ep, 1),
                **train_means,
                **{k: v for k, v in val.items() if not isinstance(v, (dict, list))},
            }
            is_best = val["val_loss"] < best
            best = min(best, val["val_loss"])
            nested = {k: v for k, v in val.items() if isinstance(v, (dict, list))}
            metrics = {**row, **nested, "best_val_loss": best, "train_seconds": elapsed}
            _append_csv(log_csv, {k: (round(v, 5) if isinstance(v, float) else v) for k, v in row.items()})
            with open(log_jsonl, "a") as f:
                f.write(json.dumps({**row, **nested}) + "\n")
            history.append(row)
            print(
                f"epoch {done}/{tc.epochs}: loss {train_means.get('train_loss', float('nan')):.3f}, val depth "
                f"{val['depth_median_rel_error'] * 100:.1f}% median rel, rays {val['ray_accuracy']:.3f} "
                f"(window {val['window_recall']:.2f}, door {val['door_recall']:.2f}), room "
                f"{val.get('room_accuracy', float('nan')):.3f}, {elapsed / 60:.1f} min",
                flush=True,
            )
            rng = {"photometric": gen.get_state()}
            save_checkpoint(
                last,
                model,
                net,
                tc,
                epoch=done,
                step=step,
                dataset=desc,
                metrics=metrics,
                optimizer=opt,
                scheduler=sched,
                rng=rng,
            )
            if is_best:
                save_checkpoint(out / "best.ckpt", model, net, tc, epoch=done, step=step, dataset=desc, metrics=metrics)
        elif rank == 0:
            save_checkpoint(
                last,
                model,
                net,
                tc,
                epoch=done,
                step=step,
                dataset=desc,
                metrics={**metrics, "train_seconds": elapsed0 + time.perf_counter() - t_start},
                optimizer=opt,
                scheduler=sched,
                rng={"photometric": gen.get_state()},
            )
        if world > 1:
            torch.distributed.barrier()
    summary = {"out": str(out), "epochs": tc.epochs, "steps": step, "history": history}
    if step == 0:
        raise NetError("no training step was done; no model.ckpt written")
    if rank == 0:
        src = out / "best.ckpt" if (out / "best.ckpt").exists() else last
        bm, _, doc = load_model(src)
        cal = calibrate(bm, val_ds, tc)
        save_checkpoint(
            out / "model.ckpt",
            bm,
            net,
            tc,
            epoch=doc["epoch"],
            step=doc["step"],
            dataset=desc,
            metrics=doc.get("metrics", {}),
            calibration=cal,
        )
        summary.update(
            {
                "model": str(out / "model.ckpt"),
                "calibration": cal,
                "best_epoch": doc["epoch"],
                "train_seconds": round(elapsed0 + time.perf_counter() - t_start, 1),
            }
        )
        brief = {k: v for k, v in summary.items() if k != "history"}
        (out / "summary.json").write_text(json.dumps(brief, indent=1) + "\n")
    if world > 1:
        torch.distributed.barrier()
    return summary


def calibrate(model, val_ds, tc: TrainConf | None = None, max_views: int = 2000) -> dict:
    """Temperatures of the ray and room logits fitted on ``val_ds`` (NLL), and the NLL before
    and after."""
    res = evaluate(model, val_ds, torch.device("cpu"), tc, max_views, keep_logits=True)
    ray, room, ry, rmy = res["_logits"]
    t_ray, t_room = fit_temperature(ray, ry), fit_temperature(room, rmy)
    c = ray.shape[-1]
    nll = lambda lg, y, t: float(F.cross_entropy(lg.reshape(-1, lg.shape[-1]) / t, y.reshape(-1)))  # noqa: E731
    extra: dict[str, object] = {}
    for name, stacked in res["_spread"].items():  # depth, and the floor head's ratio
        b, d, t = stacked.double()
        scale = float((log_depth_error(d, t) / b).mean())  # the maximum-likelihood factor of a Laplace scale
        extra[f"{name}_spread_scale"] = scale
        extra[f"{name}_nll"] = [float(laplace_nll(b, d, t)), float(laplace_nll(b * scale, d, t))]
    return {
        **extra,
        "ray_temperature": t_ray,
        "room_temperature": t_room,
        "views": int(ry.shape[0]),
        "ray_nll": [nll(ray, ry, 1.0), nll(ray, ry, t_ray)],
        "room_nll": [nll(room, rmy, 1.0), nll(room, rmy, t_room)],
        "classes": c,
    }


def _bar(total: int, desc: str, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    tty = sys.stderr.isatty()
    return tqdm(total=total, desc=desc, leave=False, mininterval=0.5 if tty else 60.0, dynamic_ncols=tty)


def _append_csv(path: Path, row: dict) -> None:
    new = not path.exists()
    with open(path, "a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(row))
        if new:
            w.writeheader()
        w.writerow(row)
