"""Stable-Baselines3 interop: sb3-contrib's RecurrentPPO trains on the VecEnv adapter, and its saved model
flies in the harness as the same policy (the JAX re-implementation equals SB3's own forward pass)."""

import json
import zipfile

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from asteroid_gnc import cli
from asteroid_gnc.integrations.sb3 import SB3RecurrentPolicy, SB3VecEnv, read_sb3_model, read_torch_state_dict

SHORT = {"task.time_limit_s": 150.0}  # 70 guidance steps: every episode ends within the tests' horizons


@pytest.fixture(scope="module", autouse=True)
def _one_torch_thread():
    """PyTorch's ops here are tiny (6 episodes, 16 LSTM units): one intra-op thread runs them many
    times faster than a pool of threads contending with JAX's for the same cores."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def venv():  # one environment for the module: one compiled step
    return SB3VecEnv(6, preset="paper-train", seed=0, **SHORT)


@pytest.fixture(scope="module")
def model_path(tmp_path_factory, venv):
    from sb3_contrib import RecurrentPPO

    model = RecurrentPPO("MlpLstmPolicy", venv, n_steps=60, batch_size=180, n_epochs=1, seed=0, device="cpu",
                         policy_kwargs={"lstm_hidden_size": 16, "n_lstm_layers": 2})  # fmt: skip
    model.learn(720)  # two rollouts and updates, episodes ending and restarting within them
    assert model.num_timesteps == 720
    path = str(tmp_path_factory.mktemp("sb3") / "model.zip")
    model.save(path)
    return path


def test_vec_env_is_seeded_and_hands_out_terminal_observations(venv):
    a = venv
    a.seed(3)
    oa = a.reset()
    a.step_async(np.ones((6, 12), int))
    a.step_wait()
    a.seed(3)
    ob = a.reset()
    assert oa.shape == (6, 13) and oa.dtype == np.float32 and np.array_equal(oa, ob)
    a.seed(4)
    assert not np.array_equal(a.reset(), oa)
    a.seed(3)
    a.reset()
    assert a.action_space.nvec.tolist() == [2] * 12
    ends = 0
    for t in range(75):  # the 150 s limit (70 guidance steps) truncates every episode still running
        act = np.full((6, 12), t % 2)
        a.step_async(act)
        obs, r, done, infos = a.step_wait()
        assert r.dtype == np.float32 and done.dtype == bool and np.all(np.isfinite(r))
        for i in np.flatnonzero(done):
            ends += 1
            assert infos[i]["terminal_observation"].shape == (13,)
            assert infos[i]["TimeLimit.truncated"] == (infos[i]["cause"] == "time_limit")
    assert ends >= 6


def test_jax_policy_equals_sb3_forward_pass_across_episode_restarts(model_path, venv):
    from sb3_contrib import RecurrentPPO

    model = RecurrentPPO.load(model_path, device="cpu")
    pol = SB3RecurrentPolicy(model_path, mode="greedy")
    assert pol.info["lstm_layers"] == 2 and pol.info["lstm_hidden"] == 16 and pol.info["action"] == "two-way"
    venv.seed(11)
    obs, state, starts = venv.reset(), None, np.ones(6, bool)
    carry = pol.init(jax.random.PRNGKey(0), 6)
    logits, act = jax.jit(pol.logits), jax.jit(pol.act)
    import torch

    zero = np.zeros((2, 6, 16), np.float32)
    for _ in range(80):  # past the 150 s limit: every episode restarts at least once
        before = (zero, zero) if state is None else state
        a_sb3, state = model.predict(obs, state=state, episode_start=starts, deterministic=True)
        carry = tuple(jnp.where(jnp.asarray(starts)[:, None, None], 0.0, x) for x in carry[:2]) + carry[2:]
        _, _, z = logits(carry[0], carry[1], jnp.asarray(obs))
        carry, a_jax = act(carry, jnp.asarray(obs))
        assert np.array_equal(np.asarray(a_jax), a_sb3)
        np.testing.assert_allclose(np.asarray(carry[0]).transpose(1, 0, 2), state[0], atol=2e-6)
        with torch.no_grad():  # the on - off logit of every thruster, from SB3's own distribution
            dist, _ = model.policy.get_distribution(
                torch.as_tensor(obs),
                tuple(torch.as_tensor(x) for x in before),
                torch.as_tensor(starts, dtype=torch.float32),
            )
        on_off = np.stack([(d.logits[:, 1] - d.logits[:, 0]).numpy() for d in dist.distribution], axis=1)
        np.testing.assert_allclose(np.asarray(z[:, 1::2] - z[:, 0::2]), on_off, atol=1e-5)
        venv.step_async(a_sb3)
        obs, _, starts, _ = venv.step_wait()


def test_sb3_model_flies_in_the_harness_by_name(model_path, tmp_path, capsys):
    out = tmp_path / "r.json"
    code = cli.main(["evaluate", "--policy", f"sb3:{model_path}", "--act", "greedy", "--episodes", "3",
                     "--set", "task.time_limit_s=150", "--json", str(out), "--quiet"])  # fmt: skip
    assert code == 0
    doc = json.loads(out.read_text())
    assert doc["policy"] == f"sb3:{model_path}" and sum(doc["causes"].values()) == 3


def test_an_unsupported_activation_is_refused(model_path, tmp_path):
    with zipfile.ZipFile(model_path) as z:
        entries = {n: z.read(n) for n in z.namelist()}
    data = json.loads(entries["data"])
    assert read_sb3_model(model_path)[1]["activation"] == "tanh"
    for name, ok in (("ReLU", True), ("LeakyReLU", False), ("Tanhshrink", False)):
        data["policy_kwargs"]["activation_fn"] = f"<class 'torch.nn.modules.activation.{name}'>"
        path = tmp_path / f"{name}.zip"
        with zipfile.ZipFile(path, "w") as z:
            for n, b in entries.items():
                z.writestr(n, json.dumps(data) if n == "data" else b)
        if ok:
            assert read_sb3_model(str(path))[1]["activation"] == "relu"
        else:
            with pytest.raises(ValueError, match="not supported"):
                read_sb3_model(str(path))


def test_state_dict_reader_equals_torch_and_runs_nothing(tmp_path):
    import io
    import os

    import torch

    sd = {"w": torch.randn(3, 4), "t": torch.randn(4, 3).t(), "i": torch.arange(5), "s": torch.tensor(2.5)}
    buf = io.BytesIO()
    torch.save(sd, buf)
    got = read_torch_state_dict(buf.getvalue())
    ref = torch.load(io.BytesIO(buf.getvalue()), weights_only=True)  # PyTorch's own reader, as the reference
    assert set(got) == set(ref)
    for k in ref:
        assert got[k].shape == tuple(ref[k].shape) and np.array_equal(got[k], ref[k].numpy()), k
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    buf = io.BytesIO()
    torch.save({"w": torch.zeros(2), "x": Evil()}, buf)
    with pytest.raises(ValueError, match="not a plain state dict"):
        read_torch_state_dict(buf.getvalue())
    assert not marker.exists()


def test_files_that_are_not_sb3_models_are_refused(tmp_path):
    bad = tmp_path / "x.zip"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not an SB3 model file"):
        read_sb3_model(str(bad))
    with zipfile.ZipFile(tmp_path / "y.zip", "w") as z:
        z.writestr("data", "{}")
    with pytest.raises(ValueError, match="no policy.pth"):
        read_sb3_model(str(tmp_path / "y.zip"))
    with pytest.raises(ValueError, match="does not exist"):
        read_sb3_model(str(tmp_path / "missing.zip"))
