"""Stable-Baselines3 interop: sb3-contrib's RecurrentPPO trains on the VecEnv adapter, and its saved model
flies in the harness as the same policy (the JAX re-implementation equals SB3's own forward pass)."""

import json
import zipfile

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from asteroid_gnc import cli
from asteroid_gnc.integrations.sb3 import SB3RecurrentPolicy, SB3VecEnv, read_sb3_model, read_torch_state_dict

SHORT = {"task.time_limit_s": 150.0}  # 70 guidance steps: every episode ends within the tests' horizons


@pytest.fixture(scope="module", autouse=True)
def _one_torch_thread():
    """PyTorch's ops here are tiny (6 episodes, 16 LSTM units): one intra-op thread runs them many
    times faster than a pool of threads contending with JAX's for the same cores."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def venv():  # one environment for the module: one compiled step
    return SB3VecEnv(6, preset="paper-train", seed=0, **SHORT)


@pytest.fixture(scope="module")
def model_path(tmp_path_factory, venv):
    from sb3_contrib import RecurrentPPO

    model = RecurrentPPO("MlpLstmPolicy", venv, n_steps=60, batch_size=180, n_epochs=1, seed=0, device="cpu",
                         policy_kwargs={"lstm_hidden_size": 16, "n_lstm_layers": 2})  # fmt: skip
    model.learn(720)  # two rollouts and updates, episodes ending and restarting within them
    assert model.num_timesteps == 720
    path = str(tmp_path_factory.mktemp("sb3") / "model.zip")
    model.save(path)
    return path


def test_vec_env_is_seeded_and_hands_out_terminal_observations(venv):
    a = venv
    a.seed(3)
    oa = a.reset()
    a.step_async(np.ones((6, 12), int))
    a.step_wait()
    a.seed(3)
    ob = a.reset()
    assert oa.shape == (6, 13) and oa.dtype == np.float32 and np.array_equal(oa, ob)
    a.seed(4)
    assert not np.array_equal(a.reset(), oa)
    a.seed(3)
    a.reset()
    assert a.action_space.nvec.tolist() == [2] * 12
    ends = 0
    for t in range(75):  # the 150 s limit (70 guidance steps) truncates every episode still running
        act = np.full((6, 12), t % 2)
        a.step_async(act)
        obs, r, done, infos = a.step_wait()
        assert r.dtype == np.float32 and done.dtype == bool and np.all(np.isfinite(r))
        for i in np.flatnonzero(done):
            ends += 1
            assert infos[i]["terminal_observation"].shape == (13,)
            assert infos[i]["TimeLimit.truncated"] == (infos[i]["cause"] == "time_limit")
    assert ends >= 6


def test_jax_policy_equals_sb3_forward_pass_across_episode_restarts(model_path, venv):
    from sb3_contrib import RecurrentPPO

    model = RecurrentPPO.load(model_path, device="cpu")
    pol = SB3RecurrentPolicy(model_path, mode="greedy")
    assert pol.info["lstm_layers"] == 2 and pol.info["lstm_hidden"] == 16 and pol.info["action"] == "two-way"
    venv.seed(11)
    obs, state, starts = venv.reset(), None, np.ones(6, bool)
    carry = pol.init(jax.random.PRNGKey(0), 6)
    logits, act = jax.jit(pol.logits), jax.jit(pol.act)
    import torch

    zero = np.zeros((2, 6, 16), np.float32)
    for _ in range(80):  # past the 150 s limit: every episode restarts at least once
        before = (zero, zero) if state is None else state
        a_sb3, state = model.predict(obs, state=state, episode_start=starts, deterministic=True)
        carry = tuple(jnp.where(jnp.asarray(starts)[:, None, None], 0.0, x) for x in carry[:2]) + carry[2:]
        _, _, z = logits(carry[0], carry[1], jnp.asarray(obs))
        carry, a_jax = act(carry, jnp.asarray(obs))
        assert np.array_equal(np.asarray(a_jax), a_sb3)
        np.testing.assert_allclose(np.asarray(carry[0]).transpose(1, 0, 2), state[0], atol=2e-6)
        with torch.no_grad():  # the on - off logit of every thruster, from SB3's own distribution
            dist, _ = model.policy.get_distribution(
                torch.as_tensor(obs),
                tuple(torch.as_tensor(x) for x in before),
                torch.as_tensor(starts, dtype=torch.float32),
            )
        on_off = np.stack([(d.logits[:, 1] - d.logits[:, 0]).numpy() for d in dist.distribution], axis=1)
        np.testing.assert_allclose(np.asarray(z[:, 1::2] - z[:, 0::2]), on_off, atol=1e-5)
        venv.step_async(a_sb3)
        obs, _, starts, _ = venv.step_wait()


def test_sb3_model_flies_in_the_harness_by_name(model_path, tmp_path, capsys):
    out = tmp_path / "r.json"
    code = cli.main(["evaluate", "--policy", f"sb3:{model_path}", "--act", "greedy", "--episodes", "3",
                     "--set", "task.time_limit_s=150", "--json", str(out), "--quiet"])  # fmt: skip
    assert code == 0
    doc = json.loads(out.read_text())
    assert doc["policy"] == f"sb3:{model_path}" and sum(doc["causes"].values()) == 3


def test_an_unsupported_activation_is_refused(model_path, tmp_path):
    with zipfile.ZipFile(model_path) as z:
        entries = {n: z.read(n) for n in z.namelist()}
    data = json.loads(entries["data"])
    assert read_sb3_model(model_path)[1]["activation"] == "tanh"
    for name, ok in (("ReLU", True), ("LeakyReLU", False), ("Tanhshrink", False)):
        data["policy_kwargs"]["activation_fn"] = f"<class 'torch.nn.modules.activation.{name}'>"
        path = tmp_path / f"{name}.zip"
        with zipfile.ZipFile(path, "w") as z:
            for n, b in entries.items():
                z.writestr(n, json.dumps(data) if n == "data" else b)
        if ok:
            assert read_sb3_model(str(path))[1]["activation"] == "relu"
        else:
            with pytest.raises(ValueError, match="not supported"):
                read_sb3_model(str(path))


def test_state_dict_reader_equals_torch_and_runs_nothing(tmp_path):
    import io
    import os

    import torch

    sd = {"w": torch.randn(3, 4), "t": torch.randn(4, 3).t(), "i": torch.arange(5), "s": torch.tensor(2.5)}
    buf = io.BytesIO()
    torch.save(sd, buf)
    got = read_torch_state_dict(buf.getvalue())
    ref = torch.load(io.BytesIO(buf.getvalue()), weights_only=True)  # PyTorch's own reader, as the reference
    assert set(got) == set(ref)
    for k in ref:
        assert got[k].shape == tuple(ref[k].shape) and np.array_equal(got[k], ref[k].numpy()), k
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    buf = io.BytesIO()
    torch.save({"w": torch.zeros(2), "x": Evil()}, buf)
    with pytest.raises(ValueError, match="not a plain state dict"):
        read_torch_state_dict(buf.getvalue())
    assert not marker.exists()


def test_files_that_are_not_sb3_models_are_refused(tmp_path):
    bad = tmp_path / "x.zip"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not an SB3 model file"):
        read_sb3_model(str(bad))
    with zipfile.ZipFile(tmp_path / "y.zip", "w") as z:
        z.writestr("data", "{}")
    with pytest.raises(ValueError, match="no policy.pth"):
        read_sb3_model(str(tmp_path / "y.zip"))
    with pytest.raises(ValueError, match="does not exist"):
        read_sb3_model(str(tmp_path / "missing.zip"))
    for data in ("[" * 100_000, '{"num_timesteps": ' + "9" * 5000 + "}", "\udcff"):  # deep, long, not UTF-8
        with zipfile.ZipFile(tmp_path / "z.zip", "w") as z:
            z.writestr("data", data.encode("utf-8", "surrogateescape"))
            z.writestr("policy.pth", b"")
        with pytest.raises(
            ValueError, match=f"^{tmp_path / 'z.zip'}: not an SB3 model file .its data entry is not JSON"
        ):
            read_sb3_model(str(tmp_path / "z.zip"))


# --- the reader against crafted files: refused with one ValueError naming the file, or loaded and equal
# to PyTorch's own (weights-only) load; no view ever reaches past a storage


def _torch_file(sd) -> bytes:
    import io

    import torch

    buf = io.BytesIO()
    torch.save(sd, buf)
    return buf.getvalue()


def _entries(pth: bytes) -> dict[str, bytes]:
    import io

    with zipfile.ZipFile(io.BytesIO(pth)) as z:
        return {n: z.read(n) for n in z.namelist()}


def _zip(entries: dict[str, bytes]) -> bytes:
    import io

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for n, b in entries.items():
            z.writestr(n, b)
    return buf.getvalue()


def _fuzz_base() -> dict:
    import torch

    g = torch.Generator().manual_seed(0)
    base = torch.randn(6, 5, generator=g)
    return {
        "w": base[:4],  # a view: offset 0, a storage longer than the tensor
        "t": torch.randn(4, 3, generator=g).t(),  # transposed strides
        "v": base[1:, 2],  # an offset and a stride
        "i": torch.arange(7),
        "h": torch.randn(3, generator=g).half(),
        "b": torch.tensor([True, False, True]),
        "s": torch.tensor(2.5),
        "e": torch.zeros(0, 3),
    }


def _encode_int(v: int) -> bytes:
    """v as a pickle integer opcode (BININT1, BININT2, BININT or LONG1)."""
    import struct

    if 0 <= v < 256:
        return b"K" + bytes([v])
    if 0 <= v < 65536:
        return b"M" + struct.pack("<H", v)
    if -(2**31) <= v < 2**31:
        return b"J" + struct.pack("<i", v)
    raw = v.to_bytes(v.bit_length() // 8 + 1, "little", signed=True)
    return b"\x8a" + bytes([len(raw)]) + raw


_INSERTS = [b"(", b"}", b")", b"q\x05", b"h\x05", b"h\xfe", b"\x85", b"\x86", b"\x87", b"t", b"s", b"u", b".",
            b"N", b"\x88", b"R", b"b", b"Q", b"0", b"ctorch\nFloatStorage\n", b"cos\nsystem\n",
            b"X\x01\x00\x00\x00a", b"X\x01\x00\x00\x009", b"X\x07\x00\x00\x00storage"]  # fmt: skip
_INTS = ("BININT1", "BININT2", "BININT", "LONG1")


def _check_against_torch(pth: bytes, outcomes) -> None:
    import io

    import torch

    try:
        got = read_torch_state_dict(pth, "crafted.pth")
    except ValueError as e:
        assert str(e).startswith("crafted.pth") and "\n" not in str(e)
        outcomes["refused"] += 1
        return
    # loaded: PyTorch's own reader must load it too, and give the same tensors
    ref = torch.load(io.BytesIO(pth), weights_only=True, map_location="cpu")
    assert set(got) == set(ref)
    for k, t in ref.items():
        want = t.numpy()
        assert got[k].dtype == want.dtype and got[k].shape == want.shape, k
        assert got[k].tobytes() == np.ascontiguousarray(want).tobytes(), k
    outcomes["loaded"] += 1


def test_crafted_pickle_streams_and_storages_are_refused_or_equal_torchs_load():
    """Hypothesis over the opcode stream (ops deleted, repeated, inserted, integer arguments such as
    offsets, sizes, strides and storage sizes replaced) and over the storage table (records cut,
    grown, dropped): every file is refused with a ValueError, or loads equal to torch.load."""
    import collections
    from pickletools import genops

    from hypothesis import given, settings
    from hypothesis import strategies as st

    entries = _entries(_torch_file(_fuzz_base()))
    pkl_name = next(n for n in entries if n.endswith("/data.pkl"))
    data = entries[pkl_name]
    ops = list(genops(data))
    pieces = [data[p : (ops[i + 1][2] if i + 1 < len(ops) else len(data))] for i, (_, _, p) in enumerate(ops)]
    int_at = [i for i, (op, _, _) in enumerate(ops) if op.name in _INTS]
    storages = sorted(n for n in entries if "/data/" in n)
    outcomes = collections.Counter()

    edit = st.one_of(
        st.tuples(st.just("int"), st.sampled_from(int_at),
                  st.one_of(st.integers(-3, 70), st.sampled_from([2**31, 2**40, 2**62, 2**63, 2**64 + 1, -(2**63)]))),
        st.tuples(st.just("del"), st.integers(0, len(ops) - 1), st.none()),
        st.tuples(st.just("dup"), st.integers(0, len(ops) - 1), st.none()),
        st.tuples(st.just("ins"), st.integers(0, len(ops) - 1), st.sampled_from(_INSERTS)),
        st.tuples(st.just("cut"), st.sampled_from(storages), st.integers(0, 40)),
        st.tuples(st.just("grow"), st.sampled_from(storages), st.binary(min_size=1, max_size=9)),
        st.tuples(st.just("drop"), st.sampled_from(storages), st.none()),
    )  # fmt: skip

    @settings(max_examples=400, deadline=None)
    @given(st.lists(edit, min_size=1, max_size=4))
    def check(edits):
        ps, es = list(pieces), dict(entries)
        for kind, where, what in edits:
            if kind == "int":
                ps[where] = _encode_int(what)
            elif kind in ("del", "dup", "ins"):
                where = min(where, len(ps) - 1)
                ps[where : where + 1] = {"del": [], "dup": [ps[where]] * 2, "ins": [what, ps[where]]}[kind]
            elif kind == "cut" and where in es:
                es[where] = es[where][:what]
            elif kind == "grow" and where in es:
                es[where] = es[where] + what
            elif kind == "drop":
                es.pop(where, None)
        es[pkl_name] = b"".join(ps)
        _check_against_torch(_zip(es), outcomes)

    check()
    assert outcomes["refused"] > 50 and outcomes["loaded"] > 20, outcomes  # both sides of the invariant ran


def test_tensors_past_their_storage_and_malformed_streams_are_refused():
    """The crafted cases by name: a size, a stride or an offset past the storage (once a segfault or
    heap bytes loaded as weights), a negative stride, a memo read before it is set, opcodes on an
    empty stack or without a mark, a missing storage record; each one ValueError naming the file."""
    import torch

    from asteroid_gnc.integrations.sb3 import MAX_MODEL_BYTES

    sd = {"w": torch.arange(12, dtype=torch.float32)}
    pth = _torch_file(sd)
    entries = _entries(pth)
    name = next(n for n in entries if n.endswith("/data.pkl"))
    data = entries[name]
    size = b"K\x0c\x85"  # the (12,) size tuple: BININT1 12, TUPLE1
    stride = b"K\x01\x85"  # the (1,) stride
    assert data.count(size) == 1 and data.count(stride) == 1
    offset = b"K\x00" + size  # storage offset 0, then the size
    assert data.count(offset) == 1
    cases = {
        "size past the storage": data.replace(size, b"M\x00\x10\x85"),  # 4096 elements of 12
        "stride past the storage": data.replace(stride, b"M\x00\x01\x85"),  # stride 256
        "offset past the storage": data.replace(offset, b"K\x05" + size),
        "negative stride": data.replace(stride, b"J\xff\xff\xff\xff\x85"),
        "huge size": data.replace(size, _encode_int(2**62) + b"\x85"),
        "huge empty tensor": data.replace(size, b"K\x00" + _encode_int(2**63 - 1) + b"\x86").replace(
            stride, b"K\x01K\x01\x86"
        ),
        "memo read before it is set": data.replace(b"\x80\x02}", b"\x80\x02h\x63}"),
        "TUPLE2 on an empty stack": b"\x80\x02\x86.",
        "SETITEMS without a mark": b"\x80\x02}u.",
        "TUPLE without a mark": b"\x80\x02)t.",
        "no STOP": data[:-1],
        "a global that is not allowed": b"\x80\x02cos\nsystem\nX\x04\x00\x00\x00trueq\x00\x85R.",
    }
    for what, stream in cases.items():
        assert stream != data, what
        with pytest.raises(ValueError, match=r"^crafted\.pth: ") as e:
            read_torch_state_dict(_zip({**entries, name: stream}), "crafted.pth")
        assert "\n" not in str(e.value), what
    storage = next(n for n in entries if "/data/" in n)
    for _what, es in {
        "missing storage record": {n: b for n, b in entries.items() if n != storage},
        "short storage record": {**entries, storage: entries[storage][:-4]},
    }.items():
        with pytest.raises(ValueError, match=r"^crafted\.pth: .*(missing|bytes for)"):
            read_torch_state_dict(_zip(es), "crafted.pth")
    # a zip whose entries declare more than the cap is refused before anything is inflated
    big = _zip({**entries, "archive/data/9": b"\0" * 1024})
    z = zipfile.ZipFile(__import__("io").BytesIO(big))
    assert z.getinfo("archive/data/9").file_size == 1024
    header = big.replace((1024).to_bytes(4, "little") + (1024).to_bytes(4, "little"),
                         (1024).to_bytes(4, "little") + (MAX_MODEL_BYTES + 1).to_bytes(4, "little"))  # fmt: skip
    with pytest.raises(ValueError, match=r"declare .* more than the"):
        read_torch_state_dict(header, "crafted.pth")


def _model_file(path, change=None) -> str:
    """A RecurrentPPO MlpLstmPolicy model file built without training (LSTM of 8 units, one policy
    layer of 16, two-way action head); ``change(sd)`` edits the state dict first."""
    import torch

    g = torch.Generator().manual_seed(1)
    h = 8
    shapes = {"lstm_actor.weight_ih_l0": (4 * h, 13), "lstm_actor.weight_hh_l0": (4 * h, h),
              "lstm_actor.bias_ih_l0": (4 * h,), "lstm_actor.bias_hh_l0": (4 * h,),
              "mlp_extractor.policy_net.0.weight": (16, h), "mlp_extractor.policy_net.0.bias": (16,),
              "action_net.weight": (24, 16), "action_net.bias": (24,)}  # fmt: skip
    sd = {k: torch.randn(*s, generator=g) for k, s in shapes.items()}
    if change:
        change(sd)
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("data", json.dumps({"policy_kwargs": {}, "num_timesteps": 0}))
        z.writestr("policy.pth", _torch_file(sd))
    return str(path)


def test_actor_tensors_of_the_wrong_rank_or_shape_or_not_finite_are_refused(tmp_path):
    import torch

    info = read_sb3_model(_model_file(tmp_path / "ok.zip"))[1]
    assert info["lstm_hidden"] == 8 and info["mlp_layers"] == [16] and info["action"] == "two-way"
    edits = {
        "rank": lambda sd: sd.update({"lstm_actor.weight_ih_l0": torch.zeros(32)}),
        "inputs": lambda sd: sd.update({"lstm_actor.weight_ih_l0": torch.zeros(32, 12)}),
        "bias": lambda sd: sd.update({"lstm_actor.bias_hh_l0": torch.zeros(32, 1)}),
        "chain": lambda sd: sd.update({"action_net.weight": torch.zeros(24, 15)}),
        "outputs": lambda sd: sd.update({"action_net.weight": torch.zeros(13, 16), "action_net.bias": torch.zeros(13)}),
        "missing": lambda sd: sd.pop("lstm_actor.bias_ih_l0"),
        "gap": lambda sd: sd.update({"lstm_actor.weight_ih_l2": torch.zeros(32, 8)}),
        "nan": lambda sd: sd["action_net.bias"].__setitem__(3, float("nan")),
        "integers": lambda sd: sd.update({"action_net.bias": torch.zeros(24, dtype=torch.int64)}),
    }
    for name, change in edits.items():
        path = _model_file(tmp_path / f"{name}.zip", change)
        with pytest.raises(ValueError, match=f"^{path}: ") as e:
            read_sb3_model(path)
        assert "\n" not in str(e.value), name


def test_a_crafted_model_is_one_line_and_exit_2_from_the_command_line(tmp_path, capsys):
    """A tensor whose size runs past its storage inside model.zip: one line naming the file, exit 2
    (it was a segfault); so is a FIFO or a folder given as the model."""
    import os

    good = _model_file(tmp_path / "good.zip")
    with zipfile.ZipFile(good) as z:
        entries = {n: z.read(n) for n in z.namelist()}
    inner = _entries(entries["policy.pth"])
    name = next(n for n in inner if n.endswith("/data.pkl"))
    size = b"K\x18\x85"  # the (24,) size of action_net.bias
    assert inner[name].count(size) == 1
    inner[name] = inner[name].replace(size, b"J\x00\x00\x00\x01\x85")  # 2^24 elements
    crafted = tmp_path / "crafted.zip"
    with zipfile.ZipFile(crafted, "w") as z:
        z.writestr("data", entries["data"])
        z.writestr("policy.pth", _zip(inner))
    fifo = tmp_path / "fifo.zip"
    os.mkfifo(fifo)
    for path in (crafted, fifo, tmp_path):
        code = cli.main(["evaluate", "--policy", f"sb3:{path}", "--episodes", "1", "--quiet"])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and str(path) in err, (path, err)


@pytest.mark.parametrize("method", [zipfile.ZIP_DEFLATED, zipfile.ZIP_BZIP2, zipfile.ZIP_LZMA])
def test_a_model_whose_entries_do_not_inflate_is_refused(tmp_path, method):
    """Corrupt compressed data in model.zip (deflate, bzip2, LZMA): one ValueError naming the file."""
    good = _model_file(tmp_path / "good.zip")
    bad = tmp_path / "bad.zip"
    with zipfile.ZipFile(good) as z, zipfile.ZipFile(bad, "w", method) as w:
        for n in z.namelist():
            w.writestr(n, z.read(n))
    b = bytearray(bad.read_bytes())
    i = b.find(b"policy.pth") + 200
    b[i : i + 40] = bytes(x ^ 0x5A for x in b[i : i + 40])
    bad.write_bytes(bytes(b))
    with pytest.raises(ValueError, match=f"^{bad}: entry policy.pth is unreadable"):
        read_sb3_model(str(bad))


def test_the_vec_env_refuses_a_seed_that_is_not_an_integer_in_range():
    for seed in (2.5, "3", True, -1, 2**40):
        with pytest.raises(ValueError, match="seed must be"):
            SB3VecEnv(2, seed=seed)
