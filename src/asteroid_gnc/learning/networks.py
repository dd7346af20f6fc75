"""Recurrent policy and value networks of the paper's Table 6 (Equinox modules).

Both are four-layer networks with tanh hidden layers and a GRU as layer 2:

    policy: obs -> 10*obs_dim (tanh) -> GRU sqrt(n1*n3) -> 10*act_dim (tanh) -> act_dim (linear mean)
    value:  obs -> 10*obs_dim (tanh) -> GRU sqrt(n1*n3) -> 5 (tanh) -> 1 (linear)

plus a learned, state-independent log standard deviation for the diagonal Gaussian policy
(a thruster fires where its sample is > 0; at test time where its mean is > 0). ``sizes(...)``
gives the widths; for obs_dim = 13, act_dim = 12 the policy has 114,517 parameters (+ 12 log-std)
and the value network 13,681. Weights: Xavier-normal, zero biases (the reference code's initialisation).

The hidden state is reset to zero *before* the cell on the step where ``reset`` is true, i.e. on
the first step of an episode (see :meth:`RecurrentMLP.step`).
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
    """Linear-tanh -> GRU -> Linear-tanh -> Linear, one time step at a time."""

    l1: eqx.nn.Linear
    gru: eqx.nn.GRUCell
    l3: eqx.nn.Linear
    out: eqx.nn.Linear

    def __init__(self, key, n_in, n1, n2, n3, n_out, dtype=jnp.float32):
        k1, k2, k3, k4 = jax.random.split(key, 4)
        self.l1 = _xavier_linear(k1, n_in, n1, dtype)
        gru = eqx.nn.GRUCell(n1, n2, key=k2, dtype=dtype)
        kw1, kw2 = jax.random.split(k2)
        gru = eqx.tree_at(lambda g: g.weight_ih, gru, math.sqrt(2.0 / (n1 + n2)) *
                          jax.random.normal(kw1, gru.weight_ih.shape, dtype))
        gru = eqx.tree_at(lambda g: g.weight_hh, gru, math.sqrt(2.0 / (2 * n2)) *
                          jax.random.normal(kw2, gru.weight_hh.shape, dtype))
        self.gru = gru
        self.l3 = _xavier_linear(k3, n2, n3, dtype)
        self.out = _xavier_linear(k4, n3, n_out, dtype)

    @property
    def hidden_size(self) -> int:
        return self.gru.hidden_size

    def step(self, h, obs, reset):
        """One step for one episode: h (n2,), obs (n_in,), reset () bool -> (h_new, output)."""
        h = jnp.where(reset, jnp.zeros_like(h), h)
        h = self.gru(jnp.tanh(self.l1(obs)), h)
        return h, self.out(jnp.tanh(self.l3(h)))


class ActorCritic(eqx.Module):
    """Separate recurrent policy and value networks (Table 6) and the policy's log-std."""

    policy: RecurrentMLP
    value: RecurrentMLP
    log_std: jax.Array

    def __init__(self, key, obs_dim: int = 13, act_dim: int = 12, init_std: float = 1.0, dtype=jnp.float32):
        kp, kv = jax.random.split(key)
        self.policy = RecurrentMLP(kp, obs_dim, *sizes(obs_dim, act_dim), act_dim, dtype)
        self.value = RecurrentMLP(kv, obs_dim, *sizes(obs_dim, act_dim, value=True), 1, dtype)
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
