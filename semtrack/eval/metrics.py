"""Sequential tracking metrics (F3Loc's, plus full-trajectory and convergence measures).

All errors are unaligned, in the map frame (aligning trajectories would hide global errors).
Per walk, from estimates (T, 3) and ground truth (T, 3):

* success@r: every one of the last ``last`` (10) frames has position error < r metres (F3Loc);
* rmse_last: RMSE of the position error over those frames;
* ate_rmse: RMSE of the position error over the whole walk;
* converge_frame: the first frame from which the error stays below 1 m to the end (T if never);
* within: the fraction of frames with error < 1 m and heading error < 30 deg.

``summarize`` aggregates walks: success rates, RMSE over the last frames averaged over the walks
that succeeded at 1 m and over all walks, mean ATE RMSE, median frames to converge, and the
fraction of all frames within 1 m and 30 deg.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..geometry import angle_diff

SUCCESS_THRESHOLDS_M = (1.0, 0.5, 0.3, 0.2)
LAST_FRAMES = 10


def position_errors(est: ArrayLike, gt: ArrayLike) -> np.ndarray:
    """(T,) Euclidean position errors, metres."""
    est, gt = np.asarray(est, dtype=np.float64), np.asarray(gt, dtype=np.float64)
    return np.hypot(est[:, 0] - gt[:, 0], est[:, 1] - gt[:, 1])


def heading_errors_deg(est: ArrayLike, gt: ArrayLike) -> np.ndarray:
    """(T,) absolute heading errors, degrees."""
    return np.degrees(np.abs(angle_diff(np.asarray(est)[:, 2], np.asarray(gt)[:, 2])))


def converge_frame(err_m: ArrayLike, threshold_m: float = 1.0) -> int:
    """First frame from which every error is below ``threshold_m`` (len(err) if none)."""
    bad = np.flatnonzero(np.asarray(err_m) >= threshold_m)
    return 0 if len(bad) == 0 else int(bad[-1] + 1)


def walk_metrics(
    est: ArrayLike, gt: ArrayLike, last: int = LAST_FRAMES, thresholds: Sequence[float] = SUCCESS_THRESHOLDS_M
) -> dict[str, bool | int | float]:
    """Metrics of one walk (see the module docstring)."""
    err = position_errors(est, gt)
    herr = heading_errors_deg(est, gt)
    tail = err[-last:]
    out: dict[str, bool | int | float] = {f"success_{_fmt(r)}m": bool(np.all(tail < r)) for r in thresholds}
    out["rmse_last_m"] = float(np.sqrt(np.mean(tail**2)))
    out["ate_rmse_m"] = float(np.sqrt(np.mean(err**2)))
    out["converge_frame"] = converge_frame(err)
    out["within_1m_30deg"] = float(np.mean((err < 1.0) & (herr < 30.0)))
    out["num_frames"] = int(len(err))
    return out


def summarize(walks: list[dict], thresholds: Sequence[float] = SUCCESS_THRESHOLDS_M) -> dict[str, float | None]:
    """Aggregate per-walk metrics into the table row of one method (keys as ``--json`` writes)."""
    if not walks:
        return {}
    out: dict[str, float | None] = {
        f"success_{_fmt(r)}m": float(np.mean([w[f"success_{_fmt(r)}m"] for w in walks])) for r in thresholds
    }
    ok = [w["rmse_last_m"] for w in walks if w["success_1m"]]
    out["rmse_last10_succeeded_m"] = float(np.mean(ok)) if ok else None
    out["rmse_last10_all_m"] = float(np.mean([w["rmse_last_m"] for w in walks]))
    out["ate_rmse_m"] = float(np.mean([w["ate_rmse_m"] for w in walks]))
    out["converge_frames_median"] = float(np.median([w["converge_frame"] for w in walks]))
    n = np.array([w["num_frames"] for w in walks], float)
    out["frames_within_1m_30deg"] = float(np.sum([w["within_1m_30deg"] * k for w, k in zip(walks, n)]) / n.sum())
    return out


def reconverge_frames(err_m: ArrayLike, kidnap_frame: int, threshold_m: float = 1.0) -> int | None:
    """Frames after a kidnap until the error stays below ``threshold_m`` to the end of the walk
    (None if it never does)."""
    err = np.asarray(err_m)[kidnap_frame:]
    f = converge_frame(err, threshold_m)
    return None if f >= len(err) else f


def _fmt(r: float) -> str:
    return f"{r:g}" if not math.isclose(r, round(r)) else f"{int(round(r))}"
