"""Classical closed-loop guidance flown through the same 12 on/off thrusters.

Laws (r, v relative to the aim point, g the non-thrust acceleration the navigator believes in):

* **DR/DV** (D'Souza 1997): a = -6 r/t_go^2 - 4 v/t_go - g, t_go the positive root of
  (Gamma + |g|^2/2) t^4 - 2|v|^2 t^2 - 12 (v.r) t - 18 |r|^2 = 0 (re-solved every step).
* **ZEM/ZEV** (Furfaro et al.): a = 6 ZEM/t_go^2 - 2 ZEV/t_go with ZEM = -(r + v t_go + g t_go^2/2),
  ZEV = -(v + g t_go) for a final state at rest at the aim point. With constant g this is
  algebraically the DR/DV command, so what distinguishes it here is its time to go: a *fixed final
  time* t_f, set by the DR/DV quartic at the first step and counted down (floor 30 s).

Navigation modes:

* ``ideal``: the true relative state in the rotating asteroid frame A and the true non-thrust
  acceleration there, g = g_grav + a_srp - 2 w x v - w x (w x r) - dw/dt x r; aim point
  ``aim_fraction * d`` above the site along its normal; true mass and thruster strengths.
* ``seeker``: only what the sensors read (``Env.sensed``): the position relative to the target in the
  inertially fixed seeker frame from the measured range and angles,
  p_S = -range (sin th_u, sin th_v, -sqrt(1 - sin^2 th_u - sin^2 th_v)), an alpha-beta filter for the
  velocity, model gravity zero (a seeker-only navigator knows neither the asteroid's mass, spin nor
  centre), the aim point d short of the target along the line of sight, nominal mass and thrust,
  attitude from the biased dq. This is the fair comparison with the learned policy.

Thruster mapping (on/off, 6 s period): the commanded body-frame force is integrated into an
impulse residual per axis (sigma-delta modulation); a face's thruster pair fires for the period
when the residual exceeds half the pair's impulse, and the impulse actually delivered (as far as
the navigator knows) is subtracted, so the average force tracks the command. Attitude: hold the
initial attitude, torque demand -sign(2 dq_vec + T_d w) with a dead band; force and torque
demands are combined by :func:`.scripted.allocate`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax.numpy as jnp
import numpy as np

from ..physics import dynamics
from ..physics import quaternion as quat
from .scripted import allocate, deadband_sign

if TYPE_CHECKING:
    import jax


def _tgo_quartic(r, v, g, gamma, lo=1.0, hi=2e5, iters=60):
    """Positive root of (Gamma + |g|^2/2) t^4 - 2|v|^2 t^2 - 12 (v.r) t - 18 |r|^2 by bisection
    in log t (f(0) = -18|r|^2 < 0, f -> +inf, one sign change for t > 0 by Descartes)."""
    A = gamma + 0.5 * jnp.sum(g * g, -1)
    vv = jnp.sum(v * v, -1)
    vr = jnp.sum(v * r, -1)
    rr = jnp.sum(r * r, -1)
    f = lambda t: ((A * t * t - 2.0 * vv) * t - 12.0 * vr) * t - 18.0 * rr  # noqa: E731
    a = jnp.full_like(rr, np.log(lo))
    b = jnp.full_like(rr, np.log(hi))
    for _ in range(iters):
        m = 0.5 * (a + b)
        pos = f(jnp.exp(m)) > 0
        a, b = jnp.where(pos, a, m), jnp.where(pos, m, b)
    return jnp.exp(0.5 * (a + b))


def guidance_accel(law: str, r: jax.Array, v: jax.Array, g: jax.Array, t_go: jax.Array) -> jax.Array:
    """Commanded acceleration [m/s^2] of DR/DV or ZEM/ZEV for relative state r, v and gravity g."""
    t = t_go[..., None]
    if law == "drdv":
        return -6.0 * r / t**2 - 4.0 * v / t - g
    zem = -(r + v * t + 0.5 * g * t**2)
    zev = -(v + g * t)
    return 6.0 * zem / t**2 - 2.0 * zev / t


class ClassicalGuidance:
    """DR/DV or ZEM/ZEV with ideal or seeker navigation (see module docstring)."""

    T_GO_FLOOR_S = 30.0

    def __init__(
        self,
        env,
        law="drdv",
        nav="ideal",
        gamma=2e-6,
        aim_fraction=0.95,
        t_d_s=20.0,
        att_db=0.005,
        alpha=0.3,
        beta=0.02,
    ):
        if law not in ("drdv", "zemzev") or nav not in ("ideal", "seeker"):
            raise ValueError(f"law must be drdv|zemzev and nav ideal|seeker, got {law!r}, {nav!r}")
        self.law, self.nav = law, nav
        self.uses_truth = nav == "ideal"
        self.uses_sensors = nav == "seeker"
        self.dirs = env.model.directions
        self.arms = env.model.torque_arms
        self.period = env.config.sim.guidance_period_s
        self.d = env.config.task.target_offset_m
        sc = env.config.spacecraft
        self.m_nominal = 0.5 * (sc.mass_range_kg[0] + sc.mass_range_kg[1])
        self.thrust_nominal = sc.thrust_N
        self.gamma, self.aim_fraction, self.t_d_s, self.att_db = gamma, aim_fraction, t_d_s, att_db
        self.alpha, self.beta = alpha, beta
        self.dtype = env.dtype

    def init(self, key: jax.Array, n: int) -> dict[str, jax.Array]:
        z3 = jnp.zeros((n, 3), self.dtype)
        z = jnp.zeros((n,), self.dtype)
        # impulse residual [N s], filter position / velocity [m, m/s], filter started, t_f [s], t [s]
        return {"residual": z3, "p": z3, "v": z3, "started": z, "t_f": z, "t": z}

    def _t_go(self, carry, r, v, g):
        tq = _tgo_quartic(r, v, g, self.gamma)
        if self.law == "drdv":
            return tq, carry["t_f"]
        t_f = jnp.where(carry["started"] > 0, carry["t_f"], tq)  # fixed at the first step
        return jnp.maximum(t_f - carry["t"], self.T_GO_FLOOR_S), t_f

    def act(self, carry: dict[str, jax.Array], obs: jax.Array, info: dict) -> tuple[dict[str, jax.Array], jax.Array]:
        if self.nav == "ideal":
            aim = info["site_A"] + (self.aim_fraction * self.d) * info["normal_A"]
            r, v = info["r_A"] - aim, info["v_A"]
            w, dw, rA = info["w_A"], info["dw_A"], info["r_A"]
            cor, cen, eul = dynamics.rotating_frame_terms(w, dw, rA, v)
            g = info["g_A"] + info["srp_A"] - 2.0 * cor - cen - eul
            p_new, v_new = carry["p"], carry["v"]
            t_go, t_f = self._t_go(carry, r, v, g)
            a = guidance_accel(self.law, r, v, g, t_go)
            dcm_NB = quat.to_dcm(info["q_BN"])
            a_B = jnp.einsum("nji,njk,nk->ni", dcm_NB, info["dcm_NA"], a)  # C_BN C_NA a_A
            F_B = info["m"][:, None] * a_B
            thrust = info["thrust_max_N"]
            dq = quat.multiply(quat.conjugate(info["q_BN0"]), info["q_BN"])
            w_B = info["w_B"]
        else:
            su, sv = jnp.sin(info["theta_u"]), jnp.sin(info["theta_v"])
            los = jnp.stack([su, sv, -jnp.sqrt(jnp.maximum(1.0 - su * su - sv * sv, 0.0))], -1)
            z = -info["range_m"][:, None] * los  # spacecraft relative to the target, seeker frame
            started = carry["started"][:, None] > 0
            p_pred = carry["p"] + carry["v"] * self.period
            e = z - p_pred
            p_new = jnp.where(started, p_pred + self.alpha * e, z)
            v_new = jnp.where(started, carry["v"] + (self.beta / self.period) * e, 0.0)
            rng = jnp.linalg.norm(p_new, axis=-1, keepdims=True)
            r = p_new * (1.0 - self.d / jnp.maximum(rng, 1e-6))  # relative to the aim point
            g = jnp.zeros_like(r)
            t_go, t_f = self._t_go(carry, r, v_new, g)
            a_S = guidance_accel(self.law, r, v_new, g, t_go)
            dq = info["dq"] / jnp.linalg.norm(info["dq"], axis=-1, keepdims=True)
            a_B = jnp.einsum("nji,nj->ni", quat.to_dcm(dq), a_S)  # C_BS a_S, dq = attitude of B in S
            F_B = self.m_nominal * a_B
            thrust = jnp.full((r.shape[0], len(self.dirs)), self.thrust_nominal, self.dtype)
            w_B = info["w_B"]
        att = 2.0 * dq[:, 1:4] * jnp.sign(dq[:, :1] + 1e-12) + self.t_d_s * w_B
        residual, fire = self.modulate(carry["residual"], F_B, thrust, -deadband_sign(att, self.att_db))
        new = {
            "residual": residual,
            "p": p_new,
            "v": v_new,
            "started": jnp.ones_like(carry["started"]),
            "t_f": t_f,
            "t": carry["t"] + self.period,
        }
        return new, fire

    def modulate(
        self, residual: jax.Array, F_B: jax.Array, thrust_N: jax.Array, torque_sign: jax.Array
    ) -> tuple[jax.Array, jax.Array]:
        """Sigma-delta on/off mapping of a body force command F_B (n, 3) [N] for one period.

        Returns (new residual [N s], thruster commands (n, k)); ``thrust_N`` (n, k) is what the
        navigator believes each thruster delivers when fired.
        """
        imp = residual + F_B * self.period
        pair = 2.0 * jnp.max(thrust_N, axis=-1, keepdims=True) * self.period  # a face pair's impulse [N s]
        force_sign = jnp.where(jnp.abs(imp) >= 0.5 * pair, jnp.sign(imp), 0.0).astype(self.dtype)
        fire = allocate(force_sign, torque_sign, self.dirs, self.arms)
        F_fired = (fire * thrust_N) @ jnp.asarray(self.dirs, self.dtype)
        return imp - F_fired * self.period, fire
