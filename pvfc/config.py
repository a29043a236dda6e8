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
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from pvfc.exceptions import ConfigError

Number = float
Gain = float | list[float]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True, allow_inf_nan=False)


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
    q0: list[float] | None = Field(None, description="initial joint positions [rad]")
    qdot0: list[float] | None = Field(None, description="initial joint velocities [rad/s]")
    friction_viscous: Gain | None = Field(None, description="override F_v [N m s/rad]")


class DampingSection(_Section):
    """``controller.damping:``: the damped least-squares schedule of J^+."""

    epsilon: float = Field(0.02, ge=0, description="singular value where damping starts [m]")
    lambda_max: float = Field(0.02, ge=0, description="damping at a singularity [m]")


class ControllerSection(_Section):
    """``controller:``: gains of (19) and the kinematic control (15)."""

    Kv: Gain = Field(5.0, description="velocity loop gain K_v [N m] (scalar or per joint)")
    A: Gain = Field(1000.0, description="estimator gain A [1/s] (filter, dirty derivative)")
    damping: DampingSection = Field(default_factory=DampingSection)
    torque_path: Literal["rnea", "explicit"] = "rnea"
    jdot_pinv: Literal["analytic", "finite_difference"] = "analytic"
    friction: Gain | None = Field(None, description="model F_v [N m s/rad]; default robot's")
    torque_limit: Literal["effort"] | Gain | None = Field(
        None, description="null, 'effort' (URDF limits) or per-joint limits [N m]"
    )
    nullspace_gain: float | None = Field(None, gt=0, description="posture gain k_N [1/s]")
    posture: list[float] | None = Field(None, description="null-space posture [rad]")

    @field_validator("Kv", "A")
    @classmethod
    def _positive(cls, value: Gain) -> Gain:
        vals = value if isinstance(value, list) else [value]
        if not vals or any(not (math.isfinite(v) and v > 0) for v in vals):
            raise ValueError("must be > 0 (a scalar or one value per joint)")
        return value


class EstimatorSection(_Section):
    """``estimator:``: where xi comes from."""

    type: Literal["filter", "velocity", "difference", "dirty_derivative"] = "filter"
    discretization: Literal["euler", "implicit"] = Field(
        "implicit", description="filter discretization at the sample period"
    )


class SensorSection(_Section):
    """``sensor:``: the joint position measurement."""

    encoder_counts: int | list[int] | None = Field(
        None, description="counts per revolution (null: ideal)"
    )
    noise_std: float = Field(0.0, ge=0, description="additive noise std [rad]")
    delay: int = Field(0, ge=0, le=1, description="samples of delay (0 or 1)")
    seed: int = 0


class PlantSection(_Section):
    """``plant:``: how the simulated arm differs from the controller's model."""

    payload_mass: float = Field(0.0, ge=0, description="extra mass on the last link [kg]")
    payload_com: list[float] = Field(
        default_factory=lambda: [0.0, 0.0, 0.0], description="payload position, last link [m]"
    )
    friction_viscous: Gain | None = Field(None, description="plant F_v [N m s/rad]")
    friction_coulomb: Gain | None = Field(None, description="plant F_c [N m]")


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
    rtol: float = Field(1e-9, gt=0)
    atol: float = Field(1e-10, gt=0)
    method: str = "DOP853"
    max_joint_speed: float = Field(200.0, gt=0, description="divergence threshold [rad/s]")


    @field_validator("substeps")
    @classmethod
    def _substeps(cls, value: int | str) -> int | str:
        if isinstance(value, int) and value < 1:
            raise ValueError("must be >= 1 or 'auto'")
        return value


class OutputSection(_Section):
    """``output:``: what a run writes."""

    log_every: int = Field(1, ge=1, description="keep every k-th sample")
    plots: bool = True
    animation: bool = True
    animation_fps: float = Field(30.0, gt=0)
    csv: bool = True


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
    simulation: SimulationSection = Field(default_factory=SimulationSection)
    output: OutputSection = Field(default_factory=OutputSection)

    @field_validator("field")
    @classmethod
    def _has_type(cls, value: dict[str, Any]) -> dict[str, Any]:
        if "type" not in value:
            raise ValueError("needs a 'type' (see `pvfc fields`)")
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
    loc = [p for p in err["loc"] if not _is_type_tag(p)]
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
    shown = repr(given) if not isinstance(given, dict) else "a mapping"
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
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{p}: malformed YAML{where}: {problem}") from None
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
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE with a dotted KEY, e.g. "
                              "controller.Kv=5")
        try:
            value = yaml.safe_load(raw) if raw.strip() else None
        except yaml.YAMLError:
            value = raw
        set_key(data, key, value)
    return data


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


def load_scenario(path: str | Path | None, overrides: Sequence[str] = ()) -> Scenario:
    """Read, override and validate a scenario; ``None`` loads the paper's example.

    Raises:
        ConfigError: missing file, malformed YAML, unknown key, wrong type or range.
    """
    if path is None:
        from pvfc._resources import data_dir

        path = data_dir("fields") / "paper_circle.yaml"
    data = read_yaml(path)
    _resolve_paths(data, Path(path).resolve().parent)
    apply_overrides(data, overrides)
    return parse_scenario(data, source=str(Path(path).name))


def _resolve_paths(data: dict[str, Any], base: Path) -> None:
    """Make the file's relative ``robot.urdf``, ``robot.package_dirs``, ``field.file`` absolute.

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
    dirs = robot.get("package_dirs")
    if isinstance(dirs, list):
        robot["package_dirs"] = [
            str(base / d) if isinstance(d, str) and not Path(d).is_absolute() else d for d in dirs
        ]


def bundled_scenarios() -> list[Path]:
    """The scenario files shipped in ``fields/``, sorted by name."""
    from pvfc._resources import data_dir

    return sorted(data_dir("fields").glob("*.yaml"))
