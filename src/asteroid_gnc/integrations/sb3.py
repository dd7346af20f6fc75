"""Stable-Baselines3 interop: train SB3 / sb3-contrib learners on the simulator, fly their models in
the Monte Carlo harness.

``pip install 'asteroid_gnc[sb3]'`` (stable-baselines3, sb3-contrib and PyTorch).

- :class:`SB3VecEnv`: an SB3 ``VecEnv`` over the JAX vector env (:class:`.gym.AsteroidLandingVectorEnv`):
  every step of all ``num_envs`` episodes is one jitted call; each thruster is a two-way choice
  (``MultiDiscrete([2] * 12)``: sb3-contrib 2.9's RecurrentPPO fails on ``MultiBinary``'s int8 actions); a finished episode restarts in the same
  step, its last observation in ``info["terminal_observation"]`` and ``info["TimeLimit.truncated"]``
  set when it was cut by the time limit rather than ended (SB3's conventions).
- :class:`SB3RecurrentPolicy`: a saved sb3-contrib ``RecurrentPPO`` model with an ``MlpLstmPolicy``
  (``model.zip``) re-implemented in JAX with the model's weights, so the harness flies it like any
  policy (jitted, batched, on every backend): ``asteroid-gnc evaluate --policy sb3:model.zip``. The
  actor path is SB3's: observation -> LSTM layers (PyTorch's gate equations) -> the policy MLP ->
  ``action_net`` -> per thruster a Bernoulli logit z (``MultiBinary``) or two logits (off, on) of a
  two-way choice (``MultiDiscrete([2] * 12)``, what :class:`SB3VecEnv` declares), z = on - off; greedy
  fires where z > 0 (SB3's ``deterministic=True``), sampled fires with probability sigmoid(z), drawn
  from the episode's own key.

The model file is read without unpickling anything and without PyTorch: ``policy.pth`` by
:func:`read_torch_state_dict` (the pickle stream walked opcode by opcode, nothing executed, tensors
only, each checked against its storage before any view of it is made) and the ``data`` entry as
plain JSON, whose pickled fields are not decoded. Both zips are refused before anything is inflated
when their entries declare more than :data:`MAX_MODEL_BYTES`. The architecture is read from the
weights' shapes and checked tensor by tensor (13 observations, 12 thrusters, every rank and shape,
finite floats, no custom feature extractor); the activation is read from the JSON's readable
``policy_kwargs`` and must be ``Tanh`` (SB3's default) or ``ReLU``. Every defect is one ValueError
naming the file (``asteroid-gnc evaluate``: one line, exit 2).
"""

from __future__ import annotations

import io
import json
import lzma
import math
import os
import re
import zipfile
import zlib
from collections import OrderedDict
from pickletools import genops
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np

if TYPE_CHECKING:
    from ..env import Env


try:
    from stable_baselines3.common.vec_env import VecEnv
except ImportError:
    raise ImportError("Stable-Baselines3 interop needs the optional extra: pip install 'asteroid_gnc[sb3]'") from None


class SB3VecEnv(VecEnv):
    """``num_envs`` episodes of ``preset`` as an SB3 VecEnv, seeded by ``seed`` (the same seed gives
    the same episodes; ``VecEnv.seed`` replaces it for the next reset); config overrides as keyword
    arguments (``dtype`` included)."""

    def __init__(self, num_envs: int = 16, preset: str = "paper-train", seed: int = 0, **overrides):
        from gymnasium import spaces

        from ..gym import AsteroidLandingVectorEnv, check_seed

        self._first_seed = check_seed(seed)  # before any work
        self.venv = AsteroidLandingVectorEnv(num_envs, preset, **overrides)
        self._actions = None
        # each thruster on/off as a 2-way choice: SB3 2.9's RecurrentPPO cannot take the gradient of
        # MultiBinary (int8) actions; MultiDiscrete([2] * 12) is the same policy (logit difference)
        act = spaces.MultiDiscrete([2] * self.venv.core.n_thrusters)
        super().__init__(num_envs, self.venv.single_observation_space, act)

    def reset(self):
        seed = self._seeds[0] if self._seeds[0] is not None else self._first_seed
        self._first_seed = None
        obs, _ = self.venv.reset(seed=seed)
        self._reset_seeds()
        return np.array(obs)  # writable (PyTorch refuses read-only arrays)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions).reshape(self.num_envs, -1)

    def step_wait(self):
        obs, r, term, trunc, info = self.venv.step(self._actions)
        done = term | trunc
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done.any():
            final = info["final_obs"]
            causes = info["final_info"].get("cause_name")
            for i in np.flatnonzero(done):
                infos[i] = {
                    "terminal_observation": final[i],
                    "TimeLimit.truncated": bool(trunc[i] and not term[i]),
                    "cause": None if causes is None else str(causes[i]),
                }
        return np.array(obs), r.astype(np.float32), done, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name, indices=None):
        return [getattr(self.venv, attr_name, None)] * len(self._get_indices(indices))

    def set_attr(self, attr_name, value, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        raise AttributeError(f"SB3VecEnv steps every episode in one call: no per-episode {method_name!r}")

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._get_indices(indices))


