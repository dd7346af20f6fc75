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
:func:`thrust_feasibility` is the third: whether the (failed) thruster set can hold the spacecraft at
rest on the target as the asteroid turns (the paper's own argument for its spin and failure limits).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import scenario
from .env import Env
from .navigation import navigation_floor_m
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


def _reference_path(env: Env, episodes: int):
    """The kinematic approach's settings: (config, guidance period [s], integration step [s], reference
    speed v0 [m/s], its time constant tau [s], the range at which it stops [m]: 0.5 m from a virtual
    target, else the target offset d). Refuses ``episodes`` < 1."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    cfg = env.config
    stop = 0.5 if env.virtual else cfg.task.target_offset_m
    return cfg, cfg.sim.guidance_period_s, cfg.sim.dt_s, cfg.reward.v0_ms, cfg.reward.tau_s, stop


def parallel_approach(env: Env, episodes: int, seed: int, realign_deg: float = 30.0) -> ApproachGeometry:
    """Per-episode geometry of the parallel-navigation approach of ``env``'s episodes (see module)."""
    cfg, period, dt, v0, tau, stop = _reference_path(env, episodes)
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
        dist = vec.norm(o)
        return navigation_floor_m(p.att_err_A, o, p.r_bias), jnp.abs(p.r_bias) * dist / (1.0 + p.r_bias), dist

    floor, rng, dist = jax.jit(jax.vmap(one))(jnp.arange(episodes))
    f64 = lambda a: np.asarray(a, np.float64)  # noqa: E731
    return NavigationFloor(floor_m=f64(floor), range_part_m=f64(rng), target_distance_m=f64(dist))


class ThrustFeasibility(NamedTuple):
    path_ratio: np.ndarray  # (n,) largest m0 |a_req,B,k| / F_avail,k along the kinematic approach
    hold_ratio: np.ndarray  # (n,) the same for holding at rest on the target over the approach's time
    required_N: np.ndarray  # (n,) largest |m0 a_req| along the approach [N]
    feasible: np.ndarray  # (n,) bool: path_ratio <= 1 and hold_ratio <= 1


def thrust_feasibility(env: Env, episodes: int, seed: int) -> ThrustFeasibility:
    """Per-episode check that the thrusters, failure included, can fly the approach the policy flies
    (the kinematic approach of :func:`parallel_approach`: a straight line held in A with
    ``task.seeker_frame = "asteroid"``, in N otherwise, at the reference-speed law's speed) and hold
    the spacecraft at rest on the target as the asteroid turns: the paper's own argument for its
    spin and failure limits (the force needed against what the failed thruster set can give). The
    same draws as ``asteroid-gnc evaluate --seed S``.

    Along a path r_A(t) in the asteroid frame A (velocity v_A and acceleration a_A by central
    differences over the guidance periods), the equation of motion in the rotating frame asks for the
    thrust acceleration

        a_req = a_A + 2 w x v_A + w x (w x r_A) + dw/dt x r_A - g(r_A) - a_srp,A

    (w, dw/dt: the asteroid's rate and its derivative from the simulator's own spin model; g: the
    gravity model; a_srp: solar radiation pressure turned into A). Holding at rest on the target is
    the same with v_A = a_A = 0. The body keeps its start attitude in the policy's attitude frame
    (fixed in A with the carried frame, in N otherwise), so a_req is taken into the body frame B and
    compared, axis by axis and sign by sign, with the force the thrusters pushing that way can give
    (the sum of their failure-scaled thrusts, as the paper counts "maximum thrust capability taking
    into account actuator failure"):

        ratio = max over t, k of  m0 |a_req,B,k| / F_avail,k(sign a_req,B,k)

    Feasible: both ratios <= 1. Left out, so this is a necessary condition, not a sufficient one:
    removing the start's velocity mismatch with the path (a transient a policy may spread out), the
    torque the centre-of-mass offset adds to every burn, and the on/off quantization of the commands.
    """
    cfg, period, dt, v0, tau, stop = _reference_path(env, episodes)
    n_sub = int(round(period / dt))
    dirs = jnp.asarray(env.model.directions, env.dtype)  # (k, 3) thrust directions, body frame
    base = jax.random.PRNGKey(seed)

    def one(i):
        kp, kr, _, _ = jax.random.split(jax.random.fold_in(base, i), 4)  # as evaluation.monte_carlo
        p = env.sample_params(kp)
        # the start state as Env.reset draws it (before its open-loop burn: the burn is not guidance)
        x = scenario.sample_initial_state(None, cfg, p, scenario.UniformBlock(kr, 16, env.dtype))
        target_A = p.site_A + p.target_rel_A
        rel0 = x.r_A - target_A
        rho0 = vec.norm(rel0)
        u_A0 = rel0 / rho0
        u_N = quat.to_dcm(x.q_AN) @ u_A0
        tmax = p.phys.thrust_max_N  # (k,) failure applied [N]
        f_pos = jnp.sum(jnp.clip(dirs, 0.0, None) * tmax[:, None], axis=0)  # (3,) force along +e_k [N]
        f_neg = jnp.sum(jnp.clip(-dirs, 0.0, None) * tmax[:, None], axis=0)  # along -e_k [N]
        C_BN0 = quat.to_dcm(x.q_BN).T  # N -> B at the start (to_dcm(q_BN) maps B to N)
        m0 = p.phys.m0

        def spin(t, q, w):  # the asteroid's attitude and rate, as the simulator moves them
            wv, dw = dynamics.asteroid_rate(env.model, p.phys, t, w)
            return quat.derivative(q, wv), dw

        def body(c, _):  # one guidance period: the asteroid's state (RK4 at sim.dt_s) and the range law
            t, (q, wa), rho = c
            t2, q2, w2 = t, q, wa
            for _ in range(n_sub):
                k1 = spin(t2, q2, w2)
                k2 = spin(t2 + 0.5 * dt, q2 + 0.5 * dt * k1[0], w2 + 0.5 * dt * k1[1])
                k3 = spin(t2 + 0.5 * dt, q2 + 0.5 * dt * k2[0], w2 + 0.5 * dt * k2[1])
                k4 = spin(t2 + dt, q2 + dt * k3[0], w2 + dt * k3[1])
                q2 = q2 + dt / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
                w2 = w2 + dt / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
                q2 = q2 / vec.norm(q2)
                t2 = t2 + dt
            going = rho > stop
            v = jnp.where(going, jnp.minimum(v0, jnp.sqrt(v0 * jnp.maximum(rho, 0.0) / tau)), 0.0)
            brake = jnp.where(going & (v < v0), 0.5 * v0 / tau, 0.0)  # d(-v)/dt of v = sqrt(v0 rho / tau)
            rho2 = jnp.maximum(rho - v * period, stop)
            w, dw = dynamics.asteroid_rate(env.model, p.phys, t, wa)
            return (t2, (q2, w2), rho2), (rho, -v, brake, w, dw, quat.to_dcm(q))

        init = (jnp.zeros((), env.dtype), (x.q_AN, x.w_A), rho0)
        _, (rho, rho_d, rho_dd, w, dw, C_NA) = jax.lax.scan(body, init, None, length=env.max_steps)
        cross = jnp.cross
        srp_A = jnp.einsum("tji,j->ti", C_NA, p.phys.srp_N)
        if env.asteroid_frame:  # r_A = T + rho u_A: v_A = rho' u_A, a_A = rho'' u_A
            u = jnp.broadcast_to(u_A0, w.shape)
        else:  # r_N = T_N(t) + rho u_N: the same in A with u_A(t) = C_AN u_N, seen from A
            u = jnp.einsum("tji,j->ti", C_NA, u_N)
        r = target_A + rho[:, None] * u
        g = jax.vmap(lambda rr: dynamics.gravity_A(env.model, p.phys, rr))

        def a_req_A(rr, rd, rdd):
            common = cross(w, cross(w, rr)) + cross(dw, rr) - g(rr) - srp_A
            if env.asteroid_frame:
                return rdd[:, None] * u + 2.0 * cross(w, rd[:, None] * u) + common
            # inertial line: a_N = T_N'' + rho'' u_N, so a_req_A = (centrifugal + Euler at T) + rho'' u - g - srp
            tt = jnp.broadcast_to(target_A, rr.shape)
            return cross(w, cross(w, tt)) + cross(dw, tt) + rdd[:, None] * u - g(rr) - srp_A

        C_BA = C_BN0[None] if env.asteroid_frame else jnp.einsum("ij,tjk->tik", C_BN0, C_NA)
        C_BA = jnp.broadcast_to(C_BA, C_NA.shape)

        def ratio_of(acc_A):
            F_B = m0 * jnp.einsum("tij,tj->ti", C_BA, acc_A)
            avail = jnp.where(F_B >= 0.0, f_pos, f_neg)
            return jnp.max(jnp.abs(F_B) / jnp.maximum(avail, 1e-12)), jnp.max(vec.norm(F_B))

        path, need = ratio_of(a_req_A(r, rho_d, rho_dd))
        z = jnp.zeros_like(rho)
        hold, _ = ratio_of(a_req_A(jnp.broadcast_to(target_A, r.shape), z, z))
        return path, hold, need

    path, hold, need = jax.jit(jax.vmap(one))(jnp.arange(episodes))
    path, hold = (np.asarray(z, np.float64) for z in (path, hold))
    return ThrustFeasibility(
        path_ratio=path,
        hold_ratio=hold,
        required_N=np.asarray(need, np.float64),
        feasible=(path <= 1.0) & (hold <= 1.0),
    )
