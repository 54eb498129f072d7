"""A whole run in one TOML file, loaded into frozen typed dataclasses.

``load_scenario(path, overrides=["controller.rate_hz=20"])`` gives a
:class:`Scenario`; any unknown key or bad value raises
:class:`~testbed.config.ConfigError` naming the dotted key. The law
parameter types come from ``control/`` so a gain is declared once.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path as FsPath
from typing import Any, Literal

import numpy as np

from control.architecture import ArchitectureParams
from control.dynamic import DynamicParams
from control.progress import StallParams
from control.robot_level import ContactParams, RobotLevelParams
from control.task import TaskParams
from control.vessel_level import VelocityGains
from testbed.bounds import bounded
from testbed.config import (
    ConfigError,
    apply_overrides,
    build,
    merge_tables,
    parse_value,
    replace_path,
    toml_document,
)
from testbed.impair import LinksConfig
from testbed.messages import MAX_ROBOTS
from testbed.shapes import (
    HingedSpec,
    LShapeSpec,
    ObjectSpec,
    PolygonSpec,
    RectangleSpec,
    RigidSpec,
)

# Ranges (testbed.bounds): rates > 0; masses, lengths and time constants > 0; noise,
# friction and tolerances >= 0; probabilities in [0, 1]; headings within +-2 pi (a
# heading in degrees is a mistake, not a wrapped angle). Checked at load and on live
# changes, the error naming the dotted key.
TWO_PI = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class RunConfig:
    run_id: str = "run"
    seed: int = bounded(1, ge=0)  # numpy's SeedSequence takes no negative seeds
    duration_s: float = bounded(120.0, gt=0)
    trials: int = bounded(1, ge=1)


@dataclass(frozen=True, slots=True)
class BoxConfig:
    """The pushed object; ``width_m`` is the pushed face (along y of {O})."""

    mass_kg: float = bounded(20.0, gt=0)
    length_m: float = bounded(0.6, gt=0)
    width_m: float = bounded(1.6, gt=0)
    mu_static: float = bounded(0.5, ge=0)
    mu_kinetic: float = bounded(0.4, ge=0)
    casters: bool = False
    mu_casters: float = bounded(0.03, ge=0)
    contact_friction: float = bounded(0.3, ge=0)


def box_spec(box: BoxConfig) -> RectangleSpec:
    """The ``[box]`` table as an object spec; casters set both floor coefficients."""
    mu_s = box.mu_casters if box.casters else box.mu_static
    mu_k = box.mu_casters if box.casters else box.mu_kinetic
    return RectangleSpec(length_m=box.length_m, width_m=box.width_m, mass_kg=box.mass_kg,
                         mu_static=mu_s, mu_kinetic=mu_k, contact_friction=box.contact_friction)


# [object] kind -> spec; "box" at the top level is the [box] table, in a hinged part a rectangle
_RIGID_KINDS: dict[str, type[RigidSpec]] = {"box": RectangleSpec, "polygon": PolygonSpec,
                                            "lshape": LShapeSpec}


def _rigid_from_table(data: Any, path: str) -> RigidSpec:
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a table with kind = \"box\", \"polygon\" or "
                          f"\"lshape\", got {data!r}")
    fields_ = dict(data)
    kind = fields_.pop("kind", None)
    if kind not in _RIGID_KINDS:
        raise ConfigError(f"{path}.kind: expected one of \"box\", \"polygon\", \"lshape\", "
                          f"got {kind!r}")
    return build(_RIGID_KINDS[kind], fields_, path)


def object_kind(spec: ObjectSpec | None) -> str:
    """The ``[object]`` kind of a spec (None: ``"box"``, the [box] table)."""
    if spec is None:
        return "box"
    if isinstance(spec, HingedSpec):
        return "hinged"
    return next(k for k, cls in _RIGID_KINDS.items() if isinstance(spec, cls))


def object_from_table(data: Any, path: str = "object") -> ObjectSpec | None:
    """The ``[object]`` table as a spec (None: ``kind = "box"``, the ``[box]`` table).

    ``kind`` = ``"box"`` (the default: the paper's rectangle, sized in ``[box]``),
    ``"polygon"`` (:class:`~testbed.shapes.PolygonSpec`'s fields), ``"lshape"``
    (:class:`~testbed.shapes.LShapeSpec`'s) or ``"hinged"`` (``hinge_m``, ``offset_b``,
    ``limit_rad``, ``hinge_friction_nm`` and the tables ``part_a``, ``part_b``, each a
    ``kind = "box" | "polygon" | "lshape"`` part with its fields). Errors name the dotted key.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a table, got {data!r}")
    fields_ = dict(data)
    kind = fields_.pop("kind", "box")
    if kind == "box":
        if fields_:
            raise ConfigError(f"{path}.{sorted(fields_)[0]}: unknown key; kind = \"box\" is the "
                              "[box] table (set the box's size and friction there)")
        return None
    if kind in ("polygon", "lshape"):
        return build(_RIGID_KINDS[kind], fields_, path)
    if kind != "hinged":
        raise ConfigError(f"{path}.kind: expected one of \"box\", \"polygon\", \"lshape\", "
                          f"\"hinged\", got {kind!r}")
    for part in ("part_a", "part_b"):
        if part not in fields_:
            raise ConfigError(f"{path}.{part}: missing; expected a table with kind = \"box\", "
                              "\"polygon\" or \"lshape\" and its fields")
        fields_[part] = _rigid_from_table(fields_[part], f"{path}.{part}")
    return build(HingedSpec, fields_, path)


@dataclass(frozen=True, slots=True)
class RobotConfig:
    """One Pioneer 3-AT-class robot with a hinged force plate."""

    mass_kg: float = bounded(14.0, gt=0)
    length_m: float = bounded(0.508, gt=0)
    width_m: float = bounded(0.497, gt=0)
    track_m: float = bounded(0.40, gt=0)
    v_max_mps: float = bounded(0.7, gt=0)
    accel_max_mps2: float = bounded(0.3, gt=0)
    omega_max_radps: float = bounded(2.44, gt=0)
    mu_traction: float = bounded(0.6, ge=0)
    mu_lateral: float = bounded(0.9, ge=0)
    odom_scale_error: float = bounded(0.01, gt=-1, lt=1)  # odometry scales by 1 + error
    odom_omega_bias_radps: float = 0.002  # signed drift: any finite value
    plate_width_m: float = bounded(0.45, gt=0)
    plate_depth_m: float = bounded(0.03, gt=0)
    plate_mass_kg: float = bounded(0.5, gt=0)
    plate_travel_rad: float = bounded(0.5, ge=0, le=math.pi / 2)  # hinge limit, +- this
    plate_gap_m: float = bounded(0.02, ge=0)
    # the base's own motor controller (ARCOS on a Pioneer): with no wheel command for
    # base_watchdog_s it ramps the wheels to zero at base_decel_mps2
    base_watchdog_s: float = bounded(2.0, gt=0)
    base_decel_mps2: float = bounded(0.3, gt=0)
    # "speed": the base runs its wheel-speed loop on WheelCommand set points (the paper);
    # "torque": its motors take WheelTorqueCommand (per side, N m), for the dynamic controller
    command: Literal["speed", "torque"] = "speed"
    wheel_radius_m: float = bounded(0.1075, gt=0)  # Pioneer 3-AT tyres: 21.5 cm diameter
    wheel_torque_max_nm: float = bounded(4.6, gt=0, le=1e3)  # per side: 2 tau / rho ~ traction; le: the WheelTorqueCommand range
    motor_no_load_mps: float = bounded(0.0, ge=0)  # wheel speed at zero torque; 0: v_max_mps
    # Coulomb yaw friction of skid steering in torque mode. Kozlowski & Pazderski (Int. J.
    # Appl. Math. Comput. Sci. 14, 2004) give mu_l m g a ~ 5 N m on concrete; 0.5 keeps the
    # dynamic controller's heading dead band T / (I k_heading) near 0.1 rad at 10 Hz
    skid_torque_nm: float = bounded(0.5, ge=0)


@dataclass(frozen=True, slots=True)
class PlantConfig:
    module: str = ""  # the implementation of this role: an entry point of testbed.nodes or a module
    kind: Literal["ground", "marine"] = "ground"  # the world: plant_sim.world or plant_sim.marine
    rate_hz: float = bounded(240.0, gt=0)
    drive_rate_hz: float = bounded(60.0, gt=0)  # the wheels' speed loop and the friction-state update
    truth_rate_hz: float = bounded(60.0, gt=0)
    plate_rate_hz: float = bounded(60.0, gt=0)
    odom_rate_hz: float = bounded(30.0, gt=0)
    gravity_mps2: float = bounded(9.81, gt=0)
    v_stick_mps: float = bounded(0.002, ge=0)
    iterations: int = bounded(20, ge=1)
    walls: tuple[float, ...] = bounded((), max_len=4)  # (x_min, y_min, x_max, y_max) or empty

    def __post_init__(self) -> None:
        w = self.walls
        if w and not (len(w) == 4 and w[0] < w[2] and w[1] < w[3]):
            raise ValueError("walls: expected [] or [x_min, y_min, x_max, y_max] with "
                             f"x_min < x_max and y_min < y_max, got {list(w)!r}")


# -- the marine plant (plant.kind = "marine"): every default is cited in
# deploy/scenarios/marine.toml; hydrodynamic derivatives follow Fossen's signs (damping and
# added-mass derivatives <= 0), so a positive value there is a mistake caught at load;
# cross-coupling derivatives and offsets are signed, their wide ranges only catch typos
_COUPLING = {"ge": -1e6, "le": 1e6}
_OFFSET_M = {"ge": -50.0, "le": 50.0}  # a point within a hull


@dataclass(frozen=True, slots=True)
class HullConfig:
    """One floating rigid body's 3-DOF maneuvering coefficients (Fossen 2011, ch. 6-7).

    Body frame at the hull's origin CO (midships, on the centre line), x forward, y to
    port in this plant's right-handed plane (z up); the CG lies ``xg_m`` ahead of CO.
    Defaults: CyberShip II, a 1:70 supply-ship model (Skjetne, Smogeli & Fossen 2004).
    """

    mass_kg: float = bounded(23.8, gt=0)
    iz_kgm2: float = bounded(1.76, gt=0)  # about CO's z axis
    xg_m: float = bounded(0.046, **_OFFSET_M)
    length_m: float = bounded(1.255, gt=0)
    beam_m: float = bounded(0.29, gt=0)
    x_udot: float = bounded(-2.0, le=0)
    y_vdot: float = bounded(-10.0, le=0)
    y_rdot: float = bounded(0.0, **_COUPLING)  # == n_vdot: M_A is symmetric (Fossen 2011, Ch. 6)
    n_vdot: float = bounded(0.0, **_COUPLING)
    n_rdot: float = bounded(-1.0, le=0)
    x_u: float = bounded(-0.72253, le=0)
    x_uu: float = bounded(-1.32742, le=0)  # X_|u|u
    x_uuu: float = bounded(-5.86643, le=0)
    y_v: float = bounded(-0.88965, le=0)
    y_vv: float = bounded(-36.47287, le=0)  # Y_|v|v
    y_rv: float = bounded(-0.805, **_COUPLING)  # Y_|r|v; cross terms are signed
    y_r: float = bounded(-7.25, **_COUPLING)
    y_vr: float = bounded(-0.845, **_COUPLING)  # Y_|v|r
    y_rr: float = bounded(-3.45, **_COUPLING)  # Y_|r|r
    n_v: float = bounded(0.0313, **_COUPLING)
    n_vv: float = bounded(3.95645, **_COUPLING)  # N_|v|v
    n_rv: float = bounded(0.13, **_COUPLING)  # N_|r|v
    n_r: float = bounded(-1.9, le=0)
    n_vr: float = bounded(0.08, **_COUPLING)  # N_|v|r
    n_rr: float = bounded(-0.75, le=0)  # N_|r|r
    # wind (Fossen 2011, Ch. 8): projected areas above water and the load coefficients
    frontal_area_m2: float = bounded(0.04, ge=0)
    lateral_area_m2: float = bounded(0.15, ge=0)
    wind_cx: float = bounded(0.6, ge=0, le=2)
    wind_cy: float = bounded(0.8, ge=0, le=2)
    wind_cn: float = bounded(0.1, ge=0, le=1)
    drift_reflection: float = bounded(0.5, ge=0, le=1)  # wave drift: reflected share

    def __post_init__(self) -> None:
        if self.y_rdot != self.n_vdot:
            raise ValueError(f"y_rdot: expected n_vdot ({self.n_vdot!r}): the added-mass "
                             f"matrix is symmetric, got {self.y_rdot!r}")
        if self.iz_kgm2 <= self.mass_kg * self.xg_m ** 2:
            raise ValueError(f"iz_kgm2: expected > mass_kg * xg_m^2 (a positive inertia about "
                             f"the CG), got {self.iz_kgm2!r}")


@dataclass(frozen=True, slots=True)
class ThrusterConfig:
    """A fixed thruster: where it sits (body frame at CO), where it pushes, its limits."""

    x_m: float = bounded(0.0, **_OFFSET_M)  # signed positions in the hull's body frame
    y_m: float = bounded(0.0, **_OFFSET_M)
    angle_rad: float = bounded(0.0, ge=-TWO_PI, le=TWO_PI)  # direction of positive thrust
    max_n: float = bounded(1.0, gt=0)
    min_n: float = bounded(0.0, le=0)  # 0: one-way (pushes only), < 0: reversible
    slew_nps: float = bounded(2.0, gt=0)  # how fast the thrust can change [N/s]


@dataclass(frozen=True, slots=True)
class FenderConfig:
    """A compliant bow fender: a spring-damper face ``depth_m`` ahead of the bow."""

    width_m: float = bounded(0.2, gt=0)
    depth_m: float = bounded(0.04, gt=0)  # free length: the hull hits beyond it
    stiffness_npm: float = bounded(1000.0, gt=0)
    damping_nspm: float = bounded(100.0, ge=0)
    friction: float = bounded(0.5, ge=0)  # rubber on the hull: tangential <= friction * normal
    # sticking, regularised: tangential force = -damping * slip speed up to friction * normal
    tangential_damping_nspm: float = bounded(500.0, ge=0)
    points: int = bounded(3, ge=1, le=16)  # contact points across the face


def _stern_pair() -> tuple[ThrusterConfig, ...]:
    return (ThrusterConfig(-0.55, 0.07, 0.0, 1.0, -0.5, 2.0),
            ThrusterConfig(-0.55, -0.07, 0.0, 1.0, -0.5, 2.0),
            ThrusterConfig(0.45, 0.0, math.pi / 2, 0.5, -0.5, 2.0))


@dataclass(frozen=True, slots=True)
class BoatConfig(HullConfig):
    thrusters: tuple[ThrusterConfig, ...] = bounded(factory=_stern_pair, min_len=1, max_len=8)
    fender: FenderConfig = field(default_factory=FenderConfig)


@dataclass(frozen=True, slots=True)
class BargeConfig(HullConfig):
    """The pushed pontoon; defaults: 2.4 x 1.2 m, 0.08 m draft (see marine.toml)."""

    mass_kg: float = bounded(230.0, gt=0)
    iz_kgm2: float = bounded(138.0, gt=0)
    xg_m: float = bounded(0.0, **_OFFSET_M)
    length_m: float = bounded(2.4, gt=0)
    beam_m: float = bounded(1.2, gt=0)
    x_udot: float = bounded(-12.0, le=0)
    y_vdot: float = bounded(-24.0, le=0)
    n_rdot: float = bounded(-11.5, le=0)
    x_u: float = bounded(-2.4, le=0)
    x_uu: float = bounded(-48.0, le=0)
    x_uuu: float = bounded(0.0, le=0)
    y_v: float = bounded(-4.8, le=0)
    y_vv: float = bounded(-96.0, le=0)
    y_rv: float = bounded(0.0, **_COUPLING)
    y_r: float = bounded(0.0, **_COUPLING)
    y_vr: float = bounded(0.0, **_COUPLING)
    y_rr: float = bounded(0.0, **_COUPLING)
    n_v: float = bounded(0.0, **_COUPLING)
    n_vv: float = bounded(0.0, **_COUPLING)
    n_rv: float = bounded(0.0, **_COUPLING)
    n_r: float = bounded(-2.1, le=0)
    n_vr: float = bounded(0.0, **_COUPLING)
    n_rr: float = bounded(-41.5, le=0)
    frontal_area_m2: float = bounded(0.06, ge=0)
    lateral_area_m2: float = bounded(0.12, ge=0)
    drift_reflection: float = bounded(0.8, ge=0, le=1)


@dataclass(frozen=True, slots=True)
class DisturbanceConfig:
    """One slowly varying scalar: ``mean`` plus a seeded zero-mean sum of sinusoids of
    standard deviation ``sigma`` with periods in [``period_min_s``, ``period_max_s``]."""

    mean: float = bounded(0.0, ge=-100, le=100)  # signed: m/s, rad or m
    sigma: float = bounded(0.0, ge=0, le=100)
    period_min_s: float = bounded(20.0, gt=0)
    period_max_s: float = bounded(200.0, gt=0)

    def __post_init__(self) -> None:
        if self.period_min_s > self.period_max_s:
            raise ValueError(f"period_min_s: expected <= period_max_s ({self.period_max_s!r}), "
                             f"got {self.period_min_s!r}")


@dataclass(frozen=True, slots=True)
class EnvironmentConfig:
    """Current, wind and mean wave drift over the whole basin (world frame, directions
    the way each one goes, counter-clockwise from +x)."""

    water_density_kgpm3: float = bounded(1000.0, gt=0)
    air_density_kgpm3: float = bounded(1.225, gt=0)
    current_mps: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    current_dir_rad: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    wind_mps: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    wind_dir_rad: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    wave_amplitude_m: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    wave_dir_rad: DisturbanceConfig = field(default_factory=DisturbanceConfig)


@dataclass(frozen=True, slots=True)
class MarineConfig:
    """The marine world: ``robots`` boats pushing one barge (the scenario's object)."""

    boat: BoatConfig = field(default_factory=BoatConfig)
    barge: BargeConfig = field(default_factory=BargeConfig)
    env: EnvironmentConfig = field(default_factory=EnvironmentConfig)
    boat_spacing_m: float = bounded(0.4, gt=0)  # start: bows abreast on the barge's stern
    thruster_watchdog_s: float = bounded(1.0, ge=0)  # thrust to 0 without commands; 0: off
    hull_friction: float = bounded(0.2, ge=0)  # hull-on-hull contact (pymunk), a backstop


@dataclass(frozen=True, slots=True)
class SegmentConfig:
    kind: Literal["line", "arc"] = "line"
    length_m: float = bounded(0.0, ge=0)
    radius_m: float = bounded(0.0, ge=0)
    turn_rad: float = bounded(0.0, ge=-TWO_PI, le=TWO_PI)  # signed: > 0 turns left


@dataclass(frozen=True, slots=True)
class PathConfig:
    start_xy: tuple[float, float] = (0.0, 0.0)
    start_heading_rad: float = bounded(0.0, ge=-TWO_PI, le=TWO_PI)
    segments: tuple[SegmentConfig, ...] = bounded((SegmentConfig("line", 12.0),), min_len=1)
    waypoints: tuple[tuple[float, float], ...] = ()  # if set: a polyline instead

    def __post_init__(self) -> None:
        # what each kind needs (the other kind's fields are unused, so 0 there is fine)
        for i, sg in enumerate(self.segments):
            if sg.kind == "line" and sg.length_m <= 0:
                raise ValueError(f"segments[{i}].length_m: expected a value > 0 for a line, "
                                 f"got {sg.length_m!r}")
            if sg.kind == "arc" and sg.radius_m <= 0:
                raise ValueError(f"segments[{i}].radius_m: expected a value > 0 for an arc, "
                                 f"got {sg.radius_m!r}")
            if sg.kind == "arc" and sg.turn_rad == 0:
                raise ValueError(f"segments[{i}].turn_rad: expected a nonzero turn for an arc")
        if len(self.waypoints) == 1:
            raise ValueError("waypoints: expected none or at least 2 points, got 1")
        for i, (a, b) in enumerate(zip(self.waypoints, self.waypoints[1:]), start=1):
            if a == b:  # a zero-length segment has no heading
                raise ValueError(f"waypoints[{i}]: expected a point apart from the one before, "
                                 f"got {list(b)!r} twice")


@dataclass(frozen=True, slots=True)
class EstimatorConfig:
    kind: Literal["ekf", "raw"] = "ekf"
    # process noise: > 0 keeps the filter's covariance from collapsing onto one estimate
    sigma_v_mps: float = bounded(0.05, gt=0)
    sigma_omega_radps: float = bounded(0.1, gt=0)
    box_sigma_acc_mps2: float = bounded(0.2, gt=0)
    box_sigma_alpha_radps2: float = bounded(0.2, gt=0)
    gate: bool = True
    # checkpoints kept to fuse late messages at their stamps; older ones are dropped, counted
    history_s: float = bounded(2.0, gt=0)
    # the box's heading also from its pushed face: two robots pressing on it (both force
    # readings >= contact_force_n) lie along it; contact_sigma_rad is that cue's own spread
    # on top of the robots' position estimates (their errors last: it is not white).
    # Off: it halves the box's heading error (0.074 -> 0.041 rad RMS, heading NEES mean
    # 0.87 at 0.05 rad) but not RMS e_CT (0.124 vs 0.127 m, 12 paper trials each)
    contact_heading: bool = False
    contact_force_n: float = bounded(20.0, ge=0)
    contact_sigma_rad: float = bounded(0.05, gt=0)


@dataclass(frozen=True, slots=True)
class DriveConfig:
    """``[controller.dynamic.drive]``: the heading loop of
    :class:`control.dynamic.DiffDriveParams`; its wheel radius, track and torque limit are
    the robot's own (``robot.wheel_radius_m``, ``robot.track_m``,
    ``robot.wheel_torque_max_nm``), one source each."""

    inertia_kgm2: float = bounded(0.59, gt=0)
    k_heading: float = bounded(4.0, ge=0)
    k_heading_rate: float = bounded(4.0, ge=0)
    k_torque_ff: float = bounded(0.0, ge=0)  # 1 passes J^T F's torque
    force_deadband_n: float = bounded(0.5, ge=0)
    allow_reverse: bool = True


@dataclass(frozen=True, slots=True)
class DynamicConfig(DynamicParams):
    """``[controller.dynamic]``: the law's gains (:class:`control.dynamic.DynamicParams`,
    task axes: x_O, y_O of the box, theta_c, d, phi1, phi2), the controller's model of
    each robot (``mass_kg``, ``drive.inertia_kgm2``, ``d_linear``), the wheel mapping
    (``drive``) and ``push_speed_mps``: the reference rate along x_O that the force
    dimensions' damping ``kv_force`` is relative to (Coulomb friction alone sets no
    speed for a force-controlled push)."""

    # finite, so that a table written back to TOML loads again
    force_limit: tuple[float, ...] = bounded((150.0, 1e3, 60.0, 1e3, 1e3, 1e3), gt=0)
    mass_kg: float = bounded(14.5, gt=0)  # robot and plate
    d_linear: tuple[float, ...] = bounded((0.0, 0.0, 0.0), ge=0, min_len=3, max_len=3)
    push_speed_mps: float = bounded(0.1, ge=0)
    drive: DriveConfig = field(default_factory=DriveConfig)


@dataclass(frozen=True, slots=True)
class TaskConfig(TaskParams):
    """The task state machine (control.task): approach the contacts, engage, transport,
    re-engage, disengage and park (offboard_controller.task_runner). ``enabled``: run it
    (``placement.mode = "scattered"`` always does: the robots start away from the object);
    a plate reading ``contact_force_n`` [N] or more is in contact."""

    enabled: bool = False
    contact_force_n: float = bounded(8.0, gt=0, le=1000)


@dataclass(frozen=True, slots=True)
class VesselControlConfig(VelocityGains):
    """``[controller.vessel]`` (``plant.kind = "marine"``, offboard_controller.marine): each
    boat's model-based velocity loop, :func:`control.vessel_level.velocity_to_wrench` with
    bandwidths ``k_surge``, ``k_sway``, ``k_yaw`` [1/s] on ``[marine.boat]``'s own model;
    ``sigma_acc_mps2``, ``sigma_alpha_radps2``: the process noise of each boat's
    constant-velocity filter (a boat has no odometry; its velocity is the filter's);
    ``fender_ff`` adds the boat's fender reading to its surge (the contact force it
    pushes against, measured); ``share_reach``, ``torque_priority``, ``share_min_n``:
    the upper bound, the torque's weight and the lower bound of the fender shares
    (:func:`offboard_controller.marine.fender_shares`)."""

    sigma_acc_mps2: float = bounded(0.1, gt=0)
    sigma_alpha_radps2: float = bounded(0.1, gt=0)
    fender_ff: bool = True
    # offboard_controller.marine.fender_shares: a share is at most this part of the
    # thrusters' reach ahead (the rest: the hull's own drag and the velocity law), and
    # the torque weighs torque_priority times the push (per the boats' largest lever)
    share_reach: float = bounded(0.85, gt=0, le=1)
    torque_priority: float = bounded(3.0, ge=0)
    # every boat's share is at least this [N] (no more than an equal share of the push):
    # a loaded fender's friction holds the boat on the stern as the barge turns
    share_min_n: float = bounded(0.0, ge=0, le=10)


@dataclass(frozen=True, slots=True)
class ControllerConfig(ArchitectureParams):
    """The laws' parameters ``path``, ``hybrid``, ``robot`` and ``c_d`` (with their ranges and
    the check of d) are :class:`control.architecture.ArchitectureParams`' own, so the node
    passes this table to the laws as it is; the fields below are the node's."""

    module: str = ""  # the implementation of this role: an entry point of testbed.nodes or a module
    rate_hz: float = bounded(10.0, gt=0)
    command: Literal["velocity", "holonomic"] = "velocity"
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    stall: StallParams = field(default_factory=StallParams)
    contact: ContactParams = field(default_factory=ContactParams)  # re-engage a lost face
    stale_after_s: float = bounded(1.0, gt=0)
    # a robot lost this long [s] leaves the formation and the others re-plan (N >= 3 on
    # optimised contacts; offboard_controller.node); longer than the run: hold for it instead
    replan_after_s: float = bounded(2.0, gt=0)
    task: TaskConfig = field(default_factory=lambda: TaskConfig())  # approach .. park
    # "kinematic": the paper's resolved-rate Fig. 2; "dynamic": the model-based cluster
    # controller (offboard_controller.dynamic) on torque-driven bases (robot.command)
    kind: Literal["kinematic", "dynamic"] = "kinematic"
    dynamic: DynamicConfig = field(default_factory=DynamicConfig)
    vessel: VesselControlConfig = field(default_factory=VesselControlConfig)  # the boats' loop


@dataclass(frozen=True, slots=True)
class SensorConfig:
    """Force sensor model, in the order applied: bias, noise, low-pass, quantise, clip."""

    rate_hz: float = bounded(20.0, gt=0)
    # upper bounds within the ForceReading range (|F| <= 1e4 N): a live set of 1e308 would
    # make every reading invalid at the controller (bench_faults' fuzz found it)
    noise_n: float = bounded(3.0, ge=0, le=1000)
    bias_n: float = bounded(2.0, ge=-1000, le=1000)  # signed calibration offset
    bias_spread_n: float = bounded(2.0, ge=0, le=1000)
    lpf_hz: float = bounded(5.0, gt=0, le=1000)  # 0 would freeze the reading at its first sample
    quantum_n: float = bounded(0.5, ge=0, le=100)  # 0: no quantisation
    max_n: float = bounded(200.0, gt=0, le=5000)


@dataclass(frozen=True, slots=True)
class RobotAgentConfig:
    module: str = ""  # the implementation of this role: an entry point of testbed.nodes or a module
    mode: Literal["velocity", "onboard"] = "velocity"
    wheel_rate_hz: float = bounded(50.0, gt=0)
    odom_rate_hz: float = bounded(10.0, gt=0)
    watchdog_s: float = bounded(0.5, gt=0)
    max_command_age_s: float = bounded(1.0, gt=0)  # older commands (receiver clock) are dropped, counted
    sensor: SensorConfig = field(default_factory=SensorConfig)
    onboard: RobotLevelParams = field(default_factory=RobotLevelParams)


@dataclass(frozen=True, slots=True)
class TrackerConfig:
    module: str = ""  # the implementation of this role: an entry point of testbed.nodes or a module
    rate_hz: float = bounded(10.0, gt=0)
    sigma_m: float = bounded(0.2, ge=0, le=10)  # a tag within the TrackedPose range
    dropout: float = bounded(0.0, ge=0, le=1)
    outlier_prob: float = bounded(0.0, ge=0, le=1)
    outlier_m: float = bounded(1.5, ge=0, le=100)
    tag_inset_m: float = bounded(0.02, ge=0, le=1)
    # GPS-class error common to a body's antennas: a first-order Gauss-Markov process per
    # axis of standard deviation bias_sigma_m and correlation time bias_tau_s (0: none)
    bias_sigma_m: float = bounded(0.0, ge=0, le=100)
    bias_tau_s: float = bounded(60.0, gt=0)


@dataclass(frozen=True, slots=True)
class TrustConfig:
    """What every receiver accepts (the driver checks, before a node sees a message)."""

    max_age_s: float = bounded(10.0, gt=0)  # a stamp older than this on the receiver's clock is stale
    max_future_s: float = bounded(0.5, ge=0)  # ... or further ahead of it than this (clock skew allowed)


@dataclass(frozen=True, slots=True)
class TrialConfig:
    """Initial box placement: trial 0 perpendicular to the path, later ones random."""

    first_offset_m: float = -1.5  # signed, to the left of the path: any finite value
    first_heading_rad: float = bounded(math.pi / 2, ge=-TWO_PI, le=TWO_PI)
    x_m: float = 1.0  # signed, along the path's first heading: any finite value
    offset_min_m: float = bounded(0.8, ge=0)  # |offset| of later trials, either side
    offset_max_m: float = bounded(1.5, ge=0)
    heading_max_rad: float = bounded(0.6, ge=0, le=math.pi)
    converge_band_m: float = bounded(0.3, gt=0)

    def __post_init__(self) -> None:
        if self.offset_min_m > self.offset_max_m:
            raise ValueError(f"offset_min_m: expected a value <= offset_max_m "
                             f"({self.offset_max_m!r}), got {self.offset_min_m!r}")


@dataclass(frozen=True, slots=True)
class EventConfig:
    """A scheduled scenario event: change a link, kill or restart a node, set a live parameter."""

    at_s: float = field(metadata={"ge": 0})  # field(): required, and mypy sees it so
    action: Literal["impair", "kill", "restart", "set"]
    sender: str = "*"
    receiver: str = "*"
    keys: str = "**"
    profile: str = ""
    node: str = ""
    key: str = ""  # action = "set": dotted key, e.g. tracker.sigma_m
    value: str = ""  # ... and its TOML value text, e.g. "0.3"


@dataclass(frozen=True, slots=True)
class PlacementConfig:
    """Where the robots start (ground plant; the marine plant places its boats itself).

    ``mode``: ``"paper"`` (two robots behind [box]'s rear face at y_c +- d, plates nearly
    touching: Sec. VI), ``"optimised"`` (on the contacts :func:`control.setpoints.plan_setpoints`
    chooses for the object, the push along ``direction_rad`` in the object frame),
    ``"explicit"`` (the ``[[robot_start]]`` poses, in the object frame or the world's) or
    ``"scattered"`` (seeded per trial: headings at random, each robot ``min_m`` to
    ``max_m`` from the object's footprint, ``clearance_m`` between robots, inside the walls).
    """

    mode: Literal["paper", "optimised", "explicit", "scattered"] = "paper"
    direction_rad: float = bounded(0.0, ge=-TWO_PI, le=TWO_PI)  # optimised: push direction in {O}
    torque_margin_nm: float = bounded(5.0, ge=0)  # optimised: torque asked beyond the path's turns
    # optimised: "normal", each robot square to its face (the paper's); "push", every robot
    # heading along the push with its plate hinged flat on its face, so a formation on faces
    # at an angle to the push can travel without side slip (plate_travel_rad must reach it)
    heading: Literal["normal", "push"] = "normal"
    # optimised: least distance from a plate's centre to a face's end [m]; 0: half the plate
    # width (the least allowed). Robots headed along the push need more near a shared corner
    corner_margin_m: float = bounded(0.0, ge=0)
    frame: Literal["object", "world"] = "object"  # explicit: the frame of [[robot_start]]
    min_m: float = bounded(2.0, ge=0)  # scattered: distance from the object's footprint
    max_m: float = bounded(5.0, gt=0)
    clearance_m: float = bounded(0.3, ge=0)  # scattered: between robots' footprints

    def __post_init__(self) -> None:
        if self.min_m > self.max_m:
            raise ValueError(f"min_m: expected <= max_m ({self.max_m!r}), got {self.min_m!r}")


@dataclass(frozen=True, slots=True)
class RobotStartConfig:
    """One robot's start pose, ``[[robot_start]]`` in robot id order (placement.frame)."""

    x_m: float = bounded(0.0, ge=-1000, le=1000)  # signed; a start within a kilometre
    y_m: float = bounded(0.0, ge=-1000, le=1000)
    heading_rad: float = bounded(0.0, ge=-TWO_PI, le=TWO_PI)


@dataclass(frozen=True, slots=True)
class Scenario:
    run: RunConfig = field(default_factory=RunConfig)
    box: BoxConfig = field(default_factory=BoxConfig)
    object: ObjectSpec | None = None  # [object]; None: the [box] rectangle (object_from_table)
    robot: RobotConfig = field(default_factory=RobotConfig)
    robots: int = bounded(2, ge=1, le=MAX_ROBOTS)
    placement: PlacementConfig = field(default_factory=PlacementConfig)
    robot_start: tuple[RobotStartConfig, ...] = ()
    plant: PlantConfig = field(default_factory=PlantConfig)
    marine: MarineConfig = field(default_factory=MarineConfig)  # used when plant.kind = "marine"
    path: PathConfig = field(default_factory=PathConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    robot_agent: RobotAgentConfig = field(default_factory=RobotAgentConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    trial: TrialConfig = field(default_factory=TrialConfig)
    links: LinksConfig = field(default_factory=LinksConfig)
    trust: TrustConfig = field(default_factory=TrustConfig)
    events: tuple[EventConfig, ...] = ()
    text: str = ""  # the TOML source (for the log's metadata)

    def __post_init__(self) -> None:
        if self.plant.kind == "ground":
            self._check_placement()
        else:  # the marine world places its boats and barge itself ([marine])
            ground_only = [("object", self.object is not None),
                           ("placement.mode", self.placement != PlacementConfig()),
                           ("robot_start", bool(self.robot_start)),
                           ("robot.command", self.robot.command != "speed")]
            for key, given in ground_only:
                if given:
                    raise ConfigError(f"{key}: a ground-plant setting, not used with "
                                      f"plant.kind = {self.plant.kind!r} (expected it unset)")
        if self.box.mu_kinetic > self.box.mu_static:
            raise ConfigError("box.mu_kinetic: expected <= box.mu_static")
        for name in ("drive_rate_hz", "truth_rate_hz", "plate_rate_hz", "odom_rate_hz"):
            ratio = self.plant.rate_hz / getattr(self.plant, name)
            if abs(ratio - round(ratio)) > 1e-9:
                raise ConfigError(f"plant.{name}: expected a divisor of plant.rate_hz "
                                  f"({self.plant.rate_hz} Hz)")
        if (self.controller.command == "holonomic") != (self.robot_agent.mode == "onboard"):
            raise ConfigError("robot_agent.mode: expected \"onboard\" exactly when "
                              "controller.command = \"holonomic\" (the robot-level law runs on board)")
        if (self.controller.kind == "dynamic") != (self.robot.command == "torque"):
            raise ConfigError("robot.command: expected \"torque\" exactly when controller.kind = "
                              "\"dynamic\" (the dynamic controller commands wheel torques)")
        if self.controller.kind == "dynamic" and self.robot_agent.mode != "velocity":
            raise ConfigError("robot_agent.mode: expected \"velocity\" with controller.kind = "
                              "\"dynamic\" (torques are not run through the on-board law)")
        for i, ev in enumerate(self.events):
            if ev.action == "impair" and ev.profile not in ("ideal", *self.links.profiles):
                raise ConfigError(f"events[{i}].profile: unknown profile {ev.profile!r}")
            if ev.action == "set":
                self._check_set_event(i, ev)

    def _check_placement(self) -> None:
        mode, n = self.placement.mode, len(self.robot_start)
        if mode == "paper" and (self.robots != 2 or self.object is not None):
            what = f"robots = {self.robots}" if self.robots != 2 else "an [object] table"
            raise ConfigError(f"placement.mode: \"paper\" places two robots behind the [box]; "
                              f"with {what} expected \"optimised\", \"explicit\" (and "
                              "[[robot_start]]) or \"scattered\"")
        if mode == "explicit" and n != self.robots:
            raise ConfigError(f"robot_start: expected {self.robots} poses (robots = "
                              f"{self.robots}, placement.mode = \"explicit\"), got {n}")
        if mode != "explicit" and n:
            raise ConfigError(f"robot_start: given with placement.mode = \"{mode}\"; expected "
                              "placement.mode = \"explicit\" to use them")

    def _check_set_event(self, i: int, ev: EventConfig) -> None:
        """A scheduled live change must be a valid value for its key, known now, not mid-run."""
        parts = ev.key.split(".")
        if len(parts) < 2:
            raise ConfigError(f"events[{i}].key: expected the dotted key of a parameter, "
                              f"e.g. tracker.sigma_m, got {ev.key!r}")
        try:
            # the table it is in, not the Scenario: rebuilding that would run this check again
            replace_path(getattr(self, parts[0]), parts[1:], parse_value(ev.value), ev.key)
        except AttributeError:
            raise ConfigError(f"events[{i}]: {ev.key}: unknown key") from None
        except ConfigError as exc:
            raise ConfigError(f"events[{i}]: {exc}") from None

    @property
    def robot_ids(self) -> list[int]:
        return list(range(1, self.robots + 1))

    @property
    def object_spec(self) -> ObjectSpec:
        """The pushed object: ``[object]``, or the ``[box]`` rectangle."""
        return box_spec(self.box) if self.object is None else self.object


def node_names(sc: Scenario) -> list[str]:
    """The nodes of a run, as link rules and the launcher name them."""
    return ["plant", "tracker", "controller", *[f"robot_{i}" for i in sc.robot_ids]]


def parse_scenario(text: str, overrides: list[str] | None = None, source: str = "<string>") -> Scenario:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None
    data = apply_overrides(data, overrides or [])
    if "text" in data:
        raise ConfigError("text: reserved key")
    if "object" in data:  # a tagged table: its kind picks the spec
        data["object"] = object_from_table(data["object"])
    sc = build(Scenario, data)
    return replace(sc, text=text)  # the file as written; overrides are stored beside it


def scenario_from_metadata(md: dict[str, str], extra: list[str] | None = None) -> Scenario:
    """The scenario a log was made with: its stored text and overrides (+ ``extra``)."""
    overrides = [o for o in md.get("overrides", "").split("\n") if o]
    return parse_scenario(md.get("scenario", ""), overrides + list(extra or []), "log metadata")


def _read_toml(p: FsPath, chain: tuple[FsPath, ...] = ()) -> tuple[str, dict[str, Any], bool]:
    """A scenario file's text and table, its ``base`` (a path relative to the file: a
    scenario it extends, itself possibly with a base) merged underneath
    (:func:`testbed.config.merge_tables`: tables key by key, arrays replaced)."""
    try:
        text = p.read_text()
    except OSError as exc:
        where = f"base of {chain[-1]}" if chain else "scenario"
        raise ConfigError(f"{where} {p}: {exc.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    base = data.pop("base", None)
    if base is None:
        return text, data, False
    if not isinstance(base, str) or not base:
        raise ConfigError(f"base: expected the path of a scenario file (relative to {p}), "
                          f"got {base!r}")
    bp = (p.parent / base).resolve()
    if bp in chain or bp == p.resolve():
        raise ConfigError(f"base: {base!r} includes itself (through {', '.join(map(str, chain))})")
    _, under, _ = _read_toml(bp, (*chain, p.resolve()))
    return text, merge_tables(under, data), True


def load_scenario(path: str | FsPath, overrides: list[str] | None = None) -> Scenario:
    """The scenario in a TOML file. A file with ``base = "paper.toml"`` states only what
    differs from that scenario; its text (stored in every log, for replay and resim) is
    then the merged document, so a log never depends on the base file staying as it was."""
    p = FsPath(path)
    text, data, extends = _read_toml(p)
    if extends:
        text = toml_document(data, f"{p.name} with its base resolved (testbed.scenario.load_scenario)")
    return parse_scenario(text, overrides, str(p))


def for_trial(sc: Scenario, trial: int, seed: int | None = None) -> tuple[Scenario, tuple[float, float, float]]:
    """The scenario for trial ``trial`` and the box's initial world pose.

    The seed of trial k is ``seed + k``; the box pose is relative to the
    path start: trial 0 perpendicular to it at ``first_offset_m``. Headings are of the
    push (the object's heading plus ``placement.direction_rad``, the way the formation
    pushes it): 0 is the push along the path's start.
    """
    base_seed = sc.run.seed if seed is None else seed
    s = base_seed + trial
    t = sc.trial
    if trial == 0:
        off, head = t.first_offset_m, t.first_heading_rad
    else:
        rng = np.random.default_rng([s, 7919])
        off = float(rng.uniform(t.offset_min_m, t.offset_max_m)) * (1 if rng.random() < 0.5 else -1)
        head = float(rng.uniform(-t.heading_max_rad, t.heading_max_rad))
    x0, y0 = sc.path.start_xy
    h0 = sc.path.start_heading_rad
    if sc.path.waypoints:
        (x0, y0), (x1, y1) = sc.path.waypoints[0], sc.path.waypoints[1]
        h0 = math.atan2(y1 - y0, x1 - x0)
    bx = x0 + t.x_m * math.cos(h0) - off * math.sin(h0)
    by = y0 + t.x_m * math.sin(h0) + off * math.cos(h0)
    run = replace(sc.run, seed=s, run_id=f"{sc.run.run_id}-t{trial}")
    return replace(sc, run=run), (bx, by, h0 + head - sc.placement.direction_rad)


def build_path(pc: PathConfig) -> Any:
    """The :class:`control.path.Path` a scenario describes."""
    from control.path import Path

    if pc.waypoints:
        return Path.polyline(list(pc.waypoints))
    # PathConfig checked each segment's lengths when it was built
    pieces = [("line", s.length_m, 0.0) if s.kind == "line" else ("arc", s.radius_m, s.turn_rad)
              for s in pc.segments]
    return Path.chain(pc.start_xy[0], pc.start_xy[1], pc.start_heading_rad, pieces)


def robot_start_poses(sc: Scenario, box_pose: tuple[float, float, float]) -> list[tuple[float, float, float]]:
    """The robots' world start poses for the object at ``box_pose``, as ``placement``
    says (:mod:`testbed.placement`); ``"paper"``: behind the box's rear face, plates
    nearly touching it (Sec. VI)."""
    from control.geometry import from_frame

    if sc.placement.mode != "paper":
        from testbed.placement import start_poses

        return start_poses(sc, box_pose)
    r = sc.robot
    x_obj = -(sc.box.length_m / 2 + r.plate_gap_m + r.plate_depth_m + r.length_m / 2 + 0.01)
    d = sc.controller.c_d[3]
    return [from_frame(x_obj, d if i == 1 else -d, 0.0, box_pose) for i in sc.robot_ids]
