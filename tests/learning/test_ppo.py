"""PPO learner: KL servo, chunked BPTT from stored states, checkpoints, exact resume, policy files."""

import json
import os

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from asteroid_gnc.env import CAUSES
from asteroid_gnc.learning import checkpoint as ck
from asteroid_gnc.learning.config import PPOConfig
from asteroid_gnc.learning.networks import action_log_prob, gaussian_log_prob
from asteroid_gnc.learning.ppo import AXIS, Learner, _pmean_flat, servo_clip, shared_learner

SMALL = dict(arch="compact", n_envs=8, rollout_steps=60, bptt_chunk=20, minibatches=4, epochs=2, test_every=0)


@pytest.fixture(scope="module", params=["gaussian", "bernoulli"])
def learner(request):
    # the learner the trainers of these settings below use too (shared_learner): traced once
    return shared_learner(PPOConfig(**SMALL, dist=request.param))


def test_kl_servo_moves_clip_the_right_way():
    cfg = PPOConfig(kl_target=1e-3, clip_factor=1.5, clip_min=0.01, clip_max=0.5)
    assert float(servo_clip(cfg, 0.1, 1e-4)) == pytest.approx(0.15)  # KL < target/2: loosen
    assert float(servo_clip(cfg, 0.1, 3e-3)) == pytest.approx(0.1 / 1.5)  # KL > 2 target: tighten
    assert float(servo_clip(cfg, 0.1, 1e-3)) == pytest.approx(0.1)  # in the band: keep
    assert float(servo_clip(cfg, 0.45, 0.0)) == pytest.approx(0.5)  # bounded above
    assert float(servo_clip(cfg, 0.012, 1.0)) == pytest.approx(0.01)  # and below


def test_flat_all_reduce_equals_the_per_leaf_mean():
    """One all-reduce of the concatenated gradients (``_pmean_flat``) gives each leaf, shape and
    dtype of the per-leaf ``lax.pmean``, bitwise; three devices stood in for by a named vmap axis."""
    k = jax.random.split(jax.random.PRNGKey(0), 4)
    tree = (
        {"w": jax.random.normal(k[0], (3, 4, 5), jnp.float32), "b": jax.random.normal(k[1], (3, 5), jnp.float32)},
        {"kl": jax.random.uniform(k[2], (3,), jnp.float32), "frac": jax.random.uniform(k[3], (3,), jnp.float32)},
    )
    flat = jax.vmap(_pmean_flat, axis_name=AXIS)(tree)
    leafwise = jax.vmap(lambda t: jax.tree.map(lambda a: jax.lax.pmean(a, AXIS), t), axis_name=AXIS)(tree)
    assert jax.tree.structure(flat) == jax.tree.structure(tree)
    for a, b, x in zip(jax.tree.leaves(flat), jax.tree.leaves(leafwise), jax.tree.leaves(tree)):
        assert a.shape == x.shape and a.dtype == x.dtype
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        np.testing.assert_allclose(np.asarray(a[1]), np.asarray(x).mean(0), rtol=1e-6)


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="bptt_chunk"):
        PPOConfig(rollout_steps=100, bptt_chunk=30)
    with pytest.raises(ValueError, match="arch"):
        PPOConfig(arch="transformer")
    with pytest.raises(ValueError, match="lr_policy"):
        PPOConfig(lr_policy=-1.0)
    with pytest.raises(ValueError, match="unknown PPO config field"):
        PPOConfig().replace(learning_rate=1e-3)
    with pytest.raises(ValueError, match="dist"):
        PPOConfig(dist="categorical3")


def _rollout(learner):
    ts = learner.init_state()
    roll = jax.pmap(learner._rollout, axis_name="devices")
    keys = jax.random.split(jax.random.PRNGKey(3), learner.n_devices)
    ts2, traj, v_last = roll(ts, keys)
    first = lambda t: jax.tree.map(lambda a: a[0], t)  # noqa: E731
    return first(ts), first(traj), first(v_last)


