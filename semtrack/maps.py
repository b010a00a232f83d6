"""``PlanMaps``: everything derived from one floorplan on one grid, computed once and shared.

A run needs the same plan-derived arrays in many places: the ray bank and its inside mask
(``rays.bank``), the room-type masks of the volume's room mask (``localize.localizer``), the free
space the filters live on and the room of each cell (``track.tracker``), the free space at two
clearances, the distance to obstacles and the cells of each room (``sim.walk``), the free cells
inside rooms (``eval.single.sample_poses``), and the plan's segments and an exact ray caster (the
localizer's refinement and the simulated sensor). Each of these is an attribute of one
``PlanMaps``, computed the first time it is asked for and then returned as the same array::

    maps = PlanMaps(plan, 0.1)               # rasterises nothing yet
    loc = Localizer(maps)                    # bank, caster, room-type masks
    tracker = Tracker(maps, loc)             # free space from the same semantic and inside masks
    planner = WalkPlanner(maps)              # ... and the same obstacle distance

Components take a ``PlanMaps`` or, for convenience, a ``Floorplan``, and turn either into maps
with ``PlanMaps.of`` (the one way they do it): a ``PlanMaps`` is used as it is, a ``Floorplan``
gets maps of its own. Maps are shared only when the same object is passed around, so a run
builds one and hands it to every component (a ``Tracker`` always uses its localizer's).

What is computed from what (each raster function of ``floorplan.raster`` runs at most once):

==========================  ===================================================================
attribute                   from
==========================  ===================================================================
``grid``                    ``plan_grid(plan, resolution)`` (no rasterising)
``segments``                ``plan_segments(plan)``
``semantics``               ``rasterize_semantics(segments, grid)``
``inside``                  ``inside_mask(plan, grid)``
``free_space(0)``           ``semantics == FREE`` and ``inside``
``obstacle_distance``       ``obstacle_distance(free_space(0), grid)``
``free_space(c)``, c > 0    ``with_clearance(free_space(0), obstacle_distance, c, grid)``
``room_masks``              ``room_masks(plan, grid)`` (one mask per room)
``room_type_masks``         ``rooms_by_type(plan, room_masks)``
``room_type_index``         ``room_type_masks``
``doorway_cells``           the door openings of ``plan``, each widened across its wall
``room_type_masks_open``    ``room_masks`` grown through ``doorway_cells`` and wall gaps (the
                            localizer's room mask)
``caster(r, d)``            ``RayCaster(segments, r, d)``, one per (max range, door distance)
``bank(step, r, d)``        ``build_raybank`` with the shared caster and ``inside``, one per
                            (heading step, max range, door distance); on-disk cache as always
==========================  ===================================================================

Arrays are returned read-only: they are shared, so a consumer that wants to change one copies it
first (``mask & other`` makes a new array; ``mask &= other`` raises).
"""

from __future__ import annotations

from functools import cached_property
from pathlib import Path

import numpy as np

from .errors import ConfigError, SemtrackError
from .floorplan import raster
from .floorplan.model import Floorplan
from .floorplan.segments import Segments, plan_segments
from .geometry import Grid
from .rays.bank import DEFAULT_HEADING_STEP_DEG, DEFAULT_RESOLUTION, CacheDir, RayBank, build_raybank
from .rays.cast import DEFAULT_DOOR_MIN_DIST, DEFAULT_MAX_RANGE, RayCaster


def _shared(a: np.ndarray) -> np.ndarray:
    """``a``, made read-only: it is handed to several consumers."""
    a.setflags(write=False)
    return a


def _cache_key(cache_dir: CacheDir) -> Path | bool | None:
    """``cache_dir`` in a form that compares equal for equal folders ("a" and Path("a"))."""
    return cache_dir if cache_dir is None or cache_dir is False else Path(cache_dir)


