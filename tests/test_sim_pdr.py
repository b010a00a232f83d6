"""semtrack.sim.pdr: steps, Weinberg step length, heading from the rotation vector, odometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semtrack.errors import TrackingError
from semtrack.sim.pdr import GRAVITY_MPS2, PdrConf, detect_steps, device_heading, frames_odometry, pdr_track


def _walk(seconds: float = 20.0, cadence_hz: float = 1.8, amp: float = 2.0, rate: float = 50.0, seed: int = 0):
    t = np.arange(0, seconds, 1 / rate)
    rng = np.random.default_rng(seed)
    z = GRAVITY_MPS2 + amp * np.sin(2 * np.pi * cadence_hz * t) + rng.normal(0, 0.15, len(t))
    return t, np.column_stack([rng.normal(0, 0.1, len(t)), rng.normal(0, 0.1, len(t)), z])


def _rv(yaw: np.ndarray) -> np.ndarray:
    """Rotation vectors of a phone lying flat whose top (+y) points at ``yaw`` (CCW from East)."""
    rot = np.remainder(yaw - np.pi / 2 + np.pi, 2 * np.pi) - np.pi  # device +y at yaw; w = cos(rot / 2) >= 0
    return np.column_stack([np.zeros_like(rot), np.zeros_like(rot), np.sin(rot / 2)])


def test_one_step_per_cadence_period_and_weinberg_length():
    t, acc = _walk()
    steps = detect_steps(t, acc)
    assert abs(len(steps.t_s) - 20 * 1.8) <= 2
    assert np.diff(steps.t_s).min() >= PdrConf().min_step_interval_s
    k = PdrConf().weinberg_k
    assert np.median(steps.length_m) == pytest.approx(k * np.median(steps.range_mps2) ** 0.25, rel=1e-6)
    assert 0.5 < np.median(steps.length_m) < 0.8  # (4 m/s^2)^(1/4) * 0.4 ~ 0.57 m


def test_standing_still_is_no_step():
    t, acc = _walk(amp=0.0)
    assert len(detect_steps(t, acc).t_s) == 0


@pytest.mark.parametrize("yaw", [0.0, 1.0, -2.5, math.pi / 2])
def test_heading_is_the_phone_top_ccw_from_east(yaw):
    assert device_heading(_rv(np.full(3, yaw)))[0] == pytest.approx(yaw, abs=1e-9)


def test_track_walks_along_the_heading_and_odometry_composes_to_it():
    t, acc = _walk()
    yaw = np.where(t < 10, 0.0, np.pi / 2)
    track = pdr_track(t, acc, t, _rv(yaw), start_s=0.0, end_s=float(t[-1]))
    end = track.poses([t[-1]])[0]
    d = track.distance_m
    assert end[0] == pytest.approx(d / 2, rel=0.15) and end[1] == pytest.approx(d / 2, rel=0.15)
    frames = np.arange(0, t[-1], 0.2)
    odo = frames_odometry(track, frames)
    assert odo[0] is None and all(o is not None and o.cov is not None for o in odo[1:])
    assert sum(math.hypot(*o.delta[:2]) for o in odo[1:] if o is not None) == pytest.approx(d, rel=0.02)


def test_bad_samples_are_errors():
    t, acc = _walk()
    acc[5, 2] = np.nan
    with pytest.raises(TrackingError, match="NaN"):
        detect_steps(t, acc)
    with pytest.raises(TrackingError, match="band_hz"):
        PdrConf(band_hz=(2.0, 1.0))
