"""Mutation testing: does each module's test file catch single-line changes of its code?

The mutants are a committed list (``benchmarks/mutants.yaml``): per mutant the source file, the
original text (it must occur exactly once in the file), its replacement, the test files of that
module, and whether it sits in a compiled kernel. Each mutant is applied by text substitution to
a temporary copy of the source tree (never to the working tree), and the listed tests run there
(``python -m pytest -x -n 0``, the copy's ``pvfc`` imported first): a failing test run means the
mutant is *caught*, a passing one that it *survived*. NumPy-code mutants run with
``PVFC_NO_JIT=1``; kernel mutants with the kernels compiled into a Numba cache folder of their
own copy (``NUMBA_CACHE_DIR``), so no mutant's machine code is ever reused by another run.
mutmut does not work here: its trampolines cannot enter the Numba kernels.

Before the mutants, each distinct set of test files runs once on an unmutated copy (the
baseline): it must pass, or a "caught" would mean nothing. A mutant listed with ``equivalent:``
(a reason) is one that no test can catch because it does not change behaviour; it is reported
apart, not as a survivor.

Usage::

    python benchmarks/bench_mutation.py --json benchmarks/results/mutation.json
    python benchmarks/bench_mutation.py --only kalman-q11 --keep     # one mutant, keep the copy
    python benchmarks/bench_mutation.py --tiny     # the mutants marked tiny (a test runs it)

Writes its section of ``benchmarks/RESULTS.md`` (between the markers below) unless
``--no-results-md``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

ROOT = C.HERE.parent
MUTANTS = C.HERE / "mutants.yaml"
#: what a copy of the tree leaves out (environments, caches, generated results, history)
SKIP = {".venv", ".git", "build", "__pycache__", ".pytest_cache", ".ruff_cache", "site",
        "results"}
#: longest run of one mutant's tests [s]; a mutant that hangs them counts as caught (timeout)
TIMEOUT_S = 600
#: the RESULTS.md section's markers
BEGIN = "<!-- bench_mutation: begin -->"
END = "<!-- bench_mutation: end -->"
KEYS = ("id", "module", "file", "original", "replacement", "tests")


class MutantListError(ValueError):
    """The mutant list is malformed or stale (an original that is not in its file once)."""


def load_mutants(path: Path = MUTANTS, root: Path = ROOT) -> list[dict[str, Any]]:
    """The mutant list, checked against the tree at ``root``.

    Raises:
        MutantListError: a missing key, a duplicate id, a test file that does not exist, an
            original text that occurs in its file other than exactly once, or a replacement
            equal to the original.
    """
    import yaml

    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    if not isinstance(data, dict) or not isinstance(data.get("mutants"), list):
        raise MutantListError(f"{path}: expected a mapping with a 'mutants' list")
    seen: set[str] = set()
    out = []
    for i, m in enumerate(data["mutants"]):
        where = f"{path.name}: mutants[{i}]"
        if not isinstance(m, dict) or any(k not in m for k in KEYS):
            raise MutantListError(f"{where}: needs the keys {', '.join(KEYS)}")
        if m["id"] in seen:
            raise MutantListError(f"{where}: duplicate id {m['id']!r}")
        seen.add(m["id"])
        src = root / m["file"]
        if not src.is_file():
            raise MutantListError(f"{where} ({m['id']}): no file {m['file']}")
        count = src.read_text(encoding="utf-8").count(m["original"])
        if count != 1:
            raise MutantListError(f"{where} ({m['id']}): the original text occurs {count} times "
                                  f"in {m['file']} (must be exactly once): {m['original']!r}")
        if m["replacement"] == m["original"]:
            raise MutantListError(f"{where} ({m['id']}): the replacement equals the original")
        for t in [*m["tests"], *(m.get("tiny_tests") or [])]:
            if not (root / t.split("::")[0]).is_file():
                raise MutantListError(f"{where} ({m['id']}): no test file {t}")
        out.append({"kernel": False, "survivor": False, "tiny": False, "equivalent": None, **m})
    return out


def copy_tree(dest: Path, root: Path = ROOT) -> Path:
    """A copy of the source tree at ``dest`` (minus :data:`SKIP`); returns ``dest``."""
    def ignore(_dir: str, names: list[str]) -> set[str]:
        return {n for n in names if n in SKIP or n.endswith((".egg-info", ".pyc"))}

    shutil.copytree(root, dest, ignore=ignore, symlinks=True)
    return dest


def run_tests(tree: Path, tests: list[str], kernel: bool, timeout: float = TIMEOUT_S
              ) -> dict[str, Any]:
    """Run ``tests`` in ``tree``; returns ``{"passed", "seconds", "first_failure", "timeout"}``."""
    env = dict(os.environ)
    env.pop("PYTEST_ADDOPTS", None)
    env.pop("PYTEST_XDIST_WORKER", None)
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    if kernel:
        env.pop("PVFC_NO_JIT", None)
        # beside the copy, not in it: the suite checks that it leaves its tree as it found it
        env["NUMBA_CACHE_DIR"] = str(tree.parent / f"{tree.name}.numba-cache")
    else:
        env["PVFC_NO_JIT"] = "1"
    cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-n", "0", "-p", "no:cacheprovider",
           "-p", "no:randomly", *tests]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True,
                              timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"passed": False, "seconds": time.perf_counter() - t0, "timeout": True,
                "first_failure": None, "tail": []}
    failed = [ln.split(" ", 1)[1].split(" - ")[0] for ln in proc.stdout.splitlines()
              if ln.startswith(("FAILED ", "ERROR "))]
    return {"passed": proc.returncode == 0, "seconds": time.perf_counter() - t0,
            "tail": proc.stdout.strip().splitlines()[-15:],
            "timeout": False, "first_failure": failed[0] if failed else
            (None if proc.returncode == 0 else proc.stdout.strip().splitlines()[-1:])}


def apply(tree: Path, mutant: dict[str, Any]) -> None:
    """Substitute the mutant's replacement for its original text in the copy."""
    path = tree / mutant["file"]
    text = path.read_text(encoding="utf-8")
    path.write_text(text.replace(mutant["original"], mutant["replacement"], 1),
                    encoding="utf-8")


