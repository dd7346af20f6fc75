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
layer 2 a tanh Linear instead of a GRU: the non-recurrent comparison). The value network (used only in
training) is recurrent in every architecture, sized by Table 6's rule from its first width
(``value_sizes``: Table 6's 130 -> GRU 25 -> 5 by default, ``PPOConfig.value_width``), with one output
per reward stream (shaping and terminal, each with its own discount).
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp

from .checkpoint import ARCHS, DISTS, policy_sizes, sizes, value_sizes  # noqa: F401 (the format's, re-exported)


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
        gru = eqx.tree_at(
            lambda g: g.weight_ih, gru, math.sqrt(2.0 / (n1 + n2)) * jax.random.normal(kw1, gru.weight_ih.shape, dtype)
        )
        gru = eqx.tree_at(
            lambda g: g.weight_hh, gru, math.sqrt(2.0 / (2 * n2)) * jax.random.normal(kw2, gru.weight_hh.shape, dtype)
        )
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
        """The same as ``C`` calls of :meth:`step` on each of ``B`` episode chunks at once:
        h0 (B, n2), obs (B, C, n_in), reset (B, C) bool -> outputs (B, C, n_out). The feed-forward
        layers and the GRU's input projection W_ih x + b run over the whole batch of chunks at once;
        only h -> W_hh h and the gates are stepped (:func:`gru_scan`, time-major, with a hand-written
        backward pass), which is what makes truncated BPTT cheap."""
        x = jnp.tanh(jnp.swapaxes(obs, 0, 1) @ self.l1.weight.T + self.l1.bias)  # (C, B, n1)
        if self.recurrent:
            g = self.gru
            H = g.hidden_size
            w_ih, b_ih, w_hh = g.weight_ih, g.bias, g.weight_hh
            a_r, a_z, a_n = (x @ w_ih[k * H : (k + 1) * H].T + b_ih[k * H : (k + 1) * H] for k in range(3))
            y = gru_scan(
                w_hh[:H].T, w_hh[H : 2 * H].T, w_hh[2 * H :].T, g.bias_n, a_r, a_z, a_n, h0, jnp.swapaxes(reset, 0, 1)
            )
        else:
            y = jnp.tanh(x @ self.gru.weight.T + self.gru.bias)
        y = jnp.tanh(y @ self.l3.weight.T + self.l3.bias)
        return jnp.swapaxes(y @ self.out.weight.T + self.out.bias, 0, 1)


def _gru_forward(w_r, w_z, w_n, b_n, a_r, a_z, a_n, h0, reset):
    """Forward scan of :func:`gru_scan` -> (h_t, r_t, z_t, n_t, W_hn h_{t-1} + b_n), each (C, B, H)."""

    def cell(h, inp):
        ar, az, an, r0 = inp
        h = jnp.where(r0[:, None], jnp.zeros_like(h), h)
        hn = h @ w_n + b_n
        r = jax.nn.sigmoid(ar + h @ w_r)
        z = jax.nn.sigmoid(az + h @ w_z)
        n = jnp.tanh(an + r * hn)
        h = n + z * (h - n)
        return h, (h, r, z, n, hn)

    return jax.lax.scan(cell, h0, (a_r, a_z, a_n, reset))[1]


@jax.custom_vjp
def gru_scan(w_r, w_z, w_n, b_n, a_r, a_z, a_n, h0, reset):
    """Run a GRU over a time-major batch of chunks [the torch / Equinox GRU]:

        h <- 0 where reset_t;  r = s(a_r + h W_r),  z = s(a_z + h W_z),
        n = tanh(a_n + r (h W_n + b_n)),  h_t = n + z (h - n)

    w_r, w_z, w_n (H, H) act on the right of h (transposed rows of W_hh); b_n (H,); a_r, a_z, a_n
    (C, B, H) are the input projections W_i. x + b_i. with their biases; h0 (B, H); reset (C, B)
    bool -> h_t (C, B, H). The three gates are separate arrays and the backward pass is written by
    hand (a reverse scan whose body holds only the three h-side matrix products; the weight gradients
    are one matrix product each over all steps after it): XLA on CPU ran the fused-gate scan (one
    (B, 3H) input per step, sliced into the gates) about twice as slow forward, its sigmoid / tanh of
    slices of one per-step array ~7x slower per element (docs/learning.md, "Throughput").
    Equality with autodiff of Equinox's stepped ``GRUCell``: ``tests/learning/test_networks.py``."""
    return _gru_forward(w_r, w_z, w_n, b_n, a_r, a_z, a_n, h0, reset)[0]


def _gru_scan_fwd(w_r, w_z, w_n, b_n, a_r, a_z, a_n, h0, reset):
    hs, r, z, n, hn = _gru_forward(w_r, w_z, w_n, b_n, a_r, a_z, a_n, h0, reset)
    return hs, (w_r, w_z, w_n, h0, hs, r, z, n, hn, reset)


def _gru_scan_bwd(res, d_hs):
    w_r, w_z, w_n, h0, hs, r, z, n, hn, reset = res
    # h_{t-1} as the cell saw it (after the reset), all steps at once
    h_prev = jnp.where(reset[..., None], 0.0, jnp.concatenate([h0[None], hs[:-1]], 0))
    w_rt, w_zt, w_nt = w_r.T, w_z.T, w_n.T

    def cell(d_h, inp):
        d_out, hp, r, z, n, hn, r0 = inp
        d = d_h + d_out  # dL/dh_t
        d_an = d * (1.0 - z) * (1.0 - n * n)  # through n = tanh(a_n + r hn)
        d_az = d * (hp - n) * z * (1.0 - z)  # through z = s(.)
        d_hn = d_an * r
        d_ar = d_an * hn * r * (1.0 - r)  # through r = s(.)
        d_prev = d * z + d_ar @ w_rt + d_az @ w_zt + d_hn @ w_nt
        d_prev = jnp.where(r0[:, None], jnp.zeros_like(d_prev), d_prev)  # the reset cut the dependence
        return d_prev, (d_ar, d_az, d_an, d_hn)

    d_h0, (d_ar, d_az, d_an, d_hn) = jax.lax.scan(
        cell, jnp.zeros_like(h0), (d_hs, h_prev, r, z, n, hn, reset), reverse=True
    )
    outer = lambda a, b: jnp.einsum("tbh,tbk->hk", a, b)  # noqa: E731  sum over steps and batch
    return (
        outer(h_prev, d_ar),
        outer(h_prev, d_az),
        outer(h_prev, d_hn),
        jnp.sum(d_hn, (0, 1)),
        d_ar,
        d_az,
        d_an,
        d_h0,
        None,
    )


gru_scan.defvjp(_gru_scan_fwd, _gru_scan_bwd)


class ActorCritic(eqx.Module):
    """Separate policy and recurrent value networks (Table 6) and the policy's log-std."""

    policy: RecurrentMLP
    value: RecurrentMLP
    log_std: jax.Array

    def __init__(
        self,
        key,
        obs_dim: int = 13,
        act_dim: int = 12,
        init_std: float = 1.0,
        dtype=jnp.float32,
        arch: str = "paper",
        value_outputs: int = 1,
        value_width: int = 130,
    ):
        kp, kv = jax.random.split(key)
        (n1, n2, n3), recurrent = policy_sizes(arch, obs_dim, act_dim)
        self.policy = RecurrentMLP(kp, obs_dim, n1, n2, n3, act_dim, dtype, recurrent=recurrent)
        self.value = RecurrentMLP(kv, obs_dim, *value_sizes(value_width), value_outputs, dtype)
        self.log_std = jnp.full((act_dim,), math.log(init_std), dtype)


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
