"""Surface contact against the asteroid's spin: how far the asteroid turns during a flight decides it.

Reads the per-episode CSV of ``asteroid-gnc evaluate --csv`` (its ``cause``, ``good_landing``,
``t_s`` and sampled ``param/spin_rate_rads`` columns) and tabulates contact and good landing by the
episode's spin rate w [rad/s] and by the angle the asteroid turns during the flight, w t [deg]
(the turn of the site's local vertical under an inertially fixed line of sight; see
``scripts/arrival_geometry.py``). A policy flown with the paper's sensors cannot see that turn.

Usage: .venv/bin/python scripts/contact_by_spin.py EPISODES.csv [MORE.csv ...]
"""

import argparse
import csv
import sys

import numpy as np

SPIN_EDGES_RADS = (0.0, 1e-4, 2e-4, 3e-4, 4e-4, 5e-4, np.inf)
TURN_EDGES_DEG = (0.0, 10.0, 20.0, 30.0, 40.0, 50.0, np.inf)
NEEDED = ("cause", "good_landing", "t_s", "param/spin_rate_rads")


def read(path: str) -> dict:
    """Columns of an evaluate CSV as arrays: cause (str), good (bool), t_s [s], spin [rad/s]."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"{path}: no episodes")
    missing = [k for k in NEEDED if k not in rows[0]]
    if missing:
        raise SystemExit(f"{path}: not an `asteroid-gnc evaluate --csv` file (missing {', '.join(missing)})")
    return {
        "cause": np.array([r["cause"] for r in rows]),
        "good": np.array([float(r["good_landing"]) > 0.5 for r in rows]),
        "t_s": np.array([float(r["t_s"]) for r in rows]),
        "spin": np.array([float(r["param/spin_rate_rads"]) for r in rows]),
    }


def table(values: np.ndarray, edges, label: str, fmt, d: dict) -> list[str]:
    """Markdown rows: per bin [lo, hi) of `values`, episodes, contact % and good landing %."""
    out = [f"| {label} | episodes | contact % | good landing % (paper) |", "|---|---|---|---|"]
    contact = d["cause"] == "contact"
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (values >= lo) & (values < hi)
        if not m.any():
            continue
        name = f"{fmt(lo)}-{fmt(hi)}" if np.isfinite(hi) else f">= {fmt(lo)}"
        out.append(f"| {name} | {m.sum()} | {100 * contact[m].mean():.2f} | {100 * d['good'][m].mean():.2f} |")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("csv", nargs="+")
    args = ap.parse_args(argv)
    for path in args.csv:
        d = read(path)
        n = len(d["cause"])
        print(
            f"{path}: {n} episodes, contact {100 * np.mean(d['cause'] == 'contact'):.2f} %, "
            f"good landing {100 * d['good'].mean():.2f} %, flight median {np.median(d['t_s']):.0f} s\n"
        )
        print(
            "\n".join(
                table(
                    d["spin"] * 1e4,
                    tuple(e * 1e4 for e in SPIN_EDGES_RADS),
                    "spin rate [1e-4 rad/s]",
                    lambda v: f"{v:g}",
                    d,
                )
            )
        )
        print()
        turn = np.degrees(d["spin"] * d["t_s"])
        print("\n".join(table(turn, TURN_EDGES_DEG, "asteroid turn during the flight [deg]", lambda v: f"{v:g}", d)))
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
