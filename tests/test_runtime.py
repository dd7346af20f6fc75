"""NumPy flight runtime: imports no JAX and reproduces the JAX policy step for step."""

import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from asteroid_gnc.env import Env
from asteroid_gnc.evaluation import record_episode
from asteroid_gnc.policies import observation_overrides
from asteroid_gnc.policies.trained import TrainedPolicy, shipped_names
from asteroid_gnc.runtime import PolicyRuntime


def test_importing_the_runtime_imports_no_jax():
    code = "import sys, asteroid_gnc.runtime; print('jax' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("name, preset", [("paper", "paper"), ("compact", "paper"), ("aim", "aim-point")])
def test_runtime_matches_the_jax_policy_on_a_logged_episode(name, preset):
    assert name in shipped_names()
    env = Env(preset, dtype="float32", **observation_overrides(name))  # the observation it was trained with
    pol = TrainedPolicy(name, env)
    rec = record_episode(env, pol, seed=3, episode=0)
    rt = PolicyRuntime.load(name)
    rt.reset()
    h = pol.init(jax.random.PRNGKey(0), 1)
    for t, obs in enumerate(rec["obs"]):
        thr = rt.step(obs)
        np.testing.assert_array_equal(thr, rec["thrust"][t] > 0.5, err_msg=f"step {t}")
        h, _ = pol.act(h, jnp.asarray(obs)[None])
        np.testing.assert_allclose(rt.hidden, np.asarray(h[0][0]), atol=1e-5)
    assert len(rec["obs"]) > 50


def test_runtime_rejects_bad_input(tmp_path):
    rt = PolicyRuntime.load("compact")
    with pytest.raises(ValueError, match="13 finite"):
        rt.step(np.zeros(12))
    with pytest.raises(ValueError, match="13 finite"):
        rt.step(np.full(13, np.nan))
    with pytest.raises(ValueError, match="no such policy"):
        PolicyRuntime.load(str(tmp_path / "nope.npz"))
    (tmp_path / "x.npz").write_bytes(b"junk")
    with pytest.raises(ValueError, match="readable"):
        PolicyRuntime.load(str(tmp_path / "x.npz"))
    with pytest.raises(ValueError, match="mode"):
        PolicyRuntime.load("compact", mode="argmax")


def test_unknown_action_distribution_is_refused_at_load(tmp_path):
    """A policy file whose metadata names an action distribution this package does not know is
    refused by both loaders, with the distribution named."""
    from asteroid_gnc.learning import checkpoint as ck
    from asteroid_gnc.policies.trained import shipped_path

    arrays, meta = ck.load_arrays(shipped_path("compact"), kind="policy")
    bad = str(tmp_path / "bad.npz")
    ck.save_arrays(bad, arrays, dict(meta, dist="gumbel"))
    with pytest.raises(ValueError, match="gumbel"):
        PolicyRuntime.load(bad)
    with pytest.raises(ValueError, match="gumbel"):
        TrainedPolicy(bad, Env("paper", dtype="float32"))
    assert PolicyRuntime.load(shipped_path("compact")).dist == "bernoulli"


def _tampered(tmp_path, what):
    """The shipped compact policy file with one defect; returns its path."""
    from asteroid_gnc.learning import checkpoint as ck
    from asteroid_gnc.policies.trained import shipped_path

    arrays, meta = ck.load_arrays(shipped_path("compact"), kind="policy")
    arrays = dict(arrays)
    if what == "nan_weight":
        w = arrays["policy.l1.weight"].copy()
        w[3, 4] = np.nan
        arrays["policy.l1.weight"] = w
    elif what == "inf_bias":
        arrays["policy.gru.bias_n"] = np.full(40, np.inf, np.float32)
    elif what == "broadcast_bias":  # (1,) would broadcast over the 12 outputs
        arrays["policy.out.bias"] = np.zeros(1, np.float32)
    elif what == "negative_m2":
        m2 = arrays["obs_m2"].copy()
        m2[0] = -1.0
        arrays["obs_m2"] = m2
    elif what == "zero_count":
        arrays["obs_count"] = np.float32(0.0)
    elif what == "negative_count":
        arrays["obs_count"] = np.float32(-5.0)
    elif what == "missing_array":
        del arrays["obs_mean"]
    elif what.startswith("no_meta_"):
        meta = {k: v for k, v in meta.items() if k != what[len("no_meta_") :]}
    path = str(tmp_path / f"{what}.npz")
    ck.save_arrays(path, arrays, meta)
    return path


