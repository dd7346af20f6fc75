"""Classical DR/DV guidance with ideal navigation, flown through the on/off thrusters."""

import jax.numpy as jnp
import numpy as np

from asteroid_gnc.env import Env
from asteroid_gnc.evaluation import monte_carlo, summarize
from asteroid_gnc.policies import make_policy
from asteroid_gnc.policies.classical import _tgo_quartic

SIMPLE = dict(
    failure_probability=0.0,
    range_bias_max=0.0,
    angle_bias_max=0.0,
    attitude_bias_max=0.0,
    rate_bias_max=0.0,
    srp_max_ms2=0.0,
    gravity_model="point_mass",
)


def test_tgo_is_the_positive_root_of_the_quartic():
    rng = np.random.default_rng(0)
    r = jnp.asarray(rng.normal(size=(50, 3)) * 500)
    v = jnp.asarray(rng.normal(size=(50, 3)) * 0.1)
    g = jnp.asarray(rng.normal(size=(50, 3)) * 1e-4)
    t = np.asarray(_tgo_quartic(r, v, g, 2e-6))
    for i in range(50):
        A = 2e-6 + 0.5 * float(g[i] @ g[i])
        coeffs = [A, 0.0, -2 * float(v[i] @ v[i]), -12 * float(v[i] @ r[i]), -18 * float(r[i] @ r[i])]
        roots = np.roots(coeffs)
        pos = roots[(np.abs(roots.imag) < 1e-9) & (roots.real > 0)].real
        assert len(pos) == 1 and abs(t[i] - pos[0]) < 1e-9 * pos[0]


def test_drdv_ideal_lands_on_a_simplified_preset():
    """No failure, no bias, no SRP, point-mass gravity: DR/DV with ideal navigation makes a good
    landing in >= 95 % of 200 episodes (measured: 95.0 %, the rest lose the target from the
    seeker's field of regard on the final turn to the local vertical)."""
    env = Env("paper", **SIMPLE)
    res = monte_carlo(env, make_policy("drdv", env), 200, seed=0, progress=False)
    s = summarize(res)
    assert s["good_landing_pct"] >= 95.0, s
    assert s["arrival_angle_deg"]["mean"] < 5.0  # it arrives along the local vertical


def test_drdv_mean_thrust_tracks_the_command():
    """Sigma-delta mapping: over many periods the delivered impulse follows the commanded force
    (body frame), within one pair impulse per axis."""
    env = Env("paper", **SIMPLE)
    pol = make_policy("drdv", env)
    carry = pol.init(None, 1)["residual"]
    F_cmd = jnp.asarray([[0.7, -0.3, 1.2]], jnp.float64)  # [N]
    thrust = jnp.ones((1, 12))
    dirs = jnp.asarray(env.model.directions)
    total = jnp.zeros(3)
    n = 200
    for _ in range(n):
        carry, fire = pol.modulate(carry, F_cmd, thrust, jnp.zeros((1, 3)))
        total = total + (fire[0] @ dirs) * pol.period
    mean_F = np.asarray(total) / (n * pol.period)
    # the residual is bounded by one pair impulse, so the mean error is <= 2 N / n per axis
    np.testing.assert_allclose(mean_F, np.asarray(F_cmd[0]), atol=2.0 / n + 1e-9)
    assert np.all(np.abs(np.asarray(carry)) <= 2.0 * pol.period + 1e-9)


def test_seeker_navigation_reconstructs_the_relative_position():
    """Seeker mode, first step: the filter starts at p_S = -range * LOS, which (without bias and
    noise) is the true spacecraft position relative to the target in the seeker frame."""
    import jax

    from asteroid_gnc.physics import quaternion as quat

    env = Env("paper", **SIMPLE, angle_noise_rad=0.0)
    pol = make_policy("drdv-seeker", env)
    keys = jax.random.split(jax.random.PRNGKey(4), 3)
    params = jax.vmap(env.sample_params)(keys)
    state, obs = jax.vmap(env.reset)(keys, params)
    sensed = jax.vmap(env.sensed)(state, params)
    carry, fire = pol.act(pol.init(None, 3), obs, sensed)
    x = state.phys
    r_TM_N = jnp.einsum("nij,nj->ni", jax.vmap(quat.to_dcm)(x.q_AN), params.site_A - x.r_A)
    p_true_S = -jnp.einsum("nji,nj->ni", jax.vmap(quat.to_dcm)(state.q_BN0), r_TM_N)
    np.testing.assert_allclose(np.asarray(carry["p"]), np.asarray(p_true_S), rtol=1e-9, atol=1e-6)
    assert fire.shape == (3, 12)
