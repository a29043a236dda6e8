"""Baselines study: the paper's law against PVFC, a model-free PI law and timed tracking.

Controllers (``controller.type``, docs/controllers.md): ``paper`` (15), (19)-(20); ``passive``
(Li-Horowitz PVFC); ``pi`` (model-free PI on xi); ``tracking`` by computed torque (``ct``) and
by PD+ (``pd+``), both following a timed reference along the field's curve at its nominal speed.

Protocol (written to RESULTS.md):

1. **One gain-selection protocol for every controller** (the estimator study's, issue 13):
   each controller's main gain is chosen by a grid search (:data:`GRIDS`, four values, a factor
   2 apart) on the *tuning scenario*: the nominal run with the paper's filter, sampled at T = 1
   ms on a 2^16-count encoder, minimising J = contour error RMS [m] + 1e-4 m/(N m) x torque
   chatter [N m] (the worse joint's std of the sample-to-sample torque change); a run that
   diverges or whose contour error RMS exceeds 5 mm is not eligible. The chosen gains then run
   unchanged in every condition.
2. **Conditions**, each with the paper's filter and with the true velocity (``estimator.type:
   velocity``), on the paper's arm (its Section 5 circle) and the Panda
   (``fields/panda_circle3d.yaml``), DURATION s from rest off the curve:
   ``nominal``; ``model`` (the robustness study's mass error: every link's mass and inertia
   x 1.2, ``plant.mismatch.mass.*=0.2``); ``force`` (a constant 5 N downward force at the tip);
   ``blocked`` (a spring-damper, stiffness BLOCK_K = 5000 N/m and damping BLOCK_D = 50 N s/m in
   every task axis, anchors the tip where it is at t_block = 1 s, for 0.5 s, then lets go).
3. **Figures** per run: contour and field error RMS over the last half (pvfc's), convergence
   time, the peak torque (largest |tau_i|), the chatter, the actuator work integral |tau^T
   qdot| dt [J]; for ``blocked`` also, after the release: the peak torque, the largest distance
   from the curve (the excursion), the time until the distance stays below 2 % of the radius,
   and (tracking) how far the timed reference ran ahead of the tip by the release (the
   straight-line distance between them) [mm].

No torque saturation (the figures are the laws'). The sampled loop runs its general (NumPy)
path for every law in the blocked condition (the anchor is a plant wrapper without a kernel).

Usage: ``python benchmarks/bench_baselines.py [--tiny] [--json FILE] [--png FILE]
[--no-results-md]``
"""

from __future__ import annotations

import math
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

ROOT = C.HERE.parent
DURATION = 2.5
T_BLOCK, HOLD = 1.0, 0.5
BLOCK_K, BLOCK_D = 5000.0, 50.0  # [N/m], [N s/m]
LAMBDA = 1e-4  # [m/(N m)]
ELIGIBLE_MM = 5.0
COUNTS = 65536
BASE = ["output.plots=false", "output.animation=false", "output.csv=false",
        "simulation.mode=sampled", "simulation.control_period=0.001",
        f"sensor.encoder_counts={COUNTS}"]
