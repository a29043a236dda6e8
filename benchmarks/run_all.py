"""Run every benchmark at full size and regenerate ``benchmarks/RESULTS.md``.

Each script runs as a subprocess with ``--json benchmarks/results/<name>.json``; then
RESULTS.md is written from those JSON files (targets, tables, where the time goes, the
estimator study's findings). ``benchmarks/bench_sweep.py`` (another module's benchmark) is run
too when it exists, and its table included when ``results/sweep.json`` exists. The long
profile of the loader fuzz test (``fuzz_long.py``, ~15 min) runs only with ``--only fuzz``; its
record is included when ``results/fuzz.json`` exists; likewise the mutation testing
(``bench_mutation.py``, ~10-20 min: ``--only mutation``, ``results/mutation.json``); and the
old-tree/new-tree comparison
(``bench_interleaved.py --old REV``, run by hand) when ``results/interleaved.json`` does.

Usage::

    python benchmarks/run_all.py                # run all, write RESULTS.md
    python benchmarks/run_all.py --only step simulate
    python benchmarks/run_all.py --only fuzz         # the 10 000-example fuzz record
    python benchmarks/run_all.py --only mutation     # the mutation table (issue 29)
    python benchmarks/run_all.py --report-only  # rewrite RESULTS.md from the saved JSON
    python benchmarks/run_all.py --tiny --results DIR --out FILE   # smoke run elsewhere
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

NAMES = ("step", "scaling", "simulate", "coldstart", "startup", "memory", "estimators",
         "robustness", "realtime", "estimator_study", "estimator_defaults", "learned",
         "baselines", "hardware")
#: benchmarks that need something this machine may lack (hardware: the protocol simulators
#: of .ci/sims); their failure is logged and the others run on
OPTIONAL = ("hardware",)
#: benchmarks that are a mode of another script: name -> (script, extra arguments)
MODES = {"estimator_defaults": ("estimator_study", ["--defaults", "--workers", "1"])}


def run(names: list[str], results: Path, tiny: bool) -> None:
    """Run the benchmark scripts (and bench_sweep.py if present) into ``results``."""
    results.mkdir(parents=True, exist_ok=True)
    for name in (n for n in names if n not in ("sweep", "fuzz", "mutation")):
        script, extra = MODES.get(name, (name, []))
        cmd = [sys.executable, str(C.HERE / f"bench_{script}.py"), *extra, "--json",
               str(results / f"{name}.json")]
        if name == "estimators":
            cmd += ["--png", str(results / "estimators.png")]
        if name == "robustness":
            cmd += ["--png", str(results / "robustness.png")]
        if name == "estimator_study":
            cmd += ["--png", str(results / "estimator_pareto.png")]
        if name == "baselines":  # its RESULTS.md section is written by write_report below
            cmd.append("--no-results-md")
        if name == "learned" and not tiny:  # the docs figure of a learned field
            cmd += ["--figure", str(C.HERE.parent / "docs" / "img" / "learned_field.png")]
        if tiny:
            cmd.append("--tiny")
        C.log("run_all:", " ".join(cmd[1:]))
        done = subprocess.run(cmd, check=name not in OPTIONAL)
        if done.returncode:
            C.log(f"run_all: {name} exited {done.returncode}; its saved JSON (if any) stays")
    if "fuzz" in names:
        cmd = [sys.executable, str(C.HERE / "fuzz_long.py"), "--json",
               str(results / "fuzz.json")] + (["--tiny"] if tiny else [])
        C.log("run_all:", " ".join(cmd[1:]))
        subprocess.run(cmd, check=False)
    if "mutation" in names:  # long: only when asked for (not in the default set)
        cmd = [sys.executable, str(C.HERE / "bench_mutation.py"), "--no-results-md", "--json",
               str(results / "mutation.json")] + (["--tiny"] if tiny else [])
        C.log("run_all:", " ".join(cmd[1:]))
        subprocess.run(cmd, check=True)
    sweep = C.HERE / "bench_sweep.py"
    if sweep.exists() and "sweep" in names:
        cmd = [sys.executable, str(sweep), "--json", str(results / "sweep.json")]
        C.log("run_all:", " ".join(cmd[1:]))
        subprocess.run(cmd + (["--tiny"] if tiny else []), check=False)


def load(results: Path, name: str) -> dict[str, Any] | None:
    """The saved JSON of one benchmark, or None."""
    path = results / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


def f(x: Any, digits: int = 3) -> str:
    """Short number formatting for prose."""
    return C.fmt(x) if not isinstance(x, float) else f"{x:.{digits}g}"


# ---------------------------------------------------------------------------------- sections
def machine_section(data: dict[str, dict[str, Any]]) -> list[str]:
    """Where and when the figures were measured."""
    first = next(iter(data.values()))["machine"]
    out = [
        "## Machine",
        "",
        f"- CPU: {first['cpu']}, {first['cores']} cores; {first.get('platform', '')}",
        f"- Python {first['python']}, NumPy {first['numpy']}, Pinocchio {first['pinocchio']}"
        + (f", OPENBLAS_CORETYPE={first['OPENBLAS_CORETYPE']}"
           if first.get("OPENBLAS_CORETYPE") else ""),
        "",
        "| benchmark | date | load average at start (1, 5, 15 min) | at end |",
        "| --- | --- | --- | --- |",
    ]
    for name, d in data.items():
        m = d["machine"]
        out.append(f"| {name} | {m['date']} | {m.get('load_average_start')} | "
                   f"{m.get('load_average_end')} |")
    out += [
        "",
        "The machine has 2 cores and was shared: other agents ran their test suites while "
        "these benchmarks ran (see the load averages). Medians of per-call timings are "
        "robust to that (a preempted call is one outlier); p95/p99 and wall times are not: "
        "`bench_simulate` also reports the process CPU time, which is what the simulation "
        "itself cost.",
        "",
    ]
    return out


def targets_section(data: dict[str, dict[str, Any]]) -> list[str]:
    """Every benchmark's targets, measured figure and verdict."""
    out = ["## Targets", "", "| benchmark | target | measured | limit | met |",
           "| --- | --- | --- | --- | --- |"]
    for name, d in data.items():
        for t in d.get("targets", []):
            out.append(f"| {name} | {t['target']} | {C.fmt(t['measured'])} | {t['limit']} | "
                       f"**{C.fmt(t['met'])}** |")
    return out + [""]


def _load_note(rows: list[dict[str, Any]]) -> str:
    loads = [r["load_1min"] for r in rows if r.get("load_1min") is not None]
    if not loads:
        return ""
    return (f"Load average (1 min) while the rows were timed: {min(loads):.1f}-{max(loads):.1f} "
            "on 2 cores. Above ~2 the step medians include preemption while the floors (minimum "
            "of 5 timing loops) mostly do not, so the ratios are pessimistic then.")


