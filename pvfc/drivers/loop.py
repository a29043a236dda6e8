"""The controller on a driver: read -> step -> write, nothing else in the cycle.

:func:`run_driver` is the driver's counterpart of :func:`pvfc.sim.realtime.run_realtime`: the
robot's clock paces it (each ``cycle`` blocks until the robot's next state), and it records what
a simulated run records (the same :class:`~pvfc.result.Result`, metrics and verdict), with the
robot's measured positions and velocities as the state (the velocities feed the metrics and the
hardware profile, never the law).

Everything slow happens before :meth:`~pvfc.drivers.base.Driver.start`: the model, the kernels
(compiled and warmed by :func:`pvfc.warmup.warm`, which leaves the law reset at the measured
posture), the checks. The first in-loop call is a ``step`` with dt from the two states' times
(the last one read before ``start``, the first inside); the first command is the profile's
(zero torque for a Franka). Every exit path leaves the robot stopped:

* the run's end, Ctrl-C (SIGINT) and SIGTERM: the motion is braked (joint damping, rate-limited)
  and finished (``finish``), the outputs are written; ``interrupted`` / ``signal`` say which;
* a stop of the hardware profile or the law (field undefined, a limit): braked, finished, the
  reason kept (the CLI exits 1);
* an exception of the driver (a libfranka error): ``stop`` at once (the robot has stopped
  itself), the message kept (exit 1).

``dry_run=True`` never starts torque control: it reads states in a loop, steps the law and the
profile on them and records what would have been commanded, labelled open-loop.
"""

from __future__ import annotations

import gc
import math
import os
import signal
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pvfc.drivers.base import DriverState
from pvfc.exceptions import PvfcError
from pvfc.sim.record import _finish, _Log, _TorqueStats


@dataclass
class DriveRecord:
    """What the loop measured besides the :class:`~pvfc.result.Result` (``summary["driver"]``)."""

    cycles: int = 0
    brake_cycles: int = 0
    compute: np.ndarray = field(default_factory=lambda: np.empty(0))
    robot_dt: np.ndarray = field(default_factory=lambda: np.empty(0))
    sent: np.ndarray = field(default_factory=lambda: np.empty((0, 0)))
    stop_reason: str = ""
    fault: str = ""
    signal: int | None = None
    dry_run: bool = False
    would_stop: str = ""
    first_step: float = math.nan
    final_mode: str | None = None


def _pct(x: np.ndarray) -> dict[str, float]:
    if x.size == 0:
        return {"p50": math.nan, "p99": math.nan, "p99.9": math.nan, "max": math.nan}
    return {"p50": float(np.percentile(x, 50)), "p99": float(np.percentile(x, 99)),
            "p99.9": float(np.percentile(x, 99.9)), "max": float(x.max())}


