"""The front door: what a second ``./run`` costs with the install stamp, against calling pip.

Each case is ``./run pvfc --help`` in a fresh process, timed from the parent (wall clock):

* ``stamp current``: the environment is installed and its stamp matches (no pip: the case
  ``./run`` takes on every call after the first);
* ``pip (reinstall)``: ``PVFC_REINSTALL=1``, what ``./run`` did on every call before the stamp
  (pip builds and reinstalls the checkout; the dependencies are already there);
* ``pvfc --help``: the installed command alone (the floor: what ``./run`` adds is the rest).

``saved_s`` is the reinstall's median minus the current stamp's: the time the stamp saves on
each call. The environment is ``./run``'s own (``PVFC_VENV`` as for ``./run``); the first round
brings it up to date and is not timed. ``--tiny`` (the test suite's smoke run) times, once,
what never calls pip: ``./run stamp`` (computing the stamp, what a current ``./run`` adds) and
the floor.

Usage: ``python benchmarks/bench_frontdoor.py [--tiny] [--repeats N] [--json FILE]
[--compare OLD.json]``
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
COLUMNS = ("case", "median_s", "min_s", "saved_s", "runs", "load_1min")
KEYS = ("case",)


def timed(cmd: list[str], env: dict[str, str]) -> float:
    """Wall time [s] of one fresh process running ``cmd`` (which must exit 0)."""
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT, timeout=900)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {proc.returncode}: {proc.stderr[-1500:]}")
    return wall


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the benchmark; return the JSON payload."""
    def extend(p):
        p.add_argument("--repeats", type=int, default=3,
                       help="timed rounds (default 3; a reinstall takes tens of seconds)")

    args = C.parse(__doc__.splitlines()[0], argv, extend)
    rounds = 1 if args.tiny else max(1, args.repeats)
    info = C.machine_info()
    env = {k: v for k, v in os.environ.items() if k != "PVFC_REINSTALL"}
    venv = Path(env.get("PVFC_VENV", ROOT / ".venv"))
    front = ["bash", str(ROOT / "run"), "pvfc", "--help"]
    if args.tiny:  # no pip, whatever the stamp says
        cases = [("stamp computed", ["bash", str(ROOT / "run"), "stamp"], env),
                 ("pvfc --help", [str(Path(sys.executable).parent / "pvfc"), "--help"], env)]
    else:
        cases = [("stamp current", front, env),
                 ("pip (reinstall)", front, {**env, "PVFC_REINSTALL": "1"}),
                 ("pvfc --help", [str(venv / "bin" / "pvfc"), "--help"], env)]
        timed(front, env)  # untimed: install if the stamp is stale, fill the file cache
    times: dict[str, list[float]] = {name: [] for name, _, _ in cases}
    loads: list[float] = []
    for r in range(rounds):
        C.log(f"frontdoor: round {r + 1}/{rounds}")
        for name, cmd, case_env in cases:
            times[name].append(timed(cmd, case_env))
        load = C._loadavg()
        if load is not None:
            loads.append(load[0])
    med = {k: statistics.median(v) for k, v in times.items()}
    rows = []
    for name, _, _ in cases:
        rows.append({
            "case": name, "median_s": med[name], "min_s": min(times[name]),
            "saved_s": (med["pip (reinstall)"] - med["stamp current"]
                        if name == "stamp current" and "pip (reinstall)" in med else None),
            "runs": len(times[name]),
            "robot": None, "dof": None,  # the other benchmarks' row convention: no robot here
            "load_1min": max(loads) if loads else None,
        })
    extra = {"rounds": rounds, "venv": str(venv),
             "load_1min_range": [min(loads), max(loads)] if loads else None}
    return C.finish(args, "frontdoor", rows, COLUMNS, KEYS, extra, info)


if __name__ == "__main__":
    main()
