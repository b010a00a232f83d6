"""The one configuration surface: dataclass defaults beside each component, presets shipped in
``semtrack/configs/`` (or any YAML file), and one-off ``section.key=value`` overrides.

* ``SemtrackConf`` is the root schema: its sections are the components' own dataclasses
  (``localizer: LocalizerConf``, ``tracker: TrackerConf``, ``sensor: SensorConf``, ``walk:
  WalkConf``, ``drift: DriftConf``, ``input: runs.InputConf``, ``output: io.sinks.OutputConf``,
  ``render: render.config.RenderConf``),
  imported by name on first use so this module stays a low layer.
* ``load_config(name_or_file, overrides)`` returns a validated ``SemtrackConf``;
  ``read_config`` the same settings as the (validated) nested mapping that was given, for code
  that must know what was set explicitly.
* ``coerce(cls, value, where)`` is the one way a component turns None / a dict of overrides / an
  instance into its conf dataclass.

Everything is strict: an unknown section or key, or a value of the wrong type, raises
``ConfigError`` naming it (``tracker.particle.max_particles: expected an integer, got 'x'``); a
typo such as ``tracker.histogram.temprature=0.5`` never passes silently.
"""

from __future__ import annotations

import dataclasses
import enum
import importlib
import math
import typing
from collections.abc import Iterable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import yaml

from .errors import ConfigError

#: Package holding the shipped presets (``<name>.yaml``), found with ``importlib.resources``.
PRESET_PACKAGE = "semtrack.configs"
#: Version of the preset files' keys; bumped when a key is renamed or retired.
PRESET_VERSION = 1

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

#: A conf dataclass (what ``coerce`` and ``from_dict`` build).
T = TypeVar("T", bound="DataclassInstance")

# =========================================================================== errors


class ConfigFieldError(ConfigError):
    """A ``ConfigError`` about one field of a conf dataclass (``invalid``), carrying the field's
    name and what is wrong, so that ``coerce`` can name the key in full."""

    def __init__(self, message: str, key: str, detail: str) -> None:
        super().__init__(message)
        self.key = key
        self.detail = detail


def invalid(conf: object, key: str, detail: str) -> ConfigFieldError:
    """The ``ConfigError`` a conf dataclass raises from ``__post_init__`` for field ``key``:
    ``LocalizerConf.w_depth: must be in [0, 1], got 1.5`` when built directly; ``coerce``
    rewrites it to the key's full name (``localizer.w_depth: ...``)."""
    name = conf.__name__ if isinstance(conf, type) else type(conf).__name__
    return ConfigFieldError(f"{name}.{key}: {detail}", key, detail)


# =========================================================================== value ranges
#
# The range of a numeric setting is declared once, by the conf dataclass that owns it, in its
# ``RANGES`` class attribute (field name -> ``Range``), and checked by ``check_ranges`` from its
# ``__post_init__``: built directly, from ``--set section.key=value``, from a YAML file or from
# a command's flag (``semtrack.cli`` gives a flag that sets ``key`` the type ``field_range(key)``),
# a bad value gets one message, ``must be a positive number, got 0``.


@dataclass(frozen=True)
class Range:
    """A numeric setting's range: finite, in ``[low, high]`` (an end open with ``low_open`` /
    ``high_open``, absent when None), an integer with ``integer``; ``what`` says it in words."""

    low: float | None = None
    high: float | None = None
    what: str = "a finite number"
    low_open: bool = False
    high_open: bool = False
    integer: bool = False

    def problem(self, value: object) -> str | None:
        """Why ``value`` is out of range (``must be WHAT, got VALUE``), None when it is in."""
        import math

        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"must be {self.what}, got {value!r}"
        if not math.isfinite(value):
            return f"must be {self.what} (not a finite number), got {value}"
        if self.integer and not float(value).is_integer():
            return f"must be {self.what}, got {value}"
        lo, hi = self.low, self.high
        if (lo is not None and (value < lo or (self.low_open and value == lo))) or (
            hi is not None and (value > hi or (self.high_open and value == hi))
        ):
            return f"must be {self.what}, got {value}"
        return None


