"""Render one view of a scene: image, ground-truth rays and (optionally) per-pixel depth and class.

Geometry (``View``): the camera stands at plan position (x, y) metres, ``height`` metres above
the floor, heading ``yaw`` radians (counter-clockwise from +x, the project's convention), then
tilts by ``pitch_deg`` (positive looks up) and ``roll_deg`` (positive turns the camera clockwise
as seen from behind it: its right side goes down, the scene turns counter-clockwise in the
image). Camera frame: x right, y down, z forward; level frame: the same with z horizontal.
A pixel (u, v) (integer pixel centres, OpenCV convention) looks along
``R_pitch @ R_roll @ ((u - cx) / f, (v - cy) / f, 1)`` in the level frame.

Ground truth comes from the scene's ``RayCaster`` (the localizer's caster) at the plan pose:
40 rays at ``ray_angles(40, hfov)`` relative to the yaw, ray 0 the leftmost column, Euclidean
depth along the floor, classes WALL / WINDOW / DOOR / UNKNOWN with the project's door rule.
Furniture is drawn but is not in the ground truth (as in the paper); ``occluded`` says which
rays it hides (1: partly, below the camera; 2: at the camera's eye height).
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass, field

import cv2
import numpy as np

from ..semantics import ROOM_INDEX
from ..types import DEFAULT_NUM_RAYS, ray_angles
from . import kernels as K
from .config import CameraConf, CameraIntrinsics, RenderConf, RenderError
from .scene import ROOM_RASTER_RES, Scene

_LUT = np.clip(
    np.round(
        255
        * np.where(
            np.linspace(0, 1, 4096) <= 0.0031308,
            12.92 * np.linspace(0, 1, 4096),
            1.055 * np.linspace(0, 1, 4096) ** (1 / 2.4) - 0.055,
        )
    ),
    0,
    255,
).astype(np.uint8)


@dataclass(frozen=True)
class View:
    """Where the camera is: plan pose (x, y metres, yaw radians), height above the floor
    (metres), pitch and roll (degrees)."""

    x: float
    y: float
    yaw: float
    height: float = 1.55
    pitch_deg: float = 0.0
    roll_deg: float = 0.0

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}


@dataclass
class Sample:
    """One rendered view with its ground truth.

    :param image: (H, W, 3) uint8 RGB, camera effects applied (the JPEG's source).
    :param jpeg: the JPEG bytes (what datasets store), or None.
    :param depth: (R,) ground-truth ray depths, metres, ray 0 = leftmost column.
    :param classes: (R,) ray classes (RayClass ids).
    :param angles: (R,) ray angles relative to the yaw, radians (``types.ray_angles``).
    :param room_type: the type of the room the camera stands in ("other" outside every room).
    :param occluded: (R,) int8: 0 nothing in front of the wall, 1 furniture below the camera's
        eye height, 2 furniture at eye height.
    :param depth_map: (H, W) float32 Euclidean distance from the camera centre per pixel, or None.
    :param class_map: (H, W) int8 pixel classes (``kernels.PIXEL_CLASSES``), or None.
    """

    image: np.ndarray
    jpeg: bytes | None
    depth: np.ndarray
    classes: np.ndarray
    angles: np.ndarray
    room_type: str
    view: View
    camera: CameraIntrinsics
    occluded: np.ndarray
    effects: dict[str, object] = field(default_factory=dict)
    depth_map: np.ndarray | None = None
    class_map: np.ndarray | None = None

    def to_json(self) -> dict[str, object]:
        """The ground truth as the ``semtrack render --json`` file holds it."""
        return {
            "format": "semtrack.render",
            "version": 1,
            "rays": [
                {"index": i, "angle": float(a), "depth": float(d), "class": int(c), "occluded": int(o)}
                for i, (a, d, c, o) in enumerate(zip(self.angles, self.depth, self.classes, self.occluded))
            ],
            "room_type": self.room_type,
            "room_index": ROOM_INDEX[self.room_type],
            "pose": {"x": self.view.x, "y": self.view.y, "yaw": self.view.yaw},
            "camera": {
                **self.camera,
                "height_m": self.view.height,
                "pitch_deg": self.view.pitch_deg,
                "roll_deg": self.view.roll_deg,
            },
            "effects": self.effects,
        }


def rotation(pitch_deg: float, roll_deg: float) -> np.ndarray:
    """Camera frame -> level frame: R_pitch @ R_roll (x right, y down, z forward)."""
    p, r = math.radians(pitch_deg), math.radians(roll_deg)
    rp = np.array([[1, 0, 0], [0, math.cos(p), -math.sin(p)], [0, math.sin(p), math.cos(p)]])
    rr = np.array([[math.cos(r), -math.sin(r), 0], [math.sin(r), math.cos(r), 0], [0, 0, 1]])
    return rp @ rr


class Renderer:
    """Renders views of scenes with one camera model and one set of effect ranges.

    :param conf: RenderConf (or a mapping); its ``camera`` is the default camera.
    """

    def __init__(self, conf: RenderConf | dict[str, object] | None = None) -> None:
        from ..config import coerce

        self.conf = coerce(RenderConf, conf, "render")

    def render(
        self,
        scene: Scene,
        view: View,
        seed: int = 0,
        camera: CameraConf | None = None,
        effects: bool = True,
        jpeg: bool = True,
        depth_map: bool = False,
        class_map: bool = False,
        num_rays: int = DEFAULT_NUM_RAYS,
    ) -> Sample:
        """Render ``view`` of ``scene``. ``seed`` draws the camera effects (exposure, white
        balance, noise, blur, JPEG quality); ``effects=False`` gives a clean auto-exposed image.

        :raises RenderError: a view outside the plan or in a wall, or an impossible height.
        """
        cam = camera or self.conf.camera
        self._check(scene, view)
        W, H, f = cam.width, cam.height, cam.focal
        cx, cy = (W - 1) / 2, (H - 1) / 2
        rot = rotation(view.pitch_deg, view.roll_deg)
        k0, dk, nk = _azimuth_table(rot, W, H, f, cx, cy)
        xs = k0 + dk * np.arange(nk)
        ang = view.yaw - np.arctan((xs - cx) / f)
        origin = np.array([[view.x, view.y]])
        hits = scene.caster.cast(origin, ang[None])
        depth = np.ascontiguousarray(hits.depth[0])
        cols = _columns(scene, view, ang, depth)
        dirs = np.ascontiguousarray(np.stack([np.cos(ang), np.sin(ang)], axis=1))
        lin = np.empty((H, W, 3), np.float32)
        dmap = np.empty((H, W), np.float32)
        cmap = np.empty((H, W), np.int8)
        camv = np.array([view.x, view.y, view.height, scene.ceiling])
        K.pixel_pass(
            camv,
            rot,
            f,
            cx,
            cy,
            k0,
            dk,
            dirs,
            depth,
            cols["surf"],
            cols["nrm"],
            cols["along"],
            cols["op_idx"],
            cols["t_lint"],
            cols["jamb"],
            cols["nf"],
            cols["f_tin"],
            cols["f_tout"],
            cols["f_box"],
            cols["f_nrm"],
            scene.openings,
            scene.door_height,
            scene.home_params,
            scene.room_params,
            scene.room_map,
            scene.room_map_origin[0],
            scene.room_map_origin[1],
            ROOM_RASTER_RES,
            scene.lights,
            scene.light_start,
            scene.textures,
            scene.tex_scale,
            scene.boxes,
            scene.box_look,
            scene.op_room,
            lin,
            dmap,
            cmap,
        )
        # The photo styles' per-view draws come from their own stream: the default's are unchanged.
        srng = np.random.default_rng([int(seed), 0x9407])
        style: dict[str, object] = {}
        if self.conf.photo_effects:
            style = self._photo_light(scene, view, rot, f, cx, cy, camv, lin, dmap, cmap, srng)
        rng = np.random.default_rng([int(seed), 0xE77EC7])
        image, fx_params, quality = self._develop(lin, rng, effects, srng)
        fx_params.update(style)
        data: bytes | None = None
        if jpeg:
            _, buf = cv2.imencode(".jpg", image[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
            data = buf.tobytes()
        # ground truth: the localizer's caster at the plan pose
        rel = ray_angles(num_rays, cam.hfov_deg)
        gt = scene.caster.cast(origin, (view.yaw + rel)[None])
        occl = _occlusion(scene, view, view.yaw + rel, gt.depth[0])
        room = scene.room_at((view.x, view.y))
        room_type = scene.room_types[room] if room >= 0 else _nearest_room_type(scene, view)
        return Sample(
            image,
            data,
            gt.depth[0].astype(np.float32),
            gt.cls[0].astype(np.int8),
            rel,
            room_type,
            view,
            cam.intrinsics,
            occl,
            fx_params,
            dmap if depth_map else None,
            cmap if class_map else None,
        )

    # ------------------------------------------------------------------ internals
    def _check(self, scene: Scene, view: View) -> None:
        vals = (view.x, view.y, view.yaw, view.height, view.pitch_deg, view.roll_deg)
        if not all(math.isfinite(float(v)) for v in vals):
            raise RenderError(f"view: values must be finite, got {view}")
        x0, y0, x1, y1 = scene.plan.bounds
        if not (x0 <= view.x <= x1 and y0 <= view.y <= y1):
            raise RenderError(
                f"view: position ({view.x:.3f}, {view.y:.3f}) is outside the plan "
                f"(bounds x {x0:.2f}..{x1:.2f}, y {y0:.2f}..{y1:.2f} m)"
            )
        if not 0.05 <= view.height <= scene.ceiling - 0.02:
            raise RenderError(
                f"view: camera height {view.height:.3f} m must be in [0.05, {scene.ceiling - 0.02:.2f}] "
                f"(the home's ceiling is {scene.ceiling:.2f} m)"
            )
        if abs(view.pitch_deg) > 60 or abs(view.roll_deg) > 60:
            raise RenderError(f"view: |pitch| and |roll| must be <= 60 degrees, got {view.pitch_deg}, {view.roll_deg}")
        d = _wall_distance(scene, view.x, view.y)
        if d < 0.02:
            raise RenderError(
                f"view: position ({view.x:.3f}, {view.y:.3f}) is {d:.3f} m from a wall edge (inside or touching a wall)"
            )

    def _photo_light(
        self,
        scene: Scene,
        view: View,
        rot: np.ndarray,
        f: float,
        cx: float,
        cy: float,
        camv: np.ndarray,
        lin: np.ndarray,
        dmap: np.ndarray,
        cmap: np.ndarray,
        srng: np.random.Generator,
    ) -> dict[str, object]:
        """The photo styles' lighting (``RenderConf.ao_strength``, ``bounce_strength``,
        ``window_gain``, ``window_tint``) on the linear image, in place."""
        c = self.conf
        gain = float(srng.uniform(*c.window_gain))
        rgb = np.asarray(c.window_tint, np.float64) * gain
        day = float(scene.home_params[21])
        room = scene.room_at((view.x, view.y))
        if room < 0:
            room = scene.num_rooms  # the row of "outside every room"
        K.photo_pass(
            lin,
            dmap,
            cmap,
            rot,
            f,
            cx,
            cy,
            camv,
            float(view.yaw),
            scene.ao_map,
            scene.room_map_origin[0],
            scene.room_map_origin[1],
            ROOM_RASTER_RES,
            c.ao_strength,
            np.ascontiguousarray(scene.bounce[min(room, scene.bounce.shape[0] - 1)]),
            c.bounce_strength,
            rgb,
            0.45 * day,
        )
        return {"window_gain": round(gain, 4)}

    def _develop(
        self, lin: np.ndarray, rng: np.random.Generator, effects: bool, srng: np.random.Generator | None = None
    ) -> tuple[np.ndarray, dict[str, object], int]:
        c = self.conf
        u = rng.uniform
        mean = K.mean_luminance(lin, 3.0)
        key = 0.2
        if effects:
            ev = u(*c.exposure_jitter)
            wb = np.array([1 + u(*c.white_balance_jitter), 1.0, 1 + u(*c.white_balance_jitter)])
            read, shot, vig = u(*c.noise_std), u(*c.shot_noise), u(*c.vignetting)
            sigma = u(*c.blur_sigma)
            lo, hi = c.motion_blur_px
            motion = int(rng.integers(lo, hi + 1)) if rng.random() < c.motion_blur_prob else 0
            quality = int(rng.integers(c.jpeg_quality[0], c.jpeg_quality[1] + 1))
            noise_seed = int(rng.integers(0, 2**62))
        else:
            ev, wb, read, shot, vig, sigma, motion, quality, noise_seed = 0.0, np.ones(3), 0.0, 0.0, 0.0, 0.0, 0, 95, 0
        gain = (key * 2.0**ev / max(mean, 1e-4)) * wb
        out: np.ndarray = np.empty(lin.shape, np.uint8)
        camera = effects and srng is not None and _camera_effects(c)
        extra: dict[str, object] = {}
        lut = _LUT
        if camera:
            assert srng is not None
            contrast, lift, sat, k1, sharp = _draw_camera(c, srng)
            lut = tone_lut(c.tone_curve, contrast, lift)
            if c.bloom > 0:
                lin = _bloom(lin, gain, c.bloom)
            extra = {
                "tone_curve": c.tone_curve,
                "tone_contrast": contrast,
                "black_lift": lift,
                "saturation": round(sat, 4),
                "lens_k1": k1,
                "sharpen": round(sharp, 4),
                "bloom": c.bloom,
            }
        K.tone_pass(lin, gain.astype(np.float64), read, shot, vig, noise_seed, lut, out)
        if camera:
            if abs(k1) > 1e-6:
                out = distort(out, k1)
            if abs(sat - 1.0) > 1e-6:
                K.saturate(out, sat)
            if sharp > 1e-3:
                soft = cv2.GaussianBlur(out, (0, 0), 1.0)
                out = cv2.addWeighted(out, 1.0 + sharp, soft, -sharp, 0.0)
        if sigma > 0.3:
            out = cv2.GaussianBlur(out, (0, 0), sigma)
        if motion:
            kern = np.zeros((motion, motion), np.float32)
            ang = rng.uniform(0, np.pi)
            cc = (motion - 1) / 2
            for t in np.linspace(-cc, cc, motion * 2):
                kern[int(round(cc + t * math.sin(ang))), int(round(cc + t * math.cos(ang)))] = 1
            out = cv2.filter2D(out, -1, kern / kern.sum())
        params = {
            "exposure_ev": round(float(ev), 4),
            "white_balance": [round(float(g), 4) for g in wb],
            "read_noise": round(float(read), 5),
            "shot_noise": round(float(shot), 5),
            "vignetting": round(float(vig), 4),
            "blur_sigma": round(float(sigma), 3),
            "motion_blur_px": motion,
            "jpeg_quality": quality,
        }
        params.update(extra)
        return out, params, quality


def _draw_camera(c: RenderConf, srng: np.random.Generator) -> tuple[float, float, float, float, float]:
    """One view's tone contrast, black lift (both rounded: the tone tables are cached),
    saturation, lens k1 (rounded: the distortion maps are cached) and sharpening."""
    contrast = round(float(srng.uniform(*c.tone_contrast)), 2)
    lift = round(float(srng.uniform(*c.black_lift)), 3)
    sat, k1 = float(srng.uniform(*c.saturation)), round(float(srng.uniform(*c.lens_distortion)), 3)
    return contrast, lift, sat, k1, float(srng.uniform(*c.sharpen))


def _bloom(lin: np.ndarray, gain: np.ndarray, strength: float) -> np.ndarray:
    """``lin`` plus a glow of what exposure ``gain`` clips (above 1), blurred at quarter size."""
    H, W = lin.shape[:2]
    small = cv2.resize(lin, (max(1, W // 4), max(1, H // 4)), interpolation=cv2.INTER_AREA)
    over = np.maximum(small * gain.astype(np.float32) - 1.0, 0.0)
    if not over.any():
        return lin
    glow = cv2.GaussianBlur(over, (0, 0), 2.0)
    up = cv2.resize(glow, (W, H), interpolation=cv2.INTER_LINEAR)
    return np.asarray(lin + (strength * 0.25) * up / gain.astype(np.float32), np.float32)


def _camera_effects(c: RenderConf) -> bool:
    return (
        c.tone_curve != "srgb"
        or c.sharpen != (0.0, 0.0)
        or c.bloom > 0
        or c.black_lift != (0.0, 0.0)
        or c.saturation != (1.0, 1.0)
        or c.lens_distortion != (0.0, 0.0)
        or c.tone_contrast != (0.0, 0.0)
    )


@functools.lru_cache(maxsize=1024)
def tone_lut(curve: str, contrast: float, lift: float) -> np.ndarray:
    """The 4096-entry linear -> uint8 table of a tone curve (``RenderConf.tone_curve``): "srgb"
    the sRGB curve; "phone" sRGB then an S-curve (smoothstep blended in by ``contrast``);
    "film" a log-like curve that flattens highlights, then the S-curve; blacks lifted to
    ``lift`` (fraction of full scale) in all three."""
    x = np.linspace(0, 1, 4096)
    if curve == "film":
        y = np.log1p(12.0 * x) / math.log1p(12.0)
    else:
        y = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    if curve != "srgb":
        y = (1 - contrast) * y + contrast * y * y * (3 - 2 * y)
    y = lift + (1 - lift) * y
    out = np.asarray(np.clip(np.round(255 * y), 0, 255), np.uint8)
    out.flags.writeable = False  # shared by the cache
    return out


_DISTORT_CACHE: dict[tuple[int, int, float], tuple[np.ndarray, np.ndarray]] = {}


def distort(img: np.ndarray, k1: float) -> np.ndarray:
    """Radial lens distortion: output pixel at normalised radius r shows the pinhole image at
    r (1 + k1 r^2) / (1 + k1), r = 1 at the middle of the left and right edges (which stay
    put, so the horizontal field of view on the horizon is kept); k1 > 0 is barrel."""
    H, W = img.shape[:2]
    key = (W, H, round(k1, 4))
    maps = _DISTORT_CACHE.get(key)
    if maps is None:
        cx, cy, norm = (W - 1) / 2, (H - 1) / 2, (W - 1) / 2
        u, v = np.meshgrid(np.arange(W, dtype=np.float32), np.arange(H, dtype=np.float32))
        du, dv = (u - cx) / norm, (v - cy) / norm
        scale = (1 + key[2] * (du * du + dv * dv)) / (1 + key[2])
        maps = ((cx + du * scale * norm).astype(np.float32), (cy + dv * scale * norm).astype(np.float32))
        if len(_DISTORT_CACHE) > 256:
            _DISTORT_CACHE.clear()
        _DISTORT_CACHE[key] = maps
    return np.asarray(cv2.remap(img, maps[0], maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101))


def _azimuth_table(rot: np.ndarray, W: int, H: int, f: float, cx: float, cy: float) -> tuple[float, float, int]:
    """(k0, dk, K): the horizontal image coordinate x' = cx + f * tan(azimuth) of table entry k
    is k0 + dk * k. A level camera gets one entry per column (x' = u exactly); a tilted one a
    table at half-pixel spacing covering every pixel's azimuth."""
    if abs(rot[0, 1]) < 1e-12 and abs(rot[1, 0]) < 1e-12 and abs(rot[1, 2]) < 1e-12 and abs(rot[2, 1]) < 1e-12:
        return 0.0, 1.0, W
    us = np.r_[np.arange(W), np.arange(W), np.zeros(H), np.full(H, W - 1)]
    vs = np.r_[np.zeros(W), np.full(W, H - 1), np.arange(H), np.arange(H)]
    d = rot @ np.stack([(us - cx) / f, (vs - cy) / f, np.ones_like(us)])
    z = np.maximum(d[2], 1e-6)
    xp = cx + f * d[0] / z
    lo, hi = float(xp.min()) - 1.0, float(xp.max()) + 1.0
    dk = 0.5
    return lo, dk, int(math.ceil((hi - lo) / dk)) + 1


def _cull(scene: Scene, view: View, ang: np.ndarray, reach: float) -> np.ndarray:
    b = scene.boxes
    if b.shape[0] == 0:
        return np.zeros(0, np.int64)
    rel = b[:, :2] - [view.x, view.y]
    dist = np.hypot(rel[:, 0], rel[:, 1])
    rad = np.hypot(b[:, 4], b[:, 5])
    a = np.arctan2(rel[:, 1], rel[:, 0])
    mid = (ang[0] + ang[-1]) / 2
    half = abs(ang[0] - ang[-1]) / 2
    off = np.abs((a - mid + np.pi) % (2 * np.pi) - np.pi)
    ok = (dist - rad < reach) & (
        (off < half + np.arcsin(np.clip(rad / np.maximum(dist, 1e-6), 0, 1)) + 0.02) | (dist < rad + 0.05)
    )
    return np.flatnonzero(ok).astype(np.int64)


def _columns(scene: Scene, view: View, ang: np.ndarray, depth: np.ndarray) -> dict[str, np.ndarray]:
    n = ang.shape[0]
    c: dict[str, np.ndarray] = {
        "surf": np.empty(n, np.int8),
        "nrm": np.empty((n, 2)),
        "along": np.empty(n),
        "op_idx": np.empty(n, np.int64),
        "op_s": np.empty(n),
        "jamb": np.empty(n, np.int8),
        "t_lint": np.empty(n),
        "nf": np.empty(n, np.int64),
        "f_tin": np.empty((n, K.MAXF)),
        "f_tout": np.empty((n, K.MAXF)),
        "f_box": np.empty((n, K.MAXF), np.int64),
        "f_nrm": np.empty((n, K.MAXF, 2)),
    }
    ids = _cull(scene, view, ang, float(depth.max()))
    K.column_pass(
        float(view.x),
        float(view.y),
        np.ascontiguousarray(ang),
        depth,
        scene.edges,
        scene.edge_cls,
        scene.edge_info,
        scene.doorways,
        scene.boxes,
        ids,
        c["surf"],
        c["nrm"],
        c["along"],
        c["op_idx"],
        c["op_s"],
        c["jamb"],
        c["t_lint"],
        c["nf"],
        c["f_tin"],
        c["f_tout"],
        c["f_box"],
        c["f_nrm"],
    )
    return c


def _occlusion(scene: Scene, view: View, ang: np.ndarray, depth: np.ndarray) -> np.ndarray:
    c = _columns(scene, view, ang, np.ascontiguousarray(depth, dtype=np.float64))
    out = np.zeros(ang.shape[0], np.int8)
    decor = scene.decor
    for r in range(ang.shape[0]):
        for j in range(int(c["nf"][r])):
            b = c["f_box"][r, j]
            z0, z1 = scene.boxes[b, 6:8]
            if z1 < 0.05 or (decor.shape[0] and decor[b]):
                continue  # rugs, pictures
            level = 2 if z0 <= view.height <= z1 else 1
            out[r] = max(out[r], level)
    return out


def _wall_distance(scene: Scene, x: float, y: float) -> float:
    """Distance from (x, y) to the nearest obstacle edge; 0 inside a wall, window or door piece."""
    e = scene.edges
    a, b = e[:, :2], e[:, 2:4]
    ab = b - a
    p = np.array([x, y])
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0, 1)
    q = a + t[:, None] * ab - p
    d = float(np.sqrt((q * q).sum(1)).min())
    quads = scene.caster.segments.pieces  # (P, 4, 2), convex
    if quads.shape[0]:
        rel = p - quads
        edge = np.roll(quads, -1, axis=1) - quads
        cross = edge[..., 0] * rel[..., 1] - edge[..., 1] * rel[..., 0]
        inside = np.all(cross > 0, axis=1) | np.all(cross < 0, axis=1)
        if inside.any():
            return 0.0
    return d


def _nearest_room_type(scene: Scene, view: View) -> str:
    from shapely.geometry import Point, Polygon

    if not scene.plan.rooms:
        return "other"
    p = Point(view.x, view.y)
    d = [Polygon(r.polygon).distance(p) for r in scene.plan.rooms]
    i = int(np.argmin(d))
    return scene.plan.rooms[i].type if d[i] < 0.5 else "other"
