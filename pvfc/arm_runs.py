"""Running the example-robot-data arms that :mod:`pvfc.robot.arms` keeps: scenario, run, checks.

:func:`arm_scenario` writes the scenario that runs one of them: only the URDF, the end-effector
frame, the locked joints, the task, and a field with ``center: auto`` whose size and speed scale
with the arm's reach R (the largest base-to-tip distance over sampled postures): a circle of
radius 0.08 R at 0.2 R [1/s] (horizontal for ``xyz``), approach speed 0.12 R [1/s] (at most the
speed), width = approach speed / (4 1/s) (the convergence rate near the curve stays 4 1/s),
circulation width 4 x the width; the speeds are capped at :data:`LIMIT_SHARE` of what the joint
velocity limits allow at the start posture (the smallest, over 8 directions t in the curve's
plane, of 1 / max_i |(J^+ t)_i| / omega_max,i), so the limits shape the approach but do not set
the pace on the curve; sampled at 1 kHz on a 2^16-count encoder; no gains, no q0.

The enumeration is the robot layer's (:func:`pvfc.robot.arms.enumerate_arms`); this module is
wiring: it writes and runs a scenario for a kept arm (``tests/test_arms.py``,
``benchmarks/arms_table.py``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pvfc.auto import arm_reach, start_posture
from pvfc.config import parse_scenario
from pvfc.robot.arms import ArmModel, load_arm
from pvfc.runner import RunOutcome, build, simulate_setup, summarize

__all__ = ["allowed_speed", "arm_checks", "arm_scenario", "reach_of", "run_arm"]

#: the field's size and speeds, as multiples of the reach R (module docstring)
RADIUS_PER_REACH = 0.08
SPEED_PER_REACH = 0.2
APPROACH_PER_REACH = 0.12
#: the field's convergence rate near the curve, approach_speed / width [1/s]
APPROACH_RATE = 4.0
#: share of the limit-allowed task speed the field may ask for
LIMIT_SHARE = 0.5


def arm_scenario(arm: ArmModel, duration: float = 2.0) -> dict[str, Any]:
    """The scenario mapping that runs ``arm`` (module docstring).

    Args:
        arm: a kept model of :func:`enumerate_arms`.
        duration: simulated time [s].
    """
    robot = load_arm(arm)
    R = arm_reach(robot)
    r = RADIUS_PER_REACH * R
    speed = min(SPEED_PER_REACH * R, LIMIT_SHARE * allowed_speed(robot, arm.task))
    approach = min(APPROACH_PER_REACH * R, speed)
    profile = {
        "speed": speed, "approach_speed": approach,
        "width": approach / APPROACH_RATE, "circulation_width": 4.0 * approach / APPROACH_RATE,
    }
    if arm.task == "xyz":
        fld = {"type": "circle3d", "center": "auto", "normal": [0.0, 0.0, 1.0], "radius": r,
               **profile}
    else:
        fld = {"type": "circle", "center": "auto", "radius": r, **profile}
    return {
        "name": f"arm_{arm.name}",
        "robot": {"urdf": str(arm.urdf), "ee_frame": arm.ee_frame, "task": arm.task,
                  "lock_joints": arm.locked},
        "field": fld,
        "sensor": {"encoder_counts": 2 ** 16},
        "simulation": {"mode": "sampled", "control_period": 1e-3, "duration": duration},
        "output": {"plots": False, "animation": False},
    }


def allowed_speed(robot, task: str) -> float:
    """Task speed [m/s] the joint velocity limits allow at the start posture (module docstring)."""
    q0 = start_posture(robot, 0.02)
    lim = np.asarray(robot.velocity_limit, dtype=float)
    fin = np.isfinite(lim)
    if not fin.any():
        return float("inf")
    Jp = np.linalg.pinv(robot.jacobian(q0))
    worst = float("inf")
    for k in range(8):
        a = np.pi * k / 8
        t = np.array([np.cos(a), np.sin(a)]) if task != "xyz" else np.array(
            [np.cos(a), np.sin(a), 0.0])
        w = Jp @ t
        ratio = float(np.max(np.abs(w[fin]) / lim[fin]))
        if ratio > 0:
            worst = min(worst, 1.0 / ratio)
    return worst


def reach_of(arm: ArmModel) -> float:
    """The arm's reach R [m] (:func:`pvfc.auto.arm_reach`)."""
    return arm_reach(load_arm(arm))


def run_arm(arm: ArmModel, duration: float = 2.0):
    """Build and run :func:`arm_scenario` (no files written); returns (RunOutcome, Setup)."""
    scn = parse_scenario(arm_scenario(arm, duration), source=f"arm {arm.name}")
    setup = build(scn)
    result = simulate_setup(setup)
    return RunOutcome(result, summarize(setup, result), []), setup


def arm_checks(outcome, setup) -> dict[str, Any]:
    """The acceptance figures of one arm run (``tests/test_arms.py``, the arms table).

    Keys: ``converged``; ``limits_left`` (joints that left their position limits);
    ``omega_ratio`` = max_i,t |omega_d,i| / omega_max,i; ``qdot_ratio`` = max_i,t |qdot_i| /
    omega_max,i (joints with a speed limit; 0 if none); ``field_error_fraction`` = field error
    RMS over the last half / nominal speed.
    """
    r, m = outcome.result, outcome.result.metrics
    lim = np.asarray(setup.robot.velocity_limit, dtype=float)
    fin = np.isfinite(lim)
    wr = float(np.max(np.abs(r.omega_d[:, fin]) / lim[fin])) if fin.any() else 0.0
    qr = float(np.max(np.abs(r.qd[:, fin]) / lim[fin])) if fin.any() else 0.0
    return {
        "converged": bool(m.converged),
        "limits_left": list(m.joint_limits_violated),
        "omega_ratio": wr,
        "qdot_ratio": qr,
        "field_error_fraction": float(m.field_error_rms / setup.field.nominal_speed),
        "convergence_time": m.convergence_time,
        "contour_error_rms": m.contour_error_rms,
        "velocity_scaled_fraction": m.velocity_scaled_fraction,
        "diverged": bool(m.diverged),
        "message": r.message,
    }