POSITIVE = Range(0.0, None, "a positive number", low_open=True)
NON_NEGATIVE = Range(0.0, None, "a non-negative number")
PROBABILITY = Range(0.0, 1.0, "a probability in [0, 1]")
POSITIVE_INT = Range(1, 2**31 - 1, "a positive integer", integer=True)
NON_NEGATIVE_INT = Range(0, 2**31 - 1, "a non-negative integer", integer=True)
ANGLE_DEG = Range(0.0, 360.0, "an angle in (0, 360] degrees", low_open=True)
#: Two-valued settings ``(low, high)`` and ``*_min`` / ``*_max`` pairs must not be reversed.
PAIR_RULE = "must not be reversed (low <= high)"


def check_ranges(conf: object, pairs: Iterable[tuple[str, str]] = ()) -> None:
    """Check the fields of ``conf`` against its class's ``RANGES`` (a tuple field: each value,
    and a two-valued one in order), then each ``(low_field, high_field)`` of ``pairs``; raises
    ``invalid`` for the first field out of range."""
    for name, rng in getattr(type(conf), "RANGES", {}).items():
        value = getattr(conf, name)
        values = list(value) if isinstance(value, (tuple, list)) else [value]
        for v in values:
            why = rng.problem(v)
            if why is not None:
                raise invalid(conf, name, why if len(values) == 1 else f"each value {why}")
        if isinstance(value, (tuple, list)) and len(value) == 2 and value[0] > value[1]:
            raise invalid(conf, name, f"{PAIR_RULE}, got {list(value)}")
    for lo, hi in pairs:
        if getattr(conf, lo) > getattr(conf, hi):
            raise invalid(conf, hi, f"must be at least {lo} ({getattr(conf, lo)}), got {getattr(conf, hi)}")


def field_range(key: str) -> Range | None:
    """The ``Range`` of setting ``section.key`` (nested: ``tracker.particle.max_particles``)
    declared by the dataclass that owns it, None when it declares none."""
    parts = key.split(".")
    try:
        cls: Any = section_class(parts[0])
    except (ConfigError, ImportError):
        return None
    for name in parts[1:-1]:
        hint = _hints(cls).get(name)
        if not (isinstance(hint, type) and dataclasses.is_dataclass(hint)):
            return None
        cls = hint
    return getattr(cls, "RANGES", {}).get(parts[-1])


# =========================================================================== coercion


def coerce(cls: type[T], value: object, where: str | None = None) -> T:
    """``value`` as a ``cls`` dataclass: None gives the defaults, an instance is returned as it
    is, a mapping overrides the defaults (strictly: see ``from_dict``). ``where`` names the
    section in messages (``tracker.particle``)."""
    where = where or cls.__name__
    if value is None:
        return from_dict(cls, {}, where)
    if isinstance(value, cls):
        return value
    if isinstance(value, dict):
        return from_dict(cls, value, where)
    raise ConfigError(f"{where}: expected a mapping of {cls.__name__} settings, got {value!r}")


