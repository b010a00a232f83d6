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


# ----------------------------------------------------------------------------- photo styles
# Families of the photo-like material sets (``RenderConf.material_set``). The "photo" set and
# the "heldout" set share no family and no palette: the held-out set is a different building.


def grain_map(rng: np.random.Generator, amount: float, size: int = TEX_SIZE) -> np.ndarray:
    """A multiplicative (S, S, 1) map of fine procedural grain (per-texel noise, slightly
    smoothed, over a faint mottle) of ``amount``; one per home, multiplied into its textures."""
    n = rng.uniform(-1, 1, (size, size)).astype(np.float32)
    n = 0.6 * n + 0.2 * np.roll(n, 1, axis=0) + 0.2 * np.roll(n, 1, axis=1)
    n += 0.5 * _noise(rng, size, 48)
    return np.asarray((1.0 + amount * n)[..., None], np.float32)


def plaster(rng: np.random.Generator, size: int = TEX_SIZE) -> np.ndarray:
    """Hand-trowelled plaster: near-white with blotchy low-frequency variation and trowel marks."""
    n = 0.05 * _noise(rng, size, 6) + 0.035 * _noise(rng, size, 20) + 0.015 * _noise(rng, size, 80)
    marks = np.abs(_noise(rng, size, 12))
    n -= 0.03 * (marks < 0.05)
    return np.repeat((1.0 + n)[..., None], 3, axis=2).astype(np.float32)


def patterned_wallpaper(rng: np.random.Generator, size: int = TEX_SIZE) -> np.ndarray:
    """Wallpaper with a printed motif: diamonds, a floral-like blob lattice or wide stripes with
    a second colour (multiplied by the tint)."""
    u = np.arange(size, dtype=np.float32) / size
    kind = int(rng.integers(3))
    reps = int(rng.integers(4, 10))
    fu = np.modf(u * reps)[0]
    second = np.clip(1.0 + rng.uniform(-0.35, 0.35, 3), 0.4, 1.4).astype(np.float32)
    if kind == 0:  # diamonds
        d = np.abs(fu[None, :] - 0.5) + np.abs(fu[:, None] - 0.5)
        mask = (d < rng.uniform(0.25, 0.45)).astype(np.float32)
    elif kind == 1:  # blobs on a lattice, offset every other row
        fv = np.modf(u * reps)[0]
        row = np.floor(u * reps)[:, None] % 2
        fx = np.modf(u[None, :] * reps + 0.5 * row)[0]
        blob = (fx - 0.5) ** 2 + (fv[:, None] - 0.5) ** 2 + 0.004 * _noise(rng, size, 64)
        mask = (blob < rng.uniform(0.03, 0.09)).astype(np.float32)
    else:  # wide two-colour stripes with a fine line
        band = (np.floor(u * reps) % 2)[None, :].repeat(size, 0)
        line = (np.abs(fu - 0.5) < 0.02)[None, :].repeat(size, 0)
        mask = np.clip(band + line, 0, 1).astype(np.float32)
    base = np.ones((size, size, 3), np.float32)
    out = base * (1 - mask[..., None]) + mask[..., None] * second[None, None, :]
    return (out * (1.0 + 0.02 * _noise(rng, size, 32))[..., None]).astype(np.float32)


def laminate(rng: np.random.Generator, size: int = TEX_SIZE) -> np.ndarray:
    """Laminate flooring: long boards of a printed wood with little variation between boards."""
    base = _srgb_to_linear(np.clip(rng.choice(_WOOD_TONES) * rng.uniform(0.9, 1.2), 0, 1))
    return wood_planks(rng, size, base=base, planks=int(rng.integers(4, 9)))


#: Families of the "photo" set, per surface.
PHOTO_WALLS = ("paint", "plaster", "wallpaper", "patterned_wallpaper")
PHOTO_WALL_P = (0.45, 0.25, 0.12, 0.18)
PHOTO_FLOORS = ("wood", "tiles", "carpet", "laminate")


