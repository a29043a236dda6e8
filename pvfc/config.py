"""Scenario files: schema, defaults, ``--set`` overrides, and clear errors.

A scenario is one task: robot + field + gains + run settings, as YAML. Everything but ``robot``
and ``field`` has a default. Unknown keys are rejected with their YAML path and the nearest valid
key; wrong types and ranges are reported with their path. The ``field`` section is passed to
:func:`pvfc.fields.make`, which validates its parameters.

Example (the paper's Section 5)::

    robot: {name: paper_2link, q0: [0.5, 1.2]}
    field: {type: paper_circle}
    controller: {Kv: 5.0, A: 1000.0}
    simulation: {mode: continuous, duration: 3.0}

Units are SI throughout: [m], [rad], [s], [N m].
"""

from __future__ import annotations

import difflib
import math
import re
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from pvfc import budget
from pvfc._limits import (
    MAX_SCENARIO_BYTES,
    MAX_VALUE_CHARS,
    decode_text,
    load_yaml,
    read_capped,
    short,
)
from pvfc._resources import data_dir
from pvfc.estimators import check_params
from pvfc.exceptions import ConfigError

Number = float
Gain = float | list[float]


#: a scenario name (it names the output folder ``out/<name>``): one plain path component
NAME_RE = re.compile(r"[A-Za-z0-9._-]{1,64}")
#: largest seed of a random generator (NumPy takes any integer >= 0; this keeps it a 64-bit one)
MAX_SEED = 2**63 - 1
#: smallest solver tolerances of the continuous mode: SciPy raises a smaller rtol to
#: 100 x machine epsilon (2.2e-14) with a warning; an atol below 1e-14 [rad, rad/s] asks for
#: more digits than doubles hold near 1
MIN_RTOL, MIN_ATOL = 1e-13, 1e-14
#: longest moving-RMS window of the convergence time [s] (a day: any run is shorter)
MAX_CONVERGENCE_WINDOW = 86_400.0
#: the ``solve_ivp`` methods of the continuous mode
ODE_METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")


def check_name(name: str, what: str = "name") -> str:
    """Return ``name`` if it is a valid scenario name, else raise ConfigError.

    A name matches ``[A-Za-z0-9._-]{1,64}`` and is not ``.`` or ``..``: it becomes the output
    folder ``out/<name>``, so it must not be a path. It is refused, not sanitised.
    """
    if not isinstance(name, str) or not NAME_RE.fullmatch(name) or name in (".", ".."):
        raise ConfigError(f"{what}: {short(name)} is not a valid scenario name: use 1 to 64 of "
                          "the characters A-Z a-z 0-9 . _ - (not '.' or '..'), or give --out")
    return name


def _accepts_bool(annotation: Any) -> bool:
    if annotation is bool or annotation is Any:
        return True
    return any(_accepts_bool(a) for a in typing.get_args(annotation))


def _accepts_text(annotation: Any, text: str) -> bool:
    """Whether ``annotation`` takes the string ``text`` as a string (str, Any, a Literal)."""
    if annotation is str or annotation is Any:
        return True
    if typing.get_origin(annotation) is Literal:
        return text in typing.get_args(annotation)
    return any(_accepts_text(a, text) for a in typing.get_args(annotation))


def _has_bytes(value: Any) -> bool:
    if isinstance(value, bytes | bytearray):
        return True
    if isinstance(value, dict):
        return any(_has_bytes(k) or _has_bytes(v) for k, v in value.items())
    return isinstance(value, list) and any(_has_bytes(v) for v in value)


def _has_bool(value: Any) -> bool:
    if isinstance(value, bool):
        return True
    return isinstance(value, list) and any(isinstance(v, bool) for v in value)


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True, allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _no_bool_numbers(cls, value: Any, info: ValidationInfo) -> Any:
        """Refuse values pydantic would coerce silently.

        A YAML ``true`` is not a number (pydantic would read it as 1), a text such as
        ``"yes"`` is not a boolean (pydantic would read it as true), and binary data is not
        text.
        """
        if _has_bytes(value):
            raise ValueError("must not hold binary data (!!binary)")
        if info.field_name is None:
            return value
        annotation = cls.model_fields[info.field_name].annotation
        if _has_bool(value) and not _accepts_bool(annotation):
            raise ValueError("must be a number, not true/false")
        if (isinstance(value, str) and _accepts_bool(annotation)
                and not _accepts_text(annotation, value)):
            raise ValueError(f"must be true or false, not the text {short(value)}")
        return value


