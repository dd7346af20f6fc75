"""The demo and the experiment reports run end to end (a few episodes each)."""

import os

from asteroid_gnc import cli


def test_reproduce_writes_a_report_with_one_row_per_case(tmp_path):
    out = tmp_path / "reports"
    assert cli.main(["reproduce", "--only", "com", "--episodes", "4", "--out", str(out), "--quiet"]) == 0
    text = (out / "com.md").read_text()
    assert "asteroid-gnc reproduce --only com --episodes 4" in text
    rows = [ln.split("|")[2:] for ln in text.splitlines() if ln.startswith("| centre of mass")]
    assert len(rows) == 3
    # each row flies its own override (same seed, same episodes): dropped overrides would repeat a row
    assert len({tuple(r) for r in rows}) == 3
    assert "[com](com.md)" in (out / "README.md").read_text()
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


def test_virtual_seeker_rows_give_the_floor_and_name_the_failures():
    """A row of HEADER_FLOOR has one cell per column, the floor-feasible rate of a virtual-seeker summary,
    '-' for a site-mode one, and the failures by criterion, not the termination causes."""
    import numpy as np

    from asteroid_gnc import reports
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
        "param/nav_floor_m": np.array([0.1, 0.1, 0.1, 0.1, 0.1, 2.0]),
    }
    ncols = reports.HEADER_FLOOR.splitlines()[0].count("|")
    row = reports._row("case", summarize(res), floor=True)
    cells = [c.strip() for c in row.split("|")[1:-1]]
    assert row.count("|") == ncols and cells[4] == f"{100 * 5 / 6:.2f}"
    assert cells[5].startswith(f"{100 * 2 / 5:.2f} [")
    assert cells[-1] == "contact 1, rate_limit 1, landed_speed 1, position 1"
    site = {k: v for k, v in res.items() if k != "param/nav_floor_m"}
    srow = reports._row("case", summarize(site), floor=True)
    assert srow.count("|") == ncols and "| - | - |" in srow
    assert srow.split("|")[-2].strip() == "contact 1, rate_limit 1, landed_speed 1"
