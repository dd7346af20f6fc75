"""Training sweeps: recipes x seeds as Ray tasks, one row per run, each the run's own validation; a
failed run is reported and does not stop the others. (A rerun resumes each run: that is the recipe's
own resume, tested in test_recipe.py.)"""

import json
import os

import pytest

from asteroid_gnc.learning import checkpoint as ck
from asteroid_gnc.sweep import run_sweep, write_sweep_tables

from .test_recipe import TINY

ONE_STAGE = TINY[: TINY.index('[[stage]]\nname = "sharpen"')] + TINY[TINY.index("[validation]") :]


def test_sweep_on_ray_trains_every_seed_and_reports_a_failed_run(tmp_path):
    rec = tmp_path / "tiny.toml"
    rec.write_text(ONE_STAGE)
    out = str(tmp_path / "sweep")
    # seed 4's folder already holds another run: that run fails, seed 3 trains
    os.makedirs(os.path.join(out, "tiny-seed4"))
    with open(os.path.join(out, "tiny-seed4", "recipe.json"), "w") as f:
        json.dump({"recipe": "other", "recipe_sha256": "0" * 16, "seed": 4}, f)
    rows = run_sweep([str(rec)], [3, 4], out, backend="ray", log=lambda m: None)
    assert [(r["recipe"], r["seed"]) for r in rows] == [("tiny", 3), ("tiny", 4)]
    assert rows[0]["status"] == "done" and rows[0]["devices"] == 1
    assert rows[1]["status"].startswith("failed: RecipeError") and "holds a run of 'other'" in rows[1]["status"]
    _, meta = ck.load_arrays(os.path.join(out, "tiny-seed3", "policy.npz"), kind="policy")
    best = meta["provenance"]["validation"][meta["provenance"]["chosen"]]
    assert rows[0]["good_landing_pct"] == best["good_landing_pct"] and rows[0]["chosen"] == meta["provenance"]["chosen"]
    assert meta["provenance"]["seed"] == 3
    csv_path, md_path = write_sweep_tables(rows, out)
    text = open(md_path).read()
    assert "| tiny | 3 | done |" in text and "| tiny | 1 |" in text and "failed: RecipeError" in text


def test_sweep_refuses_a_bad_recipe_before_training(tmp_path):
    from asteroid_gnc.recipe import RecipeError

    with pytest.raises(RecipeError, match="unknown recipe"):
        run_sweep(["no-such-recipe"], [0], str(tmp_path / "s"))
    with pytest.raises(ValueError, match="share a folder"):
        run_sweep(["compact"], [1, 1], str(tmp_path / "s"))