def test_chunked_bptt_from_stored_states_reproduces_the_rollout(learner):
    """Re-running each 20-step chunk from the hidden state stored at its start gives the rollout's own
    log-probabilities and values (so the PPO ratio is 1 before the first step), across episode resets."""
    ts, traj, v_last = _rollout(learner)
    assert int(np.sum(traj["done"])) >= 1  # the rollout crosses at least one episode boundary
    adv, ret = learner.advantages(traj, v_last)
    data = learner.sequences(traj, adv, ret)
    mean, v = learner.forward_sequences(ts.params, data)
    logp = action_log_prob(learner.cfg.dist, data["u"], mean, ts.params.log_std)
    if learner.cfg.dist == "bernoulli":
        assert set(np.unique(np.asarray(data["u"]))) == {0.0, 1.0}
    np.testing.assert_allclose(np.asarray(logp), np.asarray(data["logp"]), atol=2e-5)
    v_roll = learner.sequences(dict(traj, obs=traj["v"]), adv, ret)["obs"]
    np.testing.assert_allclose(np.asarray(v) * learner.cfg.value_scale, np.asarray(v_roll), atol=2e-5)


def test_one_chunk_gradient_equals_full_sequence_bptt():
    """With bptt_chunk = rollout_steps, the minibatch loss gradient equals an independent full-sequence
    BPTT written here with a plain Python loop over time. (SMALL's 60-step rollout: the same rollout
    program as the tests above, so it is compiled once.)"""
    L = Learner(PPOConfig(**dict(SMALL, bptt_chunk=SMALL["rollout_steps"], minibatches=1)))
    ts, traj, v_last = _rollout(L)
    adv, ret = L.advantages(traj, v_last)
    data = L.sequences(traj, adv, ret)
    clip = 0.2
    g_chunked = jax.grad(lambda p: L.loss(p, data, clip)[0])(ts.params)

    def full_loss(params):
        model = L.model(params)
        h_p, h_v = ts.h_policy, ts.h_value  # the state the rollout started from
        lp, vs = [], []
        for t in range(L.cfg.rollout_steps):
            h_p, mu = jax.vmap(model.policy.step)(h_p, traj["obs"][t], traj["first"][t])
            h_v, v = jax.vmap(model.value.step)(h_v, traj["obs"][t], traj["first"][t])
            lp.append(gaussian_log_prob(traj["u"][t], mu, params.log_std))
            vs.append(v)
        lp, vs = jnp.stack(lp), jnp.stack(vs)
        ratio = jnp.exp(lp - traj["logp"])
        pg = -jnp.mean(jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - clip, 1 + clip) * adv))
        vl = 0.5 * jnp.mean(jnp.sum((vs - ret / L.cfg.value_scale) ** 2, -1))
        return pg + L.cfg.value_coef * vl

    g_full = jax.grad(full_loss)(ts.params)
    # float32: summation order differs between the two, so compare each leaf to 1e-3 of its scale
    for a, b in zip(jax.tree.leaves(g_chunked), jax.tree.leaves(g_full)):
        a, b = np.asarray(a), np.asarray(b)
        assert np.max(np.abs(a - b)) <= 1e-3 * np.max(np.abs(b)) + 1e-9


def _trainer(run, total, resume=False, **kw):
    from asteroid_gnc.learning.train import Trainer

    cfg = PPOConfig(**dict(SMALL, checkpoint_every=2, total_env_steps=total, **kw))
    return Trainer(str(run), cfg, resume=resume, progress=False, tensorboard=False)


