"""What the dataset readers share: the ground truth of a real view, from the plan."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..errors import SemtrackError
from ..floorplan.model import Floorplan
from ..rays.cast import RayCaster
from ..types import ray_angles

if TYPE_CHECKING:
    from ..render.config import CameraIntrinsics
    from ..render.renderer import Sample, View


class RealDataError(SemtrackError):
    """A real dataset's file is missing or malformed; the message names the file and field."""


def ground_truth_sample(
    plan: Floorplan, caster: RayCaster, image: np.ndarray, view: View, hfov_deg: float, source: str, num_rays: int = 40
) -> Sample:
    """A ``render.Sample`` for a real image at ``view``: rays cast from the plan, room type."""
    from shapely.geometry import Point, Polygon

    from ..render.renderer import Sample

    rel = ray_angles(num_rays, hfov_deg)
    hits = caster.cast([[view.x, view.y]], (view.yaw + rel)[None])
    p = Point(view.x, view.y)
    room_type = "other"
    best = 0.5
    for r in plan.rooms:
        d = Polygon(r.polygon).distance(p)
        if d < best or d == 0:
            best, room_type = d, r.type
            if d == 0:
                break
    H, W = image.shape[:2]
    f = (W / 2) / np.tan(np.radians(hfov_deg) / 2)
    camera: CameraIntrinsics = {
        "width": W,
        "height": H,
        "fx": f,
        "fy": f,
        "cx": (W - 1) / 2,
        "cy": (H - 1) / 2,
        "hfov_deg": hfov_deg,
        "model": "pinhole",
    }
    return Sample(
        image,
        None,
        hits.depth[0].astype(np.float32),
        hits.cls[0].astype(np.int8),
        rel,
        room_type,
        view,
        camera,
        np.zeros(num_rays, np.int8),
        {"source": source},
    )
