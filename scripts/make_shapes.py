"""Make the package's shape models (src/asteroid_gnc/data/shapes/*.npz + shapes.json) from the public files.

Reads ../shared/data/shapes/ (Itokawa OBJ, Eros .txt / .tab, provenance in its README) once, offline; the
package reads only its own copies at run time. For each mesh:

1. parse (kilometres) and convert to metres; Itokawa's OBJ duplicates vertices along texture seams: they
   are welded (vertices with identical coordinates merged, faces re-indexed);
2. check it is a closed 2-manifold with every face consistently oriented (physics.polyhedron.topology:
   every directed edge run once, its reverse once), no degenerate face, and outward normals (positive
   signed volume; an all-inward file would be flipped and the flip recorded);
3. centre it on its solid centroid (uniform density), so that the body frame's origin is the centre of mass;
4. Itokawa only: decimate 49,152 faces to ``--itokawa-faces`` (default 5,000) by quadric-error edge
   collapse (Garland & Heckbert 1997, the Fast-Quadric-Mesh-Simplification library through the
   ``fast-simplification`` package, extra ``.[shapes]``), re-check, re-centre, and measure the decimated
   mesh's gravity against the full mesh's over a shell 1.1-2 bounding radii (random directions); also
   to ``--surrogate-faces`` (default 1,000): ``itokawa_<F>``, the surrogate the shape recipes train on;
5. write ``<name>.npz`` (vertices_m float64 (V, 3), faces int32 (F, 3), counter-clockwise seen from outside)
   and one ``shapes.json`` with each file's source, credit, licence, processing and mass properties.

Usage: python scripts/make_shapes.py [--source DIR] [--out DIR] [--itokawa-faces N] [--surrogate-faces N]
       [--check-points N]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "src"))

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

from asteroid_gnc.physics import polyhedron as P  # noqa: E402

CREDIT = (
    "Shape model as distributed in the Basilisk astrodynamics framework (AVSLab/basilisk, commit babdff7a6, "
    "ISC licence), at {path}. The underlying shape model is a NASA mission product ({mission}) in the public "
    "domain."
)
SOURCES = {
    "itokawa": ("itokawa_50k.obj", "examples/dataForExamples/Itokawa/ItokawaHayabusa.obj", "Hayabusa (JAXA/NASA)"),
    "eros_1708": (
        "eros_856v_1708f.txt",
        "src/simulation/dynamics/gravityEffector/_UnitTest/EROS856Vert1708Fac.txt",
        "NEAR Shoemaker",
    ),
    "eros_7790": ("eros_3897v_7790f.tab", "supportData/LocalGravData/eros007790.tab", "NEAR Shoemaker"),
}
DENSITY_FOR_CHECKS = {"itokawa": 1900.0, "eros_1708": 2670.0, "eros_7790": 2670.0}  # README's bulk densities


def read_obj(path):
    v, f = [], []
    with open(path) as fh:
        for line in fh:
            p = line.split()
            if not p:
                continue
            if p[0] == "v":
                v.append([float(x) for x in p[1:4]])
            elif p[0] == "f":
                if len(p) != 4:
                    raise ValueError(f"{path}: a face that is not a triangle: {line!r}")
                f.append([int(x.split("/")[0]) - 1 for x in p[1:4]])  # 1-based, 'v/vt'
    return np.array(v), np.array(f, np.int64), "1-based (OBJ)"


def read_eros_txt(path):
    rows = open(path).read().split("\n")
    nv, nf = (int(x) for x in rows[0].split())
    v = np.array([[float(x) for x in r.split()] for r in rows[1 : 1 + nv]])
    f = np.array([[int(x) for x in r.split()] for r in rows[1 + nv : 1 + nv + nf]], np.int64)
    f, indexing = _zero_based(f, nv)
    return v, f, indexing


def read_eros_tab(path):
    v, f = [], []
    for line in open(path):
        p = line.split()
        if p and p[0] == "v":
            v.append([float(x) for x in p[1:4]])
        elif p and p[0] == "f":
            f.append([int(x) for x in p[1:4]])
    v = np.array(v)
    f, indexing = _zero_based(np.array(f, np.int64), len(v))
    return v, f, indexing


def _zero_based(f, nv):
    """The files' indexing, read from the data rather than assumed: 1-based if the indices run 1..V."""
    if f.min() == 1 and f.max() == nv:
        return f - 1, "1-based"
    if f.min() == 0 and f.max() == nv - 1:
        return f, "0-based"
    raise ValueError(f"face indices {f.min()}..{f.max()} fit neither 0..{nv - 1} nor 1..{nv}")


