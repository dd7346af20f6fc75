"""Figures in the README and docs that cannot drift: every marked block is refilled from its source.

A block in a Markdown page (README.md, docs/*.md) is written between two markers::

    <!-- include reports/table8.md#greedy table=1 -->
    ...filled by this module...
    <!-- end include -->

The spec after ``include`` is ``PATH[#SECTION] [table=N] [optional]``:

- ``PATH``: a file relative to the repository root, written by a command (``asteroid-gnc reproduce``,
  ``campaign``, ``evaluate --json`` through :func:`write_policies_table`, ...);
- ``#SECTION``: only the section under the heading whose GitHub anchor is SECTION (up to the next
  heading of the same or a higher level);
- ``table=N``: only the N-th Markdown table (1-based) of that text;
- ``optional``: a source that does not exist yet fills the block with a note saying which command
  writes it (for results still being produced); any other missing source is an error.

A spec ``generated:NAME`` fills the block from :data:`GENERATORS` (the shipped policies' metadata,
``src/asteroid_gnc/policies/*.json``, the one source of their observation contract and provenance).
Relative links and images of an included file are rebased onto the page that includes it; a whole
file is included without its first-level title.

``reports/policies.md`` (the headline table of the shipped policies) is written here from the
``asteroid-gnc evaluate --json`` summaries in ``reports/policies/`` (:data:`POLICY_EVALUATIONS`) and
the policies' metadata.

Usage (from the repository root)::

    python -m asteroid_gnc.docs_sync           # write reports/policies.md, refill every block
    python -m asteroid_gnc.docs_sync --check   # exit 1 and name every block that differs

``tests/test_docs.py`` fails when a block differs from a fresh fill, or when a results table in the
README or docs stands outside a block.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from dataclasses import dataclass

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

#: the pages whose blocks are filled (relative to the repository root; docs/*.md are added)
PAGES = ("README.md",)

BEGIN = re.compile(r"^<!-- include (?P<spec>.+?) -->\s*$")
END = "<!-- end include -->"

#: the rows of the headline table: (policy, preset it flies, act, what it is for); each row's summary
#: is ``reports/policies/<policy>.json`` (greedy) or ``<policy>-sampled.json``
POLICY_EVALUATIONS = (
    ("aim", "aim-point", "greedy", "the paper's stated goal: rest within 1 m of the point 10 m above the site"),
    ("aim-nominal", "aim-point", "greedy", "the same task, trained on the paper's nominal ranges only"),
    ("compact", "paper", "greedy", "the paper's experiment (Table 8): home on the beacon, stop 10 m from it"),
    ("paper", "paper", "greedy", "the same, with the paper's Table 6 network"),
    ("small-lander", "small-lander", "greedy", "the paper's small lander (20 cm cube, 5 kg, 10 mN thrusters)"),
    (
        "small-lander",
        "small-lander",
        "sample",
        "the same, sampled: its thrusters are Gaussian, which fly best as trained",
    ),
    ("hover", "hover", "greedy", "hover-to-hover transfers between points above the surface"),
)

#: commands that write the optional sources, for the note of a block whose source is not written yet
WRITERS = {
    "reports/campaigns/robustness/": "asteroid-gnc campaign robustness --out reports/campaigns/robustness",
    "reports/campaigns/range-scale/": "asteroid-gnc campaign range-scale --out reports/campaigns/range-scale",
}


class SyncError(ValueError):
    """A marker that cannot be filled (unknown source, section or table; unclosed block)."""


@dataclass
class Block:
    page: str  # repository-relative path of the page
    line: int  # 1-based line of the begin marker
    spec: str
    body: str  # the text between the markers, as in the page


def slug(heading: str) -> str:
    """GitHub's anchor of a heading text: lower case, punctuation dropped, spaces to hyphens."""
    s = heading.strip().lower()
    s = re.sub(r"[^\w\- ]", "", s)
    return s.replace(" ", "-")


def pages(root: str = ROOT) -> list[str]:
    """The pages with blocks: README.md and every docs/*.md."""
    docs = sorted(f"docs/{f}" for f in os.listdir(os.path.join(root, "docs")) if f.endswith(".md"))
    return [p for p in (*PAGES, *docs) if os.path.isfile(os.path.join(root, p))]


