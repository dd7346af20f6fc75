"""Recurrent PPO meta-learner (paper, "RL Overview" and "Guidance Law Optimization").

One update = one rollout of ``n_envs`` auto-resetting episodes for ``rollout_steps`` guidance steps
(a ``lax.scan`` over a vmapped environment and policy, hidden states stored at every step; episodes
that end take fresh ones from a pool drawn once at the rollout's start, ``reset_pool``), then
``epochs`` passes of minibatched, clipped-objective gradient steps over (episode, chunk)
sequences of ``bptt_chunk`` steps, each re-run from the hidden state stored at its start
(truncated BPTT). Everything in an update is one jitted, ``pmap``-ed function: the episodes are
split across host devices and gradients averaged (``lax.pmean``), so both CPU cores work.

Policy (``dist``): diagonal Gaussian u ~ N(mu(o), diag(std^2)) with a learned state-independent
log-std, a thruster fires where u_i > 0 (greedy: where mu_i > 0); or independent Bernoulli thrusters,
P(fire_i) = sigmoid(l_i(o)) (the reference code's two-way softmax; greedy: where l_i > 0). Objective (Schulman et al. 2017):

    L = -E[min(rho A, clip(rho, 1 - eps, 1 + eps) A)],  rho = pi(u|o) / pi_old(u|o)

with eps servoed after each update toward a target KL, KL ~ 1/2 E[(log pi - log pi_old)^2]
(eps *= 1.5 when KL < target/2, /= 1.5 when KL > 2 target, kept in [0.01, 0.5]); the epochs stop
early once a minibatch's KL exceeds 4 x target (the reference code's servo). Two reward streams
(shaping: velocity, seeker, effort, progress; terminal: landing bonus, violation) each have their
own discount and value output; A = sum over streams of (discounted return - V) as in the paper
(or GAE(lambda)), normalised over the batch. Value loss: 1/2 E[(V - R)^2] summed over streams, with
V = value_scale x network output and the loss taken in units of value_scale; optionally
- entropy_coef x E[H(pi(.|o))].
"""

from __future__ import annotations

from collections import OrderedDict
from typing import TYPE_CHECKING, Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import optax
from jax.flatten_util import ravel_pytree

from .. import rollout
from ..config import make_config
from ..env import CAUSES, LANDED, Env
from ..outcome import GOOD_LANDING_KEY, REWARD_TERMS
from ..overrides import with_overrides
from ..wrappers import AutoReset, Float32Face
from . import normalizer as nz
from .config import PPOConfig
from .networks import ActorCritic, action_entropy, action_log_prob, sample_action
from .returns import discounted_returns, gae

if TYPE_CHECKING:
    from collections.abc import Callable

AXIS = "devices"
_DEFAULT = PPOConfig()
SHAPING_TERMS = ("velocity", "seeker", "effort", "progress")
TERMINAL_TERMS = ("landing", "violation")


class TrainState(NamedTuple):
    """Everything an update needs; every leaf has a leading device axis (params replicated)."""

    params: Any  # array part of the ActorCritic (eqx.partition)
    opt_policy: Any  # Adam state of (policy, log_std)
    opt_value: Any  # Adam state of the value network
    obs_stats: nz.RunningStats
    clip: jax.Array  # () servoed clip epsilon
    key: jax.Array  # per-device PRNG key
    env_carry: Any  # (EnvState, EpisodeParams) of the running episodes
    obs: jax.Array  # (n, 13) raw observation to act on next
    first: jax.Array  # (n,) bool: obs is an episode's first
    h_policy: jax.Array  # (n, H) policy hidden state before the next step
    h_value: jax.Array  # (n, Hv)
    ep_terms: jax.Array  # (n, 6) running per-episode sums of each reward term
    ep_len: jax.Array  # (n,) steps so far in the running episode
    updates: jax.Array  # () int32
    env_steps: jax.Array  # () int32 guidance steps simulated so far (all devices)
    episodes: jax.Array  # () int32 episodes finished so far (all devices)


