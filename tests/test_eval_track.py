"""semtrack.eval.track: the `eval track` table and plot, end to end through the command line (slow)."""

from __future__ import annotations

import pytest


@pytest.mark.slow
def test_eval_track_json_keys(tmp_path):
    import json

    from semtrack.cli import main

    path = tmp_path / "t.json"
    assert (
        main(
            [
                "eval",
                "track",
                "--walks",
                "1",
                "--frames",
                "12",
                "--seed",
                "3",
                "--no-progress",
                "--json",
                str(path),
                "--plot",
                str(tmp_path / "t.png"),
                "--cache-dir",
                str(tmp_path / "c"),
            ]
        )
        == 0
    )
    table = json.loads(path.read_text())
    assert table.pop("provenance")["seed"] == 3
    assert list(table) == ["single", "histogram", "particle", "particle+smoothing"]
    keys = [
        "success_1m",
        "success_0.5m",
        "success_0.3m",
        "success_0.2m",
        "rmse_last10_succeeded_m",
        "rmse_last10_all_m",
        "ate_rmse_m",
        "converge_frames_median",
        "frames_within_1m_30deg",
    ]
    for row in table.values():
        assert list(row) == keys
    assert (tmp_path / "t.png").stat().st_size > 10_000


def test_eval_track_with_the_model_sensor_renders_every_frame(tmp_path):
    """``--sensor model``: frames carry rendered images and the networks' rays; same seed, same table."""
    from builders import tiny_checkpoint
    from semtrack.eval.track import evaluate_tracking

    ckpt = str(tiny_checkpoint(tmp_path / "m.ckpt"))
    a, runs = evaluate_tracking(
        1,
        8,
        sensor="model",
        seed=3,
        methods=("single", "particle"),
        model=ckpt,
        cache_dir=tmp_path,
        progress=False,
        keep_runs=1,
    )
    b, _ = evaluate_tracking(
        1, 8, sensor="model", seed=3, methods=("single", "particle"), model=ckpt, cache_dir=tmp_path, progress=False
    )
    assert set(a) == {"single", "particle"} and a == b
    assert runs[0].estimates["particle"].shape == (8, 3)