def test_resume_is_bitwise_identical_and_errors_are_clear(tmp_path, monkeypatch):
    from asteroid_gnc.learning import train as T

    per = 8 * 60
    a = _trainer(tmp_path / "a", 5 * per)
    a.run()
    b = _trainer(tmp_path / "b", 3 * per)
    b.run()
    # the resume builds its own learner, as a resume in a new process does (a and b share one,
    # shared_learner): a freshly built learner continues bit for bit
    with monkeypatch.context() as m:
        m.setattr(T, "shared_learner", lambda cfg, over=None: Learner(cfg, over))
        b2 = _trainer(tmp_path / "b", 5 * per, resume=True)
    assert b2.learner is not a.learner and b.learner is a.learner
    assert int(b2.state.updates[0]) == 3
    b2.run()
    # the resumed budget is the run's own now (a later --resume without --total-env-steps keeps it)
    assert json.load(open(tmp_path / "b" / "config.json"))["ppo"]["total_env_steps"] == 5 * per
    arr_a, meta_a = ck.load_arrays(str(tmp_path / "a" / "checkpoint.npz"), kind="checkpoint")
    arr_b, meta_b = ck.load_arrays(str(tmp_path / "b" / "checkpoint.npz"), kind="checkpoint")
    assert meta_a["updates"] == meta_b["updates"] == 5
    assert set(arr_a) == set(arr_b)
    for k in arr_a:
        np.testing.assert_array_equal(arr_a[k], arr_b[k], err_msg=k)
    # the log has one row per update, none duplicated by the resume
    rows = [json.loads(x) for x in open(tmp_path / "b" / "log.jsonl")]
    assert [r["updates"] for r in rows] == [1, 2, 3, 4, 5]

    # the learning-curve figure is drawn from the log
    from asteroid_gnc.figures import plot_training

    (png,) = plot_training(str(tmp_path / "b"))
    assert os.path.getsize(png) > 10_000
    # the CLI rejects bad input where it enters
    from asteroid_gnc import cli

    assert cli.main(["train", "--run", str(tmp_path / "c"), "--set", "no_such_field=1", "--quiet"]) == 2
    assert cli.main(["train", "--run", str(tmp_path / "c"), "--set", "epochs=0", "--quiet"]) == 2
    assert cli.main(["train", "--run", str(tmp_path / "missing"), "--resume", "--quiet"]) == 2
    assert cli.main(["plot-training", str(tmp_path / "missing")]) == 2
    # a run folder that already holds a checkpoint is not overwritten without --resume
    with pytest.raises(ValueError, match="--resume"):
        _trainer(tmp_path / "a", 6 * per)
    # the wrong architecture for this checkpoint
    with pytest.raises(ValueError, match="differ"):
        _trainer(tmp_path / "a", 6 * per, resume=True, **{"epochs": 3})
    # tampered format version
    arrays, meta = ck.load_arrays(str(tmp_path / "a" / "checkpoint.npz"))
    meta["format_version"] = 99
    bad = tmp_path / "bad.npz"
    np.savez(bad, **arrays, __meta__=np.frombuffer(json.dumps(meta).encode(), np.uint8))
    with pytest.raises(ck.CheckpointError, match="format version"):
        ck.load_arrays(str(bad))
    # a shape that does not match the template
    arrays2 = dict(arrays)
    k = next(k for k in arrays2 if k.endswith("l1.weight"))
    arrays2[k] = arrays2[k][..., :-1]
    with pytest.raises(ck.CheckpointError, match="shape"):
        ck.arrays_to_tree(arrays2, a.learner.init_state())
    # not an npz at all
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(ck.CheckpointError, match="readable"):
        ck.load_arrays(str(junk))


