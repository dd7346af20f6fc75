"""Latency of the NumPy flight runtime: one guidance step of one spacecraft.

    .venv/bin/python bench/runtime_latency.py [--policy NAME_OR_PATH ...] [--steps 20000] [--repeats 3]

Prints one line per policy (default: every shipped policy)::

    runtime_latency policy=<name> us_per_step=<x> weights_bytes=<y> params=<n>

us_per_step is the best of ``--repeats`` passes over ``--steps`` random observations, each pass from a
zero hidden state, after 200 warm-up steps. A smoke run: ``--steps 50 --repeats 1``.
"""

import argparse
import time

import numpy as np

from asteroid_gnc.learning.checkpoint import shipped_names
from asteroid_gnc.runtime import PolicyRuntime


def main(argv=None):
    ap = argparse.ArgumentParser(description="latency of one PolicyRuntime.step")
    ap.add_argument("--policy", nargs="+", default=shipped_names(), help="shipped names or policy files")
    ap.add_argument("--steps", type=int, default=20000, help="timed steps per pass")
    ap.add_argument("--repeats", type=int, default=3, help="timed passes; the best is reported")
    a = ap.parse_args(argv)
    obs = np.random.default_rng(0).normal(size=(a.steps, 13)).astype(np.float32)
    for name in a.policy:
        rt = PolicyRuntime.load(name)
        for o in obs[:200]:
            rt.step(o)
        best = float("inf")
        for _ in range(a.repeats):
            rt.reset()
            t0 = time.perf_counter()
            for o in obs:
                rt.step(o)
            best = min(best, (time.perf_counter() - t0) / a.steps)
        print(
            f"runtime_latency policy={name} us_per_step={best * 1e6:.1f} weights_bytes={rt.weights_bytes} "
            f"params={rt.meta['policy_params']}",
            flush=True,
        )


if __name__ == "__main__":
    main()
