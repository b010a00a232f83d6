"""Location extraction: top-K candidates by non-maximum suppression, then refinement with all rays.

``topk_candidates``: an entry (cell, heading bin) of the volume is a peak if no entry within
``r = round(min_sep_m / resolution)`` cells and ``hr = round(min_sep_deg / heading step)`` bins
scores higher; the K best peaks are the candidates (tied ones within each other's window count
once). hr of half the bins or more is the 2-D suppression of the max over heading, each cell once
at its best heading; r = 0 keeps every cell a peak. The max over heading (computed by the volume
pass) bounds the search: its K-th best 2-D peak (``cv2.dilate``) is a peak of the volume too, so
only the few entries above it are tested.

``refine_candidates``: the paper perturbs each candidate's heading by +-delta_ang up to
Delta_max and scores the full-resolution rays; semtrack also perturbs the position, coarse to fine
(stage 0: +-0.05 m, +-5 deg; stage 1: +-0.025 m, +-2.5 deg around the best of stage 0), so a pose
is not stuck at a cell centre. All perturbed poses of all candidates are cast in one batched
``RayCaster.cast`` call per stage and scored by
``alpha * mean |d_pred - d_cast| + (1 - alpha) * mean [label_pred != cls_cast]`` (the paper's
supplement, "Ray Similarity Measurement"; lower is better), a cast UNKNOWN (no hit) read as WALL
as the sensors and networks read it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import cv2
import numpy as np
from numpy.typing import ArrayLike

from ..geometry import wrap_angle
from ..semantics import RayClass

if TYPE_CHECKING:
    from ..rays.cast import RayCaster


def nms_peaks(max_xy: np.ndarray, radius_cells: int) -> np.ndarray:
    """bool (H, W): finite cells no lower than every cell in their (2r+1)^2 window."""
    finite = np.isfinite(max_xy)
    if radius_cells <= 0:
        return finite
    size = 2 * int(radius_cells) + 1
    dil = cv2.dilate(max_xy, np.ones((size, size), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=-np.inf)
    return finite & (max_xy >= dil)


def _max3(a: np.ndarray, axis: int, circular: bool) -> np.ndarray:
    """Max over each entry and its two neighbours along ``axis`` (wrapping around if circular)."""
    out = a.copy()
    b, s = np.moveaxis(out, axis, 0), np.moveaxis(a, axis, 0)
    np.maximum(b[1:], s[:-1], out=b[1:])
    np.maximum(b[:-1], s[1:], out=b[:-1])
    if circular:
        np.maximum(b[0], s[-1], out=b[0])
        np.maximum(b[-1], s[0], out=b[-1])
    return out


def _volume_peaks(
    max_xy: np.ndarray, log_volume: np.ndarray, r: int, hr: int, tau: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(heading bin, flat cell, value) of the volume's peaks (window r cells x hr bins) >= tau.

    The entries >= tau (in cells whose max is >= tau) are tested against their neighbours by a
    gather, unless that would read more entries than half the volume holds (a gathered entry
    costs several of a vectorised pass): then by the whole volume's window maximum, separable
    (r three-wide maxima along each cell axis, then hr circular ones along heading).
    """
    o_n, h, w = log_volume.shape
    vol = log_volume.reshape(o_n, -1)
    cells = np.flatnonzero((max_xy.ravel() >= tau) & np.isfinite(max_xy.ravel()))
    above = vol[:, cells] >= tau
    if np.count_nonzero(above) * (2 * hr + 1) * (2 * r + 1) ** 2 > vol.size // 2:
        win = log_volume
        for axis, times in ((1, r), (2, r), (0, hr)):
            for _ in range(times):
                win = _max3(win, axis, circular=axis == 0)
        o, cell = np.nonzero(((log_volume >= win) & (log_volume >= tau) & np.isfinite(log_volume)).reshape(o_n, -1))
        return o, cell, vol[o, cell]
    o, sel = np.nonzero(above)
    cell = cells[sel]
    d = np.arange(-r, r + 1)
    di, dj = (a.ravel() for a in np.meshgrid(d, d, indexing="ij"))
    ni, nj = cell[:, None] // w + di, cell[:, None] % w + dj
    inside = (ni >= 0) & (ni < h) & (nj >= 0) & (nj < w)
    nflat = np.where(inside, ni * w + nj, 0)
    no = (o[:, None] + np.arange(-hr, hr + 1)) % o_n
    nb = np.where(inside[:, None, :], vol[no[:, :, None], nflat[:, None, :]], -np.inf).reshape(o.size, -1)
    v = vol[o, cell]
    peak = v >= nb.max(axis=1, initial=-np.inf)
    return o[peak], cell[peak], v[peak]


