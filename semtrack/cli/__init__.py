"""The ``semtrack`` command: one console script with subcommands.

Each subcommand lives in a light module of this package with ``register(subparsers)``; heavy
libraries (numba, torch, gtsam) are imported only once a command runs. A known error
(SemtrackError) prints as one line and exits 1; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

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


# =========================================================================== configuration options


def add_config_options(parser: argparse.ArgumentParser) -> None:
    """``--config NAME|FILE`` and ``--set section.key=value`` (repeatable): every command that
    reads settings takes these two, spelt the same (``semtrack.config``)."""
    g = parser.add_argument_group("configuration")
    g.add_argument(
        "--config",
        default=None,
        metavar="NAME|FILE",
        help="a preset shipped with semtrack (paper, particle, hybrid) or a YAML file "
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


def check_output(path: str | Path, force: bool, inputs: Iterable[str | Path | None] = ()) -> Path:
    """The output path of a command, refusing to overwrite one of its ``inputs`` ever, or an
    existing file without ``--force``: nothing the user had is lost."""
    from ..errors import SemtrackError

    out = Path(path)
    for i in inputs:
        if i is not None and Path(i).exists() and out.exists() and out.resolve() == Path(i).resolve():
            raise SemtrackError(f"output {out} is the input file {i}; refusing to overwrite it")
    if out.exists() and not force:
        raise SemtrackError(f"output {out} exists; pass --force to overwrite it")
    return out


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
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
    return parser


def main(argv: list[str] | None = None) -> int:
    from ..errors import SemtrackError

    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    level = logging.DEBUG if args.debug else logging.INFO if args.verbose else logging.WARNING
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except SemtrackError as exc:
        if args.debug:
            raise
        print(f"semtrack {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