def step_section(d: dict[str, Any]) -> list[str]:
    """Step table, the ratio gate and where its time goes."""
    rows = d["rows"]
    out = ["## Controller step (`bench_step.py`)", "",
           "`step(q, T)`, positions in, torque out, timed per call over a recorded closed-loop "
           "sequence (after a warm-up pass, gc off). `path`: `compiled` is the shipped step "
           "(`pvfc.kernels`: three Numba kernels between the Pinocchio calls). `floor_us` = the "
           "bare Pinocchio calls the step makes, timed alone; `ratio` = median / floor (the "
           "gate: <= 4 with the default options); `numpy_median_us` = the NumPy reference step "
           "(`PVFC_NO_JIT=1`) on the same sequence; `field_us` / `estimator_us` = the field's "
           "and the estimator's *Python* methods alone (inside the compiled step they run as "
           "kernels, so they are not parts of its median); `rest_us` = median - floor on the "
           "compiled path (kernels and the Python around them).", "",
           C.markdown_table(rows, d["columns"]), "", _load_note(rows), ""]
    main = [r for r in rows if r["torque_path"] == "rnea" and r["jdot_pinv"] == "analytic"]
    out += ["### Default options (RNEA path, analytic J^+ derivative)", ""]
    for r in main:
        ref = r.get("numpy_median_us")
        speed = f"; NumPy reference {f(ref)} us ({ref / r['median_us']:.1f}x slower)" if ref else ""
        out.append(
            f"- **{r['robot']}** ({r['path']}, field `{r['field']}`): median "
            f"{f(r['median_us'])} us = {r['ratio']:.2f} x the Pinocchio floor "
            f"{f(r['floor_us'])} us{speed}.")
    out += ["", STEP_NOTES.strip(), ""]
    return out


STEP_NOTES = """How the compiled step works (`pvfc/kernels/`, equal to the NumPy reference to
~1e-15 relative, `tests/test_kernels.py`):

- Per step, the Pinocchio calls of the law (`computeFrameJacobian`, which also updates the
  frame's placement that the step reads through a live reference, so no
  `updateFramePlacement`; `computeJointJacobiansTimeVariation` + `getFrameJacobianTimeVariation`;
  `rnea`) and three
  Numba kernels between them: `resolve` (task rows of J, y, the field program, the damped
  inverse Gram matrix, omega_d and the posture term), `accelerate` (the estimator's update and
  omega_d*'), `torque` (K_v tanh(xi) + RNEA + F_v omega_d, saturation, finiteness).
- Every built-in field compiles to a *field program* (leaves with their parameters; `sum`,
  `scale`, `pose` combine their terms' leaves) evaluated by one interpreter kernel: no
  per-field specialisation, one compile for all fields. A field or estimator without a kernel
  (user fields, a subclass that overrides an evaluation, the measured-velocity reference) runs
  its Python method inside the compiled step.
- The sizes, offsets and field program (an int64 block viewed in place), the constants, the
  step's work, the estimator's state and the step's products (v, y, omega_d, omega_d*', xi,
  tau) are one float64 buffer, indexed flat: no array views or reshapes inside compiled code
  (each view costs a reference count, each reshape a library call; on an 8-joint chain the
  kernels' work went from 1.9 to 0.9 us). Pinocchio reads omega_d and omega_d*' in the buffer
  in place; the frame placement is a view of Pinocchio's own data; the torque kernel copies
  the products into one fresh array whose views are the `StepOutput`'s arrays and returns the
  scalars. The kernels take two to four arrays and are called through their compiled entry
  points (`pvfc.kernels.entry`: the types are fixed when the step is built, so no per-call
  type dispatch). The J J^T eigen-solver for m >= 4 (the pose task) is Jacobi warm-started
  from the previous step's eigenvectors.
- What remains above the floor at n = 8 (~3 us) is ~0.9 us of kernel arithmetic, ~0.6 us for
  the three kernel calls (argument unboxing), ~0.6 us for the outputs (one array, six views,
  the `StepOutput`) and ~0.5 us of interpreter work (the input check, the calls)."""


def scaling_section(d: dict[str, Any]) -> list[str]:
    """Scaling table, Pinocchio's share and the fitted exponents."""
    fits = d.get("growth_exponent", {})
    out = ["## Scaling with the number of joints (`bench_scaling.py`)", "",
           "Planar n-link chains generated as URDF, 2-D task (x, z), `circle` field. `compiled`: "
           "the shipped step; `numpy`: the NumPy reference (its `numpy_us` is the step's NumPy "
           "calls replayed alone, an estimate). `pinocchio_share` = Pinocchio's calls / "
           "median (gate: >= 50 % from n = 8 on, compiled).", "",
           C.markdown_table(d["rows"], d["columns"]), "", _load_note(d["rows"]), ""]
    if fits:
        out.append("Fitted growth exponents b (cost ~ n^b, log-log least squares over n): "
                   + ", ".join(f"{k.replace('_us', '')} {v:.2f}" for k, v in fits.items()
                               if v is not None) + ".")
        out += ["", "On the compiled path the step's own cost is a few microseconds of "
                "per-call overhead that does not grow with n, so Pinocchio's O(n) recursions "
                "take over as the chain grows.", ""]
    return out


def simulate_section(d: dict[str, Any]) -> list[str]:
    """Whole-simulation table and the per-period ratio."""
    out = ["## Simulation (`bench_simulate.py`)", "",
           "`simulate()` of whole runs (best of 5): `loop_s` is the closed loop, `finish_s` "
           "the post-processing (kinematics, field velocity and distance per logged sample), "
           "`cpu_s` the process CPU time; `rtf` = simulated time / wall time, `rtf_cpu` = "
           "simulated time / CPU time; `period_us` = the closed loop per control period, "
           "`floor_period_us` = the Pinocchio calls of one period (the step's floor + 4 ABA "
           "calls per plant substep, timed alone), `ratio` = period_us / floor_period_us (gate: "
           "<= 2 at T = 1 ms); `plant_error_rad` = max |q - q_fine| against the same run with a "
           "10x finer plant step.", "", C.markdown_table(d["rows"], d["columns"]), "",
           _load_note(d["rows"]), "", SIM_NOTES, ""]
    return out