def _parts(params):
    """(policy part, value part) of the parameter tree for the two optimizers."""
    return (params.policy, params.log_std), params.value


def _join(params, pol_part, val_part):
    return eqx.tree_at(lambda p: (p.policy, p.log_std, p.value), params, (pol_part[0], pol_part[1], val_part))


def _scale_obs(cfg: PPOConfig, stats, obs):
    return nz.normalize(stats, obs) if cfg.normalize_obs else obs


def std_cap(cfg: PPOConfig, env_steps: jax.Array) -> jax.Array:
    """log of the exploration-std cap after ``env_steps`` (+inf when the cap is off)."""
    if cfg.std_cap_final <= 0:
        return jnp.asarray(jnp.inf, jnp.float32)
    frac = jnp.minimum(env_steps.astype(jnp.float32) / cfg.std_cap_steps, 1.0)
    a, b = jnp.log(cfg.std_cap_start), jnp.log(cfg.std_cap_final)
    return (a + (b - a) * frac).astype(jnp.float32)


def _capped(params, log_cap):
    return eqx.tree_at(lambda p: p.log_std, params, jnp.minimum(params.log_std, log_cap))


def _pmean_flat(tree):
    """``lax.pmean`` of a tree of float32 arrays as one all-reduce of their concatenation: the same
    values (an elementwise mean either way), one cross-device exchange instead of one per leaf
    (~17 us each on the 2-device CPU host, ~25 leaves per minibatch)."""
    flat, unravel = ravel_pytree(tree)
    return unravel(jax.lax.pmean(flat, AXIS))


def servo_clip(cfg: PPOConfig, clip: jax.Array, kl: jax.Array) -> jax.Array:
    """The reference code's KL servo: eps * f if KL < target/2, eps / f if KL > 2 target, else eps;
    kept in [clip_min, clip_max]."""
    f = cfg.clip_factor
    clip = jnp.where(kl < 0.5 * cfg.kl_target, clip * f, jnp.where(kl > 2.0 * cfg.kl_target, clip / f, clip))
    return jnp.clip(clip, cfg.clip_min, cfg.clip_max)


@eqx.filter_jit
def _init_model(key, act_dim: int, init_std: float, arch: str, value_width: int) -> ActorCritic:
    """The initial networks, built under one jit: eagerly, each random draw of the initialisation
    compiles on its own (~30 small programs, ~15 s on 2 cores); same draws, values equal to float32
    rounding. One module-level function (the sizes are static arguments), so learners of the same
    architecture share its trace instead of tracing a fresh closure each."""
    return ActorCritic(
        key, obs_dim=13, act_dim=act_dim, init_std=init_std, arch=arch, value_outputs=2, value_width=value_width
    )


def training_sim_dtype(env_cfg) -> str:
    """The simulation dtype training flies ``env_cfg`` in: float32 (noise dominates rounding there), or
    float64 where a component needs it inside (the on-board range-scale estimate, ``range_scale.py``;
    JAX x64 on, the rollout buffers still float32 through ``wrappers.Float32Face``, the policy file
    float32 as always)."""
    return "float64" if env_cfg.task.range_scale_estimate else "float32"