def test_policy_file_flies_in_the_harness_like_the_greedy_test(tmp_path):
    """The exported policy file, flown by the Monte Carlo harness, gives exactly the outcomes of the
    trainer's own greedy test for the same seed (two independent code paths)."""
    from asteroid_gnc.env import Env
    from asteroid_gnc.evaluation import monte_carlo
    from asteroid_gnc.learning.ppo import greedy_test_fn
    from asteroid_gnc.policies import make_policy

    tr = _trainer(tmp_path / "p", 2 * 8 * 60)
    tr.run()
    env = Env("paper", dtype="float32")
    pol = make_policy(str(tmp_path / "p" / "policy.npz"), env, mode="greedy")
    res = monte_carlo(env, pol, 8, seed=5, progress=False)
    params, stats = tr.learner.host_params(tr.state)
    out = greedy_test_fn(env, tr.learner.static)(params, stats, 5, np.arange(8))
    np.testing.assert_array_equal(res["cause"], np.asarray(out["cause"]))
    np.testing.assert_allclose(res["fuel_kg"], np.asarray(out["fuel_kg"]), rtol=1e-5)
    # the checkpoint itself is a flyable policy too, with the same network
    pol2 = make_policy(str(tmp_path / "p" / "checkpoint.npz"), env)
    for x, y in zip(
        jax.tree.leaves(eqx.filter(pol.net, eqx.is_array)), jax.tree.leaves(eqx.filter(pol2.net, eqx.is_array))
    ):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    meta = json.load(open(tmp_path / "p" / "policy.json"))
    assert meta["arch"] == "compact" and meta["policy_params"] == 13948 and meta["updates"] == 2
    with pytest.raises(ValueError, match="no such policy"):
        make_policy(str(tmp_path / "missing.npz"), env)
    # sampled mode: each episode's noise comes from its own key, so a lone episode repeats its batch run
    from asteroid_gnc.evaluation import record_episodes

    env64 = Env("paper")
    samp = make_policy(str(tmp_path / "p" / "policy.npz"), env64, mode="sample")
    res_s = monte_carlo(env64, samp, 6, seed=2, progress=False)
    recs = record_episodes(env64, samp, 2, [4, 1])
    for j, e in enumerate([4, 1]):
        assert recs[j]["cause"] == CAUSES[int(res_s["cause"][e])]
        assert len(recs[j]["t_s"]) == int(res_s["steps"][e])
    os.remove(tmp_path / "p" / "policy.json")  # the .npz carries its own metadata
    make_policy(str(tmp_path / "p" / "policy.npz"), env)


def test_short_training_run_learns_to_stop_tumbling():
    """Seeded, deterministic: 12 updates of the compact policy on paper-train. The random initial
    policy trips the 0.1 rad/s rate limit within ~30 steps (reward -50); PPO learns to stop that,
    so the mean reward per step of the last two updates beats the first update's by >= 0.3
    (measured: -1.49 -> -0.78) and episodes last over 1.5x longer (measured 27 -> 114 steps)."""
    L = Learner(
        PPOConfig(
            arch="compact", n_envs=64, rollout_steps=60, bptt_chunk=30, minibatches=4, epochs=4, test_every=0, seed=0
        )
    )
    ts = L.init_state()
    rows = []
    for _ in range(12):
        ts, m = L.update(ts)
        rows.append({k: float(v) for k, v in m.items()})
    first, last = rows[0]["step_reward"], np.mean([r["step_reward"] for r in rows[-2:]])
    assert last - first >= 0.3, (first, last)
    assert rows[-1]["episode_length"] > 1.5 * rows[0]["episode_length"]


def test_bernoulli_policy_file_records_its_distribution_and_samples_from_it(tmp_path):
    """A Bernoulli-trained policy file says so; sampled flight (JAX harness and NumPy runtime) fires
    thruster i with probability sigmoid(logit_i), greedy where logit_i > 0."""
    from asteroid_gnc.env import Env
    from asteroid_gnc.policies import make_policy
    from asteroid_gnc.runtime import PolicyRuntime

    tr = _trainer(tmp_path / "b", 8 * 60, dist="bernoulli")
    tr.run()
    meta = json.load(open(tmp_path / "b" / "policy.json"))
    assert meta["dist"] == "bernoulli"
    env = Env("paper", dtype="float32")
    pol = make_policy(str(tmp_path / "b" / "policy.npz"), env, mode="sample")
    assert pol.dist == "bernoulli" and make_policy(str(tmp_path / "b" / "checkpoint.npz"), env).dist == "bernoulli"
    n = 4000
    obs = jnp.asarray(np.random.default_rng(0).normal(size=(1, 13)).repeat(n, 0), jnp.float32)
    carry = pol.init(jax.random.PRNGKey(1), n)
    _, fire = pol.act(carry, obs)
    from asteroid_gnc.learning import normalizer as nz

    _, logits = jax.vmap(pol.net.step)(carry[0], nz.normalize(pol.obs_stats, obs), jnp.zeros(n, bool))
    p = np.asarray(jax.nn.sigmoid(logits[0]))
    sd = np.sqrt(p * (1 - p) / n)
    assert np.all(np.abs(np.asarray(fire).mean(0) - p) <= 5 * sd + 1e-6)
    rt = PolicyRuntime.load(str(tmp_path / "b" / "policy.npz"), mode="sample", seed=0)
    draws = []
    for _ in range(n):
        rt.reset()
        draws.append(rt.step(np.asarray(obs[0])))
    assert np.all(np.abs(np.mean(draws, 0) - p) <= 5 * sd + 1e-6)
    greedy = PolicyRuntime.load(str(tmp_path / "b" / "policy.npz"))
    np.testing.assert_array_equal(greedy.step(np.asarray(obs[0])), np.asarray(logits[0]) > 0)


