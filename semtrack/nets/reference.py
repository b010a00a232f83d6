"""The paper's published networks: PyTorch Lightning checkpoints of the reference
implementation's ``depth_net_pl`` and ``semantic_net_pl`` (SemRayLoc), loaded without Lightning.

    model, conf, info = load_reference("depth.ckpt", "semantic.ckpt")
    out = model(images)   # (N, 3, 360, 640) RGB in [0, 1]

A Lightning checkpoint stores the module's ``state_dict()`` under ``"state_dict"`` with the
module's own key prefixes (``encoder.depth_feature.*``, ``model.semantic_feature.*``,
``model.ray_branch.*``, ``model.room_branch.*``). ``reference_key_map`` renames them into a
``RayNet`` with two trunks (ResNet-50, dilated layer4, ConvBnReLU 2048 -> 128), the depth head
and the semantic head, with ``reference_quirks`` on: the depth attention divides by D^2 and its
2-d positional encodings are paired with the wrong cells, as the reference computes (the
checkpoints were trained that way). The reference's depth net normalises with fixed ImageNet
constants; its semantic net with the ``mean``/``std`` buffers its checkpoint holds.

Outputs: ``ray_logits`` over the reference's 4 classes (wall, window, door, unknown) and
``room_logits`` over Structured3D's 16 room types, in ``S3D_ROOM_ORDER`` (the order of
Structured3D's documentation; the reference's list is not part of its checkpoints, so this
order is an assumption: a checkpoint trained with another order needs ``room_order``).
"""

from __future__ import annotations

import pickle
import re
from pathlib import Path

import torch

from ..semantics import S3D_ROOM_MAP
from .config import NetConf, NetError

#: Structured3D's 16 room types, the reference room head's assumed output order.
S3D_ROOM_ORDER: tuple[str, ...] = tuple(S3D_ROOM_MAP)

#: (reference prefix, RayNet prefix), first match wins.
_DEPTH_MAP = (
    ("encoder.depth_feature.resnet.0.", "depth_trunk.backbone."),
    ("encoder.depth_feature.conv.convbn.convbn.0.", "depth_trunk.neck.conv."),
    ("encoder.depth_feature.conv.convbn.convbn.1.", "depth_trunk.neck.bn."),
    ("encoder.depth_feature.", "depth_head."),
)
_SEM_MAP = (
    ("model.semantic_feature.resnet.0.", "sem_trunk.backbone."),
    ("model.semantic_feature.conv.convbn.convbn.0.", "sem_trunk.neck.conv."),
    ("model.semantic_feature.conv.convbn.convbn.1.", "sem_trunk.neck.bn."),
    ("model.semantic_feature.mean", "sem_trunk.mean"),
    ("model.semantic_feature.std", "sem_trunk.std"),
    ("model.semantic_feature.", "sem_head."),
    ("model.ray_branch.", "sem_head.ray_branch."),
    ("model.room_branch.", "sem_head.room_branch."),
)
#: RayNet keys the reference's depth checkpoint does not hold (fixed ImageNet constants there).
_IMPLIED = {"depth_trunk.mean", "depth_trunk.std"}


def reference_conf(num_ray_classes: int = 4, num_room_types: int = 16) -> NetConf:
    """The reference networks' settings (its checkpoints store none of them)."""
    return NetConf(
        backbone="resnet50",
        input_width=640,
        input_height=360,
        shared_trunk=False,
        neck_kernel=3,
        num_ray_classes=num_ray_classes,
        num_room_types=num_room_types,
        column_queries=False,
        reference_quirks=True,
        norm="batch",
    )


def reference_key_map(key: str, which: str) -> str | None:
    """The RayNet key of a reference checkpoint key (``which``: "depth" or "semantic"), or None."""
    for old, new in _DEPTH_MAP if which == "depth" else _SEM_MAP:
        if key.startswith(old):
            return new + key[len(old) :]
    return None


class _Stub:
    """Stands for any class a checkpoint names that semtrack does not import (Lightning's
    AttributeDict, callbacks' states, ...): its pickled state is kept, nothing runs."""

    def __init__(self, *args, **kwargs):
        self.__dict__["_args"] = args

    def __setstate__(self, state):
        self.__dict__["_state"] = state

    def __setitem__(self, key, value):
        self.__dict__.setdefault("_items", {})[key] = value

    def append(self, value):
        self.__dict__.setdefault("_list", []).append(value)

    def extend(self, values):
        self.__dict__.setdefault("_list", []).extend(values)


class _Unpickler(pickle.Unpickler):
    SAFE = ("torch", "collections", "numpy", "builtins", "_codecs", "copyreg")

    def find_class(self, module, name):
        if module.split(".")[0] in self.SAFE:
            return super().find_class(module, name)
        return _Stub


