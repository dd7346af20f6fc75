"""Command line: ``asteroid-gnc [evaluate|presets|fields] ...``.

With no sub-command it runs the built-in default job: the scripted seeker policy flying a short
batched Monte Carlo of preset ``paper`` and printing its results table.
"""

from __future__ import annotations

import argparse
import json
import os
import sys


def _setup_jax(dtype: str):
    # Two host devices so the batch runs on both cores (must precede JAX's initialisation).
    if "--xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
        n = min(2, os.cpu_count() or 1)
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={n}").strip()
    import asteroid_gnc

    if dtype == "float64":
        asteroid_gnc.enable_x64()


def _parse_sets(items):
    from .config import parse_value

    out = {}
    for it in items or []:
        if "=" not in it:
            raise SystemExit(f"error: --set expects field=value, got {it!r}")
        k, v = it.split("=", 1)
        out[k.strip()] = parse_value(v.strip())
    return out


def cmd_evaluate(args) -> int:
    from .config import make_config, with_overrides

    try:
        cfg = make_config(args.preset)
        sets = _parse_sets(args.set)
        if "dtype" not in sets and "sim.dtype" not in sets:
            sets["sim.dtype"] = args.dtype
        cfg = with_overrides(cfg, sets)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    _setup_jax(cfg.sim.dtype)
    from .env import Env
    from .evaluation import format_table, monte_carlo, summarize
    from .policies import make_policy

    env = Env(cfg)
    try:
        policy = make_policy(args.policy, env)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    res = monte_carlo(env, policy, args.episodes, seed=args.seed, progress=not args.quiet)
    s = summarize(res)
    title = (f"policy={args.policy} preset={cfg.preset} episodes={args.episodes} seed={args.seed} "
             f"dtype={cfg.sim.dtype}  wall {res['wall_s']:.1f} s (compile included), {res['env_steps']} env-steps")
    print(format_table(s, title))
    if args.figures:
        from .evaluation import record_episode
        from .figures import plot_histograms, plot_trajectory

        rec = record_episode(env, policy, seed=args.seed, episode=0)
        p1 = plot_trajectory(rec, os.path.join(args.figures, "trajectory.png"),
                             f"{args.policy} on {cfg.preset}: episode 0 of seed {args.seed} ({rec['cause']})")
        p2 = plot_histograms(res, os.path.join(args.figures, "histograms.png"),
                             f"{args.policy} on {cfg.preset}: {args.episodes} episodes")
        print(f"figures: {p1}, {p2}")
    if args.csv:
        from .evaluation import write_csv

        write_csv(res, args.csv)
    if args.json:
        doc = {"policy": args.policy, "preset": cfg.preset, "episodes": args.episodes, "seed": args.seed,
               **{k: s[k] for k in ("good_landing_pct", "good_landing_ci95", "terminal_position_cm",
                                    "terminal_velocity_cms", "rotational_velocity_mrads", "fuel_kg",
                                    "miss_aim_point_cm", "arrival_angle_deg", "causes")},
               "wall_s": res["wall_s"], "env_steps": res["env_steps"], "overrides": sets}
        with open(args.json, "w") as f:
            json.dump(doc, f, indent=2)
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="asteroid-gnc", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd")
    e = sub.add_parser("evaluate", help="Monte Carlo of a policy, printing the paper's results table")
    e.add_argument("--policy", default="scripted", help="registered policy name (default: scripted)")
    e.add_argument("--preset", default="paper")
    e.add_argument("--episodes", type=int, default=200)
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--dtype", default="float64", choices=["float32", "float64"])
    e.add_argument("--set", action="append", metavar="FIELD=VALUE", help="config override (repeatable)")
    e.add_argument("--json", metavar="PATH", help="write the summary as JSON")
    e.add_argument("--csv", metavar="PATH", help="write one row per episode (outcome and sampled parameters)")
    e.add_argument("--figures", metavar="DIR", help="write trajectory.png and histograms.png")
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    sub.add_parser("presets", help="list presets")
    sub.add_parser("fields", help="list config fields that --set accepts")
    args = p.parse_args(argv)
    if args.cmd is None:
        args = p.parse_args(["evaluate"] + (argv or []))
    if args.cmd == "presets":
        from .config import PRESETS

        print("\n".join(PRESETS))
        return 0
    if args.cmd == "fields":
        from .config import field_names

        print("\n".join(field_names()))
        return 0
    if args.episodes < 1:
        print("error: --episodes must be >= 1", file=sys.stderr)
        return 2
    return cmd_evaluate(args)


if __name__ == "__main__":
    sys.exit(main())
