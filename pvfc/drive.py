"""``pvfc drive SCENARIO --franka IP``: a scenario on a real (or protocol-simulated) arm.

The same scenario files as ``pvfc run``. In order (docs/hardware.md):

1. the scenario and the output folder are checked; the driver connects (a Franka: a TCP probe
   of port 1337 with a short timeout, then ``Robot(ip, kIgnore)``) and reads the robot's state:
   its mode and errors, the posture inside the limits (the FCI's intersected with the URDF's);
2. the setup is built at the start posture (``robot.q0`` when the scenario gives one, else the
   measured posture; ``center: auto`` places the field from it) with the driver's control
   period: the automatic gains, the reach check;
3. a scenario with ``robot.q0`` away from the measured posture moves there first, by a slow
   joint-position motion, after a confirmation (``--yes`` skips it);
4. collision behaviour and load are set (``driver:`` section); the law is warmed
   (:func:`pvfc.warmup.warm`: kernels compiled, first calls made) and reset at the posture
   read last;
5. torque control runs (:func:`pvfc.drivers.loop.run_driver`) behind the hardware profile
   (:mod:`pvfc.drivers.profile`), and the outputs of a simulated run are written, with
   ``plant: <driver>`` and a ``driver`` block in ``summary.json``.

Anything found before torque control starts raises a :class:`~pvfc.exceptions.PvfcError`
(the CLI exits 2: nothing written, nothing moved). After it: a driver fault or a stop of the
profile / the safety layer -> 1 (outputs written, the robot stopped), Ctrl-C -> 130 and SIGTERM
-> 143 (the motion braked and finished first, outputs written), else the verdict: 0 or 3.
``dry_run``: connect, check, read states in a loop, record what the law would command (open
loop, ``driver.mode: open-loop``); 0 when every pre-check passed. Nothing moves: a scenario
whose ``robot.q0`` is away from the measured posture gets the move a run would make first in
its last line and in ``summary["driver"]["would_move_to_q0"]`` (:func:`move_plan`: the change
per joint [rad], the largest, the motion's duration [s]).
"""

from __future__ import annotations

import signal
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pvfc.drivers.base import Driver, DriverError, DriverFault, DriverSettings
from pvfc.drivers.loop import run_driver
from pvfc.drivers.profile import HardwareProfile, ProfileSettings
from pvfc.exceptions import ConfigError

EXIT_OK, EXIT_STOPPED, EXIT_VERDICT = 0, 1, 3
EXIT_INTERRUPTED, EXIT_TERMINATED = 130, 143


@dataclass
class DriveOutcome:
    """A finished ``pvfc drive``: exit code, the last line to print, the summary, the folder."""

    code: int
    message: str
    summary: dict[str, Any] | None
    out: Path | None
    result: Any = None
    record: Any = None


def _stdin_confirm(question: str) -> bool:
    """Ask on the terminal; no terminal (CI, a pipe) is a no."""
    if not sys.stdin or not sys.stdin.isatty():
        return False
    print(question, end="", file=sys.stderr, flush=True)
    return sys.stdin.readline().strip().lower() in ("y", "yes")


def settings_of(section) -> tuple[DriverSettings, ProfileSettings]:
    """The driver settings and the profile's numbers from a scenario's ``driver:`` section."""
    p = section.profile
    prof = ProfileSettings(
        torque_rate=p.torque_rate, soft_start=p.soft_start, position_margin=p.position_margin,
        velocity_fraction=p.velocity_fraction, late_stop=p.late_stop,
        compute_budget=p.compute_budget, compute_stop=p.compute_stop, brake_time=p.brake_time,
    ).validated()
    drv = DriverSettings(
        collision_torque=None if section.collision_torque is None else
        tuple(section.collision_torque),
        collision_force=None if section.collision_force is None else
        tuple(section.collision_force),
        load_mass=section.load_mass, load_com=tuple(section.load_com),
        load_inertia=tuple(section.load_inertia),
    )
    return drv, prof


