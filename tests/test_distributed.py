"""Fixed-size blocks and the Ray backend: the same seed gives the same episodes bit for bit, whatever
flies the blocks (one process, a subset of blocks, Ray workers, a worker killed mid-shard)."""

import os
import signal
import subprocess
import threading
import time

import numpy as np
import pytest

from asteroid_gnc import cli
from asteroid_gnc.config import make_config
from asteroid_gnc.env import Env
from asteroid_gnc.evaluation import BlockRunner, block_plan, monte_carlo
from asteroid_gnc.overrides import with_overrides
from asteroid_gnc.policies import make_policy

# short episodes (the 300 s time limit: 145 guidance steps; 200 s: 95), so that many blocks fly in
# seconds. The two configs (and the 2-episode blocks) are the cells of tests/test_campaign.py's grid:
# one compiled Monte Carlo each, shared through the persistent compilation cache of the test run.
SHORT = {"task.time_limit_s": 300.0, "spacecraft.com_offset_max_m": 0.05, "sim.dtype": "float64"}
SHORTER = dict(SHORT, **{"task.time_limit_s": 200.0})


@pytest.fixture(scope="module")
def cfg():
    return with_overrides(make_config("paper"), SHORT)


@pytest.fixture(scope="module")
def cfg200():
    return with_overrides(make_config("paper"), SHORTER)


def _per_episode(r):
    return {k: v for k, v in r.items() if isinstance(v, np.ndarray) and k != "shard_wall_s"}


def _assert_identical(a, b):
    a, b = _per_episode(a), _per_episode(b)
    assert set(a) == set(b) and len(a) > 30
    for k in a:
        assert np.array_equal(a[k], b[k]), k


@pytest.mark.parametrize(
    "episodes, block, plan",
    [(1, None, (1, 1)), (3, None, (2, 2)), (64, None, (32, 2)), (500, None, (250, 2)), (501, None, (126, 4)), (5000, None, (250, 20)),
     (10, 3, (3, 4)), (7, 7, (7, 1))],
)  # fmt: skip
def test_block_plan(episodes, block, plan):
    size, n = block_plan(episodes, block)
    assert (size, n) == plan
    assert size * n >= episodes and size * (n - 1) < episodes  # every episode in one block, no empty block


@pytest.mark.parametrize("bad", [0, -3, 2.5, "4"])
def test_block_plan_refuses_bad_sizes(bad):
    with pytest.raises(ValueError, match="block"):
        block_plan(10, bad)


def test_any_subset_of_blocks_gives_the_same_episodes(cfg200):
    env = Env(cfg200)
    pol = make_policy("scripted", env)
    full = monte_carlo(env, pol, 9, seed=4, progress=False, block=2)  # 5 blocks, the last one padded
    runner = BlockRunner(env, pol, 2)
    part = runner.run(4, [3, 0])  # blocks out of order, one device or two: episodes 6-7 then 0-1
    for k, v in part.items():
        assert np.array_equal(v, np.concatenate([full[k][6:8], full[k][0:2]])), k
    assert full["cause"].shape == (9,) and len(set(full["param/a_m"])) == 9


def test_unreachable_cluster_is_a_clear_error(capsys):
    t0 = time.perf_counter()
    code = cli.main(["evaluate", "--policy", "null", "--episodes", "2", "--backend", "ray", "--address",
                     "127.0.0.1:9", "--quiet"])  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert code == 1 and "cannot reach the Ray cluster at 127.0.0.1:9" in err and len(err.splitlines()) == 1
    assert time.perf_counter() - t0 < 60


def test_address_without_ray_backend_is_refused(capsys):
    assert cli.main(["evaluate", "--episodes", "2", "--address", "127.0.0.1:6379", "--quiet"]) == 2
    assert "--address needs --backend ray" in capsys.readouterr().err


def test_ray_backend_matches_in_process_bit_for_bit_even_when_a_worker_dies(cfg):
    import ray  # the test extra installs it; the core does not need it

    from asteroid_gnc.distributed import monte_carlo_ray

    env = Env(cfg)
    ref = monte_carlo(env, make_policy("scripted", env), 8, seed=7, progress=False, block=2)
    killed = []

    def kill_one_worker():  # SIGKILL the first worker seen flying a shard (Ray retries the shard)
        t_end = time.time() + 240
        while time.time() < t_end and not killed:
            out = subprocess.run(["pgrep", "-f", "ray::asteroid_gnc.fly_blocks"], capture_output=True, text=True)
            pids = [int(p) for p in out.stdout.split()]
            if pids:
                time.sleep(1.0)  # mid-shard: it has started flying (compiling) its block
                out = subprocess.run(["pgrep", "-f", "ray::asteroid_gnc.fly_blocks"], capture_output=True, text=True)
                if pids[0] not in [int(p) for p in out.stdout.split()]:
                    continue  # its shard ended (an idle worker is titled ray::IDLE): a kill now tests no retry
                try:
                    os.kill(pids[0], signal.SIGKILL)
                    killed.append(pids[0])
                except ProcessLookupError:
                    continue
            time.sleep(0.2)

    killer = threading.Thread(target=kill_one_worker, daemon=True)
    killer.start()
    got = monte_carlo_ray(cfg, "scripted", 8, seed=7, block=2, progress=False, num_cpus=2)
    killer.join(timeout=5)
    assert not ray.is_initialized()  # the local Ray it started is stopped
    assert killed, "no worker was seen flying a shard"
    assert got["shards"] == 4 and got["workers"] >= 2
    _assert_identical(ref, got)
