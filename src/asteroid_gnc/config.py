"""Configuration: one frozen dataclass per concern, presets built from the paper's tables.

Every number carries its unit in its name and its source in its comment. Presets:

* ``paper``: the paper's test conditions (Tables 2-5, 7), ellipsoid gravity.
* ``paper-train``: as the paper trains: point-mass gravity (same GM distribution as the test).
* ``increased-variation``: the paper's section of that name (biases 0.1, f_min 0.40, spin up to
  6e-4 rad/s, centre-of-mass variation 0.2 m).
* ``small-lander``: 20 cm cube, 5 kg, 10 mN thrusters; geometry and adaptation ranges scaled.
* ``aim-point``, ``hover``: the paper's concept of operations (task modes ``aim_point``, ``hover``):
  a virtual seeker on the point d above the site, or on a hovering point (docs/conops.md).
* ``reference-code``: the authors' reference code where it differs (SRP 1e-6, Isp 210 s, triaxial
  asteroids up to 400 m).

Overrides by field name: ``make_config("paper", srp_max_ms2=1e-6)`` or ``"asteroid.srp_max_ms2"``
(the keys, the value parsing and the field listing are in :mod:`.overrides`). An impossible value
raises ``ValueError`` naming the field and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field

from .physics.spacecraft import PAPER_THRUSTER_POSITIONS_M

#: task modes (``task.target``)
TARGETS = ("site", "aim_point", "hover")
SEEKER_FRAMES = ("inertial", "asteroid")


def _err(section: str, name: str, value, allowed: str) -> ValueError:
    return ValueError(f"{section}.{name} = {value!r} is invalid: {allowed}")


def _is_number(v) -> bool:
    """A real number (int, float, NumPy scalar), not a bool and not a string."""
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _finite(v) -> float | None:
    """float(v) if v is a finite real number (bool and str excluded), else None."""
    if not _is_number(v):
        return None
    try:
        f = float(v)
    except (TypeError, ValueError, OverflowError):
        return None
    return f if math.isfinite(f) else None


def _check_range(section, name, value, lo=None, hi=None, strict_lo=False):
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 2:
        raise _err(section, name, value, "expected a (min, max) pair of numbers")
    a, b = (_finite(v) for v in value)
    if a is None or b is None:
        raise _err(section, name, value, "expected a (min, max) pair of finite numbers (no inf, NaN, bool or text)")
    if not (a <= b):
        raise _err(section, name, value, "min must be <= max")
    for v in (a, b):
        if lo is not None and (v < lo or (strict_lo and v <= lo)):
            raise _err(section, name, value, f"values must be {'>' if strict_lo else '>='} {lo}")
        if hi is not None and v > hi:
            raise _err(section, name, value, f"values must be <= {hi}")


def _check_num(section, name, value, lo=None, hi=None, strict_lo=False):
    v = _finite(value)
    if v is None:
        raise _err(section, name, value, "expected a finite number (no inf, NaN, bool or text)")
    if lo is not None and (v < lo or (strict_lo and v <= lo)):
        raise _err(section, name, value, f"must be {'>' if strict_lo else '>='} {lo}")
    if hi is not None and v > hi:
        raise _err(section, name, value, f"must be <= {hi}")


def _check_int(section, name, value, lo=None, hi=None):
    if isinstance(value, bool) or not isinstance(value, int):
        raise _err(section, name, value, "expected a whole number")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise _err(section, name, value, f"must be in [{lo}, {hi}]")


def _check_bool(section, name, value):
    if not isinstance(value, bool):
        raise _err(section, name, value, "expected True or False")


def _check_choice(section, name, value, choices):
    if value not in choices:
        raise _err(section, name, value, f"allowed: {', '.join(map(repr, choices))}")


@dataclass(frozen=True)
class AsteroidConfig:
    """Randomized asteroid (paper Table 4)."""

    c_range_m: tuple = (150.0, 300.0)  # semi-axis c ~ U(min, max) [m]
    b_equals_c: bool = True  # Table 4: b = c (prolate); False: b ~ U(c, b_max_m)
    b_max_m: float = 300.0  # upper limit of b when b_equals_c is False [m]
    a_max_m: float = 300.0  # a ~ U(b, a_max_m) [m]
    density_range_kgm3: tuple = (500.0, 5000.0)  # rho ~ U(min, max) [kg/m^3]
    mu_range_m3s2: tuple | None = None  # if set, GM ~ U(min, max) [m^3/s^2] instead of G rho V
    spin_rate_range_rads: tuple = (1e-6, 5e-4)  # w0 ~ U(min, max) [rad/s]
    nutation_range_deg: tuple = (45.0, 90.0)  # angle between spin axis and symmetry axis [deg]
    spin_model: str = "torque_free"  # "torque_free" (physical) or "paper" (Sawai formula)
    gravity_model: str = "ellipsoid"  # "ellipsoid" or "point_mass"
    srp_max_ms2: float = 100e-6  # SRP acceleration, each inertial axis U(+-max) [m/s^2] (Table 4)
    shape: str = "ellipsoid"  # "ellipsoid" (Table 4), a shape model (physics.shapes.names()) or "irregular"
    shape_size_range_m: tuple | None = None  # mesh body: longest semi-extent ~ U(min, max) [m] (None: true size)
    spin_axis: str = "nutation"  # "nutation": w0 at the drawn nutation from x (Table 4); "short": about z
    irregular_bodies: int = 64  # "irregular": bodies in the bank, one drawn per episode
    irregular_seed: int = 0  # "irregular": seed of the bank (a held-out bank: another seed)
    irregular_level: int = 3  # "irregular": icosphere level of each body (3: 1,280 faces)
    irregular_amplitude: float = 0.12  # "irregular": r.m.s. relative radius perturbation
    irregular_degree: int = 4  # "irregular": highest harmonic degree of the perturbation
    irregular_axis_ratio_range: tuple = (0.5, 1.0)  # "irregular": c/a ~ U(min, max), b/a ~ U(c/a, 1)
    site_candidates: int = 16  # mesh body: area-uniform site candidates drawn, the first reachable kept
    site_corridor_m: float = 200.0  # mesh body: a site is reachable if this far along its normal is clear
    mesh_field: str = "exact"  # mesh body: "exact" (polyhedral gravity, hull against the faces) or "grid":
    #                            the precomputed surrogate that training flies (physics.mesh_grid)
    mesh_grid_shape: tuple = (48, 48, 96)  # "grid": radial nodes, polar and azimuthal intervals

    def __post_init__(self):
        s = "asteroid"
        _check_bool(s, "b_equals_c", self.b_equals_c)
        _check_range(s, "c_range_m", self.c_range_m, lo=0.0, strict_lo=True)
        _check_num(s, "b_max_m", self.b_max_m, lo=0.0, strict_lo=True)
        _check_num(s, "a_max_m", self.a_max_m, lo=0.0, strict_lo=True)
        if not self.b_equals_c and self.b_max_m < self.c_range_m[1]:
            raise _err(s, "b_max_m", self.b_max_m, f"must be >= max c ({self.c_range_m[1]}) so that b >= c")
        b_hi = self.c_range_m[1] if self.b_equals_c else self.b_max_m
        if self.a_max_m < b_hi:
            raise _err(s, "a_max_m", self.a_max_m, f"must be >= the largest b ({b_hi}) so that a >= b")
        _check_range(s, "density_range_kgm3", self.density_range_kgm3, lo=0.0, strict_lo=True)
        if self.mu_range_m3s2 is not None:
            _check_range(s, "mu_range_m3s2", self.mu_range_m3s2, lo=0.0, strict_lo=True)
        _check_range(s, "spin_rate_range_rads", self.spin_rate_range_rads, lo=0.0, hi=0.05)
        _check_range(s, "nutation_range_deg", self.nutation_range_deg, lo=0.0, hi=180.0)
        _check_choice(s, "spin_model", self.spin_model, ("torque_free", "paper"))
        _check_choice(s, "gravity_model", self.gravity_model, ("ellipsoid", "point_mass"))
        _check_num(s, "srp_max_ms2", self.srp_max_ms2, lo=0.0)
        from .physics import shapes  # the shipped shape models' names

        _check_choice(s, "shape", self.shape, ("ellipsoid", "irregular", *shapes.names()))
        if self.shape_size_range_m is not None:
            _check_range(s, "shape_size_range_m", self.shape_size_range_m, lo=1.0, hi=1e5)
        if self.shape == "irregular" and self.shape_size_range_m is None:
            raise _err(s, "shape_size_range_m", None, "required with shape 'irregular' (the bodies have unit size)")
        _check_choice(s, "spin_axis", self.spin_axis, ("nutation", "short"))
        _check_int(s, "irregular_bodies", self.irregular_bodies, lo=1, hi=4096)
        _check_int(s, "irregular_seed", self.irregular_seed, lo=0, hi=2**31 - 1)
        _check_int(s, "irregular_level", self.irregular_level, lo=1, hi=5)
        _check_num(s, "irregular_amplitude", self.irregular_amplitude, lo=0.0, hi=0.3)
        _check_int(s, "irregular_degree", self.irregular_degree, lo=1, hi=8)
        _check_range(s, "irregular_axis_ratio_range", self.irregular_axis_ratio_range, lo=0.2, hi=1.0)
        _check_int(s, "site_candidates", self.site_candidates, lo=1, hi=256)
        _check_num(s, "site_corridor_m", self.site_corridor_m, lo=1.0, hi=1e5)
        _check_choice(s, "mesh_field", self.mesh_field, ("exact", "grid"))
        g = self.mesh_grid_shape
        if not (
            isinstance(g, (tuple, list))
            and len(g) == 3
            and all(isinstance(v, int) and not isinstance(v, bool) for v in g)
            and g[0] >= 2
            and g[1] >= 2
            and g[2] >= 3
            and g[0] * (g[1] + 1) * (g[2] + 1) <= 4_000_000
        ):
            raise _err(
                s,
                "mesh_grid_shape",
                g,
                "expected (radial nodes >= 2, polar intervals >= 2, azimuthal intervals >= 3), at most 4,000,000 nodes",
            )
        if self.mesh_field == "grid" and not self.mesh:
            raise _err(s, "mesh_field", self.mesh_field, "the grid surrogate is for a mesh body (asteroid.shape)")

    @property
    def mesh(self) -> bool:
        """True for a mesh body (a shape model or the irregular bank), False for the ellipsoid."""
        return self.shape != "ellipsoid"

    def irregular_key(self) -> tuple:
        """The irregular bank's parameters, as :func:`.physics.mesh.bank_for` takes them."""
        return (
            self.irregular_bodies,
            self.irregular_seed,
            self.irregular_level,
            self.irregular_amplitude,
            self.irregular_degree,
            tuple(self.irregular_axis_ratio_range),
        )

    @property
    def prolate(self) -> bool:
        """True when every sampled asteroid has b == c (closed-form gravity applies)."""
        return self.b_equals_c


