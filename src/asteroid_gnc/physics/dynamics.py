"""Equations of motion of the spacecraft near a tumbling asteroid, and the RK4 integrator.

State (per episode), SI units:

* ``r_A``, ``v_A``: spacecraft centre-of-mass position and velocity in the rotating asteroid frame A
  [m, m/s] (velocity relative to A, A components).
* ``q_BN``, ``w_B``: spacecraft attitude (B relative to N) and body rate [rad/s] in B.
* ``m``: spacecraft mass [kg].
* ``q_AN``, ``w_A``: asteroid attitude and angular velocity [rad/s] in A.

Translational motion in A (the paper's Eq. EQOMb plus the Euler term it omits):

    dv_A/dt = C_AN C_NB F_B/m + C_AN a_srp_N + g_A(r_A) - 2 w x v - w x (w x r) - dw/dt x r,

attitude by quaternion kinematics and Euler's equation with the paper's J_dot term
(Eq. EulerRot):  J dw_B/dt = -w_B x J w_B - J_dot w_B + L_B,  mass by Eq. EQOMc, the asteroid rate
by :mod:`.asteroid`. Classical RK4 with a fixed step; thrust held constant over the step; every
term (gravity, mass properties) is evaluated at every RK4 stage (no freezing).

The hot path is written in component form (:mod:`.components`) for XLA fusion; the public
functions take and return the array-valued :class:`PhysState`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import asteroid, contact, gravity, mesh, mesh_grid, polyhedron, spacecraft
from . import components as C


class PhysState(NamedTuple):
    r_A: jax.Array  # (3,) [m]
    v_A: jax.Array  # (3,) [m/s]
    q_BN: jax.Array  # (4,)
    w_B: jax.Array  # (3,) [rad/s]
    m: jax.Array  # () [kg]
    q_AN: jax.Array  # (4,)
    w_A: jax.Array  # (3,) [rad/s]


class PhysParams(NamedTuple):
    """Per-episode physical parameters (a pytree; vmap over a batch of episodes)."""

    axes_m: jax.Array  # (3,) asteroid semi-axes (a, b, c) [m]
    mu: jax.Array  # () G M [m^3/s^2]
    j_ast: jax.Array  # (3,) asteroid principal moments per unit mass [m^2]
    omega0: jax.Array  # () spin rate [rad/s] (paper spin model)
    nutation: jax.Array  # () [rad] (paper spin model)
    phase: jax.Array  # () [rad] (paper spin model)
    srp_N: jax.Array  # (3,) SRP acceleration, inertial [m/s^2]
    m0: jax.Array  # () initial spacecraft mass [kg]
    com0_B: jax.Array  # (3,) initial centre of mass from the cube centre [m]
    thrust_max_N: jax.Array  # (k,) available thrust per thruster (failure applied) [N]
    shape_index: jax.Array  # () int32: the body of the model's mesh bank (0 for the ellipsoid)
    shape_scale: jax.Array  # () mesh body: its size s, the bank body's unit length [m] (1 for the ellipsoid)


@dataclass(frozen=True)
class Model:
    """Static (non-randomized) part of the model; hashable, closed over by jitted functions."""

    positions_m: tuple  # (k, 3) thruster positions [m]
    side_m: float
    tank_m: tuple  # (3,) fuel feed point [m]
    isp_g0: float  # Isp * g_ref [m/s]
    gravity: str  # "prolate", "general", "point_mass", "polyhedron" (a mesh body) or "grid" (its surrogate)
    spin_model: str  # "torque_free" or "paper"
    mesh: mesh.MeshBank | None = None  # the mesh bodies (asteroid.shape), None for the ellipsoid
    grid: mesh_grid.FieldGrid | None = None  # asteroid.mesh_field = "grid": the bodies' surrogate fields

    @property
    def directions(self) -> np.ndarray:
        return spacecraft.inward_normals(np.asarray(self.positions_m))

    @property
    def torque_arms(self) -> np.ndarray:
        """p_i x d_i [m]: torque per newton of each thruster about the cube centre."""
        return np.cross(np.asarray(self.positions_m), self.directions)

    @classmethod
    def from_config(cls, cfg) -> Model:
        a = cfg.asteroid
        g = "point_mass" if a.gravity_model == "point_mass" else ("prolate" if a.prolate else "general")
        bank = mesh.bank_for(a.shape, a.irregular_key() if a.shape == "irregular" else ()) if a.mesh else None
        grid = None
        if bank is not None and a.mesh_field == "grid":
            grid = mesh_grid.grid_for(bank, tuple(a.mesh_grid_shape))
        if bank is not None and g != "point_mass":
            g = "grid" if grid is not None else "polyhedron"
        sc = cfg.spacecraft
        return cls(
            positions_m=tuple(map(tuple, sc.thruster_positions_m)),
            side_m=float(sc.side_m),
            tank_m=tuple(float(v) for v in sc.tank_position_m),
            isp_g0=float(sc.isp_s * sc.g_ref_ms2),
            gravity=g,
            spin_model=a.spin_model,
            mesh=bank,
            grid=grid,
        )

    def mesh_body(self, p: PhysParams) -> jax.Array:
        """The episode's body's index in the mesh bank (int32 (); 0 for a one-body bank)."""
        return jnp.zeros((), jnp.int32) if self.mesh.size == 1 else p.shape_index

    def mesh_tables(self, p: PhysParams, dtype) -> polyhedron.Polyhedron:
        """The episode's body's :class:`.polyhedron.Polyhedron` tables at unit size (a mesh model)."""
        tables = self.mesh.tables(dtype)
        if self.mesh.size == 1:
            return jax.tree.map(lambda a: jnp.asarray(a[0]), tables)
        return jax.tree.map(lambda a: jnp.asarray(a)[p.shape_index], tables)


class _StepConst(NamedTuple):
    """Per-episode quantities constant over one RK4 step (component form)."""

    a2: jax.Array
    b2: jax.Array
    c2: jax.Array
    mu: jax.Array
    euler_k: tuple  # ((Jy-Jz)/Jx, (Jz-Jx)/Jy, (Jx-Jy)/Jz)
    j_ast: tuple
    omega0: jax.Array
    nutation: jax.Array
    phase: jax.Array
    srp_N: tuple
    m0: jax.Array
    s0: tuple  # m0 * com0 [kg m]
    J_O0: tuple  # inertia about the cube centre at m0 (sym 6) [kg m^2]
    F_B: tuple  # body force [N] (thrust held over the step)
    L_geo: tuple  # torque about the cube centre [N m]
    m_dot: jax.Array  # [kg/s]
    poly: polyhedron.Polyhedron | None = None  # mesh body: the body's tables at unit size
    scale: jax.Array | None = None  # mesh body: its size s [m]
    grho: jax.Array | None = None  # mesh body: G rho = mu / (s^3 vol) [1/s^2]
    body: jax.Array | None = None  # mesh body: its index in the bank


def _step_const(model: Model, p: PhysParams, thrust_N) -> _StepConst:
    ax = C.unstack(p.axes_m)
    ja = C.unstack(p.j_ast)
    T = C.unstack(thrust_N)
    dirs, arms = model.directions, model.torque_arms
    zero = jnp.zeros_like(p.m0)
    F_B = tuple(sum((float(dirs[i, j]) * T[i] for i in range(len(T)) if dirs[i, j] != 0), zero) for j in range(3))
    L_geo = tuple(sum((float(arms[i, j]) * T[i] for i in range(len(T)) if arms[i, j] != 0), zero) for j in range(3))
    com0 = C.unstack(p.com0_B)
    j0 = p.m0 * model.side_m**2 / 6.0  # paper Eq. inertia_tensor for a cube: m/12 (s^2 + s^2)
    P0 = C.sym_parallel_axis(com0)
    J_O0 = tuple((j0 if i < 3 else 0.0) + p.m0 * P0[i] for i in range(6))
    poly = scale = grho = body = None
    if model.mesh is not None:
        dt = jnp.result_type(p.mu)
        body = model.mesh_body(p)
        poly = None if model.gravity == "grid" else model.mesh_tables(p, dt)
        scale = p.shape_scale
        vol = jnp.asarray(model.mesh.volume, dt)[p.shape_index]
        grho = p.mu / (vol * scale**3)
    return _StepConst(
        a2=ax[0] ** 2,
        b2=ax[1] ** 2,
        c2=ax[2] ** 2,
        mu=p.mu,
        euler_k=((ja[1] - ja[2]) / ja[0], (ja[2] - ja[0]) / ja[1], (ja[0] - ja[1]) / ja[2]),
        j_ast=ja,
        omega0=p.omega0,
        nutation=p.nutation,
        phase=p.phase,
        srp_N=C.unstack(p.srp_N),
        m0=p.m0,
        s0=C.scale(p.m0, com0),
        J_O0=J_O0,
        F_B=F_B,
        L_geo=L_geo,
        m_dot=-sum(T) / model.isp_g0,
        poly=poly,
        scale=scale,
        grho=grho,
        body=body,
    )


def _gravity_c(model: Model, k: _StepConst, r):
    if model.gravity == "point_mass":
        return gravity.point_mass_components(*r, k.mu)
    if model.gravity == "prolate":
        return gravity.prolate_components(*r, k.a2, k.c2, k.mu)
    if model.gravity == "polyhedron":  # g(s V, r) = s g(V, r / s) (Werner & Scheeres, module polyhedron)
        ru = jnp.stack(r, axis=-1).reshape(-1, 3) / jnp.reshape(k.scale, (-1, 1))
        ev, _, fv, _, _ = polyhedron._block_terms(k.poly, ru)  # (3, B) each
        g = tuple((-k.grho * k.scale) * (ev[i] - fv[i]) for i in range(3))
        return tuple(c.reshape(jnp.shape(r[0])) for c in g)
    if model.gravity == "grid":  # the surrogate (module mesh_grid), scaled as the exact model
        ru = jnp.stack(r, axis=-1).reshape(-1, 3) / jnp.reshape(k.scale, (-1, 1))
        body = jnp.broadcast_to(jnp.reshape(k.body, (-1,)), (ru.shape[0],))
        g1 = jax.vmap(lambda b, x: mesh_grid.acceleration_unit(model.grid, b, x))(body, ru)  # (B, 3)
        f = jnp.reshape(k.grho * k.scale, (-1, 1))
        return tuple((f[:, 0] * g1[:, i]).reshape(jnp.shape(r[0])) for i in range(3))
    return gravity.general_components(*r, k.a2, k.b2, k.c2, k.mu)


def _asteroid_rate_c(model: Model, k: _StepConst, t, w):
    if model.spin_model == "paper":
        wv, dwv = asteroid.paper_rate(t, k.omega0, k.nutation, k.phase, jnp.stack(k.j_ast, axis=-1))
        return C.unstack(wv), C.unstack(dwv)
    kx, ky, kz = k.euler_k
    return w, (kx * w[1] * w[2], ky * w[2] * w[0], kz * w[0] * w[1])


def _mass_properties_c(model: Model, k: _StepConst, m):
    """(r_com, J, dJ/dm) at mass m, component form; see :mod:`.spacecraft` for the model."""
    tank = model.tank_m
    burnt = k.m0 - m
    s = tuple(k.s0[i] - burnt * tank[i] for i in range(3))
    inv_m = 1.0 / m
    Pt = C.sym_parallel_axis(tank)
    Ps = C.sym_parallel_axis(s)
    J = tuple(k.J_O0[i] - burnt * Pt[i] - Ps[i] * inv_m for i in range(6))
    st = C.dot(s, tank)
    # d/dm [P(s)/m] with ds/dm = tank: (2 (s.t) I - t s^T - s t^T)/m - P(s)/m^2
    dP = (
        2 * st - 2 * s[0] * tank[0],
        2 * st - 2 * s[1] * tank[1],
        2 * st - 2 * s[2] * tank[2],
        -(tank[0] * s[1] + s[0] * tank[1]),
        -(tank[0] * s[2] + s[0] * tank[2]),
        -(tank[1] * s[2] + s[1] * tank[2]),
    )
    dJ = tuple(Pt[i] - dP[i] * inv_m + Ps[i] * inv_m * inv_m for i in range(6))
    return C.scale(inv_m, s), J, dJ


def rotating_frame_terms_c(w, dw, r, v):
    """(w x v, w x (w x r), dw x r) in component form: the Coriolis, centrifugal and Euler terms of the
    acceleration in a frame turning at w with dw = dw/dt, a_A = ... - 2 w x v - w x (w x r) - dw x r."""
    return C.cross(w, v), C.cross(w, C.cross(w, r)), C.cross(dw, r)


def rotating_frame_terms(w, dw, r, v):
    """Array form (..., 3) of :func:`rotating_frame_terms_c`."""
    return tuple(jnp.stack(t, -1) for t in rotating_frame_terms_c(*(C.unstack(a, 3) for a in (w, dw, r, v))))


def _deriv_c(model: Model, k: _StepConst, t, x):
    """Component-form derivative; x = (r, v, q_BN, w_B, m, q_AN, w_A) as tuples."""
    r, v, qb, wb, m, qa, wa_state = x
    wa, dwa = _asteroid_rate_c(model, k, t, wa_state)
    C_NA = C.dcm(qa)
    C_NB = C.dcm(qb)
    F_A = C.mtv(C_NA, C.mv(C_NB, k.F_B))
    srp_A = C.mtv(C_NA, k.srp_N)
    g = _gravity_c(model, k, r)
    inv_m = 1.0 / m
    cor, cen, eul = rotating_frame_terms_c(wa, dwa, r, v)
    a = tuple(F_A[i] * inv_m + srp_A[i] + g[i] - 2.0 * cor[i] - cen[i] - eul[i] for i in range(3))
    r_com, J, dJ = _mass_properties_c(model, k, m)
    L = C.sub(k.L_geo, C.cross(r_com, k.F_B))
    h = C.sym_mv(J, wb)
    jdw = C.sym_mv(dJ, wb)
    rhs = tuple(-c - k.m_dot * jd + l for c, jd, l in zip(C.cross(wb, h), jdw, L))
    dwb = C.sym_solve(J, rhs)
    return (v, a, C.quat_derivative(qb, wb), dwb, k.m_dot, C.quat_derivative(qa, wa), dwa)


def _to_c(x: PhysState):
    return (
        C.unstack(x.r_A),
        C.unstack(x.v_A),
        C.unstack(x.q_BN),
        C.unstack(x.w_B),
        x.m,
        C.unstack(x.q_AN),
        C.unstack(x.w_A),
    )


def _from_c(xc) -> PhysState:
    r, v, qb, wb, m, qa, wa = xc
    st = lambda t: jnp.stack(t, axis=-1)  # noqa: E731
    return PhysState(st(r), st(v), st(qb), st(wb), m, st(qa), st(wa))


def _normalize_q(q):
    n = 1.0 / jnp.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return tuple(c * n for c in q)


_RK4_C = (0.0, 0.5, 0.5, 1.0)  # stage times (fractions of dt)
_RK4_W = (1.0, 2.0, 2.0, 1.0)  # stage weights (/6)
_RK4_A = (0.5, 0.5, 1.0, 0.0)  # offset of the next stage's state (fraction of dt)


def _rk4_c(model, k, t, xc, dt_s):
    """One classical RK4 step, the four stages in a ``lax.scan`` so the (large) derivative is
    compiled once: unrolled, XLA's CPU fusion duplicated the multiply-used stage expressions,
    which made compilation take minutes."""
    coef = jnp.asarray([_RK4_C, _RK4_W, _RK4_A], dtype=jnp.result_type(xc[4])).T

    def stage(carry, cw):
        xs, acc = carry
        kk = _deriv_c(model, k, t + cw[0] * dt_s, xs)
        acc = jax.tree.map(lambda a, d: a + cw[1] * d, acc, kk)
        xs = jax.tree.map(lambda x0, d: x0 + (cw[2] * dt_s) * d, xc, kk)
        return (xs, acc), None

    zeros = jax.tree.map(jnp.zeros_like, xc)
    (_, acc), _ = jax.lax.scan(stage, (xc, zeros), coef)
    r, v, qb, wb, m, qa, wa = jax.tree.map(lambda x0, a: x0 + (dt_s / 6.0) * a, xc, acc)
    return (r, v, _normalize_q(qb), wb, m, _normalize_q(qa), wa)


def gravity_A(model: Model, params: PhysParams, r_A):
    """Gravitational acceleration [m/s^2] at r_A (..., 3) for the model's field (array form)."""
    k = _step_const(model, params, jnp.zeros_like(params.thrust_max_N))
    return jnp.stack(_gravity_c(model, k, C.unstack(r_A)), axis=-1)


