"""Small 3-vector / 3x3 helpers written component-wise so XLA fuses them on the CPU.

``jnp.cross`` and ``@`` on (..., 3) arrays lower to gathers and batched dots that do not fuse
with the surrounding element-wise code; these spelled-out forms do.
"""

import jax.numpy as jnp


def cross(a, b):
    """Cross product a x b over the last axis (size 3)."""
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return jnp.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)


def dot(a, b):
    """Dot product over the last axis."""
    return jnp.sum(a * b, axis=-1)


def norm(a):
    """Euclidean norm over the last axis."""
    return jnp.sqrt(jnp.sum(a * a, axis=-1))


def matvec(m, v):
    """(..., 3, 3) @ (..., 3) -> (..., 3)."""
    return jnp.sum(m * v[..., None, :], axis=-1)


def matTvec(m, v):
    """(..., 3, 3)^T @ (..., 3) -> (..., 3)."""
    return jnp.sum(m * v[..., :, None], axis=-2)


def outer(a, b):
    """Outer product a b^T."""
    return a[..., :, None] * b[..., None, :]


def eye3_like(x):
    """3x3 identity with the dtype of ``x``."""
    return jnp.eye(3, dtype=x.dtype)


def parallel_axis(r, dtype=None):
    """P(r) = |r|^2 I - r r^T, the inertia [m^2] of a unit point mass at r about the origin."""
    r2 = dot(r, r)
    return r2[..., None, None] * jnp.eye(3, dtype=r.dtype) - outer(r, r)


def inv3(m):
    """Inverse of a (..., 3, 3) matrix by the adjugate (exact up to rounding, fuses well)."""
    a, b, c = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    d, e, f = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    g, h, i = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    A = e * i - f * h
    B = -(d * i - f * g)
    C = d * h - e * g
    det = a * A + b * B + c * C
    adj = jnp.stack(
        [
            jnp.stack([A, -(b * i - c * h), b * f - c * e], axis=-1),
            jnp.stack([B, a * i - c * g, -(a * f - c * d)], axis=-1),
            jnp.stack([C, -(a * h - b * g), a * e - b * d], axis=-1),
        ],
        axis=-2,
    )
    return adj / det[..., None, None]
