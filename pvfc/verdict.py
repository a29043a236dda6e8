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

#: the longest moving-RMS window of the convergence time [s]; ``simulation.convergence_window:
#: auto`` (the default) takes min(DEFAULT_WINDOW, duration / 2) (:func:`window_for`)
DEFAULT_WINDOW = 0.5
#: the field-error threshold, as a fraction of the field's nominal speed
CONVERGENCE_FRACTION = 0.05
#: the threshold is at least this many times the encoder's floor of the field error
#: (:func:`encoder_floor`, a white-noise bound): on ``fields/circle.yaml`` at 2^12-2^16 counts
#: the field error's RMS was 0.20-0.25 x the bound (a slowly turning encoder's error is
#: correlated, not white), so half the bound leaves it a factor 2 of room
FLOOR_FACTOR = 0.5
#: contour distance at the end must be below this fraction of the field's size ...
CONTOUR_TOLERANCE_FRACTION = 0.1
#: ... and at least this [m]
CONTOUR_TOLERANCE_MIN = 1e-3
#: the verdict fails when the field is undefined at more than this fraction of the samples
UNDEFINED_LIMIT = 0.01
#: an applied torque counts as above the URDF's effort limit when |tau| > limit (1 + EFFORT_RTOL)
#: (a torque clipped to the limit by ``controller.torque_limit`` is at it, not above)
EFFORT_RTOL = 1e-9


def window_for(duration: float, window: float | None) -> float:
    """The moving-RMS window W of a run of ``duration`` [s]: ``window``, or auto when None.

    Auto: W = min(:data:`DEFAULT_WINDOW`, duration / 2), so a short run is judged over its last
    half. A given window must fit twice in the run (the convergence time lies in the first half
    and a full window follows it): a shorter run cannot be judged.

    Raises:
        ConfigError: ``window`` given and duration < 2 window; the message names the minimum.
    """
    if window is None:
        return min(DEFAULT_WINDOW, 0.5 * float(duration))
    if float(duration) < 2.0 * float(window) * (1.0 - 1e-12):
        from pvfc.exceptions import ConfigError

        raise ConfigError(
            f"simulation.duration: {duration:g} s is too short to judge convergence over "
            f"simulation.convergence_window = {window:g} s windows: the minimum is "
            f"{2.0 * float(window):g} s (the convergence time must fall in the first half and a "
            "full window follow it); lengthen the run, shorten the window, or set "
            "simulation.convergence_window: auto (min(0.5 s, duration / 2))"
        )
    return float(window)


def encoder_floor(mass: np.ndarray, jacobian: np.ndarray, kv: np.ndarray, period: float,
                  variance: np.ndarray) -> float:
    """The field error's floor set by the position sensor [m/s] (docs/verdict.md).

    The estimators difference positions: the measurement error (quantization Delta^2 / 12 and
    noise sigma^2, ``variance`` per joint [rad^2]) enters the estimate as a white noise of
    spectral density 2 var / T [(rad/s)^2 / Hz] (the difference of two readings over T). The
    joint loop (19) passes it to the true velocity through its linearised dynamics
    qdot' = -B qdot + B w, B = M^-1 K_v (tanh' = 1): the stationary covariance P of qdot solves
    the Lyapunov equation B P + P B^T = B S B^T with S = diag(2 var / T). The floor is the task
    velocity's RMS, sqrt(trace(J P J^T)). One joint: sqrt(var K_v / (M T)), independent of
    the estimator as long as its bandwidth is well above K_v / M (it is an upper bound
    otherwise).

    Args:
        mass: M(q), (n, n) [kg m^2].
        jacobian: J(q), (m, n) [m].
        kv: K_v per joint, (n,) [N m].
        period: control period T [s].
        variance: measurement variance per joint, (n,) [rad^2].

    Returns:
        The floor [m/s] (0 for an ideal sensor).
    """
    var = np.asarray(variance, dtype=float)
    if not np.any(var > 0):
        return 0.0
    from scipy.linalg import solve_continuous_lyapunov

    B = np.linalg.solve(np.asarray(mass, dtype=float), np.diag(np.asarray(kv, dtype=float)))
    S = np.diag(2.0 * var / float(period))
    P = solve_continuous_lyapunov(B, B @ S @ B.T)
    J = np.asarray(jacobian, dtype=float)
    tr = float(np.trace(J @ P @ J.T))
    return math.sqrt(tr) if tr > 0 and math.isfinite(tr) else 0.0


