"""From a validated scenario to a finished run and its files.

:func:`build` turns a :class:`pvfc.config.Scenario` into the objects of the pipeline (robot,
field, controller, plant, sensor); :func:`run` simulates and :func:`write_outputs` writes what a
run leaves behind, atomically: every file is first written into a hidden staging folder inside
the output folder and moved into place only when complete, ``summary.json`` last, so an
interrupted run never leaves a file that looks complete.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pvfc._atomic import atomic_open
from pvfc.config import Scenario
from pvfc.exceptions import ConfigError, FieldError, PvfcError
from pvfc.result import Result

#: the files a run may write (stale ones from an earlier run in the same folder are removed)
OUTPUT_FILES = (
    "summary.json", "trajectory.csv", "trajectory.npz", "field_path.png", "field_error.png",
    "torques.png", "estimator.png", "animation.html",
)
#: above this many logged values the time series is also written as compressed NPZ
NPZ_THRESHOLD = 500_000


@dataclass
class Setup:
    """Everything a run needs, built from a scenario (see :func:`build`)."""

    scenario: Scenario
    robot: Any
    field: Any
    controller: Any
    plant: Any
    sensor: Any
    sim: Any
    q0: np.ndarray
    qdot0: np.ndarray | None


@dataclass
class RunOutcome:
    """A finished run: the result, its summary mapping and the files written."""

    result: Result
    summary: dict[str, Any]
    files: list[Path]


def load_robot_from(section) -> Any:
    """Load the scenario's robot (catalog name or URDF path) with its overrides."""
    from pvfc.robot import load_robot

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
    )


def make_field(spec: dict[str, Any]) -> Any:
    """Build the scenario's field, prefixing errors with the ``field`` YAML path."""
    from pvfc import fields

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


def build(scn: Scenario) -> Setup:
    """Build robot, field, controller, plant and sensor from a validated scenario.

    Raises:
        PvfcError: (typed) anything that does not fit: unknown robot or frame, a field of the
            wrong dimension, bad gains, a q0 of the wrong length, a start where the field or
            the Jacobian is undefined.
    """
    from pvfc import estimators
    from pvfc.controller import VelocityFieldController
    from pvfc.dls import Damping
    from pvfc.sim import Encoder, Plant, SimulationConfig

    robot = load_robot_from(scn.robot)
    n = robot.n
    field = make_field(scn.field)
    c, e = scn.controller, scn.estimator
    est_spec: dict[str, Any] = {"type": e.type, **estimators.check_params(e.type, e.params)}
    if e.type in ("filter", "dirty_derivative"):
        est_spec.setdefault("A", c.A)  # estimator.params.A, the more specific, wins
    if e.type == "filter":
        est_spec["discretization"] = e.discretization
    s = scn.sensor
    sensor = Encoder(n, s.encoder_counts, s.noise_std, s.delay, s.seed)
    estimator = estimators.make(
        est_spec, n, measurement=estimators.MeasurementModel.of_encoder(sensor, n),
        continuous_joints=getattr(robot, "continuous", None),
    )
    if scn.simulation.mode == "continuous":
        estimators.check_continuous(estimator)
    controller = VelocityFieldController(
        robot, field, estimator, c.Kv,
        damping=Damping(c.damping.epsilon, c.damping.lambda_max),
        torque_path=c.torque_path, jdot_pinv=c.jdot_pinv, friction=c.friction,
        torque_limit=c.torque_limit, nullspace_gain=c.nullspace_gain,
        posture=_joint_vector(c.posture, n, "controller.posture"),
    )
    p = scn.plant
    plant_robot = robot
    if p.payload_mass > 0:
        plant_robot = robot.with_payload(p.payload_mass, np.asarray(p.payload_com, dtype=float))
    plant = Plant(plant_robot, p.friction_viscous, p.friction_coulomb)
    sim = scn.simulation
    q0 = _joint_vector(scn.robot.q0, n, "robot.q0")
    q0 = np.asarray(robot.q_ref, dtype=float).copy() if q0 is None else q0
    substeps = sim.substeps
    if substeps == "auto":
        substeps = auto_substeps(plant, q0, sim.control_period)
    sim_cfg = SimulationConfig(
        mode=sim.mode, duration=sim.duration, control_period=sim.control_period,
        substeps=substeps, log_every=scn.output.log_every, rtol=sim.rtol, atol=sim.atol,
        method=sim.method, max_joint_speed=sim.max_joint_speed,
    ).validated()
    qdot0 = _joint_vector(scn.robot.qdot0, n, "robot.qdot0")
    try:
        controller.desired_velocity(q0)
    except PvfcError as exc:
        raise type(exc)(f"robot.q0 = {q0.tolist()}: the controller cannot start there: {exc}") \
            from None
    if sim.check_reach:
        from pvfc.reach import check_reach

        check_reach(robot, field, q0, controller.damping.epsilon)
    return Setup(scn, robot, field, controller, plant, sensor, sim_cfg, q0, qdot0)


#: RK4 is stable on the negative real axis up to h * lambda ~ 2.785; 1.5 leaves room for the
#: inertia changing along the motion and keeps the step accurate
RK4_STIFFNESS_LIMIT = 1.5


