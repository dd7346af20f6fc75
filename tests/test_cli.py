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
    import asteroid_gnc.learning.train

    def no_work(*a, **k):
        raise AssertionError("an input error must stop the command before any work")

    # the class itself, not the module attribute: a module first imported during the test would keep
    # a patched name after the test (``from .env import Env``), for every later test in this process
    monkeypatch.setattr(asteroid_gnc.env.Env, "__init__", no_work)
    # and the learner cache, which hands out an already-built learner without building an Env
    monkeypatch.setattr(asteroid_gnc.learning.train, "shared_learner", no_work)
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
    import asteroid_gnc.demo
    import asteroid_gnc.env
    import asteroid_gnc.learning.train
    import asteroid_gnc.reports

    def no_work(*a, **k):
        raise AssertionError("the destination must be checked before any work")

    monkeypatch.setattr(asteroid_gnc.env.Env, "__init__", no_work)  # the class (see test_bad_set_items...)
    monkeypatch.setattr(asteroid_gnc.learning.train, "shared_learner", no_work)
    monkeypatch.setattr(asteroid_gnc.reports, "reproduce", no_work)
    monkeypatch.setattr(asteroid_gnc.demo, "demo", no_work)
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


def _stub_monte_carlo(monkeypatch, n=4, landed=True):
    """evaluate without a simulator: Env, make_policy and monte_carlo replaced by stubs; ``n`` episodes,
    all landed (cause 1) or none (cause 3)."""
    import asteroid_gnc.env
    import asteroid_gnc.evaluation
    import asteroid_gnc.policies

    metrics = ("position_error_m", "speed_ms", "worst_rate_rads", "fuel_kg", "miss_aim_point_m", "arrival_angle_rad")
    res = {
        "cause": np.full(n, 1 if landed else 3),
        "good_landing": np.full(n, landed),
        "good_landing_aim": np.zeros(n, bool),
        **{k: np.ones(n) for k in metrics},
        "wall_s": 0.1,
        "env_steps": 40,
    }
    monkeypatch.setattr(asteroid_gnc.env.Env, "__init__", lambda self, cfg: None)  # the class (see above)
    monkeypatch.setattr(asteroid_gnc.policies, "make_policy", lambda *a, **k: object())
    monkeypatch.setattr(asteroid_gnc.evaluation, "monte_carlo", lambda *a, **k: res)


def test_evaluate_json_is_strict_when_nothing_landed(tmp_path, capsys, monkeypatch):
    """With no landed episode the statistics are NaN; the JSON file holds null there (strict JSON,
    readable by any parser), written atomically (nothing else left in the folder)."""
    n = 4
    _stub_monte_carlo(monkeypatch, n, landed=False)
    out = tmp_path / "s.json"
    out.write_text("old")
    assert cli.main(["evaluate", "--policy", "null", "--episodes", str(n), "--quiet", "--json", str(out)]) == 0

    def refuse(c):
        raise ValueError(f"non-strict JSON constant {c}")

    doc = json.loads(out.read_text(), parse_constant=refuse)
    assert doc["terminal_position_cm"]["mean"] is None and doc["fuel_kg"]["n"] == 0
    assert doc["good_landing_pct"] == 0.0 and sum(doc["causes"].values()) == n
    assert [p.name for p in tmp_path.iterdir()] == ["s.json"]


def test_the_printed_preset_says_when_it_was_overridden(tmp_path, capsys, monkeypatch):
    _stub_monte_carlo(monkeypatch)
    out = tmp_path / "s.json"
    argv = ["evaluate", "--policy", "null", "--episodes", "4", "--quiet", "--json", str(out)]
    assert cli.main(argv) == 0
    assert "preset=paper episodes=4" in capsys.readouterr().out
    assert json.loads(out.read_text())["overrides"] == {}
    assert cli.main(argv + ["--set", "asteroid.srp_max_ms2=1e-5", "--set", "kappa=-40"]) == 0
    text = capsys.readouterr().out
    assert "preset=paper (overridden: asteroid.srp_max_ms2=1e-05, reward.kappa=-40" in text
    assert json.loads(out.read_text())["overrides"] == {"asteroid.srp_max_ms2": 1e-5, "reward.kappa": -40}
    # the same value as the preset's is no override
    assert cli.main(argv + ["--set", "asteroid.srp_max_ms2=1e-4"]) == 0
    assert "overridden" not in capsys.readouterr().out


