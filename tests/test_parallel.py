"""semtrack.parallel: one executor for every fan-out (serial, process pool, Ray), results identical
to the serial run's, failures reported with their input while the others finish; the ray-bank
cache shared safely by workers; a local Ray cluster of 2 CPUs in CI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from semtrack.errors import SemtrackError
from semtrack.parallel import failures, map_tasks, ray_available


def _square_or_fail(x: int) -> int:
    if x == 3:
        raise ValueError("three is bad")
    return x * x


@pytest.mark.parametrize("workers", [None, 2])
def test_results_in_order_and_a_failure_names_its_input(workers):
    res = map_tasks(_square_or_fail, [0, 1, 2, 3, 4, 5], workers=workers, progress=False, describe=lambda x: f"x={x}")
    assert [r.value for r in res] == [0, 1, 4, None, 16, 25]
    assert [r.index for r in res] == list(range(6))
    bad = [r for r in res if not r.ok]
    assert len(bad) == 1 and bad[0].input == "x=3" and bad[0].error == "ValueError: three is bad"
    assert "three is bad" in bad[0].traceback
    assert failures(res, "item") == ["item 3 (x=3) failed: ValueError: three is bad"]


def test_bad_workers_and_unreachable_ray_are_one_clear_error(monkeypatch):
    import socket

    with pytest.raises(SemtrackError, match="--workers must be at least 1"):
        map_tasks(abs, [1], workers=0)
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(SemtrackError, match=f"cannot reach a Ray cluster at 127.0.0.1:{port}"):
        map_tasks(abs, [1], ray=f"127.0.0.1:{port}")
    import semtrack.parallel as par

    monkeypatch.setattr(par, "ray_available", lambda: False)
    with pytest.raises(SemtrackError, match=r"pip install 'semtrack\[ray\]'"):
        map_tasks(abs, [1], ray=True)


def _build_bank(args: tuple[object, str]) -> str:
    from semtrack.rays.bank import build_raybank

    plan, cache = args
    bank = build_raybank(plan, cache_dir=cache)  # type: ignore[arg-type]
    return str(bank.depth.sum())


def test_workers_share_the_ray_bank_cache_safely(tmp_path):
    """Four workers build the same bank into one cache folder at once: content-hash file name,
    atomic writes (temporary file + rename), so every worker gets the same bank, the cache holds
    one complete file and no temporary leftovers."""
    from builders import asymmetric_plan
    from semtrack.rays.bank import RayBank, bank_filename, build_raybank

    plan = asymmetric_plan()
    res = map_tasks(_build_bank, [(plan, str(tmp_path))] * 4, workers=2, progress=False)
    assert all(r.ok for r in res) and len({r.value for r in res}) == 1
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == [bank_filename(plan, 0.1, 36, 15.0)]
    cached = RayBank.load(tmp_path / files[0])
    fresh = build_raybank(plan, cache_dir=False)
    assert np.array_equal(cached.depth, fresh.depth) and np.array_equal(cached.cls, fresh.cls)
    # every parameter the bank depends on is in its key: another door distance is another file
    build_raybank(plan, door_min_dist=1.5, cache_dir=tmp_path)
    assert len(list(tmp_path.iterdir())) == 2


def _eval_track(tmp_path, name, *extra):
    from semtrack.cli import main

    path = tmp_path / f"{name}.json"
    argv = [
        "eval",
        "track",
        "--walks",
        "4",
        "--frames",
        "12",
        "--seed",
        "2",
        "--methods",
        "histogram",
        "particle",
        "--no-progress",
        "--cache-dir",
        str(tmp_path / "cache"),
        "--json",
        str(path),
        *extra,
    ]
    assert main(argv) == 0
    doc = json.loads(path.read_text())
    doc["provenance"].pop("command")
    return doc


@pytest.mark.slow
def test_eval_track_on_a_process_pool_equals_serial(tmp_path):
    assert _eval_track(tmp_path, "pool", "--workers", "2") == _eval_track(tmp_path, "serial")


@pytest.mark.slow
@pytest.mark.skipif(not ray_available(), reason="Ray (semtrack[ray]) not installed")
def test_eval_track_on_a_local_ray_cluster_of_2_cpus_equals_serial(tmp_path):
    import ray

    from semtrack.parallel import ray_init, ray_shutdown

    ray_shutdown()
    try:
        assert ray_init(True, num_cpus=2) > 0
        assert ray.cluster_resources()["CPU"] == 2
        assert _eval_track(tmp_path, "ray", "--ray") == _eval_track(tmp_path, "serial")
        # a task that raises on Ray is reported with its input; the others finish
        res = map_tasks(int, ["1", "x", "3"], ray=True, progress=False)
        assert [r.value for r in res] == [1, None, 3] and res[1].input == "'x'"
        assert res[1].error.startswith("ValueError: invalid literal")
    finally:
        ray_shutdown()


@pytest.mark.slow
def test_batch_replay_reports_the_bad_input_and_finishes_the_others(tmp_path, capsys):
    from builders import asymmetric_plan
    from semtrack.cli import main
    from semtrack.runs import record

    plan = asymmetric_plan()
    for s in (1, 2):
        record(tmp_path / f"walk{s}.mcap", plan=plan, seed=s, num_frames=10)
    (tmp_path / "broken.mcap").write_bytes(b"not an mcap")
    out = tmp_path / "out"
    rc = main(
        [
            "replay",
            str(tmp_path / "*.mcap"),
            "-o",
            f"{out}/",
            "--workers",
            "2",
            "--no-progress",
            "--json",
            str(tmp_path / "batch.json"),
            "--ros2",
        ]
    )
    assert rc == 1
    err = capsys.readouterr().err
    assert "broken.mcap" in err and "not an MCAP file" in err
    doc = json.loads((tmp_path / "batch.json").read_text())
    assert doc["inputs"] == 3 and doc["failed"] == 1 and len(doc["results"]) == 2
    for s in (1, 2):
        assert (out / f"walk{s}.replay.mcap").exists() and (out / f"walk{s}.ros2.mcap").exists()
        m = json.loads((out / f"walk{s}.metrics.json").read_text())
        assert m["frames"] == 10


@pytest.mark.slow
def test_dataset_make_on_workers_writes_the_serial_shards(tmp_path):
    from semtrack.render.dataset import make_dataset

    a, b = tmp_path / "a", tmp_path / "b"
    make_dataset(a, homes=2, views=2, seed=1, size=(64, 36))
    make_dataset(b, homes=2, views=2, seed=1, size=(64, 36), workers=2)
    for k in range(2):
        name = f"shard-{k:05d}.npz"
        assert (a / name).read_bytes() == (b / name).read_bytes()
