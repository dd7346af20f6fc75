"""What an episode achieves and earns: terminal metrics, good landing by named criteria, the reward.

The reward is the paper's (AAS 19-628, Eq. reward_func, Table 7), each term named
(:data:`REWARD_TERMS`): velocity = alpha |v_error|, seeker = beta ||(theta_u, theta_v)||,
effort = gamma ||cmd||, progress = eta, landing = zeta on a good landing (every limit x
``reward.bonus_margin``), violation = kappa on a constraint violation (:data:`.env.VIOLATIONS`). The
shaping terms use the ground-truth geometry (the critic may see truth; the policy does not).

A good landing has termination cause ``landed`` (so no contact), speed < ``task.good_speed_ms``, every
|w_i| < ``task.good_rate_rads`` and a position error < ``task.good_position_m`` by one of two named
criteria (:data:`CRITERIA`): ``paper`` (as published, Table 8: | |r - r_site| - d |) or ``aim`` (the
paper's stated goal: |r - (r_site + d n_site)|). Each task mode has one criterion
(:func:`criterion_of`), the one its landing bonus and its policy selection use.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .config import EnvConfig
from .measurement import range_offset_m, t_go_v_ref
from .physics import vec
from .physics.dynamics import PhysState
from .scenario import EpisodeParams

#: the terminal metrics of :func:`terminal_metrics`, in the order the packed transport and the CSV use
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
#: landing criteria (:func:`good_landing`): "paper" as published (Table 8's | |r - r_site| - d | < 1 m),
#: "aim" the paper's stated goal (within 1 m of the point d above the site along its outward normal)
CRITERIA = ("paper", "aim")
#: each criterion's position metric
POSITION_METRIC = {"paper": "position_error_m", "aim": "miss_aim_point_m"}
#: each criterion's good-landing key in the step info and the episode results (``..._pct`` in summaries)
GOOD_LANDING_KEY = {"paper": "good_landing", "aim": "good_landing_aim"}
REWARD_TERMS = ("velocity", "seeker", "effort", "progress", "landing", "violation")


def criterion_of(target: str) -> str:
    """The landing criterion of task mode ``target`` (``task.target``): ``"aim"`` in modes
    ``aim_point`` and ``hover`` (in hover both position metrics are the miss from the target
    hovering point, so both criteria agree), ``"paper"`` in mode ``site``."""
    return "aim" if target in ("aim_point", "hover") else "paper"


def terminal_metrics(config: EnvConfig, x: PhysState, params: EpisodeParams) -> dict:
    """The metrics of :data:`METRICS` at state x: position_error_m = | |r - r_site| - d | [m] (the
    paper's "terminal position"), miss_aim_point_m = |r - (r_site + d n_site)| [m], arrival angle
    from the site's local vertical [rad], speed |v_A| [m/s], max |w_i| [rad/s], the signed
    worst-axis body rate [rad/s], fuel m0 - m [kg], range |r - r_site| [m]. In mode hover both
    position metrics are the miss from the target hovering point."""
    hover = config.task.target == "hover"
    d = config.task.target_offset_m
    rel = x.r_A - params.site_A
    dist = vec.norm(rel)
    aim = params.site_A + (params.target_rel_A if hover else d * params.normal_A)
    miss = vec.norm(x.r_A - aim)
    cosang = vec.dot(rel, params.normal_A) / jnp.maximum(dist, 1e-9)
    return {
        "position_error_m": miss if hover else jnp.abs(dist - d),
        "miss_aim_point_m": miss,
        "arrival_angle_rad": jnp.arccos(jnp.clip(cosang, -1.0, 1.0)),
        "speed_ms": vec.norm(x.v_A),
        "max_rate_rads": jnp.max(jnp.abs(x.w_B)),
        "worst_rate_rads": x.w_B[jnp.argmax(jnp.abs(x.w_B))],
        "fuel_kg": params.phys.m0 - x.m,
        "range_m": dist,
    }


def check_criterion(criterion: str) -> str:
    """``criterion`` if it is one of :data:`CRITERIA`; ValueError otherwise."""
    if criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {CRITERIA}, got {criterion!r}")
    return criterion


def good_landing(
    config: EnvConfig, landed: jax.Array, metrics: dict, margin: float = 1.0, criterion: str = "paper"
) -> jax.Array:
    """``landed`` (termination cause ``landed``, hence no contact) with position [m], speed [m/s] and every body rate [rad/s] inside
    the ``task.good_*`` limits, each x ``margin`` (the landing bonus may ask for one,
    ``reward.bonus_margin``). Position: the criterion's metric (:data:`POSITION_METRIC`)."""
    T = config.task
    pos = POSITION_METRIC[criterion]
    return (
        landed
        & (metrics[pos] < margin * T.good_position_m)
        & (metrics["speed_ms"] < margin * T.good_speed_ms)
        & (metrics["max_rate_rads"] < margin * T.good_rate_rads)
    )


def landing_term(config: EnvConfig, bonus: jax.Array, landed: jax.Array, metrics: dict, criterion: str, dtype):
    """The landing reward: zeta where ``bonus`` (a good landing with the bonus margin), plus, with
    ``reward.precision_bonus`` = b > 0, b max(0, 1 - e / ``task.good_position_m``) on any landing,
    e the criterion's position error [m]."""
    R, T = config.reward, config.task
    out = jnp.where(bonus, R.zeta, 0.0)
    if R.precision_bonus > 0:
        pos = metrics[POSITION_METRIC[criterion]]
        grade = jnp.maximum(0.0, 1.0 - pos / T.good_position_m)
        out = out + jnp.where(landed, R.precision_bonus * grade, 0.0)
    return out.astype(dtype)


def truth_shaping(config: EnvConfig, x: PhysState, seen, params: EpisodeParams) -> tuple[jax.Array, jax.Array]:
    """Ground-truth v_error = v_ref - v_c [m/s] and s_error = sqrt(theta_u^2 + theta_v^2) [rad] for
    the shaping rewards: v_c the true closing speed on the target (r_site + ``params.target_rel_A``),
    v_ref from the true range less the range offset (:func:`.measurement.t_go_v_ref`), the angles
    those of ``seen``, the true geometry of the policy's seeker."""
    r_TM = params.site_A + params.target_rel_A - x.r_A
    rng = vec.norm(r_TM)
    v_c = vec.dot(r_TM, x.v_A) / jnp.maximum(rng, 1e-9)
    _, v_ref = t_go_v_ref(config, rng - range_offset_m(config.task), v_c)
    v_err = v_ref - v_c
    s_err = jnp.sqrt(seen.theta_u**2 + seen.theta_v**2)
    return v_err, s_err


def reward_terms(
    config: EnvConfig,
    landed: jax.Array,
    violation: jax.Array,
    metrics: dict,
    cmd: jax.Array,
    x: PhysState,
    seen,
    params: EpisodeParams,
    dtype,
) -> dict:
    """{term: value} of :data:`REWARD_TERMS` for one guidance step that ends ``landed`` or in a
    constraint ``violation`` (bools) with the terminal ``metrics``, the on/off command ``cmd`` and
    the true geometry ``seen`` of the policy's seeker (Eq. reward_func, Table 7). The landing bonus uses the task mode's criterion
    (:func:`criterion_of`); non-finite terms (only from a non-finite input state) are 0."""
    R = config.reward
    criterion = criterion_of(config.task.target)
    bonus = good_landing(config, landed, metrics, R.bonus_margin, criterion)  # the bonus may ask for a margin
    v_err, s_err = truth_shaping(config, x, seen, params)
    terms = {
        "velocity": R.alpha * jnp.abs(v_err),
        "seeker": R.beta * s_err,
        "effort": R.gamma * jnp.sqrt(jnp.sum(cmd * cmd)),
        "progress": jnp.asarray(R.eta, dtype),
        "landing": landing_term(config, bonus, landed, metrics, criterion, dtype),
        "violation": jnp.where(violation, R.kappa, 0.0).astype(dtype),
    }
    return {k: jnp.where(jnp.isfinite(v), v, 0.0) for k, v in terms.items()}
