"""Auto-resetting episodes around the functional :class:`.env.Env` (Brax's ``AutoResetWrapper`` is the
model): the learner's rollouts and the vectorized Gymnasium face run episodes back to back, each new
episode with freshly drawn parameters.

The carried state is ``(EnvState, EpisodeParams)``. Where an episode ends, the same call starts the next
one and returns its first observation (Gymnasium's SAME_STEP autoreset semantics); ``info["final_obs"]``
is the last observation of the episode that ended. Three variants, with the same results episode for
episode where they draw the same keys:

* :meth:`AutoReset.step`: one episode (``vmap`` it for a batch); draws a new episode on every step.
* :meth:`AutoReset.step_batch`: a batch; draws new episodes only on steps where one ended.
* :meth:`AutoReset.step_pooled`: a batch; an ended episode takes the next entry of a pool drawn once
  per rollout (:meth:`AutoReset.draw_pool`), falling back to :meth:`step_batch`'s draw when the pool is
  used up.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp

from .env import Env

if TYPE_CHECKING:
    from .env import EnvState
    from .scenario import EpisodeParams


def pick_rows(mask: jax.Array, new, old):
    """Per batch row (leading axis), ``new`` where ``mask`` else ``old``, for every leaf."""

    def one(a, b):
        return jnp.where(mask.reshape(mask.shape + (1,) * (a.ndim - 1)), a, b)

    return jax.tree.map(one, new, old)


class AutoReset:
    """Auto-resetting face of an :class:`.env.Env` (see the module docstring)."""

    def __init__(self, env: Env):
        self.env = env

    def reset(self, key: jax.Array) -> tuple[tuple[EnvState, EpisodeParams], jax.Array]:
        """Sample parameters and reset one episode: ``((state, params), obs)``."""
        kp, kr = jax.random.split(key)
        params = self.env.sample_params(kp)
        state, obs = self.env.reset(kr, params)
        return (state, params), obs

    def step(
        self, key: jax.Array, carry: tuple[EnvState, EpisodeParams], action: jax.Array
    ) -> tuple[tuple[EnvState, EpisodeParams], jax.Array, jax.Array, jax.Array, jax.Array, dict]:
        """Step one episode; where it ended, draw the next one in the same call.
        Returns ``(carry, obs, reward, terminated, truncated, info)``."""
        state, params = carry
        k_step, k_reset = jax.random.split(key)
        state, obs, reward, term, trunc, info = self.env.step(k_step, state, action, params)
        (s_new, p_new), obs_new = self.reset(k_reset)
        done = term | trunc
        pick = lambda a, b: jax.tree.map(lambda u, v: jnp.where(done, u, v), a, b)  # noqa: E731
        carry = (pick(s_new, state), pick(p_new, params))
        info = dict(info, final_obs=obs)
        return carry, jnp.where(done, obs_new, obs), reward, term, trunc, info

    def step_batch(
        self, keys: jax.Array, carry: tuple[EnvState, EpisodeParams], action: jax.Array
    ) -> tuple[tuple[EnvState, EpisodeParams], jax.Array, jax.Array, jax.Array, jax.Array, dict]:
        """:meth:`step` for a batch (leading axis n; keys (n, 2)), with the same results, but the new
        episodes are drawn only on steps where at least one episode ended (a ``lax.cond`` over the
        batch), instead of for every episode at every step."""
        state, params = carry
        k_step, k_reset = jax.vmap(lambda k: tuple(jax.random.split(k)))(keys)
        state, obs, reward, term, trunc, info = jax.vmap(self.env.step)(k_step, state, action, params)
        done = term | trunc

        def fresh(args):
            state, params, obs = args
            (s_new, p_new), obs_new = jax.vmap(self.reset)(k_reset)
            return pick_rows(done, (s_new, p_new, obs_new), (state, params, obs))

        state2, params2, obs2 = jax.lax.cond(jnp.any(done), fresh, lambda a: a, (state, params, obs))
        info = dict(info, final_obs=obs)
        return (state2, params2), obs2, reward, term, trunc, info

    def draw_pool(
        self, key: jax.Array, size: int
    ) -> tuple[tuple[tuple[EnvState, EpisodeParams], jax.Array], jax.Array]:
        """``size`` fresh episodes for :meth:`step_pooled`: ``(((state, params), obs), taken = 0)``,
        entry j drawn as ``reset(split(key, size)[j])``."""
        return jax.vmap(self.reset)(jax.random.split(key, size)), jnp.zeros((), jnp.int32)

    def step_pooled(
        self,
        keys: jax.Array,
        carry: tuple[EnvState, EpisodeParams],
        action: jax.Array,
        pool: tuple[tuple[tuple[EnvState, EpisodeParams], jax.Array], jax.Array],
    ) -> tuple[
        tuple[EnvState, EpisodeParams],
        jax.Array,
        jax.Array,
        jax.Array,
        jax.Array,
        dict,
        tuple[tuple[tuple[EnvState, EpisodeParams], jax.Array], jax.Array],
    ]:
        """:meth:`step_batch`, but an episode that ends takes the next unused entry of a pool of
        pre-drawn episodes (:meth:`draw_pool`), in batch order: drawing a whole pool once per rollout
        is one vectorised call instead of a batch-wide draw on every step where any episode ended
        (early in training that is nearly every step, and a draw costs ~3 env steps). Once the pool
        is used up, further ends draw as :meth:`step_batch` does. The new episodes follow the same
        distribution either way. Returns ``(carry, obs, reward, terminated, truncated, info, pool)``."""
        (pool_carry, pool_obs), taken = pool
        state, params = carry
        k_step, k_reset = jax.vmap(lambda k: tuple(jax.random.split(k)))(keys)
        state, obs, reward, term, trunc, info = jax.vmap(self.env.step)(k_step, state, action, params)
        done = term | trunc
        size = pool_obs.shape[0]
        slot = taken + jnp.cumsum(done, dtype=jnp.int32) - 1  # pool entry of each ended episode
        from_pool = done & (slot < size)
        overflow = done & ~from_pool

        def take(args):
            ix = jnp.clip(slot, 0, size - 1)
            (s_new, p_new), o_new = jax.tree.map(lambda a: a[ix], (pool_carry, pool_obs))
            return pick_rows(from_pool, (s_new, p_new, o_new), args)

        def fresh(args):
            (s_new, p_new), obs_new = jax.vmap(self.reset)(k_reset)
            return pick_rows(overflow, (s_new, p_new, obs_new), args)

        args = jax.lax.cond(jnp.any(from_pool), take, lambda a: a, (state, params, obs))
        state2, params2, obs2 = jax.lax.cond(jnp.any(overflow), fresh, lambda a: a, args)
        info = dict(info, final_obs=obs)
        taken = jnp.minimum(taken + jnp.sum(done, dtype=jnp.int32), size).astype(jnp.int32)
        return (state2, params2), obs2, reward, term, trunc, info, ((pool_carry, pool_obs), taken)


def _as_float32(tree):
    """Every floating leaf of ``tree`` as float32 (integer and boolean leaves unchanged)."""
    return jax.tree.map(lambda a: a.astype(jnp.float32) if jnp.issubdtype(a.dtype, jnp.floating) else a, tree)


class Float32Face(AutoReset):
    """:class:`AutoReset` of a float64 environment feeding float32 rollout buffers: the simulation (and
    its carried state) stays in float64, the observations, rewards and ``info`` it hands out are float32
    and the actions it takes are cast to the environment's dtype. Used where the environment needs
    float64 inside (the on-board range-scale estimate's normal equations, ``range_scale.py``)."""

    def reset(self, key):
        carry, obs = super().reset(key)
        return carry, obs.astype(jnp.float32)

    def _act(self, action):
        return action.astype(self.env.dtype)

    def step(self, key, carry, action):
        carry, obs, reward, term, trunc, info = super().step(key, carry, self._act(action))
        return carry, obs.astype(jnp.float32), reward.astype(jnp.float32), term, trunc, _as_float32(info)

    def step_batch(self, keys, carry, action):
        carry, obs, reward, term, trunc, info = super().step_batch(keys, carry, self._act(action))
        return carry, obs.astype(jnp.float32), reward.astype(jnp.float32), term, trunc, _as_float32(info)

    def step_pooled(self, keys, carry, action, pool):
        (pool_carry, pool_obs), taken = pool
        pool64 = ((pool_carry, pool_obs.astype(self.env.dtype)), taken)
        carry, obs, reward, term, trunc, info, ((pc, po), tk) = super().step_pooled(
            keys, carry, self._act(action), pool64
        )
        return (
            carry, obs.astype(jnp.float32), reward.astype(jnp.float32), term, trunc, _as_float32(info),
            ((pc, po.astype(jnp.float32)), tk),
        )  # fmt: skip
