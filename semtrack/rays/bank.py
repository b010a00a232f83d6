"""RayBank: depth and class of a ray from every cell centre at every heading, cached on disk.

Layout is heading-major, ``depth[k, i, j]`` for heading bin k (yaw = k * step) and cell (i, j):
a coarse volume reads, for one heading, all cells contiguously. The bank is computed once per
plan and parameters, for the cells inside the home only (others hold depth 0 and UNKNOWN), and
cached as ``raybank-<plan hash>-g<res>cm-h<headings>-r<range>m.npz``.
"""

from __future__ import annotations

import io
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, TypeAlias

import numpy as np
from numpy.typing import ArrayLike

from ..atomic import write_atomic
from ..errors import SemtrackError
from ..floorplan.model import Floorplan
from ..floorplan.raster import inside_mask, plan_grid
from ..geometry import Grid, heading_bins
from ..semantics import RayClass
from .cast import DEFAULT_DOOR_MIN_DIST, DEFAULT_MAX_RANGE, RayCaster

logger = logging.getLogger(__name__)

BANK_VERSION = 1
#: Default cell size of a bank, metres, and degrees between its headings (``LocalizerConf``).
DEFAULT_RESOLUTION = 0.1
DEFAULT_HEADING_STEP_DEG = 10.0

#: Where ray banks are cached: a folder, None for ``default_cache_dir()``, False for no cache.
CacheDir: TypeAlias = str | os.PathLike | Literal[False] | None


#: Bytes a ray bank holds per cell and heading: float32 depth and int8 class.
BANK_BYTES_PER_CELL_HEADING = 5
#: Bytes the localizer and the histogram tracker hold per cell and heading on top of their bank:
#: float32 score volumes and their scratch (``localize.volume``; measured: a 434 x 483 m plan at
#: 0.1 m, 36 headings, needed more than 23 GB in ``eval single``).
VOLUME_BYTES_PER_CELL_HEADING = 16
#: The environment variable that sets the memory a plan's banks and volumes may take, in GB
#: (default: half of this machine's memory).
MEMORY_LIMIT_ENV = "SEMTRACK_MAX_MEMORY_GB"


def memory_limit_bytes() -> int:
    """What a plan's banks and volumes may take: ``$SEMTRACK_MAX_MEMORY_GB``, else half of the
    machine's physical memory."""
    given = os.environ.get(MEMORY_LIMIT_ENV)
    if given:
        try:
            gb = float(given)
        except ValueError:
            raise SemtrackError(f"${MEMORY_LIMIT_ENV}={given!r}: expected a number of GB") from None
        if not gb > 0:
            raise SemtrackError(f"${MEMORY_LIMIT_ENV}={given!r}: expected a positive number of GB")
        return int(gb * 1e9)
    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") // 2)
    except (ValueError, OSError, AttributeError):  # not POSIX: no limit known
        return 1 << 62


def check_memory(plan: Floorplan, resolution: float, num_headings: int, bytes_per_cell_heading: int, what: str) -> int:
    """The bytes ``what`` (``a ray bank``, ``the localizer's bank and volumes``) will take on
    ``plan`` at ``resolution`` and ``num_headings``, checked before any work against
    ``memory_limit_bytes``: over it is a SemtrackError with the estimate and what to change."""
    h, w = plan_grid(plan, resolution).shape
    need = h * w * num_headings * bytes_per_cell_heading
    limit = memory_limit_bytes()
    if need > limit:
        x0, y0, x1, y1 = plan.bounds
        raise SemtrackError(
            f"plan {plan.name or '(unnamed)'} ({x1 - x0:.0f} x {y1 - y0:.0f} m) at {resolution:g} m cells is "
            f"{h} x {w} cells x {num_headings} headings: {what} would need about {need / 1e9:.1f} GB, over the "
            f"{limit / 1e9:.1f} GB allowed (${MEMORY_LIMIT_ENV}, default half this machine's memory); use "
            f"coarser cells or headings (--set localizer.resolution=..., localizer.heading_step_deg=...)"
        )
    return need


def default_cache_dir() -> Path:
    """``$SEMTRACK_CACHE`` or ``~/.cache/semtrack``."""
    return Path(os.environ.get("SEMTRACK_CACHE", Path.home() / ".cache" / "semtrack"))


