"""Perspective images of floorplans with exact ground truth (2.5-D: per-column casting with the
project's ``RayCaster`` plus per-row geometry, compiled with numba).

    scene = build_scene(plan, seed=3)                    # heights, materials, furniture, lights
    sample = Renderer().render(scene, View(2.0, 1.5, 0.3, height=1.55), seed=7)
    sample.image, sample.jpeg, sample.depth, sample.classes, sample.room_type

See ``renderer.py`` for the camera conventions and ``README.md`` (Renderer) for what is modelled.
"""

from .config import RENDERER_VERSION, CameraConf, RenderConf, RenderError
from .renderer import Renderer, Sample, View, rotation
from .scene import Scene, build_scene

__all__ = [
    "RENDERER_VERSION",
    "CameraConf",
    "RenderConf",
    "RenderError",
    "Renderer",
    "Sample",
    "View",
    "Scene",
    "build_scene",
    "rotation",
]
