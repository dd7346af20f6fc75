"""When the aim-point recipes' first stage starts to land, per recorded run: the seed-robustness table.

Reads the training logs kept in docs/records/ (one JSON object per PPO update, as `asteroid-gnc train`
writes them to RUN/log.jsonl) and writes reports/training/stage1-escape.md: for each run, its setting,
the env-steps it trained, the first update at which at least 10 of the episodes that ended landed
(``cause/landed``), and the causes of the last update's endings. Each run is the first stage of the
`aim` recipe (preset aim-point, compact GRU, Bernoulli thrusters, the recipe's reward and seeker frame),
trained with ``--set test_every=0`` and, where the table says so, ``--set entropy_coef=0.01``:

    asteroid-gnc train --arch compact --preset aim-point --set dist=bernoulli --set value_width=130 \\
        --set reward.precision_bonus=20.0 --set reward.zeta=30.0 --set reward.bonus_margin=0.8 \\
        --set task.seeker_frame=asteroid --set test_every=0 [--set entropy_coef=0.01] \\
        --total-env-steps 6000000 --seed N --run DIR

Usage: python scripts/stage1_escape.py [--out reports/training/stage1-escape.md]
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "src"))

#: (log in docs/records, seed, entropy_coef, what the run was)
RECORDS = (
    ("aim-nominal.log.jsonl.gz", 1, 0.0, "the recorded `aim-nominal` run (its first stage)"),
    ("aim-seed1-stuck.log.jsonl.gz", 1, 0.0, "`train --recipe aim --seed 1`, first stage"),
    ("aim-seed2-stuck.log.jsonl.gz", 2, 0.0, "`train --recipe aim --seed 2`, first stage (stopped at 16 M)"),
    ("aim-entropy-seed0.log.jsonl.gz", 0, 0.01, "the `aim` recipe with the bonus in its first stage"),
    *((f"aim-stage1-entropy-seed{s}.log.jsonl.gz", s, 0.01, "first stage alone") for s in (1, 2, 3, 4, 5)),
)
LANDED_MIN = 10


def read_log(path: str) -> list[dict]:
    """The first stage's updates of a log (gzip or plain JSON lines): up to where the env-step count
    starts again (a recipe's log holds its stages one after another)."""
    opener = gzip.open if path.endswith(".gz") else open
    with opener(path, "rt", encoding="utf-8") as f:
        rows = [json.loads(line) for line in f if line.strip()]
    out = []
    for r in rows:
        if out and r["env_steps"] <= out[-1]["env_steps"]:
            break
        out.append(r)
    return out


def summary(rows: list[dict]) -> dict:
    first = next((r["env_steps"] for r in rows if r.get("cause/landed", 0) >= LANDED_MIN), None)
    last = rows[-1]
    causes = {k.split("/", 1)[1]: int(v) for k, v in last.items() if k.startswith("cause/") and v}
    return {"env_steps": int(last["env_steps"]), "first_landing_env_steps": first, "last_causes": causes}


def markdown(root: str = ROOT) -> str:
    out = [
        "# The aim-point recipes' first stage: when it starts to land",
        "",
        f"First update at which at least {LANDED_MIN} of the episodes that ended landed, per recorded run "
        "(logs in docs/records/); the last update's termination causes. Written by "
        "`python scripts/stage1_escape.py`.",
        "",
        "| run | seed | entropy_coef | env-steps | lands from (env-steps) | last update's endings |",
        "|---|---|---|---|---|---|",
    ]
    for fname, seed, ent, what in RECORDS:
        s = summary(read_log(os.path.join(root, "docs", "records", fname)))
        first = f"{s['first_landing_env_steps'] / 1e6:.2f} M" if s["first_landing_env_steps"] else "**never**"
        ends = ", ".join(f"{k} {v}" for k, v in sorted(s["last_causes"].items(), key=lambda kv: -kv[1]))
        out.append(f"| {what} | {seed} | {ent:g} | {s['env_steps'] / 1e6:.1f} M | {first} | {ends} |")
    return "\n".join(out) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "reports", "training", "stage1-escape.md"))
    a = ap.parse_args(argv)
    text = markdown()
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    from asteroid_gnc.learning.checkpoint import atomic_write_bytes

    atomic_write_bytes(a.out, text.encode())
    print(text)


if __name__ == "__main__":
    main()
