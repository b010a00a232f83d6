"""A simple reference renderer in plain numpy: the same 2.5-D geometry as the compiled kernels
(per-column rays by ``cast_reference``, the project's plain per-ray caster, then floor, ceiling,
wall, window and door rows, open-doorway lintels) without furniture, textures or lighting.

It is what the fast renderer is tested against (pixel classes and depths agree) and what the
benchmark compares its speed with.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..rays.cast import cast_reference
from ..types import ray_angles
from . import kernels as K
from .config import CameraConf
from .renderer import View, _azimuth_table, rotation
from .scene import Scene

#: ``render_reference``'s image, depth map, class map, ground-truth depth and classes, JPEG bytes.
ReferenceRender = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, bytes | None]

_FLAT = np.array(
    [[200, 200, 195], [235, 245, 255], [150, 110, 80], [5, 5, 5], [140, 110, 80], [230, 230, 230], [90, 90, 90]],
    np.float64,
)


def render_reference(scene: Scene, view: View, camera: CameraConf | None = None, jpeg: bool = True) -> ReferenceRender:
    """(image uint8 (H, W, 3), depth map (H, W), class map (H, W), GT depth (40,), GT classes
    (40,), JPEG bytes or None) for ``view``, furniture ignored."""
    cam = camera or scene.conf.camera
    W, H, f = cam.width, cam.height, cam.focal
    cx, cy = (W - 1) / 2, (H - 1) / 2
    rot = rotation(view.pitch_deg, view.roll_deg)
    k0, dk, nk = _azimuth_table(rot, W, H, f, cx, cy)
    xs = k0 + dk * np.arange(nk)
    ang = view.yaw - np.arctan((xs - cx) / f)
    seg = scene.caster.segments
    cast = [cast_reference(seg, (view.x, view.y), a, scene.caster.max_range) for a in ang]
    D = np.array([c[0] for c in cast])
    # which edge each column hit, and where
    dirs = np.stack([np.cos(ang), np.sin(ang)], 1)
    hit = np.array([view.x, view.y]) + D[:, None] * dirs
    a, b = seg.edges[:, :2], seg.edges[:, 2:4]
    ab = b - a
    t = np.clip(np.einsum("kej,ej->ke", hit[:, None] - a[None], ab) / np.einsum("ej,ej->e", ab, ab), 0, 1)
    dist = np.linalg.norm(a[None] + t[..., None] * ab[None] - hit[:, None], axis=2)
    cls_rank = dist + 1e-7 * seg.edge_class[None]  # lower class wins a tie, as the caster
    edge = np.argmin(cls_rank, axis=1)
    found = dist[np.arange(nk), edge] < 1e-3
    surf = np.where(found, seg.edge_class[edge], 3)
    # lintels
    tl = np.full(nk, np.inf)
    for ax, ay, ux, uy, nx, ny, w, h in scene.doorways:
        for side in (-1, 1):
            s0 = np.array([ax + side * h * nx, ay + side * h * ny])
            den = dirs[:, 0] * uy - dirs[:, 1] * ux
            with np.errstate(divide="ignore", invalid="ignore"):
                q = s0 - [view.x, view.y]
                tt = (q[0] * uy - q[1] * ux) / den
                ss = (q[0] * dirs[:, 1] - q[1] * dirs[:, 0]) / den
            ok = (np.abs(den) > 1e-12) & (tt > 1e-6) & (tt < D) & (ss >= 0) & (ss <= w)
            tl = np.where(ok & (tt < tl), tt, tl)
    # pixels
    uu, vv = np.meshgrid(np.arange(W), np.arange(H))
    d = np.einsum("ij,jhw->ihw", rot, np.stack([(uu - cx) / f, (vv - cy) / f, np.ones_like(uu, float)]))
    zl = np.maximum(d[2], 1e-6)
    xp = cx + f * d[0] / zl
    k = np.clip(np.floor((xp - k0) / dk + 0.5).astype(int), 0, nk - 1)
    s = -d[1] / np.hypot(d[0], zl)
    h, C = view.height, scene.ceiling
    Dk = D[k]
    with np.errstate(divide="ignore"):
        tf = np.where(s < -1e-12, h / -s, np.inf)
        tc = np.where(s > 1e-12, (C - h) / s, np.inf)
    tw = Dk
    tlk = tl[k]
    lint = (tlk < np.minimum(np.minimum(tf, tc), tw)) & (h + tlk * s > scene.door_height)
    tsel = np.minimum(np.minimum(tf, tc), tw)
    tsel = np.where(lint, tlk, tsel)
    cls = np.full((H, W), K.PIX_WALL, np.int8)
    z = h + tsel * s
    sk = surf[k]
    cls[(sk == 1) & (z >= scene.sill) & (z <= scene.window_top)] = K.PIX_WINDOW
    cls[(sk == 2) & (z <= scene.door_height)] = K.PIX_DOOR
    cls[sk == 3] = K.PIX_NONE
    cls[(tf <= tw) & (tf <= tc)] = K.PIX_FLOOR
    cls[(tc < tw) & (tc < tf)] = K.PIX_CEILING
    cls[lint] = K.PIX_WALL
    depth = (tsel * np.sqrt(1 + s * s)).astype(np.float32)
    shade = np.clip(1.2 - 0.08 * depth, 0.3, 1.0)
    img = np.clip(_FLAT[cls] * shade[..., None], 0, 255).astype(np.uint8)
    rel = ray_angles(40, cam.hfov_deg)
    gt = [cast_reference(seg, (view.x, view.y), view.yaw + r, scene.caster.max_range) for r in rel]
    data: bytes | None = None
    if jpeg:
        data = cv2.imencode(".jpg", img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes()
    return img, depth, cls, np.array([g[0] for g in gt]), np.array([g[1] for g in gt]), data
