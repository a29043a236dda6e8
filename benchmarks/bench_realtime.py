"""Real-time loop: does the step meet a 1 kHz (and a 4 kHz) deadline on the wall clock?

``pvfc run --realtime`` for the paper's arm (its Section 5 circle) and the Panda
(``fields/panda_circle3d.yaml``) at T = 1 ms and T = 0.25 ms, each for ``--seconds`` (10 s) of
wall-clock time, spinning on :class:`pvfc.sim.realtime.WallClock` with the safety layer on (the
real-time default; its watchdog's stop threshold and its glitch filter's speed raised out of
the way so that a stall is measured, not ended -- on a loaded machine a stall of tens of ms under
a held torque moves the arm faster than the filter's physical bound and it stops the run, as it
should on a robot; ``late_samples`` counts the samples later than 2.5 T, ``message`` says why a
run ended early) and the late-torque
policy ``hold``. Reported per run: the step's compute time
from measurement to torque (p50, p99, max) [us] and p99 as a fraction of T, the wake-up jitter
(p99, max) [us], the overrun count (steps that finished after the next tick), the ticks lost,
the achieved mean period, the median of the same safety + law step called back to back without
the clock just before the run (``reference_p50_us``: the ratio says what the clock and the
machine's load add), and the load average (1 min) at start and end: the machine is shared,
so the overrun figures depend on what else runs.

The simulated plant is integrated inside the loop (between the wake-up and the measurement): on a
real arm that time is free, here it shortens what is left of the period.

Target (issue 15): the paper's arm at 1 kHz has 0 overruns in 10 s when the load average is
below 1; with a higher load the figure is recorded as "not met" with the load.

Usage::

    python benchmarks/bench_realtime.py [--tiny] [--seconds S] [--json FILE]
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

ROOT = C.HERE.parent
RUNS = [("paper_2link", None), ("panda", ROOT / "fields" / "panda_circle3d.yaml")]
PERIODS = (1e-3, 2.5e-4)


def reference_us(scn, T: float, calls: int = 2000) -> float:
    """Median wall time [us] of the layer's step (safety + law) called back to back at q0: the
    same work as one real-time sample without the clock, measured just before the run."""
    import time

    from pvfc.runner import build

    setup = build(scn)
    layer, q = setup.safety, setup.q0
    layer.reset(q)
    times = []
    for _ in range(calls):
        t = time.perf_counter()
        layer.step(q, T)
        times.append(time.perf_counter() - t)
    times.sort()
    return 1e6 * times[len(times) // 2]


def one(robot: str, scenario, T: float, seconds: float, calls: int = 2000) -> dict:
    from pvfc.config import load_scenario
    from pvfc.runner import run

    load0 = os.getloadavg()[0]
    scn = load_scenario(scenario, [
        "output.plots=false", "output.animation=false", "simulation.mode=sampled",
        "simulation.realtime.enabled=true", f"simulation.control_period={T}",
        f"simulation.duration={seconds}", "simulation.realtime.max_duration=" + str(
            3 * seconds + 5), "safety.watchdog_stop=1e9", "safety.glitch_speed=1e6"])
    ref = reference_us(scn, T, calls)
    res = run(scn).result
    rt = res.realtime
    load1 = os.getloadavg()[0]
    return {
        "robot": robot, "dof": res.q.shape[1], "T_us": T * 1e6, "seconds": seconds,
        "samples": rt["samples"], "ticks": rt["ticks"],
        "compute_p50_us": rt["compute"]["p50"] * 1e6, "compute_p99_us": rt["compute"]["p99"] * 1e6,
        "compute_max_us": rt["compute"]["max"] * 1e6,
        "p99_over_T": rt["compute"]["p99"] / T, "reference_p50_us": ref,
        "p50_over_reference": rt["compute"]["p50"] * 1e6 / ref,
        "jitter_p99_us": rt["jitter"]["p99"] * 1e6, "jitter_max_us": rt["jitter"]["max"] * 1e6,
        "overruns": rt["overruns"], "ticks_lost": rt["ticks_lost"],
        "period_mean_us": rt["period_mean"] * 1e6, "load_start": load0, "load_end": load1,
        "late_samples": res.safety["counts"]["Watchdog"], "message": res.message,
    }


def main(argv=None) -> int:
    args = C.parse(__doc__.splitlines()[0], argv, extend=lambda p: p.add_argument(
        "--seconds", type=float, default=10.0, help="wall-clock seconds per run"))
    info = C.machine_info()
    seconds = 0.1 if args.tiny else args.seconds
    rows = []
    # warm-up, not reported: in every measurement the first real-time run of a process stalled
    # once for 11-16 ms (1-2 overruns at 1 kHz; the step itself never took over 0.6 ms) and the
    # same run after this 1-s warm-up did not: a one-time cost of the process, not of the loop
    one(*RUNS[0], PERIODS[0], min(1.0, seconds), 200)
    for robot, scenario in RUNS:
        for T in PERIODS:
            C.log(f"realtime: {robot} T = {T * 1e6:g} us for {seconds:g} s")
            rows.append(one(robot, scenario, T, seconds, 200 if args.tiny else 2000))
    paper = next(r for r in rows if r["robot"] == "paper_2link" and r["T_us"] == 1000.0)
    load = max(paper["load_start"], paper["load_end"])
    met = paper["overruns"] == 0 and load < 1.0
    limit = "0 overruns in 10 s at load < 1"
    targets = [C.target("paper arm, 1 kHz: overruns in "
                        f"{seconds:g} s (load {paper['load_start']:.2f}..{paper['load_end']:.2f})",
                        paper["overruns"], limit,
                        met if load < 1.0 else False)]
    C.finish(args, "realtime", rows,
             ["robot", "dof", "T_us", "samples", "reference_p50_us", "compute_p50_us",
              "p50_over_reference", "compute_p99_us",
              "compute_max_us", "p99_over_T", "jitter_p99_us", "overruns", "ticks_lost",
              "late_samples", "message",
              "period_mean_us", "load_start", "load_end"], ["robot", "T_us"],
             extra={"targets": targets,
                    "note": ("not met: load average above 1 on the shared machine"
                             if load >= 1.0 else "")}, info=info)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
