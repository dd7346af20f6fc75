"""Recurrent policy and value networks of the paper's Table 6 (Equinox modules).

Both are four-layer networks with tanh hidden layers and a GRU as layer 2:

    policy: obs -> 10*obs_dim (tanh) -> GRU sqrt(n1*n3) -> 10*act_dim (tanh) -> act_dim (linear mean)
    value:  obs -> 10*obs_dim (tanh) -> GRU sqrt(n1*n3) -> 5 (tanh) -> 1 (linear)

plus a learned, state-independent log standard deviation for the diagonal Gaussian policy
(a thruster fires where its sample is > 0; at test time where its mean is > 0); with Bernoulli
thrusters (``DISTS``) the outputs are logits and the log-std is unused. ``sizes(...)``
gives the widths; for obs_dim = 13, act_dim = 12 the policy has 114,517 parameters (+ 12 log-std)
and the value network 13,681. Weights: Xavier-normal, zero biases (the reference code's initialisation).

The hidden state is reset to zero *before* the cell on the step where ``reset`` is true, i.e. on
the first step of an episode (see :meth:`RecurrentMLP.step`).

Architectures (``ARCHS``): ``paper`` (Table 6), ``compact`` (a GRU policy of <= 16,000 parameters,
13 -> 48 -> GRU 40 -> 48 -> 12 = 13,948, the paper's "64 KB" claim) and ``mlp`` (Table 6 widths with
layer 2 a tanh Linear instead of a GRU: the non-recurrent comparison). The value network is the
Table 6 recurrent one in every architecture (it is used only in training) and has one output per
reward stream (shaping and terminal, each with its own discount).
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp


def sizes(obs_dim: int, act_dim: int, value: bool = False) -> tuple[int, int, int]:
    """(n1, n2, n3) of Table 6; n2 = round(sqrt(n1 n3))."""
    n1 = 10 * obs_dim
    n3 = 5 if value else 10 * act_dim
    return n1, int(round(math.sqrt(n1 * n3))), n3


def _xavier_linear(key, n_in, n_out, dtype):
    lin = eqx.nn.Linear(n_in, n_out, key=key, dtype=dtype)
    std = math.sqrt(2.0 / (n_in + n_out))
    w = std * jax.random.normal(key, (n_out, n_in), dtype)
    lin = eqx.tree_at(lambda m: m.weight, lin, w)
    return eqx.tree_at(lambda m: m.bias, lin, jnp.zeros((n_out,), dtype))


class RecurrentMLP(eqx.Module):
    """Linear-tanh -> GRU -> Linear-tanh -> Linear, one time step at a time
    (``recurrent=False``: layer 2 is a tanh Linear and the hidden state is a dummy of size 1)."""

    l1: eqx.nn.Linear
    gru: eqx.Module
    l3: eqx.nn.Linear
    out: eqx.nn.Linear
    recurrent: bool = eqx.field(static=True)

    def __init__(self, key, n_in, n1, n2, n3, n_out, dtype=jnp.float32, recurrent: bool = True):
        k1, k2, k3, k4 = jax.random.split(key, 4)
        self.recurrent = recurrent
        self.l1 = _xavier_linear(k1, n_in, n1, dtype)
        self.l3 = _xavier_linear(k3, n2, n3, dtype)
        self.out = _xavier_linear(k4, n3, n_out, dtype)
        if not recurrent:
            self.gru = _xavier_linear(k2, n1, n2, dtype)
            return
        gru = eqx.nn.GRUCell(n1, n2, key=k2, dtype=dtype)
        kw1, kw2 = jax.random.split(k2)
        gru = eqx.tree_at(lambda g: g.weight_ih, gru, math.sqrt(2.0 / (n1 + n2)) *
                          jax.random.normal(kw1, gru.weight_ih.shape, dtype))
        gru = eqx.tree_at(lambda g: g.weight_hh, gru, math.sqrt(2.0 / (2 * n2)) *
                          jax.random.normal(kw2, gru.weight_hh.shape, dtype))
        self.gru = gru

    @property
    def hidden_size(self) -> int:
        return self.gru.hidden_size if self.recurrent else 1

    def step(self, h, obs, reset):
        """One step for one episode: h (n2,), obs (n_in,), reset () bool -> (h_new, output)."""
        h = jnp.where(reset, jnp.zeros_like(h), h)
        x = jnp.tanh(self.l1(obs))
        if self.recurrent:
            h = self.gru(x, h)
            y = h
        else:
            y = jnp.tanh(self.gru(x))
        return h, self.out(jnp.tanh(self.l3(y)))

    def sequence(self, h0, obs, reset):
        """The same as ``C`` calls of :meth:`step` on one episode's chunk: h0 (n2,), obs (C, n_in),
        reset (C,) bool -> outputs (C, n_out). The feed-forward layers and the GRU's input projection
        W_ih x + b run over the whole chunk at once; only h -> W_hh h and the gates are stepped (a
        ``lax.scan``), which is what makes truncated BPTT cheap: the GRU update is
        r = s(i_r + W_hr h), z = s(i_z + W_hz h), n = tanh(i_n + r (W_hn h + b_n)), h' = n + z (h - n)."""
        x = jnp.tanh(obs @ self.l1.weight.T + self.l1.bias)
        if self.recurrent:
            g = self.gru
            ig = x @ g.weight_ih.T + g.bias  # (C, 3 n2)

            def cell(h, inp):
                i, r0 = inp
                h = jnp.where(r0, jnp.zeros_like(h), h)
                i_r, i_z, i_n = jnp.split(i, 3)
                h_r, h_z, h_n = jnp.split(g.weight_hh @ h, 3)
                r = jax.nn.sigmoid(i_r + h_r)
                z = jax.nn.sigmoid(i_z + h_z)
                n = jnp.tanh(i_n + r * (h_n + g.bias_n))
                h = n + z * (h - n)
                return h, h

            _, y = jax.lax.scan(cell, h0, (ig, reset))
        else:
            y = jnp.tanh(x @ self.gru.weight.T + self.gru.bias)
        y = jnp.tanh(y @ self.l3.weight.T + self.l3.bias)
        return y @ self.out.weight.T + self.out.bias