def prepare(scn, driver: Driver, *, dry_run: bool = False):
    """Steps 1-2: connect, read, check, build the setup at the start posture.

    Returns:
        (setup, state, q_target): the built :class:`pvfc.runner.Setup`, the state read, and
        the scenario's ``robot.q0`` when the arm must move there first (else None).

    Raises:
        PvfcError: anything that does not fit (exit 2): nothing has moved.
    """
    from pvfc.capabilities import DRIVER, supports
    from pvfc.controllers import CONTROLLERS
    from pvfc.runner import build

    law = scn.controller.type  # capability "driver" (docs/CONTRACTS.md): before connecting
    if not supports(CONTROLLERS[law], DRIVER):
        valid = ", ".join(k for k, c in CONTROLLERS.items() if supports(c, DRIVER))
        raise ConfigError(f"pvfc drive: controller.type {law!r} cannot drive a robot (it runs "
                          f"the NumPy path, and the driver's stop uses the paper law's K_v); "
                          f"valid: {valid}")
    driver.connect()
    state = driver.read()
    driver.check(state)
    if state.q.shape != (driver.n,) or not np.all(np.isfinite(state.q)):
        raise DriverError(f"the robot reported {state.q.shape} joint positions, not {driver.n} "
                          "finite values")
    data = scn.model_dump()
    q_given = data["robot"].get("q0")
    data["robot"]["q0"] = list(q_given) if q_given is not None else state.q.tolist()
    sim = data["simulation"]
    sim["mode"] = "sampled"
    sim["control_period"] = float(driver.period)
    sim["realtime"]["enabled"] = False
    if dry_run:
        sim["duration"] = float(scn.driver.dry_run_duration)
    if sim["duration"] < sim["control_period"]:
        sim["duration"] = sim["control_period"]
    from pvfc.config import parse_scenario

    scn2 = parse_scenario(data, "pvfc drive")
    setup = build(scn2)
    robot = setup.robot
    if robot.n != driver.n:
        raise DriverError(f"the scenario's robot {robot.name} has {robot.n} joints, the "
                          f"{driver.name} driver {driver.n}: name the arm that is connected "
                          "(robot.name: panda, or robot.urdf with its lock_joints)")
    if q_given is None:
        setup.chosen["q0"] = {"value": state.q.tolist(), "source": "measured"}
    q_target = None
    if q_given is not None:
        q_target = np.asarray(q_given, dtype=float)
        if float(np.max(np.abs(q_target - state.q))) <= scn.driver.q0_tolerance:
            q_target = None
    return setup, state, q_target