def threshold_for(nominal_speed: float, floor: float = 0.0, fraction: float | None = None
                  ) -> float:
    """The field-error threshold [m/s]: max(5 % of the nominal speed, FLOOR_FACTOR x floor).

    ``fraction``: the share of the nominal speed (default :data:`CONVERGENCE_FRACTION`; a
    :class:`pvfc.sim.loop.SimConfig` may set its own).
    """
    frac = CONVERGENCE_FRACTION if fraction is None else float(fraction)
    return max(frac * float(nominal_speed), FLOOR_FACTOR * float(floor))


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


def window_rms(t: np.ndarray, err: np.ndarray, window: float) -> tuple[np.ndarray, int]:
    """Moving RMS over windows of ``window`` seconds taken from the time stamps themselves.

    Entry i is the RMS of ``err`` over the samples with t_i <= t < t_i + W (half a median
    sample spacing short of t_i + W, so evenly spaced samples give windows of W / dt samples,
    as :func:`moving_rms`); the stamps may be unevenly spaced (a real-time run's late samples,
    a decimated log). Non-finite samples count as +inf.

    Returns:
        (rms (N,), last): windows starting at index <= ``last`` are full (they end inside the
        run, at most one sample spacing after its last stamp); -1 if none is.
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(err, dtype=float)
    n = t.size
    dt = float(np.median(np.diff(t))) if n > 1 else 1.0
    fin = np.isfinite(e)
    c = np.concatenate([[0.0], np.cumsum(np.where(fin, e * e, 0.0))])
    bad = np.concatenate([[0], np.cumsum(~fin)])
    lo = np.arange(n)
    hi = np.maximum(np.searchsorted(t, t + window - 0.5 * dt, side="left"), lo + 1)
    ms = np.maximum((c[hi] - c[lo]) / (hi - lo), 0.0)  # max: rounding of the cumulative sum
    ms[(bad[hi] - bad[lo]) > 0] = np.inf
    full = np.nonzero(t + window <= t[-1] + dt * (1.0 + 1e-9))[0] if n else np.array([], int)
    last = int(full[-1]) if full.size else (0 if n else -1)
    return np.sqrt(ms), last


def convergence_time(
    t: np.ndarray, err: np.ndarray, threshold: float, window: float = DEFAULT_WINDOW
) -> float | None:
    """The robust convergence time (module docstring) [s], or ``None`` if never.

    The windows are taken from the time stamps (:func:`window_rms`), so unevenly spaced
    samples are judged over the same W seconds.

    Args:
        t: sample times, shape (N,), increasing [s].
        err: field error at those times, shape (N,) [m/s].
        threshold: the field-error threshold [m/s].
        window: moving-RMS window [s].
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(err, dtype=float)
    if t.size == 0:
        return None
    rms, last_full = window_rms(t, e, window)
    below = rms < threshold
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
    """The ``converged`` flag (module docstring); ``duration``: the run's last time stamp [s]."""
    return (
        not diverged
        and conv_time is not None
        and conv_time <= 0.5 * duration
        and math.isfinite(final_distance)
        and final_distance <= tolerance
    )


