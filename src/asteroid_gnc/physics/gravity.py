"""Gravity of a homogeneous (uniform-density) ellipsoid, and of a point mass.

Ellipsoid with semi-axes a >= b >= c along the asteroid-frame x, y, z axes and mu = G*rho*(4/3)*pi*abc.
With lambda >= 0 the largest root of the confocal equation

    x^2/(a^2+l) + y^2/(b^2+l) + z^2/(c^2+l) = 1         (lambda = 0 inside the body)

the acceleration is (MacMillan 1930; Scheeres 2016, "Orbital Motion in Strongly Perturbed
Environments", Sec. 2) in Carlson's symmetric form

    g_x = -mu x R_D(b^2+l, c^2+l, a^2+l),  g_y = -mu y R_D(a^2+l, c^2+l, b^2+l),
    g_z = -mu z R_D(a^2+l, b^2+l, c^2+l),

and the potential (g = grad U) is U = (3 mu / 2) R_F(a^2+l, b^2+l, c^2+l) - (mu/2) sum_i x_i^2 R_D,i.

For b == c (the paper's prolate asteroids) the confocal equation is a quadratic and R_D has a
closed form in artanh; with e^2 = a^2 - c^2, A = a^2 + l, B = c^2 + l, u = e/sqrt(A):

    R_D(B, B, A) = 3 (artanh u - u) / e^3,   R_D(A, B, B) = 3/2 (u/(1-u^2) - artanh u) / e^3,

evaluated by their power series in w = u^2 for w < 0.05, where the closed forms cancel
(``artanh u - u`` loses about log10(3/w) digits):

    R_D(B, B, A) = A^-3/2 sum_k 3 w^(k-1)/(2k+1),  R_D(A, B, B) = A^-3/2 sum_k 3k w^(k-1)/(2k+1).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

_SERIES_W = 0.05  # series below this w = e^2/(a^2+l); 12 terms: truncation 0.05^12 ~ 2e-16
_SERIES_TERMS = 12


def _n_duplications(dtype) -> int:
    # Each duplication step divides the spread of the arguments by 4; the 5th-order Taylor tail
    # of Carlson's algorithm then has relative error ~ delta^6.  The arguments here span at most a
    # factor ~ (a/c)^2 <= 16 (delta0 < 1): 7 steps give delta < 6e-5 -> error < 1e-16 (float64),
    # 4 steps give delta < 4e-3 -> error < 1e-12... well below float32 epsilon.
    return 7 if jnp.dtype(dtype) == jnp.float64 else 4


def carlson_rd(x, y, z):
    """Carlson's symmetric elliptic integral of the second kind.

    R_D(x, y, z) = 3/2 int_0^inf dt / ((t+x)^1/2 (t+y)^1/2 (t+z)^3/2), element-wise, x, y >= 0, z > 0.
    Duplication theorem with a fixed number of steps (jittable), then Carlson's 5th-order series
    (Carlson 1995, Numer. Algorithms 10; Numerical Recipes 6.11).
    """
    x, y, z = jnp.broadcast_arrays(x, y, z)
    s = jnp.zeros_like(x)
    fac = jnp.ones_like(x)
    for _ in range(_n_duplications(x.dtype)):
        sx, sy, sz = jnp.sqrt(x), jnp.sqrt(y), jnp.sqrt(z)
        lam = sx * (sy + sz) + sy * sz
        s = s + fac / (sz * (z + lam))
        fac = 0.25 * fac
        x, y, z = 0.25 * (x + lam), 0.25 * (y + lam), 0.25 * (z + lam)
    ave = 0.2 * (x + y + 3.0 * z)
    dx, dy, dz = (ave - x) / ave, (ave - y) / ave, (ave - z) / ave
    ea = dx * dy
    eb = dz * dz
    ec = ea - eb
    ed = ea - 6.0 * eb
    ee = ed + ec + ec
    c1, c2, c3, c4 = 3.0 / 14.0, 1.0 / 6.0, 9.0 / 22.0, 3.0 / 26.0
    c5, c6 = 0.25 * c3, 1.5 * c4
    tail = 1.0 + ed * (-c1 + c5 * ed - c6 * dz * ee) + dz * (c2 * ee + dz * (-c3 * ec + dz * c4 * ea))
    return 3.0 * s + fac * tail / (ave * jnp.sqrt(ave))


def carlson_rf(x, y, z):
    """Carlson's symmetric elliptic integral of the first kind.

    R_F(x, y, z) = 1/2 int_0^inf dt / sqrt((t+x)(t+y)(t+z)), element-wise, by duplication.
    """
    x, y, z = jnp.broadcast_arrays(x, y, z)
    for _ in range(_n_duplications(x.dtype) + 1):
        sx, sy, sz = jnp.sqrt(x), jnp.sqrt(y), jnp.sqrt(z)
        lam = sx * (sy + sz) + sy * sz
        x, y, z = 0.25 * (x + lam), 0.25 * (y + lam), 0.25 * (z + lam)
    ave = (x + y + z) / 3.0
    dx, dy, dz = (ave - x) / ave, (ave - y) / ave, (ave - z) / ave
    e2 = dx * dy - dz * dz
    e3 = dx * dy * dz
    return (1.0 + (e2 / 24.0 - 0.1 - 3.0 / 44.0 * e3) * e2 + e3 / 14.0) / jnp.sqrt(ave)


def _confocal_lambda_c(x, y, z, a2, b2, c2):
    """Largest root lambda >= 0 of x^2/(a2+l) + y^2/(b2+l) + z^2/(c2+l) = 1 (0 inside) [m^2].

    Newton's method from l0 = max(|r|^2 - a^2, 0): f(l) = sum x_i^2/(a_i^2+l) - 1 is convex and
    decreasing and f(l0) >= 0, so the iterates rise monotonically to the root (12 steps in float64,
    8 in float32).
    """
    n = 12 if jnp.result_type(x) == jnp.float64 else 8
    lam = jnp.maximum(x * x + y * y + z * z - a2, 0.0)
    inside = x * x / a2 + y * y / b2 + z * z / c2 <= 1.0
    for _ in range(n):
        tx, ty, tz = x * x / (a2 + lam), y * y / (b2 + lam), z * z / (c2 + lam)
        f = tx + ty + tz - 1.0
        fp = -(tx / (a2 + lam) + ty / (b2 + lam) + tz / (c2 + lam))
        lam = jnp.maximum(lam - f / jnp.where(fp < 0, fp, -1.0), 0.0)  # >= 0 keeps inside points finite
    return jnp.where(inside, 0.0, lam)


def confocal_lambda(r, axes):
    """Confocal root for points r (..., 3) and semi-axes (..., 3) [m]; see :func:`_confocal_lambda_c`."""
    a2 = jnp.broadcast_to(jnp.asarray(axes, dtype=r.dtype) ** 2, r.shape)
    return _confocal_lambda_c(r[..., 0], r[..., 1], r[..., 2], a2[..., 0], a2[..., 1], a2[..., 2])


def _prolate_lambda(x2, rho2, a2, c2):
    """Confocal root for b == c: lambda^2 + p lambda + q = 0, p = a2+c2-x2-rho2, q = a2 c2 - x2 c2 - rho2 a2."""
    p = a2 + c2 - x2 - rho2
    q = a2 * c2 - x2 * c2 - rho2 * a2
    s = jnp.sqrt(jnp.maximum(p * p - 4.0 * q, 0.0))
    # stable form of the larger root
    lam = jnp.where(p <= 0, 0.5 * (s - p), -2.0 * q / jnp.where(p + s > 0, p + s, 1.0))
    return jnp.where(q >= 0, 0.0, lam)  # q >= 0 <=> inside or on the surface


def prolate_rd_pair(A, e2, n_terms: int = _SERIES_TERMS):
    """(R_D(B,B,A), R_D(A,B,B)) for B = A - e2 >= 0: closed form, power series for small e2/A.

    ``A = a^2 + lambda`` [m^2], ``e2 = a^2 - c^2`` [m^2]; returns [m^-3].
    """
    w = e2 / A
    a_m32 = 1.0 / (A * jnp.sqrt(A))
    # series in w (exact for the sphere, w = 0)
    sx = jnp.zeros_like(w)
    sy = jnp.zeros_like(w)
    for k in range(n_terms, 0, -1):
        sx = sx * w + 3.0 / (2 * k + 1)
        sy = sy * w + 3.0 * k / (2 * k + 1)
    use_series = w < _SERIES_W
    w_c = jnp.where(use_series, 0.5, w)  # keep the unused branch finite (and its gradient)
    e2_c = jnp.where(use_series, 0.5 * A, e2)
    u = jnp.sqrt(w_c)
    e3 = e2_c * jnp.sqrt(e2_c)
    at = jnp.arctanh(u)
    cx = 3.0 * (at - u) / e3
    cy = 1.5 * (u / (1.0 - w_c) - at) / e3
    return jnp.where(use_series, a_m32 * sx, cx), jnp.where(use_series, a_m32 * sy, cy)


def _series_terms(dtype) -> int:
    return _SERIES_TERMS if jnp.dtype(dtype) == jnp.float64 else 6  # 0.05^6 ~ 1.6e-8 < float32 eps


def prolate_components(x, y, z, a2, c2, mu):
    """Component form of the b == c field: (g_x, g_y, g_z) [m/s^2] from scalars/arrays.

    x, y, z [m]; a2 = a^2, c2 = c^2 [m^2]; mu [m^3/s^2]. Element-wise (fuses under vmap).
    """
    x2 = x * x
    rho2 = y * y + z * z
    lam = _prolate_lambda(x2, rho2, a2, c2)
    kx, ky = prolate_rd_pair(a2 + lam, a2 - c2, _series_terms(jnp.result_type(x)))
    return -mu * kx * x, -mu * ky * y, -mu * ky * z


def ellipsoid_acceleration_prolate(r, axes, mu):
    """Acceleration [m/s^2] of a homogeneous prolate ellipsoid a >= b == c (closed form).

    ``r`` (..., 3) asteroid frame [m]; ``axes`` (..., 3) = (a, b, c) [m] with b == c (only a and c
    are read); ``mu`` (...) [m^3/s^2].
    """
    axes = jnp.asarray(axes, dtype=r.dtype)
    a2 = axes[..., 0] ** 2
    c2 = axes[..., 2] ** 2
    gx, gy, gz = prolate_components(r[..., 0], r[..., 1], r[..., 2], a2, c2, jnp.asarray(mu, dtype=r.dtype))
    return jnp.stack([gx, gy, gz], axis=-1)


def _rd_triplet(A, B, C):
    """(R_D(B,C,A), R_D(A,C,B), R_D(A,B,C)): the three integrals of the triaxial field."""
    return carlson_rd(B, C, A), carlson_rd(A, C, B), carlson_rd(A, B, C)


def general_components(x, y, z, a2, b2, c2, mu):
    """Component form of the triaxial field (Carlson R_D), element-wise; see module docstring."""
    lam = _confocal_lambda_c(x, y, z, a2, b2, c2)
    kx, ky, kz = _rd_triplet(a2 + lam, b2 + lam, c2 + lam)
    return -mu * x * kx, -mu * y * ky, -mu * z * kz


def point_mass_components(x, y, z, mu):
    """Component form of -mu r/|r|^3."""
    r2 = x * x + y * y + z * z
    k = -mu / (r2 * jnp.sqrt(r2))
    return k * x, k * y, k * z


def ellipsoid_acceleration_general(r, axes, mu):
    """Acceleration [m/s^2] of a homogeneous triaxial ellipsoid a >= b >= c (Carlson R_D form)."""
    a2 = jnp.broadcast_to(jnp.asarray(axes, dtype=r.dtype) ** 2, r.shape)
    g = general_components(
        r[..., 0], r[..., 1], r[..., 2], a2[..., 0], a2[..., 1], a2[..., 2], jnp.asarray(mu, dtype=r.dtype)
    )
    return jnp.stack(g, axis=-1)


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def ellipsoid_acceleration(r, axes, mu, form: str = "auto"):
    """Gravitational acceleration [m/s^2] of a homogeneous ellipsoid at ``r`` (asteroid frame).

    r: (..., 3) [m]; axes: (3,) or (..., 3) semi-axes (a, b, c) [m], a >= b >= c; mu: G*M [m^3/s^2].
    ``form``: "prolate" (closed form, requires b == c), "general" (Carlson R_D), or "auto": the
    closed form when the axes are concrete and b == c everywhere, the general form when concrete
    and b != c, and a per-element select between both when the axes are traced.
    Exterior and interior (linear) field; continuous across the surface. Jittable and batched.
    """
    r = jnp.asarray(r)
    if not jnp.issubdtype(r.dtype, jnp.floating):
        r = r.astype(jnp.float32)
    mu = jnp.asarray(mu, dtype=r.dtype)
    if form == "prolate":
        return ellipsoid_acceleration_prolate(r, axes, mu)
    if form == "general":
        return ellipsoid_acceleration_general(r, axes, mu)
    if form != "auto":
        raise ValueError(f"form must be 'auto', 'prolate' or 'general', got {form!r}")
    if _is_concrete(axes):
        ax = np.asarray(axes, dtype=np.float64)
        if np.all(ax[..., 1] == ax[..., 2]):
            return ellipsoid_acceleration_prolate(r, axes, mu)
        return ellipsoid_acceleration_general(r, axes, mu)
    axes = jnp.asarray(axes, dtype=r.dtype)
    eq = (axes[..., 1] == axes[..., 2])[..., None]
    return jnp.where(eq, ellipsoid_acceleration_prolate(r, axes, mu), ellipsoid_acceleration_general(r, axes, mu))


def ellipsoid_potential(r, axes, mu):
    """Gravitational potential U [m^2/s^2] of a homogeneous ellipsoid (g = grad U, U -> mu/|r|).

    U = (3 mu/2) R_F(a^2+l, b^2+l, c^2+l) - (mu/2) sum_i x_i^2 R_D,i  (general Carlson form).
    """
    r = jnp.asarray(r)
    axes = jnp.broadcast_to(jnp.asarray(axes, dtype=r.dtype), r.shape)
    lam = confocal_lambda(r, axes)
    s = axes**2 + lam[..., None]
    A, B, C = s[..., 0], s[..., 1], s[..., 2]
    rd = jnp.stack(_rd_triplet(A, B, C), axis=-1)
    mu = jnp.asarray(mu, dtype=r.dtype)
    return 1.5 * mu * carlson_rf(A, B, C) - 0.5 * mu * jnp.sum(r * r * rd, axis=-1)


def point_mass_acceleration(r, mu):
    """Point-mass gravity g = -mu r / |r|^3 [m/s^2]; r (..., 3) [m], mu [m^3/s^2]."""
    r = jnp.asarray(r)
    mu = jnp.asarray(mu, dtype=r.dtype)
    r2 = jnp.sum(r * r, axis=-1)
    return -(mu / (r2 * jnp.sqrt(r2)))[..., None] * r


G_SI = 6.674e-11  # gravitational constant [m^3 kg^-1 s^-2]


def ellipsoid_mu(axes, density):
    """mu = G rho (4/3) pi a b c [m^3/s^2]; axes [m], density [kg/m^3]."""
    axes = jnp.asarray(axes)
    return G_SI * density * (4.0 / 3.0) * jnp.pi * axes[..., 0] * axes[..., 1] * axes[..., 2]
