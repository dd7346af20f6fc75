"""Independent check of recorded trajectories against the asteroid's surface.

Flies ``--episodes`` episodes of a policy (the same episodes as ``asteroid-gnc evaluate`` with the same
seed), records every guidance step, and checks each recorded state without the simulator's contact
code: the centre of mass's distance to the ellipsoid (closest point by bisection on the Lagrange
multiplier), and 6 x 21 x 21 sampled points of the 2 m hull (scipy rotations) inside the ellipsoid.
Prints how many episodes came within 1 m / inside, and how many of those the harness scored as a good
landing (criterion paper), which must be 0.

Usage: .venv/bin/python scripts/contact_check.py [--policy compact] [--episodes 1000] [--seed 0] [--act greedy]
"""

import argparse
import os

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

import asteroid_gnc  # noqa: E402

asteroid_gnc.enable_x64()
from asteroid_gnc.env import Env  # noqa: E402
from asteroid_gnc.evaluation import record_episodes  # noqa: E402
from asteroid_gnc.policies import make_policy  # noqa: E402


def distance_to_ellipsoid(p, axes):
    """Euclidean distance [m] from points p (n, 3) outside or on the ellipsoid to its surface: the
    closest point x_i = p_i a_i^2 / (a_i^2 + t), t >= 0 the root of sum x_i^2 / a_i^2 = 1 (bisection);
    negative (minus the depth bound 0) for points inside."""
    a2 = axes**2
    inside = np.sum(p**2 / a2, -1) < 1.0
    lo, hi = np.zeros(len(p)), np.full(len(p), 1e9)
    for _ in range(200):
        t = 0.5 * (lo + hi)
        g = np.sum(p**2 * a2 / (a2 + t[:, None]) ** 2, -1) - 1.0
        lo, hi = np.where(g > 0, t, lo), np.where(g > 0, hi, t)
    x = p * a2 / (a2 + t[:, None])
    d = np.linalg.norm(p - x, axis=-1)
    return np.where(inside, -1.0, d)


def hull_points(half, k=21):
    g = np.linspace(-half, half, k)
    a, b = [m.ravel() for m in np.meshgrid(g, g, indexing="ij")]
    out = []
    for ax in range(3):
        for s in (-half, half):
            cols = [None] * 3
            cols[ax] = np.full_like(a, s)
            o = [i for i in range(3) if i != ax]
            cols[o[0]], cols[o[1]] = a, b
            out.append(np.stack(cols, -1))
    return np.concatenate(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--policy", default="compact")
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--act", default="greedy", choices=["greedy", "sample"])
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE")
    args = ap.parse_args()
    from asteroid_gnc.overrides import parse_value

    over = {k: parse_value(v) for k, v in (s.split("=", 1) for s in args.set)}
    env = Env(args.preset, **over)
    pol = make_policy(args.policy, env, mode=args.act)
    tank = np.asarray(env.config.spacecraft.tank_position_m)
    pts0 = hull_points(0.5 * env.config.spacecraft.side_m)
    near = inside = good = good_near = good_inside = 0
    causes = {}
    for start in range(0, args.episodes, 250):
        eps = list(range(start, min(start + 250, args.episodes)))
        for rec in record_episodes(env, pol, args.seed, eps):
            axes = rec["axes_m"]
            d_com = distance_to_ellipsoid(rec["r_A"], axes)
            C_NA = Rotation.from_quat(np.roll(rec["q_AN"], -1, axis=-1)).as_matrix()
            C_NB = Rotation.from_quat(np.roll(rec["q_BN"], -1, axis=-1)).as_matrix()
            C_AB = np.einsum("nki,nkj->nij", C_NA, C_NB)
            m = rec["mass_kg"]
            r_com = (rec["m0_kg"] * rec["com0_B"][None] - (rec["m0_kg"] - m)[:, None] * tank[None]) / m[:, None]
            P = rec["r_A"][:, None, :] + np.einsum("nij,npj->npi", C_AB, pts0[None] - r_com[:, None, :])
            hull_in = np.any(np.sum(P**2 / axes**2, -1) < 1.0)
            is_near = np.any(d_com < 1.0)
            near += is_near
            inside += hull_in
            good += rec["good_landing"]
            good_near += rec["good_landing"] and is_near
            good_inside += rec["good_landing"] and hull_in
            causes[rec["cause"]] = causes.get(rec["cause"], 0) + 1
    print(
        f"contact_check policy={args.policy} act={args.act} preset={args.preset} seed={args.seed} "
        f"episodes={args.episodes} good_landing={good} com_within_1m={near} hull_inside={inside} "
        f"good_with_com_within_1m={good_near} good_with_hull_inside={good_inside} causes={causes}"
    )


if __name__ == "__main__":
    main()
