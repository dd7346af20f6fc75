"""How much thrust margin a policy needs: good landings and failures by the episode's thrust demand.

``approach.thrust_feasibility`` asks, per episode, for the largest share of what the failed thruster
set can push along any body axis that the kinematic approach and the hold on the target need
(``ratio = max over t, k of m0 |a_req,B,k| / F_avail,k``; columns ``param/thrust_path_ratio`` and
``param/thrust_hold_ratio`` of ``evaluate --thrust-feasibility --csv``). Feasible (ratio <= 1) is a
necessary condition only: it leaves out the thrust the attitude control, the centre-of-mass torque
and the on/off commands take from the same thrusters. This table shows, per bin of the larger of the
two ratios, the episodes, the good-landing rate by criterion aim and the failures by cause, so a reader
sees where a policy runs out of thrust authority before the analysis says it must::

    asteroid-gnc evaluate --policy aim --preset aim-point --episodes 2000 --seed 0 --act greedy \\
        --dtype float64 --set asteroid.spin_rate_range_rads=[1e-6,2e-3] \\
        --set task.range_scale_estimate=true --thrust-feasibility --csv aim-spin2e-3.csv
    python scripts/thrust_margin.py aim-spin2e-3.csv --title "aim + estimate, spin up to 2e-3 rad/s" \\
        --out reports/thrust-margin.md

Several CSV files (each with its ``--title``) give one table each in the same report.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys

import numpy as np

BINS = (0.0, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, np.inf)


def read(path: str) -> dict[str, np.ndarray]:
    """The columns of an ``evaluate --thrust-feasibility --csv`` file that the table needs."""
    need = ("cause", "good_landing_aim", "worst_rate_rads", "speed_ms", "param/thrust_path_ratio",
            "param/thrust_hold_ratio")  # fmt: skip
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows or any(k not in rows[0] for k in need):
        raise SystemExit(
            f"{path}: not an evaluate --thrust-feasibility --csv file of an aim-point policy (needs {', '.join(need)})"
        )
    good = np.array([r["good_landing_aim"] in ("1", "True", "true", "1.0") for r in rows])
    cause = np.array([r["cause"] for r in rows])
    out = {
        "cause": cause,
        "good": good,
        "rate": np.abs([float(r["worst_rate_rads"]) for r in rows]),
        "speed": np.array([float(r["speed_ms"]) for r in rows]),
        "ratio": np.maximum(
            [float(r["param/thrust_path_ratio"]) for r in rows], [float(r["param/thrust_hold_ratio"]) for r in rows]
        ),
    }
    if "param/nav_floor_m" in rows[0]:
        out["floor_m"] = np.array([float(r["param/nav_floor_m"]) for r in rows])
    return out


def failure_label(d: dict[str, np.ndarray], limits=(1.0, 0.1, 0.025)) -> np.ndarray:
    """Per episode: '' for a good landing, else its termination cause, or for a landing the first limit
    it broke of rate, speed and position (``evaluation.failure_causes``'s order and the paper's limits)."""
    landed = d["cause"] == "landed"
    rate = landed & (d["rate"] >= limits[2])
    speed = landed & ~rate & (d["speed"] >= limits[1])
    lab = np.where(rate, "landed_rate", np.where(speed, "landed_speed", np.where(landed, "position", d["cause"])))
    return np.where(d["good"], "", lab)


def bin_rows(x: np.ndarray, bins, good: np.ndarray, lab: np.ndarray, open_end: str = "") -> list[str]:
    """Markdown rows ``| (lo, hi] | episodes | good landing (aim) % | failures |`` per bin of ``x``
    (the last, unbounded bin written ``> lo`` + ``open_end``); ``lab``: :func:`failure_label`."""
    rows = []
    for lo, hi in zip(bins[:-1], bins[1:]):
        s = (x > lo) & (x <= hi)
        n = int(s.sum())
        rng = f"({lo:g}, {hi:g}]" if np.isfinite(hi) else f"> {lo:g}{open_end}"
        if not n:
            rows.append(f"| {rng} | 0 | - | - |")
            continue
        causes, counts = np.unique(lab[s & (lab != "")], return_counts=True)
        fails = ", ".join(f"{c} {k}" for c, k in zip(causes, counts)) or "none"
        rows.append(f"| {rng} | {n} | {100 * good[s].mean():.1f} | {fails} |")
    return rows


def write_report(text: str, out: str | None) -> None:
    """``text`` to ``out`` atomically (a temporary file, then renamed), or to stdout without ``out``."""
    if out:
        tmp = out + ".tmp"
        with open(tmp, "w") as f:
            f.write(text)
        os.replace(tmp, out)
    else:
        sys.stdout.write(text)


def table(d: dict[str, np.ndarray], title: str) -> str:
    """Markdown: per bin of the thrust ratio, episodes, good landing % (aim), failures by cause."""
    lab = failure_label(d)
    lines = [
        f"**{title}**",
        "",
        f"{len(lab)} episodes; thrust ratio = the larger of the approach's and the hold's (1: all the failed "
        "thruster set can give along one body axis).",
        "",
        "| thrust ratio | episodes | good landing (aim) % | failures |",
        "|---|---|---|---|",
    ]
    lines += bin_rows(d["ratio"], BINS, d["good"], lab, " (infeasible)")
    feas = d["ratio"] <= 1.0
    if "floor_m" in d:
        feas &= d["floor_m"] < 1.0
    lines.append("")
    for cut in (0.5, 1.0):
        s = feas & (d["ratio"] <= cut)
        lines.append(
            f"Floor- and thrust-feasible with ratio <= {cut:g}: {int(s.sum())} episodes, "
            f"{100 * d['good'][s].mean():.2f} % good landings (aim)."
            if s.any()
            else f"No floor- and thrust-feasible episode with ratio <= {cut:g}."
        )
    lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("csv", nargs="+", help="asteroid-gnc evaluate --thrust-feasibility --csv files (aim-point mode)")
    ap.add_argument("--title", action="append", default=None, help="one per CSV file (default: its name)")
    ap.add_argument("--out", help="write the Markdown here (default: print)")
    a = ap.parse_args(argv)
    titles = a.title or [os.path.basename(p) for p in a.csv]
    if len(titles) != len(a.csv):
        ap.error(f"{len(a.csv)} CSV files but {len(titles)} --title")
    text = "# Landing at the thrust margin\n\n" + "\n".join(table(read(p), t) for p, t in zip(a.csv, titles))
    names = " ".join(os.path.basename(p) for p in a.csv)
    text += f"\nWritten by `python scripts/thrust_margin.py {names}` (docstring: the evaluate command).\n"
    write_report(text, a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
