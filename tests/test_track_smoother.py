"""semtrack.track.smoother: GTSAM smoothing lowers trajectory error, keeps the filter's converged end,
iSAM2 gives the batch answer, input errors."""

from __future__ import annotations

import numpy as np
import pytest

from builders import rmse_xy
from semtrack.errors import TrackingError
from semtrack.geometry import between, compose
from semtrack.track.smoother import IncrementalSmoother, smooth_batch


def _synthetic_run(T=150, seed=0, outliers=15):
    rng = np.random.default_rng(seed)
    gt = np.zeros((T, 3))
    for i in range(1, T):
        gt[i] = compose(gt[i - 1], [0.6, 0, rng.normal(0, 0.15)])
    odo = [between(gt[i - 1], gt[i]) + rng.normal(0, [0.01, 0.01, 0.005]) for i in range(1, T)]
    est = gt + rng.normal(0, [0.15, 0.15, 0.05], (T, 3))
    est[rng.choice(T, outliers, replace=False), :2] += rng.normal(0, 4, (outliers, 2))
    covs = np.tile(np.diag([0.15**2, 0.15**2, 0.05**2]), (T, 1, 1))
    return gt, est, covs, odo


def test_smoother_lowers_trajectory_error():
    gt, est, covs, odo = _synthetic_run()
    sm = smooth_batch(est, covs, odo)
    assert rmse_xy(sm, gt) < 0.1 < rmse_xy(est, gt) / 5
    # Missing priors (NaN rows) and a missing odometry link are allowed.
    est2 = est.copy()
    est2[10:20] = np.nan
    odo2 = list(odo)
    odo2[50] = None
    assert rmse_xy(smooth_batch(est2, covs, odo2), gt) < 0.15


def test_smoother_keeps_the_filters_converged_end():
    """A filter that followed a look-alike place for most of the run and then switched to the
    true one: the smoother must not drag the converged end into the wrong mode, and a teleport
    the odometry did not see (a kidnap) must not bend either side."""
    gt, est, covs, odo = _synthetic_run(T=100, seed=2, outliers=0)
    wrong = est.copy()
    wrong[:60, :2] += [5.0, 0.0]  # consistent wrong mode, then the switch at frame 60
    sm = smooth_batch(wrong, covs, odo)
    assert np.hypot(*(sm[-1, :2] - gt[-1, :2])) < 0.2
    assert rmse_xy(sm[60:], gt[60:]) < 0.1
    kid = gt.copy()
    kid[50:, :2] += [4.0, 3.0]  # teleported at 50
    est_k = kid + np.random.default_rng(3).normal(0, [0.1, 0.1, 0.03], kid.shape)
    sm = smooth_batch(est_k, covs, odo)
    assert rmse_xy(sm[:45], kid[:45]) < 0.1 and rmse_xy(sm[55:], kid[55:]) < 0.1


def test_isam2_gives_the_batch_answer():
    gt, est, covs, odo = _synthetic_run(T=100, seed=1)
    batch = smooth_batch(est, covs, odo)
    inc = IncrementalSmoother()
    for i in range(len(est)):
        inc.update(est[i], covs[i], odo[i - 1] if i else None)
    np.testing.assert_allclose(inc.estimates(extra_iterations=5), batch, atol=0.02)
    lag = IncrementalSmoother({"lag_frames": 10})
    for i in range(len(est)):
        lag.update(est[i], covs[i], odo[i - 1] if i else None)
    assert rmse_xy(lag.estimates(), gt) < 0.1


def test_smoother_input_errors():
    with pytest.raises(TrackingError, match="odometry increments"):
        smooth_batch(np.zeros((5, 3)), np.tile(np.eye(3), (5, 1, 1)), [np.zeros(3)] * 3)
