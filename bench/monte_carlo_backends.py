"""Monte Carlo throughput: in-process (two XLA host devices) vs Ray (local, 2 workers), in one run.

Prints one line per case:
  monte_carlo backend=<inprocess|ray> block=<B> episodes=<N> wall_s=<w> episodes_per_s=<x> ...
and the ratios against the in-process default. The shipped ``compact`` policy flies preset ``paper``
greedily in float64 (seed 0), compile included (every in-process call and every fresh Ray worker
compiles). The Ray lines: ``cold`` is a fresh local Ray (worker start, JAX import and compile on each
worker included); ``warm`` flies the same Monte Carlo again on the same workers, whose compiled
programs are kept; its ratio is against the in-process warm line (the same blocks flown again by one
:class:`BlockRunner`). Compilation dominates a cold Monte Carlo of a few thousand episodes. ``overhead_per_shard_s`` = (wall x workers - seconds the shards spent flying) /
shards: scheduling, transfer and idle time per shard. Every case's per-episode results are checked
bit-identical to the in-process default run.

Usage: python bench/monte_carlo_backends.py [--quick] [--episodes N] [--no-ray]

``--episodes`` replaces the count (default 5,000; ``--quick``: 500); ``--no-ray`` prints the in-process
lines only. A smoke run: ``--episodes 4 --no-ray``.
"""

import argparse
import os

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import time  # noqa: E402

import jax  # noqa: E402
import numpy as np  # noqa: E402

import asteroid_gnc  # noqa: E402

asteroid_gnc.enable_x64()
from asteroid_gnc.env import Env  # noqa: E402
from asteroid_gnc.evaluation import BlockRunner, block_plan, monte_carlo  # noqa: E402
from asteroid_gnc.policies import flight_config, make_policy  # noqa: E402


def same(a, b):
    return all(np.array_equal(a[k], b[k]) for k in a if isinstance(a[k], np.ndarray) and k != "shard_wall_s")


def main(argv=None):
    ap = argparse.ArgumentParser(description="Monte Carlo throughput, in process and on Ray")
    ap.add_argument("--quick", action="store_true", help="500 episodes")
    ap.add_argument("--episodes", type=int, default=None, help="episodes (default 5000, --quick 500)")
    ap.add_argument("--no-ray", action="store_true", help="leave out the Ray lines")
    a = ap.parse_args(argv)
    n = a.episodes or (500 if a.quick else 5000)
    if n < 2:
        raise SystemExit("error: --episodes must be at least 2 (one block per device)")
    cfg = flight_config("compact", "paper", {"sim.dtype": "float64"})  # with what it observed in training
    env = Env(cfg)
    pol = make_policy("compact", env, mode="greedy")
    print(f"# jax {jax.__version__}, backend {jax.default_backend()}, {jax.local_device_count()} devices, "
          f"{os.cpu_count()} cpus; compact greedy on paper, float64, seed 0")  # fmt: skip
    ref = monte_carlo(env, pol, n, seed=0, progress=False)
    size, blocks = block_plan(n)
    base = ref["wall_s"]
    print(f"monte_carlo backend=inprocess block={size} blocks={blocks} episodes={n} wall_s={base:.1f} "
          f"episodes_per_s={n / base:.1f} env_steps={ref['env_steps']} (default plan)")  # fmt: skip
    runner = BlockRunner(env, pol, size)
    runner.run(0, range(blocks))  # compile
    t0 = time.perf_counter()
    warm = runner.run(0, range(blocks))
    warm_s = time.perf_counter() - t0
    print(f"monte_carlo backend=inprocess warm block={size} blocks={blocks} episodes={n} wall_s={warm_s:.1f} "
          f"episodes_per_s={n / warm_s:.1f} identical={same(warm, ref)} (compiled programs reused)")  # fmt: skip
    one = monte_carlo(env, pol, n, seed=0, progress=False, block=n // 2)
    print(f"monte_carlo backend=inprocess block={n // 2} blocks=2 episodes={n} wall_s={one['wall_s']:.1f} "
          f"episodes_per_s={n / one['wall_s']:.1f} speed_vs_default={base / one['wall_s']:.2f} "
          "(one block per device)")  # fmt: skip
    big = BlockRunner(env, pol, n // 2)
    big.run(0, range(2))  # compile
    t0 = time.perf_counter()
    big.run(0, range(2))
    big_s = time.perf_counter() - t0
    print(f"monte_carlo backend=inprocess warm block={n // 2} blocks=2 episodes={n} wall_s={big_s:.1f} "
          f"episodes_per_s={n / big_s:.1f} speed_vs_default_warm={warm_s / big_s:.2f} (one block per device)")  # fmt: skip
    if a.no_ray:
        return
    from asteroid_gnc.distributed import monte_carlo_ray, ray_session

    t0 = time.perf_counter()
    with ray_session(num_cpus=2):
        init_s = time.perf_counter() - t0
        for label in ("cold", "warm"):
            r = monte_carlo_ray(cfg, "compact", n, seed=0, act="greedy", progress=False)
            w = r["wall_s"]
            over = (w * r["workers"] - float(np.sum(r["shard_wall_s"]))) / r["shards"]
            base = ref["wall_s"] if label == "cold" else warm_s
            print(f"monte_carlo backend=ray {label} workers={r['workers']} block={size} shards={r['shards']} "
                  f"episodes={n} wall_s={w:.1f} episodes_per_s={n / w:.1f} speed_vs_inprocess={base / w:.2f} "
                  f"overhead_per_shard_s={over:.2f} identical={same(ref, r)}"
                  + (f" (ray.init {init_s:.1f} s not included)" if label == "cold" else ""))  # fmt: skip


if __name__ == "__main__":
    main()
