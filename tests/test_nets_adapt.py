"""``semtrack adapt``: batch-norm re-estimation and entropy minimisation on unlabelled images."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from semtrack.nets.adapt import adapt, load_images, reestimate_batch_norm
from semtrack.nets.checkpoint import load_model, read_checkpoint, save_checkpoint
from semtrack.nets.config import NetConf, NetError, TrainConf
from semtrack.nets.model import RayNet

TINY = NetConf(input_width=64, input_height=36, small_width=0.5, feat_channels=32, depth_bins=16, pos_channels=8)


def _images(n: int = 12, seed: int = 0, bright: float = 1.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(rng.integers(0, 200, (n, 36, 64, 3)) * bright, 0, 255).astype(np.uint8)


def _model(seed: int = 0) -> RayNet:
    torch.manual_seed(seed)
    return RayNet(TINY).eval()


def test_reestimation_changes_only_batch_norm_statistics_and_gives_the_data_statistics():
    model = _model()
    images = _images(12, bright=1.3)
    new, report = adapt(model, images)
    old_sd, new_sd = model.state_dict(), new.state_dict()
    changed = {k for k in old_sd if not torch.equal(old_sd[k], new_sd[k])}
    assert changed and all(k.endswith(("running_mean", "running_var", "num_batches_tracked")) for k in changed)
    # the stem's statistics are its convolution's output statistics over the images (batches of 12)
    x = torch.from_numpy(images).permute(0, 3, 1, 2).float().div(255)
    tr = new.trunk
    with torch.no_grad():
        conv = tr.backbone.stem.conv((x - tr.mean) / tr.std)
    bn = tr.backbone.stem.bn
    assert torch.allclose(bn.running_mean, conv.mean((0, 2, 3)), atol=1e-5)
    assert torch.allclose(bn.running_var, conv.var((0, 2, 3), unbiased=True), rtol=1e-4, atol=1e-6)
    assert bn.momentum == 0.1  # restored
    assert report["before"]["rays"] == report["after"]["rays"] == 12 * 40
    assert set(report["after"]["depth_histogram"]) == set(report["before"]["depth_histogram"])


def test_entropy_minimisation_moves_only_batch_norm_parameters_and_lowers_entropy():
    model = _model(1)
    images = _images(8, seed=2)
    new, report = adapt(model, images, entropy_steps=6, lr=1e-2)
    old_sd, new_sd = model.state_dict(), new.state_dict()
    changed = {k.rsplit(".", 1)[-1] for k in old_sd if not torch.equal(old_sd[k], new_sd[k])}
    assert changed <= {"weight", "bias", "running_mean", "running_var", "num_batches_tracked"}
    bn_names = {n for n, m in new.named_modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)}
    moved = {k.rsplit(".", 1)[0] for k in old_sd if not torch.equal(old_sd[k], new_sd[k]) and k.endswith("weight")}
    assert moved and moved <= bn_names
    assert report["entropy"][1] < report["entropy"][0]
    assert all(not p.requires_grad for p in new.parameters())


def test_adapt_refuses_too_little_data(tmp_path):
    with pytest.raises(NetError, match="at least 2 images"):
        adapt(_model(), _images(1))
    with pytest.raises(NetError, match="no images in it"):
        load_images(tmp_path, TINY)
    with pytest.raises(NetError, match="no such folder or recording"):
        load_images(tmp_path / "missing", TINY)
    group = RayNet(NetConf(**{**TINY.__dict__, "norm": "group"}))
    with pytest.raises(NetError, match="no batch-norm"):
        reestimate_batch_norm(group, _images(4))


@pytest.mark.slow
def test_cli_adapt_round_trip_records_its_origin(tmp_path, capsys):
    import cv2

    from semtrack.cli import main
    from semtrack.nets.predictor import NetworkPredictor

    base = tmp_path / "base.ckpt"
    save_checkpoint(base, _model(), TINY, TrainConf(), calibration={"ray_temperature": 1.5})
    photos = tmp_path / "photos"
    photos.mkdir()
    for i, img in enumerate(_images(6, seed=3)):
        big = cv2.resize(img, (128, 96))  # 4:3 photos: cropped to the network's view
        cv2.imwrite(str(photos / f"p{i}.png"), big[..., ::-1])
    out = tmp_path / "adapted.ckpt"
    assert (
        main(
            ["adapt", "--model", str(base), "--images", str(photos), "-o", str(out), "--json", str(tmp_path / "r.json")]
        )
        == 0
    )
    doc = read_checkpoint(out)
    assert doc["calibration"]["ray_temperature"] == 1.5
    (step,) = doc["origin"]
    assert step["base_model"]["path"] == str(base.resolve()) and len(step["base_model"]["sha256"]) == 64
    assert step["data"]["images"] == 6 and step["data"]["kind"] == "photos"
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["before"]["rays"] == 240 and report["batch_norm_layers"] > 0
    pred = NetworkPredictor.load(out)  # loads as any checkpoint
    assert pred.predict_image(_images(1)[0]).depth.shape == (40,)
    again = tmp_path / "again.ckpt"
    assert main(["adapt", "--model", str(out), "--images", str(photos), "-o", str(again)]) == 0
    assert [s["base_model"]["path"] for s in read_checkpoint(again)["origin"]] == [
        str(base.resolve()),
        str(out.resolve()),
    ]
    m1, _, _ = load_model(out)
    assert not torch.equal(m1.trunk.backbone.stem.bn.running_mean, _model().trunk.backbone.stem.bn.running_mean)


def test_adapt_reads_a_dataset_folders_split(tmp_path):
    from semtrack.render.dataset import make_dataset, split_of

    n = next(k for k in range(50) if split_of(str(k)) == "val") + 1
    make_dataset(tmp_path / "ds", homes=n, views=3, seed=0, size=(64, 36))
    images, data = load_images(tmp_path / "ds", TINY, split="val")
    assert images.shape[1:] == (36, 64, 3) and len(images) == 3 * sum(split_of(str(k)) == "val" for k in range(n))
    assert data["kind"] == "dataset (val split)"
    assert len(load_images(tmp_path / "ds", TINY, limit=2, split="val")[0]) == 2
    if not any(split_of(str(k)) == "test" for k in range(n)):
        with pytest.raises(NetError, match="no views in its test split"):
            load_images(tmp_path / "ds", TINY, split="test")


def test_cli_adapt_ranges_come_from_the_shared_option_checks(tmp_path, capsys):
    from builders import run_cli

    for flag, value, message in (("--entropy-steps", "-1", "non-negative integer"), ("--lr", "0", "learning rate")):
        rc, _, err = run_cli(["adapt", "--images", tmp_path, "-o", tmp_path / "m.ckpt", flag, value], capsys)
        assert rc == 2 and message in err and not (tmp_path / "m.ckpt").exists()
