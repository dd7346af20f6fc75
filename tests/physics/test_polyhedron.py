"""Polyhedral gravity (Werner & Scheeres) and mesh mass properties against independent computations.

Independent references: the closed-form homogeneous-ellipsoid field (``gravity.ellipsoid_acceleration``,
itself verified against quadrature in test_gravity.py) for tessellated ellipsoids; the point mass far
away; closed-form volume, centroid and inertia of boxes and ellipsoids; Gauss-Legendre quadrature of
Newton's integral over a box; Poisson's equation for the Laplacian. Tolerances are stated per test,
with the errors measured when they were set.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from asteroid_gnc.physics import gravity
from asteroid_gnc.physics import polyhedron as P

AXES = np.array([300.0, 220.0, 150.0])  # m
RHO = 2000.0  # kg/m^3
G = gravity.G_SI


def _shell(axes, n, lo, hi, seed=0):
    """n points at lo..hi times the ellipsoid's surface along random directions [m]."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    surf = d / np.sqrt(np.sum(d**2 / np.asarray(axes) ** 2, axis=1, keepdims=True))
    return surf * rng.uniform(lo, hi, (n, 1))


def _rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return np.linalg.norm(a - b, axis=-1) / np.linalg.norm(b, axis=-1)


def box_mesh(size_m, centre_m=(0.0, 0.0, 0.0), rotation=None):
    """A box (lx, ly, lz) [m] as 12 outward-oriented triangles, optionally rotated (v -> R v) then shifted."""
    lx, ly, lz = np.asarray(size_m, float) / 2
    v = np.array([[x, y, z] for x in (-lx, lx) for y in (-ly, ly) for z in (-lz, lz)])
    # corners indexed 4 ix + 2 iy + iz; each quad (counter-clockwise seen from outside) as two triangles
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    f = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))], np.int32)
    if rotation is not None:
        v = v @ np.asarray(rotation).T
    return v + np.asarray(centre_m, float), f


def _rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


# ------------------------------------------------------------------------------------------ ellipsoid
def test_tessellated_ellipsoid_converges_to_the_closed_form(record_property):
    """Icospheres of 320, 1,280 and 5,120 faces mapped onto a 300 x 220 x 150 m ellipsoid (inscribed), against
    the closed-form field of the same density: the error is the facets' sag (O(h^2)), so each refinement
    (h halved) must cut the largest relative error on a shell 1.1-2 surfaces out by at least 3x, and inside
    (0.1-0.8) too. Measured: exterior 4.3e-2, 1.1e-2, 2.8e-3; interior 7.6e-4, 1.7e-4, 4.1e-5."""
    out = _shell(AXES, 64, 1.1, 2.0)
    ins = _shell(AXES, 64, 0.1, 0.8, seed=1)
    mu = gravity.ellipsoid_mu(AXES, RHO)
    ge_out = gravity.ellipsoid_acceleration(out, AXES, mu, form="general")
    ge_in = gravity.ellipsoid_acceleration(ins, AXES, mu, form="general")
    errs = []
    for level in (2, 3, 4):
        v, f = P.ellipsoid_mesh(AXES, level)
        errs.append(
            (_rel(P.acceleration(v, f, RHO, out), ge_out).max(), _rel(P.acceleration(v, f, RHO, ins), ge_in).max())
        )
    errs = np.array(errs)
    assert np.all(errs[1:] < errs[:-1] / 3.0), errs
    assert errs[-1, 0] < 4e-3 and errs[-1, 1] < 6e-5, errs  # 5,120 faces
    record_property(
        "summary",
        "polyhedron vs ellipsoid closed form, max relative |dg| at 320/1280/5120 faces: exterior (1.1-2 surfaces) "
        + ", ".join(f"{e:.1e}" for e in errs[:, 0])
        + "; interior "
        + ", ".join(f"{e:.1e}" for e in errs[:, 1]),
    )


