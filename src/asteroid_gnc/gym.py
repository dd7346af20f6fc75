"""Gymnasium face of the functional environment: a single-episode ``gymnasium.Env`` and a native
batched ``gymnasium.vector.VectorEnv`` (vector_entry_point) over the jitted, vmapped core.

    import gymnasium, asteroid_gnc
    env = gymnasium.make("asteroid_gnc/AsteroidLanding-v0", preset="paper")
    venv = gymnasium.make_vec("asteroid_gnc/AsteroidLanding-v0", num_envs=256, preset="paper")

Both default to ``dtype="float32"`` (observations are float32 either way); ``dtype="float64"``
needs ``asteroid_gnc.enable_x64()`` first. The vector env auto-resets in Gymnasium's SAME_STEP
mode: where an episode ends, the returned observation is the first of a new episode (new
asteroid), ``info["final_obs"]`` holds the last one and ``info["final_info"]`` its metrics.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from . import ENV_ID  # noqa: F401 (re-exported; registered by the package on import)
from .env import CAUSES, OBS_CLIP, OBS_DIM, Env
from .outcome import METRICS, REWARD_TERMS
from .wrappers import AutoReset

if TYPE_CHECKING:
    from .env import EnvState
    from .scenario import EpisodeParams

#: The values after the observation in a packed step output, in order.
PACKED_FIELDS = (
    ("reward", "terminated", "truncated", "cause", "good_landing", "t_s")
    + METRICS
    + tuple(f"reward/{n}" for n in REWARD_TERMS)
    + ("good_landing_aim",)
)


class PackedCore:
    """The single-episode env's transport to the jitted core: state and parameters as two flat vectors,
    and a step's observation, reward, flags and info packed into one array. Three small inputs and two
    outputs instead of ~50 buffers make one call from Python about twice as fast."""

    def __init__(self, env: Env):
        from jax.flatten_util import ravel_pytree

        self.env, auto = env, AutoReset(env)
        (s0, p0), _ = jax.eval_shape(auto.reset, jax.random.PRNGKey(0))
        zeros = lambda t: jax.tree.map(lambda a: jnp.zeros(a.shape, a.dtype), t)  # noqa: E731
        self._unravel_state, self._unravel_params = ravel_pytree(zeros(s0))[1], ravel_pytree(zeros(p0))[1]

        def reset(key):
            (s, p), obs = auto.reset(key)
            return ravel_pytree(s)[0], ravel_pytree(p)[0], obs

        def step(key, sf, action, pf):
            st, packed = self.step_packed(key, self._unravel_state(sf), action, self._unravel_params(pf))
            return ravel_pytree(st)[0], packed

        self.reset = jax.jit(reset)  # key -> (state_flat, params_flat, obs): a new episode
        self.step = jax.jit(step)  # (key, state_flat, action, params_flat) -> (state_flat, packed)

    def step_packed(
        self, key: jax.Array, state: EnvState, action: jax.Array, params: EpisodeParams
    ) -> tuple[EnvState, jax.Array]:
        """:meth:`.env.Env.step` with obs, reward, flags and info packed into one array
        (13 + ``len(PACKED_FIELDS)`` values)."""
        env = self.env
        state, obs, reward, term, trunc, info = env.step(key, state, action, params)
        vals = [reward, term, trunc, info["cause"], info["good_landing"], info["t_s"]]
        vals += [info[k] for k in METRICS] + [info["reward_terms"][n] for n in REWARD_TERMS]
        vals.append(info["good_landing_aim"])
        return state, jnp.concatenate([obs, jnp.stack([jnp.asarray(v, env.dtype) for v in vals])])

    def unflatten_state(self, state_flat: jax.Array) -> EnvState:
        """EnvState from a flat state vector."""
        return self._unravel_state(state_flat)

    def unflatten_params(self, params_flat: jax.Array) -> EpisodeParams:
        """EpisodeParams from a flat parameter vector."""
        return self._unravel_params(params_flat)

    @staticmethod
    def unpack(packed: jax.Array) -> tuple[np.ndarray, float, bool, bool, dict]:
        """(obs, reward, terminated, truncated, info) as NumPy values from a packed step output."""
        packed = np.asarray(packed)
        obs, rest = packed[:OBS_DIM], packed[OBS_DIM:]
        info = {k: rest[i] for i, k in enumerate(PACKED_FIELDS)}
        reward, term, trunc = float(info.pop("reward")), bool(info.pop("terminated")), bool(info.pop("truncated"))
        info["cause"] = int(info["cause"])
        info["good_landing"] = bool(info["good_landing"])
        info["good_landing_aim"] = bool(info["good_landing_aim"])
        info["cause_name"] = CAUSES[info["cause"]]
        return obs, reward, term, trunc, info


#: Seeds the environments take: unsigned 32-bit integers (what a JAX key holds without x64, and the
#: range Stable-Baselines3 draws from), so that no two seeds give the same episodes.
SEED_MAX = 2**32 - 1


def check_seed(seed) -> int | None:
    """``seed`` (None or an integer in 0 .. :data:`SEED_MAX`) as an int; ValueError otherwise (a bool,
    a float, a seed too large to give its own episodes)."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) <= SEED_MAX:
        raise ValueError(f"seed must be None or an integer in 0 .. {SEED_MAX:,}, got {seed!r}")
    return int(seed)


