"""Robustness study: how much model error and process force the law (19) tolerates.

The law cancels M, C, g and F_v with the controller's nominal model; the simulated arm differs
(``plant.mismatch``, ``plant.friction_scale``, ``plant.payload_mass``, ``plant.disturbance``;
see :mod:`pvfc.sim.mismatch`). For the paper's arm (its Section 5 circle, sampled at 1 kHz) and
the Panda (``fields/panda_circle3d.yaml``) each kind of error is swept on its own with
``pvfc sweep`` (:func:`pvfc.sweep.run_sweep`, one local Dask cluster for all sweeps), up to
divergence:

- ``mass``: every moving link's mass and inertia x (1 + e) (``plant.mismatch.mass.*``);
- ``inertia``: every rotational inertia x (1 + e), mass kept (``plant.mismatch.inertia.*``);
- ``com``: every centre of mass moved by (d, d, d) m in its link frame (``plant.mismatch.com.*``);
- ``friction``: every joint's friction x s (``plant.friction_scale``);
- ``payload``: a point mass [kg] at the end effector (``plant.payload_mass``);
- ``force``: a constant downward force [N] at the end effector, world frame
  (``plant.disturbance``);
- ``random_force``: a random force at the end effector (a tool in contact), each world axis a
  Gauss-Markov process of the given standard deviation [N] and 5 Hz bandwidth, seed 0.

Reported per robot, kind and size: contour and field error RMS over the last half of the run,
their ratio to the exact-model run, and the status. Findings, per direction of the error: the
smallest error that doubles the contour error, the smallest that loses the path (contour RMS
above 10 % of the curve's radius) and the smallest that makes the run diverge (joint speed
above ``simulation.max_joint_speed``; "-" when none in the range).

**The drives** (issue 28, :func:`drive_study`): the Panda circle with FR3-like drive
parameters in the plant only (MuJoCo Menagerie's FR3: armature 0.195 kg m^2 on joints 1-4,
0.074 on 5-7; viscous 0.21 N m s/rad on 1-4; Coulomb 1.137 N m on 1-4, 0.763, 0.44, 0.248 on
5, 6, 7), each kind alone and all three together, on the Pinocchio plant (Coulomb as
F_c tanh(q'/0.01)) and on the MuJoCo plant (Coulomb as friction loss, a soft constraint), each
run three ways: ``model`` (the URDF's model, unaware of the drives), ``identified``
(``pvfc identify --params drive`` on that plant, 5 s, then ``robot.dynamics``: armature,
friction and the law's Coulomb compensation) and ``identified, no compensation``
(``controller.coulomb=0``). The reference is the run without any drive in plant and model.
The hand gains of ``fields/panda_circle3d.yaml`` (wrist K_v 1.1, 1.4, 0.17 N m) are kept.

**On franky-sim** (issue 28's acceptance, :func:`franky_study`; ``--franky``, run alone, by
hand or by ``run_all.py --only franky``: it needs the simulators of ``.ci/sims``): the Panda
circle (``fields/panda_circle3d.yaml``) on franky-sim's FR3 (MuJoCo: armature, damping and
Coulomb friction the URDF does not declare) through ``pvfc drive`` with the automatic gains,
each on a fresh simulator at its default posture: ``model`` (the URDF's model), ``identify``
(``pvfc identify --franka 127.0.0.1``, 5 s, through the hardware driver and its profile; the
default ``--params all``, and ``--params drive``) and ``identified`` (``pvfc drive`` with
``robot.dynamics`` set to that file). Contour error RMS over the last half of the 5 s run; the
acceptance bar is 1 mm for ``identified``.

Usage::

    python benchmarks/bench_robustness.py [--tiny] [--json FILE] [--png FILE] [--workers N]
        [--no-drives]
    python benchmarks/bench_robustness.py --franky [--tiny] [--json FILE]
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

ROOT = C.HERE.parent
QUIET = ["output.plots=false", "output.animation=false", "simulation.mode=sampled"]
ROBOTS = {
    "paper_2link": (None, ["simulation.duration=3.0"]),
    "panda": (ROOT / "fields" / "panda_circle3d.yaml", ["simulation.duration=4.0"]),
}
#: kind -> (grid key, sizes, how a size becomes the grid value, unit, extra base overrides)
KINDS = {
    "mass": ("plant.mismatch.mass.*",
             [-0.9, -0.5, -0.2, -0.05, -0.01, 0.01, 0.05, 0.2, 0.5, 1.0, 4.0, 20.0],
             lambda e: e, "relative", []),
    "inertia": ("plant.mismatch.inertia.*",
                [-0.9, -0.5, -0.2, -0.05, 0.05, 0.2, 0.5, 1.0, 4.0, 16.0],
                lambda e: e, "relative", []),
    "com": ("plant.mismatch.com.*", [0.0005, 0.001, 0.002, 0.005, 0.01, 0.05, 0.2],
            lambda d: [d, d, d], "m", []),
    "friction": ("plant.friction_scale", [0.0, 0.5, 0.8, 1.25, 2.0, 5.0, 20.0, 50.0],
                 lambda s: s, "x", []),
    "payload": ("plant.payload_mass", [0.01, 0.05, 0.1, 0.2, 0.5, 2.0, 10.0, 100.0],
                lambda m: m, "kg", []),
    "force": ("plant.disturbance.force", [0.1, 0.5, 1.0, 2.0, 5.0, 20.0, 100.0, 1000.0],
              lambda f: [0.0, 0.0, -f], "N", ["plant.disturbance.type=constant"]),
    "random_force": ("plant.disturbance.force", [0.1, 0.5, 1.0, 2.0, 5.0, 20.0, 100.0],
                     lambda f: [f, f, f], "N std", ["plant.disturbance.type=random",
                                                    "plant.disturbance.bandwidth=5.0"]),
}
#: the curve's radius [m] per robot: the path is "lost" when the contour RMS exceeds 10 % of it
RADIUS = {"paper_2link": 0.085, "panda": 0.06}
LOST_FRACTION = 0.1
TINY_KINDS = {"mass": [1.0]}

#: issue 28: FR3-like drive parameters (per joint of the Panda)
FR3 = {"armature": [0.195] * 4 + [0.074] * 3,
       "damping": [0.21] * 4 + [0.003] * 3,
       "coulomb": [1.137] * 4 + [0.763, 0.44, 0.248]}
#: the plant keys of each drive kind
DRIVE_KEYS = {"armature": "plant.armature", "damping": "plant.friction_viscous",
              "coulomb": "plant.friction_coulomb"}
DRIVE_KINDS = ("armature", "damping", "coulomb", "all")
DRIVE_WAYS = ("model", "identified", "identified, no compensation")


def drive_study(tiny: bool) -> list[dict]:
    """The drives section of the module docstring: one row per plant, kind and way."""
    import time

    from pvfc.config import load_scenario
    from pvfc.identify import identify
    from pvfc.runner import run

    if tiny:
        scenario, extra, plants, kinds = None, ["simulation.duration=0.3"], ["pinocchio"], ["all"]
        fr3 = {"armature": [0.05, 0.02], "damping": [0.3, 0.2], "coulomb": [0.6, 0.3]}
        robot, ident_s = "paper_2link", 1.2
    else:
        scenario, extra = ROBOTS["panda"][0], ["simulation.duration=3.0"]
        plants, kinds, fr3, robot, ident_s = ["pinocchio", "mujoco"], DRIVE_KINDS, FR3, "panda", 5.0
    rows = []
    with tempfile.TemporaryDirectory(prefix="pvfc-drives-") as tmp:
        for plant in plants:
            base = [*QUIET, *extra, f"simulation.plant={plant}"]
            ref = run(load_scenario(scenario, base)).result.metrics.contour_error_rms
            rows.append({"robot": robot, "plant": plant, "kind": "none", "way": "reference",
                         "contour_error_rms_mm": 1e3 * ref, "contour_ratio": 1.0})
            for kind in kinds:
                names = list(DRIVE_KEYS) if kind == "all" else [kind]
                mis = [f"{DRIVE_KEYS[k]}={fr3[k]}" for k in names]
                scn = load_scenario(scenario, [*base, *mis])
                out = Path(tmp) / f"{plant}-{kind}"
                t0 = time.perf_counter()
                fit = identify(scn, out, duration=ident_s, mode="drive").fit
                ident_wall = time.perf_counter() - t0
                n = len(fit.theta) // 13
                errs = {}
                for k, col in (("armature", 10), ("damping", 11), ("coulomb", 12)):
                    got = fit.theta[col * n:(col + 1) * n]
                    if k in names:
                        errs[k] = max(abs(g / t - 1.0) for g, t in zip(got, fr3[k], strict=True))
                for way in DRIVE_WAYS:
                    over = [*base, *mis]
                    if way != "model":
                        over.append(f"robot.dynamics={out / 'dynamics.yaml'}")
                    if way.endswith("no compensation"):
                        over.append("controller.coulomb=0")
                    C.log(f"robustness drives: {plant} {kind} {way}")
                    res = run(load_scenario(scenario, over))
                    m = res.result.metrics
                    ce = m.contour_error_rms if not res.result.diverged else math.nan
                    rows.append({"robot": robot, "plant": plant, "kind": kind, "way": way,
                                 "contour_error_rms_mm": 1e3 * ce,
                                 "contour_ratio": ce / ref,
                                 "identify_max_rel_error": (max(errs.values()) if errs
                                                            and way != "model" else None),
                                 "identify_wall_s": ident_wall if way == "identified" else None})
    return rows


def _size_of(kind: str, value) -> float:
    if kind in ("com", "random_force"):
        return float(value[0])
    if kind == "force":
        return -float(value[2])
    return float(value)


DRIVE_COLUMNS = ["robot", "plant", "kind", "way", "contour_error_rms_mm", "contour_ratio",
                 "identify_max_rel_error", "identify_wall_s"]


def run_study(tiny: bool, workers: int) -> list[dict]:
    from pvfc.sweep import local_cluster, run_sweep

    robots = {"paper_2link": ROBOTS["paper_2link"]} if tiny else ROBOTS
    rows: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="pvfc-robustness-") as tmp, \
            local_cluster(workers) as cluster:
        for robot, (scenario, extra) in robots.items():
            base = [*QUIET, *extra] + (["simulation.duration=0.3"] if tiny else [])
            nominal = None
            for kind, (key, sizes, to_value, unit, kbase) in KINDS.items():
                if tiny and kind not in TINY_KINDS:
                    continue
                sizes = TINY_KINDS[kind] if tiny else sizes
                zero = {"friction": 1.0}.get(kind, 0.0)
                values = [to_value(zero)] + [to_value(s) for s in sizes]
                C.log(f"robustness: {robot} {kind} {len(values)} cells")
                rep = run_sweep(scenario, {key: values}, base_overrides=[*base, *kbase],
                                out_dir=Path(tmp) / f"{robot}-{kind}",
                                scheduler=cluster.scheduler_address)
                for r in rep.rows:
                    size = _size_of(kind, r[key])
                    row = {"robot": robot, "dof": 2 if robot == "paper_2link" else 7,
                           "kind": kind, "size": size, "unit": unit, "status": r["status"],
                           "contour_error_rms_mm": 1e3 * (r.get("contour_error_rms") or math.nan),
                           "field_error_rms": r.get("field_error_rms") or math.nan,
                           "nominal": size == (1.0 if kind == "friction" else 0.0)}
                    row["lost"] = row["status"] != "ok" or (
                        row["contour_error_rms_mm"] > 1e3 * LOST_FRACTION * RADIUS[robot])
                    if row["nominal"] and nominal is None:
                        nominal = row
                    rows.append(row)
            for row in rows:
                if row["robot"] == robot and nominal is not None:
                    ok = row["status"] == "ok"
                    row["contour_ratio"] = (row["contour_error_rms_mm"] /
                                            nominal["contour_error_rms_mm"]) if ok else math.nan
                    row["field_ratio"] = (row["field_error_rms"] / nominal["field_error_rms"]
                                          ) if ok else math.nan
    return rows


def findings(rows: list[dict]) -> list[dict]:
    """Per robot and kind: the smallest error (in the swept direction) that doubles the contour
    error, and the smallest that diverges."""
    out = []
    for robot in dict.fromkeys(r["robot"] for r in rows):
        for kind in KINDS:
            rs = [r for r in rows if r["robot"] == robot and r["kind"] == kind]
            if not rs:
                continue
            ref = 1.0 if kind == "friction" else 0.0
            up = sorted((r for r in rs if r["size"] > ref), key=lambda r: r["size"])
            down = sorted((r for r in rs if r["size"] < ref), key=lambda r: -r["size"])
            for direction, seq in (("+", up), ("-", down)):
                if not seq:
                    continue
                dbl = next((r["size"] for r in seq
                            if r["status"] != "ok" or r.get("contour_ratio", 0) >= 2.0), None)
                div = next((r["size"] for r in seq if r["status"] != "ok"), None)
                lost = next((r["size"] for r in seq if r["lost"]), None)
                worst = max((r.get("contour_ratio", math.nan) for r in seq
                             if r["status"] == "ok"), default=math.nan)
                out.append({"robot": robot, "kind": kind, "direction": direction,
                            "unit": seq[0]["unit"],
                            "range": f"{seq[0]['size']:g}..{seq[-1]['size']:g}",
                            "doubles_at": dbl, "lost_at": lost, "diverges_at": div,
                            "worst_ok_ratio": worst})
    return out


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    robots = list(dict.fromkeys(r["robot"] for r in rows))
    kinds = [k for k in KINDS if any(r["kind"] == k for r in rows)]
    fig = Figure(figsize=(3.0 * len(kinds), 2.6 * len(robots)), layout="constrained")
    axes = fig.subplots(len(robots), len(kinds), squeeze=False)
    for i, robot in enumerate(robots):
        for j, kind in enumerate(kinds):
            ax = axes[i][j]
            rs = sorted((r for r in rows if r["robot"] == robot and r["kind"] == kind),
                        key=lambda r: r["size"])
            xs = [r["size"] for r in rs if r["status"] == "ok"]
            ys = [r["contour_ratio"] for r in rs if r["status"] == "ok"]
            ax.plot(xs, ys, "o-", color="C0")
            for r in rs:
                if r["status"] != "ok":
                    ax.axvline(r["size"], color="C3", ls=":", lw=1)
            ax.axhline(2.0, color="0.5", ls="--", lw=0.8)
            ax.set_yscale("log")
            nz = [abs(r["size"]) for r in rs if r["size"] != 0]
            if nz:  # symmetric log: small errors and large ones on one axis
                ax.set_xscale("symlog", linthresh=min(nz))
            if rs and min(r["size"] for r in rs) >= 0:
                ax.set_xlim(left=0.0)
            ax.set_title(f"{robot}: {kind}", fontsize=9)
            ax.set_xlabel(f"{kind} error [{rs[0]['unit'] if rs else ''}]", fontsize=8)
            if j == 0:
                ax.set_ylabel("contour RMS / exact model", fontsize=8)
            ax.tick_params(labelsize=7)
    fig.suptitle("Robustness of (19) to model error (red dotted: diverged; dashed: 2x)",
                 fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


#: franky-sim's FR3 in pvfc's scenario (tests/test_hardware.py's overrides)
FRANKY_DURATION = 5.0
FRANKY_IDENTIFY = 5.0
#: the acceptance bar on the identified run's contour error RMS over the last half [mm]
FRANKY_BAR_MM = 1.0
FRANKY_COLUMNS = ["way", "params", "exit", "contour_error_rms_mm", "identify_condition",
                  "armature", "coulomb", "late_cycles", "gaps", "wall_s"]
FRANKY_WAYS = (("model", None), ("identify", "all"), ("identified", "all"),
               ("identify", "drive"), ("identified", "drive"))


def franky_overrides(duration: float) -> list[str]:
    """The --set arguments that put the Panda circle on franky-sim's FR3 (automatic gains)."""
    from pvfc.drivers import simulators

    urdf = simulators.franky_assets() / "fr3.urdf"
    return [f"robot.urdf={urdf}", "robot.name=null", "robot.ee_frame=fr3_hand_tcp",
            "robot.lock_joints=[fr3_finger_joint1, fr3_finger_joint2]", "robot.q0=null",
            "field.center=auto", "controller.Kv=null", "controller.A=null",
            "output.animation=false", "output.plots=false", f"simulation.duration={duration}"]


