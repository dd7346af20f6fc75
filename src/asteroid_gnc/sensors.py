"""Stabilized seeker (two angles + LIDAR range) and the attitude / rate sensors (paper Table 5).

The seeker platform frame S is fixed in N: it is the spacecraft body frame at the start of the
manoeuvre (before the open-loop burn), boresight along -Z_S. With the line of sight
lambda_S = C_SN C_NA (r_site - r_A) / |.|  (Eq. seeker1), the angles are
theta_u = arcsin(lambda_S . x_S), theta_v = arcsin(lambda_S . y_S)  (Eqs. seeker3, seeker4).

Distortions, drawn per episode: theta_meas = theta (1 + a_bias) + N(0, a_sigma^2);
range_meas = |r_site - r| (1 + r_bias); dq_meas = dq (1 + q_bias) element-wise;
w_meas = w_B (1 + w_bias) element-wise.

Rates (our choice, documented): the angle rates and the closing velocity are finite differences of
consecutive *measurements* over the guidance period (the paper's "filtering r"), so the angle noise
and the range bias propagate into them as they would on a real seeker without Doppler.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .physics import quaternion as quat
from .physics import vec
from .scenario import box_muller


class SeekerTruth(NamedTuple):
    theta_u: jax.Array  # [rad]
    theta_v: jax.Array  # [rad]
    range_m: jax.Array  # |r_site - r| [m]
    in_front: jax.Array  # bool: target on the boresight side of the platform
    los_S: jax.Array  # (3,) unit line of sight in S


def seeker_truth(r_A: jax.Array, q_AN: jax.Array, site_A: jax.Array, dcm_SN: jax.Array) -> SeekerTruth:
    """Ground-truth seeker geometry (no distortion)."""
    r_TM_N = vec.matvec(quat.to_dcm(q_AN), site_A - r_A)
    r_TM_S = vec.matvec(dcm_SN, r_TM_N)
    rng = vec.norm(r_TM_S)
    lam = r_TM_S / jnp.maximum(rng, 1e-9)
    return SeekerTruth(
        theta_u=jnp.arcsin(jnp.clip(lam[..., 0], -1.0, 1.0)),
        theta_v=jnp.arcsin(jnp.clip(lam[..., 1], -1.0, 1.0)),
        range_m=rng,
        in_front=lam[..., 2] < 0.0,
        los_S=lam,
    )


def gaussian_pair(key: jax.Array, dtype: jnp.dtype) -> tuple[jax.Array, jax.Array]:
    """Two independent N(0, 1) draws by Box-Muller from one uniform draw (one threefry call)."""
    u = jax.random.uniform(key, (2,), dtype=dtype)
    return box_muller(u[0], u[1])


def measure_seeker(
    key: jax.Array | None,
    truth: SeekerTruth,
    a_bias: jax.Array,
    r_bias: jax.Array,
    angle_noise_rad: float,
    noise: tuple[jax.Array, jax.Array] | None = None,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Measured (theta_u, theta_v, range) with bias and Gaussian angle noise.

    ``noise``: optional pair of N(0, 1) draws to use instead of drawing from ``key``.
    """
    n = noise if noise is not None else gaussian_pair(key, truth.theta_u.dtype)
    n = (n[0] * angle_noise_rad, n[1] * angle_noise_rad)
    return (
        truth.theta_u * (1.0 + a_bias) + n[0],
        truth.theta_v * (1.0 + a_bias) + n[1],
        truth.range_m * (1.0 + r_bias),
    )


def attitude_change(q_BN: jax.Array, q_BN0: jax.Array) -> jax.Array:
    """dq = q_BN0^* (x) q_BN: attitude of the body relative to its attitude at the start (= S)."""
    return quat.multiply(quat.conjugate(q_BN0), q_BN)


def measure_attitude(
    q_BN: jax.Array, q_BN0: jax.Array, w_B: jax.Array, q_bias: jax.Array, w_bias: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Biased attitude change dq (4,) and body rate (3,) [rad/s]."""
    return attitude_change(q_BN, q_BN0) * (1.0 + q_bias), w_B * (1.0 + w_bias)
