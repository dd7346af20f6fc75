"""Config validation: impossible values raise ValueError naming the field, at construction."""

import dataclasses

import pytest

from asteroid_gnc.config import PRESETS, make_config, with_overrides
from asteroid_gnc.env import Env


@pytest.mark.parametrize("preset", list(PRESETS))
def test_presets_build(preset):
    cfg = make_config(preset)
    assert cfg.preset == preset
    assert Env(cfg).max_steps > 0


def test_preset_values_follow_the_paper():
    c = make_config("paper")
    assert c.asteroid.c_range_m == (150.0, 300.0) and c.asteroid.b_equals_c and c.asteroid.a_max_m == 300.0
    assert c.asteroid.srp_max_ms2 == 100e-6 and c.spacecraft.isp_s == 225.0 and c.spacecraft.n_thrusters == 12
    assert c.reward.alpha == -0.5 and c.reward.kappa == -50.0 and c.task.target_offset_m == 10.0
    iv = make_config("increased-variation")
    assert iv.spacecraft.failure_scale_range == (0.40, 1.0) and iv.sensors.range_bias_max == 0.1
    assert iv.spacecraft.com_offset_max_m == 0.2
    assert make_config("paper-train").asteroid.gravity_model == "point_mass"
    rc = make_config("reference-code")
    assert rc.asteroid.srp_max_ms2 == 1e-6 and rc.spacecraft.isp_s == 210.0 and not rc.asteroid.b_equals_c
    sl = make_config("small-lander")
    assert sl.spacecraft.side_m == 0.2 and sl.spacecraft.thrust_N == 0.01


@pytest.mark.parametrize(
    "override, field",
    [
        ({"a_max_m": 200.0}, "a_max_m"),  # a < b possible
        ({"density_range_kgm3": (0.0, 100.0)}, "density_range_kgm3"),
        ({"density_range_kgm3": (-5.0, 100.0)}, "density_range_kgm3"),
        ({"failure_probability": 1.5}, "failure_probability"),
        ({"failure_probability": -0.1}, "failure_probability"),
        ({"failure_scale_range": (0.5, 1.2)}, "failure_scale_range"),
        ({"thruster_positions_m": ((1.0, 0.0),)}, "thruster_positions_m"),
        ({"thruster_positions_m": ((0.3, 0.0, 0.2),)}, "thruster_positions_m"),  # not on a face
        ({"c_range_m": (300.0, 150.0)}, "c_range_m"),
        ({"spin_model": "magic"}, "spin_model"),
        ({"dtype": "float16"}, "dtype"),
        ({"guidance_period_s": 5.0}, "guidance_period_s"),
        ({"open_loop_thrusters": (13,)}, "open_loop_thrusters"),
    ],
)
def test_bad_values_raise_naming_the_field(override, field):
    with pytest.raises(ValueError, match=field):
        make_config("paper", **override)


def test_unknown_preset_and_field():
    with pytest.raises(ValueError, match="unknown preset"):
        make_config("moon")
    with pytest.raises(ValueError, match="unknown config field 'warp_drive'"):
        make_config("paper", warp_drive=1)
    with pytest.raises(ValueError, match="unknown config field"):
        with_overrides(make_config(), {"asteroid.isp_s": 3})


def test_dotted_and_plain_overrides():
    c = with_overrides(make_config(), {"asteroid.srp_max_ms2": 1e-6, "isp_s": 210.0})
    assert c.asteroid.srp_max_ms2 == 1e-6 and c.spacecraft.isp_s == 210.0
    assert dataclasses.is_dataclass(c)


def test_float64_without_x64_is_a_clear_error():
    import jax

    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.raises(ValueError, match="enable_x64"):
            Env("paper")
        assert Env("paper", dtype="float32").dtype == "float32"
    finally:
        jax.config.update("jax_enable_x64", True)


@pytest.mark.parametrize(
    "key, text",
    [
        ("asteroid.srp_max_ms2", "1e400"),  # inf from the CLI
        ("asteroid.srp_max_ms2", "inf"),
        ("asteroid.srp_max_ms2", "nan"),
        ("spacecraft.mass_range_kg", "(450.0, 1e400)"),
        ("initial.range_m", "(800.0, 1e400)"),
        ("initial.speed_ms", "(0.05, True)"),
        ("reward.alpha", "1e400"),
        ("reward.zeta", "nan"),
        ("task.time_limit_s", "1e400"),
        ("spacecraft.isp_s", "True"),  # a bool is not a number
        ("spacecraft.isp_s", "fast"),
        ("spacecraft.tank_position_m", "5"),
        ("initial.open_loop_thrusters", "(True, 12)"),
    ],
)
def test_non_finite_bool_and_text_numbers_are_refused_at_entry(key, text):
    from asteroid_gnc.config import parse_value

    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        with_overrides(make_config(), {key: parse_value(text)})


def test_numbers_and_booleans_given_as_text():
    from asteroid_gnc.config import AsteroidConfig, TaskConfig, parse_value

    c = with_overrides(make_config(), {"spacecraft.isp_s": "210", "asteroid.srp_max_ms2": parse_value("1e-6")})
    assert c.spacecraft.isp_s == 210.0 and isinstance(c.spacecraft.isp_s, float) and c.asteroid.srp_max_ms2 == 1e-6
    for text, want in (("FALSE", False), ("true", True), ("0", False), ("1", True), ("False", False)):
        c = with_overrides(make_config(), {"task.surface_contact": parse_value(text)})
        assert c.task.surface_contact is want
    for key in ("task.surface_contact", "asteroid.b_equals_c"):
        for text in ("maybe", "2", "yes", "1.0"):
            with pytest.raises(ValueError, match=key.replace(".", r"\.") + ".*true or false"):
                with_overrides(make_config(), {key: parse_value(text)})
    # the dataclasses themselves refuse what is not a finite number or a bool
    with pytest.raises(ValueError, match="b_equals_c"):
        AsteroidConfig(b_equals_c="maybe")
    with pytest.raises(ValueError, match="srp_max_ms2"):
        AsteroidConfig(srp_max_ms2="1e-6")
    with pytest.raises(ValueError, match="time_limit_s"):
        TaskConfig(time_limit_s=float("inf"))
    with pytest.raises(ValueError, match="c_range_m"):
        AsteroidConfig(c_range_m=(150.0, float("nan")))
