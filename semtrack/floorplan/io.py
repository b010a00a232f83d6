"""The semtrack floorplan JSON format (version 1): read, write, lossless round trip.

The format is documented in ``semtrack/floorplan/floorplan.schema.json`` and the README.
Reading never trusts the file: every field is checked and a ``FloorplanError`` names the file,
the element and the field that is wrong. Writing is atomic (temporary file + rename).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from ..atomic import write_atomic
from ..errors import FloorplanError
from .model import DEFAULT_MAX_EXTENT_M, Floorplan, Opening, Point, Room, Wall

FORMAT_NAME = "semtrack.floorplan"
FORMAT_VERSION = 1
SCHEMA_PATH = Path(__file__).with_name("floorplan.schema.json")


def floorplan_to_dict(plan: Floorplan) -> dict[str, object]:
    """The JSON-ready dict of a plan (format version 1)."""
    return {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "units": "m",
        "name": plan.name,
        "source": plan.source,
        "walls": [{"a": list(w.a), "b": list(w.b), "thickness": w.thickness} for w in plan.walls],
        "openings": [
            {"kind": o.kind, "wall": int(o.wall), "a": list(o.a), "b": list(o.b), "open": bool(o.is_open)}
            for o in plan.openings
        ],
        "rooms": [{"type": r.type, "name": r.name, "polygon": [list(p) for p in r.polygon]} for r in plan.rooms],
        "outline": [list(p) for p in plan.outline],
    }


def floorplan_from_dict(d: object, where: str = "floorplan", max_extent_m: float = DEFAULT_MAX_EXTENT_M) -> Floorplan:
    """Build and validate a plan from a dict in format version 1."""
    if not isinstance(d, dict):
        raise FloorplanError(f"{where}: expected a JSON object at the top level, got {type(d).__name__}")
    if d.get("format", FORMAT_NAME) != FORMAT_NAME:
        raise FloorplanError(f"{where}: 'format' is {d.get('format')!r}, expected {FORMAT_NAME!r}")
    version = d.get("version")
    if version != FORMAT_VERSION:
        raise FloorplanError(f"{where}: 'version' is {version!r}; this semtrack reads version {FORMAT_VERSION}")
    if "units" not in d:
        raise FloorplanError(f"{where}: missing 'units' (must be \"m\")")
    if d["units"] != "m":
        raise FloorplanError(f"{where}: 'units' is {d['units']!r}; semtrack plans are in metres (\"m\")")

    # The elements are untrusted JSON values (Any): Floorplan.validate checks every field's type.
    def items(key: str) -> list[Any]:
        v = d.get(key, [])
        if not isinstance(v, list):
            raise FloorplanError(f"{where}: '{key}' must be a list, got {type(v).__name__}")
        for i, e in enumerate(v):
            if key != "outline" and not isinstance(e, dict):
                raise FloorplanError(f"{where}: {key}[{i}] must be an object, got {type(e).__name__}")
        return v

    def need(e: dict[str, Any], key: str, i: int, field: str) -> Any:
        if field not in e:
            raise FloorplanError(f"{where}: {key}[{i}] is missing field '{field}'")
        return e[field]

    def point(v: object, name: str) -> Point:
        if not isinstance(v, list) or len(v) != 2:
            raise FloorplanError(f"{where}: {name} must be a point [x, y], got {v!r}")
        return (v[0], v[1])

    try:
        walls = [
            Wall(
                point(need(e, "walls", i, "a"), f"walls[{i}].a"),
                point(need(e, "walls", i, "b"), f"walls[{i}].b"),
                e.get("thickness", 0.1),
            )
            for i, e in enumerate(items("walls"))
        ]
        openings: list[Opening] = []
        for i, e in enumerate(items("openings")):
            is_open = e.get("open", True)
            if not isinstance(is_open, bool):
                raise FloorplanError(f"{where}: openings[{i}].open must be true or false, got {is_open!r}")
            openings.append(
                Opening(
                    need(e, "openings", i, "kind"),
                    need(e, "openings", i, "wall"),
                    point(need(e, "openings", i, "a"), f"openings[{i}].a"),
                    point(need(e, "openings", i, "b"), f"openings[{i}].b"),
                    is_open,
                )
            )
        rooms: list[Room] = []
        for i, e in enumerate(items("rooms")):
            poly = need(e, "rooms", i, "polygon")
            if not isinstance(poly, list):
                raise FloorplanError(f"{where}: rooms[{i}].polygon must be a list of points")
            rooms.append(
                Room(
                    tuple(point(p, f"rooms[{i}].polygon[{k}]") for k, p in enumerate(poly)),
                    need(e, "rooms", i, "type"),
                    str(e.get("name", "")),
                )
            )
        outline = tuple(point(p, f"outline[{k}]") for k, p in enumerate(items("outline")))
        return Floorplan(
            tuple(walls),
            tuple(openings),
            tuple(rooms),
            outline,
            str(d.get("name", "")),
            str(d.get("source", "")),
            max_extent_m=max_extent_m,
        )
    except FloorplanError as exc:
        if str(exc).startswith(where):
            raise
        raise FloorplanError(f"{where}: {exc}") from None


def load_floorplan(path: str | os.PathLike[str], max_extent_m: float = DEFAULT_MAX_EXTENT_M) -> Floorplan:
    """Read and validate a plan JSON file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FloorplanError(f"{path}: no such floorplan file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise FloorplanError(f"{path}: cannot read floorplan ({exc})") from None
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FloorplanError(f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    return floorplan_from_dict(d, where=str(path), max_extent_m=max_extent_m)


def save_floorplan(plan: Floorplan, path: str | os.PathLike[str]) -> Path:
    """Write a plan as JSON, atomically (a crash never leaves a half-written file)."""
    path = Path(path)
    write_atomic(path, json.dumps(floorplan_to_dict(plan), indent=1).encode())
    return path
