"""Training sweeps: recipes x seeds, every run a :func:`.recipe.run_recipe` in its own folder, flown
in this process one after another or as Ray tasks (one per ``cpus_per_run`` cores, or per GPU), and
one table of what each run's validation chose.

A run is resumable as a recipe is: the same command continues every unfinished run from its last
checkpoint and does not train the finished ones again (their validation is recomputed, deterministically) (a run folder holds one recipe and seed; another recipe or
seed in it is refused). On Ray, a task whose worker dies is retried and resumes from the checkpoint
it had written. A run that fails is reported in its row (``status``) and does not stop the others.

A run's training depends on its device count (the batch is split across devices): a run on Ray
with ``cpus_per_run`` = 1 is ``asteroid-gnc train --recipe R --seed N`` run with one XLA host
device (``XLA_FLAGS=--xla_force_host_platform_device_count=1``), not the two the CLI makes; the
table's ``devices`` column says which.
"""

from __future__ import annotations

import os
import time

COLUMNS = (
    "recipe", "seed", "status", "criterion", "good_landing_pct", "good_landing_aim_pct", "fuel_kg_mean", "chosen",
    "validation", "devices", "wall_s", "run",
)  # fmt: skip


def train_one(recipe_path: str, seed: int, run_dir: str) -> dict:
    """Train (or resume) one recipe run to its policy file; returns the sweep table's row."""
    import jax

    from .recipe import load_recipe, run_recipe

    t0 = time.perf_counter()
    rec = load_recipe(recipe_path)
    row = {"recipe": rec.name, "seed": seed, "run": run_dir, "devices": jax.local_device_count()}
    try:
        meta = run_recipe(rec, run_dir, seed=seed, progress=False, log=lambda msg: None)
    except Exception as e:  # one failed run is reported in its row, the others go on
        return dict(row, status=f"failed: {type(e).__name__}: {e}", wall_s=time.perf_counter() - t0)
    prov = meta["provenance"]
    best = prov["validation"][prov["chosen"]]
    v = rec.validation
    return dict(
        row,
        status="done",
        criterion="aim" if "criterion aim" in prov["selected_by"] else "paper",
        good_landing_pct=best["good_landing_pct"],
        good_landing_aim_pct=best["good_landing_aim_pct"],
        fuel_kg_mean=best["fuel_kg_mean"],
        chosen=prov["chosen"],
        validation=f"{v['preset']} seed {v['seed']} x {v['episodes']}",
        wall_s=time.perf_counter() - t0,
    )


def plan_sweep(recipes: list[str], seeds: list[int], out_dir: str) -> list[tuple[str, int, str, str]]:
    """The sweep's runs, (recipe path, seed, run folder, recipe name), every recipe loaded and checked;
    ValueError (RecipeError for a bad recipe) when two runs would share a folder (a seed given twice,
    or two recipes of one name). Nothing is written."""
    from .recipe import load_recipe

    runs = []
    for r in recipes:
        rec = load_recipe(r)  # RecipeError now, not after hours
        for s in seeds:
            runs.append((rec.path, int(s), os.path.join(out_dir, f"{rec.name}-seed{s}"), rec.name))
    folders = [d for _, _, d, _ in runs]
    twice = sorted({os.path.basename(d) for d in folders if folders.count(d) > 1})
    if twice:
        raise ValueError(
            f"two runs of the sweep share a folder ({', '.join(twice)}): a seed given twice, or two recipes "
            "with the same name"
        )
    return runs