@dataclass(frozen=True)
class SpacecraftConfig:
    """Spacecraft (paper Tables 2 and 5, Eq. inertia_tensor)."""

    side_m: float = 2.0  # cube edge h = w = d [m]
    mass_range_kg: tuple = (450.0, 500.0)  # initial wet mass ~ U(min, max) [kg]
    thruster_positions_m: tuple = tuple(map(tuple, PAPER_THRUSTER_POSITIONS_M.tolist()))  # Table 2 [m]
    thrust_N: float = 1.0  # nominal thrust of every thruster [N]
    isp_s: float = 225.0  # specific impulse [s]
    g_ref_ms2: float = 9.8  # reference gravity for the mass flow [m/s^2]
    com_offset_max_m: float = 0.1  # initial centre-of-mass offset, each axis U(+-max) [m]
    tank_position_m: tuple = (0.0, 0.0, 0.5)  # fuel feed point, body frame from the centre [m]
    propellant_kg: float = 20.0  # usable propellant at the start; dry mass = initial mass - this [kg]
    #   (the paper gives only the wet mass; 20 kg is ~7x the most fuel any published flight used, 2.92 kg)
    failure_probability: float = 0.5  # p_fail: one random thruster degraded per episode
    failure_scale_range: tuple = (0.5, 1.0)  # (f_min, f_max): its thrust scale ~ U(min, max)

    def __post_init__(self):
        s = "spacecraft"
        _check_num(s, "side_m", self.side_m, lo=0.0, strict_lo=True)
        _check_range(s, "mass_range_kg", self.mass_range_kg, lo=0.0, strict_lo=True)
        _check_num(s, "propellant_kg", self.propellant_kg, lo=0.0, strict_lo=True)
        if self.propellant_kg >= self.mass_range_kg[0]:
            raise _err(
                s,
                "propellant_kg",
                self.propellant_kg,
                f"must be below the smallest initial mass ({self.mass_range_kg[0]} kg): a dry mass > 0",
            )
        p = self.thruster_positions_m
        try:
            rows = [tuple(float(v) for v in row) for row in p]
        except (TypeError, ValueError):
            raise _err(s, "thruster_positions_m", p, "expected a (k, 3) table of numbers") from None
        if len(rows) < 1 or any(len(r) != 3 for r in rows):
            raise _err(s, "thruster_positions_m", p, "expected shape (k, 3) with k >= 1")
        half = 0.5 * self.side_m
        for i, r in enumerate(rows):
            if abs(max(map(abs, r)) - half) > 1e-9:
                raise _err(
                    s,
                    "thruster_positions_m",
                    p,
                    f"thruster {i + 1} at {r} is not on a face of the "
                    f"{self.side_m} m cube (largest |coordinate| must be {half})",
                )
        _check_num(s, "thrust_N", self.thrust_N, lo=0.0, strict_lo=True)
        _check_num(s, "isp_s", self.isp_s, lo=0.0, strict_lo=True)
        _check_num(s, "g_ref_ms2", self.g_ref_ms2, lo=0.0, strict_lo=True)
        _check_num(s, "com_offset_max_m", self.com_offset_max_m, lo=0.0, hi=half)
        if len(self.tank_position_m) != 3:
            raise _err(s, "tank_position_m", self.tank_position_m, "expected 3 numbers [m]")
        _check_num(s, "failure_probability", self.failure_probability, lo=0.0, hi=1.0)
        _check_range(s, "failure_scale_range", self.failure_scale_range, lo=0.0, hi=1.0)

    @property
    def n_thrusters(self) -> int:
        return len(self.thruster_positions_m)


