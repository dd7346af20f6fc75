"""The main job, ``asteroid-gnc demo`` (what ``./scripts/run.sh`` runs).

Two shipped policies fly the same held-out episodes, each in its own task mode and greedily (a
thruster fires where its network output > 0, the paper's test), and each is judged by both landing
criteria:

- ``aim``: the policy that flies to the paper's stated goal, to come to rest within 1 m of the point
  d = 10 m above the site (task mode ``aim_point``: the concept of operations' virtual seeker, preset
  ``aim-point``);
- ``compact``: the paper's own experiment, homing on the beacon at the site (task mode ``site``,
  preset ``paper``), printed beside the paper's Table 8.

Figures of the first policy go to ``reports/demo/`` (a sample trajectory like the paper's Fig. 6, a
3-D view of the asteroid with eight approaches, histograms, a GIF of one episode), and
``reports/demo/README.md`` carries the tables.
"""

from __future__ import annotations

import os
import shlex
import time

#: (policy, preset, what it is for): the policies the demo flies, in order; the first one's figures
DEMO_POLICIES = (
    ("aim", "aim-point", "the paper's stated goal: rest within 1 m of the point 10 m above the site"),
    ("compact", "paper", "the paper's experiment: home on the beacon, stop 10 m from it (Table 8)"),
)

HEADER = (
    "| policy | task mode (preset) | for | good landing % (paper) [95 % CI] | good landing % (aim) [95 % CI] "
    "| contact | fuel kg mean |\n|---|---|---|---|---|---|---|"
)


def _pct(s: dict, key: str) -> str:
    lo, hi = s[f"{key}_ci95"]
    return f"{s[f'{key}_pct']:.2f} [{lo:.2f}, {hi:.2f}]"


def summary_row(policy: str, mode: str, preset: str, purpose: str, s: dict) -> str:
    """One row of :data:`HEADER` from a :func:`.evaluation.summarize` summary."""
    contact = s["causes"].get("contact", 0)
    fuel = "n/a" if s["fuel_kg"]["n"] == 0 else f"{s['fuel_kg']['mean']:.2f}"
    return (
        f"| `{policy}` | {mode} (`{preset}`) | {purpose} | {_pct(s, 'good_landing')} | "
        f"{_pct(s, 'good_landing_aim')} | {contact} | {fuel} |"
    )


def fly(policy: str, preset: str, episodes: int, seed: int, act: str = "greedy", progress: bool = True):
    """Monte Carlo of ``policy`` on ``preset`` in float64 (the policy in its own task mode); returns
    ``(env, policy object, per-episode results, summary)``."""
    from .env import Env
    from .evaluation import monte_carlo, summarize
    from .policies import flight_config, make_policy

    env = Env(flight_config(policy, preset, {"sim.dtype": "float64"}))
    pol = make_policy(policy, env, mode=act)
    res = monte_carlo(env, pol, episodes, seed=seed, progress=progress, label=f"demo {policy}")
    return env, pol, res, summarize(res)


def demo(
    episodes: int = 500,
    seed: int = 0,
    out_dir: str = "reports/demo",
    act: str = "greedy",
    policies: tuple = DEMO_POLICIES,
    progress: bool = True,
) -> str:
    """Fly :data:`DEMO_POLICIES` on the same episodes, print their table (both criteria) and each
    one's statistics beside the paper's Table 8; write the first policy's figures and
    ``README.md`` to ``out_dir``. Returns ``out_dir``."""
    from .evaluation import record_episodes
    from .figures import animate_episode, plot_asteroid_3d, plot_histograms, plot_trajectory
    from .reports import CRITERIA_NOTE, beside_paper

    t0 = time.perf_counter()
    rows, details, first = [], [], None
    for policy, preset, purpose in policies:
        env, pol, res, s = fly(policy, preset, episodes, seed, act, progress)
        mode = env.config.task.target
        rows.append(summary_row(policy, mode, preset, purpose, s))
        title = (
            f"policy={policy} ({act}) preset={preset} task mode {mode} episodes={episodes} seed={seed} "
            f"float64, {res['wall_s']:.1f} s (compile included)"
        )
        details.append((policy, mode, preset, title, s))
        print(f"{title}\n\n{beside_paper(s, policy)}\n")
        if first is None:
            first = (policy, preset, env, pol, res)
    table = HEADER + "\n" + "\n".join(rows)
    head = (
        f"The shipped policies on the same {episodes} episodes of seed {seed} ({act}, float64), "
        "each in its own task mode, by both landing criteria:"
    )

    policy, preset, env, pol, res = first
    recs = record_episodes(env, pol, seed, range(8))
    os.makedirs(out_dir, exist_ok=True)
    paths = [
        plot_trajectory(
            recs[0], os.path.join(out_dir, "trajectory.png"), f"{policy}: episode 0 of seed {seed} ({recs[0]['cause']})"
        ),
        plot_histograms(res, os.path.join(out_dir, "histograms.png"), f"{policy}: {episodes} episodes"),
        plot_asteroid_3d(
            recs[0], recs[1:], os.path.join(out_dir, "asteroid.png"), f"{policy} on preset {preset}, seed {seed}"
        ),
        animate_episode(recs[0], os.path.join(out_dir, "episode.gif")),
    ]
    total = time.perf_counter() - t0
    print(f"figures: {', '.join(paths)}\n\n{head}\n\n{table}\n\n(total {total:.0f} s)")
    from .learning.checkpoint import atomic_write_bytes

    cmd = f"asteroid-gnc demo --episodes {episodes} --seed {seed} --act {act}"
    if os.path.normpath(out_dir) != os.path.normpath("reports/demo"):
        cmd += f" --out {shlex.quote(out_dir)}"
    sections = "\n\n".join(f"## `{p}` beside the paper's Table 8\n\n{beside_paper(s, p)}" for p, _, _, _, s in details)
    text = (
        f"# demo\n\nMade by `{cmd}` ({total:.0f} s on {os.cpu_count()} CPU cores).\n\n"
        f"## The shipped policies by both criteria\n\n{head}\n\n{table}\n\n{CRITERIA_NOTE}\n\n{sections}\n\n"
        f"## Figures (`{policy}`)\n\n"
        "![trajectory](trajectory.png)\n![asteroid](asteroid.png)\n![episode](episode.gif)\n![histograms](histograms.png)\n"
    )
    atomic_write_bytes(os.path.join(out_dir, "README.md"), text.encode())
    return out_dir
