"""Campaigns: the file is checked before anything flies, the grid expands as written, every cell is the
Monte Carlo it names, a rerun flies only what is missing, and the table and heat map are written."""

import csv
import json
import os
import tomllib

import pytest

from asteroid_gnc import cli
from asteroid_gnc.campaign import CampaignError, campaign_names, load_campaign, run_campaign, write_tables
from asteroid_gnc.config import make_config
from asteroid_gnc.env import Env
from asteroid_gnc.evaluation import monte_carlo, summarize
from asteroid_gnc.overrides import with_overrides
from asteroid_gnc.policies import make_policy

# its cells (200 and 300 s, small) are the configs of tests/test_distributed.py (2-episode blocks): one
# compiled Monte Carlo each, shared through the test run's persistent compilation cache
GRID = """
title = "grid"
episodes = 3
seed = 5
act = "greedy"
policies = ["scripted"]
[[axis]]
field = "time_limit_s"
values = [200.0, 300.0]
[[axis]]
field = "spacecraft.com_offset_max_m"
values = [0.05]
labels = ["small"]
"""


def load_campaign_text(text: str):
    from asteroid_gnc.campaign import campaign_from_dict

    return campaign_from_dict(tomllib.loads(text), "test")


def _write(tmp_path, text, name="c.toml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_shipped_campaigns_load_and_expand():
    assert {"increased-variation", "spin-com"} <= set(campaign_names())
    iv = load_campaign("increased-variation")
    assert len(iv.cells) == 12 and iv.cols == ("paper", "compact") and iv.rows[-1] == "all together"
    assert [c.preset for c in iv.cells[-2:]] == ["increased-variation"] * 2
    sc = load_campaign("spin-com", episodes=7)
    assert sc.episodes == 7 and len(sc.cells) == 9 and len(set(c.overrides for c in sc.cells)) == 9
    cs = load_campaign("classical-stress")
    assert len(cs.cells) == 16 and cs.cols == ("drdv", "zemzev", "drdv-seeker", "zemzev-seeker")
    # range-scale: the robustness campaign's aim-point cases, each with the on-board estimate on
    rs, rb = load_campaign("range-scale"), load_campaign("robustness")
    assert rs.cols == ("aim",) and rs.seed == rb.seed and rs.rows == tuple(r for r in rb.rows if r in rs.rows)
    assert len(rs.rows) == 9 and all(dict(c.overrides).get("task.range_scale_estimate") is True for c in rs.cells)
    by_row = {c.row: dict(c.overrides) for c in rb.cells if c.policy == "aim"}
    for c in rs.cells:
        rest = {k: v for k, v in dict(c.overrides).items() if k != "task.range_scale_estimate"}
        assert rest == by_row[c.row], c.row


def test_a_case_may_name_its_own_policies_and_act():
    """Cases with their own policies fly only those (the columns: every policy, in order of first
    appearance); a case's act replaces the campaign's; without a case of its own, the campaign's."""
    c = load_campaign_text(
        'act = "greedy"\npolicies = ["null"]\n[[case]]\nname = "a"\n'
        '[[case]]\nname = "b"\npolicies = ["scripted", "null"]\nact = "sample"\n'
    )
    assert [(x.row, x.policy, x.act) for x in c.cells] == [
        ("a", "null", "greedy"), ("b", "scripted", "sample"), ("b", "null", "sample"),
    ]  # fmt: skip
    assert c.cols == ("null", "scripted") == c.policies
    own = load_campaign_text('[[case]]\nname = "a"\npolicies = ["scripted"]\n')  # no top-level policies needed
    assert [x.policy for x in own.cells] == ["scripted"] and own.act == "sample"


@pytest.mark.parametrize(
    "text, said",
    [
        ("foo = 1\n" + GRID, "unknown keys foo"),
        (GRID + "bar = 2\n", "axis 2: unknown keys bar"),
        (GRID.replace('"time_limit_s"', '"no_such_field"'), "no_such_field"),
        (GRID.replace('["scripted"]', '["no-such-policy"]'), "no-such-policy"),
        (GRID.replace("[0.05]", "[99.0]"), "com_offset_max_m"),
        (GRID.replace('act = "greedy"', 'act = "best"'), "act"),
        (GRID + '\n[[case]]\nname = "x"\n', "either [[axis]]"),
        (GRID.replace("episodes = 3", "episodes = 0"), "episodes"),
        ('policies = ["null"]\n[[case]]\nname = "a"\n[[case]]\nname = "a"\n', "distinct"),
        ("episodes = [\n", "not valid TOML"),
        (
            GRID.replace("values = [200.0, 300.0]", 'values = [200.0, 300.0]\nlabels = ["a", "a"]'),
            "labels must be distinct",
        ),
        (GRID.replace('"time_limit_s"', '"sim.dtype"'), "sim.dtype is the campaign's own"),
        (
            GRID.replace("seed = 5", "seed = 4294967296"),
            "seed = 4294967296: expected an integer >= 0 and <= 2,147,483,647",
        ),
        # fields of the wrong type: one line naming the file, the key and what is allowed
        ('policies = ["null"]\naxis = 5\n', "axis = 5: expected [[axis]] entries"),
        ('policies = ["null"]\naxis = [1]\n', "axis = [1]: expected [[axis]] entries"),
        ('policies = ["null"]\ncase = "x"\n', "case = 'x': expected [[case]] entries"),
        (GRID.replace('field = "time_limit_s"', "field = 5"), "axis 1: field = 5: expected a config field name"),
        (GRID.replace('title = "grid"', "title = 5"), "title = 5: expected a string"),
        ("preset = 5\n" + GRID, "preset = 5: expected a preset name"),
        ('policies = ["null"]\n[[case]]\nname = ["a"]\n', "case 1: name = ['a']: expected a string"),
        ('policies = ["null"]\n[[case]]\nname = "a"\npreset = 3\n', "case 'a': preset = 3: expected a preset"),
        ('policies = ["null"]\n[[case]]\nname = "a"\nset = 5\n', "case 'a': set = 5: expected a table"),
        (
            GRID.replace("values = [0.05]", "values = [0.05]\nlabels = [[1]]").replace('labels = ["small"]\n', ""),
            "labels must be a list of strings",
        ),  # fmt: skip
        (GRID.replace('policies = ["scripted"]', "policies = 5"), "policies = 5: expected a non-empty list"),
        # duplicates and the command line's caps
        (GRID.replace('["scripted"]', '["scripted", "null", "scripted"]'), "policies: scripted given twice"),
        (GRID.replace('"spacecraft.com_offset_max_m"', '"task.time_limit_s"'), "both axes vary task.time_limit_s"),
        (
            'policies = ["null"]\n[[case]]\nname = "a"\nset = { time_limit_s = 200.0, "task.time_limit_s" = 300.0 }\n',
            "case 'a': set names one field twice",
        ),  # fmt: skip
        # a case's own policies and act
        ('policies = ["null"]\n[[case]]\nname = "a"\nact = "best"\n', "case 'a': act = 'best': allowed greedy"),
        ('policies = ["null"]\n[[case]]\nname = "a"\npolicies = []\n', "case 'a': policies = []: expected"),
        ('[[case]]\nname = "a"\npolicies = ["null", "null"]\n', "case 'a': policies: null given twice"),
        ('[[case]]\nname = "a"\npolicies = ["null"]\n[[case]]\nname = "b"\n', "policies = None: expected"),
        ('[[case]]\nname = "a"\npolicies = ["nope"]\n', "cell nope | a: unknown policy 'nope'"),
        (
            GRID.replace("episodes = 3", "episodes = 20000000"),
            "episodes = 20000000: expected an integer >= 1 and <= 10,000,000",
        ),
    ],
)
def test_bad_campaign_files_are_refused_when_loaded(tmp_path, text, said):
    with pytest.raises(CampaignError, match=None) as e:
        load_campaign(_write(tmp_path, text))
    assert said in str(e.value) and str(e.value).startswith(str(tmp_path / "c.toml")) and "\n" not in str(e.value)


def test_a_corrupted_empty_or_non_file_cell_is_reported_and_flown_again(tmp_path, monkeypatch):
    """A stored cell summary that is empty, not JSON, not a summary, or not a file at all (a folder,
    a FIFO) is reported by its name and the cell flown again; a good one is kept. (The Monte Carlo
    is a stand-in here: what is checked is which cells fly.)"""
    import numpy as np

    import asteroid_gnc.env
    import asteroid_gnc.evaluation
    import asteroid_gnc.policies

    flown = []

    def fake_monte_carlo(env, policy, episodes, seed, progress, label, block):
        flown.append(label)
        return {"wall_s": 0.0, "env_steps": 1, "return": np.zeros(episodes)}

    monkeypatch.setattr(asteroid_gnc.env, "Env", lambda cfg: None)
    monkeypatch.setattr(asteroid_gnc.policies, "make_policy", lambda *a, **k: None)
    monkeypatch.setattr(asteroid_gnc.evaluation, "monte_carlo", fake_monte_carlo)
    monkeypatch.setattr(asteroid_gnc.evaluation, "summarize", lambda res, **k: {"good_landing_pct": 50.0,
                                                                                 "good_landing_aim_pct": 25.0})  # fmt: skip
    text = 'episodes = 2\npolicies = ["null"]\n' + "".join(
        f'[[case]]\nname = "c{i}"\nset = {{ time_limit_s = {200 + i}.0 }}\n' for i in range(6)
    )
    c = load_campaign(_write(tmp_path, text))
    out = tmp_path / "out"
    run_campaign(c, str(out), progress=False, log=lambda m: None)
    assert len(flown) == 6
    files = sorted((out / "cells").iterdir(), key=lambda p: p.stat().st_mtime_ns)
    by_case = {json.loads(p.read_text())["cell"]["row"]: p for p in files}
    damage = {
        "c0": lambda p: p.write_text(""),
        "c1": lambda p: p.write_text("{not json"),
        "c2": lambda p: p.write_text('{"summary": 5}'),
        "c3": lambda p: (p.unlink(), p.mkdir()),
        "c4": lambda p: (p.unlink(), os.mkfifo(p)),
    }
    for case, hurt in damage.items():
        hurt(by_case[case])
    flown.clear()
    logs = []
    recs = run_campaign(c, str(out), progress=False, log=logs.append)
    assert [r["flown"] for r in recs] == [True] * 5 + [False]
    assert len(flown) == 5
    for case in damage:
        name = os.path.join("cells", by_case[case].name)
        assert any(name in m and "flown again" in m for m in logs), (case, logs)
    assert all(
        p.is_file() and json.loads(p.read_text())["summary"]["good_landing_pct"] == 50.0 for p in by_case.values()
    )


def test_cells_are_their_monte_carlos_and_a_rerun_flies_only_what_is_missing(tmp_path):
    c = load_campaign(_write(tmp_path, GRID))
    assert [(x.row, x.col) for x in c.cells] == [("200", "small"), ("300", "small")]
    g = load_campaign(_write(tmp_path, GRID.replace('[0.05]\nlabels = ["small"]', "[0.05, 0.2]"), "g.toml"))
    assert [(x.row, x.col) for x in g.cells] == [("200", "0.05"), ("200", "0.2"), ("300", "0.05"), ("300", "0.2")]
    assert g.cells[1].overrides == (("task.time_limit_s", 200.0), ("spacecraft.com_offset_max_m", 0.2))
    out = str(tmp_path / "out")
    logs = []
    recs = run_campaign(c, out, progress=False, log=logs.append)
    assert [r["flown"] for r in recs] == [True] * 2
    # cell (300, small) is the Monte Carlo it names, flown independently here
    cfg = with_overrides(make_config("paper"), {"task.time_limit_s": 300.0, "spacecraft.com_offset_max_m": 0.05,
                                                "sim.dtype": "float64"})  # fmt: skip
    env = Env(cfg)
    res = monte_carlo(env, make_policy("scripted", env, mode="greedy"), 3, seed=5, progress=False)
    s = summarize(res)
    assert recs[1]["summary"]["causes"] == s["causes"] and recs[1]["doc"]["env_steps"] == res["env_steps"]
    assert recs[1]["doc"]["return_mean"] == pytest.approx(float(res["return"].mean()), rel=1e-12)
    assert recs[0]["doc"]["env_steps"] != res["env_steps"]  # the 200 s cell is another Monte Carlo
    # a rerun flies nothing; a changed cell (one value of the first axis) flies only that cell
    again = run_campaign(c, out, progress=False, log=logs.append)
    assert [r["flown"] for r in again] == [False] * 2
    key = lambda r: (r["summary"]["causes"], r["summary"]["good_landing_pct"], r["doc"]["return_mean"])  # noqa: E731
    assert [key(r) for r in again] == [key(r) for r in recs]
    c2 = load_campaign(_write(tmp_path, GRID.replace("[200.0, 300.0]", "[250.0, 300.0]"), "c2.toml"))
    assert [r["flown"] for r in run_campaign(c2, out, progress=False, log=logs.append)] == [True, False]
    csv_path, md_path = write_tables(c, again, out)
    with open(csv_path) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 and [r["col"] for r in rows] == ["small"] * 2
    assert float(rows[1]["good_landing_pct"]) == s["good_landing_pct"] and rows[1]["failures"] == "time_limit 3"
    assert open(md_path).read().count("| `scripted` |") == 2
    stored = [json.load(open(os.path.join(out, "cells", f))) for f in sorted(os.listdir(os.path.join(out, "cells")))]
    assert len(stored) == 3 and all(d["episodes"] == 3 and d["seed"] == 5 for d in stored)


def test_campaign_command_writes_table_and_heat_map(tmp_path, capsys):
    path = _write(tmp_path, GRID.replace("[200.0, 300.0]", "[200.0]").replace('["scripted"]', '["null"]')
                  .replace("episodes = 3", "episodes = 2"))  # fmt: skip
    out = str(tmp_path / "out")
    assert cli.main(["campaign", path, "--out", out, "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "| 200 | small | `null` | 0.00" in text
    png = open(os.path.join(out, "heatmap.png"), "rb").read()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    assert cli.main(["campaign", path, "--out", out, "--workers", "2", "--quiet"]) == 2
    assert "--workers needs --backend ray" in capsys.readouterr().err