def asteroid_rate(model: Model, params: PhysParams, t, w_A):
    """(w_A, dw_A/dt) [rad/s, rad/s^2] for the model's spin model (array form)."""
    k = _step_const(model, params, jnp.zeros_like(params.thrust_max_N))
    w, dw = _asteroid_rate_c(model, k, t, C.unstack(w_A))
    return jnp.stack(w, axis=-1), jnp.stack(dw, axis=-1)


def com_offset_B(model: Model, params: PhysParams, m):
    """Centre-of-mass offset from the cube's geometric centre [m], body frame, at mass m [kg]:
    r_com = (m0 com0 - (m0 - m) tank) / m (the fuel-flow model of :mod:`.spacecraft`)."""
    burnt = params.m0 - m
    return (params.m0 * params.com0_B - burnt[..., None] * jnp.asarray(model.tank_m, params.com0_B.dtype)) / m[
        ..., None
    ]


def _dcm_AB_c(q_BN, q_AN):
    """C_AB = C_NA^T C_NB (the body axes in A, as columns), component form: 3 row tuples."""
    C_NA, C_NB = C.dcm(q_AN), C.dcm(q_BN)
    return tuple(
        tuple(C_NA[0][i] * C_NB[0][j] + C_NA[1][i] * C_NB[1][j] + C_NA[2][i] * C_NB[2][j] for j in range(3))
        for i in range(3)
    )


