"""The long profile of the loader fuzz test (``tests/test_fuzz.py``), run once for the record.

Runs the fuzz tests with ``PVFC_FUZZ_EXAMPLES=N`` (Hypothesis examples per test, random,
database in the system's temporary folder) in a pytest subprocess, and writes what it found as
JSON (examples per test, tests passed / failed, wall time, machine and load).
``benchmarks/run_all.py`` includes it in RESULTS.md when ``results/fuzz.json`` exists; it is not
part of the default benchmark run (about 15 minutes on 2 cores for 10 000 examples).

Usage::

    python benchmarks/fuzz_long.py --json benchmarks/results/fuzz.json     # 10 000 examples
    python benchmarks/fuzz_long.py --tiny --json /tmp/fuzz.json            # 5 examples
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

ROOT = C.HERE.parent


def main(argv: list[str] | None = None) -> int:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--examples", type=int, default=10_000, help="examples per fuzz test")
    p.add_argument("--workers", default="2", help="pytest-xdist workers (-n)")
    args = p.parse_args(argv)
    examples = 5 if args.tiny else args.examples
    machine = C.machine_info()
    with tempfile.TemporaryDirectory() as tmp:
        junit = Path(tmp) / "fuzz.xml"
        env = {**os.environ, "PVFC_FUZZ_EXAMPLES": str(examples)}
        env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
        env.pop("CI", None)  # the long profile is random, not the derandomised CI one
        cmd = [sys.executable, "-m", "pytest", str(ROOT / "tests" / "test_fuzz.py"), "-q",
               "-n", args.workers, "-p", "no:cacheprovider", f"--junitxml={junit}",
               "-k", "only_pvfc_errors"]  # the fuzz tests only (not the test of this)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        suite = ET.parse(junit).getroot()
        suite = suite if suite.tag == "testsuite" else suite.find("testsuite")
        cases = suite.findall("testcase")
    rows = []
    for case in cases:
        failed = case.find("failure") is not None or case.find("error") is not None
        rows.append({"test": case.get("name"), "examples": examples,
                     "result": "failed" if failed else "passed",
                     "time_s": round(float(case.get("time", 0.0)), 1)})
    machine["load_average_end"] = C._loadavg()
    import hypothesis

    data = {
        "benchmark": "fuzz", "tiny": bool(args.tiny), "machine": machine, "rows": rows,
        "examples_per_test": examples, "tests": len(rows),
        "examples_total": examples * len(rows),
        "failed": sum(r["result"] == "failed" for r in rows), "wall_s": round(wall, 1),
        "hypothesis": hypothesis.__version__, "pytest_returncode": proc.returncode,
    }
    print(C.markdown_table(rows, ["test", "examples", "result", "time_s"]))
    print(f"{data['examples_total']} examples, {data['failed']} failing tests, "
          f"{wall:.0f} s wall, load {machine['load_average_start']} -> "
          f"{machine['load_average_end']}")
    if proc.returncode not in (0, 1):
        print(proc.stdout[-3000:], proc.stderr[-3000:], file=sys.stderr)
    if args.json:
        Path(args.json).write_text(json.dumps(data, indent=2) + "\n")
    return 0 if proc.returncode == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
