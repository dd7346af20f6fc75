"""Hull-surface contact: the exact cube-ellipsoid test against brute force and a bound-constrained
minimiser, and the environment's ``contact`` termination on trajectories built to cross, graze and
land, each checked against an independent computation (scipy rotations, sampled hull points)."""

import functools
import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from asteroid_gnc import env as E
from asteroid_gnc.env import Env
from asteroid_gnc.physics import contact, dynamics


@functools.cache
def _jit_step(env):
    """jit(env.step), compiled once per environment (every caller hands it the same dtypes and weak
    types: :func:`_place` gives its state and parameters those of a stepped state)."""
    return jax.jit(env.step)


@functools.cache
def _jit_reset(env):
    """jit(env.reset), traced once per environment."""
    return jax.jit(env.reset)


def _surface_point(axes, d):
    """Point of the ellipsoid along direction d and the outward unit normal there."""
    d = np.asarray(d, float) / np.linalg.norm(d)
    p = d / np.sqrt(np.sum((d / axes) ** 2))
    n = p / axes**2
    return p, n / np.linalg.norm(n)


def _surface_points(axes, d):
    """_surface_point(axes, d_i)[0] for every row d_i of d, the same numbers (the row norms as
    np.linalg.norm computes them along an axis)."""
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    return d / np.sqrt(np.sum((d / axes) ** 2, -1, keepdims=True))


def _min_distance(P, q):
    """min over every pair i, j of |P_i - q_j| (np.linalg.norm), the same number as the brute force
    over all n x m pairs: a k-d tree finds the pairs within a hair (1e-9 relative) of the nearest, and
    only their distances are computed."""
    tree = cKDTree(q)
    near = tree.query(P)[0].min()
    cand = tree.query_ball_point(P, near * (1 + 1e-9) + 1e-12)
    i = np.repeat(np.arange(len(P)), [len(c) for c in cand])
    j = np.concatenate([np.asarray(c, int) for c in cand])
    return float(np.min(np.linalg.norm(P[i] - q[j], axis=-1)))


def _hull_points(half, k):
    """Points on the surface of the cube [-half, half]^3: a k x k grid on each face."""
    g = np.linspace(-half, half, k)
    a, b = np.meshgrid(g, g, indexing="ij")
    a, b = a.ravel(), b.ravel()
    faces = []
    for axis in range(3):
        for s in (-half, half):
            cols = [None] * 3
            cols[axis] = np.full_like(a, s)
            o = [i for i in range(3) if i != axis]
            cols[o[0]], cols[o[1]] = a, b
            faces.append(np.stack(cols, -1))
    return np.concatenate(faces)


def _level_brute(axes, centre, R, pts):
    P = centre + pts @ R.T
    return np.min(np.sum((P / axes) ** 2, -1))


def _random_case(rng, t, depth_range=(-0.6, 0.6)):
    c = rng.uniform(150, 300)
    axes = np.array([rng.uniform(c, 300), c, c])
    R = Rotation.random(random_state=t).as_matrix()
    p, n = _surface_point(axes, rng.normal(size=3))
    # box centre at a signed height along the normal: the lowest hull point lies ~depth above the surface
    extent = np.sum(np.abs(R.T @ n))  # half-extent of the unit-half cube along n
    centre = p + (extent + rng.uniform(*depth_range)) * n
    return axes, centre, R


def test_box_min_level_equals_a_bound_constrained_minimiser():
    """Exact minimum of sum (p_i/a_i)^2 over the box vs L-BFGS-B from 8 starts (float64, 1e-10)."""
    rng = np.random.default_rng(0)
    for t in range(150):
        axes, centre, R = _random_case(rng, t)
        f = float(contact.box_min_level(jnp.asarray(axes), jnp.asarray(centre), jnp.asarray(R), 1.0))
        best = np.inf
        for x0 in itertools.product((-0.5, 0.5), repeat=3):
            r = minimize(
                lambda u: np.sum(((centre + R @ u) / axes) ** 2),
                np.array(x0),
                bounds=[(-1, 1)] * 3,
                method="L-BFGS-B",
                options=dict(ftol=1e-16, gtol=1e-13, maxiter=500),
            )
            best = min(best, r.fun)
        assert abs(f - best) < 1e-10 and f <= best + 1e-13, (t, f, best)


