"""The velocity-estimator study: every estimator tuned fairly, then compared on unseen scenarios.

Protocol (written to RESULTS.md by ``run_all.py``):

1. **Tuning.** For each robot (the paper's 2-link arm, ``fields/paper_circle.yaml``, and the
   Panda, ``fields/panda_circle3d.yaml``), each estimator's parameters are chosen by a small grid
   search (:data:`TUNING_GRID`) on the *tuning scenario*: sampled mode, T = 0.5 ms, a 2^14-count
   encoder, Gaussian noise sigma = 1 count, no delay, minimising

       J = contour error RMS [m] + lambda * torque chatter [N m],  lambda = 1e-4 m/(N m)

   (1 N m of chatter, the worse joint's std of the sample-to-sample torque change over the last
   half, costs as much as 0.1 mm of contour error). A run that diverges or does not converge
   (contour error RMS > 5 mm) is not eligible. The omega_d feedforward
   (``estimator.params.feedforward``, :mod:`pvfc.estimators._feedforward`) is one more axis of
   the grid, on and off, for the five estimators that take it.
2. **Test.** The tuned parameters are then run unchanged on the test grid: T in {1, 0.5, 0.25}
   ms x encoder {2^12, 2^14, 2^16 counts, ideal} x noise {0, sigma = 1 count} (ideal encoder:
   0 only) x delay {0, 1 sample}, both robots: the full product, 84 scenario cells x 9
   estimators. The tuning cell itself is marked and left out of the aggregates.
3. **Held-back check.** A scenario outside the grid (T = 0.8 ms, 12000 counts, no noise, no
   delay; nearest grid point in (log T, log counts): T = 1 ms, 2^14) is run with the tuned
   parameters; the ranking by contour error (ties: within 10 %) is compared with the study's at
   the nearest grid point by Kendall's tau-b (target >= 0.6).
4. **Cost.** Microseconds per ``update`` from a serial micro-benchmark (n = 2 and n = 7
   joints, tuned parameters, a recorded quantized motion), median of single calls, with the
   backward difference measured in the same run as the reference ratio.

Every run goes through ``pvfc sweep`` (:func:`pvfc.sweep.run_sweep`, Dask, one local cluster
shared by all the sweeps of the study). Metrics per cell: contour error RMS, field error RMS,
torque chatter, velocity estimation error RMS against the true joint velocity, lag (the
shift that maximises the cross-correlation of the estimate with the true velocity over the
last half).

Writes ``benchmarks/results/estimator_study.json``, the Pareto plot
``benchmarks/results/estimator_pareto.png`` (copied to ``docs/img/``) and, at full size, the
estimator-study block of docs/estimators.md.

Usage: ``python benchmarks/bench_estimator_study.py [--tiny] [--json FILE] [--workers N]
[--png FILE] [--sweeps DIR] [--no-readme]``; ``--defaults`` runs the widened study of the
derived defaults instead (issue 26: 90 conditions x 8 estimators + 4 held back, 752 runs,
459 s of cell wall time on one worker of this 2-core machine at load 2-7, measured
2026-12-18). With ``--sweeps DIR`` an interrupted run resumes:
every sweep journals each finished cell (``results.csv``) and a second run with the same DIR
skips them; ``--defaults --from-json FILE`` rewrites ``pvfc/estimators/_recommended.py`` and the
docs block from a saved study without running it.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

REPO = C.HERE.parent
ROBOTS = {"paper": "fields/paper_circle.yaml", "panda": "fields/panda_circle3d.yaml"}
DURATION = 2.0
LAMBDA = 1e-4  # [m/(N m)]
CONVERGED_MM = 5.0
TUNING = {"T": 5e-4, "counts": 16384, "noise_counts": 1, "delay": 0}
PERIODS = (1e-3, 5e-4, 2.5e-4)
COUNTS: tuple[int | None, ...] = (4096, 16384, 65536, None)
HELD_BACK = {"T": 8e-4, "counts": 12000, "noise_counts": 0, "delay": 0}
#: the estimator variants searched on the tuning scenario, per estimator type
FF = (False, True)  # estimator.params.feedforward (pvfc/estimators/_feedforward.py)
TUNING_GRID: dict[str, list[dict[str, Any]]] = {
    "filter": [{"A": a} for a in (100.0, 300.0, 1000.0, 3000.0)],
    "dirty_derivative": [{"A": a} for a in (100.0, 300.0, 1000.0, 3000.0)],
    "difference": [{}],
    "kalman": [{"jerk_psd": q, "feedforward": f} for f in FF
               for q in (1e2, 1e3, 1e4, 1e5, 1e6, 1e7)],
    "levant": [{"L": L, "lambda1": l1, "feedforward": f} for f in FF for l1 in (1.0, 1.5)
               for L in (10.0, 30.0, 100.0, 200.0, 300.0, 500.0, 1000.0, 3000.0)],
    "least_squares": [{"window": w, "order": o, "feedforward": f} for f in FF for o in (1, 2)
                      for w in (0.002, 0.005, 0.01, 0.02)],
    "high_gain": [{"epsilon": e, "feedforward": f} for f in FF
                  for e in (0.0005, 0.001, 0.002, 0.005, 0.01)],
    "adaptive_window": [{"max_window": w, "fit": fit, "feedforward": f} for f in FF
                        for fit in ("best", "end") for w in (0.003, 0.005, 0.01, 0.02)],
    "velocity": [{}],
}
TINY_GRID: dict[str, list[dict[str, Any]]] = {
    "filter": [{"A": 1000.0}], "difference": [{}], "kalman": [{"jerk_psd": 1e4}],
    "levant": [{"L": 300.0}, {"L": 300.0, "feedforward": True}],
    "least_squares": [{"window": 0.005, "order": 1}],
    "high_gain": [{"epsilon": 0.005, "feedforward": True}],
    "adaptive_window": [{"max_window": 0.01}],
}
LABELS = {
    "filter": "paper filter", "dirty_derivative": "dirty derivative",
    "difference": "backward difference", "kalman": "Kalman (white jerk)",
    "levant": "Levant RED", "least_squares": "least squares", "high_gain": "high-gain observer",
    "adaptive_window": "adaptive window", "velocity": "measured velocity (ideal)",
}
COLUMNS = ("robot", "estimator", "params", "contour_mm_gmean", "chatter_gmean",
           "velocity_error_gmean", "lag_ms_median", "best_cells", "diverged_cells")
KEYS = ("robot", "estimator")


def counts_label(counts: int | None) -> str:
    """'2^12', '12000' or 'ideal'."""
    if counts is None:
        return "ideal"
    e = math.log2(counts)
    return f"2^{int(e)}" if e == int(e) else str(counts)


def estimator_value(kind: str, params: dict[str, Any]) -> dict[str, Any]:
    """The scenario's ``estimator`` mapping of one variant (the sweep's grid value)."""
    out: dict[str, Any] = {"type": kind}
    if params:
        out["params"] = dict(params)
    return out


def objective(row: dict[str, Any]) -> float:
    """J = contour error RMS + lambda chatter (inf if diverged or not converged)."""
    ce, ch = row.get("contour_error_rms"), row.get("chatter")
    if row.get("status") != "ok" or ce is None or ch is None or not math.isfinite(ce) \
            or ce * 1e3 > CONVERGED_MM:
        return math.inf
    return ce + LAMBDA * ch


def _flatten(row: dict[str, Any], robot: str, counts: int | None) -> dict[str, Any]:
    """A sweep row reduced to the study's figures."""
    est = row["overrides"]["estimator"]
    chatter = row.get("torque_chatter")
    lag = row.get("velocity_lag")
    noise = row["overrides"].get("sensor.noise_std", 0.0) or 0.0
    nc = 0 if counts is None or noise == 0 else round(noise * counts / (2 * math.pi))
    return {
        "robot": robot, "estimator": est["type"], "params": est.get("params", {}),
        "T_ms": row["overrides"].get("simulation.control_period", 0.0) * 1e3,
        "counts": counts_label(counts), "noise_counts": nc,
        "delay": row["overrides"].get("sensor.delay", 0), "status": row["status"],
        "contour_error_rms": row.get("contour_error_rms"),
        "contour_mm": None if row.get("contour_error_rms") is None
        else row["contour_error_rms"] * 1e3,
        "field_error_rms": row.get("field_error_rms"),
        "chatter": max(chatter) if chatter else None,
        "velocity_error_rms": row.get("velocity_error_rms"),
        "lag_ms": None if lag is None else lag * 1e3,
        "cell_time": row.get("cell_time"), "cpu_time": row.get("cpu_time"),
    }


