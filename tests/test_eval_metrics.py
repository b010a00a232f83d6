"""eval.metrics: success over the last frames, RMSE, convergence and reconvergence, on hand-built
trajectories whose answers are known."""

from __future__ import annotations

import numpy as np
import pytest

from semtrack.eval.metrics import converge_frame, reconverge_frames, summarize, walk_metrics


def _walk(offsets, yaw_est=None, yaw_gt=None):
    """(est, gt): ground truth along a line, estimates shifted by ``offsets`` ((T, 2) metres)."""
    offsets = np.asarray(offsets, float)
    t = len(offsets)
    gt = np.zeros((t, 3))
    gt[:, 0] = np.arange(t) * 0.5
    if yaw_gt is not None:
        gt[:, 2] = yaw_gt
    est = gt.copy()
    est[:, :2] += offsets
    if yaw_est is not None:
        est[:, 2] = yaw_est
    return est, gt


def test_success_counts_only_the_last_ten_frames_and_is_strict():
    # 5 frames lost far away, then 10 frames within 0.25 m except one at exactly 0.5 m
    tail = [0.25] * 10
    tail[6] = 0.5
    est, gt = _walk([[5.0, 0.0]] * 5 + [[e, 0.0] for e in tail])
    m = walk_metrics(est, gt)
    assert m["num_frames"] == 15
    # the early 5 m errors are outside the window; 0.5 m is not "< 0.5 m"
    assert (m["success_1m"], m["success_0.5m"], m["success_0.3m"], m["success_0.2m"]) == (True, False, False, False)
    # one more frame in the window sees the 5 m error
    assert walk_metrics(est, gt, last=11)["success_1m"] is False
    # a 1 m error at the very last frame fails success@1m
    est2 = est.copy()
    est2[-1, 0] += 0.75
    assert walk_metrics(est2, gt)["success_1m"] is False
    m6 = walk_metrics(est, gt, thresholds=(0.6,))
    assert [k for k in m6 if k.startswith("success")] == ["success_0.6m"] and m6["success_0.6m"] is True


def test_rmse_last_and_ate_use_planar_errors():
    # 5 frames 2 m off in x, then 10 frames off by (0.3, 0.4): a 0.5 m error
    est, gt = _walk([[2.0, 0.0]] * 5 + [[0.3, 0.4]] * 10)
    m = walk_metrics(est, gt)
    assert m["rmse_last_m"] == pytest.approx(0.5)
    assert m["ate_rmse_m"] == pytest.approx(np.sqrt((5 * 4.0 + 10 * 0.25) / 15))
    # a mix in the tail: RMSE, not the mean error
    est, gt = _walk([[0.0, 0.0]] * 5 + [[0.3, 0.0], [0.0, 0.9]] * 5)
    assert walk_metrics(est, gt)["rmse_last_m"] == pytest.approx(np.sqrt((0.09 + 0.81) / 2))


def test_within_1m_30deg_wraps_headings():
    # 4 frames: good; heading off by 2 deg across +-pi; heading off by 40 deg; position off by 1.2 m
    yaw_gt = np.deg2rad([10.0, 179.0, 0.0, 0.0])
    yaw_est = np.deg2rad([12.0, -179.0, 40.0, 0.0])
    est, gt = _walk([[0.1, 0.0], [0.1, 0.0], [0.1, 0.0], [1.2, 0.0]], yaw_est, yaw_gt)
    assert walk_metrics(est, gt)["within_1m_30deg"] == pytest.approx(0.5)


def test_converge_frame():
    assert converge_frame(np.array([2.0, 0.5, 0.5, 1.5, 0.2, 0.2])) == 4  # after the last bad frame
    assert converge_frame(np.array([0.1, 1.0, 0.1])) == 2  # an error of exactly 1 m is not converged
    assert converge_frame(np.array([0.1, 0.2])) == 0
    assert converge_frame(np.array([0.1, 0.2, 3.0])) == 3  # never: the walk's length
    assert converge_frame(np.array([0.4, 0.6, 0.2]), threshold_m=0.5) == 2
    est, gt = _walk([[3.0, 0.0], [0.2, 0.0], [1.5, 0.0]] + [[0.1, 0.0]] * 12)
    assert walk_metrics(est, gt)["converge_frame"] == 3


def test_reconverge_frames_counts_from_the_kidnap():
    err = np.array([0.1] * 5 + [5.0, 4.0, 0.5, 2.0, 0.3, 0.3])
    assert reconverge_frames(err, 5) == 4  # frames 5..8 after the kidnap are bad or relapse
    assert reconverge_frames(err, 9) == 0  # already below the threshold from the kidnap frame on
    assert reconverge_frames(err, 5, threshold_m=0.4) == 4
    assert reconverge_frames(err, 5, threshold_m=0.3) is None  # 0.3 is not below 0.3
    assert reconverge_frames(np.append(err, 1.0), 5) is None  # bad at the end: never
    # errors before the kidnap do not count
    assert reconverge_frames(np.array([9.0, 9.0, 0.1, 0.2]), 2) == 0


def test_summarize_averages_walks_and_weights_frames():
    good = walk_metrics(*_walk([[0.1, 0.0]] * 10))  # success everywhere, rmse 0.1
    bad = walk_metrics(*_walk([[0.0, 0.0]] * 20 + [[2.0, 0.0]] * 10))  # fails, rmse 2, 2/3 within
    s = summarize([good, bad])
    assert s["success_1m"] == 0.5 and s["success_0.2m"] == 0.5
    assert s["rmse_last10_succeeded_m"] == pytest.approx(0.1)  # only the walk that succeeded at 1 m
    assert s["rmse_last10_all_m"] == pytest.approx((0.1 + 2.0) / 2)
    assert s["converge_frames_median"] == pytest.approx((0 + 30) / 2)
    assert s["frames_within_1m_30deg"] == pytest.approx((10 + 20) / 40)  # per frame, not per walk
    assert summarize([bad])["rmse_last10_succeeded_m"] is None
    assert summarize([]) == {}