MAX_MODEL_BYTES = 256 * 2**20  # a zip whose entries declare more (uncompressed, in all) is refused unread
MAX_ZIP_ENTRIES = 10_000
_MAX_DIMS = 32
_INT64 = 2**63 - 1

_STORAGE_DTYPES = {
    "FloatStorage": "<f4", "DoubleStorage": "<f8", "HalfStorage": "<f2", "LongStorage": "<i8",
    "IntStorage": "<i4", "ShortStorage": "<i2", "CharStorage": "i1", "ByteStorage": "u1", "BoolStorage": "?",
}  # fmt: skip
_GLOBALS = {("collections", "OrderedDict"), ("torch._utils", "_rebuild_tensor_v2")} | {
    ("torch", name) for name in _STORAGE_DTYPES
}
# the opcodes torch.save writes (protocol 2) that a state dict needs, a subset of those PyTorch's own
# weights-only reader takes: nothing this reader loads is refused by PyTorch's
_PUSH = {"BINUNICODE", "BININT", "BININT1", "BININT2", "LONG1", "BINFLOAT"}
_ZIP_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, NotImplementedError, RuntimeError, EOFError,
               OSError, ValueError, zlib.error, lzma.LZMAError)  # fmt: skip


class _Global:
    """A global the pickle stream names (one of :data:`_GLOBALS`); only this reader makes them."""

    __slots__ = ("mod", "name")

    def __init__(self, mod: str, name: str):
        self.mod, self.name = mod, name


class _Storage:
    """A storage record of the archive as a flat NumPy array of its dtype."""

    __slots__ = ("array",)

    def __init__(self, array: np.ndarray):
        self.array = array


def open_zip(data: bytes | str, where: str, what: str) -> zipfile.ZipFile:
    """``data`` (bytes, or a path) as a ZipFile whose entries are checked before anything is inflated:
    at most :data:`MAX_ZIP_ENTRIES` entries declaring at most :data:`MAX_MODEL_BYTES` uncompressed
    bytes in all (a reader inflates an entry no further than its declared size). ValueError naming
    ``where`` otherwise."""
    try:
        z = zipfile.ZipFile(io.BytesIO(data) if isinstance(data, bytes) else data)
        infos = z.infolist()
    except _ZIP_ERRORS as e:
        raise ValueError(f"{where}: not {what} ({e})") from None
    if len(infos) > MAX_ZIP_ENTRIES:
        raise ValueError(f"{where}: {len(infos)} zip entries, more than the {MAX_ZIP_ENTRIES:,} allowed")
    total = sum(i.file_size for i in infos)
    if total > MAX_MODEL_BYTES:
        raise ValueError(f"{where}: the zip entries declare {total:,} bytes, more than the {MAX_MODEL_BYTES:,} allowed")
    return z


def _read_entry(z: zipfile.ZipFile, name: str, where: str) -> bytes:
    try:
        return z.read(name)
    except KeyError:
        raise ValueError(f"{where}: entry {name} is missing") from None
    except _ZIP_ERRORS as e:
        raise ValueError(f"{where}: entry {name} is unreadable ({e})") from None


