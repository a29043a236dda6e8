"""pvfc's step inside libfranka's torque loop, beside a zero-torque loop, on franka-sim.

Usage::

    python benchmarks/bench_hardware.py [--tiny] [--seconds S] [--json FILE]

On franka-sim 1.1.7 with its communication constraints and motion limits enforced (the FCI's
reflexes; environment made by ``.ci/sims``), in one run and one simulator process:

* ``zero torque``: ``start_torque_control()`` then ``readOnce()`` / ``writeOnce(Torques(0))``
  for S seconds of robot time: what the cycle costs without a law (the reference);
* ``pvfc``: ``pvfc drive`` (:func:`pvfc.drive.drive`) of ``fields/panda_circle3d.yaml`` on the
  FR3 of franky-sim's ``assets/fr3.urdf`` (fingers locked, gains automatic, the field placed from
  the measured posture) for S seconds: the step's compute time from the state read to the
  command written (law, hardware profile, ``writeOnce``).

Rows: cycles, late cycles (robot-clock period > 1.5 ms) and lost cycles, compute p50 / p99 /
p99.9 / max [us] and its ratio to the zero-torque loop's, the first cycle's compute time and its
ratio to the median (target <= 2; the median over the runs; the first command is the profile's
zero torque, written before the law's first step, whose time is ``first_step_us``), the contour
error, and the simulator's own rate (robot time over wall time; franka-sim paces itself at 1 kHz
and reports when it falls behind). Figures on a
shared machine include preemption by other processes: the load average is recorded.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
import _common as C  # noqa: E402

from pvfc.drivers import simulators  # noqa: E402

SCENARIO = Path(__file__).resolve().parent.parent / "fields" / "panda_circle3d.yaml"


def zero_torque_loop(seconds: float) -> dict:
    """Cycles of readOnce / writeOnce(zero torque); compute = read return to write return."""
    import pylibfranka as pl

    robot = pl.Robot("127.0.0.1", pl.RealtimeConfig.kIgnore)
    n = max(int(round(seconds / 1e-3)), 10)
    comp = np.empty(n)
    dts = np.empty(n)
    ctrl = robot.start_torque_control()
    s, _ = ctrl.readOnce()
    t_prev = s.time.to_sec()
    zero = [0.0] * 7
    wall0 = time.perf_counter()
    perf = time.perf_counter
    for k in range(n):
        s, _ = ctrl.readOnce()
        a = perf()
        q = np.array(s.q)  # what a law reads, for a fair reference
        ctrl.writeOnce(pl.Torques(zero))
        comp[k] = perf() - a
        t = s.time.to_sec()
        dts[k] = t - t_prev
        t_prev = t
        del q
    cmd = pl.Torques(zero)
    cmd.motion_finished = True
    ctrl.writeOnce(cmd)
    wall = time.perf_counter() - wall0
    robot.stop()
    del robot
    return {"compute": comp, "dt": dts, "robot_time": float(dts.sum()), "wall": wall}


def pvfc_loop(seconds: float) -> dict:
    """``pvfc drive`` of the FR3 circle for ``seconds`` of robot time (outputs not written)."""
    from pvfc.config import load_scenario
    from pvfc.drive import drive
    from pvfc.drivers.franka import FrankaDriver

    urdf = simulators.franky_assets() / "fr3.urdf"
    scn = load_scenario(SCENARIO, [
        f"robot.urdf={urdf}", "robot.name=null", "robot.ee_frame=fr3_hand_tcp",
        "robot.lock_joints=[fr3_finger_joint1, fr3_finger_joint2]", "robot.q0=null",
        "field.center=auto", "controller.Kv=null", "controller.A=null",
        f"simulation.duration={seconds}"])
    w = time.perf_counter()
    o = drive(scn, FrankaDriver("127.0.0.1"), None, write=False)
    wall = time.perf_counter() - w
    rec = o.record
    return {"compute": rec.compute, "dt": rec.robot_dt, "robot_time": float(rec.robot_dt.sum()),
            "wall": wall, "exit": o.code, "summary": o.summary, "message": o.message}


def row(name: str, r: dict, ref_p50: float | None) -> dict:
    c = r["compute"] * 1e6
    dt = r["dt"][1:]
    late = dt > 1.5e-3
    p50 = float(np.percentile(c, 50))
    out = {
        "loop": name, "cycles": int(c.size), "late_cycles": int(np.count_nonzero(late)),
        "lost_cycles": int(np.sum(np.maximum(np.rint(dt[late] / 1e-3) - 1, 1))) if late.any()
        else 0,
        "compute_p50_us": p50, "compute_p99_us": float(np.percentile(c, 99)),
        "compute_p99.9_us": float(np.percentile(c, 99.9)), "compute_max_us": float(c.max()),
        "p50_over_zero_torque": p50 / ref_p50 if ref_p50 else 1.0,
        "first_us": float(c[0]), "first_over_median": float(c[0] / p50),
        "sim_rate": r["robot_time"] / r["wall"] if r["wall"] > 0 else math.nan,
        "contour_error_rms_mm": None, "exit": None,
    }
    if "summary" in r:
        s = r["summary"]
        out["contour_error_rms_mm"] = 1e3 * s["contour_error_rms"]
        out["exit"] = r["exit"]
        out["torque_rate_peak"] = s["driver"]["torque_rate_peak"]
        out["first_step_us"] = 1e6 * s["driver"]["first_step"]
    return out


def main(argv=None) -> int:
    def extend(p):
        p.add_argument("--seconds", type=float, default=5.0, help="robot-time seconds per loop")
        p.add_argument("--repeats", type=int, default=3, help="runs of each loop (alternated)")
        p.add_argument("--running", action="store_true", help="use the franka-sim already "
                       "listening on port 1337 (the hardware tests' fixture) instead of starting "
                       "one")

    args = C.parse(__doc__.splitlines()[0], argv, extend=extend)
    if not simulators.available("franka") or not simulators.available("franky"):
        print(f"bench_hardware: the simulators are not installed under "
              f"{simulators.sims_root()}: run .ci/sims", file=sys.stderr)
        return 2
    seconds = 0.5 if args.tiny else args.seconds
    info = C.machine_info()
    log = Path(os.environ.get("TMPDIR", "/tmp")) / "pvfc-bench-franka-sim.log"
    sim = contextlib.nullcontext() if args.running else simulators.Simulator("franka", log=log)
    repeats = 1 if args.tiny else args.repeats
    rows = []
    with sim:
        for k in range(repeats):  # alternated: both loops see the same machine state
            C.log(f"hardware: zero-torque loop, {seconds:g} s ({k + 1}/{repeats})")
            zero = zero_torque_loop(seconds)
            C.log(f"hardware: pvfc loop, {seconds:g} s ({k + 1}/{repeats})")
            law = pvfc_loop(seconds)
            ref = row("zero torque", zero, None)
            rows += [dict(ref, run=k + 1), dict(row("pvfc", law, ref["compute_p50_us"]),
                                                run=k + 1)]
    slow = [] if args.running else \
        [ln for ln in log.read_text(errors="replace").splitlines() if "real time" in ln]
    firsts = [r["first_over_median"] for r in rows if r["loop"] == "pvfc"]
    first = float(np.median(firsts))
    zeros = [r["first_over_median"] for r in rows if r["loop"] == "zero torque"]
    targets = [C.target(f"first cycle's compute time / median, pvfc loop (median of {repeats} "
                        f"runs; zero-torque loop: {float(np.median(zeros)):.2f})", first, "<= 2",
                        first <= 2.0)]
    C.finish(args, "hardware", rows,
             ["loop", "run", "cycles", "late_cycles", "lost_cycles", "compute_p50_us",
              "compute_p99_us", "compute_p99.9_us", "compute_max_us", "p50_over_zero_torque",
              "first_us", "first_over_median", "first_step_us", "sim_rate",
              "contour_error_rms_mm", "exit"],
             ["loop", "run"], info=info,
             extra={"targets": targets, "simulator": "franka-sim 1.1.7 (mujoco, "
                    "--enforce-comm-constraints --enforce-motion-limits)",
                    "simulator_rate_warnings": slow[-5:],
                    "simulator_rate_warning_count": len(slow), "pvfc_message": law["message"]})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
