"""Trained recurrent policies: policy files (``.npz`` + ``.json``) and the harness interface.

A policy file holds the policy network's arrays under Equinox paths (``l1.weight``, ``gru.weight_ih``,
...), ``log_std``, and the observation normaliser (``obs_count``, ``obs_mean``, ``obs_m2``), plus
metadata (architecture, action distribution, layer sizes, parameter count, training counters,
machine). Greedy flight: thruster i fires where the network output (Gaussian mean or Bernoulli
logit) is > 0; sampled flight draws from the distribution it was trained with (``dist``).

``load(path_or_name, env)`` accepts a policy file, a training checkpoint (``checkpoint.npz``) or
the name of a shipped policy (``paper``, ``compact``, ... in this folder).
"""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np

from ..learning import checkpoint as ck
from ..learning import normalizer as nz
from ..learning.networks import RecurrentMLP, policy_sizes, sample_action

shipped_path, shipped_names = ck.shipped_path, ck.shipped_names  # re-exported


def _policy_from_checkpoint(path: str):
    arrays, meta = ck.load_arrays(path, kind="checkpoint")
    try:
        return _policy_arrays_of_checkpoint(arrays, meta)
    except (KeyError, IndexError, TypeError, AttributeError) as e:
        raise ck.CheckpointError(f"{path}: checkpoint lacks {e} (or it is malformed)") from None


def _policy_arrays_of_checkpoint(arrays: dict, meta: dict):
    arch = meta["arch"]
    pre = ".params.policy"
    pol = {k[len(pre) :]: v[0] for k, v in arrays.items() if k.startswith(pre)}
    out = {f"policy{k}": v for k, v in pol.items()}
    out["log_std"] = arrays[".params.log_std"][0]
    out["obs_count"] = arrays[".obs_stats.count"][0]
    out["obs_mean"] = arrays[".obs_stats.mean"][0]
    out["obs_m2"] = arrays[".obs_stats.m2"][0]
    n, recurrent = policy_sizes(arch, 13, int(out["log_std"].shape[0])) if arch in ck.ARCHS else (None, None)
    info = {
        "kind": "policy",
        "format_version": meta.get("format_version"),
        "arch": arch,
        "sizes": None if n is None else list(n),
        "recurrent": recurrent,
        "dist": meta["run_config"]["ppo"].get("dist", "gaussian"),
        "obs_dim": 13,
        "act_dim": int(out["log_std"].shape[0]),
        "normalize_obs": bool(meta["run_config"]["ppo"]["normalize_obs"]),
        "updates": meta["updates"],
        "env_steps": meta["env_steps"],
        "env_preset": meta["env_preset"],
        "env_overrides": dict(meta["run_config"].get("env_overrides") or {}),
    }
    return out, info


def read_policy(path: str) -> tuple[RecurrentMLP, nz.RunningStats, dict]:
    """(network, normaliser RunningStats, metadata) from a policy file or a checkpoint, checked."""
    path = ck.resolve_policy(path)
    if not os.path.isfile(path):
        raise ck.CheckpointError(
            f"{path}: no such policy file (shipped policies: {', '.join(shipped_names()) or 'none'})"
        )
    _, meta = ck.load_arrays(path)
    if meta.get("kind") == "checkpoint":
        arrays, meta = _policy_from_checkpoint(path)
    else:
        arrays, meta = ck.load_arrays(path, kind="policy")
    spec, w = ck.check_policy(path, arrays, meta)  # the same check as the NumPy runtime's
    (n1, n2, n3), recurrent, act_dim = spec["sizes"], spec["recurrent"], spec["act_dim"]
    import equinox as eqx

    # shapes only: no initialisation is computed (or compiled) for a network the file overwrites
    template = eqx.filter_eval_shape(
        RecurrentMLP, jax.random.PRNGKey(0), 13, n1, n2, n3, act_dim, jnp.float32, recurrent=recurrent
    )
    params_t, static = eqx.partition(template, lambda x: isinstance(x, jax.ShapeDtypeStruct))
    pol = {k[len("policy") :]: v for k, v in w.items() if k.startswith("policy.")}
    params = ck.arrays_to_tree(pol, params_t, path)
    arrays = w
    stats = nz.RunningStats(
        jnp.asarray(arrays["obs_count"]), jnp.asarray(arrays["obs_mean"]), jnp.asarray(arrays["obs_m2"])
    )
    meta = dict(meta, log_std=np.asarray(arrays["log_std"]).tolist())
    return eqx.combine(params, static), stats, meta


def _training_env(path: str, meta: dict | None = None):
    """(preset config, env_overrides) of the policy's training environment, from its metadata
    (``meta``: the metadata :func:`read_policy` returned, if already read; else read here, NumPy only:
    no JAX array is made before the CLI sets JAX up)."""
    from ..config import make_config

    if meta is None:
        _, meta = ck.load_arrays(ck.resolve_policy(path))
        if meta.get("kind") == "checkpoint":
            meta = {
                "env_overrides": (meta.get("run_config") or {}).get("env_overrides"),
                "env_preset": meta.get("env_preset"),
            }
    over = meta.get("env_overrides") or {}
    if not isinstance(over, dict):
        raise ck.CheckpointError(f"{path}: metadata env_overrides is not a table")
    return make_config(meta.get("env_preset") or "paper"), over


