"""Did a run converge? The robust convergence time and the verdict of ``summary.json``.

**Convergence time** (``convergence_time`` [s]): the field error e(t) = ||v(y) - ydot|| is
taken on every control sample (sampled mode; the solver's output instants in continuous mode)
and smoothed as a moving RMS over windows of W seconds (``simulation.convergence_window``,
default W = :data:`DEFAULT_WINDOW`)::

    rms(t') = sqrt(mean of e^2 over the samples in [t', t' + W])

The convergence time is the first sample time t with e(t) below the threshold (5 % of the
field's nominal speed) after which every W-second stretch of the run, [t', t' + W] with
t <= t' <= end - W, has rms below it; ``None`` if there is none (or the run diverged). An
isolated sample above the threshold after t does not restart the clock: it lifts a window's
mean square by only k^2 / N (a sample of k x the threshold in a window of N samples; N = 500
at 1 kHz). W = 0.5 s: the steady error of the paper's arm at T = 1 ms with a 4096-count encoder
has a moving RMS of 0.89-0.95 x the threshold over 0.5 s windows but up to 1.1 x over 0.1 s
windows (quantization bursts), so shorter windows would call that run "never converged" while
its contour error RMS is 0.4 mm.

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
DEFAULT_WINDOW = 0.5
#: the field-error threshold, as a fraction of the field's nominal speed
CONVERGENCE_FRACTION = 0.05
#: contour distance at the end must be below this fraction of the field's size ...
CONTOUR_TOLERANCE_FRACTION = 0.1
#: ... and at least this [m]
CONTOUR_TOLERANCE_MIN = 1e-3


def moving_rms(err: np.ndarray, width: int) -> np.ndarray:
    """Leading moving RMS: entry i is the RMS of ``err`` over samples [i, i + width) (clipped).

    Non-finite samples (a field undefined there) count as +inf: a window holding one is above
    any threshold.

    Args:
        err: the samples, shape (N,).
        width: window length [samples], >= 1.

    Returns:
        Shape (N,); the last width - 1 entries are over the shorter windows up to the end.
    """
    e = np.asarray(err, dtype=float)
    n = e.size
    fin = np.isfinite(e)
    c = np.concatenate([[0.0], np.cumsum(np.where(fin, e * e, 0.0))])
    bad = np.concatenate([[0], np.cumsum(~fin)])
    lo = np.arange(n)
    hi = np.minimum(lo + max(int(width), 1), n)
    ms = np.maximum((c[hi] - c[lo]) / (hi - lo), 0.0)  # max: rounding of the cumulative sum
    ms[(bad[hi] - bad[lo]) > 0] = np.inf
    return np.sqrt(ms)


def convergence_time(
    t: np.ndarray, err: np.ndarray, threshold: float, window: float = DEFAULT_WINDOW
) -> float | None:
    """The robust convergence time (module docstring) [s], or ``None`` if never.

    Args:
        t: sample times, shape (N,), increasing, evenly spaced [s].
        err: field error at those times, shape (N,) [m/s].
        threshold: the field-error threshold [m/s].
        window: moving-RMS window [s].
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(err, dtype=float)
    n = t.size
    if n == 0:
        return None
    dt = float(t[1] - t[0]) if n > 1 else 1.0
    width = max(1, int(round(window / dt))) if dt > 0 else 1
    below = moving_rms(e, width) < threshold
    last_full = max(n - width, 0)  # windows starting later are inside the last full one
    # ok[i]: every full window starting in [i, last_full] is below; later starts lie inside the
    # last full window, and a convergence time leaves at least one full window after it
    ok = np.flip(np.logical_and.accumulate(np.flip(below[: last_full + 1])))
    cand = np.nonzero(ok & (e[: last_full + 1] < threshold))[0]
    return float(t[cand[0]]) if cand.size else None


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
