"""On-board navigation for the concept of operations: the virtual seeker and the platform re-alignment.

The paper's "Concept of Operations" (AAS 19-628, Sec. CONOPS) lets the same policy navigate to any
location given in a beacon-centred frame: from the seeker angles, the range and the stabilized
platform's attitude the spacecraft knows where it is relative to the beacon, and it "simulates the
measurement from a virtual seeker locked onto the target". Here, with frames as in :mod:`.sensors`
(N inertial, A asteroid, P the real seeker's platform, S the frame the policy's angles are taken in:
the body frame at the start of the manoeuvre, boresight -Z):

* the spacecraft relative to the beacon, from the real seeker (Eq. seeker1 inverted):
  p_N = -rho_meas C_NP lambda_P(theta_u, theta_v), lambda_P = (sin theta_u, sin theta_v,
  -sqrt(1 - sin^2 theta_u - sin^2 theta_v));
* the target relative to the beacon, from the site map (exact, fixed in A) and the asteroid attitude
  the mothership uploaded: o_N = C_NA R(phi) o_A, where R(phi) is the rotation by the knowledge error
  phi = phi_0 + epsilon t omega_A (an attitude error phi_0 at the upload, a relative spin-rate error
  epsilon that grows it about the spin axis: first order in epsilon);
* the virtual line of sight L_N = o_N - p_N; the virtual seeker's angles are those of L in S
  (theta = arcsin(L_S . x_S / |L|), arcsin(L_S . y_S / |L|)) and its range |L|.

With zero noise, biases and knowledge error, L_N = C_NA (r_site + o_A - r_A) exactly (tests).
Ground truth enters only through the simulated measurements.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .physics import quaternion as quat
from .physics import vec


class VirtualSeeker(NamedTuple):
    theta_u: jax.Array  # [rad], in S
    theta_v: jax.Array  # [rad], in S
    range_m: jax.Array  # |L| [m]
    los_N: jax.Array  # (3,) L_N [m] (not normalized)


def rotate(phi: jax.Array, v: jax.Array) -> jax.Array:
    """v rotated by the rotation vector phi [rad] (Rodrigues):
    v + sinc(|phi|) phi x v + (1 - cos|phi|)/|phi|^2 phi x (phi x v); smooth at phi = 0."""
    th = jnp.sqrt(vec.dot(phi, phi))
    s1 = jnp.sinc(th / jnp.pi)  # sin(th)/th
    s2 = 0.5 * jnp.sinc(th / (2.0 * jnp.pi)) ** 2  # (1 - cos th)/th^2
    c1 = vec.cross(phi, v)
    return v + s1[..., None] * c1 + s2[..., None] * vec.cross(phi, c1)


def navigation_floor_m(
    att_err_A: jax.Array,
    target_rel_A: jax.Array,
    r_bias: jax.Array,
    a_bias: jax.Array | None = None,
    dcm_AP: jax.Array | None = None,
    iterations: int = 12,
) -> jax.Array:
    """Miss [m] that the virtual seeker's own errors put under any policy (per episode, batched).

    o = ``target_rel_A``, the target relative to the beacon in A [m]; phi_0 = ``att_err_A``, the
    uploaded asteroid attitude error [rad]; b = ``r_bias``, the LIDAR range bias. The spacecraft at p
    (relative to the beacon, in A) estimates p_est(p) from the real seeker and flies until p_est equals
    the believed target R(phi_0) o; its miss is |p* - o| at the solution p* of p_est(p*) = R(phi_0) o.

    Range bias alone (``a_bias`` None): p_est = (1 + b) p, so

        floor = | R(phi_0) o / (1 + b) - o |.

    With the angle bias a (angles off the platform boresight scaled by 1 + a) and the platform's
    attitude C_AP (``dcm_AP``, P -> A, e.g. at the end of the episode): the beacon's direction in P is
    l = C_PA (-p) / |p|, theta = arcsin(l_x), arcsin(l_y), and p_est = -(1 + b) |p| C_AP
    lambda(theta (1 + a)) (:func:`los_from_angles`); p* by the fixed-point iteration
    p <- p + R(phi_0) o - p_est(p) from R(phi_0) o / (1 + b) (a contraction of ratio ~ max(|a|, |b|)).
    Left out: the angle noise and the spin-rate error's growth of phi during the flight."""
    o_bel = rotate(att_err_A, target_rel_A)
    p = o_bel / (1.0 + r_bias)[..., None]
    if a_bias is not None:
        dcm_PA = jnp.swapaxes(dcm_AP, -1, -2)

        def estimate(p):
            rng = vec.norm(p)
            ell = vec.matvec(dcm_PA, -p) / jnp.maximum(rng, 1e-12)[..., None]
            k = (1.0 + a_bias)[..., None]
            th = jnp.arcsin(jnp.clip(ell[..., :2], -1.0, 1.0)) * k
            return -((1.0 + r_bias) * rng)[..., None] * vec.matvec(dcm_AP, los_from_angles(th[..., 0], th[..., 1]))

        for _ in range(iterations):
            p = p + o_bel - estimate(p)
    return vec.norm(p - target_rel_A)