def run_mutant(mutant: dict[str, Any], work: Path, keep: bool = False) -> dict[str, Any]:
    """One mutant on a fresh copy of the tree: ``caught`` / ``survived`` / ``equivalent``."""
    tree = copy_tree(work / mutant["id"])
    try:
        apply(tree, mutant)
        res = run_tests(tree, list(mutant["tests"]), bool(mutant["kernel"]))
    finally:
        if not keep:
            shutil.rmtree(tree, ignore_errors=True)
            shutil.rmtree(work / f"{tree.name}.numba-cache", ignore_errors=True)
    if not res["passed"]:
        status = "caught"
    elif mutant.get("equivalent"):
        status = "equivalent"
    else:
        status = "survived"
    return {
        "id": mutant["id"], "module": mutant["module"], "file": mutant["file"],
        "kernel": bool(mutant["kernel"]), "review_survivor": bool(mutant["survivor"]),
        "change": f"{mutant['original'].strip()} -> {mutant['replacement'].strip()}",
        "status": status, "timeout": res["timeout"], "seconds": round(res["seconds"], 1),
        "caught_by": res["first_failure"] if not res["passed"] else None,
        "equivalent": mutant.get("equivalent"),
    }


def baselines(mutants: list[dict[str, Any]], work: Path) -> list[dict[str, Any]]:
    """Each distinct (tests, kernel) set on an unmutated copy; they must all pass."""
    tree = copy_tree(work / "baseline")
    out = []
    try:
        for tests, kernel in sorted({(tuple(m["tests"]), bool(m["kernel"])) for m in mutants}):
            res = run_tests(tree, list(tests), kernel)
            out.append({"tests": list(tests), "kernel": kernel, "passed": res["passed"],
                        "seconds": round(res["seconds"], 1),
                        "first_failure": res["first_failure"]})
            C.log(f"baseline {'kernel ' if kernel else ''}{' '.join(tests)}: "
                  f"{'pass' if res['passed'] else 'FAIL'} ({res['seconds']:.1f} s)")
            if not res["passed"]:
                C.log("\n".join(res.get("tail") or []))
    finally:
        shutil.rmtree(tree, ignore_errors=True)
    return out


