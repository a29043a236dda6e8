"""Peak memory (RSS) of long runs, with and without logging decimation.

Each measurement runs in a fresh Python subprocess: it builds the paper example in sampled
mode at T = 0.25 ms, runs ``simulate()`` (the summary is computed, no file is written) and
reports its peak resident set size (``resource.getrusage``; ``psutil`` for the RSS before the
run). Runs: 2 s and 60 s, each with ``output.log_every = 1`` and with decimation chosen so that
the 60-s run logs about as many samples as the 2-s run (``log_every = 30``).

Target (issue): the 60-s run with decimation peaks under 2x the 2-s run's peak.

Usage: ``python benchmarks/bench_memory.py [--tiny] [--json FILE] [--compare OLD.json]``
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

COLUMNS = ("run", "duration_s", "log_every", "samples_logged", "rss_before_mb", "peak_rss_mb",
           "peak_minus_before_mb", "wall_s")
KEYS = ("run",)
PERIOD = 0.00025

CHILD = textwrap.dedent(
    """
    import json, resource, sys, time
    import psutil
    from pvfc.config import load_scenario
    from pvfc.runner import build
    from pvfc.sim import simulate
    duration, log_every, period = float(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
    setup = build(load_scenario(None, [
        "simulation.mode=sampled", f"simulation.duration={duration}",
        f"simulation.control_period={period}", f"output.log_every={log_every}"]))
    before = psutil.Process().memory_info().rss
    t0 = time.perf_counter()
    res = simulate(setup.controller, setup.plant, setup.q0, setup.qdot0, setup.sim,
                   sensor=setup.sensor)
    wall = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: kB
    print(json.dumps({"before": before, "peak": peak, "samples": int(res.t.size),
                      "wall": wall, "diverged": bool(res.diverged)}))
    """
)


def measure(duration: float, log_every: int) -> dict[str, Any]:
    """Run one simulation in a fresh interpreter; its memory figures."""
    out = subprocess.run([sys.executable, "-c", CHILD, str(duration), str(log_every),
                          str(PERIOD)], capture_output=True, text=True, check=True)
    data = json.loads(out.stdout.strip().splitlines()[-1])
    mb = 1024.0 * 1024.0
    return {
        "duration_s": duration, "log_every": log_every, "samples_logged": data["samples"],
        "rss_before_mb": data["before"] / mb, "peak_rss_mb": data["peak"] / mb,
        "peak_minus_before_mb": (data["peak"] - data["before"]) / mb, "wall_s": data["wall"],
        "diverged": data["diverged"],
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the benchmark; return the JSON payload."""
    args = C.parse(__doc__.splitlines()[0], argv)
    info = C.machine_info()
    short, long = (0.02, 0.2) if args.tiny else (2.0, 60.0)
    decim = max(1, round(long / short))
    runs = [("short", short, 1), ("long", long, 1), ("long decimated", long, decim)]
    rows = []
    for name, dur, every in runs:
        C.log(f"memory: {name} ({dur} s, log_every {every})")
        rows.append({"run": name, **measure(dur, every)})
    base = rows[0]["peak_rss_mb"]
    ratio_dec = rows[2]["peak_rss_mb"] / base
    ratio_full = rows[1]["peak_rss_mb"] / base
    targets = [C.target(f"peak RSS {long:g}-s run (log_every {decim}) / {short:g}-s run",
                        ratio_dec, "< 2", ratio_dec < 2.0)]
    extra = {"targets": targets, "ratio_long_decimated": ratio_dec, "ratio_long_full": ratio_full,
             "control_period_s": PERIOD, "robot": "paper_2link", "dof": 2}
    for r in rows:
        r.update(robot="paper_2link", dof=2)
    return C.finish(args, "memory", rows, COLUMNS, KEYS, extra, info)


if __name__ == "__main__":
    main()