@dataclass(frozen=True)
class SensorConfig:
    """Seeker and attitude sensors (paper Table 5)."""

    range_bias_max: float = 0.05  # r_bias ~ U(+-max): range x (1 + r_bias)
    angle_bias_max: float = 0.05  # a_bias ~ U(+-max): angles x (1 + a_bias)
    angle_noise_rad: float = 1e-3  # a_sigma, Gaussian seeker angle noise SD [rad]
    attitude_bias_max: float = 0.05  # each element of q_bias ~ U(+-max): dq x (1 + q_bias)
    rate_bias_max: float = 0.05  # each element of w_bias ~ U(+-max): w x (1 + w_bias)
    field_of_regard_deg: float = 90.0  # full field of regard; |theta_u|, |theta_v| <= half [deg]
    asteroid_attitude_error_deg: float = 2.0  # uploaded asteroid attitude error: U(0, max) about a uniform axis [deg]
    asteroid_spin_error_max: float = 0.02  # uploaded spin-rate error: relative, U(+-max)

    def __post_init__(self):
        s = "sensors"
        _check_num(s, "asteroid_attitude_error_deg", self.asteroid_attitude_error_deg, lo=0.0, hi=45.0)
        _check_num(s, "asteroid_spin_error_max", self.asteroid_spin_error_max, lo=0.0, hi=0.5)
        for n in ("range_bias_max", "angle_bias_max", "attitude_bias_max", "rate_bias_max"):
            _check_num(s, n, getattr(self, n), lo=0.0, hi=0.9)
        _check_num(s, "angle_noise_rad", self.angle_noise_rad, lo=0.0, hi=0.5)
        _check_num(s, "field_of_regard_deg", self.field_of_regard_deg, lo=0.0, hi=180.0, strict_lo=True)


