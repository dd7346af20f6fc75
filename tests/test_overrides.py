"""Config overrides: dotted and bare keys, values parsed from text and checked at entry."""

import dataclasses

import pytest

from asteroid_gnc.config import make_config
from asteroid_gnc.overrides import parse_value, with_overrides


def test_unknown_field():
    with pytest.raises(ValueError, match="unknown config field 'warp_drive'"):
        make_config("paper", warp_drive=1)
    with pytest.raises(ValueError, match="unknown config field"):
        with_overrides(make_config(), {"asteroid.isp_s": 3})


def test_dotted_and_plain_overrides():
    c = with_overrides(make_config(), {"asteroid.srp_max_ms2": 1e-6, "isp_s": 210.0})
    assert c.asteroid.srp_max_ms2 == 1e-6 and c.spacecraft.isp_s == 210.0
    assert dataclasses.is_dataclass(c)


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
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        with_overrides(make_config(), {key: parse_value(text)})


def test_numbers_and_booleans_given_as_text():
    from asteroid_gnc.config import AsteroidConfig, TaskConfig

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