ROBOTS = {
    "paper_2link": (None, 0.085),
    "panda": (ROOT / "fields" / "panda_circle3d.yaml", 0.06),
}
#: controller label -> (overrides, the gain's key, the grid); the paper law's gain is a
#: bandwidth b [1/s] with K_v = b diag M(q0), as pvfc.auto's
CONTROLLERS: dict[str, tuple[list[str], str, list[float]]] = {
    "paper": (["controller.type=paper"], "Kv_bandwidth", [12.5, 25.0, 50.0, 100.0]),
    "passive": (["controller.type=passive"], "controller.params.gain", [10.0, 20.0, 40.0, 80.0]),
    "pi": (["controller.type=pi", "controller.params.integral_limit=null"],
           "controller.params.bandwidth", [25.0, 50.0, 100.0, 200.0]),
    "ct": (["controller.type=tracking", "controller.params.variant=computed_torque"],
           "controller.params.bandwidth", [10.0, 20.0, 40.0, 80.0]),
    "pd+": (["controller.type=tracking", "controller.params.variant=pd_plus"],
            "controller.params.bandwidth", [10.0, 20.0, 40.0, 80.0]),
}
CONDITIONS: dict[str, list[str]] = {
    "nominal": [],
    "model": ["plant.mismatch.mass.*=0.2"],
    "force": ["plant.disturbance.type=constant", "plant.disturbance.force=[0.0, 0.0, -5.0]"],
    "blocked": [],
}
ESTIMATORS = {"filter": ["estimator.type=filter"], "velocity": ["estimator.type=velocity"]}
COLUMNS = ("robot", "controller", "estimator", "condition", "contour_mm", "field_rms",
           "conv_s", "tau_peak", "chatter", "work_J", "rel_tau_peak", "excursion_mm",
           "recover_s", "lag_mm", "status")


class AnchoredPlant:
    """The scenario's plant with a spring-damper anchoring the tip over [t_on, t_on + hold).

    The task-space force f = K (y_a - y) - D ydot (y_a: the tip when the anchor engages) enters
    as J^T f, held over each plant substep (h = T / substeps); outside the window the plant is
    untouched. It wraps the plant protocol (:mod:`pvfc.sim.plant_base`) and declares no kernel,
    so the loop takes its general path.
    """

    capabilities = frozenset()

    def __init__(self, inner, t_on: float, hold: float, K: float, D: float) -> None:
        self.inner, self.t_on, self.t_off, self.K, self.D = inner, t_on, t_on + hold, K, D
        self.robot, self.n, self.name = inner.robot, inner.n, inner.name
        self.F_v, self.F_c = inner.F_v, inner.F_c
        self.disturbance = None
        self._ws = inner.robot.workspace()

    def reset(self, q0, qdot0, period, substeps=1) -> None:
        self.inner.reset(q0, qdot0, period, substeps)
        self._T, self._sub = float(period), int(substeps)
        self._tick = 0
        self._anchor = None

    def advance(self, tau, ticks: int = 1):
        h = self._T / self._sub
        q, qd = self.inner.state
        for _ in range(ticks):
            t0 = self._tick * self._T
            if not (self.t_on <= t0 + 1e-12 and t0 < self.t_off - 1e-12):
                q, qd = self.inner.integrate(q, qd, tau, h, self._sub)
            else:
                for _j in range(self._sub):
                    y, J = self._ws.kinematics(q)
                    if self._anchor is None:
                        self._anchor = y.copy()
                    f = self.K * (self._anchor - y) - self.D * (J @ qd)
                    q, qd = self.inner.integrate(q, qd, tau + J.T @ f, h, 1)
            self._tick += 1
        self.inner._q, self.inner._qd = q, qd
        return q, qd

    @property
    def state(self):
        return self.inner.state


def build_setup(robot: str, label: str, gain: float, est: str, condition: str,
                duration: float):
    """The runner's setup of one run (the blocked condition's plant wrapped)."""
    from pvfc.config import load_scenario
    from pvfc.runner import build

    path, _ = ROBOTS[robot]
    over, key, _ = CONTROLLERS[label]
    args = [*BASE, f"simulation.duration={duration}", *over, *ESTIMATORS[est],
            *CONDITIONS[condition]]
    if key == "Kv_bandwidth":
        probe = build(load_scenario(path, args))
        M = probe.robot.mass(probe.q0)
        args.append(f"controller.Kv={[round(gain * float(m), 6) for m in np.diag(M)]}")
    else:
        args.append(f"{key}={gain}")
    setup = build(load_scenario(path, args))
    if condition == "blocked":
        setup.plant = AnchoredPlant(setup.plant, T_BLOCK, HOLD, BLOCK_K, BLOCK_D)
    return setup


