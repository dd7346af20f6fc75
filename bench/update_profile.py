"""Where a PPO update's time goes: the rollout, one minibatch gradient step (forward + BPTT of both
networks) at several minibatch sizes, and the whole update, after compile.

    .venv/bin/python bench/update_profile.py [--arch compact] [--set field=value ...] [--reps 5]
        [--sequences 16 32 64 128]

Prints ``update_profile arch=<a> part=<rollout|grad|update> ... s=<seconds>`` lines. With
``--set devices=1`` everything runs on one host device, which shows how much of each part the
second core buys (the rollout scales with devices; the BPTT pass, whose small matrix products
already use both cores' threads on one device, less). ``--reps``: timed calls per part (the update:
at most 3); ``--sequences``: the minibatch sizes of the grad lines, besides the config's own (sizes over
the batch's sequences are left out). A smoke run: ``--reps 1 --sequences 2 --set n_envs=4
--set rollout_steps=4 --set bptt_chunk=2 --set minibatches=1 --set epochs=1 --set test_every=0``.
"""

import argparse
import os
import time

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import jax  # noqa: E402

from asteroid_gnc.learning.config import PPOConfig  # noqa: E402
from asteroid_gnc.learning.ppo import Learner  # noqa: E402
from asteroid_gnc.overrides import parse_value  # noqa: E402


def timed(f, *args, n=5):
    """Mean seconds per call of f(*args) after one compile/warm-up call."""
    jax.block_until_ready(f(*args))
    t0 = time.perf_counter()
    for _ in range(n):
        out = f(*args)
    jax.block_until_ready(out)
    return (time.perf_counter() - t0) / n


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--arch", default="compact")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help="a PPOConfig field")
    ap.add_argument("--reps", type=int, default=5, help="timed calls per part (the whole update: at most 3)")
    ap.add_argument("--sequences", type=int, nargs="+", default=[16, 32, 64, 128], help="grad minibatch sizes")
    a = ap.parse_args(argv)
    sets = {k: parse_value(v) for k, v in (s.split("=", 1) for s in a.set)}
    cfg = PPOConfig(arch=a.arch).replace(**sets)
    L = Learner(cfg)
    ts = L.init_state()
    keys = jax.random.split(jax.random.PRNGKey(0), L.n_devices)
    tag = f"update_profile arch={a.arch} devices={L.n_devices}"
    roll = jax.pmap(L._rollout, axis_name="devices")
    print(f"{tag} part=rollout env_steps={L.steps_per_update} s={timed(roll, ts, keys, n=a.reps):.4f}", flush=True)

    def make_data(ts, k):
        _, traj, v_last = L._rollout(ts, k)
        adv, ret = L.advantages(traj, v_last)
        return L.sequences(traj, adv, ret)

    data = jax.pmap(make_data, axis_name="devices")(ts, keys)
    grad = jax.pmap(lambda p, d: jax.grad(lambda p: L.loss(p, d, 0.2)[0])(p))
    B_default = L.n_seq // cfg.minibatches
    for B in sorted({*a.sequences, B_default}):
        if B > L.n_seq:
            continue
        mb = jax.tree.map(lambda x: x[:, :B], data)
        s = timed(grad, ts.params, mb, n=a.reps)
        print(
            f"{tag} part=grad sequences_per_device={B} chunk={cfg.bptt_chunk} s={s:.4f} "
            f"ms_per_sequence={1e3 * s / B:.3f}",
            flush=True,
        )
    s = timed(lambda t: L.update(t)[0], ts, n=min(3, a.reps))
    print(
        f"{tag} part=update epochs={cfg.epochs} minibatches={cfg.minibatches} s={s:.4f} "
        f"env_steps_per_s={L.steps_per_update / s:.0f}",
        flush=True,
    )


if __name__ == "__main__":
    main()
