"""Odometry motion models: AMCL's sampled (rot1, trans, rot2) model for particles and the
Gaussian diffusion that the histogram filter applies after its rigid shift.

AMCL's odometry model (Thrun, Burgard & Fox, *Probabilistic Robotics*, table 5.6; nav2_amcl
``DifferentialMotionModel``): a relative motion (dx, dy, dyaw) is decomposed into a rotation
towards the direction of travel ``rot1``, a translation ``trans`` and a final rotation ``rot2``.
Each is perturbed by zero-mean Gaussian noise with

* rotations:   std = sqrt(alpha1 * rot^2 + alpha2 * trans^2)
* translation: std = sqrt(alpha3 * trans^2 + alpha4 * (rot1^2 + rot2^2))

As in nav2, the rotations that enter the noise are the smaller of the angles to forward and to
backward travel, so that walking backwards (rot1 ~ pi) is not treated as a huge
turn. Defaults are scaled for a phone's visual-inertial odometry (about 2 % of distance, see
``semtrack.sim.odometry``), not for wheel odometry (AMCL's 0.2): the filter's noise is set a few
times wider than the simulated drift, so that it covers heading-bin and sub-cell discretisation too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike

from ..geometry import wrap_angle


@dataclass(frozen=True)
class MotionConf:
    """Noise of the odometry motion model (per step).

    :param alpha1: rotation variance per squared rotation (rad^2 / rad^2).
    :param alpha2: rotation variance per squared translation (rad^2 / m^2).
    :param alpha3: translation variance per squared translation (m^2 / m^2).
    :param alpha4: translation variance per squared rotation (m^2 / rad^2).
    :param min_sigma_xy: translation noise floor per step, metres (keeps particles diverse
        when standing still).
    :param min_sigma_yaw: rotation noise floor per step, radians.
    :param use_odometry_cov: add the covariance an ``Odometry`` carries, if any, to the model's.
    """

    alpha1: float = 0.01
    alpha2: float = 0.0025
    alpha3: float = 0.01
    alpha4: float = 0.0025
    min_sigma_xy: float = 0.01
    min_sigma_yaw: float = 0.01
    use_odometry_cov: bool = True


def decompose(delta: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(..., 3) relative motions -> (rot1, trans, rot2), each (...,).

    Below 1 cm of translation rot1 = 0 (the direction of travel is undefined), as in AMCL."""
    d = np.asarray(delta, dtype=np.float64)
    trans = np.hypot(d[..., 0], d[..., 1])
    rot1 = np.where(trans < 0.01, 0.0, np.arctan2(d[..., 1], d[..., 0]))
    rot2 = wrap_angle(d[..., 2] - rot1)
    return rot1, trans, rot2


def compose_motion(rot1: ArrayLike, trans: ArrayLike, rot2: ArrayLike) -> np.ndarray:
    """Inverse of ``decompose``: (rot1, trans, rot2) -> (..., 3) relative motion."""
    r1, t, r2 = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (rot1, trans, rot2)))
    return np.stack([t * np.cos(r1), t * np.sin(r1), wrap_angle(r1 + r2)], axis=-1)


def motion_sigmas(delta: ArrayLike, conf: MotionConf) -> tuple[float, float, float]:
    """Standard deviations (sigma_rot1, sigma_trans, sigma_rot2) of the AMCL model for one motion."""
    rot1, trans, rot2 = (float(v) for v in decompose(delta))
    # Forward or backward travel (nav2's rule, for both rotations).
    r1 = min(abs(float(wrap_angle(rot1))), abs(float(wrap_angle(rot1 - np.pi))))
    r2 = min(abs(float(wrap_angle(rot2))), abs(float(wrap_angle(rot2 - np.pi))))
    s_r1 = np.sqrt(conf.alpha1 * r1 * r1 + conf.alpha2 * trans * trans)
    s_t = np.sqrt(conf.alpha3 * trans * trans + conf.alpha4 * (r1 * r1 + r2 * r2))
    s_r2 = np.sqrt(conf.alpha1 * r2 * r2 + conf.alpha2 * trans * trans)
    return float(s_r1), float(s_t), float(s_r2)


