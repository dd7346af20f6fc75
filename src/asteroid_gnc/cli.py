"""Command line: ``asteroid-gnc [demo|evaluate|campaign|train|sweep|plot-training|reproduce|presets|fields] ...``.

With no sub-command it runs the built-in default job, ``demo`` (:mod:`.demo`): the shipped ``aim``
policy (the paper's stated goal, task mode aim_point) and the shipped ``compact`` policy (the paper's
site-homing experiment) fly the same 500 episodes, each judged by both landing criteria, beside the
paper's Table 8, with figures.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile

SEED_MAX = 2**31 - 1  # seeds: non-negative 32-bit integers
EPISODES_MAX = 10_000_000  # more episodes than this in one command is a typo, not a Monte Carlo
ENV_STEPS_MAX = 10**12


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2), like the command's other input errors."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (--help for usage)\n")


def _int_arg(lo: int, hi: int):
    """argparse type: a decimal integer in [lo, hi] ('1e23', '2.5' and out-of-range values refused)."""

    def parse(text: str) -> int:
        try:
            v = int(text, 10)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{v} is out of range: allowed {lo} .. {hi:,}")
        return v

    parse.__name__ = "integer"
    return parse


def _writable_folder(folder: str, opt: str, path: str) -> None:
    try:  # a real write: os.access says yes to root on read-only mounts
        fd, tmp = tempfile.mkstemp(prefix=".write-test-", dir=folder)
        os.close(fd)
        os.unlink(tmp)
    except OSError as e:
        raise ValueError(f"{opt} {path}: cannot write in {folder} ({e.strerror or e})") from None


def check_output_file(path: str, opt: str) -> None:
    """Before any work: ``path`` can be written as a file (its folder exists and is writable; it is
    not a folder, FIFO, socket or device; its name fits the file system). A symlink is checked at its
    target, which the write replaces. Raises ValueError naming the option."""
    from .learning.checkpoint import OutputError, output_target

    if os.path.isdir(path):
        raise ValueError(f"{opt} {path}: is a folder, expected a file name")
    try:
        target = output_target(path)
    except OutputError as e:
        raise ValueError(f"{opt} {e}") from None
    parent = os.path.dirname(target)
    if not os.path.isdir(parent):
        raise ValueError(f"{opt} {path}: folder {parent} does not exist")
    _writable_folder(parent, opt, path)


def check_output_dir(path: str, opt: str) -> None:
    """Before any work: ``path`` is a writable folder, or can be created in a writable one (every
    folder name to create fits the file system, and so does the whole path)."""
    p = os.path.abspath(path)
    if os.path.exists(p) and not os.path.isdir(p):
        raise ValueError(f"{opt} {path}: exists and is not a folder")
    q, missing = p, []
    while not os.path.exists(q):
        q, name = os.path.split(q)
        missing.append(name)
    if not os.path.isdir(q):
        raise ValueError(f"{opt} {path}: {q} is a file, not a folder")
    name_max, path_max = os.pathconf(q, "PC_NAME_MAX"), os.pathconf(q, "PC_PATH_MAX")
    long = [n for n in missing if len(os.fsencode(n)) > name_max]
    if long or len(os.fsencode(p)) >= path_max:
        what = (
            f"folder name {long[0][:40]}... is longer than {name_max} bytes" if long else f"path of {path_max}+ bytes"
        )
        raise ValueError(f"{opt} {path}: {what} (File name too long)")
    _writable_folder(q, opt, path)


def _check_address(address: str | None) -> None:
    """Before any work: a Ray ``--address`` is ``host:port``, ``ray://host[:port]`` or ``auto``
    (ValueError otherwise); whether it answers is checked when Ray starts."""
    if address is not None:
        from .distributed import check_address

        check_address(address)


def _setup_jax(dtype: str):
    # Two host devices so the batch runs on both cores (must precede JAX's initialisation).
    if "--xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
        n = min(2, os.cpu_count() or 1)
        os.environ["XLA_FLAGS"] = (
            os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={n}"
        ).strip()
    import asteroid_gnc

    if dtype == "float64":
        asteroid_gnc.enable_x64()


def _parse_sets(items):
    from .overrides import parse_value

    out = {}
    for it in items or []:
        if "=" not in it:
            raise ValueError(f"--set expects FIELD=VALUE, got {it!r}")
        k, v = it.split("=", 1)
        if not k.strip():
            raise ValueError(f"--set expects FIELD=VALUE, got {it!r}")
        out[k.strip()] = parse_value(v.strip())
    return out


def cmd_evaluate(args) -> int:
    from .config import make_config
    from .overrides import changed_fields, preset_label, qualified_name

    try:
        make_config(args.preset)
        sets = {qualified_name(k): v for k, v in _parse_sets(args.set).items()}
        if "dtype" not in sets and "sim.dtype" not in sets:
            sets["sim.dtype"] = args.dtype
        from .policies import flight_config

        cfg = flight_config(args.policy, args.preset, sets)
        if args.address and args.backend != "ray":
            raise ValueError("--address needs --backend ray")
        if args.workers and args.backend != "ray":
            raise ValueError("--workers needs --backend ray")
        if args.store and args.backend == "ray":
            raise ValueError("--store flies in this process: it does not go with --backend ray")
        _check_address(args.address)
        for opt, path in (("--json", args.json), ("--csv", args.csv)):
            if path:
                check_output_file(path, opt)
        if args.figures:
            check_output_dir(args.figures, "--figures")
        if args.store:
            check_output_dir(args.store, "--store")
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    _setup_jax(cfg.sim.dtype)
    from .env import Env
    from .evaluation import format_table, monte_carlo, summarize
    from .policies import make_policy

    env = Env(cfg)
    store = None
    try:
        policy = make_policy(args.policy, env, mode=args.act)
        if args.store:  # once the policy loads: a store names the run it holds
            from .blockstore import BlockStore, run_identity
            from .evaluation import block_plan

            size = block_plan(args.episodes, args.block)[0]
            ident = run_identity(cfg, args.policy, args.act, args.seed, args.episodes, size, 64)
            store = BlockStore(args.store, ident, log=lambda msg: print(msg, file=sys.stderr))
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.backend == "ray":
        from .distributed import monte_carlo_ray

        try:
            res = monte_carlo_ray(
                cfg,
                args.policy,
                args.episodes,
                seed=args.seed,
                act=args.act,
                block=args.block,
                address=args.address,
                progress=not args.quiet,
                num_cpus=args.workers,
            )
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        except RuntimeError as e:  # Ray failed to start or lost the cluster: an environment failure
            print(f"error: {e}", file=sys.stderr)
            return 1
    else:
        res = monte_carlo(
            env, policy, args.episodes, seed=args.seed, progress=not args.quiet, block=args.block, store=store
        )
    thrust_ok = None
    if args.thrust_feasibility:  # the same draws: per-episode thrust demand of the approach and the hold
        from .approach import thrust_feasibility

        tf = thrust_feasibility(env, args.episodes, args.seed)
        res["param/thrust_path_ratio"], res["param/thrust_hold_ratio"] = tf.path_ratio, tf.hold_ratio
        thrust_ok = tf.feasible
    s = summarize(res, thrust_feasible=thrust_ok)
    from .policies.trained import TrainedPolicy

    mode = f" act={args.act}" if isinstance(policy, TrainedPolicy) else ""
    title = (
        f"policy={args.policy}{mode} preset={preset_label(cfg)} episodes={args.episodes} seed={args.seed} "
        f"dtype={cfg.sim.dtype}  wall {res['wall_s']:.1f} s (compile included), {res['env_steps']} env-steps"
    )
    if args.backend == "ray":
        title += f"\nbackend ray: {res['shards']} shards on {res['workers']} workers"
    if store is not None:
        title += (f"\nstore {args.store}: {res['blocks_stored']} blocks read back; wall is the flying time "
                  f"of every block")  # fmt: skip
    print(format_table(s, title))
    if args.figures:
        from .evaluation import record_episodes
        from .figures import plot_asteroid_3d, plot_histograms, plot_trajectory

        recs = record_episodes(env, policy, seed=args.seed, episodes=range(min(8, args.episodes)))
        rec = recs[0]
        p1 = plot_trajectory(
            rec,
            os.path.join(args.figures, "trajectory.png"),
            f"{args.policy} on {cfg.preset}: episode 0 of seed {args.seed} ({rec['cause']})",
        )
        p2 = plot_histograms(
            res,
            os.path.join(args.figures, "histograms.png"),
            f"{args.policy} on {cfg.preset}: {args.episodes} episodes",
        )
        p3 = plot_asteroid_3d(
            rec,
            recs[1:],
            os.path.join(args.figures, "asteroid3d.png"),
            f"{args.policy} on {cfg.preset}: episodes 0-{len(recs) - 1} of seed {args.seed}",
        )
        print(f"figures: {p1}, {p2}, {p3}")
    if args.csv:
        from .evaluation import write_csv

        write_csv(res, args.csv)
    if args.json:
        doc = {
            "policy": args.policy,
            "preset": cfg.preset,
            "overrides": {k: v for k, v in changed_fields(cfg).items() if k != "sim.dtype"},  # vs the preset
            "dtype": cfg.sim.dtype,
            "episodes": args.episodes,
            "seed": args.seed,
            **{
                k: s[k]
                for k in (
                    "good_landing_pct",
                    "good_landing_ci95",
                    "good_landing_aim_pct",
                    "good_landing_aim_ci95",
                    "terminal_position_cm",
                    "terminal_velocity_cms",
                    "rotational_velocity_mrads",
                    "fuel_kg",
                    "miss_aim_point_cm",
                    "arrival_angle_deg",
                    "causes",
                    "failures_aim",
                    "failures_paper",
                    "floor_feasible_pct",
                    "floor_feasible_episodes",
                    "good_landing_aim_of_feasible_pct",
                    "good_landing_aim_of_feasible_ci95",
                    "thrust_feasible_pct",
                    "good_landing_aim_of_thrust_feasible_pct",
                    "good_landing_aim_of_thrust_feasible_ci95",
                    "site_rejected_pct",
                    "site_unreachable_episodes",
                )
                if k in s  # the floor keys: virtual-seeker modes only; the site keys: mesh bodies only;
                #            the thrust keys: with --thrust-feasibility
            },
            "backend": args.backend,
            "wall_s": res["wall_s"],
            "env_steps": res["env_steps"],
            **({"blocks_stored": res["blocks_stored"]} if store is not None else {}),
        }
        from .learning.checkpoint import atomic_write_bytes, dumps_strict

        atomic_write_bytes(args.json, (dumps_strict(doc, indent=2) + "\n").encode())  # NaN/inf -> null
    return 0


def _split_sets(items):
    """--set items -> (PPO config overrides, environment overrides). ``ppo.FIELD`` is a PPO field and
    ``env.SECTION.FIELD`` (or ``SECTION.FIELD``) an environment field; a bare name goes where it
    exists, and a bare name that exists in both is refused (never routed to the wrong config)."""
    import dataclasses

    from .learning.config import PPOConfig
    from .overrides import coerce_field, field_names

    sets = _parse_sets(items)
    ppo, env = {}, {}
    types = {f.name: str(f.type) for f in dataclasses.fields(PPOConfig)}
    env_bare = {n.split(".", 1)[1] for n in field_names()}
    for k, v in sets.items():
        if k.startswith("ppo."):
            k = k[4:]
            if k not in types:
                raise ValueError(f"unknown PPO config field {k!r}; allowed: {', '.join(sorted(types))}")
            ppo[k] = coerce_field("ppo", k, types[k], v)
        elif k.startswith("env."):
            env[k[4:]] = v
        elif k in types and "." not in k:
            if k in env_bare:
                raise ValueError(f"--set {k}: both a PPO and an environment field; write ppo.{k} or env.SECTION.{k}")
            ppo[k] = coerce_field("ppo", k, types[k], v)
        else:
            env[k] = v
    return ppo, env


def _recipe_needs_x64(name_or_path: str) -> bool:
    """Whether a recipe flies the on-board range-scale estimate (a float64 simulation; the policy file
    stays float32) in its env, a stage's env or its validation: read from its TOML before JAX starts."""
    import tomllib

    from .recipe import HERE, RecipeError, find_toml, recipe_names

    try:
        with open(find_toml(name_or_path, HERE, "recipe", recipe_names(), RecipeError), "rb") as f:
            d = tomllib.load(f)
    except (OSError, RecipeError, tomllib.TOMLDecodeError):
        return False  # load_recipe names the problem
    table = lambda t: t if isinstance(t, dict) else {}  # noqa: E731
    stages = d.get("stage", [])
    tables = [table(d.get("env")), table(table(d.get("validation")).get("set"))]
    tables += [table(st.get("env")) for st in (stages if isinstance(stages, list) else []) if isinstance(st, dict)]
    return any(t.get("task.range_scale_estimate") is True for t in tables)


