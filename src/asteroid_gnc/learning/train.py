"""The training loop: updates, logs, periodic greedy tests, atomic checkpoints, exact resume.

A run folder holds:

* ``checkpoint.npz`` - the whole training state (see :mod:`.checkpoint`), rewritten atomically
  every ``checkpoint_every`` updates and at exit (also on SIGINT / SIGTERM, after the running update);
* ``policy.npz`` + ``policy.json`` - the greedy policy of the last checkpoint, flyable with
  ``asteroid-gnc evaluate --policy runs/NAME/policy.npz``;
* ``best.npz`` + ``best.json`` - the policy of the best periodic greedy test so far (good-landing
  rate, then lower mean fuel), selected on the held-out test seed, never on evaluation seeds;
* ``log.jsonl`` - one row per update (every reward term, terminal miss and speed, good-landing rate,
  KL, clip, std, losses, env-steps, wall time; ``test/*`` fields on test updates);
* ``tb/`` - the same scalars as TensorBoard event files (``tensorboard --logdir runs``).

``--resume`` reloads the checkpoint, drops log rows written after it (they are recomputed
identically) and continues: N updates, stop, resume, M updates give the same parameters, bit for
bit, as N + M in one go.
"""

from __future__ import annotations

import json
import os
import platform
import signal
import sys
import time
from typing import TYPE_CHECKING

import equinox as eqx
import jax
import numpy as np

from ..env import CAUSES, OBSERVATION_FIELDS
from ..outcome import GOOD_LANDING_KEY
from . import checkpoint as ck
from . import normalizer as nz
from .config import PPOConfig, config_hash
from .networks import count_params, policy_sizes
from .ppo import Learner, TrainState, shared_learner

if TYPE_CHECKING:
    from .networks import ActorCritic
    from .normalizer import RunningStats

RESUME_FREE = ("total_env_steps", "checkpoint_every", "test_every", "test_episodes")  # may change on resume
RESTORED_SHOWN = RESUME_FREE + ("arch", "preset", "seed")  # settings a resume reports restoring
LOCK_NAME = "train.lock"

try:
    import fcntl
except ImportError:  # not POSIX: no run-folder locks
    fcntl = None


#: fields of a run's overrides, besides the observation model's, that its periodic greedy test flies too
_TEST_MODEL_FIELDS = ("task.range_scale_estimate", "asteroid.mesh_field", "asteroid.mesh_grid_shape")


class RunLocked(ValueError):
    """Another process is training in this run folder."""


class RunLock:
    """An exclusive ``flock`` on ``RUN/train.lock`` while a trainer owns the folder. The kernel drops
    it when the process dies, however it dies, so a stale lock never blocks a later run. Locks
    belong to an open file description: a second lock in the same process conflicts too."""

    def __init__(self, run_dir: str):
        self.path = os.path.join(run_dir, LOCK_NAME)
        self.f = None
        if fcntl is None:
            return
        f = open(self.path, "a+")
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holder = f.read().strip() or "unknown"
            f.close()
            raise RunLocked(
                f"{run_dir} is in use by another trainer ({holder}; lock {self.path}): "
                "wait for it to finish or stop it, or use another run folder"
            ) from None
        f.seek(0)
        f.truncate()
        f.write(f"pid {os.getpid()} on {platform.node()}\n")
        f.flush()
        self.f = f

    @property
    def held(self) -> bool:
        return self.f is not None

    def release(self) -> None:
        if self.f is not None:
            self.f.close()  # closing the file drops the lock
            self.f = None


def saved_run_config(run_dir: str) -> tuple[dict, str] | None:
    """(run config, source path) of a run folder: its ``config.json`` (kept current on resume), else
    its checkpoint's metadata; None where it has neither."""
    p = os.path.join(run_dir, "config.json")
    if os.path.isfile(p):
        try:
            with open(p) as f:
                d = json.load(f)
            if not isinstance(d.get("ppo"), dict) or not isinstance(d.get("env_overrides", {}), dict):
                raise ValueError("no 'ppo' settings")
        except (OSError, ValueError, AttributeError) as e:
            raise ck.CheckpointError(f"{p}: unreadable run config ({e})") from None
        return d, p
    c = os.path.join(run_dir, "checkpoint.npz")
    if os.path.isfile(c):
        _, meta = ck.load_arrays(c, kind="checkpoint")
        if not isinstance(meta.get("run_config"), dict) or not isinstance(meta["run_config"].get("ppo"), dict):
            raise ck.CheckpointError(f"{c}: metadata lacks the run config")
        return meta["run_config"], c
    return None


