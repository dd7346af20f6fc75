"""Equations of motion against independent computations: an inertial-frame propagation (SciPy
DOP853, NumPy), the Jacobi integral, angular momentum, quaternion norm, mass properties."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from asteroid_gnc.physics import asteroid, dynamics, gravity, spacecraft
from asteroid_gnc.physics.dynamics import Model, PhysParams, PhysState
from tests import reference as ref

AXES = np.array([280.0, 170.0, 170.0])
MU = 12.0
ISP_G0 = 225.0 * 9.8
TANK = (0.0, 0.0, 0.5)
POS = spacecraft.PAPER_THRUSTER_POSITIONS_M


def _model(grav="prolate", spin="torque_free"):
    return Model(
        positions_m=tuple(map(tuple, POS)), side_m=2.0, tank_m=TANK, isp_g0=ISP_G0, gravity=grav, spin_model=spin
    )


def _params(
    srp=(3e-6, -2e-6, 1e-6),
    com0=(0.02, -0.01, 0.015),
    omega0=4e-4,
    nut=np.pi / 3,  # 60 deg
    phase=0.3,
    axes=AXES,
):
    axes = np.asarray(axes, float)
    f = lambda v: jnp.asarray(v, jnp.float64)  # noqa: E731
    return PhysParams(
        axes_m=f(axes),
        mu=f(MU),
        j_ast=asteroid.inertia_per_mass(f(axes)),
        omega0=f(omega0),
        nutation=f(nut),
        phase=f(phase),
        srp_N=f(srp),
        m0=f(475.0),
        com0_B=f(com0),
        thrust_max_N=f(np.ones(12)),
        shape_index=jnp.zeros((), jnp.int32),  # the ellipsoid: no mesh body
        shape_scale=f(1.0),
    )


def _x0(params, w_B=(0.01, -0.02, 0.015), spin="torque_free"):
    if spin == "paper":
        w_A0, _ = asteroid.paper_rate(jnp.asarray(0.0), params.omega0, params.nutation, params.phase, params.j_ast)
    else:
        w_A0 = asteroid.initial_rate_torque_free(params.omega0, params.nutation, params.phase)
    q = np.array([0.9, 0.1, -0.3, 0.2])
    return PhysState(
        r_A=jnp.asarray([500.0, 300.0, -200.0]),
        v_A=jnp.asarray([-0.05, 0.02, 0.03]),
        q_BN=jnp.asarray(q / np.linalg.norm(q)),
        w_B=jnp.asarray(w_B),
        m=jnp.asarray(475.0),
        q_AN=jnp.asarray([1.0, 0.0, 0.0, 0.0]),
        w_A=w_A0,
    )


# ---------------------------------------------------------------- independent inertial reference
def _ref_mass_props(m, m0, com0, tank, side):
    """Composite body built explicitly: cube (m0, centre com0) minus point mass (m0 - m) at tank."""
    com0, tank = np.asarray(com0), np.asarray(tank)
    P = lambda r: np.dot(r, r) * np.eye(3) - np.outer(r, r)  # noqa: E731
    J_about_centre = m0 * side**2 / 6 * np.eye(3) + m0 * P(com0) - (m0 - m) * P(tank)
    r_com = (m0 * com0 - (m0 - m) * tank) / m
    return r_com, J_about_centre - m * P(r_com)


def _inertial_rhs(t, y, thrust, p, spin):
    r_N, v_N, q_B, w_B, m, q_A, w_A = y[0:3], y[3:6], y[6:10], y[10:13], y[13], y[14:18], y[18:21]
    axes, mu = np.asarray(p.axes_m), float(p.mu)
    J_ast = np.asarray(p.j_ast)
    if spin == "paper":  # the paper's Eqs. wa_a-wa_f, written out again
        w0, th, ph = float(p.omega0), float(p.nutation), float(p.phase)
        wn = (J_ast[2] - J_ast[0]) / J_ast[0] * w0 * np.cos(th)
        w_A_true = np.array(
            [w0 * np.sin(th) * np.cos(wn * t + ph), w0 * np.sin(th) * np.sin(wn * t + ph), w0 * np.cos(th)]
        )
        dw_A = np.array([-w0 * np.sin(th) * wn * np.sin(wn * t + ph), w0 * np.sin(th) * wn * np.cos(wn * t + ph), 0.0])
    else:
        w_A_true = w_A
        dw_A = np.linalg.solve(np.diag(J_ast), -np.cross(w_A, J_ast * w_A))
    C_NA = ref.qdcm(q_A)
    C_NB = ref.qdcm(q_B)
    g_N = C_NA @ ref.gravity_carlson(C_NA.T @ r_N, axes, mu)
    dirs = spacecraft.inward_normals(POS)
    F_B = (thrust[:, None] * dirs).sum(0)
    m0, com0 = float(p.m0), np.asarray(p.com0_B)
    r_com, J = _ref_mass_props(m, m0, com0, TANK, 2.0)
    L_B = sum(np.cross(POS[i] - r_com, dirs[i] * thrust[i]) for i in range(12))
    m_dot = -thrust.sum() / ISP_G0
    h = 1e-4
    J_dot = (_ref_mass_props(m + h, m0, com0, TANK, 2.0)[1] - _ref_mass_props(m - h, m0, com0, TANK, 2.0)[1]) / (2 * h)
    dw_B = np.linalg.solve(J, -np.cross(w_B, J @ w_B) - m_dot * J_dot @ w_B + L_B)
    a_N = g_N + C_NB @ F_B / m + np.asarray(p.srp_N)
    dq_B = 0.5 * ref.qmul(q_B, np.r_[0.0, w_B])
    dq_A = 0.5 * ref.qmul(q_A, np.r_[0.0, w_A_true])
    return np.concatenate([v_N, a_N, dq_B, dw_B, [m_dot], dq_A, dw_A])


def _to_inertial(x: PhysState, w_A_true):
    C_NA = ref.qdcm(np.asarray(x.q_AN))
    r_A = np.asarray(x.r_A)
    return C_NA @ r_A, C_NA @ (np.asarray(x.v_A) + np.cross(w_A_true, r_A))


# thrust schedule: 10 segments of 100 s, pairs that translate, with the CoM offset making torque
SCHEDULE = [[0, 1], [2, 3], [4, 5, 8], [6, 7], [8, 9], [10, 11, 2], [0, 1, 6], [], [4, 5], [9, 10]]


def _fly_ours(model, params, x0, dt_s):
    x, t = x0, jnp.asarray(0.0)
    n = int(round(100.0 / dt_s))
    seg_fn = jax.jit(lambda t, x, thr: dynamics.rk4_steps(model, params, t, x, thr, dt_s, n))
    for seg in SCHEDULE:
        thrust = np.zeros(12)
        thrust[seg] = 1.0
        t, x, _ = seg_fn(t, x, jnp.asarray(thrust))
    return x


def _fly_reference(params, x0, spin):
    w_true0 = np.asarray(x0.w_A)
    r_N, v_N = _to_inertial(x0, w_true0)
    y = np.concatenate(
        [r_N, v_N, np.asarray(x0.q_BN), np.asarray(x0.w_B), [float(x0.m)], np.asarray(x0.q_AN), np.asarray(x0.w_A)]
    )
    for k, seg in enumerate(SCHEDULE):
        thrust = np.zeros(12)
        thrust[seg] = 1.0
        sol = solve_ivp(
            _inertial_rhs,
            (100.0 * k, 100.0 * (k + 1)),
            y,
            method="DOP853",
            rtol=1e-12,
            atol=1e-12,
            args=(thrust, params, spin),
        )
        y = sol.y[:, -1]
    return y


@pytest.mark.parametrize("spin", ["torque_free", "paper"])
def test_rotating_frame_agrees_with_inertial_propagation(spin):
    """1,000 s of thrusting (body rates up to ~0.2 rad/s) near a nutating asteroid, so the Euler
    term matters. Measured errors (position, velocity): dt = 2 s: 9.6e-3 m, 4.5e-5 m/s; dt = 1 s:
    6.1e-4 m; dt = 0.5 s: 3.8e-5 m, 1.8e-7 m/s: RK4's fourth order (ratio 16 per halving), so the
    equations agree and what is left is truncation. Tolerances: 2-3x those figures, and an
    observed order > 3.5 between dt = 1 s and 0.5 s."""
    model = _model(spin=spin)
    params = _params()
    x0 = _x0(params, spin=spin)
    y = _fly_reference(params, x0, spin)
    err = {}
    for dt_s in (2.0, 1.0, 0.5):
        x = _fly_ours(model, params, x0, dt_s)
        if spin == "paper":
            w_true, _ = asteroid.paper_rate(
                jnp.asarray(1000.0), params.omega0, params.nutation, params.phase, params.j_ast
            )
        else:
            w_true = x.w_A
        r_N, v_N = _to_inertial(x, np.asarray(w_true))
        err[dt_s] = (np.linalg.norm(r_N - y[0:3]), np.linalg.norm(v_N - y[3:6]))
        assert abs(float(x.m) - y[13]) < 1e-9
        np.testing.assert_allclose(np.asarray(x.w_B), y[10:13], atol=1e-10)
    assert err[2.0][0] < 2e-2 and err[2.0][1] < 1e-4, err
    assert err[0.5][0] < 1e-4 and err[0.5][1] < 5e-7, err
    assert np.log2(err[1.0][0] / err[0.5][0]) > 3.5, err


def test_euler_term_is_needed():
    """Without the -dw/dt x r term the rotating-frame solution leaves the inertial one (> 1 m in
    1,000 s; measured 15 m at w0 = 5e-4 rad/s, 45 deg nutation)."""
    model = _model()
    params = _params(omega0=5e-4, nut=np.deg2rad(45))
    x0 = _x0(params)
    y = _fly_reference(params, x0, "torque_free")
    x = _fly_ours(model, params, x0, 0.5)
    r_ok = np.linalg.norm(_to_inertial(x, np.asarray(x.w_A))[0] - y[0:3])
    # rerun with the Euler term removed from the translational equation only
    real = dynamics._deriv_c

    def deriv_without_euler(model_, k, t, xx):
        out = list(real(model_, k, t, xx))
        _, dwa = dynamics._asteroid_rate_c(model_, k, t, xx[6])
        r = xx[0]
        eul = (dwa[1] * r[2] - dwa[2] * r[1], dwa[2] * r[0] - dwa[0] * r[2], dwa[0] * r[1] - dwa[1] * r[0])
        out[1] = tuple(a + e for a, e in zip(out[1], eul))
        return tuple(out)

    dynamics._deriv_c = deriv_without_euler
    try:
        x_bad = _fly_ours(model, params, x0, 0.5)
    finally:
        dynamics._deriv_c = real
    r_bad = np.linalg.norm(_to_inertial(x_bad, np.asarray(x_bad.w_A))[0] - y[0:3])
    assert r_ok < 1e-4 and r_bad > 1.0, (r_ok, r_bad)


def test_jacobi_integral_conserved_for_principal_axis_spin():
    """Uniform spin about the body z axis (a principal axis), no thrust, no SRP: the Jacobi
    integral C = |v|^2/2 - |w x r|^2/2 - U(r) is conserved; 2,000 s, dt = 2 s: |dC| < 1e-9 |C|."""
    model = _model()
    params = _params(srp=(0, 0, 0), omega0=4e-4, nut=np.pi / 2, phase=np.pi / 2)  # w_A = w0 e_z
    x0 = _x0(params)
    assert np.allclose(np.asarray(x0.w_A), [0, 0, 4e-4], atol=1e-18)

    def jacobi(x):
        w = np.asarray(x.w_A)
        r = np.asarray(x.r_A)
        U = float(gravity.ellipsoid_potential(x.r_A, params.axes_m, params.mu))
        return 0.5 * np.dot(x.v_A, x.v_A) - 0.5 * np.sum(np.cross(w, r) ** 2) - U

    c0 = jacobi(x0)
    _, x, _ = dynamics.rk4_steps(model, params, jnp.asarray(0.0), x0, jnp.zeros(12), 2.0, 1000)
    assert abs(jacobi(x) - c0) < 1e-9 * abs(c0)
    assert np.linalg.norm(np.asarray(x.r_A) - np.asarray(x0.r_A)) > 10  # it did move


def test_torque_free_spacecraft_conserves_angular_momentum_and_quaternion_norm():
    model = _model()
    params = _params()
    x0 = _x0(params, w_B=(0.04, -0.03, 0.05))
    _, J = _ref_mass_props(475.0, 475.0, np.asarray(params.com0_B), TANK, 2.0)
    H = lambda x: ref.qdcm(np.asarray(x.q_BN)) @ (J @ np.asarray(x.w_B))  # noqa: E731
    _, x, _ = dynamics.rk4_steps(model, params, jnp.asarray(0.0), x0, jnp.zeros(12), 2.0, 500)
    assert np.linalg.norm(H(x) - H(x0)) < 1e-9 * np.linalg.norm(H(x0))
    assert abs(np.linalg.norm(np.asarray(x.q_BN)) - 1) < 1e-14
    assert abs(np.linalg.norm(np.asarray(x.q_AN)) - 1) < 1e-14


def test_quaternion_norm_float32_long_run():
    model = _model()
    p32 = jax.tree.map(lambda a: a.astype(jnp.float32), _params())
    x0 = jax.tree.map(lambda a: a.astype(jnp.float32), _x0(_params(), w_B=(0.05, 0.05, -0.05)))
    _, x, _ = dynamics.rk4_steps(model, p32, jnp.asarray(0.0, jnp.float32), x0, jnp.zeros(12, jnp.float32), 2.0, 2500)
    assert x.r_A.dtype == jnp.float32
    assert abs(float(jnp.linalg.norm(x.q_BN)) - 1) < 1e-6


def test_mass_properties_against_composite_body():
    m0, com0 = jnp.asarray(475.0), jnp.asarray([0.05, -0.08, 0.02])
    for m in (475.0, 470.0, 460.0):
        r_com, J, dJ = spacecraft.mass_properties(jnp.asarray(m), m0, com0, jnp.asarray(TANK), 2.0)
        r_ref, J_ref = _ref_mass_props(m, 475.0, np.asarray(com0), TANK, 2.0)
        np.testing.assert_allclose(np.asarray(r_com), r_ref, atol=1e-15)
        np.testing.assert_allclose(np.asarray(J), J_ref, rtol=1e-13, atol=1e-12)
        h = 1e-3
        fd = (
            _ref_mass_props(m + h, 475.0, np.asarray(com0), TANK, 2.0)[1]
            - _ref_mass_props(m - h, 475.0, np.asarray(com0), TANK, 2.0)[1]
        ) / (2 * h)
        np.testing.assert_allclose(np.asarray(dJ), fd, atol=1e-7)
    # the component form used in the hot path agrees with the array form
    model = _model()
    p = _params(com0=np.asarray(com0))
    k = dynamics._step_const(model, p, jnp.zeros(12))
    r_c, J_c, dJ_c = dynamics._mass_properties_c(model, k, jnp.asarray(465.0))
    r_a, J_a, dJ_a = spacecraft.mass_properties(jnp.asarray(465.0), p.m0, p.com0_B, jnp.asarray(TANK), 2.0)
    sym = lambda M: np.array([M[0, 0], M[1, 1], M[2, 2], M[0, 1], M[0, 2], M[1, 2]])  # noqa: E731
    np.testing.assert_allclose(np.array(J_c), sym(np.asarray(J_a)), rtol=1e-14)
    np.testing.assert_allclose(np.array(dJ_c), sym(np.asarray(dJ_a)), rtol=1e-12, atol=1e-14)


def test_thruster_geometry_and_mass_flow():
    d = spacecraft.inward_normals(POS)
    for p, di in zip(POS, d):
        k = np.argmax(np.abs(p))
        assert di[k] == -np.sign(p[k]) and np.count_nonzero(di) == 1
    # pairs on one face translate without torque about the cube centre (paper's description)
    for pair, axis, sign in [
        ((0, 1), 0, 1),
        ((2, 3), 0, -1),
        ((4, 5), 1, 1),
        ((6, 7), 1, -1),
        ((8, 9), 2, 1),
        ((10, 11), 2, -1),
    ]:
        T = np.zeros(12)
        T[list(pair)] = 1.0
        F, L = spacecraft.force_torque(jnp.asarray(T), jnp.asarray(d), jnp.asarray(np.cross(POS, d)), jnp.zeros(3))
        e = np.zeros(3)
        e[axis] = 2.0 * sign
        np.testing.assert_allclose(np.asarray(F), e, atol=1e-15)
        np.testing.assert_allclose(np.asarray(L), 0.0, atol=1e-15)
    # fuel: k thrusters for t seconds burn k T t / (Isp g0)
    model = _model()
    params = _params()
    T = np.zeros(12)
    T[[0, 1, 4]] = 1.0
    _, x, _ = dynamics.rk4_steps(model, params, jnp.asarray(0.0), _x0(params), jnp.asarray(T), 2.0, 50)
    assert abs((475.0 - float(x.m)) - 3 * 100.0 / ISP_G0) < 1e-11  # rounding of m ~ 475 kg
