"""Nothing breaks, nothing is lost, the user sees what happens (issue 24), class by class: the
one output rule (``cli.check_output``), ``--set`` ranges declared by the owning dataclass,
angles, plans that cannot be a building, training on too little data or to a NaN loss, batch
replay skipping its own outputs, and signals (SIGINT / SIGTERM, once and twice) ending replay
and ``dataset make`` with workers and ``train`` cleanly. The fuzz test over the same cases is
tests/test_fuzz.py."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from builders import run_cli
from semtrack.cli import main
from semtrack.floorplan.generator import generate_house
from semtrack.floorplan.io import floorplan_to_dict, save_floorplan


def _one_error(rc, err, code=1):
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert rc == code and len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    root = tmp_path_factory.mktemp("harden")
    plan = root / "plan.json"
    save_floorplan(generate_house(3), plan)
    return root, plan


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """A tiny dataset: 3 homes of 4 views (one home per split), 64x36."""
    root = tmp_path_factory.mktemp("ds") / "ds"
    assert main(["dataset", "make", "--homes", "3", "--views", "4", "--size", "64x36", "-o", str(root)]) == 0
    return root


# ------------------------------------------------------------------ 1. one rule for outputs


def test_an_output_never_replaces_a_file_an_input_names_even_with_force(tmp_path, capsys):
    """A ROS map's YAML names its image: ``-o depot.pgm --force`` must not replace it."""
    from PIL import Image

    Image.new("L", (20, 20), 254).save(tmp_path / "depot.pgm")
    (tmp_path / "depot.yaml").write_text("image: depot.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    before = (tmp_path / "depot.pgm").read_bytes()
    argv = ["import", "rosmap", tmp_path / "depot.yaml", "-o", tmp_path / "depot.pgm", "--force"]
    line = _one_error(*run_cli(argv, capsys)[::2])
    assert "part of the input" in line and "even with --force" in line
    assert (tmp_path / "depot.pgm").read_bytes() == before


def test_an_output_never_replaces_a_file_of_an_input_folder(dataset, capsys):
    shard, manifest = sorted(dataset.glob("shard-*.npz"))[0], dataset / "manifest.json"
    before = {p: p.read_bytes() for p in (shard, manifest)}
    for argv in (
        ["dataset", "stats", dataset, "--json", shard, "--force"],
        ["eval-nets", "--data", dataset, "--json", manifest, "--force"],
    ):
        assert "part of the input" in _one_error(*run_cli(argv, capsys)[::2])
    assert {p: p.read_bytes() for p in before} == before


@pytest.mark.parametrize(
    "argv",
    [
        ["show", "{plan}", "-o", "{old}"],
        ["generate-house", "-o", "{old}"],
        ["cast", "{plan}", "--pose", "1", "1", "0"],  # a command without outputs: runs (control)
        ["demo", "-o", "{folder}"],
        ["eval", "single", "--homes", "1", "--poses", "1", "--json", "{old}"],
        ["replay", "{old}", "-o", "{folder}/r.mcap", "--json", "{old2}"],
        ["dataset", "stats", "{folder}", "--json", "{old}"],
        ["predict", "x.png", "--json", "{old}"],
    ],
)
def test_an_existing_output_needs_force_in_every_command(world, tmp_path, argv, capsys):
    root, plan = world
    old, old2, folder = tmp_path / "old.png", tmp_path / "old2.json", tmp_path / "demo"
    folder.mkdir()
    (folder / "summary.json").write_text("{}")  # an earlier demo's
    for p in (old, old2):
        p.write_bytes(b"the user's")
    argv = [a.format(plan=plan, old=old, old2=old2, folder=folder) for a in argv]
    rc, out, err = run_cli(argv, capsys)
    if argv[0] == "cast":
        assert rc == 0
        return
    assert "exists; pass --force" in _one_error(rc, err)
    assert old.read_bytes() == old2.read_bytes() == b"the user's" and (folder / "summary.json").read_text() == "{}"


def test_show_with_force_replaces_its_output(world, tmp_path, capsys):
    _, plan = world
    out = tmp_path / "p.png"
    out.write_bytes(b"old")
    rc, _, err = run_cli(["show", plan, "-o", out, "--force"], capsys)
    assert rc == 0, err
    assert out.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    "argv",
    [
        ["generate-house", "--seed", "2", "-o", "{bad}/g.json"],
        ["show", "{plan}", "-o", "{bad}/p.png"],
        ["record", "--seed", "1", "--frames", "3", "-o", "{bad}/w.mcap"],
        ["import", "r2v", "{plan}", "-o", "{bad}/i.json"],
        ["eval", "single", "--homes", "1", "--poses", "1", "--json", "{bad}/e.json"],
        ["dataset", "make", "--homes", "1", "--views", "1", "-o", "{bad}/ds"],
        ["train", "--data", "render", "-o", "{bad}/run"],
        ["demo", "-o", "{bad}/demo"],
    ],
)
@pytest.mark.parametrize("where", ["/proc", "file"])
def test_an_unwritable_output_is_one_line_naming_it(world, tmp_path, argv, where, capsys):
    root, plan = world
    bad = "/proc" if where == "/proc" else str(tmp_path / "a_file")
    Path(tmp_path / "a_file").write_text("x")
    argv = [a.format(plan=plan, bad=bad) for a in argv]
    line = _one_error(*run_cli(argv, capsys)[::2])
    assert "cannot write output" in line and bad in line
    assert not list(tmp_path.glob(".*.tmp"))


