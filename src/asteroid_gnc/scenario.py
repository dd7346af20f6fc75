"""Randomization of episodes: asteroid, landing site, spacecraft, failures, sensor biases, and the
initial state (paper Tables 3-5). Every function is pure and jittable; vmap over keys for a batch.

Conventions we fixed where the paper is silent (see docs/physics.md):

* The inertial frame N coincides with the asteroid frame A at t = 0 (q_AN = 1); the spin phase and the
  random SRP direction make this no loss of generality.
* The landing site is uniform over the ellipsoid's *surface* (rejection from a uniform direction with
  acceptance proportional to the surface-area element; 16 candidates, the last one kept if all are
  rejected: probability < 1e-10 for a/c <= 2).
* Cone angles (offset, heading error, attitude error) are drawn uniformly in angle, about the nominal
  direction, with a uniform azimuth (the paper's recipe); the roll about the boresight is uniform.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .config import EnvConfig
from .physics import asteroid, gravity, mesh, vec
from .physics import quaternion as quat
from .physics.dynamics import PhysParams, PhysState

_N_SITE_CANDIDATES = 16


class EpisodeParams(NamedTuple):
    """Everything drawn once per episode (a pytree)."""

    phys: PhysParams
    w_A0: jax.Array  # (3,) initial asteroid rate [rad/s] in A
    site_A: jax.Array  # (3,) landing site on the surface [m]
    normal_A: jax.Array  # (3,) outward unit surface normal at the site
    density: jax.Array  # () [kg/m^3] (informational; mu is what the physics uses)
    fail_index: jax.Array  # () int32, degraded thruster (0-based), -1 for none
    fail_scale: jax.Array  # () its thrust scale (1 for none)
    r_bias: jax.Array  # () range bias
    a_bias: jax.Array  # () angle bias
    q_bias: jax.Array  # (4,) attitude measurement bias
    w_bias: jax.Array  # (3,) rate measurement bias
    target_rel_A: jax.Array  # (3,) target relative to the beacon (site) in A [m]: 0 (site), d n_A (aim point)
    start_rel_A: jax.Array  # (3,) hover: the starting hovering point relative to the beacon in A [m] (else 0)
    arrive_axis_A: jax.Array  # (3,) unit normal of the arrival plane through the target, in A (aim point: n_A)
    att_err_A: jax.Array  # (3,) uploaded asteroid attitude error, rotation vector in A [rad]
    spin_err: jax.Array  # () uploaded spin-rate error, relative
    site_rejected: jax.Array  # () int32: mesh body: site candidates rejected as unreachable (0: ellipsoid)
    site_reachable: jax.Array  # () bool: mesh body: the site kept is reachable (physics.mesh; True: ellipsoid)


def box_muller(u_a: jax.Array, u_b: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Two independent N(0, 1) arrays from two U[0, 1) arrays (Box-Muller):
    sqrt(-2 ln(1 - u_a)) (cos 2 pi u_b, sin 2 pi u_b)."""
    rad = jnp.sqrt(-2.0 * jnp.log(1.0 - u_a))
    return rad * jnp.cos(2 * np.pi * u_b), rad * jnp.sin(2 * np.pi * u_b)


class UniformBlock:
    """Hands out slices of one block of U(0, 1) draws: one threefry call per function instead of one
    per variable, which keeps the compiled program (and its compile time) small."""

    def __init__(self, key, n, dtype):
        self.u = jax.random.uniform(key, (n,), dtype=dtype)
        self.i = 0

    def __call__(self, lo, hi, shape=()):
        k = int(np.prod(shape)) if shape else 1
        if self.i + k > self.u.shape[0]:
            raise RuntimeError("internal: uniform block too small")
        v = self.u[self.i : self.i + k].reshape(shape)
        self.i += k
        return lo + (hi - lo) * v

    def normal(self, shape: tuple[int, ...]) -> jax.Array:
        """Standard normal draws by Box-Muller from pairs of the block's uniforms."""
        k = int(np.prod(shape))
        m = (k + 1) // 2
        u1 = self(0.0, 1.0, (m,))
        u2 = self(0.0, 1.0, (m,))
        z = jnp.concatenate(box_muller(u1, u2))
        return z[:k].reshape(shape)


