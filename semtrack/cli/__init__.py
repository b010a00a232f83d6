"""The ``semtrack`` command: one console script with subcommands.

Each subcommand lives in a light module of this package with ``register(subparsers)``; heavy
libraries (numba, torch, gtsam) are imported only once a command runs. A known error
(SemtrackError) prints as one line and exits 1; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import re
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

if TYPE_CHECKING:
    from ..config import SemtrackConf
    from ..floorplan.model import Floorplan
    from ..localize.sensor import SensorConf
    from ..provenance import Provenance

#: Modules that register subcommands, in the order ``--help`` lists them.
COMMAND_MODULES = ("demo", "plan", "eval_cmd", "tracking", "render", "nets")


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Shows defaults and keeps the description's line breaks. A flag that sets a configuration
    value (``add_setting``) shows the dataclass default, read only when help is printed."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        key = getattr(action, "conf_key", None)
        if key is None:
            return super()._get_help_string(action)
        from ..config import default

        value = default(key)
        shown = "none" if value is None else " ".join(map(str, value)) if isinstance(value, tuple) else value
        return f"{action.help} (default: {shown}; same as --set {key}=...)".replace("%", "%%")


# =========================================================================== numeric arguments
#
# Every numeric option of every command is range-checked here, in one place: the commands' own
# ``add_argument`` calls name one of these types, and ``enforce_ranges`` (run on the whole parser)
# gives every option still declared with a bare ``int`` or ``float`` the check ``RANGES`` names for
# its destination, or at least "an integer" / "a finite number". A bad value is one line on stderr
# and exit 2: ``semtrack cast: error: argument --rays: must be a positive integer, got -3``.

#: Largest integer any count or seed option takes (a seed is an unsigned 32-bit number).
MAX_INT = 2**32 - 1


def _number(text: str, kind: type) -> float:
    """``text`` as a finite ``kind`` (int or float), or ArgumentTypeError."""
    import math

    try:
        value = kind(text)
    except (TypeError, ValueError, OverflowError):
        what = "an integer" if kind is int else "a number"
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
    if kind is int and abs(value) > MAX_INT:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_INT} in magnitude, got {text}")
    return value


def int_range(low: int | None = None, high: int | None = None, what: str = "an integer") -> Any:
    """An argparse type: an integer in ``[low, high]`` (either end open when None)."""

    def parse(text: str) -> int:
        value = int(_number(text, int))
        if (low is not None and value < low) or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"must be {what}, got {text}")
        return value

    parse.__name__ = "integer"
    return parse


def float_range(
    low: float | None = None,
    high: float | None = None,
    what: str = "a finite number",
    low_open: bool = False,
) -> Any:
    """An argparse type: a finite float in ``[low, high]`` (``(low, high]`` with ``low_open``)."""

    def parse(text: str) -> float:
        value = float(_number(text, float))
        if low is not None and (value < low or (low_open and value == low)):
            raise argparse.ArgumentTypeError(f"must be {what}, got {text}")
        if high is not None and value > high:
            raise argparse.ArgumentTypeError(f"must be {what}, got {text}")
        return value

    parse.__name__ = "number"
    return parse


integer = int_range()
positive_int = int_range(1, MAX_INT, "a positive integer")
nonneg_int = int_range(0, MAX_INT, "a non-negative integer")
seed_int = int_range(0, MAX_INT, f"a seed in [0, {MAX_INT}]")
port_int = int_range(1, 65535, "a port in [1, 65535]")
finite_float = float_range()
positive_float = float_range(0.0, None, "a positive number", low_open=True)
nonneg_float = float_range(0.0, None, "a non-negative number")
#: A field of view or an angular step: degrees in (0, 360].
angle_deg = float_range(0.0, 360.0, "an angle in (0, 360] degrees", low_open=True)
#: A tilt (pitch, roll): degrees in [-90, 90].
tilt_deg = float_range(-90.0, 90.0, "an angle in [-90, 90] degrees")

#: The check of each numeric option, by destination, for options declared with a bare int or
#: float (the eval modules' ``--homes``, ``--poses``, ...); the first matching rule wins.
RANGES: dict[str, Any] = {
    "rays": int_range(1, 3600, "a positive integer (at most 3600)"),
    "fov": angle_deg,
    "heading_step": angle_deg,
    "resolution": float_range(0.01, 10.0, "a cell size in [0.01, 10] metres"),
    "max_range": float_range(0.0, 1000.0, "a range in (0, 1000] metres", low_open=True),
    "seed": seed_int,
    "data_seed": seed_int,
    "homes": int_range(1, 100_000, "a positive integer (at most 100000)"),
    "poses": int_range(1, 1_000_000, "a positive integer (at most 1000000)"),
    "walks": int_range(1, 100_000, "a positive integer (at most 100000)"),
    "frames": int_range(1, 1_000_000, "a positive integer (at most 1000000)"),
    "views": int_range(1, 1_000_000, "a positive integer (at most 1000000)"),
    "workers": int_range(1, 1024, "a positive integer (at most 1024)"),
    "threads": int_range(1, 1024, "a positive integer (at most 1024)"),
    "epochs": int_range(1, 100_000, "a positive integer (at most 100000)"),
    "batch_size": int_range(1, 100_000, "a positive integer (at most 100000)"),
    "top_k": int_range(1, 10_000, "a positive integer (at most 10000)"),
    "rooms": int_range(2, 8, "a number of rooms in [2, 8]"),
    "limit": nonneg_int,
    "entropy_steps": nonneg_int,
    "lr": float_range(0.0, 10.0, "a learning rate in (0, 10]", low_open=True),
    "max_views": nonneg_int,
    "belief_every": nonneg_int,
    "max_particles": nonneg_int,
    "live": port_int,
    "live_wait": float_range(0.0, 3600.0, "a wait in [0, 3600] seconds"),
    "fps": float_range(0.0, 1000.0, "a frame rate in (0, 1000] frames/s", low_open=True),
    "frame_interval": float_range(0.0, 3600.0, "an interval in [0, 3600] seconds"),
    "scale": float_range(0.0, 1e6, "a positive scale (metres per unit)", low_open=True),
    "height": float_range(0.0, 100.0, "a height in (0, 100] metres", low_open=True),
    "pitch": tilt_deg,
    "roll": tilt_deg,
    "pose": finite_float,
    "truth": finite_float,
}


def _subparsers(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    out = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            out += list(dict.fromkeys(action.choices.values()))
    return out


def setting_type(key: str, kind: type, fallback: Any) -> Any:
    """The argparse type of a flag that sets ``key`` (``add_setting``): the range the owning
    dataclass declares (``config.field_range``, looked up when the flag is given, so that no
    component is imported to build the parser), with ``--set``'s message; ``fallback`` (a
    ``RANGES`` check) for a setting that declares none."""

    def parse(text: str) -> float:
        from ..config import field_range

        rng = field_range(key)
        if rng is None:
            return fallback(text)
        value = _number(text, kind)
        why = rng.problem(value)
        if why is not None:
            raise argparse.ArgumentTypeError(why)
        return value

    parse.__name__ = "integer" if kind is int else "number"
    return parse


def enforce_ranges(parser: argparse.ArgumentParser) -> None:
    """Give every numeric option of ``parser`` and its subcommands a range check: a setting flag
    the range its dataclass declares (``setting_type``), else ``RANGES`` by destination, else an
    integer / a finite number; options with a checked type keep it."""
    for action in parser._actions:
        if action.type is int or action.type is float:
            kind = action.type
            checked = RANGES.get(action.dest, integer if kind is int else finite_float)
            key = getattr(action, "conf_key", None)
            action.type = checked if key is None else setting_type(key, kind, checked)
    for sub in _subparsers(parser):
        enforce_ranges(sub)


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser, whose usage error is one line (``PROG: error: MESSAGE``) and exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


# =========================================================================== configuration options


def add_config_options(parser: argparse.ArgumentParser) -> None:
    """``--config NAME|FILE`` and ``--set section.key=value`` (repeatable): every command that
    reads settings takes these two, spelt the same (``semtrack.config``)."""
    g = parser.add_argument_group("configuration")
    g.add_argument(
        "--config",
        default=None,
        metavar="NAME|FILE",
        help="a preset shipped with semtrack (paper, particle, hybrid, images) or a YAML file "
        "(e.g. configs/mine.yaml); without it, the defaults",
    )
    g.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        dest="set",
        help="override one setting, e.g. --set tracker.particle.max_particles=1000 (repeatable; "
        "applied after --config; an unknown key is an error)",
    )


def add_setting(parser: argparse.ArgumentParser, *flags: str, key: str, help: str, **kwargs: Any) -> argparse.Action:
    """A flag that is sugar for ``--set key=VALUE`` (e.g. ``--resolution`` for
    ``localizer.resolution``): its default is the dataclass's, never repeated here; given, it is
    applied after the ``--set`` overrides."""
    action = parser.add_argument(*flags, default=None, help=help, **kwargs)
    vars(action)["conf_key"] = key  # read by HelpFormatter (an attribute argparse does not declare)
    settings = list(parser.get_default("_settings") or [])
    parser.set_defaults(_settings=settings + [(action.dest, key)])
    return action


def config_overrides(args: argparse.Namespace) -> list[str]:
    """The command's overrides: its ``--set`` items, then those of the setting flags given."""
    import json

    out = list(getattr(args, "set", None) or [])
    for dest, key in getattr(args, "_settings", None) or []:
        value = getattr(args, dest, None)
        if value is not None:
            out.append(f"{key}={json.dumps(value)}")
    return out


