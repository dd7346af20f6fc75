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

from . import rollout, scenario
from .env import CAUSES, LANDED, Env
from .navigation import navigation_floor_m
from .outcome import METRICS
from .physics import quaternion as quat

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

    @jax.jit
    def start(index):  # one compiled program (op by op, the draws and the reset compile hundreds)
        kp, kr, kpol, ks = rollout.episode_keys(seed, index)
        params, state, obs = rollout.start(env, kp, kr)
        return params, state, obs, policy_init(policy, kpol), ks

    params, state, obs, pcarry, ks = start(jnp.asarray(episodes, jnp.int32))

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

    @jax.jit
    def run(st, ob, pc):
        (st, _, _, _), hist = rollout.run(env, act, pc, st, ob, params, ks, 0, env.max_steps, record=record)
        return st, hist, jax.vmap(env.good_landing)(st, params)

    state, hist, good = run(state, obs, pcarry)
    hist = {k: np.asarray(v) for k, v in hist.items()}
    good = np.asarray(good)
    out = []
    for j in range(len(episodes)):
        n = int(np.sum(~hist["done_before"][:, j]))
        o = {k: v[:n, j] for k, v in hist.items() if k != "done_before"}
        o["site_A"] = np.asarray(params.site_A[j])
        o["axes_m"] = np.asarray(params.phys.axes_m[j])
        if env.config.asteroid.mesh:  # the body's mesh in A [m], for the 3-D view
            pj = jax.tree.map(lambda a: a[j], params)
            o["mesh_faces_A"] = np.asarray(scenario.mesh_faces_A(env.config, pj))
        o["normal_A"] = np.asarray(params.normal_A[j])
        o["cause"] = CAUSES[int(state.cause[j])]
        o["good_landing"] = bool(good[j])
        o["com0_B"] = np.asarray(params.phys.com0_B[j])
        o["m0_kg"] = float(params.phys.m0[j])
        out.append(o)
    return out


BLOCK_EPISODES = 250  # most episodes in one block of the default plan (a per-device batch)


def block_plan(episodes: int, block: int | None = None) -> tuple[int, int]:
    """(episodes per block, number of blocks) of a Monte Carlo of ``episodes`` episodes.

    A Monte Carlo is flown in fixed-size blocks: block b holds episodes b*B .. b*B+B-1 (the last one
    padded with episodes past the end, flown and dropped), and every block is one batch of the same
    compiled program. So episode i's results are bit-identical whatever runs the blocks: one process
    with any number of devices, or shards on Ray workers (:mod:`.distributed`). By default the block
    count is even (both host devices busy; one block for one episode) and a block holds at most ``BLOCK_EPISODES`` episodes.
    ``block`` fixes B (results are bit-identical for the same seed, episodes and B)."""
    if not (isinstance(episodes, int) and episodes >= 1):
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    if block is None:
        blocks = min(episodes, 2 * math.ceil(episodes / (2 * BLOCK_EPISODES)))
        return math.ceil(episodes / blocks), blocks
    if not (isinstance(block, int) and block >= 1):
        raise ValueError(f"block must be a positive integer, got {block!r}")
    return block, math.ceil(episodes / block)


