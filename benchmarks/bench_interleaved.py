"""Old tree against new tree: the same benchmarks run interleaved in one session.

A refactor must not slow pvfc down, and timings on this shared machine move by tens of per
cent over minutes, so comparing today's figures with yesterday's JSON proves nothing. This
script checks out ``--old`` (a git revision) into a temporary worktree and runs the chosen
benchmark scripts of *the new tree* against both source trees in turn (old, new, old, new,
...; ``--rounds`` times), each in a fresh process with that tree first on ``PYTHONPATH``. Per
figure it takes the median over the rounds for each tree and the ratio new / old; the verdict
is the median of those ratios (target <= 1.05, issue 19).

Figures: ``bench_step.py`` (step median per arm, default options: RNEA, analytic J'+),
``bench_simulate.py`` (closed-loop period of the sampled runs, the continuous run's wall time),
``bench_startup.py --baseline`` once (``pvfc --help`` and ``pvfc validate``, its own interleaved
rounds). The numba cache of
the old tree is separate (other source paths): a warm-up pass compiles it before the rounds.

Usage: ``python benchmarks/bench_interleaved.py --old REV [--rounds 3] [--tiny] [--json FILE]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

ROOT = C.HERE.parent
LIMIT = 1.05


def figures(name: str, payload: dict[str, Any]) -> dict[str, float]:
    """The compared figures of one benchmark's JSON payload, by a stable name."""
    out: dict[str, float] = {}
    for row in payload["rows"]:
        if name == "step" and row["torque_path"] == "rnea" and row["jdot_pinv"] == "analytic":
            out[f"step {row['robot']} [us]"] = row["median_us"]
        elif name == "simulate":
            if row.get("period_us") is not None:
                out[f"simulate {row['run']} period [us]"] = row["period_us"]
            else:
                out[f"simulate {row['run']} wall [s]"] = row["wall_s"]

    return out


def run_once(tree: Path, name: str, tiny: bool) -> dict[str, float]:
    """One benchmark script of the new tree against the sources of ``tree``."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.json"
        cmd = [sys.executable, str(C.HERE / f"bench_{name}.py"), "--json", str(out)]
        if tiny:
            cmd.append("--tiny")
        env = {**os.environ, "PYTHONPATH": str(tree)}
        subprocess.run(cmd, check=True, env=env, cwd=tree, stdout=subprocess.DEVNULL)
        return figures(name, json.loads(out.read_text()))


def run_startup(old: Path, tiny: bool) -> list[dict[str, Any]]:
    """``bench_startup.py --baseline OLD``: rows (figure, old, new, ratio) per pvfc case."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.json"
        cmd = [sys.executable, str(C.HERE / "bench_startup.py"), "--baseline", str(old),
               "--json", str(out)] + (["--tiny"] if tiny else [])
        subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
        rows = json.loads(out.read_text())["rows"]
    med = {(r["tree"], r["case"]): r["median_s"] for r in rows}
    return [{"figure": f"startup {case} [s]", "old": med[("baseline", case)],
             "new": med[("this", case)], "ratio": med[("this", case)] / med[("baseline", case)]}
            for tree, case in med if tree == "this" and case.startswith("pvfc")]


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the comparison; return the JSON payload."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--old", required=True, help="git revision of the old tree")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--tiny", action="store_true", help="smoke size (one round, tiny runs)")
    p.add_argument("--json", metavar="FILE")
    args = p.parse_args(argv)
    rounds = 1 if args.tiny else args.rounds
    names = ["step", "simulate"]
    info = C.machine_info()
    rev = subprocess.run(["git", "rev-parse", args.old], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        subprocess.run(["git", "worktree", "add", "--detach", "-q", str(old), rev], cwd=ROOT,
                       check=True)
        try:
            trees = {"old": old, "new": ROOT}
            for label, tree in trees.items():  # warm-up: each tree's numba cache
                C.log(f"interleaved: warm-up {label}")
                run_once(tree, "simulate", True)
            samples: dict[str, dict[str, list[float]]] = {"old": {}, "new": {}}
            for r in range(rounds):
                for label, tree in trees.items():
                    for name in names:
                        C.log(f"interleaved: round {r + 1}/{rounds} {label} {name}")
                        for key, value in run_once(tree, name, args.tiny).items():
                            samples[label].setdefault(key, []).append(value)
            # start-up: bench_startup interleaves the two trees itself (--baseline)
            C.log("interleaved: startup, both trees")
            startup = run_startup(old, args.tiny)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(old)], cwd=ROOT,
                           check=False)
    rows = list(startup)
    for key in samples["new"]:
        if key not in samples["old"]:
            continue
        o, n = statistics.median(samples["old"][key]), statistics.median(samples["new"][key])
        rows.append({"figure": key, "old": o, "new": n, "ratio": n / o if o else None})
    ratios = [r["ratio"] for r in rows if r["ratio"] is not None]
    med = statistics.median(ratios) if ratios else None
    targets = [C.target(f"median over figures of new / old (old = {args.old} {rev[:10]}, "
                        f"{rounds} interleaved rounds)", med, f"<= {LIMIT:g}",
                        None if med is None else med <= LIMIT)]
    info["old"] = {"revision": args.old, "commit": rev}
    return C.finish(argparse.Namespace(json=args.json, compare=None, tiny=args.tiny),
                    "interleaved", rows, ("figure", "old", "new", "ratio"), ("figure",),
                    {"targets": targets, "rounds": rounds}, info)


if __name__ == "__main__":
    main()
