"""The asteroid close-proximity landing environment: functional core (gymnax / Brax style).

See :class:`Env` for the env card.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import navigation, scenario, sensors
from .config import EnvConfig, make_config
from .physics import dynamics, vec
from .physics import quaternion as quat
from .physics.dynamics import Model, PhysState
from .scenario import EpisodeParams

OBS_DIM = 13
OBS_NAMES = (
    "theta_u",
    "theta_v",
    "theta_u_rate",
    "theta_v_rate",
    "v_error",
    "t_go",
    "dq_w",
    "dq_x",
    "dq_y",
    "dq_z",
    "w_x",
    "w_y",
    "w_z",
)
#: physical observation = obs * OBS_SCALE (units: rad, rad, rad/s, rad/s, m/s, s, -, -, -, -, rad/s x3)
OBS_SCALE = np.array([1.0, 1.0, 1e-3, 1e-3, 0.1, 1000.0, 1.0, 1.0, 1.0, 1.0, 0.01, 0.01, 0.01])
OBS_CLIP = 1e4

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
# Config fields the observation depends on besides the sensors: v_ref = v0 (1 - exp(-t_go/tau)) enters
# v_error (Eq. obs). A policy sees a different observation when flown with other values, so it is flown
# with the values it was trained with (``policies.observation_overrides``).
# The task mode and its on-board parameters change what the seeker channels mean (a virtual seeker on
# the aim point), so they too are taken from the policy's training.
OBSERVATION_FIELDS = ("reward.v0_ms", "reward.tau_s", "task.target", "task.seeker_frame")
# the terminal metrics of :meth:`Env.metrics`, in the order the packed transport and the CSV use
METRICS = (
    "position_error_m",
    "miss_aim_point_m",
    "arrival_angle_rad",
    "speed_ms",
    "max_rate_rads",
    "worst_rate_rads",
    "fuel_kg",
    "range_m",
)
VIOLATIONS = (RATE, FOR, DIVERGE, NUMERICAL, CONTACT)
#: landing criteria (:meth:`Env.good_landing`): "paper" as published (Table 8's | |r - r_site| - d | < 1 m),
#: "aim" the paper's stated goal (within 1 m of the point d above the site along its outward normal)
CRITERIA = ("paper", "aim")
_POSITION_METRIC = {"paper": "position_error_m", "aim": "miss_aim_point_m"}  # each criterion's position test
REWARD_TERMS = ("velocity", "seeker", "effort", "progress", "landing", "violation")
_VC_MIN = 1e-3  # closing velocity floor for t_go [m/s]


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
    leg: jax.Array  # int32: 0 on the way to the waypoint (aim_point with task.waypoint_height_m > 0), else 1
    prev_meas: jax.Array  # (3,) previous measured (theta_u, theta_v, adjusted range)
    min_range: jax.Array  # running minimum of the true range [m]
    done: jax.Array  # bool, episode over (terminated or truncated)
    cause: jax.Array  # int32 index into CAUSES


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

    **Rewards** (Eq. reward_func, Table 7), each term in ``info["reward_terms"]``:
    velocity = alpha |v_error|, seeker = beta ||(theta_u, theta_v)||, effort = gamma ||cmd||,
    progress = eta, landing = zeta if good landing (with every limit x ``reward.bonus_margin``, 1 by
    default), violation = kappa on a constraint violation.
    Shaping terms use the ground-truth geometry (the critic may see truth; the policy does not).

    **Task modes** (``task.target``). ``site`` (the paper): the seeker channels are the real seeker's,
    locked on the beacon at the site. ``aim_point`` (the paper's concept of operations): they are a
    virtual seeker's locked on the point d above the site along its outward normal, computed on board
    (:mod:`.navigation`) from the real seeker's biased, noisy angles and range, the platform attitude and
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
            from .config import with_overrides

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
        self._realign = math.radians(t.realign_deg)
        #: the policy flies a virtual seeker (modes aim_point and hover)
        self.virtual = t.target in ("aim_point", "hover")
        self.hover = t.target == "hover"
        #: the virtual seeker's angles are taken in S carried along by the asteroid (task.seeker_frame)
        self.asteroid_frame = t.seeker_frame == "asteroid"
        #: r of the observation is the range less this [m]: d (site) or 0 (the virtual range to the target)
        self.range_offset_m = 0.0 if self.virtual else t.target_offset_m
        # the landing bonus's criterion (in mode hover both criteria measure the miss from the target)
        self.criterion = "aim" if self.virtual else "paper"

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
        touch = dynamics.hull_level_c(self.model, params.phys, xc[0], xc[2], xc[5], xc[4]) <= 1.0
        return jnp.where(touch, 2, landed).astype(jnp.int32)

    def _propagate(self, t, x, thrust, params, n):
        """n RK4 steps; the state freezes at the first step that meets the landing condition or
        where the hull touches the surface."""
        return dynamics.rk4_steps(
            self.model, params.phys, t, x, thrust, self.config.sim.dt_s, n, stop=lambda xc: self._stop_c(xc, params)
        )

    def _target_rel(self, leg, params):
        """The current target relative to the beacon in A [m]: the waypoint (h n_A) on leg 0, else the
        mode's target."""
        h = self.config.task.waypoint_height_m
        if not (self.virtual and h > 0):
            return params.target_rel_A
        return jnp.where(leg == 0, h * params.normal_A, params.target_rel_A)

    def _measure(self, key, x, q_BN0, q_PN, params, t, noise=None, target_rel=None):
        """(real seeker truth in P, measured (tu, tv) in P, the policy's seeker (theta_u, theta_v in
        S, r = range - :attr:`range_offset_m`), the true geometry of the policy's seeker, the on-board
        height [m] past the target's arrival plane (None in mode site)).
        Mode site: the policy's seeker is the real one (P = S unless re-aligned); modes aim_point and
        hover: the virtual seeker (:func:`.navigation.virtual_seeker`) on ``target_rel`` (the target
        relative to the beacon in A; default the mode's target)."""
        dcm_SN = quat.to_dcm(q_BN0).T
        dcm_NP = quat.to_dcm(q_PN)
        truth = sensors.seeker_truth(x.r_A, x.q_AN, params.site_A, dcm_NP.T)
        tu, tv, rng = sensors.measure_seeker(
            key, truth, params.a_bias, params.r_bias, self.config.sensors.angle_noise_rad, noise
        )
        if not self.virtual:
            meas = jnp.stack([tu, tv, rng - self.range_offset_m])
            return truth, jnp.stack([tu, tv]), meas, truth, None
        rel = params.target_rel_A if target_rel is None else target_rel
        dcm_NA = quat.to_dcm(x.q_AN)
        phi = navigation.knowledge_error_A(params.att_err_A, params.spin_err, t, x.w_A)
        offset_N = navigation.believed_offset_N(dcm_NA, phi, rel)
        dcm_SN_true = dcm_SN
        if self.asteroid_frame:  # S turned along by the asteroid since t = 0 (where A = N), as believed
            dcm_SN_true = navigation.asteroid_carried_frame(dcm_SN, dcm_NA)
            dcm_SN = self._frame_SN(q_BN0, x, params, t)
        vs = navigation.virtual_seeker(tu, tv, rng, dcm_NP, offset_N, dcm_SN)
        meas = jnp.stack([vs.theta_u, vs.theta_v, vs.range_m - self.range_offset_m])
        true_v = navigation.angles_of(vec.matvec(dcm_NA, params.site_A + rel - x.r_A), dcm_SN_true)
        height = -vec.dot(vs.los_N, navigation.believed_offset_N(dcm_NA, phi, params.arrive_axis_A))
        return truth, jnp.stack([tu, tv]), meas, true_v, height

    def _t_go_v_ref(self, r_adj, v_c):
        """t_go = r/v_c (Eq. tgo), capped at the time limit and for v_c <= 1 mm/s, and
        v_ref = v0 (1 - exp(-t_go/tau)) (Eq. vref); r_adj is clipped at 0."""
        R, cap = self.config.reward, self.config.task.time_limit_s
        r_adj = jnp.maximum(r_adj, 0.0)
        t_go = jnp.where(v_c > _VC_MIN, jnp.minimum(r_adj / jnp.maximum(v_c, _VC_MIN), cap), cap)
        return t_go, R.v0_ms * (1.0 - jnp.exp(-t_go / R.tau_s))

    def _frame_SN(self, q_BN0, x, params, t):
        """C_SN of the policy's frame S as believed on board: the attitude at the start, or with
        ``task.seeker_frame = "asteroid"`` that frame carried along by the asteroid
        (:func:`.navigation.asteroid_carried_frame`, with the knowledge error phi(t))."""
        dcm_S0N = quat.to_dcm(q_BN0).T
        if not self.asteroid_frame:
            return dcm_S0N
        phi = navigation.knowledge_error_A(params.att_err_A, params.spin_err, t, x.w_A)
        return navigation.asteroid_carried_frame(dcm_S0N, quat.to_dcm(x.q_AN), params.att_err_A, phi)

    def _measure_attitude(self, x, q_BN0, params, t):
        """Biased attitude change dq of the body relative to frame S, and biased body rate [rad/s]
        (:func:`.sensors.measure_attitude`). S is the attitude at the start, or with
        ``task.seeker_frame = "asteroid"`` that frame carried along by the asteroid as believed on
        board (:func:`.navigation.asteroid_carried_frame`), dq then of one sign (scalar >= 0: q and
        -q are one attitude). The rate stays the inertial body rate."""
        q_S = quat.from_dcm(self._frame_SN(q_BN0, x, params, t).T) if self.asteroid_frame else q_BN0
        dq, w = sensors.measure_attitude(x.q_BN, q_S, x.w_B, params.q_bias, params.w_bias)
        if self.asteroid_frame:
            dq = jnp.where(dq[..., :1] < 0, -dq, dq)
        return dq, w

    def _obs(self, meas, prev_meas, period_s, x, q_BN0, params, t):
        rates = (meas[:2] - prev_meas[:2]) / period_s
        v_c = -(meas[2] - prev_meas[2]) / period_s
        t_go, v_ref = self._t_go_v_ref(meas[2], v_c)
        dq, w = self._measure_attitude(x, q_BN0, params, t)
        raw = jnp.concatenate([meas[:2], rates, jnp.stack([v_ref - v_c, t_go]), dq, w])
        obs = raw / jnp.asarray(OBS_SCALE, dtype=self.dtype)
        obs = jnp.clip(jnp.nan_to_num(obs, nan=0.0, posinf=OBS_CLIP, neginf=-OBS_CLIP), -OBS_CLIP, OBS_CLIP)
        return obs.astype(self.dtype)

    def _truth_shaping(self, x, truth, params, target_rel=None):
        """Ground-truth v_error and s_error for the shaping rewards (toward the current target;
        ``truth``: the true geometry of the policy's seeker)."""
        r_TM = params.site_A + (params.target_rel_A if target_rel is None else target_rel) - x.r_A
        rng = vec.norm(r_TM)
        v_c = vec.dot(r_TM, x.v_A) / jnp.maximum(rng, 1e-9)
        _, v_ref = self._t_go_v_ref(rng - self.range_offset_m, v_c)
        v_err = v_ref - v_c
        s_err = jnp.sqrt(truth.theta_u**2 + truth.theta_v**2)
        return v_err, s_err

    def metrics(self, x: PhysState, params: EpisodeParams) -> dict:
        """Terminal metrics: the paper's position error and the honest ones (see paper notes)."""
        d = self.config.task.target_offset_m
        rel = x.r_A - params.site_A
        dist = vec.norm(rel)
        # the aim point (mode hover: the target hovering point; both position metrics are its miss)
        aim = params.site_A + (params.target_rel_A if self.hover else d * params.normal_A)
        miss = vec.norm(x.r_A - aim)
        cosang = vec.dot(rel, params.normal_A) / jnp.maximum(dist, 1e-9)
        return {
            "position_error_m": miss if self.hover else jnp.abs(dist - d),  # the paper's "terminal position"
            "miss_aim_point_m": miss,  # distance from the point d above the site
            "arrival_angle_rad": jnp.arccos(jnp.clip(cosang, -1.0, 1.0)),  # from the local vertical
            "speed_ms": vec.norm(x.v_A),
            "max_rate_rads": jnp.max(jnp.abs(x.w_B)),
            "worst_rate_rads": x.w_B[jnp.argmax(jnp.abs(x.w_B))],  # signed worst-axis body rate
            "fuel_kg": params.phys.m0 - x.m,
            "range_m": dist,
        }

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
        dq, w = self._measure_attitude(state.phys, state.q_BN0, params, state.t)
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
        q_PN = q_BN0
        if self.hover:  # the platform starts on the beacon, which need not be near the target's direction
            q_PN = navigation.realigned_platform(q_BN0, vec.matvec(quat.to_dcm(x0.q_AN), params.site_A - x0.r_A))
        leg0 = jnp.asarray(0 if (self.virtual and self.config.task.waypoint_height_m > 0) else 1, jnp.int32)
        rel0 = self._target_rel(leg0, params)
        _, _, meas0, _, _ = self._measure(None, x0, q_BN0, q_PN, params, t0, (z[0], z[1]), rel0)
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
        _, _, meas, _, _ = self._measure(None, x, q_BN0, q_PN, params, t, (z[2], z[3]), rel0)
        period0 = I.open_loop_burn_s if I.open_loop_burn_s > 0 else self.config.sim.guidance_period_s
        obs = self._obs(meas, meas0, period0, x, q_BN0, params, t)
        tgt = params.site_A + rel0
        rng = vec.norm(tgt - x.r_A)
        state = EnvState(
            phys=x,
            t=t,
            steps=jnp.zeros((), jnp.int32),
            q_BN0=q_BN0,
            q_PN=q_PN,
            leg=leg0,
            prev_meas=meas,
            min_range=jnp.minimum(rng, vec.norm(tgt - x0.r_A)),
            done=~finite,
            cause=jnp.where(finite, RUNNING, NUMERICAL).astype(jnp.int32),
        )
        return state, obs

    def step(
        self, key: jax.Array, state: EnvState, action: jax.Array, params: EpisodeParams
    ) -> tuple[EnvState, jax.Array, jax.Array, jax.Array, jax.Array, dict]:
        """One 6 s guidance step. Returns (state, obs, reward, terminated, truncated, info).

        Stepping an episode that is already done is a no-op (state kept, reward 0, flags repeated).
        """
        T, R = self.config.task, self.config.reward
        period = self.config.sim.guidance_period_s
        cmd, thrust = self._thrust(action, params, state.phys.m, period)
        t, x, why = self._propagate(state.t, state.phys, thrust, params, self.config.sim.substeps)
        finite = _all_finite(x)
        x = jax.tree.map(lambda new, old: jnp.where(finite, new, old), x, state.phys)
        t = jnp.where(finite, t, state.t)
        touch, landed = why == 2, why == 1  # the reason the propagation froze (no recomputation)
        rel = self._target_rel(state.leg, params)
        truth, angles_P, meas, seen, height = self._measure(key, x, state.q_BN0, state.q_PN, params, t, None, rel)
        leg = state.leg
        if self.virtual:  # arrival decided on board: on or past the target's plane, near the target
            arrived = (height <= 0.0) & (meas[2] <= T.capture_radius_m)
            landed = arrived & (state.leg == 1)
        obs = self._obs(meas, state.prev_meas, period, x, state.q_BN0, params, t)
        if self.virtual and T.waypoint_height_m > 0:
            # at the waypoint the virtual seeker is locked on the aim point: observed afresh (rates and
            # closing speed 0, as at the start of a manoeuvre), the running minimum range restarts
            switch = arrived & (state.leg == 0)
            _, _, meas_aim, _, _ = self._measure(key, x, state.q_BN0, state.q_PN, params, t, None, params.target_rel_A)
            obs = jnp.where(switch, self._obs(meas_aim, meas_aim, period, x, state.q_BN0, params, t), obs)
            meas = jnp.where(switch, meas_aim, meas)
            leg = jnp.where(switch, 1, state.leg).astype(jnp.int32)
        m = self.metrics(x, params)
        rate_bad = m["max_rate_rads"] > T.max_rate_rads
        for_bad = (jnp.maximum(jnp.abs(truth.theta_u), jnp.abs(truth.theta_v)) > self._half_for) | ~truth.in_front
        target_range = vec.norm(params.site_A + rel - x.r_A) if self.virtual else truth.range_m
        div_bad = target_range > state.min_range + T.range_divergence_m
        q_PN = state.q_PN
        if self._realign > 0:  # the beacon near the edge of the field of regard: re-align on the measured LOS
            los_P = navigation.los_from_angles(angles_P[0], angles_P[1])
            off = -los_P[2] < math.cos(self._realign)  # measured angle off boresight > realign_deg
            los_N = vec.matvec(quat.to_dcm(q_PN), los_P)
            q_PN = jnp.where(off, navigation.realigned_platform(q_PN, los_N), q_PN)
        cause = jnp.select(
            [~finite, touch, landed, rate_bad, for_bad, div_bad, t >= T.time_limit_s - 1e-9],
            [NUMERICAL, CONTACT, LANDED, RATE, FOR, DIVERGE, TIME],
            RUNNING,
        ).astype(jnp.int32)
        bonus = self._good_landing(cause, m, R.bonus_margin, self.criterion)  # the bonus may ask for a margin
        violation = jnp.isin(cause, jnp.asarray(VIOLATIONS, jnp.int32))
        v_err, s_err = self._truth_shaping(x, seen, params, rel)
        terms = {
            "velocity": R.alpha * jnp.abs(v_err),
            "seeker": R.beta * s_err,
            "effort": R.gamma * jnp.sqrt(jnp.sum(cmd * cmd)),
            "progress": jnp.asarray(R.eta, self.dtype),
            "landing": self._landing_term(bonus, cause, m),
            "violation": jnp.where(violation, R.kappa, 0.0).astype(self.dtype),
        }
        # a non-finite state (only possible from a non-finite input state) must not leak into rewards
        terms = {k: jnp.where(jnp.isfinite(v), v, 0.0) for k, v in terms.items()}
        reward = sum(terms.values())
        terminated = (cause != RUNNING) & (cause != TIME)
        truncated = cause == TIME
        new = EnvState(
            phys=x,
            t=t,
            steps=state.steps + 1,
            q_BN0=state.q_BN0,
            q_PN=q_PN,
            leg=leg,
            prev_meas=meas,
            min_range=jnp.where(
                leg != state.leg,
                vec.norm(params.site_A + params.target_rel_A - x.r_A),
                jnp.minimum(state.min_range, target_range),
            ),
            done=terminated | truncated,
            cause=cause,
        )
        # an episode already over stays as it was
        was = state.done
        new = jax.tree.map(lambda o, n: jnp.where(was, o, n), state, new)
        reward = jnp.where(was, 0.0, reward).astype(self.dtype)
        terms = {k: jnp.where(was, 0.0, v).astype(self.dtype) for k, v in terms.items()}
        m_new = self.metrics(new.phys, params)
        info = {
            "cause": new.cause,
            "good_landing": self._good_landing(new.cause, m_new),
            "good_landing_aim": self._good_landing(new.cause, m_new, criterion="aim"),
            "reward_terms": terms,
            "t_s": new.t,
            **m_new,
        }
        return new, obs, reward, new.done & (new.cause != TIME), new.done & (new.cause == TIME), info

    def _landing_term(self, bonus, cause, m):
        """zeta on a good landing (with the bonus margin), plus, with ``reward.precision_bonus`` > 0,
        that x max(0, 1 - position error / its limit) on any landing (the mode's position metric)."""
        R, T = self.config.reward, self.config.task
        out = jnp.where(bonus, R.zeta, 0.0)
        if R.precision_bonus > 0:
            pos = m[_POSITION_METRIC[self.criterion]]
            grade = jnp.maximum(0.0, 1.0 - pos / T.good_position_m)
            out = out + jnp.where(cause == LANDED, R.precision_bonus * grade, 0.0)
        return out.astype(self.dtype)

    def _good_landing(self, cause, m, margin=1.0, criterion="paper"):
        """Landed (hence no contact) with position, speed and every body rate inside the landing limits
        (each limit x ``margin``: the reward's landing bonus may ask for one, ``reward.bonus_margin``).
        Position: the paper's | |r - r_site| - d | (criterion "paper") or the miss from the aim point
        (criterion "aim")."""
        T = self.config.task
        pos = _POSITION_METRIC[criterion]
        return (
            (cause == LANDED)
            & (m[pos] < margin * T.good_position_m)
            & (m["speed_ms"] < margin * T.good_speed_ms)
            & (m["max_rate_rads"] < margin * T.good_rate_rads)
        )

    def good_landing(self, state: EnvState, params: EpisodeParams, criterion: str = "paper") -> jax.Array:
        """Good landing of a finished episode by a named criterion (:data:`CRITERIA`): ``"paper"``
        as published, | |r - r_site| - d | < 1 m; ``"aim"``, the paper's stated goal,
        |r - (r_site + d n_site)| < 1 m; both with cause ``landed`` (no contact), speed < 0.1 m/s and
        every |w_i| < 0.025 rad/s (the ``task.good_*`` limits)."""
        if criterion not in CRITERIA:
            raise ValueError(f"criterion must be one of {CRITERIA}, got {criterion!r}")
        return self._good_landing(state.cause, self.metrics(state.phys, params), criterion=criterion)
