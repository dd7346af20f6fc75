"""Training sweeps: recipes x seeds, one row per run, each the run's own validation; a failed run is
reported in its row and does not stop the others, in process and as Ray tasks. (A rerun resumes each
run: that is the recipe's own resume, tested in test_recipe.py.)"""

import json
import os

import pytest

from asteroid_gnc.learning import checkpoint as ck
from asteroid_gnc.sweep import run_sweep, write_sweep_tables

from .test_recipe import TINY

ONE_STAGE = TINY[: TINY.index('[[stage]]\nname = "sharpen"')] + TINY[TINY.index("[validation]") :]


def _occupied(out, seed):  # a folder that already holds another run: that run of the sweep fails
    os.makedirs(os.path.join(out, f"tiny-seed{seed}"))
    with open(os.path.join(out, f"tiny-seed{seed}", "recipe.json"), "w") as f:
        json.dump({"recipe": "other", "recipe_sha256": "0" * 16, "seed": seed}, f)


def test_sweep_trains_every_seed_and_reports_a_failed_run(tmp_path):
    rec = tmp_path / "tiny.toml"
    rec.write_text(ONE_STAGE)
    out = str(tmp_path / "sweep")
    _occupied(out, 4)
    rows = run_sweep([str(rec)], [4, 3], out, log=lambda m: None)
    assert [(r["recipe"], r["seed"]) for r in rows] == [("tiny", 4), ("tiny", 3)]
    assert rows[0]["status"].startswith("failed: RecipeError") and "holds a run of 'other'" in rows[0]["status"]
    assert rows[1]["status"] == "done" and rows[1]["devices"] >= 1
    _, meta = ck.load_arrays(os.path.join(out, "tiny-seed3", "policy.npz"), kind="policy")
    best = meta["provenance"]["validation"][meta["provenance"]["chosen"]]
    assert rows[1]["good_landing_pct"] == best["good_landing_pct"] and rows[1]["chosen"] == meta["provenance"]["chosen"]
    assert meta["provenance"]["seed"] == 3
    csv_path, md_path = write_sweep_tables(rows, out)
    text = open(md_path).read()
    assert "| tiny | 3 | done |" in text and "| tiny | 1 |" in text and "failed: RecipeError" in text


def test_sweep_on_ray_runs_each_run_as_a_task(tmp_path):
    rec = tmp_path / "tiny.toml"
    rec.write_text(ONE_STAGE)
    out = str(tmp_path / "sweep")
    for s in (5, 6):
        _occupied(out, s)
    rows = run_sweep([str(rec)], [5, 6], out, backend="ray", log=lambda m: None)
    # the worker ran the recipe (and hit the folder's other run): the row comes back from the task
    assert [r["seed"] for r in rows] == [5, 6] and all("holds a run of 'other'" in r["status"] for r in rows)
    assert all(r["devices"] == 1 for r in rows)  # one XLA host device per run (cpus_per_run = 1)
    with pytest.raises(ValueError, match="could never start"):
        run_sweep([str(rec)], [7], out, backend="ray", cpus_per_run=4096, log=lambda m: None)


def test_sweep_refuses_a_bad_recipe_before_training(tmp_path):
    from asteroid_gnc.recipe import RecipeError

    with pytest.raises(RecipeError, match="unknown recipe"):
        run_sweep(["no-such-recipe"], [0], str(tmp_path / "s"))
    with pytest.raises(ValueError, match="share a folder"):
        run_sweep(["compact"], [1, 1], str(tmp_path / "s"))