def test_exact_hull_check_agrees_with_brute_force_points_on_the_hull():
    """Contact (f_min <= 1) iff some of 6 x 61 x 61 sampled hull points is inside the ellipsoid,
    wherever f_min is farther from 1 than the grid can resolve (1e-5, ~1 mm); both outcomes occur."""
    rng = np.random.default_rng(1)
    pts = _hull_points(1.0, 61)
    n_in = n_out = 0
    for t in range(300):
        axes, centre, R = _random_case(rng, t)
        f = float(contact.box_min_level(jnp.asarray(axes), jnp.asarray(centre), jnp.asarray(R), 1.0))
        fb = _level_brute(axes, centre, R, pts)
        assert f <= fb + 1e-12  # the exact minimum is never above a sampled point
        assert fb - f < 2e-5  # ... and sampling 3.3 cm apart gets within ~3 mm of it
        if abs(f - 1.0) > 1e-5:
            assert (f <= 1.0) == (fb <= 1.0), (t, f, fb)
            n_in, n_out = n_in + (f <= 1.0), n_out + (f > 1.0)
    assert n_in > 50 and n_out > 50


def test_a_face_pressed_onto_the_surface_is_contact_though_every_corner_is_outside():
    axes = np.array([300.0, 150.0, 150.0])
    p, n = _surface_point(axes, [1.0, 0.0, 0.0])  # tip of the long axis: radius of curvature c^2/a = 75 m
    R = np.eye(3)  # a face parallel to the tangent plane
    centre = p + (1.0 - 0.005) * n  # the face 5 mm inside at its centre
    corners = centre + contact.CORNERS @ R.T
    assert np.all(np.sum((corners / axes) ** 2, -1) > 1.0)  # all eight corners outside
    f = float(contact.box_min_level(jnp.asarray(axes), jnp.asarray(centre), jnp.asarray(R), 1.0))
    assert f < 1.0
    # raised 1 cm: clear
    f_up = float(contact.box_min_level(jnp.asarray(axes), jnp.asarray(centre + 0.015 * n), jnp.asarray(R), 1.0))
    assert f_up > 1.0


def test_clearance_lower_bound_is_a_lower_bound():
    rng = np.random.default_rng(2)
    pts = _hull_points(1.0, 21)
    for t in range(40):
        axes, centre, R = _random_case(rng, t, (0.2, 20.0))
        f = contact.box_min_level(jnp.asarray(axes), jnp.asarray(centre), jnp.asarray(R), 1.0)
        lb = float(contact.clearance_lower_bound_m(jnp.asarray(axes), f))
        # distance of the sampled hull to the nearest of many surface points (every pair: _min_distance)
        d = rng.normal(size=(20000, 3))
        P = centre + pts @ R.T
        q = _surface_points(axes, d[np.argsort(-(d @ (centre / np.linalg.norm(centre))))[:4000]])
        dist = _min_distance(P, q)
        assert 0.0 < lb <= dist + 1e-9, (t, lb, dist)


# ---------------------------------------------------------------------------------- in the environment
@pytest.fixture(scope="module")
def env64():
    return Env("paper")


def _episode(env, seed):
    k = jax.random.PRNGKey(seed)
    p = env.sample_params(k)
    s, _ = _jit_reset(env)(k, p)
    return k, p, s


def _attitude_at(env, p, s, r_A):
    """q_BN with body -Z (the seeker boresight) on the line of sight from r_A to the site."""
    C_NA = Rotation.from_quat(np.roll(np.asarray(s.phys.q_AN), -1)).as_matrix()
    los_N = C_NA @ (np.asarray(p.site_A) - r_A)
    z_B = -los_N / np.linalg.norm(los_N)
    x_B = np.cross([0.3, 0.5, 0.8], z_B)
    x_B /= np.linalg.norm(x_B)
    y_B = np.cross(z_B, x_B)
    q = Rotation.from_matrix(np.stack([x_B, y_B, z_B], -1)).as_quat()  # (x, y, z, w)
    return jnp.asarray(np.roll(q, 1))


def _place(env, p, s, r_A, v_A, w_B=(0.0, 0.0, 0.0), still_asteroid=False):
    """State with the spacecraft at r_A, v_A (A frame), body rate w_B, seeker platform = attitude,
    aligned on the site; still_asteroid: no spin and ~no gravity (mu 1e-9), so the path is a line."""
    q = _attitude_at(env, p, s, np.asarray(r_A))
    phys = s.phys._replace(r_A=jnp.asarray(r_A), v_A=jnp.asarray(v_A), q_BN=q, w_B=jnp.asarray(w_B))
    if still_asteroid:
        phys = phys._replace(w_A=jnp.zeros(3))
        p = p._replace(phys=p.phys._replace(mu=jnp.asarray(1e-9, p.phys.mu.dtype)))
    rng = float(np.linalg.norm(np.asarray(p.site_A) - np.asarray(r_A)))
    return p, s._replace(phys=phys, q_BN0=q, q_PN=q, min_range=jnp.asarray(rng, s.min_range.dtype))