def test_fields_lists_every_field_with_its_value_and_description(capsys):
    from asteroid_gnc.config import make_config
    from asteroid_gnc.learning.config import PPOConfig
    from asteroid_gnc.overrides import field_names

    assert cli.main(["fields", "--preset", "small-lander"]) == 0
    text = capsys.readouterr().out
    lines = text.splitlines()
    small = make_config("small-lander")
    for name in field_names():
        sec, f = name.split(".")
        (ln,) = [x for x in lines if x.strip().startswith(f"{name} = ")]
        assert repr(getattr(getattr(small, sec), f)) in ln
    assert "spacecraft.side_m = 0.2" in text and "[m]" in text
    import dataclasses

    for f in dataclasses.fields(PPOConfig):
        assert f"ppo.{f.name} = " in text
    assert cli.main(["fields", "--preset", "nope"]) == 2
    assert "unknown preset" in _one_error_line(capsys)


def test_set_routing_never_sends_a_name_to_the_wrong_config(monkeypatch):
    import asteroid_gnc.overrides as O

    ppo, env = cli._split_sets(["ppo.epochs=3", "lr_policy=1e-4", "env.reward.zeta=30", "srp_max_ms2=1e-6"])
    assert ppo == {"epochs": 3, "lr_policy": 1e-4}
    assert env == {"reward.zeta": 30, "srp_max_ms2": 1e-6}
    with pytest.raises(ValueError, match="unknown PPO config field"):
        cli._split_sets(["ppo.zeta=1"])
    # a bare name that both configs have is refused, never guessed
    real = O.field_names
    monkeypatch.setattr(O, "field_names", lambda: real() + ["reward.epochs"])
    with pytest.raises(ValueError, match="both a PPO and an environment field"):
        cli._split_sets(["epochs=3"])
    assert cli._split_sets(["ppo.epochs=3"])[0] == {"epochs": 3}


@pytest.mark.parametrize("item", ["task.target=aim_point", "target=aim_point"])
def test_a_policy_flown_in_another_task_mode_by_hand_is_refused(item, capsys):
    """The shipped site-mode policy with task.target set by hand to another mode: a clear error before
    any work (a policy flies in the task mode of its training, whatever the preset)."""
    assert cli.main(["evaluate", "--policy", "compact", "--episodes", "4", "--set", item]) == 2
    err = _one_error_line(capsys)
    assert "task mode" in err and "task.target=site" in err


def test_the_aim_policy_flies_in_its_own_task_mode_whatever_the_preset(tmp_path, capsys, monkeypatch):
    """``evaluate --policy aim`` on the default preset flies mode aim_point with its platform rule (from
    the policy file's metadata); a hover transfer by hand is allowed (the same virtual seeker)."""
    import asteroid_gnc.env

    seen = []
    _stub_monte_carlo(monkeypatch)
    monkeypatch.setattr(asteroid_gnc.env.Env, "__init__", lambda self, cfg: seen.append(cfg))
    out = tmp_path / "a.json"
    assert cli.main(["evaluate", "--policy", "aim", "--episodes", "4", "--quiet", "--json", str(out)]) == 0
    assert seen[-1].task.target == "aim_point" and seen[-1].task.realign_deg == 30.0
    assert "good_landing_aim_pct" in json.loads(out.read_text())
    assert cli.main(["evaluate", "--policy", "aim", "--episodes", "4", "--quiet", "--set", "task.target=hover"]) == 0
    assert seen[-1].task.target == "hover"
    assert cli.main(["evaluate", "--policy", "aim", "--episodes", "4", "--set", "task.target=site"]) == 2
    assert "task mode" in _one_error_line(capsys)