def sample_motion(
    poses: ArrayLike, delta: ArrayLike, conf: MotionConf, rng: np.random.Generator, cov: ArrayLike | None = None
) -> np.ndarray:
    """Move particles ``poses`` (N, 3) by the odometry ``delta`` (3,) (in each particle's own
    frame) with AMCL noise; returns new (N, 3) poses (the input is not modified).

    :param cov: optional (3, 3) odometry covariance (dx, dy, dyaw); with
        ``conf.use_odometry_cov`` its Gaussian noise is added on top of the AMCL noise.
    """
    p = np.ascontiguousarray(poses, dtype=np.float64)
    n = p.shape[0]
    rot1, trans, rot2 = (float(v) for v in decompose(delta))
    s_r1, s_t, s_r2 = motion_sigmas(delta, conf)
    # One draw for all: rot1, trans, rot2 noise (n each), the x-y jitter (n, 2), the yaw jitter
    # (a Generator's stream does not depend on how the draws are split into calls).
    z = rng.standard_normal(6 * n)
    out = np.empty_like(p)
    _move(p, z, rot1, trans, rot2, s_r1, s_t, s_r2, conf.min_sigma_xy, conf.min_sigma_yaw, out)
    if cov is not None and conf.use_odometry_cov:
        _add_odometry_noise(out, p[:, 2], cov, rng)
    out[:, 2] = wrap_angle(out[:, 2])
    return out


@numba.njit(cache=True)
def _move(
    p: np.ndarray,
    z: np.ndarray,
    rot1: float,
    trans: float,
    rot2: float,
    s_r1: float,
    s_t: float,
    s_r2: float,
    sigma_xy: float,
    sigma_yaw: float,
    out: np.ndarray,
) -> None:
    """The AMCL sample of every particle from its standard normals ``z`` (6 N: rot1, trans,
    rot2, x-y jitter pairs, yaw jitter), the floors' isotropic jitter included (so that
    particles never collapse onto one pose); yaw not wrapped."""
    n = p.shape[0]
    for q in range(n):
        r1 = rot1 + z[q] * s_r1
        t = trans + z[n + q] * s_t
        r2 = rot2 + z[2 * n + q] * s_r2
        yaw = p[q, 2]
        out[q, 0] = p[q, 0] + t * np.cos(yaw + r1) + z[3 * n + 2 * q] * sigma_xy
        out[q, 1] = p[q, 1] + t * np.sin(yaw + r1) + z[3 * n + 2 * q + 1] * sigma_xy
        out[q, 2] = yaw + r1 + r2 + z[5 * n + q] * sigma_yaw


def _add_odometry_noise(out: np.ndarray, yaw: np.ndarray, cov: ArrayLike, rng: np.random.Generator) -> None:
    """out (N, 3) += Gaussian odometry noise of covariance ``cov`` (dx, dy, dyaw in each
    particle's frame of heading ``yaw``), rotated into the world frame. The draws are
    ``rng.multivariate_normal``'s (Cholesky where ``cov`` is positive definite, else eigh),
    without its per-call overhead (checks and a factorisation, ~0.1 ms for 2,000 particles)."""
    c = np.asarray(cov, dtype=np.float64)
    n = out.shape[0]
    try:
        chol = np.linalg.cholesky(c)  # before any draw: a failure must not consume the stream
    except np.linalg.LinAlgError:
        noise = rng.multivariate_normal(np.zeros(3), c, size=n, method="eigh")
    else:
        noise = rng.standard_normal((n, 3)) @ chol.T
    cy, sy = np.cos(yaw), np.sin(yaw)
    out[:, 0] += cy * noise[:, 0] - sy * noise[:, 1]
    out[:, 1] += sy * noise[:, 0] + cy * noise[:, 1]
    out[:, 2] += noise[:, 2]


