"""No traceback and no silent nonsense for any input (issue 11, deliverable 6), class by class:
numeric arguments range-checked in one place, every output checked against every input, the
plan format's limits, temporary files removed on SIGTERM, an honest ``complete`` in replay reports.
The fuzz test over all of these is tests/test_fuzz.py."""

from __future__ import annotations

import gc
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from builders import run_cli
from semtrack.cli import RANGES, build_parser, main
from semtrack.floorplan.generator import generate_house
from semtrack.floorplan.io import MAX_JSON_DEPTH, floorplan_to_dict, save_floorplan
from semtrack.floorplan.model import DEFAULT_MAX_EXTENT_M, MAX_NAME_CHARS, MAX_WALLS


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("plan") / "plan.json"
    save_floorplan(generate_house(3), path)
    return path


# ------------------------------------------------------------------ numeric arguments, one place


@pytest.mark.parametrize(
    "argv, message",
    [
        (["cast", "P", "--pose", "1", "1", "0", "--rays", "-3"], "--rays: must be a positive integer"),
        (["cast", "P", "--pose", "1", "1", "0", "--rays", "0"], "--rays: must be a positive integer"),
        (["cast", "P", "--pose", "1", "nan", "0"], "--pose: must be a finite number, got nan"),
        (["cast", "P", "--pose", "1", "1", "inf"], "--pose: must be a finite number"),
        (["cast", "P", "--pose", "1", "1", "0", "--fov", "400"], "--fov: must be an angle in (0, 360]"),
        (["cast", "P", "--pose", "1", "1", "0", "--max-range", "-1"], "--max-range: must be a range"),
        (["raybank", "P", "--resolution", "0"], "--resolution: must be a cell size"),
        (["raybank", "P", "--resolution", "-0.1"], "--resolution: must be a cell size"),
        (["raybank", "P", "--heading-step", "0"], "--heading-step: must be an angle"),
        (["eval", "single", "--homes", "0"], "--homes: must be a positive integer"),
        (["eval", "track", "--frames", "-1"], "--frames: must be a positive integer"),
        (["generate-house", "--seed", "-1", "-o", "x.json"], "--seed: must be a seed"),
        (["record", "-o", "x.mcap", "--fps", "0"], "--fps: must be a frame rate"),
        (["render", "P", "--pose", "1", "1", "0", "-o", "v.png", "--pitch", "120"], "--pitch: must be an angle"),
        (["render", "P", "--pose", "1", "1", "0", "-o", "v.png", "--size", "0x10"], "--size: size 0x10: width"),
        (["replay", "in.mcap", "-o", "o.mcap", "--belief-every", "-2"], "--belief-every: must be a non-negative"),
        (["import", "r2v", "a.txt", "-o", "b.json", "--scale", "nan"], "--scale: must be a finite number"),
        (["localize", "P", "i.png", "--top-k", "0"], "--top-k: must be a positive integer"),
    ],
)
def test_bad_numbers_are_one_line_and_exit_2(argv, message, capsys):
    rc, out, err = run_cli(argv, capsys)
    assert rc == 2 and message in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_every_numeric_option_is_range_checked():
    """No option of any command keeps a bare int or float: each has a checked type."""

    def walk(parser, name):
        for a in parser._actions:
            assert a.type not in (int, float), f"{name} {a.option_strings}: unchecked {a.type}"
            if hasattr(a, "choices") and isinstance(a.choices, dict):
                for k, p in a.choices.items():
                    walk(p, f"{name} {k}")

    walk(build_parser(), "semtrack")
    assert {"rays", "fov", "resolution", "heading_step", "max_range", "homes", "seed"} <= set(RANGES)


# ------------------------------------------------------------------ outputs against inputs


def test_show_never_overwrites_its_plan(plan_file, capsys):
    before = plan_file.read_bytes()
    rc, _, err = run_cli(["show", plan_file, "-o", plan_file], capsys)
    assert rc == 1 and "is the input file" in err and plan_file.read_bytes() == before


def test_replay_outputs_must_differ(tmp_path, capsys):
    rec = tmp_path / "in.mcap"
    rec.write_bytes(b"not an mcap")
    out = tmp_path / "out.mcap"
    rc, _, err = run_cli(["replay", rec, "-o", out, "--json", out], capsys)
    assert rc == 1 and "another output" in err and not out.exists()
    rc, _, err = run_cli(["replay", rec, "-o", tmp_path / "o2.mcap", "--json", rec], capsys)
    assert rc == 1 and "is the input file" in err and rec.read_bytes() == b"not an mcap"


def test_render_outputs_and_config_file_are_protected(plan_file, tmp_path, capsys):
    png = tmp_path / "v.png"
    rc, _, err = run_cli(["render", plan_file, "--pose", "1", "1", "0", "-o", png, "--json", png], capsys)
    assert rc == 1 and "another output" in err
    conf = tmp_path / "mine.yaml"
    conf.write_text("localizer: {}\n")
    rc, _, err = run_cli(["show", plan_file, "-o", conf, "--config", conf], capsys)
    assert rc == 1 and "is the input file" in err and conf.read_text() == "localizer: {}\n"


# ------------------------------------------------------------------ plan limits


