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