def per_module(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Caught / survived / equivalent per module, in the list's order."""
    table: dict[str, dict[str, Any]] = {}
    for r in rows:
        t = table.setdefault(r["module"], {"module": r["module"], "mutants": 0, "caught": 0,
                                           "survived": 0, "equivalent": 0, "seconds": 0.0})
        t["mutants"] += 1
        t[r["status"]] += 1
        t["seconds"] = round(t["seconds"] + r["seconds"], 1)
    return list(table.values())


def _code(text: str) -> str:
    """A change as one table cell: code, lines joined by ' / ', pipes escaped."""
    one = " / ".join(ln.strip() for ln in text.splitlines() if ln.strip())
    return "`" + one.replace("|", "\\|") + "`"


def report_section(d: dict[str, Any]) -> list[str]:
    """The RESULTS.md section (also written by benchmarks/run_all.py from the JSON)."""
    s = d["summary"]
    out = [
        "## Mutation testing (`bench_mutation.py`)", "",
        f"{s['mutants']} single-line mutants from `benchmarks/mutants.yaml`, each applied to a "
        "temporary copy of the tree and run against its module's test files only "
        "(`pytest -x -n 0`; NumPy code with `PVFC_NO_JIT=1`, kernel mutants compiled into "
        "their own Numba cache). "
        f"Caught **{s['caught']}**, survived **{s['survived']}**, equivalent "
        f"{s['equivalent']}; the review's {s['review_survivors']} survivors (issue 29): "
        f"{s['review_survivors_caught']} caught. Wall time {s['wall_s']:.0f} s "
        f"(load average {d['machine'].get('load_average_start')} at the start, "
        f"{d['machine'].get('load_average_end')} at the end; the machine is shared); every "
        "baseline (the unmutated "
        f"tests) passed: {C.fmt(s['baselines_passed'])}.", "",
        C.markdown_table(d["per_module"], ["module", "mutants", "caught", "survived",
                                           "equivalent", "seconds"]), "",
        "Per mutant (`caught_by`: the first test that failed):", "",
        C.markdown_table([{**r, "change": _code(r["change"])} for r in d["rows"]],
                         ["id", "module", "change", "status", "review_survivor", "caught_by",
                          "seconds"]), "",
    ]
    eq = [r for r in d["rows"] if r["status"] == "equivalent" or r.get("equivalent")]
    if eq:
        out += ["Equivalent mutants (no behaviour changes, so no test can catch them):", ""]
        out += [f"- `{r['id']}`: {r['equivalent']}" for r in eq]
        out.append("")
    return out


def write_results_md(d: dict[str, Any], path: Path = C.HERE / "RESULTS.md") -> None:
    """Replace (or append) this benchmark's section of RESULTS.md."""
    text = path.read_text(encoding="utf-8") if path.exists() else ""
    block = "\n".join([BEGIN, *report_section(d), END])
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        text = head + block + rest.split(END, 1)[1]
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    path.write_text(text, encoding="utf-8")


def main(argv: list[str] | None = None) -> dict[str, Any]:
    def extend(p):
        p.add_argument("--only", nargs="+", metavar="ID", help="run only these mutants")
        p.add_argument("--list", default=str(MUTANTS), help="the mutant list (YAML)")
        p.add_argument("--keep", action="store_true", help="keep the mutated copies")
        p.add_argument("--no-baseline", action="store_true", help="skip the unmutated runs")
        p.add_argument("--no-results-md", action="store_true", help="leave RESULTS.md alone")

    args = C.parse(__doc__.splitlines()[0], argv, extend)
    info = C.machine_info()
    mutants = load_mutants(Path(args.list))
    if args.only:
        unknown = set(args.only) - {m["id"] for m in mutants}
        if unknown:
            raise SystemExit(f"bench_mutation: no mutant {sorted(unknown)} in {args.list}")
        mutants = [m for m in mutants if m["id"] in args.only]
    elif args.tiny:  # the marked mutants, on their tiny_tests (one quick file) if given
        mutants = [{**m, "tests": m.get("tiny_tests") or m["tests"]} for m in mutants
                   if m["tiny"]]
    t0 = time.perf_counter()
    work = Path(tempfile.mkdtemp(prefix="pvfc-mutation-"))
    try:
        base = [] if args.no_baseline else baselines(mutants, work)
        rows = []
        if all(b["passed"] for b in base):
            for i, m in enumerate(mutants, 1):
                r = run_mutant(m, work, keep=args.keep)
                C.log(f"[{i}/{len(mutants)}] {m['id']}: {r['status']} ({r['seconds']:.1f} s)"
                      + (f" by {r['caught_by']}" if r["caught_by"] else ""))
                rows.append(r)
        else:
            C.log("bench_mutation: a baseline failed; no mutant run (a catch would mean nothing)")
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
        else:
            C.log(f"bench_mutation: copies kept in {work}")
    summary = {
        "mutants": len(rows),
        "caught": sum(r["status"] == "caught" for r in rows),
        "survived": sum(r["status"] == "survived" for r in rows),
        "equivalent": sum(r["status"] == "equivalent" for r in rows),
        "review_survivors": sum(r["review_survivor"] for r in rows),
        "review_survivors_caught": sum(r["review_survivor"] and r["status"] == "caught"
                                       for r in rows),
        "baselines_passed": all(b["passed"] for b in base),
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    d = C.finish(args, "mutation", rows,
                 ["id", "module", "status", "review_survivor", "seconds", "caught_by"], ["id"],
                 extra={"summary": summary, "per_module": per_module(rows),
                        "baselines": base}, info=info)
    print(C.markdown_table(d["per_module"], ["module", "mutants", "caught", "survived",
                                             "equivalent", "seconds"]))
    if not (args.tiny or args.only or args.no_results_md):
        write_results_md(d)
    return d


if __name__ == "__main__":
    main()
