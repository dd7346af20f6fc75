"""The paper's experiments as reproducible Markdown reports (the main job, ``asteroid-gnc demo``, is
:mod:`.demo`; it uses :func:`beside_paper` from here).

``asteroid-gnc reproduce [--episodes N] [--only NAME ...]`` writes ``reports/<name>.md`` for each
experiment of :data:`EXPERIMENTS` (its tables with 95 % Wilson intervals, the command that made it)
and ``reports/README.md`` (the summary). Every Monte Carlo uses seed 0 unless stated, so two
tables in one report compare policies or settings on the same episodes' random draws.

Each experiment that flies policies is a campaign (:mod:`.campaign`, given as a dict here, or the
shipped ``increased-variation`` campaign): its cells are flown by the campaign engine and stored in
``reports/cells/`` (a rerun reads them back instead of flying them again; the key of a cell is what
decides its episodes, so a changed experiment flies again), and its tables are written by the
campaign's one table writer (:func:`.campaign.markdown_table`). ``table8`` sets its cells beside the
paper's Table 8 (:func:`beside_paper`); the navigation-floor and geometric-feasibility tables of
``conops`` fly no policy (:mod:`.approach`).
"""

from __future__ import annotations

import os
import re
import sys
import time

import numpy as np

from .campaign import table_notes
from .config import make_config
from .learning.checkpoint import atomic_write_bytes
from .overrides import with_overrides

#: The paper's Table 8 (5,000 episodes) and the authors' reference-code test (shared/notes).
PAPER_TABLE8 = {
    "terminal_position_cm": (2.7, None, 20.2),
    "terminal_velocity_cms": (3.1, None, 11.0),
    "rotational_velocity_mrads": (None, 3.6, 25.3),
    "fuel_kg": (1.43, 0.25, 2.80),
    "good_landing_pct": 99.78,
}
REFERENCE_CODE = {
    "terminal_position_cm": (2.2, None, 17.0),
    "terminal_velocity_cms": (2.5, None, 10.6),
    "fuel_kg": (1.316, 0.200, 2.92),
    "good_landing_pct": 99.98,
}

ROWS = (
    ("Terminal Position (cm)", "terminal_position_cm"),
    ("Terminal Velocity (cm/s)", "terminal_velocity_cms"),
    ("Rotational Velocity (mrad/s)", "rotational_velocity_mrads"),
    ("Fuel (kg)", "fuel_kg"),
)


def _f(x, fmt="{:.2f}"):
    return "-" if x is None else fmt.format(x)