def cmd_train_recipe(args) -> int:
    _setup_jax("float64" if _recipe_needs_x64(args.recipe) else "float32")
    from .learning.checkpoint import CheckpointError
    from .recipe import Interrupted, RecipeError, load_recipe, run_recipe

    try:
        if args.set or args.init_from or args.total_env_steps is not None or args.resume:
            raise ValueError(
                "--recipe runs its own schedule: --set, --init-from, --total-env-steps and --resume "
                "do not apply (the same --recipe command resumes a stopped run)"
            )
        if args.preset is not None or args.arch is not None:
            raise ValueError("--recipe sets the preset and architecture: drop --preset / --arch")
        rec = load_recipe(args.recipe)
        seed = rec.seed if args.seed is None else args.seed
        if seed < 0:
            raise ValueError(f"--seed {seed}: must be >= 0")
        run = args.run or os.path.join("runs", f"{rec.name}-seed{seed}")
        check_output_dir(run, "--run")
        print(
            f"recipe {rec.name} ({rec.sha256}), seed {seed} -> {run}: "
            + " + ".join(f"{st.name} {st.total_env_steps / 1e6:g} M" for st in rec.stages),
            file=sys.stderr,
        )
        meta = run_recipe(rec, run, seed=seed, progress=not args.quiet)
        if args.ship:
            from .recipe import ship

            print("shipped: " + ", ".join(ship(os.path.join(run, "policy"), rec.name)))
    except (ValueError, RecipeError, CheckpointError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except Interrupted as e:
        print(f"stopped: {e}", file=sys.stderr)
        return 130
    pv = meta["provenance"]
    from .learning.checkpoint import dumps_strict

    print(
        dumps_strict(
            {
                "policy": os.path.join(run, "policy.npz"),
                "chosen": pv["chosen"],
                "validation": pv["validation"][pv["chosen"]],
            }
        )
    )
    return 0


def cmd_train(args) -> int:
    if args.recipe:
        return cmd_train_recipe(args)
    if args.run is None:
        print("error: train needs --run DIR (or --recipe NAME)", file=sys.stderr)
        return 2
    if args.ship:
        print("error: --ship goes with --recipe", file=sys.stderr)
        return 2
    _setup_jax("float32")
    from .config import make_config
    from .learning import train as T
    from .learning.checkpoint import CheckpointError
    from .learning.config import PPOConfig
    from .overrides import with_overrides

    try:
        check_output_dir(args.run, "--run")
        ppo_sets, env_sets = _split_sets(args.set)
        # settings named on this command line; --resume restores every other one from the run
        explicit = dict(ppo_sets)
        for k in ("arch", "preset", "total_env_steps", "seed"):
            if getattr(args, k) is not None:
                explicit[k] = getattr(args, k)
        if args.resume:
            T.check_resumable(args.run)
            cfg, restored, source = T.resume_settings(args.run, explicit)
            if restored:
                print(
                    f"--resume: restored from {source}: " + ", ".join(f"{k}={v}" for k, v in restored.items()),
                    file=sys.stderr,
                )
        else:
            cfg = PPOConfig().replace(**explicit)
        with_overrides(make_config(cfg.preset), env_sets)  # validate the environment overrides here
        if args.init_from and args.resume:
            raise ValueError("--init-from starts a new run; it cannot be combined with --resume")
        tr = T.Trainer(args.run, cfg, env_sets, resume=args.resume, progress=not args.quiet, init_from=args.init_from)
    except (ValueError, CheckpointError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(
        f"{'resuming' if args.resume else 'training'} {tr.cfg.arch} on {tr.cfg.preset} -> {args.run} "
        f"(total {tr.cfg.total_env_steps:,} env-steps, "
        f"{tr.learner.n_devices} devices, {tr.learner.steps_per_update:,} env-steps per update)",
        file=sys.stderr,
    )
    last = tr.run()
    if last:
        from .learning.checkpoint import dumps_strict

        print(
            dumps_strict(
                {k: last[k] for k in ("updates", "env_steps", "episodes", "wall_s", "good_landing") if k in last}
            )
        )
    return 0


def _recipe_names() -> list[str]:
    """The shipped recipes' names (``recipes/*.toml``), for --help."""
    from .recipe import recipe_names

    return recipe_names()


def cmd_fields(args) -> int:
    """Every field --set accepts: the environment's (value in --preset) and the trainer's (PPOConfig)."""
    import dataclasses

    from .learning.config import PPOConfig
    from .overrides import describe_fields, field_docs

    try:
        rows = describe_fields(args.preset)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    w = 46

    def line(left: str, doc: str) -> str:
        return f"  {left.ljust(w)}  {doc}" if len(left) <= w else f"  {left}\n  {' ' * w}  {doc}"

    from .config import PRESETS

    print(f"Presets (--preset): {', '.join(PRESETS)}\n")
    print(f"Environment (evaluate, demo, train: --set SECTION.FIELD=VALUE; values of preset {args.preset}):")
    for n, v, d in rows:
        print(line(f"{n} = {v!r}", d))
    docs, ppo = field_docs(PPOConfig), PPOConfig()
    print("\nTraining (train only: --set ppo.FIELD=VALUE; defaults):")
    for f in dataclasses.fields(PPOConfig):
        print(line(f"ppo.{f.name} = {getattr(ppo, f.name)!r}", docs.get(f.name, "")))
    return 0


def cmd_plot_training(args) -> int:
    from .figures import plot_training

    try:
        check_output_dir(args.out or args.run, "--out")
        paths = plot_training(args.run, args.out)
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print("figures: " + ", ".join(paths))
    return 0


def cmd_demo(args) -> int:
    try:
        check_output_dir(args.out, "--out")
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    _setup_jax("float64")
    from .demo import demo

    try:
        demo(args.episodes, args.seed, args.out, act=args.act, progress=not args.quiet)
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
        check_output_dir(args.out, "--out")
        paths = reproduce(args.out, args.episodes, args.only, args.seed, progress=not args.quiet)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print("\n".join(paths))
    return 0


def cmd_campaign(args) -> int:
    from .campaign import CampaignError, load_campaign, plot_heatmap, run_campaign, write_tables

    try:
        c = load_campaign(args.file, episodes=args.episodes)
        if args.address and args.backend != "ray":
            raise ValueError("--address needs --backend ray")
        if args.workers and args.backend != "ray":
            raise ValueError("--workers needs --backend ray")
        _check_address(args.address)
        out = args.out or os.path.join("campaigns", os.path.basename(c.path)[: -len(".toml")])
        check_output_dir(out, "--out")
    except (CampaignError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    _setup_jax(c.dtype)
    print(f"campaign {c.title!r}: {len(c.cells)} cells of {c.episodes} episodes, backend {args.backend}, out {out}")
    try:
        records = run_campaign(c, out, args.backend, args.address, args.block, args.workers, progress=not args.quiet)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except RuntimeError as e:  # Ray failed to start or lost the cluster: an environment failure
        print(f"error: {e}", file=sys.stderr)
        return 1
    csv_path, md_path = write_tables(c, records, out)
    fig = plot_heatmap(c, records, os.path.join(out, "heatmap.png"))
    with open(md_path) as f:
        print(f.read())
    print(f"wrote {md_path}, {csv_path}, {fig}")
    return 0


def cmd_sweep(args) -> int:
    from .recipe import RecipeError
    from .sweep import plan_sweep, run_sweep, write_sweep_tables

    try:
        plan_sweep(args.recipes, args.seeds, args.out)  # every recipe loaded; no seed given twice
        if args.address and args.backend != "ray":
            raise ValueError("--address needs --backend ray")
        _check_address(args.address)
        if (args.cpus_per_run != 1 or args.gpus_per_run) and args.backend != "ray":
            raise ValueError("--cpus-per-run and --gpus-per-run need --backend ray")
        check_output_dir(args.out, "--out")
    except (RecipeError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    _setup_jax("float32")
    print(f"sweep: {len(args.recipes)} recipes x seeds {args.seeds}, backend {args.backend}, out {args.out}")
    try:
        rows = run_sweep(
            args.recipes, args.seeds, args.out, args.backend, args.address, args.cpus_per_run, args.gpus_per_run
        )
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except RuntimeError as e:  # Ray failed to start or lost the cluster: an environment failure
        print(f"error: {e}", file=sys.stderr)
        return 1
    csv_path, md_path = write_sweep_tables(rows, args.out)
    with open(md_path) as f:
        print(f.read())
    print(f"wrote {md_path}, {csv_path}")
    return 0 if all(r.get("status") == "done" for r in rows) else 1


def cmd_basilisk(args) -> int:
    """``asteroid-gnc basilisk``: a trained policy's episodes flown in Basilisk and in our simulator."""
    from .overrides import changed_fields, preset_label

    try:
        from .policies import flight_config
        from .policies.trained import shipped_names

        if not (args.policy.endswith(".npz") or args.policy in shipped_names()):
            raise ValueError(
                f"--policy {args.policy}: expected a shipped policy name ({', '.join(shipped_names())}) or a "
                "policy .npz (Basilisk flies it through PolicyRuntime)"
            )
        from .overrides import qualified_name

        sets = {qualified_name(k): v for k, v in _parse_sets(args.set).items()}
        if sets.get("sim.dtype", "float64") != "float64":
            raise ValueError("--set sim.dtype: Basilisk's states are float64; the comparison flies float64 only")
        sets["sim.dtype"] = "float64"
        cfg = flight_config(args.policy, args.preset, sets)
        k = round(cfg.sim.dt_s / args.bsk_dt)
        if not (args.bsk_dt > 0 and k >= 1 and abs(k * args.bsk_dt - cfg.sim.dt_s) < 1e-9):
            raise ValueError(f"--bsk-dt {args.bsk_dt}: must divide the integration step sim.dt_s = {cfg.sim.dt_s} s")
        for opt, path in (("--json", args.json), ("--csv", args.csv)):
            if path:
                check_output_file(path, opt)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        from .integrations import basilisk as bsk

        basilisk = bsk.require_basilisk()
    except ImportError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    _setup_jax(cfg.sim.dtype)
    from .env import Env
    from .evaluation import summarize

    env = Env(cfg)

    def progress(sim, i, n):
        if not args.quiet:
            sys.stderr.write(f"\r{sim}: episode {i} / {n} ")
            sys.stderr.flush()
            if i == n:
                sys.stderr.write("\n")

    res = bsk.compare(env, args.policy, args.episodes, args.seed, args.bsk_dt, args.mesh_level, progress)
    summaries = {sim: summarize(res[sim]) for sim in bsk.SIMULATORS}
    agree = bsk.agreement(res)
    faces = 20 * 4**args.mesh_level
    title = (
        f"policy={args.policy} (greedy) preset={preset_label(cfg)} episodes={args.episodes} seed={args.seed}: "
        f"Basilisk {getattr(basilisk, '__version__', bsk.BSK_VERSION)} (RK4 {args.bsk_dt} s, polyhedron of "
        f"{faces} faces) beside asteroid_gnc (RK4 {cfg.sim.dt_s} s, exact ellipsoid); criterion of the policy's "
        f"task mode: {env.criterion}; wall {res['wall_s']['basilisk']:.0f} s / {res['wall_s']['asteroid_gnc']:.0f} s"
    )
    print(bsk.format_comparison(res, summaries, agree, title))
    if args.csv:
        bsk.write_comparison_csv(res, args.csv)
    if args.json:
        from .learning.checkpoint import atomic_write_bytes, dumps_strict

        def section(sim):
            s = summaries[sim]
            return {
                "policy": args.policy,
                "preset": cfg.preset,
                "overrides": {k: v for k, v in changed_fields(cfg).items() if k != "sim.dtype"},
                "dtype": cfg.sim.dtype,
                "act": "greedy",
                **{k: v for k, v in s.items() if k != "landed"},
                "episodes": args.episodes,
                "seed": args.seed,
                "backend": sim,
                "wall_s": res["wall_s"][sim],
                "env_steps": int(res[sim]["steps"].sum()),
            }

        doc = {
            "policy": args.policy,
            "episodes": args.episodes,
            "seed": args.seed,
            "criterion": env.criterion,
            "basilisk": section("basilisk"),
            "asteroid_gnc": section("asteroid_gnc"),
            "agreement": agree,
            "settings": {
                "bsk_version": bsk.BSK_VERSION,
                "bsk_dt_s": args.bsk_dt,
                "mesh_level": args.mesh_level,
                "mesh_faces": faces,
                "dt_s": cfg.sim.dt_s,
            },
        }
        atomic_write_bytes(args.json, (dumps_strict(doc, indent=2) + "\n").encode())
    return 0


def _backend_args(e) -> None:
    e.add_argument(
        "--backend",
        default="inprocess",
        choices=["inprocess", "ray"],
        help="fly the episodes in this process (default) or as shards on Ray workers (pip install "
        "'asteroid_gnc[ray]'); both give the same per-episode results bit for bit",
    )
    e.add_argument("--address", default=None, metavar="HOST:PORT", help="Ray cluster to join (default: a local Ray)")
    e.add_argument(
        "--workers", type=_int_arg(1, 4096), default=None, help="local Ray: worker processes (default: every core)"
    )
    e.add_argument(
        "--block",
        type=_int_arg(1, EPISODES_MAX),
        default=None,
        metavar="N",
        help="episodes per block (per-device batch and Ray shard; default: at most 250, an even number of "
        "blocks). Results are bit-identical for the same seed, episodes and block",
    )


def main(argv=None) -> int:
    p = _Parser(prog="asteroid-gnc", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd")
    e = sub.add_parser("evaluate", help="Monte Carlo of a policy, printing the paper's results table")
    e.add_argument(
        "--policy",
        default="paper",
        help="registered or shipped policy name, a policy/checkpoint .npz, or file.py[:factory]",
    )
    e.add_argument(
        "--act",
        default="sample",
        choices=["greedy", "sample"],
        help="trained policies: sample the distribution they were trained with (default; seeded per "
        "episode) or fire where the network output (mean or logit) > 0 (greedy, the paper's test)",
    )
    e.add_argument("--preset", default="paper")
    e.add_argument("--episodes", type=_int_arg(1, EPISODES_MAX), default=200)
    e.add_argument("--seed", type=_int_arg(0, SEED_MAX), default=0)
    e.add_argument("--dtype", default="float64", choices=["float32", "float64"])
    e.add_argument("--set", action="append", metavar="FIELD=VALUE", help="config override (repeatable)")
    e.add_argument("--json", metavar="PATH", help="write the summary as JSON")
    e.add_argument("--csv", metavar="PATH", help="write one row per episode (outcome and sampled parameters)")
    e.add_argument(
        "--figures",
        metavar="DIR",
        help="write trajectory.png, histograms.png and asteroid3d.png (the 3-D view: the body, its site and the first 8 approaches)",
    )
    e.add_argument(
        "--thrust-feasibility",
        action="store_true",
        help="also check each episode's thrust demand (approach.thrust_feasibility: the approach and the "
        "hold on the target against what the failed thruster set can give): CSV columns "
        "param/thrust_path_ratio and param/thrust_hold_ratio, the good-landing rate of the feasible episodes",
    )
    e.add_argument(
        "--store",
        metavar="DIR",
        help="keep each finished block of episodes in DIR (atomically) and fly only the blocks not there: "
        "a killed run, started again with the same arguments, goes on where it stopped, bit for bit "
        "the same results (module blockstore)",
    )
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    _backend_args(e)
    t = sub.add_parser("train", help="train a recurrent PPO policy (checkpoints, logs, resume)")
    t.add_argument("--preset", default=None, help="training preset (default paper-train)")
    t.add_argument("--arch", default=None, choices=["paper", "compact", "mlp"], help="default paper")
    t.add_argument(
        "--recipe",
        default=None,
        metavar="NAME|FILE.toml",
        help="run a whole training recipe (stages, validation, the policy file that ships); shipped: "
        + ", ".join(_recipe_names())
        + ". The same command resumes a stopped run",
    )
    t.add_argument(
        "--ship",
        action="store_true",
        help="with --recipe: also install the result as the package's shipped policy of that name",
    )
    t.add_argument(
        "--run",
        default=None,
        metavar="DIR",
        help="run folder (checkpoint, logs, policy); with --recipe default runs/<recipe>-seed<N>",
    )
    t.add_argument("--resume", action="store_true", help="continue the run in DIR from its checkpoint")
    t.add_argument(
        "--total-env-steps",
        type=_int_arg(1, ENV_STEPS_MAX),
        default=None,
        help="training budget (with --resume: default the run's own)",
    )
    t.add_argument(
        "--init-from",
        default=None,
        metavar="CHECKPOINT",
        help="start from another run's networks, optimizer and normaliser (a second stage)",
    )
    t.add_argument("--seed", type=_int_arg(0, SEED_MAX), default=None)
    t.add_argument(
        "--set",
        action="append",
        metavar="FIELD=VALUE",
        help="PPO (ppo.FIELD or a PPOConfig name) or environment override (repeatable)",
    )
    t.add_argument("--quiet", action="store_true", help="no progress line")
    pt = sub.add_parser("plot-training", help="learning curves of a run (the paper's Figs. 3-5)")
    pt.add_argument("run", metavar="DIR")
    pt.add_argument("--out", default=None, metavar="DIR", help="output folder (default: the run folder)")
    d = sub.add_parser(
        "demo", help="the shipped aim and compact policies fly the same episodes; both criteria, Table 8, figures"
    )
    d.add_argument(
        "--act", default="greedy", choices=["greedy", "sample"], help="greedy (default, the paper's test) or sample"
    )
    d.add_argument("--episodes", type=_int_arg(1, EPISODES_MAX), default=500)
    d.add_argument("--seed", type=_int_arg(0, SEED_MAX), default=0)
    d.add_argument("--out", default="reports/demo")
    d.add_argument("--quiet", action="store_true")
    rp = sub.add_parser("reproduce", help="run the paper's experiments; write reports/<name>.md")
    rp.add_argument("--episodes", type=_int_arg(1, EPISODES_MAX), default=5000)
    rp.add_argument("--only", nargs="+", metavar="NAME", help="experiments to run (default: all; --list)")
    rp.add_argument("--seed", type=_int_arg(0, SEED_MAX), default=0)
    rp.add_argument("--out", default="reports")
    rp.add_argument("--list", action="store_true", help="list the experiments")
    rp.add_argument("--quiet", action="store_true")
    cp = sub.add_parser("campaign", help="a grid of Monte Carlos (overrides x policies): table and heat map")
    cp.add_argument("file", metavar="NAME|FILE.toml", help="shipped campaign name or campaign file")
    cp.add_argument("--out", default=None, metavar="DIR", help="output folder (default campaigns/<name>)")
    cp.add_argument("--episodes", type=_int_arg(1, EPISODES_MAX), default=None, help="replace the file's count")
    _backend_args(cp)
    cp.add_argument("--quiet", action="store_true")
    sw = sub.add_parser("sweep", help="train recipes over seeds (in process or as Ray tasks); one table")
    sw.add_argument("recipes", nargs="+", metavar="RECIPE", help="shipped recipe names or recipe files")
    sw.add_argument("--seeds", nargs="+", type=_int_arg(0, SEED_MAX), required=True, metavar="N")
    sw.add_argument("--out", default=os.path.join("runs", "sweep"), metavar="DIR", help="default runs/sweep")
    sw.add_argument("--backend", default="inprocess", choices=["inprocess", "ray"])
    sw.add_argument("--address", default=None, metavar="HOST:PORT", help="Ray cluster to join (default: a local Ray)")
    sw.add_argument("--cpus-per-run", type=_int_arg(1, 1024), default=1, help="Ray: cores (XLA host devices) per run")
    sw.add_argument("--gpus-per-run", type=float, default=0.0, help="Ray: GPUs per run (0: train on the CPU)")
    bk = sub.add_parser(
        "basilisk", help="fly a trained policy's episodes in Basilisk and in our simulator, side by side"
    )
    bk.add_argument("--policy", default="compact", help="shipped policy name or policy .npz (default compact)")
    bk.add_argument("--preset", default="paper")
    bk.add_argument("--episodes", type=_int_arg(1, EPISODES_MAX), default=20)
    bk.add_argument("--seed", type=_int_arg(0, SEED_MAX), default=0)
    bk.add_argument("--set", action="append", metavar="FIELD=VALUE", help="config override (repeatable)")
    bk.add_argument("--bsk-dt", type=float, default=1.0, metavar="S", help="Basilisk's RK4 step [s] (default 1)")
    bk.add_argument("--mesh-level", type=_int_arg(0, 5), default=3, help="icosphere subdivision of the asteroid (3)")
    bk.add_argument("--json", metavar="PATH", help="write both summaries (evaluate's keys) and the agreement")
    bk.add_argument("--csv", metavar="PATH", help="write one row per episode, both simulators side by side")
    bk.add_argument("--quiet", action="store_true", help="no progress line")
    sub.add_parser("presets", help="list presets")
    fl = sub.add_parser("fields", help="list the config fields --set accepts, with their defaults and units")
    fl.add_argument("--preset", default="paper", help="show this preset's values (default: paper)")
    args = p.parse_args(argv)
    if args.cmd is None:
        args = p.parse_args(["demo"] + (argv or []))
    from .learning.checkpoint import OutputError

    try:
        return _dispatch(args)
    except OutputError as e:  # a destination that cannot be written (disk full, ...): nothing partial is left
        print(f"error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # an environment failure (an I/O error reading, ...): exit 1
        print(f"error: {f'{e.filename}: ' if e.filename else ''}{e.strerror or e}", file=sys.stderr)
        return 1


def _dispatch(args) -> int:
    if args.cmd == "presets":
        from .config import PRESETS

        print("\n".join(PRESETS))
        return 0
    if args.cmd == "fields":
        return cmd_fields(args)
    if args.cmd == "train":
        return cmd_train(args)
    if args.cmd in ("demo", "reproduce"):
        if args.episodes < 1:
            print("error: --episodes must be >= 1", file=sys.stderr)
            return 2
        return cmd_demo(args) if args.cmd == "demo" else cmd_reproduce(args)
    if args.cmd == "sweep":
        return cmd_sweep(args)
    if args.cmd == "campaign":
        return cmd_campaign(args)
    if args.cmd == "plot-training":
        return cmd_plot_training(args)
    if args.cmd == "basilisk":
        return cmd_basilisk(args)
    if args.episodes < 1:
        print("error: --episodes must be >= 1", file=sys.stderr)
        return 2
    return cmd_evaluate(args)


if __name__ == "__main__":
    sys.exit(main())
