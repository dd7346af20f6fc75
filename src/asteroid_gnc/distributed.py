"""Monte Carlo on Ray: the blocks of :func:`.evaluation.block_plan` flown as Ray tasks and merged in
block order, so a Ray run gives the in-process run's per-episode results bit for bit.

``pip install 'asteroid_gnc[ray]'``. Without an address a local Ray is started on the spot (one worker
per core) and stopped at the end; ``address="host:port"`` (or ``"auto"``) joins a running cluster,
whose nodes must have this package installed. A shard is one block: a task that dies with its worker
is retried by Ray (``max_retries``) and, the episodes being fixed by (seed, episode index), gives the
same result; nothing is merged or written before every shard has come back.

Each worker process flies with one JAX device (``XLA_FLAGS``) and its dtype (``JAX_ENABLE_X64``), set
through the task's runtime environment, and keeps its compiled programs between the shards of a run.
When the driver has a JAX persistent compilation cache (``jax_compilation_cache_dir``, also set by
``JAX_COMPILATION_CACHE_DIR``), the workers get the same cache folder and thresholds
(``JAX_COMPILATION_CACHE_DIR``, ``JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS``,
``JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES``): workers on the driver's machine load the programs the
driver or another worker has already compiled instead of compiling them again (a worker restarted after
a crash too). A cached program is the very executable the compiler would build, so results are unchanged;
on other nodes the path is that node's own (where it cannot be used, JAX warns and compiles).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import socket
import tempfile
import time
import warnings
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .config import EnvConfig

MAX_RETRIES = 3  # a shard whose worker dies is flown again this many times at most

_RUNNERS: dict = {}  # in a worker process: (config, policy, act, block, chunk) -> BlockRunner


def require_ray():
    """The ``ray`` module, or RuntimeError saying how to install the optional extra."""
    try:
        import ray
    except ImportError:
        raise RuntimeError("the Ray backend needs Ray, an optional extra: pip install 'asteroid_gnc[ray]'") from None
    return ray


def check_address(address: str) -> tuple[str, int] | None:
    """The (host, port) of a Ray address, None for ``auto`` or a ``ray://host`` without a port;
    ValueError for anything but ``host:port``, ``ray://host[:port]`` or ``auto`` (a port of 1 .. 65535,
    a host without spaces or colons other than an IPv6 literal's brackets)."""
    if address == "auto":
        return None
    rest = address[len("ray://") :] if address.startswith("ray://") else address
    if address.startswith("ray://") and ":" not in rest.strip("[]") and rest and " " not in rest:
        return None
    host, sep, port = rest.rpartition(":")
    bare = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    if not (sep and port.isascii() and port.isdigit() and 1 <= int(port) <= 65535 and bare.strip()):
        raise ValueError(f"--address {address!r}: expected host:port, ray://host:port or auto")
    if any(c.isspace() for c in bare) or "/" in bare or (":" in bare and bare == host):
        raise ValueError(f"--address {address!r}: expected host:port, ray://host:port or auto")
    return bare, int(port)


def check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """A clear error now, not a long hang in ``ray.init``, when ``host:port`` does not answer
    (RuntimeError; ValueError for an address that is not ``host:port``, ``ray://host:port`` or ``auto``,
    :func:`check_address`)."""
    hp = check_address(address)
    if hp is None:
        return
    host, port = hp
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            pass
    except OSError as e:
        raise RuntimeError(f"cannot reach the Ray cluster at {address}: {e.strerror or e}") from None


@contextlib.contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None):
    """Ray, initialised: joined at ``address`` (checked first), or a local Ray of ``num_cpus`` workers
    (default every core) started now and stopped on exit; a Ray this process had already initialised
    is used as it is."""
    ray = require_ray()
    if address is not None:
        check_reachable(address)
    if ray.is_initialized():
        yield ray
        return
    try:
        with warnings.catch_warnings():  # Ray starts its processes by fork+exec: JAX's fork warning does not apply
            warnings.filterwarnings("ignore", message="os.fork", category=RuntimeWarning)
            if address is None:
                ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
            else:
                ray.init(address=address, log_to_driver=False, logging_level="ERROR")
    except (ConnectionError, RuntimeError, ValueError) as e:
        raise RuntimeError(f"cannot start or join Ray (address {address or 'local'}): {e}") from None
    try:
        yield ray
    finally:
        ray.shutdown()


def compilation_cache_env() -> dict[str, str]:
    """Environment variables giving a worker this process's JAX persistent compilation cache (folder,
    minimum compile time, minimum entry size); empty when it has none or the cache is disabled."""
    import jax

    path = jax.config.jax_compilation_cache_dir or os.environ.get("JAX_COMPILATION_CACHE_DIR")
    if not path or not jax.config.jax_enable_compilation_cache:
        return {}
    cfg = jax.config
    return {
        "JAX_COMPILATION_CACHE_DIR": path if "://" in path else os.path.abspath(path),
        "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": repr(float(cfg.jax_persistent_cache_min_compile_time_secs)),
        "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": str(int(cfg.jax_persistent_cache_min_entry_size_bytes)),
    }


