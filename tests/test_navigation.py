"""Virtual seeker and platform re-alignment (navigation.py), and task mode aim_point in the env,
checked against independent NumPy geometry."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from asteroid_gnc import env as E
from asteroid_gnc import measurement
from asteroid_gnc import navigation as nav
from asteroid_gnc.env import Env
from asteroid_gnc.physics import quaternion as quat

NO_ERRORS = {
    "sensors.range_bias_max": 0.0,
    "sensors.angle_bias_max": 0.0,
    "sensors.angle_noise_rad": 0.0,
    "sensors.asteroid_attitude_error_deg": 0.0,
    "sensors.asteroid_spin_error_max": 0.0,
}


def _axis_angle_matrix(phi):
    """Rotation matrix of the rotation vector phi (NumPy, the textbook form)."""
    th = np.linalg.norm(phi)
    if th == 0:
        return np.eye(3)
    k = phi / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.cos(th) * np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * np.outer(k, k)


@functools.cache
def _env(**over):
    return Env("aim-point", **{"sim.dtype": "float64", **over})


@functools.cache
def _jits(env):
    return jax.jit(env.sample_params), jax.jit(env.reset), jax.jit(env.step)


def _episode(env, seed, steps=0, act=None):
    """Params and the state after ``steps`` guidance steps with a fixed command (default none)."""
    sample, reset, step = _jits(env)
    p = sample(jax.random.PRNGKey(seed))
    s, _ = reset(jax.random.PRNGKey(seed + 1000), p)
    a = jnp.zeros(12) if act is None else jnp.asarray(act, jnp.float64)
    for i in range(steps):
        s, *_ = step(jax.random.PRNGKey(i), s, a, p)
    return p, s


def _true_virtual(p, s, capture):
    """Independent geometry: angles [rad] in S of the line of sight to the aim point, and its range
    less the capture radius [m]."""
    aim = np.asarray(p.site_A) + 10.0 * np.asarray(p.normal_A)
    L_N = np.asarray(quat.to_dcm(s.phys.q_AN)) @ (aim - np.asarray(s.phys.r_A))
    L_S = np.asarray(quat.to_dcm(s.q_BN0)).T @ L_N
    rng = np.linalg.norm(L_N)
    return np.arcsin(L_S[0] / rng), np.arcsin(L_S[1] / rng), rng - capture


def test_rotate_is_the_axis_angle_rotation():
    rng = np.random.default_rng(0)
    for scale in (0.0, 1e-9, 0.03, 1.0, 3.0):
        phi = rng.normal(size=3) * scale
        v = rng.normal(size=3)
        np.testing.assert_allclose(
            np.asarray(nav.rotate(jnp.asarray(phi), jnp.asarray(v))), _axis_angle_matrix(phi) @ v, atol=1e-14
        )


def test_realigned_platform_puts_the_boresight_on_the_line_of_sight_by_the_smallest_turn():
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.normal(size=4)
        q_PN = jnp.asarray(q / np.linalg.norm(q))
        dcm = np.asarray(quat.to_dcm(q_PN))
        b = -dcm[:, 2]
        u = b + rng.uniform(0.05, 1.0) * rng.normal(size=3)  # somewhere within ~60 deg of the boresight
        u /= np.linalg.norm(u)
        new = np.asarray(quat.to_dcm(nav.realigned_platform(q_PN, jnp.asarray(u))))
        np.testing.assert_allclose(-new[:, 2], u, atol=1e-12)
        turn = np.degrees(np.arccos(np.clip((np.trace(new @ dcm.T) - 1) / 2, -1, 1)))
        assert abs(turn - np.degrees(np.arccos(b @ u))) < 1e-6  # the platform turned by the angle b -> u only


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_virtual_seeker_is_the_true_geometry_without_errors(seed):
    env = _env(**NO_ERRORS)
    rng = np.random.default_rng(seed)
    act = (rng.uniform(size=12) < 0.2).astype(float)  # some thrust: lateral motion and attitude change
    for steps in (0, 5, 40):
        p, s = _episode(env, seed, steps, act)
        tu, tv, r = _true_virtual(p, s, env.range_offset_m)
        meas = np.asarray(s.prev_meas)
        assert abs(meas[0] - tu) < 1e-12 and abs(meas[1] - tv) < 1e-12 and abs(meas[2] - r) < 1e-9


def test_asteroid_carried_frame_is_the_true_geometry_in_the_asteroid_without_errors():
    """task.seeker_frame = "asteroid": the virtual seeker's angles are those of the line of sight in
    S0 carried along by the asteroid (A = N at t = 0, so C_SA = C_S0N): with no errors they equal the
    angles of the true line of sight in A taken in C_S0N, to rounding, along a powered flight."""
    env = _env(**NO_ERRORS, **{"task.seeker_frame": "asteroid"})
    seed = 3
    rng = np.random.default_rng(seed)
    act = (rng.uniform(size=12) < 0.2).astype(float)
    for steps in (0, 5, 40):
        p, s = _episode(env, seed, steps, act)
        aim = np.asarray(p.site_A) + 10.0 * np.asarray(p.normal_A)
        L_A = aim - np.asarray(s.phys.r_A)
        L_S = np.asarray(quat.to_dcm(s.q_BN0)).T @ L_A
        rho = np.linalg.norm(L_A)
        meas = np.asarray(s.prev_meas)
        assert abs(meas[0] - np.arcsin(L_S[0] / rho)) < 1e-12 and abs(meas[1] - np.arcsin(L_S[1] / rho)) < 1e-12
        assert abs(meas[2] - rho) < 1e-9
        if steps == 40:  # the asteroid has turned: the inertial frame gives other angles
            tu, tv, _ = _true_virtual(p, s, env.range_offset_m)
            assert abs(meas[0] - tu) + abs(meas[1] - tv) > 1e-4
    # the attitude channels: the body relative to the carried S, C_SB = C_S0N C_AN C_NB (a coast: the
    # body keeps its inertial attitude while the asteroid turns)
    p, s = _episode(env, seed, 40)
    s2, obs, *_ = _jits(env)[2](jax.random.PRNGKey(99), s, jnp.zeros(12), p)
    assert not bool(s2.done)
    C_SB = (
        np.asarray(quat.to_dcm(s2.q_BN0)).T
        @ np.asarray(quat.to_dcm(s2.phys.q_AN)).T
        @ np.asarray(quat.to_dcm(s2.phys.q_BN))
    )
    dq = np.asarray(obs[6:10]) * E.OBS_SCALE[6:10] / (1.0 + np.asarray(p.q_bias))
    assert dq[0] > 0
    np.testing.assert_allclose(np.asarray(quat.to_dcm(jnp.asarray(dq))), C_SB, atol=1e-9)
    assert np.abs(C_SB - np.asarray(quat.to_dcm(s2.q_BN0)).T @ np.asarray(quat.to_dcm(s2.phys.q_BN))).max() > 1e-3


def test_asteroid_carried_frame_moves_with_the_believed_attitude():
    """With an uploaded attitude error phi_0 and a spin-rate error, the frame is carried by the
    believed rotation, C_SN = C_S0N R(phi_0) R(phi)^T C_AN (navigation.asteroid_carried_frame): at
    t = 0 it is S0 whatever the error, and it differs from the true carried frame by R(phi_0) R(phi)^T,
    a rotation by |phi - phi_0| = |epsilon| t |w| to first order."""
    rng = np.random.default_rng(7)
    q = rng.normal(size=4)
    dcm_S0N = np.asarray(quat.to_dcm(jnp.asarray(q / np.linalg.norm(q)))).T
    phi0 = np.radians(2.0) * np.array([0.6, -0.64, 0.48])
    eye = np.eye(3)
    np.testing.assert_allclose(np.asarray(nav.asteroid_carried_frame(dcm_S0N, eye, phi0, phi0)), dcm_S0N, atol=1e-15)
    dphi = np.array([0.0, 0.0, 0.01])  # epsilon t w: 10 mrad about the spin axis
    dcm_NA = _axis_angle_matrix(np.array([0.1, 0.2, 0.7]))
    bel = np.asarray(nav.asteroid_carried_frame(dcm_S0N, dcm_NA, phi0, phi0 + dphi))
    true = np.asarray(nav.asteroid_carried_frame(dcm_S0N, dcm_NA))
    np.testing.assert_allclose(true, dcm_S0N @ dcm_NA.T, atol=1e-15)
    expect = dcm_S0N @ _axis_angle_matrix(phi0) @ _axis_angle_matrix(phi0 + dphi).T @ dcm_NA.T
    np.testing.assert_allclose(bel, expect, atol=1e-14)
    turn = np.arccos(np.clip((np.trace(bel @ true.T) - 1) / 2, -1, 1))
    assert abs(turn / np.linalg.norm(dphi) - 1) < 0.05  # first order in the error


def test_asteroid_carried_frame_with_knowledge_errors_is_the_believed_geometry():
    """With the uploaded attitude and spin-rate errors (seeker errors off), the policy's angles, range
    and dq are those of the believed geometry, computed here in NumPy: L_N = C_NA (R(phi) o_A -
    (r_A - r_site)) taken in C_SN = C_S0N R(phi_0) R(phi)^T C_AN, phi = phi_0 + epsilon t w_A, and
    dq the body in that frame; they differ from the true carried frame's. dq keeps one sign: the
    same attitude given as -q_BN gives the same observation."""
    errs = {**NO_ERRORS, "sensors.asteroid_attitude_error_deg": 2.0, "sensors.asteroid_spin_error_max": 0.05}
    env = _env(**errs, **{"task.seeker_frame": "asteroid"})
    p, s = _episode(env, 8, 40)
    s2, obs, *_ = _jits(env)[2](jax.random.PRNGKey(5), s, jnp.zeros(12), p)
    assert not bool(s2.done)
    x, t = s2.phys, float(s2.t)
    phi0 = np.asarray(p.att_err_A)
    phi = phi0 + float(p.spin_err) * t * np.asarray(x.w_A)
    C_NA = np.asarray(quat.to_dcm(x.q_AN))
    C_SN = np.asarray(quat.to_dcm(s2.q_BN0)).T @ _axis_angle_matrix(phi0) @ _axis_angle_matrix(phi).T @ C_NA.T
    L_N = C_NA @ (_axis_angle_matrix(phi) @ np.asarray(p.target_rel_A) - (np.asarray(x.r_A) - np.asarray(p.site_A)))
    L_S = C_SN @ L_N
    rho = np.linalg.norm(L_N)
    meas = np.asarray(s2.prev_meas)
    np.testing.assert_allclose(meas, [np.arcsin(L_S[0] / rho), np.arcsin(L_S[1] / rho), rho], rtol=0, atol=1e-9)
    C_SB = C_SN @ np.asarray(quat.to_dcm(x.q_BN))
    dq = np.asarray(obs[6:10]) * E.OBS_SCALE[6:10] / (1.0 + np.asarray(p.q_bias))
    np.testing.assert_allclose(np.asarray(quat.to_dcm(jnp.asarray(dq))), C_SB, atol=1e-9)
    true_C_SN = np.asarray(quat.to_dcm(s2.q_BN0)).T @ C_NA.T
    assert np.abs(true_C_SN @ np.asarray(quat.to_dcm(x.q_BN)) - C_SB).max() > 1e-4  # the errors show
    np.testing.assert_allclose(
        np.asarray(env.sensed(s2, p)["dq"]), np.asarray(obs[6:10]) * E.OBS_SCALE[6:10], atol=1e-12
    )
    flipped = s._replace(phys=s.phys._replace(q_BN=-s.phys.q_BN))
    _, obs_f, *_ = _jits(env)[2](jax.random.PRNGKey(5), flipped, jnp.zeros(12), p)
    np.testing.assert_allclose(np.asarray(obs_f), np.asarray(obs), atol=1e-9)


def test_the_asteroid_frame_needs_a_virtual_seeker_mode():
    with pytest.raises(ValueError, match="seeker_frame"):
        Env("paper", **{"task.seeker_frame": "asteroid"})
    with pytest.raises(ValueError, match="seeker_frame"):
        Env("aim-point", **{"task.seeker_frame": "body"})


def _estimate_error(env_err, seed, steps=30):
    """|L_est - L_true| [m] at one state of an episode flown without thrust, for a configuration of
    errors (angle noise and seeker biases off), and the params and state."""
    p, s = _episode(env_err, seed, steps)
    meas = measurement.measure(env_err.config, None, s.phys, s.q_BN0, s.q_PN, p, s.t, (0.0, 0.0)).meas
    vs_true = _true_virtual(p, s, env_err.range_offset_m)

    def L_S(tu, tv, r):  # the vector in S from its two angles (the x, y components are their sines) and range
        rng = r + env_err.range_offset_m
        x, y = np.sin(tu), np.sin(tv)
        return rng * np.array([x, y, -np.sqrt(max(1 - x * x - y * y, 0.0))])

    return np.linalg.norm(L_S(*np.asarray(meas)) - L_S(*vs_true)), p, s


def test_virtual_seeker_errors_follow_the_configured_errors_to_first_order():
    d = 10.0
    quiet = dict(NO_ERRORS)
    # uploaded attitude error phi_0: |dL| = |R(phi) d n - d n| = |phi x d n| to first order
    for deg in (0.5, 2.0):
        err, p, s = _estimate_error(_env(**{**quiet, "sensors.asteroid_attitude_error_deg": deg}), 11)
        phi = np.asarray(p.att_err_A)
        assert 0 < np.linalg.norm(phi) <= np.radians(deg)
        first = np.linalg.norm(np.cross(phi, d * np.asarray(p.normal_A)))
        assert abs(err / first - 1) < 1e-3
    # spin-rate error epsilon: phi = epsilon t w_A
    err, p, s = _estimate_error(_env(**{**quiet, "sensors.asteroid_spin_error_max": 0.05}), 12, steps=100)
    phi = float(p.spin_err) * float(s.t) * np.asarray(s.phys.w_A)
    first = np.linalg.norm(np.cross(phi, d * np.asarray(p.normal_A)))
    assert first > 0 and abs(err / first - 1) < 1e-3
    # range bias b: the beacon offset is rho (1 + b) lambda, |dL| = |b| rho exactly
    err, p, s = _estimate_error(_env(**{**quiet, "sensors.range_bias_max": 0.05}), 13)
    rho = np.linalg.norm(np.asarray(p.site_A) - np.asarray(s.phys.r_A))
    assert abs(err - abs(float(p.r_bias)) * rho) < 1e-9 * rho


def test_aim_point_arrival_is_decided_on_board_and_lands_on_the_aim_point():
    """A slow descent along the site's normal toward the aim point, no thrust: the episode ends
    'landed' at the first guidance step where the spacecraft is on or below the aim point's
    horizontal plane (no errors: the on-board height is the true one), with a good landing by
    criterion aim and the landing bonus."""
    env = _env(**NO_ERRORS)
    p, s = _episode(env, 21)
    n, site = p.normal_A, p.site_A
    s = s._replace(phys=s.phys._replace(r_A=site + 12.0 * n, v_A=-0.05 * n, w_B=jnp.zeros(3)))
    step = _jits(env)[2]
    prev = None
    for i in range(30):
        s, obs, r, term, trunc, info = step(jax.random.PRNGKey(i), s, jnp.zeros(12), p)
        height = float(np.dot(np.asarray(s.phys.r_A) - np.asarray(site + 10.0 * n), np.asarray(n)))
        if bool(term):
            break
        prev = height
    assert int(info["cause"]) == E.LANDED and bool(info["good_landing_aim"])
    assert height <= 0.0 < prev and height > -0.4  # crossed the plane in this step (< 6 s x 6 cm/s)
    assert float(info["reward_terms"]["landing"]) == env.config.reward.zeta


def test_platform_is_realigned_on_the_beacon_near_the_edge_of_the_field_of_regard():
    env = _env(**NO_ERRORS)
    fixed = _env(**{**NO_ERRORS, "task.realign_deg": 0.0})
    p, s = _episode(env, 31)
    dcm_NP = np.asarray(quat.to_dcm(s.q_PN))
    dcm_NA = np.asarray(quat.to_dcm(s.phys.q_AN))
    # put the craft where the beacon is 38 deg off the platform's boresight (inside the 45 deg half field)
    b = -dcm_NP[:, 2]
    side = dcm_NP[:, 0]
    los = np.cos(np.radians(38)) * b + np.sin(np.radians(38)) * side
    r_A = np.asarray(p.site_A) - 200.0 * (dcm_NA.T @ los)
    s = s._replace(phys=s.phys._replace(r_A=jnp.asarray(r_A), v_A=jnp.zeros(3), w_B=jnp.zeros(3)))

    def beacon_off_deg(st):
        L = np.asarray(quat.to_dcm(st.q_PN)).T @ (
            np.asarray(quat.to_dcm(st.phys.q_AN)) @ (np.asarray(p.site_A) - np.asarray(st.phys.r_A))
        )
        return np.degrees(np.arccos(-L[2] / np.linalg.norm(L)))

    s1, *_, info = _jits(env)[2](jax.random.PRNGKey(0), s, jnp.zeros(12), p)
    assert int(info["cause"]) == E.RUNNING and beacon_off_deg(s1) < 0.5  # re-aligned on the beacon
    assert np.allclose(np.asarray(s1.q_BN0), np.asarray(s.q_BN0))  # the policy's frame S does not move
    s2, *_, info2 = _jits(fixed)[2](jax.random.PRNGKey(0), s, jnp.zeros(12), p)
    assert int(info2["cause"]) == E.RUNNING and np.array_equal(np.asarray(s2.q_PN), np.asarray(s.q_PN))
    assert beacon_off_deg(s2) > 37.0


def test_hover_points_clear_the_surface_see_the_beacon_and_the_start_is_at_rest_there():
    env = Env("hover", **{"sim.dtype": "float64"})
    T = env.config.task
    lo, hi = T.hover_height_range_m
    for seed in range(6):
        p, s = _episode(env, seed)
        n = np.asarray(p.normal_A)
        site = np.asarray(p.site_A)
        axes = np.asarray(p.phys.axes_m)
        for rel in (np.asarray(p.start_rel_A), np.asarray(p.target_rel_A)):
            h = np.linalg.norm(rel)
            assert lo - 1e-9 <= h <= hi + 1e-9
            assert np.degrees(np.arccos(rel @ n / h)) <= T.hover_cone_deg + 1e-9
            # in the site's outward half-space of a convex body: outside it, and the segment to the
            # beacon too (sampled: every point of it outside the ellipsoid but the site)
            for f in np.linspace(0.05, 1.0, 20):
                assert np.sum(((site + f * rel) / axes) ** 2) > 1.0
        gap = np.asarray(p.start_rel_A) - np.asarray(p.target_rel_A)
        np.testing.assert_allclose(np.asarray(p.arrive_axis_A), gap / np.linalg.norm(gap), atol=1e-12)
        # the start (before the 10 s open-loop burn): at rest at the first point, the platform on the beacon
        x0 = scenario_initial(env, p, seed)
        np.testing.assert_allclose(np.asarray(x0.r_A), site + np.asarray(p.start_rel_A), atol=1e-9)
        assert np.all(np.asarray(x0.v_A) == 0.0)
        L = np.asarray(quat.to_dcm(s.q_PN)).T @ (np.asarray(quat.to_dcm(s.phys.q_AN)) @ (site - np.asarray(s.phys.r_A)))
        assert np.degrees(np.arccos(-L[2] / np.linalg.norm(L))) < 1.0  # beacon on the boresight (10 s burn later)


def scenario_initial(env, p, seed):
    from asteroid_gnc import scenario

    return scenario.sample_initial_state(jax.random.PRNGKey(seed), env.config, p)


def test_hover_arrival_at_the_target_is_a_good_hover_by_both_criteria():
    env = Env("hover", **{"sim.dtype": "float64", **NO_ERRORS})
    p, s = _episode(env, 41)
    tgt = np.asarray(p.site_A) + np.asarray(p.target_rel_A)
    ax = np.asarray(p.arrive_axis_A)
    s = s._replace(phys=s.phys._replace(r_A=jnp.asarray(tgt + 0.1 * ax), v_A=jnp.asarray(-0.04 * ax), w_B=jnp.zeros(3)))
    s, obs, r, term, trunc, info = _jits(env)[2](jax.random.PRNGKey(0), s, jnp.zeros(12), p)
    assert bool(term) and int(info["cause"]) == E.LANDED
    assert bool(info["good_landing"]) and bool(info["good_landing_aim"])  # both criteria: the hover criterion
    assert float(info["miss_aim_point_m"]) < 0.3 and float(info["position_error_m"]) == float(info["miss_aim_point_m"])


def test_navigation_floor_with_the_angle_bias_against_an_independent_solve():
    """The stop point p* where the biased estimate meets the believed target, solved independently in
    NumPy/SciPy (fsolve on p_est(p) - R(phi_0) o = 0, angles scaled by 1 + a off the platform boresight),
    to 1e-9 m; with a = 0 the closed form |R(phi_0) o / (1 + b) - o|; with the boresight on the beacon
    at the stop point the angle bias does nothing."""
    import numpy as np
    from scipy.optimize import fsolve
    from scipy.spatial.transform import Rotation

    from asteroid_gnc.navigation import navigation_floor_m

    rng = np.random.default_rng(11)
    for _ in range(6):
        phi0 = rng.normal(size=3) * 0.01
        o = rng.normal(size=3)
        o *= 10.0 / np.linalg.norm(o)
        b, a = rng.uniform(-0.1, 0.1, 2)
        # put the beacon in front of the platform, within 40 deg of the boresight -Z_P, seen from o
        bore = -o / np.linalg.norm(o)
        tilt = Rotation.from_rotvec(np.cross(bore, rng.normal(size=3)) * 0.5)
        want_z = tilt.apply(bore)
        C_AP = (
            Rotation.align_vectors([want_z], [[0.0, 0.0, -1.0]])[0].as_matrix()
            @ Rotation.from_rotvec([0.0, 0.0, rng.uniform(0, 6)]).as_matrix()
        )
        o_bel = Rotation.from_rotvec(phi0).apply(o)

        def est(p):
            ell = C_AP.T @ (-p) / np.linalg.norm(p)
            th = np.arcsin(ell[:2]) * (1 + a)
            lam = np.array([np.sin(th[0]), np.sin(th[1]), -np.sqrt(1 - np.sin(th[0]) ** 2 - np.sin(th[1]) ** 2)])
            return -(1 + b) * np.linalg.norm(p) * (C_AP @ lam)

        p_star = fsolve(lambda p: est(p) - o_bel, o_bel, xtol=1e-12)
        assert np.linalg.norm(est(p_star) - o_bel) < 1e-10  # solved
        want = np.linalg.norm(p_star - o)
        got = float(navigation_floor_m(phi0, o, np.float64(b), np.float64(a), C_AP))
        assert got == pytest.approx(want, abs=1e-9)
        closed = np.linalg.norm(o_bel / (1 + b) - o)
        assert float(navigation_floor_m(phi0, o, np.float64(b))) == pytest.approx(closed, abs=1e-12)
        assert float(navigation_floor_m(phi0, o, np.float64(b), np.float64(0.0), C_AP)) == pytest.approx(
            closed, abs=1e-9
        )
    # the boresight on the beacon at the stop point: the angles are zero there and their bias does nothing
    o = np.array([0.0, 0.0, 10.0])
    on_beacon = np.eye(3)  # -Z_P = -Z_A: from the stop point (above the beacon) the beacon is straight below
    got = float(navigation_floor_m(np.zeros(3), o, np.float64(0.05), np.float64(0.1), on_beacon))
    assert got == pytest.approx(10.0 - 10.0 / 1.05, abs=1e-9)
