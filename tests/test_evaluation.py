"""Monte Carlo harness: causes under a null policy, statistics, Wilson interval, seeding, CLI."""

import json

import numpy as np
import pytest

from asteroid_gnc import cli
from asteroid_gnc.env import CAUSES, Env
from asteroid_gnc.evaluation import (
    BlockRunner,
    block_runner,
    failure_causes,
    format_table,
    monte_carlo,
    summarize,
    wilson_interval,
)
from asteroid_gnc.policies import make_policy


@pytest.fixture(scope="module")
def env():
    return Env("paper", dtype="float32")


def test_null_policy_never_lands_and_every_episode_is_counted(env):
    r = monte_carlo(env, make_policy("null", env), 24, seed=0, progress=False)
    assert r["cause"].shape == (24,)
    names = {CAUSES[c] for c in r["cause"]}
    assert "landed" not in names and "running" not in names
    assert names <= {"field_of_regard", "range_divergence", "time_limit"}
    assert r["good_landing"].sum() == 0
    # the only fuel burnt is the 10 s open-loop burn of two 1 N thrusters (one may be degraded)
    burn = 2 * 1.0 * 10.0 / (225.0 * 9.8)
    assert np.all(r["fuel_kg"] <= burn * (1 + 1e-4)) and np.all(r["fuel_kg"] >= 0.75 * burn * (1 - 1e-4))
    s = summarize(r)
    assert sum(s["causes"].values()) == 24 and s["good_landing_pct"] == 0.0


def test_seed_fixes_results_and_episode_identity(env):
    pol = make_policy("scripted", env)
    a = monte_carlo(env, pol, 10, seed=3, progress=False)
    b = monte_carlo(env, pol, 10, seed=3, progress=False)
    c = monte_carlo(env, pol, 12, seed=3, progress=False)
    for k in ("cause", "position_error_m", "fuel_kg", "param/a_m"):
        assert np.array_equal(a[k], b[k])  # same seed, same batch: bitwise
    for k in ("param/a_m", "param/density_kgm3", "param/fail_thruster", "param/range_bias"):
        assert np.array_equal(a[k], c[k][:10])  # episode i's draws depend on (seed, i) only
    d = monte_carlo(env, pol, 10, seed=4, progress=False)
    assert not np.array_equal(a["param/a_m"], d["param/a_m"])
    # the repeated calls flew one compiled runner (10 episodes: 2 blocks of 5); a freshly built one
    # gives the same bits, and another policy object or block size gets its own runner
    runner = block_runner(env, pol, 5)
    assert block_runner(env, pol, 5) is runner and block_runner(env, pol, 6) is not runner
    assert block_runner(env, make_policy("scripted", env), 5) is not runner
    fresh = BlockRunner(env, pol, 5).run(3, [0, 1])
    for k in ("cause", "position_error_m", "fuel_kg", "param/a_m"):
        assert np.array_equal(a[k], fresh[k])


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(95, 100)
    assert abs(lo - 0.88829) < 1e-4 and abs(hi - 0.97847) < 1e-4
    lo, hi = wilson_interval(0, 50)
    assert lo == 0.0 and abs(hi - 0.07135) < 1e-4
    assert wilson_interval(10, 10)[1] == 1.0


def test_summary_statistics_of_hand_made_outcomes():
    res = {
        "cause": np.array([1, 1, 1, 2, 7]),
        "good_landing": np.array([True, True, False, False, False]),
        "good_landing_aim": np.array([True, False, False, False, False]),
        "position_error_m": np.array([0.01, 0.03, 0.02, 50.0, 9.0]),
        "speed_ms": np.array([0.02, 0.04, 0.12, 0.3, 0.05]),
        "worst_rate_rads": np.array([0.001, -0.003, 0.002, 0.2, 0.01]),
        "fuel_kg": np.array([1.0, 2.0, 3.0, 0.5, 0.7]),
        "miss_aim_point_m": np.array([0.5, 1.0, 1.5, 60.0, 12.0]),
        "arrival_angle_rad": np.array([0.0, 0.1, 0.2, 1.0, 1.7]),
    }
    s = summarize(res)
    assert s["good_landing_pct"] == 40.0 and s["landed"] == 3 and s["good_landing_aim_pct"] == 20.0
    assert s["causes"] == {"landed": 3, "rate_limit": 1, "contact": 1}
    lo, hi = s["good_landing_aim_ci95"]
    assert lo < 20.0 < hi and (lo, hi) != tuple(s["good_landing_ci95"])
    assert s["terminal_position_cm"]["mean"] == pytest.approx(2.0) and s["terminal_position_cm"]["max"] == 3.0
    assert s["terminal_velocity_cms"]["std"] == pytest.approx(np.std([2.0, 4.0, 12.0]))
    assert s["rotational_velocity_mrads"]["max"] == pytest.approx(3.0)
    assert s["rotational_velocity_mrads"]["mean"] == pytest.approx(0.0, abs=1e-12)
    assert s["fuel_kg"]["mean"] == pytest.approx(2.0)
    assert "Good Landing, paper" in format_table(s) and "Good Landing, aim" in format_table(s)
    assert "Good Landing" in format_table(s)


