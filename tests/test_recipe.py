"""Training recipes: file checks, a two-stage run end to end, bit-exact resume after a stop inside a
stage, validation and the provenance of the policy file it writes."""

import json
import os

import numpy as np
import pytest

from asteroid_gnc import recipe as R
from asteroid_gnc.learning import checkpoint as ck

TINY = """
name = "tiny"
description = "two tiny stages"
arch = "compact"
preset = "paper"
seed = 3

[ppo]
dist = "bernoulli"
n_envs = 8
rollout_steps = 60
bptt_chunk = 20
minibatches = 2
epochs = 1
checkpoint_every = 1
test_every = 1
test_episodes = 4

[env]
"reward.zeta" = 30.0

[[stage]]
name = "main"
total_env_steps = 960

[[stage]]
name = "sharpen"
total_env_steps = 960
ppo = { init_sharpen = 2.0 }  # same learning rates: stage 2 reuses stage 1's compiled update

[validation]
preset = "paper"
seed = 2
episodes = 4
"""


BARE = 'name = "x"\narch = "compact"\npreset = "paper"\n[[stage]]\nname = "a"\ntotal_env_steps = 960\n[validation]\n'


@pytest.fixture()
def tiny(tmp_path):
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    return R.load_recipe(str(p))


def test_validation_flies_its_preset_with_its_overrides(tmp_path):
    """``validation.set`` widens the validation episodes (the robust ``aim`` recipe validates on the
    ranges it trains on): the validation config carries them, and a set that is not a table is refused."""
    rec = R.load_recipe("aim")
    cfg = R.validation_config(rec)
    assert cfg.asteroid.spin_rate_range_rads == tuple(rec.validation["set"]["asteroid.spin_rate_range_rads"])
    assert cfg.spacecraft.com_offset_max_m == rec.validation["set"]["spacecraft.com_offset_max_m"] != 0.1
    assert cfg.task.target == "aim_point"
    # the widened validation is what the last stages train on
    assert rec.stage_config(2)[1]["asteroid.spin_rate_range_rads"] == [1e-6, 2e-3]
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.replace("[validation]", "[validation]\nset = 5"))
    with pytest.raises(R.RecipeError, match="validation.set"):
        R.load_recipe(str(bad))
    wrong = tmp_path / "wrong.toml"
    wrong.write_text(TINY.replace("[validation]", '[validation]\nset = { "asteroid.spin_rate_range_rads" = [1, 0] }'))
    with pytest.raises(R.RecipeError, match="spin_rate_range_rads"):
        R.load_recipe(str(wrong))


def test_shipped_recipes_load_and_stay_within_their_budgets():
    names = R.recipe_names()
    assert {"compact", "paper", "small-lander", "aim"} <= set(names)
    for n in names:
        rec = R.load_recipe(n)
        total = sum(s.total_env_steps for s in rec.stages)
        assert rec.name == n and total <= 50_000_000  # ~25 min on 2 CPU cores at most
        assert rec.validation["seed"] not in (0, 1)  # the reported Monte Carlo seeds stay unseen
        for i in range(len(rec.stages)):
            cfg, _ = rec.stage_config(i)
            assert cfg.test_seed != rec.validation["seed"]
    assert sum(s.total_env_steps for s in R.load_recipe("compact").stages) <= 20_000_000


