"""Gravity of a constant-density closed polyhedron (Werner & Scheeres 1997), and mesh mass properties.

Frame and units: the mesh's vertices and the field points are in the same body-fixed frame (the
asteroid frame ``A`` when used for an asteroid) in metres; density in kg/m^3; accelerations in m/s^2,
potentials in m^2/s^2. Faces are (F, 3) 0-based vertex indices, counter-clockwise seen from outside
(outward normals by the right-hand rule); the mesh must be closed and consistently oriented, which
:func:`topology` checks.

With G rho the gravitational constant times the density, and for a field point r (Werner & Scheeres
1997, Celest. Mech. Dyn. Astron. 65, 313, Eqs. 15-17; the sign convention U > 0, g = grad U):

    U(r)     =  G rho / 2 * [ sum_e r_e . E_e . r_e L_e  -  sum_f r_f . F_f . r_f w_f ]
    g(r)     = -G rho     * [ sum_e E_e . r_e L_e        -  sum_f F_f . r_f w_f ]
    lap U(r) = -G rho * sum_f w_f          (= -4 pi G rho inside, 0 outside, -2 pi G rho on a face)

where, for each edge e (shared by faces A and B) and each face f:

* r_e = (any point of edge e) - r, r_f = (any vertex of face f) - r  [m];
* F_f = n_f n_f^T, with n_f the face's outward unit normal;
* E_e = n_A (n_A^e)^T + n_B (n_B^e)^T, with n_A^e the unit normal of edge e in the plane of face A,
  pointing away from A (n_A^e = (v_j - v_i) x n_A / |v_j - v_i| for the edge run i -> j in A's
  counter-clockwise order), likewise for B;
* L_e = ln((a + b + l) / (a + b - l)), a and b the distances from r to the edge's end points, l the
  edge's length; evaluated as log1p(2 l / (a + b - l)), exact in the far field where the quotient is small;
* w_f the signed solid angle face f subtends at r, with r_i = v_i - r (i = 1, 2, 3):

      w_f = 2 atan2( r_1 . (r_2 x r_3),
                     |r_1||r_2||r_3| + |r_1| r_2.r_3 + |r_2| r_3.r_1 + |r_3| r_1.r_2 ).

Exterior and interior field (continuous across the surface); the terms are singular exactly on an
edge or vertex (L_e) and on a face plane the solid angle jumps: evaluate at points off the surface.

The topology (which two faces share each edge, the orientation check) is built once in NumPy from
the integer faces (:func:`topology`, cached); the geometric tables (normals, edge dyads) are built in
JAX from the vertices by :func:`prepare`, so the vertices may be traced (a mesh scaled per episode).
A scaled body needs no new tables: with the density fixed, g(s V, r) = s g(V, r / s).

Mass properties by the divergence theorem, the body cut into tetrahedra (origin, v1, v2, v3), one per
face: volume, centroid and inertia tensor (:func:`volume`, :func:`centroid`, :func:`inertia_tensor`).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .gravity import G_SI  # the constant the ellipsoid model uses [m^3 kg^-1 s^-2]

# field points per block: the per-block work arrays are (block, faces + edges) long
_BLOCK_ELEMENTS = 1 << 18


# ------------------------------------------------------------------------------------------ topology
class Topology(NamedTuple):
    """Edge table of a closed, consistently oriented triangle mesh (NumPy, int32).

    faces: (F, 3) vertex indices; edges: (E, 2) vertex indices (i, j), i < j; edge_faces: (E, 2) the
    face that runs the edge i -> j (A) and the face that runs it j -> i (B). E = 3 F / 2.
    """

    faces: np.ndarray
    edges: np.ndarray
    edge_faces: np.ndarray


def _topology_uncached(faces: np.ndarray, n_vertices: int) -> Topology:
    F = faces.shape[0]
    if F < 4:
        raise ValueError(f"a closed mesh has at least 4 faces, got {F}")
    if np.any(faces < 0) or np.any(faces >= n_vertices):
        raise ValueError("face indices out of range of the vertices")
    if np.any((faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 2] == faces[:, 0])):
        raise ValueError("a face repeats a vertex (degenerate face)")
    tail = faces.reshape(-1)  # directed edges v_k -> v_(k+1) of every face, in its own order
    head = np.roll(faces, -1, axis=1).reshape(-1)
    owner = np.repeat(np.arange(F), 3)
    key = tail.astype(np.int64) * n_vertices + head
    order = np.argsort(key, kind="stable")
    dup = key[order][1:] == key[order][:-1]
    if np.any(dup):
        i = order[1:][dup][0]
        raise ValueError(
            f"directed edge {tail[i]} -> {head[i]} is run by two faces: the faces are not consistently "
            "oriented (or the mesh is not a 2-manifold)"
        )
    rkey = head.astype(np.int64) * n_vertices + tail
    pos = np.searchsorted(key[order], rkey)
    pos = np.minimum(pos, key.size - 1)
    found = key[order][pos] == rkey
    if not np.all(found):
        i = np.flatnonzero(~found)[0]
        raise ValueError(f"edge {tail[i]} -> {head[i]} has no opposite run: the mesh is not closed")
    twin = order[pos]
    fwd = tail < head
    edges = np.stack([tail[fwd], head[fwd]], axis=1).astype(np.int32)
    edge_faces = np.stack([owner[fwd], owner[twin[fwd]]], axis=1).astype(np.int32)
    return Topology(faces.astype(np.int32), edges, edge_faces)


@functools.lru_cache(maxsize=32)
def _topology_cached(data: bytes, shape: tuple, n_vertices: int) -> Topology:
    return _topology_uncached(np.frombuffer(data, np.int64).reshape(shape), n_vertices)


def topology(faces, n_vertices: int | None = None) -> Topology:
    """Edge table of ``faces`` (F, 3) int (concrete, not traced), cached by content.

    Raises ValueError unless the mesh is closed and consistently oriented: every directed edge
    i -> j of a face is run exactly once, and j -> i exactly once by another face.
    ``n_vertices`` (default: max index + 1) bounds the indices.
    """
    if isinstance(faces, Topology):
        return faces
    if isinstance(faces, jax.core.Tracer):
        raise TypeError("faces must be concrete (NumPy) integers: the edge table is built in NumPy")
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"faces must be (F, 3) integers, got {f.dtype} {f.shape}")
    f = np.ascontiguousarray(f, dtype=np.int64)
    n = int(f.max()) + 1 if n_vertices is None else int(n_vertices)
    return _topology_cached(f.tobytes(), f.shape, n)


# ------------------------------------------------------------------------------------------ tables
class Polyhedron(NamedTuple):
    """Geometric tables of a mesh for the field (a pytree of arrays, one dtype).

    face_v: (3, F, 3) the faces' vertices [m]; face_n: (F, 3) outward unit normals;
    edge_v: (2, E, 3) the edges' end points [m]; edge_len: (E,) [m]; edge_dyad: (E, 3, 3) E_e [-].
    """

    face_v: jax.Array
    face_n: jax.Array
    edge_v: jax.Array
    edge_len: jax.Array
    edge_dyad: jax.Array


def _float_dtype(x):
    dt = jnp.result_type(x)
    return dt if jnp.issubdtype(dt, jnp.floating) else jnp.result_type(float)


def prepare(vertices_m, faces, dtype=None) -> Polyhedron:
    """Tables of the mesh (``vertices_m`` (V, 3) [m], ``faces`` (F, 3) int or a :class:`Topology`).

    Normals n_f = (v2 - v1) x (v3 - v1) / |.|; edge normals and dyads E_e as in the module docstring.
    ``dtype`` defaults to the vertices' floating dtype. Jittable in the vertices (faces concrete).
    When the vertices are concrete the signed volume must be positive (outward normals).
    """
    topo = topology(faces, None if isinstance(faces, Topology) else np.shape(vertices_m)[0])
    dt = dtype or _float_dtype(vertices_m)
    v = jnp.asarray(vertices_m, dt)
    if not isinstance(v, jax.core.Tracer):
        vol = float(volume(np.asarray(vertices_m, np.float64), topo.faces))
        if not vol > 0:
            raise ValueError(f"the mesh's signed volume is {vol:.6g} m^3: its faces are oriented inward")
    return _tables(v, topo.faces, topo.edges, topo.edge_faces)


@jax.jit
def _tables(v, faces, edges, edge_faces) -> Polyhedron:
    fv = v[faces]  # (F, 3, 3)
    v1, v2, v3 = fv[:, 0], fv[:, 1], fv[:, 2]
    nrm = jnp.cross(v2 - v1, v3 - v1)
    n = nrm / jnp.linalg.norm(nrm, axis=-1, keepdims=True)
    i, j = edges[:, 0], edges[:, 1]
    fa, fb = edge_faces[:, 0], edge_faces[:, 1]
    p, q = v[i], v[j]
    d = q - p
    ell = jnp.linalg.norm(d, axis=-1)
    na, nb = n[fa], n[fb]
    na_e = jnp.cross(d, na) / ell[:, None]  # face A runs i -> j
    nb_e = jnp.cross(-d, nb) / ell[:, None]  # face B runs j -> i
    dyad = na[:, :, None] * na_e[:, None, :] + nb[:, :, None] * nb_e[:, None, :]
    return Polyhedron(jnp.stack([v1, v2, v3]), n, jnp.stack([p, q]), ell, dyad)


def _as_poly(vertices_m, faces, dtype) -> Polyhedron:
    if isinstance(vertices_m, Polyhedron):
        return vertices_m if dtype is None else jax.tree.map(lambda a: a.astype(dtype), vertices_m)
    return prepare(vertices_m, faces, dtype)


# ------------------------------------------------------------------------------------------ field
def _block_terms(poly: Polyhedron, r):
    """(sum_e L_e E_e r_e (3, B), sum_e L_e r_e.E_e.r_e (B,), sum_f w_f F_f r_f (3, B),
    sum_f w_f r_f.F_f.r_f (B,), sum_f w_f (B,)) for a block of field points r (B, 3).

    Written component by component on (B, F) and (B, E) arrays so that XLA fuses each sum with the
    element-wise work that feeds it (no (..., 3) intermediates)."""
    x, y, z = r[:, 0:1], r[:, 1:2], r[:, 2:3]  # (B, 1)
    fv, fn = poly.face_v, poly.face_n  # (3, F, 3), (F, 3)
    r1 = [fv[0, :, k] - c for k, c in enumerate((x, y, z))]  # (B, F) each
    r2 = [fv[1, :, k] - c for k, c in enumerate((x, y, z))]
    r3 = [fv[2, :, k] - c for k, c in enumerate((x, y, z))]
    dot = lambda a, b: a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    l1, l2, l3 = jnp.sqrt(dot(r1, r1)), jnp.sqrt(dot(r2, r2)), jnp.sqrt(dot(r3, r3))
    num = (r1[0] * (r2[1] * r3[2] - r2[2] * r3[1]) + r1[1] * (r2[2] * r3[0] - r2[0] * r3[2])
           + r1[2] * (r2[0] * r3[1] - r2[1] * r3[0]))  # fmt: skip
    den = l1 * l2 * l3 + l1 * dot(r2, r3) + l2 * dot(r3, r1) + l3 * dot(r1, r2)
    w = 2.0 * jnp.arctan2(num, den)  # (B, F)
    nr = fn[:, 0] * r1[0] + fn[:, 1] * r1[1] + fn[:, 2] * r1[2]  # n_f . r_f
    wnr = w * nr
    face_vec = jnp.stack([jnp.sum(wnr * fn[:, k], axis=-1) for k in range(3)])
    face_sca = jnp.sum(wnr * nr, axis=-1)
    ev, D = poly.edge_v, poly.edge_dyad  # (2, E, 3), (E, 3, 3)
    re = [ev[0, :, k] - c for k, c in enumerate((x, y, z))]  # (B, E)
    rq = [ev[1, :, k] - c for k, c in enumerate((x, y, z))]
    a, b = jnp.sqrt(dot(re, re)), jnp.sqrt(dot(rq, rq))
    L = jnp.log1p(2.0 * poly.edge_len / (a + b - poly.edge_len))
    Er = [D[:, k, 0] * re[0] + D[:, k, 1] * re[1] + D[:, k, 2] * re[2] for k in range(3)]
    edge_vec = jnp.stack([jnp.sum(L * Er[k], axis=-1) for k in range(3)])
    edge_sca = jnp.sum(L * dot(re, Er), axis=-1)
    return edge_vec, edge_sca, face_vec, face_sca, jnp.sum(w, axis=-1)


def _field_terms(poly: Polyhedron, r, block: int | None):
    r = jnp.asarray(r, poly.face_n.dtype)
    if r.shape[-1] != 3:
        raise ValueError(f"field points must be (..., 3), got {r.shape}")
    lead = r.shape[:-1]
    size = poly.face_n.shape[0] + poly.edge_len.shape[0]
    if block is None:
        block = max(1, _BLOCK_ELEMENTS // size)
    return lead, _flat_terms(poly, r.reshape(-1, 3), block)


@functools.partial(jax.jit, static_argnames=("block",))
def _flat_terms(poly: Polyhedron, flat, block: int):
    n = flat.shape[0]
    if n <= block:
        ev, es, fv, fs, w = _block_terms(poly, flat)
    else:
        nb = -(-n // block)
        pad = jnp.concatenate([flat, jnp.broadcast_to(flat[:1], (nb * block - n, 3))]).reshape(nb, block, 3)
        ev, es, fv, fs, w = jax.lax.map(functools.partial(_block_terms, poly), pad)
        ev = jnp.moveaxis(ev, 1, 0).reshape(3, -1)[:, :n]
        fv = jnp.moveaxis(fv, 1, 0).reshape(3, -1)[:, :n]
        es, fs, w = es.reshape(-1)[:n], fs.reshape(-1)[:n], w.reshape(-1)[:n]
    return ev.T, es, fv.T, fs, w


def acceleration(vertices_m, faces, density_kgm3, r_m, *, dtype=None, block: int | None = None):
    """Gravitational acceleration [m/s^2] of the constant-density polyhedron at ``r_m`` (..., 3) [m].

    g(r) = -G rho [ sum_e E_e r_e L_e - sum_f F_f r_f w_f ] (module docstring), G = ``gravity.G_SI``.
    ``vertices_m`` (V, 3) [m] in the frame of ``r_m`` (or a :class:`Polyhedron` from :func:`prepare`, then
    ``faces`` is ignored), ``faces`` (F, 3) int counter-clockwise seen from outside, ``density_kgm3``
    [kg/m^3]. The dtype is the vertices' (float32 or float64) unless ``dtype`` is given. Points are
    processed ``block`` at a time (default: ~260k face + edge terms per block). Jittable in the vertices,
    density and points.
    """
    poly = _as_poly(vertices_m, faces, dtype)
    lead, (ev, _, fvec, _, _) = _field_terms(poly, r_m, block)
    grho = G_SI * jnp.asarray(density_kgm3, poly.face_n.dtype)
    return (-grho * (ev - fvec)).reshape(*lead, 3)


def potential(vertices_m, faces, density_kgm3, r_m, *, dtype=None, block: int | None = None):
    """Gravitational potential U [m^2/s^2] (U > 0, U -> G M / |r| far away, g = grad U) at ``r_m`` (..., 3).

    U(r) = G rho / 2 [ sum_e r_e.E_e.r_e L_e - sum_f r_f.F_f.r_f w_f ]; arguments as :func:`acceleration`.
    """
    poly = _as_poly(vertices_m, faces, dtype)
    lead, (_, es, _, fs, _) = _field_terms(poly, r_m, block)
    grho = G_SI * jnp.asarray(density_kgm3, poly.face_n.dtype)
    return (0.5 * grho * (es - fs)).reshape(lead)


def laplacian(vertices_m, faces, density_kgm3, r_m, *, dtype=None, block: int | None = None):
    """Laplacian of the potential [1/s^2] at ``r_m`` (..., 3): -G rho sum_f w_f.

    -4 pi G rho inside the body, 0 outside (Poisson's and Laplace's equations); arguments as
    :func:`acceleration`. :func:`solid_angle_sum` gives the bare sum (4 pi inside, 0 outside).
    """
    grho = G_SI * jnp.asarray(density_kgm3)
    s = solid_angle_sum(vertices_m, faces, r_m, dtype=dtype, block=block)
    return -grho.astype(s.dtype) * s


def solid_angle_sum(vertices_m, faces, r_m, *, dtype=None, block: int | None = None):
    """sum_f w_f [sr] at ``r_m`` (..., 3): 4 pi inside the closed mesh, 0 outside, 2 pi on a face.

    An inside test: ``solid_angle_sum(...) > 2 pi``. Arguments as :func:`acceleration`.
    """
    poly = _as_poly(vertices_m, faces, dtype)
    lead, (*_, w) = _field_terms(poly, r_m, block)
    return w.reshape(lead)


# ------------------------------------------------------------------------------------------ mass properties
def _tetra(vertices_m, faces):
    v = jnp.asarray(vertices_m)
    if not jnp.issubdtype(v.dtype, jnp.floating):
        v = v.astype(_float_dtype(1.0))
    f = np.asarray(topology(faces).faces if isinstance(faces, Topology) else faces)
    t = v[f]  # (F, 3, 3)
    det = jnp.sum(t[:, 0] * jnp.cross(t[:, 1], t[:, 2]), axis=-1)  # 6 x signed tetra volume
    return t, det


def volume(vertices_m, faces):
    """Volume [m^3] of the closed mesh: V = sum_f v1 . (v2 x v3) / 6 (divergence theorem).

    Positive for outward (counter-clockwise from outside) faces, negative if all are inward.
    """
    _, det = _tetra(vertices_m, faces)
    return jnp.sum(det) / 6.0


def centroid(vertices_m, faces):
    """Centroid [m] of the solid (uniform density): c = sum_f (det_f / 6) (v1 + v2 + v3) / 4 / V."""
    t, det = _tetra(vertices_m, faces)
    return jnp.sum(det[:, None] * jnp.sum(t, axis=1), axis=0) / (4.0 * jnp.sum(det))


def second_moment(vertices_m, faces):
    """Second moment of volume S_ij = int x_i x_j dV [m^5] about the frame's origin.

    Per tetrahedron (0, v1, v2, v3): (det / 120) [sum_a v_a v_a^T + (sum_a v_a)(sum_a v_a)^T].
    """
    t, det = _tetra(vertices_m, faces)
    s = jnp.sum(t, axis=1)  # (F, 3)
    outer = jnp.einsum("fai,faj->fij", t, t) + s[:, :, None] * s[:, None, :]
    return jnp.sum(det[:, None, None] * outer, axis=0) / 120.0


def inertia_tensor(vertices_m, faces, density_kgm3, about_centroid: bool = True):
    """Inertia tensor [kg m^2] of the uniform solid: I = rho (tr(S) 1 - S), S the second moment.

    About the centroid (S - V c c^T) by default, else about the frame's origin.
    """
    S = second_moment(vertices_m, faces)
    if about_centroid:
        c = centroid(vertices_m, faces)
        S = S - volume(vertices_m, faces) * c[:, None] * c[None, :]
    return density_kgm3 * (jnp.trace(S) * jnp.eye(3, dtype=S.dtype) - S)


# ------------------------------------------------------------------------------------------ tessellation
def icosphere(level: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit-sphere mesh: the icosahedron with each face split ``level`` times into four (20 * 4**level
    faces, 10 * 4**level + 2 vertices), new vertices pushed onto the sphere. Returns (vertices (V, 3),
    faces (F, 3) int32 counter-clockwise seen from outside)."""
    if not (isinstance(level, int) and 0 <= level <= 7):
        raise ValueError(f"level must be an integer 0 .. 7, got {level!r}")
    t = (1.0 + math.sqrt(5.0)) / 2.0
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)  # fmt: skip
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
                  [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
                  [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], np.int64)  # fmt: skip
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(level):
        e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])  # (3F, 2), per face: ab, bc, ca
        key = np.sort(e, axis=1)
        uniq, inv = np.unique(key, axis=0, return_inverse=True)
        mid = v[uniq[:, 0]] + v[uniq[:, 1]]
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = (inv.reshape(3, -1) + len(v)).T  # (F, 3): midpoints of ab, bc, ca
        a, b, c = f[:, 0], f[:, 1], f[:, 2]
        ab, bc, ca = m[:, 0], m[:, 1], m[:, 2]
        f = np.concatenate([np.stack(x, axis=1) for x in ((a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca))])
        v = np.concatenate([v, mid])
    return v, f.astype(np.int32)


def ellipsoid_mesh(axes_m, level: int) -> tuple[np.ndarray, np.ndarray]:
    """The ellipsoid x^2/a^2 + y^2/b^2 + z^2/c^2 = 1 as a closed mesh: :func:`icosphere` (``level``)
    scaled by the semi-axes ``axes_m`` (a, b, c) [m], every vertex on the surface (the mesh is inscribed:
    its volume falls short of 4/3 pi a b c by O(h^2), h the edge length). Returns (vertices [m], faces)."""
    v, f = icosphere(level)
    return v * np.asarray(axes_m, float), f
