"""Wall time and real-time factor of whole simulations (``pvfc.sim.simulate``).

Runs, each built from a scenario with ``pvfc.runner.build`` and timed around ``simulate()``
(sampled loop and ``_finish`` post-processing; no files written):

* the paper example (``fields/paper_circle.yaml``) in sampled mode, 2 s, T = 1 ms and 0.25 ms;
* ``panda`` with a ``circle3d`` field near its reference end-effector position, 2 s, T = 1 ms;
* the paper example in continuous mode as in the YAML (3 s, DOP853, rtol 1e-9).

Per run: ``wall_s`` (best of 5 repeats), ``loop_s`` (the closed loop alone, the summary's
``wall_time``), ``finish_s`` (the post-processing), ``cpu_s`` (process CPU time of the best
run: on a shared machine wall time includes waiting for a core), ``rtf`` = simulated time /
wall time (``rtf_cpu``: the same with the CPU time), and the plant accuracy it was run at:
``plant_error_rad`` = max |q - q_fine| against the same run with a 10x finer plant step
(``simulation.substeps = 10``).

Per sampled run also ``period_us`` = the closed loop's wall time per control period,
``floor_period_us`` = the Pinocchio calls one period makes (the step's floor as in
``bench_step.py`` plus the plant's 4 x substeps ABA calls), each timed alone at a state from the
middle of the run, and ``ratio`` = period_us / floor_period_us; the same by CPU time
(``period_cpu_us``: the process CPU time of the whole ``simulate()``, post-processing
included, per period: an upper bound; the floor by the thread's CPU time), blind to waiting
for a core on a loaded machine; ``load_1min`` the load average.

Gates (issue 14): ratio <= 2 for the paper example and panda at T = 1 ms (closed loop; the
post-processing ``finish_s`` is reported beside it; ``ratio_cpu``, which includes it, is
reported, not gated). Earlier targets: rtf >= 25 (paper at
T = 1 ms) and >= 10 (panda), kept in the table.

Usage: ``python benchmarks/bench_simulate.py [--tiny] [--json FILE] [--compare OLD.json]``
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

COLUMNS = ("run", "robot", "dof", "mode", "T_ms", "duration_s", "wall_s", "loop_s", "finish_s",
           "cpu_s", "rtf", "rtf_cpu", "period_us", "floor_period_us", "ratio", "period_cpu_us",
           "floor_period_cpu_us", "ratio_cpu", "plant_error_rad", "load_1min")
RATIO_LIMIT = 2.0
GATED = ("paper T=1ms", "panda T=1ms")
KEYS = ("run",)
TARGETS = {"paper T=1ms": 25.0, "panda T=1ms": 10.0}


def panda_overrides() -> list[str]:
    """--set overrides putting panda on a circle3d field near its reference tip position."""
    from pvfc.robot import load_robot

    r = load_robot("panda")
    p0 = r.ee_position(r.q_ref)
    c = (p0 + [0.0, 0.06, 0.0]).round(6).tolist()
    return ["robot.name=panda", "robot.q0=null",
            f"field={{type: circle3d, center: {c}, radius: 0.05}}"]


def timed(setup: Any, repeats: int) -> tuple[Any, float, float]:
    """Run ``simulate`` ``repeats`` times; (result, best wall [s], CPU time of that run [s])."""
    from pvfc.sim import simulate

    best = (None, float("inf"), 0.0)
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        res = simulate(setup.controller, setup.plant, setup.q0, setup.qdot0, setup.sim,
                       sensor=setup.sensor)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if wall < best[1]:
            best = (res, wall, cpu)
    return best


def period_floor(setup: Any, res: Any, timer: Any = None) -> float:
    """The Pinocchio calls of one control period [us]: step floor + 4 x substeps ABA calls."""
    timer = timer or C.time_call
    from bench_step import pinocchio_floor

    ctrl, plant = setup.controller, setup.plant
    i = res.t.size // 2
    q, qd, tau = res.q[i].copy(), res.qd[i].copy(), res.tau[i].copy()
    k = ctrl.resolve(q)
    a = ctrl.desired_acceleration(q, k)
    floor = sum(pinocchio_floor(ctrl, q, k.omega_d, a, timer=timer).values())
    ws = plant._ws
    if ws._identity:  # what the loop calls: Pinocchio's ABA itself
        import pinocchio as pin

        model, data = ws._model, ws._data
        aba = timer(lambda: pin.aba(model, data, q, qd, tau), number=2000, repeat=5)
    else:
        fd = ws.forward_dynamics_at
        aba = timer(lambda: fd(q, qd, tau), number=2000, repeat=5)
    return floor + 4 * setup.sim.substeps * aba


def run_case(name: str, overrides: list[str], repeats: int, accuracy: bool) -> dict[str, Any]:
    """One row: build the scenario, time simulate(), compare with a 10x finer plant step."""
    from pvfc.config import load_scenario
    from pvfc.runner import build

    setup = build(load_scenario(None, overrides))
    res, wall, cpu = timed(setup, repeats)
    m = res.metrics
    err = None
    if accuracy and setup.sim.mode == "sampled":
        finer = f"simulation.substeps={10 * setup.sim.substeps}"
        fine = build(load_scenario(None, [*overrides, finer]))
        rf, _, _ = timed(fine, 1)
        k = min(res.q.shape[0], rf.q.shape[0])
        err = float(np.max(np.abs(res.q[:k] - rf.q[:k])))
    dur = float(res.t[-1])
    period = floor_period = ratio = period_cpu = floor_cpu = ratio_cpu = None
    if setup.sim.mode == "sampled":
        steps = max(res.t.size - 1, 1)
        period = m.wall_time / steps * 1e6
        floor_period = period_floor(setup, res)
        ratio = period / floor_period
        # CPU time of the whole simulate() (finish included: an upper bound) per period
        period_cpu = cpu / steps * 1e6
        floor_cpu = period_floor(setup, res, timer=C.cpu_call)
        ratio_cpu = period_cpu / floor_cpu
    load = C._loadavg()
    return {
        "run": name, "robot": setup.robot.name, "dof": setup.robot.n, "mode": setup.sim.mode,
        "T_ms": setup.sim.control_period * 1e3, "duration_s": dur,
        "wall_s": wall, "loop_s": m.wall_time, "finish_s": wall - m.wall_time, "cpu_s": cpu,
        "rtf": dur / wall, "rtf_cpu": dur / cpu if cpu > 0 else None,
        "rtf_loop": m.real_time_factor, "plant_error_rad": err,
        "period_us": period, "floor_period_us": floor_period, "ratio": ratio,
        "period_cpu_us": period_cpu, "floor_period_cpu_us": floor_cpu, "ratio_cpu": ratio_cpu,
        "load_1min": None if load is None else load[0],
        "samples": int(res.t.size), "diverged": bool(res.diverged),
        "contour_error_rms_m": m.contour_error_rms,
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the benchmark; return the JSON payload."""
    args = C.parse(__doc__.splitlines()[0], argv)
    info = C.machine_info()
    dur, repeats = (0.05, 1) if args.tiny else (2.0, 5)
    sampled = ["simulation.mode=sampled", f"simulation.duration={dur}"]
    cases = [
        ("paper T=1ms", [*sampled, "simulation.control_period=0.001"], True),
        ("paper T=0.25ms", [*sampled, "simulation.control_period=0.00025"], True),
        ("panda T=1ms", [*sampled, "simulation.control_period=0.001", *panda_overrides()], True),
        ("paper continuous", [f"simulation.duration={0.05 if args.tiny else 3.0}"], False),
    ]
    # warm-up: the compiled kernels' first call loads (or compiles) them once per process
    run_case("warm-up", [*sampled[:1], "simulation.duration=0.01", *panda_overrides()], 1, False)
    run_case("warm-up", [*sampled[:1], "simulation.duration=0.01"], 1, False)
    rows = []
    for name, over, acc in cases:
        C.log(f"simulate: {name}")
        rows.append(run_case(name, over, repeats, acc))
    targets = [
        C.target(f"closed-loop period / Pinocchio calls, {r['run']} ({r['period_us']:.2f} us vs "
                 f"{r['floor_period_us']:.2f} us)", r["ratio"], f"<= {RATIO_LIMIT:g}",
                 r["ratio"] <= RATIO_LIMIT)
        for r in rows if r["run"] in GATED
    ] + [
        C.target(f"real-time factor, {r['run']}", r["rtf"], f">= {TARGETS[r['run']]:g}",
                 r["rtf"] >= TARGETS[r["run"]])
        for r in rows if r["run"] in TARGETS
    ]
    return C.finish(args, "simulate", rows, COLUMNS, KEYS, {"targets": targets}, info)


if __name__ == "__main__":
    main()