def from_dict(cls: type[T], data: dict | None, where: str = "", base: T | None = None) -> T:
    """Build dataclass ``cls`` from its defaults (or the fields of ``base``) updated by ``data``;
    unknown keys and values of the wrong type raise ``ConfigError`` naming ``where.key``. Nested
    dataclass fields take nested mappings; enum fields their values; tuple fields lists."""
    data = dict(data or {})
    where = where or cls.__name__
    names = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(map(str, data)) - set(names))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(names))}")
    hints = _hints(cls)
    kwargs: dict[str, Any] = {} if base is None else {n: getattr(base, n) for n in names}
    for name, value in data.items():
        f = names[name]
        current = _default(f) if base is None else getattr(base, name)
        if base is not None and dataclasses.is_dataclass(current) and isinstance(value, dict):
            nested = typing.cast("DataclassInstance", current)  # a conf field's value: an instance
            kwargs[name] = from_dict(type(nested), value, f"{where}.{name}", base=nested)
        else:
            kwargs[name] = _check(value, hints.get(name), current, f"{where}.{name}")
    try:
        conf = cls(**kwargs)
    except ConfigFieldError as exc:
        raise ConfigError(f"{where}.{exc.key}: {exc.detail}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None
    for name in data:  # after the class's own checks, whose messages come first
        _check_sign(cls, name, kwargs[name], _default(names[name]), f"{where}.{name}")
    return conf


def _check_sign(cls: type, name: str, value: object, default: object, where: str) -> None:
    """The range of a numeric setting its dataclass declares none for (``RANGES``): one whose
    default is positive (a count, a sigma, a temperature, a distance) is never negative, unless
    the class lists it in ``SIGNED`` (a log-evidence threshold)."""
    if name in getattr(cls, "RANGES", {}) or name in getattr(cls, "SIGNED", ()):
        return
    if _is_number(value) and _is_number(default) and default > 0 and value < 0:  # type: ignore[operator]
        what = "integer" if isinstance(default, int) else "number"
        raise ConfigError(f"{where}: must be a non-negative {what}, got {value}")


def _default(f: dataclasses.Field):
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def _hints(cls) -> dict:
    try:
        return typing.get_type_hints(cls)
    except Exception:  # string annotations naming types imported for type checking only
        return {}


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check(value, hint, default, where: str):
    """``value`` checked against the field's type (its annotation, else its default's type)."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if hint is not None and type(None) in args:  # Optional[...]
        if value is None:
            return None
        rest = [a for a in args if a is not type(None)]
        hint = rest[0] if len(rest) == 1 else None
        origin, args = typing.get_origin(hint), typing.get_args(hint)
        if default is None:
            default = dataclasses.MISSING
    kind = hint if isinstance(hint, type) else origin if isinstance(origin, type) else None
    if kind is None or kind is object:
        kind = type(default) if default is not dataclasses.MISSING and default is not None else None
    if kind is None:
        return value
    if dataclasses.is_dataclass(kind):
        if isinstance(value, kind):
            return value
        if isinstance(value, dict):
            return from_dict(kind, value, where)
        raise ConfigError(f"{where}: expected a mapping of {kind.__name__} settings, got {value!r}")
    if issubclass(kind, enum.Enum):
        if isinstance(value, kind):
            return value
        values = [m.value for m in kind]
        if value in values:
            return kind(value)
        raise ConfigError(f"{where}: expected one of {', '.join(map(str, values))}, got {value!r}")
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true/false, got {value!r}")
        return value
    if kind is int:
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if not isinstance(value, int) or isinstance(value, bool):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if kind is float:
        if not _is_number(value):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{where}: must be a finite number, got {value}")
        return float(value)
    if kind is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if issubclass(kind, (tuple, list)):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        item_types = [a for a in args if a is not Ellipsis]
        if not item_types and isinstance(default, (tuple, list)) and default:
            item_types = [type(default[0])]
        if len(item_types) > 1 and len(value) != len(item_types):
            raise ConfigError(f"{where}: expected a list of {len(item_types)} values, got {value!r}")
        if item_types:
            value = [
                _check(v, item_types[i if len(item_types) > 1 else 0], dataclasses.MISSING, f"{where}[{i}]")
                for i, v in enumerate(value)
            ]
        return tuple(value) if issubclass(kind, tuple) else list(value)
    return value


def to_dict(conf: object) -> dict:
    """A conf dataclass as a plain, JSON-able nested dict (enums as their values, tuples as
    lists)."""
    if dataclasses.is_dataclass(conf):  # (a dataclass *class* goes to asdict too, which raises)
        return _plain(dataclasses.asdict(typing.cast("DataclassInstance", conf)))
    return _plain(conf)


def _plain(v):
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, enum.Enum):
        return _plain(v.value)
    if isinstance(v, Path):
        return str(v)
    if isinstance(v, (bool, int, float, str)) or v is None:
        return v
    if hasattr(v, "item"):  # numpy scalars
        return v.item()
    return str(v)


# =========================================================================== root schema

#: section name -> (module, class) of the component's conf dataclass, imported by name on first
#: use (``section_class``) so that this module stays below the components it configures.
SECTIONS: dict[str, tuple[str, str]] = {
    "localizer": ("semtrack.localize.localizer", "LocalizerConf"),
    "tracker": ("semtrack.track.tracker", "TrackerConf"),
    "sensor": ("semtrack.localize.sensor", "SensorConf"),
    "walk": ("semtrack.sim.walk", "WalkConf"),
    "drift": ("semtrack.sim.odometry", "DriftConf"),
    "input": ("semtrack.runs", "InputConf"),
    "output": ("semtrack.io.sinks", "OutputConf"),
    "render": ("semtrack.render.config", "RenderConf"),
}


def section_class(name: str) -> type:
    """The conf dataclass of section ``name`` (imported on first use)."""
    if name not in SECTIONS:
        raise ConfigError(f"unknown config section {name!r}; known: {', '.join(SECTIONS)}")
    module, cls = SECTIONS[name]
    return getattr(importlib.import_module(module), cls)


def _section_factory(name: str):
    def make():
        return section_class(name)()

    make.__name__ = f"default_{name}"
    return make


@dataclass(frozen=True)
class SemtrackConf:
    """Every setting of semtrack, by section (see ``SECTIONS``).

    :param localizer: the single-frame localizer and its ray bank (grid resolution, heading
        step, ray range, door distance: the ``raybank`` and ``cast`` commands read these too).
    :param tracker: the tracker (method, histogram, particle, smoother).
    :param sensor: the simulated ray sensor (defaults: the ``noisy`` preset; ``exact: true`` is
        the ``oracle`` preset).
    :param walk: simulated walks (``record``, ``eval track``, ``demo``).
    :param drift: simulated odometry drift.
    :param input: how ``replay`` reads recordings (topics, ROS 2 frame interval).
    :param output: what ``replay`` writes (belief and particle topics).
    :param render: the renderer (camera model, materials, furniture, effects: ``semtrack render``).
    """

    # The types are the SECTIONS classes; this low layer names them without importing them.
    localizer: Any = field(default_factory=_section_factory("localizer"))
    tracker: Any = field(default_factory=_section_factory("tracker"))
    sensor: Any = field(default_factory=_section_factory("sensor"))
    walk: Any = field(default_factory=_section_factory("walk"))
    drift: Any = field(default_factory=_section_factory("drift"))
    input: Any = field(default_factory=_section_factory("input"))
    output: Any = field(default_factory=_section_factory("output"))
    render: Any = field(default_factory=_section_factory("render"))

    def __post_init__(self):
        for name in SECTIONS:
            value = getattr(self, name)
            cls = section_class(name)
            if not isinstance(value, cls):
                object.__setattr__(self, name, coerce(cls, value, name))

    def to_dict(self) -> dict:
        return to_dict(self)


def resolve(config: object) -> SemtrackConf:
    """``config`` (a ``SemtrackConf``, a nested mapping of overrides, or None) as a validated
    ``SemtrackConf``; unknown sections raise."""
    if isinstance(config, SemtrackConf):
        return config
    if config is None:
        return SemtrackConf()
    if not isinstance(config, dict):
        raise ConfigError(f"config: expected a mapping of sections, got {config!r}")
    unknown = sorted(set(map(str, config)) - set(SECTIONS))
    if unknown:
        raise ConfigError(f"unknown config section(s) {', '.join(unknown)}; known: {', '.join(SECTIONS)}")
    return SemtrackConf(**{k: coerce(section_class(k), v, k) for k, v in config.items()})


def default(key: str):
    """The default value of ``section.key[.subkey]`` (``default("localizer.resolution")`` ->
    0.1), from the dataclasses."""
    section, *rest = key.split(".")
    node: Any = section_class(section)()
    for part in rest:
        if not dataclasses.is_dataclass(node) or part not in {f.name for f in dataclasses.fields(node)}:
            raise ConfigError(f"{key}: no such setting")
        node = getattr(node, part)
    return node.value if isinstance(node, enum.Enum) else node


# =========================================================================== presets and files


def preset_names() -> list[str]:
    """Names of the presets shipped in ``semtrack/configs/`` (file stems)."""
    try:
        root = resources.files(PRESET_PACKAGE)
    except ModuleNotFoundError:
        return []
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".yaml"))


def preset_text(name: str) -> str:
    """The YAML text of the shipped preset ``name``."""
    if name not in preset_names():
        raise ConfigError(f"no preset {name!r}; presets: {', '.join(preset_names()) or 'none'}")
    return resources.files(PRESET_PACKAGE).joinpath(f"{name}.yaml").read_text(encoding="utf-8")


def read_preset(name_or_file: str | Path | None) -> dict:
    """The mapping of a YAML file or shipped preset (its ``version`` checked and removed), not yet
    validated against the schema; None gives {}."""
    if name_or_file is None:
        return {}
    path = Path(name_or_file)
    if path.is_file():
        where = str(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    elif str(name_or_file) in preset_names():
        where, text = f"preset {name_or_file}", preset_text(str(name_or_file))
    else:
        raise ConfigError(
            f"no config file or preset {str(name_or_file)!r}; presets: {', '.join(preset_names()) or 'none'}"
        )
    try:
        data = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{where}: not valid YAML ({exc})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping at the top level")
    version = data.pop("version", PRESET_VERSION)
    if version != PRESET_VERSION:
        raise ConfigError(f"{where}: preset version {version!r}; this semtrack reads version {PRESET_VERSION}")
    return data


def apply_dotlist(conf: dict, overrides: list[str] | tuple[str, ...] | None) -> dict:
    """Apply ``section.key=value`` overrides (values parsed as YAML) to a nested dict copy."""
    out = _deepcopy(conf)
    for item in overrides or []:
        if "=" not in item:
            raise ConfigError(f"override {item!r} is not of the form section.key=value")
        key, raw = item.split("=", 1)
        parts = key.strip().split(".")
        if not all(parts):
            raise ConfigError(f"override {item!r}: empty key")
        node = out
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override {item!r}: {p!r} is not a section")
        try:
            node[parts[-1]] = parse_value(raw)
        except yaml.YAMLError as exc:
            raise ConfigError(f"override {item!r}: value is not valid YAML ({exc})") from None
    return out


def parse_value(raw: str) -> object:
    """The value of a ``--set KEY=VALUE`` (YAML), with the numbers YAML 1.1 reads as strings
    (``1e-09``, ``nan``, ``-inf``) read as the numbers they are (then checked as every number
    is). Raises ``yaml.YAMLError``."""
    value = yaml.safe_load(raw)
    if isinstance(value, str) and value.strip():
        try:
            number = float(value)
        except ValueError:
            return value
        if value.strip().lstrip("+-").replace("_", "").isdigit():
            return int(number) if abs(number) < 2**63 else number
        return number
    return value


def _deepcopy(d):
    return {k: _deepcopy(v) if isinstance(v, dict) else v for k, v in d.items()}


def read_config(name_or_file: str | Path | None = None, overrides: Iterable[str] | None = ()) -> dict:
    """The settings given by a preset / YAML file and ``section.key=value`` overrides, as the
    nested mapping given (only what was set), validated against the schema."""
    data = apply_dotlist(read_preset(name_or_file), list(overrides or ()))
    resolve(data)
    return data


def load_config(name_or_file: str | Path | None = None, overrides: Iterable[str] | None = ()) -> SemtrackConf:
    """The validated ``SemtrackConf`` of a preset name or YAML file (None: the defaults) with
    ``section.key=value`` overrides applied."""
    return resolve(apply_dotlist(read_preset(name_or_file), list(overrides or ())))
