"""Dense histogram (grid) Bayes filter over (heading, row, col) = (O, H, W).

Motion update (``predict``): every heading slice k is shifted rigidly by the odometry rotated
into that heading's world frame, ``R(theta_k) (dx, dy)``, with sub-cell (bilinear) interpolation
and any integer part applied exactly, so there is no cap on the motion per step (F3Loc's 7x7
kernel caps it at +-0.3 m); the mass is then moved across heading bins by ``dyaw`` with linear
interpolation between the two nearest bins. Gaussian diffusion that grows with the motion
(``motion.diffusion_sigmas``) is folded into the same separable kernels (``shift_blur_taps``:
for the usual small blur the unique 3-tap kernel with the shift as its mean and the wanted
variance, otherwise bilinear * discrete Gaussian). 3-tap kernels run in one numba pass over all
slices (``_shift_filter_3tap``: column taps over three source rows, then row taps over the
interior in one loop, edges one cell at a time; 3-4x faster than one ``cv2.sepFilter2D`` per
slice, whose per-call cost dominates on 200 x 200 slices); wider blurs use ``cv2.sepFilter2D``
per slice, the integer part of the shift as a view offset plus the filter's anchor, so a 20 m
jump costs what a 2 cm one does. The variance bilinear interpolation adds by itself
(f (1 - f) cells^2) counts towards the requested diffusion, so the belief spreads by the
configured amount, not more. The heading mix, and the mixing of a small uniform mass over the
free space for recovery (larger when the filter detects it is lost, see below), are deferred
and fused into the next ``update`` (one pass over the volume instead of two).

Observation update (``update``): ``log posterior = log prior + temperature * log_likelihood -
log Z``, evaluated as ``prior * exp(temperature * (LL - max LL)) / Z``: subtracting the volume's
max makes the exponent <= 0 (no overflow), and the uniform mixing floor of the prior (>= eps /
cells) keeps Z > 0, so the product never underflows to an all-zero belief; cells whose posterior
would fall below float32's range (< 1e-38 of the peak) carry no mass worth keeping (the next
mixing floor is ~1e-9). The belief stays in probability space between updates; the exp is a
vectorised polynomial (``exp_f32``) inside the pass that mixes the headings and multiplies, so
the likelihood never goes through memory (a float NaN counter, not an int one, keeps that loop
vectorised); that pass writes the posterior over the shifted slices it reads (in place, a grid
row of every slice copied to a scratch first). ``update_energies`` goes one step further for
a tracker that alone uses the volume: the same pass computes the volume from the
observation's integer energies (``EnergyRows``), so the volume is never written; its exponent
is referred to the last frame's minimum energy and the pass runs again with this frame's
(from the prior rebuilt by the motion update's shift) where that is far off.
``log_belief`` gives the log belief on demand. A NaN in the likelihood counts as an impossible
cell; if nothing survives (all-zero posterior), the filter restarts from the likelihood alone
and counts a reset.

Lost detection: the update returns the log evidence ratio ``log [sum(prior * L) / sum(U * L)]``
(how much better the predicted belief explains the observation than a uniform belief would).
An exponential average of it below ``lost_log_evidence`` raises the next mixing mass to
``mix_uniform_lost`` (AMCL's w_slow/w_fast idea, on a scale-free statistic).

The estimate is the posterior's mode refined by the mass-weighted mean (circular for the
heading) in a window around it, with the window's covariance inflated by the inverse of the mass
it holds; the top modes come from non-maximum suppression (``cv2.dilate``) on the position
marginal.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, TypedDict

import cv2
import numba
import numpy as np
from numpy.typing import ArrayLike

from ..errors import TrackingError
from ..geometry import Grid, heading_bins, wrap_angle
from ..localize.volume import EnergyRows, exp_f32, row_energies
from .motion import DiffusionConf, diffusion_sigmas

if TYPE_CHECKING:
    from ..types import Odometry

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class HistogramConf:
    """Settings of ``HistogramFilter``.

    :param temperature: multiplies the observation log-likelihood. The coarse volume is
        evaluated at cell centres and heading-bin centres, so its errors repeat from frame to
        frame (a true heading 5 deg off a bin is penalised every frame) and multiplying it in at
        full strength makes the belief lock onto look-alike places: in a 20 m x 20 m home of
        16 similar rooms success@1 m at T = 100 went from 0.5 (temperature 1) to 1.0 (0.2-0.3),
        with no loss on generated homes (validation seeds 7 and 50, not the reported seed 1).
    :param mix_uniform: mass mixed in uniformly over the free space at every predict.
    :param mix_uniform_lost: the same when the filter believes it is lost.
    :param lost_log_evidence: threshold on the averaged log evidence ratio below which the filter
        is considered lost.
    :param evidence_smoothing: weight of the newest frame in that average (0..1].
    :param diffusion: growth of the motion blur with the motion.
    :param window_m: half-size of the window around the mode for the mean and covariance, metres.
    :param window_headings: half-size of that window in heading bins.
    :param cov_min_mass: the covariance is divided by max(window mass, this).
    :param num_modes: how many modes ``estimate`` reports.
    :param mode_separation_m: minimum distance between reported modes, metres.
    """

    temperature: float = 0.25
    mix_uniform: float = 0.01
    mix_uniform_lost: float = 0.2
    lost_log_evidence: float = -1.0
    evidence_smoothing: float = 0.5
    diffusion: DiffusionConf = field(default_factory=DiffusionConf)
    window_m: float = 0.4
    window_headings: int = 2
    cov_min_mass: float = 0.05
    num_modes: int = 5
    mode_separation_m: float = 1.0


class FilterEstimate(TypedDict):
    """A filter's estimate (``HistogramFilter.estimate``, ``ParticleFilter.estimate``).

    ``pose`` (3,) x, y metres, yaw radians; ``cov`` (3, 3); ``mass`` the probability mass around
    the estimate; ``modes`` (K, 4) = x, y, yaw, mass (first = the estimate).
    """

    pose: np.ndarray
    cov: np.ndarray
    mass: float
    modes: np.ndarray


class HistogramEstimate(FilterEstimate):
    """``FilterEstimate`` and ``belief_xy`` (H, W), max over heading, normalised, or None."""

    belief_xy: np.ndarray | None


# ----------------------------------------------------------------------------- kernels
#: A motion update's separable shift-and-blur kernels: ((col o0 (O,), col taps (O, L)), (row o0, row taps)).
_ShiftKernels = tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def gaussian_taps(var: float) -> np.ndarray:
    """Discrete zero-mean kernel (odd length, sums to 1) with variance ``var`` (cells^2).

    Small variances (< 0.5) use the exact 3-tap kernel [v/2, 1-v, v/2]; larger ones a sampled
    Gaussian of radius ceil(4 sigma), whose variance is within 1 % of ``var`` for sigma >= 0.7."""
    if var <= 1e-12:
        return np.ones(1)
    if var < 0.5:
        return np.array([var / 2, 1.0 - var, var / 2])
    s = math.sqrt(var)
    r = int(math.ceil(4.0 * s))
    x = np.arange(-r, r + 1, dtype=np.float64)
    g = np.exp(-0.5 * (x / s) ** 2)
    return g / g.sum()


def shift_blur_taps(shift: float, sigma: float) -> tuple[int, np.ndarray]:
    """Taps that shift a 1-D signal by ``shift`` cells (output[j] = input[j - shift]) with mean
    exactly ``shift`` and total variance ``max(sigma^2, bilinear's f(1 - f))`` cells^2.

    Small blurs (sigma^2 + mu^2 <= 1, mu = shift - round(shift)) use the unique 3-tap kernel with
    that mean and variance (the bilinear kernel is its least-variance member); larger ones the
    bilinear kernel convolved with a discrete Gaussian of the remaining variance.

    :returns: (first source offset o0, weights w): output[j] = sum_q w[q] input[j - (o0 + q)].
    """
    n = math.floor(shift + 0.5)
    mu = shift - n
    v = sigma * sigma
    vb = abs(mu) * (1.0 - abs(mu))  # variance of bilinear interpolation
    if v <= vb + 1e-12:
        return n - 1, np.array([max(-mu, 0.0), 1.0 - abs(mu), max(mu, 0.0)])
    if v + mu * mu <= 1.0:
        s2 = v + mu * mu
        return n - 1, np.array([(s2 - mu) / 2, 1.0 - s2, (s2 + mu) / 2])
    a = math.floor(shift)
    f = shift - a
    g = gaussian_taps(max(v - f * (1.0 - f), 0.0))
    r = (len(g) - 1) // 2
    w = np.zeros(len(g) + 1)
    w[:-1] += (1.0 - f) * g  # source offset a + m, m = -r..r
    w[1:] += f * g  # source offset a + 1 + m
    return a - r, w


def shift_blur_taps_many(shifts: ArrayLike, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """``shift_blur_taps`` for many shifts with one sigma, vectorised when all are 3-tap.

    :returns: o0 (N,) int64 and w (N, L) float32 (rows zero-padded to a common length)."""
    sh = np.asarray(shifts, dtype=np.float64)
    n = np.floor(sh + 0.5)
    mu = sh - n
    v = sigma * sigma
    if v + 0.25 <= 1.0:  # every |mu| <= 0.5 fits the 3-tap kernel
        am = np.abs(mu)
        bil = v <= am * (1 - am) + 1e-12
        s2 = np.where(bil, am, v + mu * mu)
        w = np.stack([(s2 - mu) / 2, 1.0 - s2, (s2 + mu) / 2], axis=1)
        return (n - 1).astype(np.int64), w.astype(np.float32)
    taps = [shift_blur_taps(float(x), sigma) for x in sh]
    L = max(len(t[1]) for t in taps)
    w = np.zeros((len(taps), L), np.float32)
    for k, (_, t) in enumerate(taps):
        w[k, : len(t)] = t
    return np.array([t[0] for t in taps], np.int64), w


def _shift_filter_slice(src: np.ndarray, dst: np.ndarray, o0c: int, wc: np.ndarray, o0r: int, wr: np.ndarray) -> None:
    """dst = 0 except dst[i, j] = sum_{p,q} wr[p] wc[q] src[i - (o0r + p), j - (o0c + q)]: a 2-D
    separable shift-and-blur with any integer offset, by one ``cv2.sepFilter2D`` on views.

    cv2 correlates (dst(x) = sum k[q] src(x + q - anchor)) and treats a view as isolated (zeros
    beyond it), so the anchor is chosen per axis such that every tap the filter reads beyond the
    source view lies beyond the source array too; the remaining integer shift is a view offset."""
    H, W = src.shape
    c0, c1, dc, ac = _axis_plan(o0c, len(wc), W)
    r0, r1, dr, ar = _axis_plan(o0r, len(wr), H)
    if c1 <= c0 or r1 <= r0:
        dst[:] = 0.0
        return
    # Zero the stripes the filter does not write.
    if r0 + dr > 0:
        dst[: r0 + dr] = 0.0
    if r1 + dr < H:
        dst[r1 + dr :] = 0.0
    if c0 + dc > 0:
        dst[:, : c0 + dc] = 0.0
    if c1 + dc < W:
        dst[:, c1 + dc :] = 0.0
    cv2.sepFilter2D(
        src[r0:r1, c0:c1],
        -1,
        wc[::-1],
        wr[::-1],
        dst=dst[r0 + dr : r1 + dr, c0 + dc : c1 + dc],
        anchor=(ac, ar),
        borderType=cv2.BORDER_CONSTANT | cv2.BORDER_ISOLATED,
    )


@numba.njit(cache=True, fastmath={"contract", "arcp", "nsz", "reassoc"})
def _shift_filter_3tap(
    P: np.ndarray, T: np.ndarray, co: np.ndarray, cw: np.ndarray, ro: np.ndarray, rw: np.ndarray
) -> None:
    """``_shift_filter_slice`` of every heading slice k of P into T, for 3-tap kernels (the
    usual small blur): T[k, i, j] = sum_{p,q} rw[k, p] cw[k, q] P[k, i - (ro[k] + p), j - (co[k] + q)],
    zero beyond the grid. Per output row, the column taps combine three source rows (a zero
    row beyond the grid), then the row taps run over the interior in one loop and over the few
    edge cells one at a time. 3-4x faster than one ``cv2.sepFilter2D`` per slice, whose
    per-call cost dominates on 200 x 200 slices."""
    O, H, W = P.shape
    tmp = np.empty(W, np.float32)
    zrow = np.zeros(W, np.float32)
    for k in range(O):
        src = P[k]
        dst = T[k]
        oc, orr = co[k], ro[k]
        v0, v1, v2 = rw[k, 0], rw[k, 1], rw[k, 2]
        h0, h1, h2 = cw[k, 0], cw[k, 1], cw[k, 2]
        jlo, jhi = max(0, oc + 2), min(W, W + oc)  # cells whose three taps all lie on the grid
        if jlo >= jhi:  # no such cell: the whole row is edge
            jlo = jhi = W
        for i in range(H):
            d = dst[i]
            r0 = i - orr
            if r0 < 0 or r0 - 2 >= H:  # every source row beyond the grid
                for j in range(W):
                    d[j] = 0.0
                continue
            a = src[r0] if r0 < H else zrow
            b = src[r0 - 1] if 0 <= r0 - 1 < H else zrow
            c = src[r0 - 2] if r0 - 2 >= 0 else zrow
            for j in range(W):
                tmp[j] = v0 * a[j] + v1 * b[j] + v2 * c[j]
            if jlo < jhi:
                a0, m = jlo - oc, jhi - jlo  # tap 0's first tmp index; interior cells
                t0, t1, t2 = tmp[a0 : a0 + m], tmp[a0 - 1 : a0 - 1 + m], tmp[a0 - 2 : a0 - 2 + m]
                dv = d[jlo:jhi]
                for j in range(m):
                    dv[j] = h0 * t0[j] + h1 * t1[j] + h2 * t2[j]
            for e in range(jlo + W - jhi):  # the edges (all of the row where it has no interior)
                j = e if e < jlo else jhi + e - jlo
                acc = np.float32(0.0)
                for q in range(3):
                    x = j - oc - q
                    if 0 <= x < W:
                        acc += cw[k, q] * tmp[x]
                d[j] = acc


def _axis_plan(o0: int, L: int, n: int) -> tuple[int, int, int, int]:
    """For taps w[q] at source offsets o0 + q (q < L) along an axis of length n: the source view
    [s0, s1), the view offset D (output index = source-view index + D) and the cv2 anchor."""
    if o0 >= 0:  # shift towards higher indices: read backwards only, offset D = o0
        a, D = L - 1, o0
    elif o0 + L - 1 <= 0:  # towards lower indices: read forwards only
        a, D = 0, o0 + L - 1
    else:  # straddles zero: no view offset, the anchor does the shift
        a, D = o0 + L - 1, 0
    s0, s1 = max(0, -D), min(n, n - D)
    return s0, s1, D, a


@numba.njit(cache=True, fastmath={"contract", "arcp", "nsz", "reassoc"})
def _mix_headings(
    T: np.ndarray, out: np.ndarray, floor: np.ndarray, head_o0: int, head_w: np.ndarray, scale: float | np.float32
) -> float:
    """out[k'] = floor + scale * sum_h head_w[h] * T[k' - head_o0 - h (mod O)]; returns sum(out)."""
    O, H, W = T.shape
    Lh = head_w.shape[0]
    total = 0.0
    for kk in range(O):
        for i in range(H):
            o = out[kk, i]
            f = floor[i]
            for j in range(W):
                o[j] = f[j]
            for h in range(Lh):
                w = head_w[h] * scale
                if w == 0.0:
                    continue
                src = T[(kk - head_o0 - h) % O, i]
                for j in range(W):
                    o[j] += w * src[j]
            acc = np.float32(0.0)
            for j in range(W):
                acc += o[j]
            total += float(acc)
    return total


@numba.njit(cache=True, inline="always")
def _row_scratch(buf: np.ndarray, rows: np.ndarray, i: int) -> None:
    """rows[k] = buf[k, i] for every heading k: grid row i of every slice, before the in-place
    update overwrites it."""
    for k in range(buf.shape[0]):
        src = buf[k, i]
        dst = rows[k]
        for j in range(buf.shape[2]):
            dst[j] = src[j]


@numba.njit(cache=True, fastmath={"contract", "arcp", "nsz", "reassoc"})
def _mix_multiply_sum(
    buf: np.ndarray,
    ll: np.ndarray,
    floor: np.ndarray,
    supp: np.ndarray,
    head_o0: int,
    head_w: np.ndarray,
    scale: float | np.float32,
    tau: float | np.float32,
    m: float | np.float32,
) -> tuple[float, float, float, int]:
    """Fused pending heading mix, likelihood and observation update, in place on ``buf`` (the
    shifted slices T in, the posterior out): prior = floor + scale * sum_h head_w[h]
    T[k' - head_o0 - h]; lik = exp(tau (ll - m)) (0 for -inf and NaN); posterior = prior * lik.
    Returns (sum posterior, sum prior, sum lik * supp, NaN count). Grid row by grid row: the O
    rows of T at row i are copied to a scratch first (``_row_scratch``), so the posterior is
    written over lines already in cache (a separate output array cost ~12 % more: its
    write-allocate traffic). One pass per row for up to three heading taps (the usual case),
    the general loop otherwise; the exp is ``exp_f32`` (vectorised), so the likelihood never
    goes through memory."""
    O, H, W = buf.shape
    Lh = head_w.shape[0]
    s_post = 0.0
    s_prior = 0.0
    s_unif = 0.0
    nan = 0
    ninf = np.float32(-np.inf)
    t = np.float32(tau)
    mm = np.float32(m)
    w3 = np.zeros(3, np.float32)
    for h in range(min(Lh, 3)):
        w3[h] = head_w[h] * scale
    T = np.empty((O, W), np.float32)  # the prior's source rows of grid row i
    for i in range(H):
        _row_scratch(buf, T, i)
        f = floor[i]
        sp = supp[i]
        for kk in range(O):
            k0 = (kk - head_o0) % O
            k1 = (kk - head_o0 - 1) % O
            k2 = (kk - head_o0 - 2) % O
            o = buf[kk, i]
            e = ll[kk, i]
            a_post = np.float32(0.0)
            a_prior = np.float32(0.0)
            a_u = np.float32(0.0)
            # A float counter: an int one beside the float sums stopped LLVM vectorising (2x).
            n_bad = np.float32(0.0)
            if Lh <= 3:  # one loop: prior, likelihood, posterior
                s0 = T[k0]
                s1 = T[k1]
                s2 = T[k2]
                w0, w1, w2 = w3[0], w3[1], w3[2]
                for j in range(W):
                    p = f[j] + w0 * s0[j] + w1 * s1[j] + w2 * s2[j]
                    x = e[j]
                    n_bad += np.float32(0.0) if x == x else np.float32(1.0)
                    ej = exp_f32(t * (x - mm))
                    ej = ej if x > ninf else np.float32(0.0)  # -inf and NaN: impossible
                    a_prior += p
                    v = p * ej
                    o[j] = v
                    a_post += v
                    a_u += ej * sp[j]
            else:
                for j in range(W):
                    o[j] = f[j]
                for h in range(Lh):
                    w = head_w[h] * scale
                    src = T[(kk - head_o0 - h) % O]
                    for j in range(W):
                        o[j] += w * src[j]
                for j in range(W):
                    p = o[j]
                    x = e[j]
                    n_bad += np.float32(0.0) if x == x else np.float32(1.0)
                    ej = exp_f32(t * (x - mm))
                    ej = ej if x > ninf else np.float32(0.0)
                    a_prior += p
                    v = p * ej
                    o[j] = v
                    a_post += v
                    a_u += ej * sp[j]
            s_post += float(a_post)
            s_prior += float(a_prior)
            s_unif += float(a_u)
            nan += int(n_bad)
    return s_post, s_prior, s_unif, nan


@numba.njit(cache=True, fastmath={"contract", "arcp", "nsz", "reassoc"})
def _mix_observe(
    buf: np.ndarray,
    floor: np.ndarray,
    supp: np.ndarray,
    head_o0: int,
    head_w: np.ndarray,
    scale: float | np.float32,
    tau: float | np.float32,
    ref: float | np.float32,
    extra: np.ndarray,
    e: EnergyRows,
) -> tuple[float, float, float, int]:
    """``_mix_multiply_sum`` with the likelihood computed in the same pass from the volume's
    integer energies (``localize.volume.row_energies``, ``EnergyRows``), so the volume is never
    written; in place on ``buf`` like it: prior = floor + scale * sum_h head_w[h]
    T[k' - head_o0 - h] (up to three taps); lik = exp(tau (ref - quantum E + extra[i, j])) on
    the span cells, 0 elsewhere; posterior = prior * lik. Row by row of the grid, every heading
    in turn, so the bank's rows of that grid row stay in cache. Returns (sum posterior, sum
    prior, sum lik * supp, min E in quanta)."""
    O, H, W = buf.shape
    spans, row_start = e.spans, e.row_start
    bank_flat = e.bank_q.reshape(-1)  # row_energies addresses rows by flat offsets
    planes_flat = e.planes.reshape(-1)
    acc = np.empty(W, np.uint16)
    T = np.empty((O, W), np.float32)  # the prior's source rows of grid row i
    t = np.float32(tau)
    r = np.float32(ref)
    q = np.float32(e.quantum)
    w3 = np.zeros(3, np.float32)
    for h in range(head_w.shape[0]):
        w3[h] = head_w[h] * scale
    w0, w1, w2 = w3[0], w3[1], w3[2]
    s_post = 0.0
    s_prior = 0.0
    s_unif = 0.0
    emin = 65535
    for i in range(H):
        _row_scratch(buf, T, i)
        f = floor[i]
        sp = supp[i]
        ex = extra[i]
        for kk in range(O):
            o = buf[kk, i]
            s0 = T[(kk - head_o0) % O]
            s1 = T[(kk - head_o0 - 1) % O]
            s2 = T[(kk - head_o0 - 2) % O]
            a_prior = np.float32(0.0)
            for j in range(W):
                p = f[j] + w0 * s0[j] + w1 * s1[j] + w2 * s2[j]
                o[j] = p
                a_prior += p
            a_post = np.float32(0.0)
            a_u = np.float32(0.0)
            prev = 0
            for si in range(row_start[i], row_start[i + 1]):
                j0, j1 = spans[si, 1], spans[si, 2]
                for j in range(prev, j0):  # off the spans: impossible
                    o[j] = 0.0
                prev = j1
                row_energies(
                    acc,
                    bank_flat,
                    planes_flat,
                    e.labels,
                    e.d_q,
                    e.w_q,
                    e.bins,
                    e.sem_q,
                    H * W,
                    O * H * W,
                    kk,
                    i * W + j0,
                    j1 - j0,
                )
                ov = o[j0:j1]
                spv = sp[j0:j1]
                exv = ex[j0:j1]
                lo = acc[0]
                for j in range(j1 - j0):
                    a = acc[j]
                    lo = min(lo, a)
                    lik = exp_f32(t * (r - q * np.float32(a) + exv[j]))
                    v = ov[j] * lik
                    ov[j] = v
                    a_post += v
                    a_u += lik * spv[j]
                emin = min(emin, int(lo))
            for j in range(prev, W):
                o[j] = 0.0
            s_post += float(a_post)
            s_prior += float(a_prior)
            s_unif += float(a_u)
    return s_post, s_prior, s_unif, emin


# ----------------------------------------------------------------------------- the filter
class HistogramFilter:
    """Bayes filter on a dense (O, H, W) grid of (heading, row, col), float32.

    :param grid: the position grid (the observation volumes' grid).
    :param num_headings: O; heading bin k is yaw k * 2 pi / O.
    :param support: (H, W) bool, where the camera may be (free space); the uniform prior and
        the recovery mass live here.
    :param conf: ``HistogramConf`` or a dict of overrides.

    Typical use::

        hf = HistogramFilter(grid, 36, free)
        hf.update(loglik0)                 # first frame: uniform prior x likelihood
        for odo, ll in stream:
            hf.predict(odo)                # Odometry or (dx, dy, dyaw) in the previous camera frame
            hf.update(ll)                  # (O, H, W) log-likelihood volume
            est = hf.estimate()
    """

    default_conf = HistogramConf()

    def __init__(
        self, grid: Grid, num_headings: int, support: np.ndarray, conf: HistogramConf | dict[str, object] | None = None
    ) -> None:
        from ..config import coerce

        self.conf = coerce(HistogramConf, conf, "histogram")
        self.grid = grid
        self.num_headings = int(num_headings)
        support = np.asarray(support, dtype=bool)
        if support.shape != tuple(grid.shape):
            raise TrackingError(f"HistogramFilter: support mask {support.shape} does not match the grid {grid.shape}")
        if not support.any():
            raise TrackingError("HistogramFilter: the support (free space) mask is empty")
        self.support = support
        self.num_support = int(support.sum())
        self.heading_step = 2 * np.pi / self.num_headings
        self._yaws = heading_bins(self.num_headings)
        shape = (self.num_headings, *grid.shape)
        self._P = np.empty(shape, np.float32)  # unnormalised belief, total mass self._mass
        # The shifted slices awaiting the heading mix; the update turns them into the posterior
        # in place and swaps the two buffers (the previous belief stays in _P until then).
        self._T = np.empty(shape, np.float32)
        # (floor (H, W), head_o0, head_w, scale, shift kernels) of a predict not yet mixed
        self._pending: tuple[np.ndarray, int, np.ndarray, np.float32, _ShiftKernels] | None = None
        # Uniform density per cell (sums to 1 over support x headings) and the support weights.
        self._unif = (support / (self.num_support * self.num_headings)).astype(np.float32)
        self._supp_w = (support / self.num_support).astype(np.float32)
        self._zeros = np.zeros(grid.shape, np.float32)
        self._one = np.ones(1, np.float32)
        self._eps = self.conf.mix_uniform
        self._evidence_avg = 0.0
        self._energy_ref = 0.0  # update_energies' reference energy (the last frame's minimum)
        self.num_resets = 0
        self.last_log_evidence = 0.0
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Uniform belief over the support."""
        self._pending = None
        self._P[:] = self._unif[None]
        self._mass = 1.0
        self._eps = self.conf.mix_uniform
        self._evidence_avg = 0.0
        self.steps = 0

    def _materialise(self) -> None:
        if self._pending is not None:
            floor, ho, hw, scale, _ = self._pending
            self._mass = float(_mix_headings(self._T, self._P, floor, ho, hw, scale))
            self._pending = None

    @property
    def belief(self) -> np.ndarray:
        """Normalised belief (O, H, W) float32 (a copy)."""
        self._materialise()
        return self._P / np.float32(self._mass)

    @property
    def log_belief(self) -> np.ndarray:
        """Normalised log belief (O, H, W) float32, -inf where the belief is zero."""
        self._materialise()
        with np.errstate(divide="ignore"):
            return np.log(self._P) - np.float32(math.log(self._mass))

    def set_log_belief(self, log_belief: np.ndarray) -> None:
        """Replace the belief with ``exp(log_belief)`` (normalised; max subtracted first)."""
        lb = np.asarray(log_belief, dtype=np.float32)
        self._check_volume(lb, "log_belief")
        finite = np.isfinite(lb)
        if not finite.any():
            raise TrackingError("set_log_belief: no finite value")
        m = float(lb[finite].max())
        p = np.where(finite, np.exp(lb - m), 0.0).astype(np.float32)
        self._pending = None
        self._P[:] = p
        self._mass = float(p.sum(dtype=np.float64))

    @property
    def lost(self) -> bool:
        """True while the averaged log evidence is below ``lost_log_evidence``."""
        return self._evidence_avg < self.conf.lost_log_evidence

    def _check_volume(self, v: np.ndarray, name: str) -> None:
        if v.shape != self._P.shape:
            raise TrackingError(f"{name}: expected shape (O, H, W) = {self._P.shape}, got {v.shape}")

    # ------------------------------------------------------------------ motion
    def motion_kernels(
        self, delta: ArrayLike, cov: ArrayLike | None = None
    ) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray], tuple[int, np.ndarray]]:
        """Per-heading separable kernels of the motion update (exposed for tests and tools):
        ((col o0 (O,), col w (O, L)), (row o0, row w), (heading o0, heading w))."""
        d = np.asarray(delta, dtype=np.float64)
        sig_xy, sig_yaw = diffusion_sigmas(d, self.conf.diffusion, self.heading_step, cov)
        res = self.grid.resolution
        c, s = np.cos(self._yaws), np.sin(self._yaws)
        dcol = (c * d[0] - s * d[1]) / res  # world x displacement of each heading slice, cells
        drow = (s * d[0] + c * d[1]) / res  # world y (rows grow with y)
        sig_c = sig_xy / res
        cols = shift_blur_taps_many(dcol, sig_c)
        rows = shift_blur_taps_many(drow, sig_c)
        head_o0, head_w = shift_blur_taps(float(wrap_angle(d[2])) / self.heading_step, sig_yaw / self.heading_step)
        return cols, rows, (head_o0, head_w)

    def predict(self, odometry: Odometry | ArrayLike) -> None:
        """Motion update by an ``Odometry`` (or a (3,) delta: dx forward, dy left metres, dyaw
        radians, in the previous camera frame). Any motion size is exact (no kernel cap).

        The heading mix is deferred and fused into the next ``update`` (or done on access)."""
        delta, cov = _delta_cov(odometry)
        cols, rows, (ho, hw) = self.motion_kernels(delta, cov)
        self._materialise()
        self._shift((cols, rows))
        eps = self._eps
        self._pending = (
            self._unif * np.float32(eps),
            int(ho),
            hw.astype(np.float32),
            np.float32((1.0 - eps) / self._mass),
            (cols, rows),
        )

    def _shift(self, kernels: _ShiftKernels) -> None:
        """The motion update's shift and blur of every slice of the belief ``_P`` into ``_T``."""
        (co, cw), (ro, rw) = kernels
        P, T = self._P, self._T
        if cw.shape[1] == 3 and rw.shape[1] == 3:
            _shift_filter_3tap(P, T, co, cw, ro, rw)
        else:  # a wide blur: cv2's separable filter, one slice at a time
            for k in range(self.num_headings):
                _shift_filter_slice(P[k], T[k], int(co[k]), cw[k], int(ro[k]), rw[k])

    # ------------------------------------------------------------------ observation
    def update(self, log_likelihood: np.ndarray, temperature: float | None = None) -> float:
        """Observation update with a log-likelihood volume (O, H, W) (-inf = impossible).

        :param temperature: overrides ``conf.temperature`` for this frame.
        :returns: the log evidence ratio of this frame (see the module docstring).
        """
        ll = np.ascontiguousarray(log_likelihood, dtype=np.float32)
        self._check_volume(ll, "log_likelihood")
        tau = self._temperature(temperature)
        m = cv2.minMaxLoc(ll.reshape(-1, ll.shape[-1]))[1]
        if m == np.inf:
            raise TrackingError("log_likelihood: contains +inf (a log-likelihood must be finite or -inf)")
        if not np.isfinite(m):
            fin = np.isfinite(ll)
            m = float(ll[fin].max()) if fin.any() else -np.inf
        if not np.isfinite(m):
            logger.warning("histogram update: the likelihood volume has no finite value; frame ignored")
            self.last_log_evidence = 0.0
            return 0.0
        floor, ho, hw, scale, _ = self._prior_terms()
        s_post, s_prior, s_unif, nan = _mix_multiply_sum(
            self._T, ll, floor, self._supp_w, ho, hw, scale, np.float32(tau), np.float32(m)
        )
        if nan:
            logger.warning("histogram update: %d NaN cells in the likelihood treated as impossible", nan)

        def restart(buf: np.ndarray) -> float:  # the same pass from a uniform prior
            return _mix_multiply_sum(buf, ll, self._unif, self._supp_w, 0, self._one, 0.0, tau, m)[0]

        return self._finish_update(s_post, s_prior, s_unif, restart)

    def update_energies(
        self, energies: EnergyRows, extra_xy: np.ndarray | None = None, temperature: float | None = None
    ) -> float:
        """``update(ll)`` with ll = -E + ``extra_xy`` (up to a constant), straight from the volume's
        integer energies (``Localizer.energy_rows``): the volume is computed inside the update's
        pass and never written (one pass over the belief instead of four).

        :param extra_xy: optional (H, W) log-term added to every heading of a cell (room
            evidence), <= 0 and finite.
        :returns: the log evidence ratio of this frame.
        """
        tau = self._temperature(temperature)
        if extra_xy is None:
            extra = self._zeros
        else:
            extra = np.ascontiguousarray(extra_xy, dtype=np.float32)
            if extra.shape != self._zeros.shape:
                raise TrackingError(f"extra_xy: expected shape {self._zeros.shape}, got {extra.shape}")
        e = energies
        if e.planes.shape[1:] != self._P.shape:
            raise TrackingError(f"energies: the bank is {e.planes.shape[1:]}, the belief {self._P.shape}")
        if e.spans.shape[0] == 0:  # before the prior is taken: the pending predict stays
            logger.warning("histogram update: the observation has no possible cell; frame ignored")
            self.last_log_evidence = 0.0
            return 0.0
        if self._pending is not None and len(self._pending[2]) > 3:  # a wide heading blur first
            self._materialise()
        floor, ho, hw, scale, redo_prior = self._prior_terms()

        def run(
            buf: np.ndarray, floor: np.ndarray, scale: float | np.float32, ref: float
        ) -> tuple[float, float, float, int]:
            return _mix_observe(buf, floor, self._supp_w, ho, hw, scale, tau, ref, extra, e)

        # The likelihood exp(tau (ref - E)) with ref the last frame's minimum energy: its max
        # is exp(tau (ref - E_min)), checked afterwards; far off (overflow ahead, or float32
        # range lost below the peak), the prior is rebuilt (the pass overwrote it) and the pass
        # runs again with this frame's minimum.
        ref = self._energy_ref
        s_post, s_prior, s_unif, emin = run(self._T, floor, scale, ref)
        e_min = float(np.float32(e.quantum) * np.float32(emin))
        if not -20.0 <= tau * (ref - e_min) <= 40.0:
            ref = e_min
            redo_prior()
            s_post, s_prior, s_unif, _ = run(self._T, floor, scale, ref)
        self._energy_ref = e_min
        return self._finish_update(s_post, s_prior, s_unif, lambda buf: run(buf, self._unif, 0.0, ref)[0])

    def _temperature(self, temperature: float | None) -> float:
        """The update's temperature: ``conf.temperature`` unless overridden; positive and finite."""
        tau = self.conf.temperature if temperature is None else float(temperature)
        if not (tau > 0 and np.isfinite(tau)):
            raise TrackingError(f"update: temperature must be positive and finite, got {tau}")
        return tau

    def _prior_terms(self) -> tuple[np.ndarray, int, np.ndarray, np.float32, Callable[[], None]]:
        """(floor, heading o0, heading taps, scale, redo) of the prior the next update mixes
        from ``_T`` in place (the pending predict's; or the current belief's, copied into
        ``_T``); ``redo`` puts the same source back into ``_T`` (from ``_P``, which the update
        leaves alone until it swaps the buffers)."""
        if self._pending is not None:
            floor, ho, hw, scale, kernels = self._pending
            self._pending = None
            return floor, ho, hw, scale, lambda: self._shift(kernels)
        # update without a predict: the prior is the current belief

        def copy() -> None:
            np.copyto(self._T, self._P)

        copy()
        return self._zeros, 0, self._one, np.float32(1.0 / self._mass), copy

    def _finish_update(
        self, s_post: float, s_prior: float, s_unif: float, restart: Callable[[np.ndarray], float]
    ) -> float:
        """The update's end, from its sums (posterior, prior, likelihood x support): the
        posterior, written in place over ``_T``, becomes the belief (the buffers swap), then the
        bookkeeping. Where nothing survived (the likelihood is zero wherever the prior has mass,
        e.g. outside the support), ``restart(buf)`` redoes the pass from a uniform prior into the
        belief's buffer, zeroed first (the failed pass may have left inf there), returning its
        sum, and a reset is counted; where even that is empty, the belief becomes uniform."""
        self._P, self._T = self._T, self._P
        if not (s_post > 0 and np.isfinite(s_post)):
            self.num_resets += 1
            logger.warning("histogram update: empty posterior; restarting from the likelihood")
            self._P.fill(0.0)
            s_post = restart(self._P)
            if not (s_post > 0 and np.isfinite(s_post)):
                self.reset()
                return 0.0
            s_prior = s_unif = 1.0
        self._mass = float(s_post)
        self.steps += 1
        log_ev = math.log(s_post / s_prior) - math.log(s_unif) if s_unif > 0 and s_prior > 0 else 0.0
        self.last_log_evidence = log_ev
        a = self.conf.evidence_smoothing
        self._evidence_avg = log_ev if self.steps == 1 else (1 - a) * self._evidence_avg + a * log_ev
        self._eps = self.conf.mix_uniform_lost if self.lost else self.conf.mix_uniform
        return log_ev

    # ------------------------------------------------------------------ estimate
    def estimate(self, with_modes: bool = True, with_belief: bool = True) -> HistogramEstimate:
        """The posterior's mode, refined.

        :returns: dict with ``pose`` (3,), ``cov`` (3, 3), ``mass`` (window mass), ``modes``
            (K, 4) = x, y, yaw, mass (first = the estimate), ``belief_xy`` (H, W) max over heading,
            normalised to sum 1 (or None).
        """
        self._materialise()
        P = self._P
        flat = int(np.argmax(P))
        k, i, j = np.unravel_index(flat, P.shape)
        pose, cov, mass = self._window_stats(int(k), int(i), int(j))
        out: HistogramEstimate = {
            "pose": pose,
            "cov": cov,
            "mass": mass,
            "modes": np.array([[*pose, mass]]),
            "belief_xy": None,
        }
        if with_belief or with_modes:
            bxy = P.max(axis=0)
            if with_belief:
                out["belief_xy"] = bxy / max(float(bxy.sum(dtype=np.float64)), 1e-30)
            if with_modes and self.conf.num_modes > 1:
                out["modes"] = self._modes(pose, mass)
        return out

    def _window_stats(self, k: int, i: int, j: int) -> tuple[np.ndarray, np.ndarray, float]:
        res = self.grid.resolution
        w = max(1, int(round(self.conf.window_m / res)))
        wh = int(self.conf.window_headings)
        O, H, W = self._P.shape
        i0, i1, j0, j1 = max(0, i - w), min(H, i + w + 1), max(0, j - w), min(W, j + w + 1)
        ks = np.arange(k - wh, k + wh + 1) % O
        win = self._P[ks, i0:i1, j0:j1].astype(np.float64)  # K, h, w
        m = win.sum()
        if not m > 0:
            xy = self.grid.ij_to_xy(np.array([i, j], float))
            return np.array([xy[0], xy[1], wrap_angle(self._yaws[k])]), np.diag([1e2, 1e2, 10.0]), 0.0
        pw = win / m
        rows = np.arange(i0, i1, dtype=np.float64)
        cols = np.arange(j0, j1, dtype=np.float64)
        pr = pw.sum(axis=(0, 2))
        pc = pw.sum(axis=(0, 1))
        ph = pw.sum(axis=(1, 2))
        mr, mc = pr @ rows, pc @ cols
        xy = self.grid.ij_to_xy(np.array([mr, mc]))
        dyaw = wrap_angle(self._yaws[ks] - self._yaws[k])  # offsets relative to the mode bin
        yaw_off = math.atan2(ph @ np.sin(dyaw), ph @ np.cos(dyaw))
        yaw = float(wrap_angle(self._yaws[k] + yaw_off))
        pxy = pw.sum(axis=0)
        dr = (rows - mr)[:, None] * res
        dc = (cols - mc)[None, :] * res
        cxx = float((pxy * dc * dc).sum()) + res * res / 12
        cyy = float((pxy * dr * dr).sum()) + res * res / 12
        cxy = float((pxy * dc * dr).sum())
        cth = float(ph @ (dyaw - yaw_off) ** 2) + self.heading_step**2 / 12
        mass = float(m / self._mass)
        cov = np.array([[cxx, cxy, 0.0], [cxy, cyy, 0.0], [0.0, 0.0, cth]]) / max(mass, self.conf.cov_min_mass)
        return np.array([xy[0], xy[1], yaw]), cov, min(mass, 1.0)

    def _modes(self, best_pose: np.ndarray, best_mass: float) -> np.ndarray:
        res = self.grid.resolution
        marg = self._P.sum(axis=0, dtype=np.float32) / np.float32(self._mass)  # H, W position marginal
        r = max(1, int(round(self.conf.mode_separation_m / res)))
        ker = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        dil = cv2.dilate(marg, ker)
        floor = float(self._unif.max()) * self.num_headings * 2  # ignore the recovery floor
        peaks = np.argwhere((marg >= dil) & (marg > floor))
        if len(peaks) == 0:
            return np.array([[*best_pose, best_mass]])
        vals = marg[peaks[:, 0], peaks[:, 1]]
        order = np.argsort(-vals)[: 4 * self.conf.num_modes]
        modes = [np.array([*best_pose, best_mass])]
        half = max(1, r // 2)
        H, W = marg.shape
        for pi, pj in peaks[order]:
            xy = self.grid.ij_to_xy(np.array([pi, pj], float))
            if any(np.hypot(*(xy - m[:2])) < self.conf.mode_separation_m for m in modes):
                continue
            k = int(np.argmax(self._P[:, pi, pj]))
            mass = float(
                marg[max(0, pi - half) : min(H, pi + half + 1), max(0, pj - half) : min(W, pj + half + 1)].sum()
            )
            modes.append(np.array([xy[0], xy[1], wrap_angle(self._yaws[k]), mass]))
            if len(modes) >= self.conf.num_modes:
                break
        return np.stack(modes)


def _delta_cov(odometry: Odometry | ArrayLike) -> tuple[np.ndarray, np.ndarray | None]:
    from ..types import Odometry

    if isinstance(odometry, Odometry):
        return odometry.delta, odometry.cov
    d = np.asarray(odometry, dtype=np.float64)
    if d.shape != (3,) or not np.all(np.isfinite(d)):
        raise TrackingError(f"odometry: expected a finite (3,) delta (dx, dy, dyaw), got {d!r}")
    return d, None


# ----------------------------------------------------------------------------- reference
def predict_reference(
    belief: np.ndarray, delta: ArrayLike, grid: Grid, sigma_xy: float, sigma_yaw: float
) -> np.ndarray:
    """Straightforward motion update with ``scipy.ndimage`` (per slice ``shift`` with order 1,
    ``gaussian_filter``, then heading shift and blur by ``np.roll``): the reference the benchmark
    and tests compare the compiled kernel with. No mixing, no normalisation."""
    from scipy import ndimage

    O = belief.shape[0]
    step = 2 * np.pi / O
    yaws = heading_bins(O)
    d = np.asarray(delta, dtype=np.float64)
    out = np.empty_like(belief, dtype=np.float64)
    for k in range(O):
        c, s = np.cos(yaws[k]), np.sin(yaws[k])
        dc = (c * d[0] - s * d[1]) / grid.resolution
        dr = (s * d[0] + c * d[1]) / grid.resolution
        sl = ndimage.shift(
            belief[k].astype(np.float64), (dr, dc), order=1, mode="grid-constant", cval=0.0, prefilter=False
        )
        if sigma_xy > 0:
            sl = ndimage.gaussian_filter(sl, sigma_xy / grid.resolution, mode="constant", truncate=3.0)
        out[k] = sl
    sh = float(wrap_angle(d[2])) / step
    a = math.floor(sh)
    f = sh - a
    out = (1 - f) * np.roll(out, a, axis=0) + f * np.roll(out, a + 1, axis=0)
    if sigma_yaw > 0:
        g = gaussian_taps((sigma_yaw / step) ** 2)
        r = (len(g) - 1) // 2
        out = sum(g[m + r] * np.roll(out, m, axis=0) for m in range(-r, r + 1))
    return out
