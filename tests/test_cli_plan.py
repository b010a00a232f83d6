"""semtrack.cli.plan: the plan commands as a user runs them (generate-house, import, raybank, cast,
show) and one-line errors."""

import json

import numpy as np
import pytest

from semtrack.cli import main
from semtrack.floorplan.io import load_floorplan
from semtrack.rays import build_raybank


def test_generate_cast_raybank_show(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("SEMTRACK_CACHE", str(tmp_path / "cache"))
    plan_path = tmp_path / "plan.json"
    assert main(["generate-house", "--seed", "4", "-o", str(plan_path)]) == 0
    plan = load_floorplan(plan_path)
    assert "rooms" in capsys.readouterr().out

    # Refuses to overwrite what the user has.
    before = plan_path.read_bytes()
    assert main(["generate-house", "--seed", "5", "-o", str(plan_path)]) == 1
    assert "exists; pass --force" in capsys.readouterr().err
    assert plan_path.read_bytes() == before

    assert main(["raybank", str(plan_path)]) == 0
    assert "built" in capsys.readouterr().out
    assert main(["raybank", str(plan_path)]) == 0
    assert "loaded" in capsys.readouterr().out

    # The bank agrees with `semtrack cast` at a cell centre and a bin heading.
    bank = build_raybank(plan, 0.1, 10, cache_dir=tmp_path / "cache")
    ii, jj = np.nonzero(bank.inside)
    rng = np.random.default_rng(0)
    for n in rng.choice(len(ii), 5):
        x, y = bank.grid.ij_to_xy([ii[n], jj[n]])
        k = int(rng.integers(36))
        assert main(["cast", str(plan_path), "--pose", str(x), str(y), str(np.deg2rad(10 * k)), "--json"]) == 0
        ray = json.loads(capsys.readouterr().out)["rays"][0]
        assert ray["depth"] == pytest.approx(float(bank.depth[k, ii[n], jj[n]]), abs=1e-4)
        assert ray["class"] == int(bank.cls[k, ii[n], jj[n]])

    assert main(["cast", str(plan_path), "--pose", "1", "1", "0", "--rays", "9", "--fov", "80", "--json"]) == 0
    rays = json.loads(capsys.readouterr().out)["rays"]
    assert len(rays) == 9 and rays[0]["angle"] == pytest.approx(-np.deg2rad(40))

    png = tmp_path / "plan.png"
    assert main(["show", str(plan_path), "-o", str(png), "--pose", "1", "1", "0"]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_plan_is_one_line_error(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "semtrack.floorplan", "version": 1, "walls": []}))
    assert main(["cast", str(bad), "--pose", "0", "0", "0"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "missing 'units'" in err


def test_import_r2v_command(tmp_path, capsys):
    from builders import r2v_dev_files

    out = tmp_path / "r2v.json"
    assert main(["import", "r2v", str(r2v_dev_files(1)[0]), "-o", str(out)]) == 0
    plan = load_floorplan(out)
    assert plan.walls and plan.doors and plan.rooms


def test_commands_never_overwrite_their_input(tmp_path, capsys):
    from builders import r2v_dev_files

    src = tmp_path / "plan.txt"
    src.write_bytes(r2v_dev_files(1)[0].read_bytes())
    before = src.read_bytes()
    assert main(["import", "r2v", str(src), "-o", str(src), "--force"]) == 1
    assert "refusing to overwrite it" in capsys.readouterr().err
    assert src.read_bytes() == before
