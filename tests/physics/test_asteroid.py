"""Asteroid rotation: conservation laws and the axisymmetric closed form."""

import jax.numpy as jnp
import numpy as np
import pytest

from asteroid_gnc.physics import asteroid, dynamics
from tests import reference as ref
from tests.physics.test_dynamics import _model, _params, _x0


@pytest.mark.parametrize("axes", [(280.0, 170.0, 170.0), (300.0, 220.0, 150.0)], ids=["prolate", "triaxial"])
def test_torque_free_rotation_conserves_momentum_and_energy(axes):
    """Inertial angular momentum C_NA J w and energy w.Jw/2 over 20,000 s (several nutation
    periods), dt = 2 s: relative drift < 1e-10."""
    model = _model(grav="prolate" if axes[1] == axes[2] else "general")
    params = _params(axes=axes, omega0=5e-4, nut=np.deg2rad(50), phase=1.0)
    x0 = _x0(params)
    J = np.asarray(params.j_ast)
    H = lambda x: ref.qdcm(np.asarray(x.q_AN)) @ (J * np.asarray(x.w_A))  # noqa: E731
    E = lambda x: 0.5 * np.sum(J * np.asarray(x.w_A) ** 2)  # noqa: E731
    _, x, _ = dynamics.rk4_steps(model, params, jnp.asarray(0.0), x0, jnp.zeros(12), 2.0, 10000)
    assert np.linalg.norm(H(x) - H(x0)) < 1e-10 * np.linalg.norm(H(x0))
    assert abs(E(x) - E(x0)) < 1e-10 * E(x0)
    assert np.linalg.norm(np.asarray(x.w_A) - np.asarray(x0.w_A)) > 1e-5  # the rate vector did move


def test_axisymmetric_closed_form():
    params = _params(omega0=5e-4, nut=np.deg2rad(70), phase=-0.4)
    x0 = _x0(params)
    _, x, _ = dynamics.rk4_steps(_model(), params, jnp.asarray(0.0), x0, jnp.zeros(12), 2.0, 5000)
    w_cf = asteroid.axisymmetric_rate(jnp.asarray(10000.0), x0.w_A, params.j_ast)
    np.testing.assert_allclose(np.asarray(x.w_A), np.asarray(w_cf), rtol=0, atol=1e-14)
    # nutation angle about the symmetry axis x is preserved
    w = np.asarray(x.w_A)
    assert abs(np.arccos(w[0] / np.linalg.norm(w)) - np.deg2rad(70)) < 1e-10


def test_paper_spin_model_follows_its_formula():
    params = _params(omega0=3e-4, nut=np.deg2rad(60), phase=0.2)
    x0 = _x0(params, spin="paper")
    _, x, _ = dynamics.rk4_steps(_model(spin="paper"), params, jnp.asarray(0.0), x0, jnp.zeros(12), 2.0, 1000)
    w, _ = asteroid.paper_rate(jnp.asarray(2000.0), params.omega0, params.nutation, params.phase, params.j_ast)
    np.testing.assert_allclose(np.asarray(x.w_A), np.asarray(w), atol=1e-15)
    # and it is not a torque-free solution for the x-symmetric body: Euler's equation is violated
    dw_euler = asteroid.euler_torque_free(w, params.j_ast)
    _, dw_paper = asteroid.paper_rate(jnp.asarray(2000.0), params.omega0, params.nutation, params.phase, params.j_ast)
    assert float(jnp.linalg.norm(dw_euler - dw_paper)) > 1e-3 * float(jnp.linalg.norm(dw_paper))