@dataclass(frozen=True)
class InitialConditionConfig:
    """Initial conditions (paper Table 3) and the open-loop burn."""

    range_m: tuple = (800.0, 1000.0)  # distance target -> spacecraft [m]
    offset_angle_deg: tuple = (0.0, 45.0)  # angle of r_ts from the radial line through the site
    heading_error_deg: tuple = (0.0, 22.5)  # angle of v from -r_ts
    speed_ms: tuple = (0.05, 0.10)  # |v| in the asteroid frame [m/s]
    attitude_error_deg: tuple = (0.0, 11.3)  # angle of body -Z from the line of sight
    body_rate_max_rads: float = 0.05  # each body rate U(+-max) [rad/s]
    open_loop_burn_s: float = 10.0  # burn before the first observation [s]
    open_loop_thrusters: tuple = (11, 12)  # 1-based thrusters fired in the burn (+Z face: push -Z)
    approach_axis: str = "radial"  # offset cone's axis: "radial" (Table 3) or "normal" (the site's normal)

    def __post_init__(self):
        s = "initial"
        _check_choice(s, "approach_axis", self.approach_axis, ("radial", "normal"))
        _check_range(s, "range_m", self.range_m, lo=0.0, strict_lo=True)
        _check_range(s, "offset_angle_deg", self.offset_angle_deg, lo=0.0, hi=90.0)
        _check_range(s, "heading_error_deg", self.heading_error_deg, lo=0.0, hi=180.0)
        _check_range(s, "speed_ms", self.speed_ms, lo=0.0)
        _check_range(s, "attitude_error_deg", self.attitude_error_deg, lo=0.0, hi=180.0)
        _check_num(s, "body_rate_max_rads", self.body_rate_max_rads, lo=0.0)
        _check_num(s, "open_loop_burn_s", self.open_loop_burn_s, lo=0.0)
        if not isinstance(self.open_loop_thrusters, (tuple, list)):
            raise _err(s, "open_loop_thrusters", self.open_loop_thrusters, "expected a tuple of thruster numbers")