def command_config(args: argparse.Namespace) -> SemtrackConf:
    """The command's validated ``SemtrackConf`` (``--config``, ``--set`` and setting flags)."""
    from ..config import load_config

    return load_config(getattr(args, "config", None), config_overrides(args))


def command_settings(args: argparse.Namespace) -> dict:
    """The settings the command was given (``--config``, ``--set``, setting flags) as the nested
    mapping given, validated; for code that tells what was set from what was defaulted."""
    from ..config import read_config

    return read_config(getattr(args, "config", None), config_overrides(args))


#: ``--sensor`` choices: the simulated sensor's presets (``localize.sensor.PRESETS``), and
#: ``model``: rendered images (``semtrack.render``) through the ray networks (``--model``).
SENSOR_PRESETS = ("noisy", "oracle", "model")


def add_sensor_option(parser: argparse.ArgumentParser) -> None:
    """``--sensor noisy|oracle``: the preset the ``sensor`` section starts from."""
    parser.add_argument(
        "--sensor",
        choices=SENSOR_PRESETS,
        default=None,
        help="ray sensor: a simulated preset (noisy, oracle; settings of the sensor section, --set "
        "sensor.KEY=..., apply on top; default: the sensor section, whose defaults are the noisy preset), or "
        "model: each view rendered (the render section) and its rays predicted by the networks of --model",
    )
    parser.add_argument(
        "--model",
        default=None,
        metavar="PATH",
        help="with --sensor model: a checkpoint of semtrack train, or reference:DEPTH.ckpt,SEMANTIC.ckpt "
        "(default: the model shipped in semtrack/models/)",
    )


