"""Checkpoints and policy files: NumPy ``.npz`` arrays plus JSON metadata, loaded without pickle.

* A **checkpoint** (``kind = "checkpoint"``) holds the whole :class:`~.ppo.TrainState`: parameters,
  both Adam states, PRNG keys, the observation normaliser, the running episodes, counters, and the
  clip; its metadata holds the package version, the PPO and environment configs and their hash.
  Resuming from it continues bitwise-identically.
* A **policy file** (``kind = "policy"``) holds only what flying needs: the policy network's
  weights, log-std and the normaliser, with metadata (architecture, sizes, preset, training
  counters, machine); :mod:`asteroid_gnc.runtime` reads it with NumPy alone.

Both are written atomically: to a temporary file in the same folder, flushed and fsynced, then
renamed over the target, so a kill at any moment leaves the previous file intact.
The metadata lives inside the ``.npz`` (array ``__meta__``, UTF-8 JSON bytes); policy files also
get a human-readable ``.json`` copy beside them.
"""

from __future__ import annotations

import io
import json
import math
import os
import stat
import tempfile

import numpy as np

FORMAT_VERSION = 1
META_KEY = "__meta__"
SHIPPED_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "policies")
"""Where the shipped policy files (``<name>.npz`` + ``.json``) live."""


def shipped_path(name: str) -> str:
    """Path of the shipped policy ``name`` (``paper``, ``compact``, ...)."""
    return os.path.join(SHIPPED_DIR, f"{name}.npz")


def shipped_names() -> list[str]:
    """Names of the shipped policies."""
    return sorted(f[:-4] for f in os.listdir(SHIPPED_DIR) if f.endswith(".npz"))


def resolve_policy(name_or_path: str) -> str:
    """A shipped policy's path for its bare name, else the path given."""
    if os.sep not in name_or_path and not name_or_path.endswith(".npz") and name_or_path in shipped_names():
        return shipped_path(name_or_path)
    return name_or_path


def write_policy(prefix: str, arrays: dict, meta: dict) -> None:
    """Write ``prefix.npz`` (arrays + embedded metadata) and its human-readable ``prefix.json``, both
    atomically."""
    save_arrays(prefix + ".npz", arrays, meta)
    atomic_write_bytes(prefix + ".json", (dumps_strict(meta, indent=1, sort_keys=True) + "\n").encode())


class CheckpointError(ValueError):
    """A checkpoint or policy file that cannot be used (missing, wrong kind, version or shapes)."""


def _package_version() -> str:
    from .. import __version__

    return __version__


class OutputError(OSError):
    """A file that cannot be written where asked (the path exists and is not a regular file, its name
    is too long, the disk is full, ...): one line naming the path; the CLI's exit code 2."""


_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"))  # fmt: skip


def output_target(path: str) -> str:
    """The file a write to ``path`` replaces: the final target of a symlink (the link stays a link),
    else ``path``. OutputError when that exists and is not a regular file (a folder, FIFO, socket or
    device: never replaced), when ``path`` ends with a separator (a folder's name), or cannot be looked up (a name too long for the file system, a symlink
    loop, a folder that cannot be searched)."""
    if path.endswith(os.sep) or (os.altsep and path.endswith(os.altsep)):
        raise OutputError(f"{path}: ends with a path separator; expected a file name")
    target = os.path.realpath(path)
    try:
        st = os.stat(target)
    except FileNotFoundError:
        return target
    except OSError as e:
        raise OutputError(f"{path}: cannot be written ({e.strerror or e})") from None
    if not stat.S_ISREG(st.st_mode):
        kind = next((k for test, k in _KINDS if test(st.st_mode)), "not a regular file")
        via = f" (through the link to {target})" if target != os.path.abspath(path) else ""
        raise OutputError(f"{path}: exists and is {kind}{via}; only a regular file is replaced")
    return target


def _temp_beside(folder: str) -> tuple[int, str]:
    return tempfile.mkstemp(prefix=".tmp-", dir=folder)


