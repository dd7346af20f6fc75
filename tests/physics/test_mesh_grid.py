"""The grid surrogate of a mesh body (physics.mesh_grid) against the exact model it stands in for.

Body: the first body of the irregular bank at icosphere level 2 (320 faces), a coarse grid (24, 24, 48)
so that building it takes seconds. Reference: the exact polyhedral field (physics.polyhedron, float64)
and the exact hull-against-faces contact (physics.mesh.box_touches_mesh).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import asteroid_gnc
from asteroid_gnc.config import make_config
from asteroid_gnc.overrides import with_overrides
from asteroid_gnc.physics import mesh, mesh_grid, polyhedron, quaternion

asteroid_gnc.enable_x64()

SHAPE = (24, 24, 48)


@pytest.fixture(scope="module")
def body():
    bank = mesh.bank_for("irregular", (1, 0, 2, 0.12, 4, (0.5, 1.0)))
    return bank, mesh_grid.build(bank.vertices, bank.faces, SHAPE)


def _directions(n, seed):
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _rel_errors(bank, grid, pts):
    v = jnp.asarray(bank.vertices[0])
    exact = np.asarray(polyhedron.acceleration(v, bank.faces, 1.0 / polyhedron.G_SI, jnp.asarray(pts)))
    approx = np.asarray(jax.vmap(lambda p: mesh_grid.acceleration_unit(grid, 0, p))(jnp.asarray(pts)))
    return np.linalg.norm(approx - exact, axis=1) / np.linalg.norm(exact, axis=1)


def test_nodes_reproduce_the_exact_field(body):
    """At the nodes themselves the interpolation returns the stored exact field (to float64 rounding)."""
    bank, grid = body
    _, _, dirs = mesh_grid.node_directions(*SHAPE[1:])
    s = np.linspace(np.log(mesh_grid.RHO_0), np.log(grid.rho_top + mesh_grid.RHO_0), SHAPE[0])
    rho = np.exp(s) - mesh_grid.RHO_0
    i, j, k = 5, 7, 11
    pt = grid.base[0, j, k] * (1.0 + rho[i]) * dirs[j, k]
    err = _rel_errors(bank, grid, pt[None])
    assert err[0] < 1e-9


@pytest.mark.parametrize(
    "altitude, median_max, p99_max",
    # measured on this body and grid: median 3.2e-3 / 1.5e-3 / 1.1e-4, p99 1.3e-2 / 4.1e-3 / 2.8e-4;
    # the bounds are twice that
    [(0.03, 6.5e-3, 2.6e-2), (0.3, 3e-3, 8e-3), (3.0, 2.2e-4, 5.6e-4)],
)
def test_field_error_by_altitude(body, altitude, median_max, p99_max):
    """Relative error |g_grid - g_exact| / |g_exact| at 2,000 random points at a given altitude above
    the surface (unit size: the body's longest semi-extent is 1), median and 99th percentile."""
    bank, grid = body
    d = _directions(2000, 1)
    H = mesh_grid.outer_radius(bank.vertices[0][bank.faces], d)
    err = _rel_errors(bank, grid, d * (H + altitude)[:, None])
    assert np.median(err) < median_max
    assert np.percentile(err, 99) < p99_max


def test_far_field_is_the_point_mass(body):
    """Beyond the grid (12 sizes over the lowest surface) the rest of the field falls as r^-4: at 40
    body sizes the surrogate agrees with the exact field to 1e-5 (measured 4.9e-6)."""
    bank, grid = body
    pts = _directions(200, 2) * 40.0
    err = _rel_errors(bank, grid, pts)
    assert err.max() < 1e-5


def test_radius_map_is_the_outermost_crossing(body):
    """H at the nodes is where the ray meets the mesh: the point just below is inside the body
    (solid-angle sum 4 pi), just above outside (0)."""
    bank, grid = body
    _, _, dirs = mesh_grid.node_directions(*SHAPE[1:])
    d = dirs.reshape(-1, 3)[::37]
    h = grid.height[0].reshape(-1)[::37]
    v = jnp.asarray(bank.vertices[0])
    below = np.asarray(polyhedron.solid_angle_sum(v, bank.faces, jnp.asarray(d * (h - 1e-6)[:, None])))
    above = np.asarray(polyhedron.solid_angle_sum(v, bank.faces, jnp.asarray(d * (h + 1e-6)[:, None])))
    np.testing.assert_allclose(below, 4 * np.pi, atol=1e-6)
    np.testing.assert_allclose(above, 0.0, atol=1e-6)
    assert np.all(grid.base <= grid.height)


def test_contact_agrees_with_the_exact_hull_test(body):
    """The surrogate's contact (a corner or the centre of the cube at or below the radius map) against
    the exact one (a face meeting the cube) for 600 cubes of half side 0.01 at random attitudes, their
    centres 0.05 above or 0.02 below the surface along the radial line: the two agree on every cube
    clear of the surface by more than the map's interpolation error."""
    bank, grid = body
    tri = jnp.asarray(bank.vertices[0][bank.faces])
    poly = polyhedron.prepare(jnp.asarray(bank.vertices[0]), bank.faces)
    d = _directions(600, 3)
    H = mesh_grid.outer_radius(bank.vertices[0][bank.faces], d)
    lift = np.where(np.arange(600) % 2 == 0, 0.05, -0.02)
    centres = d * (H + lift)[:, None]
    q = np.random.default_rng(4).normal(size=(600, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    dcm = np.stack([np.asarray(quaternion.to_dcm(jnp.asarray(x))) for x in q])
    half = 0.01
    exact = np.asarray(
        jax.vmap(lambda c, m: mesh.box_touches_mesh(tri, poly, c, m, half))(jnp.asarray(centres), jnp.asarray(dcm))
    )
    grid_hit = np.asarray(
        jax.vmap(lambda c, m: mesh_grid.box_touches_surface(grid, 0, c, m, half))(
            jnp.asarray(centres), jnp.asarray(dcm)
        )
    )
    assert not exact[lift > 0].any() and exact[lift < 0].all()  # the poses are what they say
    np.testing.assert_array_equal(grid_hit, exact)


def test_cache_round_trip_and_a_bad_file_is_rebuilt(tmp_path, monkeypatch):
    monkeypatch.setenv("ASTEROID_GNC_CACHE", str(tmp_path))
    bank = mesh.bank_for("irregular", (1, 0, 1, 0.12, 4, (0.5, 1.0)))
    shape = (6, 6, 12)
    mesh_grid.grid_for.cache_clear()
    first = mesh_grid.grid_for(bank, shape)
    (path,) = list(tmp_path.iterdir())
    mesh_grid.grid_for.cache_clear()
    again = mesh_grid.grid_for(bank, shape)
    np.testing.assert_array_equal(again.q, first.q)
    assert again.rho_top == first.rho_top and again == first
    path.write_bytes(b"not a grid")
    mesh_grid.grid_for.cache_clear()
    rebuilt = mesh_grid.grid_for(bank, shape)
    np.testing.assert_array_equal(rebuilt.q, first.q)
    mesh_grid.grid_for.cache_clear()


def test_config_rejects_a_grid_without_a_mesh_and_bad_shapes():
    with pytest.raises(ValueError, match="mesh_field"):
        with_overrides(make_config("aim-point"), {"asteroid.mesh_field": "grid"})
    with pytest.raises(ValueError, match="mesh_field"):
        with_overrides(make_config("itokawa"), {"asteroid.mesh_field": "coarse"})
    for bad in [(1, 8, 8), (8, 8), (8, 8, 2), (8.0, 8, 8), (400, 100, 200)]:
        with pytest.raises(ValueError, match="mesh_grid_shape"):
            with_overrides(make_config("itokawa"), {"asteroid.mesh_grid_shape": bad})


@pytest.fixture(autouse=True)
def _cache_in_tmp(tmp_path_factory, monkeypatch):
    """Grids built here are cached in a temporary folder, not the user's cache."""
    monkeypatch.setenv("ASTEROID_GNC_CACHE", str(tmp_path_factory.getbasetemp() / "mesh-grids"))


def _irregular_env(**over):
    from asteroid_gnc.env import Env

    return Env(
        "irregular",
        dtype="float64",
        asteroid__irregular_bodies=2,
        asteroid__irregular_level=2,
        asteroid__mesh_grid_shape=SHAPE,
        **over,
    )


def test_grid_gravity_in_the_dynamics_is_the_scaled_surrogate_and_near_the_exact():
    """The simulator's field on the grid (``asteroid.mesh_field = "grid"``) is G rho s g_1(r / s) of the
    body it drew, and within the surrogate's error of the exact simulator's field for the same episode
    (3, 30 and 600 m along the site's normal: measured 0.2-0.5 %, bound 2 %)."""
    from asteroid_gnc.physics import dynamics

    exact, grid = _irregular_env(), _irregular_env(asteroid__mesh_field="grid")
    assert grid.model.gravity == "grid" and exact.model.gravity == "polyhedron"
    for k in jax.random.split(jax.random.PRNGKey(5), 3):
        p = grid.sample_params(k)
        r = np.asarray(p.site_A) + np.asarray(p.normal_A) * np.array([[3.0], [30.0], [600.0]])
        got = np.asarray(jax.vmap(lambda x: dynamics.gravity_A(grid.model, p.phys, x))(jnp.asarray(r)))
        want = np.asarray(jax.vmap(lambda x: dynamics.gravity_A(exact.model, p.phys, x))(jnp.asarray(r)))
        s, b = float(p.phys.shape_scale), int(p.phys.shape_index)
        vol = float(grid.model.grid.volume[b])
        g1 = np.asarray(jax.vmap(lambda x: mesh_grid.acceleration_unit(grid.model.grid, b, x))(jnp.asarray(r / s)))
        np.testing.assert_allclose(got, float(p.phys.mu) / (s**3 * vol) * s * g1, rtol=1e-12)
        err = np.linalg.norm(got - want, axis=1) / np.linalg.norm(want, axis=1)
        assert err.max() < 2e-2, err


def test_an_episode_on_the_grid_follows_the_exact_one():
    """The same episode, thrusters off, 50 guidance steps (300 s, 29 m travelled) on the grid and on the
    exact model: the positions part by less than 1 mm (measured 0.07 mm)."""
    exact, grid = _irregular_env(), _irregular_env(asteroid__mesh_field="grid")
    key = jax.random.PRNGKey(11)
    p = exact.sample_params(key)
    outs = []
    for env in (exact, grid):
        state, _ = env.reset(key, p)
        step = jax.jit(env.step)
        for i in range(50):
            state, *_ = step(jax.random.fold_in(key, i), state, jnp.zeros(len(env.model.positions_m)), p)
        outs.append(np.asarray(state.phys.r_A))
    gap = np.linalg.norm(outs[0] - outs[1])
    assert gap < 1e-3, f"gap {gap:.2e} m"