def sensor_choice(
    args: argparse.Namespace, conf: SemtrackConf, settings: dict
) -> tuple[str, str | SensorConf, SemtrackConf]:
    """The ray sensor of a command with ``--sensor``: ``(name, preset, conf)``, ``name`` the
    preset's (``custom`` when settings change it), ``preset`` what ``SimulatedSensor`` takes (the
    preset name when nothing changes it, else a ``SensorConf``; ``"model"`` for the networks),
    ``conf`` the ``SemtrackConf`` with that sensor section (for provenance)."""
    import dataclasses

    from ..config import from_dict
    from ..localize.sensor import PRESETS

    given = dict(settings.get("sensor") or {})
    name = getattr(args, "sensor", None) or "noisy"
    if name == "model":
        return name, name, conf
    sensor = from_dict(type(PRESETS[name]), given, "sensor", base=PRESETS[name])
    conf = dataclasses.replace(conf, sensor=sensor)
    if not given:
        return name, name, conf
    same = [k for k, v in PRESETS.items() if v == sensor]
    return (same[0] if same else "custom"), sensor, conf


def command_provenance(
    args: argparse.Namespace, config: SemtrackConf | dict | None = None, plan: Floorplan | None = None
) -> Provenance:
    """``semtrack.provenance.provenance`` of this command: its command line, ``--seed`` (if it
    has one), ``plan`` and the resolved ``config`` (default: ``command_config(args)``)."""
    from ..provenance import command_line, provenance

    conf = command_config(args) if config is None else config
    return provenance(
        conf, seed=getattr(args, "seed", None), plan=plan, command=command_line(getattr(args, "argv", None))
    )


