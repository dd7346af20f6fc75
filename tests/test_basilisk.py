"""Basilisk flight (asteroid_gnc.integrations.basilisk) against our simulator.

The tests that run Basilisk are in the long tier (tests/conftest.py LONG) and skip, by importorskip, where
the optional extra (``pip install 'asteroid_gnc[basilisk]'``) is missing; the mesh and the command's input
checks need no Basilisk.
"""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from asteroid_gnc import cli, measurement, rollout, scenario
from asteroid_gnc.config import make_config
from asteroid_gnc.env import OBS_SCALE, Env
from asteroid_gnc.integrations import basilisk as B
from asteroid_gnc.physics import dynamics, gravity


def _episode(env, seed=0, index=0):
    """(params, x0, state, obs) of one episode: its parameters, the drawn initial state (before the burn), and
    our reset's state and observation after the burn."""
    kp, kr, _, _ = rollout.episode_keys(seed, jnp.asarray([index]))
    params = env.sample_params(kp[0])
    U = scenario.UniformBlock(kr[0], 16, env.dtype)
    x0 = scenario.sample_initial_state(None, env.config, params, U)
    state, obs = jax.jit(env.reset)(kr[0], params)
    return params, x0, state, obs


# ------------------------------------------------------------------------------------ no Basilisk needed
@pytest.mark.parametrize("axes", [(300.0, 200.0, 200.0), (400.0, 250.0, 150.0)])
def test_ellipsoid_mesh_is_closed_outward_and_converges(axes, record_property):
    """Every vertex on the ellipsoid, every edge shared by two faces of opposite sense (a closed, oriented
    surface: V - E + F = 2), faces outward (positive volume), and the inscribed volume's deficit shrinking
    ~4x per subdivision level toward (4/3) pi abc."""
    exact = 4.0 / 3.0 * np.pi * np.prod(axes)
    deficits = []
    for level in (2, 3, 4):
        v, f = B.ellipsoid_mesh(axes, level)
        assert f.shape == (20 * 4**level, 3)
        np.testing.assert_allclose(np.sum((v / np.asarray(axes)) ** 2, axis=1), 1.0, atol=1e-12)
        edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        directed = {tuple(e) for e in edges}
        assert len(directed) == len(edges)  # no directed edge twice: consistently oriented
        assert all((b, a) in directed for a, b in directed)  # each edge has its twin: closed
        assert len(v) - len(edges) // 2 + len(f) == 2
        tri = v[f]
        volume = np.sum(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2]))) / 6.0
        assert 0 < volume < exact
        deficits.append(1 - volume / exact)
    assert 3.0 < deficits[0] / deficits[1] < 5.0 and 3.0 < deficits[1] / deficits[2] < 5.0
    assert deficits[1] < 0.01  # the default level 3: within 1 % of the ellipsoid's volume
    v, f = B.ellipsoid_mesh(axes, 3)
    c = v[f].mean(axis=1)  # facet centroids: how far inside the ellipsoid, along the ray from its centre
    sag = np.linalg.norm(c, axis=1) * (1.0 / np.sqrt(np.sum((c / np.asarray(axes)) ** 2, axis=1)) - 1.0)
    assert np.all(sag > 0)
    record_property(
        "summary",
        f"basilisk mesh, level 3 (1,280 faces) of {axes[0]:.0f} x {axes[1]:.0f} x {axes[2]:.0f} m: volume "
        f"{100 * deficits[1]:.2f} % short, facet centroids up to {sag.max():.2f} m inside",
    )


def test_first_command_difference():
    """The first step where two command sequences part, a step only one of them flew counting as one."""
    a = np.zeros((5, 12), bool)
    b = a.copy()
    assert B.first_command_difference(a, b) == -1
    b[3, 7] = True
    assert B.first_command_difference(a, b) == 3
    assert B.first_command_difference(a, a[:4]) == 4


def test_basilisk_command_refuses_bad_input(tmp_path, capsys):
    """One-line errors and exit 2 before any work: a policy that is not a trained policy file, a Basilisk
    step that does not divide ours, an output path that is a folder, a config override that is malformed,
    unknown or asks for float32."""
    cases = [
        (["--policy", "drdv"], "shipped policy name"),
        (["--bsk-dt", "0.7"], "must divide"),
        (["--json", str(tmp_path)], "is a folder"),
        (["--episodes", "0"], "out of range"),
        (["--set", "sim.dtype=float32"], "float64 only"),
        (["--set", "task.no_such_field=1"], "no_such_field"),
        (["--set", "task.range_scale_estimate"], "FIELD=VALUE"),
    ]
    for extra, words in cases:
        try:
            code = cli.main(["basilisk", "--quiet", *extra])
        except SystemExit as e:  # argparse's own errors
            code = e.code
        err = capsys.readouterr().err
        assert code == 2 and words in err and len(err.strip().splitlines()) == 1, (code, err)


