"""Hand-written policies that see only the observation (like the learned policy).

``ScriptedSeekerPolicy``: a simple seeker-based law, not an optimized baseline (the classical
DR/DV and ZEM/ZEV laws are separate). It assumes the seeker platform and the body stay aligned
(it holds the initial attitude) and works in that frame:

* along the boresight (-Z): fire to track v_ref (sign of v_error, dead band 5 mm/s);
* across it: fire toward the target when u = theta + T_lead dtheta/dt leaves a dead band
  (T_lead = 30 s, dead band 10 mrad), which nulls the line-of-sight angle and its rate;
* attitude: torque against u = 2 dq_vec + T_d w (T_d = 20 s, dead band 5 mrad).

Force / torque sign demands map to thrusters by one rule (``allocate``): a thruster fires when
neither its force nor its torque opposes the demand and at least one of them helps.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..env import OBS_SCALE


def allocate(
    force_sign: jax.Array, torque_sign: jax.Array, directions: np.ndarray, torque_arms: np.ndarray
) -> jax.Array:
    """On/off thrusters from per-axis sign demands (-1, 0, +1) on body force and torque.

    fire_i = (s_F . d_i >= 0) & (s_T . (p_i x d_i) >= 0) & (s_F . d_i + s_T . (p_i x d_i) > 0).
    force_sign, torque_sign (n, 3); directions, torque_arms (k, 3).
    """
    a = force_sign @ jnp.asarray(directions, force_sign.dtype).T
    b = torque_sign @ jnp.asarray(np.sign(torque_arms), force_sign.dtype).T
    return ((a >= 0) & (b >= 0) & (a + b > 0)).astype(force_sign.dtype)


def deadband_sign(x: jax.Array, db: float) -> jax.Array:
    """sign(x) outside the dead band |x| <= db, 0 inside (in x's dtype)."""
    return jnp.where(x > db, 1.0, jnp.where(x < -db, -1.0, 0.0)).astype(x.dtype)


class ScriptedSeekerPolicy:
    """Seeker-based bang-bang law with dead bands (see module docstring)."""

    def __init__(self, env, t_lead_s=30.0, angle_db_rad=0.01, v_db_ms=0.005, t_d_s=20.0, att_db=0.005):
        self.dirs = env.model.directions
        self.arms = env.model.torque_arms
        self.dtype = env.dtype
        self.t_lead_s, self.angle_db_rad, self.v_db_ms, self.t_d_s, self.att_db = (
            t_lead_s,
            angle_db_rad,
            v_db_ms,
            t_d_s,
            att_db,
        )

    def init(self, key: jax.Array, n: int) -> jax.Array:
        return jnp.zeros((n,), self.dtype)

    def act(self, carry: jax.Array, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        raw = obs * jnp.asarray(OBS_SCALE, obs.dtype)
        th, dth, v_err = raw[:, 0:2], raw[:, 2:4], raw[:, 4]
        dq, w = raw[:, 6:10], raw[:, 10:13]
        lat = deadband_sign(th + self.t_lead_s * dth, self.angle_db_rad)  # toward the target: +x_S, +y_S
        axial = -deadband_sign(v_err, self.v_db_ms)  # speed up = push along -Z
        force_sign = jnp.concatenate([lat, axial[:, None]], axis=1)
        att = 2.0 * dq[:, 1:4] * jnp.sign(dq[:, :1] + 1e-12) + self.t_d_s * w
        torque_sign = -deadband_sign(att, self.att_db)
        return carry, allocate(force_sign, torque_sign, self.dirs, self.arms)


class RandomPolicy:
    """Fires each thruster independently with probability ``p_fire`` at every guidance step: the floor
    any learned policy must beat, and the input of the random-action robustness campaign. Each
    episode draws from its own key (``init_from_keys``), so an episode's commands do not depend on the
    batch it is flown in."""

    def __init__(self, env, p_fire: float = 0.5):
        if not (0.0 <= float(p_fire) <= 1.0):
            raise ValueError(f"p_fire must be in [0, 1], got {p_fire!r}")
        self.k, self.p_fire = env.n_thrusters, float(p_fire)

    def init_from_keys(self, keys: jax.Array) -> jax.Array:
        return keys

    def init(self, key: jax.Array, n: int) -> jax.Array:
        return jax.random.split(key, n)

    def act(self, carry: jax.Array, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        split = jax.vmap(jax.random.split)(carry)  # (n, 2, 2): next key, this step's key
        fire = jax.vmap(lambda k: jax.random.bernoulli(k, self.p_fire, (self.k,)))(split[:, 1])
        return split[:, 0], fire.astype(obs.dtype)


class NullPolicy:
    """Never fires (for harness tests and drift studies)."""

    def __init__(self, env):
        self.k = env.n_thrusters
        self.dtype = env.dtype

    def init(self, key: jax.Array, n: int) -> jax.Array:
        return jnp.zeros((n,), self.dtype)

    def act(self, carry: jax.Array, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        return carry, jnp.zeros((obs.shape[0], self.k), obs.dtype)
