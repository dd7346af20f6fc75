"""Cost of the polyhedral gravity field (``physics.polyhedron.acceleration``) on this machine.

    .venv/bin/python bench/polyhedron_gravity.py [--mesh ico3 ico4 ...] [--points 4096] [--reps 5]
        [--dtype float32 float64]

Prints one line per mesh and dtype::

    polyhedron_gravity mesh=<m> faces=<F> edges=<E> dtype=<float32|float64> N=<n> ns_per_point_face=<x>
        us_per_point=<y> gravity_bound_env_steps_per_s=<z> compile_s=<c> ref=<ellipsoid|point_mass>
        max_rel_dev=<d> (one device)

One jitted call evaluates the field at N points outside the body (directions uniform, distances 1.1 to
3 times the largest vertex radius) from the mesh's prepared tables (``polyhedron.prepare``, not timed);
the best of ``--reps`` calls is reported. ns_per_point_face is that time divided by N and by F (one
evaluation sums over the F faces and the E = 3F/2 edges). gravity_bound_env_steps_per_s is
1 / (12 evaluations x us_per_point): what gravity alone would allow an env-step (three RK4 steps of four
stages each, one spacecraft per point), an upper bound, not a measured env-step rate.
max_rel_dev is the largest |g - g_ref| / |g_ref| over the points, a check that the timed call computed
the field: for an ``ico<L>`` mesh g_ref is the closed-form field of the ellipsoid it is inscribed in
(``gravity.ellipsoid_acceleration_general``, same density), so the deviation is the mesh's
discretisation error and falls about 4x per level (ico1 ~1e-1, ico3 ~1e-2); for a shape file it is the
point mass of the mesh's own mass (``polyhedron.volume`` x density): the non-spherical part of the field.

Meshes: ``ico<L>`` is an icosphere of level L mapped onto a 300 x 220 x 150 m ellipsoid (20 * 4**L faces:
ico3 = 1,280, ico4 = 5,120); any other name is a shape file ``<name>.npz`` (arrays ``vertices_m``,
``faces``) in ``asteroid_gnc/data/shapes`` or a path to one. A smoke run:
``--mesh ico1 --points 16 --reps 1 --dtype float32``.
"""

import argparse
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

import asteroid_gnc

asteroid_gnc.enable_x64()
from asteroid_gnc.physics import polyhedron as P  # noqa: E402
from asteroid_gnc.physics.gravity import G_SI, ellipsoid_acceleration_general  # noqa: E402

SHAPES = os.path.join(os.path.dirname(asteroid_gnc.__file__), "data", "shapes")
AXES_M = (300.0, 220.0, 150.0)
DENSITY = 2000.0  # [kg/m^3]


def load_mesh(name):
    """(vertices [m], faces) of ``ico<L>`` or a shape file."""
    if name.startswith("ico") and name[3:].isdigit():
        return P.ellipsoid_mesh(AXES_M, int(name[3:]))
    path = name if name.endswith(".npz") else os.path.join(SHAPES, name + ".npz")
    if not os.path.isfile(path):
        raise SystemExit(f"error: mesh {name!r}: no icosphere name (ico<L>) and no shape file {path}")
    with np.load(path) as d:
        return d["vertices_m"], d["faces"]


def cost(name, dtype, n, reps):
    v, f = load_mesh(name)
    dt = jnp.dtype(dtype)
    poly = P.prepare(np.asarray(v, dt), f)
    edges = len(P.topology(f, len(v)).edges)
    R = float(np.linalg.norm(v, axis=1).max())
    rng = np.random.default_rng(0)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = d * R * rng.uniform(1.1, 3.0, (n, 1))
    r_dev = jnp.asarray(r, dt)
    fn = jax.jit(lambda p, x: P.acceleration(p, None, DENSITY, x))
    t0 = time.perf_counter()
    g = jax.block_until_ready(fn(poly, r_dev))
    compile_s = time.perf_counter() - t0
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(poly, r_dev))
        best = min(best, time.perf_counter() - t0)
    if name.startswith("ico") and name[3:].isdigit():
        ref = "ellipsoid"
        mu = G_SI * DENSITY * 4.0 / 3.0 * np.pi * np.prod(AXES_M)
        g_ref = np.asarray(ellipsoid_acceleration_general(jnp.asarray(r), AXES_M, mu))
    else:
        ref = "point_mass"
        mu = G_SI * DENSITY * float(P.volume(np.asarray(v, np.float64), f))
        g_ref = -mu * r / np.linalg.norm(r, axis=1, keepdims=True) ** 3
    dev = float(np.max(np.linalg.norm(np.asarray(g, np.float64) - g_ref, axis=1) / np.linalg.norm(g_ref, axis=1)))
    F = len(f)
    us = best / n * 1e6
    print(
        f"polyhedron_gravity mesh={name} faces={F} edges={edges} dtype={dtype} N={n} "
        f"ns_per_point_face={best / n / F * 1e9:.2f} us_per_point={us:.2f} "
        f"gravity_bound_env_steps_per_s={1e6 / (12 * us):.0f} compile_s={compile_s:.1f} "
        f"ref={ref} max_rel_dev={dev:.3g} (one device)",
        flush=True,
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description="ns per evaluation per face of the polyhedral gravity field")
    ap.add_argument("--mesh", nargs="+", default=["ico3", "ico4"], help="ico<L> or shape names / .npz paths")
    ap.add_argument("--points", type=int, default=4096, help="field points per call")
    ap.add_argument("--reps", type=int, default=5, help="timed calls; the best is reported")
    ap.add_argument("--dtype", nargs="+", default=["float32", "float64"], choices=["float32", "float64"])
    a = ap.parse_args(argv)
    print(
        f"# jax {jax.__version__}, backend {jax.default_backend()}, {jax.local_device_count()} devices, "
        f"{os.cpu_count()} cpus",
        flush=True,
    )
    for name in a.mesh:
        for dtype in a.dtype:
            cost(name, dtype, a.points, a.reps)


if __name__ == "__main__":
    main()