@dataclass(frozen=True)
class RewardConfig:
    """Reward r = alpha|v_err| + beta s_err + gamma||T|| + eta + zeta*good + kappa*violation (Table 7)."""

    v0_ms: float = 0.5  # reference speed scale v_o [m/s]
    tau_s: float = 300.0  # reference speed time constant [s]
    alpha: float = -0.5  # weight of |v_error| [per m/s]
    beta: float = -0.5  # weight of s_error = ||(theta_u, theta_v)|| [per rad]
    gamma: float = -0.05  # weight of ||T||: norm of the command vector in units of nominal thrust
    eta: float = 0.01  # constant per-step progress bonus
    zeta: float = 10.0  # terminal bonus for a good landing
    kappa: float = -50.0  # terminal penalty for a constraint violation
    bonus_margin: float = 1.0  # zeta is paid when every landing metric < bonus_margin x its limit (1: the paper)
    precision_bonus: float = 0.0  # on landing, + this x max(0, 1 - position error / its limit) (0: the paper)

    def __post_init__(self):
        _check_num("reward", "v0_ms", self.v0_ms, lo=0.0, strict_lo=True)
        _check_num("reward", "tau_s", self.tau_s, lo=0.0, strict_lo=True)
        for n in ("alpha", "beta", "gamma", "eta", "zeta", "kappa"):
            _check_num("reward", n, getattr(self, n))
        _check_num("reward", "bonus_margin", self.bonus_margin, lo=0.0, hi=1.0, strict_lo=True)
        _check_num("reward", "precision_bonus", self.precision_bonus, lo=0.0, hi=1e4)


