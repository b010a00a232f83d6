"""A seeded fuzz test over the CLI's arguments and the plan format (issue 11, deliverable 6).

Valid argument lists of every command and a valid plan are mutated (numbers swapped for
negative, zero, NaN, infinite, huge or malformed ones; tokens dropped or repeated; an output
pointed at an input; plan fields deleted, retyped, inflated, nested, cut). Every run must exit 0,
or 1/2 with exactly one error line, never a traceback, never write NaN into a JSON it prints or
writes, never change an input file. Bounded: ``CASES`` argument lists and ``PLAN_CASES`` plans,
stopped early at ``TIME_LIMIT_S``. The counts are printed (``pytest -s``) and kept in
``FUZZ_COUNTS``.

Issue 24's cases (``ISSUE_24_CASES``: outputs that cannot be written, outputs onto inputs and
the files they name, existing outputs without ``--force``, ``--set`` ranges, angles, impossible
plans, memory limits, batch replay over its own outputs) run one by one with their expected
exit code and message; the counts the issue asks for are kept: cases, tracebacks, inputs
changed, existing outputs replaced without ``--force``, temporary files left (the random
argument lists count the last four too). Signals and training are in tests/test_hardening.py.

Commands that are cheap whatever their arguments (``cast``, ``show``, ``generate-house``,
``replay`` of a file that is no recording) run for real; the others (whose valid arguments may
ask for minutes of work) are parsed only, and their parsed numbers checked.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import random
import re
import time
from pathlib import Path

import pytest

from semtrack.cli import build_parser, main
from semtrack.floorplan.generator import generate_house
from semtrack.floorplan.io import floorplan_to_dict, save_floorplan

SEED = 20261215
CASES = 600
PLAN_CASES = 400
TIME_LIMIT_S = 50.0
#: Filled by the tests: inputs tried, exits by code, tracebacks.
FUZZ_COUNTS: dict[str, dict[str, int]] = {}

NUMBERS = [
    "-3", "0", "-0", "nan", "NaN", "inf", "-inf", "1e309", "400", "361", "-400", "1e-12", "1e12",
    "99999999999999999999", "abc", "", "0x10", "1.5", "3", "7", "2", "-1e-300", "1_000", " 5",
]  # fmt: skip
JUNK = [
    None, True, False, 0, -1, 1.5, -0.0, 1e308, float("nan"), float("inf"), 10**30, 2**64, -(2**63), "",
    "x", "x" * 300, [], {}, [1, 2, 3], [[0, 0]], [0, "a"], {"a": 1}, "door", "living_room",
]  # fmt: skip


def _runs(argv: list[str]) -> tuple[int, str, str]:
    """``semtrack argv`` in this process: (exit code, stdout, stderr); an exception that escapes
    ``main`` is a traceback and is returned as exit code -1 with its text."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:
            rc = exc.code if isinstance(exc.code, int) else 2
        except BaseException as exc:  # noqa: BLE001 - what the fuzz test exists to find
            import traceback

            return -1, out.getvalue(), "".join(traceback.format_exception(exc))
    return int(rc), out.getvalue(), err.getvalue()


