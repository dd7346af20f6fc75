"""NumPy flight runtime: imports no JAX and reproduces the JAX policy step for step."""

import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from asteroid_gnc.env import Env
from asteroid_gnc.evaluation import record_episode
from asteroid_gnc.policies.trained import TrainedPolicy, shipped_names
from asteroid_gnc.runtime import PolicyRuntime


def test_importing_the_runtime_imports_no_jax():
    code = "import sys, asteroid_gnc.runtime; print('jax' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("name", ["paper", "compact"])
def test_runtime_matches_the_jax_policy_on_a_logged_episode(name):
    assert name in shipped_names()
    env = Env("paper", dtype="float32")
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
