"""What produced an output: semtrack's version, the command, the seed, the plan's content hash
and the resolved configuration. Every JSON the CLI writes carries it under ``"provenance"``;
MCAP outputs carry ``provenance_metadata`` as a metadata record.

    p = provenance(conf, seed=args.seed, plan=plan, command="semtrack replay ...")
    summary["provenance"] = p
    writer.add_metadata("semtrack.provenance", provenance_metadata(p))

A low layer: imports only ``errors``, ``config`` and ``floorplan.model`` (for types).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from typing import TYPE_CHECKING, TypedDict

from .config import SemtrackConf, resolve, to_dict

if TYPE_CHECKING:
    from .floorplan.model import Floorplan

#: Keys of a provenance dict, in order.
PROVENANCE_KEYS = ("semtrack_version", "command", "seed", "plan_hash", "config")


class Provenance(TypedDict):
    """What ``provenance`` returns (keys ``PROVENANCE_KEYS``, in that order)."""

    semtrack_version: str
    command: str | None
    seed: int | None
    plan_hash: str | None
    config: dict[str, object]


def file_sha256(path: str | os.PathLike[str], chunk: int = 1 << 20) -> str:
    """The SHA-256 hex digest of a file, read in chunks (a recording of images may be large: it is
    not held in memory whole)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def semtrack_version() -> str:
    """The installed distribution's version (``importlib.metadata``), else ``semtrack.__version__``."""
    try:
        from importlib.metadata import PackageNotFoundError, version

        return version("semtrack")
    except (ImportError, PackageNotFoundError):  # running from a source tree that is not installed
        from . import __version__

        return __version__


def provenance(
    config: SemtrackConf | dict | None, *, seed: int | None, plan: Floorplan | None, command: str | None = None
) -> Provenance:
    """The provenance of an output.

    :param config: the root ``SemtrackConf``, a nested mapping of settings (validated and
        resolved against the defaults), or None (the defaults).
    :param seed: the run's seed (None when it has none).
    :param plan: the floorplan it ran on, hashed with ``Floorplan.content_hash`` (None: no plan).
    :param command: the command line (e.g. ``"semtrack replay in.mcap -o out.mcap"``), if any.
    :returns: ``{"semtrack_version", "command", "seed", "plan_hash", "config"}``, ``config`` the
        whole resolved configuration as a plain JSON-able dict.
    :raises ConfigError: ``config`` has an unknown section or key, or a bad value.
    """
    return {
        "semtrack_version": semtrack_version(),
        "command": command,
        "seed": None if seed is None else int(seed),
        "plan_hash": plan.content_hash() if plan is not None else None,
        "config": to_dict(resolve(config)),
    }


def provenance_metadata(p: Mapping[str, object]) -> dict[str, str]:
    """A provenance dict as MCAP metadata (string values): ``config`` as compact JSON, None as
    the empty string, numbers as decimal text."""
    out: dict[str, str] = {}
    for key, value in p.items():
        if key == "config":
            out[key] = json.dumps(value, sort_keys=True, separators=(",", ":"))
        elif value is None:
            out[key] = ""
        elif isinstance(value, str):
            out[key] = value
        else:
            out[key] = json.dumps(value, sort_keys=True, separators=(",", ":"))
    return out


def command_line(argv: list[str] | None = None) -> str:
    """The command line as one string (``semtrack`` and its arguments, shell-quoted)."""
    import shlex
    import sys

    args = sys.argv[1:] if argv is None else list(argv)
    return " ".join(["semtrack", *(shlex.quote(a) for a in args)])