def run_sweep(
    recipes: list[str],
    seeds: list[int],
    out_dir: str,
    backend: str = "inprocess",
    address: str | None = None,
    cpus_per_run: int = 1,
    gpus_per_run: float = 0.0,
    log=print,
) -> list[dict]:
    """Train every (recipe, seed) in ``out_dir/<recipe>-seed<N>`` and return the table's rows, in
    order (recipes outer, seeds inner). Recipes are names or paths (:func:`.recipe.load_recipe`),
    all checked before anything trains (:func:`plan_sweep`)."""
    runs = plan_sweep(recipes, seeds, out_dir)
    os.makedirs(out_dir, exist_ok=True)
    if backend != "ray":
        rows = []
        for i, (p, s, d, _) in enumerate(runs):
            log(f"[{i + 1}/{len(runs)}] {os.path.basename(d)}: training")
            rows.append(train_one(p, s, d))
            log(f"[{i + 1}/{len(runs)}] {os.path.basename(d)}: {_brief(rows[-1])}")
        return rows
    from .distributed import MAX_RETRIES, ray_session

    with ray_session(address) as ray:
        nodes = [n["Resources"] for n in ray.nodes() if n.get("Alive")]
        if not any(r.get("CPU", 0) >= cpus_per_run and r.get("GPU", 0) >= gpus_per_run for r in nodes):
            raise ValueError(
                f"no Ray node has {cpus_per_run} CPUs and {gpus_per_run} GPUs for one run (nodes: "
                + "; ".join(f"{r.get('CPU', 0):g} CPUs, {r.get('GPU', 0):g} GPUs" for r in nodes)
                + "): the tasks could never start"
            )
        env_vars = {"JAX_ENABLE_X64": "0"}
        if gpus_per_run:  # runs may share a GPU: each allocates what it needs, not 75 % of it
            env_vars["XLA_PYTHON_CLIENT_PREALLOCATE"] = "false"
        else:
            env_vars["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={cpus_per_run}"
        task = ray.remote(train_one).options(
            num_cpus=cpus_per_run,
            num_gpus=gpus_per_run,
            max_retries=MAX_RETRIES,
            runtime_env={"env_vars": env_vars},
            name="asteroid_gnc.train_one",
        )
        refs = {task.remote(p, s, os.path.abspath(d)): i for i, (p, s, d, _) in enumerate(runs)}
        rows: list[dict | None] = [None] * len(runs)
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                i = refs[ref]
                try:
                    rows[i] = ray.get(ref)
                except Exception as e:  # the task could not run (worker lost past its retries, ...)
                    _, s, d, name = runs[i]
                    rows[i] = {"recipe": name, "seed": s, "run": d, "status": f"failed: {e}"}
                log(
                    f"[{sum(r is not None for r in rows)}/{len(runs)}] {os.path.basename(runs[i][2])}: {_brief(rows[i])}"
                )
        return rows


def _brief(row: dict) -> str:
    if row.get("status") != "done":
        return row.get("status", "?")
    fuel = row["fuel_kg_mean"]
    return (
        f"validation {row['good_landing_pct']:.2f} % paper, {row['good_landing_aim_pct']:.2f} % aim, "
        f"fuel {'n/a' if fuel is None else f'{fuel:.3f}'} kg ({row['chosen']})"
    )


def write_sweep_tables(rows: list[dict], out_dir: str) -> tuple[str, str]:
    """``OUT/sweep.csv`` and ``OUT/sweep.md`` (one row per run; mean and spread per recipe)."""
    import csv
    import io

    import numpy as np

    from .learning.checkpoint import atomic_write_bytes

    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=COLUMNS)
    w.writeheader()
    for r in rows:
        w.writerow({k: r.get(k, "") for k in COLUMNS})
    csv_path = os.path.join(out_dir, "sweep.csv")
    atomic_write_bytes(csv_path, buf.getvalue().encode())
    f = lambda x, p=2: "n/a" if x is None or x == "" or x != x else f"{x:.{p}f}"  # noqa: E731
    lines = [
        "| recipe | seed | status | validation (greedy) | criterion | good landing % (paper) | good landing % (aim) "
        "| fuel kg | chosen | devices |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['recipe']} | {r['seed']} | {r.get('status')} | {r.get('validation', '')} | {r.get('criterion', '')} "
            f"| {f(r.get('good_landing_pct'))} | {f(r.get('good_landing_aim_pct'))} | {f(r.get('fuel_kg_mean'), 3)} "
            f"| {r.get('chosen', '')} | {r.get('devices', '')} |"
        )
    lines += ["", "| recipe | runs done | good landing % (paper) mean [min, max] | good landing % (aim) mean [min, max] |",
              "|---|---|---|---|"]  # fmt: skip
    for name in dict.fromkeys(r["recipe"] for r in rows):
        done = [r for r in rows if r["recipe"] == name and r.get("status") == "done"]
        if not done:
            lines.append(f"| {name} | 0 | n/a | n/a |")
            continue
        cols = []
        for k in ("good_landing_pct", "good_landing_aim_pct"):
            x = np.asarray([r[k] for r in done], float)
            cols.append(f"{x.mean():.2f} [{x.min():.2f}, {x.max():.2f}]")
        lines.append(f"| {name} | {len(done)} | {cols[0]} | {cols[1]} |")
    md_path = os.path.join(out_dir, "sweep.md")
    atomic_write_bytes(md_path, ("\n".join(lines) + "\n").encode())
    return csv_path, md_path
