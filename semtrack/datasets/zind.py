"""ZInD panoramas cut into perspective views at known headings.

Conventions (REFERENCE.md §2, measured on ZInD's public sample tour): ZInD's global coordinates
read as x right / y up give the *mirror image* of the house; ``semtrack.floorplan.importers.zind``
negates y on import, so its plan and its panorama poses (``read_zind(...).poses``) are already
right-handed and used here as they are (no second flip). In ZInD's own frame a panorama's centre
column looks along ``rotation + 90°`` (its ``floor_plan_transformation.rotation``) and azimuth
grows with the column index (360° across the width, equirectangular); after the flip the centre
column's heading is ``-(rotation + 90°)`` and columns to the right turn clockwise, as in any
photo. The panorama stands at its transformation's ``translation`` (local origin), times the
floor's ``scale_meters_per_coordinate``. Camera heights are normalised in ZInD (unknown in metres).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..floorplan.importers.zind import read_zind
from ..floorplan.model import Floorplan, Opening, Room, Wall
from ..rays.cast import DEFAULT_MAX_RANGE, RayCaster
from .common import RealDataError, ground_truth_sample

if TYPE_CHECKING:
    from ..render.renderer import Sample


def flip_plan_y(plan: Floorplan) -> Floorplan:
    """The plan mirrored about the x axis (y -> -y). ZInD imports need no flip any more (the
    importer makes them right-handed); this mirrors any plan."""

    def f(p: Sequence[float]) -> tuple[float, float]:
        return (float(p[0]), -float(p[1]))

    return Floorplan(
        tuple(Wall(f(w.a), f(w.b), w.thickness) for w in plan.walls),
        tuple(Opening(o.kind, o.wall, f(o.a), f(o.b), o.is_open) for o in plan.openings),
        tuple(Room(tuple(f(p) for p in r.polygon[::-1]), r.type, r.name) for r in plan.rooms),
        tuple(f(p) for p in plan.outline[::-1]),
        name=plan.name,
        source=plan.source + "#y-flipped",
        max_extent_m=plan.max_extent_m,
    )


def pano_to_perspective(
    pano: np.ndarray, yaw_offset_rad: float, width: int, height: int, hfov_deg: float, pitch_deg: float = 0.0
) -> np.ndarray:
    """A pinhole view of an equirectangular panorama (H, W, 3): centre column turned
    ``yaw_offset_rad`` counter-clockwise (to the left) from the panorama's centre column."""
    import cv2

    Hp, Wp = pano.shape[:2]
    f = (width / 2) / math.tan(math.radians(hfov_deg) / 2)
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    x, y = (u - (width - 1) / 2) / f, (v - (height - 1) / 2) / f
    p = math.radians(pitch_deg)
    yl = math.cos(p) * y - math.sin(p) * 1.0
    zl = math.sin(p) * y + math.cos(p) * 1.0
    az_right = np.arctan2(x, zl)  # clockwise from the view's centre
    el = np.arctan2(-yl, np.hypot(x, zl))
    # panorama column: centre column Wp/2 looks at the pano's heading; right = clockwise
    col = (Wp / 2 - 0.5) + (az_right - yaw_offset_rad) / (2 * math.pi) * Wp
    row = (0.5 - el / math.pi) * Hp - 0.5
    return cv2.remap(
        pano, (col % Wp).astype(np.float32), row.astype(np.float32), cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP
    )


def zind_views(
    home_dir: str | os.PathLike[str],
    floor: str | int | None = None,
    headings: int = 8,
    width: int = 320,
    height: int = 180,
    hfov_deg: float = 80.0,
    num_rays: int = 40,
    max_range: float = DEFAULT_MAX_RANGE,
) -> Iterator[Sample]:
    """Yield a ``render.Sample`` for each panorama of a ZInD home at ``headings`` headings (the
    first the panorama's centre column, then every 360/headings degrees counter-clockwise).

    :raises RealDataError: missing ``zind_data.json`` or panorama image (named).
    """
    import cv2

    from ..render.renderer import View

    home_dir = Path(home_dir)
    path = home_dir / "zind_data.json"
    if not path.exists():
        raise RealDataError(f"zind: {home_dir}: no zind_data.json")
    result = read_zind(path, floor=floor)
    plan = result.plan
    caster = RayCaster(plan, max_range=max_range)
    for pose in result.poses:
        if not pose.image_path:
            continue
        img_path = home_dir / pose.image_path
        bgr = cv2.imread(str(img_path), cv2.IMREAD_COLOR)
        if bgr is None:
            where = f"merger.{result.floor}.{pose.pano.replace('/', '.')}"
            raise RealDataError(f"zind: {img_path}: missing or unreadable panorama ({where}.image_path)")
        for k in range(headings):
            off = 2 * math.pi * k / headings
            yaw = (pose.heading + off + math.pi) % (2 * math.pi) - math.pi
            img = pano_to_perspective(bgr, off, width, height, hfov_deg)[..., ::-1].copy()
            yield ground_truth_sample(
                plan,
                caster,
                img,
                View(pose.x, pose.y, yaw, 1.0),
                hfov_deg,
                f"zind:{pose.image_path}#heading{k}",
                num_rays,
            )
