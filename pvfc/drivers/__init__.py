"""Drivers: pvfc's controller on a real (or protocol-simulated) arm.

One file adds a driver, the way one file adds a plant: ``pvfc/drivers/<name>.py`` implements
:class:`~pvfc.drivers.base.Driver` and is registered in :data:`DRIVERS`. The protocol
(:mod:`pvfc.drivers.base`), the hardware safety profile (:mod:`pvfc.drivers.profile`) and the
loop (:mod:`pvfc.drivers.loop`) are shared; ``pvfc drive`` (:mod:`pvfc.drive`) runs a scenario
on one. :class:`~pvfc.drivers.fake.FakeDriver` is pvfc's own plant behind the protocol, for the
error paths.
"""

from __future__ import annotations

from pvfc.drivers.base import (
    Driver,
    DriverError,
    DriverFault,
    DriverSettings,
    DriverState,
    RobotLimits,
)
from pvfc.drivers.profile import DEFAULT_TORQUE_RATE, HardwareProfile, ProfileSettings

#: driver name -> "module:class" (imported on use: a driver's client library is optional)
DRIVERS = {
    "franka": "pvfc.drivers.franka:FrankaDriver",
    "fake": "pvfc.drivers.fake:FakeDriver",
}


def driver_class(name: str) -> type[Driver]:
    """The class registered under ``name`` (DriverError for an unknown one)."""
    import importlib

    if name not in DRIVERS:
        raise DriverError(f"unknown driver {name!r}; valid: {', '.join(sorted(DRIVERS))}")
    module, cls = DRIVERS[name].split(":")
    return getattr(importlib.import_module(module), cls)


__all__ = [
    "DEFAULT_TORQUE_RATE", "DRIVERS", "Driver", "DriverError", "DriverFault", "DriverSettings",
    "DriverState", "HardwareProfile", "ProfileSettings", "RobotLimits", "driver_class",
]