def _is_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _rebuild_tensor(args, bad, budget: list[int]) -> np.ndarray:
    """``torch._utils._rebuild_tensor_v2(storage, offset, size, stride, requires_grad, hooks[, metadata])``
    as a NumPy copy, after checking every number against the storage: no view reaches past it."""
    if not (isinstance(args, tuple) and len(args) in (6, 7)):
        raise bad("tensor arguments")
    storage, offset, size, stride, grad, hooks = args[:6]
    if not isinstance(storage, _Storage):
        raise bad("tensor without storage")
    flat = storage.array
    if not (isinstance(size, tuple) and isinstance(stride, tuple) and len(size) == len(stride) <= _MAX_DIMS):
        raise bad("tensor size and stride")
    if not all(_is_int(v) and 0 <= v <= _INT64 for v in (offset, *size, *stride)):
        raise bad("tensor offset, size or stride (non-negative 64-bit integers)")
    meta = args[6] if len(args) == 7 else None
    empty = lambda x: type(x) in (dict, OrderedDict) and not x  # noqa: E731
    if (
        not isinstance(grad, bool)
        or (grad and flat.dtype.kind != "f")
        or not empty(hooks)
        or not (meta is None or empty(meta))
    ):
        raise bad("tensor flags")
    numel = math.prod(size)
    if numel == 0:
        if offset > flat.size or max(size) * flat.itemsize > MAX_MODEL_BYTES:
            raise bad("empty tensor with an offset past its storage or a dimension over the cap")
        return np.zeros(size, flat.dtype)
    last = offset + sum((n - 1) * s for n, s in zip(size, stride))
    if last >= flat.size:
        raise bad(f"tensor extent (element {last}) past its storage of {flat.size} elements")
    budget[0] -= numel * flat.itemsize
    if budget[0] < 0:
        raise bad(f"tensors of more than {MAX_MODEL_BYTES:,} bytes in all")
    strides = tuple(s * flat.itemsize if n > 1 else 0 for n, s in zip(size, stride))
    return np.array(np.lib.stride_tricks.as_strided(flat[offset:], shape=size, strides=strides, writeable=False))