@pytest.mark.parametrize("dist", ["gaussian", "bernoulli"])
def test_sharpen_keeps_the_greedy_policy_and_sharpens_the_firing_probabilities(dist):
    """init_sharpen = k: the greedy action (sign of the output) is unchanged and each thruster's firing
    probability becomes sigmoid(k l) (Bernoulli) or Phi(k mu / std) (Gaussian), checked in closed form."""
    from scipy.stats import norm

    from asteroid_gnc.learning.train import sharpen

    L = shared_learner(PPOConfig(**SMALL, dist=dist))
    params = jax.tree.map(lambda a: a[0], L.init_state().params)
    k = 2.5
    sharp = sharpen(params, dist, k)
    obs = jnp.asarray(np.random.default_rng(1).normal(size=(64, 13)), jnp.float32)
    h0 = jnp.zeros((64, L.model(params).policy.hidden_size), jnp.float32)
    out0 = jax.vmap(L.model(params).policy.step)(h0, obs, jnp.zeros(64, bool))[1]
    out1 = jax.vmap(L.model(sharp).policy.step)(h0, obs, jnp.zeros(64, bool))[1]
    np.testing.assert_array_equal(np.asarray(out0 > 0), np.asarray(out1 > 0))
    if dist == "bernoulli":
        np.testing.assert_allclose(np.asarray(jax.nn.sigmoid(out1)), np.asarray(jax.nn.sigmoid(k * out0)), atol=1e-6)
    else:
        np.testing.assert_array_equal(np.asarray(out0), np.asarray(out1))
        p0 = norm.cdf(k * np.asarray(out0) / np.exp(np.asarray(params.log_std)))
        p1 = norm.cdf(np.asarray(out1) / np.exp(np.asarray(sharp.log_std)))
        np.testing.assert_allclose(p1, p0, atol=1e-6)
    with pytest.raises(ValueError, match="init_sharpen"):
        PPOConfig(init_sharpen=0.5)


def test_sharpen_without_init_from_is_refused(tmp_path):
    """init_sharpen only acts on a loaded policy; a fresh run asking for it is refused, not ignored."""
    with pytest.raises(ValueError, match="init-from"):
        _trainer(tmp_path / "s", 8 * 60, init_sharpen=2.0)


def test_value_network_width_defaults_old_configs_and_init_from_mismatch(tmp_path):
    """value_width: 0 takes the policy's first width (Table 6's 130 -> GRU 25 for paper and mlp,
    48 -> GRU 15 for compact); configs saved before the field existed read as 130 (the network they
    trained); --init-from across value widths is refused with the setting that fixes it."""
    from asteroid_gnc.learning import checkpoint as ckm
    from asteroid_gnc.learning.networks import count_params

    assert [PPOConfig(arch=a).value_width_resolved for a in ("paper", "compact", "mlp")] == [130, 48, 130]
    assert PPOConfig(arch="compact", value_width=64).value_width_resolved == 64
    old = PPOConfig(arch="compact").to_dict()
    del old["value_width"]
    assert PPOConfig.from_dict(old).value_width_resolved == 130
    with pytest.raises(ValueError, match="value_width"):
        PPOConfig(value_width=-1)
    L48 = shared_learner(PPOConfig(**SMALL))
    small = L48.model(L48.params0).value
    # 13 -> 48 (tanh) -> GRU 15 -> 5 (tanh) -> 2
    assert count_params(small) == (13 * 48 + 48) + (3 * 15 * 48 + 3 * 15 * 15 + 3 * 15 + 15) + (15 * 5 + 5) + (
        5 * 2 + 2
    )
    assert small.hidden_size == 15
    table6 = shared_learner(PPOConfig(**dict(SMALL, value_width=130)))  # the trainer's below
    assert table6.model(table6.params0).value.hidden_size == 25
    tr = _trainer(tmp_path / "v130", 8 * 60, value_width=130)
    tr.run()
    from asteroid_gnc.learning.train import Trainer

    with pytest.raises(ckm.CheckpointError, match="value_width=130"):
        Trainer(
            str(tmp_path / "v48"),
            PPOConfig(**dict(SMALL, total_env_steps=8 * 60)),
            progress=False,
            tensorboard=False,
            init_from=str(tmp_path / "v130" / "checkpoint.npz"),
        )