class Learner:
    """Builds the networks, optimizers and the jitted update for one PPO config.

    ``env_overrides``: ``{"field": value}`` applied to the training preset (``--set``).
    """

    def __init__(self, cfg: PPOConfig, env_overrides: dict | None = None):
        self.cfg = cfg
        env_cfg = make_config(cfg.preset)
        if env_overrides:
            env_cfg = with_overrides(env_cfg, env_overrides)
        sim_dtype = training_sim_dtype(env_cfg)
        if env_cfg.sim.dtype != sim_dtype:
            env_cfg = with_overrides(env_cfg, {"sim.dtype": sim_dtype})
        self.env_config = env_cfg
        self.env = Env(env_cfg)
        # episodes back to back in the rollouts; a float64 simulation is seen through float32
        self.auto = AutoReset(self.env) if sim_dtype == "float32" else Float32Face(self.env)
        n_dev = jax.local_device_count()
        self.n_devices = cfg.devices or n_dev
        if self.n_devices > n_dev:
            raise ValueError(f"ppo.devices = {cfg.devices} but only {n_dev} local devices")
        if cfg.n_envs % self.n_devices:
            raise ValueError(f"ppo.n_envs = {cfg.n_envs} must be a multiple of the device count {self.n_devices}")
        self.n_local = cfg.n_envs // self.n_devices
        self.n_seq = self.n_local * (cfg.rollout_steps // cfg.bptt_chunk)
        if self.n_seq % cfg.minibatches:
            raise ValueError(
                f"ppo.minibatches = {cfg.minibatches} must divide the {self.n_seq} sequences per device "
                f"(n_envs / devices x rollout_steps / bptt_chunk)"
            )
        model = _init_model(
            jax.random.PRNGKey(cfg.seed), self.env.n_thrusters, cfg.init_std, cfg.arch, cfg.value_width_resolved
        )
        self.params0, self.static = eqx.partition(model, eqx.is_array)
        self.opt_policy = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(cfg.lr_policy))
        self.opt_value = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(cfg.lr_value))
        self.steps_per_update = cfg.n_envs * cfg.rollout_steps
        devices = jax.local_devices()[: self.n_devices]
        self._p_update = jax.pmap(self._update_local, axis_name=AXIS, devices=devices)
        self._p_init = jax.pmap(self._init_local, axis_name=AXIS, devices=devices)
        self._greedy_tests: dict = {}

    def model(self, params) -> ActorCritic:
        return eqx.combine(params, self.static)

    def greedy_test(self, preset: str, obs_overrides: dict, normalize_obs: bool) -> tuple[Env, Callable]:
        """(test Env, :func:`greedy_test_fn` of this learner's networks on it): float32 episodes of
        ``preset`` with ``obs_overrides`` applied. Kept on the learner (one per test setting), so the
        trainers that share a learner (:func:`shared_learner`) share the jitted test too."""
        key = (preset, _overrides_key(obs_overrides), bool(normalize_obs))
        if key not in self._greedy_tests:
            cfg = with_overrides(make_config(preset), dict(obs_overrides))
            env = Env(with_overrides(cfg, {"sim.dtype": training_sim_dtype(cfg)}))
            self._greedy_tests[key] = (env, greedy_test_fn(env, self.static, normalize_obs))
        return self._greedy_tests[key]

    # ------------------------------------------------------------------ state
    def _init_local(self, key):
        cfg, n = self.cfg, self.n_local
        k_env, k_next = jax.random.split(key)
        env_carry, obs = jax.vmap(self.auto.reset)(jax.random.split(k_env, n))
        pol_part, val_part = _parts(self.params0)
        model = self.model(self.params0)
        return TrainState(
            params=self.params0,
            opt_policy=self.opt_policy.init(pol_part),
            opt_value=self.opt_value.init(val_part),
            obs_stats=nz.init(obs.shape[-1]),
            clip=jnp.asarray(cfg.clip_init, jnp.float32),
            key=k_next,
            env_carry=env_carry,
            obs=obs,
            first=jnp.ones((n,), bool),
            h_policy=jnp.zeros((n, model.policy.hidden_size), jnp.float32),
            h_value=jnp.zeros((n, model.value.hidden_size), jnp.float32),
            ep_terms=jnp.zeros((n, len(REWARD_TERMS)), jnp.float32),
            ep_len=jnp.zeros((n,), jnp.int32),
            updates=jnp.zeros((), jnp.int32),
            env_steps=jnp.zeros((), jnp.int32),
            episodes=jnp.zeros((), jnp.int32),
        )

    def init_state(self) -> TrainState:
        """A fresh training state (networks from ``seed``, episodes drawn from it too)."""
        keys = jax.random.split(jax.random.fold_in(jax.random.PRNGKey(self.cfg.seed), 1), self.n_devices)
        return self._p_init(keys)

    def update(self, ts: TrainState) -> tuple[TrainState, dict]:
        """One PPO update (rollout + epochs) on all devices -> (new state, metrics dict of NumPy scalars).

        The metrics come to the host in one transfer (``jax.device_get``) and are indexed there:
        indexing each replicated device array (``a[0]``) dispatched one small computation per metric,
        ~20 ms of host time per update (7 % of a compact update; docs/learning.md)."""
        ts, metrics = self._p_update(ts)
        return ts, {k: v[0] for k, v in jax.device_get(metrics).items()}

    # ------------------------------------------------------------------ rollout
    def _rollout(self, ts: TrainState, key):
        cfg, auto, n = self.cfg, self.auto, self.n_local
        model = self.model(ts.params)
        step_policy = jax.vmap(model.policy.step)
        step_value = jax.vmap(model.value.step)
        i_shape = [REWARD_TERMS.index(t) for t in SHAPING_TERMS]
        i_term = [REWARD_TERMS.index(t) for t in TERMINAL_TERMS]

        def body(c, k):
            (env_carry, obs, first, h_p, h_v, ep_terms, ep_len), pool = c[:7], c[7:]
            k_act, k_env = jax.random.split(k)
            o_n = _scale_obs(cfg, ts.obs_stats, obs)
            h_p2, mean = step_policy(h_p, o_n, first)
            h_v2, v = step_value(h_v, o_n, first)
            v = cfg.value_scale * v
            u = sample_action(cfg.dist, k_act, mean, model.log_std)
            logp = action_log_prob(cfg.dist, u, mean, model.log_std)
            fire = (u > 0).astype(jnp.float32)
            if pool:
                env_carry, obs2, _, term, trunc, info, pool0 = auto.step_pooled(
                    jax.random.split(k_env, n), env_carry, fire, pool[0]
                )
                pool = (pool0,)
            else:
                env_carry, obs2, _, term, trunc, info = auto.step_batch(jax.random.split(k_env, n), env_carry, fire)
            done = term | trunc
            # V(final observation) bootstraps time-limit ends only: computed on steps that have one
            v_final = jax.lax.cond(
                jnp.any(trunc),
                lambda: (
                    cfg.value_scale
                    * step_value(h_v2, _scale_obs(cfg, ts.obs_stats, info["final_obs"]), jnp.zeros((n,), bool))[1]
                ),
                lambda: jnp.zeros_like(v),
            )
            terms = jnp.stack([info["reward_terms"][t] for t in REWARD_TERMS], -1)
            ep_terms2, ep_len2 = ep_terms + terms, ep_len + 1
            out = {
                "obs_raw": obs,
                "obs": o_n,
                "first": first,
                "u": u,
                "logp": logp,
                "v": v,
                "v_final": v_final,
                "r": jnp.stack([terms[:, i_shape].sum(-1), terms[:, i_term].sum(-1)], -1),
                "done": done,
                "trunc": trunc,
                "h_p": h_p,
                "h_v": h_v,
                "ep_terms": ep_terms2,
                "ep_len": ep_len2,
                "good": info[GOOD_LANDING_KEY[self.env.criterion]],
                "cause": info["cause"],
                "miss": info["position_error_m"],
                "speed": info["speed_ms"],
                "fuel": info["fuel_kg"],
                "fire": jnp.mean(u > 0, -1),
                "entropy": action_entropy(cfg.dist, mean, model.log_std),
            }
            ep_terms2 = jnp.where(done[:, None], 0.0, ep_terms2)
            ep_len2 = jnp.where(done, 0, ep_len2)
            return (env_carry, obs2, done, h_p2, h_v2, ep_terms2, ep_len2) + pool, out

        c0 = (ts.env_carry, ts.obs, ts.first, ts.h_policy, ts.h_value, ts.ep_terms, ts.ep_len)
        if cfg.reset_pool:  # the episodes that end during this rollout start from a pool drawn at once
            key, k_pool = jax.random.split(key)
            c0 = c0 + (auto.draw_pool(k_pool, cfg.reset_pool * n),)
        c, traj = jax.lax.scan(body, c0, jax.random.split(key, cfg.rollout_steps))
        env_carry, obs, first, h_p, h_v, ep_terms, ep_len = c[:7]
        _, v_last = step_value(h_v, _scale_obs(cfg, ts.obs_stats, obs), first)
        v_last = cfg.value_scale * v_last
        ts = ts._replace(
            env_carry=env_carry, obs=obs, first=first, h_policy=h_p, h_value=h_v, ep_terms=ep_terms, ep_len=ep_len
        )
        return ts, traj, v_last

    def advantages(self, traj: dict, v_last: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(advantages (T, n), returns (T, n, 2)) from a rollout, per the config's estimator."""
        cfg = self.cfg
        advs, rets = [], []
        for s, gamma in enumerate((cfg.gamma_shaping, cfg.gamma_terminal)):
            r, v, vf = traj["r"][..., s], traj["v"][..., s], traj["v_final"][..., s]
            if cfg.advantage == "gae":
                a, g = gae(r, v, traj["done"], v_last[:, s], gamma, cfg.gae_lambda, traj["trunc"], vf)
            else:
                g = discounted_returns(r, traj["done"], v_last[:, s], gamma, traj["trunc"], vf)
                a = g - v
            advs.append(a)
            rets.append(g)
        return advs[0] + advs[1], jnp.stack(rets, -1)

    # ------------------------------------------------------------------ loss
    def sequences(self, traj: dict, adv: jax.Array, ret: jax.Array) -> dict:
        """Time-major (T, n, ...) rollout -> (n_seq, C, ...) sequences and their start hidden states."""
        C, T = self.cfg.bptt_chunk, self.cfg.rollout_steps
        K = T // C

        def seq(a):  # (T, n, ...) -> (K * n, C, ...)
            a = a.reshape((K, C) + a.shape[1:])
            a = jnp.swapaxes(a, 1, 2)
            return a.reshape((-1, C) + a.shape[3:])

        data = {k: seq(traj[k]) for k in ("obs", "first", "u", "logp")}
        data["adv"], data["ret"] = seq(adv), seq(ret)
        data["h_p0"] = traj["h_p"][::C].reshape((-1,) + traj["h_p"].shape[2:])
        data["h_v0"] = traj["h_v"][::C].reshape((-1,) + traj["h_v"].shape[2:])
        return data

    def forward_sequences(self, params, data: dict) -> tuple[jax.Array, jax.Array]:
        """Re-run both networks over (B, C) sequences from their stored start states -> (mean, value)."""
        model = self.model(params)
        mean = model.policy.sequence(data["h_p0"], data["obs"], data["first"])
        v = model.value.sequence(data["h_v0"], data["obs"], data["first"])
        return mean, v

    def loss(self, params, data: dict, clip: jax.Array) -> tuple[jax.Array, dict]:
        """Clipped PPO objective + value loss on a minibatch of sequences -> (loss, aux)."""
        mean, v = self.forward_sequences(params, data)
        logp = action_log_prob(self.cfg.dist, data["u"], mean, params.log_std)
        dlogp = logp - data["logp"]
        ratio = jnp.exp(dlogp)
        adv = data["adv"]
        pg = -jnp.mean(jnp.minimum(ratio * adv, jnp.clip(ratio, 1.0 - clip, 1.0 + clip) * adv))
        vloss = 0.5 * jnp.mean(jnp.sum((v - data["ret"] / self.cfg.value_scale) ** 2, -1))
        kl = 0.5 * jnp.mean(dlogp**2)
        clipped = jnp.mean(jnp.abs(ratio - 1.0) > clip)
        loss = pg + self.cfg.value_coef * vloss
        if self.cfg.entropy_coef:
            loss = loss - self.cfg.entropy_coef * jnp.mean(action_entropy(self.cfg.dist, mean, params.log_std))
        return loss, {"pg_loss": pg, "value_loss": vloss, "kl": kl, "clip_frac": clipped}

    # ------------------------------------------------------------------ update
    def _update_local(self, ts: TrainState):
        cfg = self.cfg
        key, k_roll, k_perm = jax.random.split(ts.key, 3)
        log_cap = std_cap(cfg, ts.env_steps)
        ts = ts._replace(key=key, params=_capped(ts.params, log_cap))
        obs_stats = ts.obs_stats
        ts, traj, v_last = self._rollout(ts, k_roll)
        adv, ret = self.advantages(traj, v_last)
        a_mean = jax.lax.pmean(jnp.mean(adv), AXIS)
        a_var = jax.lax.pmean(jnp.mean((adv - a_mean) ** 2), AXIS)
        adv_n = (adv - a_mean) / (jnp.sqrt(a_var) + 1e-8)
        data = self.sequences(traj, adv_n, ret)

        M, B = cfg.minibatches, self.n_seq // cfg.minibatches
        perms = jax.vmap(lambda k: jax.random.permutation(k, self.n_seq))(jax.random.split(k_perm, cfg.epochs))
        idx = perms.reshape(cfg.epochs * M, B)
        grad_fn = jax.value_and_grad(self.loss, has_aux=True)
        kl_stop = cfg.kl_stop * cfg.kl_target

        def mb_step(c, ix):
            params, opt_p, opt_v, stopped = c
            mb = jax.tree.map(lambda a: a[ix], data)
            (_, aux), grads = grad_fn(params, mb, ts.clip)
            grads, aux = _pmean_flat((grads, aux))
            stopped = stopped | (aux["kl"] > kl_stop)
            g_p, g_v = _parts(grads)
            p_p, p_v = _parts(params)
            up_p, opt_p2 = self.opt_policy.update(g_p, opt_p, p_p)
            up_v, opt_v2 = self.opt_value.update(g_v, opt_v, p_v)
            new = _capped(_join(params, optax.apply_updates(p_p, up_p), optax.apply_updates(p_v, up_v)), log_cap)
            keep = lambda a, b: jax.tree.map(lambda x, y: jnp.where(stopped, x, y), a, b)  # noqa: E731
            if cfg.value_warmup_updates:  # the policy held: only the value network learns
                hold = ts.updates < cfg.value_warmup_updates
                held = lambda a, b: jax.tree.map(lambda x, y: jnp.where(hold, x, y), a, b)  # noqa: E731
                new_p, new_v = _parts(new)
                new, opt_p2 = _join(new, held(p_p, new_p), new_v), held(opt_p, opt_p2)
            params, opt_p, opt_v = keep(params, new), keep(opt_p, opt_p2), keep(opt_v, opt_v2)
            return (params, opt_p, opt_v, stopped), dict(aux, applied=~stopped)

        c0 = (ts.params, ts.opt_policy, ts.opt_value, jnp.zeros((), bool))
        (params, opt_p, opt_v, _), mb_aux = jax.lax.scan(mb_step, c0, idx)

        # KL of the whole update on the whole batch, for the servo and the log
        mean_new, _ = self.forward_sequences(params, data)
        dlogp = action_log_prob(cfg.dist, data["u"], mean_new, params.log_std) - data["logp"]
        kl = jax.lax.pmean(0.5 * jnp.mean(dlogp**2), AXIS)
        clip = servo_clip(cfg, ts.clip, kl)

        # observation statistics of this rollout (all devices) for the next one
        x = traj["obs_raw"].reshape(-1, traj["obs_raw"].shape[-1])
        n_b = jax.lax.psum(jnp.asarray(x.shape[0], jnp.float32), AXIS)
        mean_b = jax.lax.psum(jnp.sum(x, 0), AXIS) / n_b
        m2_b = jax.lax.psum(jnp.sum((x - mean_b) ** 2, 0), AXIS)
        obs_stats = nz.merge(obs_stats, n_b, mean_b, m2_b)

        metrics = self._metrics(traj, mb_aux, kl, ts.clip, params, adv, ret)
        n_done = jax.lax.psum(jnp.sum(traj["done"]), AXIS).astype(jnp.int32)
        ts = ts._replace(
            params=params,
            opt_policy=opt_p,
            opt_value=opt_v,
            obs_stats=obs_stats,
            clip=clip,
            updates=ts.updates + 1,
            env_steps=ts.env_steps + self.steps_per_update,
            episodes=ts.episodes + n_done,
        )
        metrics.update(updates=ts.updates, env_steps=ts.env_steps, episodes=ts.episodes, clip_next=clip)
        return ts, metrics

    def _metrics(self, traj, mb_aux, kl, clip, params, adv, ret):
        psum = lambda a: jax.lax.psum(a, AXIS)  # noqa: E731
        done = traj["done"]
        n_done = psum(jnp.sum(done))
        denom = jnp.maximum(n_done, 1)

        def ep_mean(a):
            return psum(jnp.sum(jnp.where(done, a, 0.0))) / denom

        landed = done & (traj["cause"] == LANDED)
        n_landed = psum(jnp.sum(landed))
        m = {
            "episodes_done": n_done,
            "good_landing": ep_mean(traj["good"].astype(jnp.float32)),
            "landed": n_landed / denom,
            "miss_landed_m": psum(jnp.sum(jnp.where(landed, traj["miss"], 0.0))) / jnp.maximum(n_landed, 1),
            "speed_landed_ms": psum(jnp.sum(jnp.where(landed, traj["speed"], 0.0))) / jnp.maximum(n_landed, 1),
            "fuel_landed_kg": psum(jnp.sum(jnp.where(landed, traj["fuel"], 0.0))) / jnp.maximum(n_landed, 1),
            "episode_length": ep_mean(traj["ep_len"].astype(jnp.float32)),
            "episode_return": ep_mean(jnp.sum(traj["ep_terms"], -1)),
            "step_reward": jax.lax.pmean(jnp.mean(jnp.sum(traj["r"], -1)), AXIS),
            "kl": kl,
            "clip": clip,
            "std": jnp.mean(jnp.exp(params.log_std)),
            "fire_fraction": jax.lax.pmean(jnp.mean(traj["fire"]), AXIS),
            "entropy": jax.lax.pmean(jnp.mean(traj["entropy"]), AXIS) / traj["u"].shape[-1],
            "pg_loss": jnp.mean(mb_aux["pg_loss"]),
            "value_loss": jnp.mean(mb_aux["value_loss"]),
            "clip_frac": jnp.mean(mb_aux["clip_frac"]),
            "epochs_done": jnp.mean(mb_aux["applied"]) * self.cfg.epochs,
        }
        ret_ep = jnp.sum(traj["ep_terms"], -1)
        big = jnp.asarray(1e30, jnp.float32)
        m["episode_return_min"] = jax.lax.pmin(jnp.min(jnp.where(done, ret_ep, big)), AXIS)
        m["episode_return_max"] = jax.lax.pmax(jnp.max(jnp.where(done, ret_ep, -big)), AXIS)
        m["episode_return_std"] = jnp.sqrt(jnp.maximum(ep_mean(ret_ep**2) - m["episode_return"] ** 2, 0.0))
        m["miss_landed_max_m"] = jax.lax.pmax(jnp.max(jnp.where(landed, traj["miss"], 0.0)), AXIS)
        m["speed_landed_max_ms"] = jax.lax.pmax(jnp.max(jnp.where(landed, traj["speed"], 0.0)), AXIS)
        for i, t in enumerate(REWARD_TERMS):
            m[f"reward/{t}"] = ep_mean(traj["ep_terms"][..., i])
        for i, c in enumerate(CAUSES[1:], start=1):
            m[f"cause/{c}"] = psum(jnp.sum(done & (traj["cause"] == i)))
        v = traj["v"]
        ev = 1.0 - jnp.var(ret - v) / jnp.maximum(jnp.var(ret), 1e-8)
        m["explained_variance"] = jax.lax.pmean(ev, AXIS)
        return m

    # ------------------------------------------------------------------ export
    def host_params(self, ts: TrainState) -> tuple:
        """(params, obs_stats) of device 0, as used by the greedy policy."""
        first = lambda t: jax.tree.map(lambda a: a[0], t)  # noqa: E731
        return first(ts.params), first(ts.obs_stats)


#: PPOConfig fields a Learner never reads: the training loop's budget, cadences, periodic test and
#: initialisation from another run. Configs that differ only in these have the same learner.
LOOP_FIELDS = (
    "total_env_steps",
    "checkpoint_every",
    "test_every",
    "test_preset",
    "test_episodes",
    "test_seed",
    "init_sharpen",
)
SHARED_LEARNERS = 4  # learners kept by shared_learner
_shared: OrderedDict = OrderedDict()


def _overrides_key(overrides: dict | None) -> tuple:
    """Hashable, type-exact key of an overrides dict (1, 1.0 and True are different settings)."""
    return tuple(sorted((str(k), type(v).__name__, repr(v)) for k, v in (overrides or {}).items()))


def shared_learner(cfg: PPOConfig, env_overrides: dict | None = None) -> Learner:
    """The Learner of ``cfg`` and ``env_overrides``, reused where one of the last
    :data:`SHARED_LEARNERS` built here had the same settings up to :data:`LOOP_FIELDS`.

    A new Learner's first update and ``init_state`` trace its programs and compile them (or load
    them from the persistent compilation cache, which still pays the tracing): tens of seconds
    per learner on 2 cores, where the programs run in a fraction of a second for small runs. The
    training stages of a recipe (a sharpening stage changes only ``init_sharpen`` and the budget), a
    resumed run and a second run of the same config in one process therefore share one learner and
    its traced programs. A Learner holds no mutable state (every update is a pure function of the
    TrainState passed in), so a shared one trains bit-identically to a fresh one. Its ``cfg`` has the
    :data:`LOOP_FIELDS` at their defaults; the trainer keeps its own. The cache holds Python
    objects only: ``jax.clear_caches`` (``compiled.release_if_crowded``) still frees every compiled
    program, which the next call then rebuilds."""
    base = cfg.replace(**{k: getattr(_DEFAULT, k) for k in LOOP_FIELDS})
    key = (_overrides_key(base.to_dict()), _overrides_key(env_overrides))
    if key in _shared:
        _shared.move_to_end(key)
        return _shared[key]
    learner = Learner(base, env_overrides)
    _shared[key] = learner
    while len(_shared) > SHARED_LEARNERS:
        _shared.popitem(last=False)
    return learner


def greedy_test_fn(env: Env, static, normalize_obs: bool = True) -> Callable:
    """jit(f(params, obs_stats, seed, episodes_index)) -> per-episode outcome of the greedy policy
    (fire where the mean > 0) on ``env``; episode i's draws come from fold_in(PRNGKey(seed), i)
    split four ways, exactly as in :func:`asteroid_gnc.evaluation.monte_carlo`."""

    def run(params, obs_stats, seed, index):
        model = eqx.combine(params, static)
        kp, kr, _, ks = rollout.episode_keys(seed, index)
        p, state, obs = rollout.start(env, kp, kr)
        h = jnp.zeros((index.shape[0], model.policy.hidden_size), jnp.float32)
        step_policy = jax.vmap(model.policy.step)

        def act(h, obs, state):
            o = obs.astype(jnp.float32)
            o = nz.normalize(obs_stats, o) if normalize_obs else o
            h, mean = step_policy(h, o, jnp.zeros(o.shape[:1], bool))
            return h, (mean > 0).astype(env.dtype)

        (state, _, _, _), _ = rollout.run(env, act, h, state, obs, p, ks, 0, env.max_steps)
        m = jax.vmap(env.metrics)(state.phys, p)
        return {
            "good_landing": jax.vmap(env.good_landing)(state, p),
            "good_landing_aim": jax.vmap(lambda s_, p_: env.good_landing(s_, p_, "aim"))(state, p),
            "cause": state.cause,
            **m,
        }

    return jax.jit(run)
