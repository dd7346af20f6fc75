"""Surface contact: the spacecraft's hull (a cube) against the asteroid (an ellipsoid), exactly.

The asteroid's surface is the ellipsoid x^2/a^2 + y^2/b^2 + z^2/c^2 = 1 in its principal frame A
(no terrain, no boulders, no regolith). The spacecraft's hull is its cube of side s: the points

    p_A(u) = o_A + C_AB u,   u in [-s/2, s/2]^3,   o_A = r_A - C_AB r_com_B

(o_A the cube's geometric centre, r_A the centre of mass, r_com_B the centre-of-mass offset from the
geometric centre, which moves as fuel burns). The hull touches or penetrates the asteroid iff

    f_min = min_u  |D^-1 p_A(u)|^2  <= 1,     D = diag(a, b, c).

f is a convex quadratic in u, so the minimum over the box is found exactly by enumerating the box's
27 faces (interior, 6 faces, 12 edges, 8 vertices): on each face, the stationary point of f on the
face's affine hull (fixed coordinates at +-s/2, the free ones solving Q_ff u_f = -(g + Q u_fixed)_f),
clipped into the box. Every candidate is a point of the hull, so none is below the true minimum, and
the face that holds the minimiser gives it exactly: the minimum of the 27 values is f_min. (A check of
the eight corners alone misses a face or an edge pressed onto the convex surface: up to 1/R_min of
depth, ~1.3 cm for the smallest radius of curvature c^2/a = 75 m of preset ``paper``.)

Between checks (every RK4 step of dt = 2 s) a hull point moving at speed V relative to the surface
follows a path within a dt^2/8 of its chord (a the point's acceleration), and a chord of length V dt
with both ends outside a convex body dips at most (V dt)^2 / (8 R_min) below its surface, so contact
missed between two checks is at most (V dt)^2/(8 R_min) + a dt^2/8 deep; see docs/physics.md for the
numbers (below 3 cm for anything the rate limit lets fly, below 1 mm for a coasting hull at
a good landing's rates).
"""

from __future__ import annotations

import itertools

import jax.numpy as jnp
import numpy as np

#: the 8 corners of the cube [-1, 1]^3
CORNERS = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))


def box_min_level_c(axes, centre, dcm_AB, half):
    """Component form of :func:`box_min_level` (tuples of arrays; vectors as 3-tuples, ``dcm_AB``
    as 3 row tuples, ``half`` a scalar half side [m]). Returns f_min.

    With m_i = D^-1 (column i of C_AB) and c = D^-1 centre, f(u) = c.c + 2 u.g + u^T G u,
    g_i = c.m_i, G_ij = m_i.m_j. Candidates, each clipped into the box: the 8 vertices; on each
    of the 12 edges (u_i, u_j fixed, u_k free) u_k = -(g_k + G_ik u_i + G_jk u_j)/G_kk; on each of
    the 6 faces (u_i fixed) the 2x2 normal equations in (u_j, u_k); inside, u = -C_AB^T centre (the
    ellipsoid's centre, f = 0: only for a hull that contains it).
    """
    m = tuple(tuple(dcm_AB[r][i] / axes[r] for r in range(3)) for i in range(3))  # columns of D^-1 C_AB
    c = tuple(centre[r] / axes[r] for r in range(3))
    dot = lambda a, b: a[0] * b[0] + a[1] * b[1] + a[2] * b[2]  # noqa: E731
    G = [[dot(m[i], m[j]) for j in range(3)] for i in range(3)]
    g = [dot(c, m[i]) for i in range(3)]
    cc = dot(c, c)
    lo, hi = -half, half

    def f(u):
        lin = u[0] * g[0] + u[1] * g[1] + u[2] * g[2]
        quad = (
            G[0][0] * u[0] * u[0]
            + G[1][1] * u[1] * u[1]
            + G[2][2] * u[2] * u[2]
            + 2.0 * (G[0][1] * u[0] * u[1] + G[0][2] * u[0] * u[2] + G[1][2] * u[1] * u[2])
        )
        return cc + 2.0 * lin + quad

    clip = lambda x: jnp.clip(x, lo, hi)  # noqa: E731
    vals = []
    signs = (-half, half)
    for s0 in signs:  # vertices
        for s1 in signs:
            for s2 in signs:
                vals.append(f((s0, s1, s2)))
    for k in range(3):  # edges along axis k
        i, j = [a for a in range(3) if a != k]
        for si in signs:
            for sj in signs:
                uk = clip(-(g[k] + G[i][k] * si + G[j][k] * sj) / G[k][k])
                u = [None] * 3
                u[i], u[j], u[k] = si, sj, uk
                vals.append(f(tuple(u)))
    for i in range(3):  # faces normal to axis i
        j, k = [a for a in range(3) if a != i]
        det = G[j][j] * G[k][k] - G[j][k] * G[j][k]
        for si in signs:
            bj = -(g[j] + G[i][j] * si)
            bk = -(g[k] + G[i][k] * si)
            u = [None] * 3
            u[i] = si
            u[j] = clip((bj * G[k][k] - bk * G[j][k]) / det)
            u[k] = clip((bk * G[j][j] - bj * G[j][k]) / det)
            vals.append(f(tuple(u)))
    # interior: the unconstrained minimiser is the ellipsoid's centre, u = -C_AB^T centre
    u_in = tuple(-(dcm_AB[0][i] * centre[0] + dcm_AB[1][i] * centre[1] + dcm_AB[2][i] * centre[2]) for i in range(3))
    inside = (jnp.abs(u_in[0]) <= half) & (jnp.abs(u_in[1]) <= half) & (jnp.abs(u_in[2]) <= half)
    out = vals[0]
    for v in vals[1:]:
        out = jnp.minimum(out, v)
    return jnp.where(inside, jnp.zeros_like(out), out)