def test_a_cache_dir_that_is_not_a_folder_is_an_error_before_any_work(world, tmp_path, monkeypatch, capsys):
    _, plan = world
    before = plan.read_bytes()
    rc, _, err = run_cli(["raybank", plan, "--cache-dir", plan], capsys)
    assert "cache dir" in _one_error(rc, err) and "is not a folder" in err and plan.read_bytes() == before
    monkeypatch.setenv("SEMTRACK_CACHE", str(plan))
    for argv in (
        ["eval", "single", "--homes", "1", "--poses", "1"],
        ["replay", tmp_path / "none.mcap", "-o", tmp_path / "o.mcap"],
        ["localize", plan, tmp_path / "none.png"],
    ):
        assert "cache dir" in _one_error(*run_cli(argv, capsys)[::2])  # not "no such recording"
    monkeypatch.setenv("SEMTRACK_CACHE", "/proc/semtrack")
    assert "cache dir" in _one_error(*run_cli(["raybank", plan], capsys)[::2])


# ------------------------------------------------------------------ 2. --set ranges


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("walk.speed_max", "0", "walk.speed_max: must be a positive number"),
        ("walk.speed_min", "2", "walk.speed_max: must be at least speed_min"),
        ("walk.frame_dt_s", "0", "walk.frame_dt_s: must be a positive number"),
        ("walk.pause_s", "[2, 1]", "walk.pause_s: must not be reversed"),
        ("sensor.num_rays", "-3", "sensor.num_rays: must be a positive integer"),
        ("sensor.outlier_fraction", "2", "sensor.outlier_fraction: must be a probability in [0, 1]"),
        ("sensor.fov_deg", "nan", "sensor.fov_deg: must be a finite number"),
        ("sensor.fov_deg", "1e-9", None),  # YAML 1.1 reads it as text: a number all the same
        ("drift.trans_noise", "-1", "drift.trans_noise: must be a non-negative number"),
        ("output.belief_every", "-1", "output.belief_every: must be a non-negative integer, got -1"),
        ("input.frame_interval_s", "-1", "input.frame_interval_s: must be an interval"),
        ("localizer.resolution", "0", "localizer.resolution: must be a cell size"),
    ],
)
def test_every_set_value_is_range_checked_by_its_dataclass(key, value, message):
    from semtrack.config import load_config
    from semtrack.errors import ConfigError

    if message is None:
        load_config(None, [f"{key}={value}"])
        return
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_config(None, [f"{key}={value}"])