def blocks(text: str, page: str) -> list[Block]:
    """The marked blocks of a page's text."""
    out, lines, i = [], text.split("\n"), 0
    while i < len(lines):
        m = BEGIN.match(lines[i])
        if m:
            j = i + 1
            while j < len(lines) and lines[j].strip() != END:
                if BEGIN.match(lines[j]):
                    raise SyncError(f"{page}:{i + 1}: block not closed before the next include")
                j += 1
            if j == len(lines):
                raise SyncError(f"{page}:{i + 1}: no '{END}' after this include")
            out.append(Block(page, i + 1, m["spec"].strip(), "\n".join(lines[i + 1 : j])))
            i = j
        i += 1
    return out


def _section(text: str, anchor: str, where: str) -> str:
    lines = text.split("\n")
    for i, ln in enumerate(lines):
        m = re.match(r"^(#+)\s+(.*)$", ln)
        if m and slug(m[2]) == anchor:
            level, j = len(m[1]), i + 1
            while j < len(lines):
                n = re.match(r"^(#+)\s", lines[j])
                if n and len(n[1]) <= level:
                    break
                j += 1
            return "\n".join(lines[i + 1 : j])
    raise SyncError(f"{where}: no heading with anchor #{anchor}")


def tables(text: str) -> list[str]:
    """The Markdown tables of a text (runs of lines that start with '|', with a separator row)."""
    out, run = [], []
    for ln in [*text.split("\n"), ""]:
        if ln.startswith("|"):
            run.append(ln)
            continue
        if len(run) >= 2 and re.match(r"^\|[\s\-:|]+\|$", run[1]):
            out.append("\n".join(run))
        run = []
    return out


def _rebase(text: str, src: str, page: str) -> str:
    """Links and images relative to the source file, made relative to the page."""
    src_dir, page_dir = os.path.dirname(src), os.path.dirname(page)

    def fix(m):
        target = m[2]
        if re.match(r"^([a-z]+:|/|#)", target):
            return m[0]
        path, _, frag = target.partition("#")
        new = os.path.relpath(os.path.normpath(os.path.join(src_dir, path)), page_dir or ".")
        return f"{m[1]}({new}{'#' + frag if frag else ''})"

    return re.sub(r"(\]|\!\[[^\]]*\])\(([^)\s]+)\)", fix, text)


def fill(spec: str, page: str, root: str = ROOT) -> str:
    """The text a block of ``spec`` in ``page`` holds (without the markers), from its source now."""
    words = spec.split()
    where = f"{page}: include {spec}"
    if words[0].startswith("generated:"):
        name = words[0].split(":", 1)[1]
        if name not in GENERATORS:
            raise SyncError(f"{where}: unknown generator {name!r} (known: {', '.join(GENERATORS)})")
        return GENERATORS[name](root).strip()
    path, _, anchor = words[0].partition("#")
    opts = dict(w.split("=", 1) if "=" in w else (w, "") for w in words[1:])
    unknown = set(opts) - {"table", "optional"}
    if unknown:
        raise SyncError(f"{where}: unknown option(s) {', '.join(sorted(unknown))}")
    full = os.path.join(root, path)
    if not os.path.isfile(full):
        if "optional" in opts:
            cmd = next((c for p, c in WRITERS.items() if path.startswith(p)), "its command")
            return f"*Not written yet: `{cmd}` writes `{path}`; then `python -m asteroid_gnc.docs_sync`.*"
        raise SyncError(f"{where}: {path} does not exist")
    with open(full, encoding="utf-8") as f:
        text = f.read()
    if anchor:
        text = _section(text, anchor, where)
    elif text.startswith("# "):
        text = text.split("\n", 1)[1] if "\n" in text else ""
    if "table" in opts:
        found = tables(text)
        n = int(opts["table"])
        if not 1 <= n <= len(found):
            raise SyncError(f"{where}: asked for table {n}, the source has {len(found)}")
        text = found[n - 1]
    return _rebase(text.strip(), path, page)


