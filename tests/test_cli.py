"""Command-line input errors: one line on stderr and exit code 2, before any work; strict JSON."""

import json

import numpy as np
import pytest

from asteroid_gnc import cli


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err and len(err.splitlines()) == 1, err
    return err


@pytest.mark.parametrize(
    "argv, said",
    [
        (["evaluate", "--seed", "1e23"], "--seed"),
        (["evaluate", "--seed", "-1"], "--seed"),
        (["evaluate", "--seed", str(2**31)], "--seed"),
        (["evaluate", "--episodes", "1e9"], "--episodes"),
        (["evaluate", "--episodes", "0"], "--episodes"),
        (["evaluate", "--episodes", "20000000"], "--episodes"),
        (["demo", "--episodes", "2.5"], "--episodes"),
        (["reproduce", "--seed", "99999999999999999999999"], "--seed"),
        (["train", "--run", "r", "--seed", "1e23"], "--seed"),
        (["train", "--run", "r", "--total-env-steps", "-5"], "--total-env-steps"),
    ],
)
def test_absurd_integer_arguments_exit_2_with_one_line(argv, said, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(argv + ["--quiet"])
    assert e.value.code == 2
    assert said in _one_error_line(capsys)


@pytest.mark.parametrize(
    "cmd",
    [["evaluate"], ["train", "--run", "RUN"]],
)
@pytest.mark.parametrize(
    "item, said",
    [
        ("foo", "FIELD=VALUE"),  # no '='
        ("=3", "FIELD=VALUE"),
        ("warp_drive=1", "unknown config field 'warp_drive'"),
        ("task.surface_contact=maybe", "task.surface_contact"),
        ("asteroid.b_equals_c=maybe", "asteroid.b_equals_c"),
        ("srp_max_ms2=1e400", "srp_max_ms2"),
        ("reward.alpha=nan", "reward.alpha"),
    ],
)
def test_bad_set_items_exit_2_with_one_line(cmd, item, said, capsys, tmp_path, monkeypatch):
    import asteroid_gnc.env

    def no_work(*a, **k):
        raise AssertionError("an input error must stop the command before any work")

    monkeypatch.setattr(asteroid_gnc.env, "Env", no_work)
    cmd = [str(tmp_path / "run") if c == "RUN" else c for c in cmd]
    assert cli.main(cmd + ["--set", item, "--quiet"]) == 2
    assert said in _one_error_line(capsys)


def test_ppo_settings_from_the_command_line_are_checked(capsys, tmp_path):
    for item, said in (
        ("lr_policy=inf", "lr_policy"),
        ("lr_policy=True", "lr_policy"),
        ("normalize_obs=maybe", "normalize_obs"),
        ("seed=1e23", "seed"),
        ("total_env_steps=1e400", "total_env_steps"),
    ):
        assert cli.main(["train", "--run", str(tmp_path / "r"), "--set", item, "--quiet"]) == 2, item
        assert said in _one_error_line(capsys)


def test_output_destinations_are_checked_before_any_work(tmp_path, capsys, monkeypatch):
    """A destination that cannot be written (missing folder, a folder where a file goes, a file where
    a folder goes) is refused before the Monte Carlo, the demo or the training starts."""
    import asteroid_gnc.env
    import asteroid_gnc.reports

    def no_work(*a, **k):
        raise AssertionError("the destination must be checked before any work")

    for mod, name in ((asteroid_gnc.env, "Env"), (asteroid_gnc.reports, "demo"), (asteroid_gnc.reports, "reproduce")):
        monkeypatch.setattr(mod, name, no_work)
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    missing = tmp_path / "no" / "such" / "folder"
    ev = ["evaluate", "--policy", "null", "--episodes", "2", "--quiet"]
    cases = [
        (ev + ["--json", str(missing / "s.json")], "--json"),
        (ev + ["--json", str(tmp_path)], "--json"),
        (ev + ["--csv", str(missing / "e.csv")], "--csv"),
        (ev + ["--csv", str(tmp_path)], "--csv"),
        (ev + ["--figures", str(a_file)], "--figures"),
        (ev + ["--figures", str(a_file / "sub")], "--figures"),
        (["demo", "--out", str(a_file), "--quiet"], "--out"),
        (["reproduce", "--out", str(a_file), "--quiet"], "--out"),
        (["plot-training", str(tmp_path), "--out", str(a_file)], "--out"),
        (["train", "--run", str(a_file), "--quiet"], "--run"),
    ]
    for argv, said in cases:
        assert cli.main(argv) == 2, argv
        assert said in _one_error_line(capsys)
    assert a_file.read_text() == "x" and not missing.parent.parent.exists()


def test_evaluate_json_is_strict_when_nothing_landed(tmp_path, capsys, monkeypatch):
    """With no landed episode the statistics are NaN; the JSON file holds null there (strict JSON,
    readable by any parser), written atomically (nothing else left in the folder)."""
    import asteroid_gnc.env
    import asteroid_gnc.evaluation
    import asteroid_gnc.policies

    n = 4
    res = {
        "cause": np.full(n, 3),  # none landed
        "good_landing": np.zeros(n, bool),
        "good_landing_aim": np.zeros(n, bool),
        **{
            k: np.ones(n)
            for k in (
                "position_error_m",
                "speed_ms",
                "worst_rate_rads",
                "fuel_kg",
                "miss_aim_point_m",
                "arrival_angle_rad",
            )
        },
        "wall_s": 0.1,
        "env_steps": 40,
    }
    monkeypatch.setattr(asteroid_gnc.env, "Env", lambda cfg: object())
    monkeypatch.setattr(asteroid_gnc.policies, "make_policy", lambda *a, **k: object())
    monkeypatch.setattr(asteroid_gnc.evaluation, "monte_carlo", lambda *a, **k: res)
    out = tmp_path / "s.json"
    out.write_text("old")
    assert cli.main(["evaluate", "--policy", "null", "--episodes", str(n), "--quiet", "--json", str(out)]) == 0

    def refuse(c):
        raise ValueError(f"non-strict JSON constant {c}")

    doc = json.loads(out.read_text(), parse_constant=refuse)
    assert doc["terminal_position_cm"]["mean"] is None and doc["fuel_kg"]["n"] == 0
    assert doc["good_landing_pct"] == 0.0 and sum(doc["causes"].values()) == n
    assert [p.name for p in tmp_path.iterdir()] == ["s.json"]
