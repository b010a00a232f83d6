"""semtrack's own checkpoints: one ``torch.save`` file of plain data (loadable with
``weights_only=True``) that carries everything needed to rebuild and trust the model.

Keys: ``format`` ("semtrack.nets.checkpoint"), ``version``, ``net`` (NetConf as a dict),
``train`` (TrainConf as a dict), ``camera`` (the camera model the network expects: input size,
field of view, intrinsics), ``dataset`` (root, manifest hash, views per split, or the on-the-fly
settings), ``epoch``, ``step``, ``metrics`` (the last validation), ``calibration``
(``ray_temperature``, ``room_temperature``), ``state_dict``, and, in training checkpoints,
``optimizer``, ``scheduler`` and ``rng`` (for ``--resume``); ``semtrack_version`` and
``torch_version``; for a model derived from another without training (``semtrack adapt``),
``origin``: a list of steps, each the base model (path, sha256), the data and the method.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import torch

from .config import NetConf, NetError, TrainConf

FORMAT = "semtrack.nets.checkpoint"
VERSION = 1


def camera_model(conf: NetConf) -> dict:
    f = (conf.input_width / 2) / math.tan(math.radians(conf.hfov_deg) / 2)
    return {
        "model": "pinhole",
        "width": conf.input_width,
        "height": conf.input_height,
        "hfov_deg": conf.hfov_deg,
        "fx": f,
        "fy": f,
        "cx": (conf.input_width - 1) / 2,
        "cy": (conf.input_height - 1) / 2,
        "rays": conf.num_rays,
    }


def save_checkpoint(
    path,
    model,
    net: NetConf,
    train: TrainConf | None = None,
    *,
    epoch: int = 0,
    step: int = 0,
    dataset: dict | None = None,
    metrics: dict | None = None,
    calibration: dict | None = None,
    optimizer=None,
    scheduler=None,
    rng: dict | None = None,
    half: bool = False,
    origin: list | None = None,
) -> Path:
    """Write a checkpoint atomically; ``half`` stores floating-point weights as float16."""
    from ..atomic import write_atomic
    from ..config import to_dict
    from ..provenance import semtrack_version

    sd = {k: v.detach().cpu() for k, v in _unwrap(model).state_dict().items()}
    if half:
        sd = {k: v.half() if v.is_floating_point() else v for k, v in sd.items()}
    doc = {
        "format": FORMAT,
        "version": VERSION,
        "net": to_dict(net),
        "train": to_dict(train or TrainConf()),
        "camera": camera_model(net),
        "dataset": dataset or {},
        "epoch": int(epoch),
        "step": int(step),
        "metrics": _plain(metrics or {}),
        "calibration": dict(calibration or {}),
        "state_dict": sd,
        "semtrack_version": semtrack_version(),
        "torch_version": str(torch.__version__),
    }
    if optimizer is not None:
        doc["optimizer"] = optimizer.state_dict()
    if scheduler is not None:
        doc["scheduler"] = scheduler.state_dict()
    if rng is not None:
        doc["rng"] = rng
    if origin:
        doc["origin"] = _plain({"steps": list(origin)})["steps"]
    buf = io.BytesIO()
    torch.save(doc, buf)
    write_atomic(Path(path), buf.getvalue())
    return Path(path)


def read_checkpoint(path) -> dict:
    """A checkpoint's contents (checked: format, version, keys)."""
    p = Path(path)
    if not p.exists():
        raise NetError(f"checkpoint {p}: no such file")
    try:
        doc = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise NetError(f"checkpoint {p}: cannot read it ({str(exc).splitlines()[0][:200]})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise NetError(
            f"checkpoint {p}: format {got!r}, expected {FORMAT!r} (for the paper's Lightning "
            "checkpoints use --model reference:DEPTH.ckpt,SEMANTIC.ckpt)"
        )
    if doc.get("version") != VERSION:
        raise NetError(f"checkpoint {p}: version {doc.get('version')!r}; this semtrack reads version {VERSION}")
    missing = [k for k in ("net", "train", "camera", "state_dict") if k not in doc]
    if missing:
        raise NetError(f"checkpoint {p}: missing keys {', '.join(missing)}")
    return doc


def load_model(path_or_doc, device: str = "cpu"):
    """(RayNet in eval mode, its NetConf, the checkpoint dict) from a semtrack checkpoint."""
    from ..config import coerce
    from .model import RayNet

    doc = read_checkpoint(path_or_doc) if not isinstance(path_or_doc, dict) else path_or_doc
    conf = coerce(NetConf, doc["net"], "net")
    model = RayNet(conf)
    own = model.state_dict()
    sd = doc["state_dict"]
    missing, unexpected = sorted(set(own) - set(sd)), sorted(set(sd) - set(own))
    if missing or unexpected:
        raise NetError(
            f"checkpoint: state dict does not match its net settings: missing keys "
            f"{_few(missing)}, unexpected keys {_few(unexpected)}"
        )
    model.load_state_dict({k: v.to(own[k].dtype) for k, v in sd.items()})
    return model.to(device).eval(), conf, doc


def _few(keys, n: int = 8) -> str:
    return "[" + ", ".join(keys[:n]) + (f", ... ({len(keys)} in all)" if len(keys) > n else "") + "]"


def _unwrap(model):
    return model.module if hasattr(model, "module") else model


def _plain(v):
    from ..config import to_dict

    return to_dict(v)