@dataclass(frozen=True)
class DiffusionConf:
    """Diffusion of the histogram filter per motion step (Gaussian, isotropic in x-y).

    sigma_xy^2  = sigma_xy0^2  + (k_trans * trans)^2 + (k_rot_xy * |rot|)^2
    sigma_yaw^2 = sigma_yaw0^2 + (k_yaw_rot * |rot|)^2 + (k_yaw_trans * trans)^2

    The lateral spread a heading bin of width w causes over a translation ``trans``
    (trans * w / sqrt(12)) is added too, since the shift moves a whole bin by its centre heading.

    :param sigma_xy0: metres per step, even standing still.
    :param sigma_yaw0: radians per step.
    :param k_trans: metres of spread per metre travelled.
    :param k_rot_xy: metres of spread per radian turned.
    :param k_yaw_rot: radians of spread per radian turned.
    :param k_yaw_trans: radians of spread per metre travelled (heading drift).
    :param bin_spread: add the heading-bin lateral spread above.
    """

    sigma_xy0: float = 0.03
    sigma_yaw0: float = 0.02
    k_trans: float = 0.08
    k_rot_xy: float = 0.02
    k_yaw_rot: float = 0.08
    k_yaw_trans: float = 0.03
    bin_spread: bool = True


def diffusion_sigmas(
    delta: ArrayLike, conf: DiffusionConf, heading_step_rad: float, cov: ArrayLike | None = None
) -> tuple[float, float]:
    """(sigma_xy metres, sigma_yaw radians) of the histogram filter's diffusion for one motion.

    Grows with the motion without any cap: a 5 m jump gets a proportionally wider blur."""
    d = np.asarray(delta, dtype=np.float64)
    trans = float(np.hypot(d[0], d[1]))
    rot = abs(float(wrap_angle(d[2])))
    var_xy = conf.sigma_xy0**2 + (conf.k_trans * trans) ** 2 + (conf.k_rot_xy * rot) ** 2
    if conf.bin_spread:
        var_xy += (trans * heading_step_rad) ** 2 / 12.0
    var_yaw = conf.sigma_yaw0**2 + (conf.k_yaw_rot * rot) ** 2 + (conf.k_yaw_trans * trans) ** 2
    if cov is not None:
        c = np.asarray(cov, dtype=np.float64)
        var_xy += max(c[0, 0], c[1, 1])
        var_yaw += c[2, 2]
    return float(np.sqrt(var_xy)), float(np.sqrt(var_yaw))


@dataclass(frozen=True)
class DriftMotionConf:
    """Motion model of odometry-only tracking (no observation since ``Tracker.start_at``): the
    odometry's real error, so that with a map that adds no information the particles stay
    spread around dead reckoning as far as the odometry can actually be wrong, and no further.

    Odometry error is mostly *systematic* (Borenstein's UMBmark for wheels: a wrong wheel
    diameter scales every distance, a wrong wheel base every turn, unequal wheels bend every
    straight line; a pedestrian's step-length model is off by a constant factor for a given
    walker). AMCL's white per-step noise cannot represent that: its errors average out over
    steps, so a particle cloud that covers a 10 % scale error after 100 m is far too wide after
    10 m, and the cloud's width depends on the frame rate. Here every particle carries its own

    * translation scale ``s ~ N(1, scale_sigma^2)``,
    * rotation scale ``r ~ N(1, rot_scale_sigma^2)``,
    * curvature ``k ~ N(0, curvature_sigma^2)`` (radians of heading per metre travelled),

    drawn once and random-walking slowly (``state_walk`` x their prior std per sqrt(metre)), and a
    motion (trans, dyaw) moves it by ``s * trans`` along its heading rotated by half of the heading
    error ``e = (r - 1) * dyaw + k * s * trans + white``, then turns it by ``dyaw + e``. White noise
    is a random walk in the distance and angle travelled (variance proportional to them, so it
    does not depend on how finely a motion is split into frames): ``sigma_xy`` m per sqrt(m) and
    ``sigma_xy_rot`` m per sqrt(rad) along and across the motion, ``sigma_yaw`` rad per sqrt(m),
    ``sigma_yaw_rot`` rad per sqrt(rad), with
    small per-step floors that keep resampled duplicates apart. The odometry's own covariance,
    when it carries one and ``use_odometry_cov``, is added on top (its stated white error).

    Defaults: about twice the error of semtrack's own simulated phone odometry
    (``sim.odometry.DriftConf``: scale 1.2 %, heading 0.003 rad per sqrt(m), 1 % per radian
    turned) and within the usual figures for calibrated wheel odometry (UMBmark: 1-3 % of
    distance); a source known to be worse sets its own (``runs``: a phone's pedestrian dead
    reckoning gets its step-length model error as ``scale_sigma``).

    :param scale_sigma: std of the per-particle translation scale (fraction).
    :param rot_scale_sigma: std of the per-particle rotation scale (fraction).
    :param curvature_sigma: std of the per-particle curvature, rad per metre.
    :param state_walk: random walk of each state, in units of its std, per sqrt(metre) travelled.
    :param sigma_xy: white position noise along and across the motion, m per sqrt(m).
    :param sigma_yaw: white heading noise, rad per sqrt(m) travelled.
    :param sigma_yaw_rot: white heading noise, rad per sqrt(rad) turned.
    :param sigma_xy_rot: white position noise along and across, m per sqrt(rad) turned (AMCL's
        alpha4: turning makes the distance uncertain; a pedestrian's steps while turning on the
        spot are counted as walking forward).
    :param min_sigma_xy: position noise floor per step, metres.
    :param min_sigma_yaw: heading noise floor per step, radians.
    :param use_odometry_cov: add the covariance an ``Odometry`` carries.
    """

    scale_sigma: float = 0.03
    rot_scale_sigma: float = 0.02
    curvature_sigma: float = 0.003
    state_walk: float = 0.05
    sigma_xy: float = 0.01
    sigma_yaw: float = 0.006
    sigma_yaw_rot: float = 0.02
    sigma_xy_rot: float = 0.05
    min_sigma_xy: float = 0.003
    min_sigma_yaw: float = 0.002
    use_odometry_cov: bool = True