def test_a_setting_without_a_declared_range_keeps_the_sign_of_its_default():
    """Every numeric setting is checked: one without a ``RANGES`` entry whose default is
    positive (a sigma, a count, a temperature) is never negative; a ``SIGNED`` one may be."""
    from semtrack.config import load_config
    from semtrack.errors import ConfigError

    for key in ("tracker.particle.motion.alpha1", "tracker.smoother.max_iterations", "localizer.door_min_dist"):
        with pytest.raises(ConfigError, match=f"{key}: must be a non-negative"):
            load_config(None, [f"{key}=-1"])
    load_config(None, ["tracker.particle.lost_log_evidence=-2", "tracker.histogram.lost_log_evidence=-3"])


@pytest.mark.parametrize(
    "argv, flag, key, value",
    [
        (["replay", "in.mcap", "-o", "o.mcap"], "--belief-every", "output.belief_every", "-1"),
        (["show", "P", "-o", "o.png", "--pose", "1", "1", "0"], "--rays", "sensor.num_rays", "-3"),
        (["cast", "P", "--pose", "1", "1", "0"], "--fov", "sensor.fov_deg", "0"),
        (["raybank", "P"], "--resolution", "localizer.resolution", "0.001"),
    ],
)
def test_a_flag_and_its_set_key_give_one_message(world, argv, flag, key, value, capsys):
    """The flag is sugar for --set: the same range, the same words (exit 2 for the flag, as a
    usage error; exit 1 for --set, as a configuration error)."""
    _, plan = world
    argv = [str(plan) if a == "P" else a for a in argv]
    rc, _, err = run_cli(argv + [flag, value], capsys)
    flag_line = _one_error(rc, err, 2)
    rc, _, err = run_cli(argv + ["--set", f"{key}={value}"], capsys)
    set_line = _one_error(rc, err, 1)
    detail = flag_line.split(f"argument {flag}: ", 1)[1].split(" (see ")[0]
    assert set_line.endswith(f"{key}: {detail}") or set_line.endswith(
        f"{key}: {detail.replace(value, str(float(value)))}"
    )


# ------------------------------------------------------------------ 3. angles


def test_headings_are_wrapped_on_input(world, capsys):
    _, plan = world
    rc, out, err = run_cli(["cast", plan, "--pose", "2", "2", "1e300", "--rays", "5", "--fov", "60", "--json"], capsys)
    assert rc == 0, err
    angles = [r["angle"] for r in json.loads(out)["rays"]]
    assert all(-math.pi - math.radians(30) <= a <= math.pi + math.radians(30) for a in angles)
    rc, out, _ = run_cli(["cast", plan, "--pose", "2", "2", str(3 * math.pi), "--json"], capsys)
    assert math.isclose(json.loads(out)["rays"][0]["angle"], -math.pi)  # [-pi, pi): pi is -pi
    from semtrack.cli import build_parser

    ns = build_parser().parse_args(["localize", "p", "i", "--truth", "1", "2", "7", "--truth", "1", "2", "-7"])
    assert [t[2] for t in ns.truth] == pytest.approx([7 - 2 * math.pi, -7 + 2 * math.pi])


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--pose", "-inf", "2", "0"], "--pose: must be a finite number, got -inf"),
        (["--pose", "1", "-nan", "0"], "--pose: must be a finite number"),
        (["--pose", "1", "2", "0", "--fov", "0"], "--fov: must be an angle in (0, 360] degrees, got 0"),
        (["--pose", "1", "2", "0", "--fov", "-1e-9"], "--fov: must be an angle in (0, 360] degrees"),
    ],
)
def test_angle_and_number_errors_say_what_they_expect(world, argv, message, capsys):
    _, plan = world
    line = _one_error(*run_cli(["cast", plan, *argv], capsys)[::2], code=2)
    assert message in line


def test_a_tiny_field_of_view_is_a_field_of_view(world, capsys):
    _, plan = world
    rc, out, err = run_cli(["cast", plan, "--pose", "2", "1.5", "0", "--fov", "1e-9", "--rays", "3"], capsys)
    assert rc == 0 and "expected a number" not in err


# ------------------------------------------------------------------ 4. plans that cannot be a building


