"""The README's and docs' tables are the reports' tables: every marked block equals a fresh fill from
its source file, and no results table stands outside a block (asteroid_gnc.docs_sync)."""

import os

import pytest

from asteroid_gnc import docs_sync as ds

RESULT_WORDS = ("%", "good landing", "good hover", "validation", "fuel kg")


def _results_tables_outside_blocks(text: str) -> list[str]:
    """Header rows of the tables in ``text`` that report results and stand outside every block."""
    out, inside = [], False
    lines = text.split("\n")
    for i, ln in enumerate(lines):
        if ds.BEGIN.match(ln):
            inside = True
        elif ln.strip() == ds.END:
            inside = False
        elif (
            not inside
            and ln.startswith("|")
            and (i == 0 or not lines[i - 1].startswith("|"))
            and any(w in ln.lower() for w in RESULT_WORDS)
        ):
            out.append(ln[:100])
    return out


def test_every_block_matches_its_source_file():
    """Run `python -m asteroid_gnc.docs_sync` after a command rewrites a report (or after editing a
    shipped policy's metadata) to refill the blocks; this test names every block that is out of step."""
    assert ds.stale() == [], "stale blocks; run: python -m asteroid_gnc.docs_sync"


def test_no_results_table_outside_a_block():
    """A results table typed into a page would drift from the file it came from: each one must be an
    include of a report (or a generated block)."""
    bad = {}
    for page in ds.pages():
        with open(os.path.join(ds.ROOT, page), encoding="utf-8") as f:
            found = _results_tables_outside_blocks(f.read())
        if found:
            bad[page] = found
    assert bad == {}


def test_fill_selects_a_section_and_a_table_and_rebases_links(tmp_path):
    (tmp_path / "reports" / "sub").mkdir(parents=True)
    (tmp_path / "docs").mkdir()
    (tmp_path / "reports" / "sub" / "r.md").write_text(
        "# r\n\nMade by `cmd`.\n\n## First part\n\n| a | b |\n|---|---|\n| 1 | 2 |\n\n"
        "| c | d |\n|---|---|\n| 3 | 4 |\n\n![fig](fig.png) see [other](../other.md#x)\n\n## Second\n\nlast\n"
    )
    page = "docs/p.md"
    assert ds.fill("reports/sub/r.md#first-part table=2", page, str(tmp_path)) == "| c | d |\n|---|---|\n| 3 | 4 |"
    section = ds.fill("reports/sub/r.md#first-part", page, str(tmp_path))
    assert "![fig](../reports/sub/fig.png)" in section and "[other](../reports/other.md#x)" in section
    assert "Second" not in section and "| 1 | 2 |" in section
    whole = ds.fill("reports/sub/r.md", page, str(tmp_path))
    assert not whole.startswith("# r") and whole.startswith("Made by")
    with pytest.raises(ds.SyncError, match="table 3"):
        ds.fill("reports/sub/r.md#first-part table=3", page, str(tmp_path))
    with pytest.raises(ds.SyncError, match="no heading"):
        ds.fill("reports/sub/r.md#nope", page, str(tmp_path))
    with pytest.raises(ds.SyncError, match="does not exist"):
        ds.fill("reports/missing.md", page, str(tmp_path))
    # a source still being produced: the block says which command writes it
    note = ds.fill("reports/campaigns/robustness/table.md optional", page, str(tmp_path))
    assert "asteroid-gnc campaign robustness" in note and "docs_sync" in note


def test_refresh_refills_a_stale_block_and_leaves_the_rest(tmp_path):
    (tmp_path / "reports").mkdir()
    (tmp_path / "reports" / "t.md").write_text("| x | y % |\n|---|---|\n| 1 | 99.50 |\n")
    text = "# Page\n\nprose\n\n<!-- include reports/t.md table=1 -->\n| x | y % |\n|---|---|\n| 1 | 97.00 |\n<!-- end include -->\n\nmore\n"
    new = ds.refresh(text, "README.md", str(tmp_path))
    assert "| 1 | 99.50 |" in new and "97.00" not in new
    assert new.startswith("# Page\n\nprose\n") and new.endswith("<!-- end include -->\n\nmore\n")
    assert ds.refresh(new, "README.md", str(tmp_path)) == new  # a fresh fill is a fixed point
    with pytest.raises(ds.SyncError, match="no '<!-- end include -->'"):
        ds.blocks("<!-- include reports/t.md -->\n| a |\n", "README.md")
    assert _results_tables_outside_blocks(new) == []
    assert _results_tables_outside_blocks("| case | good landing % |\n|---|---|\n| a | 1 |\n") != []