def test_json_outputs_are_strict():
    """NaN / inf become null and NumPy values plain numbers: every JSON file written is strict JSON."""
    text = ck.dumps_strict({"a": float("nan"), "b": [np.float32(np.inf), 1.5], "c": (1, 2), "d": np.arange(2)})
    assert json.loads(text) == {"a": None, "b": [None, 1.5], "c": [1, 2], "d": [0, 1]}
    assert "NaN" not in text and "Infinity" not in text


def _bare_trainer(run):
    """A Trainer shell (no learner, nothing compiled) to exercise its log handling."""
    from asteroid_gnc.learning.train import Trainer

    tr = Trainer.__new__(Trainer)
    tr.run_dir, tr.log_path = str(run), str(run / "log.jsonl")
    return tr


def test_resume_drops_a_torn_last_log_line_and_refuses_a_corrupt_one(tmp_path, capsys):
    rows = [json.dumps({"updates": u, "kl": 0.01 * u}) for u in range(1, 6)]
    log = tmp_path / "log.jsonl"
    # a kill during the write of row 6 leaves part of it, without its newline
    log.write_text("\n".join(rows) + '\n{"updates": 6, "k')
    _bare_trainer(tmp_path)._truncate_log(4)
    assert [json.loads(x)["updates"] for x in log.read_text().splitlines()] == [1, 2, 3, 4]
    assert "torn last line 6" in capsys.readouterr().err
    # a damaged row before the last is not a torn write: the log is refused, naming file and line
    log.write_text(rows[0] + "\n" + "{garbage\n" + rows[2] + "\n")
    with pytest.raises(ck.CheckpointError, match=r"log\.jsonl: line 2"):
        _bare_trainer(tmp_path)._truncate_log(4)
    assert log.read_text().count("\n") == 3  # left as it was


def test_resume_restores_the_runs_own_settings(tmp_path, capsys, monkeypatch):
    """`train --run R --resume` restores the run's budget, cadences, architecture and preset from
    its config.json unless the command line names them, says which, and its banner names the
    run's architecture."""
    from asteroid_gnc import cli
    from asteroid_gnc.learning import train as T

    run = tmp_path / "r"
    run.mkdir()
    saved = PPOConfig(
        arch="compact",
        preset="paper",
        total_env_steps=12_345,
        test_every=3,
        test_episodes=16,
        checkpoint_every=7,
        seed=5,
        lr_policy=1e-4,
    )
    (run / "config.json").write_text(json.dumps(T.run_config(saved, {"reward.zeta": 30.0})))
    (run / "checkpoint.npz").write_bytes(b"")  # --resume needs one; the stand-in trainer never reads it
    got = []

    class FakeTrainer:  # records what the CLI would train with; nothing is built or compiled
        def __init__(self, run_dir, cfg, env_overrides, resume, progress, init_from):
            got.append((cfg, env_overrides, resume))
            self.cfg = cfg
            self.learner = type("L", (), {"n_devices": 2, "steps_per_update": 960})()

        def run(self):
            return {}

    monkeypatch.setattr(T, "Trainer", FakeTrainer)
    assert cli.main(["train", "--run", str(run), "--resume", "--quiet"]) == 0
    cfg, env, resume = got[-1]
    assert resume and cfg == saved
    err = capsys.readouterr().err
    assert "restored from" in err and "config.json" in err
    for s in ("total_env_steps=12345", "test_every=3", "test_episodes=16", "checkpoint_every=7", "arch=compact"):
        assert s in err, s
    assert "resuming compact on paper" in err and "12,345 env-steps" in err
    # what the command line names wins, the rest is still the run's
    assert cli.main(["train", "--run", str(run), "--resume", "--total-env-steps", "999", "--quiet"]) == 0
    cfg, _, _ = got[-1]
    assert cfg.total_env_steps == 999 and cfg.test_every == 3 and cfg.arch == "compact" and cfg.lr_policy == 1e-4
    err = capsys.readouterr().err
    assert "total_env_steps=" not in err and "test_every=3" in err
    # a corrupt config.json is a one-line error, exit 2
    (run / "config.json").write_text("{not json")
    assert cli.main(["train", "--run", str(run), "--resume", "--quiet"]) == 2
    assert "config.json" in capsys.readouterr().err


