"""``semtrack localize`` and ``semtrack eval-nets`` on a tiny checkpoint, and the shipped model."""

from __future__ import annotations

import json

import numpy as np
import pytest

from semtrack.nets.config import NetConf


def tiny_checkpoint(path):
    import torch

    from semtrack.nets.checkpoint import save_checkpoint
    from semtrack.nets.model import RayNet

    conf = NetConf(input_width=64, input_height=36, small_width=0.5, feat_channels=32, depth_bins=32, sem_dim=16)
    torch.manual_seed(0)
    save_checkpoint(path, RayNet(conf), conf)
    return path


def test_localize_command_reports_poses_and_errors(tmp_path, capsys):
    import cv2

    from builders import two_room_floorplan
    from semtrack.cli import main
    from semtrack.floorplan.io import save_floorplan
    from semtrack.render import Renderer, View, build_scene
    from semtrack.render.config import CameraConf, RenderConf

    plan = two_room_floorplan()
    save_floorplan(plan, tmp_path / "plan.json")
    conf = RenderConf(camera=CameraConf(64, 36))
    s = Renderer(conf).render(build_scene(plan, 0, conf), View(3.0, 2.0, 0.4, 1.5), seed=0)
    cv2.imwrite(str(tmp_path / "v.png"), s.image[..., ::-1])
    ckpt = tiny_checkpoint(tmp_path / "m.ckpt")
    argv = [
        "localize",
        str(tmp_path / "plan.json"),
        str(tmp_path / "v.png"),
        str(tmp_path / "v.png"),
        "--model",
        str(ckpt),
        "--top-k",
        "3",
        "--truth",
        "3.0",
        "2.0",
        "0.4",
        "--json",
    ]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["images"]) == 2 and doc["provenance"]["plan_hash"] == plan.content_hash()
    item = doc["images"][0]
    assert len(item["poses"]) == 3 and item["poses"][0]["rank"] == 1
    assert item["error"]["position_m"] >= 0 and 0 <= item["error"]["heading_deg"] <= 180
    assert main(argv[:-7] + ["--truth", "1", "2", "3", "--truth", "1", "2", "3", "--truth", "1", "2", "3"]) == 1
    assert "--truth given 3 times for 2 images" in capsys.readouterr().err


def test_eval_nets_command(tmp_path, capsys):
    from semtrack.cli import main
    from semtrack.render.dataset import HOME_STRIDE, make_dataset, split_of

    seed = next(s for s in range(200) if split_of(str(s * HOME_STRIDE)) == "test")
    make_dataset(tmp_path / "d", homes=1, views=4, seed=seed, size=(64, 36))
    ckpt = tiny_checkpoint(tmp_path / "m.ckpt")
    assert (
        main(
            [
                "eval-nets",
                "--data",
                str(tmp_path / "d"),
                "--split",
                "test",
                "--model",
                str(ckpt),
                "--json",
                str(tmp_path / "e.json"),
            ]
        )
        == 0
    )
    doc = json.loads((tmp_path / "e.json").read_text())
    m = doc["metrics"]
    assert m["views"] == 4 and np.array(m["confusion"]).sum() == 160 and 0 <= m["ray_accuracy"] <= 1
    assert "| true \\ predicted |" in capsys.readouterr().out
    # a network for another camera is refused, naming what differs
    assert main(["eval-nets", "--data", str(tmp_path / "d"), "--split", "train", "--model", str(ckpt)]) == 1
    assert "no shards in split 'train'" in capsys.readouterr().err


def test_shipped_model_is_small_and_loads():
    from semtrack.nets.predictor import DEFAULT_MODEL, NetworkPredictor

    if not DEFAULT_MODEL.exists():
        pytest.skip("no shipped model yet")
    assert DEFAULT_MODEL.stat().st_size <= 20 * 2**20
    assert (DEFAULT_MODEL.parent / "MODEL.md").exists()
    pred = NetworkPredictor.load()
    obs = pred.predict_image(np.full((180, 320, 3), 128, np.uint8))
    assert obs.depth.shape == (40,) and 0 < pred.ray_temperature < 20


def test_shipped_model_sees_a_window_at_the_left_edge_as_ray_zero():
    """A rendered view with a window at its left edge: the shipped model says WINDOW at ray 0
    (and the ground truth agrees), not at ray 39."""
    from builders import box_floorplan
    from semtrack.nets.predictor import DEFAULT_MODEL, NetworkPredictor
    from semtrack.render import Renderer, View, build_scene
    from semtrack.semantics import RayClass
    from semtrack.types import ray_angles

    if not DEFAULT_MODEL.exists():
        pytest.skip("no shipped model yet")
    plan = box_floorplan()  # window on the right wall (x = 4) from y = 1 to 2
    scene = build_scene(plan, 0)
    yaw = float(np.arctan2(1.5 - 0.6, 4 - 2.5) - ray_angles()[1])
    s = Renderer().render(scene, View(2.5, 0.6, yaw, 1.5), seed=0)
    assert s.classes[0] == RayClass.WINDOW
    obs = NetworkPredictor.load().predict_image(s.image)
    assert obs.sem_labels[0] == RayClass.WINDOW and obs.sem_labels[-1] != RayClass.WINDOW
