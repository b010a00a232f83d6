"""The coarse structural-semantic volume: 40 predicted rays -> V coarse rays -> log P(x, y, theta).

Steps (paper, "Floorplan Localization via a Structural-Semantic Probability Volume"):

1. ``coarse_rays``: the observation's 40 arctan-spaced rays are reduced to V rays at exact target
   angles (default 9, +40..-40 deg every 10 deg, left = positive first, the observation's order).
   Depth is interpolated linearly at the exact angles (the two outermost rays, at +-39.3 deg,
   extrapolate to +-40 deg); semantics by a majority vote over the 3 rays around the ray nearest
   each target angle ("Semantic Interpolation via Majority Voting"; not the reference code's
   2-degree-spacing shortcut, which lands up to ~3 deg off). Ties go to the nearest ray's label,
   then to the lower class id: deterministic.
2. For every inside cell (i, j) and heading bin k, coarse ray v reads the ray bank at heading bin
   ``(k + o_v) mod O`` with ``o_v = theta_v / heading_step`` (theta_v > 0 is left of the heading,
   counter-clockwise, so a positive offset is a larger bin). Depth cost ``D = sum_v |d_v - d_bank|``
   (metres), semantic cost ``S = sum_v cost[label_v, cls_bank]``. With per-ray depth spreads
   (``Observation.depth_b``) ``D = sum_v w_v |d_v - d_bank|``, ``w_v = clip(b_ref / b_v, w_min,
   1)`` in eighths (``spread_weights``; a coarse ray's b the larger of its two source rays'):
   a ray as sure as the spread the temperatures were fitted at counts fully, an unsure one
   less, so one mechanism serves the volume, the filters' updates, the refinement and
   ``score_poses``. Without spreads (or with every weight 1) the energies are today's, bit for
   bit, on the unweighted loops.
3. Calibrated distributions, each a log-softmax over the inside cells x headings:
   ``log P_d = -D / temp_depth - log Z_d``, ``log P_s = -S / temp_semantic - log Z_s``.
   Fusion ``P_c = w_s P_s + w_d P_d`` in probability space (computed as a log-add-exp, never
   underflows), or log-linear ``log P_c = (w_d log P_d + w_s log P_s) / temp_loglinear - log Z``.
4. Cells outside the home (or outside the predicted room's mask) hold ``-inf``.

Defaults, chosen on validation homes (``semtrack eval single --seed 3000``, 50 generated homes x
25 poses, noisy sensor; temperatures fitted on other seeds, see ``LocalizerConf``):

- semantic score ``l1`` (reference code) over ``mismatch`` (paper text): R@1 m 30 deg of the
  full method 67.1 % vs 66.3 %, of the fused volume 57.8 % vs 56.7 % (the same ~1 point on a
  second validation set, seed 1000). L1 makes window "between" wall and door, so the noisy
  sensor's window <-> door confusions cost half a wall <-> door error.
- fusion ``loglinear`` over the paper's ``linear``: fused volume R@1 m 30 deg 57.8 % vs 40.1 %,
  full method 67.1 % vs 61.6 %. With *calibrated* (sharp) distributions a probability-space
  mixture is an "or": its argmax is the sharper cue's peak, evidence does not add up. The paper's
  ``exp(-L1 / 40)`` is nearly linear in L1, so its "mixture" is in effect a weighted sum of the
  two L1 scores, which is what log-linear fusion of calibrated volumes computes.

The inner loops are numba kernels over rows of inside cells ("spans"; with a room mask, of that
room type's cells only), cells contiguous in the innermost loop so LLVM vectorises them. Pass 1,
per row of cells and heading, while the bank row (O x W) is in cache: depth errors of three rays
at a time (one accumulator load/store per three rays), semantic costs as uint8 loads from the
bank's classes mapped through the cost table once per table (``semantic_planes``), the energy,
its minimum over heading per cell, and an online (rescaled) log-normaliser. Pass 2 writes the
normalised (and for linear fusion, log-add-exp fused) volume. ``exp`` and ``log1p`` are small
polynomial approximations (relative error < 5e-6, absolute < 3e-7) because numba has no
vectorised libm here (no SVML): scalar libm calls would cost more than the rest of the volume.
One core, 20 m x 20 m at 0.1 m x 36 headings: ~7 ms (``scripts/bench_localize.py``).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING, NamedTuple

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.core.typing.templates import Signature
from numba.extending import intrinsic
from numpy.typing import ArrayLike

from ..errors import ConfigError
from ..geometry import Grid
from ..semantics import NUM_SEMANTIC_CLASSES, RayClass

if TYPE_CHECKING:
    from ..rays.bank import RayBank
    from ..types import Observation

#: What a numba ``@intrinsic`` returns: its signature and the LLVM code generator.
_IntrinsicImpl = tuple[Signature, Callable[[object, ir.IRBuilder, Signature, Sequence[ir.Value]], ir.Value]]

NUM_BANK_CLASSES = len(RayClass)  # WALL, WINDOW, DOOR, UNKNOWN


class SemanticScore(str, Enum):
    """How a coarse semantic ray is compared with the bank's class.

    ``MISMATCH``: 0 if equal, 1 otherwise (the paper's text and its refinement score).
    ``L1``: |class id difference| (the reference code: wall <-> door costs 2, window is "between").
    UNKNOWN in the bank (no hit within range) costs what WALL does: the sensors and the networks
    read a ray that hits nothing as WALL (``localize.sensor``, ``nets.data``), so the true pose
    of such a ray scores as an exact match.
    """

    MISMATCH = "mismatch"
    L1 = "l1"


class Fusion(str, Enum):
    """Which volume to build: the depth or semantic distribution alone, or their fusion."""

    DEPTH = "depth"
    SEMANTIC = "semantic"
    LINEAR = "linear"  # P_c = w_d P_d + w_s P_s (paper)
    LOGLINEAR = "loglinear"  # P_c ~ (P_d^w_d P_s^w_s)^(1/temp_loglinear)


def semantic_cost_table(score: SemanticScore | str) -> np.ndarray:
    """(C = 3 predicted classes, 4 bank classes) float32 cost of predicting a class where the bank
    has another (read-only; made once per score)."""
    return _cost_table(SemanticScore(score))


@functools.cache
def _cost_table(score: SemanticScore) -> np.ndarray:
    pred = np.arange(NUM_SEMANTIC_CLASSES)[:, None]
    bank = np.arange(NUM_BANK_CLASSES)[None, :]
    if score is SemanticScore.MISMATCH:
        table = (pred != bank).astype(np.float32)
    else:
        table = np.abs(pred - bank).astype(np.float32)
    table[:, int(RayClass.UNKNOWN)] = table[:, int(RayClass.WALL)]  # no hit: read as WALL
    table.setflags(write=False)
    return table


# ----------------------------------------------------------------------------- coarse rays
def coarse_angles(num_rays: int = 9, step_deg: float = 10.0) -> np.ndarray:
    """Target angles relative to the heading, radians, (V,), left (positive) to right, centred."""
    if num_rays < 1:
        raise ConfigError(f"num_coarse_rays must be >= 1, got {num_rays}")
    return np.deg2rad(((num_rays - 1) / 2 - np.arange(num_rays)) * step_deg)


def interpolate_depth(depth: ArrayLike, angles_rad: ArrayLike, target_rad: ArrayLike) -> np.ndarray:
    """Depth at exact target angles by linear interpolation between the two neighbouring rays;
    beyond the outermost rays, linear extrapolation from the two outermost (never clamped).

    :param depth: (R,) metres. :param angles_rad: (R,) ray angles, strictly monotonic.
    :param target_rad: (V,) angles. :returns: (V,) metres, >= 0.
    """
    a = np.asarray(angles_rad, dtype=np.float64)
    d = np.asarray(depth, dtype=np.float64)
    t = np.asarray(target_rad, dtype=np.float64)
    if a[0] > a[-1]:  # observation order is decreasing angle; np.interp wants increasing
        a, d = a[::-1], d[::-1]
    out = np.interp(t, a, d)
    lo, hi = t < a[0], t > a[-1]
    if lo.any():
        out[lo] = d[0] + (t[lo] - a[0]) * (d[1] - d[0]) / (a[1] - a[0])
    if hi.any():
        out[hi] = d[-1] + (t[hi] - a[-1]) * (d[-1] - d[-2]) / (a[-1] - a[-2])
    return np.maximum(out, 0.0)


def majority_vote(labels: ArrayLike, angles_rad: ArrayLike, target_rad: ArrayLike, window: int = 3) -> np.ndarray:
    """Semantic label at each target angle: the most frequent label among the ``window`` rays
    centred on the ray nearest the target angle (fewer at the image border). Ties: the nearest
    ray's label if it is among the tied, else the lowest class id.

    :param labels: (R,) int class ids. :returns: (V,) int64.
    """
    if window < 1 or window % 2 == 0:
        raise ConfigError(f"vote_window must be a positive odd number of rays, got {window}")
    lab = np.asarray(labels, dtype=np.int64)
    a = np.asarray(angles_rad, dtype=np.float64)
    t = np.asarray(target_rad, dtype=np.float64)
    centre = np.argmin(np.abs(a[None, :] - t[:, None]), axis=1)  # V
    half = window // 2
    idx = centre[:, None] + np.arange(-half, half + 1)[None, :]  # V, window
    valid = (idx >= 0) & (idx < lab.shape[0])
    win = lab[np.clip(idx, 0, lab.shape[0] - 1)]  # V, window
    ncls = max(int(lab.max()) + 1, NUM_SEMANTIC_CLASSES)
    votes = ((win[:, :, None] == np.arange(ncls)[None, None, :]) & valid[:, :, None]).sum(axis=1)  # V, C
    best = votes.max(axis=1)
    c_lab = lab[centre]
    tied = votes == best[:, None]
    # nearest ray's label if it is among the most voted, else the lowest most-voted class id
    return np.where(tied[np.arange(t.shape[0]), c_lab], c_lab, np.argmax(tied, axis=1)).astype(np.int64)


def heading_offsets(target_rad: ArrayLike, heading_step_rad: float) -> np.ndarray:
    """Bank heading-bin offset of each coarse ray, (V,) int64; the targets must lie on bins."""
    o = np.asarray(target_rad) / heading_step_rad
    r = np.rint(o)
    if np.any(np.abs(o - r) > 1e-6):
        raise ConfigError(
            f"coarse ray angles {np.rad2deg(target_rad).round(3).tolist()} deg are not multiples of the "
            f"bank's heading step {np.rad2deg(heading_step_rad):g} deg"
        )
    return r.astype(np.int64)


@dataclass(frozen=True)
class CoarseRays:
    """The V coarse rays of one observation.

    :param angles_rad: (V,) relative to the heading, left positive.
    :param depth: (V,) metres (interpolated). :param labels: (V,) int (majority vote).
    :param bin_offsets: (V,) heading-bin offset of each ray in the bank.
    :param weights: (V,) trust in each ray's depth, multiples of 1 / ``SPREAD_WEIGHT_ONE`` in
        [0, 1] (``spread_weights``), or None: every ray weighs 1 (bit for bit the unweighted
        energies).
    """

    angles_rad: np.ndarray
    depth: np.ndarray
    labels: np.ndarray
    bin_offsets: np.ndarray
    weights: np.ndarray | None = None

    @property
    def num_rays(self) -> int:
        return self.depth.shape[0]


class CoarseSampler:
    """``interpolate_depth`` and ``majority_vote`` with their index work precomputed for one ray
    geometry (observation angles, targets, window): a few array operations per observation.

    :param angles_rad: (R,) observation ray angles. :param target_rad: (V,) coarse ray angles.
    """

    def __init__(
        self, angles_rad: ArrayLike, target_rad: ArrayLike, window: int = 3, heading_step_rad: float = np.deg2rad(10.0)
    ) -> None:
        if window < 1 or window % 2 == 0:
            raise ConfigError(f"vote_window must be a positive odd number of rays, got {window}")
        a = np.asarray(angles_rad, dtype=np.float64)
        t = np.asarray(target_rad, dtype=np.float64)
        self.target = t
        self.offsets = heading_offsets(t, heading_step_rad)
        # depth: d(t) = d[i0] + w (d[i1] - d[i0]) with (i0, i1) the bracketing (or outermost) rays
        order = np.argsort(a)
        sa = a[order]
        pos = np.clip(np.searchsorted(sa, t) - 1, 0, a.shape[0] - 2)
        self._i0, self._i1 = order[pos], order[pos + 1]
        self._w = (t - sa[pos]) / (sa[pos + 1] - sa[pos])
        # vote: window of rays around the nearest one
        self._centre = np.argmin(np.abs(a[None, :] - t[:, None]), axis=1)
        half = window // 2
        idx = self._centre[:, None] + np.arange(-half, half + 1)[None, :]
        self._valid = (idx >= 0) & (idx < a.shape[0])
        self._win = np.clip(idx, 0, a.shape[0] - 1)
        self._classes = np.arange(NUM_SEMANTIC_CLASSES)

    def __call__(self, depth: ArrayLike, labels: ArrayLike) -> CoarseRays:
        d = np.asarray(depth, dtype=np.float64)
        lab = np.asarray(labels, dtype=np.int64)
        dv = np.maximum(d[self._i0] + self._w * (d[self._i1] - d[self._i0]), 0.0)
        win = lab[self._win]  # V, window
        votes = ((win[:, :, None] == self._classes) & self._valid[:, :, None]).sum(axis=1)  # V, C
        tied = votes == votes.max(axis=1, keepdims=True)
        c_lab = lab[self._centre]
        voted = np.where(tied[np.arange(c_lab.shape[0]), c_lab], c_lab, np.argmax(tied, axis=1))
        return CoarseRays(self.target, dv, voted.astype(np.int64), self.offsets)

    def spread(self, depth_b: ArrayLike) -> np.ndarray:
        """The spread of each coarse ray's depth, (V,): the larger of the two rays its depth is
        interpolated from (an error on either one moves the interpolated depth)."""
        b = np.asarray(depth_b, dtype=np.float64)
        return np.maximum(b[self._i0], b[self._i1])


def coarse_rays(
    obs: Observation,
    num_rays: int = 9,
    step_deg: float = 10.0,
    window: int = 3,
    heading_step_rad: float = np.deg2rad(10.0),
) -> CoarseRays:
    """Reduce an Observation's rays to the coarse rays (depth interpolated, semantics voted)."""
    target = coarse_angles(num_rays, step_deg)
    angles = obs.angles
    return CoarseRays(
        target,
        interpolate_depth(obs.depth, angles, target),
        majority_vote(obs.sem_labels, angles, target, window),
        heading_offsets(target, heading_step_rad),
    )


#: Per-ray depth weights are multiples of 1 / SPREAD_WEIGHT_ONE (the integer kernels multiply by
#: the numerator and shift by SPREAD_WEIGHT_SHIFT, rounding).
SPREAD_WEIGHT_SHIFT = 3
SPREAD_WEIGHT_ONE = 1 << SPREAD_WEIGHT_SHIFT


def spread_weights(depth_b: ArrayLike, b_ref: float, w_min: float = 0.0) -> np.ndarray:
    """Trust in each depth ray from its spread b (the Laplace scale of its log depth):
    ``w = clip(b_ref / b, w_min, 1)`` rounded to a multiple of 1 / ``SPREAD_WEIGHT_ONE``.

    A Laplace error of scale b in log depth is, to first order, one of scale b d in metres, so a
    ray's negative log-likelihood is |d - d_bank| / (b d). The global depth temperature already
    carries the typical scale of |d - d_bank| for the spread it was fitted at (``b_ref``); the
    weight rescales a ray by how much less sure than that it is. It never exceeds 1: a ray at or
    below ``b_ref`` counts as today's rays do, so a confident frame is as sharp as the calibrated
    volume and an unsure ray only flattens it (the temperatures stay calibrated; weights > 1
    would also need a coarser integer quantum). ``w_min`` 0 lets a hopeless ray drop out.

    :returns: (R,) float64 multiples of 1 / SPREAD_WEIGHT_ONE in [w_min rounded, 1].
    """
    b = np.asarray(depth_b, dtype=np.float64)
    w = np.clip(float(b_ref) / b, float(w_min), 1.0)
    return np.rint(w * SPREAD_WEIGHT_ONE) / SPREAD_WEIGHT_ONE


# ----------------------------------------------------------------------------- spans
def mask_spans(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Runs of True cells per row of a (H, W) mask and the runs of False cells.

    :returns: (spans (S, 3), gaps (G, 3)) int64 rows (row i, first col j0, end col j1 exclusive).
    """
    m = np.asarray(mask, dtype=bool)
    h, w = m.shape
    pad = np.zeros((h, w + 2), np.int8)
    pad[:, 1:-1] = m
    diff = np.diff(pad, axis=1)  # H, W+1: +1 at run starts, -1 at run ends
    si, sj = np.nonzero(diff == 1)
    _, ej = np.nonzero(diff == -1)
    spans = np.stack([si, sj, ej], axis=1).astype(np.int64)
    pad[:, 1:-1] = ~m
    diff = np.diff(pad, axis=1)
    gi, gj = np.nonzero(diff == 1)
    _, gej = np.nonzero(diff == -1)
    gaps = np.stack([gi, gj, gej], axis=1).astype(np.int64)
    return spans.reshape(-1, 3), gaps.reshape(-1, 3)


# ----------------------------------------------------------------------------- fast math
@intrinsic
def _f32_bits(typingctx: object, x: types.Type) -> _IntrinsicImpl | None:
    if x != types.float32:
        return None

    def codegen(context: object, builder: ir.IRBuilder, signature: Signature, args: Sequence[ir.Value]) -> ir.Value:
        return builder.bitcast(args[0], ir.IntType(32))

    return types.int32(types.float32), codegen


@intrinsic
def _bits_f32(typingctx: object, x: types.Type) -> _IntrinsicImpl | None:
    if x != types.int32:
        return None

    def codegen(context: object, builder: ir.IRBuilder, signature: Signature, args: Sequence[ir.Value]) -> ir.Value:
        return builder.bitcast(args[0], ir.FloatType())

    return types.float32(types.int32), codegen


@numba.njit(cache=True, fastmath=True, inline="always")
def exp_f32(x: np.float32) -> np.float32:
    """exp(x) for float32 x <= ~88, relative error < 4e-6, vectorisable (Cephes exp2f polynomial
    on a rounded power of two); x below -87 gives ~1e-38 instead of 0."""
    x = max(x, np.float32(-87.0))
    t = x * np.float32(1.4426950408889634)
    n = np.floor(t + np.float32(0.5))
    f = t - n
    p = np.float32(1.535336188319500e-4)
    p = p * f + np.float32(1.339887440266574e-3)
    p = p * f + np.float32(9.618437357674640e-3)
    p = p * f + np.float32(5.550332471162809e-2)
    p = p * f + np.float32(2.402264791363012e-1)
    p = p * f + np.float32(6.931472028550421e-1)
    p = p * f + np.float32(1.0)
    # numba calls an intrinsic without its typing context (mypy sees (typingctx, x)).
    return _bits_f32(np.int32(_f32_bits(p) + (np.int32(n) << np.int32(23))))  # type: ignore[call-arg]


# log(1 + u) on [0, 1]: Chebyshev fit of degree 8 (power form), |error| < 2e-7 in float32.
@numba.njit(cache=True, fastmath=True, inline="always")
def log1p_unit_f32(u: np.float32) -> np.float32:
    """log(1 + u) for float32 u in [0, 1], absolute error < 2e-7, vectorisable."""
    p = np.float32(-0.006074877643740236)
    p = p * u + np.float32(0.03441859352056854)
    p = p * u + np.float32(-0.09231376866991943)
    p = p * u + np.float32(0.16478349729867933)
    p = p * u + np.float32(-0.23919071732133323)
    p = p * u + np.float32(0.3313340057250358)
    p = p * u + np.float32(-0.49980116320372914)
    p = p * u + np.float32(0.9999914545717464)
    p = p * u + np.float32(9.083786844943376e-08)
    return p


# ----------------------------------------------------------------------------- kernels
def ray_bins(bin_offsets: ArrayLike, num_headings: int) -> np.ndarray:
    """(O, V) int64: the bank heading bin each coarse ray reads at each heading bin,
    (k + bin_offsets[v]) mod O."""
    offs = np.asarray(bin_offsets, np.int64)
    return np.ascontiguousarray((np.arange(num_headings, dtype=np.int64)[:, None] + offs[None, :]) % num_headings)


@numba.njit(cache=True, fastmath=True, inline="always")
def row_energies(
    acc: np.ndarray,
    bank_flat: np.ndarray,
    planes_flat: np.ndarray,
    labels: np.ndarray,
    d_q: np.ndarray,
    w_q: np.ndarray,
    bins: np.ndarray,
    sem_q: np.uint16,
    slice_size: int,
    plane_size: int,
    k: int,
    cell: int,
    n: int,
) -> None:
    """acc[:n] = the integer energies (quanta) of the n cells from flat cell index ``cell``
    (i * W + j0: cells (i, j0..j0 + n) of a grid row) at heading bin k:
    sum_v |d_q[v] - bank_q[bins[k, v], i, j]| + sem_q * planes[labels[v], bins[k, v], i, j],
    where ``bins[k, v]`` = (k + ray v's bin offset) mod O (``ray_bins``: a table, since an
    integer modulo per ray and row cost about as much as a 200-cell row's arithmetic).

    ``w_q`` (V,) uint16, unless empty: ray v's depth term is weighted, (w_q[v] |..| + 4) >> 3,
    w_q[v] in 0..8 (``SPREAD_WEIGHT_ONE``; eighths, rounded to the nearest quantum; w_q 8 gives
    the unweighted term exactly). The product fits a uint16 lane because the quantiser keeps
    the bank's depths below 8191 quanta when weighted (``VolumeBuilder.quantiser``); an empty
    ``w_q`` runs the unweighted loops.

    The inner loop of every volume pass (``_costs_pass``) and of the histogram filter's fused
    observation update. ``bank_flat`` and ``planes_flat`` are the bank's (O, H, W) depths and
    the (3, O, H, W) semantic planes, flattened once per pass by the caller (``slice_size`` =
    H * W, ``plane_size`` = O * H * W); a component without depth has an empty ``bank_flat``,
    one without semantics ``sem_q`` 0, and their loops are skipped. Rows are addressed by
    unsigned flat offsets, not as views: numba emits no negative-index wraparound for unsigned
    indices, so the loops stay vectorised, and a row costs no view (18 views per call cost more
    than a 200-cell row's arithmetic; 14 % of the histogram update on the benchmark). Rays are
    accumulated three at a time (one load/store of the accumulator per three rays). ``sem_q``
    must arrive as a uint16: converting an int inside made the fused depth + semantic loop 4x
    slower."""
    n_v = labels.shape[0]
    n3 = n_v - n_v % 3
    use_d = bank_flat.shape[0] > 0
    use_s = sem_q > 0
    use_w = w_q.shape[0] > 0
    sq = sem_q
    un = np.uint64(n)
    half = np.uint16(SPREAD_WEIGHT_ONE // 2)
    sh = np.uint16(SPREAD_WEIGHT_SHIFT)
    for j in range(un):
        acc[j] = 0
    for v in range(0, n3, 3):  # three rays at a time
        k0, k1, k2 = bins[k, v], bins[k, v + 1], bins[k, v + 2]
        d0, d1, d2 = d_q[v], d_q[v + 1], d_q[v + 2]
        b0 = np.uint64(k0 * slice_size + cell)
        b1 = np.uint64(k1 * slice_size + cell)
        b2 = np.uint64(k2 * slice_size + cell)
        c0 = np.uint64(labels[v] * plane_size + k0 * slice_size + cell)
        c1 = np.uint64(labels[v + 1] * plane_size + k1 * slice_size + cell)
        c2 = np.uint64(labels[v + 2] * plane_size + k2 * slice_size + cell)
        if use_d and use_w:  # weighted depth (and semantics, sq 0 when there are none)
            w0, w1, w2 = w_q[v], w_q[v + 1], w_q[v + 2]
            for j in range(un):
                x0, x1, x2 = bank_flat[b0 + j], bank_flat[b1 + j], bank_flat[b2 + j]
                acc[j] += np.uint16(
                    (np.uint16(w0 * np.uint16(max(d0, x0) - min(d0, x0)) + half) >> sh)
                    + (np.uint16(w1 * np.uint16(max(d1, x1) - min(d1, x1)) + half) >> sh)
                    + (np.uint16(w2 * np.uint16(max(d2, x2) - min(d2, x2)) + half) >> sh)
                    + sq * np.uint16(planes_flat[c0 + j] + planes_flat[c1 + j] + planes_flat[c2 + j])
                )
        elif use_d and use_s:  # one loop: one load/store of the accumulator
            for j in range(un):
                x0, x1, x2 = bank_flat[b0 + j], bank_flat[b1 + j], bank_flat[b2 + j]
                acc[j] += np.uint16(
                    (max(d0, x0) - min(d0, x0))
                    + (max(d1, x1) - min(d1, x1))
                    + (max(d2, x2) - min(d2, x2))
                    + sq * np.uint16(planes_flat[c0 + j] + planes_flat[c1 + j] + planes_flat[c2 + j])
                )
        elif use_d:
            for j in range(un):
                x0, x1, x2 = bank_flat[b0 + j], bank_flat[b1 + j], bank_flat[b2 + j]
                acc[j] += np.uint16(
                    (max(d0, x0) - min(d0, x0)) + (max(d1, x1) - min(d1, x1)) + (max(d2, x2) - min(d2, x2))
                )
        else:
            for j in range(un):
                acc[j] += sq * np.uint16(planes_flat[c0 + j] + planes_flat[c1 + j] + planes_flat[c2 + j])
    for v in range(n3, n_v):  # the rest, one at a time
        k0 = bins[k, v]
        c0 = np.uint64(labels[v] * plane_size + k0 * slice_size + cell)
        for j in range(un):
            acc[j] += sq * np.uint16(planes_flat[c0 + j])
        if use_d:
            dv = d_q[v]
            b0 = np.uint64(k0 * slice_size + cell)
            if use_w:
                wv = w_q[v]
                for j in range(un):
                    x = bank_flat[b0 + j]
                    acc[j] += np.uint16(np.uint16(wv * np.uint16(max(dv, x) - min(dv, x)) + half) >> sh)
            else:
                for j in range(un):
                    x = bank_flat[b0 + j]
                    acc[j] += np.uint16(max(dv, x) - min(dv, x))


#: ``_costs_pass`` modes: write E and return log Z; write -E (no normaliser); only log Z.
_ENERGY, _NEG_ENERGY, _NORM_ONLY = 0, 1, 2
#: The largest integer energy a uint16 lane holds.
_MAX_QUANTA = 65535
#: A normaliser pass skips the exp of a row whose smallest energy is this far above the
#: smallest so far: each skipped term is < e^-25 = 1.4e-11 of the sum's largest, so log Z is
#: off by < N x 1.4e-11 nats for N cells (2e-5 for 20 m x 20 m at 0.1 m x 36 headings). It
#: saves a quarter of the particle filter's normaliser pass.
_NEGLIGIBLE_NATS = 25.0


@numba.njit(cache=True, fastmath=True)
def _costs_pass(
    e: EnergyRows,
    out: np.ndarray,
    emin_xy: np.ndarray,
    mode: int,
) -> float:
    """One component's energies E = quantum * sum_v (|d_q[v] - bank_q| + sem_q * planes[label_v])
    of the span cells (``EnergyRows``: integer quanta in uint16 lanes, ``VolumeBuilder.quantiser``
    sizes the quantum so that no sum can overflow), written by ``mode``:

    * ``_ENERGY``: out = E, returns the log-normaliser log sum exp(-E) (online: rescaled when a
      smaller minimum appears, so every exponent is <= 0);
    * ``_NEG_ENERGY``: out = -E (the log-likelihood up to the observation's constant; no exp),
      returns NaN;
    * ``_NORM_ONLY``: nothing written to ``out`` (the energies stay in a row buffer), returns
      the log-normaliser.

    ``emin_xy`` (if not (1, 1)) gets the minimum energy over heading per cell. The energies
    come from ``row_energies``."""
    planes, spans, q = e.planes, e.spans, np.float32(e.quantum)
    n_o = e.bins.shape[0]  # the headings evaluated: every one, or a sub-sample (log_norms)
    # Row buffers allocated here, not passed in: LLVM then knows they alias no input, and
    # vectorises the loops without runtime overlap checks (a passed-in accumulator made the
    # fused depth + semantic loop 2.4x slower).
    w = planes.shape[3]
    hw = planes.shape[2] * w
    ohw = planes.shape[1] * hw
    bank_flat = e.bank_q.reshape(-1)  # row_energies addresses rows by flat offsets
    planes_flat = planes.reshape(-1)
    acc = np.empty(w, np.uint16)
    emin_q = np.empty(w, np.uint16)
    ebuf = np.empty(w, np.float32)
    track = emin_xy.shape[0] > 1
    ref = np.inf  # current minimum energy
    z = 0.0  # sum exp(-(E - ref))
    for s in range(spans.shape[0]):
        i, j0, j1 = spans[s, 0], spans[s, 1], spans[s, 2]
        n = j1 - j0
        if track:
            for j in range(n):
                emin_q[j] = 65535
        for k in range(n_o):
            row_energies(
                acc, bank_flat, planes_flat, e.labels, e.d_q, e.w_q, e.bins, e.sem_q, hw, ohw, k, i * w + j0, n
            )
            if track:
                for j in range(n):
                    emin_q[j] = min(emin_q[j], acc[j])
            if mode == _NEG_ENERGY:
                row = out[k, i, j0:j1]
                for j in range(n):
                    row[j] = -q * np.float32(acc[j])
                continue
            lo = acc[0]
            for j in range(1, n):
                lo = min(lo, acc[j])
            elo = float(q * np.float32(lo))
            if elo < ref:
                if np.isfinite(ref):
                    z *= np.exp(elo - ref)
                ref = elo
            if elo - ref > _NEGLIGIBLE_NATS:  # every term of the row < e^-25 of the largest: no exp
                if mode == _ENERGY:
                    row = out[k, i, j0:j1]
                    for j in range(n):
                        row[j] = q * np.float32(acc[j])
                continue
            r = np.float32(ref)
            a = np.float32(0.0)
            # _NORM_ONLY: the same code on a row buffer, so its normaliser is the volume's bit for bit
            row = out[k, i, j0:j1] if mode == _ENERGY else ebuf[:n]
            for j in range(n):
                en = q * np.float32(acc[j])
                row[j] = en
                a += exp_f32(r - en)
            z += a
        if track:
            erow = emin_xy[i, j0:j1]
            for j in range(n):
                erow[j] = q * np.float32(emin_q[j])
    if mode == _NEG_ENERGY:
        return np.nan
    return -ref + np.log(z) if z > 0 else np.inf


@numba.njit(cache=True, fastmath=True, inline="always")
def _fill_gaps(gaps: np.ndarray, out: np.ndarray, max_xy: np.ndarray) -> None:
    """-inf in the gap cells (outside the home, or outside the room mask) of a volume and its max."""
    ninf = np.float32(-np.inf)
    for g in range(gaps.shape[0]):
        i, j0, j1 = gaps[g, 0], gaps[g, 1], gaps[g, 2]
        for k in range(out.shape[0]):
            out[k, i, j0:j1] = ninf
        max_xy[i, j0:j1] = ninf


@numba.njit(cache=True, fastmath=True)
def _output_pass(
    spans: np.ndarray,
    gaps: np.ndarray,
    ncomp: int,
    shift_a: float,
    shift_b: float,
    out_a: np.ndarray,
    out_b: np.ndarray,
    max_xy: np.ndarray,
) -> None:
    """out_a <- log-volume: -E_a + shift_a (one component; max_xy already holds the minimum
    energy per cell and becomes shift_a - that), or logaddexp(-E_a + shift_a, -E_b + shift_b)
    (linear fusion) with its max over heading into max_xy; -inf in the gaps. (The heading argmax
    is left to top-K, for its few cells: a per-cell select on int lanes costs as much as the
    fusion itself.)"""
    n_o = out_a.shape[0]
    sa, sb = np.float32(shift_a), np.float32(shift_b)
    _fill_gaps(gaps, out_a, max_xy)
    for s in range(spans.shape[0]):
        i, j0, j1 = spans[s, 0], spans[s, 1], spans[s, 2]
        n = j1 - j0
        mrow = max_xy[i, j0:j1]
        if ncomp == 1:
            for k in range(n_o):
                ra = out_a[k, i, j0:j1]
                for j in range(n):
                    ra[j] = sa - ra[j]
            for j in range(n):
                mrow[j] = sa - mrow[j]
            continue
        for k in range(n_o):
            ra = out_a[k, i, j0:j1]
            rb = out_b[k, i, j0:j1]
            for j in range(n):
                x = sa - ra[j]
                y = sb - rb[j]
                hi = max(x, y)
                lo = min(x, y)
                ra[j] = hi + log1p_unit_f32(exp_f32(lo - hi))
        r0 = out_a[0, i, j0:j1]
        for j in range(n):
            mrow[j] = r0[j]
        for k in range(1, n_o):  # the row (O x n floats) is still in cache
            ra = out_a[k, i, j0:j1]
            for j in range(n):
                mrow[j] = max(mrow[j], ra[j])


@numba.njit(cache=True, fastmath=True)
def _gaps_pass(spans: np.ndarray, gaps: np.ndarray, out: np.ndarray, max_xy: np.ndarray) -> None:
    """The unnormalised volume's finish: -inf in the gaps; max_xy (the minimum energy per cell)
    becomes the maximum log-volume per cell, -inf in the gaps."""
    _fill_gaps(gaps, out, max_xy)
    for s in range(spans.shape[0]):
        i, j0, j1 = spans[s, 0], spans[s, 1], spans[s, 2]
        for j in range(j0, j1):
            max_xy[i, j] = -max_xy[i, j]


@dataclass
class VolumeResult:
    """A log-volume and what top-K needs.

    :param log_volume: (O, H, W) float32, normalised over the cells it covers, -inf elsewhere.
    :param max_xy: (H, W) float32 max over heading (-inf outside).
    :param log_norms: log-normalisers of the component energies (for ``score_poses``).
    :param masked_room: room type index whose mask was applied, or None.
    :param normalized: False for ``build(normalize=False)``'s volume (log Z not subtracted).
    """

    log_volume: np.ndarray
    max_xy: np.ndarray
    log_norms: tuple[float, float]
    masked_room: int | None = None
    normalized: bool = True


@dataclass(frozen=True)
class VolumeParams:
    """Scoring parameters of the volume (see ``LocalizerConf`` for their meaning and defaults)."""

    fusion: Fusion
    w_depth: float
    temp_depth: float
    temp_semantic: float
    temp_loglinear: float

    def components(self) -> tuple[np.ndarray, np.ndarray]:
        """(coef (2, 2), log-weights (2,)): energy E_c = coef[c] . (D, S) of each component."""
        f = Fusion(self.fusion)
        bd, bs = 1.0 / self.temp_depth, 1.0 / self.temp_semantic
        wd = self.w_depth
        if f is Fusion.DEPTH:
            return np.array([[bd, 0.0], [0.0, 0.0]]), np.zeros(2)
        if f is Fusion.SEMANTIC:
            return np.array([[0.0, bs], [0.0, 0.0]]), np.zeros(2)
        if f is Fusion.LOGLINEAR:
            t = self.temp_loglinear
            return np.array([[wd * bd / t, (1 - wd) * bs / t], [0.0, 0.0]]), np.zeros(2)
        with np.errstate(divide="ignore"):
            return np.array([[bd, 0.0], [0.0, bs]]), np.log([wd, 1.0 - wd])

    @property
    def num_components(self) -> int:
        return 2 if Fusion(self.fusion) is Fusion.LINEAR and 0 < self.w_depth < 1 else 1


@dataclass(frozen=True)
class Quantiser:
    """Integer energies of one volume component (``VolumeBuilder.quantiser``): E = quantum *
    sum_v (|d_v - r| + semantic * cost) with depths d_v, r in quanta (``per_metre`` quanta per
    metre, clipped to ``max_range``), ``depth`` the bank's (O, H, W) uint16 ((0, 1, 1) when the
    component has no depth term)."""

    quantum: float
    per_metre: float
    semantic: int
    max_range: float
    depth: np.ndarray

    def quantise(self, depth_m: ArrayLike) -> np.ndarray:
        """Observed depths (metres) in quanta, clipped to [0, max_range] (the bank sees no
        farther)."""
        d = np.clip(np.asarray(depth_m, np.float32), np.float32(0.0), np.float32(self.max_range))
        return np.rint(d * np.float32(self.per_metre)).astype(np.uint16)


class EnergyRows(NamedTuple):
    """What ``row_energies`` needs for one observation's one-component volume, without the
    volume (``VolumeBuilder.energy_rows``): the log-likelihood of a cell is -quantum * its
    integer energy (up to the observation's constant), -inf off ``spans``. ``row_start[i]`` is
    the first span of grid row i (spans are row-major), ``row_start[H]`` their number.
    ``w_q``: each ray's depth weight in eighths (uint16, ``row_energies``), empty when the rays
    are unweighted. A named tuple, so a numba kernel takes it as one argument."""

    bank_q: np.ndarray
    planes: np.ndarray
    labels: np.ndarray
    d_q: np.ndarray
    bins: np.ndarray
    sem_q: np.uint16
    quantum: float
    spans: np.ndarray
    row_start: np.ndarray
    w_q: np.ndarray


#: The bank's largest depth in quanta when the rays are weighted: weight (<= 8) x depth error
#: (+ 4 to round) must fit a uint16 lane.
_MAX_WEIGHTED_DEPTH_Q = (_MAX_QUANTA - SPREAD_WEIGHT_ONE // 2) // SPREAD_WEIGHT_ONE


def _weights_q(rays: CoarseRays) -> np.ndarray:
    """The rays' weights in eighths (uint16, ``row_energies``' ``w_q``); empty when unweighted."""
    if rays.weights is None:
        return np.empty(0, np.uint16)
    w = np.rint(np.asarray(rays.weights, np.float64) * SPREAD_WEIGHT_ONE)
    if w.shape != (rays.num_rays,) or np.any(~np.isfinite(w)) or w.min() < 0 or w.max() > SPREAD_WEIGHT_ONE:
        raise ConfigError(f"coarse ray weights must be {rays.num_rays} values in [0, 1], got {rays.weights}")
    return w.astype(np.uint16)


class VolumeBuilder:
    """Builds coarse log-volumes on one ray bank. Holds scratch buffers: not thread-safe (use one
    builder per thread)."""

    def __init__(self, bank: RayBank, room_masks: np.ndarray | None = None) -> None:
        self.bank = bank
        self.num_headings, self.shape = bank.num_headings, bank.grid.shape
        self._bank_d = np.ascontiguousarray(bank.depth, dtype=np.float32)
        self._bank_c = np.ascontiguousarray(bank.cls, dtype=np.int8)
        self._planes: dict[bytes, np.ndarray] = {}
        self._quantised: dict[tuple[float, float, int, int, bool], Quantiser] = {}
        self.inside = np.asarray(bank.inside, bool)
        self.spans, self.gaps = mask_spans(self.inside)
        self.room_masks = room_masks  # (T, H, W) bool or None
        self._room_spans: dict[int, tuple[np.ndarray, np.ndarray] | None] = {}
        self._scratch: np.ndarray | None = None
        self._unused = np.empty((1, 1, 1), np.float32)  # the output of a pass that writes none
        self._starts: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # _row_starts: id -> (spans, starts)
        self._sub: dict[int, tuple[VolumeBuilder, float] | None] = {}  # log_norms(stride=)

    def semantic_planes(self, cost_table: np.ndarray) -> np.ndarray:
        """(3, O, H, W) uint8: the bank's classes mapped through each row of ``cost_table``
        (built once per table). Costs must be integers 0..255 // V (mismatch: 0/1, L1: 0..2)."""
        table = np.asarray(cost_table, dtype=np.float64)
        key = table.tobytes()
        if key not in self._planes:
            if np.any(table != np.rint(table)) or table.min() < 0 or table.max() > 28:
                raise ConfigError(f"semantic cost table must hold integers 0..28, got {table.tolist()}")
            lut = table.astype(np.uint8)  # 3, 4
            self._planes[key] = np.ascontiguousarray(lut[:, self._bank_c.astype(np.int64)])
        return self._planes[key]

    def room_spans(self, room: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Spans of inside cells of room type ``room``, or None where that mask is empty."""
        if room not in self._room_spans:
            if self.room_masks is None:
                self._room_spans[room] = None
            else:
                m = self.room_masks[room] & self.inside
                self._room_spans[room] = mask_spans(m) if m.any() else None
        return self._room_spans[room]

    def costs(self, rays: CoarseRays, cost_table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Summed costs D (metres, depth quantised as the volume's, see ``quantiser``) and S of
        every inside cell, (O, H, W) float32 each (cells outside the home hold arbitrary
        values): for calibration and tests."""
        d = np.empty((self.num_headings, *self.shape), np.float32)
        s = np.empty_like(d)
        for c, out in ((np.array([1.0, 0.0]), d), (np.array([0.0, 1.0]), s)):
            self._run_costs(rays, cost_table, self.spans, c, out, _ENERGY)
        return d, s

    def quantiser(self, coef: np.ndarray, num_rays: int, cost_max: int, weighted: bool = False) -> Quantiser:
        """The integer form of energy ``coef . (D, S)`` for ``num_rays`` rays (built once per
        component): the largest possible energy, num_rays * (coef_d * max_range + coef_s *
        cost_max), fits 65535 quanta, with the semantic cost an exact number of quanta where
        the semantic weight is at least one quantum (below, the semantics weigh less than the
        depth's rounding and are dropped). The bank's depths (clipped to its range) are
        rounded to quanta once.

        ``weighted`` (per-ray depth weights <= 1, which never raise the largest energy): also
        max_range within ``_MAX_WEIGHTED_DEPTH_Q`` quanta (8 x a depth error fits a uint16). With
        9 or more rays the energy bound already ensures it, and the quantiser is the unweighted
        one (the same object: no second quantised bank)."""
        cd, cs = float(coef[0]), float(coef[1])
        r = float(self.bank.max_range)
        q0 = num_rays * (cd * r + cs * cost_max) / (_MAX_QUANTA - num_rays)  # margin: rounding
        capped = bool(weighted) and cd > 0 and cd * r / q0 > _MAX_WEIGHTED_DEPTH_Q - 1
        key = (cd, cs, int(num_rays), int(cost_max), capped)
        if key not in self._quantised:
            q = q0
            if capped:
                q = cd * r / (_MAX_WEIGHTED_DEPTH_Q - 1)
            if cd == 0.0:
                q, sem = cs, 1
            else:
                sem = int(cs // q) if cs > 0 else 0
                if sem >= 1:
                    q = cs / sem
            per_m = cd / q
            depth = np.empty((0, 1, 1), np.uint16)
            if cd > 0:
                depth = np.rint(np.minimum(self._bank_d, np.float32(r)) * np.float32(per_m)).astype(np.uint16)
            self._quantised[key] = Quantiser(q, per_m, sem, r, depth)
        return self._quantised[key]

    def rounded_inputs(
        self, rays: CoarseRays, params: VolumeParams, cost_table: np.ndarray
    ) -> tuple[RayBank, CoarseRays]:
        """The bank and rays with their depths rounded as the volume's integer energies round them
        (the quantiser of the one component with a depth term), in metres: a float reference on
        these (``log_volume_reference``) computes the volume exactly, for tests and benchmarks
        (with weighted rays, up to the kernel's rounding of each weighted depth term to a
        quantum: at most half a quantum per ray)."""
        from dataclasses import replace

        coef, _, ncomp = self._components(params)
        depth = [c for c in coef[:ncomp] if c[0] > 0]
        if not depth:
            return self.bank, rays
        qz = self.quantiser(depth[0], rays.num_rays, int(np.max(cost_table)), rays.weights is not None)
        bank = replace(self.bank, depth=qz.depth / qz.per_metre)
        return bank, replace(rays, depth=qz.quantise(rays.depth) / qz.per_metre)

    def _energy_inputs(
        self, rays: CoarseRays, cost_table: np.ndarray, coef: np.ndarray, spans: np.ndarray
    ) -> EnergyRows:
        """One component's ``EnergyRows`` for ``rays`` over ``spans`` (the quantised bank and
        rays, the semantic planes, each ray's heading bin per heading, where each row starts)."""
        cmax = int(np.max(cost_table))
        if rays.num_rays * cmax > 255:
            raise ConfigError(f"{rays.num_rays} coarse rays overflow the uint8 semantic cost")
        qz = self.quantiser(coef, rays.num_rays, cmax, rays.weights is not None)
        return EnergyRows(
            qz.depth,
            self.semantic_planes(cost_table),
            np.asarray(rays.labels, np.int64),
            qz.quantise(rays.depth),
            ray_bins(rays.bin_offsets, self.num_headings),
            np.uint16(qz.semantic),
            qz.quantum,
            spans,
            self._row_starts(spans),
            _weights_q(rays),
        )

    def _row_starts(self, spans: np.ndarray) -> np.ndarray:
        """(H + 1,) int64: the first span of each grid row (spans are row-major), kept per spans
        array (the home's, and each room mask's)."""
        key = id(spans)
        if key not in self._starts or self._starts[key][0] is not spans:
            self._starts[key] = (spans, np.searchsorted(spans[:, 0], np.arange(self.shape[0] + 1)).astype(np.int64))
        return self._starts[key][1]

    def _run_costs(
        self,
        rays: CoarseRays,
        cost_table: np.ndarray,
        spans: np.ndarray,
        coef: np.ndarray,
        out: np.ndarray,
        mode: int,
        emin_xy: np.ndarray | None = None,
        headings: np.ndarray | None = None,
    ) -> float:
        """One component's energy pass (``_costs_pass``); its log-normaliser, or NaN.
        ``headings``: only these heading bins (a ``_NORM_ONLY`` estimate; the kernel evaluates
        the headings of its bins table), default every one."""
        e = self._energy_inputs(rays, cost_table, coef, spans)
        if headings is not None and headings.size < self.num_headings:
            e = e._replace(bins=np.ascontiguousarray(e.bins[headings]))
        return float(_costs_pass(e, out, np.empty((1, 1), np.float32) if emin_xy is None else emin_xy, mode))

    def _components(self, params: VolumeParams) -> tuple[np.ndarray, np.ndarray, int]:
        coef, logw = params.components()
        ncomp = params.num_components
        if ncomp == 1 and Fusion(params.fusion) is Fusion.LINEAR:  # w_d in {0, 1}: one component
            coef = coef[[0 if params.w_depth >= 1 else 1]]
            coef = np.vstack([coef, np.zeros((1, 2))])
            logw = np.zeros(2)
        return coef, logw, ncomp

    def _sub_lattice(self, stride: int) -> tuple[VolumeBuilder, float] | None:
        """A builder on every ``stride``-th cell in x and y, and log (inside cells / its inside
        cells); None when the sub-lattice has no inside cell (a tiny plan: use all cells)."""
        if stride not in self._sub:
            from dataclasses import replace

            bank = self.bank
            inside = np.ascontiguousarray(self.inside[::stride, ::stride])
            if not inside.any():
                self._sub[stride] = None
            else:
                g = bank.grid
                shift = 0.5 * g.resolution * (1 - stride)  # cell (k, l) is the bank's (k n, l n)
                sub = replace(
                    bank,
                    grid=Grid((g.origin_xy[0] + shift, g.origin_xy[1] + shift), g.resolution * stride, inside.shape),
                    depth=np.ascontiguousarray(self._bank_d[:, ::stride, ::stride]),
                    cls=np.ascontiguousarray(self._bank_c[:, ::stride, ::stride]),
                    inside=inside,
                )
                self._sub[stride] = (VolumeBuilder(sub), float(np.log(self.inside.sum() / inside.sum())))
        return self._sub[stride]

    def log_norms(
        self, rays: CoarseRays, params: VolumeParams, cost_table: np.ndarray, stride: int = 1
    ) -> tuple[float, float]:
        """The log-normalisers ``build(rays, params, cost_table).log_norms`` (no room mask), bit
        for bit (the same costs pass on the same cells), without the volume: no output pass and
        no volume written (the energies stay in the kernel's row buffer).

        ``stride`` n > 1: an estimate from every n-th cell in x and y and every n-th heading (a
        sub-lattice of the bank built once per stride, ~1 / n^3 of the cells and of the cost):
        log sum over the sub-lattice + log (inside cells x headings / those of the
        sub-lattice). For the particle filter's recovery statistics, which read the likelihood
        level only through a smoothed average against a threshold of 1 nat: on 40 noisy frames
        of a walk through the benchmark plan (``scripts/bench_track.py``) and through two
        generated homes, stride 2 is off by a median 0.05-0.07 nats, p90 0.25-0.53, max 1.4
        (every 2nd cell in x and y alone: median 0.02-0.03, p90 0.18, max 0.83, at 1.7x the
        cost)."""
        if stride > 1:
            sub = self._sub_lattice(stride)
            if sub is not None:
                builder, log_ratio = sub
                headings = np.arange(0, self.num_headings, stride)
                log_ratio += float(np.log(self.num_headings / headings.size))
                sub_lz = builder._norm_pass(rays, params, cost_table, headings)
                return sub_lz[0] + log_ratio, sub_lz[1] + log_ratio
        return self._norm_pass(rays, params, cost_table, np.arange(self.num_headings))

    def _norm_pass(
        self, rays: CoarseRays, params: VolumeParams, cost_table: np.ndarray, headings: np.ndarray
    ) -> tuple[float, float]:
        """log sum exp(-E) of each component over the inside cells at heading bins ``headings``
        (``_NORM_ONLY``: the energies stay in the kernel's row buffer)."""
        coef, _, ncomp = self._components(params)
        lz = [np.inf, np.inf]
        for c in range(ncomp):
            lz[c] = self._run_costs(rays, cost_table, self.spans, coef[c], self._unused, _NORM_ONLY, headings=headings)
        return lz[0], lz[1]

    def energy_rows(
        self, rays: CoarseRays, params: VolumeParams, cost_table: np.ndarray, room: int | None = None
    ) -> EnergyRows | None:
        """The volume of ``build(rays, params, cost_table, room, normalize=False)`` as its
        integer energies' inputs (``EnergyRows``), for a consumer that fuses the volume into
        its own pass (the histogram filter's update); None where the volume has two components
        (a linear mixture, whose normalisers do not cancel)."""
        coef, _, ncomp = self._components(params)
        if ncomp != 1:
            return None
        spans = self.spans
        if room is not None:
            rs = self.room_spans(int(room))
            if rs is not None:
                spans = rs[0]
        return self._energy_inputs(rays, cost_table, coef[0], spans)

    def build(
        self,
        rays: CoarseRays,
        params: VolumeParams,
        cost_table: np.ndarray,
        room: int | None = None,
        out: np.ndarray | None = None,
        normalize: bool = True,
    ) -> VolumeResult:
        """The normalised log-volume of ``rays``; restricted to room type ``room``'s cells when
        given and that mask is not empty.

        :param cost_table: (3, 4) semantic cost (``semantic_cost_table``).
        :param out: optional (O, H, W) float32 array to write into (avoids an allocation).
        :param normalize: False: where the volume has one component (log-linear fusion, or one
            cue), the log-volume up to the observation's constant log Z, which a Bayes filter's
            normalisation cancels: -E, with no normaliser (no exp per cell) and no output pass
            (``log_norms`` is then NaN). A linear mixture's two normalisers do not cancel: it
            is normalised whatever ``normalize`` says.
        """
        spans, gaps = self.spans, self.gaps
        masked = None
        if room is not None:
            rs = self.room_spans(int(room))
            if rs is not None:
                spans, gaps, masked = rs[0], rs[1], int(room)
        coef, logw, ncomp = self._components(params)
        if out is None:
            out = np.empty((self.num_headings, *self.shape), np.float32)
        scratch = out
        if ncomp == 2:
            if self._scratch is None:
                self._scratch = np.empty_like(out)
            scratch = self._scratch
        max_xy = np.empty(self.shape, np.float32)
        emin = max_xy if ncomp == 1 else None
        if not normalize and ncomp == 1:
            self._run_costs(rays, cost_table, spans, coef[0], out, _NEG_ENERGY, emin)
            _gaps_pass(spans, gaps, out, max_xy)
            return VolumeResult(out, max_xy, (np.nan, np.nan), masked, normalized=False)
        lz = [self._run_costs(rays, cost_table, spans, coef[0], out, _ENERGY, emin), np.inf]
        if ncomp == 2:
            lz[1] = self._run_costs(rays, cost_table, spans, coef[1], scratch, _ENERGY)
        _output_pass(
            spans,
            gaps,
            ncomp,
            float(logw[0] - lz[0]),
            float(logw[1] - lz[1]) if ncomp == 2 else 0.0,
            out,
            scratch,
            max_xy,
        )
        return VolumeResult(out, max_xy, (float(lz[0]), float(lz[1])), masked)


# ----------------------------------------------------------------------------- references
def cost_volumes_reference(bank: RayBank, rays: CoarseRays, cost_table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Brute-force numpy D and S (O, H, W) float64 over all cells (tests and benchmark baseline);
    D = sum_v w_v |d_v - d_bank| with the rays' weights (1 when they have none)."""
    n_o = bank.num_headings
    d = np.zeros(bank.depth.shape, np.float64)
    s = np.zeros(bank.depth.shape, np.float64)
    for v in range(rays.num_rays):
        idx = (np.arange(n_o) + int(rays.bin_offsets[v])) % n_o
        w = 1.0 if rays.weights is None else float(rays.weights[v])
        d += w * np.abs(float(rays.depth[v]) - bank.depth[idx].astype(np.float64))
        s += cost_table[int(rays.labels[v])][bank.cls[idx].astype(np.int64)]
    return d, s


def log_volume_reference(
    bank: RayBank, rays: CoarseRays, params: VolumeParams, cost_table: np.ndarray, mask: np.ndarray | None = None
) -> np.ndarray:
    """Brute-force float64 log-volume (O, H, W): the definition the kernels are tested against."""
    d, s = cost_volumes_reference(bank, rays, cost_table)
    m = np.broadcast_to(np.asarray(bank.inside if mask is None else mask, bool), d.shape)

    def log_softmax(e: np.ndarray) -> np.ndarray:
        x = np.where(m, -e, -np.inf)
        mx = x[m].max()
        return x - (mx + np.log(np.exp(x[m] - mx).sum()))

    f = Fusion(params.fusion)
    lp_d, lp_s = log_softmax(d / params.temp_depth), log_softmax(s / params.temp_semantic)
    if f is Fusion.DEPTH:
        return lp_d
    if f is Fusion.SEMANTIC:
        return lp_s
    if f is Fusion.LOGLINEAR:
        w = params.w_depth
        return log_softmax((w * d / params.temp_depth + (1 - w) * s / params.temp_semantic) / params.temp_loglinear)
    with np.errstate(divide="ignore"):
        out = np.logaddexp(np.log(params.w_depth) + lp_d, np.log(1 - params.w_depth) + lp_s)
    return np.where(m, out, -np.inf)
