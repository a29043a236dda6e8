"""From a validated scenario to a finished run and its files.

:func:`build` turns a :class:`pvfc.config.Scenario` into the objects of the pipeline (robot,
field, controller, plant, sensor); :func:`run` simulates and :func:`write_outputs` writes what a
run leaves behind, atomically: every file is first written into a hidden staging folder inside
the output folder and moved into place only when complete, ``summary.json`` last, so an
interrupted run never leaves a file that looks complete.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio

import pvfc
from pvfc import auto, budget, controllers, estimators
from pvfc._atomic import atomic_open
from pvfc._outdir import check_output_dir, previous_outputs, retire, staging
from pvfc._scenario import _joint_vector, load_robot_from, make_field  # (public here too)
from pvfc._warnings import collected
from pvfc.config import Scenario
from pvfc.dls import Damping
from pvfc.exceptions import ConfigError, PvfcError
from pvfc.reach import check_reach
from pvfc.result import Result
from pvfc.safety import SafetyLayer
from pvfc.sim import Encoder, SimulationConfig, simulate
from pvfc.sim.plants import make_plant
from pvfc.sim.realtime import RealtimeOptions
from pvfc.sim.record import check_log_size
from pvfc.verdict import UNDEFINED_LIMIT  # noqa: F401  (its home is pvfc.verdict)
from pvfc.verdict import verdict as convergence_verdict

_log = logging.getLogger(__name__)

#: the files a run may write (stale ones from an earlier run in the same folder are removed)
OUTPUT_FILES = (
    "summary.json", "trajectory.csv", "trajectory.npz", "field_path.png", "field_error.png",
    "torques.png", "estimator.png", "animation.html",
)
#: the folders a run may write (``output.rosbag``), each one entry of ``summary["outputs"]``
OUTPUT_FOLDERS = ("rosbag",)
#: above this many logged values the time series is also written as compressed NPZ
NPZ_THRESHOLD = 500_000
#: version of the summary.json layout (keys are added, never renamed)
SUMMARY_SCHEMA_VERSION = 3
#: most plant RK4 steps (control steps x substeps) a run may take (:mod:`pvfc.budget`);
#: beyond, the scenario is refused before it starts
MAX_PLANT_STEPS = budget.MAX_PLANT_STEPS
#: test hook: called with the name of each point of :func:`write_outputs` between two file
#: system changes ("staged", "summary-removed", "stale-removed", "renamed:<file>", "done"), so
#: the regression suite can stop a run there as a kill would
_fault_hook: Callable[[str], None] | None = None


def _at(point: str) -> None:
    if _fault_hook is not None:
        _fault_hook(point)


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
    #: what the tool chose for the user (``summary["chosen"]``, docs/CONTRACTS.md)
    chosen: dict[str, Any] = field(default_factory=dict)
    safety: Any = None
    realtime: Any = None
    #: ``summary["driver"]`` of a run on a driver (``pvfc drive``); None for a simulation
    driver_info: dict[str, Any] | None = None
    #: ``time.perf_counter()`` [s] when the run started (its build, or the command's start):
    #: the origin of ``metrics.startup_time``
    started: float = field(default_factory=time.perf_counter)


@dataclass
class RunOutcome:
    """A finished run: the result, its summary mapping and the files written."""

    result: Result
    summary: dict[str, Any]
    files: list[Path]


def build(scn: Scenario, started: float | None = None) -> Setup:
    """Build robot, field, controller, plant and sensor from a validated scenario.

    Args:
        scn: the validated scenario.
        started: ``time.perf_counter()`` [s] at the start of the run, the origin of
            ``metrics.startup_time`` (default: now; ``pvfc run`` passes the command's start).

    Raises:
        PvfcError: (typed) anything that does not fit: unknown robot or frame, a field of the
            wrong dimension, bad gains, a q0 of the wrong length, a start where the field or
            the Jacobian is undefined.
    """
    started = time.perf_counter() if started is None else float(started)
    robot = load_robot_from(scn.robot)
    n = robot.n
    c, e, sim = scn.controller, scn.estimator, scn.simulation
    eps = c.damping.epsilon
    chosen: dict[str, Any] = {}
    # -- start posture: given (checked) or chosen (pvfc.auto) --------------------------------
    q0 = _joint_vector(scn.robot.q0, n, "robot.q0")
    if q0 is None:
        placed = None if auto.wants_auto_center(scn.field) else make_field(scn.field)
        q0 = auto.start_posture(robot, eps, field=placed)
        chosen["q0"] = {"value": q0.tolist(), "source": "auto"}
    else:
        auto.check_start(robot, q0, eps)
        chosen["q0"] = {"value": q0.tolist(), "source": "scenario"}
    # -- field, with center: auto resolved ---------------------------------------------------
    spec = scn.field
    if auto.wants_auto_center(spec):
        spec, center = auto.place_field(spec, robot, q0, eps)
        chosen["field_center"] = {"value": center, "source": "auto"}
    else:
        holder = spec.get("position") if isinstance(spec.get("position"), dict) else spec
        center = holder.get("center")
        chosen["field_center"] = {"value": center, "source": "scenario"}
    field = make_field(spec)
    # -- gains: given or from the model and the sample period (pvfc.auto) --------------------
    sampled = sim.mode != "continuous"
    postures = auto.gain_postures(robot, q0, field, eps) if sampled else None
    Kv_auto, A_auto = auto.auto_gains(robot, q0, sim.mode, sim.control_period,
                                      scn.sensor.encoder_counts, scn.sensor.noise_std,
                                      postures=postures, field=field, coulomb=c.coulomb,
                                      check_friction=c.Kv is None)
    Kv = Kv_auto if c.Kv is None else c.Kv
    A = A_auto if c.A is None else c.A
    chosen["Kv"] = {"value": np.atleast_1d(np.asarray(Kv, float)).tolist(),
                    "source": "auto" if c.Kv is None else "scenario",
                    "mu_max": (auto.mu_max(robot, Kv, sim.control_period, postures,
                                              refine=auto.MU_REFINE)
                               if sampled else None)}
    mu = chosen["Kv"]["mu_max"]
    if c.Kv is not None and mu is not None and mu > auto.MU_BOUND:
        _log.warning(
            "controller.Kv: the sampled loop's mu_max = %.3g (largest eigenvalue of T M(q)^-1 "
            "K_v over the start and the field's region) is above the automatic rule's bound "
            "%.3g%s; lower controller.Kv, or set it to null for the automatic gains",
            mu, auto.MU_BOUND, " and the linearised loop's stability limit 2: the joint "
            "loop may oscillate or diverge" if mu >= auto.MU_STABLE else "")
    chosen["A"] = {"value": np.atleast_1d(np.asarray(A, float)).tolist(),
                   "source": "auto" if c.A is None else "scenario"}
    est_spec: dict[str, Any] = {"type": e.type, **estimators.check_params(e.type, e.params)}
    if e.type in ("filter", "dirty_derivative"):
        est_spec.setdefault("A", A)  # estimator.params.A, the more specific, wins
    if e.type == "filter":
        est_spec["discretization"] = e.discretization
    s = scn.sensor
    sensor = Encoder(n, s.encoder_counts, s.noise_std, s.delay, s.seed)
    if e.type not in ("filter", "dirty_derivative"):  # their A: controller.A / auto above
        # the estimator's other defaults derived from T and the sensor (estimators.defaults)
        derived = {k: v for k, v in estimators.derived_params(
            e.type, sim.control_period, sensor.resolution, sensor.noise_std).items()
            if k not in est_spec}
        if derived:
            est_spec.update(derived)
            chosen["estimator"] = {"value": derived, "source": "auto"}
    estimator = estimators.make(
        est_spec, n, measurement=estimators.MeasurementModel.of_encoder(sensor, n),
        continuous_joints=getattr(robot, "continuous", None),
    )
    if scn.simulation.mode == "continuous":
        estimators.check_continuous(estimator)
    controller = controllers.make(
        c.type, c.params, robot, field, estimator, Kv,
        damping=Damping(c.damping.epsilon, c.damping.lambda_max),
        torque_path=c.torque_path, jdot_pinv=c.jdot_pinv, friction=c.friction,
        torque_limit=c.torque_limit, nullspace_gain=c.nullspace_gain,
        posture=_joint_vector(c.posture, n, "controller.posture"),
        velocity_limit=c.velocity_limit, joint_limit_gain=c.joint_limit_gain,
        coulomb=c.coulomb, coulomb_smoothing=c.coulomb_smoothing,
    )
    sim = scn.simulation
    if sim.plant != "pinocchio" and sim.mode == "continuous":
        raise ConfigError(f"simulation.plant: {sim.plant!r} runs simulation.mode 'sampled' only "
                          "(the continuous mode integrates the Pinocchio model); valid with "
                          "'continuous': 'pinocchio'")
    plant = make_plant(plant_robot(scn, robot), scn.plant, sim.plant)
    substeps = sim.substeps
    if substeps == "auto":
        substeps = auto_substeps(plant, q0, sim.control_period)
    check_work(sim, substeps, scn.output.log_every, n, robot.m)
    if scn.output.rosbag:  # its library and its size, before the run
        from pvfc.rosbag import check_bag_size, require_rosbags

        require_rosbags()
        check_bag_size(int(round(sim.duration / sim.control_period)) // scn.output.log_every + 2)
    sim_cfg = SimulationConfig(
        mode=sim.mode, duration=sim.duration, control_period=sim.control_period,
        substeps=substeps, log_every=scn.output.log_every, rtol=sim.rtol, atol=sim.atol,
        method=sim.method, max_joint_speed=sim.max_joint_speed,
        convergence_window=None if sim.convergence_window == "auto" else sim.convergence_window,
    ).validated()
    if sim.mode == "sampled":  # after the period itself is checked
        check_gain_period(est_spec, sim.control_period,
                          "estimator.params.A" if "A" in e.params else "controller.A")
    qdot0 = _joint_vector(scn.robot.qdot0, n, "robot.qdot0")
    if qdot0 is not None and float(np.max(np.abs(qdot0))) > sim.max_joint_speed:
        raise ConfigError(
            f"robot.qdot0: {float(np.max(np.abs(qdot0))):.3g} rad/s is above "
            f"simulation.max_joint_speed = {sim.max_joint_speed:g} rad/s (the run would stop "
            "as diverged at its first step); give a smaller initial speed"
        )
    try:
        controller.desired_velocity(q0)
    except PvfcError as exc:
        raise type(exc)(f"robot.q0 = {q0.tolist()}: the controller cannot start there: {exc}") \
            from None
    if sim.check_reach and chosen["field_center"]["source"] != "auto":  # auto: checked there
        check_reach(robot, field, q0, controller.damping.epsilon)
    safety, realtime = _safety_and_realtime(scn, controller)
    return Setup(scn, robot, field, controller, plant, sensor, sim_cfg, q0, qdot0, chosen,
                 safety=safety, realtime=realtime, started=started)


def plant_robot(scn: Scenario, robot):
    """The robot a simulated plant starts from (before the ``plant.*`` changes).

    The controller's robot, except with ``robot.dynamics``: an identified model is what the
    controller believes, so the simulated arm stays the URDF's (``plant.*`` keys change it).
    """
    if scn.robot.dynamics is None:
        return robot
    return load_robot_from(scn.robot.model_copy(update={"dynamics": None}))


#: the largest a_i T pvfc runs with the implicit filter or the dirty derivative: their pole
#: 1/(1 + a T) is then below 0.09, the estimate is a backward difference of q to within 9 % and
#: filters nothing more (the automatic A is 0.3 / T); e.g. A = 300 1/s allows T <= 33 ms
MAX_AT = 10.0
#: the explicit-Euler filter's linear stability limit (pvfc.estimators.filter): a_i T < 2
EULER_AT = 2.0


def check_gain_period(est_spec: dict[str, Any], period: float, key: str = "controller.A") -> None:
    """Refuse an estimator gain A [1/s] too large for the control period T [s] (sampled mode).

    The rule: a_i T < 2 for ``filter`` with ``discretization: euler`` (its linear stability
    limit, :mod:`pvfc.estimators.filter`), a_i T <= :data:`MAX_AT` for the implicit filter and
    the dirty derivative (stable at any a T, but past it they no longer filter).

    Raises:
        ConfigError: the message gives a_i T, the rule, and the largest valid A and T.
    """
    if est_spec.get("type") not in ("filter", "dirty_derivative") or "A" not in est_spec:
        return
    a = float(np.max(np.atleast_1d(np.asarray(est_spec["A"], dtype=float))))
    euler = est_spec.get("type") == "filter" and est_spec.get("discretization") == "euler"
    limit = EULER_AT if euler else MAX_AT
    aT = a * period
    if (aT >= limit) if euler else (aT > limit):
        what = ("the explicit-Euler filter (estimator.discretization: euler) is stable only for "
                f"A T < {limit:g}") if euler else (
                f"{est_spec['type']} filters nothing past A T = {limit:g} (its pole 1/(1 + A T) "
                "makes it a backward difference)")
        raise ConfigError(
            f"{key} x simulation.control_period = {a:g} 1/s x {period:g} s = {aT:.3g}: {what}; "
            f"lower {key} below {limit / period:.4g} 1/s or simulation.control_period below "
            f"{limit / a:.4g} s" + ("" if not euler else ", or use estimator.discretization: "
                                     "implicit"))


def _safety_and_realtime(scn: Scenario, controller) -> tuple[Any, Any]:
    """The safety layer (``safety.enabled``; auto: with real time) and real-time options."""
    rt = scn.simulation.realtime
    enabled = scn.safety.enabled
    if enabled == "auto":
        enabled = rt.enabled
    if (enabled or rt.enabled) and scn.simulation.mode != "sampled":
        raise ConfigError("safety.enabled / simulation.realtime.enabled: need simulation.mode "
                          "'sampled' (valid: set simulation.mode=sampled)")
    safety = None
    if enabled:
        safety = SafetyLayer.default(controller, scn.simulation.control_period, scn.safety)
    realtime = None
    if rt.enabled:
        realtime = RealtimeOptions(policy=rt.policy, max_duration=rt.max_duration)
    return safety, realtime


#: RK4 is stable on the negative real axis up to h * lambda ~ 2.785; 1.5 leaves room for the
#: inertia changing along the motion and keeps the step accurate
RK4_STIFFNESS_LIMIT = 1.5


#: Coulomb friction may raise the substeps to at most max(the viscous friction's, this)
COULOMB_SUBSTEPS = 4
#: a widened Coulomb smoothing above this [rad/s] means a friction far too large for the joint
MAX_COULOMB_SMOOTHING = 10.0


def auto_substeps(plant, q0: np.ndarray, period: float) -> int:
    """Plant substeps per control period so that h * lambda_max <= RK4_STIFFNESS_LIMIT.

    lambda_max [1/s] is the fastest decay rate of the joint friction, the largest generalized
    eigenvalue of (F_v + F_c / v_eps, M(q0)): e.g. 1.4e4 1/s for the xArm7's wrist (damping 2 N m
    s/rad on 1.4e-4 kg m^2), against 13 1/s for the paper arm.

    The smoothed Coulomb term F_c tanh(q' / v_eps) of the Pinocchio plant is as stiff as a
    viscous friction F_c / v_eps: on the xArm7's wrist (its URDF's friction 1 N m, read since
    issue 28) 7e5 1/s, 491 substeps. It may raise the substeps to max(the viscous friction's,
    :data:`COULOMB_SUBSTEPS`); beyond, the plant widens v_eps on the joints that need it to
    F_c,i h / (RK4_STIFFNESS_LIMIT M_ii) (logged; the xArm7's joint 7: 0.48 rad/s), the
    friction's level unchanged. MuJoCo's friction loss is a constraint of its solver, not an
    explicit force: it does not count.
    """
    from scipy.linalg import eigh

    M = plant.robot.mass(q0)
    explicit = hasattr(plant, "widen_coulomb")
    F_c = np.asarray(plant.F_c, dtype=float) if explicit else np.zeros(plant.n)

    def rate(D: np.ndarray) -> float:
        with np.errstate(all="ignore"):
            if not np.all(np.isfinite(D)):
                return np.inf
            return float(np.max(eigh(np.diag(D), M, eigvals_only=True)))

    lam = rate(plant.F_v + F_c / plant.v_eps)
    need = period * lam / RK4_STIFFNESS_LIMIT
    if np.isfinite(need) and explicit and np.any(F_c > 0):
        cap = max(COULOMB_SUBSTEPS, int(np.ceil(period * rate(np.asarray(plant.F_v, float))
                                                / RK4_STIFFNESS_LIMIT)))
        if need > cap:
            h = period / cap
            wide = F_c * h / (RK4_STIFFNESS_LIMIT * np.diag(M))
            current = np.broadcast_to(plant.v_eps, (plant.n,))
            if not np.all(wide <= MAX_COULOMB_SMOOTHING):
                i = int(np.argmax(np.where(np.isfinite(wide), wide, np.inf)))
                raise ConfigError(
                    f"simulation.substeps: joint {plant.robot.joint_names[i]!r}'s Coulomb "
                    f"friction {F_c[i]:.3g} N m on {M[i, i]:.3g} kg m^2: the friction is "
                    "unphysically large (its smooth sign would span more than "
                    f"{MAX_COULOMB_SMOOTHING:g} rad/s); lower plant.friction_coulomb / "
                    "robot.friction_coulomb, or set simulation.substeps")
            if np.any(wide > current):
                joints = [plant.robot.joint_names[i] for i in np.flatnonzero(wide > current)]
                _log.info("plant: Coulomb smoothing widened to %s rad/s on %s (F_c tanh(q'/"
                             "v_eps) too stiff for %d substeps on their inertia)",
                             np.round(np.maximum(wide, current)[wide > current], 4).tolist(),
                             ", ".join(joints), cap)
                plant.widen_coulomb(wide)
            lam = rate(plant.F_v + F_c / plant.v_eps)
            need = min(float(cap), period * lam / RK4_STIFFNESS_LIMIT)
    if not np.isfinite(need) or need > MAX_PLANT_STEPS:
        raise ConfigError(
            f"simulation.substeps: auto would take {need:.3g} plant steps per control period "
            f"(fastest friction rate {lam:.3g} 1/s, from plant.friction_viscous / "
            f"friction_coulomb): the friction is unphysically large; lower it or set "
            "simulation.substeps"
        )
    return max(1, int(np.ceil(need)))


#: fewest logged samples after the start that a decimated log (output.log_every > 1) may keep
MIN_LOGGED_SAMPLES = 10


def check_work(sim, substeps: int, log_every: int, n: int, m: int) -> None:
    """Refuse a run whose work (steps x substeps) or time-series log is too large, before it starts.

    Raises:
        ConfigError: more than :data:`MAX_PLANT_STEPS` plant steps, a continuous run longer
            than :data:`pvfc.budget.MAX_CONTINUOUS_DURATION`, a log over
            :data:`pvfc.sim.loop.LOG_MEMORY_LIMIT` or decimated below
            :data:`MIN_LOGGED_SAMPLES`; the message names the keys to change.
    """
    steps = int(round(sim.duration / sim.control_period))
    check_log_size(steps // log_every + 2, n, m)
    if sim.mode == "sampled" and steps * substeps > MAX_PLANT_STEPS:
        raise ConfigError(
            f"simulation: {steps} control steps x {substeps} substeps = {steps * substeps:.3g} "
            f"plant steps, more than the {MAX_PLANT_STEPS:.3g} pvfc runs (pvfc.budget); lower "
            "simulation.substeps or simulation.duration, or lengthen simulation.control_period"
        )
    if sim.mode == "continuous" and sim.duration > budget.MAX_CONTINUOUS_DURATION:
        raise ConfigError(
            f"simulation.duration: {sim.duration:g} s in continuous mode is more than the "
            f"{budget.MAX_CONTINUOUS_DURATION:g} s pvfc integrates (pvfc.budget: the ODE solver "
            "takes seconds per simulated second); shorten it, or use simulation.mode=sampled"
        )
    if log_every > 1 and steps // log_every < MIN_LOGGED_SAMPLES:
        raise ConfigError(
            f"output.log_every: {log_every} keeps {steps // log_every} of the run's {steps} "
            f"samples after the start; the metrics need at least {MIN_LOGGED_SAMPLES}: use at "
            f"most {max(1, steps // MIN_LOGGED_SAMPLES)}"
        )


def simulate_setup(setup: Setup, progress: Callable[[float], None] | None = None) -> Result:
    """Run the closed loop of a built setup; the result carries the resolved scenario.

    ``result.start_time`` is the wall-clock time [s since the epoch] the run started.
    """
    start = time.time()
    result = simulate(
        setup.controller, setup.plant, setup.q0, setup.qdot0, setup.sim,
        sensor=setup.sensor, progress=progress, safety=setup.safety, realtime=setup.realtime,
    )
    result.scenario = setup.scenario.model_dump(mode="json")
    result.start_time = start
    if result.metrics is not None and result.loop_started is not None:
        # the loop's wall_time starts at its first period; what came before is start-up
        result.metrics = dataclasses.replace(
            result.metrics, startup_time=max(0.0, result.loop_started - setup.started))
    return result


def versions() -> dict[str, str]:
    """Versions of pvfc and the libraries a result depends on."""
    import scipy  # lazy: only its version here


    return {
        "pvfc": pvfc.__version__, "pinocchio": pinocchio.__version__, "numpy": np.__version__,
        "scipy": scipy.__version__, "python": platform.python_version(),
    }


def controller_summary(controller) -> dict[str, Any]:
    """``summary["controller"]``: the law's ``controller.type`` and its resolved parameters."""
    params = getattr(controller, "params", None)
    return {"type": getattr(controller, "name", "paper"),
            "params": dict(params) if isinstance(params, dict) else {}}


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
        plant=getattr(setup.plant, "name", "pinocchio"),
        simulation={"mode": setup.sim.mode, "duration": setup.sim.duration,
                    "control_period": setup.sim.control_period, "samples": int(result.t.size),
                    "simulated_time": float(result.t[-1]) if result.t.size else 0.0},
        q0=setup.q0.tolist(),
        chosen=setup.chosen,
        robot_repairs=[r._asdict() for r in getattr(robot, "inertia_repairs", ())],
        controller=controller_summary(setup.controller),
        safety=result.safety,
        realtime=result.realtime,
        interrupted=bool(getattr(result, "interrupted", False)),
        driver=setup.driver_info,
        start_time=_start_time_iso(getattr(result, "start_time", None)),
        joint_units=list(getattr(robot, "joint_units", ())),
        trajectory_columns={c.name: c.unit for c in result.columns()},
        schema_version=SUMMARY_SCHEMA_VERSION,
        versions=versions(),
        scenario=result.scenario,
    )
    summary["verdict"] = verdict(summary)
    return summary


