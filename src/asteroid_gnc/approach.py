"""Kinematic approach geometry: what the asteroid's rotation does to an approach, no policy flown.

The policies hold their seeker angles near zero: parallel navigation, the line of sight to the target
fixed in the inertial frame N. A kinematic model of that approach, for the Monte Carlo's own episodes
(the same draws as ``asteroid-gnc evaluate --seed S``) and the simulator's asteroid rotation:

    r_N(t) = T_N(t) + rho(t) u_N,   u_N = the line of sight at the start (from the target to the craft),

(with ``task.seeker_frame = "asteroid"`` the line of sight is held fixed in the asteroid instead:
r_A(t) = T_A + rho(t) u_A, a straight line in A), with T the target (the site plus
``params.target_rel_A``: the aim point in mode aim_point) and the
range following the reference-speed law's braking, rho_{k+1} = rho_k - v(rho_k) P with
v(rho) = min(v0, sqrt(v0 rho / tau)) (the large-t_go limit of v_ref = v0 (1 - exp(-t_go/tau)) at
constant deceleration) over guidance periods P until rho reaches d (mode site) or 0.5 m (modes
aim_point and hover, whose target is the point itself). Along it:

* the beacon's angle off the real seeker's boresight, with the platform fixed at the start (the
  paper) or re-aligned on the line of sight whenever the beacon is ``realign_deg`` off (the concept
  of operations), and the largest turn of the line of sight to the beacon in one guidance period
  (a re-aligned platform keeps the beacon in view while that turn is below half the field of regard
  less ``realign_deg``);
* the clearance of the centre of mass above the surface (radial estimate
  |r| (1 - 1/sqrt(level)), level = sum (r_i/a_i)^2; the hull needs > half its diagonal).

:func:`navigation_floor` is the other half of feasibility: the miss that the per-episode sensor
bias and knowledge error alone put under any policy of the virtual seeker, before it flies.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .env import Env
from .navigation import rotate
from .physics import dynamics, vec
from .physics import quaternion as quat


class ApproachGeometry(NamedTuple):
    duration_s: np.ndarray  # (n,) approach time [s]
    arrival_angle_deg: np.ndarray  # (n,) of the arrival direction from the site's local vertical
    beacon_off_fixed_deg: np.ndarray  # (n,) largest beacon angle off the start platform's boresight
    beacon_off_realigned_deg: np.ndarray  # (n,) same with re-alignment at realign_deg
    realignments: np.ndarray  # (n,) how many re-alignments
    max_turn_deg: np.ndarray  # (n,) largest turn of the beacon line of sight in one guidance period
    min_clearance_m: np.ndarray  # (n,) smallest clearance of the centre of mass above the surface


def parallel_approach(env: Env, episodes: int, seed: int, realign_deg: float = 30.0) -> ApproachGeometry:
    """Per-episode geometry of the parallel-navigation approach of ``env``'s episodes (see module)."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    cfg = env.config
    period, dt = cfg.sim.guidance_period_s, cfg.sim.dt_s
    v0, tau = cfg.reward.v0_ms, cfg.reward.tau_s
    stop = 0.5 if env.virtual else cfg.task.target_offset_m
    n_max = env.max_steps
    cos_realign = np.cos(np.radians(realign_deg))
    zero = jnp.zeros(env.n_thrusters, env.dtype)
    base = jax.random.PRNGKey(seed)

    def one(i):
        kp, kr, _, _ = jax.random.split(jax.random.fold_in(base, i), 4)  # as evaluation.monte_carlo
        p = env.sample_params(kp)
        st, _ = env.reset(kr, p)
        target_A = p.site_A + p.target_rel_A
        rel0 = st.phys.r_A - target_A
        rho0 = vec.norm(rel0)
        u_A0 = rel0 / rho0
        u_N = quat.to_dcm(st.phys.q_AN) @ u_A0
        b_fixed = -quat.to_dcm(st.q_PN)[:, 2]  # start platform boresight in N

        def body(c, _):
            t, x, rho, b, prev_los, n_re, going = c
            t2, x2, _ = dynamics.rk4_steps(env.model, p.phys, t, x, zero, dt, int(round(period / dt)))
            x2 = jax.tree.map(lambda new, old: jnp.where(going, new, old), x2, x)  # frozen on arrival
            v = jnp.minimum(v0, jnp.sqrt(v0 * jnp.maximum(rho, 0.0) / tau))
            rho2 = jnp.maximum(rho - v * period, stop)
            dcm_NA = quat.to_dcm(x2.q_AN)
            pos_A = target_A + rho2 * (u_A0 if env.asteroid_frame else dcm_NA.T @ u_N)
            los = dcm_NA @ (p.site_A - pos_A)
            los = los / vec.norm(los)
            off_fixed = jnp.dot(los, b_fixed)
            off_re = jnp.dot(los, b)
            turn = jnp.dot(los, prev_los)
            re = off_re < cos_realign
            b2 = jnp.where(re, los, b)
            lev = jnp.sum((pos_A / p.phys.axes_m) ** 2)
            clr = vec.norm(pos_A) * (1.0 - 1.0 / jnp.sqrt(lev))
            g = going.astype(env.dtype)
            out = (
                jnp.where(going, off_fixed, 1.0),
                jnp.where(going, off_re, 1.0),
                jnp.where(going, turn, 1.0),
                jnp.where(going, clr, jnp.inf),
                g,
            )
            going2 = going & (rho2 > stop)
            carry = (t2, x2, rho2, b2, los, n_re + (re & going).astype(jnp.int32), going2)
            return carry, out

        los0 = quat.to_dcm(st.phys.q_AN) @ (p.site_A - st.phys.r_A)
        los0 = los0 / vec.norm(los0)
        init = (st.t, st.phys, rho0, b_fixed, los0, jnp.zeros((), jnp.int32), jnp.asarray(True))
        (t, x, _, _, last_los, n_re, _), (c_fix, c_re, c_turn, clr, g) = jax.lax.scan(body, init, None, length=n_max)
        n_A = p.normal_A
        arr = jnp.dot(u_A0 if env.asteroid_frame else quat.to_dcm(x.q_AN).T @ u_N, n_A)
        return (
            jnp.sum(g) * period,
            arr,
            jnp.min(c_fix),
            jnp.min(c_re),
            n_re,
            jnp.min(c_turn),
            jnp.min(clr),
        )

    dur, arr, c_fix, c_re, n_re, c_turn, clr = jax.jit(jax.vmap(one))(jnp.arange(episodes))
    deg = lambda c: np.degrees(np.arccos(np.clip(np.asarray(c, np.float64), -1.0, 1.0)))  # noqa: E731
    return ApproachGeometry(
        duration_s=np.asarray(dur, np.float64),
        arrival_angle_deg=deg(arr),
        beacon_off_fixed_deg=deg(c_fix),
        beacon_off_realigned_deg=deg(c_re),
        realignments=np.asarray(n_re),
        max_turn_deg=deg(c_turn),
        min_clearance_m=np.asarray(clr, np.float64),
    )


