"""Advantage/return computation against a hand-worked example; running statistics vs NumPy."""

import jax.numpy as jnp
import numpy as np

from asteroid_gnc.learning import normalizer
from asteroid_gnc.learning.returns import discounted_returns, gae


def test_discounted_returns_hand_worked():
    # one column, gamma = 0.5: episode A = steps 0-1 (ends at 1), episode B = steps 2-3 (cut by the
    # rollout end, bootstrapped from last_value = 8)
    r = jnp.asarray([[1.0], [2.0], [3.0], [4.0]])
    d = jnp.asarray([[False], [True], [False], [False]])
    g = discounted_returns(r, d, jnp.asarray([8.0]), 0.5)
    # G3 = 4 + 0.5*8 = 8; G2 = 3 + 0.5*8 = 7; G1 = 2; G0 = 1 + 0.5*2 = 2
    np.testing.assert_allclose(np.asarray(g)[:, 0], [2.0, 2.0, 7.0, 8.0])
    # time-limit end at step 1 bootstraps from the final observation's value (6)
    g = discounted_returns(r, d, jnp.asarray([8.0]), 0.5, truncated=d, final_value=jnp.full((4, 1), 6.0))
    np.testing.assert_allclose(np.asarray(g)[:, 0], [1 + 0.5 * 5.0, 2 + 0.5 * 6.0, 7.0, 8.0])


def test_gae_hand_worked_and_limits():
    r = jnp.asarray([[1.0], [2.0], [3.0]])
    v = jnp.asarray([[0.5], [1.0], [2.0]])
    d = jnp.asarray([[False], [True], [False]])
    last = jnp.asarray([4.0])
    adv, ret = gae(r, v, d, last, gamma=0.9, lam=0.8)
    # deltas: d0 = 1 + 0.9*1 - 0.5 = 1.4; d1 = 2 - 1 = 1 (episode end); d2 = 3 + 0.9*4 - 2 = 4.6
    # A2 = 4.6; A1 = 1; A0 = 1.4 + 0.72*1 = 2.12
    np.testing.assert_allclose(np.asarray(adv)[:, 0], [2.12, 1.0, 4.6], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(ret), np.asarray(adv + v))
    # lambda = 1: GAE returns are the discounted Monte Carlo returns
    _, ret1 = gae(r, v, d, last, gamma=0.9, lam=1.0)
    np.testing.assert_allclose(np.asarray(ret1), np.asarray(discounted_returns(r, d, last, 0.9)), rtol=1e-6)


def test_running_stats_match_numpy():
    rng = np.random.default_rng(0)
    data = rng.normal(3.0, [1.0, 5.0, 0.1], size=(10, 64, 3))
    s = normalizer.init(3, jnp.float64)
    for chunk in data:
        s = normalizer.update(s, jnp.asarray(chunk))
    flat = data.reshape(-1, 3)
    np.testing.assert_allclose(np.asarray(s.mean), flat.mean(0), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(normalizer.variance(s)), flat.var(0), rtol=1e-10)
    z = np.asarray(normalizer.normalize(s, jnp.asarray(flat)))
    np.testing.assert_allclose(z.mean(0), 0.0, atol=1e-9)
    np.testing.assert_allclose(z.std(0), 1.0, rtol=1e-6)
    fresh = normalizer.init(3)
    np.testing.assert_allclose(np.asarray(normalizer.normalize(fresh, jnp.ones(3))), 1.0, rtol=1e-6)