def drift_states(n: int, conf: DriftMotionConf, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) per-particle odometry error states (translation scale, rotation scale, curvature)
    drawn from ``conf``'s priors."""
    z = rng.standard_normal((n, 3))
    return np.column_stack(
        [1.0 + conf.scale_sigma * z[:, 0], 1.0 + conf.rot_scale_sigma * z[:, 1], conf.curvature_sigma * z[:, 2]]
    )


def sample_drift_motion(
    poses: ArrayLike,
    states: ArrayLike,
    delta: ArrayLike,
    conf: DriftMotionConf,
    rng: np.random.Generator,
    cov: ArrayLike | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Move particles ``poses`` (N, 3) with error ``states`` (N, 3) by the odometry ``delta`` (3,)
    (see ``DriftMotionConf``). Returns (new poses, new states); the inputs are not modified.

    With every noise and state spread zero the result is exact dead reckoning."""
    p = np.asarray(poses, dtype=np.float64)
    st = np.asarray(states, dtype=np.float64)
    d = np.asarray(delta, dtype=np.float64)
    n = p.shape[0]
    trans = float(np.hypot(d[0], d[1]))
    dyaw = float(wrap_angle(d[2]))
    heading = float(np.arctan2(d[1], d[0])) if trans > 0 else 0.0
    z = rng.standard_normal((n, 6))
    # The states' slow random walk (per sqrt(metre) travelled).
    if conf.state_walk > 0 and trans > 0:
        walk = conf.state_walk * np.sqrt(trans)
        st = st + walk * z[:, :3] * np.array([conf.scale_sigma, conf.rot_scale_sigma, conf.curvature_sigma])
    s, r, k = st[:, 0], st[:, 1], st[:, 2]
    t = s * trans
    sd_xy = math.sqrt(conf.sigma_xy**2 * trans + conf.sigma_xy_rot**2 * abs(dyaw) + conf.min_sigma_xy**2)
    sd_yaw = math.sqrt(conf.sigma_yaw**2 * trans + conf.sigma_yaw_rot**2 * abs(dyaw) + conf.min_sigma_yaw**2)
    e = (r - 1.0) * dyaw + k * t + sd_yaw * z[:, 3]
    direction = p[:, 2] + heading + 0.5 * e
    c, si = np.cos(direction), np.sin(direction)
    along, across = sd_xy * z[:, 4], sd_xy * z[:, 5]
    out = np.empty_like(p)
    out[:, 0] = p[:, 0] + (t + along) * c - across * si
    out[:, 1] = p[:, 1] + (t + along) * si + across * c
    out[:, 2] = p[:, 2] + dyaw + e
    if cov is not None and conf.use_odometry_cov:
        _add_odometry_noise(out, p[:, 2], cov, rng)
    out[:, 2] = wrap_angle(out[:, 2])
    return out, st
