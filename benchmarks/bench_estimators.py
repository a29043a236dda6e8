"""The estimator study the paper argues from, on the paper example in sampled mode.

Grid: control period T in {1, 0.5, 0.25} ms x encoder counts per revolution in {2^12, 2^16,
ideal} x estimator in {the paper's filter with A in {300, 1000, 3000} [1/s] and both
discretizations (``euler``, ``implicit``), backward difference, dirty derivative (A = 1000),
measured velocity (the ideal reference)}. Each run is the paper example
(``paper_circle.yaml``) for 2 s in sampled mode; the figures are the summary's: contour and
field error RMS over the
last half, torque chatter (std of the sample-to-sample torque change over the last half, per
joint; the table shows the larger joint) and the diverged flag. The runs are spread over two
worker processes (``multiprocessing``).

Writes a heatmap ``benchmarks/results/estimators.png`` (rows: estimator variants; columns:
(T, counts); contour error RMS and torque chatter on log colour scales) unless ``--no-plot``.

Usage: ``python benchmarks/bench_estimators.py [--tiny] [--json FILE] [--compare OLD.json]
[--png FILE] [--no-plot]``
"""

from __future__ import annotations

import math
import multiprocessing as mp
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

PERIODS = (1e-3, 5e-4, 2.5e-4)
COUNTS: tuple[int | None, ...] = (4096, 65536, None)
VARIANTS: tuple[tuple[str, dict[str, Any]], ...] = (
    *((f"filter A={A} {d}", {"estimator.type": "filter", "controller.A": A,
                              "estimator.discretization": d})
      for A in (300, 1000, 3000) for d in ("euler", "implicit")),
    ("backward difference", {"estimator.type": "difference"}),
    ("dirty derivative A=1000", {"estimator.type": "dirty_derivative", "controller.A": 1000}),
    ("measured velocity", {"estimator.type": "velocity"}),
)
COLUMNS = ("estimator", "T_ms", "counts", "contour_error_rms_mm", "field_error_rms",
           "torque_chatter", "diverged")
KEYS = ("estimator", "T_ms", "counts")


def counts_label(counts: int | None) -> str:
    """'2^12', '2^16' or 'ideal'."""
    return "ideal" if counts is None else f"2^{int(round(math.log2(counts)))}"


def run_one(job: tuple[str, dict[str, Any], float, int | None, float]) -> dict[str, Any]:
    """One run of the grid (in a worker process)."""
    from pvfc.config import load_scenario
    from pvfc.exceptions import PvfcError
    from pvfc.runner import build
    from pvfc.sim import simulate

    name, over, period, counts, duration = job
    sets = [f"{k}={v}" for k, v in over.items()] + [
        "simulation.mode=sampled", f"simulation.duration={duration}",
        f"simulation.control_period={period}",
        f"sensor.encoder_counts={'null' if counts is None else counts}",
    ]
    row: dict[str, Any] = {"estimator": name, "T_ms": period * 1e3, "counts": counts_label(counts),
                           "robot": "paper_2link", "dof": 2}
    try:
        s = build(load_scenario(None, sets))
        res = simulate(s.controller, s.plant, s.q0, s.qdot0, s.sim, sensor=s.sensor)
    except PvfcError as exc:  # a run that cannot even start counts as diverged
        row.update(contour_error_rms_mm=None, contour_error_rms=None, field_error_rms=None,
                   torque_chatter=None, torque_chatter_joints=None, diverged=True,
                   message=str(exc))
        return row
    m = res.metrics
    chatter = [float(c) for c in m.torque_chatter]
    row.update(
        contour_error_rms=m.contour_error_rms,
        contour_error_rms_mm=m.contour_error_rms * 1e3,
        field_error_rms=m.field_error_rms,
        torque_chatter=max(chatter) if chatter else None,
        torque_chatter_joints=chatter,
        diverged=bool(m.diverged),
        a_T=(over.get("controller.A", 0) * period) or None,
        resolution_rad=None if counts is None else 2 * math.pi / counts,
        message=res.message,
    )
    return row