def refresh(text: str, page: str, root: str = ROOT) -> str:
    """The page's text with every block refilled."""
    blocks(text, page)  # raises on an unclosed or nested block
    lines, out, i = text.split("\n"), [], 0
    while i < len(lines):
        out.append(lines[i])
        m = BEGIN.match(lines[i])
        if m:
            j = i + 1
            while lines[j].strip() != END:
                j += 1
            out += ["", fill(m["spec"].strip(), page, root), "", lines[j]]
            i = j
        i += 1
    return "\n".join(out)


def stale(root: str = ROOT) -> list[str]:
    """``page:line include SPEC`` of every block that differs from a fresh fill (also reports/policies.md)."""
    out = []
    if policies_table(root) != _read(os.path.join(root, "reports", "policies.md")):
        out.append("reports/policies.md (python -m asteroid_gnc.docs_sync writes it)")
    for page in pages(root):
        text = _read(os.path.join(root, page))
        for b in blocks(text, page):
            if b.body.strip() != fill(b.spec, page, root):
                out.append(f"{page}:{b.line} include {b.spec}")
    return out


def sync(root: str = ROOT) -> list[str]:
    """Write reports/policies.md and refill every block; returns the files changed."""
    changed = []
    p = os.path.join(root, "reports", "policies.md")
    if write_policies_table(root):
        changed.append(os.path.relpath(p, root))
    for page in pages(root):
        full = os.path.join(root, page)
        text = _read(full)
        new = refresh(text, page, root)
        if new != text:
            with open(full, "w", encoding="utf-8") as f:
                f.write(new)
            changed.append(page)
        for b in blocks(new, page):
            if b.body.strip().startswith("*Not written yet"):
                print(
                    f"note: {page}:{b.line}: {b.spec.split()[0]} does not exist yet; block left as a note",
                    file=sys.stderr,
                )
    return changed


def _read(path: str) -> str:
    if not os.path.isfile(path):
        return ""
    with open(path, encoding="utf-8") as f:
        return f.read()


# ---------------------------------------------------------------------- generated tables
def _meta(root: str, name: str) -> dict:
    with open(os.path.join(root, "src", "asteroid_gnc", "policies", f"{name}.json"), encoding="utf-8") as f:
        return json.load(f)


def _ci(s: dict, key: str) -> str:
    lo, hi = s[f"{key}_ci95"]
    return f"{s[f'{key}_pct']:.2f} [{lo:.2f}, {hi:.2f}]"


def policies_table(root: str = ROOT) -> str:
    """``reports/policies.md``: the shipped policies, each greedy (the paper's test) on the 5,000
    held-out float64 episodes of seed 0 in its own preset and task mode, by both criteria, with fuel;
    read from the ``asteroid-gnc evaluate --json`` summaries in ``reports/policies/``."""
    rows, cmds = [], []
    for name, preset, act, purpose in POLICY_EVALUATIONS:
        cmd = _eval_cmd(name, preset, act)
        rel = cmd.split("--json ")[1]
        path = os.path.join(root, rel)
        if not os.path.isfile(path):
            raise SyncError(f"{rel} is missing: {cmd}")
        with open(path, encoding="utf-8") as f:
            s = json.load(f)
        if (s["policy"], s["preset"], s["seed"], s["dtype"], s["episodes"]) != (name, preset, 0, "float64", 5000):
            raise SyncError(f"{rel} is not the output of {cmd}")
        mode = _observation(root, name)["task.target"]
        contact = s["causes"].get("contact", 0)
        fuel = s["fuel_kg"]
        rows.append(
            f"| `{name}` | {mode} (`{preset}`) | {'sampled' if act == 'sample' else act} | {purpose} "
            f"| {_ci(s, 'good_landing')} | {_ci(s, 'good_landing_aim')} | {contact} | {fuel['mean']:.2f} / {fuel['max']:.2f} |"
        )
        cmds.append(cmd)
    return (
        "# Shipped policies\n\n"
        "Each shipped policy flown greedily (a thruster fires where its network output > 0, the paper's test; "
        "sampled: drawn from its distribution, as in training) on the 5,000 held-out float64 episodes of seed 0 "
        "of the preset it was trained for, in its own task mode. Good landing, both criteria: landed without touching the surface, speed < 10 cm/s, "
        "every body rate < 25 mrad/s; criterion paper: | |r - r_site| - d | < 1 m (the paper's Table 8); "
        "criterion aim: within 1 m of the point d = 10 m above the site (the paper's stated goal). In task "
        "mode hover both criteria are the hover criterion (within 1 m of the target point). Contact: episodes "
        "that touched the surface, of 5,000.\n\n"
        "| policy | task mode (preset) | act | for | good landing % (paper) [95 % CI] | good landing % (aim) [95 % CI] "
        "| contact | fuel kg mean / max |\n|---|---|---|---|---|---|---|---|\n"
        + "\n".join(rows)
        + "\n\nWritten by `python -m asteroid_gnc.docs_sync` from the summaries in `reports/policies/`, "
        "each written by:\n\n```\n" + "\n".join(cmds) + "\n```\n"
    )