def franky_study(tiny: bool) -> list[dict]:
    """The franky-sim section of the module docstring: model, identify, identified."""
    import subprocess
    import time

    from pvfc.drivers import simulators

    if not simulators.available("franky"):
        raise SystemExit(f"franky-sim is not installed under {simulators.sims_root()}: run "
                         ".ci/sims")
    scenario = ROOT / "fields" / "panda_circle3d.yaml"
    drive_s, ident_s = (1.0, 2.0) if tiny else (FRANKY_DURATION, FRANKY_IDENTIFY)
    sets = [a for kv in franky_overrides(drive_s) for a in ("--set", kv)]
    rows = []
    with tempfile.TemporaryDirectory(prefix="pvfc-franky-") as tmp:

        def pvfc(*args: str) -> tuple[subprocess.CompletedProcess, float]:
            t0 = time.perf_counter()
            with simulators.Simulator("franky", log=Path(tmp) / "server.log"):
                p = subprocess.run([sys.executable, "-m", "pvfc", *args], capture_output=True,
                                   text=True, cwd=ROOT, timeout=600)
            return p, time.perf_counter() - t0

        for way, params in FRANKY_WAYS:
            C.log(f"robustness franky-sim: {way} {params or ''}")
            row: dict = {"way": way, "params": params}
            ident = Path(tmp) / f"ident-{params}"
            if way == "identify":
                p, wall = pvfc("identify", str(scenario), "--franka", "127.0.0.1", "--out",
                               str(ident), "--params", params, "--duration", str(ident_s),
                               "--yes", "--json", *sets)
                row.update(exit=p.returncode, wall_s=wall)
                if (ident / "identify.json").exists():
                    rep = json.loads((ident / "identify.json").read_text())
                    row.update(identify_condition=rep.get("condition_number"),
                               gaps=rep.get("driver", {}).get("gaps"))
                if (ident / "dynamics.yaml").exists():
                    import yaml

                    doc = yaml.safe_load((ident / "dynamics.yaml").read_text())
                    joints = doc["joints"]
                    row["armature"] = [round(j["armature"]["value"], 4) for j in joints.values()]
                    row["coulomb"] = [round(j["coulomb"]["value"], 3) for j in joints.values()]
                if p.returncode not in (0, 3):
                    row["error"] = p.stderr.strip().splitlines()[-1:] or [""]
                rows.append(row)
                continue
            out = Path(tmp) / f"{way}-{params}"
            extra = ([] if way == "model" else
                     ["--set", f"robot.dynamics={ident / 'dynamics.yaml'}"])
            p, wall = pvfc("drive", str(scenario), "--franka", "127.0.0.1", "--out", str(out),
                           "--quiet", *sets, *extra)
            row.update(exit=p.returncode, wall_s=wall)
            summary = out / "summary.json"
            if summary.exists():
                sm = json.loads(summary.read_text())
                row.update(contour_error_rms_mm=1e3 * sm["contour_error_rms"],
                           late_cycles=sm.get("realtime", {}).get("late_cycles"),
                           Kv=[round(k, 3) for k in sm["chosen"]["Kv"]["value"]])
            else:
                row["error"] = p.stderr.strip().splitlines()[-1:] or [""]
            rows.append(row)
    return rows


