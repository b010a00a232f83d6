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


def _wall_distance(edges, xy):
    """Metres from each point (N, 2) to the nearest obstacle edge (E, 4)."""
    import numpy as np

    a, b = edges[None, :, :2], edges[None, :, 2:]
    p = xy[:, None, :]
    t = np.clip(((p - a) * (b - a)).sum(-1) / np.maximum(((b - a) ** 2).sum(-1), 1e-12), 0, 1)
    return np.linalg.norm(p - (a + t[..., None] * (b - a)), axis=-1).min(axis=1)


def test_strata_poses_lie_where_they_say():
    import numpy as np

    from semtrack.eval.single import NEAR_WALL_CLEARANCE_M, POSE_CLEARANCE_M, sample_poses, sample_stratum
    from semtrack.floorplan.generator import generate_house
    from semtrack.maps import PlanMaps

    plan = generate_house(4)
    maps = PlanMaps(plan, 0.1)
    edges = maps.segments.edges
    for stratum in ("open", "near_wall", "doorway"):
        poses = sample_stratum(plan, stratum, 200, np.random.default_rng(1))
        assert poses.shape == (200, 3) and np.all(np.abs(poses[:, 2]) <= np.pi)
        d = _wall_distance(edges, poses[:, :2])
        assert d.min() >= NEAR_WALL_CLEARANCE_M - 1e-9
        if stratum == "open":
            assert d.min() >= POSE_CLEARANCE_M - 1e-9
        if stratum == "near_wall":
            # (the band's top is the open stratum's raster clearance, within a cell of 0.3 m)
            assert d.max() < POSE_CLEARANCE_M + 0.1 and np.mean(d < 0.15) > 0.2
        if stratum == "doorway":
            i, j = maps.grid.xy_to_ij(poses[:, :2]).T
            # (the doorway quad at 0.05 m cells lies within the 0.1 m one, give or take a cell)
            assert np.mean(maps.doorway_cells[i, j]) > 0.9
    np.testing.assert_array_equal(
        sample_stratum(plan, "open", 20, np.random.default_rng(5)), sample_poses(plan, 20, np.random.default_rng(5))
    )


def test_oracle_failures_are_split_into_true_ambiguities_and_method_failures(tmp_path):
    import numpy as np

    from semtrack.eval.single import ROWS, ambiguity_twin, evaluate_single, failure_summary, rays_match
    from semtrack.floorplan.generator import generate_house
    from semtrack.maps import PlanMaps
    from semtrack.types import ray_angles

    plan = generate_house(6)
    caster = PlanMaps(plan, 0.1).caster()
    ang = ray_angles(40, 80.0)
    gt = np.array([2.0, 1.5, 0.3])
    assert rays_match(caster, gt, gt, ang) and not rays_match(caster, gt + [0.3, 0.0, 0.0], gt, ang)
    near = gt + [0.015, -0.01, 0.004]
    assert not rays_match(caster, near, gt, ang)
    assert rays_match(caster, ambiguity_twin(caster, near, gt, ang), gt, ang)  # its twin: gt itself
    s = failure_summary([0.1, 2.0, 3.0, 0.2], [5.0, 1.0, 2.0, 40.0], [0, 1, 0, 0], [0, 0, 0, 0])
    assert (s["poses"], s["failures"], s["true_ambiguities"], s["method_failures"]) == (4, 3, 1, 2)
    assert s["true_ambiguities_strict"] == 0 and s["method_failure_rate"] == 0.5
    # Strata leave the default table as it is, and each stratum's table counts its own poses.
    plans = [generate_house(3)]
    base = evaluate_single(plans, 3, "oracle", seed=9, cache_dir=tmp_path)
    both = evaluate_single(plans, 3, "oracle", seed=9, cache_dir=tmp_path, strata=("near_wall", "doorway"))
    strata = both.pop("_strata")
    assert both == base and set(strata) == {"near_wall", "doorway"}
    for res in strata.values():
        f = res["failures"]
        assert set(res["rows"]) == set(ROWS) and f["poses"] == 3
        assert f["failures"] == f["true_ambiguities"] + f["method_failures"]
        assert f["true_ambiguities_strict"] <= f["true_ambiguities"]


def test_cli_strata_table_and_json(tmp_path, plan, capsys):
    from semtrack.cli import main

    path = save_floorplan(plan, tmp_path / "plan.json")
    args = ["eval", "single", "--poses", "2", "--sensor", "oracle", "--cache-dir", str(tmp_path), "--no-progress"]
    out = tmp_path / "r.json"
    assert main([*args, "--plans", str(path), "--json", str(out), "--strata"]) == 0
    text = capsys.readouterr().out
    assert "stratum open: 2 poses" in text and "stratum doorway: 2 poses" in text and "method failures" in text
    res = json.loads(out.read_text())
    assert set(res["strata"]) == {"open", "near_wall", "doorway"}
    assert res["strata"]["open"]["rows"]["fused+room+refine"] != res["fused+room+refine"]  # poses of its own
