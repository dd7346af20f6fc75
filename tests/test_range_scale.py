"""The on-board range-scale estimate (asteroid_gnc.range_scale): its least squares against an
independent NumPy solve, exact recovery of the scale (and of a failed thruster) from synthetic
readings its model describes exactly, the config's checks, and the estimate in the simulator."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import asteroid_gnc
from asteroid_gnc import range_scale as R

asteroid_gnc.enable_x64()


ATT_BIAS = np.array([-0.03, 0.05, -0.02])  # the attitude bias b_k - b_0 (k = 1..3) of the synthetic readings


def _synthetic(s, alpha, failed=None, frac=1.0, steps=150, seed=0, noise_m=0.0):
    """Readings p = s (r0 + v0 t + a_srp t^2 / 2 + sum_i f_i D_i + sum_k b_k E_k + D_g - beacon) + alpha q
    (+ noise): exactly the estimator's model; thrusters fired at random, the beacon on a turning body,
    the attitude bias's sensitivities G_k (known on board, as thrust_accelerations_N gives them) turning
    slowly, the true acceleration sum_i f_i a_i + sum_k b_k G_k + g."""
    rng = np.random.default_rng(seed)
    h = 6.0
    dirs = np.repeat(np.eye(3), 4, axis=0) * np.tile([1, 1, -1, -1], 3)[:, None]  # 12 thrusters, +-x, +-y, +-z
    r0 = np.array([800.0, -300.0, 400.0])
    v0 = np.array([-0.6, 0.2, -0.3])
    a_srp = np.array([2e-6, -1e-6, 5e-7])
    d_true = np.zeros(3)
    v_true = np.zeros(3)
    st = a_k = g_prev = g_att = None  # the previous step's commands and accelerations, set at its end
    out = []
    for k in range(steps):
        t = k * h
        beacon = 250.0 * np.array([np.cos(2e-4 * t), np.sin(2e-4 * t), 0.1])
        q = 30.0 * np.array([np.sin(0.01 * t), np.cos(0.013 * t), 0.5])
        g = -1e-5 * (r0 + d_true) / np.linalg.norm(r0 + d_true)  # any known acceleration will do
        p_true = r0 + v0 * t + 0.5 * a_srp * t * t + d_true - beacon
        p = s * p_true + alpha * q + rng.normal(size=3) * noise_m
        p, beacon, q = (jnp.asarray(x) for x in (p, beacon, q))
        if st is None:
            st = R.init(jnp.asarray(t), p, beacon, q, R.weight(p, 1e-3))
        else:
            st = R.update(st, a_k, g_prev, h, jnp.asarray(t), p, beacon, q, 1e-3, 0.05, 0.0, jnp.asarray(g_att))
        out.append(st)
        toward = dirs @ (-r0 / np.linalg.norm(r0)) > 0  # an approach: mostly the thrusters pushing inward
        cmd = (rng.random(12) < np.where(toward, 0.6, 0.15)).astype(float)
        a_k = jnp.asarray(cmd[:, None] * dirs * 2e-3)  # nominal: 1 N on 500 kg
        true_scale = np.ones(12)
        if failed is not None:
            true_scale[failed] = frac
        phase = 1e-3 * t + np.arange(3)[:, None] * np.array([0.7, 1.9, 2.3])
        g_att = 4e-3 * np.stack([np.sin(phase[:, 0]), np.cos(phase[:, 1]), np.sin(phase[:, 2] + 0.4)], axis=1)
        g_att = g_att * (cmd.sum() / 12.0)  # (3, 3): as large as a thrust direction off by a radian per unit bias
        a = np.sum(np.asarray(a_k) * true_scale[:, None], axis=0) + ATT_BIAS @ g_att + g
        d_true = d_true + v_true * h + 0.5 * a * h * h
        v_true = v_true + a * h
        g_prev = jnp.asarray(g)
    return out


def test_the_scale_is_recovered_exactly_from_readings_its_model_describes():
    """No noise, the model exact: s to 1e-6 (the ridge that keeps the first readings solvable), no failure claimed."""
    st = _synthetic(s=1.07, alpha=0.05)[-1]
    assert abs(float(st.scale) - 1.07) < 1e-6 and int(st.failed) == -1


def test_a_failed_thruster_is_named_and_the_scale_still_recovered():
    """Thruster 5 at 55 % of its nominal thrust: the one-thruster-failed hypothesis of thruster 5
    wins, and s is recovered to 1e-6; the no-failure fit alone would be biased by percents."""
    hist = _synthetic(s=0.93, alpha=-0.04, failed=5, frac=0.55)
    st = hist[-1]
    assert int(st.failed) == 5 and abs(float(st.scale) - 0.93) < 1e-6
    # the base fit (no failure hypothesis) on the same normal equations is off
    m = np.asarray(st.info)[: R.N_BASE, : R.N_BASE]
    base = np.linalg.solve(m, np.asarray(st.rhs)[: R.N_BASE])[R.I_SCALE]
    assert abs(base - 0.93) > 0.005


def test_the_bordered_solve_equals_thirteen_independent_least_squares():
    """solve() (one inverse, bordered updates) against NumPy's lstsq on each hypothesis's columns,
    rebuilt from the readings' rows: the same s, standard error and residual ordering."""
    hist = _synthetic(s=1.03, alpha=0.02, failed=9, frac=0.7, steps=150, noise_m=0.5)
    st = hist[-1]
    info, rhs, yy = (np.asarray(a) for a in (st.info, st.rhs, st.yy))
    fits = []
    for cols in [list(range(R.N_BASE))] + [list(range(R.N_BASE)) + [R.N_BASE + i] for i in range(12)]:
        m = info[np.ix_(cols, cols)]
        sol = np.linalg.solve(m, rhs[cols])
        cov = np.linalg.inv(m)
        fits.append((sol[R.I_SCALE], np.sqrt(cov[R.I_SCALE, R.I_SCALE]), yy - sol @ rhs[cols], sol[-1]))
    s, se, failed = (np.asarray(v) for v in R.solve(st))
    r0 = fits[0][2]
    cand = [(f[2], i) for i, f in enumerate(fits[1:]) if 0.3 <= 1 + f[3] / f[0] <= 1.0]
    best_res, best = min(cand)
    want = fits[best + 1] if r0 - best_res > R.FAILURE_CHI2 else fits[0]
    assert int(failed) == (best if r0 - best_res > R.FAILURE_CHI2 else -1)
    # rtol 1e-5: solve() adds a ridge of 1e-12 x the mean diagonal, the reference none
    np.testing.assert_allclose([float(s), float(se)], [want[0], want[1]], rtol=1e-5)


