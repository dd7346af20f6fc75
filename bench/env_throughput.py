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

The mesh_cost lines give the env-step rate on the mesh bodies (polyhedral gravity at every RK4 stage,
the hull against the mesh at every RK4 step), float32, beside the ellipsoid's (preset ``aim-point``)
measured in the same process::

  mesh_cost case=<c> preset=<p> faces=<F> env_steps_per_s=<x> ellipsoid_env_steps_per_s=<y> ratio=<x/y> ...

Cases (``--mesh-cases``, default all): ``irregular-l2`` (320 faces, the irregular surrogate),
``irregular`` (1,280), ``itokawa-1000`` (the Itokawa surrogate), ``itokawa`` (4,998), ``eros-1708``
(the eros-shaped surrogate), ``eros-shaped`` (7,790), ``itokawa-grid`` and ``eros-grid`` (the same bodies
on the grid surrogate that training flies, ``asteroid.mesh_field = "grid"``, physics.mesh_grid; the grid
is built on first use and cached); ``none`` leaves them out.

Usage: python bench/env_throughput.py [--quick] [--sizes 1 256 4096] [--reps R] [--chunk 50]
    [--gravity ellipsoid point] [--dtype float32 float64] [--points 4096] [--gravity-reps 200]
    [--contact-runs 2] [--contact-n 4096] [--mesh-cases CASE ...] [--mesh-n 256]