def atomic_write_bytes(path: str, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file beside it and ``os.replace`` (atomic on POSIX).
    A symlink is written through: its target is replaced (atomically, beside the target) and the link
    kept. A path that exists and is not a regular file is refused (:func:`output_target`). A failed
    write (disk full, I/O error) removes the temporary file, leaves the previous file whole and raises
    OutputError naming ``path``."""
    target = output_target(path)
    d = os.path.dirname(target)
    tmp = None
    try:
        old = os.stat(target).st_mode if os.path.exists(target) else None
        os.makedirs(d, exist_ok=True)
        fd, tmp = _temp_beside(d)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, stat.S_IMODE(old) if old is not None else 0o644)  # mkstemp makes 0600
        os.replace(tmp, target)
        tmp = None
    except OSError as e:
        raise OutputError(f"{path}: cannot be written ({e.strerror or e})") from None
    finally:
        if tmp is not None and os.path.lexists(tmp):
            os.unlink(tmp)


def json_safe(obj):
    """``obj`` with NumPy scalars and arrays as Python values, tuples as lists and every non-finite
    float (NaN, inf) as None, so that it serialises as strict JSON."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def dumps_strict(obj, **kw) -> str:
    """``json.dumps`` of :func:`json_safe` (``obj``) with ``allow_nan=False``: strict JSON, NaN/inf as null."""
    return json.dumps(json_safe(obj), allow_nan=False, **kw)


def save_arrays(path: str, arrays: dict, meta: dict) -> None:
    """Atomically write ``arrays`` (name -> array) and ``meta`` (JSON) to one ``.npz``."""
    meta = dict(meta, format_version=FORMAT_VERSION, package_version=_package_version())
    buf = io.BytesIO()
    payload = {k: np.asarray(v) for k, v in arrays.items()}
    if META_KEY in payload:
        raise ValueError(f"array name {META_KEY!r} is reserved")
    payload[META_KEY] = np.frombuffer(dumps_strict(meta, sort_keys=True).encode(), dtype=np.uint8)
    np.savez(buf, **payload)
    atomic_write_bytes(path, buf.getvalue())


def load_arrays(path: str, kind: str | None = None) -> tuple[dict, dict]:
    """(arrays, meta) of a file written by :func:`save_arrays`; checks the format and ``kind``."""
    if not os.path.isfile(path):
        raise CheckpointError(f"{path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as e:  # zipfile / format errors
        raise CheckpointError(f"{path}: not a readable .npz file ({e})") from None
    if META_KEY not in arrays:
        raise CheckpointError(f"{path}: no metadata: not an asteroid_gnc checkpoint or policy file")
    try:
        meta = json.loads(arrays.pop(META_KEY).tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CheckpointError(f"{path}: corrupt metadata ({e})") from None
    if not isinstance(meta, dict):
        raise CheckpointError(f"{path}: corrupt metadata (a JSON {type(meta).__name__}, expected an object)")
    if meta.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: format version {meta.get('format_version')!r}, this package reads {FORMAT_VERSION}"
        )
    if kind is not None and meta.get("kind") != kind:
        raise CheckpointError(f"{path}: is a {meta.get('kind')!r} file, expected a {kind!r} file")
    return arrays, meta


def check_numeric(path: str, name: str, a: np.ndarray) -> None:
    """``a`` is a real (integer or floating) array of finite values."""
    a = np.asarray(a)
    if a.dtype == bool or not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)):
        raise CheckpointError(f"{path}: {name} has dtype {a.dtype}, expected real numbers")
    if not np.all(np.isfinite(a)):
        raise CheckpointError(f"{path}: {name} holds non-finite values (NaN or inf)")


def check_normalizer(path: str, arrays: dict, obs_dim: int, used: bool = True) -> None:
    """The observation normaliser of a policy file: ``obs_count`` (), ``obs_mean`` and ``obs_m2``
    (obs_dim,) present, finite, m2 >= 0 (a sum of squared deviations), count >= 0 and, where the
    policy normalises its observations (``used``), count > 0."""
    for k, shape in (("obs_count", ()), ("obs_mean", (obs_dim,)), ("obs_m2", (obs_dim,))):
        if k not in arrays:
            raise CheckpointError(f"{path}: lacks array {k!r} (observation normaliser)")
        if np.shape(arrays[k]) != shape:
            raise CheckpointError(f"{path}: {k} has shape {np.shape(arrays[k])}, expected {shape}")
        check_numeric(path, k, arrays[k])
    if np.any(np.asarray(arrays["obs_m2"]) < 0):
        raise CheckpointError(f"{path}: obs_m2 has negative entries (a sum of squared deviations is >= 0)")
    count = float(np.asarray(arrays["obs_count"]))
    if count < 0 or (used and count == 0):
        raise CheckpointError(
            f"{path}: obs_count = {count:g}: the normaliser needs a positive sample count"
            + (" (this policy normalises its observations)" if used else "")
        )


# ---------------------------------------------------------------- the policy format: architectures
ARCHS = ("paper", "compact", "mlp")
"""Policy architectures: ``paper`` (Table 6), ``compact`` (GRU, <= 16,000 parameters), ``mlp``."""
DISTS = ("gaussian", "bernoulli")
"""Action distributions of the 12 thrusters."""


