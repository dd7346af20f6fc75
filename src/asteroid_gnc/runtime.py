"""Flight-style policy runtime: NumPy only (importing this module does not import JAX).

Loads a policy file written by training (``.npz`` + embedded JSON metadata, no pickle) and steps
one spacecraft, one 6 s guidance period at a time::

    rt = PolicyRuntime.load("paper")           # a shipped name or a path to a policy .npz
    rt.reset()                                 # new episode: hidden state = 0
    thrusters = rt.step(obs)                   # obs: the 13 scaled observations -> 12 bools

Observation contract (``asteroid_gnc.env``): theta_u, theta_v [rad]; their rates [rad/s] / 1e-3;
v_error [m/s] / 0.1; t_go [s] / 1000; dq (4, attitude change since the seeker was stabilized);
w (3) [rad/s] / 0.01; in that order. The runtime applies the training normaliser
(o - mean) / sqrt(var + 1e-8), clipped to +-10, then the network
(Linear-tanh, GRU, Linear-tanh, Linear), and fires thruster i where the output_i > 0
(``mode="greedy"``) or, ``mode="sample"`` (the training distribution, from its own seeded
``numpy.random.Generator``): Gaussian policies where output_i + std_i * n_i > 0, n_i ~ N(0, 1);
Bernoulli policies where u_i < sigmoid(output_i), u_i ~ U(0, 1).

The GRU state carries what the policy has inferred about this asteroid, thruster failure and
sensor biases; after a computer restart mid-approach call :meth:`reset` (the policy re-adapts
from scratch, as at the start of an episode) or restore a saved :attr:`hidden`.
"""

from __future__ import annotations

import os

import numpy as np

# NumPy-only module (no JAX): the policy-file format and its error class
from .learning.checkpoint import CheckpointError, check_policy, load_arrays, resolve_policy


def _load(path: str):
    path = resolve_policy(path)
    if not os.path.isfile(path):
        raise CheckpointError(f"{path}: no such policy file")
    arrays, meta = load_arrays(path, kind="policy")
    return path, arrays, meta


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


class PolicyRuntime:
    """One spacecraft's policy: float32 NumPy weights, a hidden state, a step per guidance period."""

    def __init__(self, arrays: dict, meta: dict, mode: str = "greedy", seed: int = 0, name: str = "policy"):
        if mode not in ("greedy", "sample"):
            raise ValueError(f"mode must be 'greedy' or 'sample', got {mode!r}")
        self.meta, self.mode, self.name = meta, mode, name
        spec, w = check_policy(name, arrays, meta)  # the same check as the JAX loader's
        self.dist, recurrent, normalize = spec["dist"], spec["recurrent"], spec["normalize_obs"]
        n2 = spec["sizes"][1]
        self.recurrent = recurrent
        self.w1, self.b1 = w["policy.l1.weight"], w["policy.l1.bias"]
        self.w3, self.b3 = w["policy.l3.weight"], w["policy.l3.bias"]
        self.wo, self.bo = w["policy.out.weight"], w["policy.out.bias"]
        if recurrent:
            self.w_ih, self.w_hh = w["policy.gru.weight_ih"], w["policy.gru.weight_hh"]
            self.b_ih, self.b_n = w["policy.gru.bias"], w["policy.gru.bias_n"]
        else:
            self.w2, self.b2 = w["policy.gru.weight"], w["policy.gru.bias"]
        self.std = np.exp(w["log_std"])
        count = float(w["obs_count"])
        self.obs_mean = np.array(w["obs_mean"], np.float32)  # a copy: zeroed below without normalisation
        m2 = w["obs_m2"]
        var = m2 / max(count, 1.0) if count > 0 else np.ones(13, np.float32)
        self.obs_inv_std = (1.0 / np.sqrt(var + 1e-8)).astype(np.float32)
        if not normalize:
            self.obs_mean[:] = 0.0
            self.obs_inv_std[:] = 1.0
        self.hidden_size = n2
        self.rng = np.random.default_rng(seed)
        self.hidden = np.zeros(n2, np.float32)

    @classmethod
    def load(cls, path: str, mode: str = "greedy", seed: int = 0) -> PolicyRuntime:
        """A policy file path, or a shipped policy name (``paper``, ``compact``, ...)."""
        path, arrays, meta = _load(path)
        return cls(arrays, meta, mode, seed, name=path)

    @property
    def weights_bytes(self) -> int:
        """Bytes of the network's float32 weights and biases (normaliser and log-std excluded)."""
        names = ["w1", "b1", "w3", "b3", "wo", "bo"] + (
            ["w_ih", "w_hh", "b_ih", "b_n"] if self.recurrent else ["w2", "b2"]
        )
        return int(sum(getattr(self, k).nbytes for k in names))

    def reset(self) -> None:
        """Start of an episode (or after a restart): zero hidden state."""
        self.hidden = np.zeros(self.hidden_size, np.float32)

    def mean(self, obs: np.ndarray) -> np.ndarray:
        """Advance the hidden state on one observation; return the Gaussian mean (12,)."""
        o = np.asarray(obs, np.float32)
        if o.shape != (13,) or not np.all(np.isfinite(o)):
            raise ValueError(f"observation must be 13 finite values, got shape {o.shape}")
        o = np.clip((o - self.obs_mean) * self.obs_inv_std, -10.0, 10.0)
        x = np.tanh(self.w1 @ o + self.b1)
        if self.recurrent:
            h = self.hidden
            gi = self.w_ih @ x + self.b_ih
            gh = self.w_hh @ h
            n2 = self.hidden_size
            r = _sigmoid(gi[:n2] + gh[:n2])
            z = _sigmoid(gi[n2 : 2 * n2] + gh[n2 : 2 * n2])
            nn = np.tanh(gi[2 * n2 :] + r * (gh[2 * n2 :] + self.b_n))
            h = nn + z * (h - nn)
            self.hidden = h.astype(np.float32)
            y = self.hidden
        else:
            y = np.tanh(self.w2 @ x + self.b2)
        return self.wo @ np.tanh(self.w3 @ y + self.b3) + self.bo

    def step(self, obs: np.ndarray) -> np.ndarray:
        """One guidance step: obs (13,) -> thruster commands (12,) bool."""
        mu = self.mean(obs)
        if self.mode == "sample" and self.dist == "bernoulli":
            return self.rng.random(mu.shape, dtype=np.float32) < _sigmoid(mu)
        if self.mode == "sample":
            mu = mu + self.std * self.rng.standard_normal(mu.shape).astype(np.float32)
        return mu > 0
