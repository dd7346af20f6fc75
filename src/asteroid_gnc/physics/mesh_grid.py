"""A precomputed field of a mesh body for training: gravity on a spherical grid, the surface as a radius map.

The exact model of a mesh body (:mod:`.polyhedron` gravity at every RK4 stage, the hull against every
face near it at every RK4 step) costs two to three orders of magnitude more per env-step than the
closed-form ellipsoid (bench/env_throughput.py, ``mesh_cost``). This module is the surrogate that
training flies instead (``asteroid.mesh_field = "grid"``); evaluation flies the exact model unless told
otherwise, and the surrogate's error against it is measured (tests/physics/test_mesh_grid.py,
``scripts/grid_error.py`` -> reports/shapes/grid-error.md).

Each body of a :class:`.mesh.MeshBank` is at unit size (longest semi-extent 1) in its principal frame.
For G rho = 1 its field is g_1(r) = g_pm(r) + dg(r), with g_pm = -vol r / |r|^3 the point mass of the
body's volume ``vol`` and dg the rest. The grid follows the surface: along each node direction u_jk
(polar angles theta_j in [0, pi], azimuths phi_k in [0, 2 pi] with the seam node repeated) its radial
nodes are r_ijk = B_jk (1 + rho_i), B a smooth radius under the surface (:func:`base_radius`), with
s_i = ln(rho_i + RHO_0) uniform up to the radius ``r_out`` over the lowest B (dense near the surface,
geometric far from it). Stored at the nodes is q = |r|^2 dg(r) (Cartesian components, from
:func:`.polyhedron.acceleration` in float64); between them the field is trilinear in (s, theta, phi),
with B bilinear in (theta, phi):

    g_1(r) = -vol r / |r|^3 + q_interp(s(|r| / B - 1), theta, phi) / |r|^2,

and beyond the highest node q falls as (r_top / |r|)^2 (dg ~ |r|^-4, the quadrupole's fall). An
episode's body of size s and G rho (``mu / (s^3 vol)``) feels g(r) = G rho s g_1(r / s), the scaling of
the exact model.

The surface is a radius map: H(theta, phi), the outermost crossing of the ray from the centroid along
(theta, phi) with the mesh, at the same angular nodes, bilinear between them. The hull (the cube of half
side h) touches the surface in the surrogate when one of its eight corners or its centre lies at a radius
<= H of its direction. Outermost crossings fill overhangs and the space under them, so on a body that is
not star-shaped about its centroid the surrogate's surface is the star-shaped hull of the body's; the
mismatch with the exact contact (a face meeting the cube) is measured in the tests.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
import os

import jax
import jax.numpy as jnp
import numpy as np

from . import polyhedron

#: default grid (radial nodes, polar intervals, azimuthal intervals)
DEFAULT_SHAPE = (48, 48, 96)
#: the grid reaches this radius over the body's lowest surface point, in units of its size (the
#: approaches start within 1.3 km of bodies of 150 m and more: below 9 units)
R_OUT = 12.0
#: radial node spacing: ln(rho + RHO_0) uniform, rho = r / H - 1 the height over the surface in units of H
RHO_0 = 0.01
#: the lowest nodes lie this far (in units of H) above the surface
SURFACE_LIFT = 1e-6


@dataclasses.dataclass(frozen=True, eq=False)
class FieldGrid:
    """The precomputed fields of a bank's bodies (NumPy, float64), hashable by content digest.

    ``q`` (B, n_r, n_theta + 1, n_phi + 1, 3): |r|^2 dg at the nodes (G rho = 1, unit size); ``height``
    (B, n_theta + 1, n_phi + 1): the outermost surface radius H along each node direction; ``base`` (same
    shape) the smooth radius B <= H the radial nodes are laid over (:func:`base_radius`); ``volume``
    (B,); ``rho_top`` the highest node's rho (:func:`build`), ``r_out`` the radius it reaches over the
    lowest H; ``shape`` (n_r, n_theta, n_phi)."""

    q: np.ndarray
    height: np.ndarray
    base: np.ndarray
    volume: np.ndarray
    rho_top: float
    r_out: float
    shape: tuple
    digest: str

    def __hash__(self):
        return hash(self.digest)

    def __eq__(self, other):
        return isinstance(other, FieldGrid) and other.digest == self.digest

    @property
    def ds(self) -> float:
        """The radial nodes' spacing in s = ln(rho + RHO_0)."""
        return (math.log(self.rho_top + RHO_0) - math.log(RHO_0)) / (self.shape[0] - 1)