SIM_NOTES = """Per control period the sampled loop runs *fused* (`pvfc/kernels/period.py`): the
plant's four ABA calls per substep, each followed by the compiled RK4 stage
(`pvfc/kernels/plant.py`, bit-equal to the NumPy formula), the last one also checking the state
and forming the encoder reading; then the step's Pinocchio calls and kernels at that reading;
then one kernel that forms the torque, hands it to the plant's next period and writes the
sample's log row, all on persistent arrays. It computes exactly what the general loop (plant
protocol, sensor, `step`, log) computes, equal to the last bit (`tests/test_fused_loop.py`), and
runs only where every part is one it stands for (a noise-free encoder without delay, no safety
layer, no disturbance, every sample logged, the kernels' field and estimator, no overridden
method); otherwise the general loop runs. The floor times Pinocchio's ABA itself, as the loop
calls it. The CPU-time ratio includes the post-processing (`finish_s`: the kinematics and the
field at every logged sample, in Python), which the gate does not. The continuous mode calls
the NumPy controller path for every right-hand-side evaluation of DOP853 at rtol 1e-9; it is
the paper's reference, not a real-time mode."""


def coldstart_section(d: dict[str, Any]) -> list[str]:
    """The kernels' compile on a fresh install and the cache load afterwards."""
    out = ["## Cold start of the compiled kernels (`bench_coldstart.py`)", "",
           "Fresh processes with an empty numba cache (`cold`) and with the cache it left "
           "(`warm`: every later run, test worker and Dask worker). `first_step_s` = reset + "
           "one step, i.e. the kernels' compile (cold) or cache load (warm).", "",
           C.markdown_table(d["rows"], d["columns"]), ""]
    if d.get("compile_s") is not None:
        out.append(f"Compile on a fresh install: **{d['compile_s']:.1f} s** (once; `./run tests` "
                   "runs `python -m pvfc.kernels.warm` first so that the test workers only "
                   f"load the cache); cache load per process: {d['cache_load_s']:.2f} s. "
                   + _load_note(d["rows"]))
    return out + [""]


def startup_section(d: dict[str, Any]) -> list[str]:
    """Start-up of ``pvfc --help`` and ``pvfc validate`` against same-run references."""
    out = ["## Start-up of the command (`bench_startup.py`)", "",
           f"Fresh processes, wall time, median (and minimum) of {d.get('rounds', '?')} "
           "interleaved rounds after a warm-up round: `pvfc --help` and `pvfc validate "
           f"{d.get('scenario', 'fields/paper_circle.yaml')}` (parse and build, no simulation), "
           "with the interpreter alone (`python -c pass`) and `import numpy, pinocchio` as the "
           "references measured in the same run (`ratio_to_python`, `ratio_to_imports`)"
           + (f"; `baseline`: the same commands on the tree {d['baseline']}" if d.get("baseline")
              else "") + ".", "",
           C.markdown_table(d["rows"], d["columns"]), ""]
    return out


def interleaved_section(d: dict[str, Any]) -> list[str]:
    """Old tree against new tree, interleaved (issue 19's no-slowdown check)."""
    old = d.get("machine", {}).get("old", {})
    return ["## Old tree against new, interleaved (`bench_interleaved.py`)", "",
            f"The benchmarks of this tree run against the sources of `{old.get('revision', '?')}` "
            f"({str(old.get('commit', '?'))[:10]}, the tree before the layout refactor) and of "
            f"this tree in turn, {d.get('rounds', '?')} rounds; per figure the median of each "
            "tree's rounds and new / old (start-up: `bench_startup.py --baseline`, its own 15 "
            "interleaved rounds). The gate is the median of the ratios.", "",
            C.markdown_table(d["rows"], d["columns"]), "",
            "Single figures move more than the median: on this machine a step's time is "
            "bimodal from one fresh process to the next (e.g. the UR5 pose step 9.0 or 12.8 us, "
            "the xArm7's 8 or 11 us, in either tree), and a 3-round median can land in either "
            "mode.", ""]


def memory_section(d: dict[str, Any]) -> list[str]:
    """Peak memory table."""
    return ["## Memory (`bench_memory.py`)", "",
            f"Paper example, sampled, T = {d.get('control_period_s', 0.00025) * 1e3:g} ms; "
            "each run in a fresh subprocess; peak RSS from `getrusage`. Ratio of the long "
            f"run's peak to the short run's: {f(d.get('ratio_long_full'))} without "
            f"decimation, {f(d.get('ratio_long_decimated'))} with it.", "",
            C.markdown_table(d["rows"], d["columns"]), "",
            "Most of the peak is the interpreter with NumPy, SciPy and Pinocchio loaded "
            "(`rss_before_mb`). The log is preallocated for the logged samples only and the "
            "torque statistics use a fixed block, so with `output.log_every` the memory of a "
            "run is bounded by the number of logged samples, not by its duration.", ""]


def estimators_section(d: dict[str, Any]) -> list[str]:
    """The estimator study: pivot tables, the PNG and findings from the numbers."""
    rows = d["rows"]
    variants = list(dict.fromkeys(r["estimator"] for r in rows))
    cols = list(dict.fromkeys((r["T_ms"], r["counts"]) for r in rows))
    idx = {(r["estimator"], r["T_ms"], r["counts"]): r for r in rows}

    def pivot(key: str, unit: str) -> list[str]:
        head = "| estimator | " + " | ".join(f"T={T:g} ms, {c}" for T, c in cols) + " |"
        lines = [head, "|" + " --- |" * (len(cols) + 1)]
        for v in variants:
            cells = []
            for T, c in cols:
                r = idx.get((v, T, c), {})
                val = r.get(key)
                cells.append(("div. " if r.get("diverged") else "") + C.fmt(val))
            lines.append(f"| {v} | " + " | ".join(cells) + " |")
        return [f"{unit}:", "", *lines, ""]

    out = ["## Estimator study (`bench_estimators.py`)", "",
           "The paper example in sampled mode, 2 s, per control period T x encoder counts "
           "per revolution x estimator; figures over the last half of each run.", "",
           "![estimator study](results/estimators.png)", ""]
    out += pivot("contour_error_rms_mm", "Contour error RMS [mm]")
    out += pivot("torque_chatter", "Torque chatter, std of the sample-to-sample torque change, "
                 "worse joint [N m]")
    out += ["### Findings", "", *estimator_findings(rows, cols, idx), ""]
    return out


