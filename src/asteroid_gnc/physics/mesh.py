"""Asteroids with a triangle-mesh surface: the body banks, hull contact, ray casts and landing sites.

A mesh body is one of a :class:`MeshBank`'s bodies (a shipped shape model, or a bank of random
irregular bodies, :func:`irregular_meshes`), scaled per episode by a factor s. Every body of a bank
is stored at unit size in its principal frame: origin at the solid centroid (the centre of mass of a
uniform-density body), axes x, y, z along the principal axes of least, middle and greatest inertia
(for an elongated body: x the long axis, z the short one, the axis a relaxed body spins about), and
its longest semi-extent along x equal to 1. A body scaled by s has vertices s V [m], volume s^3 vol,
inertia per unit mass s^2 J, and (density fixed) gravity g(s V, r) = s g(V, r / s)
(:mod:`.polyhedron`), so the per-episode scale needs no new tables.

**Contact** (:func:`box_touches_mesh`): the spacecraft's hull, a cube of half side h at centre o and
axes C_AB, touches the body iff a face (a solid triangle) meets the solid cube, or the cube's centre is
inside the body (a hull wholly inside, reachable only by passing through the surface between two
checks). Triangle against cube by the separating-axis theorem (Akenine-Moeller 2001): in the cube's
frame the two convex sets are disjoint iff one of 13 axes separates their projections: the cube's
three face normals, the triangle's normal and the nine cross products of a cube axis with a triangle
edge. Touching (projections that meet at one point) counts as contact, as ``f_min <= 1`` does for the
ellipsoid. The inside test is the solid-angle sum (4 pi inside, 0 outside, :mod:`.polyhedron`).

**Ray casts** (:func:`segment_hits_mesh`): Moeller-Trumbore intersection of a segment with every face.

**Landing sites** (:func:`sample_site`): a face drawn with probability proportional to its area, a
point uniform on it (u = 1 - sqrt(r1), v = sqrt(r1) (1 - r2), w = sqrt(r1) r2), the face's outward
normal as the site's normal. A site is *reachable* when the segment from 0.5 m above it to
``reach_m`` along its normal crosses no face: the aim point and the corridor above it are in the
open, visible from the approach's start (sites under an overhang, or in a neck's shadow from the
normal's direction, are not). Up to n candidates are drawn; the first reachable one is kept and the
number rejected is recorded, so the fraction of the surface a lander cannot reach is measured, never
silently dropped; an episode whose candidates are all unreachable keeps the last and is flagged.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib

import jax
import jax.numpy as jnp
import numpy as np

from . import polyhedron, shapes

#: a segment closer to parallel with a face than this (relative |det|) does not cross it
_EPS_PARALLEL = 1e-12


# ------------------------------------------------------------------------------------------ banks
def principal_frame(vertices_m: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(vertices in the principal frame, principal moments per unit density [m^5]) of a closed mesh:
    translated to its solid centroid and rotated onto its principal axes, ordered by increasing moment
    (x least, z greatest), right-handed; the sign of each axis is chosen so that the body's farthest
    vertex along it is on its positive side (a deterministic choice)."""
    v = np.asarray(vertices_m, np.float64)
    v = v - np.asarray(polyhedron.centroid(v, faces), np.float64)
    J = np.asarray(polyhedron.inertia_tensor(v, faces, 1.0), np.float64)
    moments, axes = np.linalg.eigh(J)  # ascending
    for k in range(3):
        proj = v @ axes[:, k]
        if proj.max() < -proj.min():
            axes[:, k] = -axes[:, k]
    if np.linalg.det(axes) < 0:
        axes[:, 2] = -axes[:, 2]
    return v @ axes, moments


@dataclasses.dataclass(frozen=True, eq=False)
class MeshBank:
    """Bodies at unit size (longest semi-extent 1) in their principal frames, one topology.

    ``vertices`` (B, V, 3), ``faces`` (F, 3) int32, ``volume`` (B,) [unit^3], ``j_per_mass`` (B, 3)
    principal moments per unit mass [unit^2], ``semi_extent`` (B, 3) half the body's extent along
    x, y, z, ``area`` (B, F) face areas, ``unit_m`` (B,) the length each body was divided by (a shape
    model's true longest semi-extent [m]), ``name`` what it holds. Hashable by its content's digest, so a
    :class:`.dynamics.Model` holding it can key a jit cache.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    volume: np.ndarray
    j_per_mass: np.ndarray
    semi_extent: np.ndarray
    area: np.ndarray
    unit_m: np.ndarray
    digest: str
    face_centre: np.ndarray  # (B, F, 3) face centroids (unit size)
    face_radius: np.ndarray  # (B, F) distance from each centroid to its farthest vertex (unit size)

    def __hash__(self):
        return hash(self.digest)

    def __eq__(self, other):
        return isinstance(other, MeshBank) and other.digest == self.digest

    @property
    def size(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    def tables(self, dtype) -> polyhedron.Polyhedron:
        """The bodies' :class:`.polyhedron.Polyhedron` tables stacked on a leading axis (B, ...)."""
        return _bank_tables(self, jnp.dtype(dtype).name)


