"""Physics tests run in float64.

Compiled code is bounded per test process. XLA:CPU maps every compiled kernel into its own memory
regions (~3 per kernel: code, read-only and writable data), and the jit caches keep them for as long as
the process lives. One test process compiles thousands of programs (every test builds its own
simulator, learner or Monte Carlo), and Linux caps a process at ``vm.max_map_count`` regions (65,530
by default): past the cap the next compilation or executable load fails inside XLA and the process dies
with SIGSEGV. After each test, when the process holds more than a third of the cap, the jit caches are
cleared (``jax.clear_caches``), which unmaps every compiled program; later tests recompile what they
need.

``ASTEROID_GNC_TEST_CACHE=DIR`` keeps compiled XLA programs in a persistent cache shared by the test
processes (pytest-xdist workers and the CLI subprocesses some tests start): many tests build the same
simulator or learner, so each such program is compiled once. The test command (scripts/test.sh) gives
every run a fresh one; plain ``pytest`` runs without it unless the variable is set.
"""

import os

import jax
import pytest

_cache = os.environ.get("ASTEROID_GNC_TEST_CACHE")
if _cache:
    jax.config.update("jax_compilation_cache_dir", _cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    # the CLI subprocesses some tests start read the same settings from their environment
    os.environ.update(
        JAX_COMPILATION_CACHE_DIR=_cache,
        JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
        JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0",
    )

import asteroid_gnc  # noqa: E402
from asteroid_gnc.compiled import release_if_crowded  # noqa: E402

asteroid_gnc.enable_x64()


@pytest.fixture(autouse=True)
def _bounded_compiled_code():
    """Clear the jit caches after a test that leaves the process above a third of its region cap."""
    yield
    release_if_crowded()


# hypothesis: the same examples on every run (a failure in CI reproduces locally);
# HYPOTHESIS_PROFILE=explore draws new ones
from hypothesis import settings  # noqa: E402

settings.register_profile("default", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))


# the longest tests first, so that neither xdist worker is left with one of them at the end
_LONG_FIRST = (
    "tests/test_recipe.py::test_recipe_runs",
    "tests/test_distributed.py::test_ray_backend",
    "tests/test_sweep.py::test_sweep_trains",
    "tests/test_campaign.py::test_cells_are",
    "tests/learning/test_ppo.py",
    "tests/test_fuzz.py::test_random_action_campaign",
    "tests/test_fuzz.py::test_valid_numeric",
    "tests/test_reports.py",
    "tests/test_evaluation.py",
    "tests/test_wrappers.py",
    "tests/test_runtime.py",
)