def topk_candidates(
    max_xy: np.ndarray, log_volume: np.ndarray, k: int, radius_cells: int, heading_radius_bins: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The k best peaks of the (heading, cell) volume, best first.

    A peak is a finite entry no lower than every entry within ``radius_cells`` (Chebyshev, in
    cells) and ``heading_radius_bins`` (circular) of it; tied peaks that close together give one
    candidate, the first in (cell index, heading) order. ``heading_radius_bins`` None (or half
    the bins or more): every heading, the 2-D suppression of ``max_xy``, one candidate per cell
    at its best heading. A smaller radius lets one cell come back at another heading: the coarse
    rays from a cell centre may favour a wrong heading, and the cell then shadows the truth's
    cell beside it, at its own heading.

    :param max_xy: (H, W) max over heading of ``log_volume`` (-inf outside).
    :param log_volume: (O, H, W). :param k: number of candidates (fewer if fewer peaks exist).
    :returns: (ij (n, 2) int64, heading bin (n,) int64, log-probability (n,) float32), n <= k.
    Ties go to the lower flat cell index, then the lower heading bin, whatever k.

    Every 2-D peak of ``max_xy`` at its best heading is a peak of the volume, so the k-th best
    2-D peak bounds the k-th best peak from below, and only the entries above it are tested
    (``_volume_peaks``); where ties leave fewer than k, the bound is lowered. Two peaks within
    each other's window are equal (each is the other's window's maximum), so only equal ones
    are checked against each other.
    """
    o_n, h, w = log_volume.shape
    r = max(0, int(radius_cells))
    hr = o_n // 2 if heading_radius_bins is None else max(0, int(heading_radius_bins))
    every_heading = 2 * hr + 1 >= o_n
    peaks2 = np.flatnonzero(nms_peaks(max_xy, r).ravel())
    bounds = -np.sort(-max_xy.ravel()[peaks2])  # the 2-D peaks' values, descending
    rank = k - 1
    while True:
        tau = bounds[rank] if rank < bounds.size and not every_heading else -np.inf
        if every_heading:  # a cell's best heading, the lowest on ties
            cell = peaks2
            o = np.argmax(log_volume.reshape(o_n, -1)[:, cell], axis=0)
            v = max_xy.ravel()[cell]
        else:
            o, cell, v = _volume_peaks(max_xy, log_volume, r, hr, tau)
        order = np.lexsort((cell * o_n + o, -v))  # by value desc, then (cell, heading) asc
        chosen: list[tuple[int, int, int]] = []
        tied: dict[float, list[tuple[int, int, int]]] = {}
        for vi, c, oi in zip(v[order].tolist(), cell[order].tolist(), o[order].tolist()):
            a, b = divmod(c, w)
            same = tied.setdefault(vi, [])
            if all(
                max(abs(a - a2), abs(b - b2)) > r or (not every_heading and min((oi - o2) % o_n, (o2 - oi) % o_n) > hr)
                for a2, b2, o2 in same
            ):
                same.append((a, b, oi))
                chosen.append((a, b, oi))
                if len(chosen) == k:
                    break
        if len(chosen) == k or tau == -np.inf:
            break
        rank = 4 * rank + 3  # ties removed some of the 2-D peaks: test more entries
    out = np.asarray(chosen, np.int64).reshape(-1, 3)
    return out[:, :2].copy(), out[:, 2].copy(), log_volume[out[:, 2], out[:, 0], out[:, 1]].astype(np.float32)


@dataclass(frozen=True)
class RefineStage:
    """Offsets tried around each candidate: position -step..+step (3 x 3 in x, y) and the yaws."""

    xy_step_m: float
    yaw_offsets_rad: np.ndarray

    def offsets(self) -> np.ndarray:
        """(M, 3) offsets (dx, dy, dyaw), the zero offset first."""
        s = self.xy_step_m
        xy = (
            np.array([[0.0, 0.0]] + [[dx, dy] for dx in (-s, 0.0, s) for dy in (-s, 0.0, s) if (dx, dy) != (0.0, 0.0)])
            if s > 0
            else np.zeros((1, 2))
        )
        yaws = np.asarray(self.yaw_offsets_rad, dtype=np.float64)
        yaws = np.r_[0.0, yaws[yaws != 0.0]]
        out = np.empty((xy.shape[0] * yaws.shape[0], 3))
        out[:, :2] = np.repeat(xy, yaws.shape[0], axis=0)
        out[:, 2] = np.tile(yaws, xy.shape[0])
        return out


def default_stages(
    delta_ang_deg: float = 5.0,
    delta_max_deg: float = 5.0,
    xy_steps_m: Sequence[float] = (0.05, 0.025),
    fine_yaw_deg: Sequence[float] = (2.5,),
) -> list[RefineStage]:
    """Stage 0: yaw offsets 0, +-delta_ang, ... up to +-delta_max (the paper) with +-xy_steps_m[0];
    each later stage: +-fine_yaw_deg[s - 1] with +-xy_steps_m[s]."""
    n = int(round(delta_max_deg / delta_ang_deg)) if delta_ang_deg > 0 else 0
    yaw0 = np.deg2rad(np.arange(-n, n + 1) * delta_ang_deg)
    stages = [RefineStage(float(xy_steps_m[0]) if len(xy_steps_m) else 0.0, yaw0)]
    for s in range(1, max(len(xy_steps_m), len(fine_yaw_deg) + 1)):
        xy = float(xy_steps_m[s]) if s < len(xy_steps_m) else 0.0
        yaw = float(fine_yaw_deg[s - 1]) if s - 1 < len(fine_yaw_deg) else 0.0
        stages.append(RefineStage(xy, np.deg2rad([-yaw, 0.0, yaw])))
    return stages


#: The label a cast class is read as (UNKNOWN -> WALL; the others as they are).
_READ_AS = np.array([int(c) for c in RayClass], np.int64)
_READ_AS[int(RayClass.UNKNOWN)] = int(RayClass.WALL)


def ray_scores(
    depth_pred: ArrayLike,
    labels_pred: ArrayLike,
    depth_cast: np.ndarray,
    cls_cast: np.ndarray,
    alpha: float,
    weights: np.ndarray | None = None,
) -> np.ndarray:
    """``alpha * mean|depth error| + (1 - alpha) * mean label mismatch`` over the last axis; a
    cast UNKNOWN (no hit within range) is read as WALL, as the sensors and networks read it.
    ``weights`` (R,): each ray's depth error weighted (the mean stays over all R rays, so
    weights of 1 give the unweighted score; ``volume.spread_weights``), None: unweighted."""
    err = np.abs(depth_cast - depth_pred)
    d = (err if weights is None else err * weights).mean(axis=-1)
    s = (_READ_AS[cls_cast] != labels_pred).mean(axis=-1)
    return alpha * d + (1.0 - alpha) * s


def sweep_headings(
    caster: RayCaster,
    poses: np.ndarray,
    angles_rad: np.ndarray,
    depth_pred: np.ndarray,
    labels_pred: np.ndarray,
    alpha: float,
    num_headings: int,
    exclude_rad: float,
    weights: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """For each pose (N, 3), the heading among ``num_headings`` evenly spaced ones (offsets from
    its own) that scores best with all rays at its position, excluding those within
    ``exclude_rad`` of its own: (poses (N, 3) with those headings, their scores (N,)).

    The coarse volume picks a cell's heading from a few rays cast at the cell's centre; in a
    doorway, a few cm from the camera, those rays can miss a jamb that the camera sees and
    favour the opposite view. Scored with every ray, the camera's own heading stands out.
    ``weights``: the rays' depth weights (``ray_scores``)."""
    p = np.asarray(poses, dtype=np.float64)
    yaws = np.arange(num_headings) * (2 * np.pi / num_headings)
    keep = np.abs(wrap_angle(yaws)) >= exclude_rad
    yaws = yaws[keep]
    if p.shape[0] == 0 or yaws.size == 0:
        return p[:0].copy(), np.zeros(0)
    cand = np.repeat(p, yaws.size, axis=0)
    cand[:, 2] += np.tile(yaws, p.shape[0])
    hits = caster.cast(cand[:, :2], cand[:, 2:3] + angles_rad[None, :])
    score = ray_scores(depth_pred, labels_pred, hits.depth, hits.cls, alpha, weights).reshape(p.shape[0], yaws.size)
    m = np.argmin(score, axis=1)  # the first on ties
    rows = np.arange(p.shape[0])
    out = cand.reshape(p.shape[0], yaws.size, 3)[rows, m]
    out[:, 2] = wrap_angle(out[:, 2])
    return out, score[rows, m]