@functools.lru_cache(maxsize=8)
def _bank_tables(bank: MeshBank, dtype: str) -> polyhedron.Polyhedron:
    with jax.ensure_compile_time_eval():  # concrete NumPy tables even when first asked for inside a trace
        polys = [polyhedron.prepare(v, bank.faces, jnp.dtype(dtype)) for v in bank.vertices]
        return jax.tree.map(lambda *a: np.stack([np.asarray(x) for x in a]), *polys)


def make_bank(name: str, meshes: list[tuple[np.ndarray, np.ndarray]]) -> MeshBank:
    """A :class:`MeshBank` from closed meshes sharing one topology (faces): each put in its principal
    frame (:func:`principal_frame`) and scaled to a longest semi-extent of 1."""
    faces = np.asarray(meshes[0][1], np.int32)
    polyhedron.topology(faces, len(meshes[0][0]))
    verts, vols, js, ext, areas, units = [], [], [], [], [], []
    for v, f in meshes:
        if not np.array_equal(np.asarray(f, np.int32), faces):
            raise ValueError("the bodies of a bank must share one topology (the same faces)")
        v, _ = principal_frame(v, faces)
        unit = float(np.max(0.5 * (v.max(axis=0) - v.min(axis=0))))
        v = v / unit
        units.append(unit)
        vol = float(polyhedron.volume(v, faces))
        J = np.linalg.eigvalsh(np.asarray(polyhedron.inertia_tensor(v, faces, 1.0), np.float64)) / vol
        tri = v[faces]
        verts.append(v)
        vols.append(vol)
        js.append(J)
        ext.append(0.5 * (v.max(axis=0) - v.min(axis=0)))
        areas.append(0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=-1))
    V = np.stack(verts)
    digest = hashlib.sha256(name.encode() + V.tobytes() + faces.tobytes()).hexdigest()
    arrays = [V, np.stack(vols), np.stack(js), np.stack(ext), np.stack(areas), np.asarray(units)]
    for a in arrays + [faces]:
        a.setflags(write=False)
    tri = V[:, faces]  # (B, F, 3, 3)
    cen = tri.mean(axis=2)
    rad = np.max(np.linalg.norm(tri - cen[:, :, None, :], axis=-1), axis=-1)
    for a in (cen, rad):
        a.setflags(write=False)
    return MeshBank(name, V, faces, *arrays[1:], digest=digest, face_centre=cen, face_radius=rad)


def _sphere_monomials(d: np.ndarray, degree: int) -> np.ndarray:
    """x^i y^j z^k (i + j + k <= degree) at unit directions d (N, 3): on the sphere they span the
    spherical harmonics up to ``degree``."""
    cols = [
        d[:, 0] ** i * d[:, 1] ** j * d[:, 2] ** k
        for i in range(degree + 1)
        for j in range(degree + 1 - i)
        for k in range(degree + 1 - i - j)
    ]
    return np.stack(cols, axis=-1)


