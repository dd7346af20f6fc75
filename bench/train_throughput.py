"""Training throughput: the whole PPO update (rollout + epochs) and the rollout alone, after compile.

    .venv/bin/python bench/train_throughput.py [--arch paper compact mlp] [--updates 3] [--set field=value]

Prints ``train_throughput arch=<a> env_steps_per_s=<x> rollout_env_steps_per_s=<y> ...`` per
architecture, at the default PPOConfig (two XLA host devices, as the CLI trains).
"""

import argparse
import os
import time

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import jax  # noqa: E402

from asteroid_gnc.config import parse_value  # noqa: E402
from asteroid_gnc.learning.config import PPOConfig  # noqa: E402
from asteroid_gnc.learning.ppo import Learner  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--arch", nargs="+", default=["paper", "compact", "mlp"])
    ap.add_argument("--updates", type=int, default=3)
    ap.add_argument("--set", action="append", default=[])
    a = ap.parse_args()
    sets = {k: parse_value(v) for k, v in (s.split("=", 1) for s in a.set)}
    for arch in a.arch:
        cfg = PPOConfig(arch=arch).replace(**sets)
        L = Learner(cfg)
        ts = L.init_state()
        t0 = time.perf_counter()
        ts, _ = L.update(ts)
        jax.block_until_ready(ts)
        compile_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        for _ in range(a.updates):
            ts, m = L.update(ts)
        jax.block_until_ready(ts)
        total = (time.perf_counter() - t0) / a.updates
        roll = jax.pmap(L._rollout, axis_name="devices")
        keys = jax.random.split(jax.random.PRNGKey(0), L.n_devices)
        out = roll(ts, keys)
        jax.block_until_ready(out)
        t0 = time.perf_counter()
        for _ in range(a.updates):
            out = roll(ts, keys)
        jax.block_until_ready(out)
        r = (time.perf_counter() - t0) / a.updates
        n = L.steps_per_update
        print(f"train_throughput arch={arch} env_steps_per_s={n / total:.0f} rollout_env_steps_per_s={n / r:.0f} "
              f"steps_per_update={n} epochs={cfg.epochs} minibatches={cfg.minibatches} update_s={total:.3f} "
              f"first_update_s={compile_s:.1f} epochs_done={float(m['epochs_done']):.2f}", flush=True)


if __name__ == "__main__":
    main()