def sweep_block(robot: str, counts: int | None, grid: dict[str, list[Any]], out: Path,
                scheduler: str, duration: float, periods_key: bool = True) -> list[dict]:
    """One ``pvfc sweep`` (a Cartesian grid) at one encoder resolution; flattened rows."""
    from pvfc.sweep import run_sweep

    sets = ["simulation.mode=sampled", f"simulation.duration={duration}",
            f"sensor.encoder_counts={'null' if counts is None else counts}",
            "output.plots=false", "output.animation=false"]
    name = f"{robot}_{counts_label(counts).replace('^', '')}"
    report = run_sweep(str(REPO / ROBOTS[robot]), grid, base_overrides=sets,
                       out_dir=out / name, scheduler=scheduler, progress=False)
    return [_flatten(r, robot, counts) for r in report.rows]


def noise_values(counts: int | None, levels: tuple[int, ...]) -> list[float]:
    """sensor.noise_std values [rad] for noise levels given in counts."""
    if counts is None:
        return [0.0]
    return [lv * 2 * math.pi / counts for lv in levels]


def tune(robots: list[str], grid: dict[str, list[dict]], out: Path, scheduler: str,
         duration: float) -> tuple[dict[str, dict[str, dict]], list[dict]]:
    """The grid search on the tuning scenario; returns (tuned params per robot, all rows)."""
    tuned: dict[str, dict[str, dict]] = {}
    rows: list[dict] = []
    for robot in robots:
        values = [estimator_value(k, p) for k, ps in grid.items() for p in ps]
        g = {"estimator": values, "simulation.control_period": [TUNING["T"]],
             "sensor.noise_std": noise_values(TUNING["counts"], (TUNING["noise_counts"],)),
             "sensor.delay": [TUNING["delay"]]}
        got = sweep_block(robot, TUNING["counts"], g, out / "tuning", scheduler, duration)
        for r in got:
            r["J"] = objective(r)
        rows += got
        tuned[robot] = {}
        for kind in grid:
            cands = [r for r in got if r["estimator"] == kind]
            best = min(cands, key=lambda r: r["J"])
            tuned[robot][kind] = {"params": best["params"], "J": best["J"],
                                  "eligible": math.isfinite(best["J"])}
    return tuned, rows


def _gmean(vals: list[float]) -> float | None:
    v = [x for x in vals if x is not None and math.isfinite(x) and x > 0]
    return math.exp(sum(math.log(x) for x in v) / len(v)) if v else None


def _median(vals: list[float]) -> float | None:
    v = sorted(x for x in vals if x is not None and math.isfinite(x))
    if not v:
        return None
    m = len(v) // 2
    return v[m] if len(v) % 2 else 0.5 * (v[m - 1] + v[m])


def is_tuning_cell(r: dict[str, Any]) -> bool:
    """The tuning scenario's own cell (left out of the aggregates)."""
    return (abs(r["T_ms"] - TUNING["T"] * 1e3) < 1e-9 and r["counts"] == counts_label(
        TUNING["counts"]) and r["noise_counts"] == TUNING["noise_counts"]
        and r["delay"] == TUNING["delay"])


def cell_key(r: dict[str, Any]) -> tuple:
    """The scenario cell of a row (robot, T, counts, noise, delay)."""
    return (r["robot"], round(r["T_ms"], 6), r["counts"], r["noise_counts"], r["delay"])


