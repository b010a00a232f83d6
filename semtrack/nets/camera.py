"""Photos as users have them -> the network's view: a level pinhole camera of the network's
field of view and input size.

A phone photo can be any size, aspect ratio and orientation, with any field of view, and the
phone held tilted. The networks were trained on level 16:9 views of 80 deg. ``level_view``
warps a photo into that view by one homography, ``K_photo R K_net^-1`` (``R`` the camera's
pitch and roll when known: gravity, so the network never has to learn tilt), and reports what it
did: the photo's field of view against the network's (narrower: the sides of the network's view
are black; wider: the photo is cropped), the tilt removed, and where the intrinsics came from.

Intrinsics are taken, in order, from the caller (a recording's calibration), the photo's EXIF
(35 mm equivalent focal length, or the focal length and the sensor's resolution), ``--fov``;
without any, the photo is assumed to have the network's horizontal field of view (as renders
do). ``read_photo`` applies the EXIF orientation tag (portrait phone photos).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import NetConf, NetError

#: the long side of a 35 mm frame, mm (35 mm equivalent focal lengths refer to its diagonal;
#: phones report them for the long side's 36 mm as cameras do).
FULL_FRAME_LONG_MM = 36.0


@dataclass(frozen=True)
class Photo:
    """A photo read from disk: (H, W, 3) uint8 RGB upright, and its horizontal field of view
    when its EXIF tells it (None otherwise)."""

    image: np.ndarray
    hfov_deg: float | None
    notes: tuple[str, ...] = ()


def read_photo(path: str | Path) -> Photo:
    """Read an image file upright (EXIF orientation applied) with the field of view its EXIF
    gives; errors name the file."""
    from PIL import Image, ImageOps, UnidentifiedImageError

    p = Path(path)
    if not p.is_file():
        raise NetError(f"image {p}: no such file")
    try:
        with Image.open(p) as im:
            exif = im.getexif()
            orientation = int(exif.get(0x0112, 1))
            upright = ImageOps.exif_transpose(im).convert("RGB")
            image = np.asarray(upright, dtype=np.uint8)
    except (UnidentifiedImageError, OSError, SyntaxError) as exc:
        raise NetError(f"image {p}: cannot decode it ({exc})") from None
    notes = []
    if orientation != 1:
        notes.append(f"EXIF orientation {orientation} applied")
    hfov = exif_hfov_deg(exif, image.shape[1], image.shape[0])
    if hfov is not None:
        notes.append(f"field of view {hfov:.1f} deg from EXIF")
    return Photo(image, hfov, tuple(notes))


def exif_hfov_deg(exif, width: int, height: int) -> float | None:
    """The horizontal field of view of an upright image of ``width`` x ``height`` from EXIF:
    FocalLengthIn35mmFilm (0xA405), else FocalLength (0x920A) with the focal plane resolution
    (0xA20E, 0xA210); None when neither is there."""
    try:
        sub = exif.get_ifd(0x8769)
    except (AttributeError, KeyError):
        sub = {}
    f35 = sub.get(0xA405) or exif.get(0xA405)
    long_side = max(width, height)
    if f35:
        f_px = float(f35) / FULL_FRAME_LONG_MM * long_side
        return math.degrees(2 * math.atan(width / 2 / f_px))
    f_mm, res, unit = sub.get(0x920A), sub.get(0xA20E), sub.get(0xA210)
    if f_mm and res and unit in (2, 3):
        per_mm = float(res) / (25.4 if unit == 2 else 10.0)  # pixels per mm of the sensor
        f_px = float(f_mm) * per_mm
        return math.degrees(2 * math.atan(width / 2 / f_px))
    return None


def level_view(
    image: np.ndarray,
    conf: NetConf,
    hfov_deg: float | None = None,
    pitch_deg: float = 0.0,
    roll_deg: float = 0.0,
) -> tuple[np.ndarray, list[str]]:
    """``image`` (H, W, 3) as the network's level camera sees it: (input_height, input_width,
    3), and a list of what was done. ``hfov_deg``: the photo's horizontal field of view (None:
    the network's); ``pitch_deg`` (positive: looking up) and ``roll_deg`` (positive: right
    side down) are removed, as ``render.rotation`` defines them."""
    import cv2

    from ..render.renderer import rotation
    from .data import pinhole_matrix, to_input

    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] != 3 or a.shape[0] < 2 or a.shape[1] < 2:
        raise NetError(f"expected an (H, W, 3) RGB image, got shape {a.shape}")
    h, w = a.shape[:2]
    notes: list[str] = []
    fov = conf.hfov_deg if hfov_deg is None else float(hfov_deg)
    if not (math.isfinite(fov) and 1.0 <= fov <= 170.0):
        raise NetError(f"field of view {hfov_deg!r} deg: expected a number in [1, 170]")
    for name, v in (("pitch", pitch_deg), ("roll", roll_deg)):
        if not (math.isfinite(v) and abs(v) <= 60):
            raise NetError(f"{name} {v!r} deg: expected a finite number in [-60, 60]")
    if hfov_deg is None:
        notes.append(f"field of view unknown: assumed the network's {conf.hfov_deg:g} deg")
    W, H = conf.input_width, conf.input_height
    K_src, K_net = pinhole_matrix(w, h, fov), pinhole_matrix(W, H, conf.hfov_deg)
    f_src, f_net = float(K_src[0, 0]), float(K_net[0, 0])
    tilted = abs(pitch_deg) > 1e-9 or abs(roll_deg) > 1e-9
    # a network pixel looks along K_net^-1 p in the level frame; the photo sees that direction
    # at K_src R^T d (R: the photo camera's rotation from the level frame)
    R = rotation(pitch_deg, roll_deg) if tilted else np.eye(3)
    M = K_src @ R.T @ np.linalg.inv(K_net)
    same_shape = (w, h) == (W, H) or abs(w / h - W / H) <= 0.02 * W / H
    if same_shape and not tilted and abs(fov - conf.hfov_deg) < 1e-6:
        if (w, h) != (W, H):
            notes.append(f"resized {w}x{h} to {W}x{H}")
        return to_input(a, conf), notes
    if fov < conf.hfov_deg - 0.5:
        notes.append(f"the photo's {fov:.1f} deg are narrower than the network's {conf.hfov_deg:g}: sides left black")
    elif fov > conf.hfov_deg + 0.5:
        notes.append(f"the photo's {fov:.1f} deg cropped to the network's {conf.hfov_deg:g}")
    v_src = math.degrees(2 * math.atan(h / 2 / f_src))
    v_net = math.degrees(2 * math.atan(H / 2 / f_net))
    if v_src < v_net - 0.5:
        notes.append(f"vertical view {v_src:.1f} deg < the network's {v_net:.1f}: top and bottom left black")
    elif v_src > v_net + 0.5:
        notes.append(f"vertical view {v_src:.1f} deg cropped to the network's {v_net:.1f}")
    if tilted:
        notes.append(f"levelled: pitch {pitch_deg:+.1f} deg, roll {roll_deg:+.1f} deg removed")
    src = a
    scale = f_net / f_src
    if scale < 0.5:  # a large photo: shrink it first so the warp samples without aliasing
        src = cv2.resize(
            a, (max(2, round(w * scale * 1.5)), max(2, round(h * scale * 1.5))), interpolation=cv2.INTER_AREA
        )
        s = src.shape[1] / w
        M = np.diag([s, s, 1.0]) @ np.array([[1, 0, 0.5], [0, 1, 0.5], [0, 0, 1.0]]) @ M
        M = np.array([[1, 0, -0.5], [0, 1, -0.5], [0, 0, 1.0]]) @ M
    out = cv2.warpPerspective(
        np.ascontiguousarray(src), M, (W, H), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderValue=(0, 0, 0)
    )
    return out, notes


def photo_view(
    path: str | Path, conf: NetConf, fov_deg: float | None = None, pitch_deg: float = 0.0, roll_deg: float = 0.0
) -> tuple[np.ndarray, list[str]]:
    """A photo file as the network's level view (``read_photo`` then ``level_view``): its EXIF
    field of view before ``fov_deg``; what was done; errors name the file."""
    photo = read_photo(path)
    fov = photo.hfov_deg if photo.hfov_deg is not None else fov_deg
    try:
        view, done = level_view(photo.image, conf, fov, pitch_deg, roll_deg)
    except NetError as exc:
        raise NetError(f"image {path}: {exc}") from None
    return view, [*photo.notes, *done]
