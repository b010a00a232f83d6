"""semtrack.cli.demo: `semtrack demo` end to end (slow)."""

import json

import pytest

from semtrack.cli import main


@pytest.mark.slow
def test_demo_end_to_end(tmp_path, monkeypatch, capsys):
    """The README's main job: every stage runs and writes its pictures and summary."""
    monkeypatch.setenv("SEMTRACK_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "out"
    assert main(["demo", "-o", str(out), "--frames", "30"]) == 0
    for name in ("plan.json", "plan.png", "track.png", "summary.json"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) >= {"plan", "raybank", "single_frame", "tracking"}
    assert summary["tracking"]["particle+smoothing"]["ate_rmse_m"] < 1.0
    text = capsys.readouterr().out
    assert "5. tracking" in text and "fused+room+refine" in text