def test_potential_converges_and_its_gradient_is_the_acceleration():
    """U against the ellipsoid's closed-form potential (relative 1e-2 at 5,120 faces, measured 2e-3), and
    jax.grad(U) equals the acceleration to 1e-10 relative (float64): the two sums are one field."""
    v, f = P.ellipsoid_mesh(AXES, 4)
    pts = np.concatenate([_shell(AXES, 16, 1.1, 3.0), _shell(AXES, 8, 0.2, 0.9, seed=2)])
    mu = float(gravity.ellipsoid_mu(AXES, RHO))
    U = np.asarray(P.potential(v, f, RHO, pts))
    Ue = np.asarray(gravity.ellipsoid_potential(pts, AXES, mu))
    assert np.all(np.abs(U - Ue) < 1e-2 * np.abs(Ue))
    poly = P.prepare(v, f)
    grad = jax.vmap(jax.grad(lambda x: P.potential(poly, None, RHO, x)))(jnp.asarray(pts))
    assert np.all(_rel(grad, P.acceleration(poly, None, RHO, pts)) < 1e-10)


def test_far_field_is_the_point_mass():
    """At 20, 100 and 1,000 semi-major axes the field is the point mass G rho V_mesh / r^2 from the centroid
    to within (a/r)^2 (the quadrupole's size; measured 7.5e-4, 3.0e-5, 3.1e-7 relative), falling as r^-2;
    U r / (G M) -> 1 likewise."""
    v, f = P.ellipsoid_mesh(AXES, 3)
    gm = G * RHO * float(P.volume(v, f))
    d = _shell((1.0, 1.0, 1.0), 8, 1.0, 1.0, seed=3)
    errs = []
    for k in (20.0, 100.0, 1000.0):
        x = d * AXES[0] * k
        e = _rel(P.acceleration(v, f, RHO, x), gravity.point_mass_acceleration(x, gm)).max()
        assert e < 1.0 / k**2, (k, e)
        eu = np.abs(np.asarray(P.potential(v, f, RHO, x)) * np.linalg.norm(x, axis=1) / gm - 1).max()
        assert eu < 1.0 / k**2, (k, eu)
        errs.append(e)
    assert 10 < errs[0] / errs[1] < 40 and 40 < errs[1] / errs[2] < 250, errs  # ~ r^-2: 25 and 100


# ------------------------------------------------------------------------------------------ Laplacian
@pytest.mark.parametrize("dtype,tol", [(np.float64, 1e-12), (np.float32, 1e-6)])
def test_laplacian_is_minus_4_pi_g_rho_inside_and_zero_outside(dtype, tol):
    """Poisson: lap U = -4 pi G rho at 64 interior points, 0 at 64 exterior ones (a 1,280-face ellipsoid),
    to ``tol`` of 4 pi G rho (float64 measured 2e-16, float32 1.2e-7); the same from the solid-angle sum."""
    v, f = P.ellipsoid_mesh(AXES, 3)
    v = v.astype(dtype)
    ins = _shell(AXES, 64, 0.05, 0.97, seed=4).astype(dtype)  # scaled ellipsoid inside the inscribed mesh
    out = _shell(AXES, 64, 1.01, 5.0, seed=5).astype(dtype)
    k = 4 * np.pi * G * RHO
    lap_in, lap_out = np.asarray(P.laplacian(v, f, RHO, ins)), np.asarray(P.laplacian(v, f, RHO, out))
    assert lap_in.dtype == dtype
    assert np.all(np.abs(lap_in / -k - 1) < tol) and np.all(np.abs(lap_out / k) < tol)
    w = np.asarray(P.solid_angle_sum(v, f, np.concatenate([ins, out])))
    assert np.all((w > 2 * np.pi) == np.repeat([True, False], 64))