def _brute_level(env, p, x):
    """Independent hull test: 6 x 41 x 41 points of the cube, scipy rotations, the fuel-flow model's
    centre of mass (m0 com0 - burnt tank)/m."""
    C_NA = Rotation.from_quat(np.roll(np.asarray(x.q_AN), -1)).as_matrix()
    C_NB = Rotation.from_quat(np.roll(np.asarray(x.q_BN), -1)).as_matrix()
    C_AB = C_NA.T @ C_NB
    m, m0 = float(x.m), float(p.phys.m0)
    r_com = (m0 * np.asarray(p.phys.com0_B) - (m0 - m) * np.asarray(env.config.spacecraft.tank_position_m)) / m
    pts = _hull_points(0.5 * env.config.spacecraft.side_m, 41) - r_com
    P = np.asarray(x.r_A) + pts @ C_AB.T
    return np.min(np.sum((P / np.asarray(p.phys.axes_m)) ** 2, -1))


def _fly(env, k, p, s, max_steps=200):
    """Zero-thrust guidance steps until the episode ends; returns (final state, info, steps)."""
    for i in range(max_steps):
        s, _, _, term, trunc, info = _jit_step(env)(jax.random.fold_in(k, i), s, jnp.zeros(12), p)
        if bool(term) or bool(trunc):
            return s, info, i + 1
    raise AssertionError("episode did not end")


def _first_contact_rk4_step(env, p, s, n_max=600):
    """Index (1-based) of the first 2 s RK4 step whose end state has a sampled hull point inside,
    propagating the raw integrator (no stop condition) from s."""
    x, t = s.phys, s.t
    zero = jnp.zeros(12)
    step = jax.jit(lambda t, x: dynamics.rk4_step(env.model, p.phys, t, x, zero, env.config.sim.dt_s))
    prev = None
    for j in range(1, n_max + 1):
        x = step(t, x)
        t = t + env.config.sim.dt_s
        lv = _brute_level(env, p, x)
        if lv <= 1.0:
            return j, prev, lv
        prev = lv
    raise AssertionError("no contact")


def _away_from_site(p, along_m):
    """A surface point ``along_m`` from the site (tangentially) and its normal, and the site normal."""
    axes = np.asarray(p.phys.axes_m)
    site, n_site = np.asarray(p.site_A), np.asarray(p.normal_A)
    t1 = np.cross(n_site, [0.0, 0.0, 1.0] if abs(n_site[2]) < 0.9 else [1.0, 0.0, 0.0])
    t1 /= np.linalg.norm(t1)
    return _surface_point(axes, site + along_m * t1) + (t1,)