class BlockRunner:
    """Flies whole blocks of episodes of ``env`` under ``policy`` (see :func:`block_plan`), as many at
    once as the host has JAX devices (``pmap``), each block until all its episodes have ended.

    The compiled programs are built once per runner and reused for every call of :meth:`run`."""

    def __init__(self, env: Env, policy, block: int, chunk: int = 64):
        if not (isinstance(chunk, int) and chunk >= 1):
            raise ValueError(f"chunk must be a positive integer, got {chunk!r}")
        self.env, self.policy, self.block, self.chunk = env, policy, int(block), chunk
        self.devices = jax.local_device_count()

        def start(seed, block_index):
            kp, kr, kpol, ks = rollout.episode_keys(seed, block_index * self.block + jnp.arange(self.block))
            params, state, obs = rollout.start(env, kp, kr)
            return params, state, obs, policy_init(policy, kpol), jnp.zeros(self.block, env.dtype), ks

        def run_chunk(params, state, obs, pcarry, ret, ks, t_start):
            def act(carry, obs, state):
                return policy_act(env, policy, carry, obs, state, params)

            (state, obs, pcarry, ret), _ = rollout.run(env, act, pcarry, state, obs, params, ks, t_start, chunk, ret)
            return state, obs, pcarry, ret, jnp.sum(~state.done)

        self._start = jax.pmap(start, in_axes=(None, 0))
        self._chunk = jax.pmap(run_chunk, in_axes=(0, 0, 0, 0, 0, 0, None))
        self._finish = jax.pmap(partial(_episode_columns, env))

    def run(self, seed: int, blocks: Iterable[int], progress: Progress | None = None, on_block=None) -> dict:
        """Per-episode NumPy arrays (see :func:`monte_carlo`) of the episodes of ``blocks`` of ``seed``,
        block after block in the order given (``len(blocks) * block`` episodes). ``on_block(b, cols,
        wall_s)``, if given, is called for each block as soon as it is flown (its columns, and its
        share of the seconds its group of blocks took)."""
        blocks = [int(b) for b in blocks]
        if not blocks:
            raise ValueError("no blocks to fly")
        d, env = self.devices, self.env
        parts = []
        for r in range(0, len(blocks), d):
            t0 = time.perf_counter()
            group = blocks[r : r + d]
            idx = jnp.asarray(group + [group[-1]] * (d - len(group)), jnp.int32)  # pad: fly one again, drop it
            params, state, obs, pcarry, ret, ks = self._start(seed, idx)
            steps = 0
            while steps < env.max_steps:
                state, obs, pcarry, ret, running = self._chunk(params, state, obs, pcarry, ret, ks, steps)
                steps += self.chunk
                running = int(np.sum(running))
                if progress is not None:
                    progress.update(r // d * env.max_steps + min(steps, env.max_steps), f"running {running}")
                if running == 0:
                    break
            cols = jax.tree.map(np.asarray, self._finish(state, params, ret))
            parts.append({k: v[: len(group)].reshape(-1) for k, v in cols.items()})
            if on_block is not None:
                wall = (time.perf_counter() - t0) / len(group)
                for i, b in enumerate(group):
                    on_block(b, {k: v[i] for k, v in cols.items()}, wall)
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


_RECENT_RUNNERS: list[tuple[Env, object, int, int, BlockRunner]] = []  # the last few, newest last
_RECENT_MAX = 4


def block_runner(env: Env, policy, block: int, chunk: int = 64) -> BlockRunner:
    """The :class:`BlockRunner` of ``env``, ``policy`` (the same objects), ``block`` and ``chunk``:
    one of the last few built is reused, so repeated Monte Carlos of the same simulator and policy
    trace and compile their programs once. The few kept hold their env and policy alive (identity
    is the key); older ones are dropped."""
    for i, (e, p, b, c, runner) in enumerate(_RECENT_RUNNERS):
        if e is env and p is policy and b == int(block) and c == chunk:
            _RECENT_RUNNERS.append(_RECENT_RUNNERS.pop(i))
            return runner
    runner = BlockRunner(env, policy, block, chunk)
    _RECENT_RUNNERS.append((env, policy, int(block), chunk, runner))
    del _RECENT_RUNNERS[:-_RECENT_MAX]
    return runner


def _episode_columns(env: Env, state: EnvState, params: EpisodeParams, ret: jax.Array) -> dict:
    """Per-episode outcome, terminal metrics and sampled parameters of a finished batch."""
    m = jax.vmap(env.metrics)(state.phys, params)
    p = params
    floor = {}
    if env.virtual:  # the virtual seeker's navigation floor, with the platform where it pointed at the end
        dcm_AP = jnp.swapaxes(quat.to_dcm(state.phys.q_AN), -1, -2) @ quat.to_dcm(state.q_PN)
        floor = {
            "param/nav_floor_m": navigation_floor_m(p.att_err_A, p.target_rel_A, p.r_bias, p.a_bias, dcm_AP),
            "param/nav_floor_range_m": navigation_floor_m(p.att_err_A, p.target_rel_A, p.r_bias),
        }
    if state.nav is not None:  # the on-board range-scale estimate at the end (task.range_scale_estimate)
        floor.update(
            {
                "nav/range_scale": state.nav.scale,
                "nav/range_scale_error": state.nav.scale - (1.0 + p.r_bias),
                "nav/failed_thruster": state.nav.failed + 1,
            }
        )
    if env.config.asteroid.mesh:  # which body, its size, and whether its site could be reached
        floor.update(
            {
                "param/shape_index": p.phys.shape_index,
                "param/shape_scale_m": p.phys.shape_scale,
                "param/site_reachable": p.site_reachable,
                "param/site_rejected": p.site_rejected,
            }
        )
    return {
        **floor,
        **m,
        "cause": state.cause,
        "good_landing": jax.vmap(env.good_landing)(state, params),
        "good_landing_aim": jax.vmap(lambda s_, p_: env.good_landing(s_, p_, "aim"))(state, params),
        "steps": state.steps,
        "t_s": state.t,
        "return": ret,
        "param/a_m": p.phys.axes_m[:, 0],
        "param/b_m": p.phys.axes_m[:, 1],
        "param/c_m": p.phys.axes_m[:, 2],
        "param/density_kgm3": p.density,
        "param/mu_m3s2": p.phys.mu,
        "param/spin_rate_rads": p.phys.omega0,
        "param/nutation_rad": p.phys.nutation,
        "param/mass_kg": p.phys.m0,
        "param/fail_thruster": p.fail_index + 1,
        "param/fail_scale": p.fail_scale,
        "param/range_bias": p.r_bias,
        "param/angle_bias": p.a_bias,
        **{f"param/com0_{ax}_m": p.phys.com0_B[:, i] for i, ax in enumerate("xyz")},
        **{f"param/srp_{ax}_ms2": p.phys.srp_N[:, i] for i, ax in enumerate("xyz")},
    }


def finish_results(cols: dict, episodes: int, wall_s: float) -> dict:
    """The first ``episodes`` rows of per-episode columns (blocks merged in order), with ``wall_s``
    and ``env_steps``: the result of :func:`monte_carlo`."""
    out = {k: np.asarray(v)[:episodes] for k, v in cols.items()}
    out["wall_s"] = float(wall_s)
    out["env_steps"] = int(np.sum(out["steps"]))
    return out


def monte_carlo(
    env: Env,
    policy,
    episodes: int,
    seed: int = 0,
    chunk: int = 64,
    progress: bool = True,
    label: str = "evaluate",
    block: int | None = None,
    store=None,
) -> dict:
    """Run ``episodes`` episodes of ``env`` under ``policy``; returns per-episode NumPy arrays.

    Episode i's random draws are determined by (seed, i) alone, whatever the batch. The episodes are
    flown in fixed-size blocks (:func:`block_plan`), so the same seed, episode count and ``block``
    give bit-identical per-episode results on any number of devices or processes (the Ray backend,
    :func:`.distributed.monte_carlo_ray`, flies the same blocks). A repeated call with the same
    ``env`` and ``policy`` objects and block size reuses the compiled programs (:func:`block_runner`). Between plans of different block
    size a trajectory agrees to rounding (XLA's vectorization changes the last bits; in float64
    final positions agree to ~1e-12 m, float32 amplifies it).
    Keys: ``cause`` (index into CAUSES), ``good_landing`` (criterion "paper"), ``good_landing_aim``
    (criterion "aim"; see :meth:`Env.good_landing`), the terminal metrics, ``steps``, ``t_s``,
    ``return``, ``wall_s``, ``env_steps`` and the sampled parameters under ``param/...``.

    ``store``: a :class:`.blockstore.BlockStore` of this run (the caller checks that its identity is
    this run's code and policy: :func:`.blockstore.run_identity`; its configuration, seed, episodes,
    block size and chunk are checked here). The blocks it holds are read, not flown; each block flown
    is written to it as soon as it is done, so a killed run goes on from its last block. Then
    ``wall_s`` is the seconds spent flying every block, in whichever process flew it (each process's
    compilation counted in its first group of blocks), and ``blocks_stored`` the number read back.
    """
    size, nblocks = block_plan(episodes, block)
    t0 = time.perf_counter()
    if store is not None:
        store.check_run(env.config.to_dict(), seed, episodes, size, chunk)
    runner = block_runner(env, policy, size, chunk)
    done = {} if store is None else {b: c for b in range(nblocks) if (c := store.load(b)) is not None}
    todo = [b for b in range(nblocks) if b not in done]
    flown = {}

    def keep(b, cols, wall_s):
        flown[b] = dict(cols, _wall_s=np.asarray(wall_s))
        if store is not None:
            store.save(b, cols, wall_s)

    if todo:
        bar = Progress(math.ceil(len(todo) / runner.devices) * env.max_steps, label, progress)
        runner.run(seed, todo, bar, on_block=keep)
        bar.close()
    parts = [done.get(b, flown.get(b)) for b in range(nblocks)]
    schema = {k: v.dtype for k, v in parts[0].items()}
    for b, p in enumerate(parts):
        if {k: v.dtype for k, v in p.items()} != schema:
            raise ValueError(
                f"block {b} of {'the store' if store is None else store.path} has other columns than block 0"
            )
    cols = {k: np.concatenate([p[k] for p in parts]) for k in parts[0] if k != "_wall_s"}
    wall = time.perf_counter() - t0 if store is None else sum(float(p["_wall_s"]) for p in parts)
    out = dict(finish_results(cols, episodes, wall), landing_limits=landing_limits(env.config))
    if store is not None:
        out["blocks_stored"] = len(done)
    return out


def landing_limits(cfg) -> tuple:
    """(position [m], speed [m/s], rate [rad/s]) landing limits of a config (``task.good_*``)."""
    T = cfg.task
    return (float(T.good_position_m), float(T.good_speed_ms), float(T.good_rate_rads))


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
    """Column names of the per-episode table (outcome first, then the sampled parameters, then what
    the on-board range-scale estimate ended with, where it flew: ``nav/range_scale``, its error
    against the drawn 1 + b, and the thruster it held failed, 1-based, 0 for none)."""
    return (
        ["episode", "cause", "good_landing", "good_landing_aim", "steps", "t_s", "return"]
        + list(METRICS)
        + sorted(k for k in results if k.startswith("param/"))
        + sorted(k for k in results if k.startswith("nav/"))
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


#: why an episode failed a criterion, each failure counted once, in this order: the termination
#: cause when it did not land, else the first landing limit it broke (rate, speed, position)
FAILURES = ("contact", "rate_limit", "field_of_regard", "range_divergence", "numerical", "time_limit",
            "landed_rate", "landed_speed", "position")  # fmt: skip


def failure_causes(results: dict, criterion: str = "aim", limits: tuple = (1.0, 0.1, 0.025)) -> dict:
    """{failure: episodes} of the episodes that are not good landings by ``criterion`` ("aim" or
    "paper"), each named once (:data:`FAILURES`): an episode that did not land by its termination
    cause; a landed one by the first limit it broke of rate (every |w_i| < ``limits[2]`` rad/s), speed
    (< ``limits[1]`` m/s) and position (< ``limits[0]`` m by the criterion's metric)."""
    cause = np.asarray(results["cause"])
    good = np.asarray(results["good_landing_aim" if criterion == "aim" else "good_landing"], bool)
    pos = np.asarray(results["miss_aim_point_m" if criterion == "aim" else "position_error_m"])
    landed = cause == LANDED
    out = {}
    for c in FAILURES[:6]:
        k = int(np.sum(~good & (cause == CAUSES.index(c))))
        if k:
            out[c] = k
    rate = landed & ~good & (np.abs(np.asarray(results["worst_rate_rads"])) >= limits[2])
    speed = landed & ~good & ~rate & (np.asarray(results["speed_ms"]) >= limits[1])
    position = landed & ~good & ~rate & ~speed & (pos >= limits[0])
    for c, m in (("landed_rate", rate), ("landed_speed", speed), ("position", position)):
        if m.any():
            out[c] = int(m.sum())
    return out


def summarize(results: dict, limits: tuple | None = None, thrust_feasible=None) -> dict:
    """The paper's Table 8 statistics (over landed episodes), honest metrics, causes, Wilson CI.

    ``failures_aim`` / ``failures_paper``: why the episodes that are not good landings failed
    (:func:`failure_causes`; ``limits`` = the landing limits position [m], speed [m/s], rate [rad/s],
    default the results' ``landing_limits`` from :func:`monte_carlo`, else the paper's 1 m, 0.1 m/s,
    0.025 rad/s). In the virtual-seeker modes (the results carry ``param/nav_floor_m``) also
    ``floor_feasible_pct``, the share of episodes whose navigation floor is under the position limit,
    and ``good_landing_aim_of_feasible_pct`` (with ``..._ci95``), the good-landing rate by criterion
    aim among those episodes. ``thrust_feasible``: a per-episode bool array from
    :func:`.approach.thrust_feasibility` (same episodes); with it, also ``thrust_feasible_pct`` and
    ``good_landing_aim_of_thrust_feasible_pct`` (+ ``_ci95``), among the episodes feasible by both the
    navigation floor and the thrust (mode site: by the thrust alone, criterion paper)."""
    if limits is None:
        limits = tuple(results.get("landing_limits", (1.0, 0.1, 0.025)))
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
        "failures_aim": failure_causes(results, "aim", limits),
        "failures_paper": failure_causes(results, "paper", limits),
        **_floor_summary(results, limits[0]),
        **_thrust_summary(results, limits[0], thrust_feasible),
    }


def _thrust_summary(results: dict, position_limit_m: float, thrust_feasible) -> dict:
    if thrust_feasible is None:
        return {}
    ok = np.asarray(thrust_feasible, bool)
    if ok.shape != np.asarray(results["cause"]).shape:
        raise ValueError(f"thrust_feasible has shape {ok.shape}, the results {np.asarray(results['cause']).shape}")
    virtual = "param/nav_floor_m" in results
    both = ok & (np.asarray(results["param/nav_floor_m"]) < position_limit_m) if virtual else ok
    good = np.asarray(results["good_landing_aim" if virtual else "good_landing"], bool)
    n, k = int(both.sum()), int(np.sum(good & both))
    lo, hi = wilson_interval(k, n)
    return {
        "thrust_feasible_pct": 100.0 * ok.mean(),
        "feasible_episodes": n,
        "good_landing_aim_of_thrust_feasible_pct": 100.0 * k / n if n else float("nan"),
        "good_landing_aim_of_thrust_feasible_ci95": [100.0 * lo, 100.0 * hi],
    }


def _site_summary(results: dict) -> dict:
    """Mesh bodies: ``site_unreachable_episodes`` (every candidate site unreachable, physics.mesh) and
    ``site_rejected_pct``, the share of area-uniform candidates rejected as unreachable (an estimate of
    the share of the surface a lander cannot reach)."""
    if "param/site_reachable" not in results:
        return {}
    ok = np.asarray(results["param/site_reachable"], bool)
    rej = np.asarray(results["param/site_rejected"], np.int64)
    draws = int(rej.sum() + ok.sum())
    return {
        "site_unreachable_episodes": int((~ok).sum()),
        "site_rejected_pct": 100.0 * float(rej.sum()) / max(draws, 1),
    }


def _floor_summary(results: dict, position_limit_m: float) -> dict:
    if "param/nav_floor_m" not in results:
        return {}
    feasible = np.asarray(results["param/nav_floor_m"]) < position_limit_m
    if "param/site_reachable" in results:  # a site no lander can reach is not feasible either
        feasible = feasible & np.asarray(results["param/site_reachable"], bool)
    nf = int(feasible.sum())
    k = int(np.sum(np.asarray(results["good_landing_aim"], bool) & feasible))
    lo, hi = wilson_interval(k, nf)
    return {
        **_site_summary(results),
        "floor_feasible_pct": 100.0 * nf / feasible.size,
        "floor_feasible_episodes": nf,
        "good_landing_aim_of_feasible_pct": 100.0 * k / nf if nf else float("nan"),
        "good_landing_aim_of_feasible_ci95": [100.0 * lo, 100.0 * hi],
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
    if "floor_feasible_pct" in s:
        lo, hi = s["good_landing_aim_of_feasible_ci95"]
        lines.append(
            f"{'Good Landing, aim, of feasible (%)':34s} {s['good_landing_aim_of_feasible_pct']:10.2f}   "
            f"95% CI [{lo:.2f}, {hi:.2f}]   (navigation floor < 1 m in {s['floor_feasible_pct']:.2f} %)"
        )
    if "thrust_feasible_pct" in s:
        lo, hi = s["good_landing_aim_of_thrust_feasible_ci95"]
        among = "; among the floor-feasible too, criterion aim" if "floor_feasible_pct" in s else ", criterion paper"
        lines.append(
            f"{'Good Landing, thrust-feasible (%)':34s} {s['good_landing_aim_of_thrust_feasible_pct']:10.2f}   "
            f"95% CI [{lo:.2f}, {hi:.2f}]   (thrust-feasible {s['thrust_feasible_pct']:.2f} %{among})"
        )
    if "site_rejected_pct" in s:
        lines.append(
            f"Sites: {s['site_rejected_pct']:.2f} % of the area-uniform candidates unreachable (rejected, redrawn); "
            f"{s['site_unreachable_episodes']} episodes with no reachable candidate (counted infeasible)"
        )
    lines.append("Termination causes: " + ", ".join(f"{c} {k}" for c, k in s["causes"].items()))
    if "failures_aim" in s:
        lines.append("Failures, aim: " + (", ".join(f"{c} {k}" for c, k in s["failures_aim"].items()) or "none"))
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
