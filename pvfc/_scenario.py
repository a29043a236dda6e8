"""The objects of a scenario's sections: its robot, its field, its per-joint vectors.

Shared by the runner (:func:`pvfc.runner.build`, which re-exports these names) and by what the
runner calls (:func:`pvfc.auto.place_field`), so neither imports the other. Errors name the
scenario key they come from.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pvfc import fields
from pvfc.exceptions import ConfigError, FieldError
from pvfc.robot import load_robot


def load_robot_from(section) -> Any:
    """Load the scenario's robot (catalog name or URDF path) with its overrides."""
    if section.name is None and section.urdf is None:
        raise ConfigError("robot: give either robot.name (see `pvfc robots`) or robot.urdf")
    return load_robot(
        section.name if section.urdf is None else None,
        urdf=section.urdf,
        package_dirs=section.package_dirs,
        ee_frame=section.ee_frame,
        task=section.task,
        lock_joints=section.lock_joints,
        friction_viscous=section.friction_viscous,
        repair_inertia=section.repair_inertia,
        friction_coulomb=section.friction_coulomb,
        armature=section.armature,
        dynamics=section.dynamics,
    )


def make_field(spec: dict[str, Any]) -> Any:
    """Build the scenario's field, prefixing errors with the ``field`` YAML path."""
    try:
        return fields.make(spec)
    except FieldError as exc:
        text = str(exc)
        raise type(exc)(text if text.startswith("field") else f"field: {text}") from None


def _joint_vector(value, n: int, key: str) -> np.ndarray | None:
    if value is None:
        return None
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,):
        raise ConfigError(f"{key}: needs {n} values (one per joint); got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{key}: values must be finite; got {arr.tolist()}")
    return arr
