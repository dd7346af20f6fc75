"""Classical closed-loop guidance flown through the same thrusters: DR/DV (D'Souza 1997).

``drdv`` (ideal navigation): it sees the true relative state in the asteroid frame and the true
non-thrust acceleration there, g_eff = g + a_srp - 2 w x v - w x (w x r) - dw/dt x r, and commands

    a = -6 r/t_go^2 - 4 v/t_go - g_eff,
    t_go: the positive root of (Gamma + |g_eff|^2/2) t^4 - 2|v|^2 t^2 - 12 (v.r) t - 18 |r|^2 = 0,

with r, v relative to the aim point ``aim_fraction * d`` above the site along its normal (aiming
slightly inside the d sphere makes the trajectory cross it instead of creeping up to it).

Thruster mapping (on/off, 6 s period): the commanded body-frame force is integrated into an
impulse residual per axis (sigma-delta modulation); a face's thruster pair fires for the period
when the residual exceeds half the pair's impulse, and the impulse actually delivered is
subtracted, so the average force tracks the command. Attitude: hold the initial attitude
(torque demand -sign(2 dq_vec + T_d w) with a dead band); force and torque demands are combined
by :func:`.scripted.allocate`, and the residual accounts for a thruster the torque demand turned off.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ..physics import quaternion as quat
from .scripted import _deadband_sign, allocate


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


class DRDVPolicy:
    """DR/DV with ideal navigation (see module docstring). Privileged: ``act(carry, obs, truth)``."""

    uses_truth = True

    def __init__(self, env, gamma=2e-6, aim_fraction=0.95, t_d_s=20.0, att_db=0.005):
        self.env = env
        self.dirs = env.model.directions
        self.arms = env.model.torque_arms
        self.period = env.config.sim.guidance_period_s
        self.d = env.config.task.target_offset_m
        self.gamma, self.aim_fraction, self.t_d_s, self.att_db = gamma, aim_fraction, t_d_s, att_db
        self.dtype = env.dtype

    def init(self, key, n):
        return jnp.zeros((n, 3), self.dtype)  # impulse residual per body axis [N s]

    def commanded_accel_A(self, truth):
        """DR/DV acceleration command [m/s^2] in the asteroid frame, and t_go [s]."""
        aim = truth["site_A"] + (self.aim_fraction * self.d) * truth["normal_A"]
        r = truth["r_A"] - aim
        v = truth["v_A"]
        w, dw = truth["w_A"], truth["dw_A"]
        cr = lambda a, b: jnp.cross(a, b)  # noqa: E731
        g_eff = truth["g_A"] + truth["srp_A"] - 2.0 * cr(w, v) - cr(w, cr(w, truth["r_A"])) - cr(dw, truth["r_A"])
        t_go = _tgo_quartic(r, v, g_eff, self.gamma)
        a = -6.0 * r / (t_go**2)[..., None] - 4.0 * v / t_go[..., None] - g_eff
        return a, t_go

    def act(self, carry, obs, truth):
        a_A, _ = self.commanded_accel_A(truth)
        dcm_NB = quat.to_dcm(truth["q_BN"])
        a_B = jnp.einsum("nji,njk,nk->ni", dcm_NB, truth["dcm_NA"], a_A)  # C_BN C_NA a_A
        F_B = truth["m"][:, None] * a_B
        dq = quat.multiply(quat.conjugate(truth["q_BN0"]), truth["q_BN"])
        att = 2.0 * dq[:, 1:4] * jnp.sign(dq[:, :1] + 1e-12) + self.t_d_s * truth["w_B"]
        return self.modulate(carry, F_B, truth["thrust_max_N"], -_deadband_sign(att, self.att_db))

    def modulate(self, residual, F_B, thrust_N, torque_sign):
        """Sigma-delta on/off mapping of a body force command F_B (n, 3) [N] for one period.

        Returns (new residual [N s], thruster commands (n, k)). ``thrust_N`` (n, k) is what each
        thruster delivers when fired (the harness knows it; a real system would estimate it).
        """
        imp = residual + F_B * self.period
        pair = 2.0 * jnp.max(thrust_N, axis=-1, keepdims=True) * self.period  # a face pair's impulse [N s]
        force_sign = jnp.where(jnp.abs(imp) >= 0.5 * pair, jnp.sign(imp), 0.0).astype(self.dtype)
        fire = allocate(force_sign, torque_sign, self.dirs, self.arms)
        F_fired = (fire * thrust_N) @ jnp.asarray(self.dirs, self.dtype)
        return imp - F_fired * self.period, fire
