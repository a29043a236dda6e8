"""Building the simulated arm of a scenario.

Engine (``simulation.plant``), model error (``plant.mismatch``, ``plant.friction_scale``,
``plant.friction_viscous`` / ``friction_coulomb`` / ``armature``, payload) and process force
(``plant.disturbance``).

The controller always keeps the nominal robot; only the plant changes.
"""

from __future__ import annotations

import numpy as np

from pvfc.exceptions import ConfigError

#: ``simulation.plant`` values -> engine classes (imported lazily: MuJoCo is optional)
ENGINES = ("pinocchio", "mujoco")


def make_plant(robot, section, engine: str = "pinocchio"):
    """The plant of a scenario.

    Args:
        robot: the controller's (nominal) robot.
        section: the scenario's :class:`pvfc.config.PlantSection`.
        engine: ``pinocchio`` or ``mujoco``.

    Returns:
        A :class:`pvfc.sim.plant_base.PlantBase`.

    Raises:
        ConfigError: unknown engine or bad mismatch / disturbance values.
        UncontrollableModelError: a mismatched model that is not physical.
    """
    from pvfc.sim.mismatch import mismatched_robot, plant_armature, plant_friction

    if engine not in ENGINES:
        raise ConfigError(f"simulation.plant: unknown {engine!r}; valid: {', '.join(ENGINES)}")
    mm = section.mismatch
    plant_robot = mismatched_robot(robot, mm.mass, mm.inertia, mm.com, mm.seed)
    plant_robot = plant_armature(plant_robot, section.armature, mm.armature, mm.seed)
    if section.payload_mass > 0:
        plant_robot = plant_robot.with_payload(section.payload_mass,
                                               np.asarray(section.payload_com, dtype=float))
    fv, fc = section.friction_viscous, section.friction_coulomb
    if mm.friction is not None or section.friction_scale != 1.0:
        n = robot.n
        fv = plant_friction(np.broadcast_to(np.asarray(
            plant_robot.F_v if fv is None else fv, float), (n,)), section.friction_scale,
            mm.friction, mm.seed)
        fc = plant_friction(np.broadcast_to(np.asarray(
            plant_robot.F_c if fc is None else fc, float), (n,)), section.friction_scale,
            mm.friction, mm.seed)
    dist = None
    d = section.disturbance
    if d.type != "none":
        from pvfc.sim.disturbance import Disturbance

        dist = Disturbance(plant_robot, d.type, d.force, d.torque, d.frequency, d.bandwidth,
                           d.seed)
    if engine == "mujoco":
        from pvfc.sim.plant_mujoco import MujocoPlant

        return MujocoPlant(plant_robot, fv, fc, disturbance=dist)
    from pvfc.sim.plant import Plant

    return Plant(plant_robot, fv, fc, disturbance=dist)
