"""Settings of the renderer: the camera model (``CameraConf``) and everything else that is drawn
at random per home or per view (``RenderConf``). Both are frozen dataclasses with documented
defaults; build them from mappings with ``semtrack.config.coerce`` (unknown keys raise).

Ranges are ``(low, high)`` tuples drawn uniformly unless said otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TypedDict

from ..config import coerce, invalid
from ..errors import SemtrackError
from ..rays.cast import DEFAULT_MAX_RANGE

#: Bumped whenever a change makes the same seed give different pixels or labels.
RENDERER_VERSION = 1
#: The choices of ``RenderConf``'s family fields.
MATERIAL_SETS = ("default", "photo", "heldout")
CLUTTER_SETS = ("none", "photo", "heldout")
LIGHT_SETS = ("default", "heldout")
TONE_CURVES = ("srgb", "phone", "film")
#: Render styles ``style_conf`` knows: the defaults, and the ``render:`` sections of presets.
STYLES = ("default", "photo", "heldout")


class RenderError(SemtrackError):
    """Bad input to the renderer (pose outside the plan, impossible camera, bad settings)."""


class CameraIntrinsics(TypedDict):
    """A pinhole camera as ``Sample.camera`` and the JSON files hold it (OpenCV convention)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    hfov_deg: float
    model: str


def _check_range(conf: object, key: str, lo_min: float = -math.inf, hi_max: float = math.inf) -> None:
    r = getattr(conf, key)
    if len(r) != 2 or not all(math.isfinite(v) for v in r) or r[0] > r[1]:
        raise invalid(conf, key, f"expected (low, high) with low <= high, got {r!r}")
    if r[0] < lo_min or r[1] > hi_max:
        raise invalid(conf, key, f"must lie in [{lo_min}, {hi_max}], got {r!r}")


@dataclass(frozen=True)
class CameraConf:
    """A pinhole camera with square pixels and the principal point at the image centre.

    :param width: image width, pixels (default 320, the paper's 640 x 360 halved).
    :param height: image height, pixels.
    :param hfov_deg: horizontal field of view, degrees (the paper's 80).
    """

    width: int = 320
    height: int = 180
    hfov_deg: float = 80.0

    def __post_init__(self) -> None:
        if not 8 <= self.width <= 8192:
            raise invalid(self, "width", f"must be in 8..8192 pixels, got {self.width}")
        if not 8 <= self.height <= 8192:
            raise invalid(self, "height", f"must be in 8..8192 pixels, got {self.height}")
        if not 10.0 <= self.hfov_deg <= 140.0:
            raise invalid(self, "hfov_deg", f"must be in [10, 140] degrees, got {self.hfov_deg}")

    @property
    def focal(self) -> float:
        """fx = fy, pixels."""
        return (self.width / 2) / math.tan(math.radians(self.hfov_deg) / 2)

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """OpenCV convention: pixel centres at integer coordinates, so cx = (W - 1) / 2."""
        f = self.focal
        return {
            "width": self.width,
            "height": self.height,
            "fx": f,
            "fy": f,
            "cx": (self.width - 1) / 2,
            "cy": (self.height - 1) / 2,
            "hfov_deg": self.hfov_deg,
            "model": "pinhole",
        }


