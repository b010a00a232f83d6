"""Structured3D perspective views: ``<scene>/2D_rendering/<room>/perspective/full/<position>/``
with ``rgb_rawlight.png`` (or ``rgb_coldlight.png`` / ``rgb_warmlight.png``) and
``camera_pose.txt``, and the scene's ``annotation_3d.json`` for the plan.

``camera_pose.txt`` (Structured3D's documented layout) is one line of 12 numbers:
``vx vy vz tx ty tz ux uy uz xfov yfov 1`` — the camera position (millimetres, z up), its
forward (toward) and up vectors, and *half* the horizontal and vertical fields of view
(radians). The plan is imported with ``semtrack.floorplan.importers.s3d`` (millimetres to
metres, same axes), so a camera's plan pose is (vx, vy) / 1000 with yaw atan2(ty, tx); pitch is
the forward vector's elevation, roll the tilt of the camera's right vector (positive: right side
down, as ``semtrack.render``). Ground-truth rays are cast from the plan (Euclidean depth, the
project's convention; Structured3D's own depth maps are planar).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..floorplan.importers.s3d import import_s3d
from ..rays.cast import DEFAULT_MAX_RANGE, RayCaster
from .common import RealDataError, ground_truth_sample

if TYPE_CHECKING:
    from ..render.renderer import Sample

IMAGE_NAMES = ("rgb_rawlight.png", "rgb_coldlight.png", "rgb_warmlight.png")


def read_s3d_camera_pose(path: str | os.PathLike[str]) -> dict[str, float]:
    """The camera of one ``camera_pose.txt``: x, y, z (metres), yaw (rad), pitch, roll (deg),
    hfov_deg, vfov_deg."""
    path = Path(path)
    try:
        vals = [float(v) for v in path.read_text().split()]
    except (OSError, ValueError) as exc:
        raise RealDataError(f"s3d: {path}: cannot read 12 numbers ({exc})") from None
    if len(vals) < 11:
        raise RealDataError(f"s3d: {path}: expected 'vx vy vz tx ty tz ux uy uz xfov yfov 1', got {len(vals)} numbers")
    if not all(math.isfinite(v) for v in vals):
        raise RealDataError(f"s3d: {path}: values must be finite")
    pos = np.array(vals[0:3]) / 1000.0
    t = np.array(vals[3:6])
    up = np.array(vals[6:9])
    if np.linalg.norm(t) < 1e-9 or np.linalg.norm(up) < 1e-9:
        raise RealDataError(f"s3d: {path}: toward and up vectors must be non-zero")
    t = t / np.linalg.norm(t)
    up = up / np.linalg.norm(up)
    right = np.cross(t, up)
    right /= np.linalg.norm(right)
    xfov, yfov = vals[9], vals[10]
    if not (0 < xfov < math.pi / 2 and 0 < yfov < math.pi / 2):
        raise RealDataError(f"s3d: {path}: half fields of view must be in (0, pi/2) rad, got {xfov}, {yfov}")
    return {
        "x": pos[0],
        "y": pos[1],
        "z": pos[2],
        "yaw": math.atan2(t[1], t[0]),
        "pitch_deg": math.degrees(math.atan2(t[2], math.hypot(t[0], t[1]))),
        "roll_deg": math.degrees(math.asin(max(-1.0, min(1.0, -right[2])))),
        "hfov_deg": math.degrees(2 * xfov),
        "vfov_deg": math.degrees(2 * yfov),
    }


def structured3d_views(
    scene_dir: str | os.PathLike[str], num_rays: int = 40, max_range: float = DEFAULT_MAX_RANGE
) -> Iterator[Sample]:
    """Yield a ``render.Sample`` per perspective view of one Structured3D scene, in sorted
    order of room and position folders.

    :raises RealDataError: a missing annotation, image or pose file (named).
    """
    import cv2

    from ..render.renderer import View

    scene_dir = Path(scene_dir)
    ann = scene_dir / "annotation_3d.json"
    if not ann.exists():
        raise RealDataError(f"s3d: {scene_dir}: no annotation_3d.json")
    plan = import_s3d(ann)
    caster = RayCaster(plan, max_range=max_range)
    floor_z = _floor_height(ann)
    views = sorted((scene_dir / "2D_rendering").glob("*/perspective/full/*/camera_pose.txt"))
    if not views:
        raise RealDataError(f"s3d: {scene_dir}: no 2D_rendering/*/perspective/full/*/camera_pose.txt")
    for pose_file in views:
        cam = read_s3d_camera_pose(pose_file)
        image_file = next((pose_file.parent / n for n in IMAGE_NAMES if (pose_file.parent / n).exists()), None)
        if image_file is None:
            raise RealDataError(f"s3d: {pose_file.parent}: none of {', '.join(IMAGE_NAMES)}")
        bgr = cv2.imread(str(image_file), cv2.IMREAD_COLOR)
        if bgr is None:
            raise RealDataError(f"s3d: {image_file}: not a readable image")
        view = View(cam["x"], cam["y"], cam["yaw"], cam["z"] - floor_z, cam["pitch_deg"], cam["roll_deg"])
        yield ground_truth_sample(
            plan,
            caster,
            bgr[..., ::-1].copy(),
            view,
            cam["hfov_deg"],
            f"s3d:{image_file.relative_to(scene_dir)}",
            num_rays,
        )


def _floor_height(ann: Path) -> float:
    import json

    data = json.loads(ann.read_text())
    zs = [j["coordinate"][2] for j in data.get("junctions", []) if len(j.get("coordinate", [])) == 3]
    return (min(zs) / 1000.0) if zs else 0.0
