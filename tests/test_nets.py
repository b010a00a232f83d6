"""The ray networks: ResNet-50's torchvision layout, the model's shapes and forms, data and
augmentation conventions, checkpoints, calibration, a tiny training run, the predictor."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from semtrack.nets.config import NetConf, NetError, TrainConf
from semtrack.nets.model import RayNet, depth_bins


def tiny_conf(**kw) -> NetConf:
    return NetConf(
        **{
            "input_width": 64,
            "input_height": 36,
            "small_width": 0.5,
            "feat_channels": 32,
            "depth_bins": 32,
            "sem_dim": 16,
            **kw,
        }
    )


# ---------------------------------------------------------------------------- architecture
def test_resnet50_has_torchvision_names_and_dilation():
    from semtrack.nets.resnet import load_torchvision_weights, resnet50

    full = resnet50()
    sd = full.state_dict()
    assert len(sd) == 320 and sum(p.numel() for p in full.parameters()) == 25_557_032  # torchvision's counts
    for key in (
        "conv1.weight",
        "bn1.running_var",
        "layer1.0.downsample.0.weight",
        "layer3.5.conv3.weight",
        "layer4.2.bn3.num_batches_tracked",
        "fc.bias",
    ):
        assert key in sd
    assert tuple(sd["layer2.0.conv2.weight"].shape) == (128, 128, 3, 3)  # v1.5: the stride on the 3x3
    assert full.layer2[0].conv2.stride == (2, 2) and full.layer2[0].conv1.stride == (1, 1)
    feat = resnet50((False, False, True), features_only=True)
    load_torchvision_weights(feat, sd)  # a torchvision-format dict loads (fc dropped)
    assert feat.layer4[1].conv2.dilation == (2, 2) and feat.output_stride == 16
    with torch.no_grad():
        assert feat.eval()(torch.zeros(1, 3, 64, 96)).shape == (1, 2048, 4, 6)
    with pytest.raises(NetError, match="missing keys"):
        load_torchvision_weights(feat, {k: v for k, v in sd.items() if k != "conv1.weight"})


def test_raynet_outputs_and_bins():
    conf = tiny_conf()
    model = RayNet(conf).eval()
    with torch.no_grad():
        out = model(torch.rand(2, 3, 36, 64))
    assert out["depth"].shape == (2, 40) and out["depth_prob"].shape == (2, 40, 32)
    assert out["ray_logits"].shape == (2, 40, 3) and out["room_logits"].shape == (2, 13)
    assert torch.allclose(out["depth_prob"].sum(-1), torch.ones(2, 40), atol=1e-5)
    b = depth_bins(NetConf())
    assert len(b) == 128 and abs(float(b[0]) - 0.1) < 1e-5 and abs(float(b[-1]) - 15.0) < 1e-3
    assert float(b[1] - b[0]) < float(b[-1] - b[-2])  # inverse-like spacing
    assert float(out["depth"].min()) >= float(depth_bins(conf)[0]) - 1e-5


def test_attention_scaling_and_pairing_follow_the_flag():
    """Correct forms by default; the reference's D^2 scaling and misaligned encodings only with
    reference_quirks."""
    from semtrack.nets.layers import attention

    q, k, v = torch.randn(1, 4, 16), torch.randn(1, 6, 16), torch.randn(1, 6, 16)
    _, w = attention(q, k, v)
    assert torch.allclose(w, torch.softmax(q @ k.transpose(1, 2) / 4.0, -1), atol=1e-6)
    _, wq = attention(q, k, v, quirk=True)
    assert torch.allclose(wq, torch.softmax(q @ k.transpose(1, 2) / 256.0, -1), atol=1e-6)
    torch.manual_seed(0)
    a = RayNet(tiny_conf()).eval()
    b = RayNet(tiny_conf(reference_quirks=True)).eval()
    b.load_state_dict(a.state_dict())
    x = torch.rand(1, 3, 36, 64)
    with torch.no_grad():
        assert not torch.allclose(a(x)["depth"], b(x)["depth"])
    # the correct 2-d encoding of cell (row r, col c) is the MLP of (x_c, y_r)
    head = a.depth_head
    feat = torch.zeros(1, 32, 3, 40)
    cells = {}

    def grab(mod, inp, out):
        cells["k"] = inp[0]

    h = head.k_proj.register_forward_hook(grab)
    with torch.no_grad():
        head(feat)
    h.remove()
    pos = cells["k"][0, :, 32:]  # (3 * 40, 32) encodings in row-major cell order
    xs, ys = torch.linspace(0, 1, 40) - 0.5, torch.linspace(0, 1, 3) - 0.5
    with torch.no_grad():
        want = head.pos_mlp_2d(torch.tensor([[float(xs[7]), float(ys[2])]]))[0]
    assert torch.allclose(pos[2 * 40 + 7], want, atol=1e-6)


def test_conf_errors_name_the_key():
    from semtrack.config import coerce
    from semtrack.errors import ConfigError

    with pytest.raises(ConfigError, match="net.backbone"):
        coerce(NetConf, {"backbone": "vgg"}, "net")
    with pytest.raises(ConfigError, match="train.flip"):
        coerce(TrainConf, {"flip": 2.0}, "train")
    with pytest.raises(ConfigError, match="unknown key"):
        coerce(TrainConf, {"epoch": 2}, "train")


# ---------------------------------------------------------------------------- data
def test_flip_reverses_rays_and_tilt_is_a_rotation():
    from semtrack.nets.data import augment_geometry, tilt_homography

    assert np.allclose(tilt_homography(160, 90, 80, 0, 0), np.eye(3))
    img = np.zeros((36, 64, 3), np.uint8)
    img[:, :4] = 255
    depth, cls = np.arange(40, dtype=np.float32), np.r_[1, np.zeros(39, np.int64)]
    tc = TrainConf(flip=1.0, virtual_tilt=0.0)
    i2, d2, c2 = augment_geometry(img, depth, cls, np.random.default_rng(0), tc, 80.0)
    assert i2[:, -4:].min() == 255 and i2[:, :4].max() == 0 and d2[0] == 39 and c2[-1] == 1
    # a pure pitch moves the image centre vertically by f tan(pitch)
    H = tilt_homography(160, 90, 80, 5.0, 0.0)
    p = H @ np.array([79.5, 44.5, 1.0])
    f = 80 / np.tan(np.radians(40))
    assert abs(abs(p[1] / p[2] - 44.5) - f * np.tan(np.radians(5))) < 1e-6 and abs(p[0] / p[2] - 79.5) < 1e-9


def test_photometric_is_seeded_and_bounded():
    from semtrack.nets.data import photometric

    x = torch.rand(4, 3, 8, 8)
    a = photometric(x, 1.0, torch.Generator().manual_seed(3))
    b = photometric(x, 1.0, torch.Generator().manual_seed(3))
    assert torch.equal(a, b) and float(a.min()) >= 0 and float(a.max()) <= 1 and not torch.equal(a, x)
    assert torch.equal(photometric(x, 0.0, torch.Generator()), x)


def test_temperature_fit_recovers_a_known_temperature():
    from semtrack.nets.train import fit_temperature

    g = torch.Generator().manual_seed(0)
    true = torch.randn(4000, 3, generator=g) * 3
    labels = torch.multinomial(torch.softmax(true, -1), 1, generator=g)[:, 0]
    assert abs(fit_temperature(true * 2.5, labels) - 2.5) < 0.25


# ---------------------------------------------------------------------------- training
@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory):
    """A dataset of 64 x 36 renders with homes in train and val."""
    from semtrack.render.dataset import HOME_STRIDE, make_dataset, split_of

    def splits(s):
        return [split_of(str(s * HOME_STRIDE + k)) for k in range(3)]

    seed = next(s for s in range(1000) if splits(s).count("train") == 2 and "val" in splits(s))
    root = tmp_path_factory.mktemp("tinydata")
    make_dataset(root, homes=3, views=12, seed=seed, size=(64, 36))
    return root


@pytest.mark.slow
def test_tiny_training_run_lowers_the_loss(tiny_data, tmp_path):
    import csv

    from semtrack.nets.train import train

    tc = TrainConf(
        epochs=8,
        batch_size=4,
        lr=3e-3,
        warmup_steps=0,
        lr_schedule="constant",
        flip=0.0,
        virtual_tilt=0.0,
        photometric=0.0,
        workers=0,
        log_every=1,
        seed=1,
        val_every=4,
        threads=1,
    )
    summary = train(str(tiny_data), tmp_path / "run", tiny_conf(), tc, progress=False)
    rows = list(csv.DictReader(open(tmp_path / "run" / "steps.csv")))
    losses = [float(r["loss"]) for r in rows]
    assert len(losses) == 48
    assert np.mean(losses[-4:]) < 0.8 * np.mean(losses[:4])
    log = [json.loads(line) for line in open(tmp_path / "run" / "log.jsonl")]
    assert len(log) == 2 and {"depth_median_rel_error", "ray_accuracy", "room_accuracy", "confusion"} <= set(log[0])
    assert (tmp_path / "run" / "model.ckpt").exists() and summary["calibration"]["ray_temperature"] > 0


def test_checkpoints_round_trip_with_hyperparameters(tiny_data, tmp_path):
    from semtrack.nets.checkpoint import load_model, read_checkpoint, save_checkpoint
    from semtrack.nets.data import manifest_hash
    from semtrack.nets.train import train

    tc = TrainConf(epochs=1, batch_size=8, workers=0, seed=2, max_steps_per_epoch=2, warmup_steps=0, threads=1)
    net = tiny_conf(norm="group", neck_kernel=3)
    train(str(tiny_data), tmp_path / "run", net, tc, progress=False)
    doc = read_checkpoint(tmp_path / "run" / "last.ckpt")
    assert doc["net"] == dataclasses.asdict(net) and doc["train"]["seed"] == 2
    assert doc["dataset"]["manifest_hash"] == manifest_hash(tiny_data)
    assert doc["camera"]["width"] == 64 and doc["camera"]["hfov_deg"] == 80.0 and "optimizer" in doc
    model, conf, _ = load_model(tmp_path / "run" / "model.ckpt")
    assert conf == net
    save_checkpoint(tmp_path / "again.ckpt", model, conf, tc, calibration={"ray_temperature": 1.5})
    again, conf2, doc2 = load_model(tmp_path / "again.ckpt")
    x = torch.rand(1, 3, 36, 64)
    with torch.no_grad():
        assert torch.equal(model(x)["depth"], again(x)["depth"])
    assert conf2 == net and doc2["calibration"]["ray_temperature"] == 1.5
    # resume continues the run; other settings or an existing run without --resume are refused
    train(str(tiny_data), tmp_path / "run", net, dataclasses.replace(tc, epochs=2), resume=True, progress=False)
    assert read_checkpoint(tmp_path / "run" / "last.ckpt")["epoch"] == 2
    with pytest.raises(NetError, match="other train settings"):
        train(
            str(tiny_data),
            tmp_path / "run",
            net,
            dataclasses.replace(tc, epochs=3, lr=0.01),
            resume=True,
            progress=False,
        )
    with pytest.raises(NetError, match="pass --resume"):
        train(str(tiny_data), tmp_path / "run", net, tc, progress=False)
    # --init starts a new run from a model's weights (here with a vanishing lr, so they stay as loaded)
    frozen = dataclasses.replace(tc, lr=1e-30, seed=9)
    train(str(tiny_data), tmp_path / "tuned", net, frozen, init=str(tmp_path / "run" / "model.ckpt"), progress=False)
    start, tuned = read_checkpoint(tmp_path / "run" / "model.ckpt"), read_checkpoint(tmp_path / "tuned" / "last.ckpt")
    assert all(torch.allclose(start["state_dict"][k], v, atol=1e-20) for k, v in tuned["state_dict"].items())
    assert json.loads((tmp_path / "tuned" / "run.json").read_text())["init"]["epoch"] == start["epoch"]
    init = str(tmp_path / "run" / "model.ckpt")
    with pytest.raises(NetError, match=r"--init: .* other net settings \(norm"):
        train(str(tiny_data), tmp_path / "t2", tiny_conf(), tc, init=init, progress=False)
    with pytest.raises(NetError, match="pass one"):
        train(str(tiny_data), tmp_path / "run", net, tc, resume=True, init=init)
    bad = {k: v for k, v in doc2["state_dict"].items() if not k.startswith("sem_head.ray_branch.mlp")}
    with pytest.raises(NetError, match=r"missing keys \[sem_head.ray_branch.mlp"):
        load_model({**doc2, "state_dict": bad})
    (tmp_path / "junk.ckpt").write_bytes(b"not a checkpoint")
    with pytest.raises(NetError, match="cannot read"):
        load_model(tmp_path / "junk.ckpt")


def _ddp_worker(rank, world, store, batch, out):
    import torch.distributed as dist

    from semtrack.nets.train import compute_losses, wrap_ddp

    torch.set_num_threads(1)
    dist.init_process_group("gloo", init_method=f"file://{store}", rank=rank, world_size=world)
    torch.manual_seed(0)
    model = RayNet(tiny_conf(norm="group"))
    ddp = wrap_ddp(model, torch.device("cpu"))
    half = {k: v[rank::world] for k, v in torch.load(batch).items()}
    compute_losses(ddp(half["image"]), half, TrainConf())["loss"].backward()
    if rank == 0:
        torch.save({k: p.grad.clone() for k, p in model.named_parameters() if p.grad is not None}, out)
    dist.barrier()
    dist.destroy_process_group()


def test_ddp_step_matches_one_process_on_the_combined_batch(tmp_path):
    """Two CPU processes (gloo), each with half the batch, give the gradients of one process on
    the whole batch (GroupNorm: no per-process batch statistics)."""
    import torch.multiprocessing as mp

    from semtrack.nets.train import compute_losses

    g = torch.Generator().manual_seed(5)
    batch = {
        "image": torch.rand(4, 3, 36, 64, generator=g),
        "depth": 0.5 + 5 * torch.rand(4, 40, generator=g),
        "classes": torch.randint(0, 3, (4, 40), generator=g),
        "room": torch.randint(0, 13, (4,), generator=g),
    }
    torch.save(batch, tmp_path / "batch.pt")
    mp.spawn(
        _ddp_worker,
        args=(2, str(tmp_path / "store"), str(tmp_path / "batch.pt"), str(tmp_path / "grads.pt")),
        nprocs=2,
        join=True,
    )
    ddp_grads = torch.load(tmp_path / "grads.pt")
    torch.manual_seed(0)
    model = RayNet(tiny_conf(norm="group"))
    compute_losses(model(batch["image"]), batch, TrainConf())["loss"].backward()
    one = {k: p.grad for k, p in model.named_parameters() if p.grad is not None}
    assert set(one) == set(ddp_grads) and len(one) > 50
    for k in one:
        torch.testing.assert_close(ddp_grads[k], one[k], atol=2e-5, rtol=1e-4, msg=k)


# ---------------------------------------------------------------------------- prediction
def test_window_at_the_left_edge_is_ray_zero(tmp_path):
    """A rendered view with a window at its left edge: WINDOW at ray 0 in the ground truth, in
    the training item, and mirrored to ray 39 by the flip."""
    from builders import box_floorplan
    from semtrack.render import Renderer, View, build_scene
    from semtrack.render.config import CameraConf, RenderConf
    from semtrack.semantics import RayClass
    from semtrack.types import ray_angles

    plan = box_floorplan()  # window on the right wall (x = 4) from y = 1 to 2
    conf = RenderConf(camera=CameraConf(64, 36))
    scene = build_scene(plan, 0, conf)
    # heading so that ray 0 (the leftmost, +37.6 deg) looks at the window centre (4, 1.5) from (2.5, 0.6)
    yaw = float(np.arctan2(1.5 - 0.6, 4 - 2.5) - ray_angles()[0])
    s = Renderer(conf).render(scene, View(2.5, 0.6, yaw, 1.5), seed=0)
    assert s.classes[0] == RayClass.WINDOW and s.classes[-1] != RayClass.WINDOW
    # the window is bright daylight at the image's left edge, not at its right edge
    assert s.image[:, :3].mean() > s.image[:, -3:].mean()


def test_predictor_api_and_errors(tmp_path):
    from semtrack.localize.sensor import RayPredictor, SensorFrame
    from semtrack.nets.checkpoint import save_checkpoint
    from semtrack.nets.predictor import NetworkPredictor

    conf = tiny_conf()
    torch.manual_seed(0)
    save_checkpoint(
        tmp_path / "m.ckpt", RayNet(conf), conf, calibration={"ray_temperature": 2.0, "room_temperature": 1.0}
    )
    pred = NetworkPredictor.load(tmp_path / "m.ckpt")
    assert isinstance(pred, RayPredictor) and pred.ray_temperature == 2.0
    img = np.random.default_rng(0).integers(0, 255, (72, 128, 3), dtype=np.uint8)  # resized to 64 x 36
    obs = pred.predict(SensorFrame(image=img))
    assert obs.depth.shape == (40,) and obs.sem_probs.shape == (40, 3) and obs.room_probs.shape == (13,)
    raw = pred.run([img])
    want = torch.softmax(torch.from_numpy(raw["ray_logits"][0]).double() / 2.0, -1).numpy()
    assert np.allclose(obs.sem_probs, want)
    # another aspect ratio is cropped / padded to the network's view (nets.camera.level_view)
    square = np.random.default_rng(1).integers(0, 255, (100, 100, 3), dtype=np.uint8)
    assert pred.predict_image(square).depth.shape == (40,)
    assert pred.to_batch([square]).shape == (1, 3, 36, 64)
    with pytest.raises(NetError, match=r"\(H, W, 3\)"):
        pred.predict_image(np.zeros((36, 64), np.uint8))
    from semtrack.errors import ObservationError

    with pytest.raises(ObservationError, match="no image"):
        pred.predict(SensorFrame())


def test_frozen_network_agrees_with_the_eager_one():
    """The predictor runs a frozen, inference-optimised copy per input shape; same outputs."""
    from semtrack.nets.predictor import NetworkPredictor

    torch.manual_seed(0)
    conf = tiny_conf(input_width=160, input_height=90)  # 64 x 36 has no oneDNN pooling: eager
    model = RayNet(conf)
    with torch.no_grad():  # non-trivial batch-norm statistics, so that folding them matters
        for mod in model.modules():
            if isinstance(mod, torch.nn.BatchNorm2d):
                mod.running_mean.uniform_(-0.5, 0.5)
                mod.running_var.uniform_(0.5, 2.0)
    fast, eager = NetworkPredictor(model, conf), NetworkPredictor(model, conf, optimize=False)
    imgs = list(np.random.default_rng(3).integers(0, 255, (3, 90, 160, 3), dtype=np.uint8))
    for batch in (imgs[:1], imgs):  # one frozen copy per shape
        a, b = fast.run(batch), eager.run(batch)
        for k in b:
            assert np.allclose(a[k], b[k], atol=1e-4), k
    assert set(fast._frozen) == {(1, 3, 90, 160), (3, 3, 90, 160)} and all(v is not None for v in fast._frozen.values())
    tiny = NetworkPredictor(RayNet(tiny_conf()), tiny_conf())
    tiny.run(imgs[:1])  # resized to 64 x 36: the frozen run fails, the eager network answers
    assert tiny._frozen == {(1, 3, 36, 64): None}


def test_predict_command(tmp_path, capsys):
    import cv2

    from semtrack.cli import main
    from semtrack.nets.checkpoint import save_checkpoint

    conf = tiny_conf()
    save_checkpoint(tmp_path / "m.ckpt", RayNet(conf), conf)
    cv2.imwrite(str(tmp_path / "a.png"), np.full((36, 64, 3), 128, np.uint8))
    assert main(["predict", str(tmp_path / "a.png"), "--model", str(tmp_path / "m.ckpt"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    rays = doc["images"][0]["rays"]
    assert len(rays) == 40 and rays[0]["angle"] > 0 > rays[-1]["angle"] and doc["images"][0]["room_type"]
    assert main(["predict", str(tmp_path / "nope.png"), "--model", str(tmp_path / "m.ckpt")]) == 1
    assert "no such file" in capsys.readouterr().err
    assert main(["predict", str(tmp_path / "a.png"), "--model", "reference:onlyone.ckpt"]) == 1
    assert "reference:DEPTH.ckpt,SEMANTIC.ckpt" in capsys.readouterr().err