def _eval_cmd(name: str, preset: str, act: str = "greedy") -> str:
    out = f"reports/policies/{name}{'-sampled' if act == 'sample' else ''}.json"
    return (
        f"asteroid-gnc evaluate --policy {name} --preset {preset} --episodes 5000 --seed 0 --act {act} "
        f"--dtype float64 --json {out}"
    )


def write_policies_table(root: str = ROOT) -> bool:
    """Write ``reports/policies.md`` (:func:`policies_table`); True when it changed."""
    p = os.path.join(root, "reports", "policies.md")
    text = policies_table(root)
    if text == _read(p):
        return False
    with open(p, "w", encoding="utf-8") as f:
        f.write(text)
    return True


def _observation(root: str, name: str) -> dict:
    from .policies.trained import training_observation, training_value

    path = os.path.join(root, "src", "asteroid_gnc", "policies", f"{name}.npz")
    out = training_observation(path, _meta(root, name))
    out["task.realign_deg"] = training_value(path, "task.realign_deg")
    return out


def policy_contract(root: str = ROOT) -> str:
    """The observation contract of each shipped policy, from its metadata: the fields
    ``env.OBSERVATION_FIELDS`` (reference speed v0 and time constant tau of t_go, task mode, frame of
    the seeker angles and attitude), the platform re-alignment, the network and the training command."""
    rows = []
    for name in _shipped(root):
        m = _meta(root, name)
        o = _observation(root, name)
        frame = o["task.seeker_frame"]
        frame = {
            "inertial": "fixed in inertial space (the body frame at the start)",
            "asteroid": "carried by the asteroid (as believed on board)",
        }.get(frame, frame)
        realign = "-" if o["task.target"] == "site" else f"{o['task.realign_deg']:g}"
        prov = m.get("provenance") or {}
        cmd = f"`{prov['command']}`" if prov.get("command") else "-"
        hidden = m["sizes"][1] if m.get("recurrent") else "-"
        rows.append(
            f"| `{name}` | `{m.get('env_preset')}` | {o['task.target']} | {frame} | {realign} | {o['reward.v0_ms']:g} "
            f"| {o['reward.tau_s']:g} | {m.get('arch')}, {m.get('dist') or 'gaussian'}, {m.get('policy_params'):,} "
            f"| {hidden} | {cmd} |"
        )
    return (
        "| policy | trained on preset | task mode | frame of the seeker angles and attitude | platform re-aligned "
        "at deg | v0 m/s | tau s | network, thrusters, parameters | GRU state size | trained by |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n" + "\n".join(rows)
    )


def _shipped(root: str) -> list[str]:
    d = os.path.join(root, "src", "asteroid_gnc", "policies")
    return sorted(
        f[:-5] for f in os.listdir(d) if f.endswith(".json") and os.path.isfile(os.path.join(d, f[:-5] + ".npz"))
    )


def _chain(m: dict) -> list[tuple[str, int]]:
    """(stage folder, env-steps) of a policy's training chain, first stage first, from ``init_from``."""
    out, x = [], m.get("init_from")
    while x:
        path = x.get("path") or ""
        stage = os.path.basename(path) if x.get("from_policy_file") else os.path.basename(os.path.dirname(path))
        out.append((stage or "?", int(x.get("env_steps") or 0)))
        x = x.get("parent_init_from")
    return out[::-1]


