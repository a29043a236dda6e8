"""Did a run converge? The robust convergence time and the verdict of ``summary.json``.

**Convergence time** (``convergence_time`` [s]): the field error e(t) = ||v(y) - ydot|| is
taken on every control sample (sampled mode; the solver's output instants in continuous mode)
and smoothed as a moving RMS over a window of ``window`` seconds (``simulation.
convergence_window``, default :data:`DEFAULT_WINDOW` = 0.1 s)::

    rms(t) = sqrt(mean of e^2 over the samples in [t, t + window])

The convergence time is the first window start t after which every window that lies inside the
run has rms < ``fraction`` x the field's nominal speed (5 %); ``None`` if the last window is
above (or the run diverged). An isolated sample above the threshold therefore moves it only if
it lifts a whole window's RMS above it: one sample of e = k x threshold in a window of N
samples adds k^2 / N to the window's mean square (N = 100 at 1 kHz).

**Converged** (``converged``): the run did not diverge, the convergence time exists and is at
most half the duration, and at the end the task is on the curve: the distance to the desired
curve (for a point attractor: to the target), averaged over the last window, is below
:data:`CONTOUR_TOLERANCE_FRACTION` x the field's size (its radius, largest semi-axis, or the
attractor's linear-zone radius), at least :data:`CONTOUR_TOLERANCE_MIN`. A field error near zero
at a spurious equilibrium (the arm stuck against a joint limit or a singularity, off the curve)
is not convergence.

**Verdict** (``summary["verdict"] = {"passed": bool, "reasons": [...]}``, ``shared/DESIGN.md``):
``pvfc run`` exits 3 when a run that did not diverge failed it; the reasons say why and by how
much.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: moving-RMS window of the convergence time [s]
DEFAULT_WINDOW = 0.1
#: the field-error threshold, as a fraction of the field's nominal speed
CONVERGENCE_FRACTION = 0.05
#: contour distance at the end must be below this fraction of the field's size ...
CONTOUR_TOLERANCE_FRACTION = 0.1
#: ... and at least this [m]
CONTOUR_TOLERANCE_MIN = 1e-3


def moving_rms(err: np.ndarray, width: int) -> np.ndarray:
    """RMS of ``err`` over every window of ``width`` consecutive samples, shape (N - width + 1,).

    Non-finite samples (a field undefined there) count as +inf: a window holding one is above
    any threshold. ``width`` is clipped to [1, N].
    """
    e = np.asarray(err, dtype=float)
    e2 = np.where(np.isfinite(e), e * e, np.inf)
    n = e2.size
    width = max(1, min(int(width), n))
    bad = np.concatenate([[0], np.cumsum(~np.isfinite(e2))])
    c = np.concatenate([[0.0], np.cumsum(np.where(np.isfinite(e2), e2, 0.0))])
    ms = (c[width:] - c[:-width]) / width
    ms = np.maximum(ms, 0.0)  # rounding of the cumulative sum
    ms[(bad[width:] - bad[:-width]) > 0] = np.inf
    return np.sqrt(ms)


def convergence_time(
    t: np.ndarray, err: np.ndarray, threshold: float, window: float = DEFAULT_WINDOW
) -> float | None:
    """The robust convergence time (module docstring) [s], or ``None`` if never.

    Args:
        t: sample times, shape (N,), increasing, evenly spaced [s].
        err: field error at those times, shape (N,) [m/s].
        threshold: the field-error threshold [m/s].
        window: moving-RMS window [s] (at least one sample).
    """
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return None
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    width = max(1, int(round(window / dt)) + 1) if dt > 0 else 1
    rms = moving_rms(err, width)
    above = np.nonzero(~(rms < threshold))[0]
    if above.size == 0:
        return float(t[0])
    last = int(above[-1])
    if last + 1 >= rms.size:
        return None
    return float(t[last + 1])


def contour_tolerance(field) -> float:
    """The end-of-run contour distance below which the task counts as on its curve [m]."""
    return max(CONTOUR_TOLERANCE_FRACTION * float(field.size), CONTOUR_TOLERANCE_MIN)


def is_converged(diverged: bool, conv_time: float | None, duration: float,
                 final_distance: float, tolerance: float) -> bool:
    """The ``converged`` flag (module docstring)."""
    return (
        not diverged
        and conv_time is not None
        and conv_time <= 0.5 * duration
        and math.isfinite(final_distance)
        and final_distance <= tolerance
    )


def verdict(summary: dict[str, Any]) -> dict[str, Any]:
    """``{"passed": bool, "reasons": [str, ...]}`` from a summary's metrics.

    Reasons so far: the run diverged; it did not converge (with by how much).
    """
    reasons: list[str] = []
    if summary.get("diverged"):
        reasons.append(f"diverged: {summary.get('message', '')}")
    elif not summary.get("converged", False):
        nominal = float(summary.get("field", {}).get("nominal_speed", float("nan")))
        rms = summary.get("field_error_rms")
        ct = summary.get("convergence_time")
        dur = summary.get("simulation", {}).get("duration")
        dist = summary.get("contour_error_final")
        tol = summary.get("contour_tolerance")
        parts = []
        if ct is None:
            parts.append("the field error's moving RMS never stayed below "
                         f"{100 * CONVERGENCE_FRACTION:g} % of the nominal speed")
        elif dur is not None and ct > 0.5 * dur:
            parts.append(f"convergence time {ct:.3g} s > half the duration ({0.5 * dur:g} s)")
        if dist is not None and tol is not None and not (dist <= tol):
            parts.append(f"final contour distance {1e3 * dist:.3g} mm > tolerance "
                         f"{1e3 * tol:.3g} mm")
        if rms is not None and nominal > 0:
            parts.append(f"field error RMS over the last half {rms:.3g} m/s = "
                         f"{100 * rms / nominal:.3g} % of {nominal:g} m/s")
        reasons.append("not converged: " + "; ".join(parts))
    return {"passed": not reasons, "reasons": reasons}