def test_laplacian_tells_inside_from_outside_on_a_non_convex_body():
    """An L-shaped prism (non-convex): points in its notch (inside the convex hull, outside the body) give 0,
    points in either arm -4 pi G rho, to 1e-12 of 4 pi G rho."""
    # an L-shaped non-convex solid: the box [0,2]x[0,2]x[0,1] less the box [1,2]x[1,2]x[0,1]
    v = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [1, 1, 0], [1, 2, 0], [0, 2, 0]], float)
    v = np.concatenate([v, v + [0, 0, 1]])
    n = 6
    bottom = [(0, 2, 1), (0, 3, 2), (0, 5, 3), (3, 5, 4)]  # seen from below (-z): clockwise from above
    f = [tuple(t) for t in bottom] + [(a + n, c + n, b + n) for a, b, c in bottom]
    for i in range(n):  # side walls, counter-clockwise seen from outside
        j = (i + 1) % n
        f += [(i, j, j + n), (i, j + n, i + n)]
    f = np.array(f, np.int32)
    assert float(P.volume(v, f)) == pytest.approx(3.0, rel=1e-14)
    inside = np.array([[0.5, 0.5, 0.5], [1.5, 0.5, 0.2], [0.5, 1.5, 0.8]])
    notch = np.array([[1.5, 1.5, 0.5], [1.2, 1.9, 0.1]])  # in the hull, not in the body
    k = 4 * np.pi * G * RHO
    assert np.all(np.abs(np.asarray(P.laplacian(v, f, RHO, inside)) / -k - 1) < 1e-12)
    assert np.all(np.abs(np.asarray(P.laplacian(v, f, RHO, notch)) / k) < 1e-12)


# ------------------------------------------------------------------------------------------ box quadrature
def _box_quadrature(size, r, n_sub=6, n_gl=8):
    """Newton's integral g = G rho int (x' - r) / |x' - r|^3 dV' and U = G rho int dV' / |x' - r| over a centred
    box, by composite Gauss-Legendre (n_sub^3 sub-boxes, n_gl^3 nodes each). Independent of the mesh code."""
    t, w = np.polynomial.legendre.leggauss(n_gl)
    h = np.asarray(size, float) / n_sub
    axes_nodes, axes_w = [], []
    for k in range(3):
        lo = -size[k] / 2 + h[k] * np.arange(n_sub)
        axes_nodes.append((lo[:, None] + h[k] * (t + 1) / 2).ravel())
        axes_w.append(np.tile(w * h[k] / 2, n_sub))
    X, Y, Z = np.meshgrid(*axes_nodes, indexing="ij")
    W = axes_w[0][:, None, None] * axes_w[1][None, :, None] * axes_w[2][None, None, :]
    d = np.stack([X - r[0], Y - r[1], Z - r[2]], axis=-1)
    q = np.linalg.norm(d, axis=-1)
    g = G * RHO * np.einsum("ijk,ijkl->l", W / q**3, d)
    return g, G * RHO * np.sum(W / q)


def test_box_against_gauss_legendre_quadrature_of_newtons_integral(record_property):
    """A 40 x 30 x 20 m box (12 faces) at exterior points 0.5-3 box sizes out: acceleration and potential against
    composite Gauss-Legendre quadrature (6^3 sub-boxes x 8^3 nodes; doubling the sub-boxes changes the
    quadrature by < 1e-11 at these points), relative 1e-9 (measured ~1e-13)."""
    size = (40.0, 30.0, 20.0)
    v, f = box_mesh(size)
    pts = np.array([[35.0, 0.0, 0.0], [0.0, -40.0, 5.0], [30.0, 25.0, 20.0], [-5.0, 3.0, 20.0], [90.0, -60.0, 45.0]])
    g = np.asarray(P.acceleration(v, f, RHO, pts))
    U = np.asarray(P.potential(v, f, RHO, pts))
    worst = 0.0
    for p, gi, ui in zip(pts, g, U):
        gq, uq = _box_quadrature(size, p)
        gq2, _ = _box_quadrature(size, p, n_sub=12)
        assert np.linalg.norm(gq2 - gq) < 1e-11 * np.linalg.norm(gq)  # the reference has converged
        e = max(np.linalg.norm(gi - gq) / np.linalg.norm(gq), abs(ui - uq) / uq)
        assert e < 1e-9, (p, gi, gq, ui, uq)
        worst = max(worst, e)
    record_property("summary", f"polyhedron box vs Gauss-Legendre quadrature: max relative error {worst:.1e}")