def read_torch_state_dict(pth: bytes, where: str = "policy.pth") -> dict[str, np.ndarray]:
    """The tensors of a PyTorch state dict file (``torch.save``'s zip format) as NumPy arrays, read
    without unpickling: the pickle stream is walked opcode by opcode (:func:`pickletools.genops`
    decodes, it executes nothing) through a small interpreter that builds only dicts, tuples, strings,
    numbers and tensors, and accepts no global but ``OrderedDict``, ``_rebuild_tensor_v2`` and the
    storage types. Every tensor is checked against its storage (dtype, size, non-negative strides,
    offset and extent within the storage) before a view of it is made, and copied. Anything else (a
    class to construct, a function to call, a malformed stream, a missing or short storage record) is
    a ValueError naming ``where``; nothing it loads is refused by PyTorch's own reader."""
    z = open_zip(pth, where, "a PyTorch zip file")
    names = z.namelist()
    pkl = [n for n in names if n.endswith("/data.pkl")]
    if len(pkl) != 1:
        raise ValueError(f"{where}: not a PyTorch zip file (no data.pkl)")
    prefix = pkl[0][: -len("data.pkl")]
    if prefix + "byteorder" in names and _read_entry(z, prefix + "byteorder", where).strip() != b"little":
        raise ValueError(f"{where}: big-endian tensors are not supported")
    bad = lambda what: ValueError(f"{where}: {what}: not a plain state dict of tensors")  # noqa: E731
    try:
        ops = list(genops(_read_entry(z, pkl[0], where)))
    except ValueError as e:
        raise ValueError(f"{where}: unreadable pickle stream ({e})") from None
    stack: list = []
    metastack: list[list] = []  # MARK starts a new stack (pickle's own semantics)
    memo: dict = {}
    storages: dict[str, _Storage] = {}
    budget = [MAX_MODEL_BYTES]  # bytes of tensors still allowed

    def pop(k: int = 1) -> list:
        if len(stack) < k:
            raise bad(f"{op.name} on a stack of {len(stack)}")
        items = stack[len(stack) - k :]
        del stack[len(stack) - k :]
        return items

    def pop_mark() -> list:
        nonlocal stack
        if not metastack:
            raise bad(f"{op.name} without a mark")
        items, stack = stack, metastack.pop()
        return items

    for op, arg, _ in ops:
        n = op.name
        try:
            if n == "PROTO":
                continue
            if n == "STOP":
                break
            if n == "GLOBAL":
                mod, name = arg.split(" ", 1)
                if (mod, name) not in _GLOBALS:
                    raise bad(f"global {mod}.{name}")
                stack.append(_Global(mod, name))
            elif n in ("BINPUT", "LONG_BINPUT"):
                if not stack:
                    raise bad(f"{n} on an empty stack")
                memo[arg] = stack[-1]
            elif n in ("BINGET", "LONG_BINGET"):
                if arg not in memo:
                    raise bad(f"memo entry {arg} read before it is set")
                stack.append(memo[arg])
            elif n == "MARK":
                metastack.append(stack)
                stack = []
            elif n in _PUSH:
                stack.append(arg)
            elif n in ("NEWFALSE", "NEWTRUE", "NONE"):
                stack.append({"NEWFALSE": False, "NEWTRUE": True, "NONE": None}[n])
            elif n == "EMPTY_TUPLE":
                stack.append(())
            elif n in ("TUPLE1", "TUPLE2", "TUPLE3"):
                stack.append(tuple(pop(int(n[-1]))))
            elif n == "TUPLE":
                items = pop_mark()  # rebinds stack: append after it
                stack.append(tuple(items))
            elif n == "EMPTY_DICT":
                stack.append({})
            elif n in ("SETITEM", "SETITEMS"):
                items = pop(2) if n == "SETITEM" else pop_mark()
                if not stack or type(stack[-1]) not in (dict, OrderedDict) or len(items) % 2:
                    raise bad(f"{n} on a non-dict")
                stack[-1].update(zip(items[0::2], items[1::2]))
            elif n == "BINPERSID":  # ('storage', storage type, key, location, numel)
                (pid,) = pop()
                if not (isinstance(pid, tuple) and len(pid) == 5 and isinstance(pid[0], str) and pid[0] == "storage"):
                    raise bad("persistent id")
                _, typ, key, location, numel = pid
                if not (isinstance(typ, _Global) and typ.mod == "torch" and typ.name in _STORAGE_DTYPES):
                    raise bad("storage type")
                if not (isinstance(key, str) and isinstance(location, str) and _is_int(numel) and numel >= 0):
                    raise bad("storage key, location or size")
                dtype = np.dtype(_STORAGE_DTYPES[typ.name])
                if key not in storages:
                    raw = _read_entry(z, f"{prefix}data/{key}", where)
                    if len(raw) != numel * dtype.itemsize:
                        raise bad(f"storage {key}: {len(raw)} bytes for {numel} elements of {dtype}")
                    storages[key] = _Storage(np.frombuffer(raw, dtype=dtype))
                s = storages[key]
                if s.array.dtype != dtype or s.array.size != numel:
                    raise bad(f"storage {key} named with two types or sizes")
                stack.append(s)
            elif n == "REDUCE":
                fn, args = pop(2)
                if not isinstance(fn, _Global):
                    raise bad("call of a non-global")
                if (fn.mod, fn.name) == ("collections", "OrderedDict") and args == ():
                    stack.append(OrderedDict())
                elif (fn.mod, fn.name) == ("torch._utils", "_rebuild_tensor_v2"):
                    stack.append(_rebuild_tensor(args, bad, budget))
                else:
                    raise bad(f"call of {fn.mod}.{fn.name}")
            elif n == "BUILD":  # the state dict's _metadata attribute: not needed
                (state,) = pop()
                if not stack or type(stack[-1]) is not OrderedDict or not isinstance(state, dict):
                    raise bad("BUILD of a non-OrderedDict")
            else:
                raise bad(f"pickle opcode {n}")
        except TypeError as e:  # an unhashable key
            raise bad(f"{n} ({e})") from None
    else:
        raise bad("no STOP")
    if len(stack) != 1 or metastack or not isinstance(stack[0], dict):
        raise bad("top-level object")
    sd = stack[0]
    if not all(isinstance(k, str) and isinstance(v, np.ndarray) for k, v in sd.items()):
        raise bad("a key that is not a name or a value that is not a tensor")
    return dict(sd)


