"""The generalization figure: the shipped ``aim`` (trained on ellipsoids) on ellipsoids and on mesh bodies.

Reads the ``evaluate --json`` summaries (reports/policies/aim.json: 5,000 episodes of preset aim-point;
reports/shapes/aim-<preset>.json: the mesh-body presets, commands in docs/results.md) and draws, per
preset, the good-landing rate by criterion aim with its Wilson 95 % interval, and the mean miss from the
aim point and fuel. Writes reports/shapes/generalization.png.

Usage: python scripts/shapes_figure.py [--out reports/shapes/generalization.png]
"""

from __future__ import annotations

import argparse
import json
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "src"))

CASES = (
    ("ellipsoids\n(aim-point)", "reports/policies/aim.json"),
    ("irregular", "reports/shapes/aim-irregular.json"),
    ("itokawa", "reports/shapes/aim-itokawa.json"),
    ("eros-shaped", "reports/shapes/aim-eros-shaped.json"),
)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "reports", "shapes", "generalization.png"))
    a = ap.parse_args(argv)
    from asteroid_gnc.figures import pyplot, save_figure

    docs = []
    for label, rel in CASES:
        with open(os.path.join(ROOT, rel), encoding="utf-8") as f:
            docs.append((label, json.load(f)))
    plt = pyplot()
    fig, axs = plt.subplots(1, 3, figsize=(13, 4.2))
    x = range(len(docs))
    rate = [d["good_landing_aim_pct"] for _, d in docs]
    lo = [d["good_landing_aim_pct"] - d["good_landing_aim_ci95"][0] for _, d in docs]
    hi = [d["good_landing_aim_ci95"][1] - d["good_landing_aim_pct"] for _, d in docs]
    axs[0].errorbar(x, rate, yerr=[lo, hi], fmt="o", color="tab:blue", capsize=4)
    axs[0].axhline(99.0, color="grey", lw=0.8, ls="--")
    axs[0].set(
        ylabel="good landing, criterion aim [%]",
        title="good landing (Wilson 95 % interval)",
        ylim=(min(94.0, min(d["good_landing_aim_ci95"][0] for _, d in docs) - 0.5), 100.2),
    )
    for i, (_, d) in enumerate(docs):
        axs[0].annotate(f"n={d['episodes']}", (i, rate[i]), textcoords="offset points", xytext=(8, -4), fontsize=7)
    axs[1].bar(x, [d["miss_aim_point_cm"]["mean"] for _, d in docs], color="tab:green")
    axs[1].set(ylabel="miss from the aim point, mean [cm]", title="precision (landed episodes)")
    axs[2].bar(x, [d["fuel_kg"]["mean"] for _, d in docs], color="tab:orange")
    axs[2].set(ylabel="fuel, mean [kg]", title="fuel (landed episodes)")
    for ax in axs:
        ax.set_xticks(list(x), [lbl for lbl, _ in docs], fontsize=8)
        ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    path = save_figure(
        plt, fig, a.out, "aim, trained on ellipsoids, flown on ellipsoids and on mesh bodies (seed 0, greedy, float64)"
    )
    print(path)


if __name__ == "__main__":
    main()