def check_actions(actions, shape: tuple[int, ...], name: str = "action") -> np.ndarray:
    """``actions`` as an array of ``shape`` whose every entry is 0 or 1 (bools or numbers: the
    ``MultiBinary`` thrusters); ValueError for another shape, a non-numeric dtype, NaN, inf or any
    other value."""
    a = np.asarray(actions)
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    if a.dtype.kind not in "biuf" or not np.all((a == 0) | (a == 1)):
        bad = a if a.dtype.kind not in "biuf" else a[~((a == 0) | (a == 1))]
        raise ValueError(f"{name} entries must be 0 or 1 (each thruster off or on), got {bad.ravel()[:4]!r}")
    return a


def _core(preset, dtype, overrides) -> Env:
    return Env(preset, **{"dtype": dtype, **overrides})


def _obs_space():
    return spaces.Box(low=-OBS_CLIP, high=OBS_CLIP, shape=(OBS_DIM,), dtype=np.float32)


def _np_info(info, idx=None):
    out = {}
    for k, v in info.items():
        if k == "reward_terms":
            out.update({f"reward/{n}": np.asarray(t) for n, t in v.items()})
        elif k != "final_obs":
            out[k] = np.asarray(v)
    if "cause" in out:
        c = out["cause"]
        out["cause_name"] = CAUSES[int(c)] if c.ndim == 0 else np.array([CAUSES[int(i)] for i in c])
    return out


class AsteroidLandingEnv(gymnasium.Env):
    """One episode at a time; see :mod:`asteroid_gnc.env` for the env card.

    ``render_mode="rgb_array"``: :meth:`render` returns the 3-D view of the episode so far in the
    asteroid frame (ellipsoid, landing site, the spacecraft's path) as a (480, 480, 3) uint8 array.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, preset: str = "paper", dtype: str = "float32", render_mode=None, **overrides):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r} is not supported (allowed: None, 'rgb_array')")
        self.core = _core(preset, dtype, overrides)
        self.render_mode = render_mode
        self._path = []
        self.observation_space = _obs_space()
        self.action_space = spaces.MultiBinary(self.core.n_thrusters)
        self._packed = PackedCore(self.core)
        self._reset, self._step = self._packed.reset, self._packed.step
        self._key = None
        self._state = None

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=check_seed(seed))
        self._key = jax.random.PRNGKey(int(self.np_random.integers(0, 2**31 - 1)))
        self._key, k = jax.random.split(self._key)
        self._state, self._params, obs = self._reset(k)
        self._path = [self._position()] if self.render_mode else []
        return np.asarray(obs, dtype=np.float32), {"preset": self.core.config.preset}

    def _position(self):
        return np.asarray(self._packed.unflatten_state(self._state).phys.r_A, float)

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        if self._state is None:
            raise RuntimeError("call reset() before render()")
        from .figures import render_scene_rgb

        p = self._packed.unflatten_params(self._params)
        return render_scene_rgb(np.asarray(p.phys.axes_m), np.asarray(p.site_A), np.asarray(self._path))

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        a = check_actions(action, (self.core.n_thrusters,))
        self._key, k = jax.random.split(self._key)
        self._state, packed = self._step(k, self._state, jnp.asarray(a, self.core.dtype), self._params)
        obs, r, term, trunc, info = self._packed.unpack(packed)
        if self.render_mode:
            self._path.append(self._position())
        return obs.astype(np.float32), r, term, trunc, info


class AsteroidLandingVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` episodes stepped together by one jitted, vmapped call (SAME_STEP autoreset)."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 1, preset: str = "paper", dtype: str = "float32", render_mode=None, **overrides):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        num_envs = int(num_envs)
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r} is not supported (allowed: None)")
        self.core = _core(preset, dtype, overrides)
        self.num_envs = num_envs
        self.render_mode = None
        self.single_observation_space = _obs_space()
        self.single_action_space = spaces.MultiBinary(self.core.n_thrusters)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        auto = AutoReset(self.core)
        self._reset = jax.jit(jax.vmap(auto.reset))
        self._step = jax.jit(jax.vmap(auto.step))
        self._key = None
        self._carry = None

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        seed = check_seed(seed)
        super().reset(seed=seed)
        if seed is not None or self._key is None:
            s = seed if seed is not None else int(np.random.SeedSequence().entropy % (2**31))
            self._key = jax.random.PRNGKey(int(s))
        self._key, k = jax.random.split(self._key)
        self._carry, obs = self._reset(jax.random.split(k, self.num_envs))
        return np.asarray(obs, dtype=np.float32), {}

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        if self._carry is None:
            raise RuntimeError("call reset() before step()")
        a = check_actions(actions, (self.num_envs, self.core.n_thrusters), "actions")
        self._key, k = jax.random.split(self._key)
        self._carry, obs, r, term, trunc, info = self._step(
            jax.random.split(k, self.num_envs), self._carry, jnp.asarray(a, self.core.dtype)
        )
        term, trunc = np.asarray(term), np.asarray(trunc)
        done = term | trunc
        terminal = _np_info(info)
        out = {}
        if done.any():
            out["final_obs"] = np.asarray(info["final_obs"], dtype=np.float32)
            out["_final_obs"] = done
            out["final_info"] = terminal
            out["_final_info"] = done
        return np.asarray(obs, dtype=np.float32), np.asarray(r, dtype=np.float64), term, trunc, out


def register() -> None:
    """Register ``asteroid_gnc/AsteroidLanding-v0`` with Gymnasium (idempotent; done on import)."""
    from . import register_gymnasium

    register_gymnasium()
