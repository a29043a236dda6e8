"""Shared helpers of the benchmark scripts: machine info, timing, tables, JSON and --compare.

Every script in this folder:

* prints a table, and writes it as JSON with ``--json FILE`` (rows plus ``machine`` info);
* with ``--compare OLD.json`` prints old, new and new/old per row (rows matched on their key
  columns);
* with ``--tiny`` runs at a smoke-test size (what CI runs: seconds, not minutes).

Timings are medians over many calls after a warm-up, with the garbage collector disabled while
timing; no timing is ever asserted in a test. On a shared machine the percentiles p95/p99 and
any wall time include preemption by other processes: the JSON records the load average at the
start and end of the run so that a reader can judge.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import gc
import json
import math
import os
import platform
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
RESULTS_DIR = HERE / "results"


# ---------------------------------------------------------------------------------- machine
def cpu_model() -> str:
    """The CPU model name from /proc/cpuinfo (or the platform's processor string)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info() -> dict[str, Any]:
    """What the figures were measured on: CPU, cores, versions, date, load, BLAS core type."""
    import pinocchio

    info: dict[str, Any] = {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pinocchio": pinocchio.__version__,
        "platform": platform.platform(),
        "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        "load_average_start": _loadavg(),
    }
    if os.environ.get("OPENBLAS_CORETYPE"):
        info["OPENBLAS_CORETYPE"] = os.environ["OPENBLAS_CORETYPE"]
    return info


def _loadavg() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


# ---------------------------------------------------------------------------------- CLI
def parser(description: str) -> argparse.ArgumentParser:
    """An argument parser with the options every benchmark script shares."""
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--json", metavar="FILE", help="write the rows and machine info as JSON")
    p.add_argument("--compare", metavar="OLD.json", help="print old, new, ratio per row")
    p.add_argument("--tiny", action="store_true", help="smoke-test size (seconds)")
    return p


def parse(description: str, argv: list[str] | None = None,
          extend: Callable[[argparse.ArgumentParser], Any] | None = None) -> argparse.Namespace:
    """Parse the shared options (plus ``extend``'s); ``--tiny`` also shortens the timing loops."""
    global SCALE
    p = parser(description)
    if extend is not None:
        extend(p)
    args = p.parse_args(argv)
    SCALE = 10 if args.tiny else 1
    return args


def finish(
    args: argparse.Namespace,
    name: str,
    rows: list[dict[str, Any]],
    columns: Sequence[str],
    keys: Sequence[str],
    extra: dict[str, Any] | None = None,
    info: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Print the table, write the JSON, print the comparison; return the JSON payload.

    Args:
        args: the parsed command line (``json``, ``compare``, ``tiny``).
        name: the benchmark's name (``"step"``, ...).
        rows: one mapping per table row.
        columns: the columns to print, in order.
        keys: the columns that identify a row (for ``--compare``).
        extra: more top-level JSON entries (fits, targets, notes).
        info: machine info (default: measured now).
    """
    info = dict(info or machine_info())
    info["load_average_end"] = _loadavg()
    payload: dict[str, Any] = {
        "benchmark": name,
        "tiny": bool(args.tiny),
        "machine": info,
        "keys": list(keys),
        "columns": list(columns),
        "rows": rows,
    }
    if extra:
        payload.update(extra)
    print(markdown_table(rows, columns))
    if extra and extra.get("targets"):
        print()
        print(markdown_table(extra["targets"], TARGET_COLUMNS))
    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(payload, indent=1, default=_json_default) + "\n")
        print(f"\nwrote {path}")
    if args.compare:
        old = json.loads(Path(args.compare).read_text())
        print()
        print(compare_table(old.get("rows", []), rows, keys, columns))
    return payload


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


TARGET_COLUMNS = ("target", "measured", "limit", "met")


def target(name: str, measured: float | None, limit: str, met: bool | None) -> dict[str, Any]:
    """One row of a benchmark's targets table (``met`` None: could not be measured)."""
    return {"target": name, "measured": measured, "limit": limit,
            "met": None if met is None else bool(met)}


# ---------------------------------------------------------------------------------- tables
def fmt(value: Any) -> str:
    """Format a table cell: floats with 3-4 significant digits, None as a dash."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf"
        a = abs(value)
        if a == 0:
            return "0"
        if a >= 1000 or a < 0.001:
            return f"{value:.3g}"
        if a >= 100:
            return f"{value:.0f}"
        if a >= 10:
            return f"{value:.1f}"
        return f"{value:.3g}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(fmt(v) for v in value) + "]"
    return str(value)


def markdown_table(rows: Iterable[dict[str, Any]], columns: Sequence[str]) -> str:
    """A GitHub-markdown table of ``rows`` with the given columns."""
    rows = list(rows)
    head = "| " + " | ".join(columns) + " |"
    rule = "|" + "|".join(" --- " for _ in columns) + "|"
    body = ["| " + " | ".join(fmt(r.get(c)) for c in columns) + " |" for r in rows]
    return "\n".join([head, rule, *body])


def compare_table(
    old_rows: list[dict[str, Any]],
    new_rows: list[dict[str, Any]],
    keys: Sequence[str],
    columns: Sequence[str],
) -> str:
    """old, new and new/old of every numeric column, rows matched on ``keys``."""
    index = {tuple(r.get(k) for k in keys): r for r in old_rows}
    values = [c for c in columns if c not in keys]
    out = []
    for r in new_rows:
        o = index.get(tuple(r.get(k) for k in keys))
        row: dict[str, Any] = {k: r.get(k) for k in keys}
        for c in values:
            new = r.get(c)
            old = None if o is None else o.get(c)
            if isinstance(new, int | float) and not isinstance(new, bool):
                row[f"{c} old"] = old
                row[f"{c} new"] = new
                ok = isinstance(old, int | float) and not isinstance(old, bool) and old
                row[f"{c} ratio"] = (new / old) if ok else None
        out.append(row)
    cols = list(keys) + [
        f"{c} {s}" for c in values for s in ("old", "new", "ratio")
        if any(f"{c} {s}" in row for row in out)
    ]
    return markdown_table(out, cols)


# ---------------------------------------------------------------------------------- timing
def percentiles(ns: Sequence[int] | np.ndarray) -> dict[str, float]:
    """median, p95, p99 and mean [us] of per-call times given in [ns]."""
    a = np.asarray(ns, dtype=float) / 1e3
    return {
        "median_us": float(np.median(a)),
        "p95_us": float(np.percentile(a, 95)),
        "p99_us": float(np.percentile(a, 99)),
        "mean_us": float(a.mean()),
    }


def time_each(fn: Callable[[Any], Any], inputs: Sequence[Any], repeats: int = 1,
              before: Callable[[], Any] | None = None) -> np.ndarray:
    """Time ``fn(x)`` for every x of ``inputs`` (``repeats`` passes), gc disabled [ns per call].

    Args:
        fn: the call to time.
        inputs: the sequence of arguments (one call each, in order).
        repeats: passes over the sequence.
        before: called untimed before each pass (e.g. a controller reset).
    """
    clock = time.perf_counter_ns
    out = np.empty(len(inputs) * repeats, dtype=np.int64)
    j = 0
    enabled = gc.isenabled()
    gc.disable()
    try:
        for _ in range(repeats):
            if before is not None:
                before()
            for x in inputs:
                t0 = clock()
                fn(x)
                out[j] = clock() - t0
                j += 1
    finally:
        if enabled:
            gc.enable()
    return out


#: a wall-clock median above this multiple of the CPU time marks a disturbed measurement
DISTURBED = 1.25


def undisturbed(fn: Callable[[Any], Any], inputs: Sequence[Any], repeats: int,
                before: Callable[[], Any] | None = None, attempts: int = 3
                ) -> tuple[np.ndarray, dict[str, float], float, int]:
    """Per-call wall times of ``fn`` over ``inputs`` (:func:`time_each`) and their CPU time.

    On this shared 2-core machine a pass sometimes waits for a core (another process, a
    library's spinning thread pool): its wall-clock median then exceeds the thread's CPU time
    per call (:func:`cpu_each`) by far. Such a measurement is repeated, up to ``attempts``
    times in all, and the one closest to its CPU time is kept (every attempt is a full
    measurement; nothing is discarded within one).

    Returns:
        (ns per call, :func:`percentiles` of them, CPU us per call, attempts made).
    """
    best: tuple[float, np.ndarray, dict[str, float], float] | None = None
    made = 0
    while made < attempts:
        made += 1
        ns = time_each(fn, inputs, repeats, before)
        stats = percentiles(ns)
        cpu = cpu_each(fn, inputs, repeats, before)
        excess = stats["median_us"] / max(cpu, 1e-9)
        if best is None or excess < best[0]:
            best = (excess, ns, stats, cpu)
        if excess <= DISTURBED:
            break
    assert best is not None
    return best[1], best[2], best[3], made


#: divides the loop counts of :func:`time_call` (set to 10 by ``--tiny`` runs)
SCALE = 1


def _best_per_call(fn: Callable[[], Any], clock: Callable[[], int], number: int,
                   repeat: int) -> float:
    """Minimum over ``repeat`` loops of ``number`` calls of ``clock``'s ns per call, gc off."""
    number = max(1, number // SCALE)
    repeat = max(1, repeat if SCALE == 1 else 2)
    best = math.inf
    enabled = gc.isenabled()
    gc.disable()
    try:
        for _ in range(repeat):
            t0 = clock()
            for _ in range(number):
                fn()
            best = min(best, (clock() - t0) / number)
    finally:
        if enabled:
            gc.enable()
    return best / 1e3


def time_call(fn: Callable[[], Any], number: int = 2000, repeat: int = 5) -> float:
    """Per-call time [us] of a zero-argument call: the minimum over ``repeat`` loops of
    ``number`` calls (the least-disturbed estimate on a shared machine), gc disabled."""
    return _best_per_call(fn, time.perf_counter_ns, number, repeat)


def cpu_call(fn: Callable[[], Any], number: int = 2000, repeat: int = 5) -> float:
    """Per-call *CPU* time [us] of this thread (``time.thread_time_ns``), minimum over loops.

    Unlike the wall-clock :func:`time_call` it does not count the time the process waited for
    a core, so on a loaded shared machine it is the cost of the call itself.
    """
    return _best_per_call(fn, time.thread_time_ns, number, repeat)


def cpu_each(fn: Callable[[Any], Any], inputs: Sequence[Any], repeats: int = 1,
             before: Callable[[], Any] | None = None) -> float:
    """Mean CPU time [us] per ``fn(x)`` over ``inputs``, the best of ``repeats`` passes."""
    clock = time.thread_time_ns
    best = math.inf
    enabled = gc.isenabled()
    gc.disable()
    try:
        for _ in range(max(1, repeats)):
            if before is not None:
                before()
            t0 = clock()
            for x in inputs:
                fn(x)
            best = min(best, (clock() - t0) / max(len(inputs), 1))
    finally:
        if enabled:
            gc.enable()
    return best / 1e3


def time_sequence(fns: Sequence[Callable[[], Any]], number: int = 2000, repeat: int = 5) -> float:
    """Per-pass time [us] of calling every function of ``fns`` once (see :func:`time_call`)."""

    def once() -> None:
        for f in fns:
            f()

    return time_call(once, number, repeat)


def log(*parts: Any) -> None:
    """Progress line on stderr (the table goes to stdout)."""
    print(*parts, file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------------- setups
#: the arms of the step benchmark, in table order
STEP_ARMS = ("paper_2link", "double_pendulum", "so101", "ur5", "panda", "xarm7")


def arm_setup(name: str, task: str | None = None) -> tuple[Any, Any, np.ndarray]:
    """A catalog arm, a field near its reference end-effector position and a start q0.

    The paper arm gets the paper's field and q0 = (0.5, 1.2) rad (``fields/paper_circle.yaml``);
    the double pendulum a ``circle`` in its y-z plane; the 3-D arms a ``circle3d`` of radius
    5 cm whose curve passes 1 cm from the reference end-effector position; ``ur5`` the pose
    task (that circle plus holding the reference orientation) when ``task == "pose"``.

    Returns:
        (robot, field, q0 [rad]).
    """
    from pvfc import fields
    from pvfc.robot import load_robot

    if name == "paper_2link":
        robot = load_robot(name)
        return robot, fields.make({"type": "paper_circle"}), np.array([0.5, 1.2])
    robot = load_robot(name, task=task)
    q0 = np.array(robot.q_ref, dtype=float)
    if robot.m == 2:
        y0 = robot.h(q0)
        spec = {"type": "circle", "center": (y0 + [0.0, 0.06]).tolist(), "radius": 0.05}
        return robot, fields.make(spec), q0
    p0 = robot.ee_position(q0)
    circle = {"type": "circle3d", "center": (p0 + [0.0, 0.06, 0.0]).tolist(), "radius": 0.05,
              "normal": [0.0, 0.0, 1.0]}
    if robot.task.kind == "pose":
        R0 = robot.ee_rotation(q0)
        spec = {"type": "pose", "position": circle, "matrix": R0.tolist()}
        return robot, fields.make(spec), q0
    return robot, fields.make(circle), q0


def make_controller(robot: Any, field: Any, Kv: Any = 5.0, **kw: Any) -> Any:
    """The paper's controller (K_v = 5, implicit filter with A = 1000), by the public API."""
    from pvfc.controller import VelocityFieldController
    from pvfc.estimators import PositionFilter

    return VelocityFieldController(robot, field, PositionFilter(robot.n, 1000.0), Kv, **kw)


def record_measurements(robot: Any, field: Any, q0: np.ndarray, duration: float,
                        period: float = 1e-3, **controller_kw: Any) -> np.ndarray:
    """Joint positions measured along a short closed-loop run (ideal sensor), (N, n) [rad].

    Timing the controller on them makes the estimator's Newton iteration see realistic motion.
    ``controller_kw`` go to :func:`make_controller`.
    """
    from pvfc.runner import auto_substeps
    from pvfc.sim import Plant, SimulationConfig, simulate

    ctrl = make_controller(robot, field, **controller_kw)
    plant = Plant(robot)
    # the plant substeps a scenario's `substeps: auto` chooses (stiff joint damping, e.g. the
    # xArm7's wrist): with one substep such an arm diverges within a few samples
    cfg = SimulationConfig(mode="sampled", duration=duration, control_period=period,
                           substeps=auto_substeps(plant, q0, period))
    res = simulate(ctrl, plant, q0, None, cfg)
    return np.array(res.q_meas)