def test_box_rotated_and_shifted_is_the_same_field():
    """Rotating and shifting the box (and the points) rotates the field: g(R v + c, R r + c) = R g(v, r) to 1e-12."""
    v, f = box_mesh((40.0, 30.0, 20.0))
    R, c = _rotation(7), np.array([100.0, -50.0, 20.0])
    v2, _ = box_mesh((40.0, 30.0, 20.0), c, R)
    pts = np.array([[35.0, 0.0, 0.0], [0.0, -40.0, 5.0], [3.0, 2.0, 1.0]])
    g = np.asarray(P.acceleration(v, f, RHO, pts))
    g2 = np.asarray(P.acceleration(v2, f, RHO, pts @ R.T + c))
    assert np.all(_rel(g2, g @ R.T) < 1e-12)


# ------------------------------------------------------------------------------------------ mass properties
def test_box_volume_centroid_and_inertia_are_the_closed_forms():
    """A 2 x 3 x 4 m box, rotated and shifted: V = 24 m^3, centroid = the shift, I = R diag(m (ly^2 + lz^2) / 12,
    ...) R^T, all to 1e-12 relative (the divergence-theorem sums are exact for a polyhedron)."""
    size, c, R = np.array([2.0, 3.0, 4.0]), np.array([5.0, -1.0, 2.5]), _rotation(3)
    v, f = box_mesh(size, c, R)
    m = RHO * size.prod()
    l2 = size**2
    I_box = m / 12 * np.diag([l2[1] + l2[2], l2[0] + l2[2], l2[0] + l2[1]])
    assert float(P.volume(v, f)) == pytest.approx(24.0, rel=1e-12)
    np.testing.assert_allclose(np.asarray(P.centroid(v, f)), c, rtol=0, atol=1e-12 * 5)
    np.testing.assert_allclose(np.asarray(P.inertia_tensor(v, f, RHO)), R @ I_box @ R.T, rtol=0, atol=1e-12 * m * 25)
    # about the origin: the parallel-axis theorem
    I0 = np.asarray(P.inertia_tensor(v, f, RHO, about_centroid=False))
    np.testing.assert_allclose(
        I0, R @ I_box @ R.T + m * (c @ c * np.eye(3) - np.outer(c, c)), rtol=1e-12, atol=1e-9 * m
    )


def test_ellipsoid_mesh_mass_properties_converge_to_the_ellipsoid():
    """Volume and principal moments of the inscribed icosphere ellipsoids approach 4/3 pi abc and m (b^2 + c^2) / 5
    as O(h^2): 4x per level (3.4e-2, 8.6e-3, 2.2e-3 volume; 5.6e-2, 1.4e-2, 3.6e-3 inertia), at least 3.5x required;
    products of inertia vanish (1e-12 of the moments) and the centroid is the shift (1e-9 m)."""
    shift = np.array([10.0, -20.0, 5.0])
    m = RHO * 4 / 3 * np.pi * AXES.prod()
    I_ell = m / 5 * np.array([AXES[1] ** 2 + AXES[2] ** 2, AXES[0] ** 2 + AXES[2] ** 2, AXES[0] ** 2 + AXES[1] ** 2])
    ev, ei = [], []
    for level in (2, 3, 4):
        v, f = P.ellipsoid_mesh(AXES, level)
        v = v + shift
        ev.append(1 - float(P.volume(v, f)) / (m / RHO))
        I = np.asarray(P.inertia_tensor(v, f, RHO))
        ei.append(np.abs(np.diag(I) / I_ell - 1).max())
        assert np.abs(I - np.diag(np.diag(I))).max() < 1e-12 * I_ell.max()
        np.testing.assert_allclose(np.asarray(P.centroid(v, f)), shift, rtol=0, atol=1e-9)
    assert all(0 < b < a / 3.5 for a, b in zip(ev, ev[1:])) and all(0 < b < a / 3.5 for a, b in zip(ei, ei[1:])), (
        ev,
        ei,
    )
    assert ev[-1] < 2.5e-3 and ei[-1] < 4e-3