def figures(setup, result, radius: float, blocked: bool) -> dict[str, Any]:
    """The study's figures of one run (see the module)."""
    m = result.metrics
    t, tau, qd = result.t, result.tau, result.qd
    power = np.abs(np.sum(tau * qd, axis=1))
    work = float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t))) if t.size > 1 else 0.0
    row = {
        "contour_mm": 1e3 * m.contour_error_rms, "field_rms": m.field_error_rms,
        "conv_s": m.convergence_time, "tau_peak": float(max(m.torque_peak)),
        "chatter": float(max(m.torque_chatter)), "work_J": work,
        "status": "diverged" if result.diverged else ("converged" if m.converged else "ran"),
    }
    if blocked and not result.diverged:
        t_rel = T_BLOCK + HOLD
        after = t >= t_rel - 1e-9
        dist = result.distance
        row["rel_tau_peak"] = float(np.max(np.abs(tau[after]))) if after.any() else None
        row["excursion_mm"] = 1e3 * float(np.nanmax(dist[after])) if after.any() else None
        bad = np.flatnonzero(after & ~(dist < 0.02 * radius))
        row["recover_s"] = (float(t[bad[-1]] - t_rel) + float(t[1] - t[0])) if bad.size \
            else 0.0
        if bad.size and bad[-1] == t.size - 1:
            row["recover_s"] = None  # not back on the curve by the end
        ref = getattr(setup.controller, "reference", None)
        if ref is not None:  # how far the timed reference is from the tip at the release
            k = int(np.argmin(np.abs(t - t_rel)))
            y_ref = ref.at(t[k])[0]
            row["lag_mm"] = 1e3 * float(np.linalg.norm(y_ref - result.y[k]))
    return row


def run_one(robot, label, gain, est, condition, duration) -> tuple[dict[str, Any], Any]:
    from pvfc.runner import simulate_setup

    setup = build_setup(robot, label, gain, est, condition, duration)
    wall = time.perf_counter()
    result = simulate_setup(setup)
    row = {"robot": robot, "dof": setup.robot.n, "controller": label, "gain": gain,
           "estimator": est, "condition": condition,
           **figures(setup, result, ROBOTS[robot][1], condition == "blocked"),
           "wall_s": time.perf_counter() - wall}
    return row, result


def tune(robot: str, grids: dict[str, list[float]], duration: float
         ) -> tuple[dict[str, float], list[dict[str, Any]]]:
    """The protocol's step 1: each controller's gain on the tuning scenario."""
    chosen, rows = {}, []
    for label, grid in grids.items():
        best = None
        for gain in grid:
            row, _ = run_one(robot, label, gain, "filter", "nominal", duration)
            row["J"] = row["contour_mm"] * 1e-3 + LAMBDA * row["chatter"]
            row["eligible"] = (row["status"] != "diverged"
                               and row["contour_mm"] <= ELIGIBLE_MM)
            rows.append(row)
            C.log(f"tune {robot} {label} {gain:g}: J = {row['J']:.3g} ({row['status']})")
            key = (not row["eligible"], row["J"] if math.isfinite(row["J"]) else math.inf)
            if row["status"] != "diverged" and (best is None or key < best[0]):
                best = (key, gain)
        chosen[label] = best[1] if best is not None else grid[0]
    return chosen, rows


