"""Drive pvfc's controller from a 1 kHz loop you own: the shape of a robot driver's callback.

A real arm's interface (libfranka, ur_rtde, a fieldbus master) calls you once per period with
the measured joint positions and expects a joint torque back, or "finished". This script is that
callback around :meth:`pvfc.controller.VelocityFieldController.step`, behind pvfc's safety layer,
with a simulated arm (``--plant pinocchio`` or ``mujoco``) standing in for the hardware.

Replace the lines marked ``ROBOT I/O`` (read q, its timestamp, send tau) with your interface's
read / write calls::

    python examples/driver_loop.py                      # 2 s at 1 kHz on the wall clock
    python examples/driver_loop.py --plant mujoco --duration 5
    PVFC_EXAMPLE_FAST=1 python examples/driver_loop.py  # no sleeping (the test suite runs this)

What goes in: joint positions [rad] from the encoders, and the time since the previous call
[s] (0 on the first), *measured*: the difference of the robot's timestamps of two readings
(libfranka's ``duration``, ur_rtde's timestamp), never the nominal period T: a late or skipped
cycle must reach the estimator and the safety layer's watchdog as the longer dt it was. The
gains are ``pvfc run``'s automatic ones for this arm and period (:func:`pvfc.make_controller`).
What comes out: joint torques [N m] to command (gravity included:
the law (19) cancels g itself, so turn off the driver's own gravity compensation or subtract it),
and a flag saying the run is over (a stop request, a watchdog, an encoder glitch storm, the field
undefined for too long).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import pvfc
from pvfc import fields
from pvfc.robot import load_robot
from pvfc.safety import SafetyLayer
from pvfc.sim.plants import ENGINES


class Callback:
    """``(q_measured, dt) -> (tau, finished)``: what a driver calls each period."""

    def __init__(self, period: float, q_start: np.ndarray) -> None:
        robot = load_robot("paper_2link")
        field = fields.make({"type": "paper_circle"})
        # the automatic gains of `pvfc run` for this arm at its start posture and period T
        law = pvfc.make_controller(robot, field, period, q0=q_start, torque_limit="effort")
        self.robot = robot
        self.layer = SafetyLayer.default(law, period)  # every element on, documented defaults
        self.started = False

    def __call__(self, q_measured: np.ndarray, dt: float) -> tuple[np.ndarray, bool]:
        """One period: positions [rad] and dt [s] in, torque [N m] and "finished" out."""
        if not self.started:  # dt = 0 on the first call, as libfranka's
            self.started = True
            return self.layer.reset(q_measured).tau, False
        out = self.layer.step(q_measured, dt)
        return out.tau, self.layer.finished


def main(argv=None) -> int:
    """Run the loop; print what the safety layer did and how well the period was met."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=2.0, help="run time [s]")
    p.add_argument("--period", type=float, default=1e-3, help="control period [s]")
    p.add_argument("--plant", choices=ENGINES, default="pinocchio", help="the stand-in arm")
    args = p.parse_args(argv)
    fast = bool(os.environ.get("PVFC_EXAMPLE_FAST"))
    T = args.period
    q = np.array([0.5, 1.2])
    cb = Callback(T, q)
    # the stand-in for the hardware: a simulated arm advanced one period per call
    from pvfc.config import PlantSection
    from pvfc.sim.plants import make_plant

    arm = make_plant(cb.robot, PlantSection(), args.plant)
    arm.reset(q, np.zeros(2), T, 1)
    stamp_prev = arm.time  # ROBOT I/O: the robot's timestamp of the first reading [s]
    tau, finished = cb(q, 0.0)
    dts = []
    late = 0
    compute = []
    t0 = time.perf_counter()
    for k in range(1, int(round(args.duration / T)) + 1):
        if not fast:  # wait for the next tick (a driver does this for you)
            while time.perf_counter() < t0 + k * T:
                pass
        q, _ = arm.advance(tau)  # ROBOT I/O: the arm moved under the torque sent last period
        t_read = time.perf_counter()  # ROBOT I/O: q = read encoders
        stamp = arm.time  # ROBOT I/O: the reading's timestamp from the robot's clock [s]
        dt, stamp_prev = stamp - stamp_prev, stamp  # measured, not the nominal T
        dts.append(dt)
        tau, finished = cb(q, dt)
        compute.append(time.perf_counter() - t_read)
        late += compute[-1] > T
        if finished:  # ROBOT I/O: send tau; stop sending on finished
            break
    y = cb.robot.ee_position(q)
    dist = abs(np.hypot(y[0] - 0.26, y[2]) - 0.085)
    print(f"ran {k} periods of {T * 1e3:g} ms; finished={finished} {cb.layer.reason}")
    print(f"measured dt: {min(dts) * 1e3:.6g} .. {max(dts) * 1e3:.6g} ms")
    print(f"step compute p50 {np.median(compute) * 1e6:.0f} us, p99 "
          f"{np.percentile(compute, 99) * 1e6:.0f} us, {late} over the period")
    print(f"distance to the circle at the end: {dist * 1e3:.3f} mm; safety: {cb.layer.counts}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