ARCHS = ("paper", "compact", "mlp")


def policy_sizes(arch: str, obs_dim: int, act_dim: int) -> tuple[tuple[int, int, int], bool]:
    """((n1, n2, n3), recurrent) of the policy network for an architecture name."""
    if arch == "paper":
        return sizes(obs_dim, act_dim), True
    if arch == "compact":
        return (48, 40, 48), True
    if arch == "mlp":
        return sizes(obs_dim, act_dim), False
    raise ValueError(f"unknown architecture {arch!r}; allowed: {', '.join(ARCHS)}")


class ActorCritic(eqx.Module):
    """Separate policy and recurrent value networks (Table 6) and the policy's log-std."""

    policy: RecurrentMLP
    value: RecurrentMLP
    log_std: jax.Array

    def __init__(self, key, obs_dim: int = 13, act_dim: int = 12, init_std: float = 1.0, dtype=jnp.float32,
                 arch: str = "paper", value_outputs: int = 1):
        kp, kv = jax.random.split(key)
        (n1, n2, n3), recurrent = policy_sizes(arch, obs_dim, act_dim)
        self.policy = RecurrentMLP(kp, obs_dim, n1, n2, n3, act_dim, dtype, recurrent=recurrent)
        self.value = RecurrentMLP(kv, obs_dim, *sizes(obs_dim, act_dim, value=True), value_outputs, dtype)
        self.log_std = jnp.full((act_dim,), math.log(init_std), dtype)

    def initial_state(self, n: int):
        """Zero hidden states for n episodes: (policy (n, n2), value (n, n2v))."""
        dt = self.log_std.dtype
        return (jnp.zeros((n, self.policy.hidden_size), dt), jnp.zeros((n, self.value.hidden_size), dt))


def count_params(module) -> int:
    """Number of trainable scalars."""
    return sum(int(x.size) for x in jax.tree.leaves(eqx.filter(module, eqx.is_inexact_array)))


def gaussian_log_prob(x, mean, log_std):
    """log N(x; mean, diag(exp(log_std)^2)), summed over the last axis."""
    z = (x - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z * z - log_std - 0.5 * math.log(2 * math.pi), axis=-1)


def gaussian_entropy(log_std):
    """Entropy of the diagonal Gaussian: sum(log_std + 0.5 log(2 pi e))."""
    return jnp.sum(log_std + 0.5 * math.log(2 * math.pi * math.e), axis=-1)


DISTS = ("gaussian", "bernoulli")


def bernoulli_log_prob(fire, logits):
    """log P(fire | logits) of independent thrusters, P(fire_i = 1) = sigmoid(logit_i), summed over the
    last axis: sum(f log sigmoid(l) + (1 - f) log sigmoid(-l))."""
    return jnp.sum(fire * jax.nn.log_sigmoid(logits) + (1.0 - fire) * jax.nn.log_sigmoid(-logits), axis=-1)


def bernoulli_entropy(logits):
    """Entropy of the independent Bernoulli thrusters [nats], summed over the last axis:
    -sum(p log p + (1 - p) log(1 - p)), p = sigmoid(l)."""
    p = jax.nn.sigmoid(logits)
    return -jnp.sum(p * jax.nn.log_sigmoid(logits) + (1.0 - p) * jax.nn.log_sigmoid(-logits), axis=-1)


def action_log_prob(dist: str, u, out, log_std):
    """log pi(u | o) for the network output ``out`` (Gaussian mean or Bernoulli logits)."""
    if dist == "bernoulli":
        return bernoulli_log_prob(u, out)
    return gaussian_log_prob(u, out, log_std)


def sample_action(dist: str, key, out, log_std):
    """A draw u from pi(. | o): the Gaussian sample (thruster fires where u > 0) or the Bernoulli
    outcome in {0, 1} (fires where u = 1, stored as 0/1 so that u > 0 means fire in both)."""
    if dist == "bernoulli":
        return (jax.random.uniform(key, out.shape, out.dtype) < jax.nn.sigmoid(out)).astype(out.dtype)
    return out + jnp.exp(log_std) * jax.random.normal(key, out.shape, out.dtype)


def action_entropy(dist: str, out, log_std):
    """Entropy of pi(. | o) [nats], per row."""
    if dist == "bernoulli":
        return bernoulli_entropy(out)
    return jnp.broadcast_to(gaussian_entropy(log_std), out.shape[:-1])
