"""semtrack.floorplan.io: the JSON format and its schema, malformed plans named by element and field,
atomic saves."""

import json

import jsonschema
import pytest

from builders import box_floorplan, two_room_floorplan
from semtrack.errors import FloorplanError
from semtrack.floorplan import floorplan_from_dict, floorplan_to_dict
from semtrack.floorplan.io import SCHEMA_PATH, load_floorplan, save_floorplan


def test_json_round_trip_is_lossless(tmp_path):
    for plan in (box_floorplan(), two_room_floorplan()):
        assert floorplan_from_dict(floorplan_to_dict(plan)) == plan
        path = save_floorplan(plan, tmp_path / f"{plan.name}.json")
        assert load_floorplan(path) == plan
        assert load_floorplan(path).content_hash() == plan.content_hash()


def test_written_json_validates_against_the_schema(tmp_path):
    schema = json.loads(SCHEMA_PATH.read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    d = floorplan_to_dict(two_room_floorplan())
    jsonschema.validate(d, schema)
    d["walls"][0]["colour"] = "red"
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(d, schema)


def _mutate(change):
    d = floorplan_to_dict(two_room_floorplan())
    change(d)
    return d


@pytest.mark.parametrize(
    "change, expected",
    [
        (lambda d: d.pop("units"), "missing 'units'"),
        (lambda d: d.update(units="mm"), "'units' is 'mm'"),
        (lambda d: d.update(version=7), "'version' is 7"),
        (lambda d: d["walls"][1].update(a=[float("nan"), 0.0]), "walls[1].a[0] (x): not finite"),
        (lambda d: d["walls"][2].update(b=[1e400, 0.0]), "walls[2].b[0] (x): not finite"),
        (lambda d: d["walls"][0].pop("b"), "walls[0] is missing field 'b'"),
        (lambda d: d["walls"][0].update(thickness=-1), "walls[0].thickness: must be >= 0.0"),
        (
            lambda d: d["rooms"][0].update(polygon=[[0, 0], [6, 4], [6, 0], [0, 4]]),
            "rooms[0].polygon: invalid polygon (Self-intersection",
        ),
        (lambda d: d["rooms"][1].update(type="ballroom"), "rooms[1].type: unknown room type 'ballroom'"),
        (lambda d: d["openings"][2].update(a=[4.5, 3.0], b=[2.5, 3.0]), "openings[2].a: window end"),
        (lambda d: d["openings"][0].update(wall=42), "openings[0].wall: no wall with index 42"),
        (lambda d: d["openings"][0].update(kind="hatch"), "openings[0].kind: expected 'window' or 'door'"),
        (lambda d: d.update(walls=[]), "no walls (empty plan)"),
        (lambda d: d["walls"].append({"a": [0, 0], "b": [900, 0]}), "exceeds the limit of 500.0 m"),
    ],
)
def test_malformed_plans_name_the_element_and_field(change, expected):
    with pytest.raises(FloorplanError) as err:
        floorplan_from_dict(_mutate(change), where="plan.json")
    assert expected in str(err.value)
    assert str(err.value).startswith("plan.json")


def test_bad_files_are_named(tmp_path):
    with pytest.raises(FloorplanError, match="no such floorplan file"):
        load_floorplan(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "semtrack.floorplan", "version": 1, ')
    with pytest.raises(FloorplanError, match=r"bad.json: not valid JSON \(line 1"):
        load_floorplan(bad)


def test_size_limit_is_configurable():
    d = floorplan_to_dict(two_room_floorplan())
    with pytest.raises(FloorplanError, match="exceeds the limit of 5.0 m"):
        floorplan_from_dict(d, max_extent_m=5.0)


def test_save_is_atomic_and_keeps_the_old_file_on_failure(tmp_path, monkeypatch):
    path = save_floorplan(box_floorplan(), tmp_path / "p.json")
    before = path.read_bytes()
    import semtrack.atomic as atomic

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(atomic.os, "replace", boom)
    with pytest.raises(OSError):
        save_floorplan(two_room_floorplan(), path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["p.json"]


def test_saved_files_get_the_usual_permissions(tmp_path):
    import os

    umask = os.umask(0o022)
    try:
        path = save_floorplan(box_floorplan(), tmp_path / "p.json")
    finally:
        os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o644
