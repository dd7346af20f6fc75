"""Fuzzing the input boundary and the simulator's numerics.

* Property-based (hypothesis): any override of any config field, given as a Python value or as the
  text a user types after ``--set``, either builds a config or raises the config error (ValueError);
  valid numeric overrides fly and stay finite; any byte-level corruption of a policy file is either a
  loader error or loads the very same policy, and every invalid semantic edit is a loader error.
* A bounded random-action campaign over every preset and extreme valid overrides, counted in the test
  output: no non-finite physical state handed on, no observation or reward with a non-finite entry
  (episodes whose propagation fails end as ``numerical``; their count is printed).
"""

import io
import json
import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from asteroid_gnc.config import PRESETS, make_config
from asteroid_gnc.learning import checkpoint as ck
from asteroid_gnc.overrides import field_names, parse_value, with_overrides
from asteroid_gnc.runtime import PolicyRuntime

FIELDS = field_names()
SCALARS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-1e4, max_value=1e4),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.booleans(),
    st.none(),
    st.text(max_size=12),
    st.sampled_from(["paper", "ellipsoid", "float32", "plane", "1e400", "nan", "-inf", "true", "maybe"]),
)
VALUES = st.one_of(SCALARS, st.tuples(SCALARS, SCALARS), st.lists(SCALARS, max_size=4))


@settings(max_examples=400, deadline=None)
@given(field=st.sampled_from(FIELDS), value=VALUES, preset=st.sampled_from(sorted(PRESETS)))
def test_any_override_value_builds_a_config_or_raises_the_config_error(field, value, preset):
    try:
        cfg = with_overrides(make_config(preset), {field: value})
    except ValueError:
        event("refused")
        return
    event("accepted")
    # accepted: every number in the resulting config is finite
    sec, name = field.split(".")
    got = getattr(getattr(cfg, sec), name)
    for v in np.ravel(np.asarray(got, dtype=object)) if isinstance(got, tuple) else [got]:
        if isinstance(v, float):
            assert math.isfinite(v), (field, value, got)


@settings(max_examples=400, deadline=None)
@given(field=st.sampled_from(FIELDS), text=st.text(max_size=16))
def test_any_typed_override_text_builds_a_config_or_raises_the_config_error(field, text):
    """What ``--set field=TEXT`` does with TEXT: parse_value, then with_overrides."""
    try:
        with_overrides(make_config("paper"), {field: parse_value(text)})
    except ValueError:
        pass


NUMERIC_FIELDS = [
    ("asteroid.srp_max_ms2", 0.0, 1e-3),
    ("spacecraft.thrust_N", 0.1, 20.0),
    ("spacecraft.isp_s", 1.0, 1000.0),
    ("spacecraft.propellant_kg", 1e-3, 4.0),  # below the smallest initial mass of every preset (small-lander: 4.5 kg)
    ("sensors.angle_noise_rad", 0.0, 0.5),
    ("sensors.range_bias_max", 0.0, 0.9),
    ("initial.body_rate_max_rads", 0.0, 1.0),
    ("reward.alpha", -100.0, 100.0),
    ("task.max_rate_rads", 1e-3, 10.0),
]


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    choice=st.sampled_from(range(len(NUMERIC_FIELDS))),
    u=st.floats(min_value=0.0, max_value=1.0),
    preset=st.sampled_from(["paper", "small-lander"]),
)
def test_valid_numeric_overrides_fly_and_stay_finite(choice, u, preset):
    from asteroid_gnc.env import Env
    from asteroid_gnc.evaluation import numerics_campaign
    from asteroid_gnc.policies import make_policy

    name, lo, hi = NUMERIC_FIELDS[choice]
    value = lo + u * (hi - lo)
    env = Env(with_overrides(make_config(preset, dtype="float32"), {name: value}))
    out = numerics_campaign(env, make_policy("random", env), 32, seed=choice, max_steps=32)
    assert out["nonfinite_state"] == 0 and out["nonfinite_obs"] == 0 and out["nonfinite_reward"] == 0, (
        name,
        value,
        out,
    )
    assert out["causes"].get("numerical", 0) == 0, (name, value, out)  # no propagation failed