@dataclass(frozen=True)
class RayBank:
    """Depth (O, H, W) float32 metres and class (O, H, W) int8 for ``grid`` x O headings."""

    grid: Grid
    depth: np.ndarray
    cls: np.ndarray
    inside: np.ndarray
    max_range: float
    plan_hash: str

    @property
    def num_headings(self) -> int:
        return self.depth.shape[0]

    @property
    def heading_step_rad(self) -> float:
        return 2 * np.pi / self.num_headings

    @property
    def nbytes(self) -> int:
        return self.depth.nbytes + self.cls.nbytes + self.inside.nbytes

    def lookup(self, xy: ArrayLike, yaw_rad: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Depth and class of the nearest cell and nearest heading bin, for points (..., 2) and
        absolute yaws broadcastable with their leading shape. Points off the grid raise."""
        ij = self.grid.xy_to_ij(xy)
        if not np.all(self.grid.contains_ij(ij)):
            raise SemtrackError("RayBank.lookup: a point lies outside the bank's grid")
        k = np.rint(np.asarray(yaw_rad) / self.heading_step_rad).astype(np.int64) % self.num_headings
        return self.depth[k, ij[..., 0], ij[..., 1]], self.cls[k, ij[..., 0], ij[..., 1]]

    def save(self, path: str | os.PathLike) -> None:
        """Write the bank to ``path`` (.npz, atomically)."""
        buf = io.BytesIO()
        np.savez(
            buf,
            version=BANK_VERSION,
            depth=self.depth,
            cls=self.cls,
            inside=self.inside,
            grid=np.array([*self.grid.origin_xy, self.grid.resolution, *self.grid.shape]),
            max_range=self.max_range,
            plan_hash=self.plan_hash,
        )
        write_atomic(path, buf.getvalue())

    @classmethod
    def load(cls, path: str | os.PathLike) -> RayBank:
        """Read a bank written by ``save``; another ``BANK_VERSION`` raises."""
        with np.load(path) as z:
            if int(z["version"]) != BANK_VERSION:
                raise SemtrackError(f"{path}: ray bank version {int(z['version'])}, expected {BANK_VERSION}")
            g = z["grid"]
            grid = Grid((float(g[0]), float(g[1])), float(g[2]), (int(g[3]), int(g[4])))
            return cls(grid, z["depth"], z["cls"], z["inside"], float(z["max_range"]), str(z["plan_hash"]))


def bank_filename(
    plan: Floorplan,
    resolution: float,
    num_headings: int,
    max_range: float,
    door_min_dist: float = DEFAULT_DOOR_MIN_DIST,
) -> str:
    """The cache file name of a bank: plan content hash and every parameter the bank depends on
    (the door distance only when it is not the default, so existing cache files keep their names)."""
    door = "" if door_min_dist == DEFAULT_DOOR_MIN_DIST else f"-d{door_min_dist:g}m"
    return f"raybank-{plan.content_hash()}-g{resolution * 100:g}cm-h{num_headings}-r{max_range:g}m{door}.npz"


def build_raybank(
    plan: Floorplan,
    resolution: float = DEFAULT_RESOLUTION,
    heading_step_deg: float = DEFAULT_HEADING_STEP_DEG,
    max_range: float = DEFAULT_MAX_RANGE,
    door_min_dist: float = DEFAULT_DOOR_MIN_DIST,
    cache_dir: CacheDir = None,
    overwrite: bool = False,
    progress: bool | None = None,
    caster: RayCaster | None = None,
    inside: np.ndarray | None = None,
) -> RayBank:
    """Build the bank of ``plan`` or load it from ``cache_dir`` (default ``default_cache_dir()``;
    pass ``cache_dir=False`` to skip the cache).

    :param resolution: cell size, metres (0.1 for coarse volumes).
    :param heading_step_deg: degrees between heading bins; must divide 360 (10 coarse, 1 fine).
    :param progress: a progress bar on stderr: True at once, None once the build has taken a
        second (long work is never silent), False never.
    :raises SemtrackError: the bank would need more memory than ``memory_limit_bytes`` (checked
        before any work).
    :param caster: a ``RayCaster`` of ``plan`` with this ``max_range`` and ``door_min_dist``, to
        reuse (``PlanMaps.bank`` passes its shared one); None builds one.
    :param inside: the plan's ``inside_mask`` on ``plan_grid(plan, resolution)``, to reuse;
        None rasterises it. Both are only used when the bank is built, not when it is loaded.
    """
    num_headings = round(360.0 / heading_step_deg)
    if num_headings < 1 or abs(num_headings * heading_step_deg - 360.0) > 1e-6:
        raise SemtrackError(f"heading step {heading_step_deg} deg does not divide 360")
    check_memory(plan, resolution, num_headings, BANK_BYTES_PER_CELL_HEADING, "its ray bank")
    path = None
    if cache_dir is not False:
        path = Path(cache_dir or default_cache_dir()) / bank_filename(
            plan, resolution, num_headings, max_range, door_min_dist
        )
        if path.exists() and not overwrite:
            logger.info("Skipping ray bank build, loading %s", path)
            try:
                return RayBank.load(path)
            except Exception as exc:  # a damaged cache file is rebuilt, never trusted
                logger.warning("Ignoring unreadable ray bank cache %s (%s)", path, exc)
    grid = plan_grid(plan, resolution)
    if inside is None:
        inside = inside_mask(plan, grid)
    elif inside.shape != grid.shape:
        raise SemtrackError(f"build_raybank: inside mask {inside.shape} does not match the grid {grid.shape}")
    caster = caster or RayCaster(plan, max_range=max_range, door_min_dist=door_min_dist)
    centres = grid.cell_centers()[inside]  # N, 2
    depth = np.zeros((num_headings, *grid.shape), np.float32)
    cls = np.full((num_headings, *grid.shape), int(RayClass.UNKNOWN), np.int8)
    idx = np.flatnonzero(inside.ravel())
    # chunks of about 50k rays: a bar (shown at once with progress=True; with None, once the
    # build has taken a second) moves every fraction of a second whatever the plan's size
    n_chunks = max(1, min(5000, len(centres) * num_headings // 50_000))
    chunks = np.array_split(np.arange(len(centres)), min(n_chunks, max(1, len(centres))))
    from tqdm import tqdm

    t0 = time.perf_counter()
    d_flat, c_flat = depth.reshape(num_headings, -1), cls.reshape(num_headings, -1)
    bar = tqdm(chunks, desc="ray bank", unit="chunk", disable=progress is False, delay=0 if progress else 1.0)
    for chunk in bar:
        hits = caster.cast_headings(centres[chunk], heading_bins(num_headings))
        d_flat[:, idx[chunk]] = hits.depth
        c_flat[:, idx[chunk]] = hits.cls
    logger.info("Built ray bank %s x %d headings in %.2f s", grid.shape, num_headings, time.perf_counter() - t0)
    bank = RayBank(grid, depth, cls, inside, float(max_range), plan.content_hash())
    if path is not None:
        bank.save(path)
    return bank