def brick(rng: np.random.Generator, size: int = TEX_SIZE) -> np.ndarray:
    """Brick in running bond, raw (reds, browns, yellows) or painted white, with mortar."""
    rows = int(rng.choice([8, 16]))
    per_row = rows // 4
    painted = rng.random() < 0.4
    tones = _HELDOUT_BRICK if not painted else np.array([[0.9, 0.89, 0.86]])
    base = _srgb_to_linear(tones[int(rng.integers(len(tones)))])
    out = np.empty((size, size, 3), np.float32)
    rh = size // rows
    bw = size // per_row
    mort = _srgb_to_linear([0.72, 0.7, 0.66] if not painted else [0.8, 0.8, 0.78])
    spread = (0.72, 1.22) if not painted else (0.95, 1.03)
    jitter = rng.uniform(*spread, (rows, per_row + 1, 1)) * rng.uniform(0.95, 1.05, (rows, per_row + 1, 3))
    n = _noise(rng, size, 64)
    for r in range(rows):
        off = (bw // 2) * (r % 2)
        for c in range(size):
            k = ((c + off) // bw) % (per_row + 1)
            out[r * rh : (r + 1) * rh, c] = base * jitter[r, k]
        out[r * rh : r * rh + max(1, rh // 6)] = mort
        cols = (np.arange(size) + off) % bw < max(1, bw // 24)
        out[r * rh : (r + 1) * rh, cols] = mort
    return (out * (1.0 + 0.08 * n)[..., None]).astype(np.float32)


def concrete(rng: np.random.Generator, size: int = TEX_SIZE) -> np.ndarray:
    """Board-formed or smooth concrete: grey mottle, pores, and formwork lines."""
    g = rng.uniform(0.45, 0.7)
    m = 1.0 + 0.09 * _noise(rng, size, 5) + 0.06 * _noise(rng, size, 24) + 0.05 * rng.uniform(-1, 1, (size, size))
    pores = rng.random((size, size)) < 0.004
    m = np.where(pores, 0.6, m)
    if rng.random() < 0.6:
        k = int(rng.choice([4, 8]))
        m[(np.arange(size) % (size // k)) < 2] *= 0.82
    tone = _srgb_to_linear([g, g * rng.uniform(0.97, 1.01), g * rng.uniform(0.95, 1.0)])
    return (m[..., None] * tone[None, None, :]).astype(np.float32)


def limewash(rng: np.random.Generator, size: int = TEX_SIZE) -> np.ndarray:
    """Limewash / mineral paint: strong cloudy brush variation (the bold colour is the tint)."""
    n = 0.12 * _noise(rng, size, 4) + 0.07 * _noise(rng, size, 14) + 0.02 * _noise(rng, size, 90)
    return np.repeat((1.0 + n)[..., None], 3, axis=2).astype(np.float32)


def panelling(rng: np.random.Generator, size: int = TEX_SIZE) -> np.ndarray:
    """Vertical tongue-and-groove wood panelling (boards along v), painted or stained."""
    boards = int(rng.choice([8, 12, 16]))
    tone = _HELDOUT_WOOD[int(rng.integers(len(_HELDOUT_WOOD)))] if rng.random() < 0.5 else [0.8, 0.82, 0.78]
    base = _srgb_to_linear(tone)
    u = np.arange(size)
    groove = (u % (size // boards)) < 2
    g = _noise(rng, size, 40)
    m = 1.0 + 0.05 * g.T + 0.04 * _noise(rng, size, 8)
    m[:, groove] *= 0.5
    return (m[..., None] * base[None, None, :]).astype(np.float32)


def herringbone(rng: np.random.Generator, size: int = TEX_SIZE) -> np.ndarray:
    """Herringbone parquet: short blocks alternating at 90 degrees, each block its own tone."""
    base = _srgb_to_linear(_HELDOUT_WOOD[int(rng.integers(len(_HELDOUT_WOOD)))])
    n_b = 8  # block width in the lattice of (size / n_b) texels; blocks 4 x 1
    w = size // n_b
    y, x = np.mgrid[0:size, 0:size]
    s, t = (x + y) // w, (y - x) % size // w
    along = ((x // w + y // w) % 2).astype(bool)
    block = np.where(along, s // 4 * 31 + t, t // 4 * 17 + s + 1000) % 997
    tones = rng.uniform(0.78, 1.18, 997).astype(np.float32)
    m = tones[block] * (1.0 + 0.08 * _noise(rng, size, 96))
    edge = ((x % w) == 0) | ((y % w) == 0)
    m = np.where(edge & (rng.random((size, size)) < 0.8), m * 0.6, m)
    return (m[..., None] * base[None, None, :]).astype(np.float32)


def hex_tiles(rng: np.random.Generator, size: int = TEX_SIZE) -> np.ndarray:
    """Hexagonal tiles (a periodic hexagon lattice approximated by nearest centres) with grout."""
    base = _srgb_to_linear(_HELDOUT_TILE[int(rng.integers(len(_HELDOUT_TILE)))])
    n = int(rng.choice([4, 6, 8]))
    cell = size / n
    y, x = np.mgrid[0:size, 0:size].astype(np.float32)
    best = np.full((size, size), 1e9, np.float32)
    second = np.full((size, size), 1e9, np.float32)
    ident = np.zeros((size, size), np.int64)
    ri = np.round(y / (cell / 2)).astype(np.int64)
    for dr in (-1, 0, 1):
        r = ri + dr
        off = 0.5 * (r % 2)
        ci = np.round(x / cell - off).astype(np.int64)
        for dc in (-1, 0, 1):
            c = ci + dc
            d = np.hypot(x - (c + off) * cell, y - r * cell / 2)
            closer = d < best
            second = np.where(closer, best, np.minimum(second, d))
            ident = np.where(closer, (r % (2 * n)) * 131 + (c % n), ident)
            best = np.where(closer, d, best)
    tone = rng.uniform(0.88, 1.1, 131 * 2 * n + n + 1).astype(np.float32)
    m = tone[ident]
    grout = (second - best) < cell * 0.06
    out = m[..., None] * base[None, None, :]
    out[grout] = base * 0.55
    return out.astype(np.float32)


def terrazzo(rng: np.random.Generator, size: int = TEX_SIZE) -> np.ndarray:
    """Terrazzo: a pale matrix with scattered stone chips of two or three colours."""
    base = _srgb_to_linear(np.clip([0.86, 0.84, 0.8] * rng.uniform(0.85, 1.02, 3), 0, 1))
    out = np.broadcast_to(base, (size, size, 3)).copy().astype(np.float32)
    out *= (1.0 + 0.03 * _noise(rng, size, 32))[..., None]
    chips = _srgb_to_linear(np.array([[0.3, 0.3, 0.32], [0.7, 0.45, 0.35], [0.55, 0.6, 0.58], [0.9, 0.9, 0.9]]))
    for _ in range(int(rng.integers(120, 260))):
        cx, cy, r = rng.uniform(0, size), rng.uniform(0, size), rng.uniform(1.0, 4.5)
        colour = tuple(float(v) for v in chips[int(rng.integers(len(chips)))] * rng.uniform(0.85, 1.1))
        for ox in (-size, 0, size):  # drawn at the wrapped positions too: the tile stays periodic
            for oy in (-size, 0, size):
                cv2.circle(out, (int(cx + ox), int(cy + oy)), int(round(r)), colour, -1)
    return out


def checker(rng: np.random.Generator, size: int = TEX_SIZE) -> np.ndarray:
    """Checkerboard tiles of two contrasting colours."""
    pairs = _HELDOUT_CHECKER[int(rng.integers(len(_HELDOUT_CHECKER)))]
    a, b = _srgb_to_linear(pairs[0]), _srgb_to_linear(pairs[1])
    n = int(rng.choice([4, 8]))
    idx = np.arange(size) * n // size
    sel = ((idx[:, None] + idx[None, :]) % 2).astype(bool)
    out = np.where(sel[..., None], a[None, None, :], b[None, None, :]).astype(np.float32)
    return (out * (1.0 + 0.04 * _noise(rng, size, 40))[..., None]).astype(np.float32)


def subway(rng: np.random.Generator, size: int = TEX_SIZE) -> np.ndarray:
    """Glazed subway tiles in running bond (wet-room walls of the held-out set)."""
    base = _srgb_to_linear(_HELDOUT_TILE[int(rng.integers(len(_HELDOUT_TILE)))])
    rows, per = 16, 4
    rh, bw = size // rows, size // per
    out = np.broadcast_to(base, (size, size, 3)).copy().astype(np.float32)
    for r in range(rows):
        off = (bw // 2) * (r % 2)
        out[r * rh : r * rh + 1] = base * 0.6
        cols = (np.arange(size) + off) % bw == 0
        out[r * rh : (r + 1) * rh, cols] = base * 0.6
    return out


def art(rng: np.random.Generator, size: int = TEX_SIZE) -> np.ndarray:
    """A picture for a frame: colour fields, a soft landscape-like gradient or a photo-like blur."""
    grey = rng.uniform(0.15, 0.85, (4, 1))
    cols = _srgb_to_linear(np.clip(grey + rng.uniform(-0.25, 0.25, (4, 3)), 0.03, 0.97))
    kind = int(rng.integers(3))
    y, x = np.mgrid[0:size, 0:size].astype(np.float32) / size
    if kind == 0:
        split = rng.uniform(0.3, 0.7)
        out = np.where((y < split)[..., None], cols[0], cols[1]).astype(np.float32)
        box = (np.abs(x - rng.uniform(0.3, 0.7)) < 0.15) & (np.abs(y - rng.uniform(0.3, 0.7)) < 0.15)
        out[box] = cols[2]
    elif kind == 1:
        t = np.clip(y + 0.1 * np.sin(x * rng.uniform(4, 12)), 0, 1)[..., None]
        out = (cols[0] * (1 - t) + cols[1] * t).astype(np.float32)
    else:
        n = (_noise(rng, size, 4)[..., None] + 1) / 2
        out = (cols[2] * n + cols[3] * (1 - n)).astype(np.float32)
    return out


#: Families of the "heldout" set, per surface (no family in common with the photo set).
HELDOUT_WALLS = ("brick", "concrete", "limewash", "panelling")
HELDOUT_WALL_P = (0.2, 0.2, 0.45, 0.15)
HELDOUT_FLOORS = ("herringbone", "hex_tiles", "terrazzo", "checker", "polished_concrete")

#: Bold, saturated wall colours of the held-out buildings (none of ``WALL_PAINTS``).
HELDOUT_PAINTS = np.array(
    [
        [0.25, 0.42, 0.35],
        [0.18, 0.25, 0.42],
        [0.72, 0.38, 0.26],
        [0.82, 0.66, 0.3],
        [0.35, 0.35, 0.37],
        [0.86, 0.62, 0.62],
        [0.55, 0.62, 0.42],
        [0.6, 0.75, 0.8],
    ]
)
_HELDOUT_BRICK = np.array([[0.62, 0.3, 0.22], [0.55, 0.38, 0.3], [0.78, 0.62, 0.42], [0.45, 0.25, 0.2]])
_HELDOUT_WOOD = np.array([[0.55, 0.3, 0.16], [0.9, 0.78, 0.55], [0.3, 0.2, 0.14], [0.7, 0.45, 0.25]])
_HELDOUT_TILE = np.array([[0.2, 0.45, 0.42], [0.85, 0.85, 0.8], [0.35, 0.4, 0.5], [0.9, 0.75, 0.55], [0.4, 0.55, 0.3]])
_HELDOUT_CHECKER = np.array(
    [
        [[0.9, 0.9, 0.88], [0.12, 0.12, 0.13]],
        [[0.85, 0.8, 0.7], [0.45, 0.2, 0.15]],
        [[0.8, 0.85, 0.8], [0.2, 0.35, 0.3]],
    ]
)
#: Furniture tints of the held-out set (multiplying its textures): saturated plastics, black
#: metal, pale birch.
HELDOUT_FURNITURE_TINTS = np.array(
    [[1.3, 0.55, 0.4], [0.45, 0.7, 1.3], [1.2, 1.1, 0.5], [0.5, 1.1, 0.7], [0.35, 0.35, 0.38], [1.15, 1.05, 0.9]]
)