def beside_paper(s: dict, label: str = "ours") -> str:
    """Markdown table: our statistics beside the paper's Table 8 and the reference code's test."""
    out = [
        f"| Parameter | {label} mean | std | max | paper mean | std | max | ref. code mean | max |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, k in ROWS:
        st = s[k]
        p = PAPER_TABLE8.get(k, (None, None, None))
        r = REFERENCE_CODE.get(k, (None, None, None))
        ours = ("n/a",) * 3 if st["n"] == 0 else (f"{st['mean']:.2f}", f"{st['std']:.2f}", f"{st['max']:.2f}")
        out.append(f"| {name} | {' | '.join(ours)} | {_f(p[0])} | {_f(p[1])} | {_f(p[2])} | {_f(r[0])} | {_f(r[2])} |")
    lo, hi = s["good_landing_ci95"]
    out.append(
        f"| Good landing, criterion paper (%) | **{s['good_landing_pct']:.2f}** [{lo:.2f}, {hi:.2f}] | | | "
        f"{PAPER_TABLE8['good_landing_pct']:.2f} | | | {REFERENCE_CODE['good_landing_pct']:.2f} | |"
    )
    lo, hi = s["good_landing_aim_ci95"]
    out.append(
        f"| Good landing, criterion aim (%) | **{s['good_landing_aim_pct']:.2f}** [{lo:.2f}, {hi:.2f}] | | | "
        "not measured | | | not measured | |"
    )
    causes = ", ".join(f"{k} {v}" for k, v in s["causes"].items())
    out.append(
        f"\n{s['episodes']} episodes, {s['landed']} landed; causes: {causes}. Statistics over landed "
        "episodes; rotational velocity is the signed worst-axis body rate (paper reports its std). " + CRITERIA_NOTE
    )
    return "\n".join(out)


CRITERIA_NOTE = (
    "Good landing, both criteria: landed without touching the surface, speed < 10 cm/s, every body "
    "rate < 25 mrad/s; criterion paper: | |r - r_site| - d | < 1 m (the paper's Table 8); criterion "
    "aim: within 1 m of the point d above the site (the paper's stated goal)."
)


class Reproduction:
    """Where and how the experiments fly: every Monte Carlo is a cell of a campaign (:mod:`.campaign`),
    flown by the campaign engine and stored in ``OUT/cells`` (so an interrupted ``reproduce`` goes on
    where it stopped, and a cell two experiments share is flown once), tabulated by its table writer."""

    def __init__(self, out_dir: str, episodes: int, seed: int = 0, progress: bool = True):
        self.out_dir, self.episodes, self.seed, self.progress = out_dir, episodes, seed, progress

    def log(self, line: str) -> None:
        if self.progress:
            print(line, file=sys.stderr)

    def campaign(self, spec: dict | str, name: str):
        """The campaign ``spec`` (a dict as :func:`.campaign.campaign_from_dict` reads, or a shipped
        campaign's name) at this reproduction's episodes and seed, float64."""
        import dataclasses

        from .campaign import campaign_from_dict, load_campaign

        if isinstance(spec, str):
            return dataclasses.replace(load_campaign(spec, self.episodes), seed=self.seed)
        d = {"title": name, "dtype": "float64", **spec, "episodes": self.episodes, "seed": self.seed}
        return campaign_from_dict(d, f"reproduce {name}")

    def fly(self, spec: dict | str, name: str):
        """(campaign, records): its cells flown (or read back from ``OUT/cells``)."""
        from .campaign import run_campaign

        c = self.campaign(spec, name)
        return c, run_campaign(c, self.out_dir, progress=self.progress, log=self.log)

    def table(self, spec: dict | str, name: str, notes: bool = True) -> str:
        """The campaign's Markdown table (:func:`.campaign.markdown_table`)."""
        from .campaign import markdown_table, one_act

        c, records = self.fly(spec, name)
        act = one_act(c)
        how = {"greedy": "greedily (the paper's test)", "sample": "sampled (as trained)"}.get(
            act, "as the act column says"
        )
        return f"Flown {how}.\n\n" + markdown_table(c, records, notes=notes)


def _cases(pairs, **common) -> list[dict]:
    """[[case]] entries from (name, overrides) pairs; ``common`` keys go into every case."""
    return [{"name": n, **({"set": dict(o)} if o else {}), **common} for n, o in pairs]


# ---------------------------------------------------------------------- experiments
def exp_table8(r: Reproduction) -> str:
    spec = {
        "preset": "paper",
        "policies": ["paper", "compact"],
        "case": [
            {"name": "paper, sampled", "act": "sample"},
            {"name": "paper, greedy", "act": "greedy"},
            {"name": "increased-variation, sampled", "preset": "increased-variation", "act": "sample"},
        ],
    }
    c, records = r.fly(spec, "table8")
    got = {(x["cell"].policy, x["cell"].row): x for x in records}
    parts = []
    for pol in ("paper", "compact"):
        s, g = got[pol, "paper, sampled"], got[pol, "paper, greedy"]
        parts.append(
            f"### `{pol}` policy, sampled (thrusters drawn from the distribution it was trained with, seeded per episode)\n\n"
            + beside_paper(s["summary"], "sampled")
            + f"\n\nWall time: {s['doc']['wall_s']:.1f} s (compile included).\n\n"
            f"### `{pol}` policy, greedy (a thruster fires where its network output > 0: the paper's test)\n\n"
            + beside_paper(g["summary"], "greedy")
        )
    for pol in ("paper", "compact"):
        parts.append(
            f"### `{pol}` policy, sampled, preset `increased-variation` (spins up to 6e-4 rad/s, failure "
            "scale from 0.4, centre of mass +-0.2 m, sensor biases 0.1: each wider than the policy's training)\n\n"
            + beside_paper(got[pol, "increased-variation, sampled"]["summary"], "sampled")
        )
    return (
        f"Shipped policies on preset `paper` (ellipsoid gravity), then on `increased-variation`, seed {r.seed}, "
        "float64.\n\n" + "\n\n".join(parts)
    )


def exp_increased_variation(r: Reproduction) -> str:
    return (
        'The paper\'s "Increased Parameter Variation" section: each change alone, then all together '
        "(campaign `increased-variation`, both shipped architectures sampled as trained).\n\n"
        + r.table("increased-variation", "increased-variation")
    )


def exp_small_lander(r: Reproduction) -> str:
    from .policies.trained import shipped_names

    if "small-lander" not in shipped_names():
        return "No shipped `small-lander` policy: train one with `asteroid-gnc train --preset small-lander`."
    spec = {
        "preset": "small-lander",
        "policies": ["small-lander", "paper"],
        "case": [{"name": "preset `small-lander`"}],
    }
    return (
        "The paper's small-lander experiment (20 cm cube, 5 kg, 10 mN thrusters): its own policy, and the "
        "500 kg spacecraft's `paper` policy (not trained for it) flown on it.\n\n" + r.table(spec, "small-lander")
    )


def exp_target_offset(r: Reproduction) -> str:
    no_surface = {"task.surface_contact": False}
    pairs = [(f"d = {d} m", {"task.target_offset_m": d}) for d in (10.0, 7.5, 5.0, 2.5)] + [
        ("d = 1.0 m, no surface (the paper's simulator)", {"task.target_offset_m": 1.0, **no_surface}),
        (
            "d = 0, stop at the site's tangent plane, no surface (the reference code)",
            {"task.target_offset_m": 0.0, "task.landing_mode": "plane", **no_surface},
        ),
    ]
    return (
        "Target offset d (the policy was trained with d = 10 m; the observation's t_go uses the range "
        "adjusted by d). Below the hull's reach (~1.9 m: the cube's half-diagonal plus the centre-of-mass "
        "offset) a stop is a touchdown, which the simulator does not model (no landing gear, no regolith): "
        "those rows fly without the surface, as the paper's simulator does.\n\n"
        + r.table({"policies": ["paper"], "case": _cases(pairs)}, "target-offset")
    )


def exp_failure_floor(r: Reproduction) -> str:
    pairs = [
        (f"failure scale U({f:.2f}, 1)", {"spacecraft.failure_scale_range": [f, 1.0]}) for f in (0.5, 0.45, 0.4, 0.35)
    ]
    return "Failure floor: the failed thruster keeps a fraction U(f_min, 1) of its thrust (paper: 0.5).\n\n" + r.table(
        {"policies": ["paper"], "case": _cases(pairs)}, "failure-floor"
    )


def exp_spin_rate(r: Reproduction) -> str:
    pairs = [
        (f"spin rate up to {w:.1e} rad/s", {"asteroid.spin_rate_range_rads": [1e-6, w]})
        for w in (5e-4, 7.5e-4, 1e-3, 1.5e-3, 2e-3, 3e-3)
    ]
    return "Spin rate: the asteroid's maximum spin rate raised until landing breaks (paper: 5e-4 rad/s).\n\n" + r.table(
        {"policies": ["paper"], "case": _cases(pairs)}, "spin-rate"
    )


def exp_com(r: Reproduction) -> str:
    pairs = [(f"centre of mass +-{c} m", {"spacecraft.com_offset_max_m": c}) for c in (0.05, 0.1, 0.2)]
    return "Centre-of-mass variation, each axis U(+-max) (paper and training: 0.1 m).\n\n" + r.table(
        {"policies": ["paper"], "case": _cases(pairs)}, "com"
    )


# the 20 M env-step snapshots of one training config per architecture, kept in the repository
_EB = os.path.join(
    os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "reports", "data", "equal-budget"
)
#: paper, compact, mlp: Gaussian thrusters; the -bern files: the same with --set dist=bernoulli
#: (paper-bern stopped at 20.2 M)
EQUAL_BUDGET = ("paper", "compact", "mlp", "paper-bern", "compact-bern")


def exp_recurrent_vs_mlp(r: Reproduction) -> str:
    """The three architectures after the same 20 M env-steps of the same training config."""
    here = [p for p in (os.path.join(_EB, f"{k}.npz") for k in EQUAL_BUDGET) if os.path.isfile(p)]
    if not here:
        return f"The 20 M env-step snapshots ({_EB}) are not in this checkout."
    cases = [
        {"name": f"preset `{preset}`, {act}", "preset": preset, "act": act}
        for preset in ("paper", "increased-variation")
        for act in ("greedy", "sample")
    ]
    return (
        "Recurrent (GRU: `paper`, `compact`) against non-recurrent (`mlp`) policies, each after 20 M env-steps "
        "of the default training config (Gaussian thrusters; the two `-bern` rows: the same config with "
        "`dist=bernoulli`), on the same episodes.\n\n" + r.table({"policies": here, "case": cases}, "recurrent-vs-mlp")
    )


#: the classical guidance laws, ideal navigation and seeker-only navigation
CLASSICAL = ["drdv", "zemzev", "drdv-seeker", "zemzev-seeker"]


def exp_baselines(r: Reproduction) -> str:
    spec = {"policies": ["paper", "compact", *CLASSICAL], "case": [{"name": "preset `paper`"}]}
    return (
        "Learned policies against the classical guidance laws (ideal navigation, and seeker-only navigation), "
        "preset `paper`, same episodes; the classical laws under the stress cases: campaign "
        "`classical-stress` (scripts/baselines_table.py).\n\n" + r.table(spec, "baselines")
    )


def exp_conops(r: Reproduction) -> str:
    """The concept of operations: each task mode with its policy, the knowledge errors swept (0, 1x,
    2x, 5x the defaults), the aim point's offset d swept, and approach paths in the site's frame."""
    S = make_config("aim-point").sensors
    att, spin = S.asteroid_attitude_error_deg, S.asteroid_spin_error_max
    exact = {"sensors.asteroid_attitude_error_deg": 0.0, "sensors.asteroid_spin_error_max": 0.0}
    unbiased = {**exact, "sensors.range_bias_max": 0.0, "sensors.angle_bias_max": 0.0}
    hover_cases = (
        ("", {}),
        (", no knowledge errors", exact),
        (", no knowledge errors, no seeker biases", unbiased),
    )
    modes = {
        "act": "greedy",
        "case": [
            {"name": "mode site, preset `paper`", "preset": "paper", "policies": ["compact"]},
            {"name": "mode aim_point, preset `aim-point`", "preset": "aim-point", "policies": ["aim"]},
            *(
                {"name": f"mode hover, preset `hover`{label}", "preset": "hover", "policies": ["hover"], "set": extra}
                for label, extra in hover_cases
            ),
            {
                "name": "mode hover, preset `hover` (not trained for transfers)",
                "preset": "hover",
                "policies": ["aim"],
                "set": {"task.target": "hover", "task.realign_deg": 20.0},
            },
        ],
    }
    floors = [
        "| case | navigation floor under 1 m % | floor m mean / max | range bias alone under 1 m % |",
        "|---|---|---|---|",
    ]
    for label, extra in hover_cases:
        floors.append(_floor_row(f"preset `hover`{label}", extra, r.episodes, r.seed))
    knowledge = [
        (
            f"{k:g}x: attitude <= {k * att:g} deg, spin rate +-{100 * k * spin:g} %",
            {"sensors.asteroid_attitude_error_deg": k * att, "sensors.asteroid_spin_error_max": k * spin},
        )
        for k in (0.0, 1.0, 2.0, 5.0)
    ]
    sweep = {"preset": "aim-point", "act": "greedy", "policies": ["aim"], "case": _cases(knowledge)}
    offsets = [(f"d = {d:g} m", {"task.target_offset_m": d}) for d in (5.0, 10.0, 20.0, 50.0)]
    offs = {"preset": "aim-point", "act": "greedy", "policies": ["aim"], "case": _cases(offsets)}
    geo = [
        "| mode (preset) | approach s median | beacon out of view, platform aligned once % | beacon out of view, "
        "re-aligned at 30 deg % | largest beacon angle, re-aligned deg | largest turn in 6 s deg | "
        "centre within the hull's half-diagonal of the surface % | arrival under 20 deg above the site's "
        "horizontal % | lowest arrival deg |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for preset, over in (("paper", {}), ("aim-point", {}), ("aim-point", CARRIED), ("hover", {})):
        geo.append(_geometry(preset, r.episodes, r.seed, over))
    fig = "\n\n![Approach paths, site mode vs aim-point mode](conops-paths.png)\n\n" + _conops_paths(
        os.path.join(r.out_dir, "conops-paths.png"), r.seed
    )
    return (
        "The paper's concept of operations (docs/conops.md): task modes site (the paper: home on the beacon, "
        "stop 10 m from it), aim_point (a virtual seeker on the point d above the site: the paper's stated "
        "goal) and hover (hover-to-hover transfers), each flown greedily by its policy on held-out "
        "episodes. Criterion aim is the target of mode aim_point; in mode hover both criteria are the "
        "hover criterion (within 1 m of the target point). The on-board estimate of where the spacecraft "
        "is relative to the beacon carries the LIDAR's range bias (U(+-5 %) in Table 5), so a target |o| "
        "from the beacon is missed by about |b| |o| (5 m at 100 m) whatever the policy: the hover rows fly "
        "the `hover` policy with the errors removed one group at a time, and the navigation floor "
        "(``asteroid_gnc.approach.navigation_floor``: the miss these errors alone leave a policy that "
        "brings its estimate exactly onto the believed target, no policy flown) says how many good hovers "
        "the errors allow; the last row flies the aim-point policy, which shares the virtual seeker."
        "\n\n"
        + r.table(modes, "conops: task modes", notes=False)
        + "\n\nNavigation floor of mode hover, the same episodes:\n\n"
        + "\n".join(floors)
        + "\n\nGeometric feasibility, before any training (``asteroid_gnc.approach.parallel_approach``: "
        "the kinematic parallel-navigation approach of the same episodes with the reference-speed law's "
        "braking, no policy flown; field of regard +-45 deg):\n\n"
        + "\n".join(geo)
        + "\n\nKnowledge errors of the uploaded asteroid attitude and spin rate (policy `aim`, trained with "
        f"the defaults: attitude error <= {att:g} deg, spin-rate error +-{100 * spin:g} %):\n\n"
        + r.table(sweep, "conops: knowledge errors", notes=False)
        + "\n\nOffset d of the aim point above the site (policy `aim`, trained with d = 10 m):\n\n"
        + r.table(offs, "conops: aim-point offset", notes=False)
        + "\n\n"
        + table_notes(floor=True)
        + fig
    )


def _floor_row(label: str, overrides: dict, episodes: int, seed: int) -> str:
    """One row of the navigation-floor table (:func:`.approach.navigation_floor`, preset ``hover``)."""
    from .approach import navigation_floor
    from .env import Env

    env = Env(with_overrides(make_config("hover"), {**overrides, "sim.dtype": "float64"}))
    f = navigation_floor(env, episodes, seed)
    return (
        f"| {label} | {100 * np.mean(f.floor_m < 1.0):.2f} | {f.floor_m.mean():.2f} / {f.floor_m.max():.2f} | "
        f"{100 * np.mean(f.range_part_m < 1.0):.2f} |"
    )


CARRIED = {"task.seeker_frame": "asteroid"}  # the virtual seeker's frame carried along by the asteroid


def _geometry(preset: str, episodes: int, seed: int, overrides: dict | None = None) -> str:
    """One row of the geometric-feasibility table (:func:`.approach.parallel_approach`)."""
    from .approach import parallel_approach
    from .env import Env

    env = Env(preset, **{"sim.dtype": "float64", **(overrides or {})})
    g = parallel_approach(env, episodes, seed, realign_deg=30.0)
    half = 0.5 * env.config.sensors.field_of_regard_deg
    hull = 0.5 * np.sqrt(3.0) * env.config.spacecraft.side_m
    elev = 90.0 - g.arrival_angle_deg
    frame = ", seeker frame carried by the asteroid" if env.asteroid_frame else ""
    return (
        f"| {env.config.task.target} (`{preset}`{frame}) | {np.median(g.duration_s):.0f} | "
        f"{100 * np.mean(g.beacon_off_fixed_deg > half):.2f} | {100 * np.mean(g.beacon_off_realigned_deg > half):.2f} | "
        f"{g.beacon_off_realigned_deg.max():.1f} | {g.max_turn_deg.max():.2f} | {100 * np.mean(g.min_clearance_m < hull):.2f} | "
        + ("- | - |" if env.config.task.target == "hover" else f"{100 * np.mean(elev < 20.0):.2f} | {elev.min():.1f} |")
    )


def _conops_paths(path: str, seed: int, episodes: int = 12) -> str:
    """Figure: approach paths in the site's local frame (horizontal distance vs height above the
    site), mode site (`compact`) beside mode aim_point (`aim`); returns a caption."""
    from .env import Env
    from .evaluation import record_episodes
    from .figures import pyplot, save_figure
    from .policies import make_policy, observation_overrides

    plt = pyplot()
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.5), sharey=True)
    for ax, (pol, preset, title) in zip(
        axs, (("compact", "paper", "mode site (`compact`)"), ("aim", "aim-point", "mode aim_point (`aim`)"))
    ):
        env = Env(with_overrides(make_config(preset), {**observation_overrides(pol), "sim.dtype": "float64"}))
        recs = record_episodes(env, make_policy(pol, env, mode="greedy"), seed=seed, episodes=range(episodes))
        for rec in recs:
            rel = rec["r_A"] - rec["site_A"]
            h = rel @ rec["normal_A"]
            lat = np.linalg.norm(rel - h[:, None] * rec["normal_A"], axis=1)
            keep = np.linalg.norm(rel, axis=1) < 60.0
            ax.plot(lat[keep], h[keep], lw=1)
            ax.plot(lat[keep][-1:], h[keep][-1:], "k.", ms=5)
        ax.axhline(0.0, color="0.4", lw=2)
        ax.plot([0], [env.config.task.target_offset_m], "r+", ms=14, mew=2)
        ax.set_title(title)
        ax.set_xlabel("horizontal distance from the site m")
        ax.set_xlim(0, 45)
        ax.set_ylim(-2, 45)
        ax.set_aspect("equal")
    axs[0].set_ylabel("height above the site's tangent plane m")
    save_figure(plt, fig, path, f"Last 60 m of {episodes} approaches (seed {seed}); + = aim point, dots = arrival")
    return (
        f"Last 60 m of the first {episodes} episodes of seed {seed} in the site's local frame: homing on the "
        "beacon, the spacecraft reaches the 10 m sphere wherever the pursuit brings it; with the virtual "
        "seeker it comes down onto the aim point (red cross)."
    )


