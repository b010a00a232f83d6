"""The spread head (per-ray Laplace scale), the boundary heads (depth in units of camera height),
their calibration and fusion, and training from pretrained encoders (freezing, adding heads)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from semtrack.nets.checkpoint import save_checkpoint
from semtrack.nets.config import NetConf, NetError, TrainConf
from semtrack.nets.metrics import RayMetrics
from semtrack.nets.model import RayNet, calibrated_depth, fuse_log_depth
from semtrack.nets.train import compute_losses, freeze_encoder, laplace_nll

TINY = dict(input_width=64, input_height=36, small_width=0.5, feat_channels=32, depth_bins=16, pos_channels=8)


def _batch(n: int = 2, rays: int = 40) -> dict:
    g = torch.Generator().manual_seed(0)
    return {
        "image": torch.rand(n, 3, 36, 64, generator=g),
        "depth": 0.5 + 5 * torch.rand(n, rays, generator=g),
        "classes": torch.randint(0, 3, (n, rays), generator=g),
        "room": torch.randint(0, 13, (n,), generator=g),
        "heights": torch.tensor([[1.5, 2.6]] * n),
    }


def test_spread_and_boundary_heads_give_positive_per_ray_outputs():
    net = RayNet(NetConf(**TINY, depth_spread=True, boundary_head=True)).eval()
    out = net(_batch()["image"])
    for key in ("depth_b", "floor_ratio", "ceil_ratio", "floor_b", "ceil_b"):
        assert out[key].shape == (2, 40) and bool((out[key] > 0).all()), key
    assert "depth_b" not in RayNet(NetConf(**TINY)).eval()(_batch()["image"])


def test_the_spread_loss_never_moves_the_depth():
    net = RayNet(NetConf(**TINY, depth_spread=True))
    b = _batch()
    parts = compute_losses(net(b["image"]), b, TrainConf())
    parts["spread_nll"].backward()
    assert net.depth_head.spread[0].weight.grad is not None
    for p in net.depth_head.q_proj.parameters():  # the depth's own parameters get no gradient
        assert p.grad is None or float(p.grad.abs().max()) == 0.0


def test_boundary_labels_are_depth_over_height():
    b = _batch()
    h, ceiling = b["heights"][:, :1], b["heights"][:, 1:]
    out = {
        "depth": b["depth"],
        "ray_logits": torch.zeros(2, 40, 3),
        "room_logits": torch.zeros(2, 13),
        "floor_ratio": b["depth"] / h,
        "ceil_ratio": b["depth"] / (ceiling - h),
    }
    parts = compute_losses(out, b, TrainConf())
    assert float(parts["floor_l1"]) < 1e-6 and float(parts["ceil_l1"]) < 1e-6
    out["floor_ratio"] = b["depth"]  # as if h were 1 m: log(1.5) off
    assert float(compute_losses(out, b, TrainConf())["floor_l1"]) == pytest.approx(np.log(1.5), rel=1e-5)


def test_interval_coverage_of_laplace_errors_is_nominal():
    rng = np.random.default_rng(0)
    true = rng.uniform(0.5, 8, 20000)
    b = rng.uniform(0.05, 0.3, true.size)
    pred = true * np.exp(rng.laplace(0, b))
    m = RayMetrics(1, 1)
    m.add(pred, true, np.zeros(true.size), np.zeros(true.size), spread=b)
    s = m.summary()
    assert s["depth_coverage_50"] == pytest.approx(0.5, abs=0.015)
    assert s["depth_coverage_90"] == pytest.approx(0.9, abs=0.01)
    m2 = RayMetrics(1, 1)  # overconfident by 2x: the intervals hold far fewer
    m2.add(pred, true, np.zeros(true.size), np.zeros(true.size), spread=b / 2)
    assert m2.summary()["depth_coverage_90"] < 0.72
    # the NLL is lowest at the true scale
    t, d, bt = (torch.from_numpy(a) for a in (true, pred, b))
    nll = [float(laplace_nll(bt * f, d, t)) for f in (0.5, 1.0, 2.0)]
    assert nll[1] < nll[0] and nll[1] < nll[2]


def test_fusion_weights_by_spread_and_calibration_scales_it():
    a, b = torch.tensor([[2.0]]), torch.tensor([[8.0]])
    d, s = fuse_log_depth([(a, torch.tensor([[0.1]])), (b, torch.tensor([[0.1]]))])
    assert float(d) == pytest.approx(4.0) and float(s) == pytest.approx(0.1 / np.sqrt(2))
    d, _ = fuse_log_depth([(a, torch.tensor([[0.01]])), (b, torch.tensor([[1.0]]))])
    assert abs(float(d) - 2.0) < 0.01
    out = {
        "depth": torch.full((1, 4), 3.0),
        "depth_b": torch.full((1, 4), 0.2),
        "floor_ratio": torch.full((1, 4), 1.0),
        "floor_b": torch.full((1, 4), 0.2),
    }
    cal = calibrated_depth(out, {"depth_spread_scale": 0.5, "floor_spread_scale": 2.0}, torch.tensor(1.2))
    assert torch.allclose(cal["depth_learned"], out["depth"])
    # learned 3 m (b 0.1) and 1.2 m (b 0.4): weights 100 and 6.25
    want = np.exp((100 * np.log(3.0) + 6.25 * np.log(1.2)) / 106.25)
    assert torch.allclose(cal["depth"], torch.full((1, 4), want, dtype=torch.float32))


@pytest.mark.parametrize("name", ["efficientnet_lite0", "mobilenet_v2"])
def test_frozen_encoder_levels_keep_their_weights_and_statistics(name):
    net = RayNet(NetConf(backbone=name, input_width=64, input_height=36, depth_bins=16))
    frozen = freeze_encoder(net, 1)
    enc = net.trunk.backbone.encoder
    assert enc.stem in frozen and enc.blocks[enc.taps[0]] in frozen and enc.blocks[enc.taps[0] + 1] not in frozen
    before = {k: v.clone() for k, v in enc.stem.state_dict().items()}
    later = enc.blocks[-1].project.bn.running_mean.clone()
    net.train()
    for m in frozen:
        m.eval()
    opt = torch.optim.Adam([p for p in net.parameters() if p.requires_grad], lr=1e-2)
    b = _batch()
    compute_losses(net(b["image"]), b, TrainConf())["loss"].backward()
    opt.step()
    assert all(torch.equal(before[k], v) for k, v in enc.stem.state_dict().items())
    assert not torch.equal(later, enc.blocks[-1].project.bn.running_mean)  # the rest trains
    with pytest.raises(NetError, match="not a pretrained encoder"):
        freeze_encoder(RayNet(NetConf(**TINY)), 1)


def test_init_may_add_heads_but_nothing_else(tmp_path):
    from semtrack.nets.train import train

    conf = NetConf(**TINY)
    save_checkpoint(tmp_path / "base.ckpt", RayNet(conf), conf, TrainConf())
    data = tmp_path / "data"
    _tiny_dataset(data)
    tc = {"epochs": 1, "batch_size": 4, "workers": 0, "max_val_views": 4, "warmup_steps": 1}
    grown = NetConf(**TINY, depth_spread=True, boundary_head=True)
    s = train(str(data), tmp_path / "run", grown, tc, init=str(tmp_path / "base.ckpt"), progress=False)
    assert "floor_spread_scale" in s["calibration"] and "depth_spread_scale" in s["calibration"]
    with pytest.raises(NetError, match="other net settings"):
        train(
            str(data), tmp_path / "run2", NetConf(**{**TINY, "feat_channels": 16}), tc, init=str(tmp_path / "base.ckpt")
        )


def _tiny_dataset(root) -> None:
    from semtrack.render.dataset import make_dataset

    make_dataset(root, homes=6, views=4, seed=0, size=(64, 36), progress=False)
