"""PlanMaps: one lazily built, shared set of rasters, segments, casters and banks per plan and grid.

Rasterisations are counted by wrapping the functions of ``semtrack.floorplan.raster`` (and
``plan_segments``) wherever a semtrack module bound them, so a test sees every call, whichever
module makes it; production code holds no counters.
"""

from __future__ import annotations

import importlib
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from builders import two_room_floorplan
from semtrack.errors import ConfigError, TrackingError
from semtrack.floorplan import raster
from semtrack.floorplan.generator import generate_house
from semtrack.floorplan.segments import plan_segments
from semtrack.maps import PlanMaps
from semtrack.rays import RayCaster, build_raybank
from semtrack.rays.bank import bank_filename

SAMPLE = Path(__file__).resolve().parent.parent / "logs" / "sample_walk.mcap"
#: The rasterising functions of semtrack.floorplan.raster (plan_grid, with_clearance and
#: rooms_by_type compute from rasters or bounds, they draw nothing).
RASTERS = (
    "rasterize_semantics",
    "inside_mask",
    "room_masks",
    "room_type_masks",
    "polygon_mask",
    "free_space_mask",
    "obstacle_distance",
)
#: Modules that use the raster functions (imported before patching, so their bindings are seen).
USERS = (
    "semtrack.maps",
    "semtrack.rays.bank",
    "semtrack.rays.cast",
    "semtrack.localize.localizer",
    "semtrack.localize.sensor",
    "semtrack.track.tracker",
    "semtrack.sim.walk",
    "semtrack.eval.single",
)


def _replay_function():
    """``replay`` from wherever the run functions live (``semtrack.runs`` or ``semtrack.io.replay``)."""
    for name in ("semtrack.runs", "semtrack.io.replay"):
        try:
            module = importlib.import_module(name)
        except ImportError:
            continue
        if hasattr(module, "replay"):
            return module.replay
    pytest.skip("no replay function found")


@pytest.fixture
def calls(monkeypatch) -> Counter:
    """Counts of calls of each raster function, of ``plan_segments`` and of ``RayCaster()``."""
    from semtrack.floorplan import segments

    for name in USERS:
        importlib.import_module(name)
    counts: Counter = Counter()
    for module, names in ((raster, RASTERS), (segments, ("plan_segments",))):
        for name in names:
            original = getattr(module, name)

            def counted(*args, _name=name, _original=original, **kwargs):
                counts[_name] += 1
                return _original(*args, **kwargs)

            for mod in list(sys.modules.values()):
                if getattr(mod, "__name__", "").startswith("semtrack") and getattr(mod, name, None) is original:
                    monkeypatch.setattr(mod, name, counted)
    init = RayCaster.__init__

    def counted_init(self, *args, **kwargs):
        counts["RayCaster"] += 1
        init(self, *args, **kwargs)

    monkeypatch.setattr(RayCaster, "__init__", counted_init)
    return counts


@pytest.fixture(scope="module")
def house():
    return generate_house(3)


# ----------------------------------------------------------------------------- laziness
def test_nothing_is_computed_until_asked_for(calls, house):
    maps = PlanMaps(house, 0.1)
    assert maps.grid == raster.plan_grid(house, 0.1)
    assert calls == Counter()
    maps.free_space(0.1)
    assert calls == Counter(plan_segments=1, rasterize_semantics=1, inside_mask=1, obstacle_distance=1)
    for clearance in (0.3, 0.0, 0.1):
        maps.free_space(clearance)
    assert maps.obstacle_distance is not None and maps.inside is not None and maps.semantics is not None
    assert calls == Counter(plan_segments=1, rasterize_semantics=1, inside_mask=1, obstacle_distance=1)
    assert maps.room_type_index is not None and maps.room_type_masks is not None
    assert calls["room_masks"] == 1 and calls["room_type_masks"] == 0


def test_free_space_without_clearance_needs_no_distance_transform(calls, house):
    PlanMaps(house, 0.1).free_space(0.0)
    assert calls == Counter(plan_segments=1, rasterize_semantics=1, inside_mask=1)


