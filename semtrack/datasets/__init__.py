"""Readers of real indoor datasets users have on disk, giving the renderer's samples
(``semtrack.render.Sample``: image, 40 ground-truth rays cast from the plan, room type, pose,
camera): Structured3D perspective views and ZInD panoramas cut into perspective views."""

from .structured3d import read_s3d_camera_pose, structured3d_views
from .zind import flip_plan_y, pano_to_perspective, zind_views

__all__ = ["read_s3d_camera_pose", "structured3d_views", "flip_plan_y", "pano_to_perspective", "zind_views"]