class RobotSection(_Section):
    """``robot:``: which arm, its task, and its initial state."""

    name: str | None = Field(None, description="catalog name (see `pvfc robots`)")
    urdf: str | None = Field(None, description="path to a URDF file (instead of name)")
    package_dirs: list[str] = Field(default_factory=list, description="mesh package directories")
    ee_frame: str | None = Field(None, description="end-effector frame (default: catalog's)")
    task: str | list[str] | None = Field(
        None, description="task coordinates: world position axes such as 'xz' or 'xyz', or 'pose'"
    )
    lock_joints: list[str] | None = Field(None, description="joints held fixed (fingers...)")
    q0: list[float] | None = Field(
        None, description="initial joint positions [rad] (default: chosen, see pvfc.auto)"
    )
    qdot0: list[float] | None = Field(None, description="initial joint velocities [rad/s]")
    friction_viscous: Gain | None = Field(None, description="override F_v [N m s/rad]")
    repair_inertia: bool = Field(
        False, description="drop massless links' inertias and move impossible inertias to the "
        "nearest physical ones instead of refusing the URDF (printed, in summary.json)"
    )
    friction_coulomb: Gain | None = Field(
        None, description="override F_c [N m] (default: the URDF's <dynamics friction>)")
    armature: Gain | None = Field(
        None, description="rotor inertia per joint [kg m^2] (Pinocchio's model.armature; "
        "default 0)")
    dynamics: str | None = Field(
        None, description="identified dynamics file (the dynamics.yaml of `pvfc identify`; "
        "relative to the scenario's folder)")

    @field_validator("armature", "friction_coulomb")
    @classmethod
    def _nonnegative(cls, value: Gain | None) -> Gain | None:
        return _check_nonnegative(value)

    @model_validator(mode="after")
    def _one_source(self) -> RobotSection:
        if self.name is not None and self.urdf is not None:
            raise ValueError(f"give name ({short(self.name)}) or urdf ({short(self.urdf)}), "
                             "not both (a --set of one replaces the other)")
        return self


def _check_nonnegative(value: Gain | None) -> Gain | None:
    """A scalar or per-joint value that must be finite and >= 0 (the length: at load)."""
    if value is None:
        return None
    vals = value if isinstance(value, list) else [value]
    if not vals or any(not (math.isfinite(v) and v >= 0) for v in vals):
        raise ValueError("must be finite and >= 0 (a scalar or one value per joint)")
    return value


class DampingSection(_Section):
    """``controller.damping:``: the damped least-squares schedule of J^+."""

    epsilon: float = Field(0.02, ge=0, description="singular value where damping starts [m]")
    lambda_max: float = Field(0.02, ge=0, description="damping at a singularity [m]")


