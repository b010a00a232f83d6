"""One configuration surface: the root schema, strict coercion with errors naming the key, every
component's conf through ``config.coerce``, presets shipped in the package, dataclass defaults
as the only defaults, and ``--config`` / ``--set`` on every command that reads settings."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest

from builders import two_room_floorplan
from semtrack.cli import build_parser, config_overrides, main
from semtrack.config import (
    SECTIONS,
    SemtrackConf,
    coerce,
    default,
    load_config,
    preset_names,
    read_config,
    section_class,
)
from semtrack.errors import ConfigError
from semtrack.floorplan.io import save_floorplan

ROOT = Path(__file__).resolve().parents[1]


# =========================================================================== the root schema


def test_root_schema_sections_are_the_components_dataclasses():
    from semtrack.localize import LocalizerConf
    from semtrack.localize.sensor import SensorConf
    from semtrack.sim.odometry import DriftConf
    from semtrack.sim.walk import WalkConf
    from semtrack.track.tracker import TrackerConf

    conf = SemtrackConf()
    assert [f.name for f in dataclasses.fields(SemtrackConf)] == list(SECTIONS)
    for name, cls in [
        ("localizer", LocalizerConf),
        ("tracker", TrackerConf),
        ("sensor", SensorConf),
        ("walk", WalkConf),
        ("drift", DriftConf),
    ]:
        assert section_class(name) is cls
        assert getattr(conf, name) == cls()
    assert load_config() == conf


def test_load_config_applies_preset_then_overrides_and_validates():
    conf = load_config("paper", ["tracker.particle.max_particles=1000", "localizer.top_k=3", "tracker.method=particle"])
    assert isinstance(conf, SemtrackConf)
    assert conf.localizer.fusion == "linear" and conf.localizer.top_k == 3
    assert conf.tracker.particle.max_particles == 1000 and conf.tracker.method.value == "particle"
    assert conf.localizer.refine_xy_steps_m == (0.0,)  # YAML list -> the field's tuple


def test_read_config_returns_only_what_was_given():
    assert read_config() == {}
    assert read_config("particle", ["tracker.smoothing=false"]) == {
        "tracker": {"method": "particle", "smoothing": False}
    }
    with pytest.raises(ConfigError, match="tracker.histogram: unknown key"):
        read_config(None, ["tracker.histogram.temprature=1"])


@pytest.mark.parametrize(
    "override, message",
    [
        ("trakcer.method=particle", r"unknown config section\(s\) trakcer; known: localizer, tracker"),
        ("tracker.histogram.temprature=0.5", r"tracker.histogram: unknown key\(s\) temprature; known: .*temperature"),
        ("tracker.particle.max_particles=x", r"tracker.particle.max_particles: expected an integer, got 'x'"),
        ("tracker.particle.max_particles=1.5", r"tracker.particle.max_particles: expected an integer, got 1.5"),
        ("tracker.histogram.temperature=hot", r"tracker.histogram.temperature: expected a number, got 'hot'"),
        ("tracker.smoothing=3", r"tracker.smoothing: expected true/false, got 3"),
        ("tracker.method=kalman", r"tracker.method: expected one of histogram, particle, hybrid, got 'kalman'"),
        (
            "tracker.particle.resampling=stratified",
            r"tracker.particle.resampling: expected one of systematic, filterpy",
        ),
        ("tracker.particle=5", r"tracker.particle: expected a mapping of ParticleConf settings, got 5"),
        ("localizer.fusion=average", r"localizer.fusion: expected one of depth, semantic, linear, loglinear"),
        ("localizer.w_depth=1.5", r"localizer.w_depth: must be in \[0, 1\], got 1.5"),
        ("localizer.refine_keep=[a]", r"localizer.refine_keep\[0\]: expected an integer, got 'a'"),
        ("localizer.refine_xy_steps_m=0.1", r"localizer.refine_xy_steps_m: expected a list, got 0.1"),
        ("localizer.refine_alpha=x", r"localizer.refine_alpha: expected a number, got 'x'"),
        ("localizer.semantic_score=5", r"localizer.semantic_score: expected a string, got 5"),
        ("walk.pause_s=[1]", r"walk.pause_s: expected a list of 2 values, got \[1\]"),
        ("drift.scale_std=big", r"drift.scale_std: expected a number, got 'big'"),
        ("sensor.exact=maybe", r"sensor.exact: expected true/false, got 'maybe'"),
        ("tracker.particle.min_particles=5000", r"tracker.particle.min_particles: need 1 <= min_particles \(5000\)"),
        ("tracker.smoother.robust=l2", r"tracker.smoother.robust: expected cauchy, huber or none, got 'l2'"),
        ("output.belief_every=often", r"output.belief_every: expected an integer, got 'often'"),
        ("tracker", r"override 'tracker' is not of the form section.key=value"),
    ],
)
def test_bad_settings_raise_config_error_naming_the_key(override, message):
    with pytest.raises(ConfigError, match=message):
        load_config(None, [override])


def test_optional_and_integral_values_are_accepted():
    conf = load_config(
        None,
        [
            "localizer.refine_alpha=0.5",
            "tracker.particle.max_particles=1000.0",
            "tracker.histogram.temperature=1",
            "input.image_topic=/camera",
        ],
    )
    assert conf.localizer.refine_alpha == 0.5 and isinstance(conf.tracker.histogram.temperature, float)
    assert conf.tracker.particle.max_particles == 1000 and isinstance(conf.tracker.particle.max_particles, int)
    assert conf.input.image_topic == "/camera"
    assert load_config(None, ["localizer.refine_alpha=null"]).localizer.refine_alpha is None


# =========================================================================== coercion


def test_coerce_takes_none_a_mapping_or_an_instance():
    from semtrack.track.particle import ParticleConf

    assert coerce(ParticleConf, None) == ParticleConf()
    inst = ParticleConf(max_particles=800)
    assert coerce(ParticleConf, inst) is inst
    assert coerce(ParticleConf, {"max_particles": 800}) == inst
    with pytest.raises(ConfigError, match="particle: expected a mapping of ParticleConf settings"):
        coerce(ParticleConf, [1, 2], "particle")


def test_no_component_copies_the_coercion():
    """``isinstance(conf, XConf) else from_dict(...)`` lived in eight places; coerce is the one."""
    hits = []
    for path in sorted((ROOT / "semtrack").rglob("*.py")):
        text = path.read_text()
        if path.name == "config.py":
            continue
        for pattern in (
            r"isinstance\(\w+, \w+Conf\) else",
            r"isinstance\(\w+, dict\):\s+\w+ = from_dict",
            r"isinstance\(preset, dict\)",
            r"conf or \w+Conf\(\)",
            r"= from_dict\(\w+Conf",
        ):
            hits += [f"{path.relative_to(ROOT)}: {m}" for m in re.findall(pattern, text)]
    assert not hits, "\n".join(hits)


def test_conf_checks_raise_config_error_when_built_directly():
    from semtrack.localize import LocalizerConf
    from semtrack.track.particle import ParticleConf
    from semtrack.track.smoother import SmootherConf

    for build, message in [
        (lambda: ParticleConf(min_particles=0), "ParticleConf.min_particles"),
        (lambda: SmootherConf(robust_odometry="l1"), "SmootherConf.robust_odometry"),
        (lambda: LocalizerConf(top_k=0), "LocalizerConf.top_k"),
        (lambda: LocalizerConf(fusion="mean"), "LocalizerConf.fusion"),
        (lambda: LocalizerConf(refine_converge_all_below=float("nan")), "LocalizerConf.refine_converge_all_below"),
    ]:
        with pytest.raises(ConfigError, match=message):
            build()


def test_every_component_raises_config_error_naming_its_section(tmp_path):
    from semtrack.localize import Localizer, SimulatedSensor
    from semtrack.sim.odometry import DriftModel
    from semtrack.sim.walk import WalkPlanner, simulate_walk
    from semtrack.track.histogram import HistogramFilter
    from semtrack.track.particle import ParticleFilter
    from semtrack.track.smoother import smooth_batch
    from semtrack.track.tracker import Tracker

    plan = two_room_floorplan()
    loc = Localizer(plan, cache_dir=tmp_path)
    support = np.ones(loc.grid.shape, bool)
    cases = [
        (lambda: Localizer(plan, {"w_depht": 0.5}, cache_dir=tmp_path), r"localizer: unknown key\(s\) w_depht"),
        (lambda: Tracker(plan, loc, {"particle": {"max_particles": "many"}}), "tracker.particle.max_particles"),
        (lambda: ParticleFilter(loc.grid, support, conf={"min_particles": 0}), "particle.min_particles"),
        (
            lambda: HistogramFilter(loc.grid, loc.num_headings, support, conf={"temperature": "x"}),
            "histogram.temperature",
        ),
        (lambda: smooth_batch(np.zeros((2, 3)), [np.eye(3)] * 2, [None], conf={"robust": "l2"}), "smoother.robust"),
        (lambda: simulate_walk(plan, 5, conf={"speed_max": "fast"}), "walk.speed_max"),
        (lambda: WalkPlanner(plan, {"clearence": 0.3}), r"walk: unknown key\(s\) clearence"),
        (lambda: DriftModel({"scale_std": [1]}), "drift.scale_std"),
        (lambda: SimulatedSensor(plan, {"room_accuracy": "high"}), "sensor.room_accuracy"),
    ]
    for build, message in cases:
        with pytest.raises(ConfigError, match=message):
            build()


# =========================================================================== presets


def test_presets_ship_inside_the_package():
    from importlib import resources

    root = resources.files("semtrack.configs")
    assert {"paper", "particle", "hybrid"} <= set(preset_names())
    for name in preset_names():
        assert root.joinpath(f"{name}.yaml").is_file()
        load_config(name)  # every preset is valid against the schema
    assert not list((ROOT / "configs").glob("*.yaml")), "presets live in semtrack/configs/"
    readme = (ROOT / "configs" / "README.md").read_text()
    assert "semtrack/configs/" in readme and "--config configs/mine.yaml" in readme
    assert '"semtrack.configs" = ["*.yaml"]' in (ROOT / "pyproject.toml").read_text()


def test_a_users_file_and_the_version_check(tmp_path):
    mine = tmp_path / "mine.yaml"
    mine.write_text("version: 1\ntracker:\n  method: particle\n  particle: {max_particles: 900}\n")
    assert load_config(mine).tracker.particle.max_particles == 900
    mine.write_text("version: 2\ntracker: {method: particle}\n")
    with pytest.raises(ConfigError, match="preset version 2; this semtrack reads version 1"):
        load_config(mine)
    mine.write_text("tracker: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(mine)
    with pytest.raises(
        ConfigError, match=r"no config file or preset 'nope'; presets: heldout, hybrid, images, paper, particle, photo"
    ):
        load_config("nope")


# =========================================================================== one default each


def test_defaults_live_in_one_constant_each():
    from semtrack.localize import LocalizerConf
    from semtrack.localize.sensor import SensorConf
    from semtrack.rays import bank, cast

    assert LocalizerConf().max_range == SensorConf().max_range == cast.DEFAULT_MAX_RANGE == 15.0
    assert LocalizerConf().door_min_dist == cast.DEFAULT_DOOR_MIN_DIST == 0.6
    assert LocalizerConf().resolution == bank.DEFAULT_RESOLUTION == 0.1
    assert LocalizerConf().heading_step_deg == bank.DEFAULT_HEADING_STEP_DEG == 10.0
    assert default("localizer.resolution") == 0.1 and default("tracker.method") == "histogram"
    assert default("tracker.particle.max_particles") == 2000
    with pytest.raises(ConfigError, match="localizer.nope: no such setting"):
        default("localizer.nope")
    # no literal 15 m / 0.6 m / 0.1 m / 10 deg default is written out again
    pattern = re.compile(
        r"(max_range|door_min_dist|resolution|heading_step_deg)(: float)? ?= ?(15\.0|0\.6|0\.1|10\.0)\b"
    )
    for path in (ROOT / "semtrack").rglob("*.py"):
        if path.name not in ("cast.py", "bank.py"):
            text = path.read_text()
            if path.name == "walk.py":  # WalkConf.resolution: the walk planner's own grid, another setting
                text = text.replace("    resolution: float = 0.1\n", "", 1)
            assert not pattern.search(text), path
    cli = "".join(DATASET_COMMANDS_START.split(p.read_text())[0] for p in (ROOT / "semtrack" / "cli").glob("*.py"))
    assert not re.search(r"default=(15\.0|0\.6|0\.1|10\.0|80\.0|40)\b", cli)
    assert "build_raybank(plan, 0.1, 10.0)" not in cli


def _actions(parser, prefix=""):
    """(command, parser) of every leaf command, nested ones (``eval single``) included."""
    import argparse

    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        if any(isinstance(a, argparse._SubParsersAction) for a in p._actions):
            yield from _actions(p, f"{prefix}{name} ")
        else:
            yield f"{prefix}{name}", p


#: ``semtrack dataset make|stats`` are being built (``semtrack.render.dataset``); until they read
#: the ``render`` section, they are left out of the two checks here.
DATASET_COMMANDS = {"dataset make", "dataset stats"}
DATASET_COMMANDS_START = re.compile(r'sub\.add_parser\(\s*"dataset"')


def test_every_command_that_reads_settings_takes_config_and_set():
    names = {name for name, _ in _actions(build_parser())}
    assert {"raybank", "cast", "show", "eval single", "eval track", "record", "replay", "demo", "render"} <= names
    # commands that read no settings: plans in and out, and the networks (their settings live in
    # the checkpoint)
    no_settings = {"generate-house", "import", "predict", "eval-nets", "adapt"} | DATASET_COMMANDS
    for name, p in _actions(build_parser()):
        dests = {a.dest for a in p._actions}
        if name in no_settings:
            continue
        assert {"config", "set"} <= dests, f"{name} lacks --config / --set"
        assert "overrides" not in dests, f"{name} still takes positional overrides"
        for a in p._actions:
            if getattr(a, "conf_key", None):
                assert a.default is None, f"{name} {a.option_strings}: default repeats the dataclass's"
                default(a.conf_key)  # names a real setting


def test_setting_flags_are_sugar_for_set():
    args = build_parser().parse_args(
        ["raybank", "p.json", "--resolution", "0.2", "--set", "localizer.max_range=9", "--heading-step", "5"]
    )
    assert config_overrides(args) == [
        "localizer.max_range=9",
        "localizer.resolution=0.2",
        "localizer.heading_step_deg=5.0",
    ]
    args = build_parser().parse_args(
        ["replay", "in.mcap", "-o", "o.mcap", "--odom-topic", "/odom2", "--belief-every", "0"]
    )
    assert config_overrides(args) == ['input.odometry_topic="/odom2"', "output.belief_every=0"]


def test_help_shows_the_dataclass_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["raybank", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "cell size, metres (default: 0.1; same as --set localizer.resolution=...)" in text
    assert "(default: 15.0; same as --set localizer.max_range=...)" in text


def test_eval_track_takes_no_positional_overrides(capsys):
    with pytest.raises(SystemExit):
        main(["eval", "track", "--walks", "1", "tracker.method=particle"])
    assert "unrecognized arguments: tracker.method=particle" in capsys.readouterr().err


# =========================================================================== --set on each command


@pytest.fixture()
def plan_file(tmp_path, monkeypatch):
    monkeypatch.setenv("SEMTRACK_CACHE", str(tmp_path / "cache"))
    path = tmp_path / "plan.json"
    save_floorplan(two_room_floorplan(), path)
    return path


def test_bad_set_fails_every_command_in_one_line(plan_file, tmp_path, capsys):
    rec = tmp_path / "x.mcap"
    commands = [
        ["raybank", str(plan_file)],
        ["cast", str(plan_file), "--pose", "1", "1", "0"],
        ["show", str(plan_file), "-o", str(tmp_path / "p.png")],
        ["eval", "single", "--homes", "1", "--poses", "1", "--no-progress"],
        ["eval", "track", "--walks", "1", "--frames", "3", "--no-progress"],
        ["record", "--plan", str(plan_file), "--frames", "3", "-o", str(rec)],
        ["replay", str(ROOT / "logs" / "sample_walk.mcap"), "-o", str(tmp_path / "o.mcap"), "--no-progress"],
        ["render", str(plan_file), "--pose", "1", "1", "0", "-o", str(tmp_path / "v.png")],
        ["demo", "-o", str(tmp_path / "demo")],
    ]
    for cmd in commands:
        assert main(cmd + ["--set", "localizer.nope=1"]) == 1, cmd
        err = capsys.readouterr().err.strip().splitlines()
        assert err[-1].startswith(f"semtrack {cmd[0]}: error: localizer: unknown key(s) nope"), (cmd, err)
        assert main(cmd + ["--config", "no-such-preset"]) == 1, cmd
        assert "no config file or preset 'no-such-preset'" in capsys.readouterr().err
    assert not rec.exists()


def test_set_reaches_raybank_cast_and_show(plan_file, tmp_path, capsys):
    assert main(["raybank", str(plan_file), "--set", "localizer.resolution=0.25", "--heading-step", "30"]) == 0
    out = capsys.readouterr().out
    assert "-g25cm-h12-r15m.npz" in out, out
    assert (
        main(
            [
                "cast",
                str(plan_file),
                "--pose",
                "1",
                "1",
                "0",
                "--rays",
                "5",
                "--json",
                "--set",
                "localizer.max_range=0.5",
                "--set",
                "sensor.fov_deg=40",
            ]
        )
        == 0
    )
    res = json.loads(capsys.readouterr().out)
    assert all(r["depth"] <= 0.5 for r in res["rays"])
    angles = [r["angle"] for r in res["rays"]]
    assert max(angles) - min(angles) == pytest.approx(np.deg2rad(40))
    assert res["provenance"]["config"]["localizer"]["max_range"] == 0.5
    assert (
        main(
            [
                "show",
                str(plan_file),
                "-o",
                str(tmp_path / "p.png"),
                "--pose",
                "1",
                "1",
                "0",
                "--set",
                "sensor.num_rays=7",
            ]
        )
        == 0
    )
    assert (tmp_path / "p.png").stat().st_size > 1000


def test_set_reaches_render(plan_file, tmp_path, capsys):
    js = tmp_path / "v.json"
    assert (
        main(
            [
                "render",
                str(plan_file),
                "--pose",
                "1",
                "1",
                "0",
                "-o",
                str(tmp_path / "v.png"),
                "--json",
                str(js),
                "--set",
                "render.camera.width=64",
                "--set",
                "render.camera.height=48",
                "--fov",
                "60",
            ]
        )
        == 0
    )
    assert ": 64x48, room " in capsys.readouterr().out
    doc = json.loads(js.read_text())
    camera = doc["provenance"]["config"]["render"]["camera"]
    assert (camera["width"], camera["height"], camera["hfov_deg"]) == (64, 48, 60.0)
    assert (
        main(
            [
                "render",
                str(plan_file),
                "--pose",
                "1",
                "1",
                "0",
                "-o",
                str(tmp_path / "w.png"),
                "--set",
                "render.camera.hfov_deg=500",
            ]
        )
        == 1
    )
    assert "render.camera.hfov_deg: must be in [10, 140] degrees" in capsys.readouterr().err


def test_set_reaches_eval_single(tmp_path, capsys):
    path = tmp_path / "s.json"
    assert (
        main(
            [
                "eval",
                "single",
                "--homes",
                "1",
                "--poses",
                "2",
                "--seed",
                "5",
                "--no-progress",
                "--json",
                str(path),
                "--cache-dir",
                str(tmp_path / "c"),
                "--config",
                "paper",
                "--set",
                "localizer.semantic_score=mismatch",
                "--set",
                "sensor.exact=true",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "fusion linear, semantic score mismatch" in out and "sensor oracle" in out
    table = json.loads(path.read_text())
    prov = table.pop("provenance")
    assert prov["seed"] == 5 and prov["config"]["localizer"]["semantic_score"] == "mismatch"
    assert prov["config"]["sensor"]["exact"] is True
    assert "fused+room+refine" in table


def test_set_reaches_record_and_replay(plan_file, tmp_path, capsys):
    from semtrack.runs import read_input

    rec, out, js = tmp_path / "w.mcap", tmp_path / "o.mcap", tmp_path / "m.json"
    assert (
        main(
            [
                "record",
                "--plan",
                str(plan_file),
                "--frames",
                "6",
                "--seed",
                "2",
                "-o",
                str(rec),
                "--set",
                "walk.frame_dt_s=1.0",
            ]
        )
        == 0
    )
    stamps = [f.stamp_ns for f in read_input(rec).frames]
    assert np.diff(stamps).min() == pytest.approx(1e9, rel=1e-6)
    assert (
        main(
            [
                "replay",
                str(rec),
                "-o",
                str(out),
                "--json",
                str(js),
                "--no-progress",
                "--config",
                "particle",
                "--set",
                "tracker.particle.max_particles=600",
                "--set",
                "tracker.smoothing=false",
                "--belief-every",
                "0",
            ]
        )
        == 0
    )
    metrics = json.loads(js.read_text())
    assert metrics["method"] == "particle"
    conf = metrics["provenance"]["config"]
    assert conf["tracker"]["particle"]["max_particles"] == 600 and conf["tracker"]["smoothing"] is False
    assert conf["output"]["belief_every"] == 0
