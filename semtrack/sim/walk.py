"""Human-like walks through a floorplan: room-to-room paths through doors, with ground truth.

A walk is planned and timed in four steps:

1. **Route**: a sequence of goals, each in another room than the last (a random free cell,
   weighted towards the room's interior), joined by shortest paths on the free-space grid
   (``PlanMaps.free_space`` with ``clearance`` metres, largest connected part) with A* over 8
   neighbours; the step cost grows near walls (``1 + wall_cost * exp(-d / wall_cost_m)``), so the
   path keeps to the middle of rooms and passes doors centrally, as people do.
2. **Smoothing**: the grid path is resampled every 5 cm and smoothed with a Gaussian of
   ``smooth_m`` metres of arc length; where the smoothed path would come closer than
   ``min_clearance`` to an obstacle (cutting a door's corner), a smaller smoothing is used there.
3. **Timing**: speed follows an Ornstein-Uhlenbeck process around a per-walk cruise speed drawn in
   [speed_min, speed_max] (0.8-1.5 m/s), slowed in sharp turns to keep the lateral acceleration
   below ``lateral_accel`` (never below speed_min), integrated every ``sim_dt_s``. At each goal
   the walker pauses (``pause_s``, longer for a larger turn at ``turn_rate_deg_s``) and turns
   towards the next leg: rooms with one door are left the way they were entered.
4. **Heading and camera**: the path's tangent, low-pass filtered, plus look-around yaw (two
   sinusoids of random amplitude, period and phase, and occasional glances of 30-60 deg lasting
   1.5-3 s); pitch and roll jitter (AR(1) noise plus a 2 Hz gait bob) are stored for a future
   image renderer. Frames are sampled every ``frame_dt_s`` (0.5 s).

Everything is drawn from one ``numpy.random.default_rng(seed)``: a seed gives the same walk.
"""

from __future__ import annotations

import heapq
import logging
import math
from dataclasses import dataclass
from typing import ClassVar

import cv2
import numba
import numpy as np

from ..config import NON_NEGATIVE, POSITIVE, Range, check_ranges
from ..errors import SemtrackError
from ..floorplan.model import Floorplan
from ..geometry import Grid, wrap_angle
from ..maps import PlanMaps

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class WalkConf:
    """Settings of ``simulate_walk`` (metres, seconds, degrees as named)."""

    frame_dt_s: float = 0.5
    sim_dt_s: float = 0.05
    resolution: float = 0.1
    clearance: float = 0.3
    min_clearance: float = 0.2
    wall_cost: float = 3.0
    wall_cost_m: float = 0.5
    smooth_m: float = 0.5
    speed_min: float = 0.8
    speed_max: float = 1.5
    speed_sigma: float = 0.1
    speed_tau_s: float = 3.0
    lateral_accel: float = 1.0
    heading_lowpass_s: float = 0.3
    pause_s: tuple[float, float] = (0.5, 1.5)
    turn_rate_deg_s: float = 120.0
    look_amp_deg: tuple[float, float] = (10.0, 25.0)
    look_period_s: tuple[float, float] = (4.0, 9.0)
    look2_amp_deg: tuple[float, float] = (3.0, 8.0)
    look2_period_s: tuple[float, float] = (1.5, 3.0)
    glance_rate_hz: float = 1.0 / 15.0
    glance_amp_deg: tuple[float, float] = (30.0, 60.0)
    glance_dur_s: tuple[float, float] = (1.5, 3.0)
    pitch_std_deg: float = 3.0
    roll_std_deg: float = 2.0
    jitter_tau_s: float = 0.8
    bob_amp_deg: float = 1.0

    #: Each setting's range (``config.check_ranges``; tuples are (low, high) pairs).
    RANGES: ClassVar[dict[str, Range]] = {
        **dict.fromkeys(
            ("frame_dt_s", "sim_dt_s", "speed_min", "speed_max", "speed_tau_s", "lateral_accel", "turn_rate_deg_s"),
            POSITIVE,
        ),
        **dict.fromkeys(("look_period_s", "look2_period_s", "glance_dur_s", "jitter_tau_s"), POSITIVE),
        "resolution": Range(0.01, 10.0, "a cell size in [0.01, 10] metres"),
        **dict.fromkeys(
            ("clearance", "min_clearance", "wall_cost", "wall_cost_m", "smooth_m", "speed_sigma", "heading_lowpass_s"),
            NON_NEGATIVE,
        ),
        **dict.fromkeys(("pause_s", "look_amp_deg", "look2_amp_deg", "glance_rate_hz", "glance_amp_deg"), NON_NEGATIVE),
        **dict.fromkeys(("pitch_std_deg", "roll_std_deg", "bob_amp_deg"), NON_NEGATIVE),
    }

    def __post_init__(self) -> None:
        check_ranges(self, pairs=[("speed_min", "speed_max")])


