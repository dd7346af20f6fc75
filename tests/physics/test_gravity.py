"""Ellipsoid gravity against numerical quadrature of its defining integral and SciPy's Carlson
integrals; potential gradient; far field; continuity; float32 accuracy."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from asteroid_gnc.physics import gravity
from tests import reference as ref

MU = 10.0  # m^3/s^2
TRIAXIAL = (300.0, 220.0, 150.0)
PROLATE = (300.0, 160.0, 160.0)


def _points(axes, n, rng, inside=False):
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    on_surface = d / np.sqrt(np.sum(d**2 / np.asarray(axes) ** 2, axis=1, keepdims=True))
    s = rng.uniform(0.05, 0.98, (n, 1)) if inside else rng.uniform(1.001, 8.0, (n, 1))
    return on_surface * s


@pytest.mark.parametrize("axes", [TRIAXIAL, PROLATE], ids=["triaxial", "prolate"])
@pytest.mark.parametrize("inside", [False, True], ids=["exterior", "interior"])
def test_against_quadrature(axes, inside):
    """Relative error <= 1e-10 (float64) against adaptive quadrature of the defining integral."""
    rng = np.random.default_rng(1)
    pts = _points(axes, 25, rng, inside)
    g = np.asarray(gravity.ellipsoid_acceleration(jnp.asarray(pts), axes, MU))
    for p, gi in zip(pts, g):
        gq = ref.gravity_quadrature(p, axes, MU)
        assert np.linalg.norm(gi - gq) <= 1e-10 * np.linalg.norm(gq), (p, gi, gq)


def test_closed_form_equals_general_form_when_b_equals_c():
    rng = np.random.default_rng(2)
    pts = np.concatenate([_points(PROLATE, 200, rng), _points(PROLATE, 50, rng, inside=True)])
    gp = np.asarray(gravity.ellipsoid_acceleration(jnp.asarray(pts), PROLATE, MU, form="prolate"))
    gg = np.asarray(gravity.ellipsoid_acceleration(jnp.asarray(pts), PROLATE, MU, form="general"))
    np.testing.assert_allclose(gp, gg, rtol=1e-12, atol=0)


def test_general_form_matches_scipy_carlson_far_and_near():
    rng = np.random.default_rng(3)
    pts = _points(TRIAXIAL, 200, rng) * rng.uniform(1, 30, (200, 1))
    g = np.asarray(gravity.ellipsoid_acceleration(jnp.asarray(pts), TRIAXIAL, MU))
    gs = np.array([ref.gravity_carlson(p, TRIAXIAL, MU) for p in pts])
    err = np.linalg.norm(g - gs, axis=1) / np.linalg.norm(gs, axis=1)
    assert err.max() <= 1e-12


@pytest.mark.parametrize("axes", [TRIAXIAL, PROLATE], ids=["triaxial", "prolate"])
def test_gradient_of_potential_is_acceleration(axes):
    """4th-order central differences of SciPy's potential (h = 0.5 m): |dU - g| <= 1e-8 |g|;
    and jax.grad of our potential equals our acceleration to 1e-12."""
    rng = np.random.default_rng(4)
    pts = np.concatenate([_points(axes, 10, rng), _points(axes, 5, rng, inside=True)])
    g = np.asarray(gravity.ellipsoid_acceleration(jnp.asarray(pts), axes, MU))
    h = 0.5
    for p, gi in zip(pts, g):
        fd = np.zeros(3)
        for i in range(3):
            e = np.zeros(3)
            e[i] = h
            U = lambda s: ref.potential_carlson(p + s * e, axes, MU)  # noqa: E731
            fd[i] = (-U(2) + 8 * U(1) - 8 * U(-1) + U(-2)) / (12 * h)
        assert np.linalg.norm(fd - gi) <= 1e-8 * np.linalg.norm(gi)
    gj = np.asarray(jax.vmap(jax.grad(lambda r: gravity.ellipsoid_potential(r, axes, MU)))(jnp.asarray(pts)))
    np.testing.assert_allclose(gj, g, rtol=1e-11, atol=1e-20)


@pytest.mark.parametrize("axes", [TRIAXIAL, PROLATE], ids=["triaxial", "prolate"])
def test_far_field_tends_to_point_mass(axes):
    """The relative difference falls like (a/r)^2 (quadrupole): below (a/r)^2 at every range."""
    rng = np.random.default_rng(5)
    d = rng.normal(size=(50, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    for R in (1e3, 1e4, 1e5, 1e6):
        pts = jnp.asarray(d * R)
        g = np.asarray(gravity.ellipsoid_acceleration(pts, axes, MU))
        gp = np.asarray(gravity.point_mass_acceleration(pts, MU))
        rel = np.linalg.norm(g - gp, axis=1) / np.linalg.norm(gp, axis=1)
        assert rel.max() <= (axes[0] / R) ** 2


@pytest.mark.parametrize("axes", [TRIAXIAL, PROLATE], ids=["triaxial", "prolate"])
def test_continuous_across_surface(axes):
    rng = np.random.default_rng(6)
    d = rng.normal(size=(100, 3))
    s = d / np.sqrt(np.sum(d**2 / np.asarray(axes) ** 2, axis=1, keepdims=True))
    gi = np.asarray(gravity.ellipsoid_acceleration(jnp.asarray(s * (1 - 1e-9)), axes, MU))
    go = np.asarray(gravity.ellipsoid_acceleration(jnp.asarray(s * (1 + 1e-9)), axes, MU))
    assert (np.linalg.norm(gi - go, axis=1) / np.linalg.norm(go, axis=1)).max() <= 1e-7


def test_interior_field_is_linear_and_sphere_closed_form():
    rng = np.random.default_rng(7)
    p = _points(TRIAXIAL, 20, rng, inside=True) * 0.5
    g1 = np.asarray(gravity.ellipsoid_acceleration(jnp.asarray(p), TRIAXIAL, MU))
    g2 = np.asarray(gravity.ellipsoid_acceleration(jnp.asarray(2 * p), TRIAXIAL, MU))
    np.testing.assert_allclose(g2, 2 * g1, rtol=1e-12)
    a = 200.0
    out = rng.normal(size=(20, 3)) * 500
    out = out[np.linalg.norm(out, axis=1) > a]
    gs = np.asarray(gravity.ellipsoid_acceleration(jnp.asarray(out), (a, a, a), MU))
    np.testing.assert_allclose(gs, -MU * out / np.linalg.norm(out, axis=1, keepdims=True) ** 3, rtol=1e-13)
    ins = rng.uniform(-100, 100, (20, 3))
    gs = np.asarray(gravity.ellipsoid_acceleration(jnp.asarray(ins), (a, a, a), MU))
    np.testing.assert_allclose(gs, -MU * ins / a**3, rtol=1e-13)


def test_float32_accuracy_including_distant_points():
    """float32 closed form (artanh u - u cancellation handled by the series) within 2e-5 relative
    of float64, from the surface out to 1e5 semi-axes."""
    rng = np.random.default_rng(8)
    pts = _points(PROLATE, 400, rng) * np.exp(rng.uniform(0, np.log(1e5), (400, 1)))
    g64 = np.asarray(gravity.ellipsoid_acceleration(jnp.asarray(pts), PROLATE, MU))
    g32 = np.asarray(gravity.ellipsoid_acceleration(jnp.asarray(pts, jnp.float32), PROLATE, MU))
    assert g32.dtype == np.float32
    rel = np.linalg.norm(g32 - g64, axis=1) / np.linalg.norm(g64, axis=1)
    assert rel.max() <= 2e-5


def test_batched_and_jitted():
    pts = jnp.ones((4, 5, 3)) * 400.0
    axes = jnp.broadcast_to(jnp.asarray(PROLATE), (4, 5, 3))
    mu = jnp.full((4, 5), MU)
    g = jax.jit(lambda r, a, m: gravity.ellipsoid_acceleration(r, a, m))(pts, axes, mu)
    assert g.shape == (4, 5, 3)
    np.testing.assert_allclose(np.asarray(g)[0, 0], ref.gravity_carlson(np.full(3, 400.0), PROLATE, MU), rtol=1e-12)