def test_user_errors_of_every_command_exit_2_with_one_line(tmp_path, capsys, monkeypatch):
    """A seed given twice to a sweep, a malformed Ray --address (evaluate, campaign, sweep) and
    --resume of a run stopped before its first checkpoint: exit 2 and one line, before any work."""
    import asteroid_gnc.env
    import asteroid_gnc.learning.train
    import asteroid_gnc.sweep

    def no_work(*a, **k):
        raise AssertionError("an input error must be reported before any work")

    monkeypatch.setattr(asteroid_gnc.env.Env, "__init__", no_work)
    monkeypatch.setattr(asteroid_gnc.learning.train, "shared_learner", no_work)
    monkeypatch.setattr(asteroid_gnc.sweep, "run_sweep", no_work)
    out = str(tmp_path / "out")
    cases = [(["sweep", "compact", "--seeds", "1", "2", "1", "--out", out], "seed given twice")]
    for address in ("localhost", "host:port", "host:0", "host:99999", ":6379", "ray://a b:1", "a b:1", "::1:80"):
        ray = ["--backend", "ray", "--address", address]
        cases += [
            (["evaluate", "--policy", "null", "--episodes", "2", "--quiet"] + ray, "--address"),
            (["campaign", "spin-com", "--out", out, "--quiet"] + ray, "--address"),
            (["sweep", "compact", "--seeds", "1", "--out", out] + ray[:2] + ray[2:], "--address"),
        ]
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    stopped = tmp_path / "stopped"  # started, stopped before its first checkpoint
    stopped.mkdir()
    (stopped / "config.json").write_text(json.dumps({"ppo": {}, "env_overrides": {}}))
    (stopped / "log.jsonl").write_text("")
    cases += [(["train", "--run", str(d), "--resume", "--quiet"], "run without --resume") for d in (fresh, stopped)]
    for argv, said in cases:
        assert cli.main(argv) == 2, argv
        assert said in _one_error_line(capsys), argv
    assert not (tmp_path / "out").exists()
    from asteroid_gnc.distributed import check_address

    assert check_address("auto") is None and check_address("ray://head") is None
    assert check_address("10.0.0.2:6379") == ("10.0.0.2", 6379) and check_address("ray://h:10001") == ("h", 10001)
    assert check_address("[::1]:6379") == ("::1", 6379)


def test_outputs_that_are_not_regular_files_or_too_long_are_refused_before_any_work(tmp_path, capsys, monkeypatch):
    """--json / --csv naming a FIFO, a socket, a device (directly or through a symlink) or a name too
    long for the file system: exit 2 and one line, before any work; the path is left as it was."""
    import os
    import socket
    import stat

    import asteroid_gnc.env

    def no_work(*a, **k):
        raise AssertionError("the destination must be checked before any work")

    monkeypatch.setattr(asteroid_gnc.env.Env, "__init__", no_work)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    sock_path = tmp_path / "sock"
    sock = socket.socket(socket.AF_UNIX)
    sock.bind(str(sock_path))
    link = tmp_path / "link.json"
    link.symlink_to(fifo)
    ev = ["evaluate", "--policy", "null", "--episodes", "2", "--quiet"]
    try:
        for opt in ("--json", "--csv"):
            for path, said in ((fifo, "a FIFO"), (sock_path, "a socket"), ("/dev/full", "a character device"),
                               (link, "a FIFO (through the link"), (tmp_path / ("n" * 300), "File name too long")):  # fmt: skip
                assert cli.main(ev + [opt, str(path)]) == 2, (opt, path)
                err = _one_error_line(capsys)
                assert err.startswith(f"error: {opt} {path}") and said in err, err
    finally:
        sock.close()
    assert stat.S_ISFIFO(os.stat(fifo).st_mode) and stat.S_ISCHR(os.stat("/dev/full").st_mode) and link.is_symlink()


def test_a_write_that_fails_after_the_work_is_one_line(tmp_path, capsys, monkeypatch):
    """A destination that fails at write time (disk full: ENOSPC) is exit 2 and one line naming it;
    another OSError (an environment failure) is exit 1 and one line."""
    import os

    from asteroid_gnc.learning import checkpoint as ck

    def full_disk(folder):
        fd, tmp = ck.tempfile.mkstemp(prefix=".tmp-", dir=folder)
        os.close(fd)
        return os.open("/dev/full", os.O_WRONLY), tmp

    monkeypatch.setattr(ck, "_temp_beside", full_disk)
    out = tmp_path / "s.json"
    monkeypatch.setattr(cli, "_dispatch", lambda args: ck.atomic_write_bytes(str(out), b"{}") or 0)
    assert cli.main(["presets"]) == 2
    assert "No space left on device" in _one_error_line(capsys) and not out.exists()
    assert os.listdir(tmp_path) == []

    def broken(args):
        raise OSError(5, "Input/output error", "/some/file")

    monkeypatch.setattr(cli, "_dispatch", broken)
    assert cli.main(["presets"]) == 1
    assert _one_error_line(capsys) == "error: /some/file: Input/output error"