def value_sizes(n1: int) -> tuple[int, int, int]:
    """(n1, n2, n3) of a value network with first width n1 by Table 6's rule: n3 = 5,
    n2 = round(sqrt(n1 n3)); n1 = 130 (10 x obs_dim) is Table 6's own (130, 25, 5)."""
    return n1, int(round(math.sqrt(n1 * 5))), 5


def sizes(obs_dim: int, act_dim: int, value: bool = False) -> tuple[int, int, int]:
    """(n1, n2, n3) of Table 6; n2 = round(sqrt(n1 n3))."""
    n1 = 10 * obs_dim
    if value:
        return value_sizes(n1)
    n3 = 10 * act_dim
    return n1, int(round(math.sqrt(n1 * n3))), n3


def policy_sizes(arch: str, obs_dim: int, act_dim: int) -> tuple[tuple[int, int, int], bool]:
    """((n1, n2, n3), recurrent) of the policy network for an architecture name."""
    if arch == "paper":
        return sizes(obs_dim, act_dim), True
    if arch == "compact":
        return (48, 40, 48), True
    if arch == "mlp":
        return sizes(obs_dim, act_dim), False
    raise ValueError(f"unknown architecture {arch!r}; allowed: {', '.join(ARCHS)}")


def policy_array_shapes(n: tuple[int, int, int], recurrent: bool, act_dim: int, obs_dim: int = 13) -> dict:
    """{array name: shape} of every array a policy file of these sizes holds (network, log-std and
    the observation normaliser), nothing more."""
    n1, n2, n3 = n
    want = {
        "policy.l1.weight": (n1, obs_dim), "policy.l1.bias": (n1,),
        "policy.l3.weight": (n3, n2), "policy.l3.bias": (n3,),
        "policy.out.weight": (act_dim, n3), "policy.out.bias": (act_dim,),
        "log_std": (act_dim,), "obs_count": (), "obs_mean": (obs_dim,), "obs_m2": (obs_dim,),
    }  # fmt: skip
    if recurrent:
        want.update({"policy.gru.weight_ih": (3 * n2, n1), "policy.gru.weight_hh": (3 * n2, n2),
                     "policy.gru.bias": (3 * n2,), "policy.gru.bias_n": (n2,)})  # fmt: skip
    else:
        want.update({"policy.gru.weight": (n2, n1), "policy.gru.bias": (n2,)})
    return want


def _pos_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 1


def check_policy(path: str, arrays: dict, meta) -> tuple[dict, dict]:
    """The one check of a policy's metadata against its arrays, shared by both loaders
    (:func:`asteroid_gnc.policies.trained.read_policy`, a policy file or a checkpoint's policy, and
    :class:`asteroid_gnc.runtime.PolicyRuntime`), so a file one refuses the other refuses.

    Metadata: a JSON object of ``format_version`` :data:`FORMAT_VERSION`, ``arch`` in :data:`ARCHS`,
    ``dist`` in :data:`DISTS` (default gaussian), ``obs_dim`` 13, ``act_dim`` a positive integer,
    ``sizes`` three positive integers and ``recurrent`` a bool, both those of ``arch``
    (:func:`policy_sizes`), ``normalize_obs`` a bool (default true). Arrays: exactly those of
    :func:`policy_array_shapes`, each at its shape, real and finite also as float32, the normaliser
    consistent (:func:`check_normalizer`). Returns (spec, arrays as contiguous float32); spec holds
    arch, dist, sizes, recurrent, obs_dim, act_dim, normalize_obs. CheckpointError naming ``path``."""
    if not isinstance(meta, dict):
        raise CheckpointError(f"{path}: metadata is not a JSON object")
    if meta.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: format version {meta.get('format_version')!r}, this package reads {FORMAT_VERSION}"
        )
    missing = [k for k in ("arch", "obs_dim", "act_dim", "sizes", "recurrent") if k not in meta]
    if missing:
        raise CheckpointError(f"{path}: policy metadata lacks {', '.join(map(repr, missing))}")
    arch, dist, obs, act = meta["arch"], meta.get("dist", "gaussian"), meta["obs_dim"], meta["act_dim"]
    n, recurrent, normalize = meta["sizes"], meta["recurrent"], meta.get("normalize_obs", True)
    if not isinstance(arch, str) or arch not in ARCHS:
        raise CheckpointError(f"{path}: unknown architecture {arch!r}; allowed: {', '.join(ARCHS)}")
    if not isinstance(dist, str) or dist not in DISTS:
        raise CheckpointError(f"{path}: unknown action distribution {dist!r}; allowed: {', '.join(DISTS)}")
    if not (_pos_int(obs) and obs == 13):
        raise CheckpointError(f"{path}: observation size {obs!r}, this package's is 13")
    if not _pos_int(act):
        raise CheckpointError(f"{path}: metadata act_dim = {act!r}, expected a positive integer")
    if not (isinstance(n, list) and len(n) == 3 and all(map(_pos_int, n))):
        raise CheckpointError(f"{path}: metadata sizes = {n!r}, expected 3 positive integers")
    if not isinstance(recurrent, bool):
        raise CheckpointError(f"{path}: metadata recurrent = {recurrent!r}, expected true or false")
    if not isinstance(normalize, bool):
        raise CheckpointError(f"{path}: metadata normalize_obs = {normalize!r}, expected true or false")
    arch_n, arch_rec = policy_sizes(arch, obs, act)
    if tuple(n) != arch_n or recurrent != arch_rec:
        raise CheckpointError(
            f"{path}: metadata sizes {n} / recurrent {recurrent} disagree with architecture {arch!r} "
            f"({list(arch_n)} / {arch_rec})"
        )
    want = policy_array_shapes(arch_n, recurrent, act, obs)
    extra = sorted(set(arrays) - set(want))
    if extra:
        raise CheckpointError(f"{path}: unexpected arrays {extra[:5]} for architecture {arch!r}")
    w = {}
    for k, shape in want.items():
        if k not in arrays:
            raise CheckpointError(f"{path}: policy file lacks array {k!r}")
        if np.shape(arrays[k]) != shape:
            raise CheckpointError(f"{path}: {k} has shape {np.shape(arrays[k])}, metadata says {shape}")
        check_numeric(path, k, arrays[k])
        with np.errstate(over="ignore"):  # float64 beyond float32's range: refused just below
            w[k] = np.array(arrays[k], np.float32, order="C")  # 0-d stays 0-d
        check_numeric(path, k + " (as float32)", w[k])  # float64 beyond float32's range
    check_normalizer(path, arrays, obs, used=normalize)
    spec = {"arch": arch, "dist": dist, "sizes": arch_n, "recurrent": recurrent, "obs_dim": obs, "act_dim": act,
            "normalize_obs": normalize}  # fmt: skip
    return spec, w


