"""Exact ray casting against a floorplan's segments, compiled with numba.

Rays are intersected analytically with the plan's obstacle edges (``segments.plan_segments``);
a uniform grid of bins over the plan lists the edges (and, separately, the doorways) near each
bin, and each ray walks the bins in order (Amanatides & Woo) until the nearest hit is inside the
bin walked, noting the doorways it crosses on the way (testing every doorway of the plan per ray
cost a third of the cast on a 16-room home). numba compiles the
inner loop: a per-ray Python loop costs ~1 ms a ray (the reference implementations' rate); this
costs well under a microsecond.

Door rule (the reference implementation's): a closed door stops a ray as DOOR; an open door lets
it through, and the ray is labelled DOOR if it crosses the doorway more than ``door_min_dist``
metres from the camera, with the depth of what it hits behind. No hit within ``max_range``:
depth = max_range, class UNKNOWN (or DOOR if an open doorway was crossed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike

from ..floorplan.model import Floorplan
from ..floorplan.segments import Segments, plan_segments
from ..semantics import RayClass

DEFAULT_MAX_RANGE = 15.0
DEFAULT_DOOR_MIN_DIST = 0.6
_EPS_T = 1e-9
_TIE = 1e-9
_UNKNOWN = int(RayClass.UNKNOWN)
_DOOR = int(RayClass.DOOR)


@dataclass(frozen=True)
class RayHits:
    """Depth (metres, Euclidean along the ray) and class (RayClass ids) of cast rays, same shape."""

    depth: np.ndarray
    cls: np.ndarray


@numba.njit(cache=True, inline="always")
def _hit_segment(ox: float, oy: float, dx: float, dy: float, x0: float, y0: float, x1: float, y1: float) -> float:
    """Distance t along the ray to segment (x0,y0)-(x1,y1), or inf if it misses."""
    ex, ey = x1 - x0, y1 - y0
    den = dx * ey - dy * ex
    if abs(den) < 1e-15:
        return np.inf
    wx, wy = x0 - ox, y0 - oy
    t = (wx * ey - wy * ex) / den
    s = (wx * dy - wy * dx) / den
    if t > _EPS_T and s >= -1e-12 and s <= 1.0 + 1e-12:
        return t
    return np.inf


@numba.njit(cache=True)
def _cast_one(
    ox: float,
    oy: float,
    ang: float,
    edges: np.ndarray,
    ecls: np.ndarray,
    doorways: np.ndarray,
    bin_start: np.ndarray,
    bin_items: np.ndarray,
    door_start: np.ndarray,
    door_items: np.ndarray,
    bx0: float,
    by0: float,
    bsize: float,
    nbx: int,
    nby: int,
    max_range: float,
    door_min: float,
) -> tuple[float, int]:
    dx, dy = np.cos(ang), np.sin(ang)
    best, bcls = np.inf, _UNKNOWN
    t_door = np.inf  # the nearest doorway crossed beyond door_min, in the bins walked
    # Enter the bin grid (slab test), then walk it.
    x_lo, y_lo, x_hi, y_hi = bx0, by0, bx0 + nbx * bsize, by0 + nby * bsize
    t_in, t_out = 0.0, max_range
    for o, d, lo, hi in ((ox, dx, x_lo, x_hi), (oy, dy, y_lo, y_hi)):
        if abs(d) < 1e-15:
            if o < lo or o > hi:
                t_in, t_out = 1.0, 0.0
        else:
            ta, tb = (lo - o) / d, (hi - o) / d
            if ta > tb:
                ta, tb = tb, ta
            t_in, t_out = max(t_in, ta), min(t_out, tb)
    if t_in <= t_out:
        px, py = ox + t_in * dx, oy + t_in * dy
        ix = min(max(int((px - bx0) / bsize), 0), nbx - 1)
        iy = min(max(int((py - by0) / bsize), 0), nby - 1)
        sx = 1 if dx > 0 else -1
        sy = 1 if dy > 0 else -1
        if abs(dx) > 1e-15:
            nxt = bx0 + (ix + (1 if dx > 0 else 0)) * bsize
            tmx, tdx = (nxt - ox) / dx, bsize / abs(dx)
        else:
            tmx, tdx = np.inf, np.inf
        if abs(dy) > 1e-15:
            nxt = by0 + (iy + (1 if dy > 0 else 0)) * bsize
            tmy, tdy = (nxt - oy) / dy, bsize / abs(dy)
        else:
            tmy, tdy = np.inf, np.inf
        while True:
            b = iy * nbx + ix
            for k in range(bin_start[b], bin_start[b + 1]):
                e = bin_items[k]
                t = _hit_segment(ox, oy, dx, dy, edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3])
                if t < best - _TIE or (t <= best + _TIE and ecls[e] < bcls):
                    if t < best:
                        best = t
                    bcls = ecls[e]
            for k in range(door_start[b], door_start[b + 1]):
                e = door_items[k]
                t = _hit_segment(ox, oy, dx, dy, doorways[e, 0], doorways[e, 1], doorways[e, 2], doorways[e, 3])
                if door_min < t < t_door:
                    t_door = t
            t_exit = min(tmx, tmy)
            if best <= t_exit or t_exit > max_range:
                break
            if tmx < tmy:
                ix += sx
                tmx += tdx
                if ix < 0 or ix >= nbx:
                    break
            else:
                iy += sy
                tmy += tdy
                if iy < 0 or iy >= nby:
                    break
    if best > max_range:
        best, bcls = max_range, _UNKNOWN
    # The walk covered every bin up to the hit (or the range), and every doorway is listed in
    # the bins it touches: a doorway crossed before the hit was seen.
    if t_door < best:
        bcls = _DOOR
    return best, bcls


@numba.njit(cache=True)
def _cast_many(
    ox: np.ndarray,
    oy: np.ndarray,
    ang: np.ndarray,
    edges: np.ndarray,
    ecls: np.ndarray,
    doorways: np.ndarray,
    bin_start: np.ndarray,
    bin_items: np.ndarray,
    door_start: np.ndarray,
    door_items: np.ndarray,
    bx0: float,
    by0: float,
    bsize: float,
    nbx: int,
    nby: int,
    max_range: float,
    door_min: float,
    out_d: np.ndarray,
    out_c: np.ndarray,
) -> None:
    """Rays from origins (N,) at absolute angles (N, R) into out_d, out_c (N, R)."""
    for i in range(ang.shape[0]):
        for r in range(ang.shape[1]):
            d, c = _cast_one(
                ox[i],
                oy[i],
                ang[i, r],
                edges,
                ecls,
                doorways,
                bin_start,
                bin_items,
                door_start,
                door_items,
                bx0,
                by0,
                bsize,
                nbx,
                nby,
                max_range,
                door_min,
            )
            out_d[i, r] = d
            out_c[i, r] = c


@numba.njit(cache=True)
def _cast_bank(
    ox: np.ndarray,
    oy: np.ndarray,
    headings: np.ndarray,
    edges: np.ndarray,
    ecls: np.ndarray,
    doorways: np.ndarray,
    bin_start: np.ndarray,
    bin_items: np.ndarray,
    door_start: np.ndarray,
    door_items: np.ndarray,
    bx0: float,
    by0: float,
    bsize: float,
    nbx: int,
    nby: int,
    max_range: float,
    door_min: float,
    out_d: np.ndarray,
    out_c: np.ndarray,
) -> None:
    """Rays from every origin (N,) at every heading (O,) into out_d, out_c (O, N)."""
    for i in range(ox.shape[0]):
        for k in range(headings.shape[0]):
            d, c = _cast_one(
                ox[i],
                oy[i],
                headings[k],
                edges,
                ecls,
                doorways,
                bin_start,
                bin_items,
                door_start,
                door_items,
                bx0,
                by0,
                bsize,
                nbx,
                nby,
                max_range,
                door_min,
            )
            out_d[k, i] = d
            out_c[k, i] = c


def _bin_index(
    edges: np.ndarray, bounds: tuple[float, float, float, float], bin_size: float
) -> tuple[np.ndarray, np.ndarray, int, int]:
    """CSR lists of the edges that come within a bin (a conservative superset), per bin."""
    xmin, ymin, xmax, ymax = bounds
    nbx = max(1, int(np.ceil((xmax - xmin) / bin_size)))
    nby = max(1, int(np.ceil((ymax - ymin) / bin_size)))
    members: list[np.ndarray] = []
    owners: list[np.ndarray] = []
    half_diag = bin_size * np.sqrt(0.5) + 1e-9
    for e, (x0, y0, x1, y1) in enumerate(edges):
        i0 = int(np.clip(np.floor((min(x0, x1) - xmin) / bin_size), 0, nbx - 1))
        i1 = int(np.clip(np.floor((max(x0, x1) - xmin) / bin_size), 0, nbx - 1))
        j0 = int(np.clip(np.floor((min(y0, y1) - ymin) / bin_size), 0, nby - 1))
        j1 = int(np.clip(np.floor((max(y0, y1) - ymin) / bin_size), 0, nby - 1))
        gi, gj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing="ij")
        ii, jj = gi.ravel(), gj.ravel()
        cx, cy = xmin + (ii + 0.5) * bin_size, ymin + (jj + 0.5) * bin_size
        # Distance from each bin centre to the segment; keep bins the segment can touch.
        vx, vy = x1 - x0, y1 - y0
        t = np.clip(((cx - x0) * vx + (cy - y0) * vy) / max(vx * vx + vy * vy, 1e-18), 0, 1)
        dist = np.hypot(cx - x0 - t * vx, cy - y0 - t * vy)
        keep = dist <= half_diag
        members.append(jj[keep] * nbx + ii[keep])
        owners.append(np.full(int(keep.sum()), e, dtype=np.int32))
    bins = np.concatenate(members) if members else np.zeros(0, np.int64)
    items = np.concatenate(owners) if owners else np.zeros(0, np.int32)
    order = np.argsort(bins, kind="stable")
    bins, items = bins[order], items[order]
    start = np.searchsorted(bins, np.arange(nbx * nby + 1)).astype(np.int64)
    return start, items.astype(np.int32), nbx, nby


class RayCaster:
    """Casts rays exactly against one floorplan.

    :param plan: the floorplan.
    :param max_range: metres; rays that hit nothing return this depth and UNKNOWN.
    :param door_min_dist: metres; an open doorway crossed farther than this labels the ray DOOR.
    :param bin_size: metres, size of the acceleration bins (default: 0.5 m).
    """

    def __init__(
        self,
        plan: Floorplan | Segments,
        max_range: float = DEFAULT_MAX_RANGE,
        door_min_dist: float = DEFAULT_DOOR_MIN_DIST,
        bin_size: float = 0.5,
    ) -> None:
        self.segments = plan if isinstance(plan, Segments) else plan_segments(plan)
        self.max_range = float(max_range)
        self.door_min_dist = float(door_min_dist)
        seg = self.segments
        pts = np.concatenate([seg.edges.reshape(-1, 2), seg.doorways.reshape(-1, 2)])  # the grid holds both
        (xmin, ymin), (xmax, ymax) = pts.min(axis=0), pts.max(axis=0)
        self.bin_origin = (float(xmin) - 1e-6, float(ymin) - 1e-6)
        self.bin_size = float(bin_size)
        bounds = (*self.bin_origin, float(xmax) + 1e-6, float(ymax) + 1e-6)
        start, items, nbx, nby = _bin_index(seg.edges, bounds, self.bin_size)
        door_start, door_items, _, _ = _bin_index(seg.doorways, bounds, self.bin_size)
        self._index = (
            start,
            items,
            door_start,
            door_items,
            self.bin_origin[0],
            self.bin_origin[1],
            self.bin_size,
            nbx,
            nby,
        )

    def _args(
        self,
    ) -> tuple[
        np.ndarray,
        np.ndarray,
        np.ndarray,
        np.ndarray,
        np.ndarray,
        np.ndarray,
        np.ndarray,
        float,
        float,
        float,
        int,
        int,
        float,
        float,
    ]:
        """The kernels' arguments after the angles: segments, bin indexes (edges, doorways), range
        and door distance."""
        s = self.segments
        return (s.edges, s.edge_class, s.doorways, *self._index, self.max_range, self.door_min_dist)

    def cast(self, origins_xy: ArrayLike, angles_rad: ArrayLike) -> RayHits:
        """Cast rays from origins (N, 2) at absolute world angles (N, R) (or (R,) for N = 1).

        :returns: RayHits with depth (N, R) float64 metres and cls (N, R) int8.
        """
        xy = np.atleast_2d(np.asarray(origins_xy, dtype=np.float64))
        ang = np.asarray(angles_rad, dtype=np.float64)
        if ang.ndim == 1:
            ang = np.broadcast_to(ang, (xy.shape[0], ang.shape[0]))
        ang = np.ascontiguousarray(ang)
        if ang.shape[0] != xy.shape[0]:
            raise ValueError(f"cast: {xy.shape[0]} origins but angles for {ang.shape[0]}")
        depth = np.empty(ang.shape, np.float64)
        cls = np.empty(ang.shape, np.int8)
        _cast_many(np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1]), ang, *self._args(), depth, cls)
        return RayHits(depth, cls)

    def cast_fan(self, pose: ArrayLike, num_rays: int, fov_rad: float) -> tuple[np.ndarray, RayHits]:
        """``num_rays`` rays spread evenly over ``fov_rad`` centred on the pose's heading.

        Returned in increasing angle (right to left as seen by the camera); num_rays = 1 casts
        along the heading. :returns: (angles (R,), RayHits of shape (R,)).
        """
        x, y, yaw = (float(v) for v in np.asarray(pose))
        angles = fan_angles(yaw, num_rays, fov_rad)
        hits = self.cast([[x, y]], angles[None])
        return angles, RayHits(hits.depth[0], hits.cls[0])

    def cast_headings(self, origins_xy: ArrayLike, headings_rad: ArrayLike) -> RayHits:
        """Every origin (N, 2) at every heading (O,): RayHits of shape (O, N) (bank layout)."""
        xy = np.atleast_2d(np.asarray(origins_xy, dtype=np.float64))
        hd = np.asarray(headings_rad, dtype=np.float64)
        depth = np.empty((hd.shape[0], xy.shape[0]), np.float32)
        cls = np.empty((hd.shape[0], xy.shape[0]), np.int8)
        _cast_bank(np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1]), hd, *self._args(), depth, cls)
        return RayHits(depth, cls)


def fan_angles(yaw_rad: float, num_rays: int, fov_rad: float) -> np.ndarray:
    """``num_rays`` absolute angles spread evenly over ``fov_rad`` centred on ``yaw_rad``, in
    increasing order; one ray points along the heading."""
    if num_rays == 1:
        return np.array([float(yaw_rad)])
    return float(yaw_rad) + np.linspace(-fov_rad / 2, fov_rad / 2, num_rays)


def cast_reference(
    segments: Segments,
    origin_xy: ArrayLike,
    angle_rad: float,
    max_range: float = DEFAULT_MAX_RANGE,
    door_min_dist: float = DEFAULT_DOOR_MIN_DIST,
) -> tuple[float, int]:
    """One ray, in plain numpy over all edges: the simple reference the fast caster is tested
    and benchmarked against. Same door rule and tie-break (lower class wins a tie)."""
    origin = np.asarray(origin_xy)
    ox, oy = float(origin[0]), float(origin[1])
    dx, dy = np.cos(angle_rad), np.sin(angle_rad)

    def hits(seg: np.ndarray) -> np.ndarray:
        ex, ey = seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]
        den = dx * ey - dy * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            wx, wy = seg[:, 0] - ox, seg[:, 1] - oy
            t = (wx * ey - wy * ex) / den
            s = (wx * dy - wy * dx) / den
        ok = (np.abs(den) >= 1e-15) & (t > _EPS_T) & (s >= -1e-12) & (s <= 1 + 1e-12)
        return np.where(ok, t, np.inf)

    t = hits(segments.edges)
    best = float(t.min()) if t.size else np.inf
    if best > max_range:
        depth, cls = max_range, _UNKNOWN
    else:
        tied = np.abs(t - best) <= _TIE
        depth, cls = best, int(segments.edge_class[tied].min())
    if segments.doorways.size:
        td = hits(segments.doorways)
        if np.any((td > door_min_dist) & (td < depth)):
            cls = _DOOR
    return depth, cls