def test_output_folders_with_names_too_long_or_a_file_for_cells_are_refused_before_any_work(
    tmp_path, capsys, monkeypatch
):
    """A folder to create whose name (or a parent's) is too long for the file system, and a campaign
    --out whose cells/ is a file: exit 2 and one line, before anything flies or trains."""
    import asteroid_gnc.demo
    import asteroid_gnc.env
    import asteroid_gnc.learning.train
    import asteroid_gnc.reports

    def no_work(*a, **k):
        raise AssertionError("the destination must be checked before any work")

    monkeypatch.setattr(asteroid_gnc.env.Env, "__init__", no_work)
    monkeypatch.setattr(asteroid_gnc.learning.train, "shared_learner", no_work)
    monkeypatch.setattr(asteroid_gnc.reports, "reproduce", no_work)
    monkeypatch.setattr(asteroid_gnc.demo, "demo", no_work)
    long = "d" * 300
    cases = [
        ["demo", "--out", str(tmp_path / long), "--quiet"],
        ["reproduce", "--out", str(tmp_path / long / "r"), "--quiet"],
        ["train", "--run", str(tmp_path / "new" / long), "--quiet"],
        ["evaluate", "--policy", "null", "--episodes", "2", "--figures", str(tmp_path / long), "--quiet"],
        ["campaign", "spin-com", "--out", str(tmp_path / ("x/" * 2100)), "--quiet"],  # a path past PATH_MAX
    ]
    for argv in cases:
        assert cli.main(argv) == 2, argv[:2]
        assert "File name too long" in _one_error_line(capsys), argv[:2]
    out = tmp_path / "camp"
    out.mkdir()
    (out / "cells").write_text("not a folder")
    assert cli.main(["campaign", "spin-com", "--out", str(out), "--quiet"]) == 2
    assert "cells: exists and is not a folder" in _one_error_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["camp"] and (out / "cells").read_text() == "not a folder"


