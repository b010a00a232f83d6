"""Compile a floorplan into the line segments rays are cast against.

A wall of thickness h is a rectangle around its centreline (extended by h/2 at the wall's ends
so corners close). Its openings cut it into pieces: solid wall pieces (WALL), windows (WINDOW),
closed doors (DOOR) become obstacle rectangles; an open door leaves a gap and a *doorway* marker
on the centreline, which rays cross (see ``cast`` for the door rule). A wall of thickness 0 is
its centreline segment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..semantics import RayClass
from .model import Floorplan, Opening


@dataclass(frozen=True)
class Segments:
    """Obstacle edges (N, 4) = x0, y0, x1, y1 with their class (N,), doorways (M, 4), and the
    obstacle pieces as quadrilaterals (P, 4, 2) with their class (P,) (for rasterising)."""

    edges: np.ndarray
    edge_class: np.ndarray
    doorways: np.ndarray
    pieces: np.ndarray
    piece_class: np.ndarray

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        e = self.edges
        xs, ys = np.r_[e[:, 0], e[:, 2]], np.r_[e[:, 1], e[:, 3]]
        return float(xs.min()), float(ys.min()), float(xs.max()), float(ys.max())


def plan_segments(plan: Floorplan) -> Segments:
    """The segments of a plan, in metres."""
    edges: list[list[float]] = []
    classes: list[RayClass] = []
    doorways: list[list[float]] = []
    quads: list[list[np.ndarray]] = []
    quad_class: list[RayClass] = []
    by_wall: dict[int, list[Opening]] = {}
    for o in plan.openings:
        by_wall.setdefault(o.wall, []).append(o)
    for wi, wall in enumerate(plan.walls):
        a, b = np.asarray(wall.a, float), np.asarray(wall.b, float)
        length = float(np.linalg.norm(b - a))
        u = (b - a) / length
        n = np.array([-u[1], u[0]])
        h = wall.thickness / 2
        # Intervals along the wall, in metres from a: (start, end, class or None for a doorway).
        cuts: list[tuple[float, float, RayClass | None]] = []
        for o in by_wall.get(wi, []):
            t0, t1 = sorted((float(np.dot(np.asarray(o.a) - a, u)), float(np.dot(np.asarray(o.b) - a, u))))
            t0, t1 = max(t0, 0.0), min(t1, length)
            cls: RayClass | None
            if o.kind == "window":
                cls = RayClass.WINDOW
            else:
                cls = None if o.is_open else RayClass.DOOR
            cuts.append((t0, t1, cls))
        cuts.sort(key=lambda c: c[0])
        pieces: list[tuple[float, float, RayClass | None]] = []
        pos = -h
        for t0, t1, cls in cuts:
            if t0 > pos:
                pieces.append((pos, t0, RayClass.WALL))
            pieces.append((max(t0, pos), t1, cls))
            pos = max(pos, t1)
        if pos < length + h:
            pieces.append((pos, length + h, RayClass.WALL))
        for s0, s1, cls in pieces:
            if s1 - s0 <= 1e-9:
                continue
            p0, p1 = a + s0 * u, a + s1 * u
            if cls is None:
                doorways.append([*p0, *p1])
                continue
            c = [p0 + h * n, p1 + h * n, p1 - h * n, p0 - h * n]
            quads.append(c)
            quad_class.append(cls)
            if h <= 0:
                edges.append([*p0, *p1])
                classes.append(cls)
                continue
            for k in range(4):
                edges.append([*c[k], *c[(k + 1) % 4]])
                classes.append(cls)
    return Segments(
        np.asarray(edges, dtype=np.float64).reshape(-1, 4),
        np.asarray(classes, dtype=np.int8),
        np.asarray(doorways, dtype=np.float64).reshape(-1, 4),
        np.asarray(quads, dtype=np.float64).reshape(-1, 4, 2),
        np.asarray(quad_class, dtype=np.int8),
    )