def test_the_policy_contract_is_read_from_the_policy_metadata():
    """docs/deploying.md's table of each shipped policy's observation contract (v0, tau, task mode,
    frame, re-alignment) is generated from its metadata: the same values the runtime and the
    simulator read (policies.trained.training_observation)."""
    from asteroid_gnc.policies.trained import shipped_names, training_observation

    table = ds.policy_contract()
    for name in shipped_names():
        o = training_observation(name)
        row = next(r for r in table.splitlines() if r.startswith(f"| `{name}` |"))
        assert f"| {o['task.target']} |" in row and f"| {o['reward.v0_ms']:g} | {o['reward.tau_s']:g} |" in row
        assert ("carried by the asteroid" in row) == (o["task.seeker_frame"] == "asteroid")
    with open(os.path.join(ds.ROOT, "docs", "deploying.md"), encoding="utf-8") as f:
        assert "<!-- include generated:policy-contract -->" in f.read()


def test_the_readme_is_a_landing_page():
    """The README stays short and starts with the two commands; the results live in docs/results.md."""
    with open(os.path.join(ds.ROOT, "README.md"), encoding="utf-8") as f:
        text = f.read()
    assert len(text.splitlines()) <= 120
    first_code = text.split("```bash\n", 1)[1].split("```", 1)[0]
    assert first_code.startswith("./scripts/run.sh") and "./scripts/test.sh" in first_code
    with open(os.path.join(ds.ROOT, ".ci", "run"), encoding="utf-8") as f:
        assert "./scripts/test.sh --all" in f.read()


def test_the_shapes_table_reads_the_evaluate_files_and_refuses_others(tmp_path):
    import json

    from asteroid_gnc import docs_sync as D

    os.makedirs(tmp_path / "reports" / "shapes")
    stat = {"mean": 40.0, "std": 1.0, "max": 60.0, "n": 1}
    for policy, preset, episodes, seed, _ in D.SHAPE_RUNS:
        doc = {
            "policy": policy, "preset": preset, "episodes": episodes, "seed": seed, "dtype": "float64",
            "good_landing_pct": 99.5, "good_landing_ci95": [98.0, 99.9], "good_landing_aim_pct": 99.0,
            "good_landing_aim_ci95": [97.0, 99.8], "floor_feasible_pct": 100.0,
            "good_landing_aim_of_feasible_pct": 99.0, "good_landing_aim_of_feasible_ci95": [97.0, 99.8],
            "failures_aim": {"position": 2}, "causes": {"landed": episodes - 1, "contact": 1},
            "miss_aim_point_cm": stat, "fuel_kg": {"mean": 0.7, "std": 0.1, "max": 0.9, "n": 1},
            "site_rejected_pct": 1.25, "site_unreachable_episodes": 0,
        }  # fmt: skip
        with open(tmp_path / "reports" / "shapes" / f"{policy}-{preset}.json", "w") as f:
            json.dump(doc, f)
    text = D.shapes_table(str(tmp_path))
    assert text.count("\n| `") == len(D.SHAPE_RUNS)
    assert "| 99.00 [97.00, 99.80] |" in text and "| position 2 | 1 (< 2.78 %) | 1.25 / 0 |" in text  # 1 of 200
    assert "| 1 (< 0.56 %) |" in text  # 1 of 1,000: Wilson upper bound 0.564 %
    path = tmp_path / "reports" / "shapes" / "aim-itokawa.json"
    doc = json.loads(path.read_text())
    doc["episodes"] = 7
    path.write_text(json.dumps(doc))
    with pytest.raises(D.SyncError, match="not the output of asteroid-gnc evaluate --policy aim --preset itokawa"):
        D.shapes_table(str(tmp_path))