class ControllerSection(_Section):
    """``controller:``: gains of (19) and the kinematic control (15)."""

    type: str = Field(
        "paper", description="the control law (see pvfc.controllers): paper (default), "
        "passive, pi, tracking"
    )
    params: dict[str, Any] = Field(
        default_factory=dict, description="the law's parameters, physical units (issue 31)"
    )
    Kv: Gain | None = Field(
        None, description="velocity loop gain K_v [N m] (scalar or per joint; default: "
        "25 1/s x M_ii(q0), see pvfc.auto)"
    )
    A: Gain | None = Field(
        None, description="estimator gain A [1/s] (filter, dirty derivative; default: 0.3 / T "
        "sampled, 300 continuous, capped by the encoder, see pvfc.auto)"
    )
    damping: DampingSection = Field(default_factory=DampingSection)
    torque_path: Literal["rnea", "explicit"] = "rnea"
    jdot_pinv: Literal["analytic", "finite_difference"] = "analytic"
    friction: Gain | None = Field(None, description="model F_v [N m s/rad]; default robot's")
    coulomb: Gain | None = Field(
        None, description="model F_c [N m] of the Coulomb compensation F_c tanh(omega_d / eps) "
        "(default the robot's; 0: off)")
    coulomb_smoothing: float | None = Field(
        None, gt=0, description="eps [rad/s] of the compensation (default the robot's, 0.01)")
    torque_limit: Literal["effort"] | Gain | None = Field(
        None, description="null, 'effort' (URDF limits) or per-joint limits [N m]"
    )
    nullspace_gain: float | None = Field(None, gt=0, description="posture gain k_N [1/s]")
    posture: list[float] | None = Field(None, description="null-space posture [rad]")
    velocity_limit: Literal["robot"] | Gain | None = Field(
        "robot", description="'robot' (URDF/catalog joint speed limits), null (off) or per-joint "
        "limits [rad/s]: omega_d is slowed down, keeping its direction"
    )
    joint_limit_gain: float | None = Field(
        None, gt=0, description="null-space joint-limit avoidance gain k_L [1/s] (redundant arms)"
    )

    @field_validator("type")
    @classmethod
    def _law(cls, value: str) -> str:
        from pvfc.controllers import check_type

        try:
            return check_type(value)
        except ConfigError as exc:
            raise ValueError(str(exc).removeprefix("controller.type: ")) from None

    @field_validator("params")
    @classmethod
    def _law_params(cls, value: dict[str, Any], info: ValidationInfo) -> dict[str, Any]:
        kind = info.data.get("type")
        if kind is None:  # the type itself failed validation (reported on its own)
            return value
        from pvfc.controllers import check_params as check_law

        try:
            return check_law(kind, value)
        except ConfigError as exc:
            raise ValueError(str(exc).removeprefix("controller.params.")) from None

    @field_validator("Kv", "A")
    @classmethod
    def _positive(cls, value: Gain | None) -> Gain | None:
        if value is None:
            return None
        vals = value if isinstance(value, list) else [value]
        if not vals or any(not (math.isfinite(v) and v > 0) for v in vals):
            raise ValueError("must be > 0 (a scalar or one value per joint)")
        return value


class EstimatorSection(_Section):
    """``estimator:``: where xi comes from."""

    type: Literal[
        "filter", "velocity", "difference", "dirty_derivative", "kalman", "levant",
        "least_squares", "high_gain", "adaptive_window",
    ] = "filter"
    discretization: Literal["euler", "implicit"] = Field(
        "implicit", description="filter discretization at the sample period"
    )
    params: dict[str, Any] = Field(
        default_factory=dict,
        description="the estimator's parameters, physical units (see `pvfc estimators`)",
    )

    @field_validator("params")
    @classmethod
    def _params(cls, value: dict[str, Any], info: Any) -> dict[str, Any]:
        kind = info.data.get("type")
        if kind is None:  # the type itself failed validation (reported on its own)
            return value
        try:
            return check_params(kind, value)
        except ConfigError as exc:
            raise ValueError(str(exc).removeprefix("estimator.params.")) from None


class SensorSection(_Section):
    """``sensor:``: the joint position measurement."""

    encoder_counts: int | list[int] | None = Field(
        None, description="counts per revolution (null: ideal)"
    )
    noise_std: float = Field(0.0, ge=0, description="additive noise std [rad]")
    delay: int = Field(0, ge=0, le=1, description="samples of delay (0 or 1)")
    seed: int = Field(0, ge=0, le=MAX_SEED,
                      description="seed of the noise generator (an integer >= 0)")


class MismatchSection(_Section):
    """``plant.mismatch:``: relative model errors of the simulated arm.

    The controller keeps the nominal model. Each kind is either a number (random: drawn per
    moving link, seeded by ``seed``, uniform in +-value) or a mapping link name -> value
    (``"*"``: every moving link). See :mod:`pvfc.sim.mismatch`.
    """

    mass: float | dict[str, float] | None = Field(
        None, description="relative mass error (inertia scaled with it) [1]"
    )
    inertia: float | dict[str, float] | None = Field(
        None, description="relative rotational-inertia error (mass kept) [1]"
    )
    com: float | dict[str, list[float]] | None = Field(
        None, description="centre-of-mass offset [m] (random: per axis, uniform +-value)"
    )
    friction: float | None = Field(None, ge=0, description="random relative friction error [1]")
    armature: float | None = Field(None, ge=0, description="random relative armature error [1]")
    seed: int = Field(0, ge=0, le=MAX_SEED, description="seed of the random errors (>= 0)")


