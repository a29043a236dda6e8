"""One warm-up of a controller before a paced loop (the wall-clock run and every driver).

A paced loop must not pay one-time costs in its first cycles: compiling or loading the Numba
kernels of the compiled step, the first calls into Pinocchio and the estimator. :func:`warm`
does them before the first cycle and leaves the controller reset at the measured posture.
"""

from __future__ import annotations

import numpy as np

#: steps taken between the two resets
WARM_CALLS = 3


def warm(controller, q, dt: float, qdot=None, calls: int = WARM_CALLS):
    """Compile every kernel, make the first calls, and leave ``controller`` reset at ``q``.

    Args:
        controller: the law (or a :class:`pvfc.safety.SafetyLayer` around it).
        q: the measured joint positions the run starts from (n,) [rad].
        dt: the control period [s] (> 0).
        qdot: the initial velocity estimate (n,) [rad/s] (default 0, at rest).
        calls: steps between the two resets (>= 1).

    Returns:
        The :class:`pvfc.controller.StepOutput` of the final ``reset(q, qdot)``.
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


__all__ = ["WARM_CALLS", "warm"]
