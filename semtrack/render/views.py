"""Where cameras stand: view sampling that covers how real photos and panoramas are taken.

Real views are often close to walls, in closets and small rooms, and in doorways (in one real
home 23 % of rays are under 1 m, REFERENCE.md sim-to-real), so views are drawn from a mixture:

* ``room``    anywhere in a room (rooms drawn by the square root of their area, so small rooms
              and closets get their share), at least 0.25 m from walls;
* ``wall``    0.12-0.8 m in front of a wall (``RenderConf.wall_distance``), half of them facing it;
* ``doorway`` in or next to a doorway, looking through it or along it;
* ``small``   in the home's smallest rooms (storage, toilets, corridors) close to anything.

Never inside a wall or a piece of furniture. Camera height, pitch and roll come from
``RenderConf`` (a share of heights from the wide range, so depth scale cannot rest on a height
prior). ``RenderConf.view_mix`` weighs the strategies: the photo style draws fewer ``wall`` and
``small`` views, farther from walls, so that about 25 % of its rays are under 1 m (real homes)
instead of the default's ~35 %.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from shapely.geometry import Point, Polygon
from shapely.ops import unary_union
from shapely.prepared import prep

from .config import RenderConf, RenderError
from .renderer import View, _wall_distance
from .scene import Scene

#: Mixture weights of the sampling strategies (the defaults of ``RenderConf.view_mix``).
STRATEGIES = (("room", 0.45), ("wall", 0.27), ("doorway", 0.13), ("small", 0.15))
SMALL_ROOMS = ("storage", "toilet", "bathroom", "corridor", "laundry", "entrance")
#: A drawn camera position: x, y (metres), yaw (radians), the clearance it needs (metres).
_Pose = tuple[float, float, float, float]


def camera_pose_params(rng: np.random.Generator, conf: RenderConf, ceiling: float) -> tuple[float, float, float]:
    """(height, pitch_deg, roll_deg) of one view."""
    if rng.random() < conf.wide_height_prob:
        h = rng.uniform(*conf.wide_height)
    else:
        h = rng.uniform(*conf.camera_height)
    h = float(min(max(h, 0.1), ceiling - 0.15))
    pitch = float(np.clip(rng.normal(0, conf.pitch_std), -conf.pitch_max, conf.pitch_max))
    roll = float(np.clip(rng.normal(0, conf.roll_std), -conf.roll_max, conf.roll_max))
    return h, pitch, roll


class ViewSampler:
    """Draws views of one scene. ``sample(rng)`` returns (View, strategy name)."""

    def __init__(self, scene: Scene, conf: RenderConf | None = None) -> None:
        self.scene = scene
        self.conf = conf or scene.conf
        plan = scene.plan
        self.rooms = [Polygon(r.polygon) for r in plan.rooms]
        self.prepared = [prep(p) for p in self.rooms]
        areas = np.array([p.area for p in self.rooms])
        if not len(areas):
            raise RenderError("plan has no rooms to place cameras in")
        self.room_p = np.sqrt(areas) / np.sqrt(areas).sum()
        small = [i for i, r in enumerate(plan.rooms) if r.type in SMALL_ROOMS or areas[i] < 7]
        self.small = small or [int(np.argmin(areas))]
        self.doors = [o for o in plan.openings if o.kind == "door"]
        fps = scene.footprints
        self.furniture = prep(unary_union(fps).buffer(0.05)) if fps else None

    def _ok(self, x: float, y: float, clearance: float) -> bool:
        if self.scene.room_at((x, y)) < 0 and not any(p.distance(Point(x, y)) < 0.15 for p in self.rooms):
            return False
        if _wall_distance(self.scene, x, y) < clearance:
            return False
        if self.furniture is not None and self.furniture.contains(Point(x, y)):
            return False
        return True

    def _in_room(self, rng: np.random.Generator, i: int) -> tuple[float, float]:
        x0, y0, x1, y1 = self.rooms[i].bounds
        for _ in range(50):
            x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
            if self.prepared[i].contains(Point(x, y)):
                return x, y
        c = self.rooms[i].representative_point()
        return c.x, c.y

    def sample(self, rng: np.random.Generator) -> tuple[View, str]:
        """A view and the name of the strategy that drew it.

        :raises RenderError: no valid position in 200 draws.
        """
        names = [s for s, _ in STRATEGIES]
        p = np.array(self.conf.view_mix, dtype=np.float64)
        if not self.doors:
            p[names.index("doorway")] = 0
        p = p / p.sum()
        draws: dict[str, Callable[[np.random.Generator], _Pose | None]] = {
            "room": self._room,
            "wall": self._wall,
            "doorway": self._doorway,
            "small": self._small,
        }
        for _ in range(200):
            strategy = names[int(rng.choice(len(names), p=p))]
            pose = draws[strategy](rng)
            if pose is None:
                continue
            x, y, yaw, clearance = pose
            if self._ok(x, y, clearance):
                h, pitch, roll = camera_pose_params(rng, self.conf, self.scene.ceiling)
                yaw = float((yaw + math.pi) % (2 * math.pi) - math.pi)
                return View(float(x), float(y), yaw, h, pitch, roll), strategy
        raise RenderError(f"no valid camera position found in {self.scene.plan.name or 'the plan'} after 200 draws")

    def _room(self, rng: np.random.Generator) -> _Pose | None:
        i = int(rng.choice(len(self.rooms), p=self.room_p))
        x, y = self._in_room(rng, i)
        return x, y, rng.uniform(-math.pi, math.pi), 0.25

    def _small(self, rng: np.random.Generator) -> _Pose | None:
        i = int(self.small[int(rng.integers(len(self.small)))])
        x, y = self._in_room(rng, i)
        return x, y, rng.uniform(-math.pi, math.pi), 0.1

    def _wall(self, rng: np.random.Generator) -> _Pose | None:
        i = int(rng.choice(len(self.rooms), p=self.room_p))
        ring = np.asarray(self.rooms[i].exterior.coords)
        if self.rooms[i].exterior.is_ccw is False:
            ring = ring[::-1]
        seg = int(rng.integers(len(ring) - 1))
        a, b = ring[seg], ring[seg + 1]
        L = float(np.linalg.norm(b - a))
        if L < 0.4:
            return None
        u = (b - a) / L
        n = np.array([-u[1], u[0]])  # inward for a counter-clockwise ring
        half = max((w.thickness for w in self.scene.plan.walls), default=0.0) / 2
        d = rng.uniform(*self.conf.wall_distance)
        p = a + u * rng.uniform(0.15, L - 0.15) + n * (d + half)
        if rng.random() < 0.5:
            yaw = math.atan2(-n[1], -n[0]) + rng.uniform(-1.0, 1.0)  # facing the wall
        else:
            yaw = rng.uniform(-math.pi, math.pi)
        return p[0], p[1], yaw, 0.1

    def _doorway(self, rng: np.random.Generator) -> _Pose | None:
        o = self.doors[int(rng.integers(len(self.doors)))]
        a, b = np.asarray(o.a, float), np.asarray(o.b, float)
        u = (b - a) / np.linalg.norm(b - a)
        n = np.array([-u[1], u[0]])
        off = rng.uniform(-0.7, 0.7) if o.is_open else rng.choice([-1, 1]) * rng.uniform(0.3, 0.9)
        p = (a + b) / 2 + u * rng.uniform(-0.25, 0.25) * o.width + n * off
        r = rng.random()
        if r < 0.6:
            yaw = math.atan2(n[1], n[0]) + (0 if rng.random() < 0.5 else math.pi) + rng.uniform(-0.6, 0.6)
        else:
            yaw = rng.uniform(-math.pi, math.pi)
        return p[0], p[1], yaw, 0.08