@dataclass(frozen=True)
class Walk:
    """A simulated walk.

    :param stamps_s: (T,) frame times, seconds from the start.
    :param poses: (T, 3) ground-truth camera poses x, y metres, yaw radians (map frame).
    :param pitch_roll: (T, 2) camera pitch and roll, radians (for a renderer; the tracker is 2-D).
    :param path_xy: (P, 2) the smoothed route, metres (for plots).
    """

    stamps_s: np.ndarray
    poses: np.ndarray
    pitch_roll: np.ndarray
    path_xy: np.ndarray

    def __len__(self) -> int:
        return len(self.stamps_s)

    @property
    def length_m(self) -> float:
        """Distance walked between the first and the last frame (sum of frame-to-frame steps)."""
        return float(np.linalg.norm(np.diff(self.poses[:, :2], axis=0), axis=1).sum())


# ----------------------------------------------------------------------------- planning
_NB = np.array([(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)], np.int64)


@numba.njit(cache=True)
def _astar(cost: np.ndarray, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """A* on an 8-connected grid; ``cost`` (H, W) is the per-metre cost of a cell (inf = blocked).
    Returns the path as (P, 2) cell indices from start to goal, or an empty array."""
    H, W = cost.shape
    n = H * W
    g = np.full(n, np.inf)
    parent = np.full(n, -1, np.int64)
    closed = np.zeros(n, np.bool_)
    s = start[0] * W + start[1]
    t = goal[0] * W + goal[1]
    g[s] = 0.0
    heap = [(0.0, s)]
    gi, gj = goal[0], goal[1]
    while len(heap) > 0:
        _, u = heapq.heappop(heap)
        if closed[u]:
            continue
        closed[u] = True
        if u == t:
            break
        ui, uj = u // W, u % W
        for k in range(8):
            vi = ui + _NB[k, 0]
            vj = uj + _NB[k, 1]
            if vi < 0 or vi >= H or vj < 0 or vj >= W:
                continue
            c = cost[vi, vj]
            if not np.isfinite(c):
                continue
            # Diagonal moves must not cut a blocked corner.
            if _NB[k, 0] != 0 and _NB[k, 1] != 0:
                if not np.isfinite(cost[ui, vj]) or not np.isfinite(cost[vi, uj]):
                    continue
                step = 1.4142135623730951
            else:
                step = 1.0
            v = vi * W + vj
            nd = g[u] + step * 0.5 * (cost[ui, uj] + c)
            if nd < g[v]:
                g[v] = nd
                parent[v] = u
                di = abs(vi - gi)
                dj = abs(vj - gj)
                h = (max(di, dj) + 0.41421356 * min(di, dj)) * 1.0  # octile, admissible (cost >= 1)
                heapq.heappush(heap, (nd + h, v))
    if parent[t] < 0 and s != t:
        return np.zeros((0, 2), np.int64)
    path = []
    u = t
    while u >= 0:
        path.append(u)
        if u == s:
            break
        u = parent[u]
    out = np.zeros((len(path), 2), np.int64)
    for k in range(len(path)):
        out[k, 0] = path[len(path) - 1 - k] // W
        out[k, 1] = path[len(path) - 1 - k] % W
    return out


class WalkPlanner:
    """Free-space grid, cost map and per-room cells of a plan (reusable for many walks).

    :param plan: the plan's ``PlanMaps`` at ``conf.resolution`` (its free space at ``clearance``
        and ``min_clearance``, obstacle distance and room masks are used: pass the localizer's
        maps to share them), or a ``Floorplan`` to build maps for (``PlanMaps.of``).
    :param conf: ``WalkConf``, a dict of overrides, or None.
    """

    def __init__(self, plan: Floorplan | PlanMaps, conf: WalkConf | dict[str, object] | None = None) -> None:
        from ..config import coerce

        self.conf = coerce(WalkConf, conf, "walk")
        c = self.conf
        self.maps = PlanMaps.of(plan, c.resolution)
        self.plan = self.maps.plan
        self.grid: Grid = self.maps.grid
        self.dist_m = self.maps.obstacle_distance
        free = self.maps.free_space(c.clearance)
        n, lab = cv2.connectedComponents(free.astype(np.uint8), connectivity=8)
        if n <= 1:
            raise SemtrackError(f"plan {self.plan.name!r}: no free space with {c.clearance} m clearance to walk in")
        sizes = np.bincount(lab.ravel())
        sizes[0] = 0
        self.free = lab == int(np.argmax(sizes))
        self.cost = np.where(self.free, 1.0 + c.wall_cost * np.exp(-self.dist_m / c.wall_cost_m), np.inf)
        self.safe = self.maps.free_space(c.min_clearance)
        self.room_cells: list[np.ndarray] = []
        for room_mask in self.maps.room_masks:
            cells = np.argwhere(room_mask & self.free)
            if len(cells):
                self.room_cells.append(cells)
        if not self.room_cells:  # no typed rooms: the whole free space is one "room"
            self.room_cells.append(np.argwhere(self.free))

    def random_goal(self, rng: np.random.Generator, room: int) -> np.ndarray:
        """A goal cell (2,) in ``room_cells[room]``, drawn with weight growing with the distance
        to obstacles (the room's interior)."""
        cells = self.room_cells[room]
        w = self.dist_m[cells[:, 0], cells[:, 1]] ** 2 + 1e-3  # prefer the room's interior
        return cells[rng.choice(len(cells), p=w / w.sum())]

    def route(self, rng: np.random.Generator, length_m: float) -> list[np.ndarray]:
        """Legs (each a (P, 2) cell path from one goal to the next, in another room), together at
        least ``length_m`` long (if the plan allows)."""
        n_rooms = len(self.room_cells)
        room = int(rng.integers(n_rooms))
        cur = self.random_goal(rng, room)
        pieces = []
        total = 0.0
        res = self.grid.resolution
        fails = 0
        while total < length_m and fails < 50:
            others = [r for r in range(n_rooms) if r != room] or [room]
            nxt = int(rng.choice(others))
            goal = self.random_goal(rng, nxt)
            path = _astar(self.cost, cur, goal)
            if len(path) < 2:
                fails += 1
                continue
            seg = np.linalg.norm(np.diff(path, axis=0), axis=1).sum() * res
            if seg < 1.0:  # too short to be a leg (rooms touching at the goal): draw again
                fails += 1
                continue
            pieces.append(path)
            total += seg
            cur, room = goal, nxt
        if total < length_m:
            logger.warning("walk route: only %.1f m of the %.1f m wanted could be planned", total, length_m)
        if not pieces:
            raise SemtrackError(f"plan {self.plan.name!r}: no route between rooms could be planned")
        return pieces


def _smooth_path(planner: WalkPlanner, cells: np.ndarray, conf: WalkConf) -> np.ndarray:
    """Resample the cell path every 5 cm and smooth it, keeping ``min_clearance``."""
    xy = planner.grid.ij_to_xy(cells.astype(np.float64))
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    ds = 0.05
    si = np.arange(0.0, s[-1] + 1e-9, ds)
    pts = np.column_stack([np.interp(si, s, xy[:, 0]), np.interp(si, s, xy[:, 1])])
    best = pts.copy()
    done = np.zeros(len(pts), bool)
    for sig in (conf.smooth_m, conf.smooth_m / 2, conf.smooth_m / 4, 0.0):
        sm = _gauss1d(pts, sig / ds) if sig > 0 else pts
        ok = _on_mask(planner, sm, planner.safe) & ~done
        best[ok] = sm[ok]
        done |= ok
    best[~done] = pts[~done]
    return _gauss1d(best, 0.05 / ds)


def _gauss1d(a: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing along axis 0 with odd reflection at the ends (end values kept)."""
    if sigma <= 0 or len(a) < 3:
        return a.copy()
    r = int(math.ceil(3 * sigma))
    x = np.arange(-r, r + 1)
    k = np.exp(-0.5 * (x / sigma) ** 2)
    k /= k.sum()
    pad = np.pad(a, ((r, r), (0, 0)), mode="reflect", reflect_type="odd")
    return np.stack([np.convolve(pad[:, d], k, mode="valid") for d in range(a.shape[1])], axis=1)


def _on_mask(planner: WalkPlanner, xy: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """bool (N,): points (N, 2) on a True cell of ``mask`` (False off the grid)."""
    ij = planner.grid.xy_to_ij(xy)
    ok = planner.grid.contains_ij(ij)
    out = np.zeros(len(xy), bool)
    out[ok] = mask[ij[ok, 0], ij[ok, 1]]
    return out


# ----------------------------------------------------------------------------- timing
def simulate_walk(
    plan: Floorplan | PlanMaps,
    num_frames: int,
    seed: int = 0,
    conf: WalkConf | dict[str, object] | None = None,
    planner: WalkPlanner | None = None,
) -> Walk:
    """A human-like walk of ``num_frames`` frames through ``plan`` (see the module docstring).

    :param plan: the plan's ``PlanMaps`` or the ``Floorplan`` (see ``WalkPlanner``).
    :param planner: a ``WalkPlanner`` of the same plan and conf, to reuse between walks.
    """
    from ..config import coerce

    c = coerce(WalkConf, conf, "walk")
    if num_frames < 1:
        raise SemtrackError(f"simulate_walk: num_frames must be >= 1, got {num_frames}")
    rng = np.random.default_rng(seed)
    planner = planner or WalkPlanner(plan, c)
    duration = (num_frames - 1) * c.frame_dt_s
    legs = [_smooth_path(planner, cells, c) for cells in planner.route(rng, c.speed_max * duration + 2.0)]
    dt = c.sim_dt_s
    n = int(math.ceil(duration / dt)) + 1
    v0 = rng.uniform(c.speed_min, c.speed_max)
    xy = np.empty((n, 2))
    head = np.empty(n)
    k, u = 0, 0.0
    a = math.exp(-dt / c.speed_tau_s)
    prev_head = None
    for path in legs:
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        s_path = np.concatenate([[0.0], np.cumsum(seg)])
        tang = np.unwrap(np.arctan2(np.gradient(path[:, 1]), np.gradient(path[:, 0])))
        tang = _gauss1d(tang[:, None], 0.1 / 0.05)[:, 0]
        kappa = np.abs(np.gradient(tang)) / 0.05
        if prev_head is not None and k < n:
            # Pause at the goal, turning towards the next leg (smoothstep), as people do.
            turn = float(wrap_angle(tang[0] - prev_head))
            dur = max(c.pause_s[0], abs(turn) / np.deg2rad(c.turn_rate_deg_s))
            dur = min(dur + rng.uniform(0.0, c.pause_s[1] - c.pause_s[0]), 4.0)
            m = min(n - k, max(1, int(round(dur / dt))))
            ph = np.arange(1, m + 1) / m
            xy[k : k + m] = path[0]
            head[k : k + m] = prev_head + turn * (3 * ph**2 - 2 * ph**3)
            base = prev_head + turn - tang[0]
            k += m
        else:
            base = 0.0
        s = 0.0
        while k < n and s < s_path[-1]:
            u = a * u + math.sqrt(1 - a * a) * c.speed_sigma * rng.standard_normal()
            kap = float(np.interp(s, s_path, kappa))
            v = float(np.clip(min(v0 + u, math.sqrt(c.lateral_accel / max(kap, 1e-6))), c.speed_min, c.speed_max))
            xy[k] = (np.interp(s, s_path, path[:, 0]), np.interp(s, s_path, path[:, 1]))
            head[k] = base + np.interp(s, s_path, tang)
            s += v * dt
            k += 1
        prev_head = base + tang[-1]
        if k >= n:
            break
    if k < n:  # route exhausted (tiny plan): stand at the last point
        xy[k:] = legs[-1][-1]
        head[k:] = prev_head
    t = np.arange(n) * dt
    head = _gauss1d(head[:, None], c.heading_lowpass_s / dt)[:, 0]
    yaw = wrap_angle(head + _look_around(rng, t, c))
    pitch_roll = _jitter(rng, t, c)
    stamps = np.arange(num_frames) * c.frame_dt_s
    idx = np.minimum(np.round(stamps / dt).astype(np.int64), n - 1)
    poses = np.column_stack([xy[idx], yaw[idx]])
    return Walk(stamps, poses, pitch_roll[idx], np.concatenate(legs))


def _look_around(rng: np.random.Generator, t: np.ndarray, c: WalkConf) -> np.ndarray:
    """Look-around yaw offsets (T,) at times ``t``: two sinusoids plus glances."""
    d2r = np.pi / 180
    out = np.zeros_like(t)
    for amp, per in ((c.look_amp_deg, c.look_period_s), (c.look2_amp_deg, c.look2_period_s)):
        A = rng.uniform(*amp) * d2r
        P = rng.uniform(*per)
        out += A * np.sin(2 * np.pi * t / P + rng.uniform(0, 2 * np.pi))
    # Glances: Poisson events, raised-cosine bumps to either side.
    T = t[-1] if len(t) else 0.0
    n_g = rng.poisson(c.glance_rate_hz * T)
    for _ in range(n_g):
        t0 = rng.uniform(0, T)
        dur = rng.uniform(*c.glance_dur_s)
        A = rng.uniform(*c.glance_amp_deg) * d2r * rng.choice([-1.0, 1.0])
        ph = (t - t0) / dur
        inside = (ph >= 0) & (ph <= 1)
        out[inside] += A * 0.5 * (1 - np.cos(2 * np.pi * ph[inside]))
    return out


def _jitter(rng: np.random.Generator, t: np.ndarray, c: WalkConf) -> np.ndarray:
    """Camera pitch and roll (T, 2), radians: AR(1) noise plus a gait bob."""
    d2r = np.pi / 180
    dt = t[1] - t[0] if len(t) > 1 else c.sim_dt_s
    a = math.exp(-dt / c.jitter_tau_s)
    e = rng.standard_normal((len(t), 2)) * math.sqrt(1 - a * a)
    x = np.zeros((len(t), 2))
    x[0] = rng.standard_normal(2)
    for k in range(1, len(t)):
        x[k] = a * x[k - 1] + e[k]
    x *= np.array([c.pitch_std_deg, c.roll_std_deg]) * d2r
    bob = c.bob_amp_deg * d2r * np.sin(2 * np.pi * 2.0 * t + rng.uniform(0, 2 * np.pi))
    x[:, 0] += bob
    return x