@dataclass(frozen=True)
class RenderConf:
    """What the renderer draws at random, per home (materials, heights, furniture, lights) and
    per view (camera height and tilt, exposure, noise, blur, JPEG).

    Heights are metres above the floor; angles degrees.

    :param camera: the camera model.
    :param ceiling_height: per-home ceiling height range (2.4-3.0 m, as real homes).
    :param wide_ceiling_prob: probability that a home's ceiling is drawn from ``wide_ceiling``
        instead, so that depth scale cannot rest on a ceiling-height prior.
    :param wide_ceiling: the wide range.
    :param door_height: per-home door height range (capped 0.1 m under the ceiling).
    :param window_sill: per-home window sill height range.
    :param window_top: per-home window lintel height range (capped 0.15 m under the ceiling).
    :param camera_height: the usual camera heights (a phone held by a person).
    :param wide_height_prob: probability that a view's camera height comes from ``wide_height``.
    :param wide_height: the wide range (capped 0.15 m under the ceiling).
    :param pitch_std: standard deviation of pitch (positive looks up), degrees; clipped at
        ``pitch_max``.
    :param pitch_max: largest |pitch|, degrees.
    :param roll_std: standard deviation of roll, degrees; clipped at ``roll_max``.
    :param roll_max: largest |roll|, degrees.
    :param furniture: place furniture (not in the plan; ground truth ignores it).
    :param furniture_density: expected fraction of each room type's catalogue that is placed.
    :param open_leaf_prob: probability that an open door shows its leaf swung against the wall.
    :param sunny_prob: probability that a home has direct sunlight patches through its windows.
    :param exposure_jitter: log2 range of exposure around auto-exposure (stops).
    :param white_balance_jitter: range of the per-channel gain error (red and blue, relative).
    :param noise_std: range of the read-noise standard deviation (fraction of full scale).
    :param shot_noise: range of the shot-noise factor.
    :param blur_sigma: range of the Gaussian blur sigma, pixels (0 means none).
    :param motion_blur_prob: probability of a horizontal motion blur of 3-7 px.
    :param jpeg_quality: range of JPEG quality (integers).
    :param vignetting: range of the corner darkening (fraction).
    :param max_range: metres; rays and pixels beyond see nothing (UNKNOWN), as the caster.

    Photo-like styles (every default below is "off" and renders exactly as ``RENDERER_VERSION``
    1; ``style_conf("photo")`` and ``style_conf("heldout")`` turn them on, see
    ``semtrack/configs/photo.yaml`` and ``heldout.yaml``):

    :param material_set: texture family of walls, floors and ceilings: ``"default"`` (paint,
        wallpaper, wood, tiles, carpet as ever), ``"photo"`` (per-room choice of paint, plaster,
        patterned wallpaper, planks, tiles, laminate, carpet) or ``"heldout"`` (brick, concrete,
        limewash in bold colours, wood panelling, herringbone, hexagon tiles, terrazzo, checker;
        never for training).
    :param texture_grain: per-home range of the amplitude of fine procedural grain multiplied
        into every texture (0 none; at most 0.5).
    :param clutter_set: small things not in the plan (ground truth ignores them): ``"none"``,
        ``"photo"`` (pictures, shelves with books, plants, rugs, objects on tables) or
        ``"heldout"`` (mirrors and clocks, floor lamps, stacked boxes, radiators, coat racks).
    :param clutter_density: [0, 1], how many of the candidate clutter spots are used (0 none).
    :param people_prob: probability that a room has a person standing in it (an occluder).
    :param light_set: ``"default"`` or ``"heldout"`` (cool fluorescent ceiling lights, a warm
        evening sky in the windows).
    :param ao_strength: [0, 1], extra soft ambient-occlusion darkening at corners, wall-floor and
        wall-ceiling junctions and around furniture (contact shadows); 0 none.
    :param bounce_strength: [0, 1], how much the floor's colour tints the lower walls and the
        ceiling (coloured bounce light); 0 none.
    :param window_gain: per-view range of the gain on the bright part of windows (1 none; above
        ~3 the sky blows out to white as phone photos of windows do); at most 20.
    :param window_tint: RGB multiplier of the sky seen through windows ((1, 1, 1) none).
    :param lens_distortion: per-view range of the radial distortion k1 (r normalised to 1 at the
        middle of the left and right edges, which stay fixed, so the 80 degree HFOV holds on the
        horizon; positive is barrel); |k1| at most 0.3; (0, 0) none.
    :param tone_curve: ``"srgb"`` (the plain sRGB curve), ``"phone"`` (sRGB then an S-curve of
        strength ``tone_contrast``) or ``"film"`` (a log-like curve flattening highlights, then
        the S-curve).
    :param tone_contrast: per-view range of the S-curve strength, [0, 1].
    :param black_lift: per-view range of the lifted black level (fraction of full scale), [0, 0.3].
    :param saturation: per-view range of the saturation factor (1 unchanged), [0, 3].
    :param sharpen: per-view range of the unsharp-mask amount (a phone's sharpening), [0, 3];
        (0, 0) none.
    :param bloom: [0, 2], glow around over-exposed highlights (windows, lamps); 0 none.
    :param motion_blur_px: range of the motion-blur length, pixels (integers, 3-31).
    :param view_mix: weights of the view sampler's strategies ``room``, ``wall``, ``doorway``,
        ``small`` (``views.STRATEGIES``), non-negative, not all 0; fewer ``wall`` and ``small``
        views give fewer rays under 1 m.
    :param wall_distance: range of the distance of ``wall`` views from the wall, metres.
    """

    camera: CameraConf = field(default_factory=CameraConf)
    ceiling_height: tuple[float, float] = (2.4, 3.0)
    wide_ceiling_prob: float = 0.15
    wide_ceiling: tuple[float, float] = (2.2, 3.6)
    door_height: tuple[float, float] = (1.95, 2.15)
    window_sill: tuple[float, float] = (0.8, 1.0)
    window_top: tuple[float, float] = (2.0, 2.2)
    camera_height: tuple[float, float] = (1.4, 1.7)
    wide_height_prob: float = 0.25
    wide_height: tuple[float, float] = (0.8, 2.2)
    pitch_std: float = 5.0
    pitch_max: float = 20.0
    roll_std: float = 2.0
    roll_max: float = 8.0
    furniture: bool = True
    furniture_density: float = 0.7
    open_leaf_prob: float = 0.7
    sunny_prob: float = 0.5
    exposure_jitter: tuple[float, float] = (-0.6, 0.6)
    white_balance_jitter: tuple[float, float] = (-0.12, 0.12)
    noise_std: tuple[float, float] = (0.002, 0.015)
    shot_noise: tuple[float, float] = (0.0, 0.02)
    blur_sigma: tuple[float, float] = (0.0, 1.0)
    motion_blur_prob: float = 0.1
    jpeg_quality: tuple[int, int] = (55, 95)
    vignetting: tuple[float, float] = (0.0, 0.35)
    max_range: float = DEFAULT_MAX_RANGE
    material_set: str = "default"
    texture_grain: tuple[float, float] = (0.0, 0.0)
    clutter_set: str = "none"
    clutter_density: float = 0.0
    people_prob: float = 0.0
    light_set: str = "default"
    ao_strength: float = 0.0
    bounce_strength: float = 0.0
    window_gain: tuple[float, float] = (1.0, 1.0)
    window_tint: tuple[float, float, float] = (1.0, 1.0, 1.0)
    lens_distortion: tuple[float, float] = (0.0, 0.0)
    tone_curve: str = "srgb"
    tone_contrast: tuple[float, float] = (0.0, 0.0)
    black_lift: tuple[float, float] = (0.0, 0.0)
    saturation: tuple[float, float] = (1.0, 1.0)
    sharpen: tuple[float, float] = (0.0, 0.0)
    bloom: float = 0.0
    motion_blur_px: tuple[int, int] = (3, 7)
    view_mix: tuple[float, float, float, float] = (0.45, 0.27, 0.13, 0.15)
    wall_distance: tuple[float, float] = (0.12, 0.8)

    @property
    def photo_effects(self) -> bool:
        """True when any per-view lighting or camera effect of the photo styles is on."""
        return (
            self.ao_strength > 0
            or self.bounce_strength > 0
            or self.window_gain != (1.0, 1.0)
            or self.window_tint != (1.0, 1.0, 1.0)
        )

    def __post_init__(self) -> None:
        object.__setattr__(self, "camera", coerce(CameraConf, self.camera, "camera"))
        for key in ("ceiling_height", "wide_ceiling"):
            _check_range(self, key, 1.5, 10.0)
        for key in ("door_height", "window_sill", "window_top", "camera_height", "wide_height"):
            _check_range(self, key, 0.0, 10.0)
        for key in ("exposure_jitter", "white_balance_jitter"):
            _check_range(self, key, -4.0, 4.0)
        for key in ("noise_std", "shot_noise", "blur_sigma", "vignetting"):
            _check_range(self, key, 0.0, 10.0)
        _check_range(self, "jpeg_quality", 1, 100)
        for key in (
            "wide_ceiling_prob",
            "wide_height_prob",
            "furniture_density",
            "open_leaf_prob",
            "sunny_prob",
            "motion_blur_prob",
        ):
            v = getattr(self, key)
            if not 0.0 <= v <= 1.0:
                raise invalid(self, key, f"must be a probability in [0, 1], got {v}")
        for key in ("pitch_std", "pitch_max", "roll_std", "roll_max"):
            v = getattr(self, key)
            if not 0.0 <= v <= 60.0:
                raise invalid(self, key, f"must be in [0, 60] degrees, got {v}")
        if not 0.5 <= self.max_range <= 100.0:
            raise invalid(self, "max_range", f"must be in [0.5, 100] m, got {self.max_range}")
        for key, names in (
            ("material_set", MATERIAL_SETS),
            ("clutter_set", CLUTTER_SETS),
            ("light_set", LIGHT_SETS),
            ("tone_curve", TONE_CURVES),
        ):
            v = getattr(self, key)
            if v not in names:
                raise invalid(self, key, f"must be one of {', '.join(names)}, got {v!r}")
        _check_range(self, "texture_grain", 0.0, 0.5)
        for key in ("clutter_density", "people_prob", "ao_strength", "bounce_strength"):
            v = getattr(self, key)
            if not (math.isfinite(v) and 0.0 <= v <= 1.0):
                raise invalid(self, key, f"must be in [0, 1], got {v}")
        _check_range(self, "window_gain", 0.1, 20.0)
        if len(self.window_tint) != 3 or not all(math.isfinite(v) and 0.0 <= v <= 4.0 for v in self.window_tint):
            raise invalid(self, "window_tint", f"expected 3 values in [0, 4], got {self.window_tint!r}")
        _check_range(self, "lens_distortion", -0.3, 0.3)
        _check_range(self, "tone_contrast", 0.0, 1.0)
        _check_range(self, "black_lift", 0.0, 0.3)
        _check_range(self, "saturation", 0.0, 3.0)
        _check_range(self, "sharpen", 0.0, 3.0)
        if not (math.isfinite(self.bloom) and 0.0 <= self.bloom <= 2.0):
            raise invalid(self, "bloom", f"must be in [0, 2], got {self.bloom}")
        _check_range(self, "motion_blur_px", 3, 31)
        w = self.view_mix
        if len(w) != 4 or not all(math.isfinite(v) and v >= 0.0 for v in w) or sum(w) <= 0.0:
            raise invalid(self, "view_mix", f"expected 4 non-negative weights, not all 0, got {w!r}")
        _check_range(self, "wall_distance", 0.05, 3.0)


def style_conf(name: str) -> RenderConf:
    """The ``RenderConf`` of a named style: ``"default"`` (``RenderConf()``), ``"photo"`` (the
    training style, preset ``semtrack/configs/photo.yaml``) or ``"heldout"`` (the held-out
    style, ``heldout.yaml``: never train on it). Reads the presets' ``render:`` sections, so
    ``--config photo`` and this give the same settings.

    :raises RenderError: an unknown name.
    """
    if name not in STYLES:
        raise RenderError(f"unknown render style {name!r}; styles: {', '.join(STYLES)}")
    if name == "default":
        return RenderConf()
    from ..config import read_preset

    section = read_preset(name).get("render", {})
    return coerce(RenderConf, section, "render")