def drive(scn, driver: Driver, out: str | Path | None, *, dry_run: bool = False,
          yes: bool = False, confirm: Callable[[str], bool] | None = None,
          profile_enabled: bool = True, progress=None,
          write: bool = True, started: Callable[[str], None] | None = None) -> DriveOutcome:
    """Run a validated scenario on a driver (see the module docstring).

    Args:
        scn: the :class:`pvfc.config.Scenario`.
        driver: an unconnected :class:`~pvfc.drivers.base.Driver`.
        out: output folder (checked before anything connects).
        dry_run: open loop: never start torque control.
        yes: move to ``robot.q0`` without asking.
        confirm: asks the move's question, returns True to go (default: the terminal; no
            terminal is a no).
        profile_enabled: False turns the hardware profile off (the CLI's loud flag only).
        progress: callback with the fraction done.
        write: write the outputs (False: return the summary only).
        started: called once with one line of text when the set-up is done, right before
            torque control starts (the CLI prints it: the arm is about to move); never from
            inside the control loop.

    Raises:
        PvfcError: anything found before torque control (exit 2; nothing written or moved).
    """
    from pvfc._outdir import check_output_dir
    from pvfc.runner import OUTPUT_FILES, summarize, write_outputs
    from pvfc.safety import SafetyLayer
    from pvfc.warmup import warm

    folder = check_output_dir(out, OUTPUT_FILES) if (write and out is not None) else None
    drv_settings, prof_settings = settings_of(scn.driver)
    try:
        setup, state, q_target = prepare(scn, driver, dry_run=dry_run)
        robot = setup.robot
        profile = HardwareProfile(robot, driver.limits(robot), driver.period,
                                  driver.adds_gravity, prof_settings, enabled=profile_enabled)
        profile.check_start(state.q)
        if q_target is not None:
            profile.check_start(q_target)
        moved = False
        plan = move_plan(driver, robot, state.q, q_target, scn.driver.move_speed) \
            if q_target is not None else None
        if q_target is not None and not dry_run:
            dist = float(np.max(np.abs(q_target - state.q)))
            question = (f"pvfc drive: the arm moves from {np.round(state.q, 3).tolist()} to "
                        f"robot.q0 = {np.round(q_target, 3).tolist()} rad (largest joint change "
                        f"{dist:.3f} rad at {scn.driver.move_speed:g} rad/s). Workspace clear, "
                        "user stop in hand? [y/N] ")
            if not yes and not (confirm or _stdin_confirm)(question):
                raise DriverError("the move to robot.q0 was not confirmed (answer y, or pass "
                                  "--yes): nothing moved")
            driver.configure(drv_settings)
            try:
                state = driver.move_to(q_target, scn.driver.move_speed)
            except DriverFault as exc:
                driver.stop()
                return DriveOutcome(EXIT_STOPPED, f"the move to robot.q0 failed: {exc}; "
                                    "nothing written", None, folder)
            moved = True
            profile.check_start(state.q)
        elif not dry_run:
            driver.configure(drv_settings)
        controller = setup.controller
        law = controller
        if scn.safety.enabled is True:  # auto: off (the hardware profile is on, always)
            law = SafetyLayer.default(controller, driver.period, scn.safety)
        warm(law, state.q, driver.period)  # compiles and loads every kernel (slow once)
        state = driver.read()
        driver.check(state)
        law.reset(state.q)  # at the posture read last; warmed again right before start
    except BaseException:
        driver.stop()
        driver.close()
        raise
    setup.plant = driver
    if started is not None:
        started(f"dry run: reading the robot for {setup.sim.duration:g} s, nothing moves"
                if dry_run else f"torque control starts: the arm moves for "
                f"{setup.sim.duration:g} s (Ctrl-C or SIGTERM stops it with a ramp-down)")
    wall0 = time.perf_counter()
    try:
        q_start = state.q
        result, rec = run_driver(controller, law, driver, profile, setup.sim, state,
                                 dry_run=dry_run, progress=progress,
                                 prime=lambda: warm(law, q_start, driver.period))
        if not dry_run:
            try:
                rec.final_mode = driver.read().mode
            except Exception:  # noqa: BLE001 - the robot may be in reflex after a fault
                rec.final_mode = None
    finally:
        driver.stop()
        driver.close()
    result.scenario = setup.scenario.model_dump(mode="json")
    setup.driver_info = driver_block(driver, profile, rec, state, moved, dry_run,
                                     time.perf_counter() - wall0)
    setup.driver_info["would_move_to_q0"] = plan if dry_run else None
    code, message = exit_of(rec, result, dry_run)
    if dry_run and plan is not None:
        message = "; ".join(m for m in (message, plan_text(plan)) if m)
    if not write or folder is None:
        summary = summarize(setup, result)
        code, message = _verdict_exit(code, message, summary)
        return DriveOutcome(code, message, summary, None, result, rec)
    summary, _ = write_outputs(setup, result, folder)
    code, message = _verdict_exit(code, message, summary)
    return DriveOutcome(code, message, summary, folder, result, rec)


def move_plan(driver: Driver, robot, q_from: np.ndarray, q_to: np.ndarray,
              speed: float) -> dict[str, Any]:
    """The move to ``robot.q0`` a run would make first: per-joint changes and its duration.

    Args:
        driver: the connected driver (its :meth:`~pvfc.drivers.base.Driver.move_time`).
        robot: the scenario's robot (joint names and units).
        q_from: the measured posture (n,) [rad].
        q_to: the scenario's ``robot.q0`` (n,) [rad].
        speed: ``driver.move_speed`` [rad/s], the average speed of the largest change.

    Returns:
        ``from`` and ``to`` [rad], ``delta`` (to - from, per joint) [rad], ``joints`` (names),
        ``largest`` [rad] and ``largest_joint``, ``speed`` [rad/s], ``duration`` [s] (None when
        the driver cannot move to a posture).
    """
    q_from, q_to = np.asarray(q_from, dtype=float), np.asarray(q_to, dtype=float)
    delta = q_to - q_from
    k = int(np.argmax(np.abs(delta)))
    names = list(getattr(robot, "joint_names", [f"joint {i + 1}" for i in range(delta.size)]))
    return {"from": q_from.tolist(), "to": q_to.tolist(), "delta": delta.tolist(),
            "joints": names, "largest": float(abs(delta[k])), "largest_joint": names[k],
            "speed": float(speed), "duration": driver.move_time(q_from, q_to, speed)}