def check_resumable(run_dir: str) -> None:
    """CheckpointError unless ``run_dir`` holds a checkpoint to resume from (a run stopped before its
    first checkpoint has none: it starts again without ``--resume``)."""
    c = os.path.join(run_dir, "checkpoint.npz")
    if not os.path.isfile(c):
        raise ck.CheckpointError(f"--resume: {c} does not exist (no checkpoint written yet): run without --resume")


def resume_settings(run_dir: str, explicit: dict) -> tuple[PPOConfig, dict, str | None]:
    """(PPOConfig, restored, source) for ``--resume``: the run's saved settings with only those named
    in ``explicit`` (the command line's) replaced; ``restored``: the reported settings taken from the
    run (:data:`RESTORED_SHOWN` not in ``explicit``). A folder with no saved config gives the
    defaults (the trainer then reports the missing checkpoint)."""
    found = saved_run_config(run_dir)
    if found is None:
        return PPOConfig().replace(**explicit), {}, None
    d, source = found
    saved = PPOConfig.from_dict(d["ppo"])
    restored = {k: getattr(saved, k) for k in RESTORED_SHOWN if k not in explicit}
    return saved.replace(**explicit), restored, source


def _machine() -> str:
    return (
        f"{platform.machine()} {os.cpu_count()} CPU cores, {platform.system()}, jax {jax.__version__} "
        f"({jax.default_backend()}, {jax.local_device_count()} devices)"
    )


def save_policy(
    prefix: str,
    model: ActorCritic,
    obs_stats: RunningStats,
    arch: str,
    normalize_obs: bool,
    info: dict,
    dist: str = "gaussian",
) -> None:
    """Write ``prefix.npz`` (float32 arrays + embedded metadata) and ``prefix.json`` (the metadata)."""
    net = model.policy
    arrays = {f"policy{k}": np.asarray(v, np.float32) for k, v in ck.tree_to_arrays(net).items()}
    arrays["log_std"] = np.asarray(model.log_std, np.float32)
    arrays["obs_count"] = np.asarray(obs_stats.count, np.float32)
    arrays["obs_mean"] = np.asarray(obs_stats.mean, np.float32)
    arrays["obs_m2"] = np.asarray(obs_stats.m2, np.float32)
    (n1, n2, n3), recurrent = policy_sizes(arch, 13, int(model.log_std.shape[0]))
    meta = {
        "kind": "policy",
        "arch": arch,
        "dist": dist,
        "obs_dim": 13,
        "act_dim": int(model.log_std.shape[0]),
        "sizes": [n1, n2, n3],
        "recurrent": recurrent,
        "normalize_obs": bool(normalize_obs),
        "policy_params": count_params(net),
        "weights_bytes_f32": int(sum(a.size for k, a in arrays.items() if k.startswith("policy")) * 4),
        **info,
    }
    ck.write_policy(prefix, arrays, meta)


def run_config(cfg: PPOConfig, env_overrides: dict) -> dict:
    return {"ppo": cfg.to_dict(), "env_overrides": dict(sorted((env_overrides or {}).items()))}


def resume_hash(cfg: PPOConfig, env_overrides: dict, keys: set[str] | None = None) -> str:
    """Hash of the settings a resume must keep; ``keys``: the PPO fields of the saved run (fields
    added to PPOConfig since then take their defaults, which reproduce the old behaviour)."""
    d = run_config(cfg, env_overrides)
    d["ppo"] = {k: v for k, v in d["ppo"].items() if k not in RESUME_FREE and (keys is None or k in keys)}
    return config_hash(d)


def sharpen(params, dist: str, k: float):
    """Parameters whose action distribution is sharpened by k with the same greedy action: Bernoulli
    logits l -> k l (output layer weight and bias x k); Gaussian std -> std / k (log_std - ln k)."""
    if dist == "bernoulli":
        out = params.policy.out
        return eqx.tree_at(lambda p: (p.policy.out.weight, p.policy.out.bias), params, (out.weight * k, out.bias * k))
    return eqx.tree_at(lambda p: p.log_std, params, params.log_std - np.log(k).astype(params.log_std.dtype))


