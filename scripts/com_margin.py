"""Where the centre-of-mass offset costs landings: good landings and failures by the offset's size.

The centre of mass is drawn per axis from U(-max, max) (``spacecraft.com_offset_max_m``), so its distance
from the geometric centre (``|com0|`` from the CSV's ``param/com0_*_m``) reaches sqrt(3) max. Every burn
of a thruster whose line misses the centre of mass turns the body; this table shows, per bin of
``|com0|``, the episodes, the good-landing rate by criterion aim and the failures by cause (named as
``scripts/thrust_margin.py`` and ``evaluate`` name them)::

    asteroid-gnc evaluate --policy aim --preset aim-point --episodes 2000 --seed 0 --act greedy \\
        --dtype float64 --set spacecraft.com_offset_max_m=0.2 --set task.range_scale_estimate=true \\
        --csv aim-com0.2.csv
    python scripts/com_margin.py aim-com0.2.csv --title "aim + estimate, centre of mass +-0.2 m" \\
        --out reports/com-margin.md
"""

from __future__ import annotations

import argparse
import csv
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from thrust_margin import bin_rows, failure_label, write_report  # noqa: E402  (the same rows and names)

BINS_M = (0.0, 0.1, 0.15, 0.2, 0.25, 0.3, np.inf)


def read(path: str) -> dict[str, np.ndarray]:
    """The columns of an ``evaluate --csv`` file that the table needs, with |com0| [m]."""
    need = ("cause", "good_landing_aim", "worst_rate_rads", "speed_ms", "param/com0_x_m", "param/com0_y_m",
            "param/com0_z_m")  # fmt: skip
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows or any(k not in rows[0] for k in need):
        raise SystemExit(f"{path}: not an evaluate --csv file of an aim-point policy (needs {', '.join(need)})")
    com = np.array([[float(r[f"param/com0_{a}_m"]) for a in "xyz"] for r in rows])
    return {
        "cause": np.array([r["cause"] for r in rows]),
        "good": np.array([r["good_landing_aim"] in ("1", "True", "true", "1.0") for r in rows]),
        "rate": np.abs([float(r["worst_rate_rads"]) for r in rows]),
        "speed": np.array([float(r["speed_ms"]) for r in rows]),
        "com_m": np.linalg.norm(com, axis=1),
    }


def table(d: dict[str, np.ndarray], title: str) -> str:
    """Markdown: per bin of |com0|, episodes, good landing % (aim), failures by cause."""
    lab = failure_label(d)
    lines = [
        f"**{title}**",
        "",
        f"{len(lab)} episodes; |com0| = the centre of mass's distance from the geometric centre.",
        "",
        "| abs(com0) m | episodes | good landing (aim) % | failures |",
        "|---|---|---|---|",
    ]
    lines += bin_rows(d["com_m"], BINS_M, d["good"], lab)
    rate = d["cause"] == "landed"
    rate &= d["rate"] >= 0.025
    if rate.any():
        lines += [
            "",
            f"Landings over the 25 mrad/s rate limit: {int(rate.sum())}, at {1e3 * d['rate'][rate].min():.1f}-"
            f"{1e3 * d['rate'][rate].max():.1f} mrad/s (median {1e3 * np.median(d['rate'][rate]):.1f}).",
        ]
    lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("csv", help="an asteroid-gnc evaluate --csv file (aim-point mode)")
    ap.add_argument("--title", default="Failures by centre-of-mass offset")
    ap.add_argument("--out", help="write the Markdown here (default: print)")
    a = ap.parse_args(argv)
    text = "# Landing with a shifted centre of mass\n\n" + table(read(a.csv), a.title)
    text += (
        f"\nWritten by `python scripts/com_margin.py {os.path.basename(a.csv)}` (docstring: the evaluate command).\n"
    )
    write_report(text, a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
