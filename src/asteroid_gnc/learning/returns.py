"""Returns and advantages over rollouts stored time-major: arrays of shape (T, N).

``done[t]`` marks that the episode ended at step t (its reward ``reward[t]`` is the last of the
episode); ``value[t]`` is V(o_t) and ``last_value`` V(o_T) for bootstrapping episodes cut by the
rollout end. ``truncated[t]`` (optional) marks a time-limit end, where the return bootstraps from
``final_value[t]`` = V(final observation) instead of stopping.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def discounted_returns(
    reward: jax.Array,
    done: jax.Array,
    last_value: jax.Array,
    gamma: float,
    truncated: jax.Array | None = None,
    final_value: jax.Array | None = None,
) -> jax.Array:
    """G_t = r_t + gamma (1 - done_t) G_{t+1}, with G_T = last_value (the paper's Monte Carlo return,
    bootstrapped only where the rollout cuts an episode); time-limit ends bootstrap from final_value."""
    trunc = jnp.zeros_like(done) if truncated is None else truncated
    fv = jnp.zeros_like(reward) if final_value is None else final_value

    def step(g_next, x):
        r, d, tr, v_f = x
        g = r + gamma * jnp.where(d, jnp.where(tr, v_f, 0.0), g_next)
        return g, g

    _, g = jax.lax.scan(step, last_value, (reward, done, trunc, fv), reverse=True)
    return g


def gae(
    reward: jax.Array,
    value: jax.Array,
    done: jax.Array,
    last_value: jax.Array,
    gamma: float,
    lam: float,
    truncated: jax.Array | None = None,
    final_value: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array]:
    """Generalized advantage estimation: (advantages, returns = advantages + value).

    delta_t = r_t + gamma V_{t+1} (1 - done_t) - V_t (V_{t+1} = final_value_t at a time-limit end),
    A_t = delta_t + gamma lam (1 - done_t) A_{t+1}.
    """
    trunc = jnp.zeros_like(done) if truncated is None else truncated
    fv = jnp.zeros_like(reward) if final_value is None else final_value
    next_value = jnp.concatenate([value[1:], last_value[None]], axis=0)
    boot = jnp.where(done, jnp.where(trunc, fv, 0.0), next_value)
    delta = reward + gamma * boot - value

    def step(a_next, x):
        dl, d = x
        a = dl + gamma * lam * jnp.where(d, 0.0, a_next)
        return a, a

    _, adv = jax.lax.scan(step, jnp.zeros_like(last_value), (delta, done), reverse=True)
    return adv, adv + value