class Refined(NamedTuple):
    """What ``refine_candidates`` returns: poses (K, 3), scores (K,), complete (K,) bool."""

    poses: np.ndarray
    scores: np.ndarray
    complete: np.ndarray


def refine_candidates(
    caster: RayCaster,
    poses: np.ndarray,
    angles_rad: np.ndarray,
    depth_pred: np.ndarray,
    labels_pred: np.ndarray,
    stages: list[RefineStage],
    alpha: float,
    keep: tuple[int, ...] = (),
    polish: int = 0,
    weights: np.ndarray | None = None,
) -> Refined:
    """Refine candidate poses (K, 3) against the predicted rays (R,) at ray angles (R,).

    :param keep: number of candidates still refined in stage s (``keep[s]``; missing = all): the
        best ones after the previous stage. Dropped candidates keep their pose and score.
    :param polish: at most this many repeats of the last stage around the best candidate, while
        it still moves (a local search that is not bounded by the stages' reach).
    :param weights: the rays' depth weights (``ray_scores``), or None.
    :returns: ``Refined``: poses (K, 3), scores (K,) (lower = better match), and which
        candidates went through every stage (the others were dropped by ``keep``).
    """
    base = np.asarray(poses, dtype=np.float64).copy()
    best = np.full(base.shape[0], np.inf)
    lab = np.asarray(labels_pred)
    active = np.arange(base.shape[0])
    for s, stage in enumerate(stages):
        if s < len(keep) and s > 0 and keep[s] < active.size:
            active = active[np.argsort(best[active], kind="stable")[: max(1, keep[s])]]
        # After the first stage every candidate's own score is known: its zero offset is not cast again.
        off = stage.offsets() if s == 0 else stage.offsets()[1:]  # M, 3
        if off.shape[0] == 0:
            continue
        cand = base[active, None, :] + off[None, :, :]  # A, M, 3
        flat = cand.reshape(-1, 3)
        hits = caster.cast(flat[:, :2], flat[:, 2:3] + angles_rad[None, :])  # A*M, R
        score = ray_scores(depth_pred, lab, hits.depth, hits.cls, alpha, weights).reshape(cand.shape[:2])  # A, M
        m = np.argmin(score, axis=1)  # the first on ties
        rows = np.arange(active.size)
        moved = score[rows, m] < best[active]  # never moves without a gain (stage 0: best is inf)
        base[active[moved]] = cand[rows, m][moved]
        best[active[moved]] = score[rows, m][moved]
    # The last stage's step, repeated around the best candidate while it still moves.
    if stages and polish > 0:
        top = int(np.argmin(best))
        off = stages[-1].offsets()[1:]
        for _ in range(polish if off.shape[0] else 0):
            cand = base[top] + off
            hits = caster.cast(cand[:, :2], cand[:, 2:3] + angles_rad[None, :])
            score = ray_scores(depth_pred, lab, hits.depth, hits.cls, alpha, weights)
            m = int(np.argmin(score))
            if score[m] >= best[top]:
                break
            base[top], best[top] = cand[m], score[m]
    base[:, 2] = wrap_angle(base[:, 2])
    complete = np.zeros(base.shape[0], bool)
    complete[active] = True
    return Refined(base, best, complete)


