"""Fly asteroid_gnc's episodes in Basilisk (AVSLab's astrodynamics simulator), the policy as flight software.

Optional extra: ``pip install 'asteroid_gnc[basilisk]'`` (``bsk``, pinned to :data:`BSK_VERSION`). Nothing here
uses Basilisk's support data (its downloads are not needed): the asteroid's shape is generated here
(:func:`ellipsoid_mesh`; :func:`write_obj` writes it as a shape file for other tools).

From one of our episodes (:class:`.scenario.EpisodeParams` and a :class:`.physics.dynamics.PhysState`) the
class :class:`BasiliskEpisode` builds a Basilisk simulation in the inertial frame N of the episode (origin at
the asteroid's centre, N = A at t = 0):

* the hub (``spacecraft.Spacecraft``), point B at the cube's geometric centre: dry mass m0 - propellant, its
  centre of mass and inertia such that hub + propellant give our m0, centre-of-mass offset com0_B and
  inertia J(m0) (:mod:`.physics.spacecraft`); the propellant is a ``fuelTank.FuelTank`` point mass (a
  constant-volume tank of radius ~0) at the feed point ``spacecraft.tank_position_m``, drained by the
  thrusters, so the mass, the centre of mass and the inertia follow our fuel-flow model;
* the 12 thrusters (``thrusterDynamicEffector``) at our positions and thrust directions, each with the
  episode's thrust (the failed thruster's scale applied) and an Isp giving our mass flow
  sum T / (Isp g_ref) with Basilisk's g = 9.80665 m/s^2; commanded on/off for each guidance period
  (``THRArrayOnTimeCmdMsg``);
* the asteroid's gravity by Basilisk's ``PolyhedralGravityModel`` on a tessellation of the episode's
  ellipsoid (:func:`ellipsoid_mesh`: vertices on the surface, GM = our mu), its attitude C_AN(t) written
  every ``dt_s`` as the body's ``J20002Pfix`` (and its rate), from our torque-free rotation
  (:func:`.physics.dynamics.rk4_step`, the integrator our simulator uses);
* solar radiation pressure as an ``extForceTorque`` force m a_srp_N with the torque c_B x F_B that moves it
  from B (where the effector applies it) to the centre of mass, updated every Basilisk step (Basilisk has no
  simpler route for a uniform acceleration).

Basilisk integrates with its own RK4 at ``bsk_dt_s`` (default 1 s, half our step). The state it reaches is
converted back to ours (:meth:`BasiliskEpisode.state`: centre of mass, asteroid frame A) and judged by our
own code: :func:`fly_episode` runs the episode through :class:`~asteroid_gnc.env.Env`'s reset and step with the
propagation replaced by Basilisk's (the seeker, virtual seeker, sensor biases and noise, the observation, the
surface contact checked every ``dt_s``, landing, the end conditions and the metrics are ours), and the policy
is flown by :class:`~asteroid_gnc.runtime.PolicyRuntime` (NumPy), greedy.

Differences from our simulator, by design: the gravity field (polyhedron instead of the exact ellipsoid;
:func:`gravity_difference` measures it), the integrator step, Basilisk's rocket-jet terms (the mass-depletion
force 2 mdot w x r_thruster and torque; ours has only J_dot w), the first-order DCM extrapolation of the
asteroid's attitude inside each ``dt_s``, the first firing after the simulation starts (the open-loop burn),
whose mass flow Basilisk's tank integrates for one sixth of a Basilisk step longer than the thrust (later pulses
drain it exactly), and, with an almost empty tank, no throttling (ours scales the thrust so the tank runs dry
exactly; Basilisk fires at full thrust until the tank is empty).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

BSK_VERSION = "2.12.1"
_G_BSK = 9.80665  # Basilisk's EARTH_GRAV [m/s^2] in the thruster mass flow
_TANK_RADIUS_M = 1e-6  # the propellant as a point mass at the feed point


def require_basilisk():
    """Import Basilisk, or raise ImportError with the install command."""
    try:
        import Basilisk  # noqa: F401
        from Basilisk.simulation import spacecraft  # noqa: F401
    except ImportError as e:
        raise ImportError(
            "Basilisk is not installed: pip install 'asteroid_gnc[basilisk]' (bsk " + BSK_VERSION + ")"
        ) from e
    import Basilisk

    return Basilisk


# ------------------------------------------------------------------------------------------------ shape
def ellipsoid_mesh(axes_m, level: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """A closed triangle mesh of the ellipsoid with semi-axes ``axes_m`` (a, b, c) [m]: an icosphere of
    subdivision ``level`` (20 * 4**level faces) scaled by the semi-axes, every vertex on the surface.
    Returns (vertices (V, 3) [m], faces (F, 3) 0-based vertex indices, counter-clockwise seen from outside)."""
    if not (isinstance(level, int) and 0 <= level <= 6):
        raise ValueError(f"mesh level must be an integer in 0 .. 6, got {level!r}")
    t = (1.0 + math.sqrt(5.0)) / 2.0
    verts = [
        (-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t),
        (0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1),
    ]  # fmt: skip
    faces = [
        (0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2),
        (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5),
        (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1),
    ]  # fmt: skip
    v = [np.asarray(p, float) / np.linalg.norm(p) for p in verts]
    for _ in range(level):
        cache: dict = {}

        def mid(i, j):
            key = (min(i, j), max(i, j))
            if key not in cache:
                m = v[i] + v[j]
                v.append(m / np.linalg.norm(m))
                cache[key] = len(v) - 1
            return cache[key]

        new = []
        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    vertices = np.asarray(v) * np.asarray(axes_m, float)
    faces = np.asarray(faces, np.int64)
    # orient every face outward (the scaling keeps the orientation; checked, not assumed)
    tri = vertices[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.einsum("ij,ij->i", normal, tri.mean(axis=1)) < 0
    faces[flip] = faces[flip][:, ::-1]
    return vertices, faces


def write_obj(path: str, vertices_m: np.ndarray, faces: np.ndarray) -> None:
    """Write a mesh as a Wavefront .obj in kilometres (Basilisk's reader converts km to m), 1-based faces."""
    with open(path, "w") as f:
        for p in np.asarray(vertices_m) / 1e3:
            f.write(f"v {float(p[0])!r} {float(p[1])!r} {float(p[2])!r}\n")
        for a, b, c in np.asarray(faces) + 1:
            f.write(f"f {a} {b} {c}\n")


def polyhedral_model(axes_m, mu_m3s2: float, level: int = 3, mesh=None):
    """Basilisk's ``PolyhedralGravityModel`` of the tessellated ellipsoid (:func:`ellipsoid_mesh`, set as its
    vertices [m] and 1-based facets, as Basilisk's shape-file reader does), initialized with GM = ``mu_m3s2``
    [m^3/s^2] (its density follows from the polyhedron's volume). ``mesh`` = (vertices [m], faces 0-based):
    that polyhedron instead (a mesh body's own, the one our simulator flies)."""
    require_basilisk()
    from Basilisk.simulation import polyhedralGravityModel

    vertices, faces = ellipsoid_mesh(axes_m, level) if mesh is None else (np.asarray(mesh[0]), np.asarray(mesh[1]))
    model = polyhedralGravityModel.PolyhedralGravityModel()
    model.xyzVertex = vertices.tolist()
    model.orderFacet = (faces + 1).tolist()
    model.muBody = float(mu_m3s2)
    err = model.initializeParameters()
    if err:
        raise RuntimeError(f"Basilisk polyhedral model: {err}")
    return model


def gravity_difference(model, axes_m, mu_m3s2: float, r_A) -> np.ndarray:
    """|g_polyhedron - g_ellipsoid| [m/s^2] at the asteroid-frame points ``r_A`` (n, 3) [m]: Basilisk's
    polyhedral field against our exact homogeneous-ellipsoid field (:func:`.physics.gravity.ellipsoid_acceleration`)."""
    from ..physics import gravity

    r_A = np.atleast_2d(np.asarray(r_A, float))
    g_ell = np.asarray(gravity.ellipsoid_acceleration(r_A, np.asarray(axes_m, float), float(mu_m3s2), form="general"))
    g_poly = np.array([np.ravel(model.computeField(p.reshape(3, 1))) for p in r_A])
    return np.linalg.norm(g_poly - g_ell, axis=-1)


# ------------------------------------------------------------------------------------------------ helpers
def _P(x):
    """Parallel-axis matrix |x|^2 I - x x^T [m^2]."""
    x = np.asarray(x, float)
    return np.dot(x, x) * np.eye(3) - np.outer(x, x)


def _skew(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _col(v):
    return [[float(c)] for c in np.ravel(v)]


def _dcm(rbk, q) -> np.ndarray:
    """Our :func:`.physics.quaternion.to_dcm` in NumPy: for q = q_BN, C_NB (scalar-first q is Basilisk's Euler
    parameter set of C_BN)."""
    return np.asarray(rbk.EP2C(np.asarray(q, float))).T


def _quat(rbk, dcm) -> np.ndarray:
    """Our :func:`.physics.quaternion.from_dcm` in NumPy (scalar >= 0): the quaternion q with _dcm(q) = dcm."""
    q = np.asarray(rbk.C2EP(np.asarray(dcm, float).T), float)
    return -q if q[0] < 0 else q


class EpisodeSpec(NamedTuple):
    """One episode's physical parameters as NumPy (frames and units as in :class:`.physics.dynamics.PhysParams`)."""

    axes_m: np.ndarray  # (3,) [m]
    mu_m3s2: float
    srp_N: np.ndarray  # (3,) SRP acceleration in N [m/s^2]
    m0_kg: float
    com0_B: np.ndarray  # (3,) initial centre of mass from the cube centre, body frame [m]
    thrust_max_N: np.ndarray  # (12,) per thruster, failure applied [N]


def episode_spec(params) -> EpisodeSpec:
    """:class:`EpisodeSpec` of one (unbatched) :class:`.scenario.EpisodeParams`."""
    p = params.phys
    return EpisodeSpec(
        axes_m=np.asarray(p.axes_m, float),
        mu_m3s2=float(p.mu),
        srp_N=np.asarray(p.srp_N, float),
        m0_kg=float(p.m0),
        com0_B=np.asarray(p.com0_B, float),
        thrust_max_N=np.asarray(p.thrust_max_N, float),
    )


# ------------------------------------------------------------------------------------------------ the simulation
class BasiliskEpisode:
    """One episode as a Basilisk simulation, started from our state ``x`` (a single
    :class:`.physics.dynamics.PhysState`) at our time ``t0_s`` [s].

    ``env``: the :class:`~asteroid_gnc.env.Env` whose spacecraft and integrator settings are used;
    ``params``: the episode's :class:`.scenario.EpisodeParams`; ``bsk_dt_s``: Basilisk's integration step [s]
    (it must divide ``env.config.sim.dt_s``); ``mesh_level``: :func:`ellipsoid_mesh`'s subdivision;
    ``gravity``: ``"polyhedral"`` (default) or ``"point_mass"`` (a check); ``srp``: include SRP.
    :meth:`command` sets the thrusters for the next period, :meth:`advance` integrates, :meth:`state` reads
    Basilisk's state back in our form. Basilisk's clock starts at 0 at ``t0_s``."""

    def __init__(self, env, params, x, t0_s: float = 0.0, bsk_dt_s: float = 1.0, mesh_level: int = 3,
                 gravity: str = "polyhedral", srp: bool = True):  # fmt: skip
        require_basilisk()
        import jax
        from Basilisk.architecture import messaging
        from Basilisk.simulation import (
            extForceTorque,
            fuelTank,
            gravityEffector,
            spacecraft,
            thrusterDynamicEffector,
        )
        from Basilisk.utilities import RigidBodyKinematics as rbk
        from Basilisk.utilities import SimulationBaseClass, macros, simIncludeThruster

        from ..physics import quaternion as quat

        cfg = env.config
        dt = float(cfg.sim.dt_s)
        k = round(dt / bsk_dt_s)
        if not (bsk_dt_s > 0 and k >= 1 and abs(k * bsk_dt_s - dt) < 1e-9):
            raise ValueError(f"bsk_dt_s = {bsk_dt_s!r} must divide sim.dt_s = {dt}")
        if gravity not in ("polyhedral", "point_mass"):
            raise ValueError(f"gravity must be 'polyhedral' or 'point_mass', got {gravity!r}")
        if env.model.spin_model != "torque_free":
            raise ValueError("Basilisk flight supports asteroid.spin_model = 'torque_free' only")
        self.env, self.params, self._rbk, self._quat = env, params, rbk, quat
        self.spec = spec = episode_spec(params)
        self.t0_s, self.dt_s, self.bsk_dt_s = float(t0_s), dt, float(bsk_dt_s)
        self._nanos = macros.sec2nano
        self._messaging = messaging
        x = jax.tree.map(np.asarray, x)
        self._q_AN, self._w_A = np.asarray(x.q_AN, float), np.asarray(x.w_A, float)
        self._q_BN = np.asarray(x.q_BN, float)  # the sign of q_BN carried along (dq in the observation has one)
        self._t_s = float(t0_s)
        self.srp = bool(srp)

        sim = SimulationBaseClass.SimBaseClass()
        proc = sim.CreateNewProcess("dynamics")
        proc.addTask(sim.CreateNewTask("dyn", macros.sec2nano(bsk_dt_s)))
        self.sim = sim

        # --- hub + propellant: our m0, com0 and J(m0) (physics/spacecraft.py)
        S = cfg.spacecraft
        prop = float(S.propellant_kg)
        tank_B = np.asarray(S.tank_position_m, float)
        m0, com0 = spec.m0_kg, spec.com0_B
        m_dry = m0 - prop
        J0 = m0 * S.side_m**2 / 6.0 * np.eye(3)
        J_O_dry = J0 + m0 * _P(com0) - prop * _P(tank_B)  # about the cube centre, tank empty
        s_dry = m0 * com0 - prop * tank_B
        c_hub = s_dry / m_dry
        I_hub = J_O_dry - _P(s_dry) / m_dry  # about the hub's own centre of mass
        sc = spacecraft.Spacecraft()
        sc.ModelTag = "lander"
        sc.hub.mHub = m_dry
        sc.hub.r_BcB_B = _col(c_hub)
        sc.hub.IHubPntBc_B = I_hub.tolist()
        tank = fuelTank.FuelTank()
        tank_model = fuelTank.FuelTankModelConstantVolume()
        tank.setTankModel(tank_model)
        tank_model.propMassInit = prop - (m0 - float(x.m))  # what is left at t0
        tank_model.r_TcT_TInit = [[0.0], [0.0], [0.0]]
        tank_model.radiusTankInit = _TANK_RADIUS_M
        tank.setR_TB_B(_col(tank_B))
        self._tank, self._tank_model = tank, tank_model

        # --- initial state: our centre of mass in A -> Basilisk's inertial hub state
        C_NA = _dcm(rbk, self._q_AN)
        C_NB = _dcm(rbk, x.q_BN)
        w_B = np.asarray(x.w_B, float)
        r_A, v_A = np.asarray(x.r_A, float), np.asarray(x.v_A, float)
        r_N = C_NA @ r_A
        v_N = C_NA @ (v_A + np.cross(self._w_A, r_A))
        # the centre of mass: Basilisk subtracts C_NB c_B and C_NB cDot_B (cDot_B = w x c_B here) itself
        sc.hub.r_CN_NInit = _col(r_N)
        sc.hub.v_CN_NInit = _col(v_N)
        sc.hub.sigma_BNInit = _col(rbk.C2MRP(C_NB.T))
        sc.hub.omega_BN_BInit = _col(w_B)

        # --- thrusters
        th_factory = simIncludeThruster.thrusterFactory()
        isp = float(S.isp_s * S.g_ref_ms2 / _G_BSK)  # our mass flow with Basilisk's g
        for p_B, d_B, T in zip(env.model.positions_m, env.model.directions, spec.thrust_max_N):
            th_factory.create("Blank_Thruster", list(map(float, p_B)), list(map(float, d_B)),
                              MaxThrust=float(T), steadyIsp=isp, MinOnTime=0.0)  # fmt: skip
        thr = thrusterDynamicEffector.ThrusterDynamicEffector()
        th_factory.addToSpacecraft("thrusters", thr, sc)
        tank.addThrusterSet(thr)
        sc.addStateEffector(tank)
        self._cmd_msg = messaging.THRArrayOnTimeCmdMsg()
        thr.cmdsInMsg.subscribeTo(self._cmd_msg)
        self._thr = thr
        self.n_thrusters = len(spec.thrust_max_N)

        # --- the asteroid: GM, the polyhedron, its attitude from a planet-state message
        body = gravityEffector.GravBodyData()
        body.planetName = "asteroid"
        body.mu = spec.mu_m3s2
        body.isCentralBody = True
        if gravity == "polyhedral":  # a mesh body: its own polyhedron; an ellipsoid: its tessellation
            mesh = None
            if env.config.asteroid.mesh:
                from .. import scenario

                bank = scenario.mesh_bank(env.config)
                mesh = (bank.vertices[int(params.phys.shape_index)] * float(params.phys.shape_scale), bank.faces)
            body.gravityModel = polyhedral_model(spec.axes_m, spec.mu_m3s2, mesh_level, mesh)
        self._planet_msg = messaging.SpicePlanetStateMsg()
        body.planetBodyInMsg.subscribeTo(self._planet_msg)
        sc.gravField.gravBodies = spacecraft.GravBodyVector([body])
        self._body = body

        # --- SRP as an external inertial force
        ext = extForceTorque.ExtForceTorque()
        ext.ModelTag = "srp"
        sc.addDynamicEffector(ext)
        self._ext = ext

        # the thrusters read their command before the hub integrates the step that follows it
        sim.AddModelToTask("dyn", thr, 30)
        sim.AddModelToTask("dyn", tank, 20)
        sim.AddModelToTask("dyn", ext, 15)
        sim.AddModelToTask("dyn", sc, 10)
        self.sc = sc
        self._write_planet(0)
        sim.InitializeSimulation()
        self._set_srp()
        self._period_s = None

        # our asteroid rotation, one RK4 step of sim.dt_s (the step our simulator takes)
        self._turn = _turn_cache(env, params)

    # -------------------------------------------------------------------- mass properties (ours)
    def com_B(self, m_kg: float) -> np.ndarray:
        """Our centre of mass from the cube centre [m], body frame, at mass m [kg] (:func:`.physics.dynamics.com_offset_B`)."""
        tank = np.asarray(self.env.config.spacecraft.tank_position_m, float)
        m0 = self.spec.m0_kg
        return (m0 * self.spec.com0_B - (m0 - m_kg) * tank) / m_kg

    # -------------------------------------------------------------------- inputs
    def _write_planet(self, nanos: int) -> None:
        C_AN = _dcm(self._rbk, self._q_AN).T
        dC_AN = -_skew(self._w_A) @ C_AN  # d/dt C_AN, w_A in A
        msg = self._messaging.SpicePlanetStateMsgPayload()
        msg.PositionVector = [0.0, 0.0, 0.0]
        msg.VelocityVector = [0.0, 0.0, 0.0]
        msg.J20002Pfix = C_AN.tolist()
        msg.J20002Pfix_dot = dC_AN.tolist()
        msg.PlanetName = "asteroid"
        self._planet_msg.write(msg, nanos)

    def _set_srp(self) -> None:
        """SRP as a force at the centre of mass: extForceTorque applies its force at B, so it gets the force
        m a_srp and the torque about B of that force at C, c_B x F_B (from the current attitude, mass and c_B)."""
        if not self.srp:
            return
        mp = self.sc.scMassOutMsg.read()
        st = self.sc.scStateOutMsg.read()
        F_N = float(mp.massSC) * self.spec.srp_N
        F_B = self._rbk.MRP2C(np.asarray(st.sigma_BN, float)) @ F_N
        self._ext.extForce_N = _col(F_N)
        self._ext.extTorquePntB_B = _col(np.cross(np.asarray(mp.c_B, float), F_B))

    def command(self, on, period_s: float) -> None:
        """Fire the thrusters where ``on`` (12 bools or 0/1) for the next ``period_s`` seconds (a multiple of
        ``bsk_dt_s``), the others off. Call it at the start of each guidance period: the next command ends the
        firing, so each period's pulses are exactly its own."""
        on = np.asarray(on, bool).reshape(-1)
        if on.shape != (self.n_thrusters,):
            raise ValueError(f"expected {self.n_thrusters} thruster commands, got shape {on.shape}")
        # the effector fires from the time the command is stamped with (now) for its on-time; the next
        # command, stamped at the end of the period, stops it there (tests/test_basilisk.py: one pulse)
        on_time = float(period_s) + 1e-6
        payload = self._messaging.THRArrayOnTimeCmdMsgPayload()
        payload.OnTimeRequest = [on_time if o else 0.0 for o in on]
        self._cmd_msg.write(payload, int(self.sim.TotalSim.CurrentNanos))

    def advance(self, seconds: float) -> None:
        """Integrate ``seconds`` (a multiple of ``sim.dt_s``); the asteroid's attitude and SRP are updated every
        ``sim.dt_s`` from our rotation, SRP every Basilisk step."""
        n = round(seconds / self.dt_s)
        if n < 0 or abs(n * self.dt_s - seconds) > 1e-9:
            raise ValueError(f"advance by a multiple of {self.dt_s} s, got {seconds!r}")
        k = round(self.dt_s / self.bsk_dt_s)
        for _ in range(n):
            self._write_planet(int(self.sim.TotalSim.CurrentNanos))
            for _ in range(k):  # SRP's torque about B follows the attitude every Basilisk step
                self.sim.ConfigureStopTime(int(self.sim.TotalSim.CurrentNanos) + self._nanos(self.bsk_dt_s))
                self.sim.ExecuteSimulation()
                self._set_srp()
            self._q_AN, self._w_A = self._turn(self._t_s, self._q_AN, self._w_A)
            self._t_s += self.dt_s

    # -------------------------------------------------------------------- outputs
    def mass_kg(self) -> float:
        """The spacecraft's mass [kg] in Basilisk (hub + propellant left)."""
        return float(self.sc.scMassOutMsg.read().massSC)

    def fuel_left_kg(self) -> float:
        """Propellant left in Basilisk's tank [kg]."""
        return float(self._tank.fuelTankOutMsg.read().fuelMass)

    def state(self):
        """Basilisk's state in our form: a :class:`.physics.dynamics.PhysState` (centre of mass in A, velocity
        relative to A in A components, q_BN, w_B, mass; the asteroid's q_AN, w_A), and our time [s]."""
        from ..physics.dynamics import PhysState

        st = self.sc.scStateOutMsg.read()
        C_BN = self._rbk.MRP2C(np.asarray(st.sigma_BN, float))
        C_NA = _dcm(self._rbk, self._q_AN)
        r_N = np.asarray(st.r_CN_N, float)
        v_N = np.asarray(st.v_CN_N, float)
        r_A = C_NA.T @ r_N
        v_A = C_NA.T @ v_N - np.cross(self._w_A, r_A)
        q_BN = _quat(self._rbk, C_BN.T)
        if np.dot(q_BN, self._q_BN) < 0:  # q and -q are one attitude: keep the sign our integration carries
            q_BN = -q_BN
        self._q_BN = q_BN
        x = PhysState(
            r_A=r_A, v_A=v_A, q_BN=q_BN, w_B=np.asarray(st.omega_BN_B, float), m=np.asarray(self.mass_kg()),
            q_AN=np.asarray(self._q_AN, float), w_A=np.asarray(self._w_A, float),
        )  # fmt: skip
        return x, self._t_s

    def com_velocity_N(self) -> np.ndarray:
        """Inertial velocity of the centre of mass [m/s], N components (Basilisk's ``v_CN_N``)."""
        return np.asarray(self.sc.scStateOutMsg.read().v_CN_N, float)


_TURN: dict = {}


def _turn_cache(env, params):
    """The jitted asteroid step: one compiled program per Env (params are traced arguments)."""
    import jax

    key = id(env)
    if key not in _TURN:
        from ..physics import dynamics

        model, dt = env.model, float(env.config.sim.dt_s)

        @jax.jit
        def turn(phys, t, q_AN, w_A):
            jnp = jax.numpy
            far = dynamics.PhysState(
                r_A=jnp.asarray([1e7, 0.0, 0.0], q_AN.dtype), v_A=jnp.zeros(3, q_AN.dtype), q_BN=q_AN,
                w_B=jnp.zeros(3, q_AN.dtype), m=phys.m0, q_AN=q_AN, w_A=w_A,
            )  # fmt: skip
            y = dynamics.rk4_step(model, phys, t, far, jnp.zeros_like(phys.thrust_max_N), dt)
            return y.q_AN, y.w_A

        _TURN.clear()
        _TURN[key] = (env, turn)
    turn = _TURN[key][1]
    phys = params.phys

    def call(t, q_AN, w_A):
        q, w = turn(phys, t, q_AN, w_A)
        return np.asarray(q, float), np.asarray(w, float)

    return call


# ------------------------------------------------------------------------------------------------ flying episodes
SIMULATORS = ("basilisk", "asteroid_gnc")


class _Flight:
    """The compiled pieces of flying one episode of ``env`` with the propagation done elsewhere: our reset and
    step (:class:`~asteroid_gnc.env.Env`), each with its propagation replaced by a state handed in (so the
    observation, contact, landing, end conditions and metrics are ours), and our own step for comparison."""

    def __init__(self, env):
        import jax
        import jax.numpy as jnp

        from ..env import Env

        self.env = env
        cfg = env.config

        class Given(Env):
            """:class:`Env` whose propagation returns ``self.given`` (set while tracing)."""

            given = None

            def _propagate(self, t, x, thrust, params, n):
                if self.given is None:  # the first propagation of reset: hand back its inputs unchanged
                    self.captured = (t, x, thrust)
                    return t + n * cfg.sim.dt_s, x, jnp.zeros((), jnp.int32)
                return self.given

        g = Given(cfg)

        def start(kp, kr):
            params = env.sample_params(kp)
            g.given = None
            g.reset(kr, params)
            t0, x0, thrust = g.captured
            return params, t0, x0, thrust

        def reset_given(kr, params, t, x):
            g.given = (t, x, jnp.zeros((), jnp.int32))
            try:
                return g.reset(kr, params)
            finally:
                g.given = None

        def step_given(key, state, action, params, t, x, why):
            g.given = (t, x, why)
            try:
                return g.step(key, state, action, params)
            finally:
                g.given = None

        def thrust(action, params, m):
            return env._thrust(action, params, m, cfg.sim.guidance_period_s)[1]

        def stop(x, params):
            from ..physics.dynamics import _to_c

            return env._stop_c(_to_c(x), params)

        def episode_keys(seed, i):
            from .. import rollout

            kp, kr, kpol, ks = rollout.episode_keys(seed, jnp.asarray([i]))
            return kp[0], kr[0], ks[0]

        self.start = jax.jit(start)
        self.reset_given = jax.jit(reset_given)
        self.reset = jax.jit(env.reset)
        self.step_given = jax.jit(step_given)
        self.step = jax.jit(env.step)
        self.thrust = jax.jit(thrust)
        self.stop = jax.jit(stop)
        self.keys = jax.jit(episode_keys)
        self.fold = jax.jit(jax.random.fold_in)


_FLIGHTS: list = []


def _flight(env) -> _Flight:
    for e, f in _FLIGHTS:
        if e is env:
            return f
    f = _Flight(env)
    _FLIGHTS[:] = [(env, f)]
    return f


def _propagate_bsk(flight, bsk: BasiliskEpisode, params, on, seconds: float):
    """Fire ``on`` for ``seconds`` in Basilisk, one ``sim.dt_s`` at a time, stopping at the first step whose
    state meets our stop condition (contact, or landing in mode site): (t, x, code), as our propagation."""

    dt = bsk.dt_s
    n = round(seconds / dt)
    bsk.command(on, seconds)
    code = 0
    x, t = bsk.state()
    for _ in range(n):
        bsk.advance(dt)
        x, t = bsk.state()
        code = int(flight.stop(x, params))
        if code:
            break
    dtype = flight.env.dtype
    return np.asarray(t, dtype), x, np.asarray(code, np.int32)


def fly_episode(env, runtime, seed: int, episode: int, simulator: str = "basilisk", bsk_dt_s: float = 1.0,
                mesh_level: int = 3) -> dict:  # fmt: skip
    """Fly episode ``episode`` of ``seed`` (the episode :func:`.evaluation.monte_carlo` flies: the same
    draws) with ``runtime`` (a :class:`~asteroid_gnc.runtime.PolicyRuntime`) as the flight software, the
    spacecraft propagated by Basilisk (``simulator="basilisk"``) or by our simulator (``"asteroid_gnc"``).
    Everything but the propagation is ours (:class:`_Flight`). Returns ``{"state", "params", "return",
    "r_A", "v_A", "t_s", "commands"}``: the final :class:`~asteroid_gnc.env.EnvState` and the episode's
    parameters (JAX, unbatched), the summed reward, the terminal position and velocity in A [m, m/s], the end
    time [s] and the thruster commands of every guidance step (steps, 12) bool."""
    import jax.numpy as jnp

    if simulator not in SIMULATORS:
        raise ValueError(f"simulator must be one of {SIMULATORS}, got {simulator!r}")
    F = _flight(env)
    cfg = env.config
    kp, kr, ks = F.keys(seed, episode)
    runtime.reset()
    if simulator == "basilisk":
        params, t0, x0, thrust0 = F.start(kp, kr)
        bsk = BasiliskEpisode(env, params, x0, float(t0), bsk_dt_s=bsk_dt_s, mesh_level=mesh_level)
        burn = cfg.initial.open_loop_burn_s
        t, x, _ = _propagate_bsk(F, bsk, params, np.asarray(thrust0) > 0, burn)
        state, obs = F.reset_given(kr, params, t, x)
    else:
        params = F.start(kp, kr)[0]
        state, obs = F.reset(kr, params)
    ret = 0.0
    period = cfg.sim.guidance_period_s
    commands = []
    for i in range(env.max_steps):
        if bool(state.done):
            break
        on = runtime.step(np.asarray(obs))
        commands.append(np.asarray(on, bool))
        action = jnp.asarray(on, env.dtype)
        key = F.fold(ks, i)
        if simulator == "basilisk":
            on = np.asarray(F.thrust(action, params, state.phys.m)) > 0
            t, x, why = _propagate_bsk(F, bsk, params, on, period)
            state, obs, r, *_ = F.step_given(key, state, action, params, t, x, why)
        else:
            state, obs, r, *_ = F.step(key, state, action, params)
        ret += float(r)
    return {
        "state": state,
        "params": params,
        "return": ret,
        "r_A": np.asarray(state.phys.r_A, float),
        "v_A": np.asarray(state.phys.v_A, float),
        "t_s": float(state.t),
        "commands": np.asarray(commands, bool).reshape(-1, env.n_thrusters),
    }


def episode_results(env, flown: list[dict]) -> dict:
    """Per-episode columns of flown episodes (:func:`fly_episode`), with the keys of
    :func:`.evaluation.monte_carlo` (so :func:`.evaluation.summarize` and :func:`.evaluation.write_csv` apply),
    plus ``r_A`` (n, 3) [m] and ``v_A`` (n, 3) [m/s], the terminal state in the asteroid frame, and
    ``commands``, each episode's thruster commands (a list of (steps, 12) bool arrays)."""
    import jax
    import jax.numpy as jnp

    from ..evaluation import _episode_columns

    state = jax.tree.map(lambda *a: jnp.stack(a), *[f["state"] for f in flown])
    params = jax.tree.map(lambda *a: jnp.stack(a), *[f["params"] for f in flown])
    ret = jnp.asarray([f["return"] for f in flown], env.dtype)
    cols = {k: np.asarray(v) for k, v in _episode_columns(env, state, params, ret).items()}
    cols["r_A"] = np.stack([f["r_A"] for f in flown])
    cols["v_A"] = np.stack([f["v_A"] for f in flown])
    cols["commands"] = [f["commands"] for f in flown]
    return cols


# ------------------------------------------------------------------------------------------------ both simulators
def compare(env, policy: str, episodes: int, seed: int = 0, bsk_dt_s: float = 1.0, mesh_level: int = 3,
            progress=None) -> dict:  # fmt: skip
    """Fly episodes 0 .. ``episodes`` - 1 of ``seed`` with the trained policy file or shipped name ``policy``
    (:class:`~asteroid_gnc.runtime.PolicyRuntime`, greedy) in both simulators (:func:`fly_episode`). Returns
    ``{"basilisk": cols, "asteroid_gnc": cols, "wall_s": {...}}``, each ``cols`` as :func:`episode_results`.
    ``progress(i, episodes)``, if given, is called after each episode."""
    import time

    from ..runtime import PolicyRuntime

    if not (isinstance(episodes, int) and episodes >= 1):
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    rt = PolicyRuntime.load(policy, mode="greedy")
    out, wall = {}, {}
    for sim in SIMULATORS:
        t0 = time.perf_counter()
        flown = []
        for i in range(episodes):
            flown.append(fly_episode(env, rt, seed, i, sim, bsk_dt_s=bsk_dt_s, mesh_level=mesh_level))
            if progress is not None:
                progress(sim, i + 1, episodes)
        out[sim] = episode_results(env, flown)
        wall[sim] = time.perf_counter() - t0
    out["wall_s"] = wall
    return out


def agreement(res: dict) -> dict:
    """Per-episode agreement of the two simulators (:func:`compare`): the distribution of the distance between
    the terminal positions [m] (asteroid frame), of the terminal speed difference [m/s], of the fuel
    difference (Basilisk - ours) [kg], of the end time difference [s] and of the first guidance step whose
    thruster command differs (:func:`first_command_difference`; over the episodes where one does, the others
    counted as ``identical_commands``); episodes with the same cause and with the same verdict by each
    criterion."""
    b, o = res["basilisk"], res["asteroid_gnc"]
    dr = np.linalg.norm(b["r_A"] - o["r_A"], axis=-1)

    def dist(x):
        x = np.asarray(x, float)
        return {
            "mean": float(np.mean(x)),
            "median": float(np.median(x)),
            "p90": float(np.percentile(x, 90)),
            "max": float(np.max(x)),
            "min": float(np.min(x)),
            "n": int(x.size),
        }

    first = np.asarray([first_command_difference(cb, co) for cb, co in zip(b["commands"], o["commands"])])
    differ = first >= 0
    return {
        "episodes": int(dr.size),
        "terminal_position_difference_m": dist(dr),
        "first_command_difference_step": dist(first[differ]) if differ.any() else None,
        "identical_commands": int(np.sum(~differ)),
        "terminal_speed_difference_ms": dist(np.abs(b["speed_ms"] - o["speed_ms"])),
        "fuel_difference_kg": dist(b["fuel_kg"] - o["fuel_kg"]),
        "end_time_difference_s": dist(np.abs(b["t_s"] - o["t_s"])),
        "same_cause": int(np.sum(b["cause"] == o["cause"])),
        "same_verdict_paper": int(np.sum(b["good_landing"] == o["good_landing"])),
        "same_verdict_aim": int(np.sum(b["good_landing_aim"] == o["good_landing_aim"])),
    }


def first_command_difference(a, b) -> int:
    """The first guidance step at which two command sequences ((steps, 12) bool) differ, counting a step one
    of them did not fly as a difference; -1 where they are the same sequence."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    n = min(len(a), len(b))
    diff = np.flatnonzero(np.any(a[:n] != b[:n], axis=1))
    if diff.size:
        return int(diff[0])
    return -1 if len(a) == len(b) else n


def episode_rows(res: dict) -> list[dict]:
    """One row per episode, both simulators side by side (the command's table and CSV)."""
    from ..env import CAUSES

    b, o = res["basilisk"], res["asteroid_gnc"]
    rows = []
    for i in range(len(b["cause"])):
        row = {"episode": i}
        for tag, r in (("bsk", b), ("ours", o)):
            row[f"cause_{tag}"] = CAUSES[int(r["cause"][i])]
            row[f"good_paper_{tag}"] = int(bool(r["good_landing"][i]))
            row[f"good_aim_{tag}"] = int(bool(r["good_landing_aim"][i]))
            row[f"fuel_kg_{tag}"] = float(r["fuel_kg"][i])
            row[f"position_error_m_{tag}"] = float(r["position_error_m"][i])
            row[f"miss_aim_point_m_{tag}"] = float(r["miss_aim_point_m"][i])
            row[f"speed_ms_{tag}"] = float(r["speed_ms"][i])
            row[f"t_s_{tag}"] = float(r["t_s"][i])
        row["terminal_position_difference_m"] = float(np.linalg.norm(b["r_A"][i] - o["r_A"][i]))
        row["first_command_difference_step"] = first_command_difference(b["commands"][i], o["commands"][i])
        rows.append(row)
    return rows


def format_comparison(res: dict, summaries: dict, agree: dict, title: str = "") -> str:
    """Plain-text report: the per-episode side-by-side table, the two summaries and the agreement statistics."""
    lines = [title] if title else []
    lines.append(
        f"{'ep':>4s} | {'cause':>15s} {'paper':>5s} {'aim':>3s} {'fuel kg':>7s} {'pos cm':>8s} {'miss m':>7s} "
        f"{'v cm/s':>6s} | {'cause':>15s} {'paper':>5s} {'aim':>3s} {'fuel kg':>7s} {'pos cm':>8s} {'miss m':>7s} "
        f"{'v cm/s':>6s} | {'|dr| m':>7s}"
    )
    lines.append(f"{'':>4s} | {'Basilisk':^62s} | {'asteroid_gnc':^62s} |")
    lines.append("-" * len(lines[-2]))
    for r in episode_rows(res):
        cells = []
        for tag in ("bsk", "ours"):
            cells.append(
                f"{r[f'cause_{tag}']:>15s} {r[f'good_paper_{tag}']:5d} {r[f'good_aim_{tag}']:3d} "
                f"{r[f'fuel_kg_{tag}']:7.3f} {100 * r[f'position_error_m_{tag}']:8.2f} "
                f"{r[f'miss_aim_point_m_{tag}']:7.3f} {100 * r[f'speed_ms_{tag}']:6.2f}"
            )
        lines.append(f"{r['episode']:4d} | {cells[0]} | {cells[1]} | {r['terminal_position_difference_m']:7.3f}")
    lines.append("")
    lines.append(f"{'':36s} {'Basilisk':>24s} {'asteroid_gnc':>24s}")
    b, o = summaries["basilisk"], summaries["asteroid_gnc"]

    def pct(s, k):
        lo, hi = s[k + "_ci95"]
        return f"{s[k + '_pct']:6.2f} [{lo:5.2f}, {hi:6.2f}]"

    def st(s, k, f="mean"):
        v = s[k]
        return "n/a" if v["n"] == 0 else f"{v['mean']:.3f} / {v['max']:.3f}"

    rows = [
        ("Good landing, paper (%) [95% CI]", pct(b, "good_landing"), pct(o, "good_landing")),
        ("Good landing, aim (%) [95% CI]", pct(b, "good_landing_aim"), pct(o, "good_landing_aim")),
        ("Terminal position cm (mean / max)", st(b, "terminal_position_cm"), st(o, "terminal_position_cm")),
        ("Miss from aim point cm (mean / max)", st(b, "miss_aim_point_cm"), st(o, "miss_aim_point_cm")),
        ("Terminal velocity cm/s (mean / max)", st(b, "terminal_velocity_cms"), st(o, "terminal_velocity_cms")),
        ("Fuel kg (mean / max)", st(b, "fuel_kg"), st(o, "fuel_kg")),
        ("Landed", str(b["landed"]), str(o["landed"])),
    ]
    for name, x, y in rows:
        lines.append(f"{name:36s} {x:>24s} {y:>24s}")
    for tag, s in (("Basilisk", b), ("asteroid_gnc", o)):
        lines.append(f"Termination causes, {tag}: " + ", ".join(f"{c} {k}" for c, k in s["causes"].items()))
    d = agree["terminal_position_difference_m"]
    lines.append(
        f"Agreement over {agree['episodes']} episodes: terminal position difference [m] mean {d['mean']:.3f}, "
        f"median {d['median']:.3f}, 90th percentile {d['p90']:.3f}, max {d['max']:.3f}; "
        f"end time difference [s] median {agree['end_time_difference_s']['median']:.1f}, "
        f"max {agree['end_time_difference_s']['max']:.1f}; fuel Basilisk - ours [kg] mean "
        f"{agree['fuel_difference_kg']['mean']:+.4f}; same cause {agree['same_cause']}, same verdict "
        f"paper {agree['same_verdict_paper']}, aim {agree['same_verdict_aim']}"
    )
    fc = agree["first_command_difference_step"]
    if fc is not None:
        lines.append(
            f"First guidance step with a different thruster command: median {fc['median']:.0f}, min "
            f"{fc['min']:.0f}, max {fc['max']:.0f} ({agree['episodes'] - agree['identical_commands']} episodes; "
            f"identical commands throughout in {agree['identical_commands']})"
        )
    lines.append(
        "Both simulators fly the same episodes (parameters, initial state, sensor noise) with the same flight "
        "software (PolicyRuntime, greedy); statistics over landed episodes, good landing over all."
    )
    return "\n".join(lines)


def write_comparison_csv(res: dict, path: str) -> None:
    """One row per episode, both simulators side by side (:func:`episode_rows`), written atomically."""
    import csv
    import io

    from ..learning.checkpoint import atomic_write_bytes

    rows = episode_rows(res)
    with io.StringIO(newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: repr(v) if isinstance(v, float) else v for k, v in r.items()})
        atomic_write_bytes(str(path), f.getvalue().encode())