# ------------------------------------------------------------------------------------ Basilisk
@pytest.fixture(scope="module")
def bsk():
    return pytest.importorskip("Basilisk")


def test_thrusters_off_trajectory_matches_within_the_gravity_model_difference(bsk, record_property):
    """Episode 0's drawn initial state drifted 600 s with the thrusters off (gravity and SRP) in Basilisk
    (polyhedron of 1,280 faces, RK4 1 s) and in our simulator (exact ellipsoid, RK4 2 s). The tolerance is the
    gravity-model difference integrated twice along our trajectory, dr <= int_0^T (T - t) |g_poly - g_ell| dt
    (dv <= int_0^T |g_poly - g_ell| dt), doubled for what the bound leaves out (both integrators' errors, the
    growth through the gravity gradient, mu T^2 / r^3 < 1 %). Basilisk's point-mass gravity, flown the same way,
    must miss that tolerance: the check tells the fields apart."""
    env = Env("paper")
    params, x0, _, _ = _episode(env)
    T, dt = 600.0, float(env.config.sim.dt_s)
    n = int(T / dt)
    zero = jnp.zeros_like(params.phys.thrust_max_N)
    step = jax.jit(lambda t, x: dynamics.rk4_steps(env.model, params.phys, t, x, zero, dt, 5)[:2])
    t, x, path = jnp.zeros(()), x0, [np.asarray(x0.r_A)]
    for _ in range(n // 5):
        t, x = step(t, x)
        path.append(np.asarray(x.r_A))
    path = np.asarray(path)  # every 10 s
    poly = B.polyhedral_model(params.phys.axes_m, float(params.phys.mu), 3)
    dg = B.gravity_difference(poly, params.phys.axes_m, float(params.phys.mu), path)
    ts = np.linspace(0.0, T, len(path))
    g_min = np.min(np.linalg.norm(np.asarray(dynamics.gravity_A(env.model, params.phys, jnp.asarray(path))), axis=-1))
    tol_r = 2.0 * np.trapezoid((T - ts) * dg, ts)
    tol_v = 2.0 * np.trapezoid(dg, ts)
    ep = B.BasiliskEpisode(env, params, x0, bsk_dt_s=1.0)
    ep.command(np.zeros(12, bool), T)
    ep.advance(T)
    xb, tb = ep.state()
    assert tb == pytest.approx(T)
    err_r = np.linalg.norm(np.asarray(xb.r_A) - np.asarray(x.r_A))
    err_v = np.linalg.norm(np.asarray(xb.v_A) - np.asarray(x.v_A))
    moved = np.linalg.norm(path[-1] - path[0])
    assert moved > 20.0  # a real drift, not a state at rest
    assert 0 < tol_r < 0.01 and err_r <= tol_r, (err_r, tol_r)
    assert err_v <= tol_v, (err_v, tol_v)
    pm = B.BasiliskEpisode(env, params, x0, bsk_dt_s=1.0, gravity="point_mass")
    pm.command(np.zeros(12, bool), T)
    pm.advance(T)
    err_pm = np.linalg.norm(np.asarray(pm.state()[0].r_A) - np.asarray(x.r_A))
    assert err_pm > 10 * tol_r
    record_property(
        "summary",
        f"basilisk, thrusters off {T:.0f} s ({moved:.1f} m of drift): |dr| {1e3 * err_r:.3f} mm (tolerance "
        f"{1e3 * tol_r:.3f} mm), |dv| {1e6 * err_v:.3f} um/s (tolerance {1e6 * tol_v:.3f} um/s); with Basilisk's "
        f"point-mass gravity |dr| {1e3 * err_pm:.1f} mm; |g_poly - g_ell| along the path <= {dg.max():.2e} m/s^2 "
        f"({dg.max() / g_min:.1e} of g)",
    )


def test_one_pulse_delta_v_is_the_impulse(bsk, record_property):
    """Thrusters 11 and 12 (no net torque about a centred centre of mass) fire for one 6 s guidance period
    between two periods off. Basilisk's change of the centre of mass's velocity, less the same run with the
    thrusters off, is the rocket equation's Isp g ln(m0 / m1) along C_NB d (the impulse F T / m0 to its
    1 + dm / 2 m0), to 1e-5; so is ours; the propellant used is F T / (Isp g). A command read one Basilisk
    step late would be 1/6 off."""
    env = Env("paper")
    params, x0, _, _ = _episode(env)
    params = params._replace(phys=params.phys._replace(com0_B=jnp.zeros(3)))
    x0 = x0._replace(w_B=jnp.zeros(3))
    pair = [10, 11]
    period = float(env.config.sim.guidance_period_s)
    runs = {}
    for fire in (True, False):
        ep = B.BasiliskEpisode(env, params, x0, bsk_dt_s=1.0)
        v0, m0 = ep.com_velocity_N(), ep.mass_kg()
        for k in range(3):
            on = np.zeros(12, bool)
            on[pair] = fire and k == 1
            ep.command(on, period)
            ep.advance(period)
        runs[fire] = (ep.com_velocity_N() - v0, m0 - ep.mass_kg())
    dv = runs[True][0] - runs[False][0]
    S = env.config.spacecraft
    thrust = np.asarray(params.phys.thrust_max_N)[pair]
    isp_g = S.isp_s * S.g_ref_ms2
    fuel = thrust.sum() * period / isp_g
    m0 = float(params.phys.m0)
    C_NB = B._dcm(pytest.importorskip("Basilisk.utilities.RigidBodyKinematics"), x0.q_BN)
    direction = C_NB @ env.model.directions[pair[0]]
    want = isp_g * np.log(m0 / (m0 - fuel)) * direction
    assert np.linalg.norm(dv - want) <= 1e-5 * np.linalg.norm(want), (dv, want)
    assert np.linalg.norm(want - C_NB @ env.model.directions[pair].T @ thrust * period / m0) < 1e-4 * np.linalg.norm(
        want
    )
    assert runs[True][1] - runs[False][1] == pytest.approx(fuel, rel=1e-8)
    # ours, the same pulse
    thr = np.zeros(12)
    thr[pair] = thrust
    _, x1, _ = dynamics.rk4_steps(
        env.model, params.phys, jnp.zeros(()), x0, jnp.asarray(thr), float(env.config.sim.dt_s), 3
    )
    _, x0b, _ = dynamics.rk4_steps(
        env.model, params.phys, jnp.zeros(()), x0, jnp.zeros(12), float(env.config.sim.dt_s), 3
    )
    rbk = pytest.importorskip("Basilisk.utilities.RigidBodyKinematics")

    def v_N(x):  # inertial velocity of the centre of mass from the rotating-frame state
        return B._dcm(rbk, x.q_AN) @ (np.asarray(x.v_A) + np.cross(np.asarray(x.w_A), np.asarray(x.r_A)))

    dv_ours = v_N(x1) - v_N(x0b)
    assert np.linalg.norm(dv_ours - want) <= 1e-5 * np.linalg.norm(want)
    record_property(
        "summary",
        f"basilisk, one 6 s pulse of thrusters 11 + 12: |dv| {1e3 * np.linalg.norm(dv):.4f} mm/s, rocket equation "
        f"{1e3 * np.linalg.norm(want):.4f} mm/s (relative difference Basilisk "
        f"{np.linalg.norm(dv - want) / np.linalg.norm(want):.1e}, ours {np.linalg.norm(dv_ours - want) / np.linalg.norm(want):.1e})",
    )


@pytest.mark.parametrize("preset, sets", [("paper", {}), ("aim-point", {"task.seeker_frame": "asteroid"})])
def test_observation_from_basilisk_state_is_ours(bsk, preset, sets):
    """Our state after the open-loop burn (t = 10 s: the asteroid turned, the mass and the centre of mass
    moved) handed to Basilisk and read back (Basilisk's hub point B, MRPs, inertial frame): the same state to
    rounding, and our observation of it (the real seeker in mode site; the virtual seeker in the carried
    frame, with the knowledge errors, in mode aim_point) the same to 1e-9 in every scaled channel."""
    env = Env(make_config(preset, **sets))
    params, _, state, obs = _episode(env, seed=3, index=1)
    ep = B.BasiliskEpisode(env, params, state.phys, float(state.t))
    xb, tb = ep.state()
    assert tb == pytest.approx(float(state.t))
    x = state.phys
    assert float(x.m) < float(params.phys.m0) and abs(float(x.q_AN[0])) < 1.0
    for k in ("r_A", "v_A", "q_BN", "w_B", "m", "q_AN", "w_A"):
        np.testing.assert_allclose(np.asarray(getattr(xb, k)), np.asarray(getattr(x, k)), rtol=0, atol=1e-9)

    @jax.jit
    def observe(x):
        noise = (jnp.asarray(0.3), jnp.asarray(-1.1))
        meas = measurement.measure(env.config, None, x, state.q_BN0, state.q_PN, params, state.t, noise).meas
        return env._obs(meas, state.prev_meas, env.config.sim.guidance_period_s, x, state.q_BN0, params, state.t)

    o_ours, o_bsk = np.asarray(observe(x)), np.asarray(observe(jax.tree.map(jnp.asarray, xb)))
    assert np.all(np.abs(o_ours) > 0) and np.all(np.isfinite(o_ours))
    np.testing.assert_allclose(o_bsk, o_ours, rtol=0, atol=1e-9)
    # and Basilisk's own view: its state message's centre of mass, in A, is our r_A
    st = ep.sc.scStateOutMsg.read()
    C_NA = B._dcm(pytest.importorskip("Basilisk.utilities.RigidBodyKinematics"), x.q_AN)
    np.testing.assert_allclose(C_NA.T @ np.asarray(st.r_CN_N), np.asarray(x.r_A), atol=1e-9)
    assert OBS_SCALE.shape == o_ours.shape


def test_command_flies_both_simulators(bsk, tmp_path):
    """``asteroid-gnc basilisk`` on two episodes of the shipped compact: both sections carry evaluate's JSON
    keys, the CSV one row per episode with both simulators, the episodes land in both, and the terminal
    positions agree within metres (the same episodes and flight software; the simulators differ in gravity
    model and integrator). Our side of the comparison is the episode evaluate flies."""
    js, cs = tmp_path / "b.json", tmp_path / "b.csv"
    code = cli.main(
        ["basilisk", "--policy", "compact", "--episodes", "2", "--seed", "5", "--json", str(js), "--csv", str(cs)]
        + ["--quiet"]
    )
    assert code == 0
    doc = json.loads(js.read_text())
    evaluate_keys = {
        "policy", "preset", "overrides", "dtype", "episodes", "seed", "good_landing_pct", "good_landing_ci95",
        "good_landing_aim_pct", "good_landing_aim_ci95", "terminal_position_cm", "terminal_velocity_cms",
        "rotational_velocity_mrads", "fuel_kg", "miss_aim_point_cm", "arrival_angle_deg", "causes", "backend",
        "wall_s", "env_steps",
    }  # fmt: skip
    for sim in ("basilisk", "asteroid_gnc"):
        assert evaluate_keys <= set(doc[sim]), evaluate_keys - set(doc[sim])
        assert doc[sim]["causes"] == {"landed": 2}
    assert doc["criterion"] == "paper"
    d = doc["agreement"]["terminal_position_difference_m"]
    assert 0 < d["max"] < 5.0
    fc = doc["agreement"]["first_command_difference_step"]
    assert doc["agreement"]["identical_commands"] + (0 if fc is None else fc["n"]) == 2
    rows = cs.read_text().splitlines()
    assert len(rows) == 3 and rows[0].startswith("episode,cause_bsk")
    # our side is the episode monte_carlo flies (the same draws; the JAX policy, greedy)
    from asteroid_gnc.evaluation import monte_carlo
    from asteroid_gnc.policies import flight_config, make_policy

    env = Env(flight_config("compact", "paper", {"sim.dtype": "float64"}))
    res = monte_carlo(env, make_policy("compact", env, mode="greedy"), 2, seed=5, progress=False)
    ours = [r for r in csv_rows(cs)]
    np.testing.assert_allclose([float(r["fuel_kg_ours"]) for r in ours], res["fuel_kg"], rtol=1e-6)
    np.testing.assert_allclose([float(r["t_s_ours"]) for r in ours], res["t_s"])


def csv_rows(path):
    import csv

    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_gravity_difference_is_small_far_and_grows_near_the_surface(bsk):
    """Basilisk's polyhedron (level 3) against our exact field: under 1e-3 of g at 1 km, larger near the
    surface (the facets' sag), and the point-mass field is far worse at 1 km (J2 of the elongated body)."""
    axes, mu = np.array([280.0, 175.0, 175.0]), 11.0
    poly = B.polyhedral_model(axes, mu, 3)
    far = np.array([[1000.0, 0.0, 0.0], [0.0, 0.0, 1000.0], [600.0, 600.0, 300.0]])
    g = np.linalg.norm(np.asarray(gravity.ellipsoid_acceleration(far, axes, mu, form="general")), axis=-1)
    dg = B.gravity_difference(poly, axes, mu, far)
    assert np.all(dg < 1e-3 * g)
    near = B.gravity_difference(poly, axes, mu, np.array([[0.0, 0.0, 185.0]]))
    assert near[0] > dg.max()
    pm = np.linalg.norm(
        np.asarray(gravity.point_mass_acceleration(far, mu))
        - np.asarray(gravity.ellipsoid_acceleration(far, axes, mu, form="general")),
        axis=-1,
    )
    assert np.all(pm > 10 * dg)
