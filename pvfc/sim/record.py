"""What a run records: the sample log, the running torque figures, the result and its metrics.

The closed loops (:mod:`pvfc.sim.loop`, :mod:`pvfc.sim.realtime`) and the fused period
(:mod:`pvfc.kernels.period`) fill a :class:`_Log` (one row per kept sample) and a
:class:`_TorqueStats` (every sample); :func:`_finish` turns them into the
:class:`~pvfc.result.Result` with its :class:`~pvfc.result.Metrics` (:func:`compute_metrics`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pvfc import verdict
from pvfc.exceptions import ConfigError, PvfcError
from pvfc.result import Metrics, Result

#: largest time-series memory a run may allocate [bytes]
LOG_MEMORY_LIMIT = 4 * 2**30


def check_log_size(size: int, n: int, m: int) -> None:
    """Refuse a time-series log of ``size`` samples (n joints, m task coordinates) over the limit.

    Raises:
        ConfigError: more than :data:`LOG_MEMORY_LIMIT` bytes; the message names the keys.
    """
    # the series kept here plus those _finish derives (y, ydot, v, distance, p_world)
    need = size * 8 * (3 + 6 * n + m + (12 + 2 * m + 4) + 3)
    if need > LOG_MEMORY_LIMIT:
        raise ConfigError(
            f"the run would log {size} samples ({need / 2**30:.1f} GiB of time series, "
            f"limit {LOG_MEMORY_LIMIT / 2**30:.0f} GiB): raise output.log_every, or shorten "
            "simulation.duration / lengthen simulation.control_period"
        )


class _Log:
    """Preallocated storage for the raw series of a run: one row per sample.

    Row layout (the fused period :mod:`pvfc.kernels.period` writes the same rows):
    ``t | q (n) | qdot (n) | q_meas (n) | omega_d (n) | xi (n) | tau (n) | v (m) | saturated |
    scale`` (the last two: the fused period's per-sample flags); the series are column views
    of the block. ``v`` keeps the field velocity the controller
    computed at the measured positions: where the measurement equals the true state (ideal
    sensor, continuous mode) it is v(h(q)) and :func:`_finish` need not evaluate the field again.
    """

    def __init__(self, size: int, n: int, m: int) -> None:
        check_log_size(size, n, m)
        self.block = b = np.empty((size, 3 + 6 * n + m))
        self.t = b[:, 0]
        self.q, self.qd, self.q_meas, self.omega_d, self.xi, self.tau = (
            b[:, 1 + i * n : 1 + (i + 1) * n] for i in range(6))
        self.v = b[:, 1 + 6 * n : 1 + 6 * n + m]
        self.k = 0

    def add(self, t, q, qd, q_meas, out) -> None:
        k = self.k
        self.t[k] = t
        self.q[k] = q
        self.qd[k] = qd
        self.q_meas[k] = q_meas
        self.omega_d[k] = out.omega_d
        self.xi[k] = out.xi
        self.tau[k] = out.tau
        self.v[k] = out.v
        self.k = k + 1


class _ErrorTrace:
    """The field error ||v(h(q)) - J(q) qdot|| of every control sample (decimated logs only).

    With ``log_every`` = 1 the log holds every sample and the metrics read it there.
    """

    def __init__(self, controller, size: int) -> None:
        self.ws = controller.robot.workspace()
        self.field = controller.field
        self.e = np.empty(size)
        self.k = 0

    def add(self, q: np.ndarray, qd: np.ndarray) -> None:
        y, J = self.ws.kinematics(q)
        try:
            d = self.field.velocity(y) - J @ qd
            self.e[self.k] = math.sqrt(float(d @ d))
        except PvfcError:
            self.e[self.k] = math.nan
        self.k += 1

    def series(self, T: float) -> tuple[np.ndarray, np.ndarray]:
        """(t, error) of the samples recorded, shapes (k,)."""
        return np.arange(self.k) * T, self.e[: self.k].copy()


class _TorqueStats:
    """Running torque figures over every control sample (not only the logged ones).

    Samples arrive in order (k = 0, 1, 2, ...); they are buffered in a fixed block and reduced
    a block at a time with vectorised NumPy (one row copy per sample instead of ~6 small-array
    operations): memory stays bounded however long the run. Call :meth:`flush` at the end.
    """

    BLOCK = 1024

    def __init__(self, n: int, start: int, limit: np.ndarray | None = None) -> None:
        self.peak = np.zeros(n)
        #: |tau_i| above this counts as over the effort limit (inf: no limit)
        self.limit = (np.full(n, np.inf) if limit is None
                      else np.asarray(limit, dtype=float) * (1.0 + verdict.EFFORT_RTOL))
        self.over = np.zeros(n, dtype=np.int64)
        self.start = start
        self.prev: np.ndarray | None = None
        self.s1 = np.zeros(n)
        self.s2 = np.zeros(n)
        self.count = 0
        self.saturated = 0
        self.scaled = 0
        self.samples = 0
        self.errors: tuple[np.ndarray, np.ndarray] | None = None
        self._buf = np.empty((self.BLOCK, n))
        self._i = 0
        self._k0 = 0  # sample index of the block's first row

    def add(self, k: int, out) -> None:
        """Record the torque of control sample k (consecutive k from 0)."""
        i = self._i
        self._buf[i] = out.tau
        self.samples += 1
        if out.saturated:
            self.saturated += 1
        if getattr(out, "velocity_scale", 1.0) < 1.0:
            self.scaled += 1
        self._i = i + 1
        if i + 1 == self.BLOCK:
            self.flush()

    def add_rows(self, tau: np.ndarray, saturated: np.ndarray, scale: np.ndarray) -> None:
        """Record consecutive samples at once (the same figures as :meth:`add` row by row).

        Args:
            tau: torques (k, n) [N m].
            saturated: saturation flags (k,) (0 / 1).
            scale: velocity scales (k,) (< 1: the velocity limit acted).
        """
        count = tau.shape[0]
        self.samples += count
        self.saturated += int(np.count_nonzero(saturated))
        self.scaled += int(np.count_nonzero(scale < 1.0))
        i0 = 0
        while i0 < count:
            take = min(self.BLOCK - self._i, count - i0)
            self._buf[self._i : self._i + take] = tau[i0 : i0 + take]
            self._i += take
            i0 += take
            if self._i == self.BLOCK:
                self.flush()

    def flush(self) -> None:
        """Reduce the buffered block into the running figures."""
        i = self._i
        if i == 0:
            return
        blk = self._buf[:i]
        mag = np.abs(blk)
        np.maximum(self.peak, mag.max(axis=0), out=self.peak)
        self.over += np.count_nonzero(mag > self.limit, axis=0)
        j = max(self.start - self._k0, 0)  # first row with k >= start
        if j < i:
            seg = blk[j:] if self.prev is None else np.vstack([self.prev, blk[j:]])
            d = np.diff(seg, axis=0)
            self.s1 += d.sum(axis=0)
            self.s2 += (d * d).sum(axis=0)
            self.count += d.shape[0]
            self.prev = blk[i - 1].copy()
        self._k0 += i
        self._i = 0

    def chatter(self) -> np.ndarray:
        """Standard deviation of the sample-to-sample torque change over the last half [N m]."""
        if self.count < 2:
            return np.zeros_like(self.s1)
        mean = self.s1 / self.count
        return np.sqrt(np.maximum(self.s2 / self.count - mean * mean, 0.0))


def effort_limits(controller) -> np.ndarray:
    """The controller's robot's effort limits (n,) [N m] (inf where none): the verdict's."""
    lim = getattr(controller.robot, "effort_limit", None)
    n = controller.robot.n
    if lim is None:
        return np.full(n, np.inf)
    lim = np.asarray(lim, dtype=float).reshape(-1)
    return np.where(np.isfinite(lim) & (lim > 0), lim, np.inf) if lim.size == n \
        else np.full(n, np.inf)


def sensor_floor(controller, sensor, q: np.ndarray, period: float) -> float:
    """The encoder's floor of the field error at posture q [m/s].

    :func:`pvfc.verdict.encoder_floor` with the sensor's resolution and noise; 0 for an ideal
    sensor or the ``velocity`` reference (which measures qdot).
    """
    if sensor is None or getattr(controller.estimator, "needs_velocity", False):
        return 0.0
    n = controller.robot.n
    var = np.broadcast_to(np.asarray(getattr(sensor, "noise_std", 0.0), float), (n,)) ** 2
    res = getattr(sensor, "resolution", None)
    if res is not None:
        var = var + np.broadcast_to(np.asarray(res, float), (n,)) ** 2 / 12.0
    if not np.any(var > 0) or not np.all(np.isfinite(q)):
        return 0.0
    robot = controller.robot
    try:
        M, J = robot.mass(q), robot.jacobian(q)
        return verdict.encoder_floor(M, J, np.broadcast_to(controller.Kv, (n,)), period, var)
    except (PvfcError, np.linalg.LinAlgError, ValueError):
        return 0.0


def _finish(controller, plant, log: _Log, stats: _TorqueStats, wall, config, message,
            stopped: bool = False, sensor=None) -> Result:
    robot = controller.robot
    field = controller.field
    N = log.k
    sl = slice(0, N)
    t, q, qd = log.t[sl].copy(), log.q[sl].copy(), log.qd[sl].copy()
    m, ny = robot.m, robot.ny
    y = np.empty((N, ny))
    ydot = np.empty((N, m))
    v = log.v[sl].copy()
    dist = np.empty(N)
    p_world = np.empty((N, 3))
    # where the controller measured the true state, its v(y) is the field velocity at y(q)
    known = np.all(log.q_meas[sl] == q, axis=1).tolist() if N else []
    # one unchecked workspace pass per logged sample (the states are the simulation's own,
    # finite by construction) instead of four validated Robot calls
    ws = robot.workspace()
    velocity, distance = field.velocity, field.distance
    for i in range(N):
        yi, J = ws.kinematics(q[i])
        y[i] = yi
        ydot[i] = J @ qd[i]
        p_world[i] = ws.ee_position()
        yi = y[i]
        try:
            if not known[i]:
                v[i] = velocity(yi)
            dist[i] = distance(yi)
        except PvfcError:
            v[i] = np.nan
            dist[i] = np.nan
    result = Result(
        t=t, q=q, qd=qd, q_meas=log.q_meas[sl].copy(), y=y, ydot=ydot, v=v,
        omega_d=log.omega_d[sl].copy(), xi=log.xi[sl].copy(), tau=log.tau[sl].copy(),
        distance=dist, p_world=p_world, robot=robot.name, joint_names=tuple(robot.joint_names),
        task_axes=tuple(robot.task.axes), field_type=getattr(field, "type_name", ""),
        diverged=bool(message) and not stopped, message=message,
        joint_units=tuple(getattr(robot, "joint_units", ())),
    )
    floor = sensor_floor(controller, sensor, q[-1], config.control_period) if N else 0.0
    result.effort_limit = stats.limit / (1.0 + verdict.EFFORT_RTOL)
    result.metrics = compute_metrics(result, robot, field, stats, wall, config, floor)
    return result


def _nan_rms(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def _nan_mean(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.mean(x)) if x.size else float("nan")


def _nan_max(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.max(x)) if x.size else float("nan")


def compute_metrics(result: Result, robot, field, stats, wall: float, config,
                    floor: float = 0.0) -> Metrics:
    """The summary figures of a run (see :class:`pvfc.result.Metrics` for their definitions).

    ``floor``: the encoder's floor of the field error [m/s] (:func:`sensor_floor`).
    """
    t = result.t
    err = result.field_error
    if t.size == 0:
        raise ConfigError("the run produced no sample")
    half = t >= 0.5 * t[-1]
    threshold = verdict.threshold_for(field.nominal_speed, floor, config.convergence_fraction)
    window = config.window
    te, ee = (t, err) if stats.errors is None else stats.errors
    conv = None if result.diverged else verdict.convergence_time(te, ee, threshold, window)
    last = t >= t[-1] - window
    final = _nan_mean(result.distance[last]) if np.any(np.isfinite(result.distance[last])) \
        else float("nan")
    tol = verdict.contour_tolerance(field)
    converged = verdict.is_converged(result.diverged, conv, float(t[-1]), final, tol)
    limit = stats.limit / (1.0 + verdict.EFFORT_RTOL)
    over_frac = (stats.over / max(stats.samples, 1)).tolist()
    names = list(robot.joint_names)
    exceeded = verdict.effort_excess(stats.peak.tolist(), limit.tolist(), over_frac, names)
    lo, hi = np.asarray(robot.position_lower), np.asarray(robot.position_upper)
    out = np.any((result.q < lo - 1e-9) | (result.q > hi + 1e-9), axis=0)
    names = [robot.joint_names[i] for i in np.nonzero(out)[0]]
    sim_time = float(t[-1])
    vel_rms, vel_lag = velocity_estimate_figures(t, result.omega_d - result.xi, result.qd)
    return Metrics(
        field_error_rms=_nan_rms(err[half]),
        field_error_max=_nan_max(err[half]),
        field_error_initial=float(err[0]),
        contour_error_rms=_nan_rms(result.distance[half]),
        contour_error_max=_nan_max(result.distance[half]),
        convergence_time=conv,
        torque_peak=stats.peak.tolist(),
        torque_chatter=stats.chatter().tolist(),
        joint_drift=np.max(np.abs(result.q - result.q[0]), axis=0).tolist(),
        joint_limits_violated=names,
        saturated_fraction=stats.saturated / max(stats.samples, 1),
        velocity_scaled_fraction=stats.scaled / max(stats.samples, 1),
        converged=converged,
        contour_error_final=final,
        contour_tolerance=tol,
        convergence_window=float(window),
        convergence_threshold=float(threshold),
        encoder_floor=float(floor),
        effort_limit=[float(x) if math.isfinite(x) else None for x in limit.tolist()],
        effort_exceeded_fraction=over_frac,
        effort_exceeded=exceeded,
        wall_time=float(wall),
        real_time_factor=float(sim_time / wall) if wall > 0 else float("inf"),
        diverged=bool(result.diverged),
        undefined_samples=int(np.count_nonzero(~(np.isfinite(err) & np.isfinite(result.distance)))),
        velocity_error_rms=vel_rms,
        velocity_lag=vel_lag,
    )


#: the largest lag :func:`velocity_estimate_figures` looks for [s]
MAX_LAG = 0.05


def velocity_estimate_figures(t: np.ndarray, theta: np.ndarray, qd: np.ndarray
                              ) -> tuple[float, float | None]:
    """Velocity estimation error RMS and lag over the last half of a run.

    Args:
        t: logged times, (N,) [s] (uniformly spaced).
        theta: the estimator's velocity estimate vartheta = omega_d - xi, (N, n) [rad/s].
        qd: the true joint velocity, (N, n) [rad/s].

    Returns:
        (RMS of ||vartheta - qdot|| [rad/s], lag [s]): the lag is the shift s (within
        +-min(MAX_LAG, a quarter of the half)) maximising the normalised cross-correlation
        of vartheta(t) with qdot(t - s) over a fixed inner window (the correlation
        coefficient of the mean-removed signals, all joints together: exactly 1 at the delay
        of a delayed copy), refined between samples by a parabola through the peak; positive
        when the estimate lags. ``None`` for the lag when the estimate does not vary.
    """
    half = t >= 0.5 * t[-1]
    a, b = theta[half], qd[half]
    ok = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1)
    if not np.all(ok):
        return float("nan"), None
    err = np.linalg.norm(a - b, axis=1)
    rms = float(np.sqrt(np.mean(err * err))) if err.size else float("nan")
    N = a.shape[0]
    if N < 8:
        return rms, None
    dt = float(t[half][1] - t[half][0])
    S = max(1, min(N // 4, int(round(MAX_LAG / dt)) if dt > 0 else 1))
    x = a[S:N - S] - a[S:N - S].mean(axis=0)  # the estimate over a fixed inner window
    xx = float(np.sum(x * x))
    if not xx > 0.0:
        return rms, None
    shifts = np.arange(-S, S + 1)
    corr = np.full(shifts.size, -np.inf)
    for i, s in enumerate(shifts):
        y = b[S - s:N - S - s]
        y = y - y.mean(axis=0)
        yy = float(np.sum(y * y))
        if yy > 0.0:
            corr[i] = float(np.sum(x * y)) / math.sqrt(xx * yy)
    if not np.any(np.isfinite(corr)):
        return rms, None
    k = int(np.argmax(corr))
    shift = float(shifts[k])
    if 0 < k < corr.size - 1:
        c0, c1, c2 = corr[k - 1], corr[k], corr[k + 1]
        den = c0 - 2.0 * c1 + c2
        if math.isfinite(c0 + c2) and den < 0.0:
            shift += 0.5 * (c0 - c2) / den
    return rms, float(shift * dt)


# -- why a run ended early: one wording for every loop (offline, fused, real time) ---------------
def state_speed(q: np.ndarray, qd: np.ndarray) -> float:
    """max_i |qdot_i| [rad/s] of a state, or nan where q or qdot is not finite.

    NaN/inf anywhere makes the sum non-finite (cheaper than ``np.isfinite`` on small arrays).
    """
    vl = qd.tolist()
    if not math.isfinite(sum(vl) + sum(q.tolist())):
        return math.nan
    return max(max(vl), -min(vl))


def speed_message(t: float, speed: float, vmax: float) -> str:
    """A run stopped at time t [s] by the state check (``simulation.max_joint_speed``)."""
    return (f"diverged at t = {t:.6g} s: joint speed {speed:.3g} rad/s exceeds "
            f"simulation.max_joint_speed = {vmax:g} rad/s (or the state is not finite)")


def stop_message(t: float, why: Any) -> str:
    """A run stopped at time t [s] for a reason (an error the step raised, a limit)."""
    return f"stopped at t = {t:.6g} s: {why}"


def safety_message(t: float, reason: str) -> str:
    """A run the safety layer ended at time t [s]."""
    return f"stopped at t = {t:.6g} s by the safety layer: {reason}"


def interrupt_message(t: float) -> str:
    """A run stopped by Ctrl-C at time t [s]."""
    return f"interrupted (Ctrl-C) at t = {t:.6g} s"
