"""Ray casting: door rule and range, the fast caster against the plain reference, the RayBank
against exact casting on generated and real (R2V) plans, and the bank cache."""

import numpy as np
import pytest

from builders import box_floorplan, r2v_dev_files, two_room_floorplan
from semtrack.geometry import heading_bins
from semtrack.floorplan.raster import plan_grid
from semtrack.rays import RayCaster, build_raybank, cast_reference
from semtrack.rays.bank import RayBank
from semtrack.semantics import RayClass


def test_known_rays_in_a_box():
    caster = RayCaster(box_floorplan(thickness=0.1))
    # From the centre looking +x: the window in the right wall, at 2 m minus half the thickness.
    _, hits = caster.cast_fan((2.0, 1.5, 0.0), 1, 0.0)
    assert hits.depth[0] == pytest.approx(1.95) and hits.cls[0] == RayClass.WINDOW
    # Looking +y: the top wall.
    _, hits = caster.cast_fan((2.0, 1.5, np.pi / 2), 1, 0.0)
    assert hits.depth[0] == pytest.approx(1.45) and hits.cls[0] == RayClass.WALL
    # Looking -y through the open door (x in 1.0..1.8): nothing behind within range -> DOOR at 15 m.
    _, hits = caster.cast_fan((1.4, 1.5, -np.pi / 2), 1, 0.0)
    assert hits.depth[0] == pytest.approx(15.0) and hits.cls[0] == RayClass.DOOR


def test_door_rule_open_closed_and_near_camera():
    plan = two_room_floorplan()
    caster = RayCaster(plan)
    # Through the open interior door (x = 6, y 1.0..1.9) into the kitchen: depth of the far wall.
    _, hits = caster.cast_fan((3.0, 1.45, 0.0), 1, 0.0)
    assert hits.cls[0] == RayClass.DOOR and hits.depth[0] == pytest.approx(9.0 - 0.1 - 3.0)
    # The same doorway crossed only 0.3 m from the camera does not label the ray DOOR.
    _, hits = caster.cast_fan((5.7, 1.45, 0.0), 1, 0.0)
    assert hits.cls[0] == RayClass.WALL and hits.depth[0] == pytest.approx(9.0 - 0.1 - 5.7)
    # The closed entrance (y = 0, x 2.0..2.9) stops the ray as DOOR.
    _, hits = caster.cast_fan((2.45, 2.0, -np.pi / 2), 1, 0.0)
    assert hits.cls[0] == RayClass.DOOR and hits.depth[0] == pytest.approx(2.0 - 0.1)


def test_max_range_gives_unknown():
    caster = RayCaster(two_room_floorplan(), max_range=3.0)
    _, hits = caster.cast_fan((1.0, 2.0, 0.0), 1, 0.0)
    assert hits.depth[0] == 3.0 and hits.cls[0] == RayClass.UNKNOWN


def test_fan_angles_are_centred_on_the_heading():
    caster = RayCaster(box_floorplan())
    angles, hits = caster.cast_fan((2.0, 1.5, 0.3), 9, np.deg2rad(80))
    np.testing.assert_allclose(angles, 0.3 + np.deg2rad(np.linspace(-40, 40, 9)))
    assert hits.depth.shape == (9,)


def _random_rays(plan, n, rng):
    x0, y0, x1, y1 = plan.bounds
    xy = rng.uniform([x0 - 1, y0 - 1], [x1 + 1, y1 + 1], size=(n, 2))
    return xy, rng.uniform(-np.pi, np.pi, size=n)


@pytest.mark.parametrize("plan", [box_floorplan(), two_room_floorplan(), box_floorplan(thickness=0.0)],
                         ids=["box", "two-room", "thin-walls"])
def test_fast_caster_matches_the_reference(plan):
    rng = np.random.default_rng(0)
    caster = RayCaster(plan, bin_size=0.37)
    xy, ang = _random_rays(plan, 2000, rng)
    hits = caster.cast(xy, ang[:, None])
    ref = np.array([cast_reference(caster.segments, p, a) for p, a in zip(xy, ang)])
    np.testing.assert_allclose(hits.depth[:, 0], ref[:, 0], atol=1e-9)
    assert np.mean(hits.cls[:, 0] == ref[:, 1]) == 1.0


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


def test_ilc_mall_floor_imports_and_its_bank_builds():
    from builders import DATA
    from semtrack.floorplan.importers.geojson import import_geojson

    plan = import_geojson(DATA / "ilc2020_site1_F1" / "geojson_map.json")
    bank = build_raybank(plan, resolution=0.5, heading_step_deg=10, cache_dir=False)
    assert bank.inside.sum() > 0.3 * bank.inside.size
    errs, agree, grazing = _bank_agreement_on(bank, plan, 300, seed=2)
    assert np.median(errs) <= 0.01 and np.percentile(errs, 99) <= 0.05
    assert agree >= 0.99
