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
    for name in ("plan.json", "plan.png", "track.png", "walk.mcap", "walk.replay.mcap", "camera.png", "summary.json"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) >= {"plan", "raybank", "single_frame", "tracking", "camera_walk", "provenance"}
    assert summary["tracking"]["particle+smoothing"]["ate_rmse_m"] < 1.0
    assert summary["camera_walk"]["frames"] == 30 and "ate_rmse_m" in summary["camera_walk"]["sequential"]
    text = capsys.readouterr().out
    assert "5. tracking" in text and "fused+room+refine" in text and "6. a 30-frame camera walk" in text


@pytest.mark.slow
def test_demo_again_into_the_same_folder(tmp_path, monkeypatch):
    """A second demo into one folder needs --force (issue 24: an earlier demo's plan.json and
    summary.json are the user's); with it, its outputs are replaced."""
    monkeypatch.setenv("SEMTRACK_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "out"
    assert main(["demo", "-o", str(out), "--frames", "12"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert main(["demo", "-o", str(out), "--frames", "12"]) == 1
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert main(["demo", "-o", str(out), "--frames", "12", "--force"]) == 0
