"""Shape models of real asteroids shipped with the package (``asteroid_gnc/data/shapes``).

The meshes are made once, offline, by ``scripts/make_shapes.py`` from public files (the Hayabusa
model of 25143 Itokawa, the NEAR Shoemaker model of 433 Eros); ``shapes.json`` beside them holds each
file's source, credit, licence, processing steps and mass properties. At run time the package reads
only its own copies.

Each mesh: vertices in metres in the body frame, origin at the solid centroid (the centre of mass of
a uniform-density body); faces 0-based, counter-clockwise seen from outside (outward normals).
"""

from __future__ import annotations

import functools
import hashlib
import json
import os

import numpy as np

from . import polyhedron

SHAPES_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data", "shapes")


@functools.lru_cache(maxsize=1)
def catalogue() -> dict:
    """The shapes' metadata (``shapes.json``): name -> source, credit, processing, mass properties."""
    with open(os.path.join(SHAPES_DIR, "shapes.json")) as f:
        return json.load(f)["shapes"]


def names() -> tuple[str, ...]:
    """Names of the shipped shape models (e.g. ``itokawa_4998``, ``eros_1708``, ``eros_7790``)."""
    return tuple(sorted(catalogue()))


@functools.lru_cache(maxsize=8)
def _load(name: str) -> tuple[np.ndarray, np.ndarray]:
    cat = catalogue()
    if name not in cat:
        raise ValueError(f"unknown shape model {name!r}; shipped: {', '.join(names())}")
    meta = cat[name]
    path = os.path.join(SHAPES_DIR, meta["file"])
    with open(path, "rb") as f:
        data = f.read()
    digest = hashlib.sha256(data).hexdigest()
    if digest != meta["sha256"]:
        raise ValueError(f"{path}: sha256 {digest} differs from shapes.json's {meta['sha256']} (file altered)")
    with np.load(path, allow_pickle=False) as z:
        v = np.asarray(z["vertices_m"], np.float64)
        f_ = np.asarray(z["faces"], np.int32)
    if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
        raise ValueError(f"{path}: vertices_m must be finite (V, 3), got {v.shape}")
    if (len(v), len(f_)) != (meta["vertices"], meta["faces"]):
        raise ValueError(
            f"{path}: {len(v)} vertices / {len(f_)} faces, shapes.json says {meta['vertices']} / {meta['faces']}"
        )
    polyhedron.topology(f_, len(v))  # closed and consistently oriented, or ValueError
    v.setflags(write=False)
    f_.setflags(write=False)
    return v, f_


def load(name: str) -> tuple[np.ndarray, np.ndarray]:
    """The mesh ``name``: (vertices_m (V, 3) float64 [m], faces (F, 3) int32), read-only arrays.

    Checked on load: the file's SHA-256 against ``shapes.json``, the counts, finiteness, and that the
    mesh is closed and consistently oriented (:func:`polyhedron.topology`). Raises ValueError otherwise.
    """
    return _load(name)