def hull_level_c(model: Model, params: PhysParams, r, q_BN, q_AN, m):
    """Component form of :func:`hull_level` (r, quaternions as tuples; m an array)."""
    dcm_AB = _dcm_AB_c(q_BN, q_AN)
    burnt = params.m0 - m
    inv_m = 1.0 / m
    r_com = tuple((params.m0 * params.com0_B[..., i] - burnt * model.tank_m[i]) * inv_m for i in range(3))
    return contact.hull_level_c(C.unstack(params.axes_m), r, dcm_AB, r_com, model.side_m)


def hull_touches_c(model: Model, params: PhysParams, r, q_BN, q_AN, m):
    """True where the hull touches the asteroid (component form, as :func:`hull_level_c`): the
    ellipsoid's ``f_min <= 1`` (:mod:`.contact`), or, for a mesh body, a face meeting the cube or the
    cube's centre inside the body (:func:`.mesh.box_touches_mesh`)."""
    if model.mesh is None:
        return hull_level_c(model, params, r, q_BN, q_AN, m) <= 1.0
    dcm_AB = jnp.stack([jnp.stack(row) for row in _dcm_AB_c(q_BN, q_AN)])
    r_com = com_offset_B(model, params, m)
    centre = jnp.stack(r) - dcm_AB @ r_com
    s = params.shape_scale
    if model.grid is not None:  # the surrogate's surface (module mesh_grid)
        body = model.mesh_body(params)
        return mesh_grid.box_touches_surface(model.grid, body, centre / s, dcm_AB, 0.5 * model.side_m / s)
    poly = model.mesh_tables(params, jnp.result_type(params.mu))
    tri = jnp.moveaxis(poly.face_v, 0, 1)  # (F, 3, 3) at unit size
    dt = poly.face_n.dtype
    i = 0 if model.mesh.size == 1 else params.shape_index
    spheres = (jnp.asarray(model.mesh.face_centre, dt)[i], jnp.asarray(model.mesh.face_radius, dt)[i])
    # in units of the body's size: the cube's half side is (side / 2) / s
    return mesh.box_touches_mesh(tri, poly, centre / s, dcm_AB, 0.5 * model.side_m / s, spheres=spheres)