@pytest.mark.parametrize(
    "bad, match",
    [
        ('name = "x"\narch = "compact"\npreset = "paper"\n[validation]\n', "missing 'stage'"),
        (TINY.replace('name = "main"', 'name = "main"\nbogus = 1'), "unknown keys bogus"),
        (TINY.replace("epochs = 1", "epochs = 0"), "epochs"),
        (TINY.replace('"reward.zeta" = 30.0', '"reward.no_such" = 1.0'), "no_such"),
        (TINY.replace("[ppo]", "[ppo]\nseed = 4"), "belong to the recipe"),
        (TINY.replace("episodes = 4", "episodes = 0"), "validation.episodes"),
        (
            TINY.replace(
                'name = "main"\ntotal_env_steps = 960',
                'name = "main"\ntotal_env_steps = 960\nppo = { init_sharpen = 2.0 }',
            ),
            "previous stage",
        ),
        ("name = [", "not valid TOML"),
        (TINY.replace("seed = 3", 'seed = 3\ninit_from = "tiny"'), "its own output"),
        (TINY.replace("seed = 3", 'seed = 3\ninit_from = "no-such-policy.npz"'), "neither a shipped policy"),
        (TINY.replace("seed = 3", "seed = 3\ninit_from = 3"), "init_from = 3: expected"),
        (TINY.replace('name = "tiny"', 'name = "../x"'), "letters, digits"),
        (TINY.replace('preset = "paper"\nseed = 2', 'preset = "hover"\nseed = 2'), "no stage trains in"),
        # fields of the wrong type: one line naming the key and what is allowed
        ("stage = [1]\n" + BARE.split("[[stage]]")[0] + "[validation]\n", r"stage = \[1\]: expected \[\[stage\]\]"),
        ("validation = 5\n" + BARE.split("[validation]")[0], "validation = 5: expected a table"),
        ("ppo = 5\n" + BARE, "ppo = 5: expected a table"),
        ("env = [1]\n" + BARE, r"env = \[1\]: expected a table"),
        (TINY.replace('name = "main"', "name = 7"), "stage 1: name = 7: expected a string"),
        (TINY.replace('name = "sharpen"', 'name = "main"'), "stage names main given twice"),
        (TINY.replace('name = "tiny"', "name = ['tiny']"), r"name = \['tiny'\]: expected a string"),
        (TINY.replace('arch = "compact"', "arch = 1"), "arch = 1: expected a string"),
        (TINY.replace('name = "main"', 'name = "main"\nenv = 3'), "stage 1: env = 3: expected a table"),
        (
            TINY.replace("total_env_steps = 960", "total_env_steps = 1e3", 1),
            "total_env_steps = 1000.0: expected an integer",
        ),
        (TINY.replace("total_env_steps = 960", "total_env_steps = 10000000000000", 1), r"1 \.\. 1,000,000,000,000"),
        (
            TINY.replace("episodes = 4", "episodes = 20000000"),
            r"validation.episodes = 20000000: expected an integer in 1 \.\. 10,000,000",
        ),
        (
            TINY.replace("seed = 3", "seed = 4294967296"),
            r"seed = 4294967296: expected an integer in 0 \.\. 2,147,483,647",
        ),
        (
            TINY.replace('preset = "paper"\nseed = 2', "preset = 2\nseed = 2"),
            "validation.preset = 2: expected a preset",
        ),
    ],
)
def test_bad_recipes_are_rejected_with_the_reason(tmp_path, bad, match):
    p = tmp_path / "bad.toml"
    p.write_text(bad)
    with pytest.raises(R.RecipeError, match=match) as e:
        R.load_recipe(str(p))
    assert str(e.value).startswith(str(p)) and "\n" not in str(e.value)
    with pytest.raises(R.RecipeError, match="unknown recipe"):
        R.load_recipe("no-such-recipe")


def test_validation_flies_only_the_stages_of_its_task_mode(tmp_path):
    """A recipe whose stages change task mode (aim-point stages, then hover) validates only the
    candidates of the validation preset's mode: a policy flies in its own mode, so an aim-point
    candidate would be judged on the aim point, not on the transfer."""
    text = TINY.replace('[[stage]]\nname = "main"', '[[stage]]\nname = "main"\nenv = { "task.target" = "aim_point" }')
    p = tmp_path / "mixed.toml"
    p.write_text(
        text.replace('preset = "paper"\nseed = 2', 'preset = "hover"\nseed = 2').replace(
            'preset = "paper"\nseed = 3', 'preset = "hover"\nseed = 3'
        )
    )
    rec = R.load_recipe(str(p))
    assert [R.stage_task(rec, i) for i in range(2)] == ["aim_point", "hover"]
    run = tmp_path / "run"
    for i, st in enumerate(rec.stages):
        d = R.stage_dir(str(run), i, st)
        os.makedirs(d)
        for f in ("best.npz", "policy.npz"):
            open(os.path.join(d, f), "wb").close()
    got = [os.path.relpath(c, run) for c in R.validation_candidates(rec, str(run))]
    assert got == ["2-sharpen/best.npz", "2-sharpen/policy.npz"]
    p.write_text(TINY)  # one mode throughout: every stage's best and the last stage's final policy
    rec = R.load_recipe(str(p))
    got = [os.path.relpath(c, run) for c in R.validation_candidates(rec, str(run))]
    assert got == ["1-main/best.npz", "2-sharpen/best.npz", "2-sharpen/policy.npz"]


def _arrays(path):
    a, m = ck.load_arrays(path)
    return a, m


