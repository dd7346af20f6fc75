"""scripts/thrust_margin.py: outcomes counted per bin of the thrust ratio, failures named as evaluate does."""

import importlib.util
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
spec = importlib.util.spec_from_file_location("thrust_margin", os.path.join(ROOT, "scripts", "thrust_margin.py"))
tm = importlib.util.module_from_spec(spec)
spec.loader.exec_module(tm)

HEAD = "episode,cause,good_landing_aim,worst_rate_rads,speed_ms,param/nav_floor_m,param/thrust_path_ratio,param/thrust_hold_ratio"


def _csv(tmp_path, rows):
    p = tmp_path / "e.csv"
    lines = [HEAD] + [",".join(map(str, (i,) + r)) for i, r in enumerate(rows)]
    p.write_text("\n".join(lines) + "\n")
    return str(p)


def test_counts_per_bin_and_names_each_failure(tmp_path):
    rows = [  # cause, good, worst rate, speed, floor, path ratio, hold ratio
        ("landed", 1, 0.001, 0.05, 0.2, 0.30, 0.1),  # (0, 0.4]: good
        ("landed", 0, -0.030, 0.05, 0.2, 0.35, 0.1),  # (0, 0.4]: rate broken (|w| of a negative worst rate)
        ("landed", 0, 0.001, 0.12, 0.2, 0.1, 0.45),  # (0.4, 0.5] by the hold ratio: speed broken
        ("landed", 0, 0.001, 0.05, 0.9, 0.75, 0.2),  # (0.7, 0.8]: neither, so the position
        ("range_divergence", 0, 0.01, 1.0, 0.2, 0.78, 0.2),  # (0.7, 0.8]: its termination cause
        ("landed", 1, 0.001, 0.05, 0.2, 1.2, 0.2),  # > 1: infeasible, landed anyway
    ]
    text = tm.table(tm.read(_csv(tmp_path, rows)), "t")
    assert "| (0, 0.4] | 2 | 50.0 | landed_rate 1 |" in text
    assert "| (0.4, 0.5] | 1 | 0.0 | landed_speed 1 |" in text
    assert "| (0.7, 0.8] | 2 | 0.0 | position 1, range_divergence 1 |" in text
    assert "| > 1 (infeasible) | 1 | 100.0 | none |" in text
    assert "| (0.5, 0.6] | 0 | - | - |" in text
    # feasible: ratio <= 1 and a floor under 1 m (episode 3's 0.9 m counts): 5 episodes, 1 good
    assert "ratio <= 1: 5 episodes, 20.00 % good landings" in text
    assert "ratio <= 0.5: 3 episodes, 33.33 % good landings" in text


def test_refuses_a_file_without_the_columns(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("episode,cause,good_landing_aim\n0,landed,1\n")
    with pytest.raises(SystemExit, match="--thrust-feasibility"):
        tm.read(str(p))


def test_com_margin_bins_by_the_offset_size(tmp_path):
    """scripts/com_margin.py: episodes binned by |com0| (the norm of the three drawn components)."""
    spec = importlib.util.spec_from_file_location("com_margin", os.path.join(ROOT, "scripts", "com_margin.py"))
    cm = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cm)
    p = tmp_path / "c.csv"
    head = "episode,cause,good_landing_aim,worst_rate_rads,speed_ms,param/com0_x_m,param/com0_y_m,param/com0_z_m"
    rows = [
        "0,landed,1,0.001,0.05,0.03,0.04,0.0",  # |com0| 0.05
        "1,landed,0,0.030,0.05,0.2,0.2,0.05",  # 0.287: rate broken
        "2,landed,0,-0.027,0.05,0.0,0.26,0.0",  # 0.26: rate broken
        "3,rate_limit,0,0.2,0.05,0.3,0.2,0.1",  # 0.374
    ]
    p.write_text("\n".join([head] + rows) + "\n")
    text = cm.table(cm.read(str(p)), "t")
    assert "| (0, 0.1] | 1 | 100.0 | none |" in text
    assert "| (0.25, 0.3] | 2 | 0.0 | landed_rate 2 |" in text
    assert "| > 0.3 | 1 | 0.0 | rate_limit 1 |" in text
    assert "rate limit: 2, at 27.0-30.0 mrad/s" in text
