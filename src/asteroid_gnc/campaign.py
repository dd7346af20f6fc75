"""Monte Carlo campaigns: a grid of config overrides x policies, every cell a Monte Carlo flown
through one backend (in-process or Ray), resumable cell by cell, tabulated (CSV + Markdown) with a
heat map of good landing over the grid.

A campaign (TOML, ``src/asteroid_gnc/campaigns/<name>.toml`` or any path) is either a grid, the
product of its axes (first axis: heat-map rows, second: columns, one panel per policy)::

    title = "Sensitivity: spin rate x centre-of-mass offset"
    preset = "paper"
    episodes = 5000
    seed = 0
    dtype = "float64"
    act = "greedy"                 # trained policies: greedy or sample
    policies = ["compact"]
    [[axis]]
    field = "asteroid.spin_rate_range_rads"
    values = [[1e-6, 5e-4], [1e-6, 1e-3]]
    labels = ["5e-4", "1e-3"]      # optional, one per value
    [[axis]]
    field = "spacecraft.com_offset_max_m"
    values = [0.05, 0.1, 0.2]

or a list of named cases (heat-map rows; columns: the policies)::

    [[case]]
    name = "sensor biases 0.1"
    preset = "paper"               # optional, default the campaign's
    set = { "sensors.range_bias_max" = 0.1, "sensors.angle_bias_max" = 0.1 }
    policies = ["compact"]         # optional: the policies that fly this case (default the campaign's)
    act = "sample"                 # optional, default the campaign's

A campaign whose every case names its policies needs no top-level ``policies``. The same campaign can
be given as a dict (the TOML's tables as dicts, :func:`campaign_from_dict`): the reports of
``asteroid-gnc reproduce`` (:mod:`.reports`) are campaigns written that way.

Every cell's config is built and checked when the file is loaded, before anything flies. A cell's
summary is written to ``OUT/cells/<key>.json`` (atomically) as soon as it is done; ``key`` hashes
what decides its episodes (policy and its file's contents, shipped policies included, act, preset,
overrides, episodes, seed, dtype, block, the package version), so a rerun of the same command skips
the cells already flown and a changed cell is flown again. A change of the simulator within one
package version is not seen: give such a campaign a fresh ``--out``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import os
import tomllib

HERE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "campaigns")
_TOP = {
    "title", "description", "preset", "episodes", "seed", "dtype", "act", "policies", "axis", "case", "metric",
    "thrust_feasibility",
}  # fmt: skip
#: what a heat map may show (a key of :func:`.evaluation.summarize`)
METRICS = ("good_landing_pct", "good_landing_aim_pct", "good_landing_aim_of_feasible_pct",
           "good_landing_aim_of_thrust_feasible_pct")  # fmt: skip
_AXIS = {"field", "values", "labels"}
_CASE = {"name", "preset", "set", "policies", "act"}


class CampaignError(ValueError):
    """A campaign file that cannot be run (the message names the file and the entry)."""


@dataclasses.dataclass(frozen=True)
class Cell:
    """One Monte Carlo of a campaign: ``policy`` flown on ``preset`` with ``overrides``; ``row`` and
    ``col`` place it in the heat map (axis labels or case name and policy)."""

    row: str
    col: str
    policy: str
    preset: str
    overrides: tuple  # ((qualified field, value), ...), in file order
    act: str = "sample"  # trained policies: greedy or sample

    def label(self) -> str:
        return f"{self.policy} | {self.row}" + (f" | {self.col}" if self.col != self.policy else "")


@dataclasses.dataclass(frozen=True)
class Campaign:
    title: str
    episodes: int
    seed: int
    dtype: str
    act: str  # the campaign's default (a case may fly another: Cell.act)
    policies: tuple
    cells: tuple
    row_name: str  # heat-map row axis (field name, or "case")
    col_name: str  # heat-map column axis (field name, or "policy")
    rows: tuple
    cols: tuple
    path: str
    metric: str = "good_landing_pct"  # the heat map's metric (:data:`METRICS`)
    thrust_feasibility: bool = False  # also run :func:`.approach.thrust_feasibility` on every cell


def campaign_names() -> list[str]:
    """Campaign files shipped in the package."""
    return sorted(f[:-5] for f in os.listdir(HERE) if f.endswith(".toml")) if os.path.isdir(HERE) else []


def _label(v) -> str:
    if isinstance(v, list | tuple):
        return "(" + ", ".join(_label(x) for x in v) + ")"
    return f"{v:g}" if isinstance(v, float) else str(v)


def _freeze(v):
    """TOML arrays as tuples (hashable, and what the config's range fields hold)."""
    return tuple(_freeze(x) for x in v) if isinstance(v, list) else v


def _int(path, key, v, lo, hi=None):
    if not isinstance(v, int) or isinstance(v, bool) or v < lo or (hi is not None and v > hi):
        raise CampaignError(f"{path}: {key} = {v!r}: expected an integer >= {lo}" + (f" and <= {hi:,}" if hi else ""))
    return v


def _typed(path: str, key: str, v, kind: type, what: str):
    """``v`` when it is a ``kind`` (bools are not numbers); CampaignError naming the file, the key and
    what is allowed otherwise."""
    if not isinstance(v, kind) or (isinstance(v, bool) and kind is not bool):
        raise CampaignError(f"{path}: {key} = {v!r}: expected {what}")
    return v


def _tables(path: str, key: str, v) -> list:
    """An array of tables ([[key]] entries)."""
    if not (isinstance(v, list) and v and all(isinstance(t, dict) for t in v)):
        raise CampaignError(f"{path}: {key} = {v!r}: expected [[{key}]] entries (an array of tables)")
    return v


def load_campaign(name_or_path: str, episodes: int | None = None) -> Campaign:
    """Read and check a campaign: a shipped name (:func:`campaign_names`) or a path to a TOML file.
    ``episodes`` replaces the file's episode count. Every cell's config and policy are checked here."""
    from .recipe import find_toml

    path = find_toml(name_or_path, HERE, "campaign", campaign_names(), CampaignError)
    with open(path, "rb") as f:
        try:
            d = tomllib.load(f)
        except tomllib.TOMLDecodeError as e:
            raise CampaignError(f"{path}: not valid TOML: {e}") from None
    return campaign_from_dict(d, path, episodes)


def campaign_from_dict(d: dict, path: str, episodes: int | None = None) -> Campaign:
    """Check a campaign given as a dict (the TOML file's keys and tables); ``path`` names it in messages
    (and in its table, when it is a file). ``episodes`` replaces its episode count."""
    from .config import make_config
    from .overrides import qualified_name
    from .policies import flight_config

    unknown = set(d) - _TOP
    if unknown:
        raise CampaignError(f"{path}: unknown keys {', '.join(sorted(unknown))}; allowed: {', '.join(sorted(_TOP))}")
    if ("axis" in d) == ("case" in d):
        raise CampaignError(f"{path}: give either [[axis]] entries (a grid) or [[case]] entries, not both or neither")
    from .cli import EPISODES_MAX, SEED_MAX  # the command line's own caps

    for k in ("title", "description"):
        if k in d:
            _typed(path, k, d[k], str, "a string")
    preset = _typed(path, "preset", d.get("preset", "paper"), str, "a preset name (a string)")
    try:
        make_config(preset)
    except ValueError as e:
        raise CampaignError(f"{path}: {e}") from None
    n = _int(path, "episodes", d.get("episodes", 1000) if episodes is None else episodes, 1, EPISODES_MAX)
    seed = _int(path, "seed", d.get("seed", 0), 0, SEED_MAX)
    dtype = d.get("dtype", "float64")
    if dtype not in ("float32", "float64"):
        raise CampaignError(f"{path}: dtype = {dtype!r}: allowed float32, float64")
    act = d.get("act", "sample")
    if act not in ("greedy", "sample"):
        raise CampaignError(f"{path}: act = {act!r}: allowed greedy, sample")

    def policy_list(v, where):
        if not (isinstance(v, list) and v and all(isinstance(p, str) for p in v)):
            raise CampaignError(f"{path}: {where} = {v!r}: expected a non-empty list of policy names")
        twice = sorted({p for p in v if v.count(p) > 1})
        if twice:
            raise CampaignError(f"{path}: {where}: {', '.join(twice)} given twice")
        return v

    own = (
        "case" in d and isinstance(d["case"], list) and all(isinstance(t, dict) and "policies" in t for t in d["case"])
    )
    policies = policy_list(d.get("policies"), "policies") if "policies" in d or not own else []

    def qualified(key, where):
        try:
            return qualified_name(key)
        except ValueError as e:
            raise CampaignError(f"{path}: {where}: {e}") from None

    groups = []  # (row label, column label or None, preset, overrides, policies, act)
    if "axis" in d:
        axes = _tables(path, "axis", d["axis"])
        if not 1 <= len(axes) <= 2:
            raise CampaignError(f"{path}: a grid has one or two [[axis]] entries, got {len(axes)}")
        parsed = []
        for i, ax in enumerate(axes):
            unknown = set(ax) - _AXIS
            if unknown:
                raise CampaignError(
                    f"{path}: axis {i + 1}: unknown keys {', '.join(sorted(unknown))}; allowed: field, values, labels"
                )
            if "field" not in ax or "values" not in ax:
                raise CampaignError(f"{path}: axis {i + 1}: needs 'field' and 'values' (optional 'labels')")
            vals = ax["values"]
            if not (isinstance(vals, list) and vals):
                raise CampaignError(f"{path}: axis {i + 1}: values must be a non-empty list")
            labels = ax.get("labels", [_label(v) for v in vals])
            if not (isinstance(labels, list) and len(labels) == len(vals)) or not all(
                isinstance(x, (str, int, float)) for x in labels
            ):
                raise CampaignError(f"{path}: axis {i + 1}: labels must be a list of strings as long as values")
            labels = [str(x) for x in labels]
            if len(set(labels)) != len(labels):
                raise CampaignError(f"{path}: axis {i + 1}: labels must be distinct, got {labels} (give 'labels')")
            field = _typed(path, f"axis {i + 1}: field", ax["field"], str, "a config field name (a string)")
            parsed.append((qualified(field, f"axis {i + 1}"), vals, labels))
        if len(parsed) == 2 and parsed[0][0] == parsed[1][0]:
            raise CampaignError(f"{path}: both axes vary {parsed[0][0]}: give each axis its own field")
        row_name = parsed[0][0]
        col_name = parsed[1][0] if len(parsed) == 2 else "policy"
        rows = tuple(parsed[0][2])
        cols = tuple(parsed[1][2]) if len(parsed) == 2 else tuple(policies)
        for combo in itertools.product(*[list(zip(p[1], p[2])) for p in parsed]):
            over = tuple((p[0], _freeze(v)) for p, (v, _) in zip(parsed, combo))
            groups.append((combo[0][1], combo[1][1] if len(combo) == 2 else None, preset, over, policies, act))
    else:
        cases = _tables(path, "case", d["case"])
        for i, c in enumerate(cases):
            unknown = set(c) - _CASE
            if unknown:
                raise CampaignError(
                    f"{path}: case {i + 1}: unknown keys {', '.join(sorted(unknown))}; allowed: "
                    + ", ".join(sorted(_CASE))
                )
            if "name" not in c:
                raise CampaignError(f"{path}: case {i + 1}: needs 'name' (optional 'preset', 'set', 'policies', 'act')")
            name = _typed(path, f"case {i + 1}: name", c["name"], str, "a string")
            pre = _typed(path, f"case {name!r}: preset", c.get("preset", preset), str, "a preset name (a string)")
            sets = _typed(path, f"case {name!r}: set", c.get("set", {}), dict, "a table of field = value")
            over = tuple((qualified(k, f"case {name!r}"), _freeze(v)) for k, v in sets.items())
            keys = [k for k, _ in over]
            if len(set(keys)) != len(keys):
                raise CampaignError(f"{path}: case {name!r}: set names one field twice ({', '.join(keys)})")
            pols = policy_list(c["policies"], f"case {name!r}: policies") if "policies" in c else policies
            cact = c.get("act", act)
            if cact not in ("greedy", "sample"):
                raise CampaignError(f"{path}: case {name!r}: act = {cact!r}: allowed greedy, sample")
            groups.append((name, None, pre, over, pols, cact))
        row_name, col_name = "case", "policy"
        rows = tuple(g[0] for g in groups)
        cols = tuple(dict.fromkeys([*policies, *(p for g in groups for p in g[4])]))  # first appearance order
        if len(set(rows)) != len(rows):
            raise CampaignError(f"{path}: case names must be distinct")
    for _, _, _, over, _, _ in groups:
        if any(k == "sim.dtype" for k, _ in over):
            raise CampaignError(f"{path}: sim.dtype is the campaign's own 'dtype', not an override")
    cells = []
    for row, col, pre, over, pols, cact in groups:
        for pol in pols:
            cell = Cell(row, col if col is not None else pol, pol, pre, over, cact)
            try:
                flight_config(pol, pre, {**dict(over), "sim.dtype": dtype})
                _check_policy(pol)
            except ValueError as e:
                raise CampaignError(f"{path}: cell {cell.label()}: {e}") from None
            cells.append(cell)
    title = str(d.get("title", os.path.basename(path)[:-5]))
    metric = d.get("metric", "good_landing_pct")
    if metric not in METRICS:
        raise CampaignError(f"{path}: metric = {metric!r}: allowed {', '.join(METRICS)}")
    thrust = d.get("thrust_feasibility", False)
    if not isinstance(thrust, bool):
        raise CampaignError(f"{path}: thrust_feasibility = {thrust!r}: expected true or false")
    if metric == "good_landing_aim_of_thrust_feasible_pct" and not thrust:
        raise CampaignError(f"{path}: metric = {metric!r} needs thrust_feasibility = true")
    pols = cols if row_name == "case" else tuple(policies)  # every policy a case flies
    return Campaign(
        title, n, seed, dtype, act, pols, tuple(cells), row_name, col_name, rows, cols, path, metric, thrust
    )


def _check_policy(name: str) -> None:
    from .policies import REGISTRY, policy_file
    from .policies.trained import shipped_names

    if name in REGISTRY or name in shipped_names():
        return
    path = policy_file(name)
    if path is None:
        raise ValueError(
            f"unknown policy {name!r} (a registered or shipped name, a .npz, a file.py[:factory] or sb3:MODEL.zip)"
        )
    if not os.path.isfile(path):
        raise ValueError(f"policy file {path!r} does not exist")


def cell_key(c: Campaign, cell: Cell, block: int | None) -> str:
    """What decides a cell's episodes, hashed: a stored cell with this key is that cell's result."""
    from . import __version__
    from .policies import policy_file
    from .policies.trained import shipped_names, shipped_path

    pol = cell.policy
    digest, path = None, policy_file(pol)
    if path is None and pol in shipped_names():
        path = shipped_path(pol)  # a re-shipped policy of the same name is another policy
    if path is not None and os.path.isfile(path):
        with open(path, "rb") as f:
            digest = hashlib.sha256(f.read()).hexdigest()
    doc = {
        "version": __version__,
        "policy": pol,
        "policy_sha256": digest,
        "act": cell.act,
        "preset": cell.preset,
        "overrides": [[k, v] for k, v in cell.overrides],
        "episodes": c.episodes,
        "seed": c.seed,
        "dtype": c.dtype,
        "block": block,
        **({"thrust_feasibility": True} if c.thrust_feasibility else {}),
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def run_campaign(
    c: Campaign,
    out_dir: str,
    backend: str = "inprocess",
    address: str | None = None,
    block: int | None = None,
    workers: int | None = None,
    progress: bool = True,
    log=print,
) -> list[dict]:
    """Fly every cell not yet stored in ``out_dir/cells``; returns one record per cell (file order):
    the cell, its summary (:func:`.evaluation.summarize`), whether it was flown now and the stored
    document (``doc``: also env-steps, mean return over every episode, wall time, backend)."""
    if backend == "ray":  # one Ray for every cell: its workers (JAX imported) serve them all
        from .distributed import ray_session

        with ray_session(address, workers):
            return _run_cells(c, out_dir, backend, address, block, workers, progress, log)
    return _run_cells(c, out_dir, backend, address, block, workers, progress, log)


def _stored_cell(path: str, label: str, log) -> dict | None:
    """The stored summary of a cell flown before, or None (to fly it): a missing file; or one that is
    empty, not JSON, not a cell summary, or not a regular file, each reported by name (an entry that
    is not a file is removed so that the new summary can take its place)."""
    if not os.path.lexists(path):
        return None
    name = os.path.join("cells", os.path.basename(path))
    if not os.path.isfile(path):
        if os.path.isdir(path) and not os.path.islink(path):
            try:
                os.rmdir(path)
            except OSError:
                raise CampaignError(f"{path}: a folder where a cell summary goes; remove it") from None
        else:
            os.unlink(path)
        log(f"{label}: {name} was not a file: removed, flown again")
        return None
    try:
        with open(path, "rb") as f:
            doc = json.loads(f.read().decode())
        glp = doc["summary"]["good_landing_pct"]
        if not isinstance(doc["summary"], dict) or not (glp is None or isinstance(glp, (int, float))):
            raise TypeError("summary")
    except (ValueError, KeyError, TypeError) as e:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        log(f"{label}: {name} is corrupt ({type(e).__name__}: {e}): flown again")
        return None
    log(f"{label}: stored ({float('nan') if glp is None else glp:.2f} %)")
    return doc


def _run_cells(c, out_dir, backend, address, block, workers, progress, log) -> list[dict]:
    from .compiled import release_if_crowded
    from .env import Env
    from .evaluation import monte_carlo, summarize
    from .learning.checkpoint import atomic_write_bytes, dumps_strict
    from .policies import flight_config, make_policy

    cells_dir = os.path.join(out_dir, "cells")
    if os.path.lexists(cells_dir) and not os.path.isdir(cells_dir):
        raise CampaignError(f"{cells_dir}: exists and is not a folder (the stored cells go there)")
    os.makedirs(cells_dir, exist_ok=True)
    records = []
    for i, cell in enumerate(c.cells):
        key = cell_key(c, cell, block)
        path = os.path.join(cells_dir, f"{key}.json")
        doc = _stored_cell(path, f"[{i + 1}/{len(c.cells)}] {cell.label()}", log)
        if doc is not None:
            records.append({"cell": cell, "summary": doc["summary"], "flown": False, "doc": doc})
            continue
        cfg = flight_config(cell.policy, cell.preset, {**dict(cell.overrides), "sim.dtype": c.dtype})
        label = f"[{i + 1}/{len(c.cells)}] {cell.label()}"[:60]
        if backend == "ray":
            from .distributed import monte_carlo_ray

            res = monte_carlo_ray(
                cfg, cell.policy, c.episodes, c.seed, cell.act, block, address, progress=progress, label=label,
                num_cpus=workers,
            )  # fmt: skip
        else:
            release_if_crowded()  # a campaign of many cells compiles many programs (compiled.py)
            env = Env(cfg)
            res = monte_carlo(env, make_policy(cell.policy, env, mode=cell.act), c.episodes, c.seed, progress=progress,
                              label=label, block=block)  # fmt: skip
        tf = None
        if c.thrust_feasibility:
            from .approach import thrust_feasibility

            tf = thrust_feasibility(Env(cfg), c.episodes, c.seed).feasible
        s = summarize(res, thrust_feasible=tf)
        doc = {
            "cell": dataclasses.asdict(cell),
            "act": cell.act,
            "episodes": c.episodes,
            "seed": c.seed,
            "dtype": c.dtype,
            "block": block,
            "backend": backend,
            "wall_s": res["wall_s"],
            "env_steps": res["env_steps"],
            "return_mean": float(res["return"].mean()),  # over every episode, landed or not
            "summary": s,
        }
        atomic_write_bytes(path, (dumps_strict(doc, indent=2) + "\n").encode())
        log(f"{label}: {s['good_landing_pct']:.2f} % paper, {s['good_landing_aim_pct']:.2f} % aim, "
            f"{res['wall_s']:.1f} s")  # fmt: skip
        records.append({"cell": cell, "summary": s, "flown": True, "doc": doc})
    return records


COLUMNS = (
    "row", "col", "policy", "act", "preset", "overrides", "episodes", "good_landing_pct", "ci95_lo", "ci95_hi",
    "good_landing_aim_pct", "aim_ci95_lo", "aim_ci95_hi", "position_cm_mean", "position_cm_max", "speed_cms_mean",
    "speed_cms_max", "fuel_kg_mean", "arrival_angle_deg_mean", "floor_feasible_pct",
    "good_landing_aim_of_feasible_pct", "feasible_ci95_lo", "feasible_ci95_hi", "thrust_feasible_pct",
    "good_landing_aim_of_thrust_feasible_pct", "failures",
)  # fmt: skip


def _num(x) -> float:
    """A statistic as a float: NaN where there is none (stored cells hold null for NaN)."""
    return float("nan") if x is None else float(x)


def _policy_shown(name: str) -> str:
    """A policy as a table names it: a policy file by its path relative to the working folder."""
    from .policies import policy_file

    path = policy_file(name)
    return name if path is None else name.replace(path, _shown(path))


def _table_rows(c: Campaign, records: list[dict]) -> list[dict]:
    rows = []
    for r in records:
        s, cell = r["summary"], r["cell"]
        virtual = "floor_feasible_pct" in s
        fails = s.get("failures_aim" if virtual else "failures_paper")
        if fails is None:  # a cell stored before failures were named: the termination causes
            fails = {k: v for k, v in s["causes"].items() if k != "landed"}
        ci = s.get("good_landing_aim_of_feasible_ci95", [None, None])
        policy = _policy_shown(cell.policy)
        rows.append(
            {
                "row": cell.row,
                "col": policy if cell.col == cell.policy else cell.col,
                "policy": policy,
                "act": cell.act,
                "preset": cell.preset,
                "overrides": "; ".join(f"{k}={_label(v)}" for k, v in cell.overrides),
                "episodes": s["episodes"],
                "good_landing_pct": s["good_landing_pct"],
                "ci95_lo": s["good_landing_ci95"][0],
                "ci95_hi": s["good_landing_ci95"][1],
                "good_landing_aim_pct": s["good_landing_aim_pct"],
                "aim_ci95_lo": s["good_landing_aim_ci95"][0],
                "aim_ci95_hi": s["good_landing_aim_ci95"][1],
                "position_cm_mean": _num(s["terminal_position_cm"]["mean"]),
                "position_cm_max": _num(s["terminal_position_cm"]["max"]),
                "speed_cms_mean": _num(s["terminal_velocity_cms"]["mean"]),
                "speed_cms_max": _num(s["terminal_velocity_cms"]["max"]),
                "fuel_kg_mean": _num(s["fuel_kg"]["mean"]),
                "arrival_angle_deg_mean": _num(s.get("arrival_angle_deg", {}).get("mean")),
                "floor_feasible_pct": _num(s.get("floor_feasible_pct")),
                "good_landing_aim_of_feasible_pct": _num(s.get("good_landing_aim_of_feasible_pct")),
                "feasible_ci95_lo": _num(ci[0]),
                "feasible_ci95_hi": _num(ci[1]),
                "thrust_feasible_pct": _num(s.get("thrust_feasible_pct")),
                "good_landing_aim_of_thrust_feasible_pct": _num(s.get("good_landing_aim_of_thrust_feasible_pct")),
                "failures": ", ".join(f"{k} {v}" for k, v in fails.items()) or "none",
            }
        )
    return rows


def _shown(path: str) -> str:
    if os.path.dirname(os.path.abspath(path)) == HERE:
        return f"src/asteroid_gnc/campaigns/{os.path.basename(path)}"
    rel = os.path.relpath(path)
    return path if rel.startswith("..") else rel


def one_act(c: Campaign) -> str | None:
    """The act every cell flies with, or None when the cases differ."""
    acts = {cell.act for cell in c.cells}
    return acts.pop() if len(acts) == 1 else None


def markdown_table(c: Campaign, records: list[dict], notes: bool = True) -> str:
    """The campaign's results as one Markdown table, a row per cell: good landing by both criteria with
    95 % Wilson intervals, the navigation-floor columns where a cell flies a virtual seeker, the thrust
    feasibility where the campaign asks for it, position, speed, fuel and the failures by cause; with
    ``notes``, the lines that define the columns after it. Every results table is written by this
    function (the campaign command's table.md, the reports of ``asteroid-gnc reproduce``)."""
    rows = _table_rows(c, records)
    f = lambda x: "n/a" if x is None or x != x else f"{x:.1f}"  # noqa: E731
    f2 = lambda x: "n/a" if x is None or x != x else f"{x:.2f}"  # noqa: E731
    act = one_act(c)
    head = [c.row_name] + ([c.col_name] if c.col_name != "policy" else []) + ["policy"] + ([] if act else ["act"])
    floor = any(r["floor_feasible_pct"] == r["floor_feasible_pct"] for r in rows)  # a virtual-seeker cell
    extra = (["navigation floor < 1 m %", "good landing % (aim) of feasible [95 % CI]"] if floor else []) + (
        ["thrust-feasible %", "good landing % (aim) of floor- and thrust-feasible"] if c.thrust_feasibility else []
    )
    lines = [
        "| "
        + " | ".join(head)
        + " | good landing % (paper) [95 % CI] | good landing % (aim) [95 % CI] | "
        + "".join(f"{e} | " for e in extra)
        + "position cm mean / max | speed cm/s mean / max | fuel kg | failures |",
        "|" + "---|" * (len(head) + 6 + len(extra)),
    ]
    for r in rows:
        keys = [r["row"]] + ([r["col"]] if c.col_name != "policy" else []) + [f"`{r['policy']}`"]
        keys += [] if act else [r["act"]]
        cols = []
        if floor:
            cols += [
                f2(r["floor_feasible_pct"]),
                f"{f2(r['good_landing_aim_of_feasible_pct'])} [{f2(r['feasible_ci95_lo'])}, {f2(r['feasible_ci95_hi'])}]",
            ]
        if c.thrust_feasibility:
            cols += [f2(r["thrust_feasible_pct"]), f2(r["good_landing_aim_of_thrust_feasible_pct"])]
        lines.append(
            "| " + " | ".join(keys) + " | "
            f"{r['good_landing_pct']:.2f} [{r['ci95_lo']:.2f}, {r['ci95_hi']:.2f}] | "
            f"{r['good_landing_aim_pct']:.2f} [{r['aim_ci95_lo']:.2f}, {r['aim_ci95_hi']:.2f}] | "
            + "".join(f"{x} | " for x in cols)
            + f"{f(r['position_cm_mean'])} / {f(r['position_cm_max'])} | {f(r['speed_cms_mean'])} / "
            f"{f(r['speed_cms_max'])} | {f2(r['fuel_kg_mean'])} | "
            f"{r['failures']} |"
        )
    if notes:
        lines += ["", table_notes(floor, c.thrust_feasibility)]
    return "\n".join(lines)


def table_notes(floor: bool = False, thrust: bool = False) -> str:
    """What the columns of :func:`markdown_table` mean (``floor``, ``thrust``: its optional columns)."""
    lines = [
        "Good landing: paper = | |r - r_site| - d | < 1 m (Table 8), aim = within 1 m of the point d above "
        "the site; both: landed without surface contact, speed < 10 cm/s, every rate < 25 mrad/s. act: "
        "greedy = a thruster fires where its network output > 0 (the paper's test), sample = thrusters drawn "
        "from the distribution the policy was trained with."
    ]
    if floor:
        lines.append(
            "Feasible: the episode's navigation floor (the miss its LIDAR range bias and uploaded attitude error "
            "put under any policy, `approach.navigation_floor`) is under the 1 m position limit; a site-mode "
            "cell has no such column (n/a)."
        )
    if thrust:
        lines.append(
            "Thrust-feasible: the failed thruster set can fly the kinematic approach and hold on the target "
            "as the asteroid turns (`approach.thrust_feasibility`)."
        )
    lines.append(
        "Failures (by the criterion of the policy's task mode, each episode once): its termination cause "
        "when it did not land (contact, rate_limit = a body rate over 0.1 rad/s, field_of_regard, "
        "range_divergence, numerical, time_limit), else the first landing limit it broke (landed_rate, "
        "landed_speed, position)."
    )
    return "\n".join(lines)


def table_csv(c: Campaign, records: list[dict]) -> str:
    """The campaign's results as CSV: every column of :data:`COLUMNS`, full precision."""
    import csv
    import io

    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=COLUMNS)
    w.writeheader()
    w.writerows(_table_rows(c, records))
    return buf.getvalue()


def write_tables(c: Campaign, records: list[dict], out_dir: str) -> tuple[str, str]:
    """``OUT/table.csv`` (every column, full precision) and ``OUT/table.md``; returns their paths."""
    from .learning.checkpoint import atomic_write_bytes

    csv_path = os.path.join(out_dir, "table.csv")
    atomic_write_bytes(csv_path, table_csv(c, records).encode())
    act = one_act(c)
    head = (
        f"# {c.title}\n\n{c.episodes} episodes per cell, seed {c.seed}, {c.dtype}, "
        f"act={act or 'per case'}; campaign file `{_shown(c.path)}`.\n\n"
    )
    md_path = os.path.join(out_dir, "table.md")
    atomic_write_bytes(md_path, (head + markdown_table(c, records) + "\n").encode())
    return csv_path, md_path


def plot_heatmap(c: Campaign, records: list[dict], path: str) -> str:
    """Good landing (the campaign's ``metric``, default criterion paper) over the grid, one panel per policy for a two-axis grid (rows:
    first axis, columns: second), else one panel (rows: cases or axis values, columns: policies)."""
    import numpy as np

    from .figures import pyplot, write_png

    plt = pyplot()
    panels = list(c.policies) if c.col_name != "policy" else [None]
    width = 2.8 + 1.5 * len(c.cols) * len(panels) + 0.08 * max(len(r) for r in c.rows)
    fig, axs = plt.subplots(
        1, len(panels), figsize=(width, 2.0 + 0.5 * len(c.rows)), squeeze=False, layout="constrained"
    )
    val = lambda r: _num(r["summary"].get(c.metric))  # noqa: E731
    lowest = min((val(r) for r in records if val(r) == val(r)), default=100.0)
    vmin = min(90.0, lowest)  # one colour scale for every panel (the colorbar's)
    for ax, pol in zip(axs[0], panels):
        grid = np.full((len(c.rows), len(c.cols)), np.nan)
        for r in records:
            cell = r["cell"]
            if pol is None or cell.policy == pol:
                grid[c.rows.index(cell.row), c.cols.index(cell.col)] = val(r)
        im = ax.imshow(grid, cmap="viridis", vmin=vmin, vmax=100.0, aspect="auto")
        for (i, j), v in np.ndenumerate(grid):
            if v == v:
                ax.text(j, i, f"{v:.1f}", ha="center", va="center", color="w" if v < 97 else "k", fontsize=8)
        ax.set_xticks(range(len(c.cols)), c.cols, rotation=30, ha="right", fontsize=8)
        ax.set_yticks(range(len(c.rows)), c.rows, fontsize=8)
        ax.set_xlabel(c.col_name)
        ax.set_ylabel(c.row_name)
        if pol is not None:
            ax.set_title(pol, fontsize=9)
    label = {
        "good_landing_pct": "good landing % (paper)",
        "good_landing_aim_pct": "good landing % (aim)",
        "good_landing_aim_of_feasible_pct": "good landing % (aim) of feasible",
        "good_landing_aim_of_thrust_feasible_pct": "good landing % (aim) of feasible",
    }[c.metric]
    fig.colorbar(im, ax=axs[0].tolist(), label=label, shrink=0.8)
    fig.suptitle(c.title, fontsize=10)
    try:
        write_png(fig, path, 90)
    finally:
        plt.close(fig)
    return path