def test_two_trainers_cannot_share_a_run_folder(tmp_path, capsys):
    """An exclusive flock on RUN/train.lock: a second trainer on the folder fails at once (before
    anything is compiled), from the CLI with exit 2; a lock dies with its process, so a killed
    trainer never leaves a stale one."""
    import subprocess
    import sys
    import time

    from asteroid_gnc import cli
    from asteroid_gnc.learning.train import RunLock, RunLocked, Trainer

    run = str(tmp_path / "r")
    os.makedirs(run)
    held = RunLock(run)
    with pytest.raises(RunLocked, match="in use by another trainer"):
        RunLock(run)  # flock locks belong to open file descriptions: this conflicts in one process too
    t0 = time.perf_counter()
    with pytest.raises(RunLocked, match="in use"):
        Trainer(run, PPOConfig(**SMALL), progress=False, tensorboard=False)
    assert time.perf_counter() - t0 < 5.0  # refused before the learner is built
    assert cli.main(["train", "--run", run, "--arch", "compact", "--quiet"]) == 2
    assert "in use" in capsys.readouterr().err
    held.release()
    RunLock(run).release()  # free again
    # a trainer killed with SIGKILL: its lock goes with it
    code = (
        "import fcntl, sys, time\n"
        f"f = open({os.path.join(run, 'train.lock')!r}, 'a+')\n"
        "fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)\n"
        "print('locked', flush=True)\n"
        "time.sleep(60)\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "locked"
        with pytest.raises(RunLocked):
            RunLock(run)
    finally:
        p.kill()
        p.wait()
    RunLock(run).release()


def test_no_pickle_is_ever_loaded(tmp_path):
    """Every checkpoint and policy file goes through one reader, np.load(allow_pickle=False): a file
    holding a pickled object is refused and the pickle never runs."""
    import pathlib

    from asteroid_gnc.runtime import PolicyRuntime

    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    bad = tmp_path / "evil.npz"
    meta = json.dumps({"format_version": ck.FORMAT_VERSION, "kind": "policy"}).encode()
    np.savez(bad, evil=np.array([Evil()], dtype=object), __meta__=np.frombuffer(meta, np.uint8))
    with pytest.raises(ck.CheckpointError, match="readable"):
        ck.load_arrays(str(bad))
    with pytest.raises(ck.CheckpointError, match="readable"):
        PolicyRuntime.load(str(bad))
    assert not marker.exists()
    # and no other loader exists: no module of the package unpickles anything
    src = pathlib.Path(ck.__file__).resolve().parents[1]
    for f in src.rglob("*.py"):
        text = f.read_text()
        for s in ("import pickle", "allow_pickle=True", "pickle.load", "joblib", "torch.load"):
            assert s not in text, f"{f}: {s}"
    assert "allow_pickle=False" in pathlib.Path(ck.__file__).read_text()


def test_checkpoint_and_policy_files_are_written_atomically(tmp_path, monkeypatch):
    """save_arrays / atomic_write_bytes (checkpoints, policy files, config.json, figures, --json,
    --csv): a failure before the rename leaves the previous file whole and no temporary file."""
    path = str(tmp_path / "checkpoint.npz")
    ck.save_arrays(path, {"x": np.arange(3.0)}, {"kind": "checkpoint"})

    def crash(src, dst):
        raise OSError("killed before the rename")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="killed"):
        ck.save_arrays(path, {"x": np.zeros(5)}, {"kind": "checkpoint"})
    monkeypatch.undo()
    arrays, meta = ck.load_arrays(path, kind="checkpoint")
    np.testing.assert_array_equal(arrays["x"], np.arange(3.0))
    assert os.listdir(tmp_path) == ["checkpoint.npz"]


