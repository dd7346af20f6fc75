"""Every benchmark in bench/ runs at a tiny size and prints the figure lines its docstring documents,
each with its numbers, so that a benchmark cannot break unnoticed. The sizes are smoke sizes: the
numbers are not checked against any speed (a speed floor belongs to a benchmark run, not a test),
only that they are there and, where a line carries one, its correctness check (identical results,
the polyhedral field's error falling with mesh refinement)."""

import os
import re
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NUM = r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?"  # a printed number

TRAIN_TINY = ["--set", "n_envs=4", "--set", "rollout_steps=4", "--set", "bptt_chunk=2", "--set", "minibatches=1",
              "--set", "epochs=1", "--set", "test_every=0"]  # fmt: skip

# script, tiny-size arguments, [(regex of a figure line, how many such lines)]
CASES = {
    "runtime_latency": (
        ["--policy", "compact", "paper", "--steps", "50", "--repeats", "1"],
        [(rf"runtime_latency policy=(compact|paper) us_per_step={NUM} weights_bytes=\d+ params=\d+", 2)],
    ),
    "polyhedron_gravity": (
        ["--mesh", "ico1", "ico2", "--points", "16", "--reps", "1", "--dtype", "float64"],
        [
            (
                rf"polyhedron_gravity mesh=ico[12] faces=\d+ edges=\d+ dtype=float64 N=16 ns_per_point_face={NUM} "
                rf"us_per_point={NUM} gravity_bound_env_steps_per_s=\d+ compile_s={NUM} ref=ellipsoid "
                rf"max_rel_dev=({NUM}) \(one device\)",
                2,
            )
        ],
    ),
    "env_throughput": (
        [
            "--sizes",
            "4",
            "--reps",
            "1",
            "--chunk",
            "2",
            "--gravity",
            "point",
            "--dtype",
            "float32",
            "--points",
            "16",
            "--gravity-reps",
            "1",
            "--contact-runs",
            "1",
            "--contact-n",
            "4",
            "--mesh-cases",
            "irregular-l2",
            "--mesh-n",
            "4",
            "--face-select",
            "itokawa_1000",
            "--face-select-n",
            "8",
        ],  # fmt: skip
        [
            (rf"gravity_cost form=(prolate|general) dtype=float32 N=16 ns_per_point={NUM} \(one device\)", 2),
            (r"env_throughput preset=paper gravity=(ellipsoid|point) dtype=float32 N=4.* env_steps_per_s=\d+ ", 3),
            (
                rf"mesh_cost case=irregular-l2 preset=irregular faces=320 env_steps_per_s=\d+ "
                rf"ellipsoid_env_steps_per_s=\d+ ratio={NUM} ",
                1,
            ),
            (rf"contact_cost env_steps_per_s_with=\d+ without=\d+ ratio={NUM} ", 1),
            (rf"face_select shape=itokawa_1000 faces=1000 N=8 sort_ms={NUM} nonzero_ms={NUM} search_ms={NUM} ", 1),
        ],
    ),
    "monte_carlo_backends": (
        ["--episodes", "4", "--no-ray"],
        [(rf"monte_carlo backend=inprocess .*episodes=4 wall_s={NUM} episodes_per_s={NUM}", 4)],
    ),
    # the long tier (tests/conftest.py): each compiles a PPO update, about a minute on two cores
    "train_throughput": (
        ["--arch", "compact", "--updates", "1", *TRAIN_TINY],
        [(r"train_throughput arch=compact env_steps_per_s=\d+ rollout_env_steps_per_s=\d+ steps_per_update=16 ", 1)],
    ),
    "update_profile": (
        ["--reps", "1", "--sequences", "2", *TRAIN_TINY],
        [
            (rf"update_profile arch=compact devices=\d part=rollout env_steps=16 s={NUM}", 1),
            (
                rf"update_profile arch=compact devices=\d part=grad sequences_per_device=\d+ .*s={NUM} ms_per_sequence={NUM}",
                2,  # --sequences 2 and the config's own minibatch (4)
            ),
            (rf"update_profile arch=compact devices=\d part=update .*s={NUM} env_steps_per_s=\d+", 1),
        ],
    ),
    "monte_carlo_backends_ray": (
        ["--episodes", "4"],
        [
            (rf"monte_carlo backend=inprocess .*episodes=4 wall_s={NUM} episodes_per_s={NUM}", 4),
            (rf"monte_carlo backend=ray (cold|warm) workers=\d+ .*episodes=4 wall_s={NUM} .*identical=True", 2),
        ],
    ),
}


def _run(script: str, args: list[str]) -> list[str]:
    p = subprocess.run(
        [sys.executable, os.path.join(ROOT, "bench", f"{script}.py"), *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert p.returncode == 0, f"{script} exited {p.returncode}:\n{p.stdout}\n{p.stderr[-4000:]}"
    return p.stdout.splitlines()


def test_every_benchmark_has_a_smoke_case():
    scripts = {f[:-3] for f in os.listdir(os.path.join(ROOT, "bench")) if f.endswith(".py")}
    assert scripts == {k.removesuffix("_ray") for k in CASES}


@pytest.mark.parametrize("name", list(CASES))
def test_benchmark_prints_its_figure_lines(name, record_property):
    args, figures = CASES[name]
    lines = _run(name.removesuffix("_ray"), args)
    for pattern, count in figures:
        found = [m for ln in lines if (m := re.match(pattern, ln))]
        assert len(found) == count, f"{name}: {len(found)} lines match {pattern!r}, expected {count}:\n" + "\n".join(
            lines
        )
    if name == "polyhedron_gravity":  # the field's error against the closed-form ellipsoid falls with level
        coarse, fine = (float(m.group(1)) for m in (re.match(figures[0][0], ln) for ln in lines) if m)
        assert 0 < fine < coarse / 2 < 0.15, (coarse, fine)
    if name.startswith("monte_carlo_backends"):
        assert all("identical=False" not in ln for ln in lines), lines
    record_property("summary", f"bench/{name.removesuffix('_ray')}.py smoke run: {len(lines)} lines")