def converge_candidates(
    caster: RayCaster,
    poses: np.ndarray,
    scores: np.ndarray,
    angles_rad: np.ndarray,
    depth_pred: np.ndarray,
    labels_pred: np.ndarray,
    alpha: float,
    xy_step_m: float,
    yaw_step_rad: float,
    min_xy_step_m: float,
    repeats: int = 12,
    rtol: float = 0.0,
    weights: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """A pattern search of every candidate down to ``min_xy_step_m``: the pose and its 26
    neighbours at 0 / +-``xy_step_m`` in x and y and 0 / +-``yaw_step_rad`` in heading (the
    valleys of the score run obliquely, in position and across position and heading: near a
    wall, turning by d theta moves the hits as a sideways step of range x d theta does). With
    the eight position moves and the two heading moves alone, candidates stopped 4-5 cm and
    4 deg from the truth: oracle method failures on the tuning sets (generated homes
    4711-4750, 40 R2V plans other than the reported ones) near walls 16 -> 11 and 15 -> 12, in
    doorways 18 -> 18 and 20 -> 17 of 1000. Repeated (at most ``repeats`` times) while some
    candidate moves, then both steps halved (``LocalizerConf.refine_converge_repeats``). A
    move must lower the score by more than ``rtol`` times the score (a relative tolerance).

    The stages of ``refine_candidates`` end at a fixed step, where the scores of the candidates
    differ by how close each ended to its own optimum: between the truth and a near-twin of it
    in another room (look-alike rooms, or a camera by a wall, where rays graze the wall), that
    leftover decides. Converged, they differ by how well each pose explains the rays. Moves
    only where the score drops; returns (poses, scores). ``weights``: as ``ray_scores``'."""
    base = np.asarray(poses, dtype=np.float64).copy()
    best = np.asarray(scores, dtype=np.float64).copy()
    lab = np.asarray(labels_pred)
    step, yaw = float(xy_step_m), float(yaw_step_rad)
    while base.shape[0] and step >= min_xy_step_m:
        # the 26 neighbours in (x, y, heading): a step in heading with one in position too
        g = np.stack(np.meshgrid((-step, 0.0, step), (-step, 0.0, step), (-yaw, 0.0, yaw), indexing="ij"), -1)
        off = g.reshape(-1, 3)[np.any(g.reshape(-1, 3) != 0, axis=1)]
        # Each repeat casts only the candidates that moved in the last one: the others would
        # score the same neighbours again (their own score is known).
        active = np.arange(base.shape[0])
        for _ in range(max(1, repeats)):
            cand = base[active, None, :] + off[None, :, :]
            flat = cand.reshape(-1, 3)
            hits = caster.cast(flat[:, :2], flat[:, 2:3] + angles_rad[None, :])
            score = ray_scores(depth_pred, lab, hits.depth, hits.cls, alpha, weights).reshape(cand.shape[:2])
            rows = np.arange(active.size)
            m = np.argmin(score, axis=1)
            better = score[rows, m] < best[active] * (1.0 - rtol)  # no move without a gain
            if not better.any():
                break
            active = active[better]
            base[active] = cand[rows, m][better]
            best[active] = score[rows, m][better]
        step, yaw = step / 2, yaw / 2
    base[:, 2] = wrap_angle(base[:, 2])
    return base, best
