"""Geometric feasibility of the concept of operations (approach.py), before any training: the
kinematic parallel-navigation approach flown over the Monte Carlo's own episodes."""

import numpy as np
import pytest

from asteroid_gnc.approach import navigation_floor, parallel_approach
from asteroid_gnc.env import Env

EPISODES = 300


@pytest.fixture(scope="module")
def aim():
    env = Env("aim-point", **{"sim.dtype": "float64"})
    return env, parallel_approach(env, EPISODES, seed=0, realign_deg=env.config.task.realign_deg)


def test_one_platform_alignment_loses_the_beacon_and_realignment_keeps_it(aim):
    env, g = aim
    half = 0.5 * env.config.sensors.field_of_regard_deg
    # the paper's platform, aligned once at the start: the beacon leaves the field of regard in a
    # large fraction of approaches to the aim point (the asteroid turns under the line of sight)
    assert np.mean(g.beacon_off_fixed_deg > half) > 0.10
    # re-aligned on the line of sight at realign_deg: in view in every episode, with the margin a
    # guidance period needs (the largest one-period turn of the line of sight < half - realign_deg)
    margin = half - env.config.task.realign_deg
    assert np.all(g.beacon_off_realigned_deg < half)
    assert np.all(g.max_turn_deg < margin)
    assert np.all(g.beacon_off_realigned_deg <= env.config.task.realign_deg + g.max_turn_deg + 1e-9)
    assert np.any(g.realignments > 0) and np.all(g.realignments <= 10)


def test_approach_to_the_aim_point_clears_the_surface_where_the_site_approach_does_not(aim):
    env, g = aim
    half_diagonal = np.sqrt(3) * 0.5 * env.config.spacecraft.side_m
    site = parallel_approach(Env("paper", **{"sim.dtype": "float64"}), EPISODES, seed=0)
    aim_close = np.mean(g.min_clearance_m < half_diagonal)
    site_close = np.mean(site.min_clearance_m < half_diagonal)
    assert aim_close <= 0.005  # at most 1 of 300 comes within the hull's half-diagonal of the surface
    assert site_close > aim_close  # homing on the site itself brushes the surface more often
    # the same episodes and approach law: similar durations, the aim point 10 m further from the rock
    assert abs(np.median(g.duration_s) - np.median(site.duration_s)) < 300
    assert np.all(g.duration_s > 0)


def test_hover_transfer_is_geometrically_feasible():
    """Hover-to-hover: both points see the beacon and clear the surface, and with re-alignment the
    beacon stays in the field of regard along the transfer."""
    env = Env("hover", **{"sim.dtype": "float64"})
    g = parallel_approach(env, EPISODES, seed=0, realign_deg=env.config.task.realign_deg)
    half = 0.5 * env.config.sensors.field_of_regard_deg
    assert np.all(g.beacon_off_realigned_deg < half)
    assert np.all(g.max_turn_deg < half - env.config.task.realign_deg)
    assert np.all(g.min_clearance_m > np.sqrt(3) * 0.5 * env.config.spacecraft.side_m)
    assert np.mean(g.beacon_off_fixed_deg > half) > 0.05  # one alignment would not do


def _range_bias_only_fraction(b_max: float, h_lo: float, h_hi: float, miss_m: float = 1.0) -> float:
    """P(|b| h / (1 + b) < miss) for b ~ U(+-b_max), h ~ U(h_lo, h_hi), by quadrature over h:
    b > 0 needs b < miss / (h - miss), b < 0 needs -b < miss / (h + miss)."""
    h = np.linspace(h_lo, h_hi, 200_001)
    p_b = (np.minimum(b_max, miss_m / (h - miss_m)) + np.minimum(b_max, miss_m / (h + miss_m))) / (2 * b_max)
    return float(np.trapezoid(p_b, h) / (h_hi - h_lo))


