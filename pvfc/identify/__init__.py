"""``pvfc identify``: measure an arm's dynamics (inertias, armature, friction) from a run.

    pvfc identify SCENARIO --out DIR [--duration 5] [--params all|drive] [--set KEY=VALUE]

The scenario names the arm (``robot:``, the prior model), the plant it runs on
(``simulation.plant``, ``plant.*``: the truth) and the sensor (``sensor.*``); its field is not
used. The steps: an excitation (:mod:`pvfc.identify.excitation`: smooth multi-sines within
position, speed and torque limits) tracked on the plant at the control period, recording the
measured positions and the commanded torques; then the fit (:mod:`pvfc.identify.fit`: zero-phase
smoothing, least squares on Pinocchio's joint-torque regressor with armature, viscous and
Coulomb columns, physical projection). Outputs in DIR: ``dynamics.yaml``
(:mod:`pvfc.identify.dynfile`; use it with ``robot.dynamics: DIR/dynamics.yaml``),
``excitation.npz`` (t, q, tau, q_ref: the data, to fit again) and ``identify.json`` (the report).

Exit codes: 0 identified; 3 fitted, but the excitation left some parameters unidentified (the
fit is ill-conditioned): they are named on stderr and in ``dynamics.yaml`` (kept at the model's
values), the rest is written; 1 the excitation diverged (its data is written, no fit); 2 bad
input (nothing written); 4 I/O after the start.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

__all__ = ["IdentifyOutcome", "OUTPUT_FILES", "identify", "run_excitation"]

#: the files ``pvfc identify`` writes into its folder
OUTPUT_FILES = ("dynamics.yaml", "excitation.npz", "identify.json")
#: longest excitation [s] (bounded work)
MAX_DURATION = 600.0


class IdentifyOutcome(NamedTuple):
    """A finished identification: the fit (None if the excitation diverged), the report."""

    fit: Any
    report: dict[str, Any]
    recording: Any
    robot: Any


def run_excitation(scn: Any, duration: float, seed: int = 0):
    """Build the scenario's robot, plant and sensor and run the excitation on them.

    Returns:
        (robot, recording, reference, plant).

    Raises:
        PvfcError: bad scenario values (exit 2), before anything moves.
    """
    from pvfc import auto
    from pvfc._scenario import _joint_vector, load_robot_from
    from pvfc.exceptions import ConfigError
    from pvfc.identify.excitation import MultiSine, excite
    from pvfc.runner import auto_substeps, plant_robot
    from pvfc.sim import Encoder
    from pvfc.sim.plants import make_plant

    if not (math.isfinite(duration) and 0 < duration <= MAX_DURATION):
        raise ConfigError(f"identify --duration: {duration} s; give 0 < duration <= "
                          f"{MAX_DURATION:g} s")
    robot = load_robot_from(scn.robot)
    sim = scn.simulation
    if sim.mode != "sampled" and sim.plant != "pinocchio":
        raise ConfigError("identify: simulation.plant 'mujoco' runs sampled only")
    q0 = _joint_vector(scn.robot.q0, robot.n, "robot.q0")
    if q0 is None:
        q0 = auto.start_posture(robot, scn.controller.damping.epsilon)
    plant = make_plant(plant_robot(scn, robot), scn.plant, sim.plant)
    T = sim.control_period
    substeps = sim.substeps if sim.substeps != "auto" else auto_substeps(plant, q0, T)
    from pvfc.runner import MAX_PLANT_STEPS

    if duration / T * substeps > MAX_PLANT_STEPS:
        raise ConfigError(f"identify: {duration / T * substeps:.3g} plant steps, more than "
                          f"{MAX_PLANT_STEPS}; shorten --duration or lengthen the period")
    s = scn.sensor
    sensor = Encoder(robot.n, s.encoder_counts, s.noise_std, s.delay, s.seed)
    ref = MultiSine(robot, q0, duration, seed)
    rec = excite(robot, plant, sensor, ref, T, substeps, sim.max_joint_speed)
    return robot, rec, ref, plant


def identify(scn: Any, out: Path, *, duration: float = 5.0, mode: str = "all",
             seed: int = 0, driver: Any = None, yes: bool = False,
             confirm: Any = None) -> IdentifyOutcome:
    """Excite, fit and write ``dynamics.yaml``, ``excitation.npz``, ``identify.json`` in ``out``.

    Args:
        scn: the validated :class:`pvfc.config.Scenario`.
        out: the output folder (checked by the caller: :func:`pvfc._outdir.check_output_dir`).
        duration: excitation length [s].
        mode: ``all`` (inertias, armature, friction) or ``drive`` (armature, friction).
        seed: seed of the excitation.
        driver: an unconnected :class:`pvfc.drivers.base.Driver` (``--franka IP``): the
            excitation runs on the arm behind the hardware profile
            (:mod:`pvfc.identify.hardware`); None: on the scenario's simulated plant.
        yes: (driver) start the excitation without asking.
        confirm: (driver) asks the question, True to go (default: the terminal).
    """
    from pvfc.exceptions import ConfigError
    from pvfc.identify.dynfile import dynamics_document, write_dynamics
    from pvfc.identify.fit import MODES, SG_ORDER, SG_WINDOW, fit, smooth

    if mode not in MODES:
        raise ConfigError(f"identify --params: unknown {mode!r}; valid: {', '.join(MODES)}")
    drive_info = None
    if driver is None:
        robot, rec, ref, plant = run_excitation(scn, duration, seed)
        plant_name = scn.simulation.plant
    else:
        from pvfc.identify.hardware import excite_on_driver

        if not (math.isfinite(duration) and 0 < duration <= MAX_DURATION):
            raise ConfigError(f"identify --duration: {duration} s; give 0 < duration <= "
                              f"{MAX_DURATION:g} s")
        robot, rec, ref, drive_info = excite_on_driver(scn, driver, duration, seed, yes=yes,
                                                       confirm=confirm)
        plant, plant_name = None, driver.name
    report: dict[str, Any] = {
        "robot": robot.name, "plant": plant_name, "duration": float(duration),
        "period": rec.period, "samples": int(rec.t.size), "parameters": mode, "seed": seed,
        "diverged": bool(rec.diverged),
        "smoothing": {"method": "savitzky-golay (zero phase)", "window_s": SG_WINDOW,
                      "order": SG_ORDER},
    }
    if drive_info is not None:
        report["driver"] = drive_info
    result = None
    if not rec.diverged:
        result = fit(robot, smooth(rec.q, rec.tau, rec.period), mode)
        report.update(condition_number=(result.condition_number
                                        if math.isfinite(result.condition_number) else None),
                      rows=result.rows, unexcited=list(result.unexcited),
                      structural=list(result.structural),
                      residual_rms=result.residual_rms.tolist())
    out.mkdir(parents=True, exist_ok=True)
    from pvfc._atomic import atomic_open

    with atomic_open(out / "excitation.npz", "wb") as fh:
        np.savez_compressed(fh, t=rec.t, q=rec.q, tau=rec.tau, q_ref=rec.q_ref,
                            joint_names=np.array(robot.joint_names))
    if result is not None:
        source = {"plant": plant_name, "duration": float(duration),
                  "period": rec.period, "seed": seed, "smoothing": report["smoothing"]}
        eps = getattr(plant, "friction_smoothing", None)
        write_dynamics(out / "dynamics.yaml",
                       dynamics_document(robot, result, mode, source, eps))
    with atomic_open(out / "identify.json", "w") as fh:
        json.dump(report, fh, indent=2)
    return IdentifyOutcome(result, report, rec, robot)
