"""The asteroid close-proximity landing environment: functional core (gymnax / Brax style).

See :class:`Env` for the env card.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import measurement, outcome, range_scale, scenario
from .config import EnvConfig, make_config
from .physics import dynamics, vec
from .physics import quaternion as quat
from .physics.dynamics import Model, PhysState
from .scenario import EpisodeParams

OBS_DIM = 13
#: physical observation = obs * OBS_SCALE (units: rad, rad, rad/s, rad/s, m/s, s, -, -, -, -, rad/s x3)
OBS_SCALE = np.array([1.0, 1.0, 1e-3, 1e-3, 0.1, 1000.0, 1.0, 1.0, 1.0, 1.0, 0.01, 0.01, 0.01])
OBS_CLIP = 1e4

# Config fields the observation depends on besides the sensors: v_ref = v0 (1 - exp(-t_go/tau)) enters
# v_error (Eq. obs). A policy sees a different observation when flown with other values, so it is flown
# with the values it was trained with (``policies.observation_overrides``).
# The task mode and its on-board parameters change what the seeker channels mean (a virtual seeker on
# the aim point), so they too are taken from the policy's training.
OBSERVATION_FIELDS = ("reward.v0_ms", "reward.tau_s", "task.target", "task.seeker_frame")
CAUSES = (
    "running",
    "landed",
    "rate_limit",
    "field_of_regard",
    "range_divergence",
    "numerical",
    "time_limit",
    "contact",
)
RUNNING, LANDED, RATE, FOR, DIVERGE, NUMERICAL, TIME, CONTACT = range(8)
#: the causes that are constraint violations (the reward's violation term)
VIOLATIONS = (RATE, FOR, DIVERGE, NUMERICAL, CONTACT)


def _all_finite(tree):
    """True where every leaf of ``tree`` is finite (a scalar bool)."""
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(v)) for v in jax.tree.leaves(tree)]))


class EnvState(NamedTuple):
    phys: PhysState
    t: jax.Array  # time since the start of the manoeuvre [s]
    steps: jax.Array  # guidance steps taken (int32)
    q_BN0: jax.Array  # (4,) attitude at the start = frame S of the policy's seeker angles (at t = 0 with
    #                   task.seeker_frame = "asteroid", which carries S along with the asteroid)
    q_PN: jax.Array  # (4,) the real seeker's platform attitude (q_BN0 until a re-alignment)
    prev_meas: jax.Array  # (3,) previous measured (theta_u, theta_v, adjusted range)
    min_range: jax.Array  # running minimum of the true range [m]
    done: jax.Array  # bool, episode over (terminated or truncated)
    cause: jax.Array  # int32 index into CAUSES
    nav: range_scale.RangeScaleState | None = None  # the on-board range-scale estimate (task.range_scale_estimate)


class Env:
    """Batched-by-vmap functional environment (gymnax / Brax style).

    Env card
    --------
    **Task.** A 6-DOF, 12-thruster spacecraft starts 0.8-1.0 km from a landing site on a randomly
    generated, tumbling, uniform-density ellipsoidal asteroid and must come to rest at distance d
    (default 10 m) from the site, seeing only a biased, noisy stabilized seeker (two angles + LIDAR
    range) and biased attitude / rate sensors. Every episode has its own asteroid (size, density, spin,
    nutation), SRP, spacecraft mass, centre-of-mass offset, failed thruster and sensor biases.
    (Gaudet, Linares & Furfaro, AAS 19-628.)

    **Action space.** 12 on/off thruster commands (1 = fire, nominal 1 N each), held for the 6 s
    guidance period (three 2 s RK4 steps). The tank holds ``spacecraft.propellant_kg`` (20 kg): when it
    runs dry the thrust stops, and the mass never falls below the dry mass.

    **Observation space.** 13 values (Eq. obs), each divided by :data:`OBS_SCALE`:
    theta_u, theta_v [rad]; their rates [rad/s, /1e-3]; v_error = v_ref - v_c [m/s, /0.1];
    t_go = r/v_c [s, /1000]; dq (4) attitude change since the start; w (3) [rad/s, /0.01].
    r is the measured range adjusted by d, v_c its finite-difference closing velocity,
    v_ref = v0 (1 - exp(-t_go/tau)). When v_c <= 1 mm/s, t_go is capped at the time limit; r is clipped
    at 0, so no value is ever NaN or infinite.

    **Rewards** (Eq. reward_func, Table 7; :mod:`.outcome`), each term in ``info["reward_terms"]``:
    velocity = alpha |v_error|, seeker = beta ||(theta_u, theta_v)||, effort = gamma ||cmd||,
    progress = eta, landing = zeta if good landing (with every limit x ``reward.bonus_margin``, 1 by
    default), violation = kappa on a constraint violation.
    Shaping terms use the ground-truth geometry (the critic may see truth; the policy does not).

    **Task modes** (``task.target``). ``site`` (the paper): the seeker channels are the real seeker's,
    locked on the beacon at the site. ``aim_point`` (the paper's concept of operations): they are a
    virtual seeker's locked on the point d above the site along its outward normal, computed on board
    (:mod:`.measurement`, :mod:`.navigation`) from the real seeker's biased, noisy angles and range, the platform attitude and
    the asteroid attitude and spin uploaded by the mothership (per-episode errors
    ``sensors.asteroid_attitude_error_deg``, ``sensors.asteroid_spin_error_max``); r is the virtual
    range. ``hover`` (the concept of operations' hover-to-hover transfer): the same virtual seeker,
    locked on a hovering point; the spacecraft starts at rest (asteroid frame) at another. Both points
    are drawn ``task.hover_height_range_m`` from the site within ``task.hover_cone_deg`` of its
    normal, so both see the beacon and clear the surface. The real seeker's platform is re-aligned on
    the measured line of sight whenever the beacon is ``task.realign_deg`` off boresight (0: never, as
    in the paper; preset ``aim-point`` uses 30 deg, ``hover`` 20 deg). The frame S of the angles and of
    dq is the body frame at the start, fixed in N (``task.seeker_frame = "inertial"``, the paper's), or
    in modes ``aim_point`` and ``hover`` that frame carried along by the asteroid's rotation as
    believed on board (``"asteroid"``, :func:`.navigation.asteroid_carried_frame`): holding the angles
    still then flies a straight line in the asteroid frame.

    **Starting state.** Table 3 initial conditions (mode hover: at rest at the first hovering point,
    body -Z toward the second within the attitude error, the seeker platform on the beacon), then a
    10 s open-loop burn of thrusters 11 and 12 (push along -Z toward the target) before the first
    observation.

    **Episode termination.** ``contact``: the hull (the 2 m cube at its attitude and centre-of-mass
    offset) touches the ellipsoid, checked exactly at every 2 s RK4 step (:mod:`.physics.contact`; a
    constraint violation; ``task.surface_contact=False`` gives the paper's simulator, which has no
    surface); ``landed``: true range to the site reaches d (checked every 2 s RK4 step;
    ``landing_mode="plane"``: height above the site's tangent plane reaches d); ``rate_limit``: any
    |w_i| > 0.1 rad/s; ``field_of_regard``: |theta_u| or |theta_v| > 45 deg or target behind the
    platform; ``range_divergence``: range 150 m above its running minimum; ``numerical``: the state went
    non-finite (the last finite state is kept). Truncation: ``time_limit`` at 5000 s. Contact takes
    precedence over landing on the same step. In modes ``aim_point`` and ``hover``: ``landed`` at the
    first guidance step where the on-board estimate puts the spacecraft on or past the target's arrival
    plane (the aim point's horizontal plane; for hover, the plane through the target normal to the line
    from it to the start) within ``task.capture_radius_m`` of the target (the analogue of the paper's
    10 m sphere: every approach meets it, and where it meets it is the miss); the field of regard is
    the real seeker's, in its (re-aligned) platform; ranges are to the target.

    **Good landing**, two named criteria (:meth:`good_landing`), both needing cause ``landed`` (so no
    contact), speed < 0.1 m/s and every |w_i| < 0.025 rad/s: ``paper`` (as published, Table 8):
    | |r - r_site| - d | < 1 m; ``aim`` (the paper's stated goal): |r - (r_site + d n_site)| < 1 m.
    The landing bonus uses ``aim`` in modes ``aim_point`` and ``hover``, ``paper`` in mode ``site``.
    In mode ``hover`` both position metrics are the miss from the target hovering point, so both
    criteria are the hover criterion (within 1 m of it, speed < 0.1 m/s, rates < 0.025 rad/s).
    """

    def __init__(self, config: EnvConfig | str | None = None, **overrides):
        if config is None or isinstance(config, str):
            config = make_config(config or "paper", **overrides)
        elif overrides:
            from .overrides import with_overrides

            config = with_overrides(config, overrides)
        self.config = config
        self.model = Model.from_config(config)
        self.dtype = jnp.dtype(config.sim.dtype)
        if self.dtype == jnp.float64 and not jax.config.jax_enable_x64:
            raise ValueError(
                "sim.dtype = 'float64' needs JAX x64: call asteroid_gnc.enable_x64() first (or use sim.dtype='float32')"
            )
        self.n_thrusters = config.spacecraft.n_thrusters
        t = config.task
        self.max_steps = int(
            math.ceil((t.time_limit_s - config.initial.open_loop_burn_s) / config.sim.guidance_period_s)
        )
        self._half_for = math.radians(0.5 * config.sensors.field_of_regard_deg)
        #: the policy flies a virtual seeker (modes aim_point and hover)
        self.virtual = measurement.is_virtual(t)
        #: the virtual seeker's angles are taken in S carried along by the asteroid (task.seeker_frame)
        self.asteroid_frame = t.seeker_frame == "asteroid"
        #: r of the observation is the range less this [m]: d (site) or 0 (the virtual range to the target)
        self.range_offset_m = measurement.range_offset_m(t)
        #: the task mode's landing criterion (:func:`.outcome.criterion_of`): the landing bonus's
        self.criterion = outcome.criterion_of(t.target)

    # ------------------------------------------------------------------ randomization
    def sample_params(self, key: jax.Array) -> EpisodeParams:
        """One episode's randomized parameters (vmap over keys for a batch)."""
        return scenario.sample_params(key, self.config)

    # ------------------------------------------------------------------ helpers
    def _thrust(self, action, params: EpisodeParams, m, period_s):
        """On/off command (1 = fire) and the thrust [N] held over the next ``period_s`` seconds.

        Propellant budget: with m_dry = m0 - ``spacecraft.propellant_kg``, the thrust is scaled by
        min(1, (m - m_dry) / (sum(T) period / (Isp g_ref))), so the tank runs dry exactly at the end of
        the period and the mass never falls below m_dry; an empty tank gives no thrust."""
        cmd = (jnp.asarray(action) > 0.5).astype(self.dtype)
        thrust = cmd * params.phys.thrust_max_N
        left = jnp.maximum(m - (params.phys.m0 - self.config.spacecraft.propellant_kg), 0.0)
        need = jnp.sum(thrust) * period_s / self.model.isp_g0
        scale = jnp.where(need > left, left / jnp.maximum(need, 1e-30), 1.0)
        return cmd, thrust * scale

    def _range_scale_update(self, nav, cmd, x_before: PhysState, q_BN0, params: EpisodeParams, period, t, mz):
        """:func:`.range_scale.update` over the step just flown: the known acceleration is the commanded
        thrust at its nominal value (``spacecraft.thrust_N``; a failed thruster's loss is not known on
        board) along the thrusters' directions at the attitude believed on board when the step started
        (:func:`.measurement.believed_attitude_BN`, biased like the policy's observation, with the
        sensitivity to that bias: :func:`.range_scale.thrust_accelerations_N`), over the mass then, plus
        the point-mass gravity of the body's GM at the position estimated then."""
        S = self.config.spacecraft
        F_B = (cmd * S.thrust_N)[:, None] * jnp.asarray(self.model.directions, self.dtype)  # (12, 3)
        q_S, dq_meas, _ = measurement.attitude_frame_and_change(self.config, x_before, q_BN0, params, t - period)
        a_N, a_bias_N = range_scale.thrust_accelerations_N(F_B, q_S, dq_meas, x_before.m)
        beacon_before = measurement.believed_beacon_N(self.config, x_before, params, t - period)
        g_N = range_scale.point_mass_gravity_N(params.phys.mu, beacon_before + nav.p_N / nav.scale)
        T = self.config.task
        return range_scale.update(
            nav, a_N, g_N, period, t, mz.beacon_rel_N, mz.beacon_N, mz.angle_bias_N,
            self.config.sensors.angle_noise_rad, T.range_scale_se_max, T.range_scale_freeze_m, a_bias_N,
        )  # fmt: skip

    def _landed_c(self, r, params: EpisodeParams):
        """Landing condition on the component-form position r = (x, y, z) [m]."""
        d = self.config.task.target_offset_m
        rel = tuple(r[i] - params.site_A[..., i] for i in range(3))
        if self.config.task.landing_mode == "plane":
            return sum(rel[i] * params.normal_A[..., i] for i in range(3)) <= d
        return rel[0] * rel[0] + rel[1] * rel[1] + rel[2] * rel[2] <= d * d

    def _stop_c(self, xc, params):
        """Why the RK4 propagation freezes on this component-form state: 0 go on, 1 landed (the
        landing condition; never in mode aim_point, where arrival is decided on board each guidance
        step), 2 contact (the hull touches the surface; it wins over 1)."""
        if self.virtual:
            landed = jnp.zeros(jnp.shape(xc[0][0]), jnp.int32)
        else:
            landed = self._landed_c(xc[0], params).astype(jnp.int32)
        if not self.config.task.surface_contact:
            return landed
        touch = dynamics.hull_touches_c(self.model, params.phys, xc[0], xc[2], xc[5], xc[4])
        return jnp.where(touch, 2, landed).astype(jnp.int32)

    def _propagate(self, t, x, thrust, params, n):
        """n RK4 steps; the state freezes at the first step that meets the landing condition or
        where the hull touches the surface."""
        return dynamics.rk4_steps(
            self.model, params.phys, t, x, thrust, self.config.sim.dt_s, n, stop=lambda xc: self._stop_c(xc, params)
        )

    def _obs(self, meas, prev_meas, period_s, x, q_BN0, params, t, meas_for_rates=None):
        """The observation (Eq. obs) from this and the previous seeker reading ``period_s`` [s] apart:
        angles, their finite-difference rates, v_error = v_ref - v_c and t_go
        (:func:`.measurement.t_go_v_ref`), dq and w (:func:`.measurement.measure_attitude`), each
        divided by :data:`OBS_SCALE`, NaN to 0 and clipped at :data:`OBS_CLIP`. ``meas_for_rates``:
        this reading as read with the previous reading's range scale (the rates then difference two
        readings of one scale, so a change of the on-board estimate is not seen as motion); ``meas``
        if None."""
        cur = meas if meas_for_rates is None else meas_for_rates
        rates = (cur[:2] - prev_meas[:2]) / period_s
        v_c = -(cur[2] - prev_meas[2]) / period_s
        t_go, v_ref = measurement.t_go_v_ref(self.config, meas[2], v_c)
        dq, w = measurement.measure_attitude(self.config, x, q_BN0, params, t)
        raw = jnp.concatenate([meas[:2], rates, jnp.stack([v_ref - v_c, t_go]), dq, w])
        obs = raw / jnp.asarray(OBS_SCALE, dtype=self.dtype)
        obs = jnp.clip(jnp.nan_to_num(obs, nan=0.0, posinf=OBS_CLIP, neginf=-OBS_CLIP), -OBS_CLIP, OBS_CLIP)
        return obs.astype(self.dtype)

    def metrics(self, x: PhysState, params: EpisodeParams) -> dict:
        """Terminal metrics (:func:`.outcome.terminal_metrics`): the paper's position error and the
        honest ones, speed [m/s], body rates [rad/s], fuel [kg], range [m]."""
        return outcome.terminal_metrics(self.config, x, params)

    def truth(self, state: EnvState, params: EpisodeParams) -> dict:
        """Ground truth for privileged (ideal-navigation) policies, asteroid frame A, SI units.

        r_A, v_A; w_A, dw_A (asteroid rate and its derivative); g_A (gravity at r_A); srp_A;
        q_BN, w_B, m; dcm_NA; site_A, normal_A; q_BN0 (attitude at the start).
        """
        x = state.phys
        w_a, dw_a = dynamics.asteroid_rate(self.model, params.phys, state.t, x.w_A)
        dcm_NA = quat.to_dcm(x.q_AN)
        return {
            "r_A": x.r_A,
            "v_A": x.v_A,
            "w_A": w_a,
            "dw_A": dw_a,
            "g_A": dynamics.gravity_A(self.model, params.phys, x.r_A),
            "srp_A": vec.matTvec(dcm_NA, params.phys.srp_N),
            "q_BN": x.q_BN,
            "w_B": x.w_B,
            "m": x.m,
            "dcm_NA": dcm_NA,
            "site_A": params.site_A,
            "normal_A": params.normal_A,
            "q_BN0": state.q_BN0,
            "thrust_max_N": params.phys.thrust_max_N,
        }

    def sensed(self, state: EnvState, params: EpisodeParams) -> dict:
        """What the sensors read at this step (no ground truth): measured seeker angles [rad] and
        range [m] (bias and noise included), biased dq and body rate [rad/s]. For classical
        guidance in seeker-navigation mode. The angles and dq are in the same frame S (carried along by
        the asteroid with ``task.seeker_frame = "asteroid"``)."""
        dq, w = measurement.measure_attitude(self.config, state.phys, state.q_BN0, params, state.t)
        return {
            "theta_u": state.prev_meas[0],
            "theta_v": state.prev_meas[1],
            "range_m": state.prev_meas[2] + self.range_offset_m,
            "dq": dq,
            "w_B": w,
        }

    # ------------------------------------------------------------------ API
    def reset(self, key: jax.Array, params: EpisodeParams) -> tuple[EnvState, jax.Array]:
        """Start an episode: Table 3 initial state, the open-loop burn, first observation."""
        U = scenario.UniformBlock(key, 16, self.dtype)  # one threefry call: 12 initial-state + 4 noise draws
        x0 = scenario.sample_initial_state(None, self.config, params, U)
        z = U.normal((4,))
        q_BN0 = x0.q_BN
        t0 = jnp.zeros((), self.dtype)
        q_PN = measurement.initial_platform(self.config, q_BN0, x0, params)
        meas0 = measurement.measure(self.config, None, x0, q_BN0, q_PN, params, t0, (z[0], z[1])).meas
        I = self.config.initial
        cmd = np.zeros(self.n_thrusters)
        cmd[[i - 1 for i in I.open_loop_thrusters]] = 1.0
        n_burn = int(round(I.open_loop_burn_s / self.config.sim.dt_s))
        _, thrust = self._thrust(jnp.asarray(cmd, self.dtype), params, x0.m, n_burn * self.config.sim.dt_s)
        t, x, _ = self._propagate(t0, x0, thrust, params, n_burn)
        # a burn that leaves a non-finite state (only extreme configs) ends the episode as numerical at once,
        # from the last finite state (the drawn one): no observation is built from a non-finite state
        finite = _all_finite(x) & _all_finite(x0)
        x = jax.tree.map(lambda new, old: jnp.where(finite, new, old), x, x0)
        t = jnp.where(finite, t, t0)
        mz = measurement.measure(self.config, None, x, q_BN0, q_PN, params, t, (z[2], z[3]))
        meas, nav = mz.meas, None
        if self.config.task.range_scale_estimate:
            noise = self.config.sensors.angle_noise_rad
            w = range_scale.weight(mz.beacon_rel_N, noise)
            nav = range_scale.init(t, mz.beacon_rel_N, mz.beacon_N, mz.angle_bias_N, w)
        period0 = I.open_loop_burn_s if I.open_loop_burn_s > 0 else self.config.sim.guidance_period_s
        obs = self._obs(meas, meas0, period0, x, q_BN0, params, t)
        tgt = params.site_A + params.target_rel_A
        rng = vec.norm(tgt - x.r_A)
        state = EnvState(
            phys=x,
            t=t,
            steps=jnp.zeros((), jnp.int32),
            q_BN0=q_BN0,
            q_PN=q_PN,
            prev_meas=meas,
            min_range=jnp.minimum(rng, vec.norm(tgt - x0.r_A)),
            done=~finite,
            cause=jnp.where(finite, RUNNING, NUMERICAL).astype(jnp.int32),
            nav=nav,
        )
        return state, obs

    def step(
        self, key: jax.Array, state: EnvState, action: jax.Array, params: EpisodeParams
    ) -> tuple[EnvState, jax.Array, jax.Array, jax.Array, jax.Array, dict]:
        """One 6 s guidance step. Returns (state, obs, reward, terminated, truncated, info).

        Stepping an episode that is already done is a no-op (state kept, reward 0, flags repeated).
        """
        T = self.config.task
        period = self.config.sim.guidance_period_s
        cmd, thrust = self._thrust(action, params, state.phys.m, period)
        t, x, why = self._propagate(state.t, state.phys, thrust, params, self.config.sim.substeps)
        finite = _all_finite(x)
        x = jax.tree.map(lambda new, old: jnp.where(finite, new, old), x, state.phys)
        t = jnp.where(finite, t, state.t)
        touch, landed = why == 2, why == 1  # the reason the propagation froze (no recomputation)
        nav = state.nav
        scale_before = None if nav is None else nav.scale
        mz = measurement.measure(self.config, key, x, state.q_BN0, state.q_PN, params, t, range_scale=scale_before)
        meas_for_rates = mz.meas
        if nav is not None:  # the range scale re-estimated with this reading, then the seeker re-read with it
            nav = self._range_scale_update(nav, cmd, state.phys, state.q_BN0, params, period, t, mz)
            mz = measurement.measure(self.config, key, x, state.q_BN0, state.q_PN, params, t, range_scale=nav.scale)
        truth, angles_P, meas, seen, height = mz[:5]
        if self.virtual:  # arrival decided on board: on or past the target's plane, near the target
            landed = (height <= 0.0) & (meas[2] <= T.capture_radius_m)
        obs = self._obs(meas, state.prev_meas, period, x, state.q_BN0, params, t, meas_for_rates)
        m = self.metrics(x, params)
        rate_bad = m["max_rate_rads"] > T.max_rate_rads
        for_bad = (jnp.maximum(jnp.abs(truth.theta_u), jnp.abs(truth.theta_v)) > self._half_for) | ~truth.in_front
        target_range = vec.norm(params.site_A + params.target_rel_A - x.r_A) if self.virtual else truth.range_m
        div_bad = target_range > state.min_range + T.range_divergence_m
        # the beacon near the edge of the field of regard: re-align on the measured line of sight
        q_PN = measurement.realign_platform(self.config, state.q_PN, angles_P)
        cause = jnp.select(
            [~finite, touch, landed, rate_bad, for_bad, div_bad, t >= T.time_limit_s - 1e-9],
            [NUMERICAL, CONTACT, LANDED, RATE, FOR, DIVERGE, TIME],
            RUNNING,
        ).astype(jnp.int32)
        violation = jnp.isin(cause, jnp.asarray(VIOLATIONS, jnp.int32))
        terms = outcome.reward_terms(self.config, cause == LANDED, violation, m, cmd, x, seen, params, self.dtype)
        reward = sum(terms.values())
        terminated = (cause != RUNNING) & (cause != TIME)
        truncated = cause == TIME
        new = EnvState(
            phys=x,
            t=t,
            steps=state.steps + 1,
            q_BN0=state.q_BN0,
            q_PN=q_PN,
            prev_meas=meas,
            min_range=jnp.minimum(state.min_range, target_range),
            done=terminated | truncated,
            cause=cause,
            nav=nav,
        )
        # an episode already over stays as it was
        was = state.done
        new = jax.tree.map(lambda o, n: jnp.where(was, o, n), state, new)
        reward = jnp.where(was, 0.0, reward).astype(self.dtype)
        terms = {k: jnp.where(was, 0.0, v).astype(self.dtype) for k, v in terms.items()}
        m_new = self.metrics(new.phys, params)
        info = {
            "cause": new.cause,
            "good_landing": outcome.good_landing(self.config, new.cause == LANDED, m_new),
            "good_landing_aim": outcome.good_landing(self.config, new.cause == LANDED, m_new, criterion="aim"),
            "reward_terms": terms,
            "t_s": new.t,
            **m_new,
        }
        return new, obs, reward, new.done & (new.cause != TIME), new.done & (new.cause == TIME), info

    def good_landing(self, state: EnvState, params: EpisodeParams, criterion: str = "paper") -> jax.Array:
        """Good landing of a finished episode by a named criterion (:data:`.outcome.CRITERIA`): ``"paper"``
        as published, | |r - r_site| - d | < 1 m; ``"aim"``, the paper's stated goal,
        |r - (r_site + d n_site)| < 1 m; both with cause ``landed`` (no contact), speed < 0.1 m/s and
        every |w_i| < 0.025 rad/s (the ``task.good_*`` limits)."""
        outcome.check_criterion(criterion)
        return outcome.good_landing(
            self.config, state.cause == LANDED, self.metrics(state.phys, params), criterion=criterion
        )