class NavigationFloor(NamedTuple):
    floor_m: np.ndarray  # (n,) |R(phi_0) o / (1 + b) - o|: range bias and upload attitude error [m]
    range_part_m: np.ndarray  # (n,) |b| |o| / (1 + b): the range bias alone [m]
    target_distance_m: np.ndarray  # (n,) |o|: the target's distance from the beacon [m]


def navigation_floor(env: Env, episodes: int, seed: int) -> NavigationFloor:
    """Per-episode miss [m] that the virtual seeker's own errors put under any policy (modes aim_point
    and hover; the same draws as ``asteroid-gnc evaluate --seed S``).

    The spacecraft knows its position relative to the beacon as p_est = (1 + b) p (the LIDAR range
    bias b scales the measured range; seeker angles taken as exact) and the target as R(phi_0) o
    (o = ``params.target_rel_A``, phi_0 the uploaded asteroid attitude error). A policy that brings
    its estimate exactly onto the believed target stops at p = R(phi_0) o / (1 + b), so its miss is

        floor = | R(phi_0) o / (1 + b) - o |,   range part = |b| |o| / (1 + b)  (phi_0 = 0).

    Left out, so this is the floor's first-order size, not a strict bound: the angle bias and noise,
    and the spin-rate error's growth of phi during the flight.
    A miss under 1 m needs floor < 1 m (plus the policy's own terminal error).
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if not env.virtual:
        raise ValueError(
            f"navigation_floor needs a virtual-seeker mode (aim_point or hover), got task.target={env.config.task.target!r}"
        )
    base = jax.random.PRNGKey(seed)

    def one(i):
        kp, _, _, _ = jax.random.split(jax.random.fold_in(base, i), 4)  # as evaluation.monte_carlo
        p = env.sample_params(kp)
        o = p.target_rel_A
        stop = rotate(p.att_err_A, o) / (1.0 + p.r_bias)
        dist = vec.norm(o)
        return vec.norm(stop - o), jnp.abs(p.r_bias) * dist / (1.0 + p.r_bias), dist

    floor, rng, dist = jax.jit(jax.vmap(one))(jnp.arange(episodes))
    f64 = lambda a: np.asarray(a, np.float64)  # noqa: E731
    return NavigationFloor(floor_m=f64(floor), range_part_m=f64(rng), target_distance_m=f64(dist))
