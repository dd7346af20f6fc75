"""Unit quaternions, scalar first, Hamilton product.

Convention: the attitude of frame B relative to frame N is ``q_BN`` with
``dcm_NB = to_dcm(q_BN)`` mapping B-frame components to N-frame components (v_N = dcm_NB v_B), and
kinematics ``dq_BN/dt = 1/2 q_BN (x) [0, w_B]`` with ``w_B`` the angular velocity of B relative to N
in B components (the paper's Eq. ``eq:diffeqom``).
"""

import jax.numpy as jnp


def multiply(p, q):
    """Hamilton product p (x) q, shapes (..., 4)."""
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return jnp.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def conjugate(q):
    """Conjugate (the inverse for a unit quaternion)."""
    return q * jnp.asarray([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def normalize(q):
    """q / |q|."""
    return q / jnp.sqrt(jnp.sum(q * q, axis=-1, keepdims=True))


def derivative(q, w):
    """dq/dt = 1/2 q (x) [0, w]  [1/s], w the body rate [rad/s] in the frame that q rotates to N."""
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    wx, wy, wz = w[..., 0], w[..., 1], w[..., 2]
    return 0.5 * jnp.stack(
        [
            -qx * wx - qy * wy - qz * wz,
            qw * wx - qz * wy + qy * wz,
            qz * wx + qw * wy - qx * wz,
            -qy * wx + qx * wy + qw * wz,
        ],
        axis=-1,
    )


def to_dcm(q):
    """Rotation matrix R(q) (..., 3, 3): for q = q_BN it is dcm_NB (B components -> N components)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return jnp.stack(
        [
            jnp.stack([1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)], axis=-1),
            jnp.stack([2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)], axis=-1),
            jnp.stack([2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)], axis=-1),
        ],
        axis=-2,
    )


def from_dcm(m):
    """Quaternion (scalar >= 0) of a rotation matrix R (inverse of :func:`to_dcm`).

    Shepperd's method, branch-free: all four candidates are formed and the best-conditioned one
    (largest diagonal-derived component) is selected.
    """
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    tr = m00 + m11 + m22
    cand = jnp.stack([tr, m00, m11, m22], axis=-1)
    k = jnp.argmax(cand, axis=-1)
    # candidate 0: w largest
    w0 = 0.5 * jnp.sqrt(jnp.maximum(1 + tr, 1e-30))
    q0 = jnp.stack(
        [
            w0,
            (m[..., 2, 1] - m[..., 1, 2]) / (4 * w0),
            (m[..., 0, 2] - m[..., 2, 0]) / (4 * w0),
            (m[..., 1, 0] - m[..., 0, 1]) / (4 * w0),
        ],
        axis=-1,
    )
    x1 = 0.5 * jnp.sqrt(jnp.maximum(1 + m00 - m11 - m22, 1e-30))
    q1 = jnp.stack(
        [
            (m[..., 2, 1] - m[..., 1, 2]) / (4 * x1),
            x1,
            (m[..., 0, 1] + m[..., 1, 0]) / (4 * x1),
            (m[..., 0, 2] + m[..., 2, 0]) / (4 * x1),
        ],
        axis=-1,
    )
    y2 = 0.5 * jnp.sqrt(jnp.maximum(1 - m00 + m11 - m22, 1e-30))
    q2 = jnp.stack(
        [
            (m[..., 0, 2] - m[..., 2, 0]) / (4 * y2),
            (m[..., 0, 1] + m[..., 1, 0]) / (4 * y2),
            y2,
            (m[..., 1, 2] + m[..., 2, 1]) / (4 * y2),
        ],
        axis=-1,
    )
    z3 = 0.5 * jnp.sqrt(jnp.maximum(1 - m00 - m11 + m22, 1e-30))
    q3 = jnp.stack(
        [
            (m[..., 1, 0] - m[..., 0, 1]) / (4 * z3),
            (m[..., 0, 2] + m[..., 2, 0]) / (4 * z3),
            (m[..., 1, 2] + m[..., 2, 1]) / (4 * z3),
            z3,
        ],
        axis=-1,
    )
    q = jnp.select([k[..., None] == 0, k[..., None] == 1, k[..., None] == 2], [q0, q1, q2], q3)
    return q * jnp.where(q[..., :1] < 0, -1.0, 1.0).astype(q.dtype)
