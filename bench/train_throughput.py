"""Training throughput: the whole PPO update (rollout + epochs) and the rollout alone, after compile.

    .venv/bin/python bench/train_throughput.py [--arch paper compact mlp] [--updates 10] [--set field=value]
        [--variant "field=value,field=value" --variant ...]

Prints ``train_throughput arch=<a> env_steps_per_s=<x> rollout_env_steps_per_s=<y> ...`` per
architecture, at the default PPOConfig (two XLA host devices, as the CLI trains): env-steps per
update over the median time of ``--updates`` updates (each synchronised, as the training loop
does; the median because single updates on a shared 2-core machine vary by +-20 %), and the same
for the rollout alone. With ``--variant`` (repeatable) each architecture is built once per variant
(the ``--set``s, then the variant's comma-separated ``field=value``s) and the variants' updates
are interleaved in one process, so that their ratio is measured under the same machine load;
the line then carries ``variant=...``. A smoke run: ``--arch compact --updates 1 --set n_envs=4
--set rollout_steps=4 --set bptt_chunk=2 --set minibatches=1 --set epochs=1 --set test_every=0``.
"""

import argparse
import os
import statistics
import time

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import jax  # noqa: E402

from asteroid_gnc.learning.config import PPOConfig  # noqa: E402
from asteroid_gnc.learning.ppo import Learner  # noqa: E402
from asteroid_gnc.overrides import parse_value  # noqa: E402


def _sets(items):
    out = {}
    for s in items:
        if "=" not in s:
            raise SystemExit(f"error: expected field=value, got {s!r}")
        k, v = s.split("=", 1)
        out[k.strip()] = parse_value(v.strip())
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--arch", nargs="+", default=["paper", "compact", "mlp"])
    ap.add_argument("--updates", type=int, default=10, help="timed updates (and rollouts); the median is reported")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--variant", action="append", default=None)
    a = ap.parse_args(argv)
    sets = _sets(a.set)
    print(f"# jax {jax.__version__}, backend {jax.default_backend()}, {jax.local_device_count()} devices, "
          f"{os.cpu_count()} cpus", flush=True)  # fmt: skip
    variants = a.variant if a.variant else [None]
    for arch in a.arch:
        runs = []
        for v in variants:
            cfg = PPOConfig(arch=arch).replace(**sets).replace(**_sets([s for s in (v or "").split(",") if s]))
            L = Learner(cfg)
            ts = L.init_state()
            t0 = time.perf_counter()
            ts, _ = L.update(ts)
            jax.block_until_ready(ts)
            runs.append(
                {"v": v, "cfg": cfg, "L": L, "ts": ts, "compile_s": time.perf_counter() - t0, "times": [], "roll": []}
            )
        for _ in range(a.updates):  # each update synchronised, as the training loop does (it logs each)
            for r in runs:
                t0 = time.perf_counter()
                r["ts"], r["m"] = r["L"].update(r["ts"])
                jax.block_until_ready(r["ts"])
                r["times"].append(time.perf_counter() - t0)
        for r in runs:
            r["roll_fn"] = jax.pmap(r["L"]._rollout, axis_name="devices")
            r["keys"] = jax.random.split(jax.random.PRNGKey(0), r["L"].n_devices)
            jax.block_until_ready(r["roll_fn"](r["ts"], r["keys"]))
        for _ in range(a.updates):
            for r in runs:
                t0 = time.perf_counter()
                jax.block_until_ready(r["roll_fn"](r["ts"], r["keys"]))
                r["roll"].append(time.perf_counter() - t0)
        for r in runs:
            total, roll, cfg = statistics.median(r["times"]), statistics.median(r["roll"]), r["cfg"]
            n = r["L"].steps_per_update
            tag = f" variant={r['v'] or 'default'}" if a.variant else ""
            print(
                f"train_throughput arch={arch}{tag} env_steps_per_s={n / total:.0f} "
                f"rollout_env_steps_per_s={n / roll:.0f} steps_per_update={n} epochs={cfg.epochs} "
                f"minibatches={cfg.minibatches} update_s={total:.3f} first_update_s={r['compile_s']:.1f} "
                f"epochs_done={float(r['m']['epochs_done']):.2f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
