"""Cold start of the compiled kernels: the compile on a fresh install, then the cache.

Each case runs in a fresh Python process with ``NUMBA_CACHE_DIR`` pointed at a new temporary
folder (``cold``: nothing cached, numba compiles every kernel) and then again with the same
folder (``warm``: numba loads the cache, what every later run, test worker or Dask worker
pays). Per case: the process's wall time, and inside it the import time and the first
controller step (reset + step: the kernels' compile or cache load). Cases:

* ``step``: import pvfc, build the paper controller, reset, one step (the kernels a run needs);
* ``pvfc run``: ``python -m pvfc run`` of the paper example (what ``./run`` does after
  installing; its scenario runs in continuous mode, which uses the NumPy law, so it compiles
  nothing), and the same in sampled mode (``--set simulation.mode=sampled``: the compiled step);
* ``tests' warm-up``: ``python -m pvfc.kernels.warm``, what ``./run tests`` runs before
  pytest (the first test run pays the compile there, once; each test worker then loads the
  cache);
* ``worker``: a Dask-worker-like process: import, build a panda pose controller, one step
  (warm only differs from ``step`` by the arm: the kernels are the same specialisations).

``--tiny`` (the test suite's smoke run) runs only ``step`` against the usual cache (warm after
the first run: a cold compile takes tens of seconds). The full run also reports the NumPy
reference path's (``PVFC_NO_JIT=1``) first step, for comparison.

Usage: ``python benchmarks/bench_coldstart.py [--tiny] [--json FILE] [--compare OLD.json]``
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

ROOT = C.HERE.parent
COLUMNS = ("case", "cache", "process_s", "import_s", "first_step_s", "load_1min")
KEYS = ("case", "cache")

STEP = """
import json, time, numpy as np
t0 = time.perf_counter()
from pvfc.robot import load_robot
from pvfc import fields
from pvfc.controller import VelocityFieldController
from pvfc.estimators import PositionFilter
t1 = time.perf_counter()
ARM
c = VelocityFieldController(r, f, PositionFilter(r.n), 5.0)
t2 = time.perf_counter()
c.reset(q0); c.step(q0 + 1e-3, 1e-3)
t3 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "first_step_s": t3 - t2,
                  "compiled": c._compiled is not None}))
"""
PAPER = ("r = load_robot('paper_2link'); f = fields.make({'type': 'paper_circle'}); "
         "q0 = np.array([0.5, 1.2])")
PANDA_POSE = ("r = load_robot('ur5', task='pose'); q0 = np.array(r.q_ref); "
              "p = r.ee_position(q0); f = fields.make({'type': 'pose', 'position': "
              "{'type': 'circle3d', 'center': (p + [0, 0.06, 0]).tolist(), 'radius': 0.05}, "
              "'matrix': r.ee_rotation(q0).tolist()})")


def run(cmd: list[str], env: dict[str, str]) -> tuple[float, str]:
    """Run a command; (wall time [s], stdout)."""
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT, timeout=900)
    wall = time.perf_counter() - t0
    if proc.returncode not in (0, 3):
        raise RuntimeError(f"{' '.join(cmd[:3])} failed: {proc.stderr[-1500:]}")
    return wall, proc.stdout


def case_step(name: str, arm: str, env: dict[str, str], cache: str) -> dict[str, Any]:
    """A fresh process building one controller and stepping once."""
    wall, out = run([sys.executable, "-c", STEP.replace("ARM", arm)], env)
    inner = json.loads(out.strip().splitlines()[-1])
    load = C._loadavg()
    return {"case": name, "cache": cache, "process_s": wall, "import_s": inner["import_s"],
            "first_step_s": inner["first_step_s"], "compiled": inner["compiled"],
            "robot": "paper_2link" if arm is PAPER else "ur5 (pose)", "dof": 2 if arm is PAPER
            else 6, "load_1min": None if load is None else load[0]}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the benchmark; return the JSON payload."""
    args = C.parse(__doc__.splitlines()[0], argv)
    info = C.machine_info()
    rows = []
    with tempfile.TemporaryDirectory(prefix="pvfc-numba-cold-") as tmp:
        env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / "cache"),
               "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
        env.pop("PVFC_NO_JIT", None)
        if args.tiny:  # the usual cache, no cold compile
            env.pop("NUMBA_CACHE_DIR", None)
            if os.environ.get("NUMBA_CACHE_DIR"):
                env["NUMBA_CACHE_DIR"] = os.environ["NUMBA_CACHE_DIR"]
        else:
            C.log("coldstart: step (cold)")
            rows.append(case_step("step", PAPER, env, "cold"))
        C.log("coldstart: step (warm)")
        rows.append(case_step("step", PAPER, env, "warm"))
        if not args.tiny:
            rows.append(case_step("step", PAPER, {**env, "PVFC_NO_JIT": "1"},
                                  "none (PVFC_NO_JIT)"))
            C.log("coldstart: worker (warm)")
            rows.append(case_step("worker", PANDA_POSE, env, "warm"))
            # the first test run: ./run tests compiles (or loads) the kernels once first
            warm_env = {**env, "NUMBA_CACHE_DIR": str(Path(tmp) / "cache-tests")}
            for cache in ("cold", "warm"):
                C.log(f"coldstart: python -m pvfc.kernels.warm ({cache})")
                wall, _ = run([sys.executable, "-m", "pvfc.kernels.warm"], warm_env)
                load = C._loadavg()
                rows.append({"case": "tests' warm-up (pvfc.kernels.warm)", "cache": cache,
                             "process_s": wall, "import_s": None, "first_step_s": None,
                             "robot": "paper_2link", "dof": 2,
                             "load_1min": None if load is None else load[0]})
            out_dir = Path(tmp) / "out"
            cmd = [sys.executable, "-m", "pvfc", "run", "--out", str(out_dir)]
            for label, extra_args in (("pvfc run", []),
                                      ("pvfc run, sampled", ["--set", "simulation.mode=sampled"])):
                cold_env = {**env, "NUMBA_CACHE_DIR": str(Path(tmp) / f"cache-{len(rows)}")}
                for cache in ("cold", "warm"):
                    C.log(f"coldstart: {label} ({cache})")
                    wall, _ = run([*cmd, *extra_args], cold_env)
                    load = C._loadavg()
                    rows.append({"case": label, "cache": cache, "process_s": wall,
                                 "import_s": None, "first_step_s": None, "robot": "paper_2link",
                                 "dof": 2, "load_1min": None if load is None else load[0]})
    cold = next((r for r in rows if r["case"] == "step" and r["cache"] == "cold"), None)
    warm = next(r for r in rows if r["case"] == "step" and r["cache"] == "warm")
    extra = {"compile_s": None if cold is None else cold["first_step_s"] - warm["first_step_s"],
             "cache_load_s": warm["first_step_s"]}
    print(f"compile (cold - warm first step): {C.fmt(extra['compile_s'])} s; cache load: "
          f"{extra['cache_load_s']:.2f} s")
    return C.finish(args, "coldstart", rows, COLUMNS, KEYS, extra, info)


if __name__ == "__main__":
    main()
