"""Benchmark of ``pvfc sweep``: speed-up with 2 Dask workers vs 1, and the engine's overhead.

A 16-cell sweep of the paper's example (controller.Kv x estimator.type, sampled mode) runs three
ways; the simulated duration of a cell is calibrated first so that a cell takes ~1.5 s of wall
time (``--cell-seconds``; or fix it with ``--duration``), so that overhead does not dominate:

- ``loop``: a plain in-process loop calling :func:`pvfc.sweep.run_cell` on every cell (after
  one warm-up cell), nothing written;
- ``workers_1`` / ``workers_2``: :func:`pvfc.sweep.run_sweep` on a loopback ``LocalCluster``
  of 1 / 2 worker processes (started and warmed up first; its start-up time is reported
  separately), writing ``results.csv`` and the plot as a user's sweep does.

Reported: wall time of each mode (best and median of ``--repeat`` interleaved repetitions; the
best is the one least disturbed by other load), median/p95/max of the per-cell times, the cells'
CPU share (CPU time / wall time: below 1 when other processes took the cores), the speed-up
``workers_1 / workers_2`` (target >= 1.8 on a 2-core machine), and the engine's per-cell overhead
``(workers_1 - loop) / cells``, split into the time outside the cells (scheduling, pickling, the
CSV row with its fsync, the plot) and the cells' own slow-down in a worker process.

Usage::

    python benchmarks/bench_sweep.py [--tiny] [--repeat N] [--duration S | --cell-seconds S]
                                     [--json FILE] [--compare OLD.json]

``--tiny`` runs 4 short cells (a smoke test for CI, its figures mean little). The machine is
shared: other processes on it lower the speed-up; the load average is recorded with the result.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import cpu_model  # noqa: E402

GRID_FULL = {"controller.Kv": [3.0, 5.0, 8.0, 12.0],
             "estimator.type": ["filter", "difference", "dirty_derivative", "velocity"]}
GRID_TINY = {"controller.Kv": [3.0, 5.0], "estimator.type": ["filter", "velocity"]}
BASE = ["simulation.mode=sampled", "output.plots=false", "output.animation=false"]
TARGET_SPEEDUP = 1.8


def percentile(values: list[float], q: float) -> float:
    s = sorted(values)
    if not s:
        return float("nan")
    k = (len(s) - 1) * q
    lo, hi = int(k), min(int(k) + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (k - lo)


def stats(values: list[float]) -> dict[str, float]:
    return {"median": statistics.median(values), "p95": percentile(values, 0.95),
            "max": max(values), "mean": statistics.fmean(values)}


def cpu_pressure() -> float | None:
    """Linux PSI: % of the last 60 s in which runnable tasks waited for a CPU (None if absent)."""
    try:
        first = Path("/proc/pressure/cpu").read_text().splitlines()[0]
        return float(dict(kv.split("=") for kv in first.split()[1:])["avg60"])
    except (OSError, KeyError, ValueError, IndexError):
        return None


def machine() -> dict:
    import distributed
    import numpy

    import pvfc

    cpu = cpu_model()
    try:
        import psutil

        mem = psutil.virtual_memory().total
    except ImportError:  # pragma: no cover
        mem = None
    import pinocchio

    return {
        "date": datetime.now().astimezone().isoformat(timespec="seconds"),
        "platform": platform.platform(), "python": platform.python_version(), "cpu": cpu,
        "cores": os.cpu_count(), "usable_cores": len(os.sched_getaffinity(0)),
        "memory_bytes": mem, "load_average_start": list(os.getloadavg()),
        "cpu_pressure_avg60_start": cpu_pressure(),
        "pvfc": pvfc.__version__, "numpy": numpy.__version__, "pinocchio": pinocchio.__version__,
        "distributed": distributed.__version__,
    }


def _cells(rows) -> dict[str, dict[str, float]]:
    return {r["cell_id"]: {"time": r["cell_time"], "cpu": r["cpu_time"]} for r in rows}


def run_loop(cells) -> dict:
    from pvfc.sweep import run_cell

    run_cell(cells[0])  # warm-up: imports and first-run costs, as a warmed worker has them
    t0 = time.perf_counter()
    rows = [run_cell(c) for c in cells]
    wall = time.perf_counter() - t0
    bad = [r for r in rows if r["status"] != "ok"]
    if bad:
        raise SystemExit(f"bench: cell {bad[0]['cell_id']} failed: {bad[0]['error']}")
    return {"wall": wall, "cells": _cells(rows)}


def run_engine(grid, base, n_workers: int, warm_cell) -> dict:
    from distributed import Client

    from pvfc.sweep import local_cluster, read_results, run_cell, run_sweep

    t0 = time.perf_counter()
    with local_cluster(n_workers) as cluster:  # the cluster `pvfc sweep` itself starts
        client = Client(cluster)
        try:
            client.run(run_cell, warm_cell)  # every worker: imports and a first run
            startup = time.perf_counter() - t0
            with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
                t1 = time.perf_counter()
                report = run_sweep(None, grid, base_overrides=base, out_dir=tmp,
                                   scheduler=cluster.scheduler_address)
                wall = time.perf_counter() - t1
                rows = read_results(Path(tmp) / "results.csv")
        finally:
            client.close()
    if report.counts["ok"] != report.counts["total"]:
        raise SystemExit(f"bench: {n_workers} worker(s): {report.counts}")
    return {"wall": wall, "startup": startup, "workers": n_workers,
            "distinct_worker_processes": len({r["worker"] for r in rows}),
            "cells": _cells(rows)}


def calibrate(cell_seconds: float) -> float:
    """The simulated duration [s] that makes one cell take about ``cell_seconds`` of wall time."""
    from pvfc.sweep import plan_cells, run_cell

    probe = 2.0
    cell = plan_cells(None, {}, base_overrides=BASE + [f"simulation.duration={probe}"])[0]
    run_cell(cell)  # warm-up
    t = min(run_cell(cell)["cell_time"] for _ in range(2))
    return float(f"{probe * cell_seconds / t:.2g}")


def bench(tiny: bool, repeat: int = 1, duration: float | None = None,
          cell_seconds: float = 1.5) -> dict:
    # the plot's matplotlib import is paid before any timing, so no mode pays it alone
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.figure  # noqa: F401

    from pvfc.sweep import plan_cells

    grid = GRID_TINY if tiny else GRID_FULL
    if duration is None:
        duration = 0.2 if tiny else calibrate(cell_seconds)
    base = BASE + [f"simulation.duration={duration}"]
    cells = plan_cells(None, grid, base_overrides=base)
    warm = plan_cells(None, {}, base_overrides=BASE + ["simulation.duration=0.05"])[0]
    info = machine()
    runs: dict[str, list[dict]] = {"loop": [], "workers_1": [], "workers_2": []}
    for _ in range(repeat):  # interleaved, so a change of the machine's load hits every mode
        runs["loop"].append(run_loop(cells))
        for k in (1, 2):
            runs[f"workers_{k}"].append(run_engine(grid, base, k, warm))
    info["load_average_end"] = list(os.getloadavg())
    info["cpu_pressure_avg60_end"] = cpu_pressure()
    n = len(cells)
    # per mode the best repetition: the one least disturbed by other load on the machine
    modes = {m: min(rs, key=lambda d: d["wall"]) for m, rs in runs.items()}
    per_cell = [{"cell_id": c.cell_id, "overrides": dict(c.overrides),
                 **{m: modes[m]["cells"][c.cell_id]["time"] for m in modes}} for c in cells]
    out_modes = {}
    for m, d in modes.items():
        times = [v["time"] for v in d["cells"].values()]
        cpus = [v["cpu"] for v in d["cells"].values()]
        walls = [r["wall"] for r in runs[m]]
        out_modes[m] = {k: v for k, v in d.items() if k != "cells"}
        out_modes[m].update(
            wall_median=statistics.median(walls), walls=walls, cell_time=stats(times),
            cell_time_sum=sum(times),
            # CPU time / wall time of the cells: < 1 when other processes took the cores
            cpu_share=sum(cpus) / sum(times))
    rows = [{"mode": m, "wall_s": d["wall"], "wall_median_s": d["wall_median"],
             "startup_s": d.get("startup"), "cell_median_s": d["cell_time"]["median"],
             "cell_p95_s": d["cell_time"]["p95"], "cpu_share": d["cpu_share"],
             "processes": d.get("distinct_worker_processes", 1)} for m, d in out_modes.items()]
    w1, w2, loop = modes["workers_1"], modes["workers_2"], modes["loop"]
    speedup = w1["wall"] / w2["wall"]
    w1_cells = sum(v["time"] for v in w1["cells"].values())
    loop_cells = sum(v["time"] for v in loop["cells"].values())
    return {
        "benchmark": "sweep",
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "machine": info,
        "config": {"tiny": tiny, "cells": n, "grid": grid, "base_overrides": base,
                   "simulated_duration_s": duration, "repeat": repeat,
                   "target_cell_seconds": None if tiny else cell_seconds},
        "modes": out_modes,
        "speedup": speedup,
        "speedup_median": out_modes["workers_1"]["wall_median"]
        / out_modes["workers_2"]["wall_median"],
        "speedup_vs_loop": loop["wall"] / w2["wall"],
        "overhead_per_cell": (w1["wall"] - loop["wall"]) / n,
        # of which outside the cells (scheduling, transfer, CSV row + fsync, plot) ...
        "engine_overhead_per_cell": (w1["wall"] - w1_cells) / n,
        # ... and the cells' own slow-down in a worker process vs in-process
        "worker_cell_slowdown": w1_cells / loop_cells,
        "target_speedup": TARGET_SPEEDUP,
        "target_met": speedup >= TARGET_SPEEDUP,
        "columns": list(rows[0]),
        "rows": rows,  # the printed table, one row per mode
        "cells": per_cell,  # each cell's wall time [s] in each mode (best repetition)
    }


def print_table(r: dict) -> None:
    cfg = r["config"]
    m = r["machine"]
    load = m["load_average_start"][0], m["load_average_end"][0]
    psi = m.get("cpu_pressure_avg60_start"), m.get("cpu_pressure_avg60_end")
    psi_text = "" if None in psi else f", CPU pressure {psi[0]:.0f} % -> {psi[1]:.0f} %"
    print(f"sweep benchmark: {cfg['cells']} cells, {cfg['simulated_duration_s']:g} s simulated "
          f"each ({'tiny' if cfg['tiny'] else 'full'}), best of {cfg['repeat']}; load average "
          f"{load[0]:.2f} -> {load[1]:.2f}{psi_text}")
    print(f"{'mode':<11} {'wall [s]':>9} {'median [s]':>11} {'start-up [s]':>13} "
          f"{'cell median [s]':>16} {'cell p95 [s]':>13} {'CPU share':>10} {'processes':>10}")
    for row in r["rows"]:
        startup = "-" if row["startup_s"] is None else f"{row['startup_s']:.2f}"
        print(f"{row['mode']:<11} {row['wall_s']:>9.2f} {row['wall_median_s']:>11.2f} "
              f"{startup:>13} {row['cell_median_s']:>16.3f} {row['cell_p95_s']:>13.3f} "
              f"{row['cpu_share']:>10.2f} {row['processes']:>10}")
    met = "met" if r["target_met"] else "NOT met"
    print(f"speed-up 2 workers vs 1: {r['speedup']:.2f}x (target >= {r['target_speedup']}x: "
          f"{met}; median of repetitions {r['speedup_median']:.2f}x); vs the plain loop: "
          f"{r['speedup_vs_loop']:.2f}x")
    if r["modes"]["workers_2"]["cpu_share"] < 0.85:
        print("note: with 2 workers the cells got only "
              f"{100 * r['modes']['workers_2']['cpu_share']:.0f} % of a core each: other load on "
              "the machine, the speed-up is understated")
    print(f"engine overhead per cell (1 worker vs plain loop): "
          f"{1000 * r['overhead_per_cell']:.1f} ms, of which "
          f"{1000 * r['engine_overhead_per_cell']:.1f} ms outside the cells; the rest is the "
          f"cells' own time in a worker process vs in-process: "
          f"{100 * (r['worker_cell_slowdown'] - 1):+.1f} %")


def print_compare(new: dict, old: dict) -> None:
    def change(a: float, b: float) -> str:
        return f"{(b - a) / a * 100:+.1f} %" if a else "-"

    print(f"compared with {old.get('date', '?')}:")
    print(f"{'figure':<28} {'old':>10} {'new':>10} {'change':>9}")
    figures = [("speed-up [x]", old["speedup"], new["speedup"]),
               ("overhead per cell [ms]", 1000 * old["overhead_per_cell"],
                1000 * new["overhead_per_cell"])]
    if "engine_overhead_per_cell" in old:
        figures.append(("engine-only overhead [ms]", 1000 * old["engine_overhead_per_cell"],
                        1000 * new["engine_overhead_per_cell"]))
    for m in new["modes"]:
        if m in old.get("modes", {}):
            figures.append((f"{m} wall [s]", old["modes"][m]["wall"], new["modes"][m]["wall"]))
    for name, a, b in figures:
        print(f"{name:<28} {a:>10.3f} {b:>10.3f} {change(a, b):>9}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tiny", action="store_true", help="4 short cells: a quick smoke run")
    p.add_argument("--json", default=None, help="write the results as JSON here")
    p.add_argument("--compare", default=None, help="an earlier --json file to compare with")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time per cell [s] (default: calibrated to --cell-seconds)")
    p.add_argument("--cell-seconds", type=float, default=1.5,
                   help="wall time a cell should take when calibrating [s]")
    p.add_argument("--repeat", type=int, default=1,
                   help="repetitions of each mode (the median wall time is reported)")
    args = p.parse_args(argv)
    old = None
    if args.compare:
        try:
            old = json.loads(Path(args.compare).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            print(f"bench_sweep: --compare {args.compare}: {exc}", file=sys.stderr)
            return 2
    if args.repeat < 1:
        print("bench_sweep: --repeat must be >= 1", file=sys.stderr)
        return 2
    result = bench(args.tiny, args.repeat, args.duration, args.cell_seconds)
    print_table(result)
    if old is not None:
        print_compare(result, old)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