class _Signals:
    """SIGINT / SIGTERM set a flag for the loop (no exception inside a driver call)."""

    def __init__(self) -> None:
        self.got: int | None = None
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _Signals:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        if self.got is None:
            self.got = signum

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def run_driver(controller, law, driver, profile, config, start: DriverState, *,
               dry_run: bool = False, progress=None, prime=None) -> tuple[Any, DriveRecord]:
    """Run the law on the driver for ``config.duration`` seconds of robot time.

    Args:
        controller: the :class:`~pvfc.controller.VelocityFieldController` (its robot, field,
            Kv for braking).
        law: what is stepped: the controller, or a :class:`~pvfc.safety.SafetyLayer` around
            it, already reset at ``start.q`` (:func:`pvfc.warmup.warm`).
        driver: a connected, checked :class:`~pvfc.drivers.base.Driver`.
        profile: the :class:`~pvfc.drivers.profile.HardwareProfile`.
        config: the run's :class:`~pvfc.sim.SimulationConfig` (duration, log_every,
            convergence settings); the control period is the driver's.
        start: the last state read before torque control (its time starts the first dt).
        dry_run: read and compute only (open loop), never start torque control.
        progress: optional callback with the fraction done.
        prime: called right before ``start``, after the garbage collector's last pass (which
            walks every object and leaves the caches cold): :func:`pvfc.warmup.warm` at the
            posture, so that the first cycle is no slower than the steady ones.

    Returns:
        (Result, DriveRecord). ``result.message`` says why the run ended early; the record
        says whether a driver fault, a safety stop or a signal ended it.
    """
    T = float(driver.period)
    steps = max(int(round(config.duration / T)), 1)
    robot = controller.robot
    n, m = robot.n, robot.m
    every = config.log_every
    log = _Log(steps // every + 2, n, m)
    stats = _TorqueStats(n, start=steps // 2)
    compute = np.empty(steps)
    robot_dt = np.empty(steps)
    sent_rows = np.empty((steps, n))
    damping = np.broadcast_to(np.asarray(controller.Kv, dtype=float), (n,)).tolist()
    rec = DriveRecord(dry_run=dry_run)
    message, stopped = "", False
    first = profile.reset(start.q)
    k = 0
    gc_was_enabled = gc.isenabled()
    load0 = os.getloadavg()
    wall0 = time.perf_counter()
    perf = time.perf_counter
    with _Signals() as sig:
        gc.collect()
        gc.freeze()
        gc.disable()  # a gen-2 collection takes milliseconds: a lost cycle at 1 kHz
        try:
            prev = start
            if prime is not None:
                prime()
                profile.gravity(start.q)  # the profile's first command reads g(q) too
            s = driver.read() if dry_run else driver.start()
            t0 = s.time
            dt = s.time - prev.time
            if hasattr(law, "controller"):  # a SafetyLayer: the robot held itself before the
                dt = min(dt, T)  # first cycle; its watchdog must not read that as a gap
            while True:
                c0 = perf()
                if k == 0:  # the first command is the profile's, whatever the law says: it
                    sent, applied = profile.command(s.q, None, 0.0)  # goes out at once, and
                    if not dry_run:  # the law's first step follows within the same cycle
                        driver.send(sent)
                    c1 = perf()
                try:
                    out = law.step(s.q, dt)
                except PvfcError as exc:  # field undefined, singular: brake and finish
                    message = f"stopped at t = {s.time - t0:.6g} s: {exc}"
                    stopped = True
                    rec.stop_reason = str(exc)
                    if not dry_run and k > 0:
                        driver.send(sent_rows[k - 1])
                    break
                if getattr(law, "finished", False):
                    rec.stop_reason = f"safety layer: {law.reason}"
                    message = f"stopped at t = {s.time - t0:.6g} s by the safety layer: " \
                              f"{law.reason}"
                    stopped = True
                if k == 0:
                    rec.first_step = perf() - c1
                else:
                    sent, applied = profile.command(s.q, out.tau, s.time - t0)
                    if not dry_run:
                        driver.send(sent)
                    c1 = perf()
                compute[k] = c1 - c0
                robot_dt[k] = dt
                sent_rows[k] = sent
                out = out._replace(tau=np.array(applied))
                stats.add(k, out)
                if k % every == 0:
                    log.add(s.time - t0, s.q, s.dq, s.q, out)
                k += 1
                if stopped or k >= steps:
                    break
                if sig.got is not None:
                    which = "SIGTERM" if sig.got == signal.SIGTERM else "Ctrl-C"
                    message = f"interrupted ({which}) at t = {s.time - t0:.6g} s"
                    stopped = True
                    break
                if progress is not None and k % max(1, steps // 100) == 0:
                    progress(k / steps)
                new = driver.read() if dry_run else driver.cycle()
                dt = new.time - s.time
                s = new
                why = profile.watch(s.q, s.dq, dt, c1 - c0)
                if why:
                    rec.stop_reason = why
                    message = f"stopped at t = {s.time - t0:.6g} s by the hardware profile: {why}"
                    stopped = True
                    if dry_run:  # open loop: say what would have stopped it, go on reading
                        stopped = False
                        profile.reason = ""
                        rec.stop_reason = ""
                        message = ""
                        rec.would_stop = rec.would_stop or why
                    else:
                        sent, _ = profile.brake(s.q, s.dq, damping)
                        driver.send(sent)
                        rec.brake_cycles += 1
                        break
            if not dry_run:
                rec.brake_cycles += _brake(driver, profile, damping, s, T)
                driver.finish()
        except Exception as exc:  # the driver failed (libfranka): the robot stopped itself
            if isinstance(exc, KeyboardInterrupt):  # pragma: no cover - handlers catch it
                raise
            rec.fault = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
            message = f"the robot stopped the run after {k} cycles: {rec.fault}"
            stopped = True
        except KeyboardInterrupt:
            rec.fault = "interrupted inside a driver call"
            message = "interrupted (Ctrl-C) inside a driver call"
            stopped = True
            sig.got = sig.got or signal.SIGINT
        finally:
            if not dry_run:
                driver.stop()
            gc.unfreeze()
            if gc_was_enabled:
                gc.enable()
        rec.signal = sig.got
    rec.cycles = k
    rec.compute = compute[:k].copy()
    rec.robot_dt = robot_dt[:k].copy()
    rec.sent = sent_rows[:k].copy()
    stats.flush()
    wall = time.perf_counter() - wall0
    if log.k == 0:  # nothing ran (start failed): one sample at the start posture
        zero = np.zeros(n)
        out0 = law.controller.reset(start.q) if hasattr(law, "controller") else law.reset(start.q)
        log.add(0.0, start.q, zero, start.q, out0._replace(tau=np.array(first)))
        stats.add(0, out0)
        stats.flush()
    result = _finish(controller, driver, log, stats, wall, config, message, stopped=stopped)
    result.interrupted = rec.signal is not None
    result.realtime = realtime_block(rec, T, load0)
    return result, rec


def _brake(driver, profile, damping, s: DriverState, T: float) -> int:
    """Damp the motion (rate-limited) until the joints are slow or the brake time is over."""
    cycles = 0
    limit = int(profile.settings.brake_time / T)
    while cycles < limit:
        if max(abs(v) for v in s.dq.tolist()) < 0.02 and cycles > 0:
            break
        s = driver.cycle()
        sent, _ = profile.brake(s.q, s.dq, damping)
        driver.send(sent)
        cycles += 1
    return cycles


def realtime_block(rec: DriveRecord, T: float, load0) -> dict[str, Any]:
    """``summary["realtime"]`` of a driver run: robot-clock periods and the step's compute time."""
    dt = rec.robot_dt[1:] if rec.robot_dt.size > 1 else rec.robot_dt
    c = rec.compute
    med = float(np.median(c)) if c.size else math.nan
    late = int(np.count_nonzero(dt > 1.5 * T)) if dt.size else 0
    return {
        "control_period": T, "clock": "robot", "samples": int(rec.cycles),
        "ticks": int(rec.cycles), "cycles": int(rec.cycles),
        "late_cycles": late,
        "lost_cycles": int(np.sum(np.maximum(np.rint(dt[dt > 1.5 * T] / T) - 1, 1)))
        if late else 0,
        "overruns": int(np.count_nonzero(c > T)) if c.size else 0,
        "period_mean": float(np.mean(dt)) if dt.size else math.nan,
        "period_max": float(np.max(dt)) if dt.size else math.nan,
        "compute": _pct(c),
        "first_compute": float(c[0]) if c.size else math.nan,
        "first_step": float(rec.first_step),
        "first_to_median": float(c[0] / med) if c.size and med > 0 else math.nan,
        "interrupted": rec.signal is not None,
        "load_average": {"start": list(load0), "end": list(os.getloadavg())},
    }
