"""Start-up time of the ``pvfc`` command: ``pvfc --help`` and ``pvfc validate`` in fresh processes.

Each case is a fresh Python process, timed from the parent (wall clock, ``subprocess.run``):

* ``python -c pass``: the interpreter alone (the floor every command pays);
* ``import numpy, pinocchio``: the two libraries every run needs (what pvfc cannot avoid);
* ``pvfc --help``: ``python -m pvfc --help`` (argument parsing only: pvfc must not import its
  numerical stack for it);
* ``pvfc validate``: ``python -m pvfc validate`` of the bundled paper scenario
  (``fields/paper_circle.yaml``): parse the YAML and build every object, no simulation.

The cases run interleaved (round robin, ``--repeats`` rounds after one untimed warm-up round
that fills the OS file cache and numba's kernel cache), so a change in the machine's load
touches every case alike; per case the median and the minimum over the rounds, and the ratio
of the median to each reference's median measured in the same run (``ratio_to_python``,
``ratio_to_imports``). ``--baseline DIR`` also times every case with ``PYTHONPATH=DIR`` (another
checkout, e.g. the tree before a refactor), interleaved with this one, and reports
``ratio_to_baseline`` (this tree's median / the baseline's, same case).

``--tiny`` (the test suite's smoke run): 2 rounds.

Usage: ``python benchmarks/bench_startup.py [--tiny] [--repeats N] [--baseline DIR]
[--json FILE] [--compare OLD.json]``
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

ROOT = C.HERE.parent
SCENARIO = "fields/paper_circle.yaml"
COLUMNS = ("case", "tree", "median_s", "min_s", "ratio_to_python", "ratio_to_imports",
           "ratio_to_baseline", "runs", "load_1min")
KEYS = ("case", "tree")
#: the reference cases (the ratios' denominators)
PYTHON, IMPORTS = "python -c pass", "import numpy, pinocchio"


def cases(root: Path) -> list[tuple[str, list[str]]]:
    """(name, command) of every case; the scenario is the bundled copy of ``root``."""
    py = sys.executable
    return [
        (PYTHON, [py, "-c", "pass"]),
        (IMPORTS, [py, "-c", "import numpy, pinocchio"]),
        ("pvfc --help", [py, "-m", "pvfc", "--help"]),
        ("pvfc validate", [py, "-m", "pvfc", "validate", str(root / SCENARIO)]),
    ]


def timed(cmd: list[str], env: dict[str, str]) -> float:
    """Wall time [s] of one fresh process running ``cmd`` (which must exit 0)."""
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT, timeout=300)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[1:])} exited {proc.returncode}: "
                           f"{proc.stderr[-1500:]}")
    return wall


def _env(tree: Path) -> dict[str, str]:
    """The environment that makes ``python -m pvfc`` import the pvfc of ``tree``."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        p for p in (str(tree), os.environ.get("PYTHONPATH", "")) if p)}
    env.pop("PVFC_NO_JIT", None)
    return env


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the benchmark; return the JSON payload."""
    def extend(p):
        p.add_argument("--repeats", type=int, default=15, help="timed rounds (default 15)")
        p.add_argument("--baseline", metavar="DIR", help="also time the pvfc of another tree")

    args = C.parse(__doc__.splitlines()[0], argv, extend)
    rounds = 2 if args.tiny else max(1, args.repeats)
    info = C.machine_info()
    trees = {"this": ROOT}
    if args.baseline:
        trees["baseline"] = Path(args.baseline).resolve()
    plan = [(tree, name, cmd, _env(path)) for tree, path in trees.items()
            for name, cmd in cases(path)]
    times: dict[tuple[str, str], list[float]] = {(t, n): [] for t, n, _, _ in plan}
    loads: list[float] = []
    for r in range(rounds + 1):  # round 0: untimed warm-up
        C.log(f"startup: round {r}/{rounds}" + (" (warm-up)" if r == 0 else ""))
        for tree, name, cmd, env in plan:
            wall = timed(cmd, env)
            if r:
                times[(tree, name)].append(wall)
        load = C._loadavg()
        if load is not None:
            loads.append(load[0])
    med = {k: statistics.median(v) for k, v in times.items()}
    rows = []
    for tree, name, _, _ in plan:
        m = med[(tree, name)]
        base = med.get(("baseline", name)) if tree == "this" and args.baseline else None
        rows.append({
            "case": name, "tree": tree, "median_s": m, "min_s": min(times[(tree, name)]),
            "ratio_to_python": m / med[(tree, PYTHON)],
            "ratio_to_imports": m / med[(tree, IMPORTS)],
            "ratio_to_baseline": None if base is None else m / base,
            "runs": len(times[(tree, name)]),
            # the convention of the other benchmarks' rows; a reference case runs no robot
            "robot": "paper_2link" if name == "pvfc validate" else None,
            "dof": 2 if name == "pvfc validate" else None,
            "load_1min": max(loads) if loads else None,
        })
    extra = {"scenario": SCENARIO, "rounds": rounds, "interleaved": True,
             "baseline": None if not args.baseline else str(trees["baseline"]),
             "load_1min_range": [min(loads), max(loads)] if loads else None}
    return C.finish(args, "startup", rows, COLUMNS, KEYS, extra, info)


if __name__ == "__main__":
    main()
