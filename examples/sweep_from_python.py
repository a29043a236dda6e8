"""A parameter sweep from Python: one ``pvfc.run`` per value, the figures in a table.

``pvfc sweep`` runs grids on Dask and resumes; for a handful of runs a loop is enough, and it
keeps every :class:`pvfc.result.Result` in memory (for ``result.to_dataframe()`` or
``result.plot()``). Here: the paper's example in sampled mode, the velocity-loop gain K_v
[N m] over a few values, the contour error RMS [m] and the convergence time [s] of each::

    python examples/sweep_from_python.py                  # 2 s runs
    python examples/sweep_from_python.py --duration 0.5   # shorter (the test suite: 0.3 s)
"""

from __future__ import annotations

import argparse

import pvfc

#: the gains swept [N m] (the paper uses 5; the automatic gain of the 2-link arm is ~8 / 0.3)
KV_VALUES = (1.0, 5.0, 20.0)


def main(argv=None) -> int:
    """Run the sweep and print one line per gain."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=2.0, help="simulated time per run [s]")
    args = p.parse_args(argv)
    base = {"simulation.mode": "sampled", "simulation.duration": args.duration}
    results = {}
    for kv in KV_VALUES:
        results[kv] = pvfc.run(None, {**base, "controller.Kv": kv})  # nothing written to disk
    print(f"{'Kv [N m]':>9}  {'contour error RMS [mm]':>22}  {'converged at [s]':>16}")
    for kv, r in results.items():
        s = r.summary
        when = "-" if s["convergence_time"] is None else f"{s['convergence_time']:.3f}"
        print(f"{kv:>9g}  {s['contour_error_rms'] * 1e3:>22.4g}  {when:>16}")
    best = min(results, key=lambda kv: results[kv].summary["contour_error_rms"])
    print(f"ran {len(results)} runs of {args.duration:g} s; lowest contour error at Kv = {best:g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