def verdict(summary: dict[str, Any]) -> dict[str, Any]:
    """The run's verdict from its summary: ``{"passed": bool, "reasons": [str, ...]}``.

    :func:`pvfc.verdict.verdict` (every reason and its constants live there; docs/verdict.md);
    a run that did not diverge exits 3 when ``passed`` is false.
    """
    return convergence_verdict(summary)


def _start_time_iso(start: float | None) -> str | None:
    from pvfc.rosbag import start_time_iso

    return start_time_iso(start)


def write_timeseries(result: Result, folder: Path, csv: bool = True) -> list[Path]:
    """Write the time series as ``trajectory.csv`` (+ ``trajectory.npz`` when large).

    The CSV's header cells are ``NAME [UNIT]`` (:meth:`pvfc.result.Result.columns`).
    """
    columns = result.columns()
    cols = [f"{c.name} [{c.unit}]" for c in columns]
    table = (np.column_stack([c.values for c in columns]) if columns
             else np.empty((0, 0)))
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


def output_folders(scn: Scenario) -> tuple[str, ...]:
    """The folders (:data:`OUTPUT_FOLDERS`) the scenario's run writes."""
    return OUTPUT_FOLDERS if scn.output.rosbag else ()


def write_outputs(setup: Setup, result: Result, out_dir: str | Path) -> tuple[dict, list[Path]]:
    """Write summary, time series, plots and animation into ``out_dir`` atomically.

    Every file is made in a locked staging folder first. Then the old ``summary.json`` is
    removed (from here until the new one is in place the folder is visibly incomplete), the
    files the previous run listed in its summary and this run does not write are deleted (no
    other file is ever deleted), the new files are renamed into place and ``summary.json``
    last; its ``outputs`` lists the files of this run.

    Returns:
        (summary mapping, list of the files now in out_dir).

    Raises:
        OSError: the disk is full or the folder cannot be written; what is in ``out_dir`` is
            the previous run's complete outputs (failure while staging) or an incomplete set
            without ``summary.json`` (failure while renaming).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with staging(out) as stage:
        summary = summarize(setup, result)
        opts = setup.scenario.output
        made = write_timeseries(result, stage, csv=opts.csv)
        if opts.rosbag:
            from pvfc.rosbag import BAG_FOLDER, write_bag

            made.append(write_bag(result, stage / BAG_FOLDER, setup.field))
        if opts.plots:
            from pvfc.viz.plots import plot_all

            made += [Path(p) for p in plot_all(result, setup.field, stage)]
        if opts.animation:
            from pvfc.viz.animation import write_animation

            path = stage / "animation.html"
            write_animation(result, setup.robot, setup.field, path, fps=opts.animation_fps)
            made.append(path)
        names = sorted([p.name for p in made] + ["summary.json"])
        summary["warnings"] = collected()  # the CLI's scope: loading, building, the outputs
        summary["files"] = names
        summary["outputs"] = names
        with atomic_open(stage / "summary.json") as fh:
            fh.write(json.dumps(summary, indent=2) + "\n")
        _at("staged")
        stale = [n for n in previous_outputs(out, OUTPUT_FILES + OUTPUT_FOLDERS)
                 if n not in names]
        (out / "summary.json").unlink(missing_ok=True)  # first: no summary = incomplete
        _at("summary-removed")
        for name in stale:  # only what pvfc's previous run listed
            retire(out / name, stage)
        _at("stale-removed")
        final = []
        for p in made:
            if p.is_dir() and (out / p.name).is_dir() and not (out / p.name).is_symlink():
                retire(out / p.name, stage)  # a folder replaces the previous one as a unit
            os.replace(p, out / p.name)
            final.append(out / p.name)
            _at(f"renamed:{p.name}")
        os.replace(stage / "summary.json", out / "summary.json")
        final.append(out / "summary.json")
        _at("done")
        return summary, final


def run(
    scn: Scenario,
    out_dir: str | Path | None = None,
    progress: Callable[[float], None] | None = None,
) -> RunOutcome:
    """Build, simulate and (if ``out_dir`` is given) write a scenario's run.

    Raises:
        PvfcError: bad input (including an output folder that cannot be written), before
            anything is written.
        OSError: the outputs could not be written (see :func:`write_outputs`).
    """
    setup = build(scn)
    if out_dir is not None:
        check_output_dir(out_dir, OUTPUT_FILES, folders=output_folders(scn))
    result = simulate_setup(setup, progress)
    if out_dir is None:
        return RunOutcome(result, summarize(setup, result), [])
    summary, files = write_outputs(setup, result, out_dir)
    return RunOutcome(result, summary, files)