def estimator_findings(rows: list[dict[str, Any]], cols: list[tuple[float, str]],
                       idx: dict[tuple[str, float, str], dict[str, Any]]) -> list[str]:
    """Plain statements computed from the study's numbers."""
    out: list[str] = []
    periods = list(dict.fromkeys(T for T, _ in cols))
    F, BD = "filter A=1000 implicit", "backward difference"

    def val(v: str, T: float, c: str, key: str) -> float | None:
        r = idx.get((v, T, c))
        x = None if r is None else r.get(key)
        return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else x

    def pair(T: float, c: str, a: str = F, b: str = BD) -> str | None:
        e1, e2 = val(a, T, c, "contour_error_rms_mm"), val(b, T, c, "contour_error_rms_mm")
        c1, c2 = val(a, T, c, "torque_chatter"), val(b, T, c, "torque_chatter")
        if None in (e1, e2, c1, c2):
            return None
        return (f"T = {T:g} ms: contour {e1:.3g} vs {e2:.3g} mm, chatter {c1:.3g} vs "
                f"{c2:.3g} N m")

    for c, label in (("2^12", "coarse encoder (2^12 counts)"),
                     ("2^16", "fine encoder (2^16 counts)"), ("ideal", "ideal sensor")):
        parts = [p for T in periods if (p := pair(T, c))]
        if not parts:
            continue
        e_wins = sum(val(F, T, c, "contour_error_rms_mm") < val(BD, T, c, "contour_error_rms_mm")
                     for T in periods if pair(T, c))
        c_wins = sum(val(F, T, c, "torque_chatter") < 0.8 * val(BD, T, c, "torque_chatter")
                     for T in periods if pair(T, c))
        n = len(parts)
        verdict = (f"contour error lower at {e_wins} of {n} periods, torque chatter lower "
                   f"(by > 20 %) at {c_wins} of {n}")
        out.append(f"- **{label}**, filter (A = 1000, implicit) vs backward difference: "
                   f"{verdict}; " + "; ".join(parts) + ".")
    # Euler at a T >= 2 and at a T = 1
    for A in (300, 1000, 3000):
        for T in periods:
            aT = A * T * 1e-3
            if aT >= 2.0 - 1e-9:
                e = idx.get((f"filter A={A} euler", T, "ideal"), {})
                i = idx.get((f"filter A={A} implicit", T, "ideal"), {})
                if e and i:
                    out.append(
                        f"- **Euler at a T = {aT:g}** (A = {A}, T = {T:g} ms, ideal sensor) "
                        f"chatters: {C.fmt(e.get('torque_chatter'))} N m against "
                        f"{C.fmt(i.get('torque_chatter'))} N m for the implicit form (contour "
                        f"{C.fmt(e.get('contour_error_rms_mm'))} vs "
                        f"{C.fmt(i.get('contour_error_rms_mm'))} mm)"
                        + (", diverged" if e.get("diverged") else "") + ".")
            if abs(aT - 1.0) < 1e-9 and (p := pair(T, "2^12", f"filter A={A} euler")):
                out.append(f"- **At a T = 1** (A = {A}, T = {T:g} ms, 2^12 encoder), Euler "
                           f"filter vs backward difference: {p}. The chatter is nearly the "
                           "difference's (for small xi the two are the same), the contour "
                           "error is not: a count spike that drives xi past tanh's linear "
                           "range leaves xi - tanh(xi) in the state, so large spikes are "
                           "smoothed.")
    # A against quantization
    for T in periods[:1]:
        parts = []
        for A in (300, 1000, 3000):
            ch = val(f"filter A={A} implicit", T, "2^12", "torque_chatter")
            e = val(f"filter A={A} implicit", T, "2^12", "contour_error_rms_mm")
            if ch is not None and e is not None:
                parts.append(f"A = {A}: chatter {ch:.3g} N m, contour {e:.3g} mm")
        if parts:
            out.append(f"- **Higher A amplifies quantization** (implicit filter, 2^12, "
                       f"T = {T:g} ms): " + "; ".join(parts) + ".")
    for c, counts in (("2^12", 4096), ("2^16", 65536)):
        res = 2 * math.pi / counts
        amp = ", ".join(f"{A * res:.3g}" for A in (300, 1000, 3000))
        bd = ", ".join(f"{res / (T * 1e-3):.3g}" for T in periods)
        out.append(f"- One count of the {c} encoder is {res:.3g} rad: a filter or dirty "
                   f"derivative estimate moves by ~A x resolution = {amp} rad/s for "
                   f"A = 300, 1000, 3000; the backward difference by resolution / T = {bd} rad/s "
                   f"at T = {', '.join(f'{T:g}' for T in periods)} ms.")
    # the chatter floor with ideal measurements: the same for every stable estimator?
    floors = []
    for T in periods:
        vals = [x for v in dict.fromkeys(r["estimator"] for r in rows)
                if (x := val(v, T, "ideal", "torque_chatter")) is not None
                and not (("euler" in v) and float(v.split("A=")[1].split()[0]) * T * 1e-3 >= 2)]
        if vals and max(vals) <= 1.2 * min(vals):
            floors.append(f"{min(vals):.3g}-{max(vals):.3g} N m at T = {T:g} ms")
    if floors:
        out.append("- With ideal measurements every stable estimator, the measured velocity "
                   "included, shows the same chatter (" + "; ".join(floors) + "): that floor is "
                   "the torque's own change along the motion (it halves with T: "
                   "delta tau ~ tau' T), not estimation noise.")
    best = []
    for T, c in cols:
        cand = [(val(v, T, c, "contour_error_rms_mm"), v)
                for v in dict.fromkeys(r["estimator"] for r in rows)
                if v != "measured velocity"
                and not idx.get((v, T, c), {}).get("diverged")]
        cand = [x for x in cand if x[0] is not None]
        if cand:
            e, v = min(cand)
            best.append(f"{T:g} ms/{c}: {v} ({e:.3g} mm)")
    out.append("- Lowest contour error among the position-only estimators: "
               + "; ".join(best) + ".")
    bd = [val(BD, T, "2^12", "contour_error_rms_mm") for T in periods]
    fine = []
    for T in periods:
        a, d, m = (val(v, T, "ideal", "contour_error_rms_mm") for v in (F, BD, "measured velocity"))
        if None not in (a, d, m):
            fine.append(f"T = {T:g} ms: filter {a:.3g}, difference {d:.3g}, tachometer {m:.3g} mm")
    fine_text = ("With ideal measurements there is nothing to smooth and the position-only "
                 "estimators end up alike (" + "; ".join(fine) + "): the filter costs nothing "
                 "where differencing works, and gains where the encoder is coarse.") if fine else ""
    notes = ESTIMATOR_NOTES.replace("@BD@", ", ".join(C.fmt(x) for x in bd))
    out += ["", notes.replace("@FINE@", fine_text)]
    return out


ESTIMATOR_NOTES = """**Why.** Linearised, the filter's error at period T obeys
xi_{k+1} ~ (1 - a T) xi_k + a (T omega_d - dq). Forward Euler is stable only for a T < 2;
past it the tanh keeps xi bounded but xi swings by order one every sample, and K_v tanh(xi)
turns that into torque chatter of order K_v. At a T = 1 the Euler filter is, to third order in
xi, the backward difference of q (xi - tanh xi ~ xi^3/3), so it can differ from differencing only
where a T is well below 1. The implicit form is a contraction for every a T. With a coarse
encoder every estimator differentiates a staircase: one count moves the estimate by
~A x resolution (filter, dirty derivative) or resolution / T (backward difference), and
K_v tanh(xi) passes it on. When the spikes exceed tanh's linear range (the backward
difference at 2^12: resolution / T = 1.5-6 rad/s per count) the torque is bang-bang and its
average no longer follows the mean velocity error: the velocity loop's effective gain
collapses and the contour error grows as T shrinks (@BD@ mm). The filter's xi is the
velocity error smoothed over ~1/A (the tanh inside (26) limits how fast it moves), so it stays
near the linear range: there it wins on both counts. @FINE@
The measured-velocity row is the ideal reference."""


