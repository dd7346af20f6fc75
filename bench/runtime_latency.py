"""Latency of the NumPy flight runtime: one guidance step of one spacecraft.

    .venv/bin/python bench/runtime_latency.py [--policy NAME_OR_PATH ...] [--steps 20000]

Prints ``runtime_latency policy=<name> us_per_step=<x> weights_bytes=<y> params=<n>``.
"""

import argparse
import time

import numpy as np

from asteroid_gnc.runtime import _HERE, PolicyRuntime


def main():
    import os

    ap = argparse.ArgumentParser()
    shipped = sorted(f[:-4] for f in os.listdir(_HERE) if f.endswith(".npz"))
    ap.add_argument("--policy", nargs="+", default=shipped)
    ap.add_argument("--steps", type=int, default=20000)
    a = ap.parse_args()
    obs = np.random.default_rng(0).normal(size=(a.steps, 13)).astype(np.float32)
    for name in a.policy:
        rt = PolicyRuntime.load(name)
        for o in obs[:200]:
            rt.step(o)
        best = float("inf")
        for _ in range(3):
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