def test_init_from_a_policy_file_loads_its_policy_and_holds_it_during_the_value_warmup(tmp_path):
    """--init-from a policy file (no value network, no optimizer state in it): the run's policy
    network, log-std and normaliser are the file's exactly; the value network is this run's fresh
    one; for value_warmup_updates updates only the value network moves, then the policy does too.
    A policy file of another action distribution is refused, naming the setting."""
    from asteroid_gnc.learning import checkpoint as ckm
    from asteroid_gnc.learning.train import Trainer

    src = _trainer(tmp_path / "src", 8 * 60, dist="bernoulli")
    src.run()
    pol_path = str(tmp_path / "src" / "policy.npz")
    pol, _ = ckm.load_arrays(pol_path, kind="policy")
    cfg = PPOConfig(**dict(SMALL, dist="bernoulli", total_env_steps=3 * 8 * 60, value_warmup_updates=2))
    tr = Trainer(str(tmp_path / "ft"), cfg, progress=False, tensorboard=False, init_from=pol_path)
    fresh = ckm.tree_to_arrays(tr.learner.host_params(tr.learner.init_state())[0])

    def now():
        params, stats = tr.learner.host_params(tr.state)
        return ckm.tree_to_arrays(params), stats

    p, stats = now()
    for k, a in p.items():
        want = pol[k[1:]] if k[1:] in pol else fresh[k]  # ".policy.l1.weight" <- "policy.l1.weight"
        np.testing.assert_array_equal(a, want, err_msg=k)
    assert not any(k.startswith(".value") for k in (x[1:] for x in p) if k in pol)
    np.testing.assert_array_equal(np.asarray(stats.mean), pol["obs_mean"])
    np.testing.assert_array_equal(np.asarray(stats.count), pol["obs_count"])
    for i in range(3):
        tr.state, _ = tr.learner.update(tr.state)
        p, _ = now()
        policy_moved = any(not np.array_equal(p[k], pol[k[1:]]) for k in p if k[1:] in pol)
        value_moved = any(not np.array_equal(p[k], fresh[k]) for k in p if k.startswith(".value"))
        assert value_moved
        assert policy_moved == (i >= 2), f"update {i + 1}: policy moved = {policy_moved}"
    assert tr.meta()["init_from"]["from_policy_file"] and tr.meta()["init_from"]["env_steps"] == 8 * 60
    tr.close()
    with pytest.raises(ckm.CheckpointError, match="dist 'bernoulli', this run's is 'gaussian'"):
        Trainer(
            str(tmp_path / "g"),
            PPOConfig(**dict(SMALL, total_env_steps=8 * 60)),
            progress=False,
            tensorboard=False,
            init_from=pol_path,
        )
    with pytest.raises(ValueError, match="value_warmup_updates"):
        PPOConfig(value_warmup_updates=-1)


def test_learner_flies_the_range_scale_estimate_in_float64_behind_float32_buffers():
    """With task.range_scale_estimate the learner's simulation is float64 (the estimate's normal
    equations need it) and its rollouts float32; without it the simulation is float32 as always. One
    update runs and its episodes carry the estimate's state."""
    from asteroid_gnc.wrappers import AutoReset, Float32Face

    plain = Learner(PPOConfig(**SMALL, preset="aim-point"))
    assert plain.env.dtype == jnp.float32 and type(plain.auto) is AutoReset
    L = Learner(PPOConfig(**SMALL, preset="aim-point"), {"task.range_scale_estimate": True})
    assert L.env.dtype == jnp.float64 and isinstance(L.auto, Float32Face)
    ts = L.init_state()
    assert ts.obs.dtype == jnp.float32 and ts.env_carry[0].phys.r_A.dtype == jnp.float64
    assert ts.env_carry[0].nav is not None
    ts, m = L.update(ts)
    assert np.isfinite(float(m["step_reward"])) and int(m["updates"]) == 1
    assert ts.obs.dtype == jnp.float32