# ----------------------------------------------------------------------------- sharing
def test_the_same_objects_are_returned_and_arrays_are_read_only(house, tmp_path):
    maps = PlanMaps(house, 0.1, cache_dir=tmp_path)
    for name in (
        "segments",
        "semantics",
        "inside",
        "obstacle_distance",
        "room_masks",
        "room_type_masks",
        "room_type_index",
    ):
        assert getattr(maps, name) is getattr(maps, name), name
    assert maps.free_space(0.2) is maps.free_space(0.2) and maps.free_space(0.0) is maps.free_space(-1.0)
    assert maps.free_space(0.2) is not maps.free_space(0.3)
    assert maps.caster() is maps.caster() and maps.caster(3.0) is not maps.caster()
    assert maps.bank(10.0) is maps.bank(10.0) and maps.bank(30.0) is not maps.bank(10.0)
    for a in (maps.inside, maps.free_space(0.2), maps.room_type_masks, maps.obstacle_distance):
        with pytest.raises(ValueError):
            a.flat[0] = a.flat[0]


def test_localizer_tracker_sensor_and_walk_planner_share_one_maps(calls, house):
    from semtrack.localize.localizer import Localizer
    from semtrack.localize.sensor import SimulatedSensor
    from semtrack.sim.walk import WalkPlanner
    from semtrack.track.tracker import Tracker

    maps = PlanMaps(house, 0.1, cache_dir=False)
    loc = Localizer(maps)
    assert loc.maps is maps and loc.caster is maps.caster() and loc.room_masks is maps.room_type_masks_open
    for first in (house, maps):
        tracker = Tracker(first, loc, {"method": "hybrid", "room_weight": 0.5})
        assert tracker.maps is maps and tracker.support is maps.free_space(tracker.conf.support_clearance_m)
    assert SimulatedSensor(maps).caster is loc.caster
    planner = WalkPlanner(maps)
    assert planner.maps is maps and planner.dist_m is maps.obstacle_distance
    assert calls == Counter(
        plan_segments=1, rasterize_semantics=1, inside_mask=1, obstacle_distance=1, room_masks=1, RayCaster=1
    )
    # A Localizer given a bare plan builds its own maps, which its tracker then uses.
    loc2 = Localizer(house, cache_dir=False)
    assert loc2.maps is not maps and Tracker(house, loc2).maps is loc2.maps


def test_a_tracker_refuses_other_maps_or_another_plan(house):
    from semtrack.localize.localizer import Localizer
    from semtrack.track.tracker import Tracker

    loc = Localizer(PlanMaps(house, 0.1, cache_dir=False))
    with pytest.raises(TrackingError, match="not the localizer's maps"):
        Tracker(PlanMaps(house, 0.1), loc)
    with pytest.raises(TrackingError, match="not the localizer's plan"):
        Tracker(two_room_floorplan(), loc)


def test_of_returns_given_maps_and_wraps_plans(house, tmp_path):
    maps = PlanMaps(house, 0.1, cache_dir=tmp_path)
    assert PlanMaps.of(maps) is maps and PlanMaps.of(maps, 0.1, str(tmp_path)) is maps
    wrapped = PlanMaps.of(house, 0.05, cache_dir=False)
    assert wrapped.plan is house and wrapped.resolution == 0.05 and wrapped.cache_dir is False
    assert PlanMaps.of(house).resolution == 0.1
    with pytest.raises(ConfigError, match="0.05 m cells"):
        PlanMaps.of(maps, 0.05)
    with pytest.raises(ConfigError, match="cache"):
        PlanMaps.of(maps, 0.1, cache_dir=tmp_path / "other")
    with pytest.raises(ConfigError):
        PlanMaps(house, 0.0)
    with pytest.raises(TypeError):
        PlanMaps(maps, 0.1)


