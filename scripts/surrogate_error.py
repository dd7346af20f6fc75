"""The training surrogates' gravity error against the exact mesh models, over the approach volume.

Each shape preset flies the exact polyhedral model (``asteroid.shape``); training can fly a coarser mesh
of the same body, whose field costs a fraction as much per evaluation:

* ``itokawa``: exact ``itokawa_4998``, surrogate ``itokawa_1000`` (both decimated from the 49,152-face
  Hayabusa model by ``scripts/make_shapes.py``);
* ``eros-shaped``: exact ``eros_7790``, surrogate ``eros_1708`` (the NEAR model at two resolutions);
* ``irregular``: exact bodies on the level-3 icosphere (1,280 faces), surrogate the same bodies (the same
  random draws) on level 2 (320 faces).

Points as the episodes see them: a site drawn as the simulator draws it on the exact body (area-uniform,
reachable), then a point at height h above it along a direction within 45 deg of its normal, h
log-uniform in [2, 1000] m. Both fields at the same density (Werner & Scheeres, float64). Reported per
height band: the relative error |g_s - g_e| / |g_e| (median, 95th percentile, max), and the share of points
the surrogate puts inside its own surface (where its field is not the exterior one: the surfaces differ
by the decimation).

Usage: python scripts/surrogate_error.py [--points N] [--out reports/shapes/surrogate-error]
(writes OUT.md and OUT.json)
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "src"))

BANDS_M = ((2.0, 10.0), (10.0, 30.0), (30.0, 100.0), (100.0, 300.0), (300.0, 1000.0))
PAIRS = {  # preset: (surrogate overrides, what the surrogate is)
    "itokawa": ({"asteroid.shape": "itokawa_1000"}, "itokawa_1000 (1,000 faces)"),
    "eros-shaped": ({"asteroid.shape": "eros_1708"}, "eros_1708 (1,708 faces)"),
    "irregular": ({"asteroid.irregular_level": 2}, "the same bodies on level 2 (320 faces)"),
}


def measure(preset: str, points: int, seed: int = 0) -> dict:
    import jax
    import jax.numpy as jnp

    import asteroid_gnc
    from asteroid_gnc import scenario
    from asteroid_gnc.config import make_config
    from asteroid_gnc.overrides import with_overrides
    from asteroid_gnc.physics import polyhedron

    asteroid_gnc.enable_x64()
    exact = make_config(preset)
    over, _ = PAIRS[preset]
    sur = with_overrides(exact, over)
    bank_e, bank_s = scenario.mesh_bank(exact), scenario.mesh_bank(sur)
    rng = np.random.default_rng(seed)
    keys = jax.random.split(jax.random.PRNGKey(seed), points)
    params = jax.vmap(lambda k: scenario.sample_params(k, exact))(keys)
    h = np.exp(rng.uniform(np.log(2.0), np.log(1000.0), points))
    theta = np.deg2rad(rng.uniform(0.0, 45.0, points))
    phi = rng.uniform(-np.pi, np.pi, points)
    dirs = np.asarray(jax.vmap(scenario.cone_direction)(params.normal_A, jnp.asarray(theta), jnp.asarray(phi)))
    pts = np.asarray(params.site_A) + h[:, None] * dirs
    idx = np.asarray(params.phys.shape_index)
    scale = np.asarray(params.phys.shape_scale)
    rho = np.asarray(params.density)
    rel = np.empty(points)
    inside = np.zeros(points, bool)
    for b in np.unique(idx):
        for s in np.unique(scale[idx == b]):
            sel = (idx == b) & (scale == s)
            ve, vs = bank_e.vertices[b] * s, bank_s.vertices[b] * s
            for r_ in np.unique(rho[sel]):
                m = sel & (rho == r_)
                ge = np.asarray(polyhedron.acceleration(ve, bank_e.faces, r_, pts[m]))
                gs = np.asarray(polyhedron.acceleration(vs, bank_s.faces, r_, pts[m]))
                rel[m] = np.linalg.norm(gs - ge, axis=-1) / np.linalg.norm(ge, axis=-1)
                inside[m] = np.asarray(polyhedron.solid_angle_sum(vs, bank_s.faces, pts[m])) > 2 * np.pi
    rows = []
    for lo, hi in BANDS_M:
        m = (h >= lo) & (h < hi)
        r = rel[m & ~inside]
        rows.append(
            {
                "height_m": [lo, hi],
                "points": int(m.sum()),
                "inside_surrogate_pct": 100.0 * float(inside[m].mean()) if m.any() else float("nan"),
                "rel_error_median_pct": 100.0 * float(np.median(r)) if r.size else float("nan"),
                "rel_error_p95_pct": 100.0 * float(np.percentile(r, 95)) if r.size else float("nan"),
                "rel_error_max_pct": 100.0 * float(np.max(r)) if r.size else float("nan"),
            }
        )
    return {
        "preset": preset,
        "exact": exact.asteroid.shape if preset != "irregular" else "irregular bodies, level 3",
        "exact_faces": bank_e.n_faces,
        "surrogate": PAIRS[preset][1],
        "surrogate_faces": bank_s.n_faces,
        "surrogate_overrides": over,
        "points": points,
        "seed": seed,
        "bands": rows,
    }


def markdown(results: list[dict], command: str) -> str:
    out = [
        "# Training surrogates: gravity error against the exact mesh models",
        "",
        "Each shape preset flies the exact polyhedral model; a policy may train on a coarser mesh of the same "
        "body (its field costs the face ratio less per evaluation) and is always evaluated on the exact one. "
        "Relative error |g_s - g_e| / |g_e| at points as the episodes see them (a site drawn on the exact body, "
        "a point at height h within 45 deg of its normal, h log-uniform in [2, 1000] m), same density, "
        "float64; points the surrogate puts inside its own surface are counted, not in the error columns.",
        "",
        f"Written by `{command}`.",
        "",
        "| preset | exact | surrogate | height [m] | points | inside surrogate [%] | error median [%] "
        "| error p95 [%] | error max [%] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        for b in r["bands"]:
            lo, hi = b["height_m"]
            out.append(
                f"| {r['preset']} | {r['exact']} ({r['exact_faces']:,} faces) | {r['surrogate']} | {lo:g}-{hi:g} "
                f"| {b['points']} | {b['inside_surrogate_pct']:.1f} | {b['rel_error_median_pct']:.3f} "
                f"| {b['rel_error_p95_pct']:.3f} | {b['rel_error_max_pct']:.3f} |"
            )
    return "\n".join(out) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=2000)
    ap.add_argument("--out", default=os.path.join("reports", "shapes", "surrogate-error"))
    ap.add_argument("--presets", nargs="+", default=list(PAIRS), choices=list(PAIRS))
    a = ap.parse_args(argv)
    if a.points < 10:
        raise SystemExit("--points must be at least 10")
    results = [measure(p, a.points) for p in a.presets]
    cmd = "python scripts/surrogate_error.py" + ("" if a.points == 2000 else f" --points {a.points}")
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    from asteroid_gnc.learning.checkpoint import atomic_write_bytes

    atomic_write_bytes(a.out + ".json", (json.dumps({"command": cmd, "results": results}, indent=1) + "\n").encode())
    atomic_write_bytes(a.out + ".md", markdown(results, cmd).encode())
    print(markdown(results, cmd))


if __name__ == "__main__":
    main()
