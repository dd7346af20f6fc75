"""Key points of training curves: env-steps and wall time at which the periodic greedy test
(preset paper, held-out seed) first reached 90 % and 99 % good landing, at which the sampled
training batch's good-landing rate (mean of 10 consecutive updates) first reached 90 % and 99 %,
and the final figures.

    .venv/bin/python scripts/training_summary.py runs/paper runs/compact runs/mlp
"""

import json
import sys


def main(paths):
    print(
        "| run | arch | updates | env-steps | wall | first test >= 90 % | first test >= 99 % | best test | last test | "
        "last train (sampled) | train 10-update mean >= 90 % | >= 99 % |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for p in paths:
        rows = [json.loads(x) for x in open(f"{p}/log.jsonl") if x.strip()]
        cfg = json.load(open(f"{p}/config.json"))["ppo"]
        tests = [r for r in rows if "test/good_landing" in r]

        def first(th):
            for r in tests:
                if r["test/good_landing"] >= th:
                    return f"{r['env_steps'] / 1e6:.1f} M, {r['wall_s'] / 60:.0f} min"
            return "not reached"

        best = max(tests, key=lambda r: r["test/good_landing"]) if tests else None
        last = rows[-1]
        lt = tests[-1] if tests else None
        print(
            f"| {p} | {cfg['arch']} | {last['updates']} | {last['env_steps'] / 1e6:.1f} M | {last['wall_s'] / 60:.0f} min | "
            f"{first(0.9)} | {first(0.99)} | "
            + (f"{100 * best['test/good_landing']:.1f} % at {best['env_steps'] / 1e6:.1f} M" if best else "-")
            + " | "
            + (f"{100 * lt['test/good_landing']:.1f} % ({lt['test/episodes']} ep.)" if lt else "-")
            + " | "
            f"{100 * last['good_landing']:.1f} % | {train_first(rows, 0.9)} | {train_first(rows, 0.99)} |"
        )


def train_first(rows, th, n=10):
    g = [r["good_landing"] for r in rows]
    for i in range(n - 1, len(rows)):
        if sum(g[i - n + 1 : i + 1]) / n >= th:
            return f"{rows[i]['env_steps'] / 1e6:.1f} M, {rows[i]['wall_s'] / 60:.0f} min"
    return "not reached"


if __name__ == "__main__":
    main(sys.argv[1:])
