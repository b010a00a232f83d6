"""An installed wheel works on its own: build it, install it in a fresh virtual environment, and
replay the sample recording with a preset from a folder that is not the source tree, so the
presets (and every other data file) must come from the wheel.

Kept fast: the wheel is built without build isolation, the new environment sees the project's
dependencies through a ``.pth`` file (nothing is downloaded), and the wheel is installed with
``--no-deps``."""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(cmd, cwd, env, timeout=300):
    r = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"{' '.join(map(str, cmd))} failed ({r.returncode}):\n{r.stdout}\n{r.stderr}"
    return r.stdout


@pytest.mark.slow
def test_wheel_installs_and_replays_with_a_shipped_preset(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["SEMTRACK_CACHE"] = str(tmp_path / "cache")
    # Build from a copy of the sources, so the shared tree gets no build/ or egg-info.
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    shutil.copytree(ROOT / "semtrack", src / "semtrack", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    dist = tmp_path / "dist"
    _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", dist, src],
        cwd=tmp_path,
        env=env,
    )
    (wheel,) = dist.glob("semtrack-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    for preset in ("paper", "particle", "hybrid"):
        assert f"semtrack/configs/{preset}.yaml" in names, names

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", venv], cwd=tmp_path, env=env)
    py = venv / ("Scripts/python.exe" if os.name == "nt" else "bin/python")
    purelib = _run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], tmp_path, env).strip()
    # The project's dependencies (numpy, numba, gtsam, ...) without downloading them again.
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"], *site.getsitepackages()}
    Path(purelib, "semtrack_test_deps.pth").write_text("".join(f"{d}\n" for d in sorted(deps)))
    _run([py, "-m", "pip", "install", "--no-deps", "--no-index", "-q", wheel], cwd=tmp_path, env=env)

    work = tmp_path / "elsewhere"
    work.mkdir()
    where = _run(
        [py, "-c", "import semtrack.config as c; print(c.__file__); print(','.join(c.preset_names()))"], work, env
    ).split()
    assert Path(where[0]).is_relative_to(venv), f"semtrack imported from {where[0]}, not the wheel"
    shipped = sorted(f.stem for f in (Path(__file__).resolve().parents[1] / "semtrack" / "configs").glob("*.yaml"))
    assert where[1] == ",".join(shipped)  # every preset of the source tree is in the wheel

    shutil.copy2(ROOT / "logs" / "sample_walk.mcap", work / "walk.mcap")
    exe = venv / ("Scripts/semtrack.exe" if os.name == "nt" else "bin/semtrack")
    out = _run(
        [
            exe,
            "replay",
            "walk.mcap",
            "--config",
            "paper",
            "-o",
            "walk.replay.mcap",
            "--json",
            "m.json",
            "--no-progress",
        ],
        work,
        env,
        timeout=600,
    )
    assert "frames replayed" in out
    metrics = json.loads((work / "m.json").read_text())
    assert metrics["frames"] > 0 and (work / "walk.replay.mcap").stat().st_size > 0
    prov = metrics["provenance"]
    assert (
        prov["semtrack_version"] == _run([py, "-c", "import semtrack; print(semtrack.__version__)"], work, env).strip()
    )
    assert prov["config"]["localizer"]["fusion"] == "linear"  # the paper preset, read from the wheel