class _PickleModule:
    __name__ = "semtrack_lightning_pickle"
    Unpickler = _Unpickler
    load = staticmethod(pickle.load)


def read_lightning_checkpoint(path) -> dict:
    """The dict of a Lightning checkpoint, without Lightning: ``weights_only`` loading first,
    then an unpickler that stands in stubs for classes outside torch/numpy/builtins."""
    p = Path(path)
    if not p.exists():
        raise NetError(f"reference checkpoint {p}: no such file")
    try:
        doc = torch.load(p, map_location="cpu", weights_only=True)
    except Exception:
        try:
            doc = torch.load(p, map_location="cpu", weights_only=False, pickle_module=_PickleModule)
        except Exception as exc:
            raise NetError(f"reference checkpoint {p}: cannot read it ({str(exc).splitlines()[0][:200]})") from None
    if not isinstance(doc, dict) or "state_dict" not in doc:
        keys = sorted(doc)[:8] if isinstance(doc, dict) else type(doc).__name__
        raise NetError(f"reference checkpoint {p}: no 'state_dict' (not a Lightning checkpoint; has {keys})")
    return doc


def _num_outputs(sd: dict, key: str, path) -> int:
    if key not in sd:
        raise NetError(f"reference checkpoint {path}: missing key {key}")
    return int(sd[key].shape[0])


def load_reference(depth_ckpt, semantic_ckpt, device: str = "cpu"):
    """(RayNet in eval mode, its NetConf, info) from the two reference checkpoints.

    :raises NetError: a file is missing or not a Lightning checkpoint of the right module;
        keys are missing or unexpected (listed), or shapes differ.
    """
    from .model import RayNet

    dsd = read_lightning_checkpoint(depth_ckpt)["state_dict"]
    ssd = read_lightning_checkpoint(semantic_ckpt)["state_dict"]
    if not any(k.startswith("encoder.depth_feature.") for k in dsd):
        raise NetError(f"{depth_ckpt}: not a depth_net_pl checkpoint (no encoder.depth_feature.* keys)")
    if not any(k.startswith("model.semantic_feature.") for k in ssd):
        raise NetError(f"{semantic_ckpt}: not a semantic_net_pl checkpoint (no model.semantic_feature.* keys)")
    conf = reference_conf(
        _num_outputs(ssd, "model.ray_branch.mlp.6.weight", semantic_ckpt),
        _num_outputs(ssd, "model.room_branch.mlp.6.weight", semantic_ckpt),
    )
    model = RayNet(conf)
    own = model.state_dict()
    new, unexpected = {}, []
    for which, sd, path in (("depth", dsd, depth_ckpt), ("semantic", ssd, semantic_ckpt)):
        for k, v in sd.items():
            m = reference_key_map(k, which)
            if m is None or m not in own:
                unexpected.append(f"{Path(path).name}:{k}")
                continue
            if tuple(v.shape) != tuple(own[m].shape):
                raise NetError(f"{path}: {k} has shape {tuple(v.shape)}, expected {tuple(own[m].shape)}")
            new[m] = v.to(own[m].dtype)
    missing = sorted(set(own) - set(new) - _IMPLIED)
    if missing or unexpected:
        miss = [_reference_name(m) for m in missing]
        raise NetError(f"reference checkpoints: missing keys {_few(miss)}; unexpected keys {_few(unexpected)}")
    for k in _IMPLIED:
        new[k] = own[k]
    model.load_state_dict(new)
    info = {
        "depth": str(depth_ckpt),
        "semantic": str(semantic_ckpt),
        "room_order": list(S3D_ROOM_ORDER) if conf.num_room_types == len(S3D_ROOM_ORDER) else None,
    }
    return model.to(device).eval(), conf, info


def _reference_name(key: str) -> str:
    """The reference key a RayNet key comes from (for messages)."""
    for old, new in sorted(_DEPTH_MAP + _SEM_MAP, key=lambda p: -len(p[1])):
        if key.startswith(new):
            return old + key[len(new) :]
    return key


def _few(keys, n: int = 8) -> str:
    keys = list(keys)
    return "[" + ", ".join(keys[:n]) + (f", ... ({len(keys)} in all)" if len(keys) > n else "") + "]"


def parse_reference_spec(spec: str) -> tuple[str, str]:
    """``reference:DEPTH.ckpt,SEMANTIC.ckpt`` -> (DEPTH.ckpt, SEMANTIC.ckpt)."""
    m = re.fullmatch(r"reference:([^,]+),([^,]+)", spec.strip())
    if not m:
        raise NetError(f"--model {spec!r}: expected reference:DEPTH.ckpt,SEMANTIC.ckpt")
    return m.group(1), m.group(2)