# ----------------------------------------------------------------------------- correctness
@pytest.mark.parametrize("resolution", [0.05, 0.1, 0.13])
def test_maps_equal_the_direct_raster_functions(house, resolution):
    maps = PlanMaps(house, resolution)
    grid = raster.plan_grid(house, resolution)
    assert maps.grid == grid
    np.testing.assert_array_equal(maps.semantics, raster.rasterize_semantics(house, grid))
    np.testing.assert_array_equal(maps.inside, raster.inside_mask(house, grid))
    for clearance in (0.0, 0.1, 0.3):
        np.testing.assert_array_equal(maps.free_space(clearance), raster.free_space_mask(house, grid, clearance))
    np.testing.assert_array_equal(
        maps.obstacle_distance, raster.obstacle_distance(raster.free_space_mask(house, grid), grid)
    )
    np.testing.assert_array_equal(maps.room_type_masks, raster.room_type_masks(house, grid))
    assert maps.room_masks.shape == (len(house.rooms), *grid.shape)
    for mask, room in zip(maps.room_masks, house.rooms):
        np.testing.assert_array_equal(mask, raster.polygon_mask(grid, room.polygon))
    idx = maps.room_type_index
    np.testing.assert_array_equal(idx >= 0, maps.room_type_masks.any(axis=0))
    inside_rooms = idx >= 0
    assert maps.room_type_masks[(idx[inside_rooms], *np.nonzero(inside_rooms))].all()


def test_casters_and_banks_equal_direct_ones(tmp_path):
    plan = two_room_floorplan()
    maps = PlanMaps(plan, 0.1, cache_dir=tmp_path)
    assert maps.segments.edges.tobytes() == plan_segments(plan).edges.tobytes()
    rng = np.random.default_rng(0)
    xy, ang = rng.uniform((0.5, 0.5), (8.5, 3.5), (50, 2)), rng.uniform(-np.pi, np.pi, (50, 40))
    for max_range in (15.0, 3.0):
        a, b = maps.caster(max_range).cast(xy, ang), RayCaster(plan, max_range=max_range).cast(xy, ang)
        np.testing.assert_array_equal(a.depth, b.depth)
        np.testing.assert_array_equal(a.cls, b.cls)
    bank = maps.bank(10.0)
    direct = build_raybank(plan, 0.1, 10.0, cache_dir=False)
    assert bank.grid == direct.grid == maps.grid
    for name in ("depth", "cls", "inside"):
        np.testing.assert_array_equal(getattr(bank, name), getattr(direct, name))
    # The on-disk cache works as before: the bank was written, and other maps load it.
    assert (tmp_path / bank_filename(plan, 0.1, 36, 15.0)).exists()
    again = PlanMaps(plan, 0.1, cache_dir=tmp_path).bank(10.0)
    np.testing.assert_array_equal(again.depth, bank.depth)


def test_components_give_the_same_results_from_a_plan_or_its_maps(house):
    from semtrack.eval.single import sample_poses
    from semtrack.sim.walk import simulate_walk

    a = sample_poses(house, 20, np.random.default_rng(4))
    b = sample_poses(PlanMaps(house, 0.05), 20, np.random.default_rng(4))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(
        simulate_walk(house, 30, seed=2).poses, simulate_walk(PlanMaps(house, 0.1), 30, seed=2).poses
    )


# ----------------------------------------------------------------------------- a real run
@pytest.mark.skipif(not SAMPLE.exists(), reason="logs/sample_walk.mcap not generated")
def test_a_replay_rasterises_each_mask_kind_once(calls, tmp_path, monkeypatch):
    """A hybrid replay with soft room evidence uses every map a run needs (coarse and fine
    bank from an empty cache, free space at the support clearance, room masks, room lookup)."""
    monkeypatch.setenv("SEMTRACK_CACHE", str(tmp_path / "cache"))
    replay = _replay_function()
    metrics = replay(
        SAMPLE, tmp_path / "out.mcap", conf={"tracker": {"method": "hybrid", "room_weight": 0.5}}, progress=False
    )
    assert metrics["frames"] == 200
    assert calls == Counter(
        plan_segments=1, rasterize_semantics=1, inside_mask=1, obstacle_distance=1, room_masks=1, RayCaster=1
    )
    assert len(list((tmp_path / "cache").glob("raybank-*.npz"))) == 2  # coarse and fine, built


# --------------------------------------------------------------------------- room masks through doorways