def summarize(rows: list[dict], kinds: list[str]) -> tuple[list[dict], dict[tuple, str]]:
    """Per-(robot, estimator) aggregates over the test cells, and each cell's best estimator."""
    test = [r for r in rows if not is_tuning_cell(r)]
    cells: dict[tuple, list[dict]] = {}
    for r in test:
        cells.setdefault(cell_key(r), []).append(r)
    best: dict[tuple, str] = {}
    for key, rs in cells.items():
        ok = [r for r in rs if r["estimator"] != "velocity" and r["status"] == "ok"
              and r["contour_error_rms"] is not None]
        if ok:
            best[key] = min(ok, key=lambda r: r["contour_error_rms"])["estimator"]
    table = []
    robots = list(dict.fromkeys(r["robot"] for r in rows))
    for robot in robots:
        for kind in kinds:
            rs = [r for r in test if r["estimator"] == kind and r["robot"] == robot]
            ok = [r for r in rs if r["status"] == "ok"]
            table.append({
                "robot": robot, "dof": 2 if robot == "paper" else 7,
                "estimator": kind,
                "params": json.dumps(rs[0]["params"] if rs else {}, sort_keys=True),
                "contour_mm_gmean": _gmean([r["contour_mm"] for r in ok]),
                "chatter_gmean": _gmean([r["chatter"] for r in ok]),
                "velocity_error_gmean": _gmean([r["velocity_error_rms"] for r in ok]),
                "lag_ms_median": _median([r["lag_ms"] for r in ok]),
                "best_cells": sum(1 for k, v in best.items() if v == kind and k[0] == robot),
                "diverged_cells": len(rs) - len(ok),
                "cells": len(rs),
            })
    return table, best


def kendall_tau_b(a: list[float], b: list[float], rel_tie: float = 0.1) -> float:
    """Kendall's tau-b of two score lists; pairs within ``rel_tie`` (relative) are ties."""
    def sgn(x: float, y: float) -> int:
        if abs(x - y) <= rel_tie * max(abs(x), abs(y)):
            return 0
        return 1 if x > y else -1

    conc = disc = ta = tb = 0
    n = len(a)
    for i in range(n):
        for j in range(i + 1, n):
            sa, sb = sgn(a[i], a[j]), sgn(b[i], b[j])
            if sa == 0:
                ta += 1
            if sb == 0:
                tb += 1
            if sa and sb:
                conc += sa == sb
                disc += sa != sb
    pairs = n * (n - 1) // 2
    den = math.sqrt((pairs - ta) * (pairs - tb))
    return (conc - disc) / den if den > 0 else float("nan")


def nearest_grid(T: float, counts: int, periods: tuple[float, ...] = PERIODS,
                 counts_list: tuple[int | None, ...] = COUNTS) -> tuple[float, int]:
    """The grid point nearest in (log T, log counts) among the finite encoders."""
    pts = [(p, c) for p in periods for c in counts_list if c is not None]
    return min(pts, key=lambda pc: math.hypot(math.log(pc[0] / T), math.log(pc[1] / counts)))


def held_back(robots: list[str], tuned: dict, rows: list[dict], out: Path, scheduler: str,
              duration: float, periods: tuple[float, ...] = PERIODS,
              counts_list: tuple[int | None, ...] = COUNTS) -> list[dict]:
    """Run the held-back scenario and compare its ranking with the nearest grid point's."""
    T0, c0 = nearest_grid(HELD_BACK["T"], HELD_BACK["counts"], periods, counts_list)
    results = []
    for robot in robots:
        values = [estimator_value(k, v["params"]) for k, v in tuned[robot].items()]
        g = {"estimator": values, "simulation.control_period": [HELD_BACK["T"]],
             "sensor.noise_std": [0.0], "sensor.delay": [HELD_BACK["delay"]]}
        got = sweep_block(robot, HELD_BACK["counts"], g, out / "held_back", scheduler, duration)
        ref = {r["estimator"]: r for r in rows if r["robot"] == robot
               and abs(r["T_ms"] - T0 * 1e3) < 1e-9 and r["counts"] == counts_label(c0)
               and r["noise_counts"] == 0 and r["delay"] == 0}
        kinds = [k for k in tuned[robot] if k in ref]
        hb = {r["estimator"]: r for r in got}
        big = 1e3  # a diverged run ranks last
        a = [hb[k]["contour_error_rms"] if hb[k]["status"] == "ok" else big for k in kinds]
        b = [ref[k]["contour_error_rms"] if ref[k]["status"] == "ok" else big for k in kinds]
        tau = kendall_tau_b(a, b)
        results.append({
            "robot": robot, "scenario": f"T = {HELD_BACK['T'] * 1e3:g} ms, "
            f"{HELD_BACK['counts']} counts", "nearest": f"T = {T0 * 1e3:g} ms, "
            f"{counts_label(c0)}", "kendall_tau_b": tau, "met": bool(tau >= 0.6),
            "ranking_held_back": [k for _, k in sorted(zip(a, kinds, strict=True))],
            "ranking_grid": [k for _, k in sorted(zip(b, kinds, strict=True))],
            "contour_mm_held_back": {k: x * 1e3 for k, x in zip(kinds, a, strict=True)},
            "contour_mm_grid": {k: x * 1e3 for k, x in zip(kinds, b, strict=True)},
        })
    return results


def micro_benchmark(tuned: dict[str, dict], tiny: bool) -> list[dict]:
    """Median microseconds per ``update`` (serial, n = 2 and 7, T = 1 ms, 4096 counts)."""
    import numpy as np

    from pvfc import estimators

    rows = []
    steps = 300 if tiny else 4000
    for n in (2, 7):
        T = 1e-3
        t = np.arange(steps + 1) * T
        res = 2 * math.pi / 4096
        q = 0.5 * np.sin(2.0 * np.outer(t, np.linspace(1.0, 1.5, n)))
        q = np.round(q / res) * res
        wd = np.zeros(n)
        meas = estimators.MeasurementModel(np.full(n, res), np.zeros(n))
        ref_us = None
        others = [(k, v) for k, v in tuned.items() if k not in ("velocity", "difference")]
        for kind, v in [("difference", {"params": {}}), *others]:
            est = estimators.make({"type": kind, **v["params"]}, n, measurement=meas)
            est.reset(q[0], wd)
            upd = est.update
            for k in range(1, 50):  # warm up (coefficients of the period)
                upd(q[k], wd, T)
            ns = []
            pc = time.perf_counter_ns
            for k in range(1, steps + 1):
                t0 = pc()
                upd(q[k], wd, T)
                ns.append(pc() - t0)
            med = C.percentiles(ns)["median_us"]
            if kind == "difference" and ref_us is None:
                ref_us = med
                continue
            rows.append({"estimator": kind, "n": n, "median_us": med,
                         "ratio_to_difference": med / ref_us if ref_us else None})
        rows.append({"estimator": "difference", "n": n, "median_us": ref_us,
                     "ratio_to_difference": 1.0})
    return rows