def _same_file(a: Path, b: Path) -> bool:
    """Whether two paths name one file (the same resolved path, or one file by two names)."""
    import os

    if a.resolve() == b.resolve():
        return True
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


#: Most files of an input folder that ``input_files`` lists (a dataset's shards, say).
MAX_FOLDER_FILES = 100_000


def input_files(path: str | Path) -> list[Path]:
    """What an input is: the file itself; for a folder (a dataset) every file under it; for a
    YAML map (ROS ``map_server``) also the image it names. An output may replace none of these."""
    p = Path(path)
    out = [p]
    if p.is_dir():
        for k, f in enumerate(p.rglob("*")):
            if k >= MAX_FOLDER_FILES:
                break
            if f.is_file():
                out.append(f)
    elif p.suffix.lower() in (".yaml", ".yml") and p.is_file():
        import yaml

        try:
            doc = yaml.safe_load(p.read_text(errors="replace"))
        except (yaml.YAMLError, OSError, ValueError):
            doc = None
        image = doc.get("image") if isinstance(doc, dict) else None
        if isinstance(image, str) and image:
            out.append(p.parent / image)
    return out


def _writable(out: Path, folder: bool) -> str | None:
    """Why ``out`` cannot be written (None when it can): its nearest existing ancestor must be
    a folder in which a file can be created (tried, then removed)."""
    import tempfile

    target = out if folder else out.parent
    probe = target
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        return f"{probe} is not a folder"
    try:
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as exc:
        return f"cannot create files in {probe} ({exc.strerror or exc})"
    return None


def check_output(
    path: str | Path,
    force: bool,
    inputs: Iterable[str | Path | None] = (),
    outputs: Iterable[str | Path | None] = (),
    folder: bool = False,
) -> Path:
    """The output path of a command: the one rule every file a command writes goes through.

    Refused: an output that is one of its ``inputs`` or a file an input names or holds
    (``input_files``: a dataset folder's shards, a ROS map's image), with or without ``--force``;
    an output where another of its ``outputs`` goes; an existing file without ``--force``
    (``force``); a path that cannot be written (its folder is a file, or read-only). ``folder``:
    the output is a folder (an existing one is written into; its files are checked one by one).
    Nothing the user had is lost."""
    from ..errors import SemtrackError

    out = Path(path)
    if not str(path):
        raise SemtrackError("an output path is empty")
    for i in inputs:
        if i is None or not str(i):
            continue
        for f in input_files(i):
            if _same_file(out, f):
                what = f"the input file {i}" if f == Path(i) else f"part of the input {i} (which names or holds it)"
                raise SemtrackError(f"output {out} is {what}; refusing to overwrite it (even with --force)")
    for o in outputs:
        if o is not None and str(o) and _same_file(out, Path(o)):
            raise SemtrackError(f"output {out} is also another output of this command ({o}); give each its own path")
    if not folder and out.is_dir():
        raise SemtrackError(f"output {out} is a folder; give a file name")
    if folder and out.exists() and not out.is_dir():
        raise SemtrackError(f"output {out} is a file; give a folder")
    if not folder and out.exists() and not force:
        raise SemtrackError(f"output {out} exists; pass --force to overwrite it")
    why = _writable(out, folder)
    if why is not None:
        raise SemtrackError(f"cannot write output {out}: {why}")
    return out


