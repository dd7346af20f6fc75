"""Auto-resetting episodes (asteroid_gnc.wrappers): a new episode where one ends, in the same call; the
batched and pooled variants give the per-episode results exactly."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from asteroid_gnc import env as E
from asteroid_gnc.env import Env
from asteroid_gnc.wrappers import AutoReset
from tests.test_env import _near_landing_state


@pytest.fixture(scope="module")
def env64():
    return Env("paper")


class _Jitted:
    """The wrapper's functions, each compiled once for the module (the tests share the programs)."""

    def __init__(self, env):
        self.auto = auto = AutoReset(env)
        self.reset = jax.jit(auto.reset)
        self.reset_batch = jax.jit(jax.vmap(auto.reset))
        self.step = jax.jit(auto.step)
        self.step_vmap = jax.jit(jax.vmap(auto.step))
        self.step_batch = jax.jit(auto.step_batch)
        self.step_pooled = jax.jit(auto.step_pooled)
        self.draw_pool = jax.jit(auto.draw_pool, static_argnums=1)


@pytest.fixture(scope="module")
def jitted(env64):
    return _Jitted(env64)


def test_autoreset_draws_a_new_episode(env64, jitted):
    carry, obs = jitted.reset(jax.random.PRNGKey(11))
    state, params = carry
    spin = _near_landing_state(env64, params, state, 300.0, 0.05, w=(0.2, 0.0, 0.0))
    carry2, obs2, r, term, trunc, info = jitted.step(jax.random.PRNGKey(12), (spin, params), jnp.zeros(12))
    s2, p2 = carry2
    assert bool(term) and int(info["cause"]) == E.RATE
    assert float(s2.t) == env64.config.initial.open_loop_burn_s and int(s2.steps) == 0 and not bool(s2.done)
    assert not np.array_equal(np.asarray(p2.site_A), np.asarray(params.site_A))
    assert not np.array_equal(np.asarray(obs2), np.asarray(info["final_obs"]))


def test_batched_autoreset_equals_the_per_episode_one(env64, jitted):
    """step_batch (new episodes drawn only on steps where one ended) gives exactly the
    per-episode step, on a batch where one episode ends and on one where none does."""
    keys = jax.random.split(jax.random.PRNGKey(30), 3)
    carry, obs = jitted.reset_batch(keys)
    state, params = carry
    spin = _near_landing_state(
        env64, jax.tree.map(lambda a: a[1], params), jax.tree.map(lambda a: a[1], state), 300.0, 0.05, w=(0.2, 0.0, 0.0)
    )
    state_end = jax.tree.map(lambda a, b: a.at[1].set(b), state, spin)  # episode 1 trips the rate limit
    step_keys = jax.random.split(jax.random.PRNGKey(31), 3)
    act = jnp.zeros((3, 12))
    for st, n_done in ((state_end, 1), (state, 0)):
        a = jitted.step_vmap(step_keys, (st, params), act)
        b = jitted.step_batch(step_keys, (st, params), act)
        assert int(np.sum(np.asarray(a[3]) | np.asarray(a[4]))) == n_done
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_pooled_autoreset_hands_out_pool_entries_in_order_then_draws(env64, jitted):
    """step_pooled: episodes that end take the next unused pool entries in batch order
    (exactly draw_pool's episodes), the others continue exactly as in step_batch, and
    once the pool is used up an ended episode gets step_batch's own fresh draw."""
    keys = jax.random.split(jax.random.PRNGKey(40), 3)
    (state, params), obs = jitted.reset_batch(keys)
    one = lambda t, i: jax.tree.map(lambda a: a[i], t)  # noqa: E731
    for i in (0, 2):  # episodes 0 and 2 trip the rate limit on this step, episode 1 does not
        spin = _near_landing_state(env64, one(params, i), one(state, i), 300.0, 0.05, w=(0.2, 0.0, 0.0))
        state = jax.tree.map(lambda a, b: a.at[i].set(b), state, spin)
    step_keys = jax.random.split(jax.random.PRNGKey(41), 3)
    act = jnp.zeros((3, 12))
    ref = jitted.step_batch(step_keys, (state, params), act)
    assert np.asarray(ref[3]).tolist() == [True, False, True]
    pooled = jitted.step_pooled
    (pool_carry, pool_obs), taken0 = jitted.draw_pool(jax.random.PRNGKey(42), 3)
    assert int(taken0) == 0
    leaves_eq = lambda a, b: all(
        np.array_equal(np.asarray(x), np.asarray(y))  # noqa: E731
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b))
    )
    # (taken before, pool entry expected by episode 0, by episode 2; None: the batch draw)
    for taken, e0, e2 in ((0, 0, 1), (1, 1, 2), (2, 2, None), (3, None, None)):
        pool = ((pool_carry, pool_obs), jnp.asarray(taken, jnp.int32))
        carry, o, r, term, trunc, info, pool2 = pooled(step_keys, (state, params), act, pool)
        assert int(pool2[1]) == min(taken + 2, 3)
        assert leaves_eq((r, term, trunc, info), ref[2:])  # the step itself is the same
        for i, e in ((0, e0), (2, e2)):
            want = (one(pool_carry, e), one(pool_obs, e)) if e is not None else (one(ref[0], i), one(ref[1], i))
            assert leaves_eq((one(carry, i), one(o, i)), want)
        assert leaves_eq((one(carry, 1), one(o, 1)), (one(ref[0], 1), one(ref[1], 1)))  # continues
    # the pool's episodes are draw_pool's: entry j = reset_autoreset(split(key, size)[j]) (one episode
    # alone rather than vmapped: the same to rounding)
    j1 = jitted.reset(jax.random.split(jax.random.PRNGKey(42), 3)[1])
    for x, y in zip(jax.tree.leaves(j1), jax.tree.leaves((one(pool_carry, 1), one(pool_obs, 1)))):
        np.testing.assert_allclose(np.asarray(x, float), np.asarray(y, float), rtol=1e-12, atol=1e-12)


def test_float32_face_keeps_the_simulation_in_float64_and_hands_out_float32(env64, jitted):
    """Float32Face: the carried state stays float64 and equals AutoReset's; observations, rewards and
    every floating info entry are AutoReset's cast to float32; float32 actions are flown as float64."""
    from asteroid_gnc.wrappers import Float32Face

    face = Float32Face(env64)
    keys = jax.random.split(jax.random.PRNGKey(50), 2)
    carry, obs = jax.jit(jax.vmap(face.reset))(keys)
    carry_ref, obs_ref = jitted.reset_batch(keys)
    assert obs.dtype == jnp.float32 and carry[0].phys.r_A.dtype == jnp.float64
    np.testing.assert_array_equal(np.asarray(obs), np.asarray(obs_ref, np.float32))
    act = jnp.zeros((2, 12), jnp.float32).at[:, 3].set(1.0)
    step_keys = jax.random.split(jax.random.PRNGKey(51), 2)
    out = jax.jit(face.step_batch)(step_keys, carry, act)
    ref = jitted.step_batch(step_keys, carry_ref, act.astype(jnp.float64))
    for x, y in zip(jax.tree.leaves(out[0]), jax.tree.leaves(ref[0])):
        assert x.dtype == y.dtype
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    for x, y in zip(jax.tree.leaves(out[1:]), jax.tree.leaves(ref[1:])):
        want = np.asarray(y).astype(np.float32) if jnp.issubdtype(y.dtype, jnp.floating) else np.asarray(y)
        assert np.asarray(x).dtype == want.dtype
        np.testing.assert_array_equal(np.asarray(x), want)