def heatmap(rows: list[dict[str, Any]], path: Path) -> Path:
    """Write the two-panel heatmap (contour error RMS, torque chatter) to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.colors import LogNorm

    variants = list(dict.fromkeys(r["estimator"] for r in rows))
    cols = list(dict.fromkeys((r["T_ms"], r["counts"]) for r in rows))
    idx = {(r["estimator"], r["T_ms"], r["counts"]): r for r in rows}
    panels = (("contour_error_rms_mm", "contour error RMS, last half [mm]", "{:.3g}"),
              ("torque_chatter", "torque chatter: std of \u0394\u03c4, worse joint [N m]",
               "{:.2g}"))
    fig, axes = plt.subplots(1, 2, figsize=(18, 0.55 * len(variants) + 2.6))
    for ax, (key, title, form) in zip(axes, panels, strict=True):
        data = np.full((len(variants), len(cols)), np.nan)
        for i, v in enumerate(variants):
            for j, (T, c) in enumerate(cols):
                r = idx.get((v, T, c))
                val = None if r is None else r.get(key)
                if val is not None and val > 0 and math.isfinite(val):
                    data[i, j] = val
        finite = data[np.isfinite(data)]
        lo, hi = (finite.min(), finite.max()) if finite.size else (1e-3, 1.0)
        im = ax.imshow(np.ma.masked_invalid(data), cmap="viridis", aspect="auto",
                       norm=LogNorm(vmin=lo, vmax=max(hi, lo * 1.01)))
        ax.set_xticks(range(len(cols)))
        ax.set_xticklabels([f"{T:g} ms\n{c}" for T, c in cols], fontsize=7.5)
        ax.set_xlabel("control period T, encoder counts per revolution", fontsize=9)
        ax.set_yticks(range(len(variants)))
        ax.set_yticklabels(variants, fontsize=9)
        ax.set_title(title, fontsize=10)
        for j in range(1, len(cols)):
            if cols[j][0] != cols[j - 1][0]:
                ax.axvline(j - 0.5, color="white", lw=2)
        mid = math.sqrt(lo * hi) if finite.size else 0.0
        for i, v in enumerate(variants):
            for j, (T, c) in enumerate(cols):
                r = idx.get((v, T, c), {})
                val = data[i, j]
                text = "div." if r.get("diverged") else ("-" if not np.isfinite(val)
                                                         else form.format(val))
                color = "black" if np.isfinite(val) and val > mid else "white"
                ax.text(j, i, text, ha="center", va="center", fontsize=7.5, color=color)
        fig.colorbar(im, ax=ax, fraction=0.04, pad=0.02)
    fig.suptitle("Paper example, sampled mode, 2 s: estimator x control period x encoder "
                 "counts per revolution (log colour scales; 'div.' = diverged)", fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the study; return the JSON payload."""

    def extend(p: Any) -> None:
        p.add_argument("--png", default=str(C.RESULTS_DIR / "estimators.png"),
                       help="heatmap file (default benchmarks/results/estimators.png)")
        p.add_argument("--no-plot", action="store_true", help="skip the heatmap")
        p.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")

    args = C.parse(__doc__.splitlines()[0], argv, extend)
    info = C.machine_info()
    if args.tiny:
        jobs = [(VARIANTS[i][0], VARIANTS[i][1], p, c, 0.02)
                for i in (3, 6, 7, 8) for p in (1e-3,) for c in (4096, None)]
    else:
        jobs = [(name, over, p, c, 2.0) for p in PERIODS for c in COUNTS
                for name, over in VARIANTS]
    C.log(f"estimators: {len(jobs)} runs on {args.workers} workers")
    if args.workers > 1:
        with mp.get_context("spawn").Pool(args.workers) as pool:
            rows = pool.map(run_one, jobs, chunksize=1)
    else:
        rows = [run_one(j) for j in jobs]
    extra: dict[str, Any] = {"duration_s": jobs[0][4], "scenario": "fields/paper_circle.yaml"}
    if not args.no_plot:
        png = heatmap(rows, Path(args.png))
        extra["png"] = str(png)
        C.log(f"wrote {png}")
    return C.finish(args, "estimators", rows, COLUMNS, KEYS, extra, info)


if __name__ == "__main__":
    main()