def effort_excess(peak, limit, fraction, joints) -> list[dict[str, Any]]:
    """The joints whose applied torque went above their effort limit.

    Args:
        peak: max |tau_i| per joint [N m].
        limit: the URDF's effort limit per joint [N m] (None / inf: none).
        fraction: share of the control samples above the limit per joint.
        joints: joint names.

    Returns:
        One ``{"joint", "peak", "limit", "fraction"}`` per joint above its limit.
    """
    out = []
    for name, p, lim, f in zip(joints, peak, limit, fraction, strict=False):
        if lim is None or not math.isfinite(float(lim)) or p is None:
            continue
        if float(p) > float(lim) * (1.0 + EFFORT_RTOL) and float(f) > 0.0:
            out.append({"joint": name, "peak": float(p), "limit": float(lim),
                        "fraction": float(f)})
    return out


def _not_converged(summary: dict[str, Any]) -> str:
    nominal = float(summary.get("field", {}).get("nominal_speed", float("nan")))
    rms = summary.get("field_error_rms")
    ct = summary.get("convergence_time")
    end = summary.get("simulation", {}).get("simulated_time",
                                             summary.get("simulation", {}).get("duration"))
    dist = summary.get("contour_error_final")
    tol = summary.get("contour_tolerance")
    floor = float(summary.get("encoder_floor") or 0.0)
    threshold = summary.get("convergence_threshold")
    if threshold is None and nominal > 0:
        threshold = threshold_for(nominal, floor)
    parts = []
    if ct is None:
        what = f"{100 * CONVERGENCE_FRACTION:g} % of the nominal speed"
        if threshold is not None and floor > 0:
            what = (f"the threshold {threshold:.3g} m/s = max({100 * CONVERGENCE_FRACTION:g} % "
                    f"of {nominal:g} m/s, {FLOOR_FACTOR:g} x the encoder's floor "
                    f"{floor:.3g} m/s)")
        parts.append("the field error's moving RMS never stayed below " + what)
    elif end is not None and ct > 0.5 * end:
        parts.append(f"convergence time {ct:.3g} s > half the duration ({0.5 * end:g} s)")
    if dist is not None and tol is not None and not (dist <= tol):
        parts.append(f"final contour distance {1e3 * dist:.3g} mm > tolerance "
                     f"{1e3 * tol:.3g} mm")
    if rms is not None and nominal > 0:
        text = (f"field error RMS over the last half {rms:.3g} m/s = "
                f"{100 * rms / nominal:.3g} % of {nominal:g} m/s")
        if floor > 0:
            text += f" (the encoder's floor: {floor:.3g} m/s = {100 * floor / nominal:.3g} %)"
        parts.append(text)
    return "not converged: " + "; ".join(parts)


def verdict(summary: dict[str, Any]) -> dict[str, Any]:
    """``{"passed": bool, "reasons": [str, ...]}`` from a summary's metrics.

    One ``if`` per reason (docs/verdict.md lists them): the run diverged; it did not converge
    (with by how much, and the encoder's floor where it set the threshold); the field was
    undefined at more than :data:`UNDEFINED_LIMIT` of the samples; an applied torque went above
    the URDF's effort limit (joint, peak, limit, share of samples).
    """
    reasons: list[str] = []
    if summary.get("diverged"):
        reasons.append(f"diverged: {summary.get('message', '')}")
    elif not summary.get("converged", False):
        reasons.append(_not_converged(summary))
    samples = int(summary.get("simulation", {}).get("samples", 0))
    undefined = int(summary.get("undefined_samples", 0) or 0)
    if undefined > UNDEFINED_LIMIT * samples:
        reasons.append(
            f"the field is undefined at {undefined} of {samples} samples "
            f"({100.0 * undefined / max(samples, 1):.3g} %, limit {100 * UNDEFINED_LIMIT:g} %)"
        )
    over = summary.get("effort_exceeded") or []
    if over:
        reasons.append("torque above the URDF's effort limit: " + "; ".join(
            f"{o['joint']} peak {o['peak']:.4g} N m > limit {o['limit']:.4g} N m "
            f"({100 * o['fraction']:.3g} % of samples)" for o in over)
            + " (controller.torque_limit: effort clips the torque to the limits)")
    return {"passed": not reasons, "reasons": reasons}