def _plan(tmp_path, edit):
    d = floorplan_to_dict(generate_house(3))
    edit(d)
    path = tmp_path / "p.json"
    path.write_text(json.dumps(d))
    return path


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d["rooms"][0].update(polygon=[[x + 99, y] for x, y in d["rooms"][0]["polygon"]]), "outside"),
        (lambda d: d["rooms"].append(dict(d["rooms"][0], name="again")), "the same polygon as rooms[0]"),
        (lambda d: d["rooms"].append(dict(d["rooms"][0], polygon=d["rooms"][0]["polygon"][::-1])), "the same polygon"),
    ],
)  # fmt: skip
def test_a_plan_that_cannot_be_a_building_is_refused_with_the_reason(tmp_path, edit, message, capsys):
    line = _one_error(*run_cli(["cast", _plan(tmp_path, edit), "--pose", "1", "1", "0"], capsys)[::2])
    assert message in line and "rooms[" in line


def test_overlapping_rooms_are_allowed(tmp_path, capsys):
    """The documented overlap rule: rooms may overlap (a point is in each); only a duplicate is refused."""

    def overlap(d):
        poly = d["rooms"][0]["polygon"]
        d["rooms"].append(dict(d["rooms"][0], name="alcove", polygon=[[x + 0.3, y] for x, y in poly][:3]))

    rc, _, err = run_cli(["cast", _plan(tmp_path, overlap), "--pose", "1", "1", "0"], capsys)
    assert rc == 0, err


# ------------------------------------------------------------------ 5. train on too little data, NaN loss


@pytest.mark.slow
def test_train_shrinks_a_batch_larger_than_the_data_and_says_so(dataset, tmp_path, capsys):
    out = tmp_path / "run"
    rc, _, err = run_cli(["train", "--data", dataset, "-o", out, "--epochs", "1", "--no-progress"], capsys)
    assert rc == 0, err
    assert "batch size 32 shrunk to 4: only 4 training views" in err and (out / "model.ckpt").exists()


