"""One warm-up of a controller before a paced loop: the wall-clock run and every driver use it.

A paced loop (``pvfc run --realtime``, :mod:`pvfc.sim.realtime`; a hardware driver before
libfranka's torque loop) must not pay one-time costs inside its first cycles: loading or
compiling the Numba kernels of the compiled step (:mod:`pvfc.kernels`), Numba's dispatch on the
first call with new argument types, the first calls into Pinocchio and the estimator, lazily
imported modules. At 1 kHz any of them is an overrun, and a first stall of more than
``safety.watchdog_stop`` periods stopped ``pvfc run --realtime`` at t = 0.033 s (issue 26).

:func:`warm` does all of that before the first paced cycle (``shared/DESIGN.md``, "A driver is a
plant you do not own": one warm-up serves the wall-clock loop and every driver) and leaves the
controller reset at the measured posture, ready for its first in-loop ``step``.
"""

from __future__ import annotations

import time

import numpy as np

#: steps taken by :func:`warm` after the first reset (the first call dispatches and may
#: compile; the next ones run the steady path, including the estimator's history)
WARM_CALLS = 3


def warm(controller, q, dt: float, qdot=None, calls: int = WARM_CALLS):
    """Compile every kernel, make the first calls, and leave ``controller`` reset at ``q``.

    The controller (a :class:`pvfc.controller.VelocityFieldController`, or anything with its
    ``reset(q0, qdot0)`` / ``step(q, dt, qdot)`` API such as a
    :class:`pvfc.safety.SafetyLayer`) is reset at ``q`` (this builds the compiled step, which
    loads its kernels from the cache or compiles them), stepped ``calls`` times at the same
    ``q`` with period ``dt``, and reset at ``q`` again: the state afterwards is exactly that of
    a fresh ``reset(q, qdot)`` (the warm-up's steps leave nothing behind), so the first step of
    the paced loop is the run's first sample.

    Args:
        controller: the law (or a layer around it) to warm.
        q: the measured joint positions the run starts from, shape (n,) [rad].
        dt: the control period T the loop will use [s] (> 0).
        qdot: the initial velocity estimate vartheta(0), shape (n,) [rad/s] (default 0, at
            rest); also given as the "measured" velocity to the ideal ``velocity`` reference.
        calls: steps between the two resets (>= 1).

    Returns:
        The :class:`pvfc.controller.StepOutput` of the final ``reset(q, qdot)``: the torque to
        hold until the first in-loop step [N m].

    Raises:
        PvfcError: (typed) the controller cannot start at ``q`` (what ``reset`` raises).
        ValueError: ``dt`` not finite and > 0, or ``calls`` < 1.
    """
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"warm: dt must be a finite period > 0 [s]; got {dt!r}")
    if int(calls) < 1:
        raise ValueError(f"warm: calls must be >= 1; got {calls!r}")
    q = np.array(q, dtype=float)
    qd = None if qdot is None else np.array(qdot, dtype=float)
    measured = np.zeros_like(q) if qd is None else qd
    controller.reset(q, qd)
    for _ in range(int(calls)):
        controller.step(q, float(dt), measured)
    return controller.reset(q, qd)


def timed_warm(controller, q, dt: float, qdot=None, calls: int = WARM_CALLS):
    """:func:`warm` and the wall-clock seconds it took: ``(StepOutput, seconds)``."""
    t0 = time.perf_counter()
    out = warm(controller, q, dt, qdot, calls)
    return out, time.perf_counter() - t0


__all__ = ["WARM_CALLS", "timed_warm", "warm"]