class DisturbanceSection(_Section):
    """``plant.disturbance:``: a process wrench at the end effector, world frame.

    See :mod:`pvfc.sim.disturbance`.
    """

    type: Literal["none", "constant", "sinusoidal", "random"] = "none"
    force: list[float] = Field(default_factory=lambda: [0.0, 0.0, 0.0],
                               description="force [N] (amplitude for sinusoidal, std for random)")
    torque: list[float] = Field(default_factory=lambda: [0.0, 0.0, 0.0],
                                description="moment [N m] (as force)")
    frequency: float = Field(1.0, gt=0, description="sinusoid frequency [Hz]")
    bandwidth: float = Field(5.0, gt=0, description="random process bandwidth [Hz]")
    seed: int = Field(0, ge=0, le=MAX_SEED, description="seed of the random process (>= 0)")


class PlantSection(_Section):
    """``plant:``: how the simulated arm differs from the controller's model."""

    mismatch: MismatchSection = Field(default_factory=MismatchSection)
    friction_scale: float = Field(1.0, ge=0, description="plant friction = scale x model's [1]")
    disturbance: DisturbanceSection = Field(default_factory=DisturbanceSection)
    payload_mass: float = Field(0.0, ge=0, description="extra mass on the last link [kg]")
    payload_com: list[float] = Field(
        default_factory=lambda: [0.0, 0.0, 0.0], description="payload position, last link [m]"
    )
    friction_viscous: Gain | None = Field(None, description="plant F_v [N m s/rad]")
    friction_coulomb: Gain | None = Field(None, description="plant F_c [N m]")
    armature: Gain | None = Field(None, description="plant rotor inertia per joint [kg m^2]")

    @field_validator("armature")
    @classmethod
    def _nonnegative(cls, value: Gain | None) -> Gain | None:
        return _check_nonnegative(value)


class RealtimeSection(_Section):
    """``simulation.realtime:``: pace the sampled loop by the wall clock (pvfc.sim.realtime)."""

    enabled: bool = Field(False, description="run paced by the wall clock (`pvfc run --realtime`)")
    policy: Literal["hold", "skip"] = Field(
        "hold", description="a late torque: applied from the next tick (hold) or dropped (skip)"
    )
    max_duration: float = Field(60.0, gt=0, description="wall-clock bound of a real-time run [s]")


class SafetySection(_Section):
    """``safety:``: the layer between the law and the actuators (:mod:`pvfc.safety`)."""

    enabled: bool | Literal["auto"] = Field(
        "auto", description="auto: on in real-time runs, off in offline simulation"
    )
    torque_rate: float | None = Field(5000.0, gt=0, description="torque-rate limit [N m/s]")
    soft_start: float | None = Field(0.2, gt=0, description="torque ramp-in time [s]")
    watchdog_late: float | None = Field(2.5, gt=1, description="late sample: dt > this x T")
    watchdog_stop: float | None = Field(20.0, gt=1, description="stop: dt > this x T")
    watchdog_grace: float = Field(
        0.1, ge=0,
        description="start-up grace [s]: no watchdog stop before (at most safety.soft_start)")
    glitch_speed: float | None = Field(
        None, gt=0, description="fastest physical joint speed [rad/s] (default: 2 x limits)"
    )
    undefined_field: Literal["stop", "gravity"] = Field(
        "gravity", description="field undefined mid-run: stop, or hold gravity then stop"
    )
    undefined_grace: float = Field(0.05, ge=0, description="gravity hold before stopping [s]")


class DriverProfileSection(_Section):
    """``driver.profile:``: the hardware safety profile (:mod:`pvfc.drivers.profile`)."""

    torque_rate: float = Field(500.0, gt=0, description="limit on the sent torque's rate [N m/s]")
    soft_start: float = Field(0.5, gt=0, description="ramp-in of the law's torque [s]")
    position_margin: float = Field(0.03, ge=0, description="stop this far inside the joint "
                                   "position limits [rad]")
    velocity_fraction: float = Field(0.8, gt=0, le=1, description="stop above this fraction "
                                     "of the joint velocity limits")
    late_stop: float = Field(20.0, gt=1, description="stop when the robot's clock jumps by more "
                             "than this many periods")
    compute_budget: float = Field(5e-4, gt=0, description="a step slower than this is counted [s]")
    compute_stop: float = Field(0.02, gt=0, description="a step slower than this stops [s]")
    brake_time: float = Field(0.3, ge=0, description="longest braking before the motion is "
                              "finished [s]")