@pytest.mark.slow
def test_a_nan_loss_stops_training_with_exit_1_and_no_model(dataset, tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["train", "--data", dataset, "-o", out, "--epochs", "3", "--no-progress", "--set", "train.lr=1e30"]
    rc, _, err = run_cli(argv, capsys)
    lines = [ln for ln in err.splitlines() if "error" in ln]
    assert rc == 1 and len(lines) == 1 and "loss is nan" in lines[0] and "Traceback" not in err
    assert not (out / "model.ckpt").exists()


# ------------------------------------------------------------------ 8. batch replay and its own outputs


@pytest.mark.slow
def test_batch_replay_skips_its_own_outputs(tmp_path, monkeypatch, capsys):
    """The README's examples in order: one replay into logs/, then 'logs/*.mcap' into replays/."""
    from semtrack.runs import record

    monkeypatch.setenv("SEMTRACK_CACHE", str(tmp_path / "cache"))
    logs = tmp_path / "logs"
    for seed in (1, 2):
        record(logs / f"w{seed}.mcap", plan=generate_house(3), seed=seed, num_frames=4)
    rc, _, err = run_cli(["replay", logs / "w1.mcap", "-o", logs / "w1.replay.mcap", "--no-progress"], capsys)
    assert rc == 0, err
    rc, out, err = run_cli(["replay", f"{logs}/*.mcap", "-o", f"{tmp_path}/replays/", "--no-progress"], capsys)
    assert rc == 0, err
    assert "replayed 2 of 2 recordings" in out and "skipped 1 replay output" in err
    assert sorted(p.name for p in (tmp_path / "replays").glob("*.mcap")) == ["w1.replay.mcap", "w2.replay.mcap"]


# ------------------------------------------------------------------ 6. signals


def _temporaries(root: Path) -> list[Path]:
    return [p for p in root.rglob("*") if p.name.endswith(".tmp")]


@pytest.fixture(scope="module")
def signal_world(tmp_path_factory, dataset):
    """Recordings for a batch replay that takes seconds with two workers."""
    from semtrack.runs import record

    root = tmp_path_factory.mktemp("signals")
    for seed in range(1, 7):
        record(root / "logs" / f"w{seed}.mcap", plan=generate_house(seed), seed=seed, num_frames=400)
    return root, dataset


def _command(kind: str, root: Path, data: Path, out: Path) -> tuple[list[str], Path]:
    """(argv, the file whose appearance says the work has started)."""
    if kind == "replay":
        return ["replay", f"{root}/logs/*.mcap", "-o", f"{out}/", "--workers", "2"], out
    if kind == "dataset":
        argv = ["dataset", "make", "--homes", "40", "--views", "30", "--size", "64x36", "-o", str(out)]
        return argv + ["--workers", "2"], out / "shard-00000.npz"
    argv = ["train", "--data", str(data), "-o", str(out), "--epochs", "100000", "--no-progress"]
    return argv, out / "run.json"


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["replay", "dataset", "train"])
@pytest.mark.parametrize(
    "signum, times", [(signal.SIGINT, 1), (signal.SIGINT, 2), (signal.SIGTERM, 1), (signal.SIGTERM, 2)]
)
def test_a_signal_ends_the_command_and_its_workers_cleanly(signal_world, tmp_path, kind, signum, times):
    """Ctrl-C (SIGINT to the whole process group, as a terminal sends it) or SIGTERM (to the
    command), once, or twice 30 ms apart: exit 130 / 143, no traceback, no temporary file,
    finished outputs (shards) kept and whole, no worker left."""
    root, data = signal_world
    out = tmp_path / "out"
    argv, started = _command(kind, root, data, out)
    env = dict(os.environ, SEMTRACK_CACHE=str(tmp_path / "cache"))
    code = "import sys; from semtrack.cli import main; sys.exit(main())"
    proc = subprocess.Popen(
        [sys.executable, "-c", code, *argv], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True,
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while not (started.exists() and (kind != "replay" or list(out.glob("*.replay.mcap")))):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the work never started"
        time.sleep(0.05)
    time.sleep(0.3)  # into the middle of the work
    for _ in range(times):
        if signum == signal.SIGINT:
            os.killpg(proc.pid, signum)  # the terminal's Ctrl-C reaches every process of the group
        else:
            proc.send_signal(signum)
        time.sleep(0.03)
    kept = sorted(out.glob("shard-*.npz")) if kind == "dataset" else []
    try:
        _, err = proc.communicate(timeout=60)
    finally:  # a command that hangs fails the test and is not left running
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == (130 if signum == signal.SIGINT else 128 + signal.SIGTERM), err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert ("interrupted" if signum == signal.SIGINT else "terminated") in err
    assert _temporaries(tmp_path) == []
    with pytest.raises(ProcessLookupError):  # the workers went with the command
        os.killpg(proc.pid, 0)
    if kind == "dataset":
        import numpy as np

        assert kept and all(p.exists() for p in kept)
        for p in kept:
            with np.load(p) as z:
                assert len(z.files) > 0


# ------------------------------------------------------------------ 7. long work: memory first, then progress


def test_a_plan_too_large_for_the_memory_is_refused_before_any_work_with_the_estimate(world, monkeypatch, capsys):
    _, plan = world
    monkeypatch.setenv("SEMTRACK_MAX_MEMORY_GB", "0.001")
    monkeypatch.setenv("SEMTRACK_CACHE", str(plan.parent / "cache_mem"))
    t0 = time.perf_counter()
    line = _one_error(*run_cli(["raybank", plan], capsys)[::2])
    assert "its ray bank would need about" in line and "GB, over the 0.0 GB allowed" in line
    assert time.perf_counter() - t0 < 2.0 and not (plan.parent / "cache_mem").exists()
    from semtrack.errors import SemtrackError
    from semtrack.localize.localizer import Localizer

    with pytest.raises(SemtrackError, match="the localizer's ray bank and score volumes would need"):
        Localizer(generate_house(3), cache_dir=False)
    monkeypatch.setenv("SEMTRACK_MAX_MEMORY_GB", "lots")
    assert "expected a number of GB" in _one_error(*run_cli(["raybank", plan], capsys)[::2])


def test_a_long_bank_build_shows_progress_within_2_s(monkeypatch, capsys):
    """A build that takes seconds (here slowed down) shows its bar after one second, unasked."""
    from semtrack.rays import bank
    from semtrack.rays.cast import RayCaster

    real = RayCaster.cast_headings

    def slow(self, *a, **k):
        time.sleep(0.6)
        return real(self, *a, **k)

    monkeypatch.setattr(RayCaster, "cast_headings", slow)
    t0 = time.perf_counter()
    bank.build_raybank(generate_house(3), 0.1, 10.0, cache_dir=False)
    assert time.perf_counter() - t0 > 2.0
    err = capsys.readouterr().err
    assert "ray bank:" in err
    monkeypatch.setattr(RayCaster, "cast_headings", real)
    bank.build_raybank(generate_house(3), 0.1, 10.0, cache_dir=False, progress=False)
    assert "ray bank:" not in capsys.readouterr().err


# ------------------------------------------------------------------ 9. pictures a user can read


@pytest.fixture
def figures(monkeypatch):
    """The figures ``viz`` and ``eval.track`` save, kept (and drawn) instead of written."""
    from matplotlib.figure import Figure

    kept: list = []
    real = Figure.savefig

    def keep(self, fname, *args, **kwargs):
        kept.append(self)
        return real(self, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", keep)
    return kept


def _inside(inner, outer) -> bool:
    return (
        inner.x0 >= outer.x0 - 1 and inner.x1 <= outer.x1 + 1 and inner.y0 >= outer.y0 - 1 and inner.y1 <= outer.y1 + 1
    )


@pytest.mark.slow
def test_track_png_legends_in_panels_colour_bar_and_distinct_styles(tmp_path, figures, monkeypatch):
    from semtrack.eval.track import evaluate_tracking, plot_walk

    monkeypatch.setenv("SEMTRACK_CACHE", str(tmp_path / "cache"))
    _, runs = evaluate_tracking(1, 12, plans=[generate_house(3)], seed=1, progress=False, keep_runs=1)
    plot_walk(runs[0], tmp_path / "track.png")
    (fig,) = figures
    renderer = fig.canvas.get_renderer()
    panels = [a for a in fig.axes if a.get_title()]
    assert [a.get_title().split(",")[0] for a in panels] == ["trajectories", "histogram belief", "histogram belief"]
    for ax in panels:
        legend = ax.get_legend()
        assert legend is not None and _inside(legend.get_window_extent(renderer), ax.get_window_extent(renderer))
    bars = [a for a in fig.axes if a not in panels]
    assert len(bars) == 1 and "belief" in bars[0].get_ylabel()
    styles = {ln.get_label(): (ln.get_linestyle(), ln.get_marker()) for ln in panels[0].get_lines()}
    methods = ["single", "histogram", "particle", "particle+smoothing"]
    assert len({styles[m] for m in methods}) == 4


def test_camera_png_ray_charts_say_predicted_with_a_class_legend(tmp_path, figures):
    import numpy as np

    from semtrack.viz import save_camera_walk_figure

    plan = generate_house(3)
    track = np.array([[1.0, 1.0, 0.0], [2.0, 1.5, 0.3]])
    frame = (np.zeros((18, 32, 3), np.uint8), np.linspace(1, 3, 40), np.arange(40) % 3)
    save_camera_walk_figure(plan, tmp_path / "camera.png", track, track, [frame, frame], title="t")
    (fig,) = figures
    titles = [a.get_title(loc="left") for a in fig.axes]
    assert titles.count("predicted rays, left to right") == 2
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == [f"predicted ray: {c}" for c in ("wall", "window", "door")]
    save_camera_walk_figure(plan, tmp_path / "true.png", track, track, [frame], rays="true")
    assert "true rays, left to right" in [a.get_title(loc="left") for a in figures[1].axes]


def test_plan_png_ray_colours_in_the_legend_and_labels_above_the_fan(tmp_path, figures):
    import numpy as np

    from semtrack.viz import save_plan_figure

    plan = generate_house(3)
    save_plan_figure(plan, tmp_path / "plan.png", (2.0, 1.5, 0.0), np.linspace(-0.7, 0.7, 40))
    (fig,) = figures
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[:4] == ["wall", "window", "open door", "closed door"] and "ray to a wall" in labels
    fan = max(c.get_zorder() for c in ax.collections)
    rooms = [t for t in ax.texts if t.get_text() in {r.type.replace("_", " ") for r in plan.rooms}]
    assert rooms and all(t.get_zorder() > fan for t in rooms)


@pytest.mark.slow
def test_predict_reports_the_warm_up_apart(tmp_path, capsys):
    from PIL import Image

    Image.new("RGB", (160, 90), (120, 110, 100)).save(tmp_path / "a.png")
    rc, out, err = run_cli(["predict", tmp_path / "a.png", tmp_path / "a.png", "--json"], capsys)
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["warmup_ms"] > 0 and doc["ms_per_image"] > 0


def test_a_long_volume_is_announced_before_the_first_frame(monkeypatch, caplog, tmp_path):
    import logging

    from builders import box_floorplan
    from semtrack.localize import localizer as L

    plan = box_floorplan(6.0, 5.0)
    with caplog.at_level(logging.WARNING, logger="semtrack.localize.localizer"):
        L.Localizer(plan, cache_dir=tmp_path)
    assert "a frame's volume" not in caplog.text  # a room: no notice
    monkeypatch.setattr(L, "VOLUME_ENTRIES_PER_S", 1e3)  # as if this machine scored 1,000 entries a second
    with caplog.at_level(logging.WARNING, logger="semtrack.localize.localizer"):
        L.Localizer(plan, cache_dir=tmp_path)
    assert "a frame's volume is" in caplog.text and "s a frame on one core" in caplog.text


@pytest.mark.slow
def test_a_swallowed_interrupt_still_ends_the_command(tmp_path):
    """A library that catches the interrupt (here: everything, in a loop) cannot keep the
    command alive: the watchdog ends it FORCED_EXIT_S after the signal, exit 143, no traceback."""
    code = (
        "import sys, time\n"
        "import semtrack.cli as cli\n"
        "import semtrack.floorplan.generator as g\n"
        "cli.FORCED_EXIT_S = 1.0\n"
        "def stubborn(*a, **k):\n"
        "    open(sys.argv[1] + '.started', 'w').close()\n"
        "    while True:\n"
        "        try:\n"
        "            time.sleep(0.01)\n"
        "        except BaseException:\n"
        "            pass\n"
        "g.generate_house = stubborn\n"
        "sys.exit(cli.main(['generate-house', '--seed', '1', '-o', sys.argv[1]]))\n"
    )
    out = tmp_path / "plan.json"
    proc = subprocess.Popen([sys.executable, "-c", code, str(out)], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not Path(str(out) + ".started").exists():
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    time.sleep(0.03)
    proc.send_signal(signal.SIGTERM)
    try:
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "terminated (SIGTERM)" in err and "ended 1 s after the signal" in err and "Traceback" not in err
    assert not out.exists() and _temporaries(tmp_path) == []


def test_an_in_process_run_cancels_its_watchdog(tmp_path, monkeypatch):
    """main() returns after a signal: its watchdog must not end the caller's process later."""
    import threading

    import semtrack.floorplan.generator as g
    from semtrack import cli

    def signalled(*a, **k):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler raises here

    monkeypatch.setattr(g, "generate_house", signalled)
    previous = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    try:
        assert cli.main(["generate-house", "--seed", "1", "-o", str(tmp_path / "p.json")]) == 128 + signal.SIGTERM
    finally:
        signal.signal(signal.SIGTERM, previous[0])
        signal.signal(signal.SIGINT, previous[1])
    assert cli._WATCHDOG == []
    time.sleep(0.2)
    timers = [t for t in threading.enumerate() if isinstance(t, threading.Timer) and t.is_alive()]
    assert timers == []