@pytest.mark.parametrize("still", [True, False])
def test_trajectory_into_the_surface_ends_with_contact_on_the_right_step(env64, still):
    """Descending at 5-6 cm/s onto a point 14 m from the site (outside the 10 m landing sphere), with
    a tumbling hull (w_B 0.02 rad/s) on the real asteroid, or on a still, massless one (a straight line):
    the episode ends with cause ``contact`` at the first 2 s step where sampled hull points are inside,
    frozen there, with the violation penalty."""
    k, p, s = _episode(env64, 11)
    q, n, t1 = _away_from_site(p, 14.0)
    r0 = q + 3.2 * n
    v0 = -0.055 * n + 0.01 * t1
    p2, s2 = _place(env64, p, s, r0, v0, w_B=(0.0, 0.02, -0.01), still_asteroid=still)
    j, prev, lv = _first_contact_rk4_step(env64, p2, s2)
    assert prev is not None and prev > 1.0 + 1e-5 and lv < 1.0 - 1e-5  # not a grid-resolution call
    sf, info, steps = _fly(env64, k, p2, s2)
    assert int(info["cause"]) == E.CONTACT and E.CONTACT in E.VIOLATIONS
    assert abs(float(sf.t - s2.t) - 2.0 * j) < 1e-9  # frozen on the first RK4 step in contact
    assert steps == -(-j // env64.config.sim.substeps)
    assert float(info["reward_terms"]["violation"]) == env64.config.reward.kappa
    assert not bool(info["good_landing"]) and not bool(info["good_landing_aim"])
    assert float(info["range_m"]) > env64.config.task.target_offset_m
    # the paper's simulator (no surface) flies on through
    env_np = Env("paper", surface_contact=False)
    s_np = s2
    for i in range(steps + 2):
        s_np, _, _, term, trunc, info_np = _jit_step(env_np)(jax.random.fold_in(k, i), s_np, jnp.zeros(12), p2)
        assert int(info_np["cause"]) != E.CONTACT
    assert _brute_level(env64, p2, s_np.phys) < 1.0  # inside the asteroid, and nobody noticed


def test_pass_at_known_clearance_is_not_contact(env64):
    """A straight pass (still, massless asteroid) 12 m from the site, parallel to the tangent plane
    at 8 cm/s for 60 s, its hull 5-10 cm above the surface the whole way (sampled every 0.5 s): no contact."""
    k, p, s = _episode(env64, 12)
    q, n, t1 = _away_from_site(p, 12.0)
    v0 = 0.08 * np.cross(n, t1)  # tangential, so the range to the site stays > 10 m
    # lowest hull point 7 cm above the surface at the start (found by bisection on the exact level)
    axes = jnp.asarray(p.phys.axes_m)
    p2, s2 = _place(env64, p, s, q + 3.0 * n, v0, still_asteroid=True)
    C_NB = Rotation.from_quat(np.roll(np.asarray(s2.phys.q_BN), -1)).as_matrix()
    r_com = np.asarray(dynamics.com_offset_B(env64.model, p2.phys, s2.phys.m))
    ext = np.sum(np.abs(C_NB.T @ n)) * 0.5 * env64.config.spacecraft.side_m + r_com @ (C_NB.T @ n)
    r0 = q + (ext + 0.07) * n
    p2, s2 = _place(env64, p, s, r0, v0, still_asteroid=True)
    for tt in np.arange(0.0, 60.5, 0.5):
        x = s2.phys._replace(r_A=jnp.asarray(r0 + np.asarray(v0) * tt))
        lv = _brute_level(env64, p2, x)
        assert 1.0 < lv, tt
        f = dynamics.hull_level(env64.model, p2.phys, x.r_A, x.q_BN, x.q_AN, x.m)
        clear = float(contact.clearance_lower_bound_m(axes, f))
        assert 0.0 < clear < 0.2, (tt, clear)
    for i in range(10):
        s2, _, _, term, trunc, info = _jit_step(env64)(jax.random.fold_in(k, i), s2, jnp.zeros(12), p2)
        assert int(info["cause"]) == E.RUNNING, (i, E.CAUSES[int(info["cause"])])


def test_descent_down_the_local_vertical_lands_on_the_aim_point(env64):
    """From 11.5 m above the site along its normal at 4 cm/s, real gravity and spin, no thrust: the
    episode ends ``landed`` (not contact), a good landing by both criteria (the arrival point is the
    aim point, d above the site)."""
    k, p, s = _episode(env64, 13)
    site, n = np.asarray(p.site_A), np.asarray(p.normal_A)
    p2, s2 = _place(env64, p, s, site + 11.5 * n, -0.04 * n)
    sf, info, _ = _fly(env64, k, p2, s2)
    assert int(info["cause"]) == E.LANDED, E.CAUSES[int(info["cause"])]
    assert bool(info["good_landing"]) and bool(info["good_landing_aim"])
    assert float(info["miss_aim_point_m"]) < 1.0 and float(info["arrival_angle_rad"]) < 0.1
    assert _brute_level(env64, p2, sf.phys) > 1.0


def test_good_landing_criteria_differ_off_the_vertical(env64):
    """Arriving on the 10 m sphere 40 deg off the site's local vertical, slowly: good by criterion
    ``paper`` (| |r - r_site| - d | < 1 m), not by ``aim`` (6.8 m from the aim point)."""
    k, p, s = _episode(env64, 14)
    site, n = np.asarray(p.site_A), np.asarray(p.normal_A)
    _, _, t1 = _away_from_site(p, 1.0)
    u = np.cos(np.radians(40)) * n + np.sin(np.radians(40)) * t1
    p2, s2 = _place(env64, p, s, site + 10.1 * u, -0.03 * u)
    sf, info, _ = _fly(env64, k, p2, s2)
    assert int(info["cause"]) == E.LANDED
    assert bool(info["good_landing"]) and not bool(info["good_landing_aim"])
    aim = site + 10.0 * n
    assert abs(float(info["miss_aim_point_m"]) - np.linalg.norm(np.asarray(sf.phys.r_A) - aim)) < 1e-9
    assert bool(env64.good_landing(sf, p2)) and not bool(env64.good_landing(sf, p2, "aim"))
    with pytest.raises(ValueError, match="criterion"):
        env64.good_landing(sf, p2, "nearby")
