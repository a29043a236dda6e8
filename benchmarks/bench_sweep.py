"""Benchmark of ``pvfc sweep``: speed-up with 2 Dask workers vs 1, and the engine's overhead.

A 16-cell sweep of the paper's example (controller.Kv x estimator.type, sampled mode, ~1-2 s of
wall time a cell) runs three ways:

- ``loop``: a plain in-process loop calling :func:`pvfc.sweep.run_cell` on every cell (after
  one warm-up cell), nothing written;
- ``workers_1`` / ``workers_2``: :func:`pvfc.sweep.run_sweep` on a loopback ``LocalCluster``
  of 1 / 2 worker processes (started and warmed up first; its start-up time is reported
  separately), writing ``results.csv`` and the plot as a user's sweep does.

Reported: wall time of each mode, median/p95/max of the per-cell times, the speed-up
``workers_1 / workers_2`` (target >= 1.8 on a 2-core machine), and the engine's per-cell overhead
``(workers_1 - loop) / cells`` (scheduling, pickling, the CSV row with its fsync, the plot).

Usage::

    python benchmarks/bench_sweep.py [--tiny] [--json FILE] [--compare OLD.json]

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


def machine() -> dict:
    import distributed
    import numpy

    import pvfc

    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        import psutil

        mem = psutil.virtual_memory().total
    except ImportError:  # pragma: no cover
        mem = None
    return {
        "platform": platform.platform(), "python": platform.python_version(), "cpu": cpu,
        "cores": os.cpu_count(), "usable_cores": len(os.sched_getaffinity(0)),
        "memory_bytes": mem, "load_average_start": list(os.getloadavg()),
        "pvfc": pvfc.__version__, "numpy": numpy.__version__,
        "distributed": distributed.__version__,
    }


def run_loop(cells) -> dict:
    from pvfc.sweep import run_cell

    run_cell(cells[0])  # warm-up: imports and first-run costs, as a warmed worker has them
    t0 = time.perf_counter()
    rows = [run_cell(c) for c in cells]
    wall = time.perf_counter() - t0
    bad = [r for r in rows if r["status"] != "ok"]
    if bad:
        raise SystemExit(f"bench: cell {bad[0]['cell_id']} failed: {bad[0]['error']}")
    return {"wall": wall, "cells": {r["cell_id"]: r["cell_time"] for r in rows}}


def run_engine(grid, base, n_workers: int, warm_cell) -> dict:
    from distributed import Client, LocalCluster

    from pvfc.sweep import read_results, run_cell, run_sweep

    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address=None)
    try:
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
    finally:
        cluster.close()
    if report.counts["ok"] != report.counts["total"]:
        raise SystemExit(f"bench: {n_workers} worker(s): {report.counts}")
    return {"wall": wall, "startup": startup, "workers": n_workers,
            "distinct_worker_processes": len({r["worker"] for r in rows}),
            "cells": {r["cell_id"]: r["cell_time"] for r in rows}}


def bench(tiny: bool) -> dict:
    # the plot's matplotlib import is paid before any timing, so no mode pays it alone
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.figure  # noqa: F401

    from pvfc.sweep import plan_cells

    grid = GRID_TINY if tiny else GRID_FULL
    duration = 0.2 if tiny else 6.0
    base = BASE + [f"simulation.duration={duration}"]
    cells = plan_cells(None, grid, base_overrides=base)
    warm = plan_cells(None, {}, base_overrides=BASE + ["simulation.duration=0.05"])[0]
    info = machine()
    modes = {"loop": run_loop(cells)}
    for n in (1, 2):
        modes[f"workers_{n}"] = run_engine(grid, base, n, warm)
    info["load_average_end"] = list(os.getloadavg())
    n = len(cells)
    rows = []
    for c in cells:
        rows.append({"cell_id": c.cell_id, "overrides": dict(c.overrides),
                     **{m: modes[m]["cells"][c.cell_id] for m in modes}})
    out_modes = {}
    for m, d in modes.items():
        out_modes[m] = {k: v for k, v in d.items() if k != "cells"}
        out_modes[m]["cell_time"] = stats(list(d["cells"].values()))
    speedup = modes["workers_1"]["wall"] / modes["workers_2"]["wall"]
    return {
        "benchmark": "sweep",
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "machine": info,
        "config": {"tiny": tiny, "cells": n, "grid": grid, "base_overrides": base,
                   "simulated_duration_s": duration},
        "modes": out_modes,
        "speedup": speedup,
        "speedup_vs_loop": modes["loop"]["wall"] / modes["workers_2"]["wall"],
        "overhead_per_cell": (modes["workers_1"]["wall"] - modes["loop"]["wall"]) / n,
        "target_speedup": TARGET_SPEEDUP,
        "target_met": speedup >= TARGET_SPEEDUP,
        "rows": rows,
    }


def print_table(r: dict) -> None:
    cfg = r["config"]
    print(f"sweep benchmark: {cfg['cells']} cells, {cfg['simulated_duration_s']:g} s simulated "
          f"each ({'tiny' if cfg['tiny'] else 'full'}); load average "
          f"{r['machine']['load_average_start'][0]:.2f} -> {r['machine']['load_average_end'][0]:.2f}")
    print(f"{'mode':<11} {'wall [s]':>9} {'start-up [s]':>13} {'cell median [s]':>16} "
          f"{'cell p95 [s]':>13} {'processes':>10}")
    for m, d in r["modes"].items():
        startup = f"{d['startup']:.2f}" if "startup" in d else "-"
        procs = str(d.get("distinct_worker_processes", 1))
        print(f"{m:<11} {d['wall']:>9.2f} {startup:>13} {d['cell_time']['median']:>16.3f} "
              f"{d['cell_time']['p95']:>13.3f} {procs:>10}")
    met = "met" if r["target_met"] else "NOT met"
    print(f"speed-up 2 workers vs 1: {r['speedup']:.2f}x (target >= {r['target_speedup']}x: "
          f"{met}); vs the plain loop: {r['speedup_vs_loop']:.2f}x")
    print(f"engine overhead per cell (1 worker vs plain loop): "
          f"{1000 * r['overhead_per_cell']:.1f} ms")


def print_compare(new: dict, old: dict) -> None:
    def change(a: float, b: float) -> str:
        return f"{(b - a) / a * 100:+.1f} %" if a else "-"

    print(f"compared with {old.get('date', '?')}:")
    print(f"{'figure':<28} {'old':>10} {'new':>10} {'change':>9}")
    figures = [("speed-up [x]", old["speedup"], new["speedup"]),
               ("overhead per cell [ms]", 1000 * old["overhead_per_cell"],
                1000 * new["overhead_per_cell"])]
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
    args = p.parse_args(argv)
    old = None
    if args.compare:
        try:
            old = json.loads(Path(args.compare).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            print(f"bench_sweep: --compare {args.compare}: {exc}", file=sys.stderr)
            return 2
    result = bench(args.tiny)
    print_table(result)
    if old is not None:
        print_compare(result, old)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