def test_demo_flies_the_aim_policy_and_the_paper_reproduction_by_both_criteria(tmp_path, capsys, monkeypatch):
    """The main job (``asteroid-gnc demo``, what ./scripts/run.sh runs) flies the shipped ``aim``
    policy (the paper's stated goal, task mode aim_point) first and ``compact`` (the paper's
    site-homing experiment) beside it, greedily, on the same episodes; it prints and writes one table
    with both criteria and each policy beside the paper's Table 8. The Monte Carlo and the figures are
    stubbed here (their own tests fly them; tests/test_reports.py runs the whole demo)."""
    import os
    import types

    import asteroid_gnc.demo
    import asteroid_gnc.evaluation
    import asteroid_gnc.figures

    flown = []

    def stat(mean):
        return {"mean": mean, "std": 0.1, "max": 2 * mean, "n": 4}

    def fake_fly(policy, preset, episodes, seed, act="greedy", progress=True):
        flown.append((policy, preset, episodes, seed, act))
        aim = policy == "aim"
        s = {
            "episodes": episodes,
            "landed": episodes,
            "good_landing_pct": 99.5 if aim else 99.25,
            "good_landing_ci95": [98.0, 99.9],
            "good_landing_aim_pct": 99.0 if aim else 2.5,
            "good_landing_aim_ci95": [97.0, 99.6] if aim else [1.0, 5.0],
            "terminal_position_cm": stat(26.0),
            "terminal_velocity_cms": stat(4.9),
            "rotational_velocity_mrads": stat(0.5),
            "fuel_kg": stat(0.69 if aim else 0.71),
            "causes": {"landed": episodes} if aim else {"landed": episodes - 1, "contact": 1},
        }
        env = types.SimpleNamespace(
            config=types.SimpleNamespace(task=types.SimpleNamespace(target="aim_point" if aim else "site"))
        )
        return env, object(), {"wall_s": 1.0}, s

    def fake_figure(*args):
        path = next(a for a in args if isinstance(a, str) and "." in os.path.basename(a))
        open(path, "w").write("x")
        return path

    monkeypatch.setattr(asteroid_gnc.demo, "fly", fake_fly)
    monkeypatch.setattr(asteroid_gnc.evaluation, "record_episodes", lambda *a: [{"cause": "landed"}] * 8)
    for f in ("plot_trajectory", "plot_histograms", "plot_asteroid_3d", "animate_episode"):
        monkeypatch.setattr(asteroid_gnc.figures, f, fake_figure)
    out = tmp_path / "demo"
    assert cli.main(["demo", "--episodes", "4", "--out", str(out), "--quiet"]) == 0
    assert flown == [("aim", "aim-point", 4, 0, "greedy"), ("compact", "paper", 4, 0, "greedy")]
    text = capsys.readouterr().out
    rows = [ln for ln in text.splitlines() if ln.startswith("| `")]
    assert (
        rows[0].startswith("| `aim` | aim_point (`aim-point`) |")
        and "| 99.50 [98.00, 99.90] | 99.00 [97.00, 99.60] | 0 | 0.69 |" in rows[0]
    )
    assert rows[1].startswith("| `compact` | site (`paper`) |") and "| 2.50 [1.00, 5.00] | 1 | 0.71 |" in rows[1]
    assert text.count("| Good landing, criterion aim (%) |") == 2 and "99.78" in text  # each beside Table 8
    readme = (out / "README.md").read_text()
    assert "Made by `asteroid-gnc demo --episodes 4 --seed 0 --act greedy --out " in readme
    assert rows[0] in readme and rows[1] in readme and "![episode](episode.gif)" in readme
    assert sorted(os.listdir(out)) == ["README.md", "asteroid.png", "episode.gif", "histograms.png", "trajectory.png"]


def test_evaluate_thrust_feasibility_adds_the_ratios_and_the_feasible_rate(tmp_path, capsys):
    """``evaluate --thrust-feasibility``: the CSV carries each episode's thrust ratios, equal to
    approach.thrust_feasibility on the same draws, and the JSON and table the feasible rate; without
    the option neither appears."""
    import csv

    import numpy as np

    from asteroid_gnc.approach import thrust_feasibility
    from asteroid_gnc.config import make_config
    from asteroid_gnc.env import Env
    from asteroid_gnc.overrides import with_overrides

    base = ["evaluate", "--policy", "aim", "--preset", "aim-point", "--episodes", "3", "--seed", "4", "--quiet",
            "--act", "greedy", "--set", "asteroid.spin_rate_range_rads=[1e-6,2e-3]"]  # fmt: skip
    on, off = tmp_path / "on", tmp_path / "off"
    assert cli.main(base + ["--thrust-feasibility", "--csv", f"{on}.csv", "--json", f"{on}.json"]) == 0
    assert "thrust-feasible" in capsys.readouterr().out
    assert cli.main(base + ["--csv", f"{off}.csv", "--json", f"{off}.json"]) == 0
    rows = list(csv.DictReader(open(f"{on}.csv")))
    assert "param/thrust_path_ratio" not in next(csv.DictReader(open(f"{off}.csv")))
    doc_on, doc_off = json.loads(open(f"{on}.json").read()), json.loads(open(f"{off}.json").read())
    assert "thrust_feasible_pct" not in doc_off and 0.0 <= doc_on["thrust_feasible_pct"] <= 100.0
    cfg = with_overrides(
        make_config("aim-point"), {"asteroid.spin_rate_range_rads": (1e-6, 2e-3), "task.seeker_frame": "asteroid"}
    )
    tf = thrust_feasibility(Env(cfg), 3, 4)
    np.testing.assert_allclose([float(r["param/thrust_path_ratio"]) for r in rows], tf.path_ratio, rtol=1e-12)
    np.testing.assert_allclose([float(r["param/thrust_hold_ratio"]) for r in rows], tf.hold_ratio, rtol=1e-12)
    assert doc_on["thrust_feasible_pct"] == pytest.approx(100.0 * np.mean(tf.feasible))