def test_recipe_runs_validates_and_resumes_bit_exactly(tmp_path, tiny, monkeypatch):
    logs = []
    meta = R.run_recipe(tiny, str(tmp_path / "a"), progress=False, log=logs.append, tensorboard=False)
    pv = meta["provenance"]
    assert pv["recipe"] == "tiny" and pv["seed"] == 3 and pv["recipe_sha256"] == tiny.sha256
    assert pv["recipe_source"] == TINY and pv["chosen"] in pv["validation"]
    assert set(pv["validation"]) == {"1-main/best.npz", "2-sharpen/best.npz", "2-sharpen/policy.npz"}
    for v in pv["validation"].values():
        assert v["episodes"] == 4 and v["seed"] == 2 and 0.0 <= v["good_landing_pct"] <= 100.0
        assert "good_landing_aim_pct" in v
    # the second stage started from the first one's final checkpoint
    st2 = json.load(open(tmp_path / "a" / "2-sharpen" / "policy.json"))
    assert st2["init_from"]["path"].endswith(os.path.join("1-main", "checkpoint.npz"))
    assert st2["total_all_stages"]["env_steps"] == 2 * 960
    with open(tmp_path / "a" / "policy.json") as f:
        assert json.load(f)["provenance"]["chosen"] == pv["chosen"]

    # b: the same recipe stopped inside stage 2 (its trainer dies after one update), then rerun
    from asteroid_gnc.learning import train as T

    real = T.Learner.update
    calls = {"n": 0}

    def dying(self, state):
        calls["n"] += 1
        if calls["n"] == 4:  # stage 1 has 2 updates; die in stage 2's second
            raise RuntimeError("killed")
        return real(self, state)

    monkeypatch.setattr(T.Learner, "update", dying)
    with pytest.raises(RuntimeError, match="killed"):
        R.run_recipe(tiny, str(tmp_path / "b"), progress=False, log=logs.append, tensorboard=False)
    monkeypatch.setattr(T.Learner, "update", real)
    assert not os.path.exists(tmp_path / "b" / "policy.npz")
    meta_b = R.run_recipe(tiny, str(tmp_path / "b"), progress=False, log=logs.append, tensorboard=False)
    assert any("stage 1/2 main: done" in m for m in logs) and any("resuming" in m for m in logs)
    for stage in ("1-main", "2-sharpen"):
        a_arr, a_meta = _arrays(str(tmp_path / "a" / stage / "checkpoint.npz"))
        b_arr, b_meta = _arrays(str(tmp_path / "b" / stage / "checkpoint.npz"))
        assert a_meta["updates"] == b_meta["updates"] == 2
        for k in a_arr:
            np.testing.assert_array_equal(a_arr[k], b_arr[k], err_msg=f"{stage} {k}")
    assert meta_b["provenance"]["validation"] == pv["validation"]
    a_pol, _ = _arrays(str(tmp_path / "a" / "policy.npz"))
    b_pol, _ = _arrays(str(tmp_path / "b" / "policy.npz"))
    for k in a_pol:
        np.testing.assert_array_equal(a_pol[k], b_pol[k], err_msg=k)
    # a run folder belongs to one recipe and seed
    with pytest.raises(R.RecipeError, match="seed 3"):
        R.run_recipe(tiny, str(tmp_path / "b"), seed=4, progress=False, log=logs.append, tensorboard=False)


def test_a_recipe_run_folder_in_use_is_refused_at_once(tmp_path, tiny):
    from asteroid_gnc.learning.train import RunLock, RunLocked

    run = str(tmp_path / "a")
    os.makedirs(run)
    held = RunLock(run)
    try:
        with pytest.raises(RunLocked, match="in use"):
            R.run_recipe(tiny, run, progress=False, log=lambda m: None, tensorboard=False)
    finally:
        held.release()
    assert not os.path.exists(os.path.join(run, "recipe.json"))  # nothing was started


def test_a_recipe_can_start_from_a_policy_file(tmp_path):
    """init_from: the first stage starts from a policy file (a shipped name or a path), which may
    then be sharpened in that stage; the provenance records the file and its hash, and a run folder
    belongs to the file it started from."""
    text = TINY.replace("seed = 3", 'seed = 3\ninit_from = "compact"').replace(
        'name = "main"\ntotal_env_steps = 960',
        'name = "main"\ntotal_env_steps = 960\nppo = { value_warmup_updates = 1 }',
    )
    p = tmp_path / "ft.toml"
    p.write_text(text)
    rec = R.load_recipe(str(p))
    assert rec.init_from == ck.shipped_path("compact")
    meta = R.run_recipe(rec, str(tmp_path / "run"), progress=False, log=lambda m: None, tensorboard=False)
    sha = R._sha256_file(ck.shipped_path("compact"))
    assert meta["provenance"]["init_from"] == {"path": ck.shipped_path("compact"), "sha256": sha}
    st1 = json.load(open(tmp_path / "run" / "1-main" / "policy.json"))
    assert st1["init_from"]["path"] == ck.shipped_path("compact") and st1["init_from"]["from_policy_file"]
    assert json.load(open(tmp_path / "run" / "recipe.json"))["init_sha256"] == sha


def test_a_recipe_with_the_range_scale_estimate_asks_for_float64(tmp_path):
    """The train command turns on JAX x64 (before JAX starts) only for a recipe that flies the on-board
    range-scale estimate in its env, a stage's env or its validation; the shipped recipes do not."""
    from asteroid_gnc.cli import _recipe_needs_x64

    assert not any(_recipe_needs_x64(n) for n in R.recipe_names())
    on = '"task.range_scale_estimate" = true'
    aim = TINY.replace('preset = "paper"', 'preset = "aim-point"')
    for where, text in (
        ("env", aim.replace("[env]\n", f"[env]\n{on}\n")),
        ("stage", aim.replace('name = "sharpen"\n', f'name = "sharpen"\nenv = {{ {on} }}\n')),
        ("validation", aim.replace("seed = 2\nepisodes = 4\n", f"seed = 2\nepisodes = 4\nset = {{ {on} }}\n")),
    ):
        p = tmp_path / f"{where}.toml"
        p.write_text(text)
        assert _recipe_needs_x64(str(p)), where
        R.load_recipe(str(p))  # a valid recipe
    p = tmp_path / "off.toml"
    p.write_text(TINY.replace("[env]\n", '[env]\n"task.range_scale_estimate" = false\n'))
    assert not _recipe_needs_x64(str(p))
