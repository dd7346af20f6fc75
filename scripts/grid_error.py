"""The grid surrogate of a mesh body (``asteroid.mesh_field = "grid"``, physics.mesh_grid) against the exact
model, over the approach volume: gravity error by altitude, and how often the two contact tests disagree.

For each preset, points are drawn with uniform directions from the body's centroid and log-uniform
altitudes over the surface (the outermost crossing of the radial line) from 0.5 m to 1,300 m (the
approaches start 800-1,000 m from the site), at the body's size (Itokawa's true size; ``eros-shaped`` at
the smallest size of its range, where 1,300 m is the most body sizes out). Gravity: the relative error
|g_grid - g_exact| / |g_exact| (exact: physics.polyhedron in float64). Contact: cubes of the
spacecraft's side at random attitudes, their centres 0-4 m above or below the surface along the radial
line, the surrogate's test (a corner or the centre under the radius map) against the exact one (a face
meeting the cube, or the centre inside).

    python scripts/grid_error.py --out reports/shapes/grid-error.md [--points 20000] [--cubes 4000]
"""

from __future__ import annotations

import argparse
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np

import asteroid_gnc

asteroid_gnc.enable_x64()
from asteroid_gnc.config import make_config  # noqa: E402
from asteroid_gnc.physics import mesh, mesh_grid, polyhedron, quaternion  # noqa: E402
from asteroid_gnc.scenario import mesh_bank  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from thrust_margin import write_report  # noqa: E402

PRESETS = ("itokawa", "eros-shaped")
ALT_BINS_M = (0.5, 2.0, 10.0, 50.0, 200.0, 1300.0)
CUBE_BINS_M = (-4.0, -1.0, 0.0, 1.0, 2.0, 4.0)


def body_size_m(cfg, bank) -> float:
    """The preset's reference size [m]: the true size, or the smallest of ``shape_size_range_m``."""
    r = cfg.asteroid.shape_size_range_m
    return float(bank.unit_m[0]) if r is None else float(r[0])


def gravity_rows(bank, grid, size_m: float, n: int, seed: int) -> list[str]:
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    H = mesh_grid.outer_radius(bank.vertices[0][bank.faces], d)
    alt_m = np.exp(rng.uniform(np.log(ALT_BINS_M[0]), np.log(ALT_BINS_M[-1]), n))
    pts = d * (H + alt_m / size_m)[:, None]
    v = jnp.asarray(bank.vertices[0])
    exact = np.asarray(polyhedron.acceleration(v, bank.faces, 1.0 / polyhedron.G_SI, jnp.asarray(pts)))
    approx = np.asarray(jax.vmap(lambda p: mesh_grid.acceleration_unit(grid, 0, p))(jnp.asarray(pts)))
    err = np.linalg.norm(approx - exact, axis=1) / np.linalg.norm(exact, axis=1)
    rows = []
    for lo, hi in zip(ALT_BINS_M[:-1], ALT_BINS_M[1:]):
        e = err[(alt_m >= lo) & (alt_m < hi)]
        rows.append(
            f"| {lo:g}-{hi:g} | {len(e)} | {100 * np.median(e):.3f} | {100 * np.percentile(e, 99):.2f} "
            f"| {100 * e.max():.2f} |"
        )
    return rows, float(np.median(err))


def contact_rows(bank, grid, size_m: float, side_m: float, n: int, seed: int) -> list[str]:
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    H = mesh_grid.outer_radius(bank.vertices[0][bank.faces], d)
    lift_m = rng.uniform(CUBE_BINS_M[0], CUBE_BINS_M[-1], n)
    centres = d * (H + lift_m / size_m)[:, None]
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    dcm = jax.vmap(quaternion.to_dcm)(jnp.asarray(q))
    half = 0.5 * side_m / size_m
    tri = jnp.asarray(bank.vertices[0][bank.faces])
    poly = polyhedron.prepare(jnp.asarray(bank.vertices[0]), bank.faces)
    cen, rad = jnp.asarray(bank.face_centre[0]), jnp.asarray(bank.face_radius[0])
    exact = np.asarray(
        jax.lax.map(
            lambda a: mesh.box_touches_mesh(tri, poly, a[0], a[1], half, spheres=(cen, rad)),
            (jnp.asarray(centres), dcm),
        )
    )
    approx = np.asarray(jax.vmap(lambda c, m: mesh_grid.box_touches_surface(grid, 0, c, m, half))(centres, dcm))
    rows = []
    for lo, hi in zip(CUBE_BINS_M[:-1], CUBE_BINS_M[1:]):
        s = (lift_m >= lo) & (lift_m < hi)
        ex, ap = exact[s], approx[s]
        rows.append(
            f"| {lo:+g} to {hi:+g} | {s.sum()} | {100 * ex.mean():.1f} | {100 * ap.mean():.1f} "
            f"| {int(np.sum(ap & ~ex))} | {int(np.sum(ex & ~ap))} |"
        )
    return rows


def report(points: int, cubes: int, seed: int) -> str:
    grav = [
        "| preset | altitude m | points | error median % | error p99 % | error max % |",
        "|---|---|---|---|---|---|",
    ]
    cont = [
        "| preset | centre's height over the surface m | cubes | exact: contact % | grid: contact % | grid only "
        "| exact only |",
        "|---|---|---|---|---|---|---|",
    ]
    bodies = []
    for preset in PRESETS:
        cfg = make_config(preset)
        bank = mesh_bank(cfg)
        shape = tuple(cfg.asteroid.mesh_grid_shape)
        grid = mesh_grid.grid_for(bank, shape)
        size = body_size_m(cfg, bank)
        bodies.append(
            f"`{preset}`: {bank.n_faces} faces at {size:.0f} m, grid of {shape[0]} x {shape[1] + 1} x "
            f"{shape[2] + 1} nodes"
        )
        rows, _ = gravity_rows(bank, grid, size, points, seed)
        grav += [f"| {preset} " + r for r in rows]
        cont += [f"| {preset} " + r for r in contact_rows(bank, grid, size, cfg.spacecraft.side_m, cubes, seed + 1)]
    lines = [
        "## The grid surrogate against the exact model",
        "",
        "; ".join(bodies) + ".",
        "",
        f"**Gravity** ({points} points per preset, relative error of the acceleration):",
        "",
        *grav,
        "",
        f"**Contact** ({cubes} cubes of the spacecraft's 2 m side per preset, random attitudes):",
        "",
        *cont,
        "",
        f"Written by `python scripts/grid_error.py --points {points} --cubes {cubes} --seed {seed} --out "
        "reports/shapes/grid-error.md`.",
    ]
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=20000, help="gravity points per preset")
    ap.add_argument("--cubes", type=int, default=4000, help="contact poses per preset")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="markdown file (default: stdout)")
    a = ap.parse_args(argv)
    if a.points < 100 or a.cubes < 100:
        ap.error("--points and --cubes must be >= 100")
    write_report(report(a.points, a.cubes, a.seed), a.out)


if __name__ == "__main__":
    main()