def robustness_section(d: dict[str, Any]) -> list[str]:
    """The model-error study (issue 15): findings, the plot, the full table."""
    found = d.get("findings", [])
    out = ["## Robustness to model error (`bench_robustness.py`)", "",
           "The law (19) with the nominal model against a plant with one kind of error at a "
           "time (every link, same relative error; `pvfc sweep` over `plant.mismatch.*`, "
           "`plant.friction_scale`, `plant.payload_mass`, `plant.disturbance`); contour error "
           "RMS over the last half of the run relative to the exact-model run. Paper arm: "
           "Section 5 circle, sampled at 1 kHz, 3 s; Panda: `fields/panda_circle3d.yaml`, 4 s.",
           "", "![robustness](results/robustness.png)", "",
           C.markdown_table(found, ["robot", "kind", "direction", "unit", "range",
                                    "doubles_at", "lost_at", "diverges_at", "worst_ok_ratio"]),
           ""]
    out += ["### Findings", "", *robustness_findings(d["rows"], found), ""]
    if d.get("drives"):
        out += ["### The drives: armature, damping, Coulomb friction (issue 28)", "",
                "The Panda circle (hand gains of `fields/panda_circle3d.yaml`, 3 s) with "
                "FR3-like drive parameters in the plant only, each kind alone and all together, "
                "on both plants; `model` = the URDF's model, `identified` = `pvfc identify "
                "--params drive` (5 s) on that plant then `robot.dynamics` (with the law's "
                "Coulomb compensation), `identified, no compensation` = the same with "
                "`controller.coulomb=0`. Ratio to the run without drives; "
                "`identify_max_rel_error` is the worst relative error of the identified drive "
                "parameters of that kind. See docs/dynamics.md for what MuJoCo's friction loss "
                "(a soft constraint) changes.", "",
                C.markdown_table(d["drives"], d.get("drive_columns") or list(d["drives"][0])),
                ""]
    out += ["<details><summary>Every cell</summary>", "",
            C.markdown_table(d["rows"], d["columns"]), "", "</details>", ""]
    return out


def franky_section(d: dict[str, Any]) -> list[str]:
    """Issue 28's acceptance on franky-sim (``bench_robustness.py --franky``, run by hand)."""
    rows = d["rows"]
    by = {(r["way"], r.get("params")): r for r in rows}
    model = by.get(("model", None), {}).get("contour_error_rms_mm")
    ident = by.get(("identified", "all"), {}).get("contour_error_rms_mm")
    verdict = ("" if model is None or ident is None else
               f"The URDF's model leaves {f(model)} mm; identified (`--params all`), "
               f"{f(ident)} mm: {'within' if ident <= d['bar_mm'] else 'above'} the "
               f"{d['bar_mm']:g} mm bar.")
    return ["## The arm as it is, on franky-sim (`bench_robustness.py --franky`)", "",
            "The Panda circle (`fields/panda_circle3d.yaml`, automatic gains, the field placed "
            "from the measured posture) on franky-sim's FR3 (MuJoCo: armature, damping and "
            "Coulomb friction the URDF does not declare) through `pvfc drive`, each run on a "
            "fresh simulator at its default posture: the URDF's model; `pvfc identify --franka` "
            f"({f(d['identify_s'])} s, through the driver and its safety profile; the "
            "regressor's torque is the command plus `Model.gravity(state)`), then `pvfc drive` "
            "with `robot.dynamics` set to the identified file. Contour error RMS over the last "
            f"half of the {f(d['drive_s'])} s run. {verdict} Run by hand (it needs `.ci/sims`); "
            "`tests/test_hardware.py` runs the identified case in the hardware tests.", "",
            C.markdown_table(rows, d["columns"]), ""]


def robustness_findings(rows: list[dict[str, Any]], found: list[dict[str, Any]]) -> list[str]:
    """Plain statements computed from the study's numbers."""
    out = []

    def at(x: dict[str, Any], key: str) -> str:
        if x["kind"] == "friction":  # a scale factor, not a signed error
            return f"friction x {C.fmt(x[key])}"
        return f"{x['kind']} {x['direction']}{C.fmt(abs(x[key]))} {x['unit']}"

    for robot in dict.fromkeys(r["robot"] for r in rows):
        fs = [x for x in found if x["robot"] == robot]
        nominal = next((r for r in rows if r["robot"] == robot and r.get("nominal")), {})
        dbl = [at(x, "doubles_at") for x in fs if x["doubles_at"] is not None]
        lost = [at(x, "lost_at") for x in fs if x.get("lost_at") is not None]
        div = [at(x, "diverges_at") for x in fs if x["diverges_at"] is not None]
        never = [f"{x['kind']} {x['direction']} (to {x['range'].split('..')[1]} {x['unit']}, "
                 f"worst {C.fmt(x['worst_ok_ratio'])}x)" for x in fs if x["doubles_at"] is None]
        out.append(
            f"- **{robot}** (exact model: contour RMS "
            f"{C.fmt(nominal.get('contour_error_rms_mm'))} mm). Doubles with: "
            + (", ".join(dbl) or "none in range") + ". Path lost (contour RMS > 10 % of the "
            "radius) with: " + (", ".join(lost) or "none in range") + ". Diverges with: "
            + (", ".join(div) or "none in range") + ". Never doubles: " + (", ".join(never)
                                                                           or "-") + ".")
    out += ["", ROBUSTNESS_NOTES]
    return out


ROBUSTNESS_NOTES = """**Why.** Errors that the law's feedforward M a + C w + g mis-cancels by a
torque dtau reach the joint velocity loop, whose only feedback is K_v tanh(xi): near xi = 0 it
is a velocity gain K_v [N m s/rad], so the velocity error is about dtau / K_v, and a dtau above
K_v cannot be balanced at all (tanh saturates at K_v). With the paper's K_v = 5 N m s/rad a
gravity error of a few N m (a few per cent of the links' mass, a centre of mass a few mm off, a
payload of a few hundred grams, a force of a few N at the tip) already moves the velocity by a
sizeable fraction of omega_d, and the contour error follows; beyond ~K_v the arm sags off the
path but its speed stays bounded (friction and the bounded tanh): the run "loses the path"
without diverging. Errors in the rotational inertia alone and in friction act only while the arm
accelerates or moves, so they matter least. There is no integral action in (19): a constant
error is never learnt away."""