def unit_orthogonal(axis: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Two unit vectors (e1, e2) with (e1, e2, axis) right-handed orthonormal."""
    ex = jnp.asarray([1.0, 0.0, 0.0], dtype=axis.dtype)
    ey = jnp.asarray([0.0, 1.0, 0.0], dtype=axis.dtype)
    h = jnp.where(jnp.abs(axis[..., :1]) < 0.9, ex, ey)
    e1 = h - vec.dot(h, axis)[..., None] * axis
    e1 = e1 / vec.norm(e1)[..., None]
    return e1, vec.cross(axis, e1)


def cone_direction(axis: jax.Array, theta: jax.Array, phi: jax.Array) -> jax.Array:
    """Unit vector at angle ``theta`` [rad] from unit ``axis``, azimuth ``phi`` [rad] about it."""
    e1, e2 = unit_orthogonal(axis)
    return jnp.cos(theta)[..., None] * axis + jnp.sin(theta)[..., None] * (
        jnp.cos(phi)[..., None] * e1 + jnp.sin(phi)[..., None] * e2
    )


def surface_point_uniform(
    key: jax.Array | None, axes: jax.Array, U: UniformBlock | None = None
) -> tuple[jax.Array, jax.Array]:
    """A point uniform over the surface of the ellipsoid with semi-axes ``axes``, and its normal.

    ``U`` (optional): a :class:`UniformBlock` block to draw from instead of ``key``.
    """
    dt = axes.dtype
    U = U if U is not None else UniformBlock(key, _N_SITE_CANDIDATES * 4, dt)
    u = U.normal((_N_SITE_CANDIDATES, 3))
    u = u / vec.norm(u)[:, None]
    a, b, c = axes[0], axes[1], axes[2]
    # area element of x = (a u_x, b u_y, c u_z) relative to the unit sphere's
    g = jnp.sqrt((b * c * u[:, 0]) ** 2 + (a * c * u[:, 1]) ** 2 + (a * b * u[:, 2]) ** 2)
    g_max = jnp.max(jnp.stack([b * c, a * c, a * b]))
    accept = U(0.0, 1.0, (_N_SITE_CANDIDATES,)) * g_max <= g
    idx = jnp.where(jnp.any(accept), jnp.argmax(accept), _N_SITE_CANDIDATES - 1)
    p = u[idx] * axes
    n = p / axes**2
    return p, n / vec.norm(n)


def mesh_bank(cfg: EnvConfig) -> mesh.MeshBank:
    """The mesh bank of ``cfg.asteroid.shape`` (a mesh body)."""
    A = cfg.asteroid
    return mesh.bank_for(A.shape, A.irregular_key() if A.shape == "irregular" else ())


def mesh_faces_A(cfg: EnvConfig, params: EpisodeParams) -> jax.Array:
    """The episode's mesh body's faces (F, 3, 3) in A [m] (vertex k of face f at [f, k])."""
    bank = mesh_bank(cfg)
    dt = params.site_A.dtype
    verts = jnp.asarray(bank.vertices, dt)
    v = verts[0] if bank.size == 1 else verts[params.phys.shape_index]
    return v[jnp.asarray(bank.faces)] * params.phys.shape_scale


def _sample_mesh_body(U: UniformBlock, cfg: EnvConfig, dt):
    """(index, scale s [m], semi-extents (3,) [m], GM [m^3/s^2], J/M (3,) [m^2], density, site, normal,
    rejected, reachable) of a mesh body: a bank body drawn uniformly, its longest semi-extent
    s ~ U(``asteroid.shape_size_range_m``) (or a shape model's true size), its density from the
    config's range, a site by :func:`.physics.mesh.sample_site`."""
    A = cfg.asteroid
    bank = mesh_bank(cfg)
    idx = jnp.minimum(jnp.floor(U(0.0, bank.size)), bank.size - 1).astype(jnp.int32)
    pick = lambda a: jnp.asarray(a, dt)[idx]  # noqa: E731
    scale = pick(bank.unit_m) if A.shape_size_range_m is None else U(*A.shape_size_range_m)
    rho = U(*A.density_range_kgm3)
    mu = gravity.G_SI * rho * pick(bank.volume) * scale**3 if A.mu_range_m3s2 is None else U(*A.mu_range_m3s2)
    verts = jnp.asarray(bank.vertices, dt)[idx] * scale
    tri = verts[jnp.asarray(bank.faces)]
    site, normal, rejected, reachable = mesh.sample_site(
        U, tri, pick(bank.area), A.site_candidates, jnp.asarray(A.site_corridor_m, dt)
    )
    return (
        idx,
        scale,
        pick(bank.semi_extent) * scale,
        mu,
        pick(bank.j_per_mass) * scale**2,
        rho,
        site,
        normal,
        rejected,
        reachable,
    )


def sample_params(key: jax.Array, cfg: EnvConfig) -> EpisodeParams:
    """Draw one episode's asteroid, site, spacecraft, failure and sensor biases."""
    dt = jnp.dtype(cfg.sim.dtype)
    A, S, Z = cfg.asteroid, cfg.spacecraft, cfg.sensors
    if A.mesh:
        U = UniformBlock(key, 40 + 3 * A.site_candidates, dt)
        shape_idx, shape_scale, axes, mu, j_ast, rho, site, normal, site_rejected, site_reachable = _sample_mesh_body(
            U, cfg, dt
        )
    else:
        U = UniformBlock(key, 32 + 4 * _N_SITE_CANDIDATES, dt)
        c = U(*A.c_range_m)
        b = c if A.b_equals_c else U(c, A.b_max_m)
        a = U(b, A.a_max_m)
        axes = jnp.stack([a, b, c])
        rho = U(*A.density_range_kgm3)
        mu = gravity.ellipsoid_mu(axes, rho) if A.mu_range_m3s2 is None else U(*A.mu_range_m3s2)
        j_ast = asteroid.inertia_per_mass(axes)
        shape_idx, shape_scale = jnp.zeros((), jnp.int32), jnp.ones((), dt)
        site_rejected, site_reachable = jnp.zeros((), jnp.int32), jnp.ones((), bool)
    w0 = U(*A.spin_rate_range_rads)
    nut = jnp.deg2rad(U(*A.nutation_range_deg))
    phase = U(-np.pi, np.pi)
    if A.spin_model == "paper":
        w_A0, _ = asteroid.paper_rate(jnp.zeros((), dt), w0, nut, phase, j_ast)
    elif A.spin_axis == "short":  # principal-axis rotation about z, the axis of greatest inertia
        w_A0 = jnp.stack([jnp.zeros_like(w0), jnp.zeros_like(w0), w0])
    else:
        w_A0 = asteroid.initial_rate_torque_free(w0, nut, phase)
    srp = U(-A.srp_max_ms2, A.srp_max_ms2, (3,))
    if not A.mesh:
        site, normal = surface_point_uniform(None, axes, U)
    m0 = U(*S.mass_range_kg)
    com0 = U(-S.com_offset_max_m, S.com_offset_max_m, (3,))
    k = S.n_thrusters
    failed = U(0.0, 1.0) < S.failure_probability
    idx = jnp.minimum(jnp.floor(U(0.0, k)), k - 1).astype(jnp.int32)
    scale = U(*S.failure_scale_range)
    fail_index = jnp.where(failed, idx, -1).astype(jnp.int32)
    fail_scale = jnp.where(failed, scale, 1.0).astype(dt)
    thrust = jnp.full((k,), S.thrust_N, dtype=dt)
    thrust = jnp.where(jnp.arange(k) == fail_index, thrust * fail_scale, thrust)
    # the mothership's knowledge errors, from their own key: the draws above (and so every site-mode
    # episode) do not depend on them
    K = UniformBlock(jax.random.fold_in(key, 1), 6, dt)
    axis = K.normal((3,))
    axis = axis / jnp.maximum(vec.norm(axis), 1e-12)
    att_err = jnp.deg2rad(K(0.0, Z.asteroid_attitude_error_deg)) * axis
    spin_err = K(-Z.asteroid_spin_error_max, Z.asteroid_spin_error_max)
    d, mode = cfg.task.target_offset_m, cfg.task.target
    target_rel = d * normal if mode == "aim_point" else jnp.zeros(3, dt)
    start_rel, axis_arrive = jnp.zeros(3, dt), normal
    if mode == "hover":  # two hovering points, each within the cone about the site's normal
        H = UniformBlock(jax.random.fold_in(key, 2), 6, dt)
        cone = jnp.deg2rad(cfg.task.hover_cone_deg)
        pts = [
            H(*cfg.task.hover_height_range_m) * cone_direction(normal, H(0.0, 1.0) * cone, H(-np.pi, np.pi))
            for _ in range(2)
        ]
        start_rel, target_rel = pts
        gap = start_rel - target_rel
        axis_arrive = gap / jnp.maximum(vec.norm(gap), 1e-9)
    phys = PhysParams(
        axes_m=axes,
        mu=mu,
        j_ast=j_ast,
        omega0=w0,
        nutation=nut,
        phase=phase,
        srp_N=srp,
        m0=m0,
        com0_B=com0,
        thrust_max_N=thrust,
        shape_index=shape_idx,
        shape_scale=shape_scale,
    )
    return EpisodeParams(
        phys=phys,
        w_A0=w_A0,
        site_A=site,
        normal_A=normal,
        density=rho,
        fail_index=fail_index,
        fail_scale=fail_scale,
        r_bias=U(-Z.range_bias_max, Z.range_bias_max),
        a_bias=U(-Z.angle_bias_max, Z.angle_bias_max),
        q_bias=U(-Z.attitude_bias_max, Z.attitude_bias_max, (4,)),
        w_bias=U(-Z.rate_bias_max, Z.rate_bias_max, (3,)),
        target_rel_A=target_rel,
        start_rel_A=start_rel,
        arrive_axis_A=axis_arrive,
        att_err_A=att_err,
        spin_err=spin_err,
        site_rejected=site_rejected,
        site_reachable=site_reachable,
    )


def sample_initial_state(
    key: jax.Array | None, cfg: EnvConfig, params: EpisodeParams, U: UniformBlock | None = None
) -> PhysState:
    """Initial state at the start of the manoeuvre (before the open-loop burn), Table 3."""
    I = cfg.initial
    dt = params.site_A.dtype
    U = U if U is not None else UniformBlock(key, 12, dt)
    deg = lambda lo_hi: jnp.deg2rad(U(lo_hi[0], lo_hi[1]))  # noqa: E731
    azi = lambda: U(-np.pi, np.pi)  # noqa: E731
    r_at = params.normal_A if I.approach_axis == "normal" else params.site_A / vec.norm(params.site_A)
    theta, phi = deg(I.offset_angle_deg), azi()
    rng = U(*I.range_m)
    if cfg.asteroid.mesh:  # the first of 8 starts (azimuth turned by 45 deg, offset shrunk) that sees the target
        tri = mesh_faces_A(cfg, params)
        target = params.site_A + params.target_rel_A
        k = jnp.arange(8, dtype=dt)
        dirs = jax.vmap(lambda kk: cone_direction(r_at, theta * (1.0 - kk / 8.0), phi + kk * (np.pi / 4)))(k)
        clear = jax.lax.map(lambda u: ~mesh.segment_hits_mesh(tri, params.site_A + rng * u, target), dirs)
        r_ts = dirs[jnp.where(jnp.any(clear), jnp.argmax(clear), 7)]
    else:
        r_ts = cone_direction(r_at, theta, phi)
    r_A = params.site_A + rng * r_ts
    v_dir = cone_direction(-r_ts, deg(I.heading_error_deg), azi())
    v_A = U(*I.speed_ms) * v_dir
    if cfg.task.target == "hover":  # at rest at the first hovering point, facing the second
        r_A = params.site_A + params.start_rel_A
        v_A = jnp.zeros(3, dt)
        r_ts = params.arrive_axis_A  # from the target toward the start
    # attitude: body -Z within the attitude error of the line of sight (N = A at t = 0)
    boresight_N = cone_direction(-r_ts, deg(I.attitude_error_deg), azi())
    z_B = -boresight_N
    e1, e2 = unit_orthogonal(z_B)
    roll = azi()
    x_B = jnp.cos(roll) * e1 + jnp.sin(roll) * e2
    y_B = vec.cross(z_B, x_B)
    dcm_NB = jnp.stack([x_B, y_B, z_B], axis=-1)  # columns: body axes in N
    q_BN = quat.from_dcm(dcm_NB)
    w_B = U(-I.body_rate_max_rads, I.body_rate_max_rads, (3,))
    return PhysState(
        r_A=r_A,
        v_A=v_A,
        q_BN=q_BN,
        w_B=w_B,
        m=params.phys.m0,
        q_AN=jnp.asarray([1.0, 0.0, 0.0, 0.0], dtype=dt),
        w_A=params.w_A0,
    )