# ---------------------------------------------------------------------- policy-file corruption
OBS = np.random.default_rng(0).normal(size=(40, 13)).astype(np.float32) * 3.0


def _flight(rt: PolicyRuntime) -> np.ndarray:
    """The policy's Gaussian means along a fixed observation sequence (its hidden state advancing)."""
    rt.reset()
    return np.stack([rt.mean(o) for o in OBS])


@pytest.fixture(scope="module")
def shipped():
    path = ck.shipped_path("compact")
    with open(path, "rb") as f:
        raw = f.read()
    arrays, meta = ck.load_arrays(path, kind="policy")
    return raw, arrays, meta, _flight(PolicyRuntime.load(path))


def _load_both(path):
    """Both loaders: the NumPy runtime and the JAX policy reader. Returns the runtime."""
    from asteroid_gnc.policies.trained import read_policy

    rt = PolicyRuntime.load(path)
    read_policy(path)
    return rt


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_a_corrupted_policy_file_is_refused_or_flies_identically(shipped, tmp_path, data):
    raw, arrays, meta, ref = shipped
    kind = data.draw(st.sampled_from(["flip", "truncate", "splice"]))
    b = bytearray(raw)
    if kind == "flip":
        for _ in range(data.draw(st.integers(1, 4))):
            i = data.draw(st.integers(0, len(b) - 1))
            b[i] ^= data.draw(st.integers(1, 255))
    elif kind == "truncate":
        b = b[: data.draw(st.integers(0, len(b) - 1))]
    else:
        i = data.draw(st.integers(0, len(b) - 1))
        b[i:i] = data.draw(st.binary(min_size=1, max_size=64))
    path = str(tmp_path / "p.npz")
    with open(path, "wb") as f:
        f.write(bytes(b))
    try:
        rt = _load_both(path)
    except ValueError:  # CheckpointError is a ValueError
        event(f"{kind}: refused")
        return
    event(f"{kind}: loaded")
    # loaded: then it is the same policy, bit for bit
    a2, m2 = ck.load_arrays(path, kind="policy")
    assert m2 == meta and set(a2) == set(arrays)
    for k in arrays:
        np.testing.assert_array_equal(a2[k], arrays[k], err_msg=k)
    np.testing.assert_array_equal(_flight(rt), ref)


def _save_raw(path, arrays, meta):
    """np.savez of arrays + metadata, bypassing save_arrays (which would stamp a valid format)."""
    buf = io.BytesIO()
    payload = dict(arrays, **{ck.META_KEY: np.frombuffer(json.dumps(meta).encode(), np.uint8)})
    np.savez(buf, **payload)
    with open(path, "wb") as f:
        f.write(buf.getvalue())


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_every_invalid_semantic_edit_of_a_policy_file_is_a_loader_error(shipped, tmp_path, data):
    _, arrays, meta, _ = shipped
    arrays, meta = {k: v.copy() for k, v in arrays.items()}, dict(meta)
    names = sorted(arrays)
    edit = data.draw(
        st.sampled_from(["nonfinite", "shape", "dtype", "drop_array", "m2", "meta_drop", "meta_type", "meta_value"])
    )
    if edit == "nonfinite":
        k = data.draw(st.sampled_from([n for n in names if arrays[n].dtype.kind == "f" and arrays[n].size]))
        flat = arrays[k].reshape(-1)
        flat[data.draw(st.integers(0, flat.size - 1))] = data.draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    elif edit == "shape":
        k = data.draw(st.sampled_from([n for n in names if arrays[n].ndim >= 1 and arrays[n].shape[-1] > 1]))
        arrays[k] = arrays[k][..., :-1] if data.draw(st.booleans()) else np.concatenate([arrays[k]] * 2, axis=-1)
    elif edit == "dtype":
        k = data.draw(st.sampled_from(names))
        arrays[k] = arrays[k].astype(data.draw(st.sampled_from([np.complex64, np.bool_, "U3"])))
    elif edit == "drop_array":
        del arrays[data.draw(st.sampled_from(names))]
    elif edit == "m2":
        arrays["obs_m2"][data.draw(st.integers(0, 12))] = -data.draw(st.floats(1e-6, 1e6))
    elif edit == "meta_drop":
        del meta[data.draw(st.sampled_from(["arch", "obs_dim", "act_dim", "format_version", "kind"]))]
    elif edit == "meta_type":
        k = data.draw(st.sampled_from(["arch", "obs_dim", "act_dim", "normalize_obs", "dist"]))
        meta[k] = data.draw(st.sampled_from([None, [1], {"a": 1}, 1.5, "x", True]))
        if meta[k] == {"arch": "compact", "obs_dim": 13, "act_dim": 12, "normalize_obs": True}.get(k, object()):
            meta[k] = None  # drew the valid value itself: make it invalid
    else:
        k, v = data.draw(
            st.sampled_from(
                [
                    ("arch", "transformer"),
                    ("obs_dim", 12),
                    ("act_dim", 0),
                    ("dist", "categorical"),
                    ("kind", "checkpoint"),
                ]
            )
        )
        meta[k] = v
    path = str(tmp_path / "p.npz")
    _save_raw(path, arrays, meta)
    with pytest.raises(ValueError):
        _load_both(path)


