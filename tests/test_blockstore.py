"""A Monte Carlo through a block store: killed after any block and run again, it gives the results of
one uninterrupted run bit for bit; another run's store, or a damaged block file, is caught."""

import json
import os

import numpy as np
import pytest

from asteroid_gnc import cli
from asteroid_gnc.blockstore import BlockStore, run_identity
from asteroid_gnc.config import make_config
from asteroid_gnc.env import Env
from asteroid_gnc.evaluation import monte_carlo
from asteroid_gnc.overrides import with_overrides
from asteroid_gnc.policies import make_policy

# the short episodes of tests/test_distributed.py (200 s limit), so that five blocks fly in seconds
SHORTER = {"task.time_limit_s": 200.0, "spacecraft.com_offset_max_m": 0.05, "sim.dtype": "float64"}
EPISODES, BLOCK, SEED = 9, 2, 4  # five blocks, the last one padded


@pytest.fixture(scope="module")
def setup():
    cfg = with_overrides(make_config("paper"), SHORTER)
    env = Env(cfg)
    pol = make_policy("scripted", env)
    full = monte_carlo(env, pol, EPISODES, seed=SEED, progress=False, block=BLOCK)
    return cfg, env, pol, full


def _identity(cfg, seed=SEED):
    return run_identity(cfg, "scripted", "sample", seed, EPISODES, BLOCK, 64)


def _assert_same(a, b):
    keys = [k for k, v in a.items() if isinstance(v, np.ndarray)]
    assert len(keys) > 30 and set(keys) == {k for k, v in b.items() if isinstance(v, np.ndarray)}
    for k in keys:
        assert np.array_equal(a[k], b[k]), k


class Killed(Exception):
    pass


def test_a_run_killed_after_two_blocks_goes_on_to_the_same_results(setup, tmp_path):
    cfg, env, pol, full = setup
    store = BlockStore(str(tmp_path / "mc"), _identity(cfg))
    saved = []
    real_save = store.save

    def save_then_die(b, cols, wall_s):
        real_save(b, cols, wall_s)
        saved.append(b)
        if len(saved) == 2:
            raise Killed

    store.save = save_then_die
    with pytest.raises(Killed):
        monte_carlo(env, pol, EPISODES, seed=SEED, progress=False, block=BLOCK, store=store)
    assert sorted(os.listdir(tmp_path / "mc")) == ["block-00000.npz", "block-00001.npz", "run.json"]
    again = BlockStore(str(tmp_path / "mc"), _identity(cfg))
    res = monte_carlo(env, pol, EPISODES, seed=SEED, progress=False, block=BLOCK, store=again)
    assert res["blocks_stored"] == 2 and res["cause"].shape == (EPISODES,)
    _assert_same(res, full)
    assert len(os.listdir(tmp_path / "mc")) == 6  # five blocks and run.json
    third = monte_carlo(env, pol, EPISODES, seed=SEED, progress=False, block=BLOCK, store=again)
    assert third["blocks_stored"] == 5  # nothing flown
    _assert_same(third, full)
    assert third["wall_s"] == pytest.approx(res["wall_s"], rel=1e-12)  # the flying time of the blocks


def test_another_runs_store_is_refused_naming_what_differs(setup, tmp_path):
    cfg, *_ = setup
    BlockStore(str(tmp_path / "mc"), _identity(cfg))
    with pytest.raises(ValueError, match=r"another run \(differs in seed\)"):
        BlockStore(str(tmp_path / "mc"), _identity(cfg, seed=SEED + 1))
    other = with_overrides(cfg, {"task.time_limit_s": 300.0})
    with pytest.raises(ValueError, match=r"config\.task\.time_limit_s"):
        BlockStore(str(tmp_path / "mc"), _identity(other))
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="not a folder"):
        BlockStore(str(tmp_path / "file"), _identity(cfg))


def test_a_damaged_or_foreign_block_file_is_flown_again(setup, tmp_path):
    cfg, env, pol, full = setup
    store = BlockStore(str(tmp_path / "mc"), _identity(cfg))
    monte_carlo(env, pol, EPISODES, seed=SEED, progress=False, block=BLOCK, store=store)
    with open(store.block_path(1), "r+b") as f:  # a write cut short
        f.truncate(100)
    os.replace(store.block_path(3), store.block_path(2))  # block 3's file under block 2's name
    logged = []
    store = BlockStore(str(tmp_path / "mc"), _identity(cfg), log=logged.append)
    res = monte_carlo(env, pol, EPISODES, seed=SEED, progress=False, block=BLOCK, store=store)
    assert res["blocks_stored"] == 2  # blocks 0 and 4; 1, 2 and 3 flown again
    assert len(logged) == 2 and "not a readable .npz" in logged[0] and "not block 2 of this run" in logged[1]
    _assert_same(res, full)


