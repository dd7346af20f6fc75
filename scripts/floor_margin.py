"""How close to its navigation floor a policy lands: position failures by the episode's floor.

The navigation floor (``approach.navigation_floor``, column ``param/nav_floor_m``) is the miss from the
aim point that the episode's LIDAR range bias and uploaded-attitude error put under any policy that
trusts its sensors. A policy that flies to its sensed aim point lands at the floor plus its own
residual error; this table shows, per bin of the floor, how many episodes broke the 1 m position
limit, and the distribution of the residual ``miss - floor``.

    asteroid-gnc evaluate --policy aim --preset aim-point --episodes 5000 --seed 0 --act greedy \
        --dtype float64 --set sensors.range_bias_max=0.1 --set sensors.angle_bias_max=0.1 \
        --set sensors.attitude_bias_max=0.1 --set sensors.rate_bias_max=0.1 --csv aim-biases.csv
    python scripts/floor_margin.py aim-biases.csv --title "aim, sensor biases 0.1" --out reports/floor-margin.md
"""

from __future__ import annotations

import argparse
import csv
import os
import sys

import numpy as np

BINS_M = (0.0, 0.5, 0.7, 0.8, 0.9, 1.0, np.inf)


def read(path: str) -> dict[str, np.ndarray]:
    """The columns of an ``evaluate --csv`` file that the table needs."""
    need = ("cause", "miss_aim_point_m", "param/nav_floor_m", "good_landing_aim")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows or any(k not in rows[0] for k in need):
        raise SystemExit(f"{path}: not an evaluate --csv file of an aim-point policy (needs {', '.join(need)})")
    return {
        "cause": np.array([r["cause"] for r in rows]),
        "miss_m": np.array([float(r["miss_aim_point_m"]) for r in rows]),
        "floor_m": np.array([float(r["param/nav_floor_m"]) for r in rows]),
        "good": np.array([r["good_landing_aim"] in ("1", "True", "true", "1.0") for r in rows]),
    }


def table(d: dict[str, np.ndarray], title: str, limit_m: float = 1.0) -> str:
    """Markdown: per floor bin, episodes, position failures (landed, miss >= limit) and their rate."""
    landed = d["cause"] == "landed"
    pos_fail = landed & (d["miss_m"] >= limit_m)
    resid = (d["miss_m"] - d["floor_m"])[landed]
    lines = [
        f"## {title}",
        "",
        f"{len(d['cause'])} episodes; a position failure: landed, miss from the aim point >= {limit_m:g} m.",
        "",
        "| navigation floor m | episodes | position failures | rate % | good landing (aim) % |",
        "|---|---|---|---|---|",
    ]
    for lo, hi in zip(BINS_M[:-1], BINS_M[1:]):
        s = (d["floor_m"] >= lo) & (d["floor_m"] < hi)
        n = int(s.sum())
        k = int((pos_fail & s).sum())
        rng = f"[{lo:g}, {hi:g})" if np.isfinite(hi) else f">= {lo:g}"
        rate = f"{100 * k / n:.1f}" if n else "-"
        good = f"{100 * d['good'][s].mean():.1f}" if n else "-"
        lines.append(f"| {rng} | {n} | {k} | {rate} | {good} |")
    p5, p50, p95 = np.percentile(resid, [5, 50, 95])
    lines += [
        "",
        f"Residual miss - floor over the landed episodes [m]: median {p50:+.3f}, 5-95 % [{p5:+.3f}, {p95:+.3f}]; "
        f"correlation of miss and floor {np.corrcoef(d['miss_m'][landed], d['floor_m'][landed])[0, 1]:.3f}.",
        "",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("csv", help="an asteroid-gnc evaluate --csv file (aim-point mode)")
    ap.add_argument("--title", default="Position failures by navigation floor")
    ap.add_argument("--out", help="write the Markdown here (default: print)")
    a = ap.parse_args(argv)
    text = "# Landing at the navigation floor\n\n" + table(read(a.csv), a.title)
    text += (
        f"\nWritten by `python scripts/floor_margin.py {os.path.basename(a.csv)}` (docstring: the evaluate command).\n"
    )
    if a.out:
        tmp = a.out + ".tmp"
        with open(tmp, "w") as f:
            f.write(text)
        os.replace(tmp, a.out)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