class DriverSection(_Section):
    """``driver:``: what ``pvfc drive`` sets on a real arm (``pvfc run`` ignores it)."""

    profile: DriverProfileSection = Field(default_factory=DriverProfileSection)
    move_speed: float = Field(0.3, gt=0, le=1.0, description="average joint speed of the move "
                              "to robot.q0 before the run [rad/s]")
    q0_tolerance: float = Field(0.01, gt=0, description="no move when every joint is this close "
                                "to robot.q0 [rad]")
    dry_run_duration: float = Field(1.0, gt=0, le=60.0, description="open-loop reading time of "
                                    "--dry-run [s]")
    collision_torque: list[float] | None = Field(
        None, description="joint torque thresholds of the robot's collision detection [N m]")
    collision_force: list[float] | None = Field(
        None, description="Cartesian force/torque thresholds (6) [N, N m]")
    load_mass: float | None = Field(None, ge=0, description="load on the flange [kg] "
                                    "(set_load; null keeps the robot's)")
    load_com: list[float] = Field(default_factory=lambda: [0.0, 0.0, 0.0],
                                  description="the load's centre of mass, flange frame [m]")
    load_inertia: list[float] = Field(default_factory=lambda: [0.0] * 9,
                                      description="the load's inertia, column-major [kg m^2]")

    @field_validator("collision_torque", "collision_force", "load_com", "load_inertia")
    @classmethod
    def _finite_positive_sizes(cls, value, info: ValidationInfo):
        sizes = {"collision_torque": 7, "collision_force": 6, "load_com": 3, "load_inertia": 9}
        if value is not None and len(value) != sizes[info.field_name]:
            raise ValueError(f"needs {sizes[info.field_name]} numbers, got {len(value)}")
        if value is not None and info.field_name.startswith("collision") and \
                not all(v > 0 for v in value):
            raise ValueError("thresholds must be > 0")
        return value


class SimulationSection(_Section):
    """``simulation:``: how the loop runs."""

    mode: Literal["continuous", "sampled"] = "sampled"
    duration: float = Field(2.0, gt=0, description="simulated time [s]")
    control_period: float = Field(1e-3, gt=0, description="sample period T [s]")
    substeps: int | Literal["auto"] = Field(
        "auto",
        description="plant RK4 steps per period; 'auto' keeps h * (fastest friction rate) <= 1.5",
    )
    check_reach: bool = Field(True, description="check the curve is reachable before running")
    rtol: float = Field(1e-9, ge=MIN_RTOL, le=0.1,
                        description="relative tolerance of the continuous mode's solver")
    atol: float = Field(1e-10, ge=MIN_ATOL, le=1.0,
                        description="absolute tolerance of the continuous mode's solver")
    method: Literal["RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA"] = Field(
        "DOP853", description="solve_ivp method of the continuous mode"
    )
    max_joint_speed: float = Field(200.0, gt=0, description="divergence threshold [rad/s]")
    convergence_window: float | Literal["auto"] = Field(
        "auto", description="moving-RMS window of the convergence time [s] (pvfc.verdict); "
        "auto: min(0.5 s, duration / 2)"
    )

    plant: Literal["pinocchio", "mujoco"] = Field(
        "pinocchio", description="physics engine of the simulated arm (mujoco: sampled mode)"
    )
    realtime: RealtimeSection = Field(default_factory=lambda: RealtimeSection())
    @field_validator("convergence_window")
    @classmethod
    def _window(cls, value: float | str) -> float | str:
        if not isinstance(value, str) and not 0 < value <= MAX_CONVERGENCE_WINDOW:
            raise ValueError(f"must be > 0 and at most {MAX_CONVERGENCE_WINDOW:g} [s], or 'auto'")
        return value

    @model_validator(mode="after")
    def _period_fits(self) -> SimulationSection:
        from pvfc.verdict import window_for

        try:  # too short to judge: the message names the minimum duration
            window_for(self.duration, None if self.convergence_window == "auto"
                       else self.convergence_window)
        except ConfigError as exc:
            raise ValueError(str(exc).removeprefix("simulation.")) from None
        if self.control_period > self.duration:
            raise ValueError(
                f"control_period = {self.control_period:g} s is longer than duration = "
                f"{self.duration:g} s: the run would have no control step; shorten "
                "simulation.control_period or lengthen simulation.duration"
            )
        return self

    @field_validator("substeps")
    @classmethod
    def _substeps(cls, value: int | str) -> int | str:
        if isinstance(value, int) and not 1 <= value <= budget.MAX_PLANT_STEPS:
            raise ValueError(f"must be 'auto' or an integer from 1 to "
                             f"{budget.MAX_PLANT_STEPS:.3g} (the plant steps pvfc.budget allows "
                             "a run)")
        return value