def gap_floorplan():
    """Two rooms whose polygons stop at the faces of a 0.2 m wall (a ZInD-style plan: the wall's
    core belongs to no room), joined by a 0.9 m door in it, and a storage strip of type
    ``other`` along the top: a camera in the doorway is in no room (type ``other``, which the
    plan has), and a camera just inside a room at the doorway has its nearest cell in the gap."""
    from semtrack.floorplan.model import Floorplan, Opening, Room, Wall

    walls = (
        Wall((0, 0), (6, 0), 0.2),
        Wall((6, 0), (6, 4), 0.2),
        Wall((6, 4), (0, 4), 0.2),
        Wall((0, 4), (0, 0), 0.2),
        Wall((3, 0), (3, 3), 0.2),
        Wall((0, 3), (6, 3), 0.2),
    )
    openings = (Opening("door", 4, (3, 1.0), (3, 1.9), True),)
    rooms = (
        Room(((0.1, 0.1), (2.9, 0.1), (2.9, 2.9), (0.1, 2.9)), "living_room"),
        Room(((3.1, 0.1), (5.9, 0.1), (5.9, 2.9), (3.1, 2.9)), "bedroom"),
        Room(((0.1, 3.1), (5.9, 3.1), (5.9, 3.9), (0.1, 3.9)), "other"),
    )
    return Floorplan(walls, openings, rooms, outline=((0, 0), (6, 0), (6, 4), (0, 4)), name="gap")


def _excluded(maps, masks, poses):
    """How many poses have the true cell outside the mask of the room type the sensor reports
    there (types the plan lacks apply no mask)."""
    from semtrack.localize.sensor import SimulatedSensor

    sensor = SimulatedSensor(maps, "oracle", seed=0)
    n = 0
    for p in poses:
        t = sensor.room_type_at(p[:2])
        i, j = maps.grid.xy_to_ij(p[:2])
        n += int(masks[t].any() and not masks[t][i, j])
    return n


def test_room_masks_grow_through_doorways_and_gaps_and_keep_every_room_cell():
    from semtrack.semantics import ROOM_INDEX

    maps = PlanMaps(gap_floorplan(), 0.1, cache_dir=False)
    exact, open_ = maps.room_type_masks, maps.room_type_masks_open
    assert open_.shape == exact.shape and np.all(open_ >= exact) and not open_.flags.writeable
    # the door's cells (across the whole wall) are in both rooms it joins, and in `other`
    door = maps.doorway_cells
    i, j = maps.grid.xy_to_ij(np.array([[2.95, 1.45], [3.0, 1.45], [3.05, 1.45]])).T
    assert door[i, j].all()
    for t in ("living_room", "bedroom", "other"):
        assert open_[ROOM_INDEX[t]][i, j].all() and not exact[ROOM_INDEX[t]][i, j].all()
    # ... but a solid wall's core is not passed through to the other side
    i, j = maps.grid.xy_to_ij(np.array([3.2, 2.5]))
    assert not open_[ROOM_INDEX["living_room"]][i, j]
    # a plan whose rooms cover every cell gets the same masks (generated homes: rooms meet on
    # the wall centrelines), plus the doorways
    gen = PlanMaps(generate_house(3), 0.1, cache_dir=False)
    grown = gen.room_type_masks_open & ~gen.room_type_masks
    assert grown.any() and np.all(grown.any(axis=0) <= gen.doorway_cells)


@pytest.mark.parametrize("seed", [0, 1])
def test_room_mask_never_excludes_the_true_cell_of_a_camera_in_a_doorway(seed):
    from semtrack.eval.single import sample_stratum

    rng = np.random.default_rng(seed)
    maps = PlanMaps(gap_floorplan(), 0.1, cache_dir=False)
    poses = sample_stratum(maps.plan, "doorway", 300, rng)
    assert len(poses) == 300
    # the masks of the rooms alone exclude the true cell (the bug), the grown ones never do
    assert _excluded(maps, maps.room_type_masks, poses) > 30
    assert _excluded(maps, maps.room_type_masks_open, poses) == 0
    for house in (generate_house(10 + seed), generate_house(20 + seed)):
        maps = PlanMaps(house, 0.1, cache_dir=False)
        poses = sample_stratum(house, "doorway", 200, rng)
        assert _excluded(maps, maps.room_type_masks_open, poses) == 0