def tree_to_arrays(tree) -> dict:
    """Flatten a JAX pytree to {path string: NumPy array}."""
    import jax

    leaves = jax.tree_util.tree_flatten_with_path(tree)[0]
    return {jax.tree_util.keystr(p): np.asarray(v) for p, v in leaves}


#: episode fields added after checkpoints were first written, and their value for the ellipsoid (the
#: only body such checkpoints can hold): a run saved before them resumes with these filled in
ADDED_EPISODE_FIELDS = {
    ".phys.shape_index": 0,
    ".phys.shape_scale": 1.0,
    ".site_rejected": 0,
    ".site_reachable": True,
}


def _fill_added_fields(arrays: dict, leaves, names) -> dict:
    added = {}
    for (_, ref), n in zip(leaves, names):
        if n in arrays:
            continue
        for suffix, value in ADDED_EPISODE_FIELDS.items():
            if n.endswith(suffix) and n[: -len(suffix)] + ".w_A0" in arrays:
                added[n] = np.full(tuple(ref.shape), value, dtype=ref.dtype)
    return {**arrays, **added} if added else arrays


def arrays_to_tree(arrays: dict, template, path: str = "<file>"):
    """Rebuild a pytree shaped like ``template`` from :func:`tree_to_arrays` output, checking that
    the names, shapes and dtypes agree exactly (the episode fields of :data:`ADDED_EPISODE_FIELDS`,
    absent from files written before them, are filled with their ellipsoid values)."""
    import jax

    leaves, treedef = jax.tree_util.tree_flatten_with_path(template)
    names = [jax.tree_util.keystr(p) for p, _ in leaves]
    arrays = _fill_added_fields(arrays, leaves, names)
    missing = [n for n in names if n not in arrays]
    extra = [n for n in arrays if n not in set(names)]
    if missing or extra:
        raise CheckpointError(
            f"{path}: arrays do not match this architecture/config: missing {missing[:5]}"
            f"{' ...' if len(missing) > 5 else ''}, unexpected {extra[:5]}{' ...' if len(extra) > 5 else ''}"
        )
    out = []
    for (_, ref), n in zip(leaves, names):
        a = arrays[n]
        if not hasattr(ref, "shape") or not hasattr(ref, "dtype"):  # arrays or jax.ShapeDtypeStruct
            ref = np.asarray(ref)
        if a.shape != tuple(ref.shape) or a.dtype != ref.dtype:
            raise CheckpointError(f"{path}: {n} has shape {a.shape} {a.dtype}, expected {ref.shape} {ref.dtype}")
        out.append(a)
    return jax.tree_util.tree_unflatten(treedef, out)
