"""Config validation: impossible values raise ValueError naming the field, at construction."""

import pytest

from asteroid_gnc.config import PRESETS, make_config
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


def test_unknown_preset():
    with pytest.raises(ValueError, match="unknown preset"):
        make_config("moon")


def test_float64_without_x64_is_a_clear_error():
    import jax

    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.raises(ValueError, match="enable_x64"):
            Env("paper")
        assert Env("paper", dtype="float32").dtype == "float32"
    finally:
        jax.config.update("jax_enable_x64", True)