def main(argv=None) -> int:
    args = C.parse(__doc__.splitlines()[0], argv, extend=lambda p: (
        p.add_argument("--png", default=None, help="write the plot here"),
        p.add_argument("--workers", type=int, default=2, help="Dask workers"),
        p.add_argument("--replot", default=None, metavar="JSON", help="only redraw --png"),
        p.add_argument("--no-drives", action="store_true", help="skip the drives study"),
        p.add_argument("--franky", action="store_true",
                       help="only the franky-sim section (needs .ci/sims)")))
    if args.franky:
        info = C.machine_info()
        rows = franky_study(args.tiny)
        C.finish(args, "robustness_franky", rows, FRANKY_COLUMNS, ["way", "params"],
                 extra={"bar_mm": FRANKY_BAR_MM, "drive_s": FRANKY_DURATION,
                        "identify_s": FRANKY_IDENTIFY}, info=info)
        return 0
    if args.replot:  # redraw the plot of a saved run (no simulation)
        plot(json.loads(Path(args.replot).read_text())["rows"], Path(args.png))
        return 0
    info = C.machine_info()
    rows = run_study(args.tiny, 1 if args.tiny else args.workers)
    found = findings(rows)
    drives = [] if args.no_drives else drive_study(args.tiny)
    if drives:
        print(C.markdown_table(drives, DRIVE_COLUMNS))
        print()
    if args.png:
        plot(rows, Path(args.png))
    print(C.markdown_table(found, ["robot", "kind", "direction", "unit", "range", "doubles_at",
                                   "lost_at", "diverges_at", "worst_ok_ratio"]))
    print()
    C.finish(args, "robustness", rows,
             ["robot", "dof", "kind", "size", "unit", "status", "contour_error_rms_mm",
              "contour_ratio", "field_error_rms", "field_ratio"], ["robot", "kind", "size"],
             extra={"findings": found, "drives": drives, "drive_columns": DRIVE_COLUMNS},
             info=info)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