def irregular_meshes(
    n: int, seed: int, level: int, amplitude: float, degree: int, axis_ratio_range: tuple
) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` random irregular bodies (closed meshes on the icosphere of ``level``, one topology):
    the triaxial ellipsoid with axes (1, b, c), c ~ U(axis_ratio_range), b ~ U(c, 1), its radius along
    each direction u scaled by 1 + f(u), f a random combination of the harmonics of degrees 1 to
    ``degree`` (monomials on the sphere with N(0, 1) weights, the mean removed, scaled to an r.m.s.
    of ``amplitude`` over the vertices, clipped to [-0.6, 0.6]). Star-shaped about the origin, so
    never self-intersecting; concave where f dips. NumPy, deterministic in ``seed``."""
    dirs, faces = polyhedron.icosphere(level)
    dirs = dirs / np.linalg.norm(dirs, axis=-1, keepdims=True)
    basis = _sphere_monomials(dirs, degree)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        c = rng.uniform(*axis_ratio_range)
        b = rng.uniform(c, 1.0)
        f = basis @ rng.standard_normal(basis.shape[1])
        f = f - f.mean()
        f = np.clip(amplitude * f / max(np.sqrt(np.mean(f * f)), 1e-12), -0.6, 0.6)
        e = dirs / np.sqrt((dirs[:, 0]) ** 2 + (dirs[:, 1] / b) ** 2 + (dirs[:, 2] / c) ** 2)[:, None]
        out.append((e * (1.0 + f)[:, None], faces))
    return out


@functools.lru_cache(maxsize=16)
def bank_for(shape: str, irregular: tuple = ()) -> MeshBank:
    """The bank of ``asteroid.shape``: a shipped shape model's name (one body), or ``"irregular"``
    with ``irregular`` = (n, seed, level, amplitude, degree, axis_ratio_range)."""
    if shape == "irregular":
        n, seed, level, amp, degree, ratio = irregular
        meshes = irregular_meshes(n, seed, level, amp, degree, tuple(ratio))
        return make_bank(f"irregular(n={n}, seed={seed}, level={level}, amplitude={amp}, degree={degree})", meshes)
    return make_bank(shape, [shapes.load(shape)])


# ------------------------------------------------------------------------------------------ contact
def box_touches_triangles(tri_A, centre_A, dcm_AB, half_m):
    """Per-face overlap (bool (..., F)) of the solid cube {centre_A + dcm_AB u : |u_i| <= half_m}
    with each solid triangle ``tri_A`` (F, 3, 3) (vertex k of face f at tri_A[f, k]) by the
    separating-axis theorem (module docstring); touching counts. ``centre_A`` (3,) [m], ``dcm_AB``
    (3, 3) the cube's axes as columns."""
    p = jnp.einsum("fkj,ji->fki", tri_A - centre_A, dcm_AB)  # vertices in the cube's frame (F, 3, 3)
    h = half_m
    sep = jnp.any(jnp.min(p, axis=1) > h, axis=-1) | jnp.any(jnp.max(p, axis=1) < -h, axis=-1)
    e = [p[:, 1] - p[:, 0], p[:, 2] - p[:, 1], p[:, 0] - p[:, 2]]
    n = jnp.cross(e[0], -e[2])
    d = jnp.sum(n * p[:, 0], axis=-1)
    sep = sep | (jnp.abs(d) > h * jnp.sum(jnp.abs(n), axis=-1))
    eye = jnp.eye(3, dtype=p.dtype)
    for k in range(3):
        for ej in e:
            a = jnp.cross(eye[k], ej)  # (F, 3)
            proj = jnp.einsum("fki,fi->fk", p, a)
            rad = h * jnp.sum(jnp.abs(a), axis=-1)
            sep = sep | (jnp.min(proj, axis=-1) > rad) | (jnp.max(proj, axis=-1) < -rad)
    return ~sep


#: faces given the full separating-axis test per contact check, at most: those whose bounding spheres
#: reach the cube's circumsphere
NEAR_FACES = 32


def _bounding_spheres(tri_A):
    """(centroids (F, 3), radii (F,)) of the faces' bounding spheres: centroid, farthest vertex."""
    cen = jnp.mean(tri_A, axis=1)
    return cen, jnp.max(jnp.linalg.norm(tri_A - cen[:, None, :], axis=-1), axis=-1)


def near_face_count(tri_A, point_A, radius_m):
    """How many faces' bounding spheres (centroid, farthest vertex) come within ``radius_m`` of
    ``point_A``: the faces that can touch a hull of that circumradius there."""
    cen, rad = _bounding_spheres(tri_A)
    return jnp.sum(jnp.linalg.norm(cen - point_A, axis=-1) - rad <= radius_m)


def first_true(mask, k: int, fill):
    """Indices (int32 (k,)) of the first ``k`` True entries of the bool vector ``mask``, in order, and
    ``fill`` in the places left: the k-th True is where the running count of ``mask`` first reaches k
    (a cumulative sum and a binary search, no sort and no scatter)."""
    count = jnp.cumsum(mask, dtype=jnp.int32)
    idx = jnp.searchsorted(count, jnp.arange(1, k + 1, dtype=jnp.int32), side="left", method="scan_unrolled")
    return jnp.where(idx < mask.shape[0], idx, fill).astype(jnp.int32)


def box_touches_mesh(
    tri_A, poly: polyhedron.Polyhedron, centre_A, dcm_AB, half_m, near: int = NEAR_FACES, spheres=None
):
    """True where the solid cube touches the solid body: a face meets the cube
    (:func:`box_touches_triangles`) or the cube's centre is inside (solid-angle sum > 2 pi of the
    tables ``poly``, the same mesh).

    Only the faces whose bounding spheres reach the cube's circumsphere (radius sqrt(3) h about its
    centre, widened by 1e-6 of itself and 64 ulps of 1 against the rounding of the distances, which are
    computed at unit body size) get the full test, at most ``near`` of them (the first by index) with
    the nearest face filling the unused places; a face whose sphere does not reach the cube's cannot
    touch it. Exact as long as at most ``near`` faces come that close (:func:`near_face_count`, at most
    a few for the shipped presets, see tests); beyond that the faces past the first ``near`` by index
    go untested (a sort would keep the nearest instead). The faces are picked
    by :func:`first_true`, not a sort: on the CPU ``lax.top_k`` over thousands of faces cost more than
    the step's polyhedral gravity (bench/env_throughput.py, ``face_select`` lines).
    ``spheres``: the faces' bounding spheres (centroids, radii) if known (a bank holds them), else
    computed here."""
    F = tri_A.shape[0]
    if F > near:
        cen, rad = _bounding_spheres(tri_A) if spheres is None else spheres
        gap = jnp.linalg.norm(cen - centre_A, axis=-1) - rad
        reach = 3.0**0.5 * half_m * (1.0 + 1e-6) + 64.0 * jnp.finfo(gap.dtype).eps  # rounding of |cen - o| ~ 1
        idx = first_true(gap <= reach, near, jnp.argmin(gap))
        tri_A = tri_A[idx]
    faces_hit = jnp.any(box_touches_triangles(tri_A, centre_A, dcm_AB, half_m))
    _, _, _, _, w = polyhedron._block_terms(poly, centre_A[None, :])
    return faces_hit | (w[0] > 2.0 * np.pi)


# ------------------------------------------------------------------------------------------ rays, sites
def segment_hits_mesh(tri_A, p_A, q_A):
    """True if the segment p -> q [m] crosses a face of ``tri_A`` (F, 3, 3): Moeller-Trumbore, the
    hit's parameter t in [0, 1] and barycentric coordinates in [0, 1]."""
    v0, v1, v2 = tri_A[:, 0], tri_A[:, 1], tri_A[:, 2]
    d = q_A - p_A
    e1, e2 = v1 - v0, v2 - v0
    pv = jnp.cross(d, e2)
    det = jnp.sum(e1 * pv, axis=-1)
    ok = jnp.abs(det) > _EPS_PARALLEL * jnp.sum(e1 * e1, axis=-1) * jnp.sqrt(jnp.sum(d * d))
    inv = 1.0 / jnp.where(ok, det, 1.0)
    s = p_A - v0
    u = jnp.sum(s * pv, axis=-1) * inv
    qv = jnp.cross(s, e1)
    v = jnp.sum(d * qv, axis=-1) * inv
    t = jnp.sum(e2 * qv, axis=-1) * inv
    return jnp.any(ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1))


def face_normals(tri_A):
    """Outward unit normals (F, 3) of counter-clockwise faces ``tri_A`` (F, 3, 3)."""
    n = jnp.cross(tri_A[:, 1] - tri_A[:, 0], tri_A[:, 2] - tri_A[:, 0])
    return n / jnp.linalg.norm(n, axis=-1, keepdims=True)


def sample_site(uniform, tri_A, area, n_candidates: int, reach_m):
    """A landing site on the mesh: (site_A (3,) [m], normal_A (3,), rejected (int32 ()), reachable (bool
    ())). ``uniform(lo, hi, shape)`` draws U(lo, hi) (a :class:`.scenario.UniformBlock`), ``tri_A``
    (F, 3, 3) the scaled faces [m], ``area`` (F,) their areas (any scale), ``reach_m`` the length of the
    corridor that must be clear above the site. Area-uniform candidates, the first reachable one kept
    (module docstring)."""
    cdf = jnp.cumsum(area) / jnp.sum(area)
    pick = uniform(0.0, 1.0, (n_candidates,))
    r1 = uniform(0.0, 1.0, (n_candidates,))
    r2 = uniform(0.0, 1.0, (n_candidates,))
    f = jnp.minimum(jnp.searchsorted(cdf, pick, side="right"), tri_A.shape[0] - 1)
    t = tri_A[f]  # (n, 3, 3)
    s1 = jnp.sqrt(r1)
    pts = (1.0 - s1)[:, None] * t[:, 0] + (s1 * (1.0 - r2))[:, None] * t[:, 1] + (s1 * r2)[:, None] * t[:, 2]
    nrm = face_normals(t)
    # one candidate at a time (lax.map): a vmap would hold (candidates x faces) work arrays per episode
    clear = jax.lax.map(lambda pn: ~segment_hits_mesh(tri_A, pn[0] + 0.5 * pn[1], pn[0] + reach_m * pn[1]), (pts, nrm))
    first = jnp.argmax(clear)
    reachable = jnp.any(clear)
    idx = jnp.where(reachable, first, n_candidates - 1)
    rejected = jnp.where(reachable, first, n_candidates).astype(jnp.int32)
    return pts[idx], nrm[idx], rejected, reachable