class Trainer:
    """Owns a run folder; ``run()`` trains to ``cfg.total_env_steps``."""

    def __init__(
        self,
        run_dir: str,
        cfg: PPOConfig,
        env_overrides: dict | None = None,
        resume: bool = False,
        progress: bool = True,
        tensorboard: bool = True,
        init_from: str | None = None,
    ):
        self.run_dir, self.progress = run_dir, progress
        self.ckpt_path = os.path.join(run_dir, "checkpoint.npz")
        self.log_path = os.path.join(run_dir, "log.jsonl")
        if resume:
            check_resumable(run_dir)
        # the folder's lock first: before any file in it is read or written, and before compiling
        os.makedirs(run_dir, exist_ok=True)
        self.lock = RunLock(run_dir)
        try:
            self._setup(cfg, env_overrides, resume, tensorboard, init_from)
        except BaseException:
            self.lock.release()
            raise

    def _setup(self, cfg, env_overrides, resume, tensorboard, init_from):
        run_dir = self.run_dir
        env_overrides = dict(env_overrides or {})
        if resume:
            _, meta = ck.load_arrays(self.ckpt_path, kind="checkpoint")
            saved = PPOConfig.from_dict(meta["run_config"]["ppo"])
            saved_env = meta["run_config"]["env_overrides"]
            # the budget and cadences may change; everything else must be the saved run's
            free = {k: getattr(cfg, k) for k in RESUME_FREE}
            if env_overrides and env_overrides != saved_env:
                raise ValueError(f"--resume: env overrides {env_overrides} differ from the run's {saved_env}")
            cfg_given = cfg
            cfg = saved.replace(**free)
            diff = {
                k: (getattr(cfg_given, k), getattr(saved, k))
                for k in saved.to_dict()
                if k not in RESUME_FREE
                and getattr(cfg_given, k) != getattr(saved, k)
                and getattr(cfg_given, k) != getattr(PPOConfig(), k)
            }
            if diff:
                raise ValueError(f"--resume: settings differ from the saved run (given, saved): {diff}")
            env_overrides = saved_env
            self.init_info = meta.get("init_from")
        elif os.path.exists(self.ckpt_path):
            raise ValueError(f"{self.ckpt_path} exists: pass --resume to continue that run, or use another --run")
        if not resume:
            self.init_info = None
            if cfg.init_sharpen != 1.0 and not init_from:
                raise ValueError(
                    f"ppo.init_sharpen = {cfg.init_sharpen} sharpens a loaded policy: it needs --init-from"
                )
        self.cfg, self.env_overrides = cfg, env_overrides
        # shared with earlier trainers of this config in this process (a recipe's stages, a resume):
        # their traced update and test are reused, with bit-identical results (see shared_learner)
        self.learner: Learner = shared_learner(cfg, env_overrides)
        # the test preset's episodes, observed as in training (the observation-model fields of the overrides),
        # with the on-board range-scale estimate where training flies it, and a mesh body's field as
        # training flies it (the surrogate grid where training flies it: the exact field is too slow to test on)
        obs_over = {k: v for k, v in env_overrides.items() if k in OBSERVATION_FIELDS + _TEST_MODEL_FIELDS}
        self.test_env, self._test = self.learner.greedy_test(cfg.test_preset_resolved, obs_over, cfg.normalize_obs)
        self.wall_s = 0.0
        self.best = None  # (good-landing rate, -fuel) of the best greedy test
        if resume:
            self.state, meta = self.load_checkpoint(self.ckpt_path)
            self.wall_s = float(meta["wall_s"])
            self.best = tuple(meta["best_test"]) if meta.get("best_test") else None
            self._truncate_log(int(meta["updates"]))
            self._write_config()  # the budget and cadences of this resume become the run's own
        else:
            os.makedirs(run_dir, exist_ok=True)
            self.state = self.learner.init_state()
            if init_from:
                self._init_from(init_from)
            self._write_config()
            ck.atomic_write_bytes(self.log_path, b"")
        self.tb = None
        if tensorboard:
            try:
                from tensorboardX import SummaryWriter

                self.tb = SummaryWriter(os.path.join(run_dir, "tb"))
            except ImportError:
                print("tensorboardX not installed: no TensorBoard events (JSONL log still written)", file=sys.stderr)

    # ------------------------------------------------------------------ files
    def _write_config(self):
        text = ck.dumps_strict(run_config(self.cfg, self.env_overrides), indent=1, sort_keys=True) + "\n"
        ck.atomic_write_bytes(os.path.join(self.run_dir, "config.json"), text.encode())

    def close(self) -> None:
        """Give up the run folder (its lock); :meth:`run` does this when it returns."""
        self.lock.release()

    def meta(self) -> dict:
        ts = self.state
        L = self.learner
        return {
            "kind": "checkpoint",
            "run_config": run_config(self.cfg, self.env_overrides),
            "resume_hash": resume_hash(self.cfg, self.env_overrides),
            "env_preset": self.cfg.preset,
            "arch": self.cfg.arch,
            "n_devices": L.n_devices,
            "updates": int(ts.updates[0]),
            "env_steps": int(ts.env_steps[0]),
            "episodes": int(ts.episodes[0]),
            "wall_s": self.wall_s,
            "policy_params": count_params(L.model(L.host_params(ts)[0]).policy),
            "machine": _machine(),
            "best_test": list(self.best) if self.best else None,
            "init_from": self.init_info,
        }

    def _init_from(self, path: str):
        """Start from another run's networks, optimizer states and normaliser (fresh episodes,
        counters and clip): a second training stage under a new config. A policy file (a shipped
        policy or a run's ``policy.npz``/``best.npz``) gives the policy network and normaliser only:
        see :meth:`_init_from_policy`."""
        arrays, meta = ck.load_arrays(path)
        if meta.get("kind") == "policy":
            return self._init_from_policy(path, arrays, meta)
        if meta.get("kind") != "checkpoint":
            raise ck.CheckpointError(f"{path}: is a {meta.get('kind')!r} file, expected a checkpoint or a policy file")
        if meta.get("arch") != self.cfg.arch:
            raise ck.CheckpointError(f"{path}: architecture {meta.get('arch')!r}, this run's is {self.cfg.arch!r}")
        if meta.get("n_devices") != self.learner.n_devices:
            raise ck.CheckpointError(
                f"{path}: saved with {meta.get('n_devices')} devices, this process has {self.learner.n_devices}"
            )
        saved_vw = PPOConfig.from_dict(meta["run_config"]["ppo"]).value_width_resolved
        if saved_vw != self.cfg.value_width_resolved:
            raise ck.CheckpointError(
                f"{path}: its value network has first width {saved_vw}, this run's "
                f"{self.cfg.value_width_resolved}: pass --set value_width={saved_vw}"
            )
        st = self.state
        part = {"params": st.params, "opt_policy": st.opt_policy, "opt_value": st.opt_value, "obs_stats": st.obs_stats}
        sub = {}
        for name, tmpl in part.items():
            pre = f".{name}"
            a = {k[len(pre) :]: v for k, v in arrays.items() if k.startswith(pre + ".") or k.startswith(pre + "[")}
            sub[name] = ck.arrays_to_tree(a, tmpl, path)
        if self.cfg.init_sharpen != 1.0:
            sub["params"] = sharpen(sub["params"], self.cfg.dist, self.cfg.init_sharpen)
        self.state = st._replace(**sub)
        self.init_info = {
            "path": path,
            **{k: meta[k] for k in ("updates", "env_steps", "episodes", "wall_s")},
            "parent_init_from": meta.get("init_from"),
        }

    def _init_from_policy(self, path: str, arrays: dict, meta: dict):
        """Start from a policy file: its policy network, log-std and observation normaliser; the
        value network and both Adam states fresh (from this run's seed). A fresh value network's
        advantages are noise, so pair this with ``ppo.value_warmup_updates`` (the policy held while
        the value network learns the loaded policy's returns)."""
        spec, w = ck.check_policy(path, arrays, meta)
        for k in ("arch", "dist", "normalize_obs"):
            if spec[k] != getattr(self.cfg, k):
                raise ck.CheckpointError(f"{path}: {k} {spec[k]!r}, this run's is {getattr(self.cfg, k)!r}")
        st = self.state
        mine = ck.tree_to_arrays(st.params)  # with the leading device axis
        loaded = {}
        for name, a in mine.items():
            key = name[1:]  # ".policy.l1.weight" -> "policy.l1.weight"
            loaded[name] = np.broadcast_to(w[key], a.shape).astype(a.dtype) if key in w else a
        params = ck.arrays_to_tree(loaded, st.params, path)
        n_dev = st.obs_stats.count.shape[0]
        stats = nz.RunningStats(
            *(np.broadcast_to(w[f"obs_{f}"], (n_dev,) + np.shape(w[f"obs_{f}"])).astype(np.float32)
              for f in ("count", "mean", "m2"))
        )  # fmt: skip
        if self.cfg.init_sharpen != 1.0:
            params = sharpen(params, self.cfg.dist, self.cfg.init_sharpen)
        self.state = st._replace(params=params, obs_stats=stats)
        self.init_info = {
            "path": path,
            **{k: int(meta.get(k, 0)) if k != "wall_s" else float(meta.get(k, 0.0))
               for k in ("updates", "env_steps", "episodes", "wall_s")},
            "parent_init_from": meta.get("init_from"),
            "from_policy_file": True,
        }  # fmt: skip

    def save_checkpoint(self) -> None:
        ck.save_arrays(self.ckpt_path, ck.tree_to_arrays(self.state), self.meta())
        self.export_policy(os.path.join(self.run_dir, "policy"))

    def load_checkpoint(self, path: str) -> tuple[TrainState, dict]:
        arrays, meta = ck.load_arrays(path, kind="checkpoint")
        if meta.get("n_devices") != self.learner.n_devices:
            raise ck.CheckpointError(
                f"{path}: saved with {meta.get('n_devices')} devices, this process has "
                f"{self.learner.n_devices} (set ppo.devices / XLA host device count to match)"
            )
        keys = set(meta["run_config"]["ppo"])
        if meta.get("resume_hash") != resume_hash(self.cfg, self.env_overrides, keys):
            raise ck.CheckpointError(f"{path}: config hash differs from this run's config")
        template = self.learner.init_state()
        state = ck.arrays_to_tree(arrays, template, path)  # NumPy arrays with the leading device axis
        return TrainState(*state), meta

    def export_policy(self, prefix: str, extra: dict | None = None) -> None:
        """Write ``prefix.npz`` + ``prefix.json``: the greedy policy of the current state."""
        params, stats = self.learner.host_params(self.state)
        m = self.meta()
        info = {k: m[k] for k in ("env_preset", "updates", "env_steps", "episodes", "wall_s", "machine", "init_from")}
        tot = {k: m[k] for k in ("updates", "env_steps", "episodes", "wall_s")}
        parent = self.init_info
        while parent:  # totals over every stage of training
            for k in tot:
                tot[k] += parent[k]
            parent = parent.get("parent_init_from")
        info["total_all_stages"] = tot
        info["ppo"] = self.cfg.to_dict()
        info["env_overrides"] = self.env_overrides
        info.update(extra or {})
        save_policy(
            prefix, self.learner.model(params), stats, self.cfg.arch, self.cfg.normalize_obs, info, dist=self.cfg.dist
        )

    def _truncate_log(self, updates: int):
        """Keep the log rows up to ``updates`` (the checkpoint's). A torn last line (a kill during its
        write) is dropped, with a note on stderr; a corrupt line before the last is an error."""
        if not os.path.isfile(self.log_path):
            return
        with open(self.log_path, "rb") as f:
            lines = f.read().split(b"\n")
        rows = []
        for i, ln in enumerate(lines, start=1):
            if not ln.strip():
                continue
            try:
                row = json.loads(ln)
                u = int(row["updates"])
            except (ValueError, KeyError, TypeError):  # UnicodeDecodeError and JSONDecodeError are ValueErrors
                if all(not x.strip() for x in lines[i:]):
                    print(f"{self.log_path}: dropped a torn last line {i} ({len(ln)} bytes)", file=sys.stderr)
                    break
                raise ck.CheckpointError(
                    f"{self.log_path}: line {i} is not a log row (corrupt); repair or remove it to resume"
                ) from None
            if u <= updates:
                rows.append(ln + b"\n")
        ck.atomic_write_bytes(self.log_path, b"".join(rows))

    # ------------------------------------------------------------------ test
    def greedy_test(self) -> dict:
        params, stats = self.learner.host_params(self.state)
        out = self._test(params, stats, self.cfg.test_seed, np.arange(self.cfg.test_episodes))
        out = jax.device_get(out)
        good = np.asarray(out["good_landing"])
        cause = np.asarray(out["cause"])
        landed = cause == CAUSES.index("landed")
        row = {
            "test/good_landing": float(np.mean(good)),
            "test/good_landing_aim": float(np.mean(out["good_landing_aim"])),
            "test/landed": float(np.mean(landed)),
            "test/episodes": int(good.size),
        }
        for k in ("position_error_m", "speed_ms", "fuel_kg", "max_rate_rads"):
            v = np.asarray(out[k])[landed]
            row[f"test/{k}_mean"] = float(np.mean(v)) if v.size else float("nan")
            row[f"test/{k}_max"] = float(np.max(v)) if v.size else float("nan")
        for i, c in enumerate(CAUSES[1:], start=1):
            row[f"test/cause/{c}"] = int(np.sum(cause == i))
        return row

    # ------------------------------------------------------------------ loop
    def run(self) -> dict:
        cfg = self.cfg
        if not self.lock.held:  # a second run() of this trainer: the folder must still be free
            self.lock = RunLock(self.run_dir)
        stop = {"flag": False}

        def handler(signum, frame):
            stop["flag"] = True

        old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
        last = {}
        try:
            t_prev = time.perf_counter()
            start_steps = int(self.state.env_steps[0])
            t_start = t_prev
            while int(self.state.env_steps[0]) < cfg.total_env_steps and not stop["flag"]:
                self.state, m = self.learner.update(self.state)
                m = {k: (float(v) if np.ndim(v) == 0 else v) for k, v in m.items()}  # update() returns host values
                u = int(m["updates"])
                if cfg.test_every and u % cfg.test_every == 0:
                    m.update(self.greedy_test())
                    fuel = m["test/fuel_kg_mean"]
                    # selected by the test preset's task-mode criterion (:func:`.outcome.criterion_of`)
                    good = m["test/" + GOOD_LANDING_KEY[self.test_env.criterion]]
                    score = (good, -fuel if np.isfinite(fuel) else -1e9)
                    if self.best is None or score > self.best:
                        self.best = score
                        self.export_policy(
                            os.path.join(self.run_dir, "best"),
                            {
                                "selected_by": f"greedy test on preset {cfg.test_preset_resolved}, "
                                f"seed {cfg.test_seed}, {cfg.test_episodes} episodes",
                                "test_good_landing": score[0],
                                "test_fuel_kg": fuel,
                            },
                        )
                now = time.perf_counter()
                self.wall_s += now - t_prev
                t_prev = now
                m["wall_s"] = self.wall_s
                for k in ("updates", "env_steps", "episodes"):
                    m[k] = int(m[k])
                self._log(m)
                last = m
                if u % cfg.checkpoint_every == 0:
                    self.save_checkpoint()
                if self.progress:
                    rate = (int(m["env_steps"]) - start_steps) / max(now - t_start, 1e-9)
                    eta = (cfg.total_env_steps - int(m["env_steps"])) / max(rate, 1e-9)
                    test = f" test {100 * m['test/good_landing']:.1f}%" if "test/good_landing" in m else ""
                    sys.stderr.write(
                        f"\rupd {u} ep {m['episodes']} steps {m['env_steps'] / 1e6:.2f}M {rate:,.0f}/s "
                        f"good {100 * m['good_landing']:.1f}%{test} R {m['episode_return']:.1f} kl {m['kl']:.1e} "
                        f"clip {m['clip']:.3f} "
                        + (f"std {m['std']:.3f}" if cfg.dist == "gaussian" else f"ent {m['entropy']:.3f}")
                        + f" eta {eta / 60:.0f}m   "
                    )
                    sys.stderr.flush()
        finally:
            for s, h in old.items():
                signal.signal(s, h)
            try:
                self.save_checkpoint()
            finally:
                self.close()
            if self.progress:
                sys.stderr.write("\n")
            if self.tb is not None:  # its writer thread ends here, not at interpreter exit
                self.tb.close()
                self.tb = None
        return last

    def _log(self, m: dict):
        with open(self.log_path, "a") as f:
            f.write(ck.dumps_strict(m, sort_keys=True) + "\n")  # strict JSON: NaN (nothing landed) -> null
        if self.tb is not None:
            step = int(m["env_steps"])
            for k, v in m.items():
                if k not in ("updates", "env_steps") and isinstance(v, float) and np.isfinite(v):
                    self.tb.add_scalar(k, v, step)