class PlanMaps:
    """The rasters, segments, caster and ray banks of one floorplan on one grid, built lazily.

    Creating a ``PlanMaps`` computes nothing; each attribute is computed on first use and the
    same object is returned afterwards (arrays read-only). Keyed variants (free space per
    clearance, casters, banks) are cached per key.

    :param plan: the floorplan.
    :param resolution: cell size of the grid, metres.
    :param cache_dir: where ray banks are cached on disk (``rays.bank.build_raybank``): a
        folder, None for ``$SEMTRACK_CACHE`` or ``~/.cache/semtrack``, False for no cache.
    """

    def __init__(self, plan: Floorplan, resolution: float = DEFAULT_RESOLUTION, cache_dir: CacheDir = None) -> None:
        if not isinstance(plan, Floorplan):
            raise TypeError(f"PlanMaps: expected a Floorplan, got {type(plan).__name__}")
        if not (resolution > 0 and np.isfinite(resolution)):
            raise ConfigError(f"PlanMaps: resolution must be a positive number of metres, got {resolution}")
        self.plan = plan
        self.resolution = float(resolution)
        self.cache_dir = cache_dir
        self._free: dict[float, np.ndarray] = {}
        self._casters: dict[tuple[float, float], RayCaster] = {}
        self._banks: dict[tuple[float, float, float], RayBank] = {}

    @classmethod
    def of(cls, source: Floorplan | PlanMaps, resolution: float | None = None, cache_dir: CacheDir = None) -> PlanMaps:
        """The maps a component works on: ``source`` itself when it is a ``PlanMaps``, new maps
        of ``source`` when it is a ``Floorplan``.

        :param resolution: the cell size the component needs, metres; None: any (a Floorplan
            is wrapped at ``rays.bank.DEFAULT_RESOLUTION``, the localizer's grid). Maps at another resolution raise.
        :param cache_dir: the bank cache of new maps; given with a ``PlanMaps``, it must be the
            maps' own (or None).
        :raises ConfigError: ``source`` is a ``PlanMaps`` whose resolution or cache folder
            differs from the ones asked for.
        """
        if isinstance(source, PlanMaps):
            if resolution is not None and float(resolution) != source.resolution:
                raise ConfigError(
                    f"maps of plan {source.plan.name!r} are at {source.resolution} m, "
                    f"but {resolution} m cells are asked for"
                )
            if cache_dir is not None and _cache_key(cache_dir) != _cache_key(source.cache_dir):
                raise ConfigError(
                    f"maps of plan {source.plan.name!r} cache their banks in {source.cache_dir!r}, not {cache_dir!r}"
                )
            return source
        return cls(source, DEFAULT_RESOLUTION if resolution is None else resolution, cache_dir)

    def __repr__(self) -> str:
        return f"PlanMaps({self.plan.name!r}, {self.resolution:g} m)"

    # ------------------------------------------------------------------ geometry
    @cached_property
    def grid(self) -> Grid:
        """The grid of every raster and bank: the plan's bounds plus one cell (``plan_grid``)."""
        return raster.plan_grid(self.plan, self.resolution)

    @cached_property
    def segments(self) -> Segments:
        """The plan's obstacle edges, pieces and doorways (``plan_segments``)."""
        return plan_segments(self.plan)

    # ------------------------------------------------------------------ rasters
    @cached_property
    def semantics(self) -> np.ndarray:
        """uint8 (H, W): RayClass id of the obstacle covering each cell, ``raster.FREE`` elsewhere."""
        return _shared(raster.rasterize_semantics(self.segments, self.grid))

    @cached_property
    def inside(self) -> np.ndarray:
        """bool (H, W): cell centre inside the home (the cells a ray bank holds rays for)."""
        return _shared(raster.inside_mask(self.plan, self.grid))

    def free_space(self, clearance: float = 0.0) -> np.ndarray:
        """bool (H, W): cells inside the home, on no obstacle, and at least ``clearance`` metres
        from any obstacle (equal to ``raster.free_space_mask(plan, grid, clearance)``; cached per
        clearance, all from one semantic raster, inside mask and obstacle distance)."""
        key = max(float(clearance), 0.0)
        if key not in self._free:
            if key == 0.0:
                free = (self.semantics == raster.FREE) & self.inside
            else:
                free = raster.with_clearance(self.free_space(0.0), self.obstacle_distance, key, self.grid)
            self._free[key] = _shared(free)
        return self._free[key]

    @cached_property
    def obstacle_distance(self) -> np.ndarray:
        """float32 (H, W): metres from each free cell (``free_space(0)``) to the nearest cell that is
        not free; 0 on obstacles and outside the home."""
        return _shared(raster.obstacle_distance(self.free_space(0.0), self.grid))

    @cached_property
    def room_masks(self) -> np.ndarray:
        """bool (R, H, W): the cells of each room of ``plan.rooms``, in order (rooms sharing a
        wall may share the cells on it)."""
        return _shared(raster.room_masks(self.plan, self.grid))

    @cached_property
    def room_type_masks(self) -> np.ndarray:
        """bool (T, H, W), T = len(ROOM_TYPES): the cells of the rooms of each type."""
        return _shared(raster.rooms_by_type(self.plan, self.room_masks))

    @cached_property
    def room_type_index(self) -> np.ndarray:
        """int64 (H, W): the room type (index in ROOM_TYPES) of each cell, -1 outside every room;
        a cell on the wall between rooms of two types gets the later type in ROOM_TYPES."""
        masks = self.room_type_masks
        idx = np.full(self.grid.shape, -1, np.int64)
        for t in range(masks.shape[0]):
            idx[masks[t]] = t
        return _shared(idx)

    @cached_property
    def doorway_cells(self) -> np.ndarray:
        """bool (H, W): cells inside the home whose centre lies in a door opening: the opening's
        span along its wall, widened across it to half the wall's thickness plus one cell on
        each side (a camera standing in the doorway has its nearest cell here)."""
        g = self.grid
        out = np.zeros(g.shape, bool)
        for o in self.plan.openings:
            if o.kind != "door":
                continue
            a, b = np.asarray(o.a, np.float64), np.asarray(o.b, np.float64)
            length = float(np.hypot(*(b - a)))
            if length == 0.0:
                continue
            u = (b - a) / length
            half = self.plan.walls[o.wall].thickness / 2 + self.resolution
            # the cells whose centre lies in the quad: along u within [0, length], across within half
            lo, hi = np.minimum(a, b) - half, np.maximum(a, b) + half
            (i0, j0), (i1, j1) = g.xy_to_ij(np.stack([lo, hi]))
            i0, i1 = max(int(i0) - 1, 0), min(int(i1) + 2, g.shape[0])
            j0, j1 = max(int(j0) - 1, 0), min(int(j1) + 2, g.shape[1])
            if i0 >= i1 or j0 >= j1:
                continue
            ii, jj = np.mgrid[i0:i1, j0:j1]
            d = g.ij_to_xy(np.stack([ii.ravel(), jj.ravel()], axis=1)) - a
            along, across = d @ u, d @ np.array([-u[1], u[0]])
            hit = (along >= 0) & (along <= length) & (np.abs(across) <= half)
            out[ii.ravel()[hit], jj.ravel()[hit]] = True
        return _shared(out & self.inside)

    @cached_property
    def room_type_masks_open(self) -> np.ndarray:
        """bool (T, H, W): ``room_type_masks`` with every room grown through its doorways and
        wall gaps, the room mask of the localizer.

        A camera standing in a doorway or a wall gap is in one room, or (between polygons) in
        none (type ``other``), while the cell nearest to it may belong to the neighbouring room
        or to no room. So each room also owns the cells of ``doorway_cells`` and the cells inside
        the home in no room (gaps, wall cores) within its walls' thickness plus two cells of it;
        and when the plan has rooms of type ``other``, that type also owns every cell in no
        room and the cells next to them. Nothing is taken away: each mask contains the
        ``room_type_masks`` one.
        """
        import cv2

        from .semantics import ROOM_TYPES

        rooms = self.room_masks
        exact = self.room_type_masks
        if rooms.shape[0] == 0:
            return exact
        unassigned = self.inside & ~rooms.any(axis=0)
        passable = (self.doorway_cells | unassigned).astype(bool)
        thick = max((w.thickness for w in self.plan.walls), default=0.0)
        r = int(np.ceil(min(thick + 2 * self.resolution, 1.0) / self.resolution))
        disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        out = exact.copy()
        for room, mask in zip(self.plan.rooms, rooms):
            grown = cv2.dilate(mask.astype(np.uint8), disc).astype(bool)
            out[ROOM_TYPES.index(room.type)] |= grown & passable
        other = ROOM_TYPES.index("other")
        if exact[other].any():
            near = cv2.dilate(unassigned.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
            out[other] |= near & self.inside
        return _shared(out)

    # ------------------------------------------------------------------ rays
    def caster(self, max_range: float = DEFAULT_MAX_RANGE, door_min_dist: float = DEFAULT_DOOR_MIN_DIST) -> RayCaster:
        """The exact ray caster of the plan for these ray settings (one per pair, on ``segments``)."""
        key = (float(max_range), float(door_min_dist))
        if key not in self._casters:
            self._casters[key] = RayCaster(self.segments, max_range=key[0], door_min_dist=key[1])
        return self._casters[key]

    def bank(
        self,
        heading_step_deg: float = DEFAULT_HEADING_STEP_DEG,
        max_range: float = DEFAULT_MAX_RANGE,
        door_min_dist: float = DEFAULT_DOOR_MIN_DIST,
        progress: bool | None = None,
    ) -> RayBank:
        """The ray bank on ``grid`` with this heading step (10 degrees: the coarse bank, 1: the
        fine bank of particle scoring), loaded from or saved to ``cache_dir`` like
        ``build_raybank``; built with the shared ``caster`` and ``inside`` mask, once per key.

        :param progress: a progress bar while building (None: once it has taken a second).
        """
        key = (float(heading_step_deg), float(max_range), float(door_min_dist))
        if key not in self._banks:
            bank = build_raybank(
                self.plan,
                self.resolution,
                key[0],
                key[1],
                key[2],
                cache_dir=self.cache_dir,
                progress=progress,
                caster=self.caster(key[1], key[2]),
                inside=self.inside,
            )
            if bank.grid != self.grid:
                raise SemtrackError(
                    f"ray bank of plan {self.plan.name!r} is on {bank.grid}, not on the maps' "
                    f"{self.grid}: a stale cache file? rebuild it (semtrack raybank --rebuild)"
                )
            self._banks[key] = bank
        return self._banks[key]


__all__ = ["PlanMaps"]
