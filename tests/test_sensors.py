"""Seeker and attitude sensors: geometry, multiplicative biases and the Gaussian angle noise level."""

import jax
import jax.numpy as jnp
import numpy as np
from scipy import stats

from asteroid_gnc import sensors
from asteroid_gnc.physics import quaternion as quat

N = 40_000


def _truth(theta_u, theta_v):
    return sensors.SeekerTruth(
        theta_u=jnp.asarray(theta_u),
        theta_v=jnp.asarray(theta_v),
        range_m=jnp.asarray(500.0),
        in_front=jnp.asarray(True),
        los_S=jnp.zeros(3),
    )


def test_angle_noise_is_gaussian_with_the_configured_sd_and_bias_is_multiplicative():
    sigma, a_bias, r_bias = 1e-3, 0.04, -0.03
    tr = _truth(0.2, -0.1)
    keys = jax.random.split(jax.random.PRNGKey(5), N)
    tu, tv, rng = jax.jit(jax.vmap(lambda k: sensors.measure_seeker(k, tr, a_bias, r_bias, sigma)))(keys)
    tu, tv, rng = map(np.asarray, (tu, tv, rng))
    eu, ev = tu - 0.2 * (1 + a_bias), tv - (-0.1) * (1 + a_bias)
    for e in (eu, ev):
        assert abs(e.mean()) < 4.5 * sigma / np.sqrt(N)
        assert abs(e.std() / sigma - 1.0) < 4.5 / np.sqrt(2 * N)
        assert stats.kstest(e / sigma, "norm").pvalue > 1e-3
    assert abs(np.corrcoef(eu, ev)[0, 1]) < 4.5 / np.sqrt(N)  # the two channels are independent
    np.testing.assert_allclose(rng, 500.0 * (1 + r_bias), rtol=1e-15)  # range: bias, no noise


def test_seeker_angles_from_geometry():
    """theta_u = arcsin(lambda . x_S), theta_v = arcsin(lambda . y_S), boresight -Z_S; with the
    platform at identity and the asteroid unrotated, a target along (sin a, 0, -cos a) reads (a, 0)."""
    a = 0.3
    q_id = jnp.asarray([1.0, 0.0, 0.0, 0.0])
    site = jnp.asarray([10 * np.sin(a), 0.0, -10 * np.cos(a)])
    tr = sensors.seeker_truth(jnp.zeros(3), q_id, site, jnp.eye(3))
    assert abs(float(tr.theta_u) - a) < 1e-14
    assert abs(float(tr.theta_v)) < 1e-15 and bool(tr.in_front) and abs(float(tr.range_m) - 10.0) < 1e-13
    behind = sensors.seeker_truth(jnp.zeros(3), q_id, -site, jnp.eye(3))
    assert not bool(behind.in_front)


def test_attitude_and_rate_biases_are_elementwise_multiplicative():
    q0 = quat.normalize(jnp.asarray([0.9, 0.1, -0.2, 0.3]))
    q = quat.normalize(jnp.asarray([0.8, 0.3, -0.1, 0.4]))
    w = jnp.asarray([0.01, -0.02, 0.005])
    qb, wb = jnp.asarray([0.01, -0.02, 0.03, 0.04]), jnp.asarray([0.05, -0.05, 0.01])
    dq, wm = sensors.measure_attitude(q, q0, w, qb, wb)
    dq_true = quat.multiply(quat.conjugate(q0), q)
    np.testing.assert_allclose(np.asarray(dq), np.asarray(dq_true) * (1 + np.asarray(qb)), rtol=1e-14)
    np.testing.assert_allclose(np.asarray(wm), np.asarray(w) * (1 + np.asarray(wb)), rtol=1e-14)
    # with no bias dq is the attitude change itself: q0 (x) dq = q
    dq0, _ = sensors.measure_attitude(q, q0, w, jnp.zeros(4), jnp.zeros(3))
    np.testing.assert_allclose(np.asarray(quat.multiply(q0, dq0)), np.asarray(q), atol=1e-15)