def realtime_section(d: dict[str, Any]) -> list[str]:
    """The wall-clock loop (issue 15)."""
    out = ["## Real-time loop (`bench_realtime.py`)", "",
           "`pvfc run --realtime` spinning on the wall clock, safety layer on, policy `hold`; "
           "compute = the step from measurement to torque; jitter = wake-up delay after the "
           "tick; overrun = a step finished after the next tick. The simulated plant is "
           "integrated inside the loop (on a real arm that time is free). Load average "
           "(1 min) at start and end of each run: the machine is shared.", "",
           C.markdown_table(d["rows"], d["columns"]), ""]
    if d.get("note"):
        out += [f"**{d['note']}** (the target asks for a load below 1).", ""]
    return out


def hardware_section(d: dict[str, Any]) -> list[str]:
    """pvfc's step inside libfranka's torque loop on franka-sim (issue 27)."""
    m = d["machine"]
    out = ["## A real arm's loop (`bench_hardware.py`)", "",
           f"pvfc drive inside libfranka's torque loop against {d.get('simulator')}, beside a "
           "zero-torque loop in the same run (alternated, one simulator process): compute = "
           "from the state read to the command written [us]; late = robot-clock period "
           "> 1.5 ms; `first_over_median` = the first cycle's compute time over the run's "
           "median (target <= 2; the target row is the median over the runs). "
           f"Load average at the start {m.get('load_average_start')}, at the end "
           f"{m.get('load_average_end')} (2 cores, shared: the simulator's physics and pvfc "
           "compete for them).", "",
           C.markdown_table(d["rows"], d["columns"]), ""]
    for t in d.get("targets", []):
        out.append(f"- {t['target']}: **{f(t['measured'])}** ({t['limit']}: "
                   f"{'met' if t['met'] else 'not met'}).")
    warn = d.get("simulator_rate_warnings") or []
    if warn:
        count = d.get("simulator_rate_warning_count")
        out.append("- The simulator reported falling behind real time "
                   + (f"{count} time(s)" if count is not None else "(its last reports kept)")
                   + f" (last: `{warn[-1].split(': ', 1)[-1]}`).")
    if d.get("pvfc_message"):
        out.append(f"- pvfc's last line (the FR3 of franky-sim's URDF against franka-sim's "
                   f"MuJoCo FR3; the verdict is the model-error issue's): {d['pvfc_message']}")
    return out + [""]


def estimator_study_section(d: dict[str, Any]) -> list[str]:
    """The issue-13 study: protocol, tuned parameters, tables, Pareto plot, findings."""
    pr = d["protocol"]
    tun = pr["tuning"]
    hb = pr["held_back"]
    out = [
        "## Velocity estimators compared (`bench_estimator_study.py`)", "",
        f"Run on {d['date']}: {d['runs']} closed-loop runs through `pvfc sweep` (Dask, one "
        f"local cluster of {d.get('workers', 2)} worker(s)) in **{d['wall_time_s']:.0f} s** "
        "wall time "
        f"({d.get('cells_cpu_s', float('nan')):.0f} s of CPU time in the cells; load average "
        f"{d['machine'].get('load_average_start')} at the start, "
        f"{d['machine'].get('load_average_end')} at the end, on a 2-core machine shared "
        "with six other developers: the wall time is inflated by the load, the CPU time is "
        "what the study costs).", "",
        "### Protocol", "",
        f"- **Tuning scenario**: each robot's own scenario (paper arm `fields/paper_circle.yaml`"
        f", Panda `fields/panda_circle3d.yaml`) in sampled mode at T = {tun['T'] * 1e3:g} ms, "
        f"a {tun['counts']}-count encoder, Gaussian noise sigma = {tun['noise_counts']} count, "
        f"delay {tun['delay']}; {pr['duration_s']:g} s runs; metrics over the last half.",
        f"- **Objective**: J = contour error RMS [m] + lambda x torque chatter [N m] with "
        f"**lambda = {pr['lambda_m_per_Nm']:g} m/(N m)** (1 N m of chatter, the worse "
        "joint's std of the sample-to-sample torque change, costs as much as 0.1 mm of "
        f"contour error); runs that diverge or end above {pr['converged_mm']:g} mm are not "
        "eligible.",
        "- **Grid per estimator** (the same size order for all): "
        + "; ".join(f"{k}: " + ", ".join(json.dumps(v, sort_keys=True) for v in vs)
                    for k, vs in pr["tuning_grid"].items()) + ". `feedforward` (the omega_d "
        "feedforward, `pvfc/estimators/_feedforward.py`: differentiate q - sum(T omega_d) and "
        "add omega_d, as the paper's filter does by construction) is searched like any other "
        "parameter, on and off, for the estimators that take it.",
        "- **Test**: the tuned parameters unchanged on T in {1, 0.5, 0.25} ms x encoder "
        "{2^12, 2^14, 2^16, ideal} x noise {0, 1 count} (ideal: 0) x delay {0, 1 sample}, "
        "both robots (the full product, 84 cells x 9 estimators); the tuning cell is left out "
        "of the aggregates. Aggregates are geometric means over the test cells.",
        f"- **Held-back check**: T = {hb['T'] * 1e3:g} ms, {hb['counts']} counts (outside "
        "the grid) vs the nearest grid point in (log T, log counts); Kendall tau-b of the "
        "contour-error rankings, ties within 10 %.", "",
        "### Tuned parameters", "",
        "| estimator | " + " | ".join(d["tuned"]) + " |",
        "| --- | " + " | ".join("---" for _ in d["tuned"]) + " |",
    ]
    kinds = list(next(iter(d["tuned"].values())))
    for k in kinds:
        cells = []
        for robot in d["tuned"]:
            t = d["tuned"][robot][k]
            j = t["J"]
            cells.append(f"{json.dumps(t['params'], sort_keys=True)} (J = "
                         f"{'-' if not math.isfinite(j) else f'{1e3 * j:.3g} mm'})")
        out.append(f"| {k} | " + " | ".join(cells) + " |")
    edge = []
    for robot, per in d["tuned"].items():
        for k, t in per.items():
            for pname, val in t["params"].items():
                vals = sorted({v[pname] for v in pr["tuning_grid"].get(k, []) if pname in v
                               and isinstance(v[pname], (int, float))})
                if len(vals) > 2 and isinstance(val, (int, float)) and val in (vals[0], vals[-1]):
                    edge.append(f"{robot} {k} {pname} = {val:g}")
    if edge:
        out += ["", "Optima at an edge of their grid (a wider grid might move them; the "
                "ranking is for the grid as run): " + "; ".join(edge) + "."]
    out += ["", "### Results over the test cells", "",
            C.markdown_table(d["rows"], d["columns"]), "",
            "`contour_mm_gmean` [mm], `chatter_gmean` [N m], `velocity_error_gmean` [rad/s]: "
            "geometric means over the cells that ran to the end; `lag_ms_median` [ms]: median "
            "lag of the estimate behind the true velocity; `best_cells`: cells where it had the "
            "lowest contour error among the position-only estimators.", "",
            "![Pareto plot: contour error vs torque chatter](results/estimator_pareto.png)", ""]
    for axis, table in d.get("axis_tables", {}).items():
        if table:
            out += [f"Contour error RMS [mm] by {axis} (geometric mean):", "",
                    C.markdown_table(table, list(table[0])), ""]
    bpc = d.get("best_per_cell", {})
    if bpc:
        combos = sorted({tuple(k.split()[3:5]) for k in bpc})
        head = [f"noise {n}, delay {dl}" for n, dl in combos]
        out += ["Lowest contour error per test cell (position-only estimators; `-`: the tuning "
                "cell or a cell not run):", "",
                "| robot | T [ms] | encoder | " + " | ".join(head) + " |",
                "| --- | --- | --- | " + " | ".join("---" for _ in head) + " |"]
        keys = sorted({tuple(k.split()[:3]) for k in bpc},
                      key=lambda x: (x[0] != "paper", -float(x[1]), x[2]))
        for robot, T, enc in keys:
            cells = [bpc.get(f"{robot} {T} {enc} {n} {dl}", "-") for n, dl in combos]
            out.append(f"| {robot} | {T} | {enc} | " + " | ".join(cells) + " |")
        out.append("")
    out += ["### Held-back check", ""]
    for t in d.get("held_back", []):
        out.append(f"- {t['robot']}: {t['scenario']} vs grid {t['nearest']}: Kendall tau-b = "
                   f"**{t['kendall_tau_b']:.2f}** ({'met' if t['met'] else 'not met'}); "
                   f"held-back ranking {', '.join(t['ranking_held_back'])}; grid ranking "
                   f"{', '.join(t['ranking_grid'])}.")
    out += ["", "### Cost per update (serial micro-benchmark)", "",
            C.markdown_table(d.get("micro", []), ["estimator", "n", "median_us",
                                                  "ratio_to_difference"]), "",
            "Median of single `update` calls on a recorded 4096-count motion at T = 1 ms "
            "(public array API, tuned parameters of the paper arm); the ratio is to the "
            "backward difference measured in the same run.", "",
            "### Findings", "", *d.get("findings", []), ""]
    return out


