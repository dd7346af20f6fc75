"""Table 6 networks: sizes, hidden-state reset on the right step, Gaussian and Bernoulli log-prob and entropy."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from asteroid_gnc.learning.networks import (
    ActorCritic,
    action_entropy,
    action_log_prob,
    bernoulli_entropy,
    bernoulli_log_prob,
    count_params,
    gaussian_entropy,
    gaussian_log_prob,
    sample_action,
    sizes,
)


def test_table6_sizes_and_parameter_count():
    assert sizes(13, 12) == (130, 125, 120)
    assert sizes(13, 12, value=True) == (130, 25, 5)
    ac = ActorCritic(jax.random.PRNGKey(0))
    # policy: Linear 13->130, GRU 130->125 (W_ih 3h x in, W_hh 3h x h, bias 3h, bias_n h), 125->120, 120->12
    gru_p = 3 * 125 * 130 + 3 * 125 * 125 + 3 * 125 + 125
    assert count_params(ac.policy) == (13 * 130 + 130) + gru_p + (125 * 120 + 120) + (120 * 12 + 12) == 114517
    gru_v = 3 * 25 * 130 + 3 * 25 * 25 + 3 * 25 + 25
    assert count_params(ac.value) == (13 * 130 + 130) + gru_v + (25 * 5 + 5) + (5 * 1 + 1) == 13681
    assert count_params(ac) == 114517 + 13681 + 12


def test_hidden_state_resets_on_the_first_step_of_an_episode():
    ac = ActorCritic(jax.random.PRNGKey(1))
    obs = jax.random.normal(jax.random.PRNGKey(2), (6, 13))
    reset = jnp.asarray([True, False, False, True, False, False])  # two episodes of 3 steps

    def run(h0):
        h, outs = h0, []
        for t in range(6):
            h, y = ac.policy.step(h, obs[t], reset[t])
            outs.append(y)
        return jnp.stack(outs)

    h_junk = jnp.ones(ac.policy.hidden_size) * 0.7
    a = run(jnp.zeros(ac.policy.hidden_size))
    b = run(h_junk)  # whatever came before, step 0 resets it
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=0)
    # the second episode's outputs equal a fresh episode on its observations
    h, fresh = jnp.ones(ac.policy.hidden_size), []
    for t in range(3, 6):
        h, y = ac.policy.step(h, obs[t], t == 3)
        fresh.append(y)
    np.testing.assert_allclose(np.asarray(a[3:]), np.asarray(jnp.stack(fresh)), atol=0)
    # and without the reset at step 3 they would differ (the state carries information)
    h, carried = jnp.zeros(ac.policy.hidden_size), []
    for t in range(6):
        h, y = ac.policy.step(h, obs[t], t == 0)
        carried.append(y)
    assert not np.allclose(np.asarray(a[3:]), np.asarray(jnp.stack(carried)[3:]))


def test_gaussian_log_prob_and_entropy_match_scipy():
    rng = np.random.default_rng(0)
    mean = rng.normal(size=(5, 12))
    log_std = rng.normal(scale=0.3, size=12)
    x = rng.normal(size=(5, 12))
    lp = np.asarray(gaussian_log_prob(jnp.asarray(x), jnp.asarray(mean), jnp.asarray(log_std)))
    ref = stats.norm.logpdf(x, mean, np.exp(log_std)).sum(-1)
    np.testing.assert_allclose(lp, ref, rtol=1e-10)
    ent = float(gaussian_entropy(jnp.asarray(log_std)))
    np.testing.assert_allclose(ent, stats.norm.entropy(0, np.exp(log_std)).sum(), rtol=1e-12)


def test_bernoulli_log_prob_entropy_and_sampling_match_scipy():
    rng = np.random.default_rng(1)
    logits = rng.normal(scale=3.0, size=(5, 12))
    logits[0, 0], logits[0, 1] = 40.0, -40.0  # saturated: log-probs stay finite
    fire = (rng.random((5, 12)) < 0.5).astype(np.float64)
    p = 1.0 / (1.0 + np.exp(-logits))
    lp = np.asarray(bernoulli_log_prob(jnp.asarray(fire), jnp.asarray(logits)))
    ref = stats.bernoulli.logpmf(fire, p).sum(-1)
    np.testing.assert_allclose(lp[1:], ref[1:], rtol=1e-10)
    assert np.all(np.isfinite(lp))
    ent = np.asarray(bernoulli_entropy(jnp.asarray(logits)))
    np.testing.assert_allclose(ent[1:], stats.bernoulli.entropy(p[1:]).sum(-1), rtol=1e-10)
    assert float(bernoulli_entropy(jnp.zeros(12))) == pytest.approx(12 * np.log(2), rel=1e-12)
    # the dispatchers pick the right family
    np.testing.assert_array_equal(np.asarray(action_log_prob("bernoulli", fire, logits, None)), lp)
    np.testing.assert_array_equal(np.asarray(action_entropy("bernoulli", logits, None)), ent)
    # samples are 0/1 and fire at rate sigmoid(l): 20,000 draws of l = 0.8 (p = 0.690), 5 sigma bound
    l = jnp.full((20000, 1), 0.8)
    u = np.asarray(sample_action("bernoulli", jax.random.PRNGKey(0), l, None))
    assert set(np.unique(u)) <= {0.0, 1.0}
    p8 = 1 / (1 + np.exp(-0.8))
    assert abs(u.mean() - p8) < 5 * np.sqrt(p8 * (1 - p8) / 20000)


@pytest.mark.parametrize("arch", ["compact", "mlp"])
def test_sequence_and_its_hand_written_gradient_equal_stepping_the_cell(arch):
    """RecurrentMLP.sequence (time-major GRU scan with a hand-written backward pass) against
    Equinox's GRUCell stepped in a Python loop and differentiated by autodiff, float64, on a batch
    of chunks with resets inside them (and one at the first step): outputs and every parameter
    gradient and the start-state gradient agree to 1e-10 relative."""
    B, C = 3, 9
    ac = ActorCritic(jax.random.PRNGKey(4), dtype=jnp.float64, arch=arch, value_outputs=2)
    k = jax.random.split(jax.random.PRNGKey(5), 4)
    obs = jax.random.normal(k[0], (B, C, 13), jnp.float64)
    reset = jnp.zeros((B, C), bool).at[0, 4].set(True).at[1, 0].set(True).at[2, 2].set(True).at[2, 7].set(True)
    for net in (ac.policy, ac.value):
        h0 = 0.5 * jax.random.normal(k[1], (B, net.hidden_size), jnp.float64)
        w = jax.random.normal(k[2], (B, C, net.out.weight.shape[0]), jnp.float64)

        def loss_seq(net, h0):
            return jnp.sum(w * net.sequence(h0, obs, reset))

        def loss_step(net, h0):
            h, outs = h0, []
            for t in range(C):
                h, y = jax.vmap(net.step)(h, obs[:, t], reset[:, t])
                outs.append(y)
            return jnp.sum(w * jnp.stack(outs, 1))

        assert float(loss_seq(net, h0)) == pytest.approx(float(loss_step(net, h0)), rel=1e-12)
        g_seq = jax.grad(loss_seq, argnums=(0, 1))(net, h0)
        g_step = jax.grad(loss_step, argnums=(0, 1))(net, h0)
        leaves_a, leaves_b = jax.tree.leaves(g_seq), jax.tree.leaves(g_step)
        assert len(leaves_a) == len(leaves_b) >= 5
        assert all(np.max(np.abs(np.asarray(b))) > 0 for b in jax.tree.leaves(g_step[0]))
        for a, b in zip(leaves_a, leaves_b):
            a, b = np.asarray(a), np.asarray(b)  # (the MLP's dummy start state has zero gradient in both)
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-10 * np.max(np.abs(b)))
        if net.recurrent:  # the start state matters only until the first reset: rows 1 (reset at 0) get none
            assert np.max(np.abs(np.asarray(g_seq[1][1]))) == 0.0 and np.max(np.abs(np.asarray(g_seq[1][0]))) > 0