def test_config_refuses_the_estimate_where_it_cannot_work():
    from asteroid_gnc.config import make_config
    from asteroid_gnc.overrides import with_overrides

    with pytest.raises(ValueError, match="float64"):
        with_overrides(make_config("aim-point", dtype="float32"), {"task.range_scale_estimate": True})
    with pytest.raises(ValueError, match="aim_point"):
        with_overrides(make_config("paper"), {"task.range_scale_estimate": True})
    with pytest.raises(ValueError, match="range_scale_se_max"):
        with_overrides(make_config("aim-point"), {"task.range_scale_se_max": 0.0})


def test_in_the_simulator_the_estimate_finds_the_lidar_bias():
    """Twelve episodes of the shipped aim policy with sensor biases 0.1 (the attitude bias included: the
    thrust directions believed on board are off by up to ~7 deg): the estimate in use at the end is
    within 1 % of the drawn 1 + b in the median and within 2 % in nine of the twelve, where without it
    the error is |b| ~ U(0, 0.1) (median 5 %, under 2 % one time in five). A failed thruster
    confounded with the attitude bias can leave it several percent off: the Monte Carlo's median, p95
    and p99 are in docs/conops.md. The estimate in use moves by at most SCALE_STEP_MAX per guidance
    step. With the option off the state carries no estimator."""
    from asteroid_gnc import evaluation as ev
    from asteroid_gnc import rollout
    from asteroid_gnc.config import make_config
    from asteroid_gnc.env import Env
    from asteroid_gnc.overrides import with_overrides
    from asteroid_gnc.policies import make_policy

    biases = {f"sensors.{k}_bias_max": 0.1 for k in ("range", "angle", "attitude", "rate")}
    base = dict(biases, **{"task.seeker_frame": "asteroid"})
    env = Env(with_overrides(make_config("aim-point"), dict(base, **{"task.range_scale_estimate": True})))
    pol = make_policy("aim", env, mode="greedy")

    @jax.jit
    def fly(index):
        kp, kr, kpol, ks = rollout.episode_keys(5, index)
        params, state, obs = rollout.start(env, kp, kr)
        act = lambda c, o, s: ev.policy_act(env, pol, c, o, s, params)  # noqa: E731
        rec = lambda s0, s1, *_: s1.nav.scale - s0.nav.scale  # noqa: E731
        init = ev.policy_init(pol, kpol)
        (st, _, _, _), steps = rollout.run(env, act, init, state, obs, params, ks, 0, env.max_steps, record=rec)
        return params, st, steps

    params, st, dscale = fly(jnp.arange(12, dtype=jnp.int32))
    err = np.abs(np.asarray(st.nav.scale) - (1.0 + np.asarray(params.r_bias)))
    assert np.all(np.asarray(st.done)), np.asarray(st.cause)
    # the estimate in use never jumps: at most SCALE_STEP_MAX per guidance step (and it does move)
    dscale = np.abs(np.asarray(dscale))
    assert dscale.max() <= R.SCALE_STEP_MAX * (1 + 1e-9) and dscale.max() > 0.5 * R.SCALE_STEP_MAX
    assert np.median(err) < 0.01 and np.sum(err < 0.02) >= 9, err
    off = Env(with_overrides(make_config("aim-point"), base))
    _, s0, _ = rollout.start(off, *rollout.episode_keys(5, jnp.arange(2, dtype=jnp.int32))[:2])
    assert s0.nav is None


def test_the_spd_inverse_equals_numpys():
    """spd_inverse (plain-array Gauss-Jordan) against numpy.linalg.inv on SPD matrices whose
    diagonals span ten orders of magnitude, as the estimator's normal matrix does: 1e-9 relative."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        a = rng.normal(size=(11, 11))
        scale = 10.0 ** rng.uniform(-5, 5, 11)
        m = (a @ a.T + 11 * np.eye(11)) * scale[:, None] * scale[None, :]
        got = np.asarray(R.spd_inverse(jnp.asarray(m)))
        want = np.linalg.inv(m)
        np.testing.assert_allclose(
            got * scale[:, None] * scale[None, :], want * scale[:, None] * scale[None, :], rtol=1e-9, atol=1e-12
        )
