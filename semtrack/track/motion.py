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

from dataclasses import dataclass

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
    p = np.asarray(poses, dtype=np.float64)
    n = p.shape[0]
    rot1, trans, rot2 = (float(v) for v in decompose(delta))
    s_r1, s_t, s_r2 = motion_sigmas(delta, conf)
    r1 = rot1 + rng.standard_normal(n) * s_r1
    t = trans + rng.standard_normal(n) * s_t
    r2 = rot2 + rng.standard_normal(n) * s_r2
    yaw = p[:, 2]
    out = np.empty_like(p)
    out[:, 0] = p[:, 0] + t * np.cos(yaw + r1)
    out[:, 1] = p[:, 1] + t * np.sin(yaw + r1)
    out[:, 2] = yaw + r1 + r2
    # Floors: isotropic jitter so that particles never collapse onto one pose.
    out[:, :2] += rng.standard_normal((n, 2)) * conf.min_sigma_xy
    out[:, 2] += rng.standard_normal(n) * conf.min_sigma_yaw
    if cov is not None and conf.use_odometry_cov:
        c = np.asarray(cov, dtype=np.float64)
        noise = rng.multivariate_normal(np.zeros(3), c, size=n, method="cholesky" if _is_pd(c) else "eigh")
        cy, sy = np.cos(yaw), np.sin(yaw)
        out[:, 0] += cy * noise[:, 0] - sy * noise[:, 1]
        out[:, 1] += sy * noise[:, 0] + cy * noise[:, 1]
        out[:, 2] += noise[:, 2]
    out[:, 2] = wrap_angle(out[:, 2])
    return out


def _is_pd(c: np.ndarray) -> bool:
    try:
        np.linalg.cholesky(c)
        return True
    except np.linalg.LinAlgError:
        return False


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
