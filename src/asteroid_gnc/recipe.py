"""Training recipes: one command from nothing to the policy file that ships.

A recipe (TOML, ``src/asteroid_gnc/recipes/<name>.toml`` or any path) names the architecture, the
training preset, the seed, shared PPO and environment overrides, a list of stages (each a budget and
its own overrides: a sharpening, a learning-rate drop, a wider spin range) and the validation that
picks the policy to ship::

    name = "compact"
    arch = "compact"
    preset = "paper"
    seed = 0
    [ppo]                      # PPOConfig fields for every stage
    dist = "bernoulli"
    [env]                      # environment overrides for every stage (section.field = value)
    "reward.zeta" = 30.0
    [[stage]]
    name = "main"
    total_env_steps = 12_000_000
    ppo = { test_episodes = 512, test_every = 20 }
    [[stage]]
    name = "sharpen"
    total_env_steps = 8_000_000
    ppo = { init_sharpen = 2.0, lr_policy = 5e-5 }
    [validation]
    preset = "paper"
    seed = 2                   # held out: no training test (ppo.test_seed) and no reported test (0, 1)
    episodes = 2048

``run_recipe`` trains the stages in order in ``RUN/<i>-<name>/`` (each a :class:`.train.Trainer` run,
each stage after the first starting from the previous stage's final checkpoint), flies every
candidate (each stage's best periodic-test policy and the last stage's final one) greedily on the
validation episodes, and writes the winner (best good landing by the validation preset's
criterion, :func:`.outcome.criterion_of` its task mode, then lower mean fuel) to ``RUN/policy.npz`` + ``.json`` with its provenance: the recipe and its hash, the
commit, the seed, every candidate's validation figures. Killed at any moment, the same command
continues where it stopped: a stage with a checkpoint resumes from it bit-exactly, a finished stage
is skipped, the validation is recomputed (it is deterministic).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import subprocess
import sys
import tomllib
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Callable

    from .learning.config import PPOConfig

HERE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "recipes")
_TOP = {"name", "description", "arch", "preset", "seed", "init_from", "ppo", "env", "stage", "validation"}
_STAGE = {"name", "total_env_steps", "ppo", "env"}
_VALID = {"preset", "seed", "episodes", "set"}
#: PPO fields a recipe must not set: the recipe owns them (arch, preset, seed, budget per stage)
_OWNED = {"arch", "preset", "seed", "total_env_steps"}


class RecipeError(ValueError):
    """A recipe file that cannot be used (named, with the reason)."""


class Interrupted(Exception):
    """A stage stopped (SIGINT / SIGTERM) before its budget; the same command resumes it."""


@dataclasses.dataclass(frozen=True)
class Stage:
    name: str
    total_env_steps: int
    ppo: dict
    env: dict


@dataclasses.dataclass(frozen=True)
class Recipe:
    name: str
    description: str
    arch: str
    preset: str
    seed: int
    ppo: dict
    env: dict
    stages: tuple
    validation: dict
    source: str  # the file's text (kept in the policy's provenance)
    path: str
    init_from: str = ""  # the first stage starts from this policy file ("": from scratch)

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.source.encode()).hexdigest()[:16]

    def stage_config(self, i: int, seed: int | None = None) -> tuple[PPOConfig, dict]:
        """(PPOConfig, environment overrides) of stage ``i`` (0-based)."""
        from .learning.config import PPOConfig

        st = self.stages[i]
        kw = dict(
            self.ppo,
            **st.ppo,
            arch=self.arch,
            preset=self.preset,
            seed=self.seed if seed is None else seed,
            total_env_steps=st.total_env_steps,
        )
        return PPOConfig().replace(**kw), dict(self.env, **st.env)


def recipe_names() -> list[str]:
    """Recipes shipped with the package."""
    return sorted(f[:-5] for f in os.listdir(HERE) if f.endswith(".toml"))


def _check_keys(where: str, d: dict, allowed: set):
    unknown = set(d) - allowed
    if unknown:
        raise RecipeError(f"{where}: unknown keys {', '.join(sorted(unknown))}; allowed: {', '.join(sorted(allowed))}")


def find_toml(name_or_path: str, folder: str, what: str, shipped: list[str], error: type[Exception]) -> str:
    """The path of a ``what`` file (recipe, campaign): ``name_or_path`` itself if it is a file, else the
    shipped ``folder/<name>.toml``; ``error`` (one line naming the shipped ones) if neither exists."""
    if os.path.isfile(name_or_path):
        return name_or_path
    if os.sep in name_or_path or name_or_path.endswith(".toml"):
        raise error(f"{name_or_path}: no such {what} file")
    path = os.path.join(folder, f"{name_or_path}.toml")
    if not os.path.isfile(path):
        raise error(
            f"unknown {what} {name_or_path!r}; shipped {what}s: {', '.join(shipped)} (or pass a path to a .toml file)"
        )
    return path


def _check_types(path: str, d: dict) -> None:
    """Every field of a recipe file of its type, within the command line's caps (seeds 0 .. 2^31 - 1,
    episodes 1 .. 10,000,000, env-steps 1 .. 10^12), stage names distinct: RecipeError naming the
    file, the key and what is allowed, before any field is used."""
    from .cli import ENV_STEPS_MAX, EPISODES_MAX, SEED_MAX

    def need(key, v, kind, what):
        if not isinstance(v, kind) or (isinstance(v, bool) and kind is not bool):
            raise RecipeError(f"{path}: {key} = {v!r}: expected {what}")

    def count(key, v, lo, hi):
        need(key, v, int, f"an integer in {lo} .. {hi:,}")
        if not lo <= v <= hi:
            raise RecipeError(f"{path}: {key} = {v!r}: expected an integer in {lo} .. {hi:,}")

    for k in ("name", "description", "arch", "preset"):
        if k in d:
            need(k, d[k], str, "a string")
    for k in ("ppo", "env", "validation"):
        if k in d:
            need(k, d[k], dict, f"a table ([{k}])")
    if "seed" in d:
        count("seed", d["seed"], 0, SEED_MAX)
    stages = d.get("stage")
    if not (isinstance(stages, list) and stages and all(isinstance(st, dict) for st in stages)):
        raise RecipeError(f"{path}: stage = {stages!r}: expected [[stage]] entries (a non-empty array of tables)")
    for i, st in enumerate(stages):
        if "name" in st:
            need(f"stage {i + 1}: name", st["name"], str, "a string of letters, digits, '-' and '_'")
        if "total_env_steps" in st:
            count(f"stage {i + 1}: total_env_steps", st["total_env_steps"], 1, ENV_STEPS_MAX)
        for k in ("ppo", "env"):
            if k in st:
                need(f"stage {i + 1}: {k}", st[k], dict, "a table of field = value")
    names = [st.get("name") for st in stages]
    twice = sorted({n for n in names if n is not None and names.count(n) > 1})
    if twice:
        raise RecipeError(f"{path}: stage names {', '.join(twice)} given twice: each stage needs its own")
    v = d.get("validation", {})
    if "preset" in v:
        need("validation.preset", v["preset"], str, "a preset name (a string)")
    if "seed" in v:
        count("validation.seed", v["seed"], 0, SEED_MAX)
    if "episodes" in v:
        count("validation.episodes", v["episodes"], 1, EPISODES_MAX)


def load_recipe(name_or_path: str) -> Recipe:
    """Read and check a recipe: a shipped name (:func:`recipe_names`) or a path to a TOML file.
    Every stage's PPO config and environment overrides are validated here, before any training."""
    path = find_toml(name_or_path, HERE, "recipe", recipe_names(), RecipeError)
    with open(path, "rb") as f:
        source = f.read().decode()
    try:
        d = tomllib.loads(source)
    except tomllib.TOMLDecodeError as e:
        raise RecipeError(f"{path}: not valid TOML: {e}") from None
    _check_keys(path, d, _TOP)
    for k in ("name", "arch", "preset", "stage", "validation"):
        if k not in d:
            raise RecipeError(f"{path}: missing {k!r}")
    _check_types(path, d)
    stages = d["stage"]
    if not isinstance(stages, list) or not stages:
        raise RecipeError(f"{path}: 'stage' must be a non-empty array of tables ([[stage]])")
    parsed = []
    for i, st in enumerate(stages):
        _check_keys(f"{path}: stage {i + 1}", st, _STAGE)
        if "name" not in st or "total_env_steps" not in st:
            raise RecipeError(f"{path}: stage {i + 1} needs 'name' and 'total_env_steps'")
        if not str(st["name"]).replace("-", "").replace("_", "").isalnum():
            raise RecipeError(f"{path}: stage name {st['name']!r}: letters, digits, '-' and '_' only")
        parsed.append(Stage(str(st["name"]), st["total_env_steps"], dict(st.get("ppo", {})), dict(st.get("env", {}))))
    val = dict(d["validation"])
    _check_keys(f"{path}: validation", val, _VALID)
    val_set = val.get("set", {})
    if not isinstance(val_set, dict):
        raise RecipeError(f"{path}: validation.set = {val_set!r}: expected a table of environment overrides")
    val = {
        "preset": val.get("preset", "paper"),
        "seed": val.get("seed", 2),
        "episodes": val.get("episodes", 2048),
        "set": dict(val_set),
    }
    for k in ("seed", "episodes"):
        if not isinstance(val[k], int) or isinstance(val[k], bool) or val[k] < (1 if k == "episodes" else 0):
            raise RecipeError(
                f"{path}: validation.{k} = {val[k]!r}: expected a {'positive' if k == 'episodes' else 'non-negative'} integer"
            )
    if not str(d["name"]).replace("-", "").replace("_", "").isalnum():
        raise RecipeError(f"{path}: name {d['name']!r}: letters, digits, '-' and '_' only")
    seed = d.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise RecipeError(f"{path}: seed = {seed!r}: expected a non-negative integer")
    init_from = d.get("init_from", "")
    if not isinstance(init_from, str):
        raise RecipeError(
            f"{path}: init_from = {init_from!r}: expected a shipped policy's name or a policy file's path"
        )
    if init_from:
        if init_from == str(d["name"]):
            raise RecipeError(
                f"{path}: init_from = {init_from!r} is the policy this recipe makes: the recipe would start from its own output"
            )
        init_from = _resolve_init(path, init_from)
    rec = Recipe(
        name=str(d["name"]),
        init_from=init_from,
        description=str(d.get("description", "")),
        arch=d["arch"],
        preset=d["preset"],
        seed=seed,
        ppo=dict(d.get("ppo", {})),
        env=dict(d.get("env", {})),
        stages=tuple(parsed),
        validation=val,
        source=source,
        path=os.path.abspath(path),
    )
    owned = (_OWNED & set(rec.ppo)) | {k for s in rec.stages for k in _OWNED & set(s.ppo)}
    if owned:
        raise RecipeError(
            f"{path}: {', '.join(sorted(owned))} belong to the recipe's top level or its stages, not to a [ppo] table"
        )
    modes = []  # the task mode each stage trains in
    try:
        for i in range(len(rec.stages)):
            cfg, env = rec.stage_config(i)
            if i == 0 and cfg.init_sharpen != 1.0 and not rec.init_from:
                raise RecipeError(
                    f"{path}: stage 1 has init_sharpen = {cfg.init_sharpen}: sharpening needs a previous stage"
                )
            modes.append(stage_task(rec, i))  # also checks the stage's overrides
        mode = validation_config(rec).task.target
    except RecipeError:
        raise
    except ValueError as e:
        raise RecipeError(f"{path}: {e}") from None
    if mode not in modes:
        raise RecipeError(f"{path}: no stage trains in the validation preset's task mode {mode!r}: nothing to validate")
    return rec


