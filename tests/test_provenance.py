"""semtrack.provenance: what produced an output (version, command, seed, plan hash, resolved
configuration), as a JSON-able dict and as MCAP metadata strings."""

from __future__ import annotations

import json
from importlib.metadata import version

import pytest

from builders import two_room_floorplan
from semtrack import __version__
from semtrack.config import SemtrackConf, load_config, to_dict
from semtrack.errors import ConfigError
from semtrack.provenance import PROVENANCE_KEYS, command_line, provenance, provenance_metadata, semtrack_version


def test_fields_and_their_values():
    plan = two_room_floorplan()
    p = provenance(None, seed=7, plan=plan, command="semtrack replay in.mcap -o out.mcap")
    assert tuple(p) == PROVENANCE_KEYS == ("semtrack_version", "command", "seed", "plan_hash", "config")
    assert p["semtrack_version"] == version("semtrack") == semtrack_version()
    assert p["command"] == "semtrack replay in.mcap -o out.mcap"
    assert p["seed"] == 7 and p["plan_hash"] == plan.content_hash()
    assert p["config"] == to_dict(SemtrackConf())  # None: the defaults
    assert json.loads(json.dumps(p)) == p  # plain JSON


def test_no_plan_no_seed_no_command():
    p = provenance(None, seed=None, plan=None)
    assert p["plan_hash"] is None and p["seed"] is None and p["command"] is None


def test_config_may_be_the_root_dataclass_or_a_mapping():
    conf = load_config("particle", ["tracker.particle.max_particles=900"])
    from_conf = provenance(conf, seed=0, plan=None)["config"]
    from_dict = provenance(
        {"tracker": {"method": "particle", "smoothing": True, "particle": {"max_particles": 900}}}, seed=0, plan=None
    )["config"]
    assert from_conf == from_dict
    assert from_conf["tracker"]["method"] == "particle" and from_conf["tracker"]["particle"]["max_particles"] == 900
    assert from_conf["localizer"]["refine_xy_steps_m"] == [0.1, 0.05, 0.025]  # tuples as lists
    assert set(from_conf) == {"localizer", "tracker", "sensor", "walk", "drift", "input", "output", "render"}
    with pytest.raises(ConfigError, match="unknown config section"):
        provenance({"trakcer": {}}, seed=0, plan=None)


def test_metadata_is_strings_with_the_config_as_compact_json():
    p = provenance(load_config("paper"), seed=3, plan=two_room_floorplan(), command="semtrack record")
    meta = provenance_metadata(p)
    assert set(meta) == set(PROVENANCE_KEYS) and all(isinstance(v, str) for v in meta.values())
    assert meta["seed"] == "3" and meta["command"] == "semtrack record" and meta["plan_hash"] == p["plan_hash"]
    assert json.loads(meta["config"]) == p["config"] and ": " not in meta["config"] and ", " not in meta["config"]
    assert provenance_metadata(provenance(None, seed=None, plan=None))["seed"] == ""


def test_version_falls_back_to_the_package_attribute(monkeypatch):
    import importlib.metadata as md

    def missing(name):
        raise md.PackageNotFoundError(name)

    monkeypatch.setattr(md, "version", missing)
    assert semtrack_version() == __version__


def test_command_line_quotes_its_arguments():
    assert (
        command_line(["cast", "my plan.json", "--pose", "1", "2", "0"]) == "semtrack cast 'my plan.json' --pose 1 2 0"
    )


def test_the_cli_json_outputs_carry_it(tmp_path, capsys, monkeypatch):
    from semtrack.cli import main
    from semtrack.floorplan.io import save_floorplan

    monkeypatch.setenv("SEMTRACK_CACHE", str(tmp_path / "cache"))
    plan = two_room_floorplan()
    path = tmp_path / "plan.json"
    save_floorplan(plan, path)
    assert main(["cast", str(path), "--pose", "1", "1", "0", "--json", "--config", "paper"]) == 0
    p = json.loads(capsys.readouterr().out)["provenance"]
    assert p["plan_hash"] == plan.content_hash() and p["command"].startswith("semtrack cast ")
    assert p["config"]["localizer"]["fusion"] == "linear" and p["semtrack_version"] == semtrack_version()
    js = tmp_path / "t.json"
    assert (
        main(
            [
                "eval",
                "track",
                "--walks",
                "1",
                "--frames",
                "4",
                "--seed",
                "2",
                "--methods",
                "histogram",
                "--no-progress",
                "--json",
                str(js),
                "--cache-dir",
                str(tmp_path / "c"),
                "--set",
                "tracker.histogram.temperature=0.5",
            ]
        )
        == 0
    )
    p = json.loads(js.read_text())["provenance"]
    assert p["seed"] == 2 and p["plan_hash"] is None and p["config"]["tracker"]["histogram"]["temperature"] == 0.5
    assert "--set tracker.histogram.temperature=0.5" in p["command"]


def test_file_sha256_reads_in_chunks(tmp_path):
    """The digest of a file read block by block is the digest of its bytes (blocks smaller than
    the file and not dividing it)."""
    import hashlib

    from semtrack.provenance import file_sha256

    data = bytes(range(256)) * 39 + b"tail"
    f = tmp_path / "blob.bin"
    f.write_bytes(data)
    assert file_sha256(f, chunk=333) == file_sha256(f) == hashlib.sha256(data).hexdigest()
    empty = tmp_path / "empty"
    empty.write_bytes(b"")
    assert file_sha256(empty) == hashlib.sha256(b"").hexdigest()