def box_min_level(axes_m, centre_A, dcm_AB, half_m):
    """f_min = min over the box {centre_A + dcm_AB u : |u_i| <= half_m} of sum_i (p_i / axes_i)^2.

    Exact (enumeration of the box's 27 faces; see the module docstring and :func:`box_min_level_c`).
    ``axes_m`` (..., 3) the ellipsoid's semi-axes [m], ``centre_A`` (..., 3) the box centre in the
    ellipsoid's principal frame [m], ``dcm_AB`` (..., 3, 3) the box's axes as columns, ``half_m`` the
    half side [m]. Returns f_min (dimensionless; <= 1 means the box touches or enters the ellipsoid).
    """
    rows = tuple(tuple(dcm_AB[..., r, i] for i in range(3)) for r in range(3))
    return box_min_level_c(
        tuple(axes_m[..., i] for i in range(3)), tuple(centre_A[..., i] for i in range(3)), rows, half_m
    )


def hull_level_c(axes, r, dcm_AB, r_com, side_m):
    """Component form of :func:`hull_level`."""
    centre = tuple(
        r[i] - (dcm_AB[i][0] * r_com[0] + dcm_AB[i][1] * r_com[1] + dcm_AB[i][2] * r_com[2]) for i in range(3)
    )
    return box_min_level_c(axes, centre, dcm_AB, 0.5 * side_m)


def hull_level(axes_m, r_A, dcm_AB, r_com_B, side_m):
    """f_min of the spacecraft's hull (cube of side ``side_m`` [m]) against the ellipsoid ``axes_m``;
    contact iff the value is <= 1. ``r_A`` centre of mass [m], ``dcm_AB`` body axes in A,
    ``r_com_B`` centre-of-mass offset from the cube centre [m]. The cube's centre is
    o_A = r_A - C_AB r_com_B."""
    u = lambda a: tuple(a[..., i] for i in range(3))  # noqa: E731
    rows = tuple(tuple(dcm_AB[..., r, i] for i in range(3)) for r in range(3))
    return hull_level_c(u(axes_m), u(r_A), rows, u(r_com_B), side_m)


def clearance_lower_bound_m(axes_m, level):
    """A lower bound on the Euclidean distance [m] from the hull to the surface given f_min > 1:
    |p - q| >= min(axes) (sqrt(f_min) - 1) for every hull point p and surface point q (D^-1 shrinks
    distances by at most 1/min(axes), and |D^-1 q| <= 1 inside)."""
    return jnp.min(axes_m, axis=-1) * (jnp.sqrt(jnp.maximum(level, 0.0)) - 1.0)
