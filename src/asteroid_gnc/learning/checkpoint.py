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
import os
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


def atomic_write_bytes(path: str, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file and ``os.replace`` (atomic on POSIX)."""
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=d)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; these files are meant to be shared
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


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


def tree_to_arrays(tree) -> dict:
    """Flatten a JAX pytree to {path string: NumPy array}."""
    import jax

    leaves = jax.tree_util.tree_flatten_with_path(tree)[0]
    return {jax.tree_util.keystr(p): np.asarray(v) for p, v in leaves}


def arrays_to_tree(arrays: dict, template, path: str = "<file>"):
    """Rebuild a pytree shaped like ``template`` from :func:`tree_to_arrays` output, checking that
    the names, shapes and dtypes agree exactly."""
    import jax

    leaves, treedef = jax.tree_util.tree_flatten_with_path(template)
    names = [jax.tree_util.keystr(p) for p, _ in leaves]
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
