"""The ``pvfc`` command.

``pvfc run [SCENARIO] [--out DIR] [--set KEY=VALUE ...]`` runs a scenario (the paper's example
when none is given); ``pvfc validate``, ``pvfc robots``, ``pvfc fields``, ``pvfc tune`` and
``pvfc sweep`` are the other subcommands. Exit codes: 0 success, 1 a run that diverged (its
outputs are still written), 2 bad input (one line on stderr, nothing written).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from pvfc.exceptions import PvfcError

EXIT_OK, EXIT_DIVERGED, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        self.exit(EXIT_BAD_INPUT, f"pvfc: error: {message}\n")


def _add_scenario_args(p: argparse.ArgumentParser, optional: bool) -> None:
    p.add_argument("scenario", nargs="?" if optional else None, default=None,
                   help="scenario YAML (default: the paper's example, fields/paper_circle.yaml)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, VALUE parsed as YAML (repeatable)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``pvfc`` command."""
    parser = _Parser(prog="pvfc", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("run", help="run a scenario and write its outputs")
    _add_scenario_args(p, optional=True)
    p.add_argument("--out", default=None, help="output folder (default out/<scenario name>)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary table")
    p = sub.add_parser("validate", help="check a scenario without running it")
    _add_scenario_args(p, optional=False)
    sub.add_parser("robots", help="list the robot catalog")
    sub.add_parser("fields", help="list the field types and their parameters")
    p = sub.add_parser("tune", help="the paper's gain conditions (Appendix A) for a scenario")
    _add_scenario_args(p, optional=True)
    p.add_argument("--json", default=None, help="write the report as JSON here")
    p.add_argument("--samples", type=int, default=200, help="configurations sampled")
    p.add_argument("--d", type=float, default=1.0, help="the constant d of the set D (36)")
    p = sub.add_parser("sweep", help="run a grid of scenario overrides on Dask (exit 1: some "
                       "cells failed; their rows are still written)")
    _add_scenario_args(p, optional=True)
    p.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...")
    p.add_argument("--samples", type=int, default=0, help="random initial states per cell")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="sweep folder (results.csv, plot)")
    p.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    p.add_argument("--workers", type=int, default=None, help="local cluster workers")
    p.add_argument("--metric", default="contour_error_rms", help="metric to plot")
    p.add_argument("--plot", default=None, metavar="KEY1[,KEY2]",
                   help="grid keys of the plot axes (default: the first two)")
    p.add_argument("--q0-spread", type=float, default=None,
                   help="half-width of the random q0 perturbation per joint [rad] (default 0.1)")
    p.add_argument("--quiet", action="store_true")
    from pvfc.fields.learned.cli import add_parser as _add_learn  # issue 17: pvfc learn

    _add_learn(sub)
    return parser


def _progress_bar(duration: float):
    """A tqdm bar on stderr that only appears when a run takes longer than a second."""
    from tqdm import tqdm

    bar = tqdm(total=1000, delay=1.0, unit="‰", leave=False, file=sys.stderr,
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


def print_summary(summary: dict, out: Path | None) -> None:
    """The end-of-run table on stdout."""
    sim = summary["simulation"]
    rows = [
        ("robot", f"{summary['robot']['name']} ({summary['robot']['dof']} DOF)"),
        ("field", summary["field"]["type"]),
        ("mode", f"{sim['mode']}, T = {sim['control_period']:g} s"),
        ("field error RMS, last half [m/s]", _fmt(summary["field_error_rms"])),
        ("field error max, last half [m/s]", _fmt(summary["field_error_max"])),
        ("contour error RMS, last half [m]", _fmt(summary["contour_error_rms"])),
        ("convergence time [s]", _fmt(summary["convergence_time"])),
        ("torque peak [N m]", _fmt(summary["torque_peak"])),
        ("wall time [s]", _fmt(summary["wall_time"])),
        ("real-time factor", _fmt(summary["real_time_factor"])),
        ("diverged", str(summary["diverged"]) + (f": {summary['message']}"
                                                 if summary["message"] else "")),
    ]
    if summary.get("joint_limits_violated"):
        rows.append(("joint limits left", ", ".join(summary["joint_limits_violated"])))
    if out is not None:
        rows.append(("outputs", str(out)))
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")


def cmd_run(args) -> int:
    """``pvfc run``."""
    from pvfc.config import load_scenario
    from pvfc.runner import run

    scn = load_scenario(args.scenario, args.overrides)
    name = scn.name or (Path(args.scenario).stem if args.scenario else "paper_circle")
    out = Path(args.out) if args.out else Path("out") / name
    bar, update = (None, None) if args.quiet else _progress_bar(scn.simulation.duration)
    try:
        outcome = run(scn, out, progress=update)
    finally:
        if bar is not None:
            bar.close()
    if not args.quiet:
        print_summary(outcome.summary, out)
    if outcome.result.diverged:
        print(f"pvfc: run diverged: {outcome.result.message} (outputs kept in {out})",
              file=sys.stderr)
        return EXIT_DIVERGED
    return EXIT_OK


def cmd_validate(args) -> int:
    """``pvfc validate``: parse the scenario and build every object, without simulating."""
    from pvfc.config import load_scenario
    from pvfc.runner import build

    scn = load_scenario(args.scenario, args.overrides)
    setup = build(scn)
    print(f"{args.scenario}: ok ({setup.robot.name}, {setup.robot.n} DOF, task "
          f"{''.join(setup.robot.task.axes) if setup.robot.task.kind == 'position' else 'pose'}, "
          f"field {setup.field.type_name}, {scn.simulation.mode} mode)")
    return EXIT_OK


def cmd_robots(args) -> int:
    """``pvfc robots``: the catalog with DOF and frames."""
    from pvfc.robot import describe_catalog

    rows = [info._asdict() for info in describe_catalog()]
    keys = ("name", "dof", "ee_frame", "task", "description")
    widths = {k: max(len(k), *(len(str(r.get(k, ""))) for r in rows)) for k in keys}
    print("  ".join(f"{k:<{widths[k]}}" for k in keys))
    for r in rows:
        print("  ".join(f"{str(r.get(k, '')):<{widths[k]}}" for k in keys))
    return EXIT_OK


def cmd_fields(args) -> int:
    """``pvfc fields``: field types and their parameters."""
    from pvfc.fields import field_types

    for name, info in field_types().items():
        print(f"{name}: {info.get('description', '')}")
        for pname, p in info.get("params", {}).items():
            unit = f" [{p['unit']}]" if p.get("unit") else ""
            default = "(required)" if p.get("required") else f"= {p.get('default')!r}"
            print(f"    {pname}{unit} {default}  {p.get('description', '')}")
    return EXIT_OK


def cmd_tune(args) -> int:
    """``pvfc tune``: see :mod:`pvfc.tuning`."""
    from pvfc.tuning import main as tune_main

    return tune_main(args)


def cmd_sweep(args) -> int:
    """``pvfc sweep``: see :mod:`pvfc.sweep`."""
    from pvfc.sweep import main as sweep_main

    return sweep_main(args)


def cmd_learn(args) -> int:
    """``pvfc learn``: see :mod:`pvfc.fields.learned.cli`."""
    from pvfc.fields.learned.cli import main as learn_main

    return learn_main(args)


COMMANDS = {"run": cmd_run, "validate": cmd_validate, "robots": cmd_robots,
            "fields": cmd_fields, "tune": cmd_tune, "sweep": cmd_sweep, "learn": cmd_learn}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pvfc`` console script; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except PvfcError as exc:
        text = " ".join(str(exc).split())
        print(f"pvfc: error: {text}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("pvfc: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
