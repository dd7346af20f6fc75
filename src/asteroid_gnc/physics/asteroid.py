"""Rotation of a tumbling, uniform-density ellipsoidal asteroid.

Moments of inertia of the homogeneous ellipsoid (semi-axes a, b, c on x, y, z), per unit mass:
J/M = 1/5 diag(b^2+c^2, a^2+c^2, a^2+b^2)  [m^2].

Two spin models:

* ``"torque_free"`` (default, physical): the asteroid rate w_A (asteroid frame) obeys Euler's
  torque-free equations  J dw/dt = -w x J w,  integrated with the spacecraft state. The initial rate
  has magnitude w0 and makes the nutation angle theta with the body x axis, the symmetry axis of the
  paper's a > b == c asteroids (J_y == J_z):  w_A(0) = w0 [cos th, sin th cos phi, sin th sin phi].
  For J_y == J_z this has the closed form w_x = const, (w_y, w_z) rotating at
  Omega = (J_t - J_x)/J_t w_x (see :func:`axisymmetric_rate`).
* ``"paper"``: the paper's Eqs. (wa_a-wa_f) after Sawai et al. 2002, which assume symmetry about z
  (J_x == J_y) although the paper's asteroids are symmetric about x:
  w = w0 [sin th cos(wn t + phi), sin th sin(wn t + phi), cos th], wn = sigma w0 cos th,
  sigma = (J_z - J_x)/J_x. Kept for reproduction; it is not a solution of Euler's equations here.
"""

import jax.numpy as jnp


def inertia_per_mass(axes):
    """Principal moments J/M [m^2] of a homogeneous ellipsoid with semi-axes (a, b, c) [m]."""
    a2, b2, c2 = axes[..., 0] ** 2, axes[..., 1] ** 2, axes[..., 2] ** 2
    return 0.2 * jnp.stack([b2 + c2, a2 + c2, a2 + b2], axis=-1)


def initial_rate_torque_free(omega0, nutation, phase):
    """w_A(0) [rad/s] at nutation ``nutation`` [rad] from the body x (symmetry) axis, phase [rad]."""
    return omega0[..., None] * jnp.stack(
        [jnp.cos(nutation), jnp.sin(nutation) * jnp.cos(phase), jnp.sin(nutation) * jnp.sin(phase)], axis=-1
    )


def euler_torque_free(w, j_diag):
    """dw/dt [rad/s^2] of a torque-free rigid body with principal moments ``j_diag`` (any scale)."""
    jx, jy, jz = j_diag[..., 0], j_diag[..., 1], j_diag[..., 2]
    wx, wy, wz = w[..., 0], w[..., 1], w[..., 2]
    return jnp.stack([(jy - jz) / jx * wy * wz, (jz - jx) / jy * wz * wx, (jx - jy) / jz * wx * wy], axis=-1)


def paper_rate(t, omega0, nutation, phase, j_diag):
    """The paper's w_a(t) and its time derivative [rad/s, rad/s^2] (Eqs. wa_a-wa_f)."""
    sigma = (j_diag[..., 2] - j_diag[..., 0]) / j_diag[..., 0]
    wn = sigma * omega0 * jnp.cos(nutation)
    ang = wn * t + phase
    s = omega0 * jnp.sin(nutation)
    w = jnp.stack([s * jnp.cos(ang), s * jnp.sin(ang), omega0 * jnp.cos(nutation) * jnp.ones_like(ang)], axis=-1)
    dw = jnp.stack([-s * wn * jnp.sin(ang), s * wn * jnp.cos(ang), jnp.zeros_like(ang)], axis=-1)
    return w, dw


def axisymmetric_rate(t, w_init, j_diag):
    """Closed-form torque-free rate for J_y == J_z (symmetry about x) [rad/s].

    w_x = w_x(0); (w_y + i w_z)(t) = (w_y + i w_z)(0) exp(-i Omega t), Omega = (J_t - J_x)/J_t w_x.
    """
    jx, jt = j_diag[..., 0], j_diag[..., 1]
    om = (jt - jx) / jt * w_init[..., 0]
    c, s = jnp.cos(om * t), jnp.sin(om * t)
    wy = w_init[..., 1] * c + w_init[..., 2] * s
    wz = -w_init[..., 1] * s + w_init[..., 2] * c
    return jnp.stack([w_init[..., 0] * jnp.ones_like(wy), wy, wz], axis=-1)
