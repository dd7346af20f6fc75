"""Independent reference computations (NumPy / SciPy only, no asteroid_gnc code)."""

import numpy as np
from scipy import integrate, optimize, special


def confocal_lambda(r, axes):
    """Largest root of sum x_i^2/(a_i^2 + l) = 1 by bracketing (0 inside)."""
    a2 = np.asarray(axes, float) ** 2
    x2 = np.asarray(r, float) ** 2
    f = lambda l: np.sum(x2 / (a2 + l)) - 1.0  # noqa: E731
    if f(0.0) <= 0:
        return 0.0
    hi = np.sum(x2)
    while f(hi) > 0:
        hi *= 2
    return optimize.brentq(f, 0.0, hi, xtol=1e-14 * max(hi, 1.0), rtol=1e-15, maxiter=500)


def gravity_quadrature(r, axes, mu):
    """g_i = -(3 mu/2) x_i int_l^inf du / ((a_i^2+u) Delta(u)), Delta = sqrt(prod(a_j^2+u))."""
    a2 = np.asarray(axes, float) ** 2
    lam = confocal_lambda(r, axes)
    g = np.zeros(3)
    for i in range(3):
        # substitution u = lam + s^2/(1-s)^2 -> finite interval, smooth integrand
        def integrand(s):
            if s >= 1.0:
                return 0.0
            u = lam + (s / (1 - s)) ** 2
            du = 2 * s / (1 - s) ** 3
            return du / ((a2[i] + u) * np.sqrt(np.prod(a2 + u)))

        val, _ = integrate.quad(integrand, 0.0, 1.0, epsabs=0.0, epsrel=1e-13, limit=500)
        g[i] = -1.5 * mu * r[i] * val
    return g


def gravity_carlson(r, axes, mu):
    """Same field through SciPy's elliprd."""
    a2 = np.asarray(axes, float) ** 2
    lam = confocal_lambda(r, axes)
    A, B, C = a2 + lam
    return (
        -mu * np.asarray(r) * np.array([special.elliprd(B, C, A), special.elliprd(A, C, B), special.elliprd(A, B, C)])
    )


def potential_carlson(r, axes, mu):
    """U = (3 mu/2) R_F - (mu/2) sum x_i^2 R_D,i (SciPy)."""
    a2 = np.asarray(axes, float) ** 2
    lam = confocal_lambda(r, axes)
    A, B, C = a2 + lam
    rd = np.array([special.elliprd(B, C, A), special.elliprd(A, C, B), special.elliprd(A, B, C)])
    return 1.5 * mu * special.elliprf(A, B, C) - 0.5 * mu * np.sum(np.asarray(r) ** 2 * rd)


def qmul(p, q):
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return np.array(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ]
    )


def qdcm(q):
    """R(q): body -> inertial."""
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
