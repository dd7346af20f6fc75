"""Environment throughput on this machine.

Prints one line per case:
  env_throughput preset=<p> gravity=<ellipsoid|point> dtype=<float32|float64> N=<n> env_steps_per_s=<x> ...
An env-step is one 6 s guidance step: three 2 s RK4 steps (4 derivative evaluations each, gravity
at every stage), sensors, observation, reward and termination. The batch is split across two
XLA host devices (pmap), one per core, for N >= 256; N = 1 runs on one device, and its line also
gives the latency of one jitted step call from Python. Steps run inside ``lax.scan`` chunks of 50
(as a rollout or the Monte Carlo harness does); compile time is excluded and printed separately.

The contact_cost line compares the environment with and without the hull-surface contact test
(``task.surface_contact``) in one process, as a ratio.

Usage: python bench/env_throughput.py [--quick]
"""

import os
import sys

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import time  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import asteroid_gnc  # noqa: E402

asteroid_gnc.enable_x64()
from asteroid_gnc.env import Env  # noqa: E402
from asteroid_gnc.physics import gravity  # noqa: E402

CHUNK = 50


def throughput(preset, grav, dtype, n, reps, **overrides):
    env = Env(preset, dtype=dtype, gravity_model="point_mass" if grav == "point" else "ellipsoid", **overrides)
    d = jax.local_device_count() if n >= 256 else 1
    keys = jax.random.split(jax.random.PRNGKey(0), n).reshape(d, n // d, -1)

    def start(k):
        p = jax.vmap(env.sample_params)(k)
        s, o = jax.vmap(env.reset)(k, p)
        return p, s

    def roll(k, p, s):
        act0 = jnp.zeros((k.shape[0], env.n_thrusters), env.dtype)

        def body(s, i):
            ks = jax.vmap(lambda kk: jax.random.fold_in(kk, i))(k)
            # a cheap, state-dependent pattern so thrusters fire as in flight (not constant-folded)
            act = act0.at[:, i % 12].set(1.0)
            s, o, r, te, tr, info = jax.vmap(env.step)(ks, s, act, p)
            return s, r.sum()

        return jax.lax.scan(body, s, jnp.arange(CHUNK))

    f_start, f_roll = jax.pmap(start), jax.pmap(roll)
    p, s = f_start(keys)
    t0 = time.perf_counter()
    s2, r = f_roll(keys, p, s)
    jax.block_until_ready(r)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(reps):
        s2, r = f_roll(keys, p, s)
    jax.block_until_ready(r)
    rate = reps * CHUNK * n / (time.perf_counter() - t0)
    extra = ""
    if n == 1:
        from asteroid_gnc.gym import PackedCore

        packed = PackedCore(env)
        step = packed.step
        s1, p1, _ = packed.reset(jax.random.PRNGKey(0))
        a1 = jnp.zeros(env.n_thrusters, env.dtype)
        k1 = jax.random.PRNGKey(1)
        jax.block_until_ready(step(k1, s1, a1, p1))
        lat = []
        for _ in range(200):
            t = time.perf_counter()
            out = step(k1, s1, a1, p1)
            jax.block_until_ready(out)
            lat.append(time.perf_counter() - t)
        extra = f" single_step_call_us={1e6 * np.median(lat):.0f} (one jitted step_flat called from Python, as the Gymnasium Env does; median of 200)"
    cores = f"devices={d} ({'pmap, one XLA host device per core' if d > 1 else 'one device'})"
    tag = "".join(f" {k}={v}" for k, v in overrides.items())
    print(
        f"env_throughput preset={preset} gravity={grav} dtype={dtype} N={n}{tag} env_steps_per_s={rate:.0f}"
        f"{extra} compile_s={compile_s:.1f} {cores}",
        flush=True,
    )
    return rate


def gravity_cost(dtype, form, n=4096, reps=200):
    dt = jnp.dtype(dtype)
    rng = np.random.default_rng(0)
    r = jnp.asarray(rng.normal(size=(n, 3)) * 500.0, dt)
    axes = (300.0, 200.0, 200.0) if form == "prolate" else (300.0, 220.0, 150.0)
    f = jax.jit(lambda r: gravity.ellipsoid_acceleration(r, axes, 10.0, form=form))
    jax.block_until_ready(f(r))
    t = time.perf_counter()
    for _ in range(reps):
        out = f(r)
    jax.block_until_ready(out)
    ns = (time.perf_counter() - t) / reps / n * 1e9
    print(f"gravity_cost form={form} dtype={dtype} N={n} ns_per_point={ns:.1f} (one device)", flush=True)


def main():
    quick = "--quick" in sys.argv
    print(
        f"# jax {jax.__version__}, backend {jax.default_backend()}, {jax.local_device_count()} devices, {os.cpu_count()} cpus",
        flush=True,
    )
    for dtype in ("float32", "float64"):
        for form in ("prolate", "general"):
            gravity_cost(dtype, form)
    # the cost of the hull-surface contact test: with and without, alternating, in one process
    rates = {True: [], False: []}
    for _ in range(2):
        for sc in (True, False):
            rates[sc].append(throughput("paper", "ellipsoid", "float32", 4096, 4, surface_contact=sc))
    on, off = np.median(rates[True]), np.median(rates[False])
    print(
        f"contact_cost env_steps_per_s_with={on:.0f} without={off:.0f} ratio={on / off:.3f} "
        "(float32, N=4096, medians of two alternating runs each)",
        flush=True,
    )
    sizes = (4096,) if quick else (1, 256, 4096)
    for grav in ("ellipsoid", "point"):
        for dtype in ("float32", "float64"):
            for n in sizes:
                throughput("paper", grav, dtype, n, reps=2 if n == 1 else 4)


if __name__ == "__main__":
    main()
