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
only) and the ``data`` entry as plain JSON, whose pickled fields are not decoded. The architecture is read from the weights' shapes and checked (13 observations, 12 thrusters,
no custom feature extractor); the activation is read from the JSON's readable ``policy_kwargs`` and
must be ``Tanh`` (SB3's default) or ``ReLU``.
"""

from __future__ import annotations

import io
import json
import os
import re
import zipfile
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

        from ..gym import AsteroidLandingVectorEnv

        self.venv = AsteroidLandingVectorEnv(num_envs, preset, **overrides)
        self._first_seed = int(seed)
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


_TORCH_GLOBALS = {("collections", "OrderedDict"), ("torch._utils", "_rebuild_tensor_v2")}
_STORAGE_DTYPES = {
    "FloatStorage": "<f4", "DoubleStorage": "<f8", "HalfStorage": "<f2", "LongStorage": "<i8",
    "IntStorage": "<i4", "ShortStorage": "<i2", "CharStorage": "i1", "ByteStorage": "u1", "BoolStorage": "?",
}  # fmt: skip


def read_torch_state_dict(pth: bytes, where: str = "policy.pth") -> dict[str, np.ndarray]:
    """The tensors of a PyTorch state dict file (``torch.save``'s zip format) as NumPy arrays, read
    without unpickling: the pickle stream is walked opcode by opcode (:func:`pickletools.genops`
    decodes, it executes nothing) through a small interpreter that builds only dicts, tuples, strings,
    numbers and tensors, and accepts no global but ``OrderedDict``, ``_rebuild_tensor_v2`` and the
    storage types. Anything else (a class to construct, a function to call) is a ValueError."""
    try:
        z = zipfile.ZipFile(io.BytesIO(pth))
        names = z.namelist()
    except zipfile.BadZipFile as e:
        raise ValueError(f"{where}: not a PyTorch zip file ({e})") from None
    pkl = [n for n in names if n.endswith("/data.pkl")]
    if len(pkl) != 1:
        raise ValueError(f"{where}: not a PyTorch zip file (no data.pkl)")
    prefix = pkl[0][: -len("data.pkl")]
    if prefix + "byteorder" in names and z.read(prefix + "byteorder").strip() != b"little":
        raise ValueError(f"{where}: big-endian tensors are not supported")
    stack: list = []
    marks: list[int] = []
    memo: dict = {}
    bad = lambda what: ValueError(f"{where}: {what}: not a plain state dict of tensors")  # noqa: E731
    try:
        ops = list(genops(z.read(pkl[0])))
    except ValueError as e:
        raise ValueError(f"{where}: unreadable pickle stream ({e})") from None
    for op, arg, _ in ops:
        n = op.name
        if n == "PROTO":
            continue
        if n == "STOP":
            break
        if n == "GLOBAL":
            mod, name = arg.split(" ", 1)
            if (mod, name) not in _TORCH_GLOBALS and not (mod == "torch" and name in _STORAGE_DTYPES):
                raise bad(f"global {mod}.{name}")
            stack.append(("global", mod, name))
        elif n in ("BINPUT", "LONG_BINPUT", "PUT", "MEMOIZE"):
            memo[arg if n != "MEMOIZE" else len(memo)] = stack[-1]
        elif n in ("BINGET", "LONG_BINGET", "GET"):
            stack.append(memo[arg])
        elif n == "MARK":
            marks.append(len(stack))
        elif n in ("BINUNICODE", "SHORT_BINUNICODE", "BINUNICODE8", "BININT", "BININT1", "BININT2", "LONG1",
                   "BINFLOAT", "INT", "LONG"):  # fmt: skip
            stack.append(arg)
        elif n in ("NEWFALSE", "NEWTRUE", "NONE"):
            stack.append({"NEWFALSE": False, "NEWTRUE": True, "NONE": None}[n])
        elif n == "EMPTY_TUPLE":
            stack.append(())
        elif n in ("TUPLE1", "TUPLE2", "TUPLE3"):
            k = int(n[-1])
            stack[-k:] = [tuple(stack[-k:])]
        elif n == "TUPLE":
            k = marks.pop()
            stack[k:] = [tuple(stack[k:])]
        elif n == "EMPTY_DICT":
            stack.append({})
        elif n in ("SETITEM", "SETITEMS"):
            k = len(stack) - 2 if n == "SETITEM" else marks.pop()
            items, d = stack[k:], stack[k - 1]
            del stack[k:]
            if not isinstance(d, dict):
                raise bad("item set on a non-dict")
            d.update(zip(items[0::2], items[1::2]))
        elif n == "BINPERSID":  # ('storage', storage type, key, location, numel)
            pid = stack.pop()
            if not (isinstance(pid, tuple) and len(pid) == 5 and pid[0] == "storage"):
                raise bad("persistent id")
            raw = z.read(f"{prefix}data/{pid[2]}")
            stack.append(("storage", np.frombuffer(raw, dtype=_STORAGE_DTYPES[pid[1][2]])[: int(pid[4])]))
        elif n == "REDUCE":
            args, fn = stack.pop(), stack.pop()
            if fn == ("global", "collections", "OrderedDict") and args == ():
                stack.append({})
            elif fn == ("global", "torch._utils", "_rebuild_tensor_v2") and isinstance(args, tuple) and len(args) >= 4:
                (kind, storage), offset, size, stride = args[0], args[1], args[2], args[3]
                if kind != "storage":
                    raise bad("tensor without storage")
                item = storage.itemsize
                view = np.lib.stride_tricks.as_strided(
                    storage[offset:], shape=tuple(size), strides=tuple(st * item for st in stride)
                )
                stack.append(np.array(view))
            else:
                raise bad(f"call of {fn!r}")
        elif n == "BUILD":  # the state dict's _metadata attribute: not needed
            stack.pop()
        else:
            raise bad(f"pickle opcode {n}")
    if len(stack) != 1 or not isinstance(stack[0], dict):
        raise bad("top-level object")
    return {k: v for k, v in stack[0].items() if isinstance(v, np.ndarray)}


def read_sb3_model(path: str) -> tuple[dict[str, np.ndarray], dict]:
    """(actor weights as NumPy arrays, info) of a saved RecurrentPPO ``MlpLstmPolicy`` model, read
    without unpickling (see the module docstring); ValueError naming the file when it is not one."""
    if not os.path.isfile(path):
        raise ValueError(f"SB3 model {path!r} does not exist")
    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            if "policy.pth" not in names or "data" not in names:
                raise ValueError(f"{path}: not an SB3 model file (no policy.pth / data entries)")
            data = json.loads(z.read("data").decode())
            pth = z.read("policy.pth")
    except (zipfile.BadZipFile, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not an SB3 model file ({e})") from None
    sd = read_torch_state_dict(pth, f"{path}: policy.pth")
    try:
        return _actor_layout(path, sd, data if isinstance(data, dict) else {})
    except KeyError as e:
        raise ValueError(f"{path}: policy.pth lacks {e}: not a RecurrentPPO MlpLstmPolicy model") from None


def _actor_layout(path: str, sd: dict, data: dict) -> tuple[dict[str, np.ndarray], dict]:
    if any("features_extractor" in k for k in sd):
        raise ValueError(f"{path}: a custom feature extractor is not supported (SB3's FlattenExtractor only)")
    layers = sorted(int(m.group(1)) for k in sd if (m := re.fullmatch(r"lstm_actor\.weight_ih_l(\d+)", k)))
    if not layers:
        raise ValueError(f"{path}: no lstm_actor weights: not a RecurrentPPO MlpLstmPolicy model")
    mlp = sorted(int(m.group(1)) for k in sd if (m := re.fullmatch(r"mlp_extractor\.policy_net\.(\d+)\.weight", k)))
    kwargs = data.get("policy_kwargs", {})
    act_repr = str(kwargs.get("activation_fn", "")) if isinstance(kwargs, dict) else ""
    m = re.fullmatch(r"<class 'torch\.nn\.modules\.activation\.(\w+)'>", act_repr)
    if act_repr and (m is None or m.group(1) not in ("Tanh", "ReLU")):
        raise ValueError(f"{path}: activation {act_repr!r} is not supported (Tanh or ReLU)")
    activation = "relu" if m is not None and m.group(1) == "ReLU" else "tanh"
    w_in = sd["lstm_actor.weight_ih_l0"]
    out = sd.get("action_net.weight")
    if out is None or w_in.shape[1] != 13 or out.shape[0] not in (12, 24):
        raise ValueError(
            f"{path}: expected 13 observations and 12 thrusters (12 Bernoulli logits or 12 two-way choices), "
            f"got {w_in.shape[1]} inputs and {None if out is None else out.shape[0]} outputs"
        )
    info = {
        "lstm_layers": len(layers),
        "lstm_hidden": int(sd["lstm_actor.weight_hh_l0"].shape[1]),
        "mlp_layers": [int(sd[f"mlp_extractor.policy_net.{i}.weight"].shape[0]) for i in mlp],
        "mlp_index": mlp,
        "activation": activation,
        "action": "bernoulli" if out.shape[0] == 12 else "two-way",  # MultiBinary or MultiDiscrete([2] * 12)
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
