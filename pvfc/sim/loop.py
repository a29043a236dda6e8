"""Closing the loop: sampled-data (a real controller's view) and continuous-time simulation.

**Sampled mode** (``mode="sampled"``): every control period T the sensor reads the plant's true
joint positions, :meth:`VelocityFieldController.step` turns the reading into a torque, and the
torque is held (zero-order hold) while the plant (2) is integrated by ``substeps`` RK4 steps of
T / substeps. This is exactly how the controller would run in a robot's 1 kHz loop.

The loop sees the plant only through its protocol (:mod:`pvfc.sim.plant_base`: reset, advance
one period under a held torque, the state): the Pinocchio plant (:mod:`pvfc.sim.plant`) or MuJoCo
(:mod:`pvfc.sim.plant_mujoco`). A :class:`pvfc.safety.SafetyLayer`, when given, stands between
the law and the plant; :mod:`pvfc.sim.realtime` runs the same loop paced by a clock.

**Continuous mode** (``mode="continuous"``): controller, estimator state and plant form one ODE,
integrated by SciPy's ``solve_ivp`` as in the paper's simulations (ideal sensor only).

**Initial state**: q(0) = q0, qdot(0) = qdot0 (default 0, at rest). Every position-only
estimator starts from vartheta(0) = 0 whatever qdot0 is (one position sample carries no velocity,
and a real controller cannot know the true one), i.e. for the paper's filter
x(0) = -q(0) - A^-1 omega_d(q(0)) (PAPER-NOTES item 5); only the ideal ``velocity`` reference
reads the true qdot(0).

**Divergence**: a non-finite state, a joint speed above ``max_joint_speed``, or an error raised
inside the loop (singular Jacobian without damping, a field queried where it is undefined) stops
the run; the result is marked ``diverged`` with the reason and keeps every sample computed so far.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from pvfc import kernels as _kernels
from pvfc import verdict
from pvfc.exceptions import ConfigError, PvfcError
from pvfc.result import Metrics, Result
from pvfc.sim.plant import Plant
from pvfc.sim.sensor import Encoder

Mode = Literal["sampled", "continuous"]


@dataclass(frozen=True)
class SimulationConfig:
    """How to run the closed loop.

    Attributes:
        mode: ``"sampled"`` or ``"continuous"``.
        duration: simulated time [s].
        control_period: controller sample period T [s] (sampled mode); the logging period in
            continuous mode.
        substeps: RK4 plant steps per control period (sampled mode).
        log_every: keep every k-th control sample in the Result (memory for long runs).
        rtol: relative tolerance of the continuous-mode ODE solver.
        atol: absolute tolerance of the continuous-mode ODE solver.
        method: ``solve_ivp`` method of the continuous mode.
        max_joint_speed: divergence threshold on |qdot_i| [rad/s].
        convergence_fraction: field error threshold for ``convergence_time``, as a fraction of the
            field's nominal speed.
        convergence_window: moving-RMS window of ``convergence_time`` [s] (:mod:`pvfc.verdict`).
    """

    mode: Mode = "sampled"
    duration: float = 2.0
    control_period: float = 1e-3
    substeps: int = 1
    log_every: int = 1
    rtol: float = 1e-9
    atol: float = 1e-10
    method: str = "DOP853"
    max_joint_speed: float = 200.0
    convergence_fraction: float = 0.05
    convergence_window: float = 0.5

    def validated(self) -> SimulationConfig:
        """Return self after range checks (ConfigError naming the key otherwise)."""
        checks = {
            "simulation.duration": self.duration > 0,
            "simulation.control_period": self.control_period > 0,
            "simulation.substeps": self.substeps >= 1,
            "simulation.log_every": self.log_every >= 1,
            "simulation.max_joint_speed": self.max_joint_speed > 0,
            "simulation.convergence_window": self.convergence_window > 0,
        }
        for key, ok in checks.items():
            if not ok:
                raise ConfigError(f"{key} must be > 0; got {getattr(self, key.split('.')[1])}")
        if self.mode not in ("sampled", "continuous"):
            raise ConfigError(
                f"simulation.mode: unknown {self.mode!r}; valid: 'sampled', 'continuous'"
            )
        if self.mode == "sampled":
            check_whole_periods(self.duration, self.control_period)
        return self


#: relative tolerance on duration / control_period being a whole number (sampled mode)
PERIODS_RTOL = 1e-9


def check_whole_periods(duration: float, period: float) -> int:
    """The number of control periods in ``duration``, which must be whole (sampled mode).

    A sampled run is a whole number of periods; rather than silently round (0.5 s at T = 0.3 s
    would run 0.6 s), a duration off a multiple of T by more than ``PERIODS_RTOL`` relative is
    refused.

    Args:
        duration: simulated time [s] (> 0).
        period: control period T [s] (> 0).

    Returns:
        The number of periods, duration / T rounded.

    Raises:
        ConfigError: naming the key and the nearest valid durations.
    """
    ratio = duration / period
    k = round(ratio)
    if k >= 1 and abs(ratio - k) <= PERIODS_RTOL * ratio:
        return int(k)
    lo, hi = math.floor(ratio), math.floor(ratio) + 1
    near = [f"{j * period:.10g} s" for j in (lo, hi) if j >= 1]
    raise ConfigError(
        f"simulation.duration: {duration:g} s is not a whole number of control periods "
        f"(simulation.control_period = {period:g} s gives {ratio:.6g}); nearest valid "
        f"durations: {' or '.join(near)}"
    )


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


def simulate(
    controller,
    plant: Plant,
    q0: np.ndarray,
    qdot0: np.ndarray | None = None,
    config: SimulationConfig = SimulationConfig(),
    sensor: Encoder | None = None,
    progress: Callable[[float], None] | None = None,
    safety=None,
    realtime=None,
) -> Result:
    """Run the closed loop and return the :class:`~pvfc.result.Result` with its metrics.

    Args:
        controller: a :class:`pvfc.controller.VelocityFieldController`.
        plant: the simulated arm (may differ from the controller's model).
        q0: initial joint positions, shape (n,) [rad].
        qdot0: initial joint velocities, shape (n,) [rad/s] (default 0).
        config: the run's settings.
        sensor: the position sensor (sampled mode; default ideal).
        progress: called now and then with the fraction of the run done (0..1).
        safety: a :class:`pvfc.safety.SafetyLayer` around the controller (sampled mode), or
            None: the law's torque goes to the plant as computed.
        realtime: :class:`pvfc.sim.realtime.RealtimeOptions` to pace the sampled loop by a
            clock (:mod:`pvfc.sim.realtime`), or None.

    Returns:
        The result; ``result.diverged`` tells whether the run was stopped early.
    """
    config = config.validated()
    n = plant.n
    q0 = np.asarray(q0, dtype=float).copy()
    qdot0 = np.zeros(n) if qdot0 is None else np.asarray(qdot0, dtype=float).copy()
    if q0.shape != (n,) or qdot0.shape != (n,):
        raise ConfigError(
            f"robot.q0 / robot.qdot0 must have {n} entries (one per joint); got "
            f"{q0.shape[0] if q0.ndim else 1} and {qdot0.shape[0] if qdot0.ndim else 1}"
        )
    if config.mode == "continuous":
        from pvfc.estimators import check_continuous

        check_continuous(controller.estimator)
        from pvfc.capabilities import CONTINUOUS, supports

        if not supports(plant, CONTINUOUS):
            raise ConfigError(
                f"simulation.plant: {getattr(plant, 'name', type(plant).__name__)!r} runs "
                "simulation.mode 'sampled' only; use plant 'pinocchio' for 'continuous'"
            )
        if sensor is not None and (
            sensor.resolution is not None or sensor._noisy or sensor.delay
        ):
            raise ConfigError(
                "sensor: quantization, noise and delay apply to simulation.mode 'sampled' only; "
                "use an ideal sensor (encoder_counts: null, noise_std: 0) in continuous mode"
            )
        return _continuous(controller, plant, q0, qdot0, config, progress)
    if safety is not None and safety.controller is not controller:
        raise ConfigError("the safety layer wraps another controller than the one simulated")
    if realtime is not None:
        from pvfc.sim.realtime import run_realtime

        return run_realtime(controller, plant, q0, qdot0, config, sensor or Encoder(n), safety,
                            realtime, progress)
    return _sampled(controller, plant, q0, qdot0, config, sensor or Encoder(n), progress,
                    safety)


def _sampled(controller, plant, q0, qdot0, config, sensor, progress, safety=None) -> Result:
    T = config.control_period
    steps = check_whole_periods(config.duration, T)
    log_every = config.log_every
    n = plant.n
    log = _Log(steps // log_every + 2, n, controller.robot.m)
    stats = _TorqueStats(n, start=steps // 2)
    trace = _ErrorTrace(controller, steps + 1) if log_every > 1 else None
    sensor.reset()
    wall0 = time.perf_counter()
    q, qd = q0, qdot0
    law = controller if safety is None else safety  # the one place the safety layer is wired
    try:
        z = sensor.read(q)
        # vartheta(0) = 0 unless the estimator is the ideal reference that measures qdot
        out = law.reset(z, qdot0 if controller.estimator.needs_velocity else None)
    except PvfcError as exc:
        raise ConfigError(
            f"the controller cannot start at robot.q0 = {q0.tolist()}: {exc}"
        ) from exc
    log.add(0.0, q, qd, z, out)
    stats.add(0, out)
    if trace is not None:
        trace.add(q, qd)
    report = max(1, steps // 100)
    # the plant protocol (pvfc.sim.plant_base): the loop never calls an engine directly
    plant.reset(q, qd, T, config.substeps)
    # the fused period (pvfc.kernels.period) where the kernels stand for every part
    fused = None if safety is not None else _kernels.fused_loop(controller, plant, sensor,
                                                                 log_every)
    if fused is not None:
        message, interrupted = _run_fused(fused, log, stats, q, qd, out.tau, steps, config,
                                          progress, report)
    else:
        message, interrupted = _run_general(plant, sensor, law, safety, log, stats, trace,
                                            q, qd, z, out, steps, config, progress, report)
    stats.flush()
    wall = time.perf_counter() - wall0
    stats.errors = None if trace is None else trace.series(T)
    result = _finish(controller, plant, log, stats, wall, config, message,
                     stopped=interrupted or (safety is not None and safety.finished))
    result.interrupted = interrupted
    if safety is not None:
        result.safety = {"counts": safety.counts, "finished": safety.finished,
                         "reason": safety.reason}
    return result


def _run_general(plant, sensor, law, safety, log, stats, trace, q, qd, z, out, steps, config,
                 progress, report) -> tuple[str, bool]:
    """Periods 1..steps through the plant protocol, the sensor and the law; (message, Ctrl-C)."""
    T, log_every, vmax = config.control_period, config.log_every, config.max_joint_speed
    message = ""
    # bound methods looked up once: the loop body is a few microseconds
    advance, read, step = plant.advance, sensor.read, law.step
    add_stats, add_log = stats.add, log.add
    isfinite = math.isfinite
    interrupted, k = False, 0
    try:
        for k in range(1, steps + 1):
            q, qd = advance(out.tau)
            vl = qd.tolist()
            # NaN/inf anywhere in the state makes the sum non-finite (cheaper than np.isfinite)
            finite = isfinite(sum(vl) + sum(q.tolist()))
            speed = max(max(vl), -min(vl)) if finite else math.nan
            if not speed <= vmax:
                message = _speed_message(k, T, speed, vmax)
                if isfinite(speed):
                    add_log(k * T, q, qd, z, out)
                break
            z = read(q)
            try:
                out = step(z, T, qd)
            except PvfcError as exc:
                message = f"stopped at t = {k * T:.6g} s: {exc}"
                break
            add_stats(k, out)
            if trace is not None:
                trace.add(q, qd)
            if k % log_every == 0:
                add_log(k * T, q, qd, z, out)
            if safety is not None and safety.finished:
                message = f"stopped at t = {k * T:.6g} s by the safety layer: {safety.reason}"
                break
            if progress is not None and k % report == 0:
                progress(k / steps)
    except KeyboardInterrupt:  # Ctrl-C: keep what was computed (pvfc run writes it, exit 130)
        message = f"interrupted (Ctrl-C) at t = {k * T:.6g} s"
        interrupted = True
    return message, interrupted


def _run_fused(fused, log, stats, q, qd, tau, steps, config, progress, report
               ) -> tuple[str, bool]:
    """Periods 1..steps on the fused kernels (:mod:`pvfc.kernels.period`); (message, Ctrl-C).

    The same samples, messages and torque figures as :func:`_run_general`.
    """
    T, vmax = config.control_period, config.max_joint_speed
    k, stop, detail = fused.run(log.block, q, qd, tau, steps, T, config.substeps, vmax,
                                progress, report)
    message, done = "", k
    if stop == "speed":
        message = _speed_message(k, T, detail, vmax)
        done = k - 1
    elif stop == "error":
        message = f"stopped at t = {k * T:.6g} s: {detail}"
        done = k - 1
    elif stop == "interrupt":
        message = f"interrupted (Ctrl-C) at t = {k * T:.6g} s"
        done = detail
    rows = log.block[1 : done + 1]
    stats.add_rows(log.tau[1 : done + 1], rows[:, -2], rows[:, -1])
    log.k = done + 1 + int(stop == "speed" and math.isfinite(detail))
    return message, stop == "interrupt"


def _speed_message(k: int, T: float, speed: float, vmax: float) -> str:
    """The message of a run stopped by the state check at period k."""
    return (f"diverged at t = {k * T:.6g} s: joint speed {speed:.3g} rad/s exceeds "
            f"simulation.max_joint_speed = {vmax:g} rad/s (or the state is not finite)")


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


def _continuous(controller, plant, q0, qdot0, config, progress) -> Result:
    from scipy.integrate import solve_ivp

    n = plant.n
    est = controller.estimator
    k0 = controller.resolve(q0)
    s0 = est.initial_state(q0, k0.omega_d, qdot0 if est.needs_velocity else None)
    ns = s0.size
    vmax = config.max_joint_speed
    failure: list[str] = []

    def evaluate(x):
        q, qd, s = x[:n], x[n : 2 * n], x[2 * n :]
        k = controller.resolve(q)
        xi = est.xi(s, q, k.omega_d, qd)
        tau, tau_ff, a, sat = controller.torque(q, k, xi)
        return q, qd, s, k, xi, tau, sat

    def rhs(t, x):
        if failure:
            return np.zeros_like(x)
        try:
            q, qd, s, k, xi, tau, _ = evaluate(x)
        except PvfcError as exc:
            failure.append(f"stopped at t = {t:.6g} s: {exc}")
            return np.zeros_like(x)
        dx = np.empty_like(x)
        dx[:n] = qd
        dx[n : 2 * n] = plant.acceleration(q, qd, tau)
        dx[2 * n :] = est.derivative(s, q, k.omega_d, xi) if ns else 0.0
        return dx

    def runaway(t, x):
        qd = x[n : 2 * n]
        return vmax - float(np.max(np.abs(qd))) if np.all(np.isfinite(qd)) else -1.0

    def stopped(t, x):
        return -1.0 if failure else 1.0

    runaway.terminal = True
    stopped.terminal = True
    T = config.control_period
    t_eval = np.arange(0.0, config.duration + 0.5 * T, T * config.log_every)
    t_eval = t_eval[t_eval <= config.duration + 1e-12]
    wall0 = time.perf_counter()
    sol = solve_ivp(
        rhs, (0.0, config.duration), np.concatenate([q0, qdot0, s0]), method=config.method,
        t_eval=t_eval, rtol=config.rtol, atol=config.atol, events=(runaway, stopped),
    )
    wall = time.perf_counter() - wall0
    message = ""
    if failure:
        message = failure[0]
    elif sol.status == 1 and sol.t_events[0].size:
        message = (
            f"diverged at t = {sol.t_events[0][0]:.6g} s: joint speed exceeds "
            f"simulation.max_joint_speed = {vmax:g} rad/s"
        )
    elif sol.status < 0:
        message = f"the ODE solver failed: {sol.message}"
    N = sol.t.size
    log = _Log(N, n, controller.robot.m)
    stats = _TorqueStats(n, start=N // 2)
    for i in range(N):
        x = sol.y[:, i]
        try:
            q, qd, s, k, xi, tau, sat = evaluate(x)
        except PvfcError:
            break
        out = _Out(k.omega_d, xi, tau, sat, k.v, getattr(k, "scale", 1.0))
        log.add(sol.t[i], q, qd, q, out)
        stats.add(i, out)
    stats.flush()
    if progress is not None:
        progress(1.0)
    return _finish(controller, plant, log, stats, wall, config, message)


class _Out:
    """Minimal stand-in for a StepOutput in continuous-mode logging."""

    __slots__ = ("omega_d", "xi", "tau", "saturated", "v", "velocity_scale")

    def __init__(self, omega_d, xi, tau, saturated, v, velocity_scale=1.0) -> None:
        self.omega_d, self.xi, self.tau, self.saturated = omega_d, xi, tau, saturated
        self.v = v
        self.velocity_scale = velocity_scale


class _TorqueStats:
    """Running torque figures over every control sample (not only the logged ones).

    Samples arrive in order (k = 0, 1, 2, ...); they are buffered in a fixed block and reduced
    a block at a time with vectorised NumPy (one row copy per sample instead of ~6 small-array
    operations): memory stays bounded however long the run. Call :meth:`flush` at the end.
    """

    BLOCK = 1024

    def __init__(self, n: int, start: int) -> None:
        self.peak = np.zeros(n)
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
        np.maximum(self.peak, np.abs(blk).max(axis=0), out=self.peak)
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


def _finish(controller, plant, log: _Log, stats: _TorqueStats, wall, config, message,
            stopped: bool = False) -> Result:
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
    )
    result.metrics = compute_metrics(result, robot, field, stats, wall, config)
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


def compute_metrics(result: Result, robot, field, stats, wall: float, config) -> Metrics:
    """The summary figures of a run (see :class:`pvfc.result.Metrics` for their definitions)."""
    t = result.t
    err = result.field_error
    if t.size == 0:
        raise ConfigError("the run produced no sample")
    half = t >= 0.5 * t[-1]
    threshold = config.convergence_fraction * float(field.nominal_speed)
    te, ee = (t, err) if stats.errors is None else stats.errors
    conv = None if result.diverged else verdict.convergence_time(
        te, ee, threshold, config.convergence_window
    )
    last = t >= t[-1] - config.convergence_window
    final = _nan_mean(result.distance[last]) if np.any(np.isfinite(result.distance[last])) \
        else float("nan")
    tol = verdict.contour_tolerance(field)
    converged = verdict.is_converged(result.diverged, conv, config.duration, final, tol)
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
        convergence_window=float(config.convergence_window),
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