def learned_section(d: dict[str, Any]) -> list[str]:
    """The learned fields on the 30 LASA shapes (bench_learned.py)."""
    s = d.get("summary", {})
    cols = ["shape", "rmse_mm_s", "rmse_base_mm_s", "dtw_mm", "dtw_base_mm", "grid_success",
            "grid_success_base", "fit_s", "fit_base_s", "matches_shipped"]
    out = [
        "## Learned fields on the LASA shapes (`bench_learned.py`)", "",
        "Each of the LASA handwriting shapes (7 demonstrations, positions in mm) refitted "
        "(seed 0) and checked against its shipped fit; the stable field (GMR + quadratic "
        "Lyapunov correction, `type: learned`; its decrease rate per shape by the "
        "documented rule of `model.fit`) against the baseline, the same GMR "
        "unconstrained (`stable: false`). RMSE: velocity at the demonstration samples [mm/s]; "
        "DTW: mean point distance along the optimal warping path between each demonstration "
        "and the integral curve from its start, 100 samples each [mm]; grid success: fraction "
        f"of {s.get('grid', 10)} x {s.get('grid', 10)} starts over the bounding box enlarged "
        "by 50 % within 1 mm of the target at 5x the demonstration duration; fit times [s] "
        "(baseline: the mixture alone).", "",
        f"- Mean RMSE {f(s.get('mean_rmse_mm_s'))} mm/s (baseline "
        f"{f(s.get('mean_rmse_base_mm_s'))}, ratio **{f(s.get('rmse_ratio'))}**); mean DTW "
        f"{f(s.get('mean_dtw_mm'))} mm (baseline {f(s.get('mean_dtw_base_mm'))}, ratio "
        f"**{f(s.get('dtw_ratio'))}**).",
        f"- Every grid start converges on {s.get('shapes_all_grid_starts_converge')} of "
        f"{s.get('shapes')} shapes (baseline: {s.get('shapes_base_all_converge')}; its mean "
        f"success {f(s.get('mean_grid_success_base'))}: the unconstrained regression keeps a "
        "velocity at the target and does not stop there).",
        f"- Mean fit {f(s.get('mean_fit_s'))} s (mixture alone {f(s.get('mean_fit_base_s'))} "
        f"s; load average {s.get('load_average')}); refits match the shipped files: "
        f"{C.fmt(s.get('all_match_shipped'))}.", "",
        C.markdown_table(d.get("rows", []), cols), "",
    ]
    return out


def baselines_section(d: dict[str, Any]) -> list[str]:
    """The baselines study (bench_baselines.py writes the same section itself)."""
    from bench_baselines import report_section

    return report_section(d)


def sweep_section(d: dict[str, Any]) -> list[str]:
    """The sweep benchmark (another module's), if it saved its JSON."""
    cols = d.get("columns") or (list(d["rows"][0]) if d.get("rows") else [])
    out = ["## Sweep (`bench_sweep.py`)", "",
           f"A {d.get('config', {}).get('cells', '?')}-cell sweep of the paper example "
           f"(measured {d.get('date', '?')}), each mode best of "
           f"{d.get('config', {}).get('repeat', 1)}:", "",
           C.markdown_table(d.get("rows", []), cols), ""]
    if "speedup" in d:
        met = "met" if d.get("target_met") else "**not met**"
        out += [
            f"- Speed-up, 2 workers vs 1: **{d['speedup']:.2f}x** (median of the repetitions "
            f"{d.get('speedup_median', float('nan')):.2f}x; target >= "
            f"{d.get('target_speedup', 1.8):g}x: {met}); vs a plain in-process loop "
            f"{d.get('speedup_vs_loop', float('nan')):.2f}x.",
            f"- Engine overhead per cell (1 worker vs the plain loop): "
            f"{1e3 * d.get('overhead_per_cell', float('nan')):.0f} ms, of which "
            f"{1e3 * d.get('engine_overhead_per_cell', float('nan')):.0f} ms outside the cells "
            "(scheduling, the CSV row, the plot); the rest is the cells running slower in a "
            "worker process than in-process (the worker's event loop and monitors share the "
            "interpreter), and run-to-run noise on this shared 2-core machine.",
            "",
        ]
    return out


