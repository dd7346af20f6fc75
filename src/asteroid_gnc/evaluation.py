"""Monte Carlo evaluation: fly any batched policy through N randomized episodes, all at once.

Every episode runs until it terminates or is truncated; nothing is dropped: an episode that ends
early (constraint violation) or goes non-finite is counted in every denominator and listed by
cause. The batch is split across the host's JAX devices (``pmap``); the CLI makes two CPU devices
so both cores work.
"""

from __future__ import annotations

import math
import sys
import time
from functools import partial
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from . import rollout
from .env import CAUSES, LANDED, METRICS, Env

if TYPE_CHECKING:
    import os
    from collections.abc import Iterable

    from .env import EnvState
    from .scenario import EpisodeParams


class Progress:
    """A one-line progress bar on stderr (no dependency)."""

    def __init__(self, total: int, label: str = "", enabled: bool = True, stream=sys.stderr):
        self.total, self.label, self.enabled, self.stream = total, label, enabled, stream
        self.t0 = time.perf_counter()

    def update(self, done: int, extra: str = "") -> None:
        if not self.enabled:
            return
        frac = done / max(self.total, 1)
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
        el = time.perf_counter() - self.t0
        eta = el / frac - el if frac > 0 else float("nan")
        self.stream.write(f"\r{self.label} [{bar}] {100 * frac:5.1f}% {extra} {el:5.1f}s eta {eta:5.1f}s ")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def _split_devices(tree, d):
    return jax.tree.map(lambda a: a.reshape((d, a.shape[0] // d) + a.shape[1:]), tree)


def _merge_devices(tree):
    return jax.tree.map(lambda a: a.reshape((-1,) + a.shape[2:]), tree)


def policy_act(env: Env, policy, pcarry, obs: jax.Array, state: EnvState, params: EpisodeParams) -> tuple:
    """One batched policy call; privileged policies also get ground truth or raw sensor readings."""
    if getattr(policy, "uses_truth", False):
        return policy.act(pcarry, obs, jax.vmap(env.truth)(state, params))
    if getattr(policy, "uses_sensors", False):
        return policy.act(pcarry, obs, jax.vmap(env.sensed)(state, params))
    return policy.act(pcarry, obs)


def policy_init(policy, keys: jax.Array):
    """Policy carry for a batch from per-episode keys (n, 2): ``init_from_keys(keys)`` where the
    policy has it (its randomness then depends on the episode alone, whatever the batch), else
    ``init(keys[0], n)``."""
    if hasattr(policy, "init_from_keys"):
        return policy.init_from_keys(keys)
    return policy.init(keys[0], keys.shape[0])


def record_episode(env: Env, policy, seed: int = 0, episode: int = 0) -> dict:
    """Fly episode ``episode`` of ``seed`` (the same episode as in :func:`monte_carlo`) and return
    its per-step history as NumPy arrays (truncated at the end of the episode)."""
    return record_episodes(env, policy, seed, [episode])[0]


def record_episodes(env: Env, policy, seed: int = 0, episodes: Iterable[int] = (0,)) -> list[dict]:
    """:func:`record_episode` for several episodes of ``seed`` at once (one compile, one batch)."""
    from .physics import quaternion as quat
    from .sensors import seeker_truth

    episodes = [int(e) for e in episodes]
    kp, kr, kpol, ks = rollout.episode_keys(seed, jnp.asarray(episodes, jnp.int32))
    params, state, obs = rollout.start(env, kp, kr)
    pcarry = policy_init(policy, kpol)

    def record(state, new, obs, act, r, next_obs, info):
        x = new.phys

        def extra(r_A, v_A, q_BN, q_AN, q_BN0, site_A):
            dcm_NB = quat.to_dcm(q_BN)
            tr = seeker_truth(r_A, q_AN, site_A, quat.to_dcm(q_BN0).T)
            v_N = quat.to_dcm(q_AN) @ v_A  # velocity relative to the surface, N components
            zb = dcm_NB[:, 2]
            th = jnp.arccos(jnp.clip(zb @ v_N / jnp.maximum(jnp.linalg.norm(v_N), 1e-12), -1, 1))
            return tr.theta_u, tr.theta_v, th

        tu, tv, theta_bv = jax.vmap(extra)(x.r_A, x.v_A, x.q_BN, x.q_AN, new.q_BN0, params.site_A)
        return {
            "t_s": new.t,
            "r_A": x.r_A,
            "v_A": x.v_A,
            "w_B": x.w_B,
            "q_BN": x.q_BN,
            "theta_u": tu,
            "theta_v": tv,
            "obs": obs,
            "thrust": act,
            "reward": r,
            "theta_bv": theta_bv,
            "done_before": state.done,
            "mass_kg": x.m,
            "q_AN": x.q_AN,
        }

    def act(carry, obs, state):
        return policy_act(env, policy, carry, obs, state, params)

    (state, _, _, _), hist = jax.jit(
        lambda st, ob, pc: rollout.run(env, act, pc, st, ob, params, ks, 0, env.max_steps, record=record)
    )(state, obs, pcarry)
    hist = {k: np.asarray(v) for k, v in hist.items()}
    good = np.asarray(jax.vmap(env.good_landing)(state, params))
    out = []
    for j in range(len(episodes)):
        n = int(np.sum(~hist["done_before"][:, j]))
        o = {k: v[:n, j] for k, v in hist.items() if k != "done_before"}
        o["site_A"] = np.asarray(params.site_A[j])
        o["axes_m"] = np.asarray(params.phys.axes_m[j])
        o["normal_A"] = np.asarray(params.normal_A[j])
        o["cause"] = CAUSES[int(state.cause[j])]
        o["good_landing"] = bool(good[j])
        o["com0_B"] = np.asarray(params.phys.com0_B[j])
        o["m0_kg"] = float(params.phys.m0[j])
        out.append(o)
    return out


def monte_carlo(
    env: Env, policy, episodes: int, seed: int = 0, chunk: int = 64, progress: bool = True, label: str = "evaluate"
) -> dict:
    """Run ``episodes`` episodes of ``env`` under ``policy``; returns per-episode NumPy arrays.

    Episode i's random draws are determined by (seed, i) alone, whatever the batch size or device
    count; its trajectory then agrees across batch sizes to rounding (XLA's vectorization changes
    the last bits; in float64 final positions agree to ~1e-12 m, float32 amplifies it). The same
    seed, episode count and device count give bitwise-identical results.
    Keys: ``cause`` (index into CAUSES), ``good_landing`` (criterion "paper"), ``good_landing_aim``
    (criterion "aim"; see :meth:`Env.good_landing`), the terminal metrics, ``steps``,
    ``return``, ``wall_s``, ``env_steps`` and the sampled parameters under ``param/...``.
    """
    if not (isinstance(episodes, int) and episodes >= 1):
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    d = jax.local_device_count()
    n = int(math.ceil(episodes / d) * d)
    t0 = time.perf_counter()
    kp, kr, kpol, ks = rollout.episode_keys(seed, jnp.arange(n))

    def start(kp, kr, kpol):
        params, state, obs = rollout.start(env, kp, kr)
        return params, state, obs, policy_init(policy, kpol), jnp.zeros(kp.shape[0], env.dtype)

    def run_chunk(params, state, obs, pcarry, ret, ks, t_start):
        def act(carry, obs, state):
            return policy_act(env, policy, carry, obs, state, params)

        (state, obs, pcarry, ret), _ = rollout.run(env, act, pcarry, state, obs, params, ks, t_start, chunk, ret)
        return state, obs, pcarry, ret, jnp.sum(~state.done)

    pstart = jax.pmap(start)
    pchunk = jax.pmap(run_chunk, in_axes=(0, 0, 0, 0, 0, 0, None))
    params, state, obs, pcarry, ret = pstart(*(_split_devices(k, d) for k in (kp, kr, kpol)))
    ks_d = _split_devices(ks, d)
    bar = Progress(env.max_steps, label, progress)
    steps = 0
    while steps < env.max_steps:
        state, obs, pcarry, ret, running = pchunk(params, state, obs, pcarry, ret, ks_d, steps)
        steps += chunk
        running = int(np.sum(running))
        bar.update(min(steps, env.max_steps), f"running {running}/{n}")
        if running == 0:
            break
    bar.close()
    params, state, ret = _merge_devices(params), _merge_devices(state), _merge_devices(ret)
    m = jax.vmap(env.metrics)(state.phys, params)
    good = jax.vmap(env.good_landing)(state, params)
    good_aim = jax.vmap(lambda s_, p_: env.good_landing(s_, p_, "aim"))(state, params)
    wall = time.perf_counter() - t0
    sl = slice(0, episodes)
    out = {k: np.asarray(v)[sl] for k, v in m.items()}
    out.update(
        cause=np.asarray(state.cause)[sl],
        good_landing=np.asarray(good)[sl],
        good_landing_aim=np.asarray(good_aim)[sl],
        steps=np.asarray(state.steps)[sl],
        t_s=np.asarray(state.t)[sl],
        **{"return": np.asarray(ret)[sl]},
    )
    p = params
    out.update(
        {
            "param/a_m": np.asarray(p.phys.axes_m[:, 0])[sl],
            "param/b_m": np.asarray(p.phys.axes_m[:, 1])[sl],
            "param/c_m": np.asarray(p.phys.axes_m[:, 2])[sl],
            "param/density_kgm3": np.asarray(p.density)[sl],
            "param/mu_m3s2": np.asarray(p.phys.mu)[sl],
            "param/spin_rate_rads": np.asarray(p.phys.omega0)[sl],
            "param/nutation_rad": np.asarray(p.phys.nutation)[sl],
            "param/mass_kg": np.asarray(p.phys.m0)[sl],
            "param/fail_thruster": np.asarray(p.fail_index)[sl] + 1,
            "param/fail_scale": np.asarray(p.fail_scale)[sl],
            "param/range_bias": np.asarray(p.r_bias)[sl],
            "param/angle_bias": np.asarray(p.a_bias)[sl],
            **{f"param/com0_{ax}_m": np.asarray(p.phys.com0_B[:, i])[sl] for i, ax in enumerate("xyz")},
            **{f"param/srp_{ax}_ms2": np.asarray(p.phys.srp_N[:, i])[sl] for i, ax in enumerate("xyz")},
        }
    )
    out["wall_s"] = wall
    out["env_steps"] = int(np.sum(out["steps"]))
    return out


def numerics_campaign(
    env: Env, policy, episodes: int, seed: int = 0, max_steps: int | None = None, chunk: int = 64
) -> dict:
    """Fly ``episodes`` episodes (the same episodes as :func:`monte_carlo` for ``seed``) for at most
    ``max_steps`` guidance steps each and count what must never happen, on ``reset`` and on every step
    of a running episode: a physical state with a non-finite entry handed on (``nonfinite_state``; the
    environment keeps the last finite state and ends the episode as ``numerical`` instead), and an
    observation or reward with a non-finite entry (``nonfinite_obs``, ``nonfinite_reward``). Also
    returns ``episodes``, ``env_steps`` (steps of running episodes) and ``causes`` ({cause: episodes};
    ``running`` for those cut at ``max_steps``; ``numerical`` counts the episodes whose propagation
    failed). A robustness check of the simulator over extreme configurations (random thrusters:
    ``make_policy("random", env)``)."""
    if not (isinstance(episodes, int) and episodes >= 1):
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    for name, v in (("max_steps", max_steps), ("chunk", chunk)):
        if v is not None and not (isinstance(v, int) and v >= 1):
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
    horizon = env.max_steps if max_steps is None else min(int(max_steps), env.max_steps)
    kp, kr, kpol, ks = rollout.episode_keys(seed, jnp.arange(episodes))
    bad_rows = lambda x: ~jnp.all(jnp.isfinite(x.reshape(x.shape[0], -1)), axis=-1)  # noqa: E731

    @jax.jit
    def start(kp, kr, kpol):
        params, state, obs = rollout.start(env, kp, kr)
        return params, state, obs, policy_init(policy, kpol), jnp.sum(bad_rows(obs)), jnp.sum(bad_state(state))

    def bad_state(state):  # per episode: any non-finite entry in the physical state
        leaves = [bad_rows(v) for v in jax.tree.leaves(state.phys)]
        return jnp.any(jnp.stack(leaves), axis=0)

    def count(state, new, obs, act, r, next_obs, info):  # per step: only episodes running before it
        live = ~state.done
        return (
            jnp.sum(live & bad_rows(next_obs)),
            jnp.sum(live & ~jnp.isfinite(r)),
            jnp.sum(live & bad_state(new)),
            jnp.sum(live),
        )

    @partial(jax.jit, static_argnums=5)
    def run_chunk(params, state, obs, pcarry, t_start, length):
        def act(carry, obs, state):
            return policy_act(env, policy, carry, obs, state, params)

        (state, obs, pcarry, _), counts = rollout.run(
            env, act, pcarry, state, obs, params, ks, t_start, length, record=count
        )
        return state, obs, pcarry, [jnp.sum(c) for c in counts], jnp.sum(~state.done)

    params, state, obs, pcarry, bad_obs0, bad_state0 = start(kp, kr, kpol)
    names = ("nonfinite_obs", "nonfinite_reward", "nonfinite_state", "env_steps")
    counts = dict(zip(names, (int(bad_obs0), 0, int(bad_state0), 0)))
    t = 0
    while t < horizon:
        length = min(chunk, horizon - t)
        state, obs, pcarry, step_counts, running = run_chunk(params, state, obs, pcarry, t, length)
        for k, c in zip(names, step_counts):
            counts[k] += int(c)
        t += length
        if int(running) == 0:
            break
    cause = np.asarray(state.cause)
    ended = [CAUSES[int(c)] for c in cause]
    return dict(counts, episodes=episodes, causes={c: ended.count(c) for c in sorted(set(ended))})


def per_episode_columns(results: dict) -> list[str]:
    """Column names of the per-episode table (outcome first, then the sampled parameters)."""
    return (
        ["episode", "cause", "good_landing", "good_landing_aim", "steps", "t_s", "return"]
        + list(METRICS)
        + sorted(k for k in results if k.startswith("param/"))
    )


def write_csv(results: dict, path: str | os.PathLike) -> None:
    """One row per episode: outcome, terminal metrics and the episode's sampled parameters. Written
    atomically (a temporary file in the same folder, then renamed over ``path``)."""
    import csv
    import io

    from .learning.checkpoint import atomic_write_bytes

    cols = per_episode_columns(results)
    n = len(results["cause"])
    with io.StringIO(newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for i in range(n):
            row = []
            for c in cols:
                if c == "episode":
                    row.append(i)
                elif c == "cause":
                    row.append(CAUSES[int(results["cause"][i])])
                elif c in ("good_landing", "good_landing_aim"):
                    row.append(int(bool(results[c][i])))
                else:
                    row.append(
                        repr(float(results[c][i]))
                        if np.issubdtype(np.asarray(results[c]).dtype, np.floating)
                        else int(results[c][i])
                    )
            w.writerow(row)
        atomic_write_bytes(str(path), f.getvalue().encode())


def wilson_interval(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """95 % Wilson score interval for a binomial proportion k/n."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    lo = 0.0 if k == 0 else max(0.0, c - h)  # exact bounds at the ends (rounding aside)
    hi = 1.0 if k == n else min(1.0, c + h)
    return (lo, hi)


def _stats(x):
    x = np.asarray(x, float)
    if x.size == 0:
        return {"mean": float("nan"), "std": float("nan"), "max": float("nan"), "n": 0}
    return {"mean": float(np.mean(x)), "std": float(np.std(x)), "max": float(np.max(x)), "n": int(x.size)}


def summarize(results: dict) -> dict:
    """The paper's Table 8 statistics (over landed episodes), honest metrics, causes, Wilson CI."""
    cause = np.asarray(results["cause"])
    n = int(cause.size)
    landed = cause == LANDED
    k = int(np.sum(results["good_landing"]))
    lo, hi = wilson_interval(k, n)
    k_aim = int(np.sum(results["good_landing_aim"]))
    lo_aim, hi_aim = wilson_interval(k_aim, n)
    L = lambda key, s=1.0: _stats(np.asarray(results[key])[landed] * s)  # noqa: E731
    worst = np.asarray(results["worst_rate_rads"])[landed] * 1e3
    rot = _stats(worst)
    if worst.size:
        rot["max"] = float(np.max(np.abs(worst)))
    return {
        "episodes": n,
        "landed": int(landed.sum()),
        "good_landing_pct": 100.0 * k / n,
        "good_landing_ci95": [100.0 * lo, 100.0 * hi],
        "good_landing_aim_pct": 100.0 * k_aim / n,
        "good_landing_aim_ci95": [100.0 * lo_aim, 100.0 * hi_aim],
        "terminal_position_cm": L("position_error_m", 100.0),
        "terminal_velocity_cms": L("speed_ms", 100.0),
        "rotational_velocity_mrads": rot,
        "fuel_kg": L("fuel_kg"),
        "miss_aim_point_cm": L("miss_aim_point_m", 100.0),
        "arrival_angle_deg": L("arrival_angle_rad", 180.0 / math.pi),
        "causes": {c: int(np.sum(cause == i)) for i, c in enumerate(CAUSES) if np.any(cause == i)},
    }


def format_table(s: dict, title: str = "") -> str:
    """Plain-text results table in the layout of the paper's Table 8, with the honest metrics."""
    lines = []
    if title:
        lines.append(title)
    lines.append(f"{'Parameter':34s} {'Mean':>10s} {'Std':>10s} {'Max':>10s}")
    lines.append("-" * 67)
    rows = [
        ("Terminal Position (cm)", "terminal_position_cm"),
        ("Terminal Velocity (cm/s)", "terminal_velocity_cms"),
        ("Rotational Velocity (mrad/s)", "rotational_velocity_mrads"),
        ("Fuel (kg)", "fuel_kg"),
        ("Miss from aim point (cm)", "miss_aim_point_cm"),
        ("Arrival angle (deg)", "arrival_angle_deg"),
    ]
    for name, key in rows:
        st = s[key]
        if st["n"] == 0:
            lines.append(f"{name:34.34s} {'n/a':>10s} {'n/a':>10s} {'n/a':>10s}")
        else:
            lines.append(f"{name:34.34s} {st['mean']:10.3f} {st['std']:10.3f} {st['max']:10.3f}")
    lo, hi = s["good_landing_ci95"]
    lines.append(f"{'Good Landing, paper (%)':34s} {s['good_landing_pct']:10.2f}   95% CI [{lo:.2f}, {hi:.2f}]")
    lo, hi = s["good_landing_aim_ci95"]
    lines.append(f"{'Good Landing, aim (%)':34s} {s['good_landing_aim_pct']:10.2f}   95% CI [{lo:.2f}, {hi:.2f}]")
    lines.append(
        f"(statistics over the {s['landed']} of {s['episodes']} episodes that landed; "
        f"good landing over all {s['episodes']})"
    )
    lines.append("Termination causes: " + ", ".join(f"{c} {k}" for c, k in s["causes"].items()))
    lines.append(
        "Good landing (both: landed without surface contact, speed < 10 cm/s, every rate < 25 mrad/s): "
        "paper = | |r - r_site| - d | < 1 m (Table 8); aim = within 1 m of the point d above the site "
        "(the paper's stated goal)."
    )
    lines.append(
        "Rotational velocity: signed worst-axis body rate (max is of |.|). Miss from aim point: distance "
        "from the point d above the site along its normal; arrival angle: from the site's local vertical."
    )
    return "\n".join(lines)