class OutputSection(_Section):
    """``output:``: what a run writes."""

    log_every: int = Field(1, ge=1, description="keep every k-th sample")
    plots: bool = True
    animation: bool = True
    animation_fps: float = Field(30.0, gt=0)
    csv: bool = True
    rosbag: bool = Field(False, description="also write the run as a ROS 2 bag (MCAP) in "
                         "rosbag/ (needs pip install 'pvfc[rosbag]')")


class Scenario(_Section):
    """A whole scenario file."""

    name: str = ""
    description: str = ""
    robot: RobotSection
    field: dict[str, Any]
    controller: ControllerSection = Field(default_factory=ControllerSection)
    estimator: EstimatorSection = Field(default_factory=EstimatorSection)
    sensor: SensorSection = Field(default_factory=SensorSection)
    plant: PlantSection = Field(default_factory=PlantSection)
    safety: SafetySection = Field(default_factory=SafetySection)
    driver: DriverSection = Field(default_factory=DriverSection)
    simulation: SimulationSection = Field(default_factory=SimulationSection)
    output: OutputSection = Field(default_factory=OutputSection)

    @field_validator("field")
    @classmethod
    def _has_type(cls, value: dict[str, Any]) -> dict[str, Any]:
        if "type" not in value:
            raise ValueError("needs a 'type' (see `pvfc fields`)")
        return value

    @field_validator("name")
    @classmethod
    def _plain_name(cls, value: str) -> str:
        if value and (not NAME_RE.fullmatch(value) or value in (".", "..")):
            raise ValueError("not a valid scenario name: use 1 to 64 of the characters "
                             "A-Z a-z 0-9 . _ - (not '.' or '..'); it names the folder out/<name>")
        return value


def _valid_keys(model: type[BaseModel], path: Sequence[str | int]) -> list[str]:
    """The valid keys of the section at ``path`` (for suggestions)."""
    for part in path:
        if isinstance(part, int):
            continue
        info = model.model_fields.get(str(part))
        if info is None:
            break
        ann = info.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            model = ann
        else:
            return []
    return list(model.model_fields)


_TYPE_TAGS = {"float", "int", "str", "bool", "none", "dict"}


def _is_type_tag(part: str | int) -> bool:
    """Pydantic puts union members ('float', 'list[float]', 'literal[...]') in error paths."""
    if not isinstance(part, str):
        return False
    p = part.lower()
    return p in _TYPE_TAGS or "[" in p or p.startswith("function-")


def _close_key(key: str, valid: list[str]) -> str | None:
    lower = {v.lower(): v for v in valid}
    if key.lower() in lower:
        return lower[key.lower()]
    close = difflib.get_close_matches(key.lower(), list(lower), n=1)
    return lower[close[0]] if close else None


def _format_error(exc: ValidationError, source: str) -> str:
    err = exc.errors()[0]
    raw = list(err["loc"])
    # union members ('float', 'list[float]') in the path are not keys; a user's key named
    # 'str' or 'float' is: the first part and the unknown key itself are always kept
    keep_last = err["type"] == "extra_forbidden" and raw
    middle = raw[1:-1] if keep_last else raw[1:]
    loc = raw[:1] + [p for p in middle if not _is_type_tag(p)] + (raw[-1:] if keep_last
                                                                   and len(raw) > 1 else [])
    path = ".".join(str(p) for p in loc)
    where = f"{source}: " if source else ""
    if err["type"] == "extra_forbidden":
        valid = _valid_keys(Scenario, loc[:-1])
        close = _close_key(str(loc[-1]), valid)
        hint = f"; did you mean '{close}'?" if close else ""
        return f"{where}{path}: unknown key{hint} (valid: {', '.join(valid)})"
    if err["type"] == "missing":
        return f"{where}{path}: required key missing"
    given = err.get("input")
    msg = err["msg"].replace("Value error, ", "")
    shown = short(given) if not isinstance(given, dict) else "a mapping"
    if not loc and err["type"] == "value_error":  # a check across keys of a section
        return f"{where}{msg}"
    if isinstance(given, dict) and (err["type"] == "value_error" or "got " in msg
                                    or "valid: " in msg):
        return f"{where}{path}: {msg}"  # the message names the bad entry itself
    return f"{where}{path}: {msg} (got {shown})"