def _plan_variant(tmp_path, edit, name="bad.json"):
    d = floorplan_to_dict(generate_house(3))
    text = edit(d)
    path = tmp_path / name
    path.write_text(text if isinstance(text, str) else json.dumps(d))
    return path


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d.__delitem__("format"), "missing 'format'"),
        (lambda d: d.update(version=True), "'version' is True"),
        (lambda d: d["openings"][0].update(wall=True), "openings[0].wall"),
        (lambda d: d.update(name="x" * (MAX_NAME_CHARS + 1)), f"the limit is {MAX_NAME_CHARS}"),
        (lambda d: d.update(walls=d["walls"] * (MAX_WALLS // len(d["walls"]) + 1)), f"the limit is {MAX_WALLS}"),
        (lambda d: d["walls"][0].update(thickness=10**40), "exceeds the limit"),
        (lambda d: json.dumps(d).replace('"thickness": 0.1', '"thickness": 1' + "0" * 5000, 1), "too many digits"),
        (lambda d: "[" * 100_000 + "]" * 100_000, f"at most {MAX_JSON_DEPTH} deep"),
        (lambda d: d["rooms"][0].update(name=["not", "a", "string"]), "rooms[0].name must be a string"),
    ],
)
def test_plan_limits_are_errors_naming_the_field(tmp_path, edit, message, capsys):
    path = _plan_variant(tmp_path, edit)
    rc, _, err = run_cli(["cast", path, "--pose", "1", "1", "0"], capsys)
    assert rc == 1 and message in err, err
    assert len(err.strip().splitlines()) == 1


def test_the_500m_extent_limit_is_enforced_by_every_command(tmp_path, capsys):
    """The README's 500 m: the plan commands passed max_extent_m=5000 (since their first commit);
    now every command reads with the one documented limit, and nothing writes a plan beyond it."""

    def stretch(d, k):
        for w in d["walls"]:
            w["a"], w["b"] = [v * k for v in w["a"]], [v * k for v in w["b"]]
        d.update(openings=[], rooms=[], outline=[])

    base = floorplan_to_dict(generate_house(3))
    size = max(max(abs(v) for v in w["a"] + w["b"]) for w in base["walls"])
    big = _plan_variant(tmp_path, lambda d: stretch(d, 600 / size), "big.json")
    ok = _plan_variant(tmp_path, lambda d: stretch(d, 400 / size), "ok.json")
    for cmd in (["cast", big, "--pose", "1", "1", "0"], ["show", big, "-o", tmp_path / "b.png"]):
        rc, _, err = run_cli(cmd, capsys)
        assert rc == 1 and f"exceeds the limit of {DEFAULT_MAX_EXTENT_M:.1f} m" in err
    rc, _, err = run_cli(["cast", ok, "--pose", "1", "1", "0"], capsys)
    assert rc == 0, err

    from semtrack.errors import FloorplanError
    from semtrack.floorplan.io import floorplan_from_dict

    d = json.loads(big.read_text())
    plan = floorplan_from_dict(d, max_extent_m=1000)  # an importer's larger limit, in memory
    with pytest.raises(FloorplanError, match="exceeds the limit of 500 m"):
        save_floorplan(plan, tmp_path / "never.json")
    assert not (tmp_path / "never.json").exists()


# ------------------------------------------------------------------ SIGTERM


def test_an_interrupt_inside_a_constructor_prints_no_traceback(tmp_path, monkeypatch):
    """SIGTERM can land inside a library's constructor (llvmlite's, while numba compiles, as a
    CI run once caught): the half-built object's destructor then fails as the stack unwinds.
    The command ends with its one-line message and code; Python's "Exception ignored"
    traceback is not printed, and the caller's hook is back afterwards."""
    import semtrack.cli.demo as demo
    from semtrack.cli import Terminated

    class HalfBuilt:
        def __init__(self) -> None:
            raise Terminated()  # the signal, before the attribute below is set

        def __del__(self) -> None:
            if self._ptr is not None:  # AttributeError: never set
                pass

    monkeypatch.setattr(demo, "run", lambda args: HalfBuilt())
    seen: list[object] = []
    monkeypatch.setattr(sys, "unraisablehook", seen.append)
    assert main(["demo", "-o", str(tmp_path / "out")]) == 128 + signal.SIGTERM
    gc.collect()
    assert seen == [] and sys.unraisablehook == seen.append


def test_sigterm_removes_temporary_files(tmp_path):
    out = tmp_path / "walk.mcap"
    env = dict(os.environ, SEMTRACK_CACHE=str(tmp_path / "cache"))
    cmd = [sys.executable, "-c", "import sys; from semtrack.cli import main; sys.exit(main())"]
    proc = subprocess.Popen(
        cmd + ["record", "--seed", "1", "--frames", "5000", "-o", str(out)],  # simulated first, then written
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not list(tmp_path.glob(".walk.mcap.*.tmp")):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the recording never started"
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "terminated" in err and "Traceback" not in err
    assert not list(tmp_path.glob("*.tmp")) and not list(tmp_path.glob(".*.tmp")) and not out.exists()


# ------------------------------------------------------------------ replay reports


def test_a_replay_that_lost_chunks_is_not_complete():
    from builders import chunk_records, make_recording
    from semtrack.io.mcap_reader import read_recording
    from semtrack.runs import _damage

    data, _ = make_recording()
    whole = read_recording(data)
    assert _damage(whole.report)["complete"] is True
    at, length = chunk_records(data)[2]
    bad = bytearray(data)
    bad[at + 9 + length - 20] ^= 0x5A  # a CRC mismatch: the chunk is lost, the footer is still there
    rec = read_recording(bytes(bad))
    damage = _damage(rec.report)
    assert damage["chunks_damaged"] == 1 and damage["footer_reached"] is True
    assert damage["complete"] is False and rec.report["scan"]["complete"] is False
