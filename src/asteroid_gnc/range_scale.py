"""On-board estimate of the LIDAR range scale from the spacecraft's response to its own thrust.

The virtual seeker (:mod:`.navigation`) knows the spacecraft's position relative to the beacon as
p_meas = (1 + b) p: the LIDAR range bias b scales it, and no amount of seeker geometry can tell the
scale (the navigation floor, :func:`.navigation.navigation_floor_m`). What the spacecraft does know
is what it pushed with: the on/off commands, the nominal thrust per thruster, its attitude as it
measures it (biased like the policy's observation) and its mass (fuel accounting). In the inertial frame N (origin at the asteroid's centre of mass) the
spacecraft moves as

    r_N(t) = r_0 + v_0 t + 1/2 a_srp t^2 + D(t),   D(t) = double integral of (a_thrust + g)

(a_srp constant in N over an approach; g the point-mass gravity of the body's known GM at the
estimated position), while the beacon, fixed on the asteroid, is at beacon_N(t) = C_NA R(phi) r_site_A
(the uploaded attitude, as the virtual seeker believes it). So the measurement is linear in the
unknowns:

    p_meas(t) = x + y t + z t^2 + alpha q(t) + sum_k c_k E_k(t) + s (D(t) - beacon_N(t)) + noise,
    x = s r_0,  y = s v_0,  z = s a_srp / 2,  s = 1 + b,  alpha = a,  c_k = s (b_att,k - b_att,0),

fourteen unknowns, solved by weighted least squares over every guidance step so far (weights from the
seeker's angle noise, sigma = sigma_angle |p| + 5 cm). q is how the seeker's angle bias a, which
scales the angles off the platform's boresight by 1 + a, moves the measured position, to first order
(:func:`angle_bias_column_N`). D uses the attitude believed on board, whose measured change from the
reference frame is scaled componentwise by 1 + b_att (the attitude bias, up to 0.1: thrust directions
off by up to ~7 deg); E_k is the double integral of the thrust acceleration's derivative with respect to
b_att,k - b_att,0 (:func:`thrust_accelerations_N`; a common scaling of the four components is undone by
the normalisation, so three act), and the c_k take up the bias to first order. The first nine
unknowns absorb what is not modelled as constant, linear or quadratic in time; s is fixed by the thrust's known displacement D, hundreds
of metres over an approach. Once s is known to ``task.range_scale_se_max`` (its standard error from
the normal equations), the virtual seeker divides the LIDAR range by it; the estimate in use moves
toward the latest solution by at most ``SCALE_STEP_MAX`` per guidance step (from 1 at the start),
so the seeker the policy flies never jumps when the hypothesis bank changes its choice (unlimited,
such jumps of several percent sent the policy chasing a moving target at fast spins). The policy's
range rate differences two readings of one scale (:meth:`.env.Env.step`). Updating stops below
``task.range_scale_freeze_m`` of the beacon, where the body's real gravity departs from the point
mass most. A failed thruster pushes less than its nominal thrust: the estimate then leans toward
the failed direction's scale. So the estimator carries a bank of thirteen hypotheses: no failure,
or thruster i pushing f_i of its nominal thrust, which adds one unknown beta_i = -s (1 - f_i) times
D_i(t) (thruster i's own known displacement). Each is a least-squares fit of its own; the failure
hypothesis with the smallest weighted residual wins if its f_i lies in [0.3, 1] and it lowers the
residual by more than ``FAILURE_CHI2`` (measured: docs/results.md, "Beating the navigation floor").

The normal equations are float64: the columns span metres to ~1e7 s^2 (``task.range_scale_estimate``
needs ``sim.dtype = "float64"``). Units inside: km and ks, for conditioning. Every product and solve is
spelled out in element-wise operations and sums over a fixed axis (no ``@``, no ``jnp.linalg``): XLA's
CPU dot kernels round differently with the batch and the device layout, and the policy's on/off
decisions carry such differences into different flights, where an episode must be the same episode
whatever the batch, in process or on Ray workers (:mod:`.distributed`). Even so, the programs XLA
builds for two host devices and for one can differ in the last bits of the solution; so the estimate
the seeker uses is rounded to 2^-20 (:data:`SCALE_GRID`), and two such runs fly the same episodes except
where a solution falls within those last bits of a rounding boundary.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import navigation
from .physics import quaternion as quat
from .physics import vec

N_ATTITUDE = 3  # the attitude bias's vector components relative to its scalar one (b_k - b_0, k = 1..3)
N_BASE = 10 + N_ATTITUDE + 1  # x (3), y (3), z (3), alpha, c (3), s
N_THRUSTERS = 12
N_COLUMNS = N_BASE + N_THRUSTERS  # ... and one D_i column per thruster (the failure hypotheses)
I_SCALE = N_BASE - 1  # the column of s
KM = 1000.0  # m per unit inside (positions in km, times in ks)
FAILURE_CHI2 = 16.0  # a failure hypothesis must lower the weighted residual by this much (4 sigma)
SCALE_STEP_MAX = 0.002  # once in use, the estimate moves by at most this much per guidance step
SCALE_GRID = 2.0**20  # the estimate in use is rounded to 1 / SCALE_GRID (~1e-6: 10 um at 10 m)
FAILURE_SCALE_MIN = 0.3  # ... and give its thruster at least this fraction of the nominal thrust


class RangeScaleState(NamedTuple):
    info: jax.Array  # (26, 26) weighted normal matrix, sum of w a a^T
    rhs: jax.Array  # (26,) sum of w a y
    yy: jax.Array  # () sum of w y^2
    d_N: jax.Array  # (12, 3) D_i(t): thruster i's known displacement since t_ref, at its nominal thrust [m]
    v_N: jax.Array  # (12, 3) dD_i/dt [m/s]
    e_N: jax.Array  # (3, 3) E_k(t): the displacement per unit attitude bias b_k - b_0 since t_ref [m]
    ve_N: jax.Array  # (3, 3) dE_k/dt [m/s]
    dg_N: jax.Array  # (3,) the point-mass gravity's displacement since t_ref [m]
    vg_N: jax.Array  # (3,) its rate [m/s]
    p_N: jax.Array  # (3,) last measured spacecraft position relative to the beacon, unscaled [m]
    t_ref: jax.Array  # () time origin [s]
    scale: jax.Array  # () estimate of s = 1 + b in use (1 until it is known well enough)
    failed: jax.Array  # () int32: the thruster the chosen hypothesis holds failed (-1: none)
    frozen: jax.Array  # () bool: no more updates (within the freeze range of the beacon)


def rows(t_s, p_meas_N, d_N, dg_N, beacon_N, q_N, e_N) -> tuple[jax.Array, jax.Array]:
    """The three measurement rows (3, 26) and values (3,) of one reading at time t (km and ks inside):
    p_meas_j = x_j + y_j t + z_j t^2 + alpha q_j + sum_k c_k E_kj + s w_j + sum_i beta_i D_ij,
    w = sum_i D_i + D_g - beacon_N."""
    tau = t_s / KM
    eye = jnp.eye(3, dtype=p_meas_N.dtype)
    w = jnp.sum(d_N, axis=0) + dg_N - beacon_N
    cols = [eye, eye * tau, eye * tau * tau, q_N[:, None], e_N.T, w[:, None], d_N.T]
    a = jnp.concatenate(cols, axis=1) / jnp.asarray([1.0] * 9 + [KM] * (N_COLUMNS - 9), p_meas_N.dtype)
    return a, p_meas_N / KM


def thrust_accelerations_N(
    f_B: jax.Array, q_SN: jax.Array, dq_meas: jax.Array, mass_kg: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """The known thrust accelerations at the attitude believed on board, and their sensitivity to the
    attitude bias. With the measured change dq_meas = dq (1 + b) (componentwise, b the attitude bias)
    the believed attitude is q_S (x) dq_meas / |dq_meas| and the true one q_S (x) dq_meas / (1 + b),
    normalised. Returns a_i = C_NB(believed) f_i / m (12, 3) [m/s^2], f_B (12, 3) each thruster's
    force [N] in the body frame, and G (3, 3) = d/db_k of sum_i C_NB(q_S (x) dq_meas (1 - b)) f_i / m
    at b = 0, b = (0, b_1, b_2, b_3): to first order the true total acceleration is
    sum_i a_i + sum_k (b_k - b_0) G_k. Only the differences b_k - b_0 act: scaling all four components
    alike is undone by the normalisation, and a fourth column would make the fit singular."""

    def total(b3):
        b = jnp.concatenate([jnp.zeros(1, b3.dtype), b3])
        dq = quat.normalize(dq_meas * (1.0 - b))
        return vec.matvec(quat.to_dcm(quat.multiply(q_SN, dq)), jnp.sum(f_B, axis=0)) / mass_kg

    a = vec.matvec(quat.to_dcm(quat.multiply(q_SN, quat.normalize(dq_meas)))[None], f_B) / mass_kg
    g = jax.jacfwd(total)(jnp.zeros(N_ATTITUDE, dq_meas.dtype)).T  # (3, 3)
    return a, g


def angle_bias_column_N(range_m: jax.Array, theta_u: jax.Array, theta_v: jax.Array, dcm_NP: jax.Array) -> jax.Array:
    """q = -rho C_NP (d lambda / d theta) theta [m], at the measured angles: angles scaled by 1 + a
    (the seeker's angle bias) move the measured position by a q to first order in a."""
    _, dlam = jax.jvp(navigation.los_from_angles, (theta_u, theta_v), (theta_u, theta_v))
    return -range_m * vec.matvec(dcm_NP, dlam)


def init(
    t_s: jax.Array, p_meas_N: jax.Array, beacon_N: jax.Array, q_N: jax.Array, weight: jax.Array
) -> RangeScaleState:
    """The estimator after its first reading at time t [s] (every D = 0 there)."""
    dt = p_meas_N.dtype
    st = RangeScaleState(
        info=jnp.zeros((N_COLUMNS, N_COLUMNS), dt),
        rhs=jnp.zeros(N_COLUMNS, dt),
        yy=jnp.zeros((), dt),
        d_N=jnp.zeros((N_THRUSTERS, 3), dt),
        v_N=jnp.zeros((N_THRUSTERS, 3), dt),
        e_N=jnp.zeros((N_ATTITUDE, 3), dt),
        ve_N=jnp.zeros((N_ATTITUDE, 3), dt),
        dg_N=jnp.zeros(3, dt),
        vg_N=jnp.zeros(3, dt),
        p_N=p_meas_N,
        t_ref=jnp.asarray(t_s, dt),
        scale=jnp.ones((), dt),
        failed=jnp.asarray(-1, jnp.int32),
        frozen=jnp.zeros((), bool),
    )
    return _add(st, jnp.asarray(t_s, dt), p_meas_N, beacon_N, q_N, weight)


def _add(st: RangeScaleState, t_s, p_meas_N, beacon_N, q_N, weight) -> RangeScaleState:
    a, y = rows(t_s - st.t_ref, p_meas_N, st.d_N, st.dg_N, beacon_N, q_N, st.e_N)
    w = jnp.where(st.frozen, 0.0, weight * KM * KM)  # weight per m^2 -> per km^2
    ata = jnp.sum(a[:, :, None] * a[:, None, :], axis=0)  # a^T a, a^T y, y^T y: element-wise sums, no dot
    aty = jnp.sum(a * y[:, None], axis=0)  # (see the module's note on reproducibility)
    return st._replace(info=st.info + w * ata, rhs=st.rhs + w * aty, yy=st.yy + w * jnp.sum(y * y), p_N=p_meas_N)


def weight(p_meas_N: jax.Array, angle_noise_rad: float) -> jax.Array:
    """1 / sigma^2 [1/m^2] of one reading, sigma = sigma_angle |p| + 0.05 m per axis."""
    return 1.0 / (angle_noise_rad * vec.norm(p_meas_N) + 0.05) ** 2


def point_mass_gravity_N(mu_m3s2: jax.Array, r_N: jax.Array) -> jax.Array:
    """-mu r / |r|^3 [m/s^2]."""
    r = vec.norm(r_N)
    return -mu_m3s2 * r_N / jnp.maximum(r, 1.0) ** 3


def update(
    st: RangeScaleState,
    a_thrusters_N: jax.Array,
    g_N: jax.Array,
    period_s: float,
    t_s: jax.Array,
    p_meas_N: jax.Array,
    beacon_N: jax.Array,
    q_N: jax.Array,
    angle_noise_rad: float,
    se_max: float,
    freeze_m: float,
    a_bias_N: jax.Array | None = None,
) -> RangeScaleState:
    """One guidance step: every D advanced over ``period_s`` under its known acceleration (held over
    the step: D += V h + a h^2 / 2, V += a h; ``a_thrusters_N`` (12, 3) each thruster's commanded
    acceleration at its nominal thrust [m/s^2], ``g_N`` the point-mass gravity, ``a_bias_N`` (3, 3)
    the acceleration per unit attitude bias, :func:`thrust_accelerations_N`; zero if None), the new reading
    added, s re-solved (:func:`solve`). The estimate in use changes only when its standard error is
    under ``se_max``, and then by at most ``SCALE_STEP_MAX`` toward it; a reading within ``freeze_m`` of the beacon (as measured, unscaled) freezes
    the estimator."""
    h = jnp.asarray(period_s, st.dg_N.dtype)
    a_bias_N = jnp.zeros_like(st.e_N) if a_bias_N is None else a_bias_N
    st = st._replace(
        e_N=st.e_N + st.ve_N * h + 0.5 * a_bias_N * h * h,
        ve_N=st.ve_N + a_bias_N * h,
        d_N=st.d_N + st.v_N * h + 0.5 * a_thrusters_N * h * h,
        v_N=st.v_N + a_thrusters_N * h,
        dg_N=st.dg_N + st.vg_N * h + 0.5 * g_N * h * h,
        vg_N=st.vg_N + g_N * h,
    )
    st = _add(st, t_s, p_meas_N, beacon_N, q_N, weight(p_meas_N, angle_noise_rad))
    s, se, failed = solve(st)
    ok = (se < se_max) & jnp.isfinite(s) & (s > 0.5) & (s < 1.5) & ~st.frozen
    frozen = st.frozen | (vec.norm(p_meas_N) < freeze_m)
    step = SCALE_STEP_MAX
    s_new = jnp.round(jnp.clip(s, st.scale - step, st.scale + step) * SCALE_GRID) / SCALE_GRID
    return st._replace(scale=jnp.where(ok, s_new, st.scale), failed=jnp.where(ok, failed, st.failed), frozen=frozen)


def spd_inverse(m: jax.Array) -> jax.Array:
    """Inverse of a symmetric positive-definite matrix by Gauss-Jordan elimination on its unit-diagonal
    scaling D M D (D = diag(M)^-1/2; no pivoting needed for SPD), unrolled in plain array operations.
    Not ``jnp.linalg.inv``: its LAPACK call, batched inside ``pmap`` on two CPU devices, deadlocked
    the Monte Carlo's block runner at 250 episodes per device (jax 0.10.2)."""
    n = m.shape[-1]
    d = 1.0 / jnp.sqrt(jnp.maximum(jnp.diagonal(m), 1e-300))
    a = m * d[:, None] * d[None, :]
    inv = jnp.eye(n, dtype=m.dtype)
    for k in range(n):
        piv = a[k, k]
        row_a, row_i = a[k] / piv, inv[k] / piv
        f = a[:, k].at[k].set(0.0)
        a = (a - f[:, None] * row_a[None, :]).at[k].set(row_a)
        inv = (inv - f[:, None] * row_i[None, :]).at[k].set(row_i)
    return inv * d[:, None] * d[None, :]


def solve(st: RangeScaleState) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(s, its standard error, the failed thruster or -1) by the hypothesis bank: the no-failure fit
    on the fourteen base columns, and for each thruster i the fit with its D_i column added; the
    failure fit with the smallest residual whose thrust fraction f_i = 1 + beta_i / s lies in
    [FAILURE_SCALE_MIN, 1] is taken if it lowers the residual by more than FAILURE_CHI2.

    One inverse for all thirteen: with M the base normal matrix (C = M^-1, solution u, residual R),
    m_i the cross terms of column i, d_i its diagonal and r_i its right-hand side, the bordered
    system gives sigma_i = d_i - m_i^T C m_i, beta_i = (r_i - m_i^T u) / sigma_i, the base solution
    u - C m_i beta_i, the residual R - sigma_i beta_i^2 and var(s) = C_ss + (C m_i)_s^2 / sigma_i
    (a tiny ridge keeps the first readings, which do not yet fix every unknown, solvable)."""
    dt = st.info.dtype
    m0 = st.info[:N_BASE, :N_BASE]
    m0 = m0 + 1e-12 * (jnp.trace(m0) / N_BASE + 1e-12) * jnp.eye(N_BASE, dtype=dt)
    c = spd_inverse(m0)
    u = jnp.sum(c * st.rhs[None, :N_BASE], axis=1)
    r0 = st.yy - jnp.sum(u * st.rhs[:N_BASE])
    mi = st.info[:N_BASE, N_BASE:]  # (14, 12)
    di = jnp.diagonal(st.info)[N_BASE:]
    cm = jnp.sum(c[:, :, None] * mi[None, :, :], axis=1)  # C m_i, (14, 12)
    sigma = di - jnp.sum(mi * cm, axis=0)
    sigma_ok = sigma > 1e-12 * (di + 1e-30)
    sg = jnp.where(sigma_ok, sigma, 1.0)
    beta = (st.rhs[N_BASE:] - jnp.sum(mi * u[:, None], axis=0)) / sg
    s_i = u[I_SCALE] - cm[I_SCALE] * beta
    res = r0 - sg * beta * beta
    f_i = 1.0 + beta / s_i
    valid = sigma_ok & (f_i >= FAILURE_SCALE_MIN) & (f_i <= 1.0) & jnp.isfinite(res)
    res_v = jnp.where(valid, res, jnp.inf)
    best = jnp.argmin(res_v)
    use = r0 - res_v[best] > FAILURE_CHI2
    s = jnp.where(use, s_i[best], u[I_SCALE])
    var = jnp.where(use, c[I_SCALE, I_SCALE] + cm[I_SCALE, best] ** 2 / sg[best], c[I_SCALE, I_SCALE])
    return s, jnp.sqrt(jnp.maximum(var, 0.0)), jnp.where(use, best, -1).astype(jnp.int32)