def _resolve_init(recipe_path: str, name_or_path: str) -> str:
    """The policy file a recipe's ``init_from`` names: a shipped policy's name, or a path (relative
    paths from the recipe file's folder, then the working directory); checked as a policy file."""
    from .learning import checkpoint as ck

    if name_or_path in ck.shipped_names():
        found = ck.shipped_path(name_or_path)
    else:
        here = os.path.join(os.path.dirname(os.path.abspath(recipe_path)), name_or_path)
        found = here if os.path.isfile(here) else os.path.abspath(name_or_path)
    if not os.path.isfile(found):
        raise RecipeError(
            f"{recipe_path}: init_from = {name_or_path!r}: neither a shipped policy ({', '.join(ck.shipped_names())}) nor a file"
        )
    try:
        arrays, meta = ck.load_arrays(found, kind="policy")
        ck.check_policy(found, arrays, meta)
    except ck.CheckpointError as e:
        raise RecipeError(f"{recipe_path}: init_from: {e}") from None
    return found


def _sha256_file(path: str) -> str:
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()[:16]


def validation_config(recipe: Recipe):
    """The validation's environment: its preset with its ``set`` overrides (e.g. widened ranges)."""
    from .config import make_config
    from .overrides import with_overrides

    v = recipe.validation
    return with_overrides(make_config(v["preset"]), v.get("set", {}))


