"""eval.single: the single-frame evaluation, direct and through ``semtrack eval single``."""

from __future__ import annotations

import json

from semtrack.floorplan import save_floorplan


def test_eval_single_runs_and_is_seeded(tmp_path, plan):
    from semtrack.cli import main
    from semtrack.eval.single import ROWS, evaluate_single

    path = save_floorplan(plan, tmp_path / "plan.json")
    a = evaluate_single([plan], 4, "noisy", seed=2, cache_dir=tmp_path)
    b = evaluate_single([plan], 4, "noisy", seed=2, cache_dir=tmp_path)
    assert a == b and tuple(a) == ROWS
    assert (
        main(
            [
                "eval",
                "single",
                "--poses",
                "3",
                "--sensor",
                "oracle",
                "--seed",
                "0",
                "--set",
                "localizer.top_k=3",
                "--cache-dir",
                str(tmp_path),
                "--json",
                str(tmp_path / "r.json"),
                "--no-progress",
                "--plans",
                str(path),
            ]
        )
        == 0
    )
    out = json.loads((tmp_path / "r.json").read_text())
    assert out.pop("provenance")["config"]["localizer"]["top_k"] == 3
    assert set(out) == set(ROWS)
    assert set(out["fused"]) == {
        "recall_0.1m",
        "recall_0.5m",
        "recall_1m",
        "recall_1m_30deg",
        "median_err_m",
        "median_err_deg",
    }
    assert out["fused+room+refine"]["recall_1m"] == 1.0


def test_model_sensor_renders_views_and_reports_simulated_rows_on_the_same_poses(tmp_path):
    """``--sensor model``: each pose's view is rendered and run through the networks; the same
    poses (none inside furniture) are localised with the noisy and oracle sensors beside it."""
    from builders import tiny_checkpoint
    from semtrack.eval.single import COMPARE_ROWS, ROWS, evaluate_single
    from semtrack.floorplan.generator import generate_house

    ckpt = tiny_checkpoint(tmp_path / "m.ckpt")
    plans = [generate_house(5)]
    a = evaluate_single(plans, 4, "model", seed=2, model=str(ckpt), cache_dir=tmp_path, return_errors=True)
    labels = list(ROWS) + [f"{s} {r}" for s, rs in COMPARE_ROWS.items() for r in rs]
    assert [k for k in a if not k.startswith("_")] == labels
    # oracle rays find the camera; an untrained network does not (it sees images, not the truth)
    assert a["oracle fused+room+refine"]["recall_1m"] >= 0.75
    b = evaluate_single(plans, 4, "model", seed=2, model=str(ckpt), cache_dir=tmp_path)
    assert {k: v for k, v in a.items() if not k.startswith("_")} == b


def test_rendered_sensor_cameras_stand_outside_furniture_and_are_seeded(tmp_path):
    import numpy as np

    from builders import tiny_checkpoint
    from semtrack.eval.single import sample_poses
    from semtrack.floorplan.generator import generate_house
    from semtrack.nets.predictor import NetworkPredictor
    from semtrack.nets.sensor import RenderedSensor

    plan = generate_house(5)
    pred = NetworkPredictor.load(tiny_checkpoint(tmp_path / "m.ckpt"))
    cam = RenderedSensor(plan, pred, seed=3)
    assert any(not cam.can_stand(*p.centroid.coords[0]) for p in cam.scene.footprints)
    poses = sample_poses(plan, 30, np.random.default_rng(0), allowed=cam.can_stand)
    assert len(poses) == 30 and all(cam.can_stand(x, y) for x, y, _ in poses)
    img = cam.image(poses[0])
    assert img.shape == (180, 320, 3) and img.dtype == np.uint8 and img.std() > 3
    again = RenderedSensor(plan, pred, seed=3)
    assert np.array_equal(again.image(poses[0]), img)
    assert np.array_equal(again.observe(poses[1]).depth, cam.observe(poses[1]).depth)
