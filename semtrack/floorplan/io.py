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
from .model import (
    DEFAULT_MAX_EXTENT_M,
    MAX_NAME_CHARS,
    MAX_OPENINGS,
    MAX_POLYGON_POINTS,
    MAX_ROOMS,
    MAX_SOURCE_CHARS,
    MAX_WALLS,
    Floorplan,
    Opening,
    Point,
    Room,
    Wall,
    _short,
)

FORMAT_NAME = "semtrack.floorplan"
FORMAT_VERSION = 1
SCHEMA_PATH = Path(__file__).with_name("floorplan.schema.json")
#: Largest plan file a command reads, bytes (a plan at the element limits is well below it).
MAX_FILE_BYTES = 64 * 2**20
#: Deepest JSON nesting a plan file may have (a valid plan nests 5 deep: rooms[i].polygon[k][0]).
MAX_JSON_DEPTH = 16
#: Largest count of each element list, checked before any element is built.
_MAX_ITEMS = {"walls": MAX_WALLS, "openings": MAX_OPENINGS, "rooms": MAX_ROOMS, "outline": MAX_POLYGON_POINTS}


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
    if "format" not in d:
        raise FloorplanError(f"{where}: missing 'format' (must be {FORMAT_NAME!r})")
    if d["format"] != FORMAT_NAME:
        raise FloorplanError(f"{where}: 'format' is {_short(d['format'])}, expected {FORMAT_NAME!r}")
    version = d.get("version")
    if type(version) is not int or version != FORMAT_VERSION:  # not True, not 1.0
        raise FloorplanError(
            f"{where}: 'version' is {_short(version)}; this semtrack reads version {FORMAT_VERSION} (an integer)"
        )
    if "units" not in d:
        raise FloorplanError(f"{where}: missing 'units' (must be \"m\")")
    if d["units"] != "m":
        raise FloorplanError(f"{where}: 'units' is {_short(d['units'])}; semtrack plans are in metres (\"m\")")
    for key, limit in (("name", MAX_NAME_CHARS), ("source", MAX_SOURCE_CHARS)):
        text = d.get(key, "")
        if not isinstance(text, str):
            raise FloorplanError(f"{where}: '{key}' must be a string, got {type(text).__name__}")
        if len(text) > limit:
            raise FloorplanError(f"{where}: '{key}' has {len(text)} characters; the limit is {limit}")

    # The elements are untrusted JSON values (Any): Floorplan.validate checks every field's type.
    def items(key: str) -> list[Any]:
        v = d.get(key, [])
        if not isinstance(v, list):
            raise FloorplanError(f"{where}: '{key}' must be a list, got {type(v).__name__}")
        if len(v) > _MAX_ITEMS[key]:
            raise FloorplanError(f"{where}: '{key}' has {len(v)} elements; the limit is {_MAX_ITEMS[key]}")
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
            raise FloorplanError(f"{where}: {name} must be a point [x, y], got {_short(v)}")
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
                raise FloorplanError(f"{where}: openings[{i}].open must be true or false, got {_short(is_open)}")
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
            if len(poly) > MAX_POLYGON_POINTS:
                raise FloorplanError(
                    f"{where}: rooms[{i}].polygon has {len(poly)} points; the limit is {MAX_POLYGON_POINTS}"
                )
            room_name = e.get("name", "")
            if not isinstance(room_name, str):
                raise FloorplanError(f"{where}: rooms[{i}].name must be a string, got {type(room_name).__name__}")
            rooms.append(
                Room(
                    tuple(point(p, f"rooms[{i}].polygon[{k}]") for k, p in enumerate(poly)),
                    need(e, "rooms", i, "type"),
                    room_name,
                )
            )
        outline = tuple(point(p, f"outline[{k}]") for k, p in enumerate(items("outline")))
        return Floorplan(
            tuple(walls),
            tuple(openings),
            tuple(rooms),
            outline,
            d.get("name", ""),
            d.get("source", ""),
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
        if path.is_file() and path.stat().st_size > MAX_FILE_BYTES:
            raise FloorplanError(
                f"{path}: {path.stat().st_size} bytes; a floorplan file is at most {MAX_FILE_BYTES} bytes"
            )
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FloorplanError(f"{path}: no such floorplan file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise FloorplanError(f"{path}: cannot read floorplan ({exc})") from None
    return floorplan_from_dict(parse_plan_json(text, str(path)), where=str(path), max_extent_m=max_extent_m)


def parse_plan_json(text: str | bytes, where: str) -> object:
    """The JSON value of a plan file, or a ``FloorplanError`` naming ``where``: not JSON, nested
    deeper than ``MAX_JSON_DEPTH``, or holding an integer too long to read."""
    depth = _json_depth(text if isinstance(text, str) else text.decode("utf-8", "replace"))
    if depth > MAX_JSON_DEPTH:
        raise FloorplanError(f"{where}: JSON nested {depth} deep; a floorplan nests at most {MAX_JSON_DEPTH} deep")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise FloorplanError(f"{where}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    except ValueError as exc:  # an integer of thousands of digits (Python's int_max_str_digits)
        raise FloorplanError(f"{where}: cannot read the JSON: a number with too many digits ({exc})") from None
    except RecursionError:
        raise FloorplanError(f"{where}: cannot read the JSON: nested too deep") from None


def _json_depth(text: str) -> int:
    """The deepest nesting of brackets outside strings (an upper bound for invalid JSON)."""
    import re

    deepest = level = 0
    for m in re.finditer(r'"(?:[^"\\]|\\.)*"|[\[\]{}]', text):
        c = m.group()
        if c in "[{":
            level += 1
            deepest = max(deepest, level)
        elif c in "]}":
            level -= 1
    return deepest


def save_floorplan(plan: Floorplan, path: str | os.PathLike[str]) -> Path:
    """Write a plan as JSON, atomically (a crash never leaves a half-written file)."""
    path = Path(path)
    x0, y0, x1, y1 = plan.bounds
    extent = max(x1 - x0, y1 - y0)
    if extent > DEFAULT_MAX_EXTENT_M:  # a plan built with a larger max_extent_m: no command could read it
        raise FloorplanError(
            f"{path}: floorplan extent {extent:.1f} m exceeds the limit of {DEFAULT_MAX_EXTENT_M:.0f} m "
            "(wrong units or --scale?)"
        )
    write_atomic(path, json.dumps(floorplan_to_dict(plan), indent=1).encode())
    return path