def stage_task(recipe: Recipe, i: int) -> str:
    """The task mode (``task.target``) stage ``i`` trains in: its preset with the recipe's and the
    stage's environment overrides."""
    from .config import make_config
    from .overrides import with_overrides

    cfg, env = recipe.stage_config(i)
    return with_overrides(make_config(cfg.preset), env).task.target


def validation_candidates(recipe: Recipe, run_dir: str) -> list[str]:
    """The policy files the validation flies: each stage's best periodic-test policy and the last
    stage's final policy, of the stages that train in the validation preset's task mode (a policy flies
    in its own mode, so one of another mode would be judged on another task), where they exist."""
    mode = validation_config(recipe).task.target
    last = len(recipe.stages) - 1
    out = []
    for i, st in enumerate(recipe.stages):
        if stage_task(recipe, i) != mode:
            continue
        out.append(os.path.join(stage_dir(run_dir, i, st), "best.npz"))
        if i == last:
            out.append(os.path.join(stage_dir(run_dir, i, st), "policy.npz"))
    return [c for c in out if os.path.isfile(c)]


def _commit() -> str:
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        out = subprocess.run(["git", "-C", here, "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(
            ["git", "-C", here, "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
        )
        if out.returncode == 0:
            return out.stdout.strip() + ("+modified" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return "unknown"


def stage_dir(run_dir: str, i: int, stage: Stage) -> str:
    return os.path.join(run_dir, f"{i + 1}-{stage.name}")


def _stage_done(path: str, total: int) -> bool:
    from .learning import checkpoint as ck

    ckpt = os.path.join(path, "checkpoint.npz")
    if not os.path.isfile(ckpt):
        return False
    _, meta = ck.load_arrays(ckpt, kind="checkpoint")
    return int(meta["env_steps"]) >= total


def validate(
    path: str, preset: str, seed: int, episodes: int, progress: bool = False, overrides: dict | None = None
) -> dict:
    """Greedy Monte Carlo of the policy file ``path`` on ``episodes`` episodes of ``seed`` (float32, or
    float64 where the overrides turn on the range-scale estimate) of
    ``preset`` with the environment ``overrides`` (the recipe's ``validation.set``): good landing by
    both criteria, mean fuel, causes."""
    from .config import make_config
    from .env import Env
    from .evaluation import monte_carlo, summarize
    from .learning.ppo import training_sim_dtype
    from .overrides import with_overrides
    from .policies.trained import TrainedPolicy, training_observation

    # the held-out episodes of the validation preset, observed as in training (env.OBSERVATION_FIELDS),
    # in the dtype training flies them in
    cfg = with_overrides(make_config(preset), dict(overrides or {}))
    cfg = with_overrides(cfg, {"sim.dtype": training_sim_dtype(cfg), **training_observation(path)})
    env = Env(cfg)
    res = monte_carlo(
        env,
        TrainedPolicy(path, env, mode="greedy"),
        episodes,
        seed=seed,
        progress=progress,
        label=f"validate {os.path.basename(os.path.dirname(path))}/{os.path.basename(path)}",
    )
    s = summarize(res)
    fuel = s["fuel_kg"]["mean"]
    return {
        "good_landing_pct": s["good_landing_pct"],
        "good_landing_aim_pct": s["good_landing_aim_pct"],
        "fuel_kg_mean": fuel if np.isfinite(fuel) else None,  # None: nothing landed (strict JSON)
        "causes": s["causes"],
        "episodes": episodes,
        "seed": seed,
        "preset": preset,
        **({"set": dict(overrides)} if overrides else {}),
        "act": "greedy",
        "dtype": cfg.sim.dtype,
    }


def run_recipe(
    recipe: Recipe,
    run_dir: str,
    seed: int | None = None,
    progress: bool = True,
    log: Callable[[str], None] = lambda msg: print(msg, file=sys.stderr),
    tensorboard: bool = True,
) -> dict:
    """Train every stage of ``recipe`` in ``run_dir`` (resuming where a previous call stopped),
    validate the candidates and write ``run_dir/policy.npz`` (+ ``.json``). Returns its metadata.
    ``tensorboard``: also write each stage's TensorBoard events (``tb/``; the JSONL log is always written).
    Holds ``run_dir``'s lock throughout (each stage's trainer locks its own folder): a second process on
    the same folder fails at once with :class:`.train.RunLocked`."""
    from .learning.train import RunLock

    os.makedirs(run_dir, exist_ok=True)
    lock = RunLock(run_dir)
    try:
        return _run_recipe(recipe, run_dir, seed, progress, log, tensorboard)
    finally:
        lock.release()


def _run_recipe(recipe, run_dir, seed, progress, log, tensorboard) -> dict:
    from .compiled import release_if_crowded
    from .learning import checkpoint as ck
    from .learning.train import Trainer

    seed = recipe.seed if seed is None else seed
    marker = os.path.join(run_dir, "recipe.json")
    ident = {"recipe": recipe.name, "recipe_sha256": recipe.sha256, "seed": seed}
    if recipe.init_from:  # a run belongs to the policy file it started from too
        ident["init_sha256"] = _sha256_file(recipe.init_from)
    if os.path.isfile(marker):
        with open(marker) as f:
            old = json.load(f)
        if {k: old.get(k) for k in ident} != ident:
            raise RecipeError(
                f"{run_dir} holds a run of {old.get('recipe')!r} (recipe hash "
                f"{old.get('recipe_sha256')}, seed {old.get('seed')}), not of {recipe.name!r} "
                f"({recipe.sha256}, seed {seed}): use another --run"
            )
        started_at = old.get("commit", "unknown")
    else:
        started_at = _commit()
        ck.atomic_write_bytes(
            marker, (json.dumps(dict(ident, commit=started_at, source=recipe.source), indent=1) + "\n").encode()
        )
    prev_ckpt = recipe.init_from or None
    for i, st in enumerate(recipe.stages):
        cfg, env_over = recipe.stage_config(i, seed)
        sdir = stage_dir(run_dir, i, st)
        if _stage_done(sdir, cfg.total_env_steps):
            log(f"[{recipe.name}] stage {i + 1}/{len(recipe.stages)} {st.name}: done")
        else:
            resume = os.path.isfile(os.path.join(sdir, "checkpoint.npz"))
            log(
                f"[{recipe.name}] stage {i + 1}/{len(recipe.stages)} {st.name}: "
                f"{'resuming' if resume else 'starting'} ({cfg.total_env_steps:,} env-steps)"
            )
            release_if_crowded()
            tr = Trainer(
                sdir,
                cfg,
                env_over,
                resume=resume,
                progress=progress,
                tensorboard=tensorboard,
                init_from=None if resume else prev_ckpt,
            )
            tr.run()
            if int(tr.state.env_steps[0]) < cfg.total_env_steps:
                raise Interrupted(
                    f"stage {st.name} stopped at {int(tr.state.env_steps[0]):,} env-steps; "
                    "run the same command to resume"
                )
        prev_ckpt = os.path.join(sdir, "checkpoint.npz")
    # validation: each stage's best periodic-test policy and the last stage's final policy, of the
    # stages in the validation preset's task mode
    cands = validation_candidates(recipe, run_dir)
    v = recipe.validation
    results = {}
    for c in cands:
        release_if_crowded()
        results[os.path.relpath(c, run_dir)] = r = validate(
            c, v["preset"], v["seed"], v["episodes"], progress, v.get("set")
        )
        log(
            f"[{recipe.name}] validation {os.path.relpath(c, run_dir)}: good landing {r['good_landing_pct']:.2f} % "
            f"(aim {r['good_landing_aim_pct']:.2f} %), fuel {r['fuel_kg_mean'] or float('nan'):.3f} kg"
        )
    from .outcome import GOOD_LANDING_KEY, criterion_of

    criterion = criterion_of(validation_config(recipe).task.target)
    crit = GOOD_LANDING_KEY[criterion] + "_pct"
    score = lambda k: (
        results[k][crit],  # noqa: E731
        -(results[k]["fuel_kg_mean"] if results[k]["fuel_kg_mean"] is not None else 1e9),
    )
    chosen = max(results, key=score)
    arrays, meta = ck.load_arrays(os.path.join(run_dir, chosen), kind="policy")
    meta = dict(
        meta,
        provenance={
            "recipe": recipe.name,
            "recipe_sha256": recipe.sha256,
            "recipe_source": recipe.source,
            "command": f"asteroid-gnc train --recipe {recipe.name if recipe.path == os.path.join(HERE, recipe.name + '.toml') else recipe.path} "
            f"--seed {seed} --run {run_dir}",
            "commit": started_at,
            "commit_at_selection": _commit(),
            "seed": seed,
            **(
                {"init_from": {"path": recipe.init_from, "sha256": _sha256_file(recipe.init_from)}}
                if recipe.init_from
                else {}
            ),
            "chosen": chosen,
            "selected_by": f"greedy validation, preset {v['preset']}"
            + (f" with {json.dumps(v['set'], sort_keys=True)}" if v.get("set") else "")
            + f", seed {v['seed']}, {v['episodes']} episodes "
            f"(criterion {criterion}, then lower mean fuel)",
            "validation": results,
        },
    )
    prefix = os.path.join(run_dir, "policy")
    ck.save_arrays(prefix + ".npz", arrays, meta)
    ck.atomic_write_bytes(prefix + ".json", (ck.dumps_strict(meta, indent=1, sort_keys=True) + "\n").encode())
    log(f"[{recipe.name}] wrote {prefix}.npz (chosen: {chosen})")
    return meta


def ship(prefix: str, name: str) -> list[str]:
    """Install the policy file ``prefix.npz`` (+ ``.json``) as the package's shipped policy ``name``
    (checked by loading it first); returns the written paths."""
    from .learning import checkpoint as ck
    from .policies.trained import read_policy, shipped_path

    read_policy(prefix + ".npz")
    arrays, meta = ck.load_arrays(prefix + ".npz", kind="policy")
    dest = shipped_path(name)[:-4]
    ck.save_arrays(dest + ".npz", arrays, meta)
    ck.atomic_write_bytes(dest + ".json", (ck.dumps_strict(meta, indent=1, sort_keys=True) + "\n").encode())
    return [dest + ".npz", dest + ".json"]