def plan_text(plan: dict[str, Any]) -> str:
    """One line: what ``pvfc drive`` without ``--dry-run`` would do first (the move)."""
    changes = ", ".join(f"{n} {d:+.3f}" for n, d in zip(plan["joints"], plan["delta"],
                                                          strict=True))
    head = (f"dry run: robot.q0 is {plan['largest']:.3f} rad from the measured posture "
            f"(at {plan['largest_joint']}); ")
    if plan["duration"] is None:
        return head + (f"this driver cannot move there, so a run would be refused (start the "
                       f"robot at robot.q0, or remove it); joint changes [rad]: {changes}")
    return head + (f"a run would first MOVE THE ARM there by a slow joint-position motion of "
                   f"{plan['duration']:.1f} s ({plan['speed']:g} rad/s on average, after a "
                   f"confirmation unless --yes); joint changes [rad]: {changes}")


def _verdict_exit(code: int | None, message: str, summary) -> tuple[int, str]:
    if code is not None:
        return code, message
    verdict = summary.get("verdict", {"passed": True})
    if not verdict["passed"]:
        return EXIT_VERDICT, f"verdict failed: {'; '.join(verdict['reasons'])}"
    return EXIT_OK, ""


def exit_of(rec, result, dry_run: bool) -> tuple[int | None, str]:
    """(exit code, message) of a finished loop; None: the verdict decides."""
    if rec.fault:
        return EXIT_STOPPED, f"run stopped: {result.message}"
    if rec.signal is not None:
        code = EXIT_TERMINATED if rec.signal == signal.SIGTERM else EXIT_INTERRUPTED
        return code, f"interrupted: {result.message}"
    if rec.stop_reason:
        return EXIT_STOPPED, f"run stopped: {result.message}"
    if dry_run:
        return EXIT_OK, ""
    return None, ""


def driver_block(driver, profile, rec, state, moved: bool, dry_run: bool,
                 wall: float) -> dict[str, Any]:
    """``summary["driver"]``: the connection, the profile, and what the loop measured."""
    T = driver.period
    sent = rec.sent
    rate_peak = None
    if sent.size:
        before = np.asarray(profile.first, dtype=float)[None, :]
        d = np.diff(np.vstack([before, sent]), axis=0)
        rate_peak = float(np.max(np.abs(d)) / T)
    lim = profile.limits
    effort = np.asarray(lim.effort, dtype=float)
    c = rec.compute
    block = dict(driver.info())
    block.update(
        mode="open-loop" if dry_run else "closed-loop",
        dry_run=bool(dry_run),
        start_posture=np.asarray(state.q).tolist(),
        moved_to_q0=bool(moved),
        cycles=int(rec.cycles),
        brake_cycles=int(rec.brake_cycles),
        stop_reason=rec.stop_reason,
        fault=rec.fault,
        would_stop=rec.would_stop,
        signal={signal.SIGINT: "SIGINT", signal.SIGTERM: "SIGTERM"}.get(rec.signal)
        if rec.signal is not None else None,
        final_mode=rec.final_mode,
        torque_rate_peak=rate_peak,
        sent_peak=np.max(np.abs(sent), axis=0).tolist() if sent.size else None,
        effort_limit=effort.tolist(),
        first_compute=float(c[0]) if c.size else None,
        first_step=float(rec.first_step) if np.isfinite(rec.first_step) else None,
        compute_median=float(np.median(c)) if c.size else None,
        wall_time=float(wall),
        profile=profile.describe(),
    )
    return block


def load_for_drive(path: str | Path, overrides: Sequence[str], *, allow_python: bool = False):
    """The scenario of ``pvfc drive``, loaded as ``pvfc run`` loads it.

    ``allow_python`` (``--allow-python``): a ``type: python`` field may name code outside pvfc.
    """
    from pvfc.config import load_scenario

    if path is None:
        raise ConfigError("pvfc drive needs a SCENARIO file")
    return load_scenario(path, overrides, allow_python=allow_python)
