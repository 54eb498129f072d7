"""The marine world: boats pushing a floating barge through compliant bow fenders.

Top-down 2-D pymunk space with no gravity in the plane. Each hull (every boat and the
barge) is a pymunk body whose origin is its CG; pymunk integrates the bare rigid body
and resolves hull-on-hull contacts (a backstop). Everything the water does is applied
as a force per step, so that the body moves as the 3-DOF model of
:mod:`plant_sim.vessel` says::

    nu_dot = Hull.accel(nu, tau_thrust + tau_fender + tau_wind + tau_wave, current)
    pymunk is handed M_RB nu_dot + C_RB(nu) nu at CO

which makes pymunk's Newton-Euler step reproduce M nu_r_dot + C(nu_r) nu_r +
D(nu_r) nu_r = tau exactly in continuous time (the added-mass reaction of hull-on-hull
impulses is the one thing left out: it only matters while hulls collide).

* Thrusters (per boat, :class:`~testbed.scenario.ThrusterConfig`): a set point per
  thruster, clipped to [min_n, max_n] (one-way when min_n = 0), followed at
  ``slew_nps``. The boat's motor controller has its own watchdog, like a Pioneer's
  base: no thrust command for ``thruster_watchdog_s`` zeroes the set points.
* Fenders: a spring-damper face ``depth_m`` ahead of each bow, sampled at ``points``
  points across its width. A point inside the barge's hull rectangle is compressed by
  its distance to the nearest side: normal force f = max(0, k d + c d_dot) (Kelvin-Voigt,
  no pull), tangential friction regularised up to ``friction * f``. The same force, with
  the opposite sign, goes to the barge at the same point; the reading
  (:meth:`MarineWorld.plate_force`) is its component along the boat's axis, as a load
  cell behind the fender measures it.
* Environment: current, wind and mean wave drift from
  :class:`~testbed.scenario.EnvironmentConfig`, each a mean plus a seeded sum of
  sinusoids (:class:`SlowSignal`): the same seed, the same weather.

Bodies are named by role, as the ground world names them: the barge is ``box`` (the
transported object), the boats ``robot_1`` ... ``robot_N``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import pymunk

from control.vessel_level import Thrusters
from plant_sim.vessel import Hull, Vec3, thrust_wrench, thrusters_step
from plant_sim.world import WatchdogChange
from testbed.impair import stable_seed
from testbed.scenario import DisturbanceConfig, HullConfig, MarineConfig, PlantConfig

HULL, BARGE = 5, 6
_State = tuple[float, float, float, float, float, float, float]  # x, y, cos, sin, vx, vy, omega
_Weather = tuple[float, float, float, float, float, float]  # see MarineWorld.weather
_COMPONENTS = 6  # sinusoids per disturbance: enough to look irregular, cheap to sum


class SlowSignal:
    """mean + sum_k a sin(2 pi t / T_k + phi_k): a seeded, smooth, stationary disturbance.

    K components of equal amplitude a = sigma sqrt(2 / K) (so the standard deviation is
    sigma), periods log-uniform in [period_min_s, period_max_s], phases uniform.

    >>> s = SlowSignal(DisturbanceConfig(mean=0.1, sigma=0.0), 1, "x")
    >>> s(12.0)
    0.1
    """

    def __init__(self, cfg: DisturbanceConfig, seed: int, name: str) -> None:
        self.mean = cfg.mean
        self.terms: list[tuple[float, float, float]] = []
        if cfg.sigma > 0:
            rng = stable_seed(seed, f"marine.{name}")
            a = cfg.sigma * math.sqrt(2.0 / _COMPONENTS)
            lo, hi = math.log(cfg.period_min_s), math.log(cfg.period_max_s)
            for _ in range(_COMPONENTS):
                period = math.exp(float(rng.uniform(lo, hi)))
                self.terms.append((a, 2.0 * math.pi / period, float(rng.uniform(0, 2 * math.pi))))

    def __call__(self, t_s: float) -> float:
        return self.mean + sum(a * math.sin(w * t_s + p) for a, w, p in self.terms)


@dataclass
class BoatState:
    """One boat: its body, thrusters and fender reading (not physics)."""

    robot_id: int
    body: pymunk.Body
    hull: Hull
    set_n: list[float]
    thrust_n: list[float]
    fender_n: float = 0.0  # the load cell's reading, last step [N]
    fender_contact: bool = False
    fender_world_n: tuple[float, float] = (0.0, 0.0)  # force on the barge, last step [N]
    last_command_step: int = 0
    commanded: bool = False
    stopped: bool = False  # the thruster watchdog has tripped and not been re-armed
    fender_points: list[tuple[float, float]] = field(default_factory=list)  # CG frame


def _add_hull(space: pymunk.Space, cfg: HullConfig, pose: tuple[float, float, float],
              kind: int, friction: float) -> pymunk.Body:
    """A box hull centred on CO; the body's origin is the CG, ``xg_m`` ahead of CO."""
    i_cg = cfg.iz_kgm2 - cfg.mass_kg * cfg.xg_m ** 2
    body = pymunk.Body(cfg.mass_kg, i_cg)
    body.position = pose[:2]
    body.angle = pose[2]
    hl, hb, x0 = cfg.length_m / 2, cfg.beam_m / 2, -cfg.xg_m
    shape = pymunk.Poly(body, [(x0 - hl, -hb), (x0 + hl, -hb), (x0 + hl, hb), (x0 - hl, hb)])
    shape.collision_type = kind
    shape.friction = friction
    space.add(body, shape)
    return body