def parse_scenario(data: Mapping[str, Any], source: str = "") -> Scenario:
    """Validate a scenario mapping.

    Args:
        data: the parsed YAML.
        source: file name for messages.

    Raises:
        ConfigError: one line naming the key path and what is valid.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: a scenario must be a mapping with robot: and field:")
    try:
        return Scenario.model_validate(dict(data))
    except ValidationError as exc:
        raise ConfigError(_format_error(exc, source)) from None


def read_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML scenario file into a mapping (ConfigError on a missing or malformed file)."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: scenario file not found")
    text = decode_text(read_capped(p, MAX_SCENARIO_BYTES, "scenario file"), str(p))
    data = load_yaml(text, str(p))
    if data is None:
        raise ConfigError(f"{p}: the file is empty")
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: a scenario must be a mapping with robot: and field:")
    return data


def apply_overrides(data: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Apply ``KEY=VALUE`` overrides (VALUE parsed as YAML) to a scenario mapping, in place.

    ``KEY`` is a dotted path such as ``controller.Kv`` or ``field.radius``; intermediate sections
    are created when absent. Validation happens afterwards, so a misspelt key is reported by
    :func:`parse_scenario` with its path.

    Raises:
        ConfigError: an override without ``=`` or with an empty key.
    """
    for item in overrides:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key or any(not part for part in key.split(".")):
            raise ConfigError(f"--set {short(item)}: expected KEY=VALUE with a dotted KEY, e.g. "
                              "controller.Kv=5")
        if len(raw) > MAX_VALUE_CHARS:
            raise ConfigError(f"--set {key}: the value has {len(raw)} characters (at most "
                              f"{MAX_VALUE_CHARS})")
        try:
            value = load_yaml(raw, f"--set {key}") if raw.strip() else None
        except ConfigError as exc:
            raise ConfigError(f"{exc}; quote a text value, e.g. --set {key}='\"...\"'") \
                from None
        if key in ROBOT_SOURCES and value is not None and isinstance(data.get("robot"), dict):
            for other in ROBOT_SOURCES:  # --set robot.urdf=X replaces the file's robot.name
                data["robot"].pop(other.partition(".")[2], None)
        set_key(data, key, value)
    return data


#: the keys that say which arm a scenario runs: one of them, a --set of one replaces the other
ROBOT_SOURCES = ("robot.name", "robot.urdf")


def set_key(data: dict[str, Any], key: str, value: Any, option: str = "--set") -> None:
    """Set the dotted ``key`` (e.g. ``controller.Kv``) of a scenario mapping to ``value``.

    Missing intermediate sections are created; ``option`` names the command-line flag in the
    error message.

    Raises:
        ConfigError: an intermediate part of the key is a value, not a section.
    """
    node: dict[str, Any] = data
    parts = key.split(".")
    for part in parts[:-1]:
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        elif not isinstance(child, dict):
            raise ConfigError(f"{option} {key}: '{part}' is not a section")
        node = child
    node[parts[-1]] = value


def load_scenario(path: str | Path | None, overrides: Sequence[str] = (), *,
                  allow_python: bool = False) -> Scenario:
    """Read, override and validate a scenario; ``None`` loads the paper's example.

    Args:
        path: the scenario file, or None for the paper's example.
        overrides: ``KEY=VALUE`` strings (``--set``).
        allow_python: run the code a ``type: python`` field names (see
            :func:`check_python_fields`); False refuses such a scenario.

    Raises:
        ConfigError: missing file, malformed YAML, unknown key, wrong type or range, a
            ``type: python`` field outside the pvfc package without ``allow_python``.
    """
    if path is None:
        path = data_dir("fields") / "paper_circle.yaml"
    data = read_yaml(path)
    _resolve_paths(data, Path(path).resolve().parent)
    apply_overrides(data, overrides)
    source = str(Path(path).name)
    check_python_fields(data.get("field"), source, allow_python)
    return parse_scenario(data, source=source)