def test_cli_evaluate_writes_json_and_rejects_bad_input(tmp_path, capsys):
    out = tmp_path / "o.json"
    csv_path = tmp_path / "o.csv"
    rc = cli.main(
        [
            "evaluate",
            "--policy",
            "null",
            "--episodes",
            "6",
            "--dtype",
            "float32",
            "--quiet",
            "--json",
            str(out),
            "--csv",
            str(csv_path),
        ]
    )
    assert rc == 0
    doc = json.loads(out.read_text())
    assert doc["episodes"] == 6 and doc["policy"] == "null" and sum(doc["causes"].values()) == 6
    import csv

    rows = list(csv.DictReader(csv_path.open()))
    assert len(rows) == 6 and {r["cause"] for r in rows} <= set(doc["causes"])
    assert all(150.0 <= float(r["param/c_m"]) <= 300.0 for r in rows)
    assert sum(int(r["good_landing"]) for r in rows) == 0 and sum(int(r["good_landing_aim"]) for r in rows) == 0
    assert doc["good_landing_aim_pct"] == 0.0 and len(doc["good_landing_aim_ci95"]) == 2
    assert "Good Landing, aim" in capsys.readouterr().out
    assert cli.main(["evaluate", "--set", "failure_probability=2", "--quiet"]) == 2
    assert "failure_probability" in capsys.readouterr().err
    assert cli.main(["evaluate", "--policy", "nope", "--episodes", "2", "--quiet", "--dtype", "float32"]) == 2
    assert cli.main(["evaluate", "--preset", "mars", "--quiet"]) == 2


