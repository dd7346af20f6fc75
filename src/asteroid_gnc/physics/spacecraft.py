"""Thruster-controlled spacecraft: thruster geometry, force and torque, fuel flow, mass properties.

Fuel-flow model (the paper gives none; ours): the spacecraft is a uniform cube of side ``s`` whose
inertia about its centre of mass at the start is the paper's ``eq:inertia_tensor``,
J0 = m0/12 diag(h^2+d^2, w^2+d^2, w^2+h^2), with the centre of mass displaced by ``com0_B`` from the
geometric centre (Table 5). Fuel is drawn from a point feed at ``tank_B`` (body frame, from the
geometric centre): burning dm removes a point mass dm at ``tank_B``. With m0 - m burnt,

    s(m)   = m0 com0 - (m0 - m) tank                         (first mass moment about the centre)
    r_com  = s / m
    J_O(m) = J0 + m0 P(com0) - (m0 - m) P(tank)             (inertia about the geometric centre)
    J(m)   = J_O(m) - P(s)/m                                 (about the current centre of mass)

with P(x) = |x|^2 I - x x^T. Its rate dJ/dt = (dJ/dm) dm/dt enters Euler's equation as the paper's
-J_dot w term. Thrusters: each of the paper's Table 2 positions lies on a face of the cube and
pushes along that face's inward normal; the torque about the current centre of mass is
L = sum_i (p_i - r_com) x d_i T_i (Eq. Thruster_modelb). Mass flow dm/dt = -sum_i T_i/(Isp g_ref)
(Eq. EQOMc), counting a degraded thruster's reduced thrust (the failure scales the flow with it).
"""

import jax.numpy as jnp
import numpy as np

from . import vec

# Paper Table 2: body-frame thruster positions [m] (thruster 1..12)
PAPER_THRUSTER_POSITIONS_M = np.array(
    [
        [-1.0, 0.0, 0.4],
        [-1.0, 0.0, -0.4],
        [1.0, 0.0, 0.4],
        [1.0, 0.0, -0.4],
        [-0.4, -1.0, 0.0],
        [0.4, -1.0, 0.0],
        [-0.4, 1.0, 0.0],
        [0.4, 1.0, 0.0],
        [0.0, -0.4, -1.0],
        [0.0, 0.4, -1.0],
        [0.0, -0.4, 1.0],
        [0.0, 0.4, 1.0],
    ]
)


def inward_normals(positions_m) -> np.ndarray:
    """Unit thrust directions d_i: the inward normal of the face each thruster sits on.

    The face is the axis of largest |p| component; d = -sign(p_k) e_k.
    """
    p = np.asarray(positions_m, dtype=np.float64)
    k = np.argmax(np.abs(p), axis=1)
    d = np.zeros_like(p)
    d[np.arange(len(p)), k] = -np.sign(p[np.arange(len(p)), k])
    return d


def force_torque(thrust_N, directions, torque_arms, r_com_B):
    """Body-frame force F_B [N] and torque about the centre of mass L_B [N m] (Eqs. Thruster_model).

    L_B = sum_i (p_i - r_com) x d_i T_i = sum_i (p_i x d_i) T_i - r_com x F_B.
    thrust_N (..., k) actual thrust per thruster; directions d_i and torque_arms p_i x d_i (k, 3)
    [-, m]; r_com_B (..., 3) [m].
    """
    F_B = jnp.sum(thrust_N[..., :, None] * directions, axis=-2)
    L_geo = jnp.sum(thrust_N[..., :, None] * torque_arms, axis=-2)
    return F_B, L_geo - vec.cross(r_com_B, F_B)


def mass_properties(m, m0, com0_B, tank_B, side_m):
    """Centre of mass r_com_B [m], inertia J [kg m^2] about it, and dJ/dm [m^2] at mass m [kg]."""
    dt = m.dtype
    P = vec.parallel_axis
    burnt = m0 - m
    s = m0[..., None] * com0_B - burnt[..., None] * tank_B
    r_com = s / m[..., None]
    eye = jnp.eye(3, dtype=dt)
    j0 = (m0 * side_m**2 / 6.0)[..., None, None] * eye
    j_o = j0 + m0[..., None, None] * P(com0_B) - burnt[..., None, None] * P(tank_B)
    J = j_o - P(s) / m[..., None, None]
    # d/dm: dJ_O/dm = P(tank); d(P(s)/m)/dm = (2 (s.tank) I - tank s^T - s tank^T)/m - P(s)/m^2
    ds_dP = 2.0 * vec.dot(s, tank_B)[..., None, None] * eye - vec.outer(tank_B, s) - vec.outer(s, tank_B)
    dJ_dm = P(tank_B) - ds_dP / m[..., None, None] + P(s) / (m * m)[..., None, None]
    return r_com, J, dJ_dm
