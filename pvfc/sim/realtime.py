"""The sampled loop paced by a clock: a control period that must be met, jitter and overruns.

``pvfc run --realtime`` (or ``simulation.realtime.enabled: true``). At every tick k (time
t0 + k T on the clock) the loop reads the sensor, calls the step, and the torque must be ready
before the next tick. The plant advances by the ticks that actually elapsed, under the torque
applied meanwhile (zero-order hold). A step that finishes after its deadline is an **overrun**:

* ``hold`` -- its torque applies from the first tick after it finished (the last torque stays
  applied until then);
* ``skip`` -- its torque is dropped (the last torque stays applied).

The next sample is taken at the first tick after the step finished; the step receives the time
since the previous sample it was given (a multiple of T after a late step: the estimators
integrate over the dt they are given -- the paper's filter and the dirty derivative take one
step of that length, the backward difference divides by it).

**Warm-up**: before the clock starts, :func:`pvfc.warmup.warm` (the same warm-up a hardware
driver does) compiles the kernels, makes the controller's first calls and resets it at q0, and
the plant advances one period once (its kernel's first call) and is reset: the first paced
cycles pay no one-time cost (issue 26: without it, the first cycles stalled past the watchdog).

Figures (``summary.json`` ``realtime``): achieved period (mean, max) [s], the step's compute
time from measurement to torque (p50, p99, max) [s], the wake-up jitter against the tick (p50,
p99, max) [s], the overrun count and the ticks lost; ``warmup`` [s], the warm-up's wall time.
The counts add up: every tick the plant advanced either brought a sample to the law or was
lost, ``ticks = samples + ticks_lost``, and
``ticks_lost = ticks_lost_overrun + ticks_lost_wakeup + ticks_lost_stop`` (ticks that passed
while a step computed past its deadline; ticks the loop slept through, waking up late; the
ticks of the last cycle when the run stopped before its sample reached the law). ``overruns``
counts the late steps, ``late_wakeups`` the late wake-ups. Figures measured on a shared machine
depend on its load: ``load_average`` is recorded with them.

The wall-clock duration is bounded (``simulation.realtime.max_duration``); Ctrl-C ends the run
cleanly: the result is kept (``interrupted`` True) and ``pvfc run`` writes the outputs and exits
130. Tests use :class:`FakeClock`; only benchmarks spin on :class:`WallClock`.
"""

from __future__ import annotations

import gc
import math
import os
import time
from dataclasses import dataclass
from typing import Literal

import numpy as np

from pvfc.exceptions import ConfigError, PvfcError
from pvfc.sim.record import (
    _finish,
    _Log,
    _TorqueStats,
    effort_limits,
    interrupt_message,
    safety_message,
    speed_message,
    state_speed,
    stop_message,
)


class WallClock:
    """``time.perf_counter`` with a sleep that spins the last ``spin`` seconds (sub-ms wake-up).

    The default spin, 2 ms, busy-waits the whole period at 1 kHz and above, as a robot's control
    loop does on its own core: an OS sleep wakes up tens to hundreds of microseconds late, and
    on this machine it turned 1 overrun in 10 s into 6-7 (``bench_realtime.py``). Pass a smaller
    ``spin`` [s] to sleep first and spin only the rest, at the cost of that wake-up jitter.
    """

    def __init__(self, spin: float = 2e-3) -> None:
        self.spin = float(spin)

    def now(self) -> float:
        """Seconds on a monotonic clock."""
        return time.perf_counter()

    def sleep_until(self, t: float) -> None:
        """Return at (or just after) clock time t [s]."""
        rest = t - time.perf_counter() - self.spin
        if rest > 0:
            time.sleep(rest)
        while time.perf_counter() < t:
            pass


class FakeClock:
    """A clock that moves only when told: sleeping jumps to the target, work costs ``cost`` s.

    Args:
        cost: seconds each :meth:`charge` call adds (the step's compute time), default 0.
    """

    def __init__(self, cost: float = 0.0) -> None:
        self.t = 0.0
        self.cost = float(cost)

    def now(self) -> float:
        """The fake time [s]."""
        return self.t

    def sleep_until(self, t: float) -> None:
        """Jump to t if it is ahead."""
        self.t = max(self.t, t)

    def advance(self, dt: float) -> None:
        """Let dt [s] pass (e.g. inside an injected slow step)."""
        self.t += dt


@dataclass(frozen=True)
class RealtimeOptions:
    """How a real-time run is paced.

    Attributes:
        policy: ``hold`` or ``skip`` (what happens to a late torque).
        max_duration: wall-clock bound of the run [s].
        clock: the clock (default :class:`WallClock`).
    """

    policy: Literal["hold", "skip"] = "hold"
    max_duration: float = 60.0
    clock: object = None


def _pct(x: list[float]) -> dict[str, float]:
    if not x:
        return {"p50": math.nan, "p99": math.nan, "max": math.nan}
    a = np.asarray(x)
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}


