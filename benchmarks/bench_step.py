"""Benchmark of one controller step (positions in, torque out) on the catalog arms.

For each arm and each option (torque path ``rnea`` / ``explicit``, J^+ derivative ``analytic`` /
``finite_difference``) the controller is reset at the first of a pre-recorded sequence of
measured joint positions (from a short closed-loop run, so the estimator sees realistic
motion) and ``step(q, T)`` is timed call by call with ``perf_counter_ns`` (gc disabled, after
a warm-up pass). Beside the median, p95 and p99:

* ``floor_us``: the sum of the bare Pinocchio calls that step makes, timed alone;
* ``field_us``: the field's ``velocity_and_jacobian`` alone (the field is not the
  controller's code, but the step cannot be faster than it);
* ``estimator_us``: the estimator's update alone;
* ``rest_us``: what remains (the compiled kernels and the Python around them; on the compiled
  path the field and the estimator run inside the kernels, so ``field_us`` and
  ``estimator_us`` are their *Python* methods' costs, for reference, not parts of the median);
* ``ratio`` = median / floor, the gate; ``median_best_us`` / ``ratio_best``: per sample the
  fastest of the timed passes, then the median (like the floor, a least-disturbed figure: on
  a loaded machine the median includes preemption the floor's minimum does not);
  ``cpu_us`` / ``floor_cpu_us`` / ``ratio_cpu``: the same by the thread's CPU time (the
  step's mean over a pass, best of the passes; the floor's calls likewise), blind to waiting
  for a core; ``numpy_median_us``: the NumPy reference step (what
  ``PVFC_NO_JIT=1`` runs) on the same sequence, for the default options;
* ``load_1min``: the load average when the row was timed; ``attempts``: timing passes made
  (:func:`_common.undisturbed`: a measurement whose wall-clock median exceeds its CPU time by
  more than 25 % waited for a core and is repeated, up to 3 times, the closest kept).

Gate (issue 14): median <= 4 x the Pinocchio floor of the same run for the paper arm, panda,
xarm7 and ur5 (pose) with the default options (RNEA path, analytic J^+), and (issue 28) the
panda with FR3-like Coulomb friction in its model (``panda (coulomb)``: the law's Coulomb
compensation F_c tanh(omega_d / eps) on, in the torque kernel; default options only).
Absolute times moved 2.2x between days on this shared machine; the ratio is what is compared.

Usage: ``python benchmarks/bench_step.py [--tiny] [--json FILE] [--compare OLD.json]``
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402
import pinocchio as pin  # noqa: E402

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
OPTIONS = (("rnea", "analytic"), ("explicit", "analytic"), ("rnea", "finite_difference"),
           ("explicit", "finite_difference"))
GATED = ("paper_2link", "panda", "xarm7", "ur5 (pose)", "panda (coulomb)")
#: issue 28: the Coulomb friction of the ``panda (coulomb)`` row [N m] (franky-sim's FR3)
COULOMB = [1.137] * 4 + [0.763, 0.44, 0.248]
RATIO_LIMIT = 4.0
COLUMNS = ("robot", "dof", "m", "torque_path", "jdot_pinv", "path", "median_us", "p95_us",
           "floor_us", "ratio", "median_best_us", "ratio_best", "cpu_us", "floor_cpu_us",
           "ratio_cpu", "numpy_median_us", "field_us", "estimator_us", "rest_us", "load_1min")
KEYS = ("robot", "torque_path", "jdot_pinv")


def pinocchio_floor(ctrl: Any, q: np.ndarray, wd: np.ndarray, a: np.ndarray,
                    timer: Any = None) -> dict[str, float]:
    """The bare Pinocchio calls one step makes at (q, omega_d, omega_d*'), each timed alone [us].

    ``timer``: :func:`_common.time_call` (wall clock, default) or :func:`_common.cpu_call`.
    """
    timer = timer or C.time_call
    ws = ctrl._ws
    model, data, fid = ws._model, ws._data, ws._fid
    qp = np.array(ws.q_config)
    calls: dict[str, Any] = {
        # (it also updates the frame's placement, which the step reads: no updateFramePlacement)
        "computeFrameJacobian": lambda: pin.computeFrameJacobian(model, data, qp, fid, LWA),
    }
    if ctrl.jdot_pinv == "analytic" or ctrl.nullspace_gain is not None:
        calls["computeJointJacobiansTimeVariation"] = (
            lambda: pin.computeJointJacobiansTimeVariation(model, data, qp, wd))
        calls["getFrameJacobianTimeVariation"] = (
            lambda: pin.getFrameJacobianTimeVariation(model, data, fid, LWA))
    if ctrl.jdot_pinv == "finite_difference":  # two more kinematics passes at q +- h d
        calls["computeFrameJacobian x2 (FD)"] = lambda: (
            pin.computeFrameJacobian(model, data, qp, fid, LWA),
            pin.computeFrameJacobian(model, data, qp, fid, LWA))
    if ctrl.torque_path == "rnea":
        calls["rnea"] = lambda: pin.rnea(model, data, qp, wd, a)
    else:
        calls["crba"] = lambda: pin.crba(model, data, qp)
        calls["computeCoriolisMatrix"] = lambda: pin.computeCoriolisMatrix(model, data, qp, wd)
        calls["computeGeneralizedGravity"] = lambda: pin.computeGeneralizedGravity(model, data, qp)
    return {name: timer(f, number=2000, repeat=5) for name, f in calls.items()}


def bench_arm(name: str, task: str | None, seq: np.ndarray, robot: Any, field: Any,
              torque_path: str, jdot_pinv: str, repeats: int, period: float) -> dict[str, Any]:
    """One row: the step timed over ``seq`` (``repeats`` passes) plus its floor and parts."""
    ctrl = C.make_controller(robot, field, torque_path=torque_path, jdot_pinv=jdot_pinv)
    qs = list(seq[1:])
    reference = [False]  # True: time the NumPy reference path (PVFC_NO_JIT=1's)

    def reset() -> None:
        ctrl.reset(seq[0])
        if reference[0]:
            ctrl._compiled = None

    def step(q: np.ndarray) -> None:
        ctrl.step(q, period)

    C.time_each(step, qs, 1, reset)  # warm-up pass (and the kernels' compile or cache load)
    ns, stats, step_cpu, attempts = C.undisturbed(step, qs, repeats, reset)
    # the least-disturbed median: per sample the fastest of the passes, then the median (the
    # floor is a minimum over timing loops, so this is its like-for-like comparison)
    best = float(np.median(ns.reshape(repeats, len(qs)).min(axis=0))) / 1e3
    load = C._loadavg()
    path = ("compiled" if ctrl._compiled is not None else
            "scalar 2x2" if getattr(ctrl, "_scalar2", False) else "general (NumPy)")
    numpy_median = None
    if torque_path == "rnea" and jdot_pinv == "analytic" and ctrl._compiled is not None:
        reference[0] = True
        C.time_each(step, qs, 1, reset)
        numpy_median = C.percentiles(C.time_each(step, qs, max(1, repeats // 2), reset))[
            "median_us"]
        reference[0] = False
    # the parts, at a state from the middle of the sequence
    reset()
    for q in qs[: len(qs) // 2]:
        out = ctrl.step(q, period)
    qm = qs[len(qs) // 2]
    k = ctrl.resolve(qm)
    a = ctrl.desired_acceleration(qm, k)
    floor = pinocchio_floor(ctrl, qm, k.omega_d, a)
    floor_cpu = sum(pinocchio_floor(ctrl, qm, k.omega_d, a, timer=C.cpu_call).values())
    y = k.y.copy()
    field_us = C.time_call(lambda: field.velocity_and_jacobian(y), number=2000, repeat=5)
    est = ctrl.estimator
    wd = out.omega_d
    est_us = C.time_call(lambda: est.update(qm, wd, period), number=2000, repeat=5)
    floor_us = sum(floor.values())
    return {
        "robot": name if task is None else f"{name} ({task})",
        "dof": robot.n,
        "m": robot.m,
        "torque_path": torque_path,
        "jdot_pinv": jdot_pinv,
        **stats,
        "floor_us": floor_us,
        "ratio": stats["median_us"] / floor_us,
        "median_best_us": best,
        "ratio_best": best / floor_us,
        "cpu_us": step_cpu,
        "floor_cpu_us": floor_cpu,
        "ratio_cpu": step_cpu / floor_cpu,
        "numpy_median_us": numpy_median,
        "field_us": field_us,
        "estimator_us": est_us,
        "rest_us": stats["median_us"] - floor_us - (0.0 if path == "compiled" else
                                                    field_us + est_us),
        "floor_calls_us": floor,
        "path": path,
        "load_1min": None if load is None else load[0],
        "field": field.type_name,
        "calls": int(ns.size),
        "attempts": attempts,
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the benchmark; return the JSON payload."""
    args = C.parse(__doc__.splitlines()[0], argv)
    info = C.machine_info()
    duration, repeats = (0.03, 1) if args.tiny else (1.0, 5)
    period = 1e-3
    rows = []
    for name in C.STEP_ARMS:
        task = "pose" if name == "ur5" else None
        robot, field, q0 = C.arm_setup(name, task)
        seq = C.record_measurements(robot, field, q0, duration, period)
        for torque_path, jdot_pinv in OPTIONS:
            C.log(f"step: {name} {torque_path} {jdot_pinv}")
            rows.append(bench_arm(name, task, seq, robot, field, torque_path, jdot_pinv,
                                  repeats, period))
    # issue 28: the law's Coulomb compensation on (the robot's F_c), default options
    robot, field, q0 = C.arm_setup("panda")
    robot = robot.with_dynamics(F_c=COULOMB)
    seq = C.record_measurements(robot, field, q0, duration, period)
    C.log("step: panda (coulomb) rnea analytic")
    rows.append(bench_arm("panda", "coulomb", seq, robot, field, "rnea", "analytic", repeats,
                          period))
    targets = []
    for row in rows:
        default = row["torque_path"] == "rnea" and row["jdot_pinv"] == "analytic"
        if row["robot"] in GATED and default:
            targets.append(C.target(
                f"step median / Pinocchio floor, {row['robot']} (rnea, analytic; median "
                f"{row['median_us']:.2f} us, floor {row['floor_us']:.2f} us)",
                row["ratio"], f"<= {RATIO_LIMIT:g}", row["ratio"] <= RATIO_LIMIT))
            targets.append(C.target(
                f"the same by CPU time, {row['robot']} (step {row['cpu_us']:.2f} us, floor "
                f"{row['floor_cpu_us']:.2f} us)",
                row["ratio_cpu"], f"<= {RATIO_LIMIT:g}", row["ratio_cpu"] <= RATIO_LIMIT))
    return C.finish(args, "step", rows, COLUMNS, KEYS, {"targets": targets}, info)


if __name__ == "__main__":
    main()