def node_directions(n_theta: int, n_phi: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(theta (n_theta + 1,), phi (n_phi + 1,), unit directions (n_theta + 1, n_phi + 1, 3)) of the nodes."""
    th = np.linspace(0.0, np.pi, n_theta + 1)
    ph = np.linspace(0.0, 2.0 * np.pi, n_phi + 1)
    T, P = np.meshgrid(th, ph, indexing="ij")
    d = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], axis=-1)
    return th, ph, d


def outer_radius(tri: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Outermost crossing radius of the rays from the origin along ``dirs`` (..., 3) (unit) with the
    faces ``tri`` (F, 3, 3) (Moeller-Trumbore, every face; NumPy). A ray that meets no face gets 0."""
    d = dirs.reshape(-1, 3)
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    out = np.zeros(len(d))
    for lo in range(0, len(d), 256):
        dd = d[lo : lo + 256, None, :]  # (b, 1, 3)
        pv = np.cross(dd, e2)  # (b, F, 3)
        det = np.sum(e1 * pv, axis=-1)
        ok = np.abs(det) > 1e-14
        inv = 1.0 / np.where(ok, det, 1.0)
        s = -v0  # ray origin 0
        u = np.sum(s * pv, axis=-1) * inv
        qv = np.cross(s, e1)  # (F, 3)
        v = np.sum(dd * qv, axis=-1) * inv
        t = np.sum(e2 * qv, axis=-1) * inv
        hit = ok & (u >= -1e-12) & (v >= -1e-12) & (u + v <= 1 + 1e-12) & (t > 0)
        out[lo : lo + 256] = np.max(np.where(hit, t, 0.0), axis=-1)
    return out.reshape(dirs.shape[:-1])


def base_radius(height: np.ndarray, erode: int = 2, smooth: int = 1) -> np.ndarray:
    """A smooth radius map B <= H under the surface map H (n_theta + 1, n_phi + 1): H's minimum over
    the (2 erode + 1)^2 neighbouring nodes, then averaged over (2 smooth + 1)^2 (azimuth periodic, the
    poles' rows set to their mean). The radial nodes are laid over B rather than H because H jumps where
    the body is not star-shaped (an overhang's outermost crossing), and columns of nodes at very
    different radii side by side would be interpolated between."""

    def shift_min_or_mean(a, k, op):
        out = []
        core = a[:, :-1]  # the seam column repeats the first
        for dj in range(-k, k + 1):
            rows = np.clip(np.arange(a.shape[0]) + dj, 0, a.shape[0] - 1)
            for dk in range(-k, k + 1):
                out.append(np.roll(core[rows], dk, axis=1))
        r = op(np.stack(out), axis=0)
        return np.concatenate([r, r[:, :1]], axis=1)

    b = shift_min_or_mean(height, erode, np.min)
    b = np.minimum(shift_min_or_mean(b, smooth, np.mean), height)
    b[0, :] = b[0].mean()
    b[-1, :] = b[-1].mean()
    return np.minimum(b, height)


def build(vertices: np.ndarray, faces: np.ndarray, shape: tuple = DEFAULT_SHAPE, r_out: float = R_OUT) -> FieldGrid:
    """The :class:`FieldGrid` of bodies ``vertices`` (B, V, 3) (unit size, sharing ``faces`` (F, 3)).

    The nodes follow the surface: along each node direction u_jk, r_ijk = B_jk (1 + rho_i), B the smooth
    radius under the surface (:func:`base_radius`), with ln(rho_i + RHO_0) uniform from ln(RHO_0) (on B)
    to the radius ``r_out`` over the lowest B, so that they are dense near the surface and geometric
    far from it. Each node's field is the
    exact polyhedral acceleration in float64 (:func:`.polyhedron.acceleration`, G rho = 1); cost ~
    B n_r (n_theta + 1)(n_phi + 1) (F + E) terms."""
    n_r, n_t, n_p = (int(v) for v in shape)
    if n_r < 2 or n_t < 2 or n_p < 3:
        raise ValueError(f"a field grid needs >= 2 radial, 2 polar and 3 azimuthal intervals, got {shape}")
    vertices = np.asarray(vertices, np.float64)
    faces = np.asarray(faces, np.int32)
    _, _, dirs = node_directions(n_t, n_p)
    qs, vols = [], []
    heights = [outer_radius(v[faces], dirs) for v in vertices]
    if min(float(h.min()) for h in heights) <= 0.0:
        raise ValueError("a node direction meets no face: the mesh does not enclose its centroid")
    bases = [base_radius(h) for h in heights]
    top = max(r_out / float(b.min()) - 1.0 for b in bases)  # rho at r_out over the lowest base
    s = np.linspace(math.log(RHO_0), math.log(top + RHO_0), n_r)
    rho = np.exp(s) - RHO_0
    rho[0] = SURFACE_LIFT  # off the faces' planes, where the solid angles jump
    with jax.enable_x64(True):  # the nodes in float64 whatever the process's default
        for v, h in zip(vertices, bases):
            poly = polyhedron.prepare(jnp.asarray(v, jnp.float64), faces, jnp.float64)
            vol = float(polyhedron.volume(v, faces))
            pts = (h[None, :, :, None] * (1.0 + rho[:, None, None, None])) * dirs[None]  # (n_r, n_t+1, n_p+1, 3)
            g = np.asarray(polyhedron.acceleration(poly, None, 1.0 / polyhedron.G_SI, jnp.asarray(pts)))
            rn = np.linalg.norm(pts, axis=-1, keepdims=True)
            qs.append(rn**2 * (g + vol * pts / rn**3))
            vols.append(vol)
    q, h, vol = np.stack(qs), np.stack(heights), np.asarray(vols)
    digest = hashlib.sha256(
        np.asarray([top, r_out, *shape], np.float64).tobytes() + vertices.tobytes() + faces.tobytes()
    ).hexdigest()
    base = np.stack(bases)
    for a in (q, h, base, vol):
        a.setflags(write=False)
    return FieldGrid(q, h, base, vol, float(top), float(r_out), (n_r, n_t, n_p), digest)


#: bump when the grid's construction changes: cached files of another version are not read
GRID_VERSION = 1


def cache_dir() -> str:
    """Where built grids are kept between processes: ``$ASTEROID_GNC_CACHE`` or ~/.cache/asteroid_gnc."""
    return os.environ.get("ASTEROID_GNC_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "asteroid_gnc")


def _save(path: str, grid: FieldGrid) -> None:
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "wb") as f:
        np.savez(
            f,
            q=grid.q,
            height=grid.height,
            base=grid.base,
            volume=grid.volume,
            meta=np.asarray([grid.rho_top, grid.r_out, *grid.shape], np.float64),
        )
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _load(path: str, n_bodies: int, shape: tuple, digest: str) -> FieldGrid | None:
    """The grid in ``path``, or None when it is missing or does not match (then it is rebuilt)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            q, h, b, vol, meta = (np.asarray(z[k]) for k in ("q", "height", "base", "volume", "meta"))
    except (OSError, KeyError, ValueError):
        return None
    n_r, n_t, n_p = shape
    if (
        q.shape != (n_bodies, n_r, n_t + 1, n_p + 1, 3)
        or h.shape != (n_bodies, n_t + 1, n_p + 1)
        or b.shape != h.shape
        or vol.shape != (n_bodies,)
        or meta.shape != (5,)
        or tuple(int(v) for v in meta[2:]) != tuple(shape)
        or not all(np.all(np.isfinite(a)) for a in (q, h, b, vol, meta))
    ):
        return None
    for a in (q, h, b, vol):
        a.setflags(write=False)
    return FieldGrid(q, h, b, vol, float(meta[0]), float(meta[1]), tuple(shape), digest)


@functools.lru_cache(maxsize=8)
def grid_for(bank, shape: tuple = DEFAULT_SHAPE) -> FieldGrid:
    """The :class:`FieldGrid` of a :class:`.mesh.MeshBank`: built once (:func:`build`, about a minute
    for a 5,000-face body at the default shape on two cores) and kept in :func:`cache_dir` under a
    name hashing the bank, the shape and ``GRID_VERSION`` (written atomically, read back without pickle
    and checked); a file that does not match is rebuilt."""
    shape = tuple(int(v) for v in shape)
    key = hashlib.sha256(f"{bank.digest}|{shape}|{R_OUT}|{RHO_0}|{GRID_VERSION}".encode()).hexdigest()[:24]
    path = os.path.join(cache_dir(), f"mesh-grid-{key}.npz")
    grid = _load(path, bank.size, shape, key)
    if grid is None:
        built = build(bank.vertices, bank.faces, shape)
        grid = dataclasses.replace(built, digest=key)
        try:
            _save(path, grid)
        except OSError:  # a read-only home: the grid is still built, only not kept
            pass
    return grid


# ------------------------------------------------------------------------------------------ evaluation
def _angles(x, y, z, r):
    theta = jnp.arccos(jnp.clip(z / r, -1.0, 1.0))
    phi = jnp.arctan2(y, x)
    phi = jnp.where(phi < 0, phi + 2.0 * np.pi, phi)
    return theta, phi


def _cell(u, n):
    """(index i in [0, n - 1], fraction in [0, 1]) of a coordinate u in node units over n intervals."""
    u = jnp.clip(u, 0.0, float(n))
    i = jnp.minimum(jnp.floor(u), n - 1)
    return i.astype(jnp.int32), u - i


def acceleration_unit(grid: FieldGrid, body, r, dtype=None):
    """g_1(r) (..., 3) [unit^-2 with G rho = 1] of body ``body`` (int, traced or not) of ``grid`` at ``r``
    (3,) in unit-size coordinates: the point mass of the volume plus the interpolated rest (module
    docstring). One point; vmap for batches."""
    dt = dtype or jnp.result_type(r)
    n_r, n_t, n_p = grid.shape
    q = jnp.asarray(grid.q, dt)[body]  # (n_r, n_t+1, n_p+1, 3)
    vol = jnp.asarray(grid.volume, dt)[body]
    h = jnp.asarray(grid.base, dt)[body]
    x, y, z = r[0], r[1], r[2]
    rn = jnp.sqrt(x * x + y * y + z * z)
    theta, phi = _angles(x, y, z, rn)
    j, ft = _cell(theta * (n_t / np.pi), n_t)
    k, fp = _cell(phi * (n_p / (2.0 * np.pi)), n_p)
    wt = jnp.stack([1.0 - ft, ft])
    wp = jnp.stack([1.0 - fp, fp])
    H = jnp.einsum("bc,b,c->", jax.lax.dynamic_slice(h, (j, k), (2, 2)), wt, wp)
    rho = rn / H - 1.0
    top = H * (1.0 + grid.rho_top)  # the highest node along this direction
    u = (jnp.log(jnp.clip(rho, 0.0, grid.rho_top) + RHO_0) - math.log(RHO_0)) / grid.ds
    i, fr = _cell(u, n_r - 1)
    c = jax.lax.dynamic_slice(q, (i, j, k, jnp.zeros((), jnp.int32)), (2, 2, 2, 3))
    qi = jnp.einsum("abcd,a,b,c->d", c, jnp.stack([1.0 - fr, fr]), wt, wp)
    qi = qi * jnp.minimum(1.0, (top / rn) ** 2)  # beyond the top node: dg ~ r^-4
    return -vol * r / rn**3 + qi / rn**2


def surface_radius(grid: FieldGrid, body, r, dtype=None):
    """H: the surrogate surface's radius (unit size) along the direction of ``r`` (3,), bilinear in
    (theta, phi) between the nodes."""
    dt = dtype or jnp.result_type(r)
    _, n_t, n_p = grid.shape
    h = jnp.asarray(grid.height, dt)[body]
    rn = jnp.sqrt(jnp.sum(r * r))
    theta, phi = _angles(r[0], r[1], r[2], jnp.maximum(rn, 1e-30))
    j, ft = _cell(theta * (n_t / np.pi), n_t)
    k, fp = _cell(phi * (n_p / (2.0 * np.pi)), n_p)
    c = jax.lax.dynamic_slice(h, (j, k), (2, 2))
    return jnp.einsum("bc,b,c->", c, jnp.stack([1.0 - ft, ft]), jnp.stack([1.0 - fp, fp]))


#: the cube's corners and centre, in units of its half side
_HULL_POINTS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)] + [[0, 0, 0]], float)


def box_touches_surface(grid: FieldGrid, body, centre, dcm_AB, half):
    """True when a corner or the centre of the cube (centre (3,), axes ``dcm_AB`` columns, half side
    ``half``, all in unit-size coordinates) lies at or below the surrogate surface (module docstring)."""
    pts = centre[None, :] + half * jnp.asarray(_HULL_POINTS, centre.dtype) @ dcm_AB.T  # (9, 3)
    rad = jnp.sqrt(jnp.sum(pts * pts, axis=-1))
    H = jax.vmap(lambda p: surface_radius(grid, body, p))(pts)
    return jnp.any(rad <= H)