def pareto_plot(table: list[dict], rows: list[dict], path: Path) -> Path:
    """Contour error vs torque chatter: one marker per estimator (geometric means over the test
    cells), the per-cell points faint behind, the Pareto front joined."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 5.2))
    markers = "os^vDP*XhH<>"
    test = [r for r in rows if not is_tuning_cell(r) and r["status"] == "ok"]
    robots = sorted({r["robot"] for r in test}, key=lambda x: list(ROBOTS).index(x))
    for ax, robot in zip(axes, robots + [None] * (2 - len(robots)), strict=False):
        if robot is None:
            ax.axis("off")
            continue
        pts = []
        for i, t in enumerate(t for t in table if t["robot"] == robot):
            kind = t["estimator"]
            rs = [r for r in test if r["robot"] == robot and r["estimator"] == kind]
            xs = [r["chatter"] for r in rs if r["chatter"]]
            ys = [r["contour_mm"] for r in rs if r["contour_mm"]]
            gx, gy = _gmean(xs), _gmean(ys)
            color = f"C{i % 10}"
            ax.scatter(xs, ys, s=8, alpha=0.18, color=color, marker=markers[i % len(markers)])
            if gx and gy:
                ax.scatter([gx], [gy], s=90, color=color, marker=markers[i % len(markers)],
                           edgecolor="black", label=LABELS.get(kind, kind), zorder=3)
                if kind != "velocity":
                    pts.append((gx, gy, kind))
        pts.sort()
        front, low = [], math.inf
        for x, y, _ in pts:
            if y < low:
                front.append((x, y))
                low = y
        if len(front) > 1:
            ax.plot(*zip(*front, strict=True), "k--", lw=1, zorder=2, label="Pareto front")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("torque chatter, worse joint [N m]")
        ax.set_ylabel("contour error RMS, last half [mm]")
        ax.set_title(f"{robot}: geometric means over the test cells (faint: each cell)",
                     fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7.5, loc="best")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def axis_tables(rows: list[dict], kinds: list[str]) -> dict[str, list[dict]]:
    """Geometric-mean contour error [mm] per estimator along each axis of the grid."""
    test = [r for r in rows if not is_tuning_cell(r) and r["status"] == "ok"]
    out: dict[str, list[dict]] = {}
    for axis, key in (("counts", "counts"), ("T_ms", "T_ms"), ("delay", "delay"),
                      ("noise_counts", "noise_counts"), ("robot", "robot")):
        levels = list(dict.fromkeys(r[key] for r in rows))
        table = []
        for kind in kinds:
            row: dict[str, Any] = {"estimator": kind}
            for lv in levels:
                row[f"{axis}={lv}"] = _gmean([r["contour_mm"] for r in test
                                              if r["estimator"] == kind and r[key] == lv])
            table.append(row)
        out[axis] = table
    return out


def findings(table: list[dict], axes: dict[str, list[dict]], best: dict[tuple, str],
             tau: list[dict], micro: list[dict], date: str) -> list[str]:
    """The findings in words, from the numbers (no hand-written claims)."""
    lines = [f"Findings of the study run on {date} (numbers from the tables below):"]
    for robot in dict.fromkeys(t["robot"] for t in table):
        tab = [t for t in table if t["robot"] == robot]
        pos = [t for t in tab if t["estimator"] != "velocity" and t["contour_mm_gmean"]]
        by_ce = sorted(pos, key=lambda t: t["contour_mm_gmean"])
        by_ch = sorted(pos, key=lambda t: t["chatter_gmean"] or math.inf)
        vel = next((t for t in tab if t["estimator"] == "velocity"), None)
        cells = {k: v for k, v in best.items() if k[0] == robot}
        if not by_ce:
            continue
        head = f"- **{robot}** ({len(cells)} test cells): lowest contour error (geometric mean) " \
            f"{LABELS[by_ce[0]['estimator']]} {by_ce[0]['contour_mm_gmean']:.3g} mm, then " \
            + ", ".join(f"{LABELS[t['estimator']]} {t['contour_mm_gmean']:.3g}"
                        for t in by_ce[1:4])
        if vel and vel["contour_mm_gmean"]:
            head += f" (tachometer {vel['contour_mm_gmean']:.3g} mm)"
        lines.append(head + f"; least torque chatter {LABELS[by_ch[0]['estimator']]} "
                     f"({by_ch[0]['chatter_gmean']:.3g} N m).")
        wins = sorted(((sum(v == t["estimator"] for v in cells.values()), t["estimator"])
                       for t in pos), reverse=True)
        lines.append("  Best contour error per cell: " + ", ".join(
            f"{LABELS[k]} {w}" for w, k in wins if w) + ".")
        ranks = [t["estimator"] for t in by_ce]
        if "filter" in ranks:
            lost = [k for k, v in cells.items() if v != "filter"]
            lines.append(
                f"  The paper's filter is rank {ranks.index('filter') + 1} of {len(ranks)} on "
                f"the geometric mean and *not* the best in {len(lost)} of {len(cells)} cells"
                + ((": " + _where_lost(lost, best)) if lost else "") + ".")
    for axis, name in (("counts", "Encoder"), ("T_ms", "T [ms] ="), ("noise_counts",
                                                                      "Noise [counts] =")):
        tab = axes.get(axis, [])
        if tab:
            for c in [c for c in tab[0] if c != "estimator"]:
                vals = [(r[c], r["estimator"]) for r in tab
                        if r[c] and r["estimator"] != "velocity"]
                if vals:
                    v, k = min(vals)
                    fv = next((r[c] for r in tab if r["estimator"] == "filter"), None)
                    lines.append(f"- {name} {c.split('=')[1]} (both robots): best {LABELS[k]} "
                                 f"({v:.3g} mm)" + (f"; paper filter {fv:.3g} mm." if fv else "."))
    dl = axes.get("delay", [])
    if dl and "delay=0" in dl[0] and "delay=1" in dl[0]:
        ratios = sorted((r["delay=1"] / r["delay=0"], r["estimator"]) for r in dl
                        if r.get("delay=0") and r.get("delay=1") and r["estimator"] != "velocity")
        if ratios:
            lines.append("- One sample of delay multiplies the contour error by "
                         + ", ".join(f"{x:.2g}x ({LABELS[k]})" for x, k in ratios) + ".")
    for t in tau:
        lines.append(f"- Held-back check ({t['robot']}, {t['scenario']} vs the grid's "
                     f"{t['nearest']}): Kendall tau-b = {t['kendall_tau_b']:.2f} "
                     f"({'meets' if t['met'] else 'misses'} >= 0.6).")
    m7 = [m for m in micro if m["n"] == 7 and m["estimator"] != "difference"]
    if m7:
        dear = max(m7, key=lambda m: m["median_us"])
        lines.append(f"- Cost per update (n = 7): from {min(m['median_us'] for m in m7):.2g} "
                     f"to {dear['median_us']:.2g} us ({LABELS[dear['estimator']]}, "
                     f"{dear['ratio_to_difference']:.2g}x the backward difference).")
    return lines


def _where_lost(lost: list[tuple], best: dict[tuple, str]) -> str:
    groups: dict[str, int] = {}
    for k in lost:
        groups[best[k]] = groups.get(best[k], 0) + 1
    return ", ".join(f"{LABELS[w]} wins {n}" for w, n in sorted(groups.items(),
                                                                 key=lambda x: -x[1]))


README_START = "<!-- estimator-study:start -->"
README_END = "<!-- estimator-study:end -->"


def readme_block(payload: dict[str, Any]) -> str:
    """The estimator-study section of docs/estimators.md (between the markers)."""
    tab = [{k: t[k] for k in COLUMNS} for t in payload["rows"]]
    lines = [README_START, "", *payload["findings"], "",
             C.markdown_table(tab, COLUMNS), "",
             "![Pareto plot: contour error vs torque chatter](img/estimator_pareto.png)",
             "", f"Protocol, the per-axis tables and the cost per update: "
             f"`benchmarks/RESULTS.md`. Regenerate with "
             f"`python benchmarks/bench_estimator_study.py --json "
             f"benchmarks/results/estimator_study.json`: {payload['runs']} runs in "
             f"{payload['wall_time_s']:.0f} s wall time on this 2-core machine under a load "
             f"average of {payload['machine'].get('load_average_start')} (start) to "
             f"{payload['machine'].get('load_average_end')} (end) from other jobs; the cells "
             f"themselves took {payload.get('cells_cpu_s', float('nan')):.0f} s of CPU time, "
             f"so about {payload.get('cells_cpu_s', float('nan')) / 2 / 60:.0f} min on 2 idle "
             "cores plus the cluster's overhead.", "",
             README_END]
    return "\n".join(lines)


def update_readme(payload: dict[str, Any], path: Path) -> None:
    """Replace the block between the markers in the page (append it if absent)."""
    text = path.read_text()
    block = readme_block(payload)
    if README_START in text and README_END in text:
        head, rest = text.split(README_START, 1)
        tail = rest.split(README_END, 1)[1]
        text = head + block + tail
    else:
        text = text.rstrip("\n") + "\n\n## Velocity estimators compared\n\n" + block + "\n"
    path.write_text(text)


# ------------------------------------------------------------------------------------------
# the widened study of the derived defaults (issue 26, ``--defaults``)
# ------------------------------------------------------------------------------------------
#: position-only estimators at their derived defaults (pvfc.estimators.defaults)
DEFAULT_KINDS = ("filter", "dirty_derivative", "difference", "kalman", "levant",
                 "least_squares", "high_gain", "adaptive_window")
#: the widened grid: the conditions users have
#: (a factor of 2 in T, 2-4 in counts, every noise level: the first grid, 4 x 3 x 2, ranked the
#: estimators too differently one step away, held-back tau-b 0.30-0.68; 2026-12-18)
WIDE_PERIODS = (1.25e-4, 2.5e-4, 5e-4, 1e-3, 2e-3, 4e-3)
WIDE_COUNTS = (2**11, 2**12, 2**14, 2**16, 2**18)
WIDE_NOISE = (0, 1, 2)
#: held-back conditions off the grid in T and counts (periods that divide the 2 s run): T,
#: counts, noise [counts] (the issue's T = 0.4 ms / 8192 counts / 1 count; the tuned study's
#: 0.8 ms / 12000; two more)
WIDE_HELD_BACK = ({"T": 1.6e-3, "counts": 3000, "noise_counts": 1},
                  {"T": 4e-4, "counts": 8192, "noise_counts": 1},
                  {"T": 8e-4, "counts": 12000, "noise_counts": 0},
                  {"T": 2.5e-3, "counts": 2**15, "noise_counts": 2})
WIDE_DURATION = 2.0
#: the module pvfc estimators reads the recommendation from (generated by this study)
RECOMMENDED_MODULE = REPO / "pvfc" / "estimators" / "_recommended.py"
DEFAULTS_START = "<!-- estimator-defaults:start -->"
DEFAULTS_END = "<!-- estimator-defaults:end -->"


def _cond_label(c: dict[str, Any]) -> str:
    return (f"T = {c['T'] * 1e3:g} ms, {counts_label(c['counts'])}, "
            f"noise {c['noise_counts']}")


def defaults_block(robot: str, periods, counts_list, noise_levels, out: Path, scheduler: str,
                   duration: float) -> list[dict]:
    """Every position-only estimator at its derived defaults over the given conditions."""
    values = [{"type": k} for k in DEFAULT_KINDS]
    rows: list[dict] = []
    for counts in counts_list:
        g = {"estimator": values, "simulation.control_period": list(periods),
             "sensor.noise_std": noise_values(counts, tuple(noise_levels)),
             # the automatic A (pvfc.auto: the same bandwidth rule) for filter / dirty derivative
             "controller.A": [None]}
        rows += sweep_block(robot, counts, g, out, scheduler, duration)
    return rows


def nearest_cell(c: dict[str, Any], periods, counts_list, noise_levels) -> dict[str, Any]:
    """The grid condition nearest in (log T, log counts, log(1 + noise counts))."""
    pts = [(p, k, nz) for p in periods for k in counts_list for nz in noise_levels]
    p, k, nz = min(pts, key=lambda x: math.sqrt(
        math.log(x[0] / c["T"]) ** 2 + math.log(x[1] / c["counts"]) ** 2
        + (math.log1p(x[2]) - math.log1p(c["noise_counts"])) ** 2))
    return {"T": p, "counts": k, "noise_counts": nz}


def _cell_rows(rows: list[dict], c: dict[str, Any]) -> dict[str, dict]:
    return {r["estimator"]: r for r in rows if abs(r["T_ms"] - c["T"] * 1e3) < 1e-9
            and r["counts"] == counts_label(c["counts"]) and r["noise_counts"] == c["noise_counts"]}


def recommend_cells(rows: list[dict], periods, counts_list, noise_levels) -> list[dict]:
    """Per grid condition: the estimator of lowest J (contour + lambda chatter) and its figures."""
    out = []
    for p in periods:
        for k in counts_list:
            for nz in noise_levels:
                c = {"T": p, "counts": k, "noise_counts": nz}
                cell = _cell_rows(rows, c)
                scored = sorted((objective(r), kind) for kind, r in cell.items())
                best = scored[0] if scored and math.isfinite(scored[0][0]) else None
                out.append({
                    "T_ms": p * 1e3, "counts": counts_label(k), "noise_counts": nz,
                    "recommended": best[1] if best else None,
                    "contour_mm": (cell[best[1]]["contour_mm"] if best else None),
                    "runner_up": scored[1][1] if best and len(scored) > 1
                    and math.isfinite(scored[1][0]) else None,
                    "failed": sorted(kind for kind, r in cell.items()
                                     if not math.isfinite(objective(r))),
                })
    return out


def _rank_score(r: dict[str, Any]) -> float:
    """Contour error RMS [m] for the ranking; a run that failed ranks last (1e3)."""
    ce = r.get("contour_error_rms")
    return ce if r["status"] == "ok" and ce is not None and math.isfinite(ce) else 1e3


def held_back_defaults(rows: list[dict], hb_rows: list[dict], periods, counts_list,
                       noise_levels) -> list[dict]:
    """Kendall tau-b of the contour-error rankings, each held-back condition vs its nearest
    grid condition (derived defaults on both; a run that failed ranks last)."""
    res = []
    for c in WIDE_HELD_BACK:
        near = nearest_cell(c, periods, counts_list, noise_levels)
        a_rows, b_rows = _cell_rows(hb_rows, c), _cell_rows(rows, near)
        kinds = [k for k in DEFAULT_KINDS if k in a_rows and k in b_rows]
        a = [_rank_score(a_rows[k]) for k in kinds]
        b = [_rank_score(b_rows[k]) for k in kinds]
        tau = kendall_tau_b(a, b)
        # what following the nearest row costs here: its lowest-contour estimator's contour
        # error at the held-back condition over the best one there (0: the same choice)
        pick = kinds[min(range(len(kinds)), key=lambda i: b[i])] if kinds else None
        best = min(a) if a else math.nan
        regret = (a[kinds.index(pick)] / best - 1.0) if pick and best > 0 else math.nan
        res.append({"condition": _cond_label(c), "nearest": _cond_label(near),
                    "kendall_tau_b": tau, "met": bool(tau >= 0.6),
                    "nearest_pick": pick, "pick_regret": regret,
                    "contour_mm_held_back": {k: x * 1e3 for k, x in zip(kinds, a, strict=True)},
                    "contour_mm_grid": {k: x * 1e3 for k, x in zip(kinds, b, strict=True)},
                    "not_converged_held_back": [k for k in kinds
                                                if not math.isfinite(objective(a_rows[k]))]})
    return res


def write_recommended(cells: list[dict], date: str, path: Path = RECOMMENDED_MODULE) -> None:
    """The generated module ``pvfc.estimators._recommended`` (``pvfc estimators`` reads it)."""
    lines = ['"""The recommended estimator per condition (generated: do not edit by hand).',
             "",
             "Written by ``benchmarks/bench_estimator_study.py --defaults``.",
             "",
             "Each entry: control period T [ms], encoder counts, noise [counts], the estimator",
             "of lowest J = contour error RMS + 1e-4 m/(N m) x torque chatter at its derived",
             "defaults (paper arm, 2 s circle), and that run's contour error RMS [mm].",
             '"""', "", f"DATE = {date!r}", "RECOMMENDED = ["]
    for c in cells:
        lines.append(f"    ({c['T_ms']!r}, {c['counts']!r}, {c['noise_counts']!r}, "
                     f"{c['recommended']!r}, "
                     f"{None if c['contour_mm'] is None else round(c['contour_mm'], 4)!r}),")
    lines += ["]", ""]
    path.write_text("\n".join(lines))


