"""The demo and the experiment reports run end to end (a few episodes each)."""

import os

from asteroid_gnc import cli


def test_reproduce_writes_a_report_with_one_row_per_case(tmp_path):
    out = tmp_path / "reports"
    assert cli.main(["reproduce", "--only", "com", "--episodes", "4", "--out", str(out), "--quiet"]) == 0
    text = (out / "com.md").read_text()
    assert "asteroid-gnc reproduce --only com --episodes 4" in text
    rows = [ln.split("|")[3:] for ln in text.splitlines() if ln.startswith("| centre of mass")]
    assert len(rows) == 3
    # each row flies its own override (same seed, same episodes): dropped overrides would repeat a row
    assert len({tuple(r) for r in rows}) == 3
    assert "[com](com.md)" in (out / "README.md").read_text()
    # the cells are stored: a rerun reads them back and writes the same tables
    cells = sorted(os.listdir(out / "cells"))
    assert len(cells) == 3
    assert cli.main(["reproduce", "--only", "com", "--episodes", "4", "--out", str(out), "--quiet"]) == 0
    assert sorted(os.listdir(out / "cells")) == cells
    table = lambda t: [ln for ln in t.splitlines() if ln.startswith("|")]  # noqa: E731
    assert table((out / "com.md").read_text()) == table(text)
    assert cli.main(["reproduce", "--only", "nope", "--out", str(out), "--quiet"]) == 2


