"""Classical baselines on preset `paper` and its stress cases; prints a Markdown table.

Usage: .venv/bin/python scripts/baselines_table.py [--episodes 5000] [--seed 0]
"""

import argparse
import os

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import asteroid_gnc  # noqa: E402

asteroid_gnc.enable_x64()
from asteroid_gnc.env import Env  # noqa: E402
from asteroid_gnc.evaluation import monte_carlo, summarize  # noqa: E402
from asteroid_gnc.policies import make_policy  # noqa: E402

NO_SENSOR_ERROR = dict(
    range_bias_max=0.0, angle_bias_max=0.0, attitude_bias_max=0.0, rate_bias_max=0.0, angle_noise_rad=0.0
)
CASES = [
    ("paper (Tables 3-5)", {}),
    ("no actuator failure", {"failure_probability": 0.0}),
    ("actuator failure every episode", {"failure_probability": 1.0}),
    ("no sensor bias or noise", NO_SENSOR_ERROR),
]
POLICIES = ["drdv", "zemzev", "drdv-seeker", "zemzev-seeker"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=5000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(
        "| policy | case | good landing % (paper) [95% CI] | good landing % (aim) [95% CI] | fuel kg (mean) "
        "| position cm (mean / max) | speed cm/s (mean / max) | arrival angle deg (mean) | causes | wall s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for pol in POLICIES:
        for name, over in CASES:
            env = Env("paper", **over)
            r = monte_carlo(env, make_policy(pol, env), args.episodes, seed=args.seed, progress=False)
            s = summarize(r)
            lo, hi = s["good_landing_ci95"]
            causes = ", ".join(f"{c} {k}" for c, k in s["causes"].items())
            alo, ahi = s["good_landing_aim_ci95"]
            print(
                f"| {pol} | {name} | {s['good_landing_pct']:.2f} [{lo:.2f}, {hi:.2f}] "
                f"| {s['good_landing_aim_pct']:.2f} [{alo:.2f}, {ahi:.2f}] | {s['fuel_kg']['mean']:.2f} "
                f"| {s['terminal_position_cm']['mean']:.1f} / {s['terminal_position_cm']['max']:.1f} "
                f"| {s['terminal_velocity_cms']['mean']:.1f} / {s['terminal_velocity_cms']['max']:.1f} "
                f"| {s['arrival_angle_deg']['mean']:.1f} | {causes} | {r['wall_s']:.1f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
