"""How far the site's local vertical turns during an approach: the geometry behind surface contact.

A seeker platform stabilized in the inertial frame N (the paper's) holds the line of sight fixed in N
when the seeker angles are held at zero. The landing site's outward normal n is fixed in the
asteroid frame A, which turns. After T seconds, a spacecraft that kept the start's inertial line of
sight l_N arrives at the angle

    arrival(T) = arccos( (C_AN(T) l_N) . n_A )

from the local vertical. No policy is flown: only the episodes' starting states (the same episodes as
``asteroid-gnc evaluate --seed S``) and the asteroid's own attitude, propagated by the simulator's RK4
with the spacecraft unpowered (its state does not enter C_AN). With the shipped policies' ~2,200 s
approach the mean (35 deg) and the tail above ~80 deg (where the 2 m hull touches the surface on the
10 m sphere) match what the Monte Carlo measures; shorter approaches turn the vertical less.

Usage: .venv/bin/python scripts/arrival_geometry.py [--preset paper] [--episodes 2000] [--seed 0]
"""

import argparse

import numpy as np

import asteroid_gnc

asteroid_gnc.enable_x64()
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from asteroid_gnc.env import Env  # noqa: E402
from asteroid_gnc.physics import dynamics  # noqa: E402
from asteroid_gnc.physics import quaternion as quat  # noqa: E402

T_GRID_S = (500, 700, 1000, 1500, 2000, 2200, 2500, 3000)
LIMITS_DEG = (60, 70, 75, 80)


def arrival_angles(env: Env, episodes: int, seed: int, every_s: float = 100.0, until_s: float = 3000.0):
    """(start angle (n,), times (k,), arrival angle (n, k)) [deg, s] of the inertial-LOS approach."""
    dt = env.config.sim.dt_s
    per = int(round(every_s / dt))
    k = int(round(until_s / every_s))
    base = jax.random.PRNGKey(seed)

    def one(i):
        kp, kr, _, _ = jax.random.split(jax.random.fold_in(base, i), 4)  # as evaluation.monte_carlo
        p = env.sample_params(kp)
        st, _ = env.reset(kr, p)
        x = st.phys
        l_A = (x.r_A - p.site_A) / jnp.linalg.norm(x.r_A - p.site_A)  # from the site to the spacecraft
        l_N = quat.to_dcm(x.q_AN) @ l_A  # to_dcm(q_AN) = dcm_NA

        def body(c, _):
            t, xx = c
            t, xx, _ = dynamics.rk4_steps(env.model, p.phys, t, xx, jnp.zeros(env.n_thrusters, env.dtype), dt, per)
            return (t, xx), jnp.dot(quat.to_dcm(xx.q_AN).T @ l_N, p.normal_A)

        _, cos_t = jax.lax.scan(body, (st.t, x), None, length=k)
        return jnp.dot(l_A, p.normal_A), cos_t

    cos0, cos_t = jax.jit(jax.vmap(one))(jnp.arange(episodes))
    deg = lambda c: np.degrees(np.arccos(np.clip(np.asarray(c), -1.0, 1.0)))  # noqa: E731
    return deg(cos0), every_s * np.arange(1, k + 1), deg(cos_t)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--episodes", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    if a.episodes < 1:
        ap.error("--episodes must be >= 1")
    env = Env(a.preset, **{"sim.dtype": "float64"})
    a0, times, ang = arrival_angles(env, a.episodes, a.seed)
    print(f"preset {a.preset}, {a.episodes} episodes of seed {a.seed}")
    print(
        f"start: angle from the local vertical mean {a0.mean():.1f} deg, 99th percentile "
        f"{np.percentile(a0, 99):.1f}, max {a0.max():.1f}"
    )
    print("| approach time s | arrival angle mean deg | " + " | ".join(f"> {x} deg %" for x in LIMITS_DEG) + " |")
    print("|---" * (2 + len(LIMITS_DEG)) + "|")
    for T in T_GRID_S:
        j = int(np.argmin(np.abs(times - T)))
        row = [f"{100 * np.mean(ang[:, j] > x):.2f}" for x in LIMITS_DEG]
        print(f"| {T} | {ang[:, j].mean():.1f} | " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
