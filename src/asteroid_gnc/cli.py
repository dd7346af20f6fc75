"""Command line: ``asteroid-gnc [demo|evaluate|train|plot-training|reproduce|presets|fields] ...``.

With no sub-command it runs the built-in default job, ``demo``: the shipped ``compact`` policy (the
best one) flying a 500-episode Monte Carlo of preset ``paper``, its results table beside the
paper's, and figures (``--policy paper`` for the Table 6 architecture).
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
        policy = make_policy(args.policy, env, mode=args.act)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    res = monte_carlo(env, policy, args.episodes, seed=args.seed, progress=not args.quiet)
    s = summarize(res)
    from .policies.trained import TrainedPolicy

    mode = f" act={args.act}" if isinstance(policy, TrainedPolicy) else ""
    title = (f"policy={args.policy}{mode} preset={cfg.preset} episodes={args.episodes} seed={args.seed} "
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


def _split_sets(items):
    """--set items -> (PPO config overrides, environment overrides); PPO fields may be prefixed 'ppo.'."""
    from .learning.config import field_names as ppo_fields

    sets = _parse_sets(items)
    ppo, env = {}, {}
    names = set(ppo_fields())
    for k, v in sets.items():
        if k.startswith("ppo."):
            k = k[4:]
            if k not in names:
                raise ValueError(f"unknown PPO config field {k!r}; allowed: {', '.join(sorted(names))}")
            ppo[k] = v
        elif k in names and "." not in k:
            ppo[k] = v
        else:
            env[k] = v
    return ppo, env


def cmd_train(args) -> int:
    _setup_jax("float32")
    from .config import make_config, with_overrides
    from .learning.checkpoint import CheckpointError
    from .learning.config import PPOConfig
    from .learning.train import Trainer

    try:
        ppo_sets, env_sets = _split_sets(args.set)
        kw = dict(ppo_sets, arch=args.arch, preset=args.preset)
        if args.total_env_steps is not None:
            kw["total_env_steps"] = args.total_env_steps
        if args.seed is not None:
            kw["seed"] = args.seed
        cfg = PPOConfig().replace(**kw)
        with_overrides(make_config(cfg.preset), env_sets)  # validate the environment overrides here
        if args.init_from and args.resume:
            raise ValueError("--init-from starts a new run; it cannot be combined with --resume")
        tr = Trainer(args.run, cfg, env_sets, resume=args.resume, progress=not args.quiet, init_from=args.init_from)
    except (ValueError, CheckpointError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"training {cfg.arch} on {cfg.preset} -> {args.run} (total {tr.cfg.total_env_steps:,} env-steps, "
          f"{tr.learner.n_devices} devices, {tr.learner.steps_per_update:,} env-steps per update)", file=sys.stderr)
    last = tr.run()
    if last:
        print(json.dumps({k: last[k] for k in ("updates", "env_steps", "episodes", "wall_s", "good_landing")
                          if k in last}))
    return 0


def cmd_plot_training(args) -> int:
    from .figures import plot_training

    try:
        paths = plot_training(args.run, args.out)
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print("figures: " + ", ".join(paths))
    return 0


def cmd_demo(args) -> int:
    _setup_jax("float64")
    from .reports import demo

    try:
        demo(args.policy, args.episodes, args.seed, args.out, progress=not args.quiet)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


def cmd_reproduce(args) -> int:
    _setup_jax("float64")
    from .reports import EXPERIMENTS, reproduce

    if args.list:
        print("\n".join(EXPERIMENTS))
        return 0
    try:
        paths = reproduce(args.out, args.episodes, args.only, args.seed, progress=not args.quiet)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print("\n".join(paths))
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="asteroid-gnc", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd")
    e = sub.add_parser("evaluate", help="Monte Carlo of a policy, printing the paper's results table")
    e.add_argument("--policy", default="paper",
                   help="registered or shipped policy name, a policy/checkpoint .npz, or file.py[:factory]")
    e.add_argument("--act", default="sample", choices=["greedy", "sample"],
                   help="trained policies: sample the distribution they were trained with (default; seeded per "
                        "episode) or fire where the network output (mean or logit) > 0 (greedy, the paper's test)")
    e.add_argument("--preset", default="paper")
    e.add_argument("--episodes", type=int, default=200)
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--dtype", default="float64", choices=["float32", "float64"])
    e.add_argument("--set", action="append", metavar="FIELD=VALUE", help="config override (repeatable)")
    e.add_argument("--json", metavar="PATH", help="write the summary as JSON")
    e.add_argument("--csv", metavar="PATH", help="write one row per episode (outcome and sampled parameters)")
    e.add_argument("--figures", metavar="DIR", help="write trajectory.png and histograms.png")
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    t = sub.add_parser("train", help="train a recurrent PPO policy (checkpoints, logs, resume)")
    t.add_argument("--preset", default="paper-train")
    t.add_argument("--arch", default="paper", choices=["paper", "compact", "mlp"])
    t.add_argument("--run", required=True, metavar="DIR", help="run folder (checkpoint, logs, policy)")
    t.add_argument("--resume", action="store_true", help="continue the run in DIR from its checkpoint")
    t.add_argument("--total-env-steps", type=int, default=None)
    t.add_argument("--init-from", default=None, metavar="CHECKPOINT",
                   help="start from another run's networks, optimizer and normaliser (a second stage)")
    t.add_argument("--seed", type=int, default=None)
    t.add_argument("--set", action="append", metavar="FIELD=VALUE",
                   help="PPO (ppo.FIELD or a PPOConfig name) or environment override (repeatable)")
    t.add_argument("--quiet", action="store_true", help="no progress line")
    pt = sub.add_parser("plot-training", help="learning curves of a run (the paper's Figs. 3-5)")
    pt.add_argument("run", metavar="DIR")
    pt.add_argument("--out", default=None, metavar="DIR", help="output folder (default: the run folder)")
    d = sub.add_parser("demo", help="the shipped policy flies a Monte Carlo; table beside the paper's, figures")
    d.add_argument("--policy", default="compact", help="shipped policy or policy file (default: compact, the best)")
    d.add_argument("--episodes", type=int, default=500)
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--out", default="reports/demo")
    d.add_argument("--quiet", action="store_true")
    rp = sub.add_parser("reproduce", help="run the paper's experiments; write reports/<name>.md")
    rp.add_argument("--episodes", type=int, default=5000)
    rp.add_argument("--only", nargs="+", metavar="NAME", help="experiments to run (default: all; --list)")
    rp.add_argument("--seed", type=int, default=0)
    rp.add_argument("--out", default="reports")
    rp.add_argument("--list", action="store_true", help="list the experiments")
    rp.add_argument("--quiet", action="store_true")
    sub.add_parser("presets", help="list presets")
    sub.add_parser("fields", help="list config fields that --set accepts")
    args = p.parse_args(argv)
    if args.cmd is None:
        args = p.parse_args(["demo"] + (argv or []))
    if args.cmd == "presets":
        from .config import PRESETS

        print("\n".join(PRESETS))
        return 0
    if args.cmd == "fields":
        from .config import field_names

        print("\n".join(field_names()))
        return 0
    if args.cmd == "train":
        return cmd_train(args)
    if args.cmd in ("demo", "reproduce"):
        if args.episodes < 1:
            print("error: --episodes must be >= 1", file=sys.stderr)
            return 2
        return cmd_demo(args) if args.cmd == "demo" else cmd_reproduce(args)
    if args.cmd == "plot-training":
        return cmd_plot_training(args)
    if args.episodes < 1:
        print("error: --episodes must be >= 1", file=sys.stderr)
        return 2
    return cmd_evaluate(args)


if __name__ == "__main__":
    sys.exit(main())
