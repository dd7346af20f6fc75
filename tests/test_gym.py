"""Gymnasium faces: env_checker, native VectorEnv with SAME_STEP autoreset."""

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import asteroid_gnc  # noqa: F401  (registers the environment)
from asteroid_gnc.env import CAUSES, LANDED, Env
from asteroid_gnc.gym import ENV_ID, AsteroidLandingVectorEnv, PackedCore
from asteroid_gnc.wrappers import AutoReset


def test_make_passes_env_checker():
    env = gymnasium.make(ENV_ID, preset="paper")
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=1)
    assert obs.shape == (13,) and obs.dtype == np.float32
    assert env.action_space.n == 12


def test_gym_episode_reproducible_with_seed():
    env = gymnasium.make(ENV_ID, preset="paper")
    outs = []
    for _ in range(2):
        obs, _ = env.reset(seed=5)
        traj = [obs]
        for _ in range(5):
            obs, r, term, trunc, info = env.step(np.array([1, 1] + [0] * 10, dtype=np.int8))
            traj.append(obs)
        outs.append(np.stack(traj))
    assert np.array_equal(outs[0], outs[1])


def test_make_vec_gives_native_vector_env_with_same_step_autoreset():
    venv = gymnasium.make_vec(ENV_ID, num_envs=4, preset="paper")
    core = venv.unwrapped if hasattr(venv, "unwrapped") else venv
    assert isinstance(core, AsteroidLandingVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (4, 13) and obs.dtype == np.float32
    # spin the first spacecraft up with a torque pair (thrusters 1 and 4: pure +y torque) until
    # the 0.1 rad/s rate limit ends its episode; the others coast
    act = np.zeros((4, 12), dtype=np.int8)
    act[0, [0, 3]] = 1
    for t in range(60):  # noqa: B007 (t is used after the loop)
        obs, r, term, trunc, info = venv.step(act)
        if term[0]:
            break
    assert term[0], "rate limit never reached"
    assert info["_final_obs"][0] and "final_obs" in info
    assert CAUSES[int(info["final_info"]["cause"][0])] == "rate_limit"
    assert info["final_info"]["cause"][0] != LANDED
    # the returned observation is the first of a fresh episode, not the terminal one
    assert not np.array_equal(obs[0], info["final_obs"][0])
    state, _ = venv._carry
    assert float(state.t[0]) == 10.0 and int(state.steps[0]) == 0
    assert np.all(np.asarray(state.steps[1:]) == t + 1)


def test_rgb_array_render_shows_the_episode():
    env = gymnasium.make(ENV_ID, preset="paper", render_mode="rgb_array")
    env.reset(seed=2)
    img0 = env.render()
    for _ in range(3):
        env.step(np.array([0] * 10 + [1, 1], dtype=np.int8))
    img = env.render()
    assert img.shape == (480, 480, 3) and img.dtype == np.uint8
    assert img.std() > 10  # a drawn scene, not a blank canvas
    assert not np.array_equal(img0, img)  # the path grew
    from asteroid_gnc.gym import AsteroidLandingEnv

    try:
        AsteroidLandingEnv(render_mode="ansi")
        raise AssertionError("expected a ValueError")
    except ValueError as e:
        assert "rgb_array" in str(e)


def test_flat_and_packed_step_equal_the_plain_step():
    env = Env("paper", dtype="float32")
    packed_core = PackedCore(env)
    sf, pf, obs_f = packed_core.reset(jax.random.PRNGKey(21))
    (s, p), obs = jax.jit(AutoReset(env).reset)(jax.random.PRNGKey(21))
    assert np.array_equal(np.asarray(obs_f), np.asarray(obs))
    a = jnp.asarray([1, 1, 0, 0, 1, 0, 0, 0, 0, 0, 1, 1], jnp.float32)
    s2, obs2, r2, te2, tr2, info2 = jax.jit(env.step)(jax.random.PRNGKey(3), s, a, p)
    sf2, packed = packed_core.step(jax.random.PRNGKey(3), sf, a, pf)
    o, r, te, tr, info = packed_core.unpack(packed)
    assert np.array_equal(o, np.asarray(obs2)) and r == float(r2) and te == bool(te2) and tr == bool(tr2)
    assert info["cause"] == int(info2["cause"]) and info["fuel_kg"] == float(info2["fuel_kg"])
    s_back = packed_core.unflatten_state(sf2)
    for x, y in zip(jax.tree.leaves(s_back), jax.tree.leaves(s2)):
        assert x.dtype == y.dtype and np.array_equal(np.asarray(x), np.asarray(y))


def test_actions_seeds_and_num_envs_are_checked():
    """Non-finite or non-binary thruster commands, seeds outside 0 .. 2^32 - 1 (2^40 and 2^40 + 2^32
    would give one episode), bools and floats as seeds or num_envs: ValueError naming the argument."""
    import pytest

    from asteroid_gnc.gym import SEED_MAX, AsteroidLandingEnv

    env = AsteroidLandingEnv(preset="paper")
    env.reset(seed=SEED_MAX)
    for bad in (np.nan, np.inf, 2, -1, 0.5):
        a = np.zeros(12)
        a[3] = bad
        with pytest.raises(ValueError, match="0 or 1"):
            env.step(a)
    with pytest.raises(ValueError, match="0 or 1"):
        env.step(np.array(["1"] * 12))
    env.step(np.ones(12, bool))  # bools and 0.0 / 1.0 are commands
    env.step(np.zeros(12, np.float64))
    for seed in (2**40, 2**40 + 2**32, SEED_MAX + 1, -1, 2.5, True, "3"):
        with pytest.raises(ValueError, match="seed must be"):
            env.reset(seed=seed)
    for n in (True, 2.0, 0, "2"):
        with pytest.raises(ValueError, match="num_envs must be a positive integer"):
            AsteroidLandingVectorEnv(num_envs=n)
    venv = AsteroidLandingVectorEnv(num_envs=np.int64(2))
    assert venv.num_envs == 2 and type(venv.num_envs) is int
    top, _ = venv.reset(seed=SEED_MAX)
    low, _ = venv.reset(seed=SEED_MAX - 2**31)
    assert not np.array_equal(top, low)  # the high bit of the seed reaches the key
    with pytest.raises(ValueError, match="seed must be"):
        venv.reset(seed=2**40)
    a = np.zeros((2, 12))
    a[1, 0] = np.nan
    with pytest.raises(ValueError, match="actions entries must be 0 or 1"):
        venv.step(a)