def _policy_payload(policy: str) -> tuple[str, bytes | None]:
    """(name, bytes): a policy file's contents (``.npz``, ``sb3:model.zip``) travel with the task, as
    workers may be on other nodes (a ``file.py`` policy is read from the same path on every node)."""
    from .policies import policy_file

    path = policy_file(policy)
    if path is not None and path.endswith(".py"):  # the file, by its absolute path on every node
        return os.path.abspath(path) + policy[len(path) :], None
    if path is not None and os.path.isfile(path):
        with open(path, "rb") as f:
            return ("sb3:" if policy.startswith("sb3:") else "") + os.path.basename(path), f.read()
    return policy, None


def _worker_policy(policy: str, payload: bytes | None) -> str:
    """In a worker: the policy name, with a travelling file written to this node's temporary folder."""
    if payload is None:
        return policy
    prefix, base = ("sb3:", policy[4:]) if policy.startswith("sb3:") else ("", policy)
    digest = hashlib.sha256(payload).hexdigest()[:16]
    path = os.path.join(tempfile.gettempdir(), f"asteroid-gnc-policy-{digest}-{base}")
    if not os.path.isfile(path):
        fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path), suffix=os.path.splitext(base)[1])
        with os.fdopen(fd, "wb") as f:
            f.write(payload)
        os.replace(tmp, path)
    return prefix + path


def fly_blocks(cfg: EnvConfig, policy: str, act: str, payload: bytes | None, seed: int, block: int, blocks, chunk: int):
    """In a worker: the per-episode columns of ``blocks`` (see :class:`.evaluation.BlockRunner`), the
    seconds spent flying them and the worker's (host, process id)."""
    from .env import Env
    from .evaluation import BlockRunner
    from .policies import make_policy

    key = (cfg, policy, act, None if payload is None else hashlib.sha256(payload).digest(), block, chunk)
    if key not in _RUNNERS:
        env = Env(cfg)
        _RUNNERS.clear()  # one run at a time per worker: keep its compiled programs only
        _RUNNERS[key] = BlockRunner(env, make_policy(_worker_policy(policy, payload), env, mode=act), block, chunk)
    t0 = time.perf_counter()
    cols = _RUNNERS[key].run(seed, blocks)
    return cols, time.perf_counter() - t0, (socket.gethostname(), os.getpid())


def monte_carlo_ray(
    cfg: EnvConfig,
    policy: str,
    episodes: int,
    seed: int = 0,
    act: str = "sample",
    block: int | None = None,
    address: str | None = None,
    chunk: int = 64,
    progress: bool = True,
    label: str = "evaluate",
    num_cpus: int | None = None,
) -> dict:
    """:func:`.evaluation.monte_carlo` of ``cfg`` under ``policy`` (a name :func:`.policies.make_policy`
    knows; ``act`` its mode), one Ray task per block. Returns the same per-episode arrays, plus
    ``shards`` (blocks), ``workers`` (distinct worker processes that flew them) and ``shard_wall_s``
    (seconds each shard spent flying, compile included on a worker's first shard).

    ``address``: None starts a local Ray (``num_cpus`` workers, default every core) and stops it at
    the end; otherwise the cluster to join (checked first: a clear error if it does not answer)."""
    from .evaluation import Progress, block_plan, finish_results, landing_limits

    size, nblocks = block_plan(episodes, block)
    t0 = time.perf_counter()
    with ray_session(address, num_cpus) as ray:
        env_vars = {
            "JAX_ENABLE_X64": "1" if cfg.sim.dtype == "float64" else "0",
            "XLA_FLAGS": "--xla_force_host_platform_device_count=1",
            **compilation_cache_env(),  # the driver's compiled programs, reused by workers on its machine
        }
        task = ray.remote(fly_blocks).options(
            num_cpus=1, max_retries=MAX_RETRIES, runtime_env={"env_vars": env_vars}, name="asteroid_gnc.fly_blocks"
        )
        name, payload = _policy_payload(policy)
        payload_ref = ray.put(payload)
        refs = {task.remote(cfg, name, act, payload_ref, seed, size, [b], chunk): b for b in range(nblocks)}
        bar = Progress(nblocks, f"{label} (ray)", progress)
        results: dict[int, tuple] = {}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                try:
                    results[refs[ref]] = ray.get(ref)
                except ray.exceptions.RayError as e:  # a shard that failed past its retries: nothing merged
                    bar.close()
                    raise RuntimeError(f"shard {refs[ref]} (block of {size} episodes) failed on Ray: {e}") from None
            bar.update(len(results), f"shards {len(results)}/{nblocks}")
        bar.close()
    parts = [results[b][0] for b in range(nblocks)]
    cols = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    out = finish_results(cols, episodes, time.perf_counter() - t0)
    out["shards"] = nblocks
    out["landing_limits"] = landing_limits(cfg)
    out["workers"] = len({results[b][2] for b in range(nblocks)})
    out["shard_wall_s"] = np.asarray([results[b][1] for b in range(nblocks)])
    return out
