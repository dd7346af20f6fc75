"""scripts/floor_margin.py: position failures counted per navigation-floor bin."""

import importlib.util
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
spec = importlib.util.spec_from_file_location("floor_margin", os.path.join(ROOT, "scripts", "floor_margin.py"))
fm = importlib.util.module_from_spec(spec)
spec.loader.exec_module(fm)


def _csv(tmp_path, rows):
    p = tmp_path / "e.csv"
    lines = ["episode,cause,good_landing_aim,miss_aim_point_m,param/nav_floor_m"]
    lines += [f"{i},{c},{g},{m},{f}" for i, (c, g, m, f) in enumerate(rows)]
    p.write_text("\n".join(lines) + "\n")
    return str(p)


def test_counts_per_bin(tmp_path):
    rows = [
        ("landed", 1, 0.3, 0.2),  # [0, 0.5): fine
        ("landed", 0, 1.1, 0.4),  # [0, 0.5): position failure
        ("landed", 1, 0.95, 0.85),  # [0.8, 0.9): fine
        ("landed", 0, 1.2, 0.88),  # [0.8, 0.9): position failure
        ("contact", 0, 5.0, 0.3),  # not landed: not a position failure
        ("landed", 0, 1.4, 1.3),  # >= 1
    ]
    text = fm.table(fm.read(_csv(tmp_path, rows)), "t")
    assert "| [0, 0.5) | 3 | 1 | 33.3 | 33.3 |" in text
    assert "| [0.8, 0.9) | 2 | 1 | 50.0 | 50.0 |" in text
    assert "| >= 1 | 1 | 1 | 100.0 | 0.0 |" in text
    assert "| [0.5, 0.7) | 0 | 0 | - | - |" in text


def test_refuses_a_file_without_the_columns(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("a,b\n1,2\n")
    with pytest.raises(SystemExit, match="not an evaluate --csv file"):
        fm.read(str(p))