def test_demo_prints_the_table_beside_the_paper_and_writes_figures(tmp_path, capsys):
    out = tmp_path / "demo"
    assert cli.main(["demo", "--episodes", "4", "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "| Good landing, criterion paper (%) |" in text and "99.78" in text
    assert "| Good landing, criterion aim (%) |" in text and "criterion aim" in text
    for f in ("trajectory.png", "histograms.png", "asteroid.png", "episode.gif"):
        assert os.path.getsize(out / f) > 10_000, f
    assert "![episode](episode.gif)" in (out / "README.md").read_text()


def test_report_files_are_written_atomically(tmp_path, monkeypatch):
    """A failure while a report is being put in place leaves the previous report whole and no partial
    file behind (the experiment itself is replaced by a stub: only the writing is under test)."""
    from asteroid_gnc import reports

    out = tmp_path / "reports"
    monkeypatch.setitem(reports.EXPERIMENTS, "com", lambda r: "first body")
    reports.reproduce(str(out), episodes=4, only=["com"], progress=False)
    first = (out / "com.md").read_text()
    index = (out / "README.md").read_text()
    assert "first body" in first and "[com](com.md)" in index

    def crash(src, dst):
        raise OSError("disk full")

    monkeypatch.setitem(reports.EXPERIMENTS, "com", lambda r: "second body")
    monkeypatch.setattr(os, "replace", crash)
    try:
        reports.reproduce(str(out), episodes=4, only=["com"], progress=False)
    except OSError as e:
        assert "disk full" in str(e)
    else:
        raise AssertionError("the failing rename was not reached")
    assert (out / "com.md").read_text() == first and (out / "README.md").read_text() == index
    assert sorted(os.listdir(out)) == ["README.md", "com.md"]  # no temporary file left


def _fake_summary(virtual: bool) -> dict:
    """A summary of six episodes: 3 good by criterion paper, 2 by aim; with ``virtual``, navigation floors
    (5 of 6 under 1 m)."""
    import numpy as np

    from asteroid_gnc.evaluation import summarize

    n = 6
    res = {
        "cause": np.array([1, 1, 1, 1, 7, 2]),
        "good_landing": np.array([1, 1, 1, 0, 0, 0], bool),
        "good_landing_aim": np.array([1, 1, 0, 0, 0, 0], bool),
        "position_error_m": np.array([0.1, 0.1, 0.2, 0.1, 9.0, 30.0]),
        "miss_aim_point_m": np.array([0.2, 0.3, 1.4, 0.2, 9.0, 30.0]),
        "speed_ms": np.array([0.01, 0.02, 0.03, 0.2, 0.0, 0.0]),
        "worst_rate_rads": np.zeros(n),
        "fuel_kg": np.ones(n),
        "arrival_angle_rad": np.zeros(n),
    }
    if virtual:
        res["param/nav_floor_m"] = np.array([0.1, 0.1, 0.1, 0.1, 0.1, 2.0])
    return summarize(res)


def test_every_experiment_is_a_campaign_of_valid_cells_tabulated_by_the_campaign_writer(tmp_path, monkeypatch):
    """Every report builds from its campaign (every cell's config and policy checked when it is loaded), one
    table row per cell, the navigation-floor columns where a cell flies a virtual seeker. The Monte Carlos
    and the analyses that fly no policy are stand-ins here: what is checked is the experiments' definitions
    and that their tables are the campaign writer's."""
    import asteroid_gnc.campaign
    from asteroid_gnc import reports
    from asteroid_gnc.policies import flight_config

    flown = []

    def fake_run_campaign(c, out_dir, **kw):
        flown.append(c)
        recs = []
        for cell in c.cells:
            cfg = flight_config(cell.policy, cell.preset, dict(cell.overrides))
            recs.append({"cell": cell, "summary": _fake_summary(cfg.task.target != "site"), "flown": True,
                         "doc": {"wall_s": 1.0}})  # fmt: skip
        return recs

    monkeypatch.setattr(asteroid_gnc.campaign, "run_campaign", fake_run_campaign)
    monkeypatch.setattr(reports, "_floor_row", lambda label, *a: f"| {label} | 1 | 2 / 3 | 4 |")
    monkeypatch.setattr(reports, "_geometry", lambda preset, *a: f"| `{preset}` |" + " 1 |" * 8)
    monkeypatch.setattr(reports, "_conops_paths", lambda path, seed: "caption")
    r = reports.Reproduction(str(tmp_path), episodes=6, seed=0, progress=False)
    floor_head = "| navigation floor < 1 m % | good landing % (aim) of feasible [95 % CI] |"
    for name, exp in reports.EXPERIMENTS.items():
        flown.clear()
        body = exp(r)
        cells = sum(len(c.cells) for c in flown)
        if name == "recurrent-vs-mlp" and not flown:
            continue  # the equal-budget snapshots are not in this checkout
        assert cells > 0, name
        assert all(c.episodes == 6 and c.seed == 0 and c.dtype == "float64" for c in flown), name
        if name == "table8":
            assert body.count("| Good landing, criterion paper (%) | **50.00**") == 6
            continue
        rows = [ln for ln in body.splitlines() if ln.startswith("| ") and "`" in ln.split("|")[2]]
        assert len(rows) == cells, (name, rows)
        assert (floor_head in body) == (name == "conops"), name
        assert "contact 1, rate_limit 1" in body and "Good landing: paper =" in body, name
    conops = next(c for c in flown if c.title == "conops: task modes")
    assert [cell.policy for cell in conops.cells] == ["compact", "aim", "hover", "hover", "hover", "aim"]
    assert {cell.act for cell in conops.cells} == {"greedy"}


def test_a_site_cell_shows_no_floor_beside_a_virtual_seeker_cell_and_failures_are_named_by_criterion():
    """In one table, a virtual-seeker cell gives its floor-feasible rate and its good landings by criterion
    aim among the feasible, a site-mode cell n/a there; each names its failures by its own criterion."""
    from asteroid_gnc.campaign import campaign_from_dict, markdown_table

    c = campaign_from_dict(
        {"act": "greedy", "episodes": 6, "case": [
            {"name": "site", "policies": ["compact"]},
            {"name": "aim", "preset": "aim-point", "policies": ["aim"]},
        ]},
        "test",
    )  # fmt: skip
    recs = [{"cell": cell, "summary": _fake_summary(cell.policy == "aim")} for cell in c.cells]
    lines = markdown_table(c, recs).splitlines()
    ncols = lines[0].count("|")
    site, aim = ([x.strip() for x in ln.split("|")[1:-1]] for ln in lines[2:4])
    assert lines[2].count("|") == lines[3].count("|") == ncols
    assert site[:2] == ["site", "`compact`"] and aim[:2] == ["aim", "`aim`"]
    assert aim[4] == f"{100 * 5 / 6:.2f}" and aim[5].startswith(f"{100 * 2 / 5:.2f} [")
    assert site[4] == "n/a" and site[5] == "n/a [n/a, n/a]"
    assert aim[-1] == "contact 1, rate_limit 1, landed_speed 1, position 1"
    assert site[-1] == "contact 1, rate_limit 1, landed_speed 1"


def test_summary_line_is_the_first_sentence_never_cut_mid_word():
    from asteroid_gnc.reports import _first_sentence

    long = "Recurrent against non-recurrent policies, " + "each word kept " * 20 + "to the end. Then more."
    assert _first_sentence(long + "\n\n| table |") == long.split(". ")[0] + "."
    assert _first_sentence("No full stop (e.g. 0.5) here") == "No full stop (e.g. 0.5) here"
