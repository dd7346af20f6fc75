"""A Monte Carlo that survives a kill: each finished block of episodes kept on disk, the rest flown later.

A Monte Carlo is flown in fixed-size blocks, and block b's per-episode results depend on (seed, b, the
block size, the simulator and the policy) alone (:func:`.evaluation.block_plan`). So a long run (5,000
episodes on an exact polyhedral body take hours on two cores) can be cut anywhere and finished by another
process, on another day, with results bit-identical to one uninterrupted run: :class:`BlockStore` keeps
each block's columns as ``block-NNNNN.npz`` (written atomically, read back without pickle and checked)
beside ``run.json``, the run's identity (configuration, policy file digest, act mode, seed, episodes,
block size, chunk, and the code: package version, a digest of the flight modules' source, JAX version,
backend and x64 mode). A store made by another run is refused with the fields that differ; a block file
that cannot be read, or does not hold a block of this run, is reported and flown again. The episode
count is part of the identity: a store is finished, not extended.

``asteroid-gnc evaluate ... --store DIR`` flies through one.
"""

from __future__ import annotations

import hashlib
import json
import os

import numpy as np

from .learning.checkpoint import CheckpointError, atomic_write_bytes, dumps_strict, load_arrays, save_arrays

KIND = "monte-carlo-block"
RUN_FILE = "run.json"
STORE_VERSION = 1


def file_digest(path: str) -> str:
    """SHA-256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


#: files and folders of the package that do not decide an episode's draws or flight (interface, reports,
#: orchestration): left out of the source digest, so that editing them does not orphan a store
_NOT_FLIGHT = {"cli.py", "docs_sync.py", "reports.py", "campaign.py", "sweep.py", "distributed.py", "demo.py",
               "figures.py", "recipe.py", "blockstore.py", "gym.py", "compiled.py", "integrations", "campaigns",
               "recipes"}  # fmt: skip


def source_digest() -> str:
    """SHA-256 (hex) of every file of the package that decides an episode: its ``.py`` files less those
    in ``_NOT_FLIGHT``, and the shipped shape models (``data/``), so that a store is not reused across
    changes to the simulator, the sensors, the scenario, the policies or the networks."""
    root = os.path.dirname(os.path.abspath(__file__))
    h = hashlib.sha256()
    for dirpath, dirnames, filenames in os.walk(root):
        rel = os.path.relpath(dirpath, root)
        dirnames[:] = sorted(d for d in dirnames if d != "__pycache__" and not (rel == "." and d in _NOT_FLIGHT))
        in_data = rel.split(os.sep)[0] == "data"
        for name in sorted(filenames):
            if (rel == "." and name in _NOT_FLIGHT) or not (name.endswith(".py") or in_data):
                continue
            path = os.path.join(dirpath, name)
            h.update(os.path.relpath(path, root).encode() + b"\0" + bytes.fromhex(file_digest(path)))
    return h.hexdigest()


def run_identity(cfg, policy: str, act: str, seed: int, episodes: int, block: int, chunk: int) -> dict:
    """What makes two Monte Carlos the same run: the full configuration (``cfg.to_dict()``), the
    policy (the SHA-256 of its file's bytes for a policy file, a path or a shipped name; its name
    otherwise), the act mode, seed, episode count, block size and chunk; the code that flies it (the
    package version, :func:`source_digest`, the JAX and jaxlib versions, backend and x64 mode, on
    which bit-for-bit results depend). ``policy_name`` is kept for the reader, not compared."""
    import jax
    import jaxlib

    from . import __version__
    from .learning.checkpoint import resolve_policy
    from .policies import policy_file

    path = policy_file(resolve_policy(policy))  # a shipped name: its file
    digest = file_digest(path) if path is not None and os.path.isfile(path) else None
    return json.loads(
        dumps_strict(
            {
                "store_version": STORE_VERSION,
                "package_version": __version__,
                "source_sha256": source_digest(),
                "jax": f"{jax.__version__} jaxlib {jaxlib.__version__} {jax.default_backend()} "
                f"x64={bool(jax.config.jax_enable_x64)}",
                "config": cfg.to_dict(),
                "policy": policy if digest is None else f"sha256:{digest}",
                "policy_name": policy,
                "act": act,
                "seed": int(seed),
                "episodes": int(episodes),
                "block": int(block),
                "chunk": int(chunk),
            }
        )
    )


def _differences(a, b, prefix: str = "") -> list[str]:
    """The dotted names of the entries in which two JSON values differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += _differences(a.get(k), b.get(k), f"{prefix}{k}.")
        return out
    return [] if a == b else [prefix[:-1] or "(run)"]