def test_navigation_floor_rules_out_one_metre_hovers_but_not_the_aim_point():
    """The miss the sensors' per-episode errors put under any policy (approach.navigation_floor),
    against closed forms: hover targets 10-300 m from the beacon carry |b| |o| of the +-5 % range
    bias, the aim point (10 m) at most (2 sin(phi_max / 2) + b_max) d / (1 - b_max)."""
    n = 3000
    hover = Env("hover", **{"sim.dtype": "float64"})
    f = navigation_floor(hover, n, seed=0)
    t, z = hover.config.task, hover.config.sensors
    assert np.all(f.floor_m >= f.range_part_m - 1e-9)  # a rotation keeps |o|: the range part is a floor
    p = _range_bias_only_fraction(z.range_bias_max, *t.hover_height_range_m)
    se = np.sqrt(p * (1 - p) / n)
    assert abs(np.mean(f.range_part_m < 1.0) - p) < 4 * se  # ~22 %
    assert np.mean(f.floor_m < 1.0) < 0.25  # no policy reaches 99 % good hovers with these sensors
    aim = Env("aim-point", **{"sim.dtype": "float64"})
    g = navigation_floor(aim, n, seed=0)
    d, z = aim.config.task.target_offset_m, aim.config.sensors
    np.testing.assert_allclose(g.target_distance_m, d, rtol=1e-12)
    bound = (2 * np.sin(np.radians(z.asteroid_attitude_error_deg) / 2) + z.range_bias_max) * d / (1 - z.range_bias_max)
    assert np.all(g.floor_m <= bound) and bound < 1.0  # every aim-point landing is within reach
    with pytest.raises(ValueError, match="virtual-seeker mode"):
        navigation_floor(Env("paper"), 10, seed=0)


def test_asteroid_carried_seeker_frame_keeps_the_approach_elevation_the_inertial_one_loses(aim):
    """Holding the line of sight still in the inertial frame (the paper's seeker), the asteroid turns
    the aim point's horizontal plane under it: some approaches arrive low over the plane, or from below
    it. Held still in the asteroid frame (task.seeker_frame = "asteroid"), the approach is a straight
    line in A and arrives at the elevation it starts with (>= 20 deg in every episode here), with the
    beacon kept in view by the same re-alignment."""
    env, g = aim
    carried = Env("aim-point", **{"sim.dtype": "float64", "task.seeker_frame": "asteroid"})
    h = parallel_approach(carried, EPISODES, seed=0, realign_deg=carried.config.task.realign_deg)
    elev_inertial, elev_carried = 90.0 - g.arrival_angle_deg, 90.0 - h.arrival_angle_deg
    assert np.mean(elev_inertial < 20.0) > 0.01 and elev_inertial.min() < 0.0
    assert elev_carried.min() > 20.0
    half = 0.5 * env.config.sensors.field_of_regard_deg
    assert np.all(h.beacon_off_realigned_deg < half)
    assert np.all(h.max_turn_deg < half - carried.config.task.realign_deg)
    assert np.all(h.min_clearance_m > np.sqrt(3) * 0.5 * env.config.spacecraft.side_m)
    np.testing.assert_allclose(h.duration_s, g.duration_s)  # the same range law: the same durations


def _episode_inputs(env, n, seed):
    """The sampled parameters and the start state of ``n`` episodes, as the Monte Carlo draws them."""
    import jax

    from asteroid_gnc import scenario

    def one(i):
        kp, kr, _, _ = jax.random.split(jax.random.fold_in(jax.random.PRNGKey(seed), i), 4)
        p = env.sample_params(kp)
        return p, scenario.sample_initial_state(None, env.config, p, scenario.UniformBlock(kr, 16, env.dtype))

    p, st = jax.jit(jax.vmap(one))(np.arange(n))
    return [jax.tree.map(lambda a, i=i: a[i], (p, st)) for i in range(n)]


