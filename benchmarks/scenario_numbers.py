"""Every bundled scenario (``fields/*.yaml``) run as written: the figures the docs quote.

For each scenario: field and contour error RMS over the last half, torque peaks, the robust
convergence time (:mod:`pvfc.verdict`), ``converged`` and the fraction of samples the joint
velocity limits slowed down. Written to ``benchmarks/results/scenario_numbers.json``; with
``--compare OLD.json`` it also reports which figures moved beyond 3 significant figures.

Usage::

    python benchmarks/scenario_numbers.py [--json FILE] [--duration S] [--compare OLD.json]
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / "results"
KEYS = ("field_error_rms", "contour_error_rms", "torque_peak", "convergence_time", "converged",
        "velocity_scaled_fraction")


def figures(duration: float | None) -> dict[str, dict[str, Any]]:
    """Run every bundled scenario once; the figures by scenario name."""
    from pvfc.config import bundled_scenarios, load_scenario
    from pvfc.runner import run

    out = {}
    for p in bundled_scenarios():
        sets = ["output.plots=false", "output.animation=false"]
        if duration is not None:
            sets.append(f"simulation.duration={duration}")
        print(f"running {p.stem} ...", file=sys.stderr, flush=True)
        m = run(load_scenario(p, sets)).result.metrics
        out[p.stem] = {k: getattr(m, k) for k in KEYS}
    return out


def _same3(a: Any, b: Any) -> bool:
    if isinstance(a, list):
        return len(a) == len(b) and all(_same3(x, y) for x, y in zip(a, b, strict=True))
    if a is None or b is None or isinstance(a, bool):
        return a == b
    return float(f"{a:.3g}") == float(f"{b:.3g}")


def main(argv: list[str] | None = None) -> int:
    """Run and write the figures; exit 1 if a compared figure moved."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", default=str(RESULTS / "scenario_numbers.json"))
    p.add_argument("--duration", type=float, default=None)
    p.add_argument("--compare", default=None)
    args = p.parse_args(argv)
    logging.disable(logging.WARNING)
    rows = figures(args.duration)
    Path(args.json).write_text(json.dumps({"duration_override": args.duration,
                                           "load_average": list(os.getloadavg()),
                                           "scenarios": rows}, indent=2) + "\n")
    moved = 0
    if args.compare:
        old = json.loads(Path(args.compare).read_text())
        old = old.get("scenarios", old)
        for name, row in rows.items():
            for k in ("field_error_rms", "contour_error_rms", "torque_peak", "convergence_time"):
                if name in old and not _same3(old[name].get(k), row[k]):
                    moved += 1
                    print(f"{name}: {k} {old[name].get(k)} -> {row[k]}")
        print(f"{moved} figures moved beyond 3 significant figures")
    for name, row in rows.items():
        print(f"{name:24s} field {row['field_error_rms']:.3g} m/s, contour "
              f"{1e3 * row['contour_error_rms']:.3g} mm, convergence {row['convergence_time']} s, "
              f"converged {row['converged']}, "
              f"velocity-limited {row['velocity_scaled_fraction']:.3g}")
    return 1 if moved else 0


if __name__ == "__main__":
    raise SystemExit(main())