``--quick`` is ``--sizes 4096``. ``--reps`` is the number of timed chunks per case (default 2 at N = 1,
else 4); ``--contact-runs 0`` leaves out the contact_cost line. Also printed, per ellipsoid form and
dtype: ``gravity_cost form=<prolate|general> dtype=<d> N=<n> ns_per_point=<x>``, the closed-form
ellipsoid field alone (``--points`` points, ``--gravity-reps`` calls). A smoke run:
``--sizes 4 --reps 1 --chunk 2 --gravity point --dtype float32 --points 16 --gravity-reps 1
--contact-runs 1 --contact-n 4 --mesh-cases irregular-l2 --mesh-n 4``.
"""

import argparse
import os

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import time  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import asteroid_gnc  # noqa: E402

asteroid_gnc.enable_x64()
from asteroid_gnc.env import Env  # noqa: E402
from asteroid_gnc.physics import gravity  # noqa: E402


def throughput(preset, grav, dtype, n, reps, chunk=50, **overrides):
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

        return jax.lax.scan(body, s, jnp.arange(chunk))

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
    rate = reps * chunk * n / (time.perf_counter() - t0)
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


MESH_CASES = {  # name: (preset, overrides)
    "irregular-l2": ("irregular", {"asteroid__irregular_level": 2}),
    "irregular": ("irregular", {}),
    "itokawa-1000": ("itokawa", {"asteroid__shape": "itokawa_1000"}),
    "itokawa": ("itokawa", {}),
    "eros-1708": ("eros-shaped", {"asteroid__shape": "eros_1708"}),
    "eros-shaped": ("eros-shaped", {}),
    "itokawa-grid": ("itokawa", {"asteroid__mesh_field": "grid"}),
    "eros-grid": ("eros-shaped", {"asteroid__mesh_field": "grid"}),
}


def mesh_cost(cases, n, reps, chunk):
    from asteroid_gnc import scenario

    base = throughput("aim-point", "ellipsoid", "float32", n, reps, chunk)
    for name in cases:
        preset, over = MESH_CASES[name]
        rate = throughput(preset, "ellipsoid", "float32", n, reps, chunk, **over)
        faces = scenario.mesh_bank(Env(preset, dtype="float32", **over).config).n_faces
        print(
            f"mesh_cost case={name} preset={preset} faces={faces} env_steps_per_s={rate:.0f} "
            f"ellipsoid_env_steps_per_s={base:.0f} ratio={rate / base:.3f} (float32, N={n}, one process)",
            flush=True,
        )


def face_select_cost(shape: str, n: int, reps: int):
    """The mesh contact test's choice of the faces it tests in full (physics.mesh.box_touches_mesh):
    the search it uses (physics.mesh.first_true: cumulative count and binary search) against a sort
    (lax.top_k of the 32 nearest) and a scatter compaction (jnp.nonzero with a fixed size), beside the
    bounding-sphere gaps alone (what every method computes first) and one exact polyhedral gravity
    evaluation for scale, at n points near the surface of the shape at unit size, float64, per batch of n."""
    from asteroid_gnc.physics import mesh, polyhedron

    bank = mesh.bank_for(shape)
    poly = jax.tree.map(lambda a: a[0], bank.tables("float64"))
    cen, rad = jnp.asarray(bank.face_centre[0]), jnp.asarray(bank.face_radius[0])
    rng = np.random.default_rng(0)
    f = rng.integers(bank.n_faces, size=n)
    pts = jnp.asarray(bank.face_centre[0][f] * (1.0 + rng.uniform(0.0, 0.02, (n, 1))))
    half = 1.0 / float(bank.unit_m[0])  # a 2 m hull at the shape's true size

    def gap(c):
        return jnp.linalg.norm(cen - c, axis=-1) - rad

    def by_sort(c):
        return jax.lax.top_k(-gap(c), mesh.NEAR_FACES)[1]

    def by_scatter(c):
        g = gap(c)
        return jnp.nonzero(g <= 3.0**0.5 * half, size=mesh.NEAR_FACES, fill_value=jnp.argmin(g))[0]

    def by_search(c):
        g = gap(c)
        return mesh.first_true(g <= 3.0**0.5 * half, mesh.NEAR_FACES, jnp.argmin(g))

    fns = {
        "sort": jax.jit(jax.vmap(by_sort)),
        "nonzero": jax.jit(jax.vmap(by_scatter)),
        "search": jax.jit(jax.vmap(by_search)),
        "gap": jax.jit(jax.vmap(lambda c: jnp.argmin(gap(c)))),
        "gravity": jax.jit(lambda r: polyhedron._block_terms(poly, r)[0]),
    }
    ms = {}
    for name, fn in fns.items():
        jax.block_until_ready(fn(pts))
        t0 = time.perf_counter()
        for _ in range(reps):
            jax.block_until_ready(fn(pts))
        ms[name] = 1e3 * (time.perf_counter() - t0) / reps
    print(
        f"face_select shape={shape} faces={bank.n_faces} N={n} sort_ms={ms['sort']:.1f} "
        f"nonzero_ms={ms['nonzero']:.1f} search_ms={ms['search']:.1f} gaps_only_ms={ms['gap']:.1f} "
        f"gravity_eval_ms={ms['gravity']:.1f} sort_over_search={ms['sort'] / ms['search']:.2f} "
        f"(float64, one device, {reps} calls each)",
        flush=True,
    )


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


def main(argv=None):
    ap = argparse.ArgumentParser(description="env-steps per second of the JAX environment")
    ap.add_argument("--quick", action="store_true", help="only N = 4096 (--sizes 4096)")
    ap.add_argument("--sizes", type=int, nargs="+", default=None, help="batch sizes N (default 1 256 4096)")
    ap.add_argument("--reps", type=int, default=None, help="timed chunks per case (default 2 at N = 1, else 4)")
    ap.add_argument("--chunk", type=int, default=50, help="guidance steps per lax.scan chunk")
    ap.add_argument("--gravity", nargs="+", default=["ellipsoid", "point"], choices=["ellipsoid", "point"])
    ap.add_argument("--dtype", nargs="+", default=["float32", "float64"], choices=["float32", "float64"])
    ap.add_argument("--points", type=int, default=4096, help="points per gravity_cost call")
    ap.add_argument("--gravity-reps", type=int, default=200, help="timed gravity_cost calls")
    ap.add_argument("--contact-runs", type=int, default=2, help="alternating runs of contact_cost (0: none)")
    ap.add_argument("--contact-n", type=int, default=4096, help="batch size of contact_cost")
    ap.add_argument("--mesh-cases", nargs="+", default=list(MESH_CASES), choices=[*MESH_CASES, "none"])
    ap.add_argument("--mesh-n", type=int, default=256, help="batch size of mesh_cost")
    ap.add_argument("--face-select", nargs="+", default=["itokawa_4998", "eros_7790"], metavar="SHAPE",
                    help="shape models for face_select_cost ('none': skip)")  # fmt: skip
    ap.add_argument("--face-select-n", type=int, default=250, help="points per face_select_cost call")
    a = ap.parse_args(argv)
    print(
        f"# jax {jax.__version__}, backend {jax.default_backend()}, {jax.local_device_count()} devices, {os.cpu_count()} cpus",
        flush=True,
    )
    for dtype in a.dtype:
        for form in ("prolate", "general"):
            gravity_cost(dtype, form, a.points, a.gravity_reps)
    if a.contact_runs > 0:
        # the cost of the hull-surface contact test: with and without, alternating, in one process
        rates = {True: [], False: []}
        for _ in range(a.contact_runs):
            for sc in (True, False):
                rates[sc].append(
                    throughput("paper", "ellipsoid", "float32", a.contact_n, a.reps or 4, a.chunk, surface_contact=sc)
                )
        on, off = np.median(rates[True]), np.median(rates[False])
        print(
            f"contact_cost env_steps_per_s_with={on:.0f} without={off:.0f} ratio={on / off:.3f} "
            f"(float32, N={a.contact_n}, medians of {a.contact_runs} alternating runs each)",
            flush=True,
        )
    for shape in (x for x in a.face_select if x != "none"):
        face_select_cost(shape, a.face_select_n, 10)
    cases = [c for c in a.mesh_cases if c != "none"]
    if cases:
        mesh_cost(cases, a.mesh_n, a.reps or 4, a.chunk)
    sizes = a.sizes or ((4096,) if a.quick else (1, 256, 4096))
    for grav in a.gravity:
        for dtype in a.dtype:
            for n in sizes:
                throughput("paper", grav, dtype, n, a.reps or (2 if n == 1 else 4), a.chunk)


if __name__ == "__main__":
    main()