def add_force_option(parser: argparse.ArgumentParser, what: str = "existing output files") -> None:
    """``--force``: the one flag that lets a command replace its existing outputs (never an input)."""
    parser.add_argument("--force", action="store_true", help=f"overwrite {what} (never an input)")


def check_cache_dir(path: str | Path | None) -> Path:
    """The ray-bank cache folder (``path``, else ``$SEMTRACK_CACHE`` or ``~/.cache/semtrack``),
    checked before any work: a folder (or one that can be made) in which files can be created."""
    from ..errors import SemtrackError
    from ..rays.bank import default_cache_dir

    cache = Path(path) if path else default_cache_dir()
    if cache.exists() and not cache.is_dir():
        raise SemtrackError(f"cache dir {cache} is not a folder")
    why = _writable(cache, folder=True)
    if why is not None:
        raise SemtrackError(f"cache dir {cache} is not usable: {why}")
    return cache


def command_inputs(args: argparse.Namespace, *paths: str | Path | None) -> list[str | Path]:
    """The files a command reads: ``paths`` and its ``--config`` file, if it names one."""
    config = getattr(args, "config", None)
    extra = [config] if config and Path(config).suffix in (".yaml", ".yml", ".json") else []
    return [p for p in (*paths, *extra) if p]


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="semtrack",
        formatter_class=HelpFormatter,
        description="Localise and track a walking camera in a floorplan from depth and semantic rays.\n\n"
        "Start with:  semtrack demo -o out/   (generates a house, localises and tracks a walk)",
    )
    parser.add_argument("--verbose", "-v", action="store_true", help="log progress information")
    parser.add_argument("--debug", action="store_true", help="log everything and show tracebacks")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:  # a command module not yet built
            if exc.name == f"{__name__}.{name}":
                continue
            raise
        module.register(sub)
    enforce_ranges(parser)
    _numbers_are_not_options(parser)
    return parser


