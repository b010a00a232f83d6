"""Rendered datasets: shards, manifest, resume, split by home, the torch Dataset, statistics."""

from __future__ import annotations

import json

import numpy as np
import pytest

from semtrack.render.dataset import (
    DatasetError,
    dataset_stats,
    decode_jpeg,
    load_shard,
    make_dataset,
    read_manifest,
    split_of,
    split_shards,
)


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds")
    summary = make_dataset(root, homes=5, views=4, seed=3, size=(64, 36), depth_maps=True)
    return root, summary


def test_manifest_records_versions_seeds_camera_and_split(ds):
    root, summary = ds
    doc = read_manifest(root)
    assert doc["complete"] and doc["renderer_version"] >= 1 and doc["views_per_home"] == 4
    assert doc["camera"]["width"] == 64 and doc["camera"]["fx"] > 0
    assert [h["seed"] for h in doc["homes"]] == [3 * 1000003 + k for k in range(5)]
    assert all(h["split"] == split_of(str(h["seed"])) for h in doc["homes"])
    assert sum(summary["views"].values()) == 20


def test_shards_hold_images_and_ground_truth(ds):
    root, _ = ds
    s = load_shard(root / "shard-00000.npz")
    assert s["depth"].shape == (4, 40) and s["classes"].shape == (4, 40)
    assert s["depth_map"].shape == (4, 36, 64) and s["class_map"].shape == (4, 36, 64)
    img = decode_jpeg(s, 3)
    assert img.shape == (36, 64, 3) and img.dtype == np.uint8
    assert np.all((s["camera"][:, 0] > 0.1) & (s["camera"][:, 0] < s["camera"][:, 3]))


def test_make_resumes_and_refuses_other_settings(ds, tmp_path):
    root, _ = ds
    before = {p.name: p.stat().st_mtime_ns for p in root.glob("shard-*.npz")}
    (root / "shard-00002.npz").unlink()
    (root / "shard-00004.npz").write_bytes(b"damaged")
    summary = make_dataset(root, homes=5, views=4, seed=3, size=(64, 36), depth_maps=True)
    assert summary["rendered_homes"] == 2 and summary["kept_homes"] == 3
    after = {p.name: p.stat().st_mtime_ns for p in root.glob("shard-*.npz")}
    assert all(after[n] == before[n] for n in ("shard-00000.npz", "shard-00001.npz", "shard-00003.npz"))
    with pytest.raises(DatasetError, match="other settings.*views_per_home"):
        make_dataset(root, homes=5, views=5, seed=3, size=(64, 36), depth_maps=True)


def test_split_is_fixed_by_home():
    a = {k: split_of(str(k)) for k in range(2000)}
    counts = {s: sum(v == s for v in a.values()) for s in ("train", "val", "test")}
    assert 0.75 < counts["train"] / 2000 < 0.85 and counts["val"] > 150 and counts["test"] > 150
    assert split_of("17") == a[17]  # depends on the home only


def test_same_seed_same_shard_bytes(tmp_path):
    a = make_dataset(tmp_path / "a", homes=1, views=3, seed=9, size=(48, 27))
    b = make_dataset(tmp_path / "b", homes=1, views=3, seed=9, size=(48, 27))
    assert (tmp_path / "a" / "shard-00000.npz").read_bytes() == (tmp_path / "b" / "shard-00000.npz").read_bytes()
    assert a["views"] == b["views"]


def test_torch_dataset_streams_a_split_once_per_epoch_across_workers(ds):
    import torch
    from torch.utils.data import DataLoader

    from semtrack.render.torch_dataset import RenderedViews

    root, _ = ds
    for split in ("train", "all"):
        data = RenderedViews(root, split, shuffle=True, seed=1)
        want = len(split_shards(root, split)) * 4
        assert len(data) == want
        seen = []
        for batch in DataLoader(data, batch_size=3, num_workers=2):
            assert batch["image"].shape[1:] == (3, 36, 64) and batch["image"].dtype == torch.float32
            assert batch["depth"].shape[1] == 40 and batch["classes"].dtype == torch.int64
            seen += [tuple(p) for p in batch["pose"].tolist()]
        assert len(seen) == want and len(set(seen)) == want


def test_stats(ds):
    root, _ = ds
    st = dataset_stats(root, "all")
    assert st["views"] == 20 and st["rays"] == 800
    assert abs(sum(st["class_frequency"].values()) - 1) < 1e-3
    assert len(st["class_frequency_per_ray"]["wall"]) == 40
    assert sum(st["depth_m"]["histogram_counts"]) == 800
    assert 0 <= st["furniture_occluded"]["any"] <= 1
    with pytest.raises(DatasetError, match="split"):
        dataset_stats(root, "holdout")
    with pytest.raises(DatasetError, match="manifest"):
        dataset_stats(root / "nope", "train")


def test_dataset_command(tmp_path, capsys):
    from semtrack.cli import main

    assert main(["dataset", "make", "--homes", "1", "--views", "2", "--size", "48x27", "-o", str(tmp_path / "d")]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["homes"] == 1
    assert main(["dataset", "stats", str(tmp_path / "d"), "--split", "all"]) == 0
    with pytest.raises(SystemExit) as exc:  # a count below 1: a usage error (semtrack.cli RANGES), exit 2
        main(["dataset", "make", "--homes", "0", "--views", "2", "-o", str(tmp_path / "e")])
    assert exc.value.code == 2


def test_a_test_set_alone_has_the_whole_datasets_homes_and_shards(tmp_path):
    homes = [k for k in range(40) if split_of(str(k)) == "test"][:2]
    n = homes[-1] + 1
    part = make_dataset(tmp_path / "part", homes=n, views=2, seed=0, size=(48, 27), splits=["test"])
    doc = read_manifest(tmp_path / "part")
    assert [h["index"] for h in doc["homes"]] == [k for k in range(n) if split_of(str(k)) == "test"]
    assert part["views"]["train"] == 0 and part["views"]["test"] == 2 * len(doc["homes"])
    whole = tmp_path / "whole"
    make_dataset(whole, homes=n, views=2, seed=0, size=(48, 27))
    for h in doc["homes"]:  # the same shard, byte for byte, as in the whole dataset
        assert (tmp_path / "part" / h["shard"]).read_bytes() == (whole / h["shard"]).read_bytes()
    assert split_shards(tmp_path / "part", "train") == []
    with pytest.raises(DatasetError, match="unknown split"):
        make_dataset(tmp_path / "bad", homes=3, views=1, size=(48, 27), splits=["tset"])