def fuzz_section(d: dict[str, Any]) -> list[str]:
    """The long profile of the loader fuzz test (``fuzz_long.py``), if it saved its JSON."""
    m = d.get("machine", {})
    found = "found nothing" if not d.get("failed") else f"**{d['failed']} tests failed**"
    return [
        "## Fuzzing the loader (`fuzz_long.py`)", "",
        f"`tests/test_fuzz.py` with `PVFC_FUZZ_EXAMPLES={d.get('examples_per_test')}` "
        f"(Hypothesis {d.get('hypothesis', '?')}, random, up to {d.get('examples_per_test')} "
        f"examples per test, {d.get('tests')} tests: scenario files as bytes / text / YAML, "
        "any value at any scenario key through validation and the field factory, `--set` and "
        "`--grid` text; the known hostile cases as explicit examples): "
        f"{found}, {d.get('wall_s')} s wall (2 pytest-xdist workers on {m.get('cores', '?')} "
        f"cores), measured "
        f"{m.get('date', '?')}, load average {m.get('load_average_start')} -> "
        f"{m.get('load_average_end')}. The property: only pvfc's own exceptions escape, with "
        "a message of at most 2000 characters. CI runs the same tests derandomised with 100 "
        "examples each.", "",
        C.markdown_table(d.get("rows", []), ["test", "examples", "result", "time_s"]), "",
    ]


def estimator_defaults_section(d: dict[str, Any]) -> list[str]:
    """Issue 26: every estimator at its derived defaults on the widened grid."""
    g = d["grid"]
    out = [
        "## Estimators at their derived defaults (`bench_estimator_study.py --defaults`)", "",
        f"Run on {d['date']}: {d['runs']} closed-loop runs of the paper arm "
        f"(`fields/paper_circle.yaml`, sampled, {d['duration_s']:g} s) through `pvfc sweep` "
        f"(one Dask worker) in **{d['wall_time_s']:.0f} s** wall time "
        f"({d.get('cells_cpu_s', float('nan')):.0f} s of CPU time in the cells; load average "
        f"{d['machine'].get('load_average_start')} at the start, "
        f"{d['machine'].get('load_average_end')} at the end).", "",
        f"- **Rule** (`pvfc/estimators/defaults.py`, tested by "
        f"`tests/test_estimator_defaults.py`): {d['rule']}",
        f"- **Grid**: T in {g['T_ms']} ms x encoder {g['counts']} counts x noise "
        f"{g['noise_counts']} counts; every position-only estimator at its derived defaults "
        "(no tuning), `controller.A` automatic.",
        "- **Recommendation**: per condition, the estimator of lowest J = contour error RMS + "
        "1e-4 m/(N m) x torque chatter among the runs that converged (contour error RMS < "
        "5 mm); `failed`: the estimators that did not.",
        "- **Held-back check**: conditions outside the grid vs the nearest grid condition in "
        "(log T, log counts, log(1 + noise)); Kendall tau-b of the contour-error rankings "
        "(ties within 10 %; a failed run ranks last), target >= 0.6.", "",
        C.markdown_table(d["rows"], d["columns"]), "",
        "| held-back condition | nearest grid condition | Kendall tau-b | met | nearest row's "
        "pick | its extra contour error here | not converged (held back) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for h in d["held_back"]:
        r = h.get("pick_regret")
        out.append(f"| {h['condition']} | {h['nearest']} | {h['kendall_tau_b']:.3g} | "
                   f"{'yes' if h['met'] else 'no'} | {h.get('nearest_pick') or '-'} | "
                   f"{'-' if r is None else f'{100 * r:.0f} %'} | "
                   f"{', '.join(h['not_converged_held_back']) or '-'} |")
    sys.path.insert(0, str(C.HERE))
    from bench_estimator_study import held_back_meaning

    return out + ["", held_back_meaning(d["held_back"]), ""]


def write_report(results: Path, out: Path) -> Path:
    """Write RESULTS.md from the JSON files in ``results``."""
    data = {name: d for name in NAMES if (d := load(results, name)) is not None}
    # the old/new comparison runs by hand (it needs --old REV); included when its JSON exists
    if (inter := load(results, "interleaved")) is not None:
        data["interleaved"] = inter
    if not data:
        raise SystemExit(f"no benchmark JSON in {results}: run the benchmarks first")
    lines = ["# pvfc benchmark results", "",
             "Regenerated by `python benchmarks/run_all.py` from `benchmarks/results/*.json`; "
             "do not edit by hand. Each script also runs alone (`--json`, `--compare`, "
             "`--tiny`).", ""]
    if any(d.get("tiny") for d in data.values()):
        lines += ["**Smoke-size (`--tiny`) figures: not representative.**", ""]
    lines += targets_section(data) + machine_section(data)
    sections = {"step": step_section, "scaling": scaling_section,
                "simulate": simulate_section, "coldstart": coldstart_section,
                "startup": startup_section, "interleaved": interleaved_section,
                "memory": memory_section,
                "estimators": estimators_section, "robustness": robustness_section,
                "realtime": realtime_section, "estimator_study": estimator_study_section,
                "estimator_defaults": estimator_defaults_section,
                "learned": learned_section, "baselines": baselines_section,
                "hardware": hardware_section}
    for name, fn in sections.items():
        if name in data:
            lines += fn(data[name])
    sweep = load(results, "sweep")
    if sweep is not None:
        lines += sweep_section(sweep)
    franky = load(results, "robustness_franky")
    if franky is not None:
        lines += franky_section(franky)
    fuzz = load(results, "fuzz")
    if fuzz is not None:
        lines += fuzz_section(fuzz)
    mutation = load(results, "mutation")
    if mutation is not None:
        from bench_mutation import BEGIN, END, report_section

        lines += [BEGIN, *report_section(mutation), END]
    out.write_text("\n".join(lines).rstrip() + "\n")
    return out


def main(argv: list[str] | None = None) -> None:
    """Command line entry point."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", nargs="+", choices=(*NAMES, "sweep", "fuzz", "mutation"),
                   help="run only these")
    p.add_argument("--report-only", action="store_true", help="only rewrite RESULTS.md")
    p.add_argument("--tiny", action="store_true", help="smoke-test sizes")
    p.add_argument("--results", default=str(C.RESULTS_DIR), help="JSON folder")
    p.add_argument("--out", default=str(C.HERE / "RESULTS.md"), help="report file")
    args = p.parse_args(argv)
    results = Path(args.results)
    if not args.report_only:
        run(list(args.only or (*NAMES, "sweep")), results, args.tiny)
    print(f"wrote {write_report(results, Path(args.out))}")


if __name__ == "__main__":
    main()
