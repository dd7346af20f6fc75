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


def parallel_axis(r):
    """P(r) = |r|^2 I - r r^T, the inertia [m^2] of a unit point mass at r about the origin."""
    r2 = dot(r, r)
    return r2[..., None, None] * jnp.eye(3, dtype=r.dtype) - outer(r, r)
