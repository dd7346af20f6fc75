"""Policies flown by the Monte Carlo harness, all with one batched interface:

    policy.init(key, n) -> carry                 # per-episode internal state (e.g. GRU hidden state)
    policy.act(carry, obs) -> (carry, thrusters)  # obs (n, 13) -> thrusters (n, k) in {0, 1}

``make_policy(name, env)`` builds a registered policy for an environment.
"""

from __future__ import annotations

from functools import partial

from .classical import ClassicalGuidance
from .scripted import NullPolicy, ScriptedSeekerPolicy

REGISTRY = {
    "drdv": partial(ClassicalGuidance, law="drdv", nav="ideal"),
    "drdv-seeker": partial(ClassicalGuidance, law="drdv", nav="seeker"),
    "zemzev": partial(ClassicalGuidance, law="zemzev", nav="ideal"),
    "zemzev-seeker": partial(ClassicalGuidance, law="zemzev", nav="seeker"),
    "scripted": ScriptedSeekerPolicy,
    "null": NullPolicy,
}


def make_policy(name: str, env):
    """A registered policy by name (see ``REGISTRY``)."""
    if name not in REGISTRY:
        raise ValueError(f"unknown policy {name!r}; allowed: {', '.join(sorted(REGISTRY))}")
    return REGISTRY[name](env)