def test_a_block_missing_a_column_is_flown_again_and_a_store_of_another_run_is_refused(setup, tmp_path):
    from asteroid_gnc.learning.checkpoint import load_arrays, save_arrays

    cfg, env, pol, full = setup
    store = BlockStore(str(tmp_path / "mc"), _identity(cfg))
    monte_carlo(env, pol, EPISODES, seed=SEED, progress=False, block=BLOCK, store=store)
    arrays, meta = load_arrays(store.block_path(1))
    arrays.pop("param/range_bias")  # the metadata still lists it
    save_arrays(store.block_path(1), arrays, meta)
    logged = []
    store = BlockStore(str(tmp_path / "mc"), _identity(cfg), log=logged.append)
    res = monte_carlo(env, pol, EPISODES, seed=SEED, progress=False, block=BLOCK, store=store)
    assert res["blocks_stored"] == 4 and "columns are not those its metadata lists" in logged[0]
    _assert_same(res, full)
    with pytest.raises(ValueError, match=r"another run than the one asked \(differs in seed\)"):
        monte_carlo(env, pol, EPISODES, seed=SEED + 1, progress=False, block=BLOCK, store=store)
    with pytest.raises(ValueError, match=r"differs in block, episodes"):
        monte_carlo(env, pol, 4, seed=SEED, progress=False, block=4, store=store)


def test_the_identity_follows_the_policy_file_not_its_path(tmp_path, monkeypatch):
    import shutil

    from asteroid_gnc.policies.trained import shipped_path

    cfg = with_overrides(make_config("paper"), SHORTER)
    shutil.copy(shipped_path("compact"), tmp_path / "p.npz")
    monkeypatch.chdir(tmp_path)
    a = run_identity(cfg, "p.npz", "greedy", 0, 10, 5, 64)
    b = run_identity(cfg, "./p.npz", "greedy", 0, 10, 5, 64)
    c = run_identity(cfg, "compact", "greedy", 0, 10, 5, 64)
    assert a["policy"] == b["policy"] == c["policy"] and a["policy"].startswith("sha256:")
    BlockStore(str(tmp_path / "mc"), a)
    BlockStore(str(tmp_path / "mc"), c)  # the same file by its shipped name: the same run
    shutil.copy(shipped_path("aim"), tmp_path / "p.npz")
    with pytest.raises(ValueError, match=r"differs in policy\)"):
        BlockStore(str(tmp_path / "mc"), run_identity(cfg, "p.npz", "greedy", 0, 10, 5, 64))
    assert "source_sha256" in a and "jax" in a and a["jax"].endswith(("x64=True", "x64=False"))


def test_cli_store_resumes_and_refuses_bad_combinations(tmp_path, capsys):
    base = ["evaluate", "--policy", "scripted", "--episodes", "3", "--block", "2", "--seed", "1", "--quiet",
            *sum((["--set", f"{k}={v}"] for k, v in SHORTER.items()), [])]  # fmt: skip
    store = str(tmp_path / "mc")
    assert cli.main([*base, "--store", store, "--json", str(tmp_path / "a.json")]) == 0
    assert cli.main([*base, "--store", store, "--json", str(tmp_path / "b.json")]) == 0
    a, b = (json.loads((tmp_path / f"{n}.json").read_text()) for n in "ab")
    assert b["blocks_stored"] == 2 and a["blocks_stored"] == 0
    for k in ("good_landing_pct", "terminal_position_cm", "fuel_kg", "causes"):
        assert a[k] == b[k], k
    capsys.readouterr()
    assert cli.main([*base, "--seed", "2", "--store", store]) == 2
    assert "holds blocks of another run (differs in seed)" in capsys.readouterr().err
    assert cli.main([*base, "--store", store, "--backend", "ray"]) == 2
    assert "--store flies in this process" in capsys.readouterr().err
    missing = str(tmp_path / "missing")  # a policy file that is not there: no store is made
    assert cli.main([*base, "--policy", str(tmp_path / "nope.npz"), "--store", missing]) == 2
    assert "nope.npz" in capsys.readouterr().err and not os.path.exists(os.path.join(missing, "run.json"))