def _validation_set(sets: dict | None) -> str:
    """How a recipe's validation changed its preset: its field model, widened ranges (any other field)."""
    sets = dict(sets or {})
    out = [f"{sets.pop('asteroid.mesh_field')} field"] if "asteroid.mesh_field" in sets else []
    return "".join(f", {x}" for x in out + (["widened ranges"] if sets else []))


def policy_training(root: str = ROOT) -> str:
    """How each shipped policy was trained, from its metadata: the recipe and command, the stages
    (``init_from``; the env-steps of each stage up to the checkpoint the next one started from), the
    totals (``total_all_stages``: env-steps and the trainer's wall clock, periodic tests included), the
    candidate the recipe's validation chose and its validation figures."""
    rows = []
    for name in _shipped(root):
        m = _meta(root, name)
        prov = m.get("provenance") or {}
        stages = [f"{d} {n / 1e6:.1f} M" for d, n in _chain(m)]
        chosen = prov.get("chosen")
        last = chosen.split("/")[0] if chosen else "last stage"
        stages.append(f"{last} {int(m.get('env_steps') or 0) / 1e6:.1f} M")
        tot = m.get("total_all_stages") or {}
        v = (prov.get("validation") or {}).get(chosen)
        if v:
            val = (
                f"{v['good_landing_pct']:.2f} / {v['good_landing_aim_pct']:.2f} ({v['act']}, {v['episodes']:,} "
                f"{v['dtype']} episodes of seed {v['seed']}, preset `{v['preset']}`{_validation_set(v.get('set'))})"
            )
        else:
            val = "-"
        recipe = f"`{prov['recipe']}`" if prov.get("recipe") else "- (hand-started stages)"
        rows.append(
            f"| `{name}` | {recipe} | {', '.join(stages)} | {int(tot.get('env_steps') or 0) / 1e6:.1f} M "
            f"| {float(tot.get('wall_s') or 0) / 60:.0f} | `{chosen or 'policy.npz'}` | {val} |"
        )
    machine = sorted({_meta(root, n).get("machine", "?") for n in _shipped(root)})
    return (
        "| policy | recipe | stages (env-steps to the chosen or next stage's start) | env-steps | wall min "
        "| chosen | validation % (paper / aim) |\n|---|---|---|---|---|---|---|\n"
        + "\n".join(rows)
        + f"\n\nMachine: {'; '.join(machine)}."
    )


#: name -> function(root) -> Markdown, for blocks ``<!-- include generated:NAME -->``

#: the policies flown in Basilisk for docs/results.md: (policy, report stem, config overrides), each
#: report ``reports/basilisk/<stem>.json`` written by :func:`_basilisk_cmd`
#: (policy, report stem, --set overrides, seed): seed 0 for each, then held-back seeds
BASILISK_RUNS = (
    ("aim", "aim", {}, 0),
    ("compact", "compact", {}, 0),
    ("aim", "aim-range-scale", {"task.range_scale_estimate": True}, 0),
    ("aim", "aim-seed2", {}, 2),
    ("aim", "aim-seed3", {}, 3),
    ("compact", "compact-seed2", {}, 2),
    ("aim", "aim-range-scale-seed2", {"task.range_scale_estimate": True}, 2),
    ("aim", "aim-range-scale-seed3", {"task.range_scale_estimate": True}, 3),
)


def _basilisk_cmd(name: str, stem: str | None = None, sets: dict | None = None, seed: int = 0) -> str:
    stem = stem or name
    opts = "".join(f" --set {k}={str(v).lower() if isinstance(v, bool) else v}" for k, v in (sets or {}).items())
    return (
        f"asteroid-gnc basilisk --policy {name} --episodes 200 --seed {seed}{opts} "
        f"--json reports/basilisk/{stem}.json --csv reports/basilisk/{stem}.csv"
    )


