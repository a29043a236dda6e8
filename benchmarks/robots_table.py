"""The robots x tasks table of docs/arms.md: every generality scenario, run in full.

The generality set is every bundled scenario (``fields/*.yaml``) on a robot other than the
paper's arm (the same rule as ``tests/test_generality.py``). Each runs for its full duration,
as written (sampled at T = 1 ms), one after the other in this process, and gives one row:

- robot, DOF n, task (position axes or ``pose``), field type;
- convergence time [s]: the robust convergence time (:mod:`pvfc.verdict`): the first sample
  with the field error ||v(y) - ydot|| below 5 % of the field's nominal speed after which every
  0.5 s window's RMS stays below it (``metrics.convergence_time``);
- steady-state field error RMS [m/s] and contour error RMS [mm] over the last half of the run;
- min sigma_min: the smallest singular value of the task Jacobian J(q) along the visited path
  (every logged sample) [m] (pose tasks: J mixes [m] and [rad] rows); the damping threshold
  ``controller.damping.epsilon`` is 0.02 m in every file, so J^+ stays undamped above it;
- joint drift: max over joints of max_t |q_i(t) - q_i(0)| [rad] (``metrics.joint_drift``: the
  task's own motion plus any self-motion);
- posture drift: for redundant arms, the null-space part of the posture error at the end of
  the run, ||(I - J^+ J)(q - q_p)|| [rad], q_p the controller's posture (default q_ref): what
  the self-motion has accumulated; "-" for non-redundant tasks;
- wall time [s] of the simulation loop and the real-time factor (simulated time / wall time).

Usage::

    python benchmarks/robots_table.py [--json FILE] [--markdown FILE] [--duration S]
                                      [--only NAME ...]

The table is printed as Markdown; ``--markdown`` writes it (with the date and machine) for the
docs/arms.md to include verbatim, ``--json`` writes the rows. ``--duration`` overrides every
scenario's duration (a quick smoke run; its figures are not the table's). Timings depend on the
machine and its load (recorded with the result).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import cpu_model  # noqa: E402


def generality_scenarios() -> list[Path]:
    """The bundled scenarios on robots other than the paper's 2-link arm, sorted by name."""
    from pvfc.config import bundled_scenarios, read_yaml

    return [p for p in bundled_scenarios() if read_yaml(p)["robot"].get("name") != "paper_2link"]


def sigma_min_along(robot, q: np.ndarray) -> np.ndarray:
    """Smallest singular value of the task Jacobian at every row of q, shape (N,) [m]."""
    return np.array([np.linalg.svd(robot.jacobian(qi), compute_uv=False)[-1] for qi in q])


def posture_drift(robot, q: np.ndarray, posture: np.ndarray) -> float:
    """||(I - J^+ J)(q - posture)|| at one configuration [rad] (0 when n = m)."""
    J = robot.jacobian(q)
    return float(np.linalg.norm((np.eye(robot.n) - np.linalg.pinv(J) @ J) @ (q - posture)))


def run_row(path: Path, duration: float | None = None) -> dict[str, Any]:
    """Run one scenario in full (or for ``duration`` [s]) and return its table row."""
    from pvfc.config import load_scenario
    from pvfc.runner import build, run

    overrides = ["output.plots=false", "output.animation=false"]
    if duration is not None:
        overrides.append(f"simulation.duration={duration}")
    scn = load_scenario(path, overrides)
    out = run(scn)
    setup = build(scn)
    robot, r, m = setup.robot, out.result, out.result.metrics
    posture = setup.controller.posture
    posture = np.asarray(robot.q_ref) if posture is None else posture
    redundant = robot.n > robot.m
    sigma = sigma_min_along(robot, r.q)
    task = "pose" if robot.task.kind == "pose" else "".join(robot.task.axes)
    nominal = float(setup.field.nominal_speed)
    return {
        "scenario": path.stem,
        "robot": robot.name,
        "dof": robot.n,
        "task": task,
        "field": setup.field.type_name,
        "nominal_speed": nominal,
        "duration": float(r.t[-1]),
        "control_period": scn.simulation.control_period,
        "substeps": scn.simulation.substeps,
        "convergence_time": m.convergence_time,
        "field_error_rms": m.field_error_rms,
        "field_error_rms_fraction": m.field_error_rms / nominal,
        "contour_error_rms": m.contour_error_rms,
        "sigma_min": float(sigma.min()),
        "damping_epsilon": scn.controller.damping.epsilon,
        "joint_drift_max": float(max(m.joint_drift)),
        "joint_drift": m.joint_drift,
        "posture_drift": posture_drift(robot, r.q[-1], posture) if redundant else None,
        "nullspace_gain": scn.controller.nullspace_gain,
        "joint_limits_violated": m.joint_limits_violated,
        "torque_peak": m.torque_peak,
        "diverged": m.diverged,
        "wall_time": m.wall_time,
        "real_time_factor": m.real_time_factor,
    }