def test_record_episode_matches_monte_carlo_and_figures(tmp_path):
    """The recorded episode is episode 1 of the Monte Carlo. Batch size changes XLA's rounding, so
    in float64 the two runs agree to ~1e-12 m (float32 amplifies such differences over an
    episode; measured: 3 steps apart)."""
    from asteroid_gnc.evaluation import record_episode
    from asteroid_gnc.figures import plot_histograms, plot_trajectory

    env = Env("paper", dtype="float64")
    pol = make_policy("scripted", env)
    res = monte_carlo(env, pol, 3, seed=2, progress=False)
    rec = record_episode(env, pol, seed=2, episode=1)
    assert len(rec["t_s"]) == res["steps"][1]
    assert rec["cause"] == CAUSES[res["cause"][1]]
    np.testing.assert_allclose(np.linalg.norm(rec["r_A"][-1] - rec["site_A"]), res["range_m"][1], rtol=1e-9)
    p1 = plot_trajectory(rec, str(tmp_path / "traj.png"))
    p2 = plot_histograms(res, str(tmp_path / "hist.png"))
    for p in (p1, p2):
        with open(p, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"


def test_policy_from_file(env, tmp_path):
    f = tmp_path / "mypol.py"
    f.write_text(
        "from asteroid_gnc.policies.scripted import NullPolicy\n\ndef build(env):\n    return NullPolicy(env)\n"
    )
    pol = make_policy(f"{f}:build", env)
    r = monte_carlo(env, pol, 2, seed=0, progress=False)
    assert r["good_landing"].sum() == 0
    with pytest.raises(ValueError, match="has no"):
        make_policy(f"{f}:nothing", env)
    with pytest.raises(ValueError, match="does not exist"):
        make_policy(str(tmp_path / "missing.py"), env)


def test_csv_is_written_atomically(tmp_path, monkeypatch):
    """write_csv goes through a temporary file in the same folder and a rename: a failure at any point
    leaves the previous file whole and no partial file behind."""
    import os

    from asteroid_gnc.evaluation import METRICS, write_csv

    res = {
        "cause": np.array([1, 7]),
        "good_landing": np.array([True, False]),
        "good_landing_aim": np.array([False, False]),
        "steps": np.array([10, 12]),
        "t_s": np.array([60.0, 72.0]),
        "return": np.array([1.0, -50.0]),
        **{k: np.array([0.5, np.nan]) for k in METRICS},
        "param/a_m": np.array([250.0, 260.0]),
    }
    path = tmp_path / "e.csv"
    write_csv(res, path)
    first = path.read_text()
    assert first.splitlines()[0].startswith("episode,cause") and len(first.splitlines()) == 3

    def crash(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", crash)
    res["param/a_m"] = np.array([1.0, 2.0])
    with pytest.raises(OSError, match="disk full"):
        write_csv(res, path)
    assert path.read_text() == first
    assert [p.name for p in tmp_path.iterdir()] == ["e.csv"]


def test_a_policy_is_flown_with_the_observation_it_was_trained_with(tmp_path):
    """v_ref (reward.v0_ms, reward.tau_s) enters the observation: a policy trained with other values is
    refused by an environment that would show it another v_error, and the CLI flies it with its own."""
    from asteroid_gnc.learning import checkpoint as ck
    from asteroid_gnc.policies import observation_overrides
    from asteroid_gnc.policies.trained import TrainedPolicy, shipped_path

    arrays, meta = ck.load_arrays(shipped_path("compact"), kind="policy")
    meta = dict(meta, env_overrides=dict(meta.get("env_overrides") or {}, **{"reward.v0_ms": 1.5}))
    meta.pop("format_version"), meta.pop("package_version", None)
    path = str(tmp_path / "fast.npz")
    ck.save_arrays(path, arrays, meta)
    site = {"reward.tau_s": 300.0, "task.target": "site", "task.seeker_frame": "inertial"}
    assert observation_overrides(path) == {"reward.v0_ms": 1.5, **site}
    # the shipped compact was trained at its recipe's reference speed (0.8 m/s; the default is 0.5)
    assert observation_overrides("compact") == {"reward.v0_ms": 0.8, **site}
    aim = observation_overrides("aim")  # a policy of another task mode brings its platform rule too
    assert aim["task.target"] == "aim_point" and aim["task.realign_deg"] == 30.0
    assert aim["task.seeker_frame"] == "asteroid"  # its recipe carries the frame along with the asteroid
    assert observation_overrides("drdv") == {}
    with pytest.raises(ValueError, match="observation fields"):
        TrainedPolicy(path, Env("paper", dtype="float32"))
    TrainedPolicy(path, Env("paper", **{"sim.dtype": "float32", "reward.v0_ms": 1.5}))  # accepted
    out = tmp_path / "e.json"
    rc = cli.main(
        ["evaluate", "--policy", path, "--episodes", "2", "--dtype", "float32", "--json", str(out), "--quiet"]
    )
    assert rc == 0 and json.loads(out.read_text())["episodes"] == 2


def test_failures_are_named_once_each_by_criterion():
    """Every episode that is not a good landing is counted under one failure: its termination cause,
    or the first landing limit (rate, speed, position) it broke."""
    res = {
        "cause": np.array([1, 1, 1, 1, 1, 2, 7, 4]),
        "good_landing": np.array([True, True, False, False, False, False, False, False]),
        "good_landing_aim": np.array([True, False, False, False, False, False, False, False]),
        # landed: good; aim miss 1.5 m (paper good); too fast; over the rate limit and too fast; rate
        "position_error_m": np.array([0.1, 0.2, 0.1, 0.3, 0.2, 40.0, 9.0, 30.0]),
        "miss_aim_point_m": np.array([0.5, 1.5, 0.4, 0.6, 0.7, 45.0, 12.0, 33.0]),
        "speed_ms": np.array([0.02, 0.04, 0.12, 0.3, 0.05, 0.3, 0.05, 1.0]),
        "worst_rate_rads": np.array([0.001, -0.003, 0.002, -0.03, 0.026, 0.2, 0.01, 0.0]),
    }
    aim = failure_causes(res, "aim")
    assert aim == {"contact": 1, "rate_limit": 1, "range_divergence": 1, "landed_rate": 2, "landed_speed": 1,
                   "position": 1}  # fmt: skip
    assert sum(aim.values()) == int(np.sum(~res["good_landing_aim"]))
    paper = failure_causes(res, "paper")
    assert "position" not in paper and sum(paper.values()) == int(np.sum(~res["good_landing"]))
    # the limits are the config's: a looser rate limit moves the two rate failures to what they break next
    loose = failure_causes(res, "aim", limits=(1.0, 0.1, 0.05))
    assert loose["landed_speed"] == 2 and "landed_rate" not in loose and loose["position"] == 1


def test_floor_and_thrust_feasible_rates_count_only_feasible_episodes():
    n = 10
    res = {
        "cause": np.ones(n, int),
        "good_landing": np.ones(n, bool),
        "good_landing_aim": np.array([1, 1, 1, 1, 1, 1, 0, 0, 0, 1], bool),
        "position_error_m": np.zeros(n),
        "miss_aim_point_m": np.zeros(n),
        "speed_ms": np.zeros(n),
        "worst_rate_rads": np.zeros(n),
        "fuel_kg": np.ones(n),
        "arrival_angle_rad": np.zeros(n),
        "param/nav_floor_m": np.array([0.1, 0.2, 0.3, 0.1, 0.1, 0.1, 1.5, 1.2, 0.2, 0.99]),
    }
    s = summarize(res)
    assert s["floor_feasible_pct"] == 80.0 and s["floor_feasible_episodes"] == 8
    assert s["good_landing_aim_of_feasible_pct"] == pytest.approx(100.0 * 7 / 8)  # episode 8 fails
    lo, hi = s["good_landing_aim_of_feasible_ci95"]
    assert (lo, hi) == pytest.approx(tuple(100 * x for x in wilson_interval(7, 8)))
    thrust = np.array([1, 1, 1, 1, 1, 1, 1, 1, 0, 0], bool)  # the floor-feasible failure is thrust-infeasible
    t = summarize(res, thrust_feasible=thrust)
    assert t["thrust_feasible_pct"] == 80.0 and t["feasible_episodes"] == 6
    assert t["good_landing_aim_of_thrust_feasible_pct"] == 100.0
    with pytest.raises(ValueError, match="shape"):
        summarize(res, thrust_feasible=thrust[:3])
    site = {k: v for k, v in res.items() if k != "param/nav_floor_m"}
    assert "floor_feasible_pct" not in summarize(site)  # mode site: no navigation floor


def test_monte_carlo_columns_carry_the_navigation_floor_of_each_episode():
    """In a virtual-seeker mode each episode's floor is approach.navigation_floor's for the same draws."""
    from asteroid_gnc.approach import navigation_floor
    from asteroid_gnc.policies.scripted import NullPolicy

    env = Env("aim-point", **{"sim.dtype": "float64", "task.time_limit_s": 60.0})
    res = monte_carlo(env, NullPolicy(env), 8, seed=3, progress=False)
    want = navigation_floor(env, 8, seed=3).floor_m
    np.testing.assert_allclose(res["param/nav_floor_range_m"], want, rtol=1e-12, atol=1e-12)
    # with the angle bias at the platform's final attitude: another miss, the same without the bias
    assert np.all(res["param/nav_floor_m"] != res["param/nav_floor_range_m"])
    flat = Env("aim-point", **{"sim.dtype": "float64", "task.time_limit_s": 60.0, "sensors.angle_bias_max": 0.0})
    res0 = monte_carlo(flat, NullPolicy(flat), 8, seed=3, progress=False)
    np.testing.assert_allclose(res0["param/nav_floor_m"], res0["param/nav_floor_range_m"], rtol=0, atol=1e-9)
    assert res["landing_limits"] == (1.0, 0.1, 0.025)
    site = Env("paper", **{"sim.dtype": "float32", "task.time_limit_s": 60.0})
    assert "param/nav_floor_m" not in monte_carlo(site, NullPolicy(site), 4, seed=3, progress=False)