#: the parameters of a ``type: python`` field that name code ("module:callable")
PYTHON_CODE_KEYS = ("target", "jacobian", "distance", "curve")
#: the option that allows them, named in the refusal
ALLOW_PYTHON = "--allow-python"


def python_code_refs(spec: Any) -> list[str]:
    """The ``module:callable`` references of every ``type: python`` field in a field spec.

    Nested fields (``pose.position``, ``sum.fields``, ``scale.field``...) are searched too:
    any mapping with ``type: python`` anywhere in the spec counts.
    """
    refs: list[str] = []
    stack = [spec]
    while stack:
        node = stack.pop()
        if isinstance(node, dict):
            if node.get("type") == "python":
                refs += [str(node[k]) for k in PYTHON_CODE_KEYS if node.get(k) is not None]
            stack.extend(node.values())
        elif isinstance(node, list):
            stack.extend(node)
    return refs


def _in_package(ref: str) -> bool:
    module = ref.partition(":")[0].strip()
    return module == "pvfc" or module.startswith("pvfc.")


def check_python_fields(field_spec: Any, source: str = "", allow_python: bool = False) -> None:
    """Refuse a scenario whose field runs code it names, unless the user allowed it.

    A ``type: python`` field imports and calls ``module:callable`` references from the
    scenario: running a scenario file would run any code it names. pvfc runs such a field only
    with ``--allow-python`` on the command line (``allow_python=True`` from Python); references
    into the ``pvfc`` package itself (the bundled ``fields/python_field.yaml``'s
    ``pvfc.fields.examples``) need no opt-in.

    Raises:
        ConfigError: a reference outside the pvfc package and ``allow_python`` False.
    """
    if allow_python:
        return
    outside = [r for r in python_code_refs(field_spec) if not _in_package(r)]
    if outside:
        where = f"{source}: " if source else ""
        raise ConfigError(
            f"{where}field: a type: python field runs the code it names ({short(outside[0])}"
            f"{f' and {len(outside) - 1} more' if len(outside) > 1 else ''}); pvfc runs it "
            f"only when you pass {ALLOW_PYTHON} (allow_python=True from Python)"
        )


def _resolve_paths(data: dict[str, Any], base: Path) -> None:
    """Make the file's relative paths absolute (robot.urdf, .package_dirs, .dynamics, field.file).

    They are taken relative to ``base`` (the scenario's folder).

    A scenario that ships its own URDF beside it then runs from any working directory;
    ``--set`` overrides stay relative to the working directory.
    """
    field = data.get("field")  # a learned field's fitted file (issue 17)
    if isinstance(field, dict) and field.get("type") == "learned":
        file = field.get("file")
        if isinstance(file, str) and file and not Path(file).is_absolute():
            field["file"] = str(base / file)
    robot = data.get("robot")
    if not isinstance(robot, dict):
        return
    urdf = robot.get("urdf")
    if isinstance(urdf, str) and urdf and not Path(urdf).is_absolute():
        robot["urdf"] = str(base / urdf)
    dyn = robot.get("dynamics")  # issue 28: an identified dynamics file
    if isinstance(dyn, str) and dyn and not Path(dyn).is_absolute():
        robot["dynamics"] = str(base / dyn)
    dirs = robot.get("package_dirs")
    if isinstance(dirs, list):
        robot["package_dirs"] = [
            str(base / d) if isinstance(d, str) and not Path(d).is_absolute() else d for d in dirs
        ]


def bundled_scenarios() -> list[Path]:
    """The scenario files shipped in ``fields/``, sorted by name."""
    return sorted(data_dir("fields").glob("*.yaml"))


_UNIT_RE = re.compile(r"\[([^\]]+)\]")


def key_unit(key: str) -> str | None:
    """The unit of a dotted scenario key from its schema description, or None.

    E.g. ``controller.Kv`` -> ``"N m"``; None when the schema names none (field parameters:
    see ``pvfc fields``).
    """
    model: type[BaseModel] = Scenario
    info = None
    for part in key.split("."):
        info = model.model_fields.get(part)
        if info is None:
            return None
        ann = info.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            model = ann
    if info is None or not info.description:
        return None
    found = _UNIT_RE.search(info.description)
    return found.group(1) if found else None