def _num(value: float | None, fmt: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return format(value, fmt)


def markdown_table(rows: list[dict[str, Any]]) -> str:
    """The rows as a Markdown table (one line per scenario)."""
    head = (
        "| robot | DOF | task | field | scenario | convergence [s] | field error RMS [m/s] "
        "| contour error RMS [mm] | min σ_min(J) [m] | joint drift [rad] | posture drift [rad] "
        "| wall [s] | real-time factor |"
    )
    lines = [head, "|" + "---|" * 13]
    for w in rows:
        task = w["task"]
        if w["nullspace_gain"]:
            task += f" + posture (k_N = {w['nullspace_gain']:g})"
        lines.append(
            f"| {w['robot']} | {w['dof']} | {task} | {w['field']} | `{w['scenario']}` "
            f"| {_num(w['convergence_time'], '.2f')} "
            f"| {_num(w['field_error_rms'], '.2e')} ({100 * w['field_error_rms_fraction']:.2f} %) "
            f"| {_num(1e3 * w['contour_error_rms'], '.3f')} | {_num(w['sigma_min'], '.3f')} "
            f"| {_num(w['joint_drift_max'], '.2f')} | {_num(w['posture_drift'], '.3f')} "
            f"| {_num(w['wall_time'], '.2f')} | {_num(w['real_time_factor'], '.2f')} |"
        )
    return "\n".join(lines)


def machine() -> dict[str, Any]:
    """Where the table was made (timings depend on it)."""
    cpu = cpu_model()
    try:
        load = list(os.getloadavg())
    except OSError:  # pragma: no cover - not on Linux
        load = None
    return {"platform": platform.platform(), "cpu": cpu, "cores": os.cpu_count(),
            "load_average": load}


def document(rows: list[dict[str, Any]], meta: dict[str, Any]) -> str:
    """The Markdown file: a line saying when and how, the table, what the columns mean."""
    eps = sorted({w["damping_epsilon"] for w in rows})
    how = ("full duration" if meta["duration_override"] is None
           else f"shortened to {meta['duration_override']:g} s (a smoke run, not the table)")
    return (
        f"Generated by `benchmarks/robots_table.py` on {meta['date']} "
        f"(pvfc {meta['versions']['pvfc']}, Pinocchio {meta['versions']['pinocchio']}; "
        f"{meta['machine']['cpu']}, "
        f"{meta['machine']['cores']} cores, shared, load average "
        f"{_num((meta['machine'].get('load_average') or [None])[0], '.1f')}). "
        "Every scenario as written in `fields/`: "
        f"sampled at T = 1 ms with the paper's position-only filter, {how}, one run each.\n\n"
        + markdown_table(rows)
        + "\n\nConvergence: the robust convergence time (`pvfc/verdict.py`): the first sample with "
        "the field error ||v(y) − ẏ|| below 5 % of the nominal speed after which every 0.5 s "
        "window's RMS stays below it; field and contour errors: RMS over the last half of the "
        "run (percentage: of the nominal speed). min σ_min(J): over the visited path "
        "(damping starts below ε = "
        f"{', '.join(f'{e:g}' for e in eps)} m, so J⁺ stayed undamped; pose tasks mix [m] and "
        "[rad]). Joint drift: max over joints of max |q_i(t) − q_i(0)| (task motion included). "
        "Posture drift: ||(I − J⁺J)(q − q_ref)|| at the end (redundant arms: the accumulated "
        "self-motion). Wall time: the simulation loop; real-time factor = simulated / wall time.\n"
    )


def main(argv: list[str] | None = None) -> int:
    """Run the table; return the exit code (1 if a scenario diverged)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", default=None, help="write the rows (and the context) as JSON here")
    p.add_argument("--markdown", default=None, help="write the Markdown table here")
    p.add_argument("--duration", type=float, default=None,
                   help="override every scenario's duration [s] (smoke run)")
    p.add_argument("--only", nargs="+", default=None, help="scenario names (file stems) to run")
    args = p.parse_args(argv)

    from pvfc.runner import versions

    paths = generality_scenarios()
    if args.only:
        unknown = set(args.only) - {q.stem for q in paths}
        if unknown:
            p.error(f"unknown scenario(s) {sorted(unknown)}; valid: {[q.stem for q in paths]}")
        paths = [q for q in paths if q.stem in args.only]
    rows = []
    if paths:  # warm-up, not timed: the first run of a process loads the compiled kernels
        run_row(paths[0], 0.01)
    for path in paths:
        print(f"running {path.stem} ...", file=sys.stderr, flush=True)
        rows.append(run_row(path, args.duration))
    meta = {
        "date": datetime.now(UTC).strftime("%Y-%m-%d"),
        "generated": datetime.now(UTC).isoformat(timespec="seconds"),
        "duration_override": args.duration,
        "versions": versions(),
        "machine": machine(),
    }
    print(markdown_table(rows))
    if args.markdown:
        Path(args.markdown).parent.mkdir(parents=True, exist_ok=True)
        Path(args.markdown).write_text(document(rows, meta))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({**meta, "rows": rows}, indent=2) + "\n")
    return 1 if any(w["diverged"] for w in rows) else 0


if __name__ == "__main__":
    raise SystemExit(main())