@pytest.mark.parametrize(
    "what",
    [
        "nan_weight",
        "inf_bias",
        "broadcast_bias",
        "negative_m2",
        "zero_count",
        "negative_count",
        "missing_array",
        "no_meta_sizes",
        "no_meta_act_dim",
        "no_meta_recurrent",
    ],
)
def test_defective_policy_files_are_refused_naming_the_file(tmp_path, what):
    """Non-finite or wrong-shaped arrays, impossible normaliser statistics and missing metadata are
    the loader's own error (CheckpointError, a ValueError) naming the file, never a KeyError."""
    from asteroid_gnc.learning.checkpoint import CheckpointError
    from asteroid_gnc.policies.trained import read_policy

    path = _tampered(tmp_path, what)
    with pytest.raises(CheckpointError, match=f"{what}.npz"):
        PolicyRuntime.load(path)
    with pytest.raises(CheckpointError, match=f"{what}.npz"):  # the same check (checkpoint.check_policy)
        read_policy(path)


def test_both_loaders_share_one_check_of_metadata_against_arrays(tmp_path):
    """Metadata that disagrees with its architecture or arrays (sizes, recurrent, obs_dim, act_dim,
    dist, format version, an extra array) is refused by both loaders with the same message; a file
    both accept (float64 weights) flies the same in both."""
    from asteroid_gnc.learning import checkpoint as ck
    from asteroid_gnc.policies.trained import read_policy, shipped_path

    arrays, meta = ck.load_arrays(shipped_path("compact"), kind="policy")
    edits = {
        "sizes": ({}, {"sizes": [48, 41, 48]}),
        "paper_sizes": ({}, {"arch": "paper"}),  # compact's arrays and sizes under another architecture
        "recurrent": ({}, {"recurrent": False}),
        "obs_dim": ({}, {"obs_dim": 12}),
        "act_dim": ({}, {"act_dim": 11}),
        "act_dim_bool": ({}, {"act_dim": True}),
        "dist": ({}, {"dist": ["bernoulli"]}),
        "version": ({}, {"format_version": 2}),
        "extra": ({"policy.l2.weight": np.zeros((3, 3), np.float32)}, {}),
        "big": ({"policy.l1.bias": np.full(48, 1e300)}, {}),  # finite in float64, inf in float32
    }
    for name, (more, changed) in edits.items():
        path = str(tmp_path / f"{name}.npz")
        ck.save_arrays(path, {**arrays, **more}, {**meta, **changed})
        if "format_version" in changed:  # save_arrays stamps the current version: write the old one raw
            _, m = ck.load_arrays(path)
            with pytest.raises(ck.CheckpointError, match="format version") as a:
                PolicyRuntime(arrays, {**m, **changed}, name=path)
            with pytest.raises(ck.CheckpointError, match="format version") as b:
                ck.check_policy(path, arrays, {**m, **changed})
            continue
        with pytest.raises(ck.CheckpointError, match=f"{name}.npz") as a:
            PolicyRuntime.load(path)
        with pytest.raises(ck.CheckpointError, match=f"{name}.npz") as b:
            read_policy(path)
        assert str(a.value) == str(b.value), name
    wide = str(tmp_path / "float64.npz")
    ck.save_arrays(wide, {k: v.astype(np.float64) for k, v in arrays.items()}, meta)
    rt, (net, _, _) = PolicyRuntime.load(wide), read_policy(wide)
    ref = PolicyRuntime.load("compact")
    obs = np.linspace(-1, 1, 13)
    assert np.array_equal(rt.mean(obs), ref.mean(obs))
    assert net.l1.weight.dtype == np.float32
