"""Environment: shapes, determinism, initial conditions, seeker geometry, rewards, terminations."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from asteroid_gnc import env as E
from asteroid_gnc import outcome, scenario, sensors
from asteroid_gnc.config import PRESETS
from asteroid_gnc.env import Env
from asteroid_gnc.physics import quaternion as quat


@functools.cache
def _jits(env):
    """jit(vmap(sample_params)), jit(vmap(reset)), jit(vmap(step)) and jit(step), once per env."""
    return (
        jax.jit(jax.vmap(env.sample_params)),
        jax.jit(jax.vmap(env.reset)),
        jax.jit(jax.vmap(env.step)),
        jax.jit(env.step),
    )


def batch_step(env):
    return _jits(env)[2]


def jit_step(env):
    return _jits(env)[3]


def _batch(env, n, seed=0):
    keys = jax.random.split(jax.random.PRNGKey(seed), n)
    params = _jits(env)[0](keys)
    state, obs = _jits(env)[1](keys, params)
    return keys, params, state, obs


@pytest.fixture(scope="module")
def env64():
    return Env("paper")


@pytest.mark.parametrize("preset, dtype", [(p, "float32") for p in PRESETS] + [("paper", "float64")])
def test_reset_and_step_every_preset(preset, dtype):
    env = Env(preset, dtype=dtype)
    keys, params, state, obs = _batch(env, 8)
    assert obs.shape == (8, E.OBS_DIM) and obs.dtype == jnp.dtype(dtype)
    step = batch_step(env)
    for i in range(3):
        act = jax.random.bernoulli(jax.random.PRNGKey(i), 0.3, (8, 12)).astype(dtype)
        state, obs, r, term, trunc, info = step(keys, state, act, params)
    assert np.all(np.isfinite(np.asarray(obs))) and np.all(np.isfinite(np.asarray(r)))
    assert r.dtype == jnp.dtype(dtype) and state.phys.r_A.dtype == jnp.dtype(dtype)
    assert set(info["reward_terms"]) == set(outcome.REWARD_TERMS)
    np.testing.assert_allclose(np.asarray(sum(info["reward_terms"].values())), np.asarray(r), rtol=1e-6)


def test_same_seed_gives_bitwise_identical_trajectories(env64):
    def roll(seed):
        keys, params, state, obs = _batch(env64, 16, seed)
        step = batch_step(env64)
        traj = [np.asarray(obs)]
        for i in range(20):
            act = jax.random.bernoulli(jax.random.PRNGKey(100 + i), 0.3, (16, 12)).astype(jnp.float64)
            ks = jax.vmap(lambda k: jax.random.fold_in(k, i))(keys)
            state, obs, r, *_ = step(ks, state, act, params)
            traj.append(np.asarray(obs))
        return np.stack(traj), np.asarray(state.phys.r_A)

    a, ra = roll(3)
    b, rb = roll(3)
    c, _ = roll(4)
    assert np.array_equal(a, b) and np.array_equal(ra, rb)
    assert not np.array_equal(a, c)


def test_initial_conditions_follow_table_3():
    env = Env("paper", open_loop_burn_s=0.0)
    cfg = env.config
    keys = jax.random.split(jax.random.PRNGKey(1), 2000)
    params = jax.vmap(env.sample_params)(keys)
    x0 = jax.vmap(lambda k, p: scenario.sample_initial_state(k, cfg, p))(keys, params)
    site = np.asarray(params.site_A)
    r_ts = np.asarray(x0.r_A) - site
    rng = np.linalg.norm(r_ts, axis=1)
    assert rng.min() >= 800 - 1e-9 and rng.max() <= 1000 + 1e-9
    r_ts /= rng[:, None]
    r_at = site / np.linalg.norm(site, axis=1, keepdims=True)
    offset = np.degrees(np.arccos(np.clip(np.sum(r_ts * r_at, 1), -1, 1)))
    assert offset.max() <= 45 + 1e-6 and offset.max() > 44
    v = np.asarray(x0.v_A)
    speed = np.linalg.norm(v, axis=1)
    assert speed.min() >= 0.05 - 1e-12 and speed.max() <= 0.10 + 1e-12
    heading = np.degrees(np.arccos(np.clip(np.sum(-r_ts * v / speed[:, None], 1), -1, 1)))
    assert heading.max() <= 22.5 + 1e-6 and heading.max() > 22
    minus_z_N = -np.asarray(jax.vmap(quat.to_dcm)(x0.q_BN))[:, :, 2]
    att = np.degrees(np.arccos(np.clip(np.sum(minus_z_N * -r_ts, 1), -1, 1)))
    assert att.max() <= 11.3 + 1e-6 and att.max() > 11
    w = np.asarray(x0.w_B)
    assert np.abs(w).max() <= 0.05 and np.abs(w).max() > 0.049
    # asteroid: Table 4
    ax = np.asarray(params.phys.axes_m)
    assert np.all(ax[:, 1] == ax[:, 2]) and np.all(ax[:, 0] >= ax[:, 1]) and ax[:, 0].max() <= 300
    assert ax[:, 2].min() >= 150
    # failures: p = 0.5, scale in [0.5, 1]
    failed = np.asarray(params.fail_index) >= 0
    assert abs(failed.mean() - 0.5) < 0.05
    fs = np.asarray(params.fail_scale)[failed]
    assert fs.min() >= 0.5 and fs.max() <= 1.0


def test_landing_site_on_surface_and_uniform_by_area():
    env = Env("paper", c_range_m=(150.0, 150.0), a_max_m=300.0)
    axes = jnp.asarray([300.0, 150.0, 150.0])
    keys = jax.random.split(jax.random.PRNGKey(2), 20000)
    p, n = jax.vmap(lambda k: scenario.surface_point_uniform(k, axes))(keys)
    p, n = np.asarray(p), np.asarray(n)
    np.testing.assert_allclose(np.sum(p**2 / np.asarray(axes) ** 2, axis=1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, rtol=1e-12)
    assert np.all(np.sum(p * n, axis=1) > 0)
    # expected E|x|/a under the surface-area measure of the prolate spheroid, by quadrature over the
    # parametrisation x = a cos t: dA = 2 pi c sin t sqrt(a^2 sin^2 t + c^2 cos^2 t) dt
    a, c = 300.0, 150.0
    t = np.linspace(0, np.pi, 200001)
    dA = np.sin(t) * np.sqrt(a**2 * np.sin(t) ** 2 + c**2 * np.cos(t) ** 2)
    expected = np.trapezoid(np.abs(np.cos(t)) * dA, t) / np.trapezoid(dA, t)
    sample = np.abs(p[:, 0]) / a
    assert abs(sample.mean() - expected) < 4 * sample.std() / np.sqrt(len(sample))
    # the naive uniform-direction draw would be biased towards the ends: the test can tell
    u = np.random.default_rng(0).normal(size=(20000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    assert abs(np.abs(u[:, 0]).mean() - expected) > 10 * sample.std() / np.sqrt(len(sample))
    assert env.config.asteroid.c_range_m == (150.0, 150.0)


def test_seeker_angles_zero_on_boresight_and_match_geometry():
    env = Env("paper", attitude_error_deg=(0.0, 0.0), open_loop_burn_s=0.0)
    keys = jax.random.split(jax.random.PRNGKey(5), 50)
    params = jax.vmap(env.sample_params)(keys)
    x0 = jax.vmap(lambda k, p: scenario.sample_initial_state(k, env.config, p))(keys, params)
    dcm_SN = jax.vmap(lambda q: quat.to_dcm(q).T)(x0.q_BN)
    tr = jax.vmap(sensors.seeker_truth)(x0.r_A, x0.q_AN, params.site_A, dcm_SN)
    assert np.abs(np.asarray(tr.theta_u)).max() < 1e-9 and np.abs(np.asarray(tr.theta_v)).max() < 1e-9
    assert np.all(np.asarray(tr.in_front))
    # a target displaced by angle phi along body +x reads theta_u = phi
    q = jnp.asarray([1.0, 0, 0, 0])
    phi = 0.3
    t = sensors.seeker_truth(jnp.zeros(3), q, jnp.asarray([np.sin(phi), 0.0, -np.cos(phi)]) * 100, jnp.eye(3))
    assert abs(float(t.theta_u) - phi) < 1e-12 and abs(float(t.theta_v)) < 1e-12 and abs(float(t.range_m) - 100) < 1e-9


def _near_landing_state(env, params, state, dist, speed, w=(0.0, 0.0, 0.0)):
    """Put the spacecraft `dist` m from the site along the normal, closing at `speed` m/s."""
    site, n = params.site_A, params.normal_A
    phys = state.phys._replace(r_A=site + dist * n, v_A=-speed * n, w_B=jnp.asarray(w, site.dtype))
    return state._replace(phys=phys, min_range=jnp.asarray(dist, site.dtype))


def test_good_landing_terminates_with_bonus_on_the_substep(env64):
    keys, params, state, obs = _batch(env64, 1, 7)
    p = jax.tree.map(lambda a: a[0], params)
    s = jax.tree.map(lambda a: a[0], state)
    s = _near_landing_state(env64, p, s, 10.05, 0.04)  # crosses 10 m after 2 s
    s2, obs, r, term, trunc, info = jit_step(env64)(keys[0], s, jnp.zeros(12), p)
    assert bool(term) and not bool(trunc) and int(info["cause"]) == E.LANDED and bool(info["good_landing"])
    assert float(s2.t - s.t) == 2.0  # froze at the first 2 s RK4 step inside the 10 m sphere
    assert float(info["reward_terms"]["landing"]) == env64.config.reward.zeta
    assert float(info["position_error_m"]) < 0.04 * 2.0
    # stepping again is a no-op
    s3, _, r3, term3, _, _ = jit_step(env64)(keys[0], s2, jnp.ones(12), p)
    assert bool(term3) and float(r3) == 0.0 and np.array_equal(np.asarray(s3.phys.r_A), np.asarray(s2.phys.r_A))


def test_fast_landing_is_not_good_and_rate_violation_is_penalized(env64):
    keys, params, state, _ = _batch(env64, 1, 8)
    p = jax.tree.map(lambda a: a[0], params)
    s = jax.tree.map(lambda a: a[0], state)
    step = jit_step(env64)
    s_fast = _near_landing_state(env64, p, s, 10.3, 0.2)
    _, _, r, term, _, info = step(keys[0], s_fast, jnp.zeros(12), p)
    assert bool(term) and int(info["cause"]) == E.LANDED and not bool(info["good_landing"])
    assert float(info["reward_terms"]["landing"]) == 0.0 and float(info["reward_terms"]["violation"]) == 0.0
    s_spin = _near_landing_state(env64, p, s, 300.0, 0.05, w=(0.12, 0.0, 0.0))
    _, _, r, term, _, info = step(keys[0], s_spin, jnp.zeros(12), p)
    assert bool(term) and int(info["cause"]) == E.RATE
    assert float(info["reward_terms"]["violation"]) == env64.config.reward.kappa


def test_non_finite_state_ends_episode_as_numerical(env64):
    keys, params, state, _ = _batch(env64, 1, 9)
    p = jax.tree.map(lambda a: a[0], params)
    s = jax.tree.map(lambda a: a[0], state)
    bad = s._replace(phys=s.phys._replace(v_A=jnp.asarray([jnp.inf, 0.0, 0.0])))
    s2, obs, r, term, trunc, info = jit_step(env64)(keys[0], bad, jnp.zeros(12), p)
    assert bool(term) and int(info["cause"]) == E.NUMERICAL
    assert np.all(np.isfinite(np.asarray(obs))) and np.isfinite(float(r))
    assert np.array_equal(np.asarray(s2.phys.r_A), np.asarray(bad.phys.r_A))  # not propagated further


def test_reset_with_a_non_finite_burn_ends_as_numerical_with_a_finite_state(env64):
    """A burn that leaves a non-finite state (here: gravity parameter inf) ends the episode at reset as
    `numerical`, from the drawn (finite) state, and the observation is finite."""
    keys, params, _, _ = _batch(env64, 1, 12)
    p = jax.tree.map(lambda a: a[0], params)
    bad = p._replace(phys=p.phys._replace(mu=jnp.asarray(jnp.inf)))
    s, obs = jax.jit(env64.reset)(keys[0], bad)
    assert bool(s.done) and int(s.cause) == E.NUMERICAL and float(s.t) == 0.0
    assert all(np.all(np.isfinite(np.asarray(v))) for v in jax.tree.leaves(s.phys))
    assert np.all(np.isfinite(np.asarray(obs)))
    good, _ = jax.jit(env64.reset)(keys[0], p)
    assert not bool(good.done) and int(good.cause) == E.RUNNING


def test_empty_tank_stops_the_thrust_and_the_mass_stays_at_the_dry_mass():
    """Isp 1 s: one 6 s period of all 12 thrusters would burn 12 * 6 / 9.8 = 7.3 kg; with 2 kg of
    propellant the thrust is scaled so the tank runs dry within the period, the mass ends at the dry
    mass (to rounding) and later periods get no thrust: the velocity changes as with no thrusters."""
    env = Env("paper", **{"spacecraft.isp_s": 1.0, "spacecraft.propellant_kg": 2.0, "initial.open_loop_burn_s": 0.0})
    keys, params, state, _ = _batch(env, 1, 13)
    p = jax.tree.map(lambda a: a[0], params)
    s = jax.tree.map(lambda a: a[0], state)
    dry = float(p.phys.m0) - 2.0
    assert float(s.phys.m) == pytest.approx(float(p.phys.m0), abs=1e-12)
    on = jnp.ones(12)
    s1, *_ = jit_step(env)(keys[0], s, on, p)
    assert float(s1.phys.m) == pytest.approx(dry, abs=1e-9) and float(s1.phys.m) >= dry - 1e-9
    s2, *_ = jit_step(env)(keys[0], s1, on, p)
    s2_off, *_ = jit_step(env)(keys[0], s1, jnp.zeros(12), p)
    assert float(s2.phys.m) == pytest.approx(dry, abs=1e-9)
    np.testing.assert_allclose(np.asarray(s2.phys.v_A), np.asarray(s2_off.phys.v_A), rtol=0, atol=1e-12)
    # with propellant to spare the same command burns the full 7.3 kg
    env_full = Env("paper", **{"spacecraft.isp_s": 1.0, "initial.open_loop_burn_s": 0.0})
    s_f, *_ = jit_step(env_full)(keys[0], s, on, p)
    assert float(p.phys.m0) - float(s_f.phys.m) == pytest.approx(
        float(jnp.sum(p.phys.thrust_max_N)) * 6.0 / 9.8, rel=1e-9
    )


def test_observation_safe_when_receding_or_at_zero_range(env64):
    keys, params, state, _ = _batch(env64, 1, 10)
    p = jax.tree.map(lambda a: a[0], params)
    s = jax.tree.map(lambda a: a[0], state)
    rec = _near_landing_state(env64, p, s, 200.0, -0.05)  # moving away: v_c < 0
    rec = rec._replace(prev_meas=rec.prev_meas.at[2].set(100.0))  # measured range grew: v_c < 0
    _, obs, _, _, _, _ = jit_step(env64)(keys[0], rec, jnp.zeros(12), p)
    raw = np.asarray(obs) * E.OBS_SCALE
    assert np.all(np.isfinite(raw)) and raw[5] == env64.config.task.time_limit_s
    zero = s._replace(prev_meas=jnp.zeros(3))
    obs0 = env64._obs(jnp.zeros(3), jnp.zeros(3), 6.0, zero.phys, zero.q_BN0, p, zero.t)
    assert np.all(np.isfinite(np.asarray(obs0)))


def test_field_of_regard_divergence_and_time_limit(env64):
    keys, params, state, _ = _batch(env64, 1, 13)
    p = jax.tree.map(lambda a: a[0], params)
    s = jax.tree.map(lambda a: a[0], state)
    step = jit_step(env64)
    # target 60 deg off the boresight: field of regard lost, penalized
    dcm_NB0 = np.asarray(quat.to_dcm(s.q_BN0))
    los_N = dcm_NB0 @ np.array([np.sin(np.radians(60)), 0.0, -np.cos(np.radians(60))])
    off = s._replace(
        phys=s.phys._replace(r_A=p.site_A - 300.0 * jnp.asarray(los_N), v_A=jnp.zeros(3), w_B=jnp.zeros(3)),
        min_range=jnp.asarray(300.0),
    )
    _, _, _, term, _, info = step(keys[0], off, jnp.zeros(12), p)
    assert bool(term) and int(info["cause"]) == E.FOR
    assert float(info["reward_terms"]["violation"]) == env64.config.reward.kappa
    # range 151 m above its running minimum: divergence
    div = _near_landing_state(env64, p, s, 500.0, 0.0)._replace(min_range=jnp.asarray(349.0))
    div = div._replace(phys=div.phys._replace(r_A=p.site_A + 500.0 * jnp.asarray(dcm_NB0[:, 2])))  # on boresight
    _, _, _, term, _, info = step(keys[0], div, jnp.zeros(12), p)
    assert bool(term) and int(info["cause"]) == E.DIVERGE
    # time limit: truncation, not termination, no penalty
    late = s._replace(t=jnp.asarray(env64.config.task.time_limit_s - 3.0))
    _, _, _, term, trunc, info = step(keys[0], late, jnp.zeros(12), p)
    assert bool(trunc) and not bool(term) and int(info["cause"]) == E.TIME
    assert float(info["reward_terms"]["violation"]) == 0.0


def test_plane_landing_mode():
    with pytest.raises(ValueError, match="surface_contact"):  # a touchdown is contact, not a landing
        Env("paper", landing_mode="plane", target_offset_m=0.0)
    env = Env("paper", landing_mode="plane", target_offset_m=0.0, surface_contact=False)  # the reference code
    keys, params, state, _ = _batch(env, 1, 14)
    p = jax.tree.map(lambda a: a[0], params)
    s = jax.tree.map(lambda a: a[0], state)
    # 0.1 m above the tangent plane, 5 m sideways, descending at 4 cm/s: crosses within one step
    e1 = np.cross(np.asarray(p.normal_A), [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    r = p.site_A + 0.1 * p.normal_A + 5.0 * jnp.asarray(e1)
    s = s._replace(phys=s.phys._replace(r_A=r, v_A=-0.04 * p.normal_A, w_B=jnp.zeros(3)), min_range=jnp.asarray(5.0))
    _, _, _, term, _, info = jit_step(env)(keys[0], s, jnp.zeros(12), p)
    assert bool(term) and int(info["cause"]) == E.LANDED
    assert abs(float(info["range_m"]) - 5.0) < 0.01
