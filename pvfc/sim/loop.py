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
from pvfc import verdict as _verdict
from pvfc.capabilities import CONTINUOUS, LAW_STATE, supports
from pvfc.exceptions import ConfigError, PvfcError
from pvfc.result import Result
from pvfc.sim.plant import Plant
from pvfc.sim.record import (  # noqa: F401  (re-exported: the log, the figures, the metrics)
    LOG_MEMORY_LIMIT,
    MAX_LAG,
    _ErrorTrace,
    _finish,
    _Log,
    _TorqueStats,
    check_log_size,
    compute_metrics,
    effort_limits,
    interrupt_message,
    safety_message,
    speed_message,
    state_speed,
    stop_message,
    velocity_estimate_figures,
)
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
            field's nominal speed (:data:`pvfc.verdict.CONVERGENCE_FRACTION`).
        convergence_window: moving-RMS window of ``convergence_time`` [s], or ``None`` (auto:
            min(0.5 s, duration / 2), :func:`pvfc.verdict.window_for`).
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
    convergence_fraction: float = _verdict.CONVERGENCE_FRACTION
    convergence_window: float | None = None

    @property
    def window(self) -> float:
        """The moving-RMS window of this run [s] (:func:`pvfc.verdict.window_for`)."""
        return _verdict.window_for(self.duration, self.convergence_window)

    def validated(self) -> SimulationConfig:
        """Return self after range checks (ConfigError naming the key otherwise)."""
        checks = {
            "simulation.duration": self.duration > 0,
            "simulation.control_period": self.control_period > 0,
            "simulation.substeps": self.substeps >= 1,
            "simulation.log_every": self.log_every >= 1,
            "simulation.max_joint_speed": self.max_joint_speed > 0,
            "simulation.convergence_window": self.convergence_window is None
            or self.convergence_window > 0,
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
        _verdict.window_for(self.duration, self.convergence_window)  # long enough to judge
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
        est = controller.estimator
        if not supports(est, CONTINUOUS):  # pvfc.estimators.check_continuous lists the valid
            raise ConfigError(
                "simulation.mode: 'continuous' needs an estimator with a continuous-time form, "
                f"and estimator.type {getattr(est, 'name', type(est).__name__)!r} has none "
                "(it does not declare the 'continuous' capability)"
            )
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
    stats = _TorqueStats(n, start=steps // 2, limit=effort_limits(controller))
    trace = _ErrorTrace(controller, steps + 1) if log_every > 1 else None
    sensor.reset()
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
    # the loop's clock starts here: the controller's reset and the fused period above built
    # (compiled, or loaded from the cache) the kernels, which is start-up, not simulation
    wall0 = time.perf_counter()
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
                     stopped=interrupted or (safety is not None and safety.finished),
                     sensor=sensor)
    result.interrupted = interrupted
    result.loop_started = wall0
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
            speed = state_speed(q, qd)
            if not speed <= vmax:
                message = speed_message(k * T, speed, vmax)
                if isfinite(speed):
                    add_log(k * T, q, qd, z, out)
                break
            z = read(q)
            try:
                out = step(z, T, qd)
            except PvfcError as exc:
                message = stop_message(k * T, exc)
                break
            add_stats(k, out)
            if trace is not None:
                trace.add(q, qd)
            if k % log_every == 0:
                add_log(k * T, q, qd, z, out)
            if safety is not None and safety.finished:
                message = safety_message(k * T, safety.reason)
                break
            if progress is not None and k % report == 0:
                progress(k / steps)
    except KeyboardInterrupt:  # Ctrl-C: keep what was computed (pvfc run writes it, exit 130)
        message = interrupt_message(k * T)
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
        message = speed_message(k * T, detail, vmax)
        done = k - 1
    elif stop == "error":
        message = stop_message(k * T, detail)
        done = k - 1
    elif stop == "interrupt":
        message = interrupt_message(k * T)
        done = detail
    rows = log.block[1 : done + 1]
    stats.add_rows(log.tau[1 : done + 1], rows[:, -2], rows[:, -1])
    log.k = done + 1 + int(stop == "speed" and math.isfinite(detail))
    return message, stop == "interrupt"


def _continuous(controller, plant, q0, qdot0, config, progress) -> Result:
    from scipy.integrate import solve_ivp

    n = plant.n
    est = controller.estimator
    # a law with its own state (pvfc.controllers: capability law_state) appends it to the ODE
    stateful = supports(controller, LAW_STATE)
    qd_est0 = qdot0 if est.needs_velocity else None
    if stateful:
        c0, k0 = controller.continuous_start(q0, qd_est0)
        w0 = controller.estimator_input(k0, c0)
    else:
        c0, k0 = np.zeros(0), controller.resolve(q0)
        w0 = k0.omega_d
    s0 = est.initial_state(q0, w0, qd_est0)
    ns, nc = s0.size, c0.size
    vmax = config.max_joint_speed
    failure: list[str] = []

    def evaluate(t, x):
        q, qd, s = x[:n], x[n : 2 * n], x[2 * n : 2 * n + ns]
        if stateful:  # the estimator is handed w (pvfc.controllers.base.FeedbackLaw)
            c = x[2 * n + ns :]
            k = controller.law_kinematics(t, q, c)
            w, xi_e, xi, tau, sat, _, dc = controller.evaluate(
                t, q, k, c, lambda w: est.xi(s, q, w, qd))
        else:
            k = controller.resolve(q)
            xi = xi_e = est.xi(s, q, k.omega_d, qd)
            tau, tau_ff, a, sat = controller.torque(q, k, xi)
            w, dc = k.omega_d, None
        return q, qd, s, k, xi, tau, sat, dc, w, xi_e

    def rhs(t, x):
        if failure:
            return np.zeros_like(x)
        try:
            q, qd, s, k, xi, tau, _, dc, w, xi_e = evaluate(t, x)
        except PvfcError as exc:
            failure.append(stop_message(t, exc))
            return np.zeros_like(x)
        dx = np.empty_like(x)
        dx[:n] = qd
        dx[n : 2 * n] = plant.acceleration(q, qd, tau)
        dx[2 * n : 2 * n + ns] = est.derivative(s, q, w, xi_e) if ns else 0.0
        if nc:
            dx[2 * n + ns :] = dc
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
        rhs, (0.0, config.duration), np.concatenate([q0, qdot0, s0, c0]), method=config.method,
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
    stats = _TorqueStats(n, start=N // 2, limit=effort_limits(controller))
    for i in range(N):
        x = sol.y[:, i]
        try:
            q, qd, s, k, xi, tau, sat = evaluate(sol.t[i], x)[:7]
        except PvfcError:
            break
        out = _Out(k.omega_d, xi, tau, sat, k.v, getattr(k, "scale", 1.0))
        log.add(sol.t[i], q, qd, q, out)
        stats.add(i, out)
    stats.flush()
    if progress is not None:
        progress(1.0)
    result = _finish(controller, plant, log, stats, wall, config, message)
    result.loop_started = wall0
    if nc:  # the law's own state at the logged instants (docs/CONTRACTS.md "Controllers")
        result.law_state = sol.y[2 * n + ns :, : log.k].T.copy()
    return result


class _Out:
    """Minimal stand-in for a StepOutput in continuous-mode logging."""

    __slots__ = ("omega_d", "xi", "tau", "saturated", "v", "velocity_scale")

    def __init__(self, omega_d, xi, tau, saturated, v, velocity_scale=1.0) -> None:
        self.omega_d, self.xi, self.tau, self.saturated = omega_d, xi, tau, saturated
        self.v = v
        self.velocity_scale = velocity_scale