def hull_touches(model: Model, params: PhysParams, r_A, q_BN, q_AN, m):
    """Array form of :func:`hull_touches_c` (r_A (3,), quaternions (4,), m ())."""
    return hull_touches_c(model, params, C.unstack(r_A), C.unstack(q_BN), C.unstack(q_AN), m)


def hull_level(model: Model, params: PhysParams, r_A, q_BN, q_AN, m):
    """f_min of the hull against the asteroid (:func:`.contact.hull_level`): the spacecraft's cube of
    side ``model.side_m`` at attitude q_BN, centre of mass r_A [m] in A, asteroid attitude q_AN, mass
    m [kg]. The hull touches the surface iff the value is <= 1."""
    return hull_level_c(model, params, C.unstack(r_A), C.unstack(q_BN), C.unstack(q_AN), m)


def rk4_step(model: Model, params: PhysParams, t, x: PhysState, thrust_N, dt_s) -> PhysState:
    """One classical RK4 step of ``dt_s`` [s] with thrust held; quaternions renormalized after it."""
    return _from_c(_rk4_c(model, _step_const(model, params, thrust_N), t, _to_c(x), dt_s))


def rk4_steps(model: Model, params: PhysParams, t, x: PhysState, thrust_N, dt_s, n: int, stop=None):
    """``n`` RK4 steps (unrolled) with thrust held; returns (t, x, code).

    ``stop(x_components)`` (optional) -> a bool or an int32 reason code (0: go on): the state freezes at
    the first step after which it is non-zero, and ``code`` is that step's value (int32; 0 if it never
    stopped), so the caller knows why without recomputing the condition.
    """
    k = _step_const(model, params, thrust_N)
    xc = _to_c(x)

    def body(carry, _):
        t, xc, code = carry
        xn = _rk4_c(model, k, t, xc, dt_s)
        if stop is None:
            return (t + dt_s, xn, code), None
        stopped = code != 0
        xc = jax.tree.map(lambda a, b: jnp.where(stopped, a, b), xc, xn)
        t = jnp.where(stopped, t, t + dt_s)
        code = jnp.where(stopped, code, jnp.asarray(stop(xc)).astype(jnp.int32))
        return (t, xc, code), None

    code = jnp.zeros(jnp.shape(t), jnp.int32)
    (t, xc, code), _ = jax.lax.scan(body, (t, xc, code), None, length=n)
    return t, _from_c(xc), code
