"""The shipped shape models (physics.shapes) against the bodies' published physical values.

Independent references: the shapes README's published values (Eros GM 4.4628e5 m^3/s^2 at bulk density
2.67 g/cm^3; Itokawa 3.51e10 kg at 1.9 g/cm^3), the solid-angle sum (4 pi inside a closed outward
mesh, 0 outside) and the divergence-theorem centroid (the meshes are centred on it).
"""

import os
import shutil

import numpy as np
import pytest

from asteroid_gnc.physics import gravity, shapes
from asteroid_gnc.physics import polyhedron as P


def test_catalogue_lists_the_models_with_provenance():
    # three models, and Itokawa's training surrogate (decimated further from the same file)
    assert set(shapes.names()) == {"itokawa_4998", "itokawa_1000", "eros_1708", "eros_7790"}
    for name in shapes.names():
        meta = shapes.catalogue()[name]
        assert "public domain" in meta["credit"] and meta["source_sha256"] and meta["processing"]


@pytest.mark.parametrize("name", ["itokawa_4998", "itokawa_1000", "eros_1708", "eros_7790"])
def test_mesh_is_closed_outward_and_centred(name):
    v, f = shapes.load(name)
    assert v.dtype == np.float64 and f.dtype == np.int32 and not v.flags.writeable
    vol = float(P.volume(v, f))
    assert vol > 0 and vol == pytest.approx(shapes.catalogue()[name]["volume_m3"], rel=1e-8)
    # centred on the solid centroid: within 1e-9 of the body's size
    size = float(np.linalg.norm(v, axis=1).max())
    assert np.linalg.norm(np.asarray(P.centroid(v, f))) < 1e-9 * size
    # the solid-angle sum tells inside from outside: 4 pi at the centroid, 0 at 3 bounding radii
    pts = np.array([[0.0, 0.0, 0.0], [3 * size, 0.0, 0.0], [0.0, -3 * size, 0.0]])
    omega = np.asarray(P.solid_angle_sum(v, f, pts, dtype=np.float64))
    np.testing.assert_allclose(omega, [4 * np.pi, 0.0, 0.0], atol=1e-9)


@pytest.mark.parametrize("name", ["eros_1708", "eros_7790"])
def test_eros_gm_matches_published(name):
    # GM = G rho V against NEAR's 4.4628e5 m^3/s^2 at 2.67 g/cm^3: measured -0.5 % (1,708 faces) and
    # +0.9 % (7,790 faces; the published density and GM are rounded); within 1.5 %
    v, f = shapes.load(name)
    gm = gravity.G_SI * 2670.0 * float(P.volume(v, f))
    assert gm == pytest.approx(4.4628e5, rel=0.015)


def test_itokawa_mass_matches_published():
    # 3.51e10 kg (Hayabusa) at 1.9 g/cm^3: the mesh's volume gives 3.38e10 kg (the published density and
    # mass are rounded and from different analyses; measured -3.8 %); within 5 %
    v, f = shapes.load("itokawa_4998")
    assert 1900.0 * float(P.volume(v, f)) == pytest.approx(3.51e10, rel=0.05)
    # the decimated mesh's gravity against the full 49,152-face mesh, as recorded by make_shapes.py
    err = shapes.catalogue()["itokawa_4998"]["gravity_error_vs_full_mesh"]
    assert err["relative_error_max"] < 2e-3 and err["points"] >= 256


def test_altered_file_and_unknown_name_are_refused(tmp_path, monkeypatch):
    d = tmp_path / "shapes"
    shutil.copytree(shapes.SHAPES_DIR, d)
    with np.load(d / "eros_1708.npz") as z:
        v, f = z["vertices_m"].copy(), z["faces"].copy()
    v[0, 0] += 1.0
    np.savez_compressed(d / "eros_1708.npz", vertices_m=v, faces=f)
    monkeypatch.setattr(shapes, "SHAPES_DIR", os.fspath(d))
    shapes._load.cache_clear()
    try:
        with pytest.raises(ValueError, match="sha256"):
            shapes.load("eros_1708")
        with pytest.raises(ValueError, match="unknown shape model"):
            shapes.load("bennu")
    finally:
        shapes._load.cache_clear()


def test_eros_gravity_against_basilisk():
    # Basilisk's PolyhedralGravityModel (an independent C++ implementation of Werner & Scheeres) on the same
    # 1,708-face Eros mesh and GM, at points from just outside the body to 3 bounding radii: measured
    # agreement ~1e-13 relative (both float64); within 1e-9
    pg = pytest.importorskip("Basilisk.simulation.polyhedralGravityModel")
    v, f = shapes.load("eros_1708")
    rho = 2670.0
    mu = gravity.G_SI * rho * float(P.volume(v, f))
    model = pg.PolyhedralGravityModel()
    model.xyzVertex = v.tolist()
    model.orderFacet = (np.asarray(f) + 1).tolist()
    model.muBody = mu
    assert not model.initializeParameters()
    rng = np.random.default_rng(3)
    d = rng.normal(size=(64, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    R = float(np.linalg.norm(v, axis=1).max())
    pts = d * R * rng.uniform(1.02, 3.0, (64, 1))
    g_bsk = np.array([np.ravel(model.computeField(p.reshape(3, 1))) for p in pts])
    g_ours = np.asarray(P.acceleration(v, f, rho, pts, dtype=np.float64))
    rel = np.linalg.norm(g_ours - g_bsk, axis=1) / np.linalg.norm(g_bsk, axis=1)
    assert rel.max() < 1e-9, rel.max()