def run_realtime(controller, plant, q0, qdot0, config, sensor, safety, options, progress=None):
    """The sampled loop of :func:`pvfc.sim.simulate` paced by ``options.clock``.

    Returns:
        The :class:`~pvfc.result.Result` with ``result.realtime`` filled (see the module
        docstring); ``message`` says why it stopped early (Ctrl-C, the wall-clock bound, the
        safety layer, divergence).
    """
    if options.policy not in ("hold", "skip"):
        raise ConfigError(f"simulation.realtime.policy: unknown {options.policy!r}; valid: "
                          "'hold', 'skip'")
    clock = options.clock or WallClock()
    T = config.control_period
    steps = int(round(config.duration / T))
    n = plant.n
    log = _Log(steps // config.log_every + 2, n, controller.robot.m)
    stats = _TorqueStats(n, start=steps // 2, limit=effort_limits(controller))
    law = controller if safety is None else safety
    vmax = config.max_joint_speed
    sensor.reset()
    q, qd = q0, qdot0
    # the warm-up (pvfc.warmup, shared with the drivers): kernels compiled, first calls made,
    # the law (and the safety layer around it) reset at q0 again; the plant's first period
    # likewise, then the plant is reset
    from pvfc.warmup import timed_warm

    try:
        z = sensor.read(q)
        # vartheta(0) = 0 unless the estimator is the ideal reference that measures qdot
        out, warm_s = timed_warm(law, z, T,
                                 qdot0 if controller.estimator.needs_velocity else None)
    except PvfcError as exc:
        raise ConfigError(f"the controller cannot start at robot.q0 = {q0.tolist()}: {exc}") \
            from exc
    plant.reset(q, qd, T, config.substeps)
    plant.advance(out.tau, 1)
    plant.reset(q, qd, T, config.substeps)
    log.add(0.0, q, qd, z, out)
    stats.add(0, out)
    applied = out.tau
    compute, jitter, periods = [], [], []
    overruns = lost = lost_wakeup = late_wakeups = 0
    overrun_at: list[float] = []  # the first overruns' times [s], for diagnosis
    message, stopped, interrupted = "", False, False
    # the cyclic garbage collector is paused while the clock runs (a gen-2 collection takes
    # milliseconds: an overrun at 1 kHz); reference counting still frees each step's arrays,
    # which hold no cycles. Objects made before the loop are frozen out of later collections.
    gc_was_enabled = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()  # before the clock starts: a collection takes milliseconds
    load0 = os.getloadavg()
    t0 = clock.now()
    wall0 = time.perf_counter()
    tick = 0  # plant ticks done
    last_sample_tick, last_meas = 0, t0
    k = 0  # samples given to the step
    try:
        while tick < steps:
            clock.sleep_until(t0 + (tick + 1) * T)
            now = clock.now()
            due = min(max(int((now - t0) / T) - tick, 1), steps - tick)
            q, qd = plant.advance(applied, due)
            tick += due
            if due > 1:  # woke up late: the ticks slept through bring no sample
                late_wakeups += 1
                lost_wakeup += due - 1
            jitter.append(now - (t0 + tick * T))
            speed = state_speed(q, qd)
            if not speed <= vmax:
                message = speed_message(tick * T, speed, vmax)
                break
            z = sensor.read(q)
            t_meas = clock.now()
            periods.append(t_meas - last_meas)
            last_meas = t_meas
            try:
                new = law.step(z, (tick - last_sample_tick) * T, qd)
            except PvfcError as exc:
                message = stop_message(tick * T, exc)
                break
            last_sample_tick = tick
            k += 1
            done = clock.now()
            compute.append(done - t_meas)
            late = int((done - t0) / T) - tick  # ticks that passed while computing
            if late >= 1:
                overruns += 1
                if len(overrun_at) < 10:
                    overrun_at.append(tick * T)
                late = min(late, steps - tick)
                q, qd = plant.advance(applied, late)  # the old torque meanwhile
                tick += late
                lost += late
                if options.policy == "hold":
                    applied = new.tau
            else:
                applied = new.tau
            out = new._replace(tau=applied)
            stats.add(k, out)
            if k % config.log_every == 0:
                log.add(tick * T, q, qd, z, out)
            if safety is not None and safety.finished:
                message = safety_message(tick * T, safety.reason)
                stopped = True
                break
            if time.perf_counter() - wall0 > options.max_duration:
                message = stop_message(tick * T, "simulation.realtime.max_duration = "
                                       f"{options.max_duration:g} s of wall-clock time reached")
                stopped = True
                break
            if progress is not None and k % max(1, steps // 100) == 0:
                progress(tick / steps)
    except KeyboardInterrupt:
        message = interrupt_message(tick * T)
        stopped = interrupted = True
    finally:
        gc.unfreeze()
        if gc_was_enabled:
            gc.enable()
    stats.flush()
    wall = time.perf_counter() - wall0
    result = _finish(controller, plant, log, stats, wall, config, message, stopped=stopped,
                     sensor=sensor)
    result.loop_started = wall0
    # the ticks of a last cycle that advanced the plant but gave no sample to the law
    lost_stop = tick - k - lost - lost_wakeup
    result.realtime = {
        "control_period": T, "policy": options.policy, "samples": k, "ticks": tick,
        "overruns": overruns, "ticks_lost": tick - k, "ticks_lost_overrun": lost,
        "ticks_lost_wakeup": lost_wakeup, "ticks_lost_stop": lost_stop,
        "late_wakeups": late_wakeups, "warmup": warm_s, "overrun_times": overrun_at,
        "period_mean": float(np.mean(periods)) if periods else math.nan,
        "period_max": float(np.max(periods)) if periods else math.nan,
        "compute": _pct(compute), "jitter": _pct(jitter), "interrupted": interrupted,
        "load_average": {"start": list(load0), "end": list(os.getloadavg())},
        "clock": type(clock).__name__,
    }
    if safety is not None:
        result.safety = {"counts": safety.counts, "finished": safety.finished,
                         "reason": safety.reason}
    return result
