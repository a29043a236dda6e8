"""``pvfc identify SCENARIO --franka IP``: the excitation on a real (or protocol-simulated) arm.

The same multi-sine and tracking law as on a simulated plant (:mod:`pvfc.identify.excitation`),
run through the driver protocol (:mod:`pvfc.drivers.base`) behind the hardware profile
(:mod:`pvfc.drivers.profile`: zero torque first, soft start, effort and torque-rate limits,
position-margin, speed and watchdog stops, braking and a finished motion on every exit):

1. connect, read the posture, check the robot's mode and errors; the excitation is centred at
   the measured posture (:class:`~pvfc.identify.excitation.MultiSine` ``hold_centre``: a
   joint's band shrinks rather than the arm jumping) and bounded by the profile's limits (the
   robot's own intersected with the URDF's; the speed within ``velocity_fraction`` x 0.5);
2. a confirmation (``--yes`` skips it; no terminal is a no): the arm moves by itself;
3. torque control at the robot's period, paced by its clock; the reference holds the start
   posture over the profile's soft start (+ :data:`HOLD_MARGIN`), then each cycle records
   the measured q and the torque the joints got. **On a robot that adds its own gravity** (a
   Franka) that torque is the command sent plus the robot's gravity, ``Model.gravity(state)``
   with the state's gravity vector ``O_ddP_O`` set
   (:meth:`pvfc.drivers.base.Driver.robot_gravity`); where the driver cannot say, pvfc's
   model's g(q) stands in (recorded in the report);
4. a cycle the robot's clock skipped (a late client) leaves a gap: the samples are put back on
   the uniform grid t_k = k T (positions interpolated linearly, the torque held, as the robot
   held it), the gaps counted in the report.

Exit codes as ``pvfc identify`` on a plant, and 1 when the robot or the profile stopped the
excitation (its data is written, nothing fitted).
"""

from __future__ import annotations

import gc
import math
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from pvfc.exceptions import ConfigError

#: the reference holds the start posture this long after the profile's soft start [s]
HOLD_MARGIN = 0.2


def _confirm_terminal(question: str) -> bool:
    if not sys.stdin or not sys.stdin.isatty():
        return False
    print(question, end="", file=sys.stderr, flush=True)
    return sys.stdin.readline().strip().lower() in ("y", "yes")