def auto_substeps(plant, q0: np.ndarray, period: float) -> int:
    """Plant substeps per control period so that h * lambda_max <= RK4_STIFFNESS_LIMIT.

    lambda_max [1/s] is the fastest decay rate of the joint friction, the largest generalized
    eigenvalue of (F_v + F_c / v_eps, M(q0)): e.g. 1.4e4 1/s for the xArm7's wrist (damping 2 N m
    s/rad on 1.4e-4 kg m^2), against 13 1/s for the paper arm.
    """
    from scipy.linalg import eigh

    M = plant.robot.mass(q0)
    D = np.diag(plant.F_v + plant.F_c / plant.v_eps)
    lam = float(np.max(eigh(D, M, eigvals_only=True)))
    return max(1, int(np.ceil(period * lam / RK4_STIFFNESS_LIMIT)))


def simulate_setup(setup: Setup, progress: Callable[[float], None] | None = None) -> Result:
    """Run the closed loop of a built setup; the result carries the resolved scenario."""
    from pvfc.sim import simulate

    result = simulate(
        setup.controller, setup.plant, setup.q0, setup.qdot0, setup.sim,
        sensor=setup.sensor, progress=progress,
    )
    result.scenario = setup.scenario.model_dump(mode="json")
    return result


def versions() -> dict[str, str]:
    """Versions of pvfc and the libraries a result depends on."""
    import numpy
    import pinocchio
    import scipy

    import pvfc

    return {
        "pvfc": pvfc.__version__, "pinocchio": pinocchio.__version__, "numpy": numpy.__version__,
        "scipy": scipy.__version__, "python": platform.python_version(),
    }


def summarize(setup: Setup, result: Result) -> dict[str, Any]:
    """The ``summary.json`` mapping: metrics, the run's context, versions, resolved scenario."""
    robot = setup.robot
    summary: dict[str, Any] = dict(result.metrics.as_dict())
    summary.update(
        message=result.message,
        robot={"name": robot.name, "dof": robot.n, "ee_frame": robot.ee_frame,
               "task": list(robot.task.axes), "joints": list(robot.joint_names)},
        field={"type": setup.field.type_name, "nominal_speed": float(setup.field.nominal_speed),
               "size": float(setup.field.size)},
        simulation={"mode": setup.sim.mode, "duration": setup.sim.duration,
                    "control_period": setup.sim.control_period, "samples": int(result.t.size),
                    "simulated_time": float(result.t[-1]) if result.t.size else 0.0},
        q0=setup.q0.tolist(),
        versions=versions(),
        scenario=result.scenario,
    )
    return summary


def write_timeseries(result: Result, folder: Path, csv: bool = True) -> list[Path]:
    """Write the time series as ``trajectory.csv`` (+ ``trajectory.npz`` when large)."""
    cols: list[str] = []
    blocks: list[np.ndarray] = []
    joints = result.joint_names or tuple(f"j{i}" for i in range(result.q.shape[1]))
    task = result.task_axes
    names = {
        "q": joints, "qd": joints, "q_meas": joints, "omega_d": joints, "xi": joints,
        "tau": joints, "ydot": task, "v": task,
    }
    for key in Result.SERIES:
        arr = getattr(result, key)
        if arr is None:
            continue
        arr = arr.reshape(arr.shape[0], -1)
        labels = names.get(key)
        if arr.shape[1] == 1:
            cols.append(key)
        elif labels is not None and len(labels) == arr.shape[1]:
            cols += [f"{key}[{lab}]" for lab in labels]
        else:
            cols += [f"{key}[{i}]" for i in range(arr.shape[1])]
        blocks.append(arr)
    table = np.hstack(blocks) if blocks else np.empty((0, 0))
    written = []
    if csv:
        path = folder / "trajectory.csv"
        np.savetxt(path, table, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")
        written.append(path)
    if table.size > NPZ_THRESHOLD or not csv:
        path = folder / "trajectory.npz"
        np.savez_compressed(path, **{k: getattr(result, k) for k in Result.SERIES
                                     if getattr(result, k) is not None})
        written.append(path)
    return written


def write_outputs(setup: Setup, result: Result, out_dir: str | Path) -> tuple[dict, list[Path]]:
    """Write summary, time series, plots and animation into ``out_dir`` atomically.

    Returns:
        (summary mapping, list of the files now in out_dir).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(dir=out, prefix=".pvfc-staging-"))
    try:
        summary = summarize(setup, result)
        opts = setup.scenario.output
        made = write_timeseries(result, stage, csv=opts.csv)
        if opts.plots:
            from pvfc.viz.plots import plot_all

            made += [Path(p) for p in plot_all(result, setup.field, stage)]
        if opts.animation:
            from pvfc.viz.animation import write_animation

            path = stage / "animation.html"
            write_animation(result, setup.robot, setup.field, path, fps=opts.animation_fps)
            made.append(path)
        summary["files"] = sorted([p.name for p in made] + ["summary.json"])
        with atomic_open(stage / "summary.json") as fh:
            fh.write(json.dumps(summary, indent=2) + "\n")
        for name in OUTPUT_FILES:  # drop stale outputs of an earlier run
            if not (stage / name).exists():
                (out / name).unlink(missing_ok=True)
        final = []
        for p in made:
            os.replace(p, out / p.name)
            final.append(out / p.name)
        os.replace(stage / "summary.json", out / "summary.json")
        final.append(out / "summary.json")
        return summary, final
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def run(
    scn: Scenario,
    out_dir: str | Path | None = None,
    progress: Callable[[float], None] | None = None,
) -> RunOutcome:
    """Build, simulate and (if ``out_dir`` is given) write a scenario's run.

    Raises:
        PvfcError: bad input, before anything is written.
    """
    setup = build(scn)
    result = simulate_setup(setup, progress)
    if out_dir is None:
        return RunOutcome(result, summarize(setup, result), [])
    summary, files = write_outputs(setup, result, out_dir)
    return RunOutcome(result, summary, files)