def recommendation_table(cells: list[dict]) -> list[str]:
    """Markdown: one row per T, one column per (counts, noise)."""
    cols = list(dict.fromkeys((c["counts"], c["noise_counts"]) for c in cells))
    head = "| T | " + " | ".join(f"{k}, noise {nz}" for k, nz in cols) + " |"
    lines = [head, "| --- | " + " | ".join("---" for _ in cols) + " |"]
    for t in dict.fromkeys(c["T_ms"] for c in cells):
        row = []
        for k, nz in cols:
            c = next(x for x in cells if x["T_ms"] == t and x["counts"] == k
                     and x["noise_counts"] == nz)
            row.append("(none converged)" if c["recommended"] is None else
                       f"{c['recommended']} ({c['contour_mm']:.3g} mm)")
        lines.append(f"| {t:g} ms | " + " | ".join(row) + " |")
    return lines


def held_back_meaning(held: list[dict]) -> str:
    """What the held-back figures say, in words from the numbers (RESULTS.md and the docs)."""
    met = [h for h in held if h["met"]]
    missed = [h for h in held if not h["met"]]
    text = f"The ranking carries over (tau-b >= 0.6) on {len(met)} of {len(held)} held-back " \
        "conditions."
    regrets = [h.get("pick_regret") for h in held]
    if all(r is not None and math.isfinite(r) for r in regrets) and regrets:
        text += (" Taking the nearest row's lowest-contour estimator costs "
                 + ", ".join(f"{100 * r:.0f} %" for r in regrets)
                 + " more contour error than the best estimator at each held-back condition.")
    if not missed:
        return text
    moves = []
    for h in missed:
        a, b = h["contour_mm_held_back"], h["contour_mm_grid"]
        k = max(a, key=lambda x: abs(math.log(a[x] / b[x])) if a[x] > 0 and b[x] > 0 else 0.0)
        moves.append(f"{h['condition']}: {k} {b[k]:.3g} mm at {h['nearest']}, "
                     f"{a[k]:.3g} mm here")
    return (text + " Where it does not, the order at a grid condition does not transfer to "
            "one a step away (a factor of 2-4 in T or counts, or one count of noise; largest "
            "move: " + "; ".join(moves) + "): the recommendation holds for its own "
            "condition, and for a condition between the rows it is a starting point to "
            "compare on that condition (`pvfc sweep`), not a ranking to rely on.")