def excite_on_driver(scn: Any, driver: Any, duration: float, seed: int = 0, *,
                     yes: bool = False, confirm: Callable[[str], bool] | None = None):
    """Connect, check, excite the arm behind the hardware profile; record q and torque.

    Args:
        scn: the validated scenario (``robot:``, ``driver:``).
        driver: an unconnected :class:`pvfc.drivers.base.Driver`.
        duration: excitation length [s].
        seed: the excitation's seed.
        yes: start without asking.
        confirm: asks the question, True to go (default: the terminal).

    Returns:
        (robot, recording, reference, info): the model, the
        :class:`~pvfc.identify.excitation.Recording` (``diverged`` when the run stopped
        early), the :class:`~pvfc.identify.excitation.MultiSine`, and the report's
        ``driver`` block.

    Raises:
        PvfcError: anything found before torque control (exit 2: nothing moved).
    """
    from pvfc._scenario import load_robot_from
    from pvfc.drive import settings_of
    from pvfc.drivers.base import DriverError, RobotLimits
    from pvfc.drivers.profile import HardwareProfile
    from pvfc.identify.excitation import MultiSine, Recording, TrackingLaw

    if not (math.isfinite(duration) and duration > 0):  # the cap: pvfc.identify.identify's
        raise ConfigError(f"identify --duration: {duration} s; give a duration > 0 s")
    robot = load_robot_from(scn.robot)
    _, prof_settings = settings_of(scn.driver)
    try:
        driver.connect()
        state = driver.read()
        driver.check(state)
        if robot.n != driver.n or state.q.shape != (robot.n,):
            raise DriverError(f"the scenario's robot {robot.name} has {robot.n} joints, the "
                              f"{driver.name} driver {driver.n}: name the arm that is connected")
        profile = HardwareProfile(robot, driver.limits(robot), driver.period,
                                  driver.adds_gravity, prof_settings)
        profile.check_start(state.q)
        lim = profile.limits
        margin = prof_settings.position_margin
        # MultiSine keeps VELOCITY_FRACTION (0.5) of the speed it is given: half the stop
        bounds = RobotLimits(lim.lower + 2 * margin, lim.upper - 2 * margin,
                             prof_settings.velocity_fraction * lim.velocity,
                             lim.effort, lim.torque_rate, lim.source)
        ref = MultiSine(robot, state.q, duration, seed, limits=bounds, hold_centre=True)
        T = float(driver.period)
        steps = int(round(duration / T)) + 1
        grid = np.arange(steps) * T
        qr, qdr, qddr = ref.at(grid)
        span = np.max(np.abs(qr - qr[0]), axis=0)
        question = (f"pvfc identify: the arm moves by itself for {duration:g} s around its "
                    f"posture {np.round(state.q, 3).tolist()} rad (largest joint excursion "
                    f"{float(span.max()):.3f} rad, speed up to "
                    f"{float(np.max(np.abs(qdr))):.3f} rad/s). Workspace clear, user stop in "
                    "hand? [y/N] ")
        if not yes and not (confirm or _confirm_terminal)(question):
            raise DriverError("the excitation was not confirmed (answer y, or pass --yes): "
                              "nothing moved")
        load = getattr(driver, "load_gravity_model", None)
        if driver.adds_gravity and load is not None:
            load()
        law = TrackingLaw(robot, ref, T, effort=lim.effort)
        law(state.q, qr[0], qdr[0], qddr[0], T)  # first call made before the loop (warm)
        law.z_prev, law.vhat[:] = None, 0.0
    except BaseException:
        driver.stop()
        driver.close()
        raise
    rows_t, rows_q, rows_tau = [], [], []
    stop_reason = fault = ""
    gravity_source = "robot" if driver.adds_gravity else "none (the robot adds none)"
    brake_cycles = 0
    damping = (2.0 * 25.0 * np.diag(robot.mass(state.q))).tolist()
    profile.reset(state.q)
    profile.gravity(state.q)
    wall0 = time.perf_counter()
    gc_was_enabled = gc.isenabled()
    gc.collect()
    gc.disable()  # a gen-2 collection takes milliseconds: a lost cycle at 1 kHz
    # the reference holds the start posture while the profile's soft start ramps the torque
    # in (a tracking error grown under a partial torque is caught up by a rate-limited one)
    hold = prof_settings.soft_start + HOLD_MARGIN
    zero = np.zeros(robot.n)
    try:
        s = driver.start()
        t0 = s.time
        prev_time = s.time
        while True:
            c0 = time.perf_counter()
            tk = s.time - t0
            j = min(int(round((tk - hold) / T)), steps - 1)
            if j < 0:
                ref = (qr[0], zero, zero)
            else:
                ref = (qr[j], qdr[j], qddr[j])
            tau = law(s.q, *ref, s.time - prev_time if tk > 0 else T)
            sent, applied = profile.command(s.q, tau, tk)  # t = 0: the profile's first
            driver.send(sent)
            compute = time.perf_counter() - c0
            joint = np.array(applied, dtype=float)
            if driver.adds_gravity:
                g = driver.robot_gravity()
                if g is None:
                    gravity_source = "pvfc's model (the driver reports no gravity)"
                else:
                    joint = np.asarray(sent, dtype=float) + np.asarray(g, dtype=float)
            if j >= 0:  # the excitation proper (the hold is not recorded)
                rows_t.append(tk - hold)
                rows_q.append(np.array(s.q, dtype=float))
                rows_tau.append(joint)
            if j >= steps - 1:
                break
            new = driver.cycle()
            why = profile.watch(new.q, new.dq, new.time - s.time, compute)
            prev_time = s.time
            s = new
            if why:
                stop_reason = why
                break
        from pvfc.drivers.loop import _brake

        brake_cycles = _brake(driver, profile, damping, s, T)
        driver.finish()
    except Exception as exc:  # noqa: BLE001 - the driver failed: the robot stopped itself
        fault = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
    finally:
        if gc_was_enabled:
            gc.enable()
        driver.stop()
        driver.close()
    t = np.array(rows_t) - (rows_t[0] if rows_t else 0.0)
    q = np.array(rows_q).reshape(-1, robot.n)
    tau = np.array(rows_tau).reshape(-1, robot.n)
    gaps = int(np.count_nonzero(np.diff(t) > 1.5 * T)) if t.size > 1 else 0
    if t.size > 1 and gaps:  # back on the uniform grid: q interpolated, the torque held
        k = np.arange(int(round(t[-1] / T)) + 1) * T
        q = np.column_stack([np.interp(k, t, q[:, i]) for i in range(robot.n)])
        tau = tau[np.clip(np.searchsorted(t, k, side="right") - 1, 0, len(t) - 1)]
        t = k
    stopped = bool(stop_reason or fault)
    rec = Recording(t, q, tau, T, qr[: len(t)], stopped)
    info = {"name": driver.name, "cycles": int(len(rows_t)), "gaps": gaps,
            "brake_cycles": int(brake_cycles), "stop_reason": stop_reason, "fault": fault,
            "gravity": gravity_source, "start_posture": np.asarray(state.q).tolist(),
            "wall_time": time.perf_counter() - wall0, "profile": profile.describe(),
            "library": driver.info().get("library")}
    return robot, rec, ref, info