def boat_start_poses(cfg: MarineConfig, n: int, barge_pose: tuple[float, float, float]
                     ) -> list[tuple[float, float, float]]:
    """Boats abreast behind the barge's stern, fenders 1 cm off it, ``boat_spacing_m`` apart
    (poses of each boat's CG, the world's body origin)."""
    bx, by, bh = barge_pose
    b, s = cfg.boat, cfg.barge
    # the stern lies L/2 behind the barge's CO, which lies xg behind its CG
    x_co = -(s.length_m / 2 + s.xg_m + b.fender.depth_m + b.length_m / 2 + 0.01)
    c, sn = math.cos(bh), math.sin(bh)
    out = []
    for i in range(n):
        y = (i - (n - 1) / 2) * cfg.boat_spacing_m
        x = x_co + b.xg_m
        out.append((bx + c * x - sn * y, by + sn * x + c * y, bh))
    return out


class MarineWorld:
    """Boats, a barge and the water, stepped at the plant's fixed dt.

    The same reading interface as :class:`plant_sim.world.World` where the plant node
    needs one (``robots``, ``step``, ``bodies``, ``plate_force``, ``plate_angle_rad``,
    ``take_watchdog_changes``); commands arrive as per-thruster set points
    (:meth:`set_thrust`), or as a body wrench through a stand-in allocation
    (:meth:`set_wrench`: what the plant node does with a WrenchCommand).
    """

    def __init__(self, cfg: MarineConfig, plant: PlantConfig,
                 barge_pose: tuple[float, float, float],
                 boat_poses: list[tuple[float, float, float]], seed: int,
                 thruster_watchdog: bool = False) -> None:
        self.cfg, self.plant = cfg, plant
        self.dt_s = 1.0 / plant.rate_hz
        self.time_s = 0.0
        self.steps = 0
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self.space.iterations = plant.iterations
        self.barge = _add_hull(self.space, cfg.barge, barge_pose, BARGE, cfg.hull_friction)
        self.barge_hull = Hull(cfg.barge)
        boat = cfg.boat
        self.thrusters = boat.thrusters
        self.allocation = Thrusters(boat.thrusters)  # the robot agents saturate with the same
        f = boat.fender
        xs = boat.length_m / 2 + f.depth_m - boat.xg_m
        ys = [0.0] if f.points == 1 else [f.width_m * (k / (f.points - 1) - 0.5)
                                          for k in range(f.points)]
        self.robots: list[BoatState] = []
        boat_hull = Hull(boat)
        for i, pose in enumerate(boat_poses, start=1):
            body = _add_hull(self.space, boat, pose, HULL, cfg.hull_friction)
            n = len(boat.thrusters)
            self.robots.append(BoatState(i, body, boat_hull, [0.0] * n, [0.0] * n,
                                         fender_points=[(xs, y) for y in ys]))
        env = cfg.env
        self.current_mps = SlowSignal(env.current_mps, seed, "current_mps")
        self.current_dir = SlowSignal(env.current_dir_rad, seed, "current_dir_rad")
        self.wind_mps = SlowSignal(env.wind_mps, seed, "wind_mps")
        self.wind_dir = SlowSignal(env.wind_dir_rad, seed, "wind_dir_rad")
        self.wave_m = SlowSignal(env.wave_amplitude_m, seed, "wave_amplitude_m")
        self.wave_dir = SlowSignal(env.wave_dir_rad, seed, "wave_dir_rad")
        self.watchdog_steps: int | None = None
        if thruster_watchdog and cfg.thruster_watchdog_s > 0:
            self.watchdog_steps = max(1, math.ceil(cfg.thruster_watchdog_s * plant.rate_hz - 1e-9))
        self._watchdog_changes: list[WatchdogChange] = []
        self._has_env = any(sig.terms or sig.mean for sig in
                            (self.current_mps, self.wind_mps, self.wave_m))

    # -- commands ------------------------------------------------------------
    def set_thrust(self, robot_id: int, thrust_n: Sequence[float]) -> None:
        """Per-thruster set points [N] from the boat's computer; re-arms its watchdog.

        The hardware's range is applied when stepping (a one-way thruster never pulls)."""
        rs = self.robots[robot_id - 1]
        if len(thrust_n) != len(rs.set_n):
            raise ValueError(f"set_thrust: expected {len(rs.set_n)} set points, got {len(thrust_n)}")
        if not all(math.isfinite(x) for x in thrust_n):
            raise ValueError(f"set_thrust: expected finite set points, got {list(thrust_n)}")
        rs.set_n = [float(x) for x in thrust_n]
        rs.last_command_step, rs.commanded = self.steps, True
        if rs.stopped:
            rs.stopped = False
            self._watchdog_changes.append(WatchdogChange(robot_id, False, 0.0, True))

    def set_wrench(self, robot_id: int, tau: Vec3) -> None:
        """A body wrench (surge N, sway N, yaw N m at CO), as a WrenchCommand carries it,
        through the boat computer's allocation (:meth:`Thrusters.allocate`: pseudo-inverse,
        each thruster clipped to its range); re-arms the watchdog as :meth:`set_thrust`."""
        self.set_thrust(robot_id, self.allocation.allocate(tau))

    def take_watchdog_changes(self) -> list[WatchdogChange]:
        out, self._watchdog_changes = self._watchdog_changes, []
        return out

    def _watch(self, limit_steps: int) -> None:
        for rs in self.robots:
            quiet = self.steps - rs.last_command_step
            if not rs.stopped and quiet >= limit_steps:
                rs.stopped = True
                rs.set_n = [0.0] * len(rs.set_n)
                self._watchdog_changes.append(
                    WatchdogChange(rs.robot_id, True, quiet * self.dt_s, rs.commanded))

    # -- environment -----------------------------------------------------------
    def current_world(self, t_s: float) -> tuple[float, float]:
        s, d = max(0.0, self.current_mps(t_s)), self.current_dir(t_s)
        return s * math.cos(d), s * math.sin(d)

    def wind_world(self, t_s: float) -> tuple[float, float]:
        s, d = max(0.0, self.wind_mps(t_s)), self.wind_dir(t_s)
        return s * math.cos(d), s * math.sin(d)

    def weather(self, t_s: float) -> _Weather:
        """(current x, y, wind x, y [m/s], wave amplitude [m], wave direction [rad]) at t."""
        cx, cy = self.current_world(t_s)
        wx, wy = self.wind_world(t_s)
        return cx, cy, wx, wy, max(0.0, self.wave_m(t_s)), self.wave_dir(t_s)

    def _env_wrench(self, h: HullConfig, heading: float, u: float, v: float,
                    weather: _Weather) -> Vec3:
        """Wind on the hull's windage and mean wave drift, body frame at CO.

        Wind (Fossen 2011, Ch. 8, with his coefficient forms): w = relative wind in the body
        frame, beta = atan2(w_v, w_u) where it blows toward; X = q c_x A_F cos beta,
        Y = q c_y A_L sin beta, N = q c_n A_L L sin 2 beta, q = rho_air |w|^2 / 2.
        Drift (Faltinsen 1990, Ch. 5: a wall reflecting regular waves of amplitude zeta
        feels rho g zeta^2 / 2 per metre): F = C_r rho g zeta^2 / 2 times the width the
        hull shows the waves, along their direction, no moment.
        """
        env = self.cfg.env
        c, s = math.cos(heading), math.sin(heading)
        x = y = n = 0.0
        _, _, wx, wy, zeta, wave_dir = weather
        if wx or wy:
            wu, wv = c * wx + s * wy - u, -s * wx + c * wy - v
            q = 0.5 * env.air_density_kgpm3 * (wu * wu + wv * wv)
            beta = math.atan2(wv, wu)
            x += q * h.wind_cx * h.frontal_area_m2 * math.cos(beta)
            y += q * h.wind_cy * h.lateral_area_m2 * math.sin(beta)
            n += q * h.wind_cn * h.lateral_area_m2 * h.length_m * math.sin(2.0 * beta)
        if zeta > 0.0 and h.drift_reflection > 0.0:
            rel = wave_dir - heading
            width = h.length_m * abs(math.sin(rel)) + h.beam_m * abs(math.cos(rel))
            f = h.drift_reflection * 0.5 * env.water_density_kgpm3 * self.plant.gravity_mps2 \
                * zeta * zeta * width
            x += f * math.cos(rel)
            y += f * math.sin(rel)
        return x, y, n

    # -- stepping --------------------------------------------------------------
    @staticmethod
    def _read(body: pymunk.Body) -> tuple[float, float, float, float, float, float, float]:
        """(x, y, cos, sin, vx, vy, omega) of the CG: pymunk properties are costly, read once."""
        p, v, rot = body.position, body.velocity, body.rotation_vector
        return p.x, p.y, rot.x, rot.y, v.x, v.y, body.angular_velocity

    def nu(self, body: pymunk.Body, h: HullConfig) -> Vec3:
        """(u, v, r) at CO in the body frame."""
        return _nu(self._read(body), h.xg_m)

    def _fenders(self, states: list[_State]) -> list[list[float]]:
        """Fender forces this step as body-frame wrenches at CO (index 0 the barge, i the boat
        of robot id i); records each boat's reading."""
        f = self.cfg.boat.fender
        k, cd = f.stiffness_npm / f.points, f.damping_nspm / f.points
        ct = f.tangential_damping_nspm / f.points
        sb = self.cfg.barge
        bst = states[0]
        bx, by, bc, bs, bvx, bvy, bw = bst
        hl, hb = sb.length_m / 2, sb.beam_m / 2
        out = [[0.0, 0.0, 0.0] for _ in states]
        for rs in self.robots:
            st = states[rs.robot_id]
            x0, y0, c, s, vx, vy, w = st
            xg = rs.hull.cfg.xg_m
            fx_tot = fy_tot = 0.0
            contact = False
            for lx, ly in rs.fender_points:
                px, py = x0 + c * lx - s * ly, y0 + s * lx + c * ly
                # the point in the barge's frame (origin at its CG, CO xg behind)
                dx, dy = px - bx, py - by
                qx, qy = bc * dx + bs * dy + sb.xg_m, -bs * dx + bc * dy
                if not (-hl < qx < hl and -hb < qy < hb):
                    continue
                depths = (qx + hl, hl - qx, qy + hb, hb - qy)
                j = min(range(4), key=depths.__getitem__)
                nlx, nly = ((-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0))[j]
                nx, ny = bc * nlx - bs * nly, bs * nlx + bc * nly  # outward, world
                # relative velocity of the boat's point to the barge's material point
                rvx = vx - w * (py - y0) - (bvx - bw * dy)
                rvy = vy + w * (px - x0) - (bvy + bw * dx)
                fn = k * depths[j] - cd * (rvx * nx + rvy * ny)
                if fn <= 0.0:
                    continue
                contact = True
                vt = -rvx * ny + rvy * nx
                ft = -max(-f.friction * fn, min(f.friction * fn, ct * vt))
                fx, fy = fn * nx - ft * ny, fn * ny + ft * nx  # on the boat
                fx_tot += fx
                fy_tot += fy
                _add_wrench(out[rs.robot_id], st, xg, fx, fy, px, py)
                _add_wrench(out[0], bst, sb.xg_m, -fx, -fy, px, py)
            rs.fender_contact = contact
            rs.fender_world_n = (-fx_tot, -fy_tot)
            rs.fender_n = -(fx_tot * c + fy_tot * s)
        return out

    def _apply(self, body: pymunk.Body, st: _State, hull: Hull, tau: Vec3,
               weather: _Weather | None) -> None:
        """Hand pymunk the rigid-body wrench that moves the hull as the full model does."""
        h = hull.cfg
        c, s = st[2], st[3]
        u, v, r = _nu(st, h.xg_m)
        cur = (0.0, 0.0)
        if weather is not None:
            ex, ey, en = self._env_wrench(h, body.angle, u, v, weather)
            tau = (tau[0] + ex, tau[1] + ey, tau[2] + en)
            cur = (c * weather[0] + s * weather[1], -s * weather[0] + c * weather[1])
        acc = hull.accel((u, v, r), tau, cur)
        x, y, n = hull.rigid_body_wrench((u, v, r), acc)
        fx, fy = c * x - s * y, s * x + c * y
        # force at CO, moment about CO: about the CG that adds r_CO x F, r_CO = -xg e_x
        body.force = (fx, fy)
        body.torque = n - h.xg_m * (c * fy - s * fx)

    def step(self) -> None:
        if self.watchdog_steps is not None:
            self._watch(self.watchdog_steps)
        for rs in self.robots:
            if rs.thrust_n != rs.set_n:  # at its set point (within range) it stays there
                thrusters_step(rs.thrust_n, rs.set_n, self.thrusters, self.dt_s)
        states = [self._read(self.barge)] + [self._read(rs.body) for rs in self.robots]
        fenders = self._fenders(states)
        weather = self.weather(self.time_s) if self._has_env else None
        fb = fenders[0]
        self._apply(self.barge, states[0], self.barge_hull, (fb[0], fb[1], fb[2]), weather)
        for rs in self.robots:
            tx, ty, tn = thrust_wrench(rs.thrust_n, self.thrusters)
            fw = fenders[rs.robot_id]
            self._apply(rs.body, states[rs.robot_id], rs.hull,
                        (tx + fw[0], ty + fw[1], tn + fw[2]), weather)
        self.space.step(self.dt_s)
        self.steps += 1
        self.time_s += self.dt_s

    # -- reading -----------------------------------------------------------------
    def plate_force(self, rs: BoatState) -> tuple[float, bool]:
        """The fender's load cell: the contact force along the boat's axis, last step [N]."""
        return rs.fender_n, rs.fender_contact

    def plate_angle_rad(self, rs: BoatState) -> float:
        return 0.0  # a fender has no hinge

    def bodies(self) -> list[tuple[str, pymunk.Body]]:
        return [("box", self.barge)] + [(f"robot_{rs.robot_id}", rs.body) for rs in self.robots]


def _nu(st: _State, xg: float) -> Vec3:
    """(u, v, r) at CO, body frame, from a body's state (CO lies xg behind the CG)."""
    _, _, c, s, vx, vy, w = st
    vx, vy = vx + w * xg * s, vy - w * xg * c
    return c * vx + s * vy, -s * vx + c * vy, w


def _add_wrench(acc: list[float], st: _State, xg: float, fx: float, fy: float,
                px: float, py: float) -> None:
    """Add a world force at a world point to ``acc``, a body-frame wrench at CO."""
    x0, y0, c, s = st[0], st[1], st[2], st[3]
    dx, dy = px - (x0 - xg * c), py - (y0 - xg * s)
    bx, by = c * fx + s * fy, -s * fx + c * fy
    lx, ly = c * dx + s * dy, -s * dx + c * dy
    acc[0] += bx
    acc[1] += by
    acc[2] += lx * by - ly * bx