def _report_json(root: str, rel: str, cmd: str) -> dict:
    """The JSON report ``rel`` (relative to ``root``); SyncError naming ``cmd``, the command that writes
    it, when it is missing."""
    path = os.path.join(root, rel)
    if not os.path.isfile(path):
        raise SyncError(f"{rel} is missing: {cmd}")
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def basilisk_table(root: str = ROOT) -> str:
    """The shipped policies flown in Basilisk beside asteroid_gnc on the same episodes: both criteria,
    failures by the policy's own criterion, terminal position and speed, fuel, and the per-episode
    agreement of the two simulators; read from the ``asteroid-gnc basilisk --json`` files in
    ``reports/basilisk/``."""
    rows, agree, cmds = [], [], []
    for name, stem, sets, seed in BASILISK_RUNS:
        cmd = _basilisk_cmd(name, stem, sets, seed)
        rel = f"reports/basilisk/{stem}.json"
        doc = _report_json(root, rel, cmd)
        ov = doc["basilisk"]["overrides"]
        if (doc["policy"], doc["episodes"], doc["seed"]) != (name, 200, seed) or any(
            ov.get(k) != v for k, v in sets.items()
        ):
            raise SyncError(f"{rel} is not the output of {cmd}")
        label = f"`{name}`" + "".join(f" + `{k}={str(v).lower()}`" for k, v in sets.items()) + f", seed {seed}"
        crit = doc["criterion"]
        for sim, sim_label in (("basilisk", "Basilisk"), ("asteroid_gnc", "asteroid_gnc")):
            s = doc[sim]
            fails = s[f"failures_{crit}"]
            fl = ", ".join(f"{k} {v}" for k, v in fails.items()) or "none"
            pos, vel, fuel = s["terminal_position_cm"], s["terminal_velocity_cms"], s["fuel_kg"]
            rows.append(
                f"| {label} ({crit}) | {sim_label} | {_ci(s, 'good_landing')} | {_ci(s, 'good_landing_aim')} | {fl} "
                f"| {pos['mean']:.1f} / {pos['max']:.1f} | {vel['mean']:.1f} / {vel['max']:.1f} | {fuel['mean']:.3f} |"
            )
        a = doc["agreement"]
        dr = a["terminal_position_difference_m"]
        first = a["first_command_difference_step"]
        first_txt = f"{first['median']:.0f} (min {first['min']:.0f})" if first else "-"
        agree.append(
            f"| {label} | {a['episodes']} | {dr['median']:.3f} / {dr['p90']:.3f} / {dr['max']:.3f} "
            f"| {a['fuel_difference_kg']['mean']:+.4f} | {a['same_cause']} | {a[f'same_verdict_{crit}']} "
            f"| {first_txt} |"
        )
        cmds.append(cmd)
    st = doc["settings"]
    return (
        f"Basilisk {st['bsk_version']} (RK4 {st['bsk_dt_s']:g} s, `PolyhedralGravityModel` on {st['mesh_faces']} faces) "
        f"beside asteroid_gnc (RK4 {st['dt_s']:g} s, exact ellipsoid), the same 200 episodes of each seed flown "
        "greedily by the same flight software (`PolicyRuntime`); each policy in its own task mode and judged "
        "by its own criterion (in brackets).\n\n"
        "| policy (criterion) | simulator | good landing % (paper) [95 % CI] | good landing % (aim) [95 % CI] "
        "| failures | position cm mean / max | speed cm/s mean / max | fuel kg mean |\n"
        "|---|---|---|---|---|---|---|---|\n" + "\n".join(rows) + "\n\n"
        "Agreement per episode (terminal position difference between the simulators, fuel Basilisk - ours, "
        "episodes with the same termination cause and the same verdict, the first 6 s guidance step whose "
        "thruster command differs):\n\n"
        "| policy | episodes | position difference m median / p90 / max | fuel difference kg mean | same cause "
        "| same verdict | first differing command (median step) |\n|---|---|---|---|---|---|---|\n"
        + "\n".join(agree)
        + "\n\nWritten by `python -m asteroid_gnc.docs_sync` from the files in `reports/basilisk/`, each written by:"
        "\n\n```\n" + "\n".join(cmds) + "\n```"
    )


#: the mesh-body Monte Carlos of docs/results.md: (policy, preset, episodes, seed, block store or None),
#: each ``reports/shapes/<policy>-<preset>.json`` written by :func:`_shape_cmd`
SHAPE_RUNS = (
    ("aim", "irregular", 1000, 0, None),
    ("aim", "itokawa", 200, 0, None),
    ("aim", "eros-shaped", 200, 0, None),
    ("aim-itokawa", "itokawa", 5000, 3, "reports/shapes/mc/aim-itokawa-itokawa-seed3"),
)


