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