def knowledge_error_A(phi0_A: jax.Array, spin_err: jax.Array, t_s: jax.Array, w_A: jax.Array) -> jax.Array:
    """Rotation vector [rad] of the believed asteroid attitude relative to the true one, in A:
    phi = phi_0 + epsilon t omega_A (upload attitude error, plus a relative spin-rate error epsilon
    accumulated over t seconds about the current spin axis; first order in epsilon)."""
    return phi0_A + (spin_err * t_s)[..., None] * w_A


def believed_offset_N(dcm_NA: jax.Array, phi_A: jax.Array, offset_A: jax.Array) -> jax.Array:
    """Target relative to the beacon [m] in N as the spacecraft believes it: C_NA R(phi) o_A."""
    return vec.matvec(dcm_NA, rotate(phi_A, offset_A))


def rotation_matrix(phi: jax.Array) -> jax.Array:
    """The matrix R(phi) of :func:`rotate` (columns: the rotated unit vectors)."""
    eye = jnp.eye(3, dtype=phi.dtype)
    return jnp.stack([rotate(phi, eye[i]) for i in range(3)], axis=-1)


def asteroid_carried_frame(
    dcm_S0N: jax.Array, dcm_NA: jax.Array, phi0_A: jax.Array | None = None, phi_A: jax.Array | None = None
) -> jax.Array:
    """C_SN(t) of a frame S fixed in the asteroid: S0 (C_S0N, its attitude at t = 0, where A = N)
    turned along by the asteroid's rotation since then. True: C_SN = C_S0N C_AN(t). As believed on
    board (the uploaded attitude, wrong by the knowledge error phi(t), phi(0) = phi_0; A -> N believed
    as C_NA R(phi)): C_SN = C_S0N R(phi_0) R(phi)^T C_AN(t). Holding the line of sight still in this
    frame holds it still in the asteroid: the approach is a straight line in A."""
    dcm_AN = jnp.swapaxes(dcm_NA, -1, -2)
    if phi_A is None:
        return dcm_S0N @ dcm_AN
    return dcm_S0N @ rotation_matrix(phi0_A) @ jnp.swapaxes(rotation_matrix(phi_A), -1, -2) @ dcm_AN


def los_from_angles(theta_u: jax.Array, theta_v: jax.Array) -> jax.Array:
    """Unit line of sight in the seeker's frame from its two angles (Eqs. seeker3-4 inverted),
    on the boresight side (-Z); the square root is clipped at 0 for angle pairs off the sphere."""
    su, sv = jnp.sin(theta_u), jnp.sin(theta_v)
    sz = -jnp.sqrt(jnp.maximum(1.0 - su * su - sv * sv, 0.0))
    return jnp.stack([su, sv, sz], axis=-1)


def virtual_seeker(
    theta_u_P: jax.Array,
    theta_v_P: jax.Array,
    range_m: jax.Array,
    dcm_NP: jax.Array,
    offset_N: jax.Array,
    dcm_SN: jax.Array,
) -> VirtualSeeker:
    """Virtual seeker locked on the target: the real seeker's (measured) angles in P and range to the
    beacon, the platform attitude C_NP, the believed target offset o_N from the beacon, and the frame S
    its angles are taken in. L_N = o_N + rho C_NP lambda_P."""
    L_N = offset_N + range_m[..., None] * vec.matvec(dcm_NP, los_from_angles(theta_u_P, theta_v_P))
    return angles_of(L_N, dcm_SN)


def angles_of(L_N: jax.Array, dcm_SN: jax.Array) -> VirtualSeeker:
    """Seeker angles [rad] of the vector L_N taken in frame S, and its length [m]."""
    rng = vec.norm(L_N)
    lam = vec.matvec(dcm_SN, L_N) / jnp.maximum(rng, 1e-9)[..., None]
    return VirtualSeeker(
        theta_u=jnp.arcsin(jnp.clip(lam[..., 0], -1.0, 1.0)),
        theta_v=jnp.arcsin(jnp.clip(lam[..., 1], -1.0, 1.0)),
        range_m=rng,
        los_N=L_N,
    )


def realigned_platform(q_PN: jax.Array, los_N: jax.Array) -> jax.Array:
    """Platform attitude q_PN turned by the smallest rotation that puts its boresight (-Z_P) on the
    unit direction ``los_N``; the roll about the boresight follows from that rotation."""
    dcm_NP = quat.to_dcm(q_PN)
    b = -dcm_NP[..., :, 2]
    u = los_N / jnp.maximum(vec.norm(los_N), 1e-12)[..., None]
    axis = vec.cross(b, u)
    s = vec.norm(axis)
    ang = jnp.arctan2(s, vec.dot(b, u))
    phi = axis * (ang / jnp.maximum(s, 1e-12))[..., None]
    cols = [rotate(phi, dcm_NP[..., :, i]) for i in range(3)]
    return quat.from_dcm(jnp.stack(cols, axis=-1))
