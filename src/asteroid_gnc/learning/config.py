"""Hyperparameters of the recurrent PPO meta-learner, one frozen dataclass.

Defaults come from the paper first, then the authors' reference code
(``shared/notes/paper-notes.md``), then what trained fastest in wall time on a 2-core machine; the
comment beside each field says which, and why where it departs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass

from .networks import ARCHS, DISTS, policy_sizes


@dataclass(frozen=True)
class PPOConfig:
    """PPO with the clipped objective, KL-servoed clip and truncated BPTT (see ``learning.ppo``)."""

    arch: str = "paper"
    """Policy network: ``paper`` (Table 6), ``compact`` (<= 16k-parameter GRU) or ``mlp`` (no GRU)."""
    preset: str = "paper-train"
    """Environment preset trained on (the paper trains with point-mass gravity)."""
    n_envs: int = 256
    """Episodes run in parallel (the paper: 30 per update; more, shorter rollouts use both cores)."""
    rollout_steps: int = 120
    """Guidance steps per environment per update (episodes continue across updates)."""
    reset_pool: int = 4
    """Fresh episodes drawn at the start of each rollout per running episode, handed to the episodes that
    end during it (``wrappers.AutoReset.step_pooled``; one vectorised draw instead of one per step); 0: draw
    on every step where one ended, as runs trained before this field existed did (same distribution)."""
    bptt_chunk: int = 60
    """Truncated-BPTT length [steps], from hidden states stored in the rollout (reference code: 60)."""
    epochs: int = 4
    """Passes over each batch (reference code: 20; BPTT cost makes fewer, larger-lr passes faster)."""
    minibatches: int = 4
    """Minibatches per epoch, drawn over (episode, chunk) sequences."""
    value_width: int = 0
    """First width n1 of the recurrent value network, obs -> n1 -> GRU round(sqrt(5 n1)) -> 5 -> 2 (Table 6's
    rule); 0: the policy's own first width, i.e. Table 6's value network (130 -> GRU 25) with ``paper`` and
    ``mlp``, and 48 -> GRU 15 (3,659 parameters, 3.8x fewer multiply-adds per step; compact updates 1.27x
    faster, docs/learning.md) with ``compact``. Configs saved before this field existed read as 130, the
    network they trained."""
    lr_policy: float = 3e-4
    """Adam learning rate of the policy network and log-std."""
    lr_value: float = 1e-3
    """Adam learning rate of the value network (reference code ~1.8e-3)."""
    max_grad_norm: float = 1.0
    """Global gradient-norm clip, per network."""
    gamma_shaping: float = 0.95
    """Discount of the shaping reward stream (reference code: 0.95)."""
    gamma_terminal: float = 0.995
    """Discount of the terminal (landing bonus / violation) stream (reference code: 0.995)."""
    advantage: str = "mc"
    """``mc``: discounted return - V as in the paper (bootstrapped where a rollout cuts an episode); ``gae``."""
    gae_lambda: float = 0.95
    """lambda of GAE (used when ``advantage = "gae"``)."""
    kl_target: float = 1e-2
    """Target KL between successive policies; the clip epsilon is servoed toward it. The reference code's
    1e-3 suits its ~3,900 small updates; with ~650 updates in 20 M env-steps, 1e-3 held the policy near
    random for millions of steps (fire fraction 0.50 after 4 M), 1e-2 learned to land (see docs/learning.md)."""
    clip_init: float = 0.2
    """Initial clip epsilon (the reference code starts at 0.1; the servo moves it within a few updates)."""
    clip_min: float = 0.01
    """Lower bound of the servoed clip epsilon."""
    clip_max: float = 0.5
    """Upper bound of the servoed clip epsilon."""
    clip_factor: float = 1.5
    """Clip *= factor when KL < target/2, /= factor when KL > 2 target."""
    kl_stop: float = 4.0
    """Stop the epochs of an update once a minibatch's KL exceeds kl_stop * kl_target."""
    dist: str = "gaussian"
    """Action distribution per thruster: ``gaussian`` (the paper: fire where u ~ N(mu, std^2) > 0, learned
    state-independent std) or ``bernoulli`` (the reference code's two-way softmax: fire with probability
    sigmoid(logit), so each state sets its own randomness). Greedy either way: fire where the output > 0."""
    entropy_coef: float = 0.0
    """Weight c of the entropy term, loss -= c H(pi(.|o)) (nats, summed over thrusters, mean over steps).
    c > 0 rewards exploration; c < 0 rewards decisiveness: with ``dist = "bernoulli"`` it drives each
    state's firing probabilities toward 0 or 1, so that the greedy policy (the paper's test) flies
    like the sampled one. (For the Gaussian it only shrinks the state-independent std.)"""
    init_sharpen: float = 1.0
    """With ``--init-from``: sharpen the loaded policy's action distribution by this factor k >= 1 before
    training (Bernoulli: logits x k, i.e. temperature 1/k; Gaussian: std / k, so P(fire) = Phi(k mu / std)).
    The greedy policy (sign of the output) is unchanged; the sampled one moves toward it, so the next
    stage learns to land with less dithering. 1: off."""
    value_warmup_updates: int = 0
    """Updates at the start of a run in which only the value network learns (the policy network and
    its Adam state held): with ``--init-from`` a policy file, whose value network is fresh, the first
    advantages would otherwise be the returns less an untrained value. 0: off."""
    init_std: float = 1.0
    """Initial exploration standard deviation of the Gaussian (fire where the sample > 0)."""
    std_cap_final: float = 0.0
    """Anneal a cap on the exploration std (0: off): std <= cap(t), cap falling geometrically from
    ``std_cap_start`` to this over ``std_cap_steps`` env-steps of the run. As the cap falls the sampled
    policy approaches the greedy one (mean > 0), so the policy learns to land without dithering."""
    std_cap_start: float = 1.0
    """Cap at the start of the run (see std_cap_final)."""
    std_cap_steps: int = 10_000_000
    """Env-steps over which the cap falls (see std_cap_final)."""
    value_scale: float = 10.0
    """V = value_scale x network output and the value loss is taken on returns / value_scale, so the
    tanh value network works at O(1) (returns here reach -50 .. +10; without it the 5-unit output
    layer needs thousands of Adam steps just to reach the scale, and explained variance stays ~0)."""
    value_coef: float = 1.0
    """Weight of the value loss (separate networks, so it only scales the value gradient)."""
    normalize_obs: bool = True
    """Scale observations by running mean and variance (saved with the policy)."""
    total_env_steps: int = 20_000_000
    """Training budget in guidance steps (a 20 M env-step budget is the target for one policy)."""
    seed: int = 0
    """Seed of initialisation, rollouts and minibatching."""
    devices: int = 0
    """Host devices used data-parallel (0: all local devices; the CLI makes two CPU devices)."""
    checkpoint_every: int = 20
    """Updates between checkpoints (and one at exit)."""
    test_every: int = 25
    """Updates between greedy tests (0: never)."""
    test_preset: str = ""
    """Preset of the periodic greedy test ("": ``paper`` when training on ``paper-train``, else the
    training preset; ellipsoid gravity, as the final Monte Carlo)."""
    test_episodes: int = 256
    """Episodes per periodic greedy test."""
    test_seed: int = 987_654
    """Seed of the periodic test (held out: the final evaluation uses other seeds)."""

    def __post_init__(self):
        def bad(name, why):
            return ValueError(f"ppo.{name} = {getattr(self, name)!r}: {why}")

        def num(v):  # a finite real number; bool and text are not numbers
            if not isinstance(v, (int, float)) or isinstance(v, bool):
                return False
            try:
                return math.isfinite(v)
            except OverflowError:  # an int beyond float range
                return False

        from ..config import PRESETS

        if self.preset not in PRESETS:
            raise bad("preset", f"allowed: {', '.join(PRESETS)}")
        if self.test_preset and self.test_preset not in PRESETS:
            raise bad("test_preset", f"allowed: '' or {', '.join(PRESETS)}")
        if self.arch not in ARCHS:
            raise bad("arch", f"allowed: {', '.join(ARCHS)}")
        if self.dist not in DISTS:
            raise bad("dist", f"allowed: {', '.join(DISTS)}")
        if self.advantage not in ("mc", "gae"):
            raise bad("advantage", "allowed: mc, gae")
        for n in (
            "n_envs",
            "rollout_steps",
            "bptt_chunk",
            "epochs",
            "minibatches",
            "total_env_steps",
            "checkpoint_every",
            "test_episodes",
            "std_cap_steps",
        ):
            v = getattr(self, n)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise bad(n, "must be a positive integer")
        for n in ("test_every", "devices", "seed", "test_seed", "reset_pool", "value_width"):
            v = getattr(self, n)
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise bad(n, "must be a non-negative integer")
        for n in ("seed", "test_seed"):
            if getattr(self, n) > 2**31 - 1:
                raise bad(n, "must be <= 2**31 - 1")
        if not isinstance(self.normalize_obs, bool):
            raise bad("normalize_obs", "expected true or false")
        if self.rollout_steps % self.bptt_chunk:
            raise bad("bptt_chunk", f"must divide rollout_steps = {self.rollout_steps}")
        for n in (
            "lr_policy",
            "lr_value",
            "max_grad_norm",
            "kl_target",
            "clip_init",
            "clip_min",
            "clip_max",
            "init_std",
            "value_coef",
            "value_scale",
            "std_cap_start",
        ):
            v = getattr(self, n)
            if not (num(v) and v > 0):
                raise bad(n, "must be a finite number > 0")
        for n in ("gamma_shaping", "gamma_terminal", "gae_lambda"):
            v = getattr(self, n)
            if not (num(v) and 0 <= v <= 1):
                raise bad(n, "must be in [0, 1]")
        if not num(self.entropy_coef):
            raise bad("entropy_coef", "must be a finite number")
        if not (
            isinstance(self.value_warmup_updates, int)
            and not isinstance(self.value_warmup_updates, bool)
            and self.value_warmup_updates >= 0
        ):
            raise bad("value_warmup_updates", "must be an integer >= 0")
        if not (num(self.init_sharpen) and self.init_sharpen >= 1):
            raise bad("init_sharpen", "must be a finite number >= 1 (1: off)")
        if not (num(self.std_cap_final) and self.std_cap_final >= 0):
            raise bad("std_cap_final", "must be a finite number >= 0 (0: off)")
        if not self.clip_min <= self.clip_init <= self.clip_max:
            raise bad("clip_init", f"must lie in [clip_min, clip_max] = [{self.clip_min}, {self.clip_max}]")
        if not (num(self.clip_factor) and num(self.kl_stop) and self.clip_factor > 1 and self.kl_stop > 1):
            raise ValueError("ppo.clip_factor and ppo.kl_stop must be > 1")

    @property
    def value_width_resolved(self) -> int:
        """n1 of the value network (``value_width``, or the policy's first width where it is 0)."""
        if self.value_width:
            return self.value_width
        return policy_sizes(self.arch, 13, 12)[0][0]

    @property
    def test_preset_resolved(self) -> str:
        if self.test_preset:
            return self.test_preset
        return "paper" if self.preset == "paper-train" else self.preset

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> PPOConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown PPO config fields: {', '.join(sorted(unknown))}")
        if "value_width" not in d:  # saved before the field existed: every run then had Table 6's value net
            d = dict(d, value_width=130)
        return cls(**d)

    def replace(self, **kw) -> PPOConfig:
        names = {f.name for f in dataclasses.fields(self)}
        for k in kw:
            if k not in names:
                raise ValueError(f"unknown PPO config field {k!r}; allowed: {', '.join(sorted(names))}")
        return dataclasses.replace(self, **kw)


def config_hash(d: dict) -> str:
    """Short SHA-256 of a JSON-serialisable config (sorted keys)."""
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


def field_names() -> list[str]:
    return [f.name for f in dataclasses.fields(PPOConfig)]
