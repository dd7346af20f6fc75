"""Policies flown by the Monte Carlo harness, all with one batched interface:

    policy.init(key, n) -> carry                 # per-episode internal state (e.g. GRU hidden state)
    policy.act(carry, obs) -> (carry, thrusters)  # obs (n, 13) -> thrusters (n, k) in {0, 1}

``make_policy(name, env)`` builds a registered policy for an environment.
"""

from __future__ import annotations

from functools import partial
from typing import TYPE_CHECKING

from .classical import ClassicalGuidance
from .scripted import NullPolicy, RandomPolicy, ScriptedSeekerPolicy

if TYPE_CHECKING:
    from ..env import Env

REGISTRY = {
    "drdv": partial(ClassicalGuidance, law="drdv", nav="ideal"),
    "drdv-seeker": partial(ClassicalGuidance, law="drdv", nav="seeker"),
    "zemzev": partial(ClassicalGuidance, law="zemzev", nav="ideal"),
    "zemzev-seeker": partial(ClassicalGuidance, law="zemzev", nav="seeker"),
    "scripted": ScriptedSeekerPolicy,
    "null": NullPolicy,
    "random": RandomPolicy,
}


def _from_file(spec: str, env):
    """``path/to/file.py[:factory]``: call ``factory(env)`` (default name ``make_policy``) from a file."""
    import importlib.util
    import os

    path, _, attr = spec.partition(":")
    attr = attr or "make_policy"
    if not os.path.isfile(path):
        raise ValueError(f"policy file {path!r} does not exist")
    mod_spec = importlib.util.spec_from_file_location(f"_asteroid_gnc_policy_{abs(hash(path))}", path)
    mod = importlib.util.module_from_spec(mod_spec)
    mod_spec.loader.exec_module(mod)
    factory = getattr(mod, attr, None)
    if factory is None:
        raise ValueError(f"policy file {path!r} has no {attr!r}")
    pol = factory(env)
    if not (hasattr(pol, "init") and hasattr(pol, "act")):
        raise ValueError(f"{spec!r} did not return a policy with init(key, n) and act(carry, obs)")
    return pol


def policy_file(name: str) -> str | None:
    """The file a policy name points to (``x.npz``, ``file.py[:factory]``, ``sb3:model.zip``), None for
    a registered or shipped name."""
    if name.startswith("sb3:"):
        return name[4:]
    if name.endswith(".npz"):
        return name
    if name.split(":")[0].endswith(".py"):
        return name.split(":")[0]
    return None


def observation_overrides(name: str) -> dict:
    """The observation-model fields (``env.OBSERVATION_FIELDS``) a trained policy was trained with,
    as ``{"reward.v0_ms": ..., ...}`` overrides (the defaults where its training changed none), and for
    a policy of another task mode than ``site`` its training's ``task.realign_deg`` too (the platform
    rule of its mode); ``{}`` for a policy that is not a trained policy file."""
    from .trained import shipped_names, training_observation, training_value

    if name.endswith(".npz") or name in shipped_names():
        out = training_observation(name)
        if out.get("task.target", "site") != "site":
            out["task.realign_deg"] = training_value(name, "task.realign_deg")
        return out
    return {}


def flight_config(policy: str, preset: str = "paper", overrides: dict | None = None):
    """The config ``policy`` flies in: preset ``preset`` with ``overrides`` (qualified field names),
    and, for a trained policy, what it observed in training (:func:`observation_overrides`) where
    ``overrides`` do not set it. A trained policy flies in its own task mode whatever the preset: a
    ``task.target`` override that would give it another seeker raises ValueError."""
    from ..config import make_config
    from ..overrides import with_overrides
    from .trained import seeker_kind

    sets = dict(overrides or {})
    trained = observation_overrides(policy)
    mode = trained.get("task.target")
    if mode and seeker_kind(sets.get("task.target", mode)) != seeker_kind(mode):
        raise ValueError(
            f"policy {policy!r} was trained in task mode task.target={mode}; the override "
            f"task.target={sets['task.target']} would give it another seeker (it flies in its own mode "
            "whatever the preset; aim_point and hover share the virtual seeker)"
        )
    for k, v in trained.items():  # fly a policy with what it observed in training, in its task mode
        sets.setdefault(k, v)
    return with_overrides(make_config(preset), sets)


def make_policy(name: str, env: Env, mode: str = "sample"):
    """A registered policy by name (see ``REGISTRY``), a shipped trained policy (``paper``, ...),
    a policy file or training checkpoint (``.npz``), ``file.py[:factory]`` returning one, or
    ``sb3:MODEL.zip``, a saved sb3-contrib RecurrentPPO model (:mod:`.integrations.sb3`).
    ``mode`` (trained policies): ``sample`` (as trained) or ``greedy`` (fire where the mean > 0)."""
    from .trained import TrainedPolicy, shipped_names

    if name in REGISTRY:
        return REGISTRY[name](env)
    if name.startswith("sb3:"):
        from ..integrations.sb3 import SB3RecurrentPolicy

        return SB3RecurrentPolicy(name[4:], env, mode=mode)
    if name.split(":")[0].endswith(".py"):
        return _from_file(name, env)
    if name.endswith(".npz") or name in shipped_names():
        return TrainedPolicy(name, env, mode=mode)
    raise ValueError(
        f"unknown policy {name!r}; allowed: {', '.join(sorted(REGISTRY) + shipped_names())}, "
        "a policy or checkpoint .npz, a file.py[:factory], or sb3:MODEL.zip (a saved sb3-contrib RecurrentPPO)"
    )