class BlockStore:
    """The folder ``path`` of one run (``identity``, from :func:`run_identity`): created with its
    ``run.json`` if new; a folder holding another run's ``run.json`` is refused (ValueError naming the
    fields that differ), as is a path that is not a folder."""

    def __init__(self, path: str, identity: dict, log=None):
        self.path, self.identity, self.log = path, identity, log or (lambda msg: None)
        if os.path.lexists(path) and not os.path.isdir(path):
            raise ValueError(f"--store {path}: exists and is not a folder")
        run = os.path.join(path, RUN_FILE)
        if os.path.isfile(run):
            try:
                with open(run, "rb") as f:
                    stored = json.loads(f.read().decode())
            except (ValueError, OSError) as e:
                raise ValueError(f"--store {path}: {RUN_FILE} cannot be read ({e}); remove the folder") from None
            diff = [d for d in _differences(stored, identity) if d != "policy_name"]
            if diff:
                raise ValueError(
                    f"--store {path}: holds blocks of another run (differs in {', '.join(diff[:6])}"
                    f"{' ...' if len(diff) > 6 else ''}); use another folder or remove it"
                )
        else:
            if os.path.isdir(path) and any(n.startswith("block-") for n in os.listdir(path)):
                raise ValueError(f"--store {path}: holds block files but no {RUN_FILE}; remove them")
            atomic_write_bytes(run, (dumps_strict(identity, indent=2, sort_keys=True) + "\n").encode())

    def block_path(self, b: int) -> str:
        return os.path.join(self.path, f"block-{b:05d}.npz")

    def load(self, b: int) -> dict | None:
        """Block ``b``'s columns (name -> (block,) array, ``_wall_s`` the seconds it took), or None
        where there is none or its file is not a whole block of this run (reported through ``log``)."""
        path = self.block_path(b)
        if not os.path.lexists(path):
            return None
        try:
            arrays, meta = load_arrays(path, KIND)
            if meta.get("block_index") != b or meta.get("run_sha256") != self.digest:
                raise CheckpointError(f"{path}: not block {b} of this run")
            n = self.identity["block"]
            columns = meta.get("columns")
            got = {k: str(v.dtype) for k, v in arrays.items() if k != "_wall_s"}
            if not isinstance(columns, dict) or got != columns:
                raise CheckpointError(f"{path}: its columns are not those its metadata lists")
            for k, v in arrays.items():
                if k != "_wall_s" and v.shape != (n,):
                    raise CheckpointError(f"{path}: {k} has shape {v.shape}, expected ({n},)")
            wall = arrays.get("_wall_s", np.zeros(2))
            if wall.shape != () or not np.isfinite(wall) or wall < 0:
                raise CheckpointError(f"{path}: no block wall time")
        except CheckpointError as e:
            self.log(f"{e}: flown again")
            return None
        return arrays

    @property
    def digest(self) -> str:
        """SHA-256 of the run's identity (less ``policy_name``), which every block file carries."""
        ident = {k: v for k, v in self.identity.items() if k != "policy_name"}
        return hashlib.sha256(dumps_strict(ident, sort_keys=True).encode()).hexdigest()

    def check_run(self, config: dict, seed: int, episodes: int, block: int, chunk: int) -> None:
        """ValueError unless this store's run has this configuration (``cfg.to_dict()``), seed, episode
        count, block size and chunk (what :func:`.evaluation.monte_carlo` is asked to fly)."""
        want = json.loads(dumps_strict({"config": config, "seed": seed, "episodes": episodes, "block": block,
                                        "chunk": chunk}))  # fmt: skip
        diff = _differences({k: self.identity.get(k) for k in want}, want)
        if diff:
            raise ValueError(
                f"block store {self.path} holds another run than the one asked (differs in {', '.join(diff[:6])})"
            )

    def save(self, b: int, cols: dict, wall_s: float) -> None:
        """Write block ``b``'s columns atomically (a kill leaves the previous state of the folder)."""
        save_arrays(
            self.block_path(b),
            {**cols, "_wall_s": np.asarray(float(wall_s))},
            {
                "kind": KIND,
                "block_index": int(b),
                "run_sha256": self.digest,
                "columns": {k: str(np.asarray(v).dtype) for k, v in cols.items()},
            },  # fmt: skip
        )