EXPERIMENTS = {
    "table8": exp_table8,
    "increased-variation": exp_increased_variation,
    "small-lander": exp_small_lander,
    "target-offset": exp_target_offset,
    "failure-floor": exp_failure_floor,
    "spin-rate": exp_spin_rate,
    "com": exp_com,
    "recurrent-vs-mlp": exp_recurrent_vs_mlp,
    "baselines": exp_baselines,
    "conops": exp_conops,
}


def _first_sentence(body: str) -> str:
    """The report's first line up to its first full stop (whole words: the summary is never cut mid-word)."""
    line = body.splitlines()[0] if body else ""
    m = re.search(r"\.\s+(?=[A-Z`])", line)  # a full stop before the next sentence, not "e.g. 0.5"
    return line if m is None else line[: m.start() + 1]


def reproduce(
    out_dir: str = "reports", episodes: int = 5000, only: list[str] | None = None, seed: int = 0, progress: bool = True
) -> list[str]:
    """Run the experiments (all, or ``only``) and write their reports; returns the written paths."""
    names = list(only) if only else list(EXPERIMENTS)
    for n in names:
        if n not in EXPERIMENTS:
            raise ValueError(f"unknown experiment {n!r}; allowed: {', '.join(EXPERIMENTS)}")
    os.makedirs(out_dir, exist_ok=True)
    r = Reproduction(out_dir, episodes, seed, progress=progress)
    paths, summary = [], []
    for n in names:
        t0 = time.perf_counter()
        body = EXPERIMENTS[n](r)
        wall = time.perf_counter() - t0
        cmd = f"asteroid-gnc reproduce --only {n} --episodes {episodes} --seed {seed}"
        text = (
            f"# {n}\n\nMade by `{cmd}` ({episodes} episodes per cell, float64, {wall:.0f} s on "
            f"{os.cpu_count()} CPU cores).\n\n{body}\n"
        )
        p = os.path.join(out_dir, f"{n}.md")
        atomic_write_bytes(p, text.encode())
        paths.append(p)
        summary.append(f"- [{n}]({n}.md): {_first_sentence(body)}")
        print(f"wrote {p} ({wall:.0f} s)", file=sys.stderr)
    readme = os.path.join(out_dir, "README.md")
    old = {}
    if os.path.isfile(readme):  # keep entries of experiments not rerun
        for ln in open(readme):
            if ln.startswith("- ["):
                old[ln[3 : ln.index("]")]] = ln.rstrip("\n")
    for ln in summary:
        old[ln[3 : ln.index("]")]] = ln
    atomic_write_bytes(
        readme,
        (
            "# Reports\n\nWritten by `asteroid-gnc reproduce`; one file per experiment.\n\n"
            + "\n".join(old[k] for k in EXPERIMENTS if k in old)
            + "\n"
        ).encode(),
    )
    paths.append(readme)
    return paths