def weld(v, f):
    """Merge vertices with identical coordinates; returns (vertices, faces, number merged)."""
    uniq, inv = np.unique(v, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    return uniq, inv[f], len(v) - len(uniq)


def drop_unused(v, f):
    used = np.unique(f)
    remap = -np.ones(len(v), np.int64)
    remap[used] = np.arange(len(used))
    return v[used], remap[f]


def check_and_centre(v, f, steps):
    """Closed, consistently oriented, outward; centred on the centroid. Returns (v, f, steps)."""
    v, f = drop_unused(v, f)
    P.topology(f, len(v))  # raises unless closed and consistently oriented
    vol = float(P.volume(v, f))
    if vol < 0:
        f = f[:, ::-1].copy()
        steps.append("faces reversed (the file's were inward: negative signed volume)")
        vol = -vol
    nv, nf = len(v), len(f)
    nE = 3 * nf // 2
    if nv - nE + nf != 2:
        raise ValueError(f"Euler characteristic {nv - nE + nf}, not 2 (a sphere)")
    area2 = np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    if area2.min() <= 0:
        raise ValueError("a face of zero area")
    c = np.asarray(P.centroid(v, f))
    steps.append(
        f"checked: closed 2-manifold (every edge shared by two faces, opposite directions), genus 0 (V - E + F = 2), "
        f"outward normals (volume {vol:.6g} m^3 > 0); centred on the solid centroid (moved by "
        f"[{c[0]:.3f}, {c[1]:.3f}, {c[2]:.3f}] m)"
    )
    return v - c, f.astype(np.int32), steps


def decimate(v, f, target):
    """Quadric-error edge collapse to ``target`` faces (fast-simplification)."""
    try:
        import fast_simplification
    except ImportError as e:
        raise SystemExit("decimation needs fast-simplification: pip install -e '.[shapes]'") from e
    ratio = 1.0 - target / len(f)
    vd, fd = fast_simplification.simplify(v.astype(np.float64), f.astype(np.int32), target_reduction=ratio, agg=7)
    return np.asarray(vd, np.float64), np.asarray(fd, np.int64)


def shell_points(radius, n, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d * radius * rng.uniform(1.1, 2.0, (n, 1))


def gravity_error(v_ref, f_ref, v, f, density, n):
    """Relative |g - g_ref| of mesh (v, f) against (v_ref, f_ref) at n points on the 1.1-2 bounding-radius shell."""
    R = float(np.linalg.norm(v_ref, axis=1).max())
    x = shell_points(R, n)
    g_ref = np.asarray(P.acceleration(v_ref, f_ref, density, x))
    g = np.asarray(P.acceleration(v, f, density, x))
    e = np.linalg.norm(g - g_ref, axis=1) / np.linalg.norm(g_ref, axis=1)
    return {
        "points": n,
        "shell_m": [round(1.1 * R, 1), round(2.0 * R, 1)],
        "bounding_radius_m": round(R, 2),
        "relative_error_max": float(f"{e.max():.3g}"),
        "relative_error_rms": float(f"{np.sqrt(np.mean(e**2)):.3g}"),
        "density_kgm3": density,
    }


def mass_properties(v, f, density):
    I = np.asarray(P.inertia_tensor(v, f, density))
    ext = v.max(axis=0) - v.min(axis=0)
    return {
        "vertices": int(len(v)),
        "faces": int(len(f)),
        "volume_m3": float(f"{float(P.volume(v, f)):.9g}"),
        "extent_m": [round(float(x), 2) for x in ext],
        "bounding_radius_m": round(float(np.linalg.norm(v, axis=1).max()), 2),
        "inertia_per_density_m5": [[float(f"{x / density:.6g}") for x in row] for row in I],
    }


def sha256(path):
    return hashlib.sha256(open(path, "rb").read()).hexdigest()


def write_entry(out, name, v, f, src, fname, bsk_path, mission, steps, rho, extra) -> dict:
    """Write ``<out>/<name>.npz`` and return its ``shapes.json`` entry (file, hashes, credit, processing,
    mass properties, ``extra``)."""
    path = os.path.join(out, name + ".npz")
    np.savez_compressed(path, vertices_m=v.astype(np.float64), faces=f.astype(np.int32))
    return {
        "file": name + ".npz",
        "sha256": sha256(path),
        "bytes": os.path.getsize(path),
        "source_file": f"shared/data/shapes/{fname}",
        "source_sha256": sha256(src),
        "credit": CREDIT.format(path=bsk_path, mission=mission),
        "processing": steps,
        **mass_properties(v, f, rho),
        **extra,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--source", default=os.path.join(ROOT, "..", "shared", "data", "shapes"))
    ap.add_argument("--out", default=os.path.join(ROOT, "src", "asteroid_gnc", "data", "shapes"))
    ap.add_argument("--itokawa-faces", type=int, default=5000)
    ap.add_argument(
        "--surrogate-faces",
        type=int,
        default=1000,
        help="also write Itokawa decimated to this many faces: the training surrogate of the exact model",
    )
    ap.add_argument("--check-points", type=int, default=512)
    a = ap.parse_args(argv)
    os.makedirs(a.out, exist_ok=True)
    meta = {
        "about": "Shape models for asteroid_gnc, made by scripts/make_shapes.py from public files. Vertices in metres "
        "in the body frame with the origin at the solid centroid; faces 0-based, counter-clockwise seen from outside.",
        "shapes": {},
    }
    for name, (fname, bsk_path, mission) in SOURCES.items():
        src = os.path.join(a.source, fname)
        reader = {".obj": read_obj, ".txt": read_eros_txt, ".tab": read_eros_tab}[os.path.splitext(fname)[1]]
        v_km, f, indexing = reader(src)
        steps = [f"read {len(v_km)} vertices, {len(f)} faces (km, faces {indexing}); converted to metres"]
        v = v_km * 1e3
        if name == "itokawa":
            v, f, merged = weld(v, f)
            steps.append(f"welded {merged} duplicate vertices (texture seams): {len(v)} vertices")
        v, f, steps = check_and_centre(v, f, steps)
        rho = DENSITY_FOR_CHECKS[name]
        out_name, extra = name, {}
        if name == "itokawa":
            full = (v, f)
            extra["full_mesh"] = mass_properties(v, f, rho)
            surrogate = decimate(v, f, a.surrogate_faces)
            vd, fd = decimate(v, f, a.itokawa_faces)
            steps.append(
                f"decimated {len(f)} -> {len(fd)} faces by quadric-error edge collapse (fast-simplification "
                f"0.2, Fast-Quadric-Mesh-Simplification, aggressiveness 7)"
            )
            v, f, steps = check_and_centre(vd, fd, steps)
            out_name = f"itokawa_{len(f)}"
            err = gravity_error(*full, v, f, rho, a.check_points)
            extra["gravity_error_vs_full_mesh"] = err
            extra["volume_change_vs_full_mesh"] = float(f"{float(P.volume(v, f)) / float(P.volume(*full)) - 1:.3g}")
            steps.append(
                f"gravity of the decimated mesh against the full {len(full[1])}-face mesh, same density, "
                f"{err['points']} points at 1.1-2 bounding radii: relative error max {err['relative_error_max']}, "
                f"rms {err['relative_error_rms']}"
            )
        meta["shapes"][out_name] = write_entry(a.out, out_name, v, f, src, fname, bsk_path, mission, steps, rho, extra)
        path = os.path.join(a.out, out_name + ".npz")
        print(f"{out_name}: {len(v)} vertices, {len(f)} faces, {os.path.getsize(path)} bytes", flush=True)
        for s in steps:
            print("  " + s, flush=True)
        if name == "itokawa":  # the training surrogate: the same model decimated further
            vs, fs = surrogate
            s_steps = steps[:3] + [
                f"decimated {len(full[1])} -> {len(fs)} faces by quadric-error edge collapse (fast-simplification "
                f"0.2, Fast-Quadric-Mesh-Simplification, aggressiveness 7): a surrogate for training"
            ]
            vs, fs, s_steps = check_and_centre(vs, fs, s_steps)
            s_name = f"itokawa_{len(fs)}"
            err = gravity_error(*full, vs, fs, rho, a.check_points)
            extra = {"gravity_error_vs_full_mesh": err}
            meta["shapes"][s_name] = write_entry(
                a.out, s_name, vs, fs, src, fname, bsk_path, mission, s_steps, rho, extra
            )
            s_path = os.path.join(a.out, s_name + ".npz")
            print(f"{s_name}: {len(vs)} vertices, {len(fs)} faces, {os.path.getsize(s_path)} bytes", flush=True)
    with open(os.path.join(a.out, "shapes.json"), "w") as fh:
        json.dump(meta, fh, indent=1)
        fh.write("\n")


if __name__ == "__main__":
    main()
