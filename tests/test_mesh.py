"""Mesh bodies (:mod:`asteroid_gnc.physics.mesh`): banks, hull contact against brute force, ray casts,
area-uniform landing sites."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from asteroid_gnc.physics import mesh, polyhedron

jax.config.update("jax_enable_x64", True)


def _clip_polygon(poly, axis, sign, h):
    """Sutherland-Hodgman: keep the part of polygon ``poly`` (list of 3-vectors) with sign*x[axis] <= h."""
    out = []
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        da, db = sign * a[axis] - h, sign * b[axis] - h
        if da <= 0:
            out.append(a)
        if (da < 0 < db) or (db < 0 < da):
            t = da / (da - db)
            out.append(a + t * (b - a))
    return out


def _brute_force_overlap(tri_box, h):
    """Independent check: clip the triangle (in the box frame) by the box's six planes; it meets the
    box iff something is left."""
    poly = [np.asarray(p, float) for p in tri_box]
    for axis in range(3):
        for sign in (1.0, -1.0):
            poly = _clip_polygon(poly, axis, sign, h)
            if not poly:
                return False
    return True


def _random_rotation(rng):
    q = rng.standard_normal(4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_box_triangle_overlap_matches_polygon_clipping():
    # 4,000 random triangles near a rotated cube (half side 1 m): the separating-axis test agrees with
    # clipping the triangle by the cube's planes on every one that is not within 1e-9 m of grazing
    rng = np.random.default_rng(0)
    h = 1.0
    agree = hits = 0
    for _ in range(4000):
        R = _random_rotation(rng)
        centre = rng.uniform(-0.5, 0.5, 3)
        tri = rng.uniform(-2.5, 2.5, (1, 3, 3)) * rng.uniform(0.1, 1.0)
        got = bool(mesh.box_touches_triangles(jnp.asarray(tri), jnp.asarray(centre), jnp.asarray(R), h)[0])
        local = (tri[0] - centre) @ R
        want = _brute_force_overlap(local, h)
        hits += want
        agree += got == want
    assert hits > 800  # the sample holds many overlaps and many misses
    assert agree == 4000


def test_first_true_lists_the_first_true_entries_in_order():
    # against NumPy's flatnonzero, padded with the fill: none, a few, exactly k and more than k True
    rng = np.random.default_rng(5)
    fn = jax.jit(lambda m: mesh.first_true(m, 8, -7))
    for density in (0.0, 0.001, 0.004, 0.02, 0.5, 1.0):
        for _ in range(20):
            m = rng.uniform(size=1000) < density
            want = np.full(8, -7)
            nz = np.flatnonzero(m)[:8]
            want[: len(nz)] = nz
            assert np.array_equal(np.asarray(fn(jnp.asarray(m))), want)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_the_faces_picked_for_the_full_test_give_the_verdict_of_every_face(dtype):
    # box_touches_mesh tests in full only the faces whose bounding spheres reach the cube's; against
    # the same separating-axis test on every face of Itokawa (1,000 faces, unit size, a 2 m hull at its
    # true size), at 3,000 poses from 2 m inside to 3 m above the surface, grazing ones among them
    import asteroid_gnc

    asteroid_gnc.enable_x64()
    bank = mesh.bank_for("itokawa_1000")
    poly = jax.tree.map(lambda a: a[0].astype(dtype), bank.tables("float64"))
    tri = jnp.moveaxis(poly.face_v, 0, 1)
    half = jnp.asarray(1.0 / float(bank.unit_m[0]), dtype)
    rng = np.random.default_rng(7)
    f = rng.integers(tri.shape[0], size=3000)
    nrm = np.asarray(mesh.face_normals(tri))[f]
    depth = rng.uniform(-2.0, 3.0, (3000, 1)) * float(half)  # in half sides: inside, grazing, clear
    centres = jnp.asarray(np.asarray(tri.mean(axis=1))[f] + nrm * depth, dtype)
    dcm = jnp.asarray(np.stack([_random_rotation(rng) for _ in range(3000)]), dtype)
    got = jax.jit(jax.vmap(lambda c, m: mesh.box_touches_mesh(tri, poly, c, m, half)))(centres, dcm)
    every = jax.jit(jax.vmap(lambda c, m: jnp.any(mesh.box_touches_triangles(tri, c, m, half))))(centres, dcm)
    inside = jax.jit(jax.vmap(lambda c: polyhedron._block_terms(poly, c[None, :])[4][0] > 2 * np.pi))(centres)
    want = np.asarray(every) | np.asarray(inside)
    assert 500 < int(want.sum()) < 2500  # many contacts and many misses
    assert np.array_equal(np.asarray(got), want)


def test_box_inside_mesh_and_outside():
    v, f = polyhedron.icosphere(2)
    v = v / np.linalg.norm(v, axis=-1, keepdims=True) * 20.0
    poly = polyhedron.prepare(v, f)
    tri = jnp.asarray(v[f])
    I = jnp.eye(3)
    # well inside: no face meets the cube, the centre test reports it
    assert not bool(jnp.any(mesh.box_touches_triangles(tri, jnp.zeros(3), I, 1.0)))
    assert bool(mesh.box_touches_mesh(tri, poly, jnp.zeros(3), I, 1.0))
    # outside, clear by 0.5 m of the circumscribed sphere: no contact
    assert not bool(mesh.box_touches_mesh(tri, poly, jnp.asarray([21.0 + 3**0.5 + 0.5, 0, 0]), I, 1.0))
    # straddling a face
    assert bool(mesh.box_touches_mesh(tri, poly, jnp.asarray([19.5, 0.0, 0.0]), I, 1.0))


def test_segment_hits_matches_sphere_intersection():
    v, f = polyhedron.icosphere(3)
    v = v / np.linalg.norm(v, axis=-1, keepdims=True) * 10.0
    tri = jnp.asarray(v[f])
    rng = np.random.default_rng(1)
    inscribed = np.min(np.linalg.norm(v[f].mean(axis=1), axis=-1))  # radius of the faces' nearest points
    checked = 0
    for _ in range(300):
        p, q = rng.uniform(-20, 20, 3), rng.uniform(-20, 20, 3)
        d = q - p
        t = np.clip(-(p @ d) / (d @ d), 0.0, 1.0)
        closest = np.linalg.norm(p + t * d)
        ends_out = min(np.linalg.norm(p), np.linalg.norm(q)) > 10.0
        if not ends_out or inscribed - 0.2 < closest < 10.2:
            continue  # an end inside, or the segment grazing the faceted sphere: skip
        checked += 1
        assert bool(mesh.segment_hits_mesh(tri, jnp.asarray(p), jnp.asarray(q))) == (closest < inscribed)
    assert checked > 100


def test_irregular_bank_is_closed_principal_and_unit():
    bank = mesh.bank_for("irregular", (4, 7, 2, 0.15, 3, (0.5, 0.9)))
    assert bank.size == 4 and bank.n_faces == 320
    for v in bank.vertices:
        polyhedron.topology(bank.faces, len(v))
        J = np.asarray(polyhedron.inertia_tensor(v, bank.faces, 1.0))
        assert np.max(np.abs(J - np.diag(np.diag(J)))) < 1e-9 * np.max(np.abs(J))
        assert np.all(np.diff(np.diag(J)) >= 0)  # x least inertia, z greatest
        np.testing.assert_allclose(np.asarray(polyhedron.centroid(v, bank.faces)), 0.0, atol=1e-12)
        half = 0.5 * (v.max(0) - v.min(0))
        assert abs(half.max() - 1.0) < 1e-12
    assert bank_digest_differs()


def bank_digest_differs():
    a = mesh.bank_for("irregular", (2, 1, 1, 0.1, 2, (0.5, 0.9)))
    b = mesh.bank_for("irregular", (2, 2, 1, 0.1, 2, (0.5, 0.9)))
    return hash(a) != hash(b) and a != b


def test_shape_bank_is_principal_frame_of_the_shipped_model():
    bank = mesh.bank_for("eros_1708")
    v = bank.vertices[0]
    J = np.asarray(polyhedron.inertia_tensor(v, bank.faces, 1.0))
    assert np.max(np.abs(J - np.diag(np.diag(J)))) < 1e-9 * np.max(np.abs(J))
    assert bank.semi_extent[0, 0] == pytest.approx(1.0)


def test_sites_are_area_uniform_and_unreachable_ones_counted():
    # a sphere with one face 10x bigger by area weight: the chi-square of face counts over 6,000 sites
    v, f = polyhedron.icosphere(1)  # 80 faces
    v = v / np.linalg.norm(v, axis=-1, keepdims=True) * 100.0
    tri = jnp.asarray(v[f])
    area = np.asarray(0.5 * np.linalg.norm(np.cross(v[f][:, 1] - v[f][:, 0], v[f][:, 2] - v[f][:, 0]), axis=-1))
    from asteroid_gnc.scenario import UniformBlock

    def draw(key):
        U = UniformBlock(key, 3 * 4, jnp.float64)
        return mesh.sample_site(U, tri, jnp.asarray(area), 4, 500.0)

    keys = jax.random.split(jax.random.PRNGKey(0), 6000)
    site, normal, rejected, ok = jax.vmap(draw)(keys)
    assert bool(jnp.all(ok)) and int(jnp.sum(rejected)) == 0  # a convex body: every site reachable
    # each site lies on its face's plane, with the face's outward normal
    assert (
        float(
            jnp.max(
                jnp.abs(
                    jnp.sum(normal * site, -1)
                    - jnp.sum(
                        normal * tri[jnp.argmax(jnp.sum(normal[:, None] * tri.mean(1)[None], -1), axis=1)].mean(1), -1
                    )
                )
            )
        )
        < 1e-6
    )
    face = np.argmax(np.asarray(normal) @ np.asarray(mesh.face_normals(tri)).T, axis=1)
    counts = np.bincount(face, minlength=80)
    expect = 6000 * area / area.sum()
    chi2 = float(np.sum((counts - expect) ** 2 / expect))
    assert chi2 < 79 + 4 * np.sqrt(2 * 79)  # 4 sigma of chi-square with 79 degrees of freedom
    # inside a shell (a sphere within a bigger one, faces of the outer seen from inside): every
    # candidate's corridor crosses the outer shell, so none is reachable and all are counted
    outer = np.concatenate([v[f] * 3.0])
    both = jnp.asarray(np.concatenate([v[f], outer]))
    area2 = np.concatenate([area, np.zeros(80)])
    U = UniformBlock(jax.random.PRNGKey(3), 12, jnp.float64)
    _, _, rej, ok = mesh.sample_site(U, both, jnp.asarray(area2), 4, 500.0)
    assert not bool(ok) and int(rej) == 4


# ------------------------------------------------------------------------------------------ in the simulator
def _small_irregular_env():
    import asteroid_gnc
    from asteroid_gnc.config import make_config
    from asteroid_gnc.env import Env

    asteroid_gnc.enable_x64()
    cfg = make_config("irregular", asteroid__irregular_bodies=3, asteroid__irregular_level=2)
    return Env(cfg)


def _inside_by_parity(tris, p):
    """Independent inside test: parity of the crossings of a ray from p along a fixed odd direction."""
    d = np.array([0.5731, 0.3127, 0.7571])
    d /= np.linalg.norm(d)
    v0, v1, v2 = tris[:, 0], tris[:, 1], tris[:, 2]
    e1, e2 = v1 - v0, v2 - v0
    h = np.cross(d, e2)
    a = np.einsum("ij,ij->i", e1, h)
    ok = np.abs(a) > 1e-14
    f = 1.0 / np.where(ok, a, 1.0)
    s = p - v0
    u = f * np.einsum("ij,ij->i", s, h)
    q = np.cross(s, e1)
    v = f * (q @ d)
    t = f * np.einsum("ij,ij->i", e2, q)
    return int(np.sum(ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0))) % 2 == 1


def test_mesh_gravity_in_the_dynamics_is_the_scaled_polyhedron():
    from asteroid_gnc import scenario
    from asteroid_gnc.physics import dynamics, gravity

    env = _small_irregular_env()
    keys = jax.random.split(jax.random.PRNGKey(5), 3)
    for k in keys:
        p = env.sample_params(k)
        tri = np.asarray(scenario.mesh_faces_A(env.config, p))
        bank = scenario.mesh_bank(env.config)
        verts = np.asarray(bank.vertices[int(p.phys.shape_index)]) * float(p.phys.shape_scale)
        rho = float(p.phys.mu) / (gravity.G_SI * float(polyhedron.volume(verts, bank.faces)))
        assert rho == pytest.approx(float(p.density), rel=1e-9)
        r = np.asarray(p.site_A) + np.asarray(p.normal_A) * np.array([[3.0], [30.0], [600.0]])
        got = np.asarray(jax.vmap(lambda x: dynamics.gravity_A(env.model, p.phys, x))(jnp.asarray(r)))
        want = np.asarray(polyhedron.acceleration(verts, bank.faces, rho, r))
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=0)
        assert tri.shape == (bank.n_faces, 3, 3)


def test_hull_contact_on_a_mesh_matches_brute_force():
    # 600 random hull poses within 4 m of the surface of a random body: the simulator's contact test
    # agrees with the independent one (every face clipped by the cube, plus an inside test by ray parity)
    from asteroid_gnc import scenario
    from asteroid_gnc.physics import dynamics

    env = _small_irregular_env()
    p = env.sample_params(jax.random.PRNGKey(11))
    tri = np.asarray(scenario.mesh_faces_A(env.config, p))
    rng = np.random.default_rng(2)
    touch_fn = jax.jit(lambda r, q, m: dynamics.hull_touches(env.model, p.phys, r, q, jnp.asarray([1.0, 0, 0, 0]), m))
    hits = 0
    for _ in range(600):
        f = rng.integers(len(tri))
        base = tri[f].mean(axis=0)
        nrm = np.cross(tri[f][1] - tri[f][0], tri[f][2] - tri[f][0])
        nrm /= np.linalg.norm(nrm)
        r = base + nrm * rng.uniform(-2.0, 4.0) + rng.uniform(-1.0, 1.0, 3)
        q = rng.standard_normal(4)
        q /= np.linalg.norm(q)
        m = float(p.phys.m0) - rng.uniform(0, 10)
        got = bool(touch_fn(jnp.asarray(r), jnp.asarray(q), jnp.asarray(m)))
        # independent: the cube's centre and axes from the same mass model, in A (q_AN = identity)
        dcm_AB = _dcm_AB(q)
        r_com = np.asarray(dynamics.com_offset_B(env.model, p.phys, jnp.asarray(m)))
        centre = r - dcm_AB @ r_com
        local = (tri - centre) @ dcm_AB
        want = any(_brute_force_overlap(t, 1.0) for t in local) or _inside_by_parity(tri, centre)
        hits += want
        assert got == want
    assert 100 < hits < 500


def _dcm_AB(q):
    """Body axes in N (= A here) as columns, from q_BN (scalar first), written out independently."""
    w, x, y, z = q
    # C_BN maps N components to B; its transpose has the body axes as columns
    C_BN = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w)],
            [2 * (x * y - z * w), 1 - 2 * (x * x + z * z), 2 * (y * z + x * w)],
            [2 * (x * z + y * w), 2 * (y * z - x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    return C_BN.T


def test_itokawa_sites_lie_on_the_mesh_with_clear_aim_points():
    import asteroid_gnc
    from asteroid_gnc import scenario
    from asteroid_gnc.config import make_config
    from asteroid_gnc.env import Env

    asteroid_gnc.enable_x64()
    env = Env(make_config("itokawa"))
    keys = jax.random.split(jax.random.PRNGKey(0), 64)
    p = jax.vmap(env.sample_params)(keys)
    tri = np.asarray(scenario.mesh_faces_A(env.config, jax.tree.map(lambda a: a[0], p)))
    poly = polyhedron.prepare(
        np.asarray(scenario.mesh_bank(env.config).vertices[0]) * float(p.phys.shape_scale[0]),
        scenario.mesh_bank(env.config).faces,
    )
    n_faces = np.asarray(mesh.face_normals(jnp.asarray(tri)))
    for i in range(64):
        site, nrm = np.asarray(p.site_A[i]), np.asarray(p.normal_A[i])
        f = int(np.argmax(n_faces @ nrm))
        assert abs((site - tri[f][0]) @ n_faces[f]) < 1e-6  # on its face's plane
        aim = site + env.config.task.target_offset_m * nrm
        assert float(polyhedron.solid_angle_sum(poly, None, aim)) < 1e-6  # the aim point is outside
    assert float(np.mean(np.asarray(p.site_reachable))) > 0.99


@pytest.mark.parametrize("preset", ["itokawa", "eros-shaped", "irregular"])
def test_near_faces_cover_every_face_a_hull_can_touch(preset):
    # the contact test gives the full separating-axis test to the faces whose bounding spheres reach
    # the cube's circumsphere, at most NEAR_FACES of them: exact while no more come that close. Checked
    # with a wider radius (the hull's circumradius about its centre of mass: half-diagonal + centre-of-
    # mass offset), at 2,000 centre-of-mass positions within 3 m of the surface of the smallest bodies
    import asteroid_gnc
    from asteroid_gnc import scenario
    from asteroid_gnc.config import make_config
    from asteroid_gnc.env import Env

    asteroid_gnc.enable_x64()
    lo = make_config(preset).asteroid.shape_size_range_m
    over = {} if lo is None else {"asteroid__shape_size_range_m": (lo[0], lo[0])}
    env = Env(make_config(preset, **over))
    cfg = env.config
    radius = 0.5 * 3**0.5 * cfg.spacecraft.side_m + 3**0.5 * cfg.spacecraft.com_offset_max_m
    rng = np.random.default_rng(0)
    worst = 0
    for k in range(4):
        p = env.sample_params(jax.random.PRNGKey(k))
        tri = scenario.mesh_faces_A(cfg, p)
        f = rng.integers(tri.shape[0], size=500)
        nrm = np.asarray(mesh.face_normals(tri))[f]
        pts = np.asarray(tri.mean(axis=1))[f] + nrm * rng.uniform(0.0, 3.0, (500, 1))
        counts = jax.vmap(lambda x: mesh.near_face_count(tri, x, radius))(jnp.asarray(pts))
        worst = max(worst, int(jnp.max(counts)))
    assert worst < mesh.NEAR_FACES


def test_mesh_config_errors_are_clear():
    from asteroid_gnc.config import make_config

    with pytest.raises(ValueError, match="asteroid.shape.*allowed.*irregular.*itokawa_4998"):
        make_config("paper", asteroid__shape="bennu")
    with pytest.raises(ValueError, match="shape_size_range_m.*required"):
        make_config("paper", asteroid__shape="irregular")
    with pytest.raises(ValueError, match="irregular_bodies"):
        make_config("irregular", asteroid__irregular_bodies=0)
    with pytest.raises(ValueError, match="approach_axis"):
        make_config("paper", initial__approach_axis="up")


def test_fields_lists_the_shape_presets(capsys):
    from asteroid_gnc.cli import main

    assert main(["fields", "--preset", "eros-shaped"]) == 0
    out = capsys.readouterr().out
    assert all(p in out.splitlines()[0] for p in ("itokawa", "eros-shaped", "irregular"))
    assert "asteroid.shape = 'eros_7790'" in out