def _no_nan(value: object) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(_no_nan(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return all(_no_nan(v) for v in value)
    return True


def _strict_json(text: str) -> object:
    def bad(name: str) -> object:
        raise ValueError(f"{name} in JSON output")

    return json.loads(text, parse_constant=bad)


OUTPUT_FLAGS = ("-o", "--output", "--json", "--plot", "--stats", "--poses", "--ros2", "--tum")


def _fingerprint(paths: list[Path]) -> dict[Path, bytes | None]:
    return {p: (p.read_bytes() if p.is_file() else None) for p in paths}


def _temporaries(root: Path) -> list[Path]:
    """Temporary files an atomic write left (``.NAME.XXXX.tmp``), anywhere under ``root``."""
    return [p for p in root.rglob("*.tmp") if p.is_file()]


def _reads(argv: list[str], inputs: list[Path]) -> list[Path]:
    """The files of ``inputs`` that ``argv`` names other than as an output."""
    named = {argv[i] for i in range(len(argv)) if i == 0 or argv[i - 1] not in OUTPUT_FLAGS}
    return [p for p in inputs if str(p) in named]


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    root = tmp_path_factory.mktemp("fuzz")
    plan = root / "plan.json"
    save_floorplan(generate_house(3), plan)
    rec = root / "rec.mcap"
    rec.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 64)  # a recording's magic, then nothing readable
    conf = root / "mine.yaml"
    conf.write_text("localizer: {}\n")
    from semtrack.runs import record

    record(root / "walk.mcap", plan=generate_house(3), seed=1, num_frames=6)  # a real, short recording
    return root, plan, rec, conf


def _bases(root: Path, plan: Path, rec: Path, conf: Path) -> list[tuple[bool, list[str]]]:
    """(run it for real, argv): valid argument lists of every command."""
    P, R, C = str(plan), str(rec), str(conf)
    o = str(root / "out")
    return [
        (True, ["cast", P, "--pose", "2", "1.5", "0.3", "--rays", "9", "--fov", "80", "--json"]),
        (True, ["cast", P, "--pose", "2", "1.5", "0", "--max-range", "10", "--rays", "3"]),
        (True, ["cast", P, "--pose", "1", "1", "3", "--json", "--config", C]),
        (True, ["show", P, "-o", o + ".png", "--pose", "2", "1.5", "0", "--rays", "5", "--fov", "60", "--force"]),
        (True, ["show", P, "-o", o + ".png", "--pose", "2", "1.5", "1e300", "--set", "sensor.num_rays=5"]),
        (True, ["generate-house", "--seed", "3", "--rooms", "4", "-o", o + ".json", "--force"]),
        (True, ["replay", R, "-o", o + ".mcap", "--json", o + ".metrics.json", "--belief-every", "5", "--force"]),
        (True, ["replay", R, "-o", o + ".mcap", "--tum", "--ros2", "--max-particles", "10", "--force"]),
        (True, ["replay", str(root / "walk.mcap"), "-o", o + ".mcap", "--json", o + ".metrics.json", "--force",
                "--no-progress", "--method", "particle", "--seed", "2", "--belief-every", "2"]),
        (False, ["raybank", P, "--resolution", "0.2", "--heading-step", "10", "--max-range", "15"]),
        (False, ["eval", "single", "--homes", "2", "--poses", "3", "--seed", "1", "--json", o + ".j", "--force"]),
        (False, ["eval", "track", "--walks", "1", "--frames", "10", "--workers", "2"]),
        (False, ["record", "--plan", P, "--seed", "1", "--frames", "5", "-o", o + ".rec.mcap", "--fps", "2"]),
        (False, ["record", "--plan", P, "--frames", "5", "-o", o + ".rec.mcap", "--set", "walk.speed_max=1.2",
                 "--set", "walk.frame_dt_s=0.5", "--set", "sensor.outlier_fraction=0.1", "--force"]),
        (False, ["record", "--seed", "1", "-o", o + ".rec.mcap", "--live", "9000", "--live-wait", "1"]),
        (False, ["render", P, "--pose", "1", "1", "0", "--height", "1.5", "--pitch", "5", "--size", "32x18",
                 "--roll", "2", "--fov", "70", "-o", o + ".v.png"]),
        (False, ["dataset", "make", "--homes", "2", "--views", "3", "-o", o + "_ds", "--workers", "1", "--fov", "80"]),
        (False, ["import", "r2v", P, "-o", o + ".i.json", "--scale", "0.01"]),
        (False, ["import", "ilc", P, "-o", o + ".i.mcap", "--frame-interval", "0.2"]),
        (False, ["localize", P, P, "--top-k", "3", "--truth", "1", "1", "0", "--threads", "1"]),
        (False, ["train", "--data", "render", "-o", o + "_run", "--epochs", "1", "--batch-size", "4", "--homes", "2",
                 "--views", "2", "--limit", "4"]),
        (False, ["demo", "-o", o + "_demo", "--seed", "2", "--frames", "10"]),
    ]  # fmt: skip


def _is_number(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


def _mutate_args(rng: random.Random, argv: list[str], inputs: list[str]) -> list[str]:
    argv = list(argv)
    for _ in range(rng.choice((1, 1, 1, 2, 3))):
        numeric = [i for i, t in enumerate(argv) if _is_number(t)]
        paths = [i for i, t in enumerate(argv) if i > 0 and argv[i - 1] in ("-o", "--json", "--plot", "--stats")]
        kind = rng.random()
        if numeric and kind < 0.6:
            argv[rng.choice(numeric)] = rng.choice(NUMBERS + [repr(rng.uniform(-1e3, 1e3)), str(rng.randint(-9, 99))])
        elif paths and kind < 0.75:  # an output onto an input or onto another output
            others = [argv[i] for i in paths]
            argv[rng.choice(paths)] = rng.choice(inputs + others)
        elif kind < 0.85 and len(argv) > 2:
            del argv[rng.randrange(1, len(argv))]
        elif kind < 0.95:
            i = rng.randrange(1, len(argv))
            argv.insert(i, argv[i])
        else:
            argv.insert(rng.randrange(1, len(argv) + 1), rng.choice(["--bogus", "-", "--", "--json", "--force"]))
    return argv


def _cheap(ns: object) -> bool:
    """Whether a parsed command line asks for little enough work to run it in the fuzz test."""
    g = vars(ns).get
    cmd = g("command")
    if g("live") is not None or (g("workers") or 1) > 1 or g("ray") is not None:
        return False
    if cmd == "raybank":
        return (g("resolution") or 0.1) >= 0.1 and (g("max_range") or 15) <= 20 and (g("heading_step") or 10) >= 10
    if cmd == "record":
        return g("frames") <= 20 and not g("images")
    if cmd == "eval":
        many = g("homes") if g("evaluation") == "single" else g("walks")
        size = g("poses") if g("evaluation") == "single" else g("frames")
        return many <= 2 and size <= 10 and not g("plans")
    if cmd == "render":
        w, h = g("size") or (64, 36)
        return w * h <= 64 * 36
    return cmd == "import"


def _check_parsed(ns: object) -> list[str]:
    """Numbers a parse let through that no command should see."""
    bad = []
    for k, v in vars(ns).items():
        if not _no_nan(v):
            bad.append(f"{k}={v!r}")
    return bad


def _count(counts: dict[str, int], key: str) -> None:
    counts[key] = counts.get(key, 0) + 1


_PROGRESS = re.compile(r"\d+%\|| \d+/\d+ \[")


def _check_run(argv, rc, out, err, written: list[Path], failures: list[str]) -> None:
    where = f"semtrack {' '.join(argv)}"
    if rc == -1 or "Traceback" in err:
        failures.append(f"{where}: traceback\n{err[-2000:]}")
        return
    if rc not in (0, 1, 2):
        failures.append(f"{where}: exit {rc}: {err[-300:]}")
    # progress bars (tqdm, on stderr) are not error lines; a batch replay names each failed input
    # on a line of its own ("semtrack: recording K (PATH) failed: ..."), its documented report
    lines = [ln for ln in err.replace("\r", "\n").splitlines() if ln.strip() and not _PROGRESS.search(ln)]
    if "replayed " in out and " recordings -> " in out:
        lines = [ln for ln in lines if not ln.startswith("semtrack: recording ")] or ["(batch)"]
    if rc in (1, 2) and len(lines) != 1:
        failures.append(f"{where}: exit {rc} with {len(lines)} error lines: {err[-500:]}")
    if rc == 0 and out.lstrip().startswith("{"):
        try:
            doc = _strict_json(out)
        except ValueError as exc:
            failures.append(f"{where}: stdout is not strict JSON ({exc})")
        else:
            rays = doc.get("rays", []) if isinstance(doc, dict) else []
            if any(r["depth"] < 0 for r in rays):
                failures.append(f"{where}: negative depth")
    for p in written:
        if p.suffix == ".json" and p.is_file():
            try:
                _strict_json(p.read_text())
            except ValueError as exc:
                failures.append(f"{where}: {p.name} holds {exc}")


def test_fuzz_cli_arguments(world, monkeypatch):
    root, plan, rec, conf = world
    monkeypatch.setenv("SEMTRACK_CACHE", str(root / "cache"))
    rng = random.Random(SEED)
    walk = root / "walk.mcap"
    inputs = [str(plan), str(rec), str(conf), str(walk)]
    bases = _bases(root, plan, rec, conf)
    counts: dict[str, int] = {}
    failures: list[str] = []
    parser = build_parser()
    t0 = time.perf_counter()
    for case in range(CASES):
        if time.perf_counter() - t0 > TIME_LIMIT_S:
            break
        run, base = bases[case % len(bases)] if case < len(bases) else rng.choice(bases)
        argv = base if case < len(bases) else _mutate_args(rng, base, inputs)
        world_files = [plan, rec, conf, walk]
        original = _fingerprint(world_files)
        reads = _reads(argv, world_files)
        outputs_before = _fingerprint([p for p in root.glob("out*") if p.is_file()])
        _count(counts, "inputs")
        if run:
            rc, out, err = _runs(argv)
            written = [root / n for n in ("out.json", "out.metrics.json")]
            _check_run(argv, rc, out, err, written, failures)
        else:
            e = io.StringIO()
            with contextlib.redirect_stderr(e), contextlib.redirect_stdout(io.StringIO()):
                try:
                    ns = parser.parse_args(argv)
                    rc = 0
                except SystemExit as exc:
                    rc = exc.code if isinstance(exc.code, int) else 2
                except BaseException as exc:  # noqa: BLE001
                    rc, err = -1, repr(exc)
            err = e.getvalue() if rc != -1 else err
            if rc == 0 and _cheap(ns):  # a light one: run it for real
                _count(counts, "run_" + str(ns.command))
                rc, out, err = _runs(argv)
                written = [Path(str(v)) for k, v in vars(ns).items() if k in ("json", "plot", "stats") and v]
                _check_run(argv, rc, out, err, written, failures)
            else:
                _check_run(argv, rc, "", err, [], failures)
            if rc == 0:
                failures += [f"semtrack {' '.join(argv)}: parsed {b}" for b in _check_parsed(ns)]
        _count(counts, f"exit_{rc}")
        if rc == -1:
            _count(counts, "tracebacks")
        after = _fingerprint(world_files)
        if any(after[p] != original[p] for p in reads):
            failures.append(f"semtrack {' '.join(argv)}: changed an input file")
            _count(counts, "inputs_changed")
        if "--force" not in argv and _fingerprint(list(outputs_before)) != outputs_before:
            failures.append(f"semtrack {' '.join(argv)}: replaced an existing output without --force")
            _count(counts, "replaced_without_force")
        left = _temporaries(root)
        if left:
            failures.append(f"semtrack {' '.join(argv)}: left {left}")
            _count(counts, "temporaries_left")
            for t in left:
                t.unlink()
        for p, data in original.items():  # an output named onto a world file with --force: put it back
            if after[p] != data and data is not None:
                p.write_bytes(data)
    for key in ("tracebacks", "inputs_changed", "replaced_without_force", "temporaries_left"):
        counts.setdefault(key, 0)
    counts["seconds"] = round(time.perf_counter() - t0)
    FUZZ_COUNTS["cli_arguments"] = counts
    print(f"\nfuzz cli arguments: {json.dumps(counts, sort_keys=True)}")
    assert not failures, "\n".join(failures[:10])
    assert counts["inputs"] >= 150 and counts.get("exit_0", 0) > 10 and counts.get("exit_2", 0) > 10


def _paths(value: object, prefix: tuple = ()) -> list[tuple]:
    out = [prefix] if prefix else []
    if isinstance(value, dict):
        for k, v in value.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(value, list):
        for i, v in enumerate(value[:6]):
            out += _paths(v, prefix + (i,))
    return out


def _mutate_plan(rng: random.Random, base: dict) -> str:
    d = json.loads(json.dumps(base))
    kind = rng.random()
    if kind < 0.08:  # text-level damage
        text = json.dumps(d)
        choice = rng.randrange(5)
        if choice == 0:
            return text[: rng.randrange(len(text))]
        if choice == 1:
            n = rng.choice((20, 1000, 100_000))
            return text[:-1] + ', "deep": ' + "[" * n + "]" * n + "}"
        if choice == 2:
            return text.replace("0.1", "1" + "0" * rng.choice((400, 5000)), 1)
        if choice == 3:
            return text.replace('"m"', '"m", "units": "ft"', 1)
        return text.replace(": 0", ": NaN", 1)
    for _ in range(rng.choice((1, 1, 2, 3))):
        paths = _paths(d)
        path = rng.choice(paths)
        parent = d
        for k in path[:-1]:
            parent = parent[k]
        key = path[-1]
        r = rng.random()
        if r < 0.25 and isinstance(parent, dict):
            del parent[key]
        elif r < 0.35 and isinstance(parent[key], list) and parent[key]:
            parent[key] = parent[key] * rng.choice((2, 50, 3000))
        elif r < 0.45 and isinstance(parent[key], str):
            parent[key] = parent[key] * rng.choice((2, 1000, 100_000)) or "x" * 300
        elif r < 0.55 and isinstance(parent[key], (int, float)) and not isinstance(parent[key], bool):
            parent[key] = parent[key] * rng.choice((-1, 0, 1e3, 1e6, 1e300)) + rng.choice((0, 0.5, 1e-9))
        else:
            parent[key] = rng.choice(JUNK)
    return json.dumps(d)  # NaN and Infinity as JSON's non-standard literals, which readers meet


def test_fuzz_plan_schema(world):
    root, plan, _, _ = world
    rng = random.Random(SEED + 1)
    base = floorplan_to_dict(generate_house(3))
    counts: dict[str, int] = {}
    failures: list[str] = []
    t0 = time.perf_counter()
    for case in range(PLAN_CASES):
        if time.perf_counter() - t0 > TIME_LIMIT_S:
            break
        path = root / "fuzz_plan.json"
        text = json.dumps(base) if case == 0 else _mutate_plan(rng, base)
        path.write_text(text)
        _count(counts, "inputs")
        if case % 10 == 5:
            argv = ["show", str(path), "-o", str(root / "fuzz_plan.png"), "--pose", "2", "1.5", "0"]
        else:
            argv = ["cast", str(path), "--pose", "2", "1.5", str(rng.uniform(-4, 4)), "--rays", "7", "--json"]
        rc, out, err = _runs(argv)
        _check_run(argv, rc, out, err, [], failures)
        if path.read_text() != text:
            failures.append(f"case {case}: the plan file changed")
        _count(counts, f"exit_{rc}")
        if rc == -1:
            _count(counts, "tracebacks")
            failures[-1] += f"\nplan: {text[:300]}"
    counts.setdefault("tracebacks", 0)
    counts["seconds"] = round(time.perf_counter() - t0)
    FUZZ_COUNTS["plan_schema"] = counts
    print(f"\nfuzz plan schema: {json.dumps(counts, sort_keys=True)}")
    assert not failures, "\n".join(failures[:10])
    assert counts["inputs"] >= 100 and counts.get("exit_0", 0) >= 5 and counts.get("exit_1", 0) > 20


# =========================================================================== issue 24's cases

#: Every case issue 24 lists, as (argv with {placeholders}, expected exit code, text the one
#: error line holds, or for exit 0 a check of stdout), with ``_issue24_world``'s files.
ISSUE_24_CASES: list[tuple[list[str], int, str]] = [
    # tracebacks: outputs that cannot be written (13 commands), a read-only or file cache dir
    (["generate-house", "--seed", "2", "-o", "/proc/g.json"], 1, "cannot write output /proc/g.json"),
    (["show", "{P}", "-o", "/proc/p.png"], 1, "cannot write output"),
    (["record", "--plan", "{P}", "--frames", "3", "-o", "/proc/w.mcap"], 1, "cannot write output"),
    (["replay", "{W}", "-o", "/proc/r.mcap"], 1, "cannot write output"),
    (["replay", "{W}", "-o", "{D}/r1.mcap", "--json", "/proc/r.json"], 1, "cannot write output"),
    (["import", "r2v", "{P}", "-o", "/proc/i.json"], 1, "cannot write output"),
    (["import", "rosmap", "{Y}", "-o", "/proc/i.json"], 1, "cannot write output"),
    (["eval", "single", "--homes", "1", "--poses", "1", "--json", "/proc/e.json"], 1, "cannot write output"),
    (["eval", "track", "--walks", "1", "--frames", "3", "--json", "/proc/e.json"], 1, "cannot write output"),
    (["render", "{P}", "--pose", "1", "1", "0", "-o", "/proc/v.png"], 1, "cannot write output"),
    (["dataset", "make", "--homes", "1", "--views", "1", "-o", "/proc/ds"], 1, "cannot write output"),
    (["dataset", "stats", "{DS}", "--json", "/proc/s.json"], 1, "cannot write output"),
    (["train", "--data", "render", "-o", "/proc/run"], 1, "cannot write output"),
    (["demo", "-o", "/proc/demo"], 1, "cannot write output"),
    (["predict", "{IMG}", "--json", "/proc/p.json"], 1, "cannot write output"),
    (["localize", "{P}", "{IMG}", "--json", "/proc/l.json"], 1, "cannot write output"),
    (["eval-nets", "--data", "{DS}", "--json", "/proc/n.json"], 1, "cannot write output"),
    (["generate-house", "-o", "{F}/g.json"], 1, "is not a folder"),  # a folder that is a file
    (["show", "{P}", "-o", "{F}/sub/p.png"], 1, "is not a folder"),
    (["raybank", "{P}", "--cache-dir", "{P}"], 1, "cache dir"),
    (["raybank", "{P}", "--cache-dir", "/proc/semtrack-cache"], 1, "cache dir"),
    # tracebacks: --set values outside their range
    (["record", "--plan", "{P}", "--frames", "3", "-o", "{D}/s.mcap", "--set", "walk.speed_max=0"], 1, "speed_max"),
    (["cast", "{P}", "--pose", "1", "1", "0", "--set", "sensor.num_rays=-3"], 1, "sensor.num_rays: must be"),
    (["show", "{P}", "-o", "{D}/n.png", "--set", "sensor.num_rays=-3"], 1, "sensor.num_rays: must be"),
    # data lost
    (["import", "rosmap", "{Y}", "-o", "{PGM}", "--force"], 1, "refusing to overwrite it (even with --force)"),
    (["dataset", "stats", "{DS}", "--json", "{SHARD}"], 1, "part of the input"),
    (["dataset", "stats", "{DS}", "--json", "{SHARD}", "--force"], 1, "part of the input"),
    (["eval-nets", "--data", "{DS}", "--json", "{MANIFEST}", "--force"], 1, "part of the input"),
    (["demo", "-o", "{DEMO}"], 1, "exists; pass --force"),
    (["show", "{P}", "-o", "{OLD}"], 1, "exists; pass --force"),
    # accepted but wrong
    (["cast", "{P}", "--pose", "2", "2", "1e300", "--json"], 0, "angles in [-pi, pi)"),
    (["record", "--plan", "{P}", "--frames", "3", "-o", "{D}/t.mcap", "--set", "walk.frame_dt_s=0"], 1, "frame_dt_s"),
    (["cast", "{OUTSIDE}", "--pose", "1", "1", "0"], 1, "outside the walls"),
    (["cast", "{TWICE}", "--pose", "1", "1", "0"], 1, "the same polygon"),
    (["replay", "{W}", "-o", "{D}/b.mcap", "--set", "output.belief_every=-1"], 1, "output.belief_every: must be"),
    (["record", "--plan", "{P}", "--frames", "3", "-o", "{D}/o.mcap", "--set", "sensor.outlier_fraction=2"], 1,
     "sensor.outlier_fraction: must be a probability"),
    # misleading or silent
    (["cast", "{P}", "--pose", "2", "1.5", "0", "--fov", "1e-9", "--rays", "3"], 0, "a field of view"),
    (["cast", "{P}", "--pose", "-inf", "2", "0"], 2, "--pose: must be a finite number, got -inf"),
    (["cast", "{P}", "--pose", "1", "2", "0", "--fov", "0"], 2, "an angle in (0, 360] degrees"),
    (["render", "{P}", "--pose", "1", "1", "0", "--size", "1x1", "-o", "{D}/v.png"], 2, "width must be in 8..8192"),
    (["raybank", "{P}", "--set", "localizer.resolution=0.01"], 1, "would need about"),  # memory first (env below)
    (["replay", "{D}/logs/*.mcap", "-o", "{D}/replays/", "--no-progress"], 0, "replayed 2 of 2"),
]  # fmt: skip


@pytest.fixture(scope="module")
def issue24_world(world, tmp_path_factory):
    """The files issue 24's cases name: a ROS map (YAML + image), a small dataset, an earlier
    demo's folder, an existing picture, two impossible plans, a folder of recordings with a
    replay output in it, a photo."""
    from PIL import Image

    root, plan, _, _ = world
    d = tmp_path_factory.mktemp("issue24")
    Image.new("L", (20, 20), 254).save(d / "depot.pgm")
    (d / "depot.yaml").write_text("image: depot.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    assert main(["dataset", "make", "--homes", "3", "--views", "2", "--size", "32x18", "-o", str(d / "ds")]) == 0
    (d / "demo").mkdir()
    for name in ("plan.json", "summary.json"):
        (d / "demo" / name).write_text("{}")
    (d / "old.png").write_bytes(b"the user's picture")
    (d / "a_file").write_text("x")
    base = floorplan_to_dict(generate_house(3))
    outside = json.loads(json.dumps(base))
    outside["rooms"][0]["polygon"] = [[x + 300, y] for x, y in outside["rooms"][0]["polygon"]]
    twice = json.loads(json.dumps(base))
    twice["rooms"].append(dict(twice["rooms"][0], name="again"))
    (d / "outside.json").write_text(json.dumps(outside))
    (d / "twice.json").write_text(json.dumps(twice))
    from semtrack.runs import record

    for seed in (1, 2):
        record(d / "logs" / f"w{seed}.mcap", plan=generate_house(3), seed=seed, num_frames=3)
    (d / "logs" / "w1.replay.mcap").write_bytes((d / "logs" / "w1.mcap").read_bytes())  # an earlier replay
    Image.new("RGB", (64, 36), (120, 110, 100)).save(d / "photo.png")
    names = {
        "P": plan, "W": root / "walk.mcap", "D": d, "F": d / "a_file", "Y": d / "depot.yaml", "PGM": d / "depot.pgm",
        "DS": d / "ds", "SHARD": sorted((d / "ds").glob("shard-*.npz"))[0], "MANIFEST": d / "ds" / "manifest.json",
        "DEMO": d / "demo", "OLD": d / "old.png", "OUTSIDE": d / "outside.json", "TWICE": d / "twice.json",
        "IMG": d / "photo.png",
    }  # fmt: skip
    return d, {k: str(v) for k, v in names.items()}


def test_fuzz_issue_24_cases(world, issue24_world, monkeypatch):
    """Issue 24's cases, each run for real: the expected exit code and message, and the
    counts the issue asks for: cases, tracebacks, inputs changed, existing outputs replaced
    without --force, temporary files left (all 0 but the first)."""
    root, plan, rec, conf = world
    d, names = issue24_world
    monkeypatch.setenv("SEMTRACK_CACHE", str(root / "cache"))
    watched = [p for p in [*d.rglob("*"), plan, rec, conf, root / "walk.mcap"] if p.is_file()]
    counts = dict.fromkeys(("cases", "tracebacks", "inputs_changed", "replaced_without_force", "temporaries_left"), 0)
    failures: list[str] = []
    for argv, code, text in ISSUE_24_CASES:
        argv = [a.format(**names) for a in argv]
        where = f"semtrack {' '.join(argv)}"
        counts["cases"] += 1
        before = _fingerprint(watched)
        with monkeypatch.context() as m:
            if text == "would need about":
                m.setenv("SEMTRACK_MAX_MEMORY_GB", "0.01")
            rc, out, err = _runs(argv)
        if rc == -1 or "Traceback" in err:
            counts["tracebacks"] += 1
            failures.append(f"{where}: traceback\n{err[-1500:]}")
            continue
        after = _fingerprint(watched)
        changed = [p for p in watched if before[p] != after[p]]
        if changed and "--force" in argv:
            counts["inputs_changed"] += 1
            failures.append(f"{where}: changed {changed}")
        elif changed:
            counts["replaced_without_force"] += 1
            failures.append(f"{where}: replaced {changed} without --force")
        left = [p for p in d.rglob("*.tmp")] + _temporaries(root)
        if left:
            counts["temporaries_left"] += 1
            failures.append(f"{where}: left {left}")
        lines = [ln for ln in err.replace("\r", "\n").splitlines() if ln.strip() and not _PROGRESS.search(ln)]
        if rc != code:
            failures.append(f"{where}: exit {rc}, expected {code}: {err[-400:]}")
        elif code != 0 and (len(lines) != 1 or text not in lines[0]):
            failures.append(f"{where}: expected one error line with {text!r}, got {lines}")
        elif code == 0 and argv[0] == "cast" and "--json" in argv:
            angles = [r["angle"] for r in json.loads(out)["rays"]]
            if not all(-math.pi <= a < math.pi for a in angles):
                failures.append(f"{where}: angles {angles} not wrapped")
        elif code == 0 and text not in out + err and argv[0] == "replay":
            failures.append(f"{where}: expected {text!r} in {out}")
    FUZZ_COUNTS["issue_24"] = counts
    print(f"\nfuzz issue 24 cases: {json.dumps(counts, sort_keys=True)}")
    assert not failures, "\n".join(failures[:10])
    assert counts["cases"] == len(ISSUE_24_CASES) >= 40
