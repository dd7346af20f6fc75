"""Per-mode measurement: the policy's seeker in each task mode, t_go and v_ref, the platform re-alignment."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from asteroid_gnc import measurement, navigation, sensors
from asteroid_gnc.config import make_config
from asteroid_gnc.env import Env
from asteroid_gnc.physics import quaternion as quat


def _start(env, seed):
    p = jax.jit(env.sample_params)(jax.random.PRNGKey(seed))
    s, _ = jax.jit(env.reset)(jax.random.PRNGKey(seed + 1), p)
    return p, s


def test_modes_virtual_and_range_offset():
    for preset, virtual, offset in (("paper", False, 10.0), ("aim-point", True, 0.0), ("hover", True, 0.0)):
        task = make_config(preset).task
        assert measurement.is_virtual(task) is virtual and measurement.range_offset_m(task) == offset


def test_t_go_and_v_ref_closed_form():
    """t_go = r / v_c, v_ref = v0 (1 - exp(-t_go / tau)); t_go capped at the time limit, set to it for
    v_c <= 1 mm/s, r clipped at 0."""
    cfg = make_config("paper")
    R, cap = cfg.reward, cfg.task.time_limit_s
    t_go, v_ref = measurement.t_go_v_ref(cfg, jnp.asarray(300.0), jnp.asarray(0.5))
    assert float(t_go) == 600.0 and float(v_ref) == pytest.approx(R.v0_ms * (1 - math.exp(-600.0 / R.tau_s)), rel=1e-15)
    assert float(measurement.t_go_v_ref(cfg, jnp.asarray(300.0), jnp.asarray(5e-4))[0]) == cap
    assert float(measurement.t_go_v_ref(cfg, jnp.asarray(300.0), jnp.asarray(-1.0))[0]) == cap
    assert float(measurement.t_go_v_ref(cfg, jnp.asarray(1e6), jnp.asarray(1.0))[0]) == cap
    t0, v0 = measurement.t_go_v_ref(cfg, jnp.asarray(-5.0), jnp.asarray(1.0))
    assert float(t0) == 0.0 and float(v0) == 0.0


def test_site_mode_reads_the_real_seeker_less_d():
    """Mode site: the policy's seeker is the real one, r = range (1 + r_bias) - d; with the noise pair
    given, the angles are theta (1 + a_bias) + sigma n."""
    env = Env("paper")
    p, s = _start(env, 5)
    noise = (jnp.asarray(0.5), jnp.asarray(-2.0))
    got = measurement.measure(env.config, None, s.phys, s.q_BN0, s.q_PN, p, s.t, noise)
    truth = sensors.seeker_truth(s.phys.r_A, s.phys.q_AN, p.site_A, quat.to_dcm(s.q_PN).T)
    sig = env.config.sensors.angle_noise_rad
    want = [
        float(truth.theta_u) * (1 + float(p.a_bias)) + 0.5 * sig,
        float(truth.theta_v) * (1 + float(p.a_bias)) - 2.0 * sig,
        float(truth.range_m) * (1 + float(p.r_bias)) - 10.0,
    ]
    np.testing.assert_allclose(np.asarray(got.meas), want, rtol=1e-13, atol=1e-15)
    assert got.height is None and got.seen is got.truth


def test_realignment_puts_the_boresight_on_the_measured_line_of_sight():
    cfg = make_config("aim-point")  # re-aligns at 30 deg
    q = quat.from_dcm(jnp.eye(3))
    same = measurement.realign_platform(cfg, q, jnp.asarray([0.2, 0.1]))  # 12.8 deg off: kept
    np.testing.assert_array_equal(np.asarray(same), np.asarray(q))
    angles = jnp.asarray([0.5, 0.3])  # 35.5 deg off boresight
    new = measurement.realign_platform(cfg, q, angles)
    los_N = np.asarray(navigation.los_from_angles(angles[0], angles[1]))
    np.testing.assert_allclose(-np.asarray(quat.to_dcm(new))[:, 2], los_N, atol=1e-14)
    paper = make_config("paper")  # realign_deg = 0: never
    assert measurement.realign_platform(paper, q, angles) is q


def test_hover_platform_starts_on_the_beacon():
    env = Env("hover")
    p, s = _start(env, 6)
    truth = sensors.seeker_truth(s.phys.r_A, s.phys.q_AN, p.site_A, quat.to_dcm(s.q_PN).T)
    assert bool(truth.in_front) and max(abs(float(truth.theta_u)), abs(float(truth.theta_v))) < 0.2
    assert measurement.initial_platform(make_config("paper"), s.q_BN0, s.phys, p) is s.q_BN0


def test_believed_attitude_is_the_true_one_without_bias_and_off_by_the_bias_with_it():
    """believed_attitude_BN = q_S (x) dq_meas / |dq_meas|: without attitude bias the true q_BN (one
    attitude up to sign, to 1e-12), and it reproduces the policy's measured dq; with the paper's bias
    it is off by a small, non-zero angle, bounded by the bias through |dq (1 + b) - dq| <= max|b|."""
    env = Env("aim-point", **{"task.seeker_frame": "asteroid"})
    cfg = env.config
    p, s = _start(env, 7)
    x = s.phys._replace(q_BN=quat.normalize(s.phys.q_BN + jnp.asarray([0.0, 0.05, -0.03, 0.02])))
    t = s.t + 120.0
    unbiased = p._replace(q_bias=jnp.zeros(4))
    q0 = measurement.believed_attitude_BN(cfg, x, s.q_BN0, unbiased, t)
    assert abs(abs(float(jnp.dot(q0, x.q_BN))) - 1.0) < 1e-12
    qb = measurement.believed_attitude_BN(cfg, x, s.q_BN0, p, t)
    dq_meas, _ = measurement.measure_attitude(cfg, x, s.q_BN0, p, t)
    q_S = quat.from_dcm(measurement.frame_SN(cfg, s.q_BN0, x, p, t).T)
    back = quat.multiply(quat.conjugate(q_S), qb)
    np.testing.assert_allclose(np.abs(np.asarray(back)), np.abs(np.asarray(quat.normalize(dq_meas))), atol=1e-12)
    angle = 2.0 * math.acos(min(1.0, abs(float(jnp.dot(qb, x.q_BN)))))
    bound = 4.0 * float(jnp.max(jnp.abs(p.q_bias)))  # 2 asin(|dq b| / |dq|) <= 2 * 2 max|b|, for small b
    assert float(jnp.max(jnp.abs(p.q_bias))) > 0 and 0.0 < angle <= bound, (angle, bound)