def plot(traces: dict[str, dict[str, Any]], path: Path) -> None:
    """Distance from the curve and the largest |tau_i| against time, blocked, with the filter."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    robots = list(traces)
    fig, axes = plt.subplots(len(robots), 2, figsize=(11, 3.6 * len(robots)), squeeze=False)
    for i, robot in enumerate(robots):
        for label, res in traces[robot].items():
            axes[i, 0].semilogy(res.t, np.maximum(1e3 * res.distance, 1e-3), label=label)
            axes[i, 1].plot(res.t, np.max(np.abs(res.tau), axis=1), label=label)
        for ax in axes[i]:
            ax.axvspan(T_BLOCK, T_BLOCK + HOLD, color="0.85", zorder=0)
            ax.set_xlabel("t [s]")
            ax.grid(True, alpha=0.3)
        axes[i, 0].set_ylabel("distance from the curve [mm]")
        axes[i, 1].set_ylabel("max |tau_i| [N m]")
        axes[i, 1].set_yscale("symlog", linthresh=10.0)
        axes[i, 0].set_title(f"{robot}: tip anchored (grey), then released")
        axes[i, 1].set_title(f"{robot}: torque")
        axes[i, 0].legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def findings(rows: list[dict[str, Any]]) -> list[str]:
    """Plain statements from the rows (the docs page quotes them)."""
    out = []

    def get(robot, label, est, cond):
        for r in rows:
            if (r["robot"], r["controller"], r["estimator"], r["condition"]) == \
                    (robot, label, est, cond):
                return r
        return None

    for robot in dict.fromkeys(r["robot"] for r in rows):
        for est in ("filter", "velocity"):
            b = {lab: get(robot, lab, est, "blocked") for lab in CONTROLLERS}
            if all(v is not None for v in b.values()):
                parts = [f"{lab}: peak {C.fmt(v.get('rel_tau_peak'))} N m, excursion "
                         f"{C.fmt(v.get('excursion_mm'))} mm, back in "
                         f"{C.fmt(v.get('recover_s'))} s" for lab, v in b.items()]
                out.append(f"{robot}, {est}, blocked 0.5 s, after the release: "
                           + "; ".join(parts) + ".")
            n = {lab: get(robot, lab, est, "nominal") for lab in CONTROLLERS}
            if all(v is not None for v in n.values()):
                order = sorted(n, key=lambda lab: (n[lab]["status"] == "diverged",
                                                   n[lab]["contour_mm"]))
                out.append(f"{robot}, {est}, nominal, contour error RMS [mm]: "
                           + ", ".join(f"{lab} {C.fmt(n[lab]['contour_mm'])}" for lab in order)
                           + ".")
    return out


def report_section(d: dict[str, Any]) -> list[str]:
    """The RESULTS.md section of this study (also called by run_all.py)."""
    lines = ["## Baselines: PVFC, PI and timed tracking against the paper's law "
             "(`bench_baselines.py`)", "",
             "Protocol: " + d["protocol"], "", "### Chosen gains (tuning scenario)", ""]
    lines.append(C.markdown_table(
        [{"robot": r, **{lab: g for lab, g in gains.items()}} for r, gains in
         d["chosen"].items()], ["robot", *CONTROLLERS]))
    lines += ["", "Gains: paper = b [1/s] with K_v = b diag M(q0); passive = gamma0 [1/s]; "
              "pi = wb [1/s]; ct, pd+ = wn [1/s].", "", "### Results", "",
              "contour_mm: contour error RMS over the last half [mm]; field_rms [m/s]; "
              "conv_s: convergence time [s]; tau_peak: largest |tau_i| [N m]; chatter [N m]; "
              "work_J: the integral of |tau^T qdot| [J]; blocked only: rel_tau_peak, "
              "excursion_mm, recover_s (back within 2 % of the radius), lag_mm (how far the "
              "timed reference ran ahead of the tip by the release).", ""]
    lines.append(C.markdown_table(d["rows"], COLUMNS))
    lines += ["", "![blocked](results/baselines.png)", "", "### Findings", ""]
    lines += [f"- {s}" for s in d["findings"]]
    return lines + [""]


def write_results_md(d: dict[str, Any], path: Path) -> None:
    """Put this study's section into RESULTS.md (replacing its previous one; others kept)."""
    text = path.read_text() if path.exists() else "# pvfc benchmark results\n"
    section = "\n".join(report_section(d)).rstrip() + "\n"
    head = "## Baselines:"
    lines = text.splitlines(keepends=True)
    start = next((i for i, ln in enumerate(lines) if ln.startswith(head)), None)
    if start is not None:
        end = next((j for j in range(start + 1, len(lines)) if lines[j].startswith("## ")),
                   len(lines))
        lines[start:end] = [section + "\n"]
    else:  # before the sweep's section, as run_all.py orders them
        at = next((i for i, ln in enumerate(lines) if ln.startswith("## Sweep")), len(lines))
        lines[at:at] = [section + "\n"]
    path.write_text("".join(lines).rstrip() + "\n")


