"""Component form of the hot-path algebra: vectors are tuples of 3 arrays, quaternions tuples of 4,
symmetric 3x3 matrices tuples (xx, yy, zz, xy, xz, yz), general 3x3 matrices tuples of 3 row tuples.

Under ``vmap`` every component becomes a contiguous (N,) array and every operation is element-wise,
so XLA fuses a whole RK4 step into a few vectorized loops. (The same algebra on (N, 3) arrays with
``stack``/``sum`` ran about 4x slower on the CPU: see bench/env_throughput.py.)
"""

from __future__ import annotations


def unstack(a, n=None):
    """(..., n) array -> tuple of n (...) arrays."""
    n = a.shape[-1] if n is None else n
    return tuple(a[..., i] for i in range(n))


def sub(a, b):
    """a - b."""
    return tuple(x - y for x, y in zip(a, b))


def scale(s, a):
    """s a (s a scalar)."""
    return tuple(s * x for x in a)


def dot(a, b):
    """a . b."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b):
    """a x b."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def dcm(q):
    """Rows of R(q) (B -> N for q = q_BN), scalar-first quaternion."""
    w, x, y, z = q
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return (
        (1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)),
        (2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)),
        (2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)),
    )


def mv(m, v):
    """m @ v."""
    return tuple(r[0] * v[0] + r[1] * v[1] + r[2] * v[2] for r in m)


def mtv(m, v):
    """m^T @ v."""
    return tuple(m[0][j] * v[0] + m[1][j] * v[1] + m[2][j] * v[2] for j in range(3))


def quat_derivative(q, w):
    """1/2 q (x) [0, w]."""
    qw, qx, qy, qz = q
    wx, wy, wz = w
    return (
        -0.5 * (qx * wx + qy * wy + qz * wz),
        0.5 * (qw * wx - qz * wy + qy * wz),
        0.5 * (qz * wx + qw * wy - qx * wz),
        0.5 * (-qy * wx + qx * wy + qw * wz),
    )


def sym_mv(S, v):
    """Symmetric matrix (xx, yy, zz, xy, xz, yz) times v."""
    xx, yy, zz, xy, xz, yz = S
    return (xx * v[0] + xy * v[1] + xz * v[2], xy * v[0] + yy * v[1] + yz * v[2], xz * v[0] + yz * v[1] + zz * v[2])


def sym_solve(S, b):
    """S^-1 b for a symmetric positive-definite 3x3 S, by cofactors."""
    xx, yy, zz, xy, xz, yz = S
    A = yy * zz - yz * yz
    B = xz * yz - xy * zz
    C = xy * yz - xz * yy
    D = xx * zz - xz * xz
    E = xy * xz - xx * yz
    F = xx * yy - xy * xy
    inv_det = 1.0 / (xx * A + xy * B + xz * C)
    return (
        (A * b[0] + B * b[1] + C * b[2]) * inv_det,
        (B * b[0] + D * b[1] + E * b[2]) * inv_det,
        (C * b[0] + E * b[1] + F * b[2]) * inv_det,
    )


def sym_parallel_axis(r):
    """P(r) = |r|^2 I - r r^T as (xx, yy, zz, xy, xz, yz)."""
    x, y, z = r
    return (y * y + z * z, x * x + z * z, x * x + y * y, -x * y, -x * z, -y * z)
