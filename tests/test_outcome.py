"""Outcome: terminal metrics against the geometry, the landing criteria, the landing reward, the shaping."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from asteroid_gnc import env as E
from asteroid_gnc import outcome, sensors
from asteroid_gnc.config import TARGETS, make_config
from asteroid_gnc.env import Env
from tests.test_env import _batch, _near_landing_state, jit_step


@pytest.fixture(scope="module")
def env64():
    return Env("paper")


def _one(env, seed):
    keys, params, state, _ = _batch(env, 1, seed)
    return keys[0], jax.tree.map(lambda a: a[0], params), jax.tree.map(lambda a: a[0], state)


def test_every_task_mode_has_one_criterion():
    assert {t: outcome.criterion_of(t) for t in TARGETS} == {"site": "paper", "aim_point": "aim", "hover": "aim"}
    for t in TARGETS:
        assert Env(make_config("paper", **{"task.target": t})).criterion == outcome.criterion_of(t)
    assert set(outcome.POSITION_METRIC) == set(outcome.GOOD_LANDING_KEY) == set(outcome.CRITERIA)
    assert outcome.check_criterion("aim") == "aim"
    with pytest.raises(ValueError, match="criterion"):
        outcome.check_criterion("nearby")


def test_terminal_metrics_against_the_geometry(env64):
    """At r = r_site + 12 n + 3 t (t a unit tangent), v = (0.03, 0, -0.04) m/s, w_B = (0.01, -0.02, 0):
    position error | |r - r_site| - d | = sqrt(153) - 10, miss |(2 n + 3 t)| = sqrt(13), arrival angle
    atan2(3, 12), speed 0.05 m/s, max rate 0.02, worst rate -0.02, range sqrt(153); exact to 1e-12."""
    _, p, s = _one(env64, 3)
    n = np.asarray(p.normal_A)
    t = np.cross(n, [1.0, 0.0, 0.0])
    t /= np.linalg.norm(t)
    x = s.phys._replace(
        r_A=p.site_A + 12.0 * n + 3.0 * t, v_A=jnp.asarray([0.03, 0.0, -0.04]), w_B=jnp.asarray([0.01, -0.02, 0.0])
    )
    m = {k: float(v) for k, v in outcome.terminal_metrics(env64.config, x, p).items()}
    assert list(m) == list(outcome.METRICS)
    want = {
        "position_error_m": math.sqrt(153.0) - 10.0,
        "miss_aim_point_m": math.sqrt(13.0),
        "arrival_angle_rad": math.atan2(3.0, 12.0),
        "speed_ms": 0.05,
        "max_rate_rads": 0.02,
        "worst_rate_rads": -0.02,
        "fuel_kg": float(p.phys.m0 - x.m),
        "range_m": math.sqrt(153.0),
    }
    for k, v in want.items():
        assert m[k] == pytest.approx(v, abs=1e-12), k
    # mode hover: both position metrics are the miss from the target hovering point
    hover = make_config("hover")
    aim = np.asarray(p.site_A + p.target_rel_A)
    mh = outcome.terminal_metrics(hover, x, p)
    miss = np.linalg.norm(np.asarray(x.r_A) - aim)
    assert float(mh["position_error_m"]) == pytest.approx(miss, abs=1e-12)
    assert float(mh["miss_aim_point_m"]) == pytest.approx(miss, abs=1e-12)


def test_good_landing_limits_and_margin():
    """Each limit is strict and scaled by the margin; not landed is never good."""
    cfg = make_config("paper")
    T = cfg.task
    ok = {"position_error_m": 0.99, "miss_aim_point_m": 1.5, "speed_ms": 0.09, "max_rate_rads": 0.02}
    good = lambda m, **kw: bool(outcome.good_landing(cfg, jnp.asarray(True), m, **kw))  # noqa: E731
    assert good(ok) and not good(ok, criterion="aim")
    assert not bool(outcome.good_landing(cfg, jnp.asarray(False), ok))
    for k, limit in (
        ("position_error_m", T.good_position_m),
        ("speed_ms", T.good_speed_ms),
        ("max_rate_rads", T.good_rate_rads),
    ):
        assert not good({**ok, k: limit})  # strict
        assert good({**ok, k: 0.999 * limit})
    assert not good(ok, margin=0.8)  # 0.09 m/s > 0.08 m/s
    assert good({**ok, "position_error_m": 0.79, "speed_ms": 0.079, "max_rate_rads": 0.019}, margin=0.8)


def test_landing_term_grades_by_the_criterion_position_error():
    """zeta on the bonus, plus b max(0, 1 - e / 1 m) on any landing with reward.precision_bonus = b."""
    cfg = make_config("paper", **{"reward.precision_bonus": 20.0})
    m = {"position_error_m": 0.25, "miss_aim_point_m": 1.5}
    term = lambda bonus, landed, crit: float(  # noqa: E731
        outcome.landing_term(cfg, jnp.asarray(bonus), jnp.asarray(landed), m, crit, jnp.float64)
    )
    assert term(True, True, "paper") == cfg.reward.zeta + 20.0 * 0.75
    assert term(False, True, "paper") == 20.0 * 0.75
    assert term(False, True, "aim") == 0.0  # 1.5 m off: no grade
    assert term(False, False, "paper") == 0.0
    assert (
        float(
            outcome.landing_term(make_config("paper"), jnp.asarray(False), jnp.asarray(True), m, "paper", jnp.float64)
        )
        == 0.0
    )


def test_truth_shaping_at_rest_and_closing(env64):
    """At rest the closing speed is 0, t_go is capped at the time limit and v_error = v_ref(cap);
    closing at 1 m/s from range rho, v_error = v0 (1 - exp(-(rho - d)/tau)) - 1."""
    _, p, s = _one(env64, 4)
    R, T = env64.config.reward, env64.config.task
    n = p.normal_A
    seen = sensors.seeker_truth(s.phys.r_A, s.phys.q_AN, p.site_A, jnp.eye(3))
    x = s.phys._replace(r_A=p.site_A + 200.0 * n, v_A=jnp.zeros(3))
    v_err, s_err = outcome.truth_shaping(env64.config, x, seen, p)
    assert float(v_err) == pytest.approx(R.v0_ms * (1 - math.exp(-T.time_limit_s / R.tau_s)), rel=1e-12)
    assert float(s_err) == pytest.approx(math.hypot(float(seen.theta_u), float(seen.theta_v)), rel=1e-12)
    x = x._replace(v_A=-1.0 * n)
    v_err, _ = outcome.truth_shaping(env64.config, x, seen, p)
    assert float(v_err) == pytest.approx(
        R.v0_ms * (1 - math.exp(-(200.0 - T.target_offset_m) / R.tau_s)) - 1.0, rel=1e-12
    )


def test_landing_bonus_margin_pays_only_inside_the_tighter_limits():
    """reward.bonus_margin = 0.8: a 9 cm/s landing is a good landing (limit 10 cm/s) but earns no bonus
    (8 cm/s asked); a 4 cm/s one earns it. The margin never changes what counts as a good landing."""
    env = Env("paper", dtype="float64", reward__bonus_margin=0.8)
    keys, params, state, _ = _batch(env, 1, 7)
    p = jax.tree.map(lambda a: a[0], params)
    s = jax.tree.map(lambda a: a[0], state)
    for speed, bonus in ((0.09, False), (0.04, True)):
        sl = _near_landing_state(env, p, s, 10.0 + 0.5 * speed, speed)
        _, _, _, term, _, info = jit_step(env)(keys[0], sl, jnp.zeros(12), p)
        assert bool(term) and int(info["cause"]) == E.LANDED and bool(info["good_landing"])
        assert float(info["speed_ms"]) < 0.1
        assert float(info["reward_terms"]["landing"]) == (env.config.reward.zeta if bonus else 0.0)
    with pytest.raises(ValueError, match="bonus_margin"):
        Env("paper", reward__bonus_margin=1.5)


def test_precision_bonus_grades_the_landing_by_its_position_error(env64):
    """reward.precision_bonus adds bonus x max(0, 1 - error / limit) to the landing term on any
    landing: a landing at 10.05 m from the site (error ~0.0 m after the 2 s step) earns nearly all of
    it, and 0 by default (the paper's reward)."""
    keys, params, state, obs = _batch(env64, 1, 7)
    p = jax.tree.map(lambda a: a[0], params)
    s = _near_landing_state(env64, p, jax.tree.map(lambda a: a[0], state), 10.05, 0.04)
    graded = Env("paper", **{"reward.precision_bonus": 20.0})
    *_, info0 = jit_step(env64)(keys[0], s, jnp.zeros(12), p)
    *_, info1 = jit_step(graded)(keys[0], s, jnp.zeros(12), p)
    assert int(info1["cause"]) == E.LANDED
    err = float(info1["position_error_m"])
    extra = float(info1["reward_terms"]["landing"]) - float(info0["reward_terms"]["landing"])
    assert abs(extra - 20.0 * max(0.0, 1.0 - err / graded.config.task.good_position_m)) < 1e-9
    assert extra > 19.0