@dataclass(frozen=True)
class TaskConfig:
    """Target, termination and landing criteria."""

    target_offset_m: float = 10.0  # d: adjusted range zero at distance d from the site [m]
    landing_mode: str = "sphere"  # "sphere": |r - r_site| <= d (paper); "plane": height <= d
    max_rate_rads: float = 0.1  # constraint on every |w_i| [rad/s]
    range_divergence_m: float = 150.0  # terminate when range > running minimum + this [m]
    time_limit_s: float = 5000.0  # truncation [s]
    good_position_m: float = 1.0  # good landing: terminal position error below [m]
    good_speed_ms: float = 0.1  # ... terminal speed below [m/s]
    good_rate_rads: float = 0.025  # ... every |w_i| below [rad/s]
    surface_contact: bool = True  # hull (cube) against the ellipsoid ends the episode (False: the paper's
    #                               simulator, which has no surface)
    target: str = "site"  # task mode, one of TARGETS (see the env card and docs/conops.md)
    capture_radius_m: float = 10.0  # aim_point, hover: arrival on the target's plane within this of it [m]
    realign_deg: float = 0.0  # re-align the seeker platform at this beacon angle off boresight [deg] (0: never)
    seeker_frame: str = "inertial"  # aim_point, hover: the frame S of the virtual seeker's angles, one of
    #                                 SEEKER_FRAMES: the body frame at the start ("inertial", as the paper's
    #                                 stabilized seeker) or that frame carried along by the asteroid's
    #                                 rotation as believed on board ("asteroid")
    range_scale_estimate: bool = False  # aim_point, hover: estimate the LIDAR range scale 1 + b on board from
    #                                     the response to the thrust and divide the range by it (range_scale.py)
    range_scale_se_max: float = 0.01  # ... the estimate is used once its standard error is below this
    range_scale_freeze_m: float = 60.0  # ... and no longer updated within this range of the beacon [m]
    hover_height_range_m: tuple = (10.0, 300.0)  # hover: each hovering point this far from the site [m]
    hover_cone_deg: float = 45.0  # hover: each hovering point within this angle of the site's normal [deg]

    def __post_init__(self):
        s = "task"
        _check_bool(s, "surface_contact", self.surface_contact)
        _check_choice(s, "target", self.target, TARGETS)
        _check_num(s, "capture_radius_m", self.capture_radius_m, lo=0.0, hi=100.0, strict_lo=True)
        _check_num(s, "realign_deg", self.realign_deg, lo=0.0, hi=90.0)
        _check_range(s, "hover_height_range_m", self.hover_height_range_m, lo=1.0, hi=5000.0)
        _check_num(s, "hover_cone_deg", self.hover_cone_deg, lo=0.0, hi=80.0)
        _check_choice(s, "seeker_frame", self.seeker_frame, SEEKER_FRAMES)
        _check_bool(s, "range_scale_estimate", self.range_scale_estimate)
        _check_num(s, "range_scale_se_max", self.range_scale_se_max, lo=0.0, hi=0.5, strict_lo=True)
        _check_num(s, "range_scale_freeze_m", self.range_scale_freeze_m, lo=0.0, hi=10000.0)
        if self.range_scale_estimate and self.target == "site":
            raise _err(
                s,
                "range_scale_estimate",
                self.range_scale_estimate,
                "the range-scale estimate corrects the virtual seeker: it needs task.target = 'aim_point' or 'hover'",
            )
        if self.seeker_frame != "inertial" and self.target == "site":
            raise _err(
                s,
                "seeker_frame",
                self.seeker_frame,
                "mode site flies the real, inertially stabilized seeker: 'inertial' only "
                "(the asteroid frame needs task.target = 'aim_point' or 'hover')",
            )
        _check_num(s, "target_offset_m", self.target_offset_m, lo=0.0)
        _check_choice(s, "landing_mode", self.landing_mode, ("sphere", "plane"))
        for n in (
            "max_rate_rads",
            "range_divergence_m",
            "time_limit_s",
            "good_position_m",
            "good_speed_ms",
            "good_rate_rads",
        ):
            _check_num(s, n, getattr(self, n), lo=0.0, strict_lo=True)
        if self.landing_mode == "sphere" and self.target_offset_m <= 0:
            raise _err(
                s,
                "target_offset_m",
                self.target_offset_m,
                "must be > 0 with landing_mode 'sphere' (use landing_mode='plane' for d = 0)",
            )


@dataclass(frozen=True)
class SimConfig:
    """Integration and numerics."""

    dt_s: float = 2.0  # RK4 step [s]
    guidance_period_s: float = 6.0  # policy period; thrust held over it [s]
    dtype: str = "float64"  # "float64" (tests, Monte Carlo) or "float32" (training)

    def __post_init__(self):
        _check_num("sim", "dt_s", self.dt_s, lo=0.0, strict_lo=True)
        _check_num("sim", "guidance_period_s", self.guidance_period_s, lo=0.0, strict_lo=True)
        n = self.guidance_period_s / self.dt_s
        if abs(n - round(n)) > 1e-9:
            raise _err("sim", "guidance_period_s", self.guidance_period_s, f"must be a multiple of dt_s={self.dt_s}")
        _check_choice("sim", "dtype", self.dtype, ("float32", "float64"))

    @property
    def substeps(self) -> int:
        return int(round(self.guidance_period_s / self.dt_s))


