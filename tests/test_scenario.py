"""Scenario draws: every Table 4-5 parameter follows its configured distribution (Kolmogorov-Smirnov
against the uniform law, binomial and chi-square bounds), over 20,000 episodes of one seed."""

import jax
import numpy as np
import pytest
from scipy import stats

from asteroid_gnc.config import make_config
from asteroid_gnc.scenario import sample_params

N = 20_000
P_MIN = 1e-3  # a correct sampler fails one such check with probability 1e-3


@pytest.fixture(scope="module")
def draws():
    cfg = make_config("paper")
    keys = jax.random.split(jax.random.PRNGKey(2024), N)
    p = jax.jit(jax.vmap(lambda k: sample_params(k, cfg)))(keys)
    return cfg, jax.tree.map(np.asarray, p)


def _uniform(x, lo, hi):
    x = np.ravel(x)
    assert np.all(x >= lo) and np.all(x <= hi), (x.min(), x.max(), lo, hi)
    assert stats.kstest(x, stats.uniform(lo, hi - lo).cdf).pvalue > P_MIN


def test_asteroid_draws(draws):
    cfg, p = draws
    A = cfg.asteroid
    c = p.phys.axes_m[:, 2]
    _uniform(c, *A.c_range_m)
    _uniform(p.density, *A.density_range_kgm3)
    _uniform(p.phys.omega0, *A.spin_rate_range_rads)
    _uniform(np.rad2deg(p.phys.nutation), *A.nutation_range_deg)
    _uniform(p.phys.phase, -np.pi, np.pi)
    _uniform(p.phys.srp_N, -A.srp_max_ms2, A.srp_max_ms2)
    # b = c (axisymmetric, the paper's b == c) or b ~ U(c, b_max); a ~ U(b, a_max): conditionally uniform
    a, b = p.phys.axes_m[:, 0], p.phys.axes_m[:, 1]
    if A.b_equals_c:
        np.testing.assert_array_equal(b, c)
    _uniform((a - b) / (A.a_max_m - b), 0.0, 1.0)
    # GM = G rho (4/3) pi abc
    np.testing.assert_allclose(p.phys.mu, 6.674e-11 * p.density * 4 / 3 * np.pi * a * b * c, rtol=2e-3)


def test_spacecraft_and_failure_draws(draws):
    cfg, p = draws
    S = cfg.spacecraft
    _uniform(p.phys.m0, *S.mass_range_kg)
    _uniform(p.phys.com0_B, -S.com_offset_max_m, S.com_offset_max_m)
    failed = p.fail_index >= 0
    k = int(failed.sum())
    # the failure happens with probability p_fail: binomial two-sided test
    assert stats.binomtest(k, N, S.failure_probability).pvalue > P_MIN
    _uniform(p.fail_scale[failed], *S.failure_scale_range)
    assert np.all(p.fail_scale[~failed] == 1.0)
    counts = np.bincount(p.fail_index[failed], minlength=S.n_thrusters)
    assert len(counts) == S.n_thrusters and stats.chisquare(counts).pvalue > P_MIN
    # the degraded thruster's available thrust is scaled, the others are nominal
    rows = np.arange(N)[failed]
    np.testing.assert_allclose(p.phys.thrust_max_N[rows, p.fail_index[failed]], S.thrust_N * p.fail_scale[failed])
    mask = np.ones_like(p.phys.thrust_max_N, bool)
    mask[rows, p.fail_index[failed]] = False
    assert np.all(p.phys.thrust_max_N[mask] == S.thrust_N)


def test_sensor_bias_draws(draws):
    cfg, p = draws
    Z = cfg.sensors
    _uniform(p.r_bias, -Z.range_bias_max, Z.range_bias_max)
    _uniform(p.a_bias, -Z.angle_bias_max, Z.angle_bias_max)
    _uniform(p.q_bias, -Z.attitude_bias_max, Z.attitude_bias_max)
    _uniform(p.w_bias, -Z.rate_bias_max, Z.rate_bias_max)
    # independent draws: the biases are uncorrelated with each other (|r| < 4.5 sigma of 1/sqrt(N))
    cols = np.column_stack([p.r_bias, p.a_bias, p.q_bias, p.w_bias, p.phys.m0, p.density])
    r = np.corrcoef(cols, rowvar=False)
    assert np.max(np.abs(r - np.eye(len(r)))) < 4.5 / np.sqrt(N)


def test_increased_variation_widens_exactly_its_ranges():
    c = make_config("increased-variation")
    keys = jax.random.split(jax.random.PRNGKey(7), N)
    p = jax.tree.map(np.asarray, jax.jit(jax.vmap(lambda k: sample_params(k, c)))(keys))
    _uniform(p.phys.com0_B, -0.2, 0.2)
    _uniform(p.r_bias, -0.1, 0.1)
    _uniform(p.phys.omega0, *c.asteroid.spin_rate_range_rads)
    failed = p.fail_index >= 0
    _uniform(p.fail_scale[failed], 0.40, 1.0)