#: What a negative number looks like on a command line (argparse's own misses ``-inf``, ``-1e3``):
#: such a token is an option's value, never taken for an option.
_NEGATIVE_NUMBER = re.compile(r"^-(\d[\d_]*\.?\d*|\.\d+)([eE][+-]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


def _numbers_are_not_options(parser: argparse.ArgumentParser) -> None:
    parser._negative_number_matcher = _NEGATIVE_NUMBER
    for sub in _subparsers(parser):
        _numbers_are_not_options(sub)


class Terminated(BaseException):
    """SIGTERM, raised in the main thread by ``main``'s handler so that every ``with`` block
    unwinds: ``atomic.AtomicOutput`` removes its temporary file, nothing half-written stays."""


#: Whether this process received SIGINT or SIGTERM (``main`` then keeps further ones ignored).
_SIGNALLED: list[int] = []
#: A signalled command still running this long after the signal ends anyway (``_force_exit``):
#: a library can swallow the interrupt (raised inside a finaliser, or a callback that catches
#: everything), and the further signals that would end the run are ignored by design.
FORCED_EXIT_S = 15.0
_WATCHDOG: list[Any] = []


def _shutting_down(signum: int) -> None:
    """The first SIGINT or SIGTERM: every further one is ignored while the command unwinds and
    exits (a second Ctrl-C, or a SIGTERM 30 ms later, must not interrupt the clean-up); a
    watchdog ends the process if it has not exited ``FORCED_EXIT_S`` later."""
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    _SIGNALLED.append(signum)
    timer = threading.Timer(FORCED_EXIT_S, _force_exit, args=(signum,))
    timer.daemon = True
    timer.start()
    _WATCHDOG.append(timer)


def _force_exit(signum: int) -> None:
    """The watchdog: end the child processes, remove the temporaries, exit 130 / 143."""
    import multiprocessing
    import os
    import signal

    from ..atomic import remove_temporaries

    children = multiprocessing.active_children()
    for child in children:
        child.terminate()
    for child in children:
        child.join(2.0)
    remove_temporaries()
    what = "interrupted (Ctrl-C)" if signum == signal.SIGINT else "terminated (SIGTERM)"
    print(f"semtrack: {what}; partial outputs removed (ended {FORCED_EXIT_S:g} s after the signal)", file=sys.stderr)
    sys.stderr.flush()
    os._exit(130 if signum == signal.SIGINT else 128 + signal.SIGTERM)


def _raise_terminated(signum: int, frame: object) -> None:
    _shutting_down(signum)
    raise Terminated()


def _raise_interrupt(signum: int, frame: object) -> None:
    _shutting_down(signum)
    raise KeyboardInterrupt()


def _quiet_unraisable(unraisable: Any) -> None:
    """The unraisable-exception hook while an interrupted run unwinds: the interrupt can land
    inside a library's constructor (llvmlite's, while numba compiles), whose half-built object
    then fails in its destructor; that is a consequence of the interrupt, not news for the user
    (Python would print it as a traceback). Logged at debug level."""
    logging.getLogger(__name__).debug("while unwinding: %r in %r", unraisable.exc_value, unraisable.object)


def main(argv: list[str] | None = None) -> int:
    import signal
    import threading

    from ..errors import SemtrackError

    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    level = logging.DEBUG if args.debug else logging.INFO if args.verbose else logging.WARNING
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    main_thread = threading.current_thread() is threading.main_thread()
    if main_thread:
        _SIGNALLED.clear()
        previous = signal.signal(signal.SIGTERM, _raise_terminated), signal.signal(signal.SIGINT, _raise_interrupt)
    unraisable_hook = sys.unraisablehook
    try:
        if getattr(args, "uses_cache", False):  # a command that builds ray banks: its cache first
            check_cache_dir(getattr(args, "cache_dir", None))
        return int(args.func(args) or 0)
    except SemtrackError as exc:
        if args.debug:
            raise
        print(f"semtrack {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:  # a file that cannot be read or written after all (disk full, ...)
        if args.debug:
            raise
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"semtrack {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1
    except (KeyboardInterrupt, Terminated) as exc:
        from ..atomic import remove_temporaries

        sys.unraisablehook = _quiet_unraisable  # until the interrupted frames are freed
        remove_temporaries()
        what = "interrupted (Ctrl-C)" if isinstance(exc, KeyboardInterrupt) else "terminated (SIGTERM)"
        print(f"semtrack {args.command}: {what}; partial outputs removed", file=sys.stderr)
        return 130 if isinstance(exc, KeyboardInterrupt) else 128 + signal.SIGTERM
    finally:
        if sys.unraisablehook is _quiet_unraisable:  # interrupted: the unwound frames' cycles too
            import gc

            gc.collect()
        sys.unraisablehook = unraisable_hook
        if main_thread and not _SIGNALLED:  # after a signal, further ones stay ignored until exit
            signal.signal(signal.SIGTERM, previous[0])
            signal.signal(signal.SIGINT, previous[1])
        while _WATCHDOG:  # main returns: the run has ended (a caller in this process goes on)
            _WATCHDOG.pop().cancel()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())


class PoseAction(argparse.Action):
    """Stores ``X Y THETA`` (each already a finite number) with THETA wrapped to [-pi, pi): the
    one place a pose given on a command line is normalised (``--pose``, ``--truth``)."""

    def __call__(
        self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any, option_string: Any = None
    ) -> None:
        import math

        x, y, theta = values
        pose = [x, y, (theta + math.pi) % (2 * math.pi) - math.pi]
        if self.const == "append":  # repeatable (--truth): one pose per occurrence
            setattr(namespace, self.dest, [*(getattr(namespace, self.dest, None) or []), pose])
        else:
            setattr(namespace, self.dest, pose)


def add_pose_option(
    parser: argparse.ArgumentParser,
    required: bool = True,
    help: str = "camera position in metres and heading in radians (CCW from +x; any finite value, "
    "wrapped to [-pi, pi))",
) -> None:
    """``--pose X Y THETA``: a camera pose in the plan's frame (the README's conventions)."""
    parser.add_argument(
        "--pose",
        nargs=3,
        type=float,
        action=PoseAction,
        required=required,
        default=None,
        metavar=("X", "Y", "THETA"),
        help=help,
    )
