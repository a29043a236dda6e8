"""The ``pvfc`` command.

``pvfc run [SCENARIO] [--out DIR] [--set KEY=VALUE ...]`` runs a scenario (the paper's example
when none is given); ``pvfc validate``, ``pvfc robots``, ``pvfc fields``, ``pvfc estimators``,
``pvfc controllers``, ``pvfc inspect``, ``pvfc tune``, ``pvfc sweep``, ``pvfc learn`` and
``pvfc identify`` are the other subcommands. Exit codes:
:data:`EXIT_CODES` (DESIGN.md's table, also printed by ``pvfc --help`` and in the docs).
The help texts are plain text (what a terminal shows), not reStructuredText.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

from pvfc import _signals, budget
from pvfc._warnings import collected, collecting
from pvfc.exceptions import PvfcError, SweepError

EXIT_OK, EXIT_DIVERGED, EXIT_BAD_INPUT, EXIT_VERDICT = 0, 1, 2, 3
EXIT_IO, EXIT_INTERRUPTED, EXIT_TERMINATED = 4, 130, 143
#: the exit code of a command whose reader closed the pipe (as a program killed by SIGPIPE)
EXIT_BROKEN_PIPE = 141
#: failed cells of ``pvfc sweep`` listed on stderr (the rest are in results.csv)
MAX_ERROR_LINES = 10

#: the exit codes of ``pvfc run`` (and of the other commands where they apply)
EXIT_CODES = (
    (0, "ran; verdict passed"),
    (1, "diverged, or stopped by the safety layer (stopped early); outputs written, "
        "diverged: true"),
    (2, "bad input, found before the run; one line on stderr, nothing written"),
    (3, "ran to the end, verdict failed; outputs written, reasons on stderr"),
    (4, "I/O or internal error after the run started; one line on stderr"),
    (130, "interrupted (Ctrl-C); a sampled run writes what it computed (`interrupted: true`)"),
    (143, "terminated (SIGTERM): handled as Ctrl-C, outputs as for 130"),
)
DESCRIPTION = ("Velocity field control of robot arms from joint position measurements only: "
               "run, check and tune scenarios.")


def exit_code_table() -> str:
    """The exit codes as plain text, one per line (the epilog of ``pvfc --help``)."""
    return "exit codes:\n" + "\n".join(f"  {code:<4} {text}" for code, text in EXIT_CODES)


def _silence_stdout() -> None:
    """Point stdout at /dev/null: the final flush into the closed pipe is then silent.

    Python's documented recipe for SIGPIPE.
    """
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # stdout is not a file descriptor (captured): nothing to do
        pass


class _AfterStart(Exception):
    """An error after the run started (exit 4): carries the one line to print."""


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 1000 else text[:1000] + "..."


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        self.exit(EXIT_BAD_INPUT, f"pvfc: error: {message}\n")


def _add_scenario_args(p: argparse.ArgumentParser, optional: bool) -> None:
    p.add_argument("scenario", nargs="?" if optional else None, default=None,
                   help="scenario YAML (default: the paper's example, fields/paper_circle.yaml)"
                   if optional else "scenario YAML (required; the paper's example is "
                   "fields/paper_circle.yaml, `pvfc fields` lists the field types)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, VALUE parsed as YAML (repeatable)")
    _add_allow_python(p)


def _add_allow_python(p: argparse.ArgumentParser) -> None:
    p.add_argument("--allow-python", action="store_true",
                   help="run the code a 'type: python' field names (module:callable); without "
                   "it such a scenario is refused (targets inside pvfc excepted)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``pvfc`` command."""
    parser = _Parser(prog="pvfc", description=DESCRIPTION, epilog=exit_code_table(),
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--debug", action="store_true",
                        help="show tracebacks and numerical warnings instead of one line")
    from pvfc import __version__  # cheap: importlib.metadata only

    parser.add_argument("--version", action="version", version=f"pvfc {__version__}",
                        help="print pvfc's version and exit")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("run", help="run a scenario and write its outputs",
                       description="Run a scenario (default: the paper's example) and write "
                       "its outputs.", epilog=exit_code_table(),
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_scenario_args(p, optional=True)
    p.add_argument("--out", default=None, help="output folder (default out/<scenario name>)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary table")
    p.add_argument("--realtime", action="store_true",
                   help="pace the sampled loop by the wall clock (simulation.mode=sampled, "
                   "simulation.realtime.enabled=true)")
    p = sub.add_parser("validate", help="check a scenario without running it")
    _add_scenario_args(p, optional=False)
    p = sub.add_parser("robots", help="list the robot catalog")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p = sub.add_parser("fields", help="list the field types and their parameters")
    p.add_argument("--json", action="store_true", help="print JSON instead of a list")
    p = sub.add_parser("inspect", help="joints, limits, start posture, sigma_min, M, g, "
                       "workspace, automatic gains and a field placement of an arm")
    p.add_argument("target", help="catalog name, URDF file or scenario YAML")
    p.add_argument("--ee-frame", default=None, help="end-effector frame (robot or URDF)")
    p.add_argument("--task", default=None, help="task axes, e.g. xyz (robot or URDF)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key (scenario targets)")
    _add_allow_python(p)
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p = sub.add_parser("estimators", help="list the velocity estimators, their parameters, the "
                       "rule of their defaults and the recommendation per condition")
    p.add_argument("--json", action="store_true", help="print the listing as JSON")
    p.add_argument("--recommended", action="store_true",
                   help="with --json: also the defaults rule and the recommendation per condition")
    p = sub.add_parser("controllers", help="list the control laws (controller.type), their "
                       "parameters (units, defaults) and capabilities")
    p.add_argument("--json", action="store_true", help="print the listing as JSON")
    p = sub.add_parser("tune", help="the paper's gain conditions (Appendix A) for a scenario")
    _add_scenario_args(p, optional=True)
    p.add_argument("--json", default=None, help="write the report as JSON here")
    p.add_argument("--samples", type=int, default=200, help="configurations sampled")
    p.add_argument("--d", type=float, default=1.0, help="the constant d of the set D (36)")
    p = sub.add_parser("sweep", help="run a grid of scenario overrides on Dask (exit 1: some "
                       "cells failed; their rows are still written)")
    _add_scenario_args(p, optional=True)
    p.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="a scenario key and the values it takes, each value parsed as YAML "
                   "(repeatable: the cells are every combination), e.g. controller.Kv=2,5,10")
    p.add_argument("--samples", type=int, default=0, help="random initial states per cell")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the random initial states (--samples); same seed, same "
                   "states (default 0)")
    p.add_argument("--out", default=None, help="sweep folder (results.csv, plot)")
    p.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    p.add_argument("--workers", type=int, default=None, help="local cluster workers")
    p.add_argument("--metric", default="contour_error_rms", help="metric to plot")
    p.add_argument("--plot", default=None, metavar="KEY1[,KEY2]",
                   help="grid keys of the plot axes (default: the first two)")
    p.add_argument("--q0-spread", type=float, default=None,
                   help="half-width of the random q0 perturbation per joint [rad] (default 0.1)")
    p.add_argument("--max-cells", type=int, default=None, metavar="N",
                   help=f"run more than the {budget.MAX_SWEEP_CELLS} cells (grid points x "
                   "samples) pvfc sweeps by default (pvfc.budget)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress bar, no summary lines and no Dask warnings (failed cells "
                   "are still listed on stderr)")
    p = sub.add_parser("drive", help="run a scenario on a real arm (a Franka over libfranka)",
                       description="Run a scenario on a real arm: pvfc's controller in the "
                       "robot's 1 kHz torque loop, behind the hardware safety profile "
                       "(docs/hardware.md). Exit codes: 2 anything found before torque control "
                       "(nothing written, nothing moved); 1 a robot error or a safety stop "
                       "(outputs written, the robot stopped); 130 / 143 Ctrl-C / SIGTERM (the "
                       "motion finished first, outputs written); else the verdict, 0 or 3.",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", help="scenario YAML (the same files as pvfc run)")
    p.add_argument("--franka", required=True, metavar="IP",
                   help="the Franka's FCI address (pylibfranka: pip install 'pvfc[franka]')")
    p.add_argument("--dry-run", action="store_true",
                   help="connect, check and read in a loop without torque control; record "
                   "what the controller would command (open loop)")
    p.add_argument("--yes", action="store_true",
                   help="move to robot.q0 (when the scenario gives one) without asking")
    p.add_argument("--out", default=None, help="output folder (default out/<scenario name>)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, VALUE parsed as YAML (repeatable)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary table")
    p.add_argument("--no-hardware-profile", action="store_true",
                   help="DANGEROUS: send the law's torque without the hardware safety profile "
                   "(no soft start, torque-rate, effort, limit or watchdog checks)")
    _add_allow_python(p)
    p = sub.add_parser("identify", help="identify the arm's dynamics (inertias, armature, "
                       "friction) from an excitation run; writes DIR/dynamics.yaml",
                       description="Run a multi-sine excitation on the scenario's plant, fit "
                       "Pinocchio's joint-torque regressor plus armature, viscous and Coulomb "
                       "columns from the measured positions and commanded torques, and write "
                       "dynamics.yaml (use it with robot.dynamics: PATH). Exit 3: some "
                       "parameters were not identified (named; the rest is written).")
    _add_scenario_args(p, optional=False)
    p.add_argument("--out", required=True, help="output folder (dynamics.yaml, excitation.npz, "
                   "identify.json)")
    p.add_argument("--duration", type=float, default=5.0, help="excitation length [s] "
                   "(default 5)")
    p.add_argument("--params", default="all", choices=("all", "drive"),
                   help="what to fit: all (link inertias, armature, friction) or drive "
                   "(armature and friction; the link inertias kept at the model's)")
    p.add_argument("--seed", type=int, default=0, help="seed of the excitation")
    p.add_argument("--franka", default=None, metavar="IP",
                   help="run the excitation on a Franka at this FCI address (pylibfranka), "
                   "behind the hardware profile, instead of the scenario's simulated plant")
    p.add_argument("--yes", action="store_true",
                   help="(--franka) start the excitation without asking")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    from pvfc.fields.learned.cli import add_parser as _add_learn  # issue 17: pvfc learn

    _add_learn(sub)
    return parser


def _progress_bar(duration: float):
    """A tqdm bar on stderr that only appears when a run takes longer than a second."""
    from tqdm import tqdm

    bar = tqdm(total=1000, delay=1.0, unit="‰", leave=False, file=sys.stderr, disable=None,
               bar_format="{l_bar}{bar}| {elapsed}<{remaining}", desc=f"simulating {duration:g} s")
    state = {"done": 0}

    def update(frac: float) -> None:
        k = int(frac * 1000)
        if k > state["done"]:
            bar.update(k - state["done"])
            state["done"] = k

    return bar, update


def _fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return str(value)


def _plant_label(summary: dict) -> str:
    """The simulated arm: its engine and what differs from the controller's model."""
    plant = str(summary.get("plant", "pinocchio"))
    engine = {"pinocchio": "Pinocchio ABA, RK4", "mujoco": "MuJoCo"}.get(plant, plant)
    scn = (summary.get("scenario") or {}).get("plant") or {}
    diffs = []
    mismatch = scn.get("mismatch") or {}
    if any(mismatch.get(k) for k in ("mass", "inertia", "com", "friction")):
        diffs.append("model mismatch")
    if (scn.get("disturbance") or {}).get("type", "none") != "none":
        diffs.append("disturbance")
    if scn.get("payload_mass"):
        diffs.append(f"payload {scn['payload_mass']:g} kg")
    if scn.get("friction_scale", 1.0) != 1.0:
        diffs.append(f"friction x {scn['friction_scale']:g}")
    return f"{plant} ({engine}" + (f"; {', '.join(diffs)}" if diffs else "") + ")"


def _torque_row(summary: dict) -> tuple[str, str]:
    """``torque peak`` with [N m] per revolute and [N] per prismatic joint."""
    peak = summary["torque_peak"]
    units = summary.get("joint_units") or []
    if not isinstance(peak, list) or "m" not in units or len(units) != len(peak):
        return "torque peak [N m]", _fmt(peak)
    return "torque peak", "[" + ", ".join(
        f"{_fmt(v)} {'N' if u == 'm' else 'N m'}" for v, u in zip(peak, units, strict=True)) + "]"


def print_summary(summary: dict, out: Path | None) -> None:
    """The end-of-run table on stdout."""
    sim = summary["simulation"]
    rows = [
        ("robot", f"{summary['robot']['name']} ({summary['robot']['dof']} DOF)"),
        ("field", summary["field"]["type"]),
        ("mode", f"{sim['mode']}, T = {sim['control_period']:g} s"),
        ("plant", _plant_label(summary)),
        ("field error RMS, last half [m/s]", _fmt(summary["field_error_rms"])),
        ("field error max, last half [m/s]", _fmt(summary["field_error_max"])),
        ("contour error RMS, last half [m]", _fmt(summary["contour_error_rms"])),
        ("convergence time [s]", _fmt(summary["convergence_time"])),
        ("converged", str(summary.get("converged"))),
        _torque_row(summary),
        ("wall time [s]", _fmt(summary["wall_time"])),
        ("real-time factor", _fmt(summary["real_time_factor"])),
        ("start-up [s] (not in the wall time)", _fmt(summary.get("startup_time"))),
        ("diverged", str(summary["diverged"]) + (f": {summary['message']}"
                                                 if summary["message"] else "")),
    ]
    if summary.get("encoder_floor"):
        rows.append(("encoder floor / threshold [m/s]",
                     f"{_fmt(summary['encoder_floor'])} / "
                     f"{_fmt(summary.get('convergence_threshold'))}"))
    for o in summary.get("effort_exceeded") or []:
        rows.append((f"over effort limit: {o['joint']}",
                     f"peak {o['peak']:.4g} > {o['limit']:.4g} N m in "
                     f"{100 * o['fraction']:.3g} % of samples"))
    if summary.get("saturated_fraction"):
        rows.append(("torque-limited samples", f"{100 * summary['saturated_fraction']:.3g} %"))
    if summary.get("undefined_samples"):
        rows.append(("undefined field samples", str(summary["undefined_samples"])))
    for key, item in summary.get("chosen", {}).items():
        if item.get("source") == "auto":
            rows.append((f"chosen {key} (auto)", _fmt(item.get("value"))))
    if summary.get("velocity_scaled_fraction"):
        rows.append(("velocity-limited samples",
                     f"{100 * summary['velocity_scaled_fraction']:.3g} %"))
    if summary.get("joint_limits_violated"):
        rows.append(("joint limits left", ", ".join(summary["joint_limits_violated"])))
    if out is not None:
        rows.append(("outputs", str(out)))
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")


def cmd_run(args) -> int:
    """``pvfc run``: load, check the output folder, build (exit 2 on any problem), then run.

    After the simulation has started, an I/O error (full or read-only disk) or any other
    failure, a ``sys.exit`` from user code included, is exit 4 with one line.
    """
    from pvfc._outdir import check_output_dir
    from pvfc.config import check_name, load_scenario
    from pvfc.runner import OUTPUT_FILES, build, output_folders, simulate_setup, write_outputs

    overrides = list(args.overrides)
    if getattr(args, "realtime", False):  # a clock paces sampled runs (before the user's --set)
        overrides[:0] = ["simulation.mode=sampled", "simulation.realtime.enabled=true"]
    scn = load_scenario(args.scenario, overrides, allow_python=args.allow_python)
    folders = output_folders(scn)
    if args.out is not None:
        out = check_output_dir(args.out, OUTPUT_FILES, folders=folders)
    else:
        name = scn.name or (check_name(Path(args.scenario).stem, f"{args.scenario}: the file "
                                       "name (set name: in the scenario)")
                            if args.scenario else "paper_circle")
        out = check_output_dir(Path("out") / name, OUTPUT_FILES, folders=folders)
    setup = build(scn, started=getattr(args, "started", None))
    bar, update = (None, None) if args.quiet else _progress_bar(scn.simulation.duration)
    try:
        result = simulate_setup(setup, progress=update)
    except PvfcError:
        raise  # refused at the start of the loop (before any step): bad input
    except SystemExit as exc:
        raise _AfterStart(f"the run was ended by sys.exit({exc.code!r}) called inside it (user "
                          f"code such as a type: python field?); nothing written to {out}") \
            from None
    except Exception as exc:
        if args.debug:
            raise
        raise _AfterStart(f"internal error during the run: {type(exc).__name__}: "
                          f"{_one_line(exc)}; nothing written to {out} (--debug shows the "
                          "traceback)") from None
    finally:
        if bar is not None:
            bar.close()
    try:
        with _signals.deferred():  # a signal now waits for the outputs (then exit 130 / 143)
            summary, _ = write_outputs(setup, result, out)
    except (OSError, PvfcError) as exc:
        if args.debug:
            raise
        raise _AfterStart(f"cannot write the outputs into {out}: {_one_line(exc)}; the folder "
                          "holds the previous outputs, or an incomplete set without "
                          "summary.json") from None
    if not args.quiet:
        print_summary(summary, out)
    if summary.get("warnings"):
        print(f"pvfc: {len(summary['warnings'])} warning(s), listed in {out / 'summary.json'} "
              f"(warnings); the first: {summary['warnings'][0]}", file=sys.stderr)
    rt = result.realtime
    if result.interrupted or (rt is not None and rt.get("interrupted")) or _signals.received():
        message = result.message or f"after the run, while writing {out}"
        print(f"pvfc: {_signals.name()}: {message} (outputs kept in {out})", file=sys.stderr)
        return _signals.exit_code()
    if (result.safety or {}).get("finished"):  # stopped early by the safety layer
        print(f"pvfc: run stopped: {result.message} (outputs kept in {out})", file=sys.stderr)
        return EXIT_DIVERGED
    if result.diverged:
        print(f"pvfc: run diverged: {result.message} (outputs kept in {out})", file=sys.stderr)
        return EXIT_DIVERGED
    verdict = summary.get("verdict", {"passed": True})
    if not verdict["passed"]:
        print(f"pvfc: verdict failed: {'; '.join(verdict['reasons'])} (outputs kept in {out})",
              file=sys.stderr)
        return EXIT_VERDICT
    return EXIT_OK


def cmd_drive(args) -> int:
    """``pvfc drive``: see :mod:`pvfc.drive` (exit codes there and in docs/CONTRACTS.md)."""
    from pvfc._outdir import check_output_dir
    from pvfc.config import check_name
    from pvfc.drive import drive, load_for_drive
    from pvfc.drivers.franka import FrankaDriver
    from pvfc.runner import OUTPUT_FILES

    scn = load_for_drive(args.scenario, args.overrides,
                         allow_python=getattr(args, "allow_python", False))
    name = scn.name or check_name(Path(args.scenario).stem, f"{args.scenario}: the file name "
                                  "(set name: in the scenario, or give --out)")
    out = check_output_dir(args.out if args.out is not None else Path("out") / name,
                           OUTPUT_FILES)
    driver = FrankaDriver(args.franka)
    if args.no_hardware_profile:
        print("pvfc: WARNING: --no-hardware-profile: the hardware safety profile is OFF; only "
              "the robot's own limits and your hand on the user stop protect the arm",
              file=sys.stderr)
    bar, update = (None, None) if args.quiet else _progress_bar(scn.simulation.duration)
    try:
        outcome = drive(scn, driver, out, dry_run=args.dry_run, yes=args.yes,
                        profile_enabled=not args.no_hardware_profile, progress=update,
                        started=None if args.quiet else
                        (lambda line: print(f"pvfc: {line}", file=sys.stderr, flush=True)))
    except PvfcError:
        raise
    except OSError as exc:
        if args.debug:
            raise
        raise _AfterStart(f"cannot write the outputs into {out}: {_one_line(exc)}") from None
    finally:
        if bar is not None:
            bar.close()
    if outcome.summary is not None and not args.quiet:
        print_summary(outcome.summary, outcome.out)
    if outcome.message:
        kept = f" (outputs kept in {outcome.out})" if outcome.summary is not None else ""
        print(f"pvfc: {outcome.message}{kept}", file=sys.stderr)
    return outcome.code


def cmd_validate(args) -> int:
    """``pvfc validate``: parse the scenario and build every object, without simulating."""
    from pvfc.config import load_scenario
    from pvfc.runner import build

    scn = load_scenario(args.scenario, args.overrides, allow_python=args.allow_python)
    setup = build(scn)
    print(f"{args.scenario}: ok ({setup.robot.name}, {setup.robot.n} DOF, task "
          f"{''.join(setup.robot.task.axes) if setup.robot.task.kind == 'position' else 'pose'}, "
          f"field {setup.field.type_name}, {scn.simulation.mode} mode)")
    for key, item in setup.chosen.items():  # what pvfc chose for the scenario
        if item.get("source") == "auto":
            print(f"  chosen {key}: {_fmt(item.get('value'))}")
    return EXIT_OK


def cmd_robots(args) -> int:
    """``pvfc robots``: the catalog with DOF and frames."""
    from pvfc.robot import describe_catalog

    rows = [info._asdict() for info in describe_catalog()]
    if getattr(args, "json", False):
        import json

        print(json.dumps(rows, indent=2))
        return EXIT_OK
    keys = ("name", "dof", "ee_frame", "task", "description")
    widths = {k: max(len(k), *(len(str(r.get(k, ""))) for r in rows)) for k in keys}
    print("  ".join(f"{k:<{widths[k]}}" for k in keys))
    for r in rows:
        print("  ".join(f"{str(r.get(k, '')):<{widths[k]}}" for k in keys))
    return EXIT_OK


def cmd_fields(args) -> int:
    """``pvfc fields``: field types and their parameters."""
    from pvfc.fields import field_types

    if getattr(args, "json", False):
        import json

        print(json.dumps(field_types(), indent=2, default=str))
        return EXIT_OK
    for name, info in field_types().items():
        print(f"{name}: {info.get('description', '')}")
        for pname, p in info.get("params", {}).items():
            unit = f" [{p['unit']}]" if p.get("unit") else ""
            default = "(required)" if p.get("required") else f"= {p.get('default')!r}"
            print(f"    {pname}{unit} {default}  {p.get('description', '')}")
    return EXIT_OK


def cmd_inspect(args) -> int:
    """``pvfc inspect``: see :mod:`pvfc.inspection`."""
    import json

    from pvfc.inspection import format_report, inspect_target

    rep = inspect_target(args.target, args.ee_frame, args.task, args.overrides,
                         allow_python=args.allow_python)
    print(json.dumps(rep, indent=2) if args.json else format_report(rep))
    return EXIT_OK


def _print_params(params: dict) -> None:
    """One line per plug-in parameter: name, unit, default, choices, description."""
    for pname, p in params.items():
        unit = f" [{p['unit']}]" if p["unit"] else ""
        choices = f" (one of {p['choices']})" if p.get("choices") else ""
        print(f"    params.{pname}{unit} = {p['default']!r}{choices}  {p['description']}")


def cmd_estimators(args) -> int:
    """``pvfc estimators``: estimator types, their parameters (units, defaults), what they need."""
    import json

    from pvfc.estimators import describe
    from pvfc.estimators._recommended import DATE, RECOMMENDED
    from pvfc.estimators.defaults import rule_text

    info = describe()
    if args.json:
        print(json.dumps({"estimators": info, "defaults_rule": rule_text(),
                          "recommended": [dict(zip(("T_ms", "counts", "noise_counts",
                                                    "estimator", "contour_mm"), r, strict=True))
                                          for r in RECOMMENDED], "study_date": DATE}
                         if args.recommended else info, indent=2))
        return EXIT_OK
    for name, e in info.items():
        modes = ", ".join(e["modes"])
        print(f"{name}: {e['description']}")
        print(f"    needs: {'; '.join(e['needs'])}; modes: {modes}")
        _print_params(e["params"])
    print()
    print(rule_text())
    if RECOMMENDED:
        print()
        print(f"Recommended estimator per condition (benchmarks/bench_estimator_study.py "
              f"--defaults, {DATE}; paper arm, derived defaults, lowest contour error + "
              "1e-4 m/(N m) x torque chatter):")
        print(f"  {'T [ms]':>7}  {'counts':>6}  {'noise':>5}  {'estimator':<17} contour [mm]")
        for t, counts, noise, kind, ce in RECOMMENDED:
            print(f"  {t:>7g}  {counts:>6}  {noise:>5}  {kind or '(none)':<17} "
                  f"{'-' if ce is None else f'{ce:.3g}'}")
    return EXIT_OK


def cmd_controllers(args) -> int:
    """``pvfc controllers``: control law types, their ``controller.params`` and capabilities."""
    import json

    from pvfc.controllers import DEFAULT, describe

    info = describe()
    if args.json:
        print(json.dumps(info, indent=2, default=str))
        return EXIT_OK
    for name, c in info.items():
        tag = " (default)" if name == DEFAULT else ""
        print(f"{name}{tag}: {c['description']}")
        print(f"    capabilities: {', '.join(c['capabilities'])}")
        _print_params(c["params"])
    return EXIT_OK


def cmd_tune(args) -> int:
    """``pvfc tune``: see :mod:`pvfc.tuning`."""
    from pvfc.tuning import main as tune_main

    return tune_main(args)


def cmd_sweep(args) -> int:
    """``pvfc sweep``: run the sweep of the parsed command-line ``args``; returns the exit code.

    Reads ``scenario``, ``overrides`` (``--set``), ``grid``, ``samples``, ``seed``, ``out``,
    ``scheduler``, ``workers``, ``metric``, ``quiet``, and, when the parser defines them,
    ``plot`` (``KEY1[,KEY2]``) and ``q0_spread``. Prints the counts and paths unless ``--quiet``,
    and at most :data:`MAX_ERROR_LINES` failed cells on stderr. See :mod:`pvfc.sweep`.

    Returns:
        :func:`pvfc.sweep.sweep_exit_code`: 0 every cell converged; 3 all ran, some did not
        converge; 1 some cell diverged or failed (their rows say why; the rest is written).

    Raises:
        SweepError, ConfigError: bad input (the CLI prints one line and exits 2).
    """
    from pvfc.config import check_name
    from pvfc.sweep.columns import DEFAULT_Q0_SPREAD
    from pvfc.sweep.execution import failed_verdicts, run_sweep, sweep_exit_code
    from pvfc.sweep.grid import describe, parse_grid
    from pvfc.viz.sweep_plots import metric_value

    grid = parse_grid(args.grid)
    if args.out is not None:
        out = Path(args.out)
        if not args.out:
            raise SweepError("--out '': an empty output folder; give a folder, or leave --out "
                             "out for the default")
    else:
        name = check_name(Path(args.scenario).stem, f"{args.scenario}: the file name (give "
                          "--out)") if args.scenario else "paper_circle"
        out = Path("out") / f"sweep_{name}"
    if args.quiet:  # Dask's worker-restart and shutdown warnings are not for --quiet
        import distributed  # noqa: F401 - its import configures these loggers; then quiet them

        for logger_name in ("distributed", "distributed.nanny", "distributed.scheduler",
                            "distributed.worker", "distributed.core"):
            logging.getLogger(logger_name).setLevel(logging.ERROR)
    plot = getattr(args, "plot", None)
    plot_keys = [k for k in plot.split(",") if k.strip()] if plot else None
    spread = getattr(args, "q0_spread", None)
    report = run_sweep(
        args.scenario, grid, base_overrides=list(args.overrides or []), samples=args.samples,
        seed=args.seed, out_dir=out, scheduler=args.scheduler, n_workers=args.workers,
        progress=not args.quiet, metric=args.metric, plot_keys=plot_keys,
        q0_spread=DEFAULT_Q0_SPREAD if spread is None else spread,
        allow_python=getattr(args, "allow_python", False),
        max_cells=getattr(args, "max_cells", None),
    )
    c = report.counts
    if not args.quiet:
        print(f"  cells     {c['total']} ({c['skipped']} already done, {c['ran']} run now)")
        print(f"  status    {c['ok']} ok ({failed_verdicts(report.rows)} did not converge or "
              f"failed the verdict: see results.csv, columns converged and verdict), "
              f"{c['diverged']} diverged, {c['error']} error")
        ok = [r for r in report.rows if r["status"] == "ok"
              and math.isfinite(metric_value(r, report.metric))]
        if ok:
            low = min(ok, key=lambda r: metric_value(r, report.metric))
            desc = describe(list((low.get("overrides") or {}).items()))
            extra = f" sample {low['sample']}" if low.get("sample") is not None else ""
            print(f"  lowest    {report.metric} = {metric_value(low, report.metric):.4g} "
                  f"at {desc}{extra}")
        print(f"  results   {report.paths['results']}")
        if "plot" in report.paths:
            print(f"  plot      {report.paths['plot']}")
    errors = [r for r in report.rows if r["status"] == "error"]
    for r in errors[:MAX_ERROR_LINES]:
        print(f"pvfc: cell {r['cell_id']} "
              f"({describe(list((r.get('overrides') or {}).items()))}) failed: "
              f"{r['error']}", file=sys.stderr)
    if len(errors) > MAX_ERROR_LINES:
        print(f"pvfc: ... and {len(errors) - MAX_ERROR_LINES} more failed cells (status error "
              f"in {report.paths['results']})", file=sys.stderr)
    return sweep_exit_code(report.rows)


def cmd_learn(args) -> int:
    """``pvfc learn``: see :mod:`pvfc.fields.learned.cli`."""
    from pvfc.fields.learned.cli import main as learn_main

    return learn_main(args)


def cmd_identify(args) -> int:
    """``pvfc identify``: see :mod:`pvfc.identify` (exit 0, 1 diverged, 3 not all identified)."""
    import json

    from pvfc._outdir import check_output_dir
    from pvfc.config import load_scenario
    from pvfc.identify import OUTPUT_FILES, identify

    scn = load_scenario(args.scenario, list(args.overrides))
    driver = None
    if args.franka is not None:
        from pvfc.drivers.franka import FrankaDriver

        driver = FrankaDriver(args.franka)  # the address checked before the folder is made
    out = check_output_dir(args.out, OUTPUT_FILES)
    try:
        outcome = identify(scn, out, duration=args.duration, mode=args.params, seed=args.seed,
                           driver=driver, yes=args.yes)
    except PvfcError:
        raise
    except OSError as exc:
        if args.debug:
            raise
        raise _AfterStart(f"cannot write into {out}: {_one_line(exc)}") from None
    rep = outcome.report
    if args.json:
        print(json.dumps(rep, indent=2))
    elif outcome.fit is not None:
        _print_identified(outcome, out)
    if outcome.fit is None:
        drv = rep.get("driver")
        why = ("a joint beyond simulation.max_joint_speed" if drv is None else
               f"stopped on the robot: {drv['stop_reason'] or drv['fault']}")
        print(f"pvfc: the excitation diverged ({why}); its data is in "
              f"{out / 'excitation.npz'}, nothing was fitted", file=sys.stderr)
        return EXIT_DIVERGED
    if outcome.fit.unexcited:
        names = outcome.fit.unexcited
        shown = ", ".join(names[:12]) + (f", ... ({len(names)} in all)" if len(names) > 12
                                         else "")
        print(f"pvfc: ill-conditioned: the excitation did not identify {shown} (kept at the "
              f"model's values in {out / 'dynamics.yaml'}; lengthen --duration, or fit "
              "--params drive)", file=sys.stderr)
        return EXIT_VERDICT
    return EXIT_OK


def _print_identified(outcome, out: Path) -> None:
    fit, robot = outcome.fit, outcome.robot
    n = robot.n
    print(f"  identified {robot.name}: {fit.rows} rows, condition number "
          f"{fit.condition_number:.4g}; written to {out / 'dynamics.yaml'}")
    print(f"  {'joint':<24} {'armature':>10} {'viscous':>10} {'coulomb':>10} {'residual':>10}")
    for i, name in enumerate(robot.joint_names):
        a, v, c = (fit.theta[(10 + k) * n + i] for k in range(3))
        print(f"  {name:<24} {a:>10.4g} {v:>10.4g} {c:>10.4g} {fit.residual_rms[i]:>10.3g}")


COMMANDS = {"run": cmd_run, "validate": cmd_validate, "robots": cmd_robots,
            "fields": cmd_fields, "tune": cmd_tune, "sweep": cmd_sweep, "inspect": cmd_inspect,
            "estimators": cmd_estimators, "controllers": cmd_controllers, "learn": cmd_learn,
            "drive": cmd_drive,
            "identify": cmd_identify}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pvfc`` console script; returns the exit code.

    Every error path prints one line on stderr (``--debug``: the traceback): a
    :class:`~pvfc.exceptions.PvfcError` is bad input (2), an error after a run started, an
    ``OSError`` or an unexpected exception is 4, Ctrl-C is 130, SIGTERM (handled as Ctrl-C:
    :mod:`pvfc._signals`) is 143.
    """
    started = time.perf_counter()  # the origin of a run's startup_time
    with _signals.handled():
        return _main(argv, started)


def _main(argv: Sequence[str] | None, started: float) -> int:
    args = build_parser().parse_args(argv)
    args.started = started
    debug = bool(getattr(args, "debug", False))
    with warnings.catch_warnings():
        if not debug:  # numerical warnings before a one-line error are noise
            warnings.simplefilter("ignore", RuntimeWarning)
        try:
            with collecting():  # a refusal (exit 2) drops them: its line is the only one
                code = COMMANDS[args.command](args)
                sys.stdout.flush()  # a reader that left shows here, inside the handlers below
                if args.command != "run":  # a run lists them in summary.json
                    for text in collected():
                        print(f"pvfc: warning: {text}", file=sys.stderr)
                return code
        except _AfterStart as exc:
            print(f"pvfc: error: {exc}", file=sys.stderr)
            return EXIT_IO
        except PvfcError as exc:
            print(f"pvfc: error: {_one_line(exc)}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except KeyboardInterrupt:
            print(f"pvfc: {_signals.name()}", file=sys.stderr)
            return _signals.exit_code()
        except BrokenPipeError:  # `pvfc estimators | head`: the reader left; not an error
            _silence_stdout()
            return EXIT_BROKEN_PIPE
        except OSError as exc:
            if debug:
                raise
            print(f"pvfc: error: {_one_line(exc)}", file=sys.stderr)
            return EXIT_IO
        except Exception as exc:
            if debug:
                raise
            print(f"pvfc: internal error: {type(exc).__name__}: {_one_line(exc)} (--debug "
                  "shows the traceback)", file=sys.stderr)
            return EXIT_IO


if __name__ == "__main__":
    sys.exit(main())
