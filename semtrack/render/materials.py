"""Procedural materials: tileable albedo textures (linear RGB, float32) drawn per home.

Every texture is an ``(S, S, 3)`` tile with a physical size (metres per tile); the renderer
multiplies it by a per-surface tint. Paint and plaster are near-white variation maps (the tint
is the colour); wood, tile, carpet and fabric carry their own colours. All randomness comes from
the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike

TEX_SIZE = 256


def _noise(rng: np.random.Generator, size: int, cells: int) -> np.ndarray:
    """Smooth tileable noise in [-1, 1]: random values on a coarse periodic lattice, upsampled."""
    small = rng.uniform(-1, 1, (cells, cells)).astype(np.float32)
    tiled = np.tile(small, (3, 3))
    big = cv2.resize(tiled, (size * 3, size * 3), interpolation=cv2.INTER_CUBIC)
    return np.clip(big[size : 2 * size, size : 2 * size], -1.5, 1.5)


def _srgb_to_linear(c: ArrayLike) -> np.ndarray:
    return np.power(np.asarray(c, dtype=np.float32), 2.2)


def paint(rng: np.random.Generator, size: int = TEX_SIZE) -> np.ndarray:
    """Painted plaster: a near-white map with faint low-frequency variation and roller noise."""
    n = 0.025 * _noise(rng, size, 8) + 0.012 * _noise(rng, size, 64)
    return np.repeat((1.0 + n)[..., None], 3, axis=2).astype(np.float32)


def wallpaper(rng: np.random.Generator, size: int = TEX_SIZE) -> np.ndarray:
    """Stripes or a dotted pattern, two tones (multiplied by the tint)."""
    u = np.arange(size, dtype=np.float32) / size
    kind = rng.integers(3)
    contrast = rng.uniform(0.06, 0.2)
    if kind == 0:  # vertical stripes
        stripes = int(rng.integers(6, 20))
        band = (np.floor(u * stripes * 2) % 2)[None, :].repeat(size, 0)
        m: np.ndarray = 1.0 - contrast * band
    elif kind == 1:  # pinstripes
        stripes = int(rng.integers(10, 30))
        band = (np.modf(u * stripes)[0] < 0.12).astype(np.float32)[None, :].repeat(size, 0)
        m = 1.0 - contrast * band
    else:  # dots on a lattice
        reps = int(rng.integers(6, 14))
        fu = np.modf(u * reps)[0] - 0.5
        d2 = fu[None, :] ** 2 + fu[:, None] ** 2
        m = 1.0 - contrast * (d2 < rng.uniform(0.02, 0.08)).astype(np.float32)
    m = m + 0.015 * _noise(rng, size, 32)
    tone = 1.0 + rng.uniform(-0.08, 0.08, 3)
    return (m[..., None] * tone[None, None, :]).astype(np.float32)


def wood_planks(
    rng: np.random.Generator, size: int = TEX_SIZE, base: np.ndarray | None = None, planks: int | None = None
) -> np.ndarray:
    """Wooden floor planks along the texture's u axis with staggered ends and grain."""
    if base is None:
        base = _srgb_to_linear(rng.choice(_WOOD_TONES) * rng.uniform(0.85, 1.1))
    planks = planks or int(rng.integers(8, 18))
    v = np.arange(size) * planks // size  # plank row of each texel row
    out = np.empty((size, size, 3), np.float32)
    grain = _noise(rng, size, 96)
    streak = np.sin(np.linspace(0, 2 * np.pi * rng.integers(20, 60), size))[None, :] * 0.5
    for p in range(planks):
        rows = v == p
        tone = rng.uniform(0.8, 1.15)
        offset = int(rng.integers(0, size))
        g = np.roll(grain[rows] + streak[:, :size] * rng.uniform(0.2, 0.6), offset, axis=1)
        shade = tone * (1 + 0.12 * g)
        out[rows] = shade[..., None] * base[None, None, :]
        out[np.flatnonzero(rows)[:1]] *= 0.55  # seam between planks
        cut = (offset + size // 2) % size  # plank end
        out[np.flatnonzero(rows), cut] *= 0.6
    return out


def tiles(rng: np.random.Generator, size: int = TEX_SIZE, base: np.ndarray | None = None, n: int = 4) -> np.ndarray:
    """``n`` x ``n`` square ceramic tiles with grout lines; each tile slightly different."""
    if base is None:
        base = _srgb_to_linear(rng.choice(_TILE_TONES) * rng.uniform(0.9, 1.05))
    cell = size // n
    idx = np.arange(size) // cell
    tone = rng.uniform(0.9, 1.08, (n + 1, n + 1)).astype(np.float32)
    m = tone[idx[:, None], idx[None, :]] + 0.03 * _noise(rng, size, 32)
    grout_w = max(1, int(round(cell * rng.uniform(0.025, 0.05))))
    g = (np.arange(size) % cell) < grout_w
    grout = g[:, None] | g[None, :]
    out = m[..., None] * base[None, None, :]
    gcol = base * rng.uniform(0.7, 1.1)
    out[grout] = gcol
    return out.astype(np.float32)


def carpet(rng: np.random.Generator, size: int = TEX_SIZE, base: np.ndarray | None = None) -> np.ndarray:
    """Carpet: fine fibre noise over a soft mottle."""
    if base is None:
        base = _srgb_to_linear(rng.choice(_CARPET_TONES) * rng.uniform(0.85, 1.1))
    m = 1.0 + 0.08 * rng.uniform(-1, 1, (size, size)).astype(np.float32) + 0.05 * _noise(rng, size, 24)
    return (m[..., None] * base[None, None, :]).astype(np.float32)


def fabric(rng: np.random.Generator, size: int = TEX_SIZE, base: np.ndarray | None = None) -> np.ndarray:
    """Upholstery: a weave pattern and mottle over a colour."""
    if base is None:
        base = _srgb_to_linear(rng.choice(_FABRIC_TONES) * rng.uniform(0.8, 1.1))
    u = np.arange(size)
    weave = ((u[:, None] // 2 + u[None, :] // 2) % 2).astype(np.float32)
    m = 1.0 + 0.04 * weave + 0.05 * _noise(rng, size, 16)
    return (m[..., None] * base[None, None, :]).astype(np.float32)


def plain(
    rng: np.random.Generator, size: int = TEX_SIZE, base: ArrayLike = (0.8, 0.8, 0.8), variation: float = 0.02
) -> np.ndarray:
    """A flat colour with faint variation (laminate, metal, ceramic)."""
    m = 1.0 + variation * _noise(rng, size, 16)
    return (m[..., None] * _srgb_to_linear(base)[None, None, :]).astype(np.float32)


# sRGB tones (0..1) drawn from; the palettes of real homes (REFERENCE.md §2).
_WOOD_TONES = np.array(
    [
        [0.62, 0.45, 0.30],
        [0.72, 0.56, 0.38],
        [0.50, 0.34, 0.22],
        [0.80, 0.68, 0.52],
        [0.40, 0.28, 0.20],
        [0.66, 0.60, 0.52],
        [0.85, 0.76, 0.62],
    ]
)
_TILE_TONES = np.array(
    [
        [0.90, 0.90, 0.88],
        [0.80, 0.78, 0.74],
        [0.62, 0.62, 0.62],
        [0.86, 0.84, 0.80],
        [0.55, 0.50, 0.45],
        [0.75, 0.80, 0.82],
        [0.30, 0.30, 0.32],
    ]
)
_CARPET_TONES = np.array(
    [[0.70, 0.66, 0.60], [0.55, 0.55, 0.56], [0.62, 0.55, 0.48], [0.45, 0.48, 0.55], [0.75, 0.72, 0.68]]
)
_FABRIC_TONES = np.array(
    [
        [0.55, 0.55, 0.58],
        [0.30, 0.32, 0.38],
        [0.70, 0.66, 0.58],
        [0.45, 0.35, 0.30],
        [0.25, 0.35, 0.45],
        [0.80, 0.80, 0.78],
        [0.40, 0.45, 0.35],
        [0.20, 0.20, 0.22],
    ]
)
#: Wall paints: mostly whites and off-whites, then beiges and greys, a few muted colours.
WALL_PAINTS = np.array(
    [
        [0.94, 0.94, 0.92],
        [0.92, 0.90, 0.85],
        [0.96, 0.95, 0.93],
        [0.88, 0.86, 0.80],
        [0.85, 0.85, 0.85],
        [0.90, 0.87, 0.80],
        [0.80, 0.78, 0.74],
        [0.78, 0.82, 0.80],
        [0.75, 0.80, 0.86],
        [0.86, 0.78, 0.72],
        [0.70, 0.72, 0.66],
        [0.93, 0.92, 0.88],
    ]
)
WALL_PAINT_P = np.array([18, 12, 14, 8, 8, 8, 6, 4, 4, 4, 3, 11], dtype=np.float64)
WALL_PAINT_P /= WALL_PAINT_P.sum()


def srgb_to_linear(c: ArrayLike) -> np.ndarray:
    return _srgb_to_linear(c)