#: the environment config's sections, by name
SECTIONS = {
    "asteroid": AsteroidConfig,
    "spacecraft": SpacecraftConfig,
    "sensors": SensorConfig,
    "initial": InitialConditionConfig,
    "reward": RewardConfig,
    "task": TaskConfig,
    "sim": SimConfig,
}


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines the environment; per-episode values are drawn from these ranges."""

    preset: str = "paper"
    asteroid: AsteroidConfig = field(default_factory=AsteroidConfig)
    spacecraft: SpacecraftConfig = field(default_factory=SpacecraftConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    initial: InitialConditionConfig = field(default_factory=InitialConditionConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    sim: SimConfig = field(default_factory=SimConfig)

    def __post_init__(self):
        k = self.spacecraft.n_thrusters
        bad = [
            i
            for i in self.initial.open_loop_thrusters
            if not (isinstance(i, int) and not isinstance(i, bool) and 1 <= i <= k)
        ]
        if bad:
            raise _err(
                "initial",
                "open_loop_thrusters",
                self.initial.open_loop_thrusters,
                f"1-based thruster numbers in 1..{k}",
            )
        if self.task.range_scale_estimate and self.sim.dtype != "float64":
            raise _err(
                "task",
                "range_scale_estimate",
                True,
                f"its least-squares normal equations need sim.dtype = 'float64' (got {self.sim.dtype!r})",
            )
        reach = 0.5 * 3**0.5 * self.spacecraft.side_m + 3**0.5 * self.spacecraft.com_offset_max_m
        if self.task.surface_contact and self.task.target_offset_m <= reach:
            raise _err(
                "task",
                "target_offset_m",
                self.task.target_offset_m,
                f"with task.surface_contact the stop must lie beyond the hull's reach from its centre of "
                f"mass ({reach:.3g} m: half-diagonal plus centre-of-mass offset), or every landing is a "
                f"contact; touchdown is not modelled (set task.surface_contact=False for the paper's "
                f"surface-free simulator)",
            )

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _paper() -> EnvConfig:
    return EnvConfig(preset="paper")


def _paper_train() -> EnvConfig:
    # The paper trains on a sphere (point-mass gravity); same GM distribution as the test asteroids
    # (G rho V with Table 4 ranges: GM ~ 0.47-37.7 m^3/s^2), landing site still on the ellipsoid.
    c = _paper()
    return dataclasses.replace(
        c,
        preset="paper-train",
        asteroid=dataclasses.replace(c.asteroid, gravity_model="point_mass"),
        sim=dataclasses.replace(c.sim, dtype="float32"),
    )


def _increased_variation() -> EnvConfig:
    # Paper, "Increased Parameter Variation". The paper writes the spin rate as 0.6e-4 rad/s, below
    # Table 4's 5e-4 maximum; we read it as 6e-4 (an increase), see docs.
    c = _paper()
    return dataclasses.replace(
        c,
        preset="increased-variation",
        asteroid=dataclasses.replace(c.asteroid, spin_rate_range_rads=(1e-6, 6e-4)),
        spacecraft=dataclasses.replace(c.spacecraft, failure_scale_range=(0.40, 1.0), com_offset_max_m=0.2),
        sensors=dataclasses.replace(
            c.sensors, range_bias_max=0.1, angle_bias_max=0.1, attitude_bias_max=0.1, rate_bias_max=0.1
        ),
    )


def _small_lander() -> EnvConfig:
    # Paper, "Small Lander Experiment": 20 cm cube, 5 kg nominal, 10 mN thrusters; "thruster locations
    # were modified and spacecraft adaptation parameters were adjusted to take into account the new
    # moments of inertia". Mass and thrust scale by 0.01 (same translational acceleration). A plain
    # 0.1 geometric scaling would make the angular acceleration of each thruster 10x the large
    # craft's (I ~ m s^2 falls 1e4x, the lever arm only 10x): one 6 s pulse of one thruster would then
    # spin the craft to ~0.07 rad/s, near the 0.1 rad/s limit. So the thrusters stay on the faces
    # (0.1 m from the centre) with their in-plane offsets scaled by 0.01 (4 mm lever arms), and the
    # centre-of-mass variation by 0.01 (1 mm): translational and rotational accelerations both match
    # the 500 kg spacecraft's.
    c = _paper()
    pos = tuple(tuple((0.1 if abs(v) == 1.0 else 0.01) * v for v in row) for row in c.spacecraft.thruster_positions_m)
    return dataclasses.replace(
        c,
        preset="small-lander",
        spacecraft=dataclasses.replace(
            c.spacecraft,
            side_m=0.2,
            mass_range_kg=(4.5, 5.0),
            propellant_kg=0.2,  # the 500 kg craft's 20 kg, scaled by 0.01 with mass and thrust
            thruster_positions_m=pos,
            thrust_N=0.01,
            com_offset_max_m=0.001,
            tank_position_m=(0.0, 0.0, 0.05),
        ),
    )


def _aim_point() -> EnvConfig:
    # The paper's concept of operations: the policy sees a virtual seeker locked on the point d above
    # the site (computed on board from the real seeker, the platform attitude and the uploaded asteroid
    # attitude and spin); the real seeker's platform is re-aligned on the beacon when it is 30 deg off
    # boresight, so that the beacon stays in the 45 deg half field of regard (docs/conops.md).
    c = _paper()
    return dataclasses.replace(
        c, preset="aim-point", task=dataclasses.replace(c.task, target="aim_point", realign_deg=30.0)
    )


def _hover() -> EnvConfig:
    # The concept of operations' hover-to-hover transfer: the spacecraft starts at rest (in the
    # asteroid frame) at one hovering point and flies a virtual seeker locked on another, each 10-300 m
    # from the site within 45 deg of its normal (both in the site's outward half-space, so both see the
    # beacon); the real seeker's platform starts on the beacon and is re-aligned at 20 deg (the line of
    # sight to the beacon turns up to ~13 deg in 6 s when a transfer passes near it: 25 deg of margin).
    c = _paper()
    return dataclasses.replace(c, preset="hover", task=dataclasses.replace(c.task, target="hover", realign_deg=20.0))


def _reference_code() -> EnvConfig:
    c = _paper()
    return dataclasses.replace(
        c,
        preset="reference-code",
        asteroid=dataclasses.replace(c.asteroid, srp_max_ms2=1e-6, b_equals_c=False, b_max_m=400.0, a_max_m=400.0),
        spacecraft=dataclasses.replace(c.spacecraft, isp_s=210.0),
    )


#: Itokawa's rotation (shapes README: period 12.132 h, principal-axis rotation about the shortest axis)
ITOKAWA_SPIN_RADS = 2.0 * math.pi / (12.132 * 3600.0)


def _mesh_preset(preset: str, shape: str, **asteroid) -> EnvConfig:
    # the concept of operations (aim point) on a mesh body: the approach starts about the site's
    # normal (a radial line may run through another part of a non-convex body)
    c = _aim_point()
    return dataclasses.replace(
        c,
        preset=preset,
        asteroid=dataclasses.replace(c.asteroid, shape=shape, **asteroid),
        initial=dataclasses.replace(c.initial, approach_axis="normal"),
    )


def _itokawa() -> EnvConfig:
    # 25143 Itokawa at its true size (535 x 294 x 209 m), bulk density 1.9 g/cm^3, rotating about its
    # shortest (greatest-inertia) axis with its 12.132 h period (shapes README)
    return _mesh_preset(
        "itokawa",
        "itokawa_4998",
        density_range_kgm3=(1900.0, 1900.0),
        spin_rate_range_rads=(ITOKAWA_SPIN_RADS, ITOKAWA_SPIN_RADS),
        spin_axis="short",
    )


def _eros_shaped() -> EnvConfig:
    # 433 Eros's shape (7,790 faces) scaled to the paper's size range (longest semi-extent 150-300 m,
    # as a of Table 4), with the paper's density and spin ranges
    return _mesh_preset("eros-shaped", "eros_7790", shape_size_range_m=(150.0, 300.0))


def _irregular() -> EnvConfig:
    # random irregular bodies (a bank of 64 perturbed triaxial ellipsoids, 1,280 faces each), the
    # paper's size, density and spin ranges
    return _mesh_preset("irregular", "irregular", shape_size_range_m=(150.0, 300.0))


PRESETS = {
    "paper": _paper,
    "paper-train": _paper_train,
    "increased-variation": _increased_variation,
    "small-lander": _small_lander,
    "reference-code": _reference_code,
    "aim-point": _aim_point,
    "hover": _hover,
    "itokawa": _itokawa,
    "eros-shaped": _eros_shaped,
    "irregular": _irregular,
}


def make_config(preset: str = "paper", **overrides) -> EnvConfig:
    """Build a preset and apply overrides (``field=value`` or ``section__field=value``,
    :func:`.overrides.with_overrides`)."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; allowed: {', '.join(PRESETS)}")
    cfg = PRESETS[preset]()
    if overrides:
        from .overrides import with_overrides  # overrides builds on this module

        cfg = with_overrides(cfg, {k.replace("__", "."): v for k, v in overrides.items()})
    return cfg
