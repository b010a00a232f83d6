"""semtrack.rays.bank: the RayBank against exact casting on generated and real (R2V, ILC) plans, its
layout and lookup, and the bank cache."""

import numpy as np
import pytest

from builders import box_floorplan, r2v_dev_files, two_room_floorplan
from semtrack.floorplan.raster import plan_grid
from semtrack.geometry import heading_bins
from semtrack.rays import RayCaster, build_raybank, cast_reference
from semtrack.rays.bank import RayBank


def _grazing(segments, xy, angle, eps=2e-4):
    """A ray grazes a corner when a tiny change of angle changes what it hits."""
    d = [cast_reference(segments, xy, angle + s) for s in (-eps, eps)]
    return abs(d[0][0] - d[1][0]) > 0.05 or d[0][1] != d[1][1]


def _bank_agreement(plan, samples, seed):
    bank = build_raybank(plan, resolution=0.1, heading_step_deg=10, cache_dir=False)
    return _bank_agreement_on(bank, plan, samples, seed)


def _bank_agreement_on(bank, plan, samples, seed):
    """|bank depth - exact depth| and class agreement at random inside cells and headings,
    with rays that graze a corner excepted and counted."""
    caster = RayCaster(plan)
    rng = np.random.default_rng(seed)
    ii, jj = np.nonzero(bank.inside)
    pick = rng.choice(len(ii), size=samples)
    ks = rng.integers(0, bank.num_headings, size=samples)
    centres = bank.grid.ij_to_xy(np.stack([ii[pick], jj[pick]], 1))
    yaws = heading_bins(bank.num_headings)[ks]
    errs, agree, grazing = [], [], 0
    for (x, y), k, yaw, i, j in zip(centres, ks, yaws, ii[pick], jj[pick]):
        if _grazing(caster.segments, (x, y), yaw):
            grazing += 1
            continue
        d, c = cast_reference(caster.segments, (x, y), yaw)
        errs.append(abs(float(bank.depth[k, i, j]) - d))
        agree.append(int(bank.cls[k, i, j]) == c)
    return np.array(errs), np.mean(agree), grazing


def test_bank_agrees_with_exact_casting_on_generated_plans():
    from semtrack.floorplan.generator import generate_house

    for seed in range(3):
        errs, agree, grazing = _bank_agreement(generate_house(seed), 400, seed)
        assert np.median(errs) <= 0.01 and np.percentile(errs, 99) <= 0.05
        assert agree >= 0.99
        assert grazing < 0.05 * 400  # counted, and rare


def test_bank_agrees_with_exact_casting_on_r2v_plans():
    from semtrack.floorplan.importers.r2v import import_r2v

    for path in r2v_dev_files()[::300][:3]:
        errs, agree, grazing = _bank_agreement(import_r2v(path), 400, 1)
        assert np.median(errs) <= 0.01 and np.percentile(errs, 99) <= 0.05, path
        assert agree >= 0.99, path
        assert grazing < 0.05 * 400, path


def test_bank_layout_and_lookup():
    plan = two_room_floorplan()
    bank = build_raybank(plan, resolution=0.1, heading_step_deg=10, cache_dir=False)
    assert bank.grid == plan_grid(plan, 0.1)
    assert bank.depth.shape == (36, *bank.grid.shape) and bank.depth.dtype == np.float32
    caster = RayCaster(plan)
    xy = bank.grid.ij_to_xy(bank.grid.xy_to_ij([3.0, 1.0]))  # a cell centre
    for yaw in (0.0, np.pi / 2, np.deg2rad(-170)):
        d, c = bank.lookup(xy, yaw)
        _, hits = caster.cast_fan((*xy, yaw), 1, 0.0)
        assert d == pytest.approx(hits.depth[0], abs=1e-5) and c == hits.cls[0]
    assert not bank.inside[tuple(bank.grid.xy_to_ij([-0.15, 2.0]))]


def test_bank_cache_is_keyed_by_content_and_parameters(tmp_path):
    plan = box_floorplan()
    a = build_raybank(plan, 0.1, 10, cache_dir=tmp_path)
    files = list(tmp_path.glob("raybank-*.npz"))
    assert len(files) == 1 and "-g10cm-h36-r15m" in files[0].name
    b = build_raybank(plan, 0.1, 10, cache_dir=tmp_path)  # loaded, identical
    np.testing.assert_array_equal(a.depth, b.depth)
    build_raybank(plan, 0.1, 30, cache_dir=tmp_path)
    build_raybank(box_floorplan(width=5.0), 0.1, 10, cache_dir=tmp_path)
    assert len(list(tmp_path.glob("raybank-*.npz"))) == 3
    # A damaged cache file is rebuilt, not trusted.
    files[0].write_bytes(b"garbage")
    c = build_raybank(plan, 0.1, 10, cache_dir=tmp_path)
    np.testing.assert_array_equal(a.depth, c.depth)
    assert isinstance(RayBank.load(files[0]), RayBank)


def test_heading_step_must_divide_360():
    from semtrack.errors import SemtrackError

    with pytest.raises(SemtrackError, match="does not divide 360"):
        build_raybank(box_floorplan(), 0.1, 7.0, cache_dir=False)


@pytest.mark.slow
def test_ilc_mall_floor_imports_and_its_bank_builds():
    from builders import DATA
    from semtrack.floorplan.importers.geojson import import_geojson

    plan = import_geojson(DATA / "ilc2020_site1_F1" / "geojson_map.json")
    bank = build_raybank(plan, resolution=0.5, heading_step_deg=10, cache_dir=False)
    assert bank.inside.sum() > 0.3 * bank.inside.size
    errs, agree, grazing = _bank_agreement_on(bank, plan, 300, seed=2)
    assert np.median(errs) <= 0.01 and np.percentile(errs, 99) <= 0.05
    assert agree >= 0.99