# ---------------------------------------------------------------------- random-action campaign
# every preset, and extreme valid overrides (grouped, one compiled simulator per case)
CAMPAIGN = [
    ("paper", {}),
    ("paper", {"asteroid.srp_max_ms2": 1e-2, "asteroid.spin_rate_range_rads": (0.04, 0.05)}),
    ("paper", {"asteroid.density_range_kgm3": (1e5, 1e6), "spacecraft.thrust_N": 1e4}),
    ("paper", {"asteroid.c_range_m": (1.0, 2.0), "initial.range_m": (1.0, 2.0)}),
    ("paper-train", {"initial.body_rate_max_rads": 10.0, "spacecraft.isp_s": 1.0, "spacecraft.propellant_kg": 1e-3}),
    (
        "increased-variation",
        {"sensors.angle_noise_rad": 0.5, "sensors.range_bias_max": 0.9, "sensors.angle_bias_max": 0.9},
    ),
    ("small-lander", {}),
    ("reference-code", {"initial.speed_ms": (1e3, 1e4)}),
]
CAMPAIGN_EPISODES = int(os.environ.get("ASTEROID_GNC_CAMPAIGN_EPISODES", "12500"))  # x 8 cases = 100,000
CAMPAIGN_STEPS = 50  # guidance steps per episode at most (300 s of flight)


@pytest.mark.parametrize("case", range(len(CAMPAIGN)), ids=[f"{p}-{i}" for i, (p, _) in enumerate(CAMPAIGN)])
def test_random_action_campaign_never_hands_out_a_non_finite_observation(case, record_property):
    from asteroid_gnc.env import Env
    from asteroid_gnc.evaluation import numerics_campaign
    from asteroid_gnc.policies.scripted import RandomPolicy

    preset, over = CAMPAIGN[case]
    env = Env(with_overrides(make_config(preset, dtype="float32"), over))
    out = numerics_campaign(env, RandomPolicy(env, p_fire=0.1), CAMPAIGN_EPISODES, seed=case, max_steps=CAMPAIGN_STEPS)
    assert out["nonfinite_state"] == 0, (preset, over, out)  # the env never hands on a non-finite state
    assert out["nonfinite_obs"] == 0 and out["nonfinite_reward"] == 0, (preset, over, out)
    record_property(  # printed in the run's summary (tests/conftest.py)
        "summary",
        (
            f"[campaign] {preset} {over or '(preset as is)'}: {out['episodes']:,} random-thruster episodes, "
            f"{out['env_steps']:,} env-steps, non-finite states {out['nonfinite_state']}, observations "
            f"{out['nonfinite_obs']}, rewards {out['nonfinite_reward']}; causes {out['causes']}"
        ),
    )