def main(argv: list[str] | None = None) -> int:
    def extend(p):
        p.add_argument("--png", help="the blocked-case figure (default results/baselines.png)")
        p.add_argument("--no-results-md", action="store_true", help="leave RESULTS.md alone")

    args = C.parse(__doc__.splitlines()[0], argv, extend)
    global T_BLOCK, HOLD
    if args.tiny:
        robots, duration = ["paper_2link"], 0.25
        T_BLOCK, HOLD = 0.1, 0.1
        grids = {lab: grid[1:2] for lab, (_, _, grid) in CONTROLLERS.items()}
        conditions, ests = ["nominal", "blocked"], ["filter"]
    else:
        robots, duration = list(ROBOTS), DURATION
        grids = {lab: grid for lab, (_, _, grid) in CONTROLLERS.items()}
        conditions, ests = list(CONDITIONS), list(ESTIMATORS)
    wall0 = time.perf_counter()
    chosen, tuning, rows, traces = {}, [], [], {}
    for robot in robots:
        chosen[robot], t_rows = tune(robot, grids, duration)
        tuning += t_rows
        for label in CONTROLLERS:
            for est in ests:
                for cond in conditions:
                    row, res = run_one(robot, label, chosen[robot][label], est, cond, duration)
                    rows.append(row)
                    C.log(f"{robot} {label} {est} {cond}: contour {row['contour_mm']:.3g} mm, "
                          f"{row['status']} ({row['wall_s']:.1f} s)")
                    if cond == "blocked" and est == "filter":
                        traces.setdefault(robot, {})[label] = res
    protocol = (f"each controller's main gain chosen on the nominal run with the paper's "
                f"filter (T = 1 ms, {COUNTS}-count encoder, {duration} s from rest off the "
                f"curve) from a grid of four values by J = contour RMS + {LAMBDA:g} m/(N m) x "
                f"chatter, runs over {ELIGIBLE_MM:g} mm or diverged not eligible; then every "
                f"condition with those gains, with the filter and with the true velocity: "
                f"nominal; model (every link's mass and inertia x 1.2); force (5 N downward "
                f"at the tip); blocked (spring-damper K = {BLOCK_K:g} N/m, D = {BLOCK_D:g} N s/m "
                f"anchoring the tip at t = {T_BLOCK:g} s for {HOLD:g} s). No torque limit.")
    extra = {"chosen": chosen, "tuning": tuning, "protocol": protocol,
             "findings": findings(rows), "grids": grids, "duration": duration,
             "block": {"t": T_BLOCK, "hold": HOLD, "stiffness": BLOCK_K, "damping": BLOCK_D},
             "study_wall_s": time.perf_counter() - wall0}
    png = Path(args.png) if args.png else (None if args.tiny else C.RESULTS_DIR / "baselines.png")
    if png is not None and traces:
        plot(traces, png)
        if not args.tiny:
            shutil.copyfile(png, ROOT / "docs" / "img" / "baselines_blocked.png")
    payload = C.finish(args, "baselines", rows, COLUMNS, ("robot", "controller", "estimator",
                                                          "condition"), extra)
    if not args.tiny and not args.no_results_md:
        write_results_md(payload, C.HERE / "RESULTS.md")
    for s in payload["findings"]:
        print("-", s)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
