"""Figures for Monte Carlo results (matplotlib, Agg backend; PNG files).

* :func:`plot_trajectory`: one episode like the paper's Fig. 6: position in the asteroid frame,
  velocity, attitude change, body rates, seeker angles, thrust, and the angle between body Z and
  the velocity (Theta_BV).
* :func:`plot_histograms`: terminal errors and fuel over the landed episodes.
"""

from __future__ import annotations

import os

import numpy as np


def pyplot():
    """matplotlib.pyplot on the file-only Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_png(fig, path: str, dpi: int) -> None:
    """Render ``fig`` to PNG in memory and write it atomically (temporary file + rename)."""
    import io

    from .learning.checkpoint import atomic_write_bytes

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    atomic_write_bytes(path, buf.getvalue())


def save_figure(plt, fig, path: str, title: str) -> str:
    """Title, lay out and write ``fig`` to ``path`` (PNG, 90 dpi, atomically), then close it."""
    fig.suptitle(title)
    fig.tight_layout()
    try:
        write_png(fig, path, 90)
    finally:
        plt.close(fig)
    return path


def plot_trajectory(rec: dict, path: str, title: str = "") -> str:
    """Write the sample-trajectory figure of one recorded episode to ``path`` (PNG)."""
    plt = pyplot()
    t = rec["t_s"]
    fig, ax = plt.subplots(4, 2, figsize=(11, 12))
    ax = ax.ravel()
    lab = ("x", "y", "z")
    for i in range(3):
        ax[0].plot(t, rec["r_A"][:, i] - rec["site_A"][i], label=lab[i])
        ax[1].plot(t, 100 * rec["v_A"][:, i], label=lab[i])
        ax[3].plot(t, 1e3 * rec["w_B"][:, i], label=lab[i])
    ax[0].set_ylabel("position from site, A frame [m]")
    ax[1].set_ylabel("velocity, A frame [cm/s]")
    for i, n in enumerate(("w", "x", "y", "z")):
        ax[2].plot(t, rec["obs"][:, 6 + i], label=f"dq_{n} (measured)")
    ax[2].set_ylabel("attitude change dq")
    ax[3].set_ylabel("body rate [mrad/s]")
    ax[4].plot(t, np.degrees(rec["theta_u"]), label="theta_u")
    ax[4].plot(t, np.degrees(rec["theta_v"]), label="theta_v")
    ax[4].set_ylabel("seeker angles (true) [deg]")
    firing = rec["thrust"]
    ax[5].imshow(
        firing.T, aspect="auto", interpolation="nearest", cmap="Greys", extent=[t[0], t[-1], firing.shape[1] + 0.5, 0.5]
    )
    ax[5].set_ylabel("thruster firing (1-12)")
    ax[6].plot(t, np.degrees(rec["theta_bv"]))
    ax[6].set_ylabel("Theta_BV: body Z to velocity [deg]")
    ax[7].plot(t, np.linalg.norm(rec["r_A"] - rec["site_A"], axis=1))
    ax[7].set_yscale("log")
    ax[7].set_ylabel("range to site [m]")
    for a in ax:
        a.set_xlabel("t [s]")
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7)
        a.grid(alpha=0.3)
    return save_figure(plt, fig, path, title or f"sample trajectory ({rec['cause']})")


def plot_histograms(results: dict, path: str, title: str = "") -> str:
    """Histograms of terminal position, speed, worst rate and fuel over the landed episodes."""
    from .env import LANDED

    plt = pyplot()
    landed = np.asarray(results["cause"]) == LANDED
    items = [
        ("position_error_m", 100, "terminal position [cm]"),
        ("speed_ms", 100, "terminal velocity [cm/s]"),
        ("max_rate_rads", 1e3, "worst-axis |rate| [mrad/s]"),
        ("fuel_kg", 1, "fuel [kg]"),
        ("miss_aim_point_m", 100, "miss from aim point [cm]"),
        ("arrival_angle_rad", 180 / np.pi, "arrival angle [deg]"),
    ]
    fig, ax = plt.subplots(2, 3, figsize=(12, 6))
    for a, (k, s, lab) in zip(ax.ravel(), items):
        x = np.asarray(results[k])[landed] * s
        if x.size:
            a.hist(x, bins=40)
        a.set_xlabel(lab)
        a.grid(alpha=0.3)
    return save_figure(plt, fig, path, title or f"{int(landed.sum())} landed of {landed.size}")


def read_log(run_dir: str) -> list[dict]:
    """Rows of ``run_dir/log.jsonl``."""
    import json

    path = os.path.join(run_dir, "log.jsonl")
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no training log")
    with open(path) as f:
        lines = [(i, ln) for i, ln in enumerate(f, start=1) if ln.strip()]
    rows = []
    for j, (i, ln) in enumerate(lines):
        try:
            rows.append(json.loads(ln))
        except ValueError:
            if j == len(lines) - 1:  # a torn last line: a trainer killed while writing it
                break
            raise ValueError(f"{path}: line {i} is not valid JSON (corrupt log)") from None
    if not rows:
        raise ValueError(f"{path}: empty training log")
    return rows


def plot_training(run_dir: str, out_dir: str | None = None) -> list[str]:
    """The paper's learning curves (Figs. 3-5) from a run's log: episode reward statistics per
    update, terminal position and terminal speed of landed episodes, and the greedy test's
    good-landing rate against env-steps. Returns the written paths."""
    import numpy as np

    plt = pyplot()
    rows = read_log(run_dir)
    out_dir = out_dir or run_dir
    os.makedirs(out_dir, exist_ok=True)
    steps = np.array([r["env_steps"] for r in rows]) / 1e6

    def col(k):
        return np.array([r.get(k, np.nan) for r in rows], float)

    none_landed = col("landed") <= 0  # terminal statistics undefined there

    def tcol(k):
        c = col(k)
        c[none_landed] = np.nan
        return c

    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))
    a = ax[0, 0]
    a.plot(steps, col("episode_return"), label="mean")
    a.fill_between(
        steps,
        col("episode_return") - col("episode_return_std"),
        col("episode_return") + col("episode_return_std"),
        alpha=0.25,
        label="+- 1 std",
    )
    a.plot(steps, col("episode_return_min"), lw=0.5, label="min")
    a.plot(steps, col("episode_return_max"), lw=0.5, label="max")
    a.set(xlabel="env-steps [M]", ylabel="episode reward", title="Rewards (Fig. 3)")
    a.legend(fontsize=7)
    for a, key, limit, ylabel, title in (
        (ax[0, 1], "miss_landed", 1.0, "terminal position error [m]", "Terminal position (Fig. 4)"),
        (ax[1, 0], "speed_landed", 0.1, "terminal speed [m/s]", "Terminal velocity (Fig. 5)"),
    ):
        unit = "_m" if key == "miss_landed" else "_ms"
        a.semilogy(steps, tcol(key + unit), label="mean")
        a.semilogy(steps, tcol(key + "_max" + unit), lw=0.5, label="max")
        a.axhline(limit, color="k", ls=":", lw=0.8)
        a.set(xlabel="env-steps [M]", ylabel=ylabel, title=title)
        a.legend(fontsize=7)
    a = ax[1, 1]
    a.plot(steps, 100 * col("good_landing"), lw=0.6, label="training episodes (stochastic)")
    t = ~np.isnan(col("test/good_landing"))
    if t.any():
        a.plot(
            steps[t],
            100 * col("test/good_landing")[t],
            "o-",
            ms=3,
            label="greedy test (held-out episodes, test preset)",
        )
    a.set(xlabel="env-steps [M]", ylabel="good landing [%]", ylim=(0, 101), title="Good landing")
    a.legend(fontsize=7)
    wall_min = col("wall_s") / 60.0
    if len(steps) > 1 and np.all(np.diff(steps) > 0) and np.all(np.diff(wall_min) >= 0):
        top = a.secondary_xaxis(
            "top", functions=(lambda x: np.interp(x, steps, wall_min), lambda w: np.interp(w, wall_min, steps))
        )
        top.set_xlabel("wall time [min]", fontsize=8)
    fig.tight_layout()
    p1 = os.path.join(out_dir, "training.png")
    try:
        write_png(fig, p1, 110)
    finally:
        plt.close(fig)
    return [p1]


def _draw_scene(ax, axes_m, site_A, traj_A, title="", faces_A=None):
    """Ellipsoid x^2/a^2 + y^2/b^2 + z^2/c^2 = 1 [m] (or the mesh ``faces_A`` (F, 3, 3) [m] of a mesh
    body), the landing site and a path, asteroid frame."""
    a, b, c = (float(x) for x in axes_m)
    if faces_A is not None:
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        light = np.array([0.4, -0.5, 0.77])
        nrm = np.cross(faces_A[:, 1] - faces_A[:, 0], faces_A[:, 2] - faces_A[:, 0])
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        shade = 0.35 + 0.65 * np.clip(nrm @ (light / np.linalg.norm(light)), 0.0, 1.0)
        base = np.array([0.82, 0.71, 0.55])
        ax.add_collection3d(
            Poly3DCollection(faces_A, facecolors=np.outer(shade, base), edgecolors="none", alpha=0.55, linewidths=0)
        )
    else:
        u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 40), np.linspace(0, np.pi, 20))
        ax.plot_surface(
            a * np.cos(u) * np.sin(v),
            b * np.sin(u) * np.sin(v),
            c * np.cos(v),
            color="tan",
            alpha=0.35,
            linewidth=0.2,
            edgecolor="sienna",
            shade=True,
        )
    ax.scatter(*site_A, color="red", s=25, label="landing site", depthshade=False)
    if traj_A is not None and len(traj_A):
        ax.plot(traj_A[:, 0], traj_A[:, 1], traj_A[:, 2], color="tab:blue", lw=1.2, label="spacecraft path")
        ax.scatter(*traj_A[-1], color="tab:blue", s=18, depthshade=False)
    pts = np.vstack(
        [np.array([[a, b, c], [-a, -b, -c]]), traj_A if traj_A is not None and len(traj_A) else np.zeros((0, 3))]
    )
    lo, hi = pts.min(0), pts.max(0)
    mid, half = (lo + hi) / 2, (hi - lo).max() / 2
    ax.set(
        xlim=(mid[0] - half, mid[0] + half),
        ylim=(mid[1] - half, mid[1] + half),
        zlim=(mid[2] - half, mid[2] + half),
        xlabel="x_A [m]",
        ylabel="y_A [m]",
        zlabel="z_A [m]",
    )
    ax.set_box_aspect((1, 1, 1))
    if title:
        ax.set_title(title, fontsize=9)


def plot_asteroid_3d(rec: dict, others: list[dict], path: str, title: str = "") -> str:
    """Left: episode ``rec`` in 3-D in its asteroid's frame (ellipsoid, site, path). Right: the
    approach paths of ``rec`` and ``others`` (each on its own asteroid) in their sites' local frames:
    height along the surface normal against horizontal distance from the site [m]."""
    plt = pyplot()
    fig = plt.figure(figsize=(12, 5.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    _draw_scene(
        ax,
        rec["axes_m"],
        rec["site_A"],
        rec["r_A"],
        f"episode 0: {rec['cause']}, "
        + ("semi-extents" if "mesh_faces_A" in rec else "axes")
        + f" {np.round(rec['axes_m']).astype(int)} m",
        rec.get("mesh_faces_A"),
    )
    ax.legend(fontsize=7, loc="upper left")
    ax2 = fig.add_subplot(1, 2, 2)
    for r in [rec, *others]:
        n = r["normal_A"] if "normal_A" in r else r["site_A"] / np.linalg.norm(r["site_A"])
        rel = r["r_A"] - r["site_A"]
        h = rel @ n
        horiz = np.linalg.norm(rel - np.outer(h, n), axis=1)
        ax2.plot(horiz, h, lw=0.8, color="tab:green" if r["cause"] == "landed" else "tab:red")
    ax2.set(
        xlabel="horizontal distance from site [m]",
        ylabel="height above site along normal [m]",
        title=f"{1 + len(others)} approaches, each on its own asteroid (green landed, red not)",
    )
    ax2.grid(alpha=0.3)
    return save_figure(plt, fig, path, title)


def render_scene_rgb(
    axes_m: np.ndarray, site_A: np.ndarray, traj_A: np.ndarray, size_px: int = 480, title: str = ""
) -> np.ndarray:
    """The 3-D scene of :func:`_draw_scene` as an RGB uint8 array (size_px, size_px, 3)."""
    plt = pyplot()
    fig = plt.figure(figsize=(size_px / 100, size_px / 100), dpi=100)
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    _draw_scene(ax, axes_m, site_A, np.asarray(traj_A), title)
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return img


def animate_episode(rec: dict, path: str, frames: int = 48, fps: int = 12) -> str:
    """A GIF of one recorded episode: the spacecraft's path growing over the asteroid (asteroid frame)."""
    from PIL import Image

    n = len(rec["t_s"])
    idx = np.unique(np.linspace(1, n, min(frames, n)).astype(int))
    imgs = [
        Image.fromarray(
            render_scene_rgb(
                rec["axes_m"],
                rec["site_A"],
                rec["r_A"][:k],
                420,
                f"t = {rec['t_s'][k - 1]:.0f} s, range {np.linalg.norm(rec['r_A'][k - 1] - rec['site_A']):.1f} m",
            )
        )
        for k in idx
    ]
    import io

    from .learning.checkpoint import atomic_write_bytes

    buf = io.BytesIO()
    imgs[0].save(
        buf, format="GIF", save_all=True, append_images=imgs[1:] + [imgs[-1]] * fps, duration=int(1000 / fps), loop=0
    )
    atomic_write_bytes(path, buf.getvalue())
    return path