# ------------------------------------------------------------------------------------------ precision, batching
def test_float32_matches_float64_near_the_body(record_property):
    """float32 against float64 on a 5,120-face ellipsoid: relative 2e-6 at 1.1 semi-major axes, 1e-4 out to 5 (measured
    3.9e-7 at 1.1 a, 1.7e-6 at 2 a, 2.3e-5 at 5 a); beyond, the face and edge sums cancel ((r/a)^3 growth: 1.7e-4 at
    10 a, 1.5e-3 at 20 a), which the docs state as a limit."""
    v, f = P.ellipsoid_mesh(AXES, 4)
    d = _shell((1.0, 1.0, 1.0), 64, 1.0, 1.0, seed=6)
    worst = {}
    for k in (1.1, 2.0, 5.0):
        x = d * AXES[0] * k
        g64 = P.acceleration(v, f, RHO, x)
        g32 = P.acceleration(v.astype(np.float32), f, RHO, x.astype(np.float32))
        assert g32.dtype == jnp.float32
        worst[k] = _rel(g32, g64).max()
    assert worst[1.1] < 2e-6 and worst[5.0] < 1e-4, worst
    record_property(
        "summary", "polyhedron float32 vs float64: " + ", ".join(f"{e:.1e} at {k} a" for k, e in worst.items())
    )


def test_batch_shapes_blocks_and_traced_vertices():
    """(..., 3) points give (..., 3) / (...) results; point blocks (lax.map) do not change the numbers (1e-14);
    under jit with traced vertices a mesh scaled by s obeys g(s V, r) = s g(V, r / s) (1e-12)."""
    v, f = P.ellipsoid_mesh(AXES, 2)
    pts = _shell(AXES, 30, 1.1, 3.0).reshape(2, 5, 3, 3)
    g = np.asarray(P.acceleration(v, f, RHO, pts))
    assert g.shape == (2, 5, 3, 3)
    assert np.asarray(P.potential(v, f, RHO, pts)).shape == (2, 5, 3)
    assert np.asarray(P.laplacian(v, f, RHO, pts)).shape == (2, 5, 3)
    g_blocks = np.asarray(P.acceleration(v, f, RHO, pts, block=7))  # 30 points: 5 blocks, the last padded
    assert np.all(_rel(g_blocks, g) < 1e-14)
    single = np.asarray(P.acceleration(v, f, RHO, pts[0, 0, 0]))
    assert single.shape == (3,) and np.all(_rel(single, g[0, 0, 0]) < 1e-14)

    scaled = jax.jit(lambda s, x: P.acceleration(s * jnp.asarray(v), f, RHO, x))
    s = 1.7
    assert np.all(_rel(scaled(s, pts), s * np.asarray(P.acceleration(v, f, RHO, pts / s))) < 1e-12)


def test_topology_refuses_open_and_inconsistently_oriented_meshes():
    """The edge table checks what the field needs: a removed face (open), one flipped face, a repeated vertex in
    a face; an all-inward mesh has a negative volume and is refused by prepare."""
    v, f = P.ellipsoid_mesh(AXES, 1)
    t = P.topology(f)
    assert t.edges.shape == (3 * len(f) // 2, 2) and t.edge_faces.shape == t.edges.shape
    with pytest.raises(ValueError, match="not closed"):
        P.topology(f[1:])
    flipped = f.copy()
    flipped[3] = flipped[3, ::-1]
    with pytest.raises(ValueError, match="consistently"):
        P.topology(flipped)
    bad = f.copy()
    bad[0, 1] = bad[0, 0]
    with pytest.raises(ValueError, match="degenerate"):
        P.topology(bad)
    with pytest.raises(ValueError, match="inward"):
        P.acceleration(v, f[:, ::-1], RHO, np.array([1e3, 0.0, 0.0]))
    assert float(P.volume(v, f[:, ::-1])) < 0