def read_sb3_model(path: str) -> tuple[dict[str, np.ndarray], dict]:
    """(actor weights as NumPy arrays, info) of a saved RecurrentPPO ``MlpLstmPolicy`` model, read
    without unpickling (see the module docstring); ValueError naming the file when it is not one:
    a zip over the size caps (:func:`open_zip`), a malformed ``policy.pth`` (:func:`read_torch_state_dict`),
    or actor weights that are missing, not finite floats, or of the wrong rank or shape."""
    if not os.path.exists(path):
        raise ValueError(f"SB3 model {path!r} does not exist")
    if not os.path.isfile(path):
        raise ValueError(f"SB3 model {path!r} is not a regular file")
    with open_zip(path, path, "an SB3 model file") as z:
        names = set(z.namelist())
        if "policy.pth" not in names or "data" not in names:
            raise ValueError(f"{path}: not an SB3 model file (no policy.pth / data entries)")
        raw, pth = _read_entry(z, "data", path), _read_entry(z, "policy.pth", path)
    try:
        data = json.loads(raw.decode())
    except (ValueError, RecursionError) as e:  # JSON, UTF-8, an integer of too many digits, deep nesting
        raise ValueError(f"{path}: not an SB3 model file (its data entry is not JSON: {e})") from None
    sd = read_torch_state_dict(pth, f"{path}: policy.pth")
    return _actor_layout(path, sd, data if isinstance(data, dict) else {})


def _actor_layout(path: str, sd: dict, data: dict) -> tuple[dict[str, np.ndarray], dict]:
    """Check the actor's tensors of a RecurrentPPO state dict against one architecture (LSTM layers
    0 .. L-1 of one hidden size, the policy MLP, the action head) and read it."""
    kind = "not a RecurrentPPO MlpLstmPolicy model"
    if any("features_extractor" in k for k in sd):
        raise ValueError(f"{path}: a custom feature extractor is not supported (SB3's FlattenExtractor only)")
    layers = sorted(int(m.group(1)) for k in sd if (m := re.fullmatch(r"lstm_actor\.weight_ih_l(\d+)", k)))
    if not layers:
        raise ValueError(f"{path}: no lstm_actor weights: {kind}")
    if layers != list(range(len(layers))):
        raise ValueError(f"{path}: lstm_actor layers {layers}, expected 0 .. {len(layers) - 1}: {kind}")
    mlp = sorted(int(m.group(1)) for k in sd if (m := re.fullmatch(r"mlp_extractor\.policy_net\.(\d+)\.weight", k)))
    kwargs = data.get("policy_kwargs", {})
    act_repr = str(kwargs.get("activation_fn", "")) if isinstance(kwargs, dict) else ""
    m = re.fullmatch(r"<class 'torch\.nn\.modules\.activation\.(\w+)'>", act_repr)
    if act_repr and (m is None or m.group(1) not in ("Tanh", "ReLU")):
        raise ValueError(f"{path}: activation {act_repr!r} is not supported (Tanh or ReLU)")
    activation = "relu" if m is not None and m.group(1) == "ReLU" else "tanh"

    def tensor(key: str, shape: tuple) -> np.ndarray:  # None in shape: any size >= 1
        t = sd.get(key)
        if t is None:
            raise ValueError(f"{path}: policy.pth lacks {key!r}: {kind}")
        ok = t.ndim == len(shape) and all(n >= 1 if s is None else n == s for n, s in zip(t.shape, shape))
        if not ok:
            want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
            raise ValueError(f"{path}: policy.pth {key} has shape {t.shape}, expected {want}: {kind}")
        if t.dtype.kind != "f" or not np.all(np.isfinite(t)):
            raise ValueError(f"{path}: policy.pth {key} is not finite floating point ({t.dtype})")
        return t

    hidden = tensor("lstm_actor.weight_hh_l0", (None, None)).shape[1]
    width = 13  # the observation
    for i in layers:
        tensor(f"lstm_actor.weight_ih_l{i}", (4 * hidden, width))
        tensor(f"lstm_actor.weight_hh_l{i}", (4 * hidden, hidden))
        tensor(f"lstm_actor.bias_ih_l{i}", (4 * hidden,))
        tensor(f"lstm_actor.bias_hh_l{i}", (4 * hidden,))
        width = hidden
    sizes = []
    for i in mlp:
        out = tensor(f"mlp_extractor.policy_net.{i}.weight", (None, width)).shape[0]
        tensor(f"mlp_extractor.policy_net.{i}.bias", (out,))
        sizes.append(out)
        width = out
    head = tensor("action_net.weight", (None, width)).shape[0]
    if head not in (12, 24):
        raise ValueError(
            f"{path}: expected 12 thrusters (12 Bernoulli logits or 12 two-way choices), got {head} outputs"
        )
    tensor("action_net.bias", (head,))
    info = {
        "lstm_layers": len(layers),
        "lstm_hidden": int(hidden),
        "mlp_layers": sizes,
        "mlp_index": mlp,
        "activation": activation,
        "action": "bernoulli" if head == 12 else "two-way",  # MultiBinary or MultiDiscrete([2] * 12)
        "num_timesteps": data.get("num_timesteps"),
    }
    return sd, info


