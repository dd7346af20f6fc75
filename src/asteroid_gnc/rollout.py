"""The one episode runner: which random draws make episode i of a seed, and the batched guidance loop.

Every consumer runs these inside its own ``jit`` / ``pmap``: the Monte Carlo harness
(:func:`.evaluation.monte_carlo`, in chunks with an early exit), the recorder
(:func:`.evaluation.record_episodes`, with a per-step history) and the trainer's periodic greedy test
(:func:`.learning.ppo.greedy_test_fn`). Episode i of seed s draws from ``fold_in(PRNGKey(s), i)`` split
four ways: sampled parameters, reset noise, the policy's own randomness and the per-step sensor
noise (step t folds t into the last key). So an episode is the same episode whatever the batch, the
device count or the consumer flying it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp

from .env import Env, EnvState

if TYPE_CHECKING:
    from .scenario import EpisodeParams


def episode_keys(seed: int | jax.Array, index: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """(params, reset, policy, step) keys, each (n, 2), of the episodes ``index`` (n,) of ``seed``
    (a Python or traced integer)."""
    ep = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(seed), i))(jnp.asarray(index))
    return jax.vmap(lambda k: tuple(jax.random.split(k, 4)))(ep)


def start(env: Env, k_params: jax.Array, k_reset: jax.Array) -> tuple[EpisodeParams, EnvState, jax.Array]:
    """(params, state, obs) of a batch of episodes: parameters drawn from ``k_params``, reset with
    ``k_reset`` (both (n, 2))."""
    params = jax.vmap(env.sample_params)(k_params)
    state, obs = jax.vmap(env.reset)(k_reset, params)
    return params, state, obs


def run(
    env: Env,
    act: Callable,
    carry,
    state: EnvState,
    obs: jax.Array,
    params: EpisodeParams,
    k_step: jax.Array,
    t_start: int | jax.Array,
    length: int,
    ret: jax.Array | None = None,
    record: Callable | None = None,
) -> tuple:
    """Fly a batch for ``length`` guidance steps, from step index ``t_start`` (a Python or traced int).

    ``act(carry, obs, state) -> (carry, thrusters)`` is the batched policy. Step t of episode j draws
    its sensor noise from ``fold_in(k_step[j], t)``; a finished episode stays as it was
    (:meth:`Env.step`). ``ret`` (n,): returns accumulated so far (zeros if None).
    ``record(state_before, state_after, obs, thrusters, reward, next_obs, info) -> pytree``, if given,
    is stacked over the steps (``obs``: the policy's input; ``next_obs``: what the step handed out). Returns ``(state, obs, carry, ret), history`` (history None without
    ``record``).
    """
    if ret is None:
        ret = jnp.zeros(obs.shape[0], env.dtype)

    def body(c, i):
        state, obs, carry, ret = c
        carry, a = act(carry, obs, state)
        keys = jax.vmap(lambda k: jax.random.fold_in(k, t_start + i))(k_step)
        new, obs2, r, _, _, info = jax.vmap(env.step)(keys, state, a, params)
        out = None if record is None else record(state, new, obs, a, r, obs2, info)
        return (new, obs2, carry, ret + r), out

    return jax.lax.scan(body, (state, obs, carry, ret), jnp.arange(length))
