"""The paper's published checkpoints: fixture weights rebuilt from the recipe of
../shared/reference-nets/make_fixture.py, saved in Lightning's checkpoint layout, loaded through
``semtrack predict --model reference:...`` and compared with the reference code's own outputs."""

from __future__ import annotations

import json
import zlib

import numpy as np
import pytest
import torch

from builders import SHARED

REF = SHARED / "reference-nets"
pytestmark = pytest.mark.skipif(
    not (REF / "state_dict_layout.json").exists(), reason="../shared/reference-nets is not here"
)


def recipe_tensor(key: str, shape: tuple, dtype: torch.dtype) -> torch.Tensor:
    """The fixture's rule (README of reference-nets): a generator seeded by crc32(key)."""
    g = torch.Generator().manual_seed(zlib.crc32(key.encode()))
    leaf = key.rsplit(".", 1)[-1]
    if leaf == "num_batches_tracked":
        return torch.zeros(shape, dtype=dtype)
    if leaf == "running_mean":
        return 0.1 * torch.randn(shape, generator=g)
    if leaf == "running_var":
        return 1.0 + 0.1 * torch.rand(shape, generator=g)
    if len(shape) <= 1:
        base = 1.0 if ("bn" in key or "ln" in key or ".1.weight" in key) and leaf == "weight" else 0.0
        return base + 0.1 * torch.randn(shape, generator=g)
    fan_in = int(np.prod(shape[1:]))
    if key.endswith(("ray_queries", "cls_token")):
        return torch.randn(shape, generator=g)
    gain = 1.0
    if key.endswith(("q_proj.weight", "k_proj.weight")):
        gain = 250.0
    elif key.endswith(("query_proj.weight", "key_proj.weight")):
        gain = 6.0
    return gain * torch.randn(shape, generator=g) / np.sqrt(fan_in)


def fixture_input() -> torch.Tensor:
    v = torch.linspace(0, 1, 360).view(1, 1, 360, 1)
    u = torch.linspace(0, 1, 640).view(1, 1, 1, 640)
    c = torch.arange(3, dtype=torch.float32).view(1, 3, 1, 1)
    n = torch.arange(2, dtype=torch.float32).view(2, 1, 1, 1)
    x = (
        0.5
        + 0.25 * torch.sin(2 * torch.pi * ((3 + 2 * n) * u**2 + 1.5 * v + 0.3 * c))
        + 0.25 * torch.sign(torch.sin(2 * torch.pi * (7 * u + 4 * v * u + n)))
    )
    return torch.round(x.clamp(0, 1) * 255) / 255


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    layout = json.loads((REF / "state_dict_layout.json").read_text())
    tmp = tmp_path_factory.mktemp("refnets")
    paths = {}
    for module, name in (("depth_net_pl", "depth.ckpt"), ("semantic_net_pl", "semantic.ckpt")):
        sd = {k: recipe_tensor(k, tuple(s), getattr(torch, t)).to(getattr(torch, t)) for k, s, t in layout[module]}
        # Lightning's checkpoint layout: the module's state dict under "state_dict", beside its metadata
        doc = {
            "epoch": 0,
            "global_step": 0,
            "pytorch-lightning_version": "2.4.0",
            "state_dict": sd,
            "loops": {},
            "callbacks": {},
            "optimizer_states": [],
            "lr_schedulers": [],
            "hparams_name": "kwargs",
            "hyper_parameters": {"lr": 1e-3},
        }
        torch.save(doc, tmp / name)
        paths[module] = tmp / name
    return paths["depth_net_pl"], paths["semantic_net_pl"]


def test_reference_outputs_through_the_api(checkpoints):
    from semtrack.nets.reference import load_reference

    ref = np.load(REF / "reference_outputs.npz")
    model, conf, _ = load_reference(*checkpoints)
    assert conf.reference_quirks and conf.num_ray_classes == 4 and conf.num_room_types == 16
    with torch.no_grad():
        out = model(fixture_input())
    for key in ("depth", "depth_prob", "ray_logits", "room_logits"):
        np.testing.assert_allclose(out[key].numpy(), ref[key], atol=1e-4, rtol=0, err_msg=key)
    assert ref["depth"].std() > 0.01  # the fixture's outputs vary over rays and images


def test_reference_outputs_through_predict_and_png(checkpoints, capsys):
    """``semtrack predict --model reference:D,S IMAGE --json`` on the fixture PNGs (640 x 360,
    read as uint8 / 255)."""
    from semtrack.cli import main

    ref = np.load(REF / "reference_outputs.npz")
    spec = f"reference:{checkpoints[0]},{checkpoints[1]}"
    images = [str(REF / f"fixture_input_{i}.png") for i in range(2)]
    assert main(["predict", "--model", spec, *images, "--json", "--raw"]) == 0
    doc = json.loads(capsys.readouterr().out)
    for i, item in enumerate(doc["images"]):
        np.testing.assert_allclose(np.array(item["raw"]["depth"]), ref["depth"][i], atol=1e-4, rtol=0)
        np.testing.assert_allclose(np.array(item["raw"]["ray_logits"]), ref["ray_logits"][i], atol=1e-4, rtol=0)
        np.testing.assert_allclose(np.array(item["raw"]["room_logits"]), ref["room_logits"][i], atol=1e-4, rtol=0)
        np.testing.assert_allclose(np.array(item["raw"]["depth_prob"]), ref["depth_prob"][i], atol=1e-4, rtol=0)
        assert [r["depth"] for r in item["rays"]] == pytest.approx(ref["depth"][i].tolist(), abs=1e-4)
        assert len(item["rays"]) == 40 and item["room_type"]


def test_correct_forms_differ_from_the_quirks(checkpoints):
    """The flag matters: the same weights without the quirks give other depths."""
    import dataclasses

    from semtrack.nets.model import RayNet
    from semtrack.nets.reference import load_reference

    model, conf, _ = load_reference(*checkpoints)
    clean = RayNet(dataclasses.replace(conf, reference_quirks=False)).eval()
    clean.load_state_dict(model.state_dict())
    x = fixture_input()[:1, :, ::2, ::2].contiguous()  # a smaller image keeps this quick
    with torch.no_grad():
        a, b = model(x)["depth"], clean(x)["depth"]
    assert float((a - b).abs().max()) > 1e-3


def test_reference_errors_name_what_is_wrong(checkpoints, tmp_path):
    from semtrack.nets.config import NetError
    from semtrack.nets.reference import load_reference

    doc = torch.load(checkpoints[1], weights_only=True)
    sd = dict(doc["state_dict"])
    sd.pop("model.ray_branch.mlp.3.bias")
    sd.pop("model.semantic_feature.cls_token")
    torch.save({**doc, "state_dict": sd}, tmp_path / "broken.ckpt")
    with pytest.raises(NetError, match=r"missing keys \[.*model.ray_branch.mlp.3.bias"):
        load_reference(checkpoints[0], tmp_path / "broken.ckpt")
    with pytest.raises(NetError, match="not a depth_net_pl checkpoint"):
        load_reference(checkpoints[1], checkpoints[1])
    with pytest.raises(NetError, match="no such file"):
        load_reference(tmp_path / "nope.ckpt", checkpoints[1])