def training_observation(path: str, meta: dict | None = None) -> dict:
    """``{field: value}`` of ``env.OBSERVATION_FIELDS`` in the policy's training environment (its
    metadata's ``env_overrides``, else the defaults). ``meta``: the metadata :func:`read_policy`
    returned, if already read."""
    from ..env import OBSERVATION_FIELDS

    cfg, over = _training_env(path, meta)
    return {f: _field(cfg, f, over.get(f)) for f in OBSERVATION_FIELDS}


def seeker_kind(target: str) -> str:
    """What the policy's seeker channels observe in a task mode: ``"beacon"`` (mode site, the real
    seeker) or ``"virtual"`` (modes aim_point and hover: the same virtual seeker, on another target)."""
    return "beacon" if target == "site" else "virtual"


def training_value(path: str, name: str):
    """The value of config field ``section.field`` in the policy's training environment."""
    cfg, over = _training_env(path)
    return _field(cfg, name, over.get(name))


def _field(cfg, name: str, value=None):
    """``cfg``'s value of ``section.field`` (or ``value`` when given), text kept, numbers as float."""
    sec, f = name.split(".")
    v = getattr(getattr(cfg, sec), f) if value is None else value
    return v if isinstance(v, str) else float(v)


MODES = ("greedy", "sample")


class TrainedPolicy:
    """A trained policy flown through the batched harness interface (init / act).

    ``mode="greedy"``: thruster i fires where the network output (Gaussian mean mu_i or Bernoulli
    logit l_i) is > 0 (the paper's test); ``mode="sample"``: Gaussian, where mu_i + std_i n_i > 0,
    n ~ N(0, 1); Bernoulli, where U(0, 1) < sigmoid(l_i); drawn from the episode's policy key (the
    distribution the policy was trained as; reproducible from the seed).
    """

    def __init__(self, path: str, env=None, mode: str = "greedy"):
        if mode not in MODES:
            raise ValueError(f"policy mode must be one of {MODES}, got {mode!r}")
        self.net, self.obs_stats, self.meta = read_policy(path)
        self.path, self.mode = path, mode
        self.normalize_obs = bool(self.meta.get("normalize_obs", True))
        self.log_std = jnp.asarray(self.meta["log_std"], jnp.float32)
        self.dist = self.meta.get("dist", "gaussian")
        if env is not None:
            want = training_observation(path, self.meta)
            have = {f: _field(env.config, f) for f in want}
            if seeker_kind(want.get("task.target", "site")) == seeker_kind(have.get("task.target", "site")):
                have["task.target"] = want.get("task.target", "site")  # aim_point and hover: the same virtual seeker
            if want != have:
                sets = " ".join(f"--set {k}={v}" for k, v in want.items() if have[k] != v)
                raise ValueError(
                    f"{path}: trained with observation fields {want}, this environment has {have}: the "
                    f"policy would see other observations (fly it with {sets})"
                )
        if env is not None and env.n_thrusters != int(self.meta["act_dim"]):
            raise ValueError(f"{path}: policy has {self.meta['act_dim']} outputs, env has {env.n_thrusters} thrusters")

    def init(self, key: jax.Array, n: int) -> tuple[jax.Array, jax.Array]:
        """Zero hidden states (n, H) (every episode starts fresh) and, for sampling, n keys."""
        return jnp.zeros((n, self.net.hidden_size), jnp.float32), jax.random.split(key, n)

    def init_from_keys(self, keys: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Zero hidden states and each episode's own key (n, 2): sampled episodes then do not depend
        on how the Monte Carlo is batched."""
        return jnp.zeros((keys.shape[0], self.net.hidden_size), jnp.float32), keys

    def act(self, carry: tuple[jax.Array, jax.Array], obs: jax.Array) -> tuple[tuple[jax.Array, jax.Array], jax.Array]:
        """obs (n, 13) -> (carry, thrusters (n, 12) in {0, 1})."""
        h, keys = carry
        o = obs.astype(jnp.float32)
        if self.normalize_obs:
            o = nz.normalize(self.obs_stats, o)
        h, mean = jax.vmap(self.net.step)(h, o, jnp.zeros(o.shape[:1], bool))
        if self.mode == "sample":
            ks = jax.vmap(jax.random.split)(keys)
            keys = ks[:, 0]
            # each episode's draw from its own key: the training distribution (u > 0 means fire)
            mean = jax.vmap(lambda k, m: sample_action(self.dist, k, m, self.log_std))(ks[:, 1], mean)
        return (h, keys), (mean > 0).astype(obs.dtype)