# The long tier (marker ``long``): checks that train end to end, start Ray or PyTorch, fly
# campaign-scale Monte Carlos, or repeat a matrix whose representative the quick tier keeps.
# ``scripts/test.sh`` runs the quick tier (``-m "not long"``); ``scripts/test.sh --all`` (CI) runs both.
# Each entry is a node-id prefix and why it is long; a prefix that matches no collected test is an
# error when the whole suite is collected (not narrowed by -k, --lf or --ignore): a renamed test cannot
# drop out of the tier unnoticed.
LONG = {
    "tests/test_recipe.py::test_recipe_runs": "trains a two-stage recipe, then again with a stop and resume",
    "tests/test_sweep.py": "trains recipe runs in process and as Ray tasks",
    **{
        f"tests/test_sb3.py::{t}": "trains sb3-contrib's RecurrentPPO (PyTorch) and flies its model"
        for t in ("test_vec_env_is", "test_jax_policy_equals", "test_sb3_model_flies", "test_an_unsupported_activation")
    },
    "tests/test_distributed.py::test_ray_backend": "starts a local Ray cluster and kills a worker",
    "tests/test_campaign.py::test_cells_are": "flies a campaign's cells, then resumes it",
    "tests/test_campaign.py::test_campaign_command": "flies a campaign from the command line",
    "tests/learning/test_ppo.py::test_short_training_run": "12 PPO updates of 64 environments",
    "tests/learning/test_ppo.py::test_resume_is": "trains three runs to compare a resume bit for bit",
    "tests/learning/test_ppo.py::test_policy_file_flies": "trains, then flies the policy in three harnesses",
    "tests/learning/test_ppo.py::test_value_network_width": "trains a run to refuse its checkpoint",
    "tests/learning/test_ppo.py::test_learner_flies_the_range_scale": "compiles a float64 PPO update",
    "tests/test_fuzz.py::test_random_action_campaign": "100,000 random-thruster episodes over eight cases",
    "tests/test_fuzz.py::test_valid_numeric": "flies four simulators built from drawn overrides",
    "tests/test_reports.py::test_reproduce_writes": "reproduce: a report's Monte Carlos, then read back",
    "tests/test_reports.py::test_demo": "demo: Monte Carlo reports with figures",
    "tests/test_approach.py": "geometric feasibility over thousands of episodes",
    "tests/test_bench.py::test_benchmark_prints_its_figure_lines[train_throughput]": "compiles a PPO update",
    "tests/test_bench.py::test_benchmark_prints_its_figure_lines[update_profile]": "compiles a PPO update's parts",
    "tests/test_bench.py::test_benchmark_prints_its_figure_lines[monte_carlo_backends_ray]": "starts a local Ray",
    "tests/test_basilisk.py::test_thrusters_off": "Basilisk: 600 s of drift in both simulators, and a point-mass control",
    "tests/test_basilisk.py::test_one_pulse": "Basilisk: a thruster pulse against the rocket equation",
    "tests/test_basilisk.py::test_observation_from": "Basilisk: our observation of its state, in two task modes",
    "tests/test_basilisk.py::test_command_flies": "Basilisk: the basilisk command on two episodes, and evaluate's",
    "tests/test_basilisk.py::test_gravity_difference": "Basilisk: its polyhedral field against ours",
    "tests/physics/test_shapes.py::test_eros_gravity_against_basilisk": "Basilisk: its polyhedral field on Eros",
    # matrices: the quick tier keeps preset paper (both dtypes), one seed, the shipped compact policy
    **{
        f"tests/test_env.py::test_reset_and_step_every_preset[{p}-": "the preset matrix beyond paper"
        for p in ("aim-point", "hover", "increased-variation", "paper-train", "reference-code", "small-lander")
    },
    "tests/test_navigation.py::test_virtual_seeker_is_the_true_geometry_without_errors[4]": "a second seed",
    "tests/test_navigation.py::test_virtual_seeker_is_the_true_geometry_without_errors[5]": "a third seed",
    "tests/test_runtime.py::test_runtime_matches_the_jax_policy_on_a_logged_episode[paper-": "the Table 6 network",
    "tests/test_runtime.py::test_runtime_matches_the_jax_policy_on_a_logged_episode[aim-": "the aim-point policy",
}


def _long_reason(nodeid: str) -> str | None:
    return next((why for prefix, why in LONG.items() if nodeid.startswith(prefix)), None)


@pytest.hookimpl(tryfirst=True)  # before -m deselects: marks are added first
def pytest_collection_modifyitems(config, items):
    whole = {os.path.normpath(a) for a in config.args} <= {"tests", os.path.abspath("tests")}
    narrowed = config.option.keyword or any(config.getoption(o, None) for o in ("lf", "ignore", "ignore_glob"))
    if whole and not narrowed:
        unmatched = [p for p in LONG if not any(i.nodeid.startswith(p) for i in items)]
        if unmatched:
            raise pytest.UsageError(f"tests/conftest.py LONG names no collected test: {unmatched}")
    for item in items:
        why = _long_reason(item.nodeid)
        if why:
            item.add_marker(pytest.mark.long(why))  # the reason travels with the mark

    def rank(item):
        for i, prefix in enumerate(_LONG_FIRST):
            if item.nodeid.startswith(prefix):
                return i
        return len(_LONG_FIRST)

    items.sort(key=rank)  # stable: the order within each group is kept


# lines a test records with record_property("summary", text), printed at the end of the run (also from
# xdist workers, whose own output is not shown)
_SUMMARY: list[str] = []


def pytest_runtest_logreport(report):
    if report.when == "call":
        _SUMMARY.extend(v for k, v in report.user_properties if k == "summary")


def pytest_terminal_summary(terminalreporter):
    if _SUMMARY:
        terminalreporter.section("recorded by the tests")
        for line in sorted(_SUMMARY):
            terminalreporter.write_line(line)