def _shape_cmd(policy: str, preset: str, episodes: int, seed: int, store: str | None) -> str:
    stem = f"reports/shapes/{policy}-{preset}"
    tail = f"--store {store}" if store else f"--figures {stem}"
    return (
        f"asteroid-gnc evaluate --policy {policy} --preset {preset} --episodes {episodes} --seed {seed} --act greedy "
        f"--json {stem}.json --csv {stem}.csv {tail}"
    )


def shapes_table(root: str = ROOT) -> str:
    """The shipped ``aim`` (trained on ellipsoids) and ``aim-itokawa`` (fine-tuned on Itokawa's grid
    surrogate) flown on the mesh-body presets, read from the ``evaluate --json`` files in
    ``reports/shapes/``: both criteria, the share of episodes feasible by the navigation floor and a
    reachable site, the rate among them, failures, contacts (with the Wilson upper bound of their
    rate), sites, fuel."""
    from .evaluation import wilson_interval

    rows, cmds = [], []
    for policy, preset, episodes, seed, store in SHAPE_RUNS:
        cmd = _shape_cmd(policy, preset, episodes, seed, store)
        rel = f"reports/shapes/{policy}-{preset}.json"
        s = _report_json(root, rel, cmd)
        if (s["policy"], s["preset"], s["episodes"], s["seed"], s["dtype"]) != (
            policy,
            preset,
            episodes,
            seed,
            "float64",
        ):
            raise SyncError(f"{rel} is not the output of {cmd}")
        fails = ", ".join(f"{k} {v}" for k, v in s["failures_aim"].items()) or "none"
        # the site keys: in files written since evaluate --json carries them
        sites = f"{s['site_rejected_pct']:.2f} / {s['site_unreachable_episodes']}" if "site_rejected_pct" in s else "-"
        contacts = s.get("causes", {}).get("contact", 0)
        rows.append(
            f"| `{policy}` | `{preset}` | {episodes} | {seed} | {_ci(s, 'good_landing_aim')} | {_ci(s, 'good_landing')} "
            f"| {s['floor_feasible_pct']:.2f} | {_ci(s, 'good_landing_aim_of_feasible')} | {fails} "
            f"| {contacts} (< {100 * wilson_interval(contacts, episodes)[1]:.2f} %) | {sites} "
            f"| {s['miss_aim_point_cm']['mean']:.1f} | {s['fuel_kg']['mean']:.3f} |"
        )
        cmds.append(cmd)
    return (
        "The shipped `aim` (trained on ellipsoids only) and `aim-itokawa` (`aim` fine-tuned on Itokawa's grid "
        "surrogate) flown greedily, float64, on the mesh-body presets, exact polyhedral gravity and hull-mesh "
        "contact; contact with the 95 % Wilson upper bound of its rate.\n\n"
        "| policy | preset | episodes | seed | good landing % (aim) [95 % CI] | good landing % (paper) [95 % CI] "
        "| feasible % (floor and site) | aim, of feasible % [95 % CI] | failures (aim) | contact "
        "| sites rejected % / unreachable episodes | miss cm mean | fuel kg mean |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n" + "\n".join(rows) + "\n\n"
        "Written by `python -m asteroid_gnc.docs_sync` from the files in `reports/shapes/`, each written by:"
        "\n\n```\n" + "\n".join(cmds) + "\n```"
    )


GENERATORS = {
    "policy-contract": policy_contract,
    "policy-training": policy_training,
    "basilisk": basilisk_table,
    "shapes": shapes_table,
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m asteroid_gnc.docs_sync", description=__doc__.split("\n")[0])
    ap.add_argument("--check", action="store_true", help="change nothing; exit 1 naming every stale block")
    ap.add_argument("--root", default=ROOT, help="repository root (default: this checkout)")
    args = ap.parse_args(argv)
    try:
        if args.check:
            bad = stale(args.root)
            for b in bad:
                print(f"stale: {b}")
            return 1 if bad else 0
        for p in sync(args.root):
            print(f"wrote {p}")
    except SyncError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