class SB3RecurrentPolicy:
    """A RecurrentPPO ``MlpLstmPolicy`` model flown by the harness (batched interface, JAX).

    ``mode``: ``greedy`` (SB3's ``deterministic=True``: fire where the logit > 0) or ``sample`` (each
    thruster a Bernoulli draw from the episode's own key, as RecurrentPPO trains)."""

    def __init__(self, path: str, env: Env | None = None, mode: str = "sample"):
        if mode not in ("greedy", "sample"):
            raise ValueError(f"mode must be 'greedy' or 'sample', got {mode!r}")
        sd, self.info = read_sb3_model(path)
        if env is not None and env.n_thrusters != 12:
            raise ValueError(f"{path}: the model commands 12 thrusters, the environment has {env.n_thrusters}")
        self.path, self.mode = path, mode
        f = lambda k: jnp.asarray(sd[k], jnp.float32)  # noqa: E731
        self.lstm = [
            (f(f"lstm_actor.weight_ih_l{i}"), f(f"lstm_actor.weight_hh_l{i}"),
             f(f"lstm_actor.bias_ih_l{i}") + f(f"lstm_actor.bias_hh_l{i}"))
            for i in range(self.info["lstm_layers"])
        ]  # fmt: skip
        self.mlp = [
            (f(f"mlp_extractor.policy_net.{i}.weight"), f(f"mlp_extractor.policy_net.{i}.bias"))
            for i in self.info["mlp_index"]
        ]
        self.head = (f("action_net.weight"), f("action_net.bias"))
        self.hidden = self.info["lstm_hidden"]

    def init(self, key: jax.Array, n: int):
        """Zero LSTM states (hidden and cell, (n, layers, H)) and n keys."""
        return self.init_from_keys(jax.random.split(key, n))

    def init_from_keys(self, keys: jax.Array):
        """Zero LSTM states and each episode's own key (n, 2)."""
        z = jnp.zeros((keys.shape[0], len(self.lstm), self.hidden), jnp.float32)
        return z, z, keys

    def logits(self, h: jax.Array, c: jax.Array, obs: jax.Array):
        """One step of the actor for a batch: (h, c) (n, layers, H), obs (n, 13) -> (h, c, logits (n, 12)).
        LSTM (PyTorch): i, f, g, o = split(W_ih x + W_hh h + b); c' = s(f) c + s(i) tanh(g);
        h' = s(o) tanh(c'); then the MLP (Tanh or ReLU) and the linear action head."""
        x = obs.astype(jnp.float32)
        hs, cs = [], []
        for layer, (w_ih, w_hh, b) in enumerate(self.lstm):
            gates = x @ w_ih.T + h[:, layer] @ w_hh.T + b
            i, f, g, o = jnp.split(gates, 4, axis=-1)
            c_new = jax.nn.sigmoid(f) * c[:, layer] + jax.nn.sigmoid(i) * jnp.tanh(g)
            x = jax.nn.sigmoid(o) * jnp.tanh(c_new)
            hs.append(x)
            cs.append(c_new)
        act = jnp.tanh if self.info["activation"] == "tanh" else jax.nn.relu
        for w, b in self.mlp:
            x = act(x @ w.T + b)
        return jnp.stack(hs, axis=1), jnp.stack(cs, axis=1), x @ self.head[0].T + self.head[1]

    def act(self, carry, obs: jax.Array):
        """obs (n, 13) -> (carry, thrusters (n, 12) in {0, 1})."""
        h, c, keys = carry
        h, c, z = self.logits(h, c, obs)
        if self.info["action"] == "two-way":  # (off, on) logits per thruster: the on-logit difference
            z = z[:, 1::2] - z[:, 0::2]
        if self.mode == "sample":
            ks = jax.vmap(jax.random.split)(keys)
            keys = ks[:, 0]
            fire = jax.vmap(lambda k, zz: jax.random.bernoulli(k, jax.nn.sigmoid(zz)))(ks[:, 1], z)
        else:
            fire = z > 0
        return (h, c, keys), fire.astype(obs.dtype)