def _dcm_NB(q):
    """B -> N rotation matrix of a scalar-first unit quaternion q_BN (independent of the package's)."""
    w, x, y, z = np.asarray(q, float)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _ratio(F_B, thrust_max, dirs):
    pos = np.clip(dirs, 0, None).T @ thrust_max
    neg = np.clip(-dirs, 0, None).T @ thrust_max
    return np.max(np.abs(F_B) / np.where(F_B >= 0, pos, neg))


def test_thrust_feasibility_against_closed_forms():
    """Spin about the symmetry axis at a constant rate, point-mass gravity, no SRP: holding the aim
    point needs m0 (w x (w x T) + mu T / |T|^3), constant in time (w along the x axis); with no spin, the approach needs
    the range law's braking v0 / (2 tau) along the line plus the gravity along it. Both against NumPy
    (quaternion to matrix, the thrust each body direction can give with the failure applied), 1e-9."""
    from asteroid_gnc.approach import thrust_feasibility

    base = {"sim.dtype": "float64", "asteroid.gravity_model": "point_mass", "asteroid.srp_max_ms2": 0.0,
            "task.seeker_frame": "asteroid", "spacecraft.failure_probability": 1.0}  # fmt: skip
    n = 6
    spun = Env("aim-point", **base, **{"asteroid.nutation_range_deg": (0.0, 0.0),
                                        "asteroid.spin_rate_range_rads": (1e-3, 2e-3)})  # fmt: skip
    f = thrust_feasibility(spun, n, seed=4)
    dirs = np.asarray(spun.model.directions)
    for i, (p, st) in enumerate(_episode_inputs(spun, n, 4)):
        T = np.asarray(p.site_A + p.target_rel_A)
        w = np.array([float(p.phys.omega0), 0.0, 0.0])  # nutation 0: about the symmetry (x) axis
        mu = float(p.phys.mu)
        a_req = np.cross(w, np.cross(w, T)) + mu * T / np.linalg.norm(T) ** 3
        F_B = float(p.phys.m0) * (_dcm_NB(st.q_BN).T @ a_req)
        assert f.hold_ratio[i] == pytest.approx(_ratio(F_B, np.asarray(p.phys.thrust_max_N), dirs), rel=1e-9)
    assert np.all(f.feasible == ((f.path_ratio <= 1) & (f.hold_ratio <= 1)))

    still = Env("aim-point", **base, **{"asteroid.spin_rate_range_rads": (0.0, 0.0)})
    g = thrust_feasibility(still, n, seed=4)
    cfg = still.config
    v0, tau, P = cfg.reward.v0_ms, cfg.reward.tau_s, cfg.sim.guidance_period_s
    for i, (p, st) in enumerate(_episode_inputs(still, n, 4)):
        T = np.asarray(p.site_A + p.target_rel_A)
        rel = np.asarray(st.r_A) - T
        rho, u = np.linalg.norm(rel), rel / np.linalg.norm(rel)
        C_BA = _dcm_NB(st.q_BN).T  # the body held in A (A = N while the asteroid does not turn)
        mu, m0 = float(p.phys.mu), float(p.phys.m0)
        worst = 0.0
        for _ in range(still.max_steps):
            going = rho > 0.5
            v = min(v0, np.sqrt(v0 * rho / tau)) if going else 0.0
            brake = 0.5 * v0 / tau if going and v < v0 else 0.0
            r = T + rho * u
            a_req = brake * u + mu * r / np.linalg.norm(r) ** 3
            worst = max(worst, _ratio(m0 * C_BA @ a_req, np.asarray(p.phys.thrust_max_N), dirs))
            rho = max(rho - v * P, 0.5)
        assert g.path_ratio[i] == pytest.approx(worst, rel=1e-9)
    # spinning asks for more: the same episodes at 1e-3 to 2e-3 rad/s need more force than at rest
    assert f.required_N.mean() > g.required_N.mean() and f.required_N.max() > g.required_N.max()
