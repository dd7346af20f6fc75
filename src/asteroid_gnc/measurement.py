"""What the policy's seeker reads in each task mode: the real seeker, the virtual seeker, the platform.

Frames as in :mod:`.sensors` and :mod:`.navigation`: N inertial, A asteroid, P the real seeker's
stabilized platform (the body attitude at the start until a re-alignment), S the frame the policy's
angles and attitude change are taken in (the body attitude at the start, fixed in N, or with
``task.seeker_frame = "asteroid"`` carried along by the asteroid as believed on board).

* Task mode ``site`` (the paper): the policy's seeker is the real one, locked on the beacon at the
  site; its range less the stand-off d.
* Modes ``aim_point`` and ``hover`` (the concept of operations): a virtual seeker locked on the target
  (:func:`.navigation.virtual_seeker`), built from the real seeker's biased, noisy angles and range,
  the platform attitude and the uploaded asteroid attitude; its range is to the target.
* The real seeker's platform is re-aligned on the measured line of sight when the beacon is
  ``task.realign_deg`` off boresight (:func:`realign_platform`).

Each function takes the :class:`.config.EnvConfig` it serves; ground truth enters only through the
simulated measurements, except in the fields named as truth.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import navigation, sensors
from .config import EnvConfig, TaskConfig
from .physics import quaternion as quat
from .physics import vec
from .physics.dynamics import PhysState
from .range_scale import angle_bias_column_N
from .scenario import EpisodeParams

#: task modes whose policy flies the virtual seeker
VIRTUAL_TARGETS = ("aim_point", "hover")
VC_MIN = 1e-3  # closing velocity floor for t_go [m/s]


def is_virtual(task: TaskConfig) -> bool:
    """True where the policy flies the virtual seeker (modes ``aim_point`` and ``hover``)."""
    return task.target in VIRTUAL_TARGETS


def range_offset_m(task: TaskConfig) -> float:
    """What the policy's range r is less than the seeker's [m]: d (mode site, r = range - d) or 0
    (the virtual seeker's range is to the target itself)."""
    return 0.0 if is_virtual(task) else task.target_offset_m


class Measurement(NamedTuple):
    """One reading of the seekers (:func:`measure`)."""

    truth: sensors.SeekerTruth  # the real seeker's true geometry, in P
    angles_P: jax.Array  # (2,) the real seeker's measured (theta_u, theta_v) in P [rad]
    meas: jax.Array  # (3,) the policy's seeker: theta_u, theta_v in S [rad], r = range - range offset [m]
    seen: sensors.SeekerTruth | navigation.VirtualSeeker  # the true geometry of the policy's seeker
    height: jax.Array | None  # on-board height past the target's arrival plane [m] (None in mode site)
    beacon_rel_N: jax.Array | None = None  # (3,) spacecraft relative to the beacon as measured, before any
    #                                        range-scale correction, in N [m] (None in mode site)
    beacon_N: jax.Array | None = None  # (3,) the beacon relative to the asteroid's centre in N, as believed [m]
    angle_bias_N: jax.Array | None = (
        None  # (3,) how the angle bias moves beacon_rel_N (range_scale.angle_bias_column_N)
    )


def measure(
    config: EnvConfig,
    key: jax.Array | None,
    x: PhysState,
    q_BN0: jax.Array,
    q_PN: jax.Array,
    params: EpisodeParams,
    t: jax.Array,
    noise: tuple[jax.Array, jax.Array] | None = None,
    range_scale: jax.Array | None = None,
) -> Measurement:
    """The seekers at state x, time t [s]: the real seeker on the beacon (platform attitude q_PN,
    bias and angle noise drawn from ``key`` or given as the N(0, 1) pair ``noise``) and the policy's.

    Mode site: the policy's seeker is the real one (P = S unless re-aligned), r = range - d. Modes
    aim_point and hover: the virtual seeker on ``params.target_rel_A`` with L_N = o_N + rho C_NP
    lambda_P (o_N = C_NA R(phi) o_A, phi the asteroid knowledge error at t), r = |L|; ``height`` =
    -L_N . (C_NA R(phi) a_A), a_A the arrival plane's normal (``params.arrive_axis_A``): <= 0 on or
    past the plane as believed on board. ``range_scale``: the on-board estimate of the LIDAR's scale
    1 + b (:mod:`.range_scale`), the measured range divided by it (None: 1)."""
    virtual = is_virtual(config.task)
    dcm_SN = quat.to_dcm(q_BN0).T
    dcm_NP = quat.to_dcm(q_PN)
    truth = sensors.seeker_truth(x.r_A, x.q_AN, params.site_A, dcm_NP.T)
    tu, tv, rng = sensors.measure_seeker(
        key, truth, params.a_bias, params.r_bias, config.sensors.angle_noise_rad, noise
    )
    if not virtual:
        meas = jnp.stack([tu, tv, rng - range_offset_m(config.task)])
        return Measurement(truth, jnp.stack([tu, tv]), meas, truth, None)
    rel = params.target_rel_A
    dcm_NA = quat.to_dcm(x.q_AN)
    phi = navigation.knowledge_error_A(params.att_err_A, params.spin_err, t, x.w_A)
    offset_N = navigation.believed_offset_N(dcm_NA, phi, rel)
    dcm_SN_true = dcm_SN
    if config.task.seeker_frame == "asteroid":  # S turned along by the asteroid since t = 0 (where A = N), as believed
        dcm_SN_true = navigation.asteroid_carried_frame(dcm_SN, dcm_NA)
        dcm_SN = frame_SN(config, q_BN0, x, params, t)
    rng_used = rng if range_scale is None else rng / range_scale
    vs = navigation.virtual_seeker(tu, tv, rng_used, dcm_NP, offset_N, dcm_SN)
    meas = jnp.stack([vs.theta_u, vs.theta_v, vs.range_m - range_offset_m(config.task)])
    true_v = navigation.angles_of(vec.matvec(dcm_NA, params.site_A + rel - x.r_A), dcm_SN_true)
    height = -vec.dot(vs.los_N, navigation.believed_offset_N(dcm_NA, phi, params.arrive_axis_A))
    beacon_rel_N = -rng[..., None] * vec.matvec(dcm_NP, navigation.los_from_angles(tu, tv))
    beacon_N = navigation.believed_offset_N(dcm_NA, phi, params.site_A)
    q_N = angle_bias_column_N(rng, tu, tv, dcm_NP)
    return Measurement(truth, jnp.stack([tu, tv]), meas, true_v, height, beacon_rel_N, beacon_N, q_N)


def believed_beacon_N(config: EnvConfig, x: PhysState, params: EpisodeParams, t: jax.Array) -> jax.Array:
    """The beacon relative to the asteroid's centre in N as believed on board at state x, time t [s]:
    C_NA R(phi) r_site_A (the uploaded attitude with its knowledge error, as :func:`measure`)."""
    dcm_NA = quat.to_dcm(x.q_AN)
    phi = navigation.knowledge_error_A(params.att_err_A, params.spin_err, t, x.w_A)
    return navigation.believed_offset_N(dcm_NA, phi, params.site_A)


def t_go_v_ref(config: EnvConfig, r_adj: jax.Array, v_c: jax.Array) -> tuple[jax.Array, jax.Array]:
    """t_go = r/v_c [s] (Eq. tgo), capped at ``task.time_limit_s`` and set to it for v_c <= 1 mm/s,
    and v_ref = v0 (1 - exp(-t_go/tau)) [m/s] (Eq. vref); r_adj [m] is clipped at 0."""
    R, cap = config.reward, config.task.time_limit_s
    r_adj = jnp.maximum(r_adj, 0.0)
    t_go = jnp.where(v_c > VC_MIN, jnp.minimum(r_adj / jnp.maximum(v_c, VC_MIN), cap), cap)
    return t_go, R.v0_ms * (1.0 - jnp.exp(-t_go / R.tau_s))


def frame_SN(config: EnvConfig, q_BN0: jax.Array, x: PhysState, params: EpisodeParams, t: jax.Array) -> jax.Array:
    """C_SN of the policy's frame S as believed on board: C_BN at the start (q_BN0), or with
    ``task.seeker_frame = "asteroid"`` that frame carried along by the asteroid
    (:func:`.navigation.asteroid_carried_frame`, with the knowledge error phi(t))."""
    dcm_S0N = quat.to_dcm(q_BN0).T
    if config.task.seeker_frame != "asteroid":
        return dcm_S0N
    phi = navigation.knowledge_error_A(params.att_err_A, params.spin_err, t, x.w_A)
    return navigation.asteroid_carried_frame(dcm_S0N, quat.to_dcm(x.q_AN), params.att_err_A, phi)


def attitude_frame_and_change(
    config: EnvConfig, x: PhysState, q_BN0: jax.Array, params: EpisodeParams, t: jax.Array
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(q_S, dq, w): the frame S the attitude is measured from (the attitude at the start, or with
    ``task.seeker_frame = "asteroid"`` that frame carried along by the asteroid as believed on
    board, :func:`frame_SN`), the biased attitude change dq (4,) of the body relative to S and the
    biased body rate (3,) [rad/s] (:func:`.sensors.measure_attitude`)."""
    carried = config.task.seeker_frame == "asteroid"
    q_S = quat.from_dcm(frame_SN(config, q_BN0, x, params, t).T) if carried else q_BN0
    dq, w = sensors.measure_attitude(x.q_BN, q_S, x.w_B, params.q_bias, params.w_bias)
    return q_S, dq, w


def measure_attitude(
    config: EnvConfig, x: PhysState, q_BN0: jax.Array, params: EpisodeParams, t: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Biased attitude change dq (4,) of the body relative to frame S, and biased body rate (3,)
    [rad/s] (:func:`attitude_frame_and_change`), dq of one sign with ``task.seeker_frame =
    "asteroid"`` (scalar >= 0: q and -q are one attitude). The rate stays the inertial body rate."""
    _, dq, w = attitude_frame_and_change(config, x, q_BN0, params, t)
    if config.task.seeker_frame == "asteroid":
        dq = jnp.where(dq[..., :1] < 0, -dq, dq)
    return dq, w


def believed_attitude_BN(
    config: EnvConfig, x: PhysState, q_BN0: jax.Array, params: EpisodeParams, t: jax.Array
) -> jax.Array:
    """The body attitude q_BN as believed on board: q_S (x) dq / |dq| (:func:`attitude_frame_and_change`);
    the true q_BN (up to sign) when the attitude bias is zero."""
    q_S, dq, _ = attitude_frame_and_change(config, x, q_BN0, params, t)
    return quat.multiply(q_S, quat.normalize(dq))


def initial_platform(config: EnvConfig, q_BN0: jax.Array, x0: PhysState, params: EpisodeParams) -> jax.Array:
    """The real seeker's platform attitude q_PN at the start: the body attitude q_BN0, or in mode
    hover turned onto the beacon (:func:`.navigation.realigned_platform`), whose direction need not
    be near the target's."""
    if config.task.target != "hover":
        return q_BN0
    return navigation.realigned_platform(q_BN0, vec.matvec(quat.to_dcm(x0.q_AN), params.site_A - x0.r_A))


def realign_platform(config: EnvConfig, q_PN: jax.Array, angles_P: jax.Array) -> jax.Array:
    """q_PN re-aligned on the measured line of sight lambda_P(theta_u, theta_v) where the beacon is
    more than ``task.realign_deg`` off boresight (-lambda_P,z < cos(realign)); unchanged where it is
    not, and always with ``task.realign_deg = 0`` (the paper's fixed platform)."""
    realign = math.radians(config.task.realign_deg)
    if not realign > 0:
        return q_PN
    los_P = navigation.los_from_angles(angles_P[0], angles_P[1])
    off = -los_P[2] < math.cos(realign)  # measured angle off boresight > realign_deg
    los_N = vec.matvec(quat.to_dcm(q_PN), los_P)
    return jnp.where(off, navigation.realigned_platform(q_PN, los_N), q_PN)