def update_docs_block(payload: dict[str, Any], path: Path) -> None:
    """Replace the generated block of docs/verdict.md (between the markers)."""
    text = path.read_text()
    if DEFAULTS_START not in text or DEFAULTS_END not in text:
        return
    block = [DEFAULTS_START, "", f"Measured on {payload['date']} "
             "(`benchmarks/bench_estimator_study.py --defaults`; paper arm, 2 s circle, every "
             "estimator at its derived defaults; the entry is the estimator of lowest contour "
             "error + 1e-4 m/(N m) x torque chatter, with its contour error RMS):", "",
             *recommendation_table(payload["recommended"]), "",
             "Held-back conditions (outside the grid; Kendall tau-b of the contour-error "
             "ranking against the nearest grid condition, target >= 0.6): "
             + "; ".join(f"{h['condition']} vs {h['nearest']}: {h['kendall_tau_b']:.2f}"
                         for h in payload["held_back"]) + ". "
             + held_back_meaning(payload["held_back"]), "", DEFAULTS_END]
    head, rest = text.split(DEFAULTS_START, 1)
    path.write_text(head + "\n".join(block) + rest.split(DEFAULTS_END, 1)[1])


def defaults_study(args: Any) -> dict[str, Any]:
    """The widened study of the derived defaults (module docstring of pvfc.estimators.defaults)."""
    info = C.machine_info()
    wall0 = time.perf_counter()
    date = datetime.now(UTC).strftime("%Y-%m-%d")
    if args.tiny:
        periods, counts_list, noise_levels, duration = (1e-3,), (4096,), (0,), 0.06
    else:
        periods, counts_list, noise_levels, duration = (WIDE_PERIODS, WIDE_COUNTS, WIDE_NOISE,
                                                        WIDE_DURATION)
    tmp = Path(args.sweeps) if args.sweeps else Path(tempfile.mkdtemp(prefix="pvfc-defaults-"))
    from pvfc.sweep import local_cluster

    try:
        with local_cluster(args.workers) as cluster:
            addr = cluster.scheduler_address
            C.log(f"defaults study: {len(periods) * len(counts_list) * len(noise_levels)} "
                  f"conditions x {len(DEFAULT_KINDS)} estimators")
            rows = defaults_block("paper", periods, counts_list, noise_levels, tmp / "grid",
                                  addr, duration)
            hb_rows: list[dict] = []
            held = WIDE_HELD_BACK[:1] if args.tiny else WIDE_HELD_BACK
            for c in held:
                hb_rows += defaults_block("paper", (c["T"],), (c["counts"],),
                                          (c["noise_counts"],), tmp / "held_back", addr,
                                          0.06 if args.tiny else duration)
    finally:
        if not args.sweeps:
            shutil.rmtree(tmp, ignore_errors=True)
    cells = recommend_cells(rows, periods, counts_list, noise_levels)
    hb = held_back_defaults(rows, hb_rows, periods, counts_list, noise_levels)
    if args.tiny:
        hb = hb[:1]
    wall = time.perf_counter() - wall0
    cells_wall = sum(r.get("cell_time") or 0.0 for r in rows + hb_rows)
    info["load_average_end"] = C._loadavg()
    from pvfc.estimators.defaults import rule_text

    extra: dict[str, Any] = {
        "date": date, "rule": rule_text(), "duration_s": duration,
        "grid": {"T_ms": [p * 1e3 for p in periods], "counts": list(counts_list),
                 "noise_counts": list(noise_levels)},
        "recommended": cells, "held_back": hb, "cells": rows, "held_back_cells": hb_rows,
        "wall_time_s": wall, "runs": len(rows) + len(hb_rows),
        "cells_cpu_s": sum(r["cpu_time"] or 0.0 for r in rows + hb_rows),
        # the cells' own wall times, summed: the study's cost on one worker even when this
        # invocation resumed most cells from a --sweeps journal (wall_time_s is this call's)
        "cells_wall_s": cells_wall,
        "targets": [C.target("defaults study: the cells' wall time, summed", cells_wall,
                             "< 1200 s on 1 worker", cells_wall < 1200)]
        + [C.target(f"held-back Kendall tau-b ({h['condition']})", h["kendall_tau_b"],
                    ">= 0.6", h["met"]) for h in hb],
    }
    table = [{"T_ms": c["T_ms"], "counts": c["counts"], "noise_counts": c["noise_counts"],
              "recommended": c["recommended"], "contour_mm": c["contour_mm"],
              "runner_up": c["runner_up"], "failed": ", ".join(c["failed"])} for c in cells]
    payload = C.finish(args, "estimator_defaults", table,
                       ("T_ms", "counts", "noise_counts", "recommended", "contour_mm",
                        "runner_up", "failed"), ("T_ms", "counts", "noise_counts"), extra, info)
    if not args.tiny:
        write_recommended(cells, date)
        update_docs_block(payload, REPO / "docs" / "verdict.md")
    return payload


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the study; return the JSON payload."""

    def extend(p: Any) -> None:
        p.add_argument("--png", default=str(C.RESULTS_DIR / "estimator_pareto.png"))
        p.add_argument("--workers", type=int, default=2, help="Dask workers (default 2)")
        p.add_argument("--sweeps", default=None,
                       help="keep the sweep folders here; a study interrupted and run again "
                       "with the same DIR resumes (each sweep journals every finished cell in "
                       "its results.csv and skips them)")
        p.add_argument("--no-readme", action="store_true", help="leave docs/estimators.md alone")
        p.add_argument("--from-json", default=None, metavar="FILE",
                       help="recompute tables, findings, plot and docs block from a saved study "
                       "(no runs)")
        p.add_argument("--defaults", action="store_true",
                       help="the widened study of the derived defaults (issue 26): every "
                       "estimator at its defaults on T 0.125-4 ms x 2^11-2^18 counts x noise "
                       "0-2 counts, the recommendation per condition, the held-back check")

    args = C.parse(__doc__.splitlines()[0], argv, extend)
    if args.from_json and args.defaults:  # the generated module and docs block, no runs
        payload = json.loads(Path(args.from_json).read_text())
        write_recommended(payload["recommended"], payload["date"])
        update_docs_block(payload, REPO / "docs" / "verdict.md")
        return payload
    if args.from_json:
        return refresh(args)
    if args.defaults:
        return defaults_study(args)
    info = C.machine_info()
    wall0 = time.perf_counter()
    date = datetime.now(UTC).strftime("%Y-%m-%d")
    if args.tiny:
        robots, grid, duration = ["paper"], TINY_GRID, 0.06
        periods, counts_list, noise_levels, delays = (1e-3,), (4096,), (0,), (0,)
    else:
        robots, grid, duration = list(ROBOTS), TUNING_GRID, DURATION
        periods, counts_list, noise_levels, delays = PERIODS, COUNTS, (0, 1), (0, 1)
    tmp = Path(args.sweeps) if args.sweeps else Path(tempfile.mkdtemp(prefix="pvfc-study-"))
    from pvfc.sweep import local_cluster

    try:
        with local_cluster(args.workers) as cluster:
            addr = cluster.scheduler_address
            C.log(f"study: tuning on {robots} ({sum(map(len, grid.values()))} variants each)")
            tuned, tuning_rows = tune(robots, grid, tmp, addr, duration)
            rows: list[dict] = []
            for robot in robots:
                values = [estimator_value(k, v["params"]) for k, v in tuned[robot].items()]
                for counts in counts_list:
                    g = {"estimator": values, "simulation.control_period": list(periods),
                         "sensor.noise_std": noise_values(counts, noise_levels),
                         "sensor.delay": list(delays)}
                    C.log(f"study: {robot} {counts_label(counts)}: "
                          f"{len(values) * len(periods) * len(g['sensor.noise_std']) * len(delays)}"
                          " runs")
                    rows += sweep_block(robot, counts, g, tmp / "test", addr, duration)
            tau = held_back(robots, tuned, rows, tmp, addr, duration, periods, counts_list)
    finally:
        if not args.sweeps:
            shutil.rmtree(tmp, ignore_errors=True)
    kinds = list(grid)
    table, best = summarize(rows, kinds)
    axes = axis_tables(rows, kinds)
    micro = micro_benchmark(tuned[robots[0]], args.tiny)
    wall = time.perf_counter() - wall0
    info["load_average_end"] = C._loadavg()
    lines = findings(table, axes, best, tau, micro, date)
    extra: dict[str, Any] = {
        "date": date, "protocol": {"lambda_m_per_Nm": LAMBDA, "tuning": TUNING,
                                   "converged_mm": CONVERGED_MM, "duration_s": duration,
                                   "held_back": HELD_BACK, "tuning_grid": grid},
        "tuned": tuned, "tuning_rows": tuning_rows, "cells": rows, "axis_tables": axes,
        "best_per_cell": {" ".join(map(str, k)): v for k, v in best.items()},
        "held_back": tau, "micro": micro, "findings": lines, "wall_time_s": wall,
        "runs": len(rows) + len(tuning_rows) + len(robots) * len(kinds),
        "cells_cpu_s": sum(r["cpu_time"] or 0.0 for r in rows + tuning_rows),
        "cpu_count": os.cpu_count(), "workers": args.workers,
        "targets": [C.target("study wall time", wall, "< 900 s on 2 cores", wall < 900)]
        + [C.target(f"held-back Kendall tau-b ({t['robot']})", t["kendall_tau_b"], ">= 0.6",
                    t["met"]) for t in tau],
    }
    png = pareto_plot(table, rows, Path(args.png))
    extra["png"] = str(png)
    if not args.tiny:
        img = REPO / "docs" / "img" / "estimator_pareto.png"
        shutil.copyfile(png, img)
    for ln in lines:
        C.log(ln)
    payload = C.finish(args, "estimator_study", table, COLUMNS, KEYS, extra, info)
    if not args.tiny and not args.no_readme:
        update_readme(payload, REPO / "docs" / "estimators.md")
    return payload


def refresh(args: Any) -> dict[str, Any]:
    """Recompute the tables, findings, plot and the docs block from a saved study JSON."""
    old = json.loads(Path(args.from_json).read_text())
    rows, kinds = old["cells"], list(old["protocol"]["tuning_grid"])
    table, best = summarize(rows, kinds)
    axes = axis_tables(rows, kinds)
    micro = [m for m in old["micro"]  # (a duplicated reference row of an earlier version)
             if m["estimator"] != "difference" or m["ratio_to_difference"] == 1.0]
    old["micro"] = micro
    lines = findings(table, axes, best, old["held_back"], micro, old["date"])
    extra = {k: v for k, v in old.items()
             if k not in ("benchmark", "tiny", "machine", "keys", "columns", "rows")}
    extra.setdefault("cells_cpu_s", sum(r.get("cpu_time") or 0.0
                                        for r in rows + old.get("tuning_rows", [])))
    extra.update(axis_tables=axes, findings=lines,
                 best_per_cell={" ".join(map(str, k)): v for k, v in best.items()})
    png = pareto_plot(table, rows, Path(args.png))
    if not old.get("tiny"):
        shutil.copyfile(png, REPO / "docs" / "img" / "estimator_pareto.png")
    args.tiny = bool(old.get("tiny"))
    payload = C.finish(args, "estimator_study", table, COLUMNS, KEYS, extra, old["machine"])
    payload["machine"] = old["machine"]  # the loads of the run, not of this refresh
    if args.json:
        Path(args.json).write_text(json.dumps(payload, indent=1, default=C._json_default) + "\n")
    if not args.tiny and not args.no_readme:
        update_readme(payload, REPO / "docs" / "estimators.md")
    return payload


if __name__ == "__main__":
    main()
