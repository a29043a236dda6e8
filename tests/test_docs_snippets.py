"""Every fenced code block of the README and of docs/**/*.md runs (CONTRACTS.md, "Documentation").

One test per page: its blocks run in order in a fresh temporary folder (the cwd), shared by
the page's blocks:

- ``python``: a fresh interpreter of the test environment (the source tree first on its path);
- ``bash`` / ``sh`` / ``console``: ``bash -e`` with ``pvfc`` on ``PATH`` (a ``console`` block runs
  its ``$ `` lines only, the rest is output); a block must exit 0. Its CPU time is measured and
  a block over the 10 s guide gets a warning, never a failure: a timing is not a test outcome
  (a cold Numba cache or a slower CPU moves it); the wall-clock limit only catches a hang;
- ``yaml`` after ``<!-- file: NAME -->``: written to ``NAME`` (later blocks use it); any other
  ``yaml`` block must parse;
- a block after ``<!-- skip: reason -->`` is not run: :func:`test_skipped_blocks_are_listed`
  lists and counts them;
- other languages (``text``, ``json``, none) are output samples and are not run.

The folder starts as the top of a clone looks to a reader: ``fields/`` and ``robots/`` (links to
the checkout's) and ``my_arm/``, a URDF of "your own" with its meshes (a copy of
example-robot-data's Panda description: ``my_arm/panda.urdf``, meshes found through
``package_dirs: [my_arm]``).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
# docs/CONTRACTS.md: a shell block's guide, in CPU time (the block's processes, user + system).
# Going over it warns (PytestWarning, in the summary) and does not fail: timings move between
# machines, days and Numba cache states (CI failed once at 10.1 s on a cold cache). The
# wall-clock limit only catches a hang.
SHELL_BUDGET_S = 10.0
WALL_LIMIT_S = 600.0
SHELLS = {"bash", "sh", "console", "shell"}
_FENCE = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>`{3,}|~{3,})[ \t]*(?P<info>[^`\n]*)$")
_MARKER = re.compile(r"^\s*<!--\s*(?P<kind>skip|file)\s*:\s*(?P<value>.*?)\s*-->\s*$")


@dataclass(frozen=True)
class Block:
    """One fenced block of a page."""

    page: str  # path relative to the repository
    line: int  # 1-based line of the opening fence
    lang: str  # the info string's first word, lower case ("" when none)
    code: str
    skip: str | None = None  # the skip marker's reason
    file: str | None = None  # the file marker's name

    @property
    def where(self) -> str:
        return f"{self.page}:{self.line}"


def parse_blocks(text: str, page: str) -> list[Block]:
    """The fenced blocks of a Markdown text, with the marker on the line before each (if any).

    A marker is the last non-blank line before the opening fence. A fence closes on a line of
    the same character repeated at least as often (CommonMark); an unclosed fence is an error.
    """
    lines = text.split("\n")
    blocks: list[Block] = []
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        fence, indent = m.group("fence"), m.group("indent")
        lang = (m.group("info").split() or [""])[0].lower().strip("{}.")
        start = i
        body: list[str] = []
        i += 1
        while i < len(lines):
            close = re.match(r"^[ \t]*(`{3,}|~{3,})[ \t]*$", lines[i])
            if close and close.group(1)[0] == fence[0] and len(close.group(1)) >= len(fence):
                break
            body.append(lines[i][len(indent):] if lines[i].startswith(indent) else lines[i])
            i += 1
        else:
            raise AssertionError(f"{page}:{start + 1}: a code fence that is never closed")
        i += 1
        skip = file = None
        k = start - 1
        while k >= 0 and not lines[k].strip():
            k -= 1
        if k >= 0 and (mk := _MARKER.match(lines[k])):
            if mk.group("kind") == "skip":
                skip = mk.group("value")
            else:
                file = mk.group("value")
        blocks.append(Block(page, start + 1, lang, "\n".join(body) + "\n", skip, file))
    return blocks


def pages() -> list[Path]:
    return [REPO / "README.md", *sorted((REPO / "docs").rglob("*.md"))]


def _rel(p: Path) -> str:
    return p.relative_to(REPO).as_posix()


# ------------------------------------------------------------------------------------------
# the parser itself (tiny inline pages; an oracle written by hand)
# ------------------------------------------------------------------------------------------
def test_parser_reads_markers_fences_and_languages():
    text = "\n".join([
        "intro", "<!-- skip: needs a Franka -->", "", "```bash", "pvfc hw", "```",
        "<!-- file: a.yaml -->", "```yaml", "x: 1", "```",
        "````python", "print('```')", "````",
        "- item", "  ```sh", "  echo hi", "  ```",
        "~~~", "plain", "~~~",
    ])
    got = parse_blocks(text, "p.md")
    assert [(b.lang, b.skip, b.file, b.code) for b in got] == [
        ("bash", "needs a Franka", None, "pvfc hw\n"),
        ("yaml", None, "a.yaml", "x: 1\n"),
        ("python", None, None, "print('```')\n"),
        ("sh", None, None, "echo hi\n"),
        ("", None, None, "plain\n"),
    ]
    assert [b.line for b in got] == [4, 8, 11, 15, 18]
    with pytest.raises(AssertionError, match="never closed"):
        parse_blocks("```bash\necho\n", "q.md")


def test_every_page_is_in_the_site_nav():
    # A page the runner executes but the site does not show (or the reverse) is a mistake.
    nav = (REPO / "mkdocs.yml").read_text(encoding="utf-8")
    for page in sorted((REPO / "docs").glob("*.md")):
        if page.name == "CONTRACTS.md":  # the contracts between branches, not a site page
            continue
        assert re.search(rf":\s*{re.escape(page.name)}\s*$", nav, re.M), page.name


# ------------------------------------------------------------------------------------------
# running the pages
# ------------------------------------------------------------------------------------------
@pytest.fixture(scope="session")
def my_arm(tmp_path_factory) -> Path:
    """``my_arm/``: example-robot-data's Panda description copied as a URDF of one's own."""
    import example_robot_data

    urdf = Path(example_robot_data.getModelPath("panda_description/urdf/panda.urdf")) / \
        "panda_description" / "urdf" / "panda.urdf"
    if not urdf.is_file():  # getModelPath returns the robots/ folder in every known release
        pytest.fail(f"example-robot-data's Panda URDF not found at {urdf}")
    description = urdf.parents[1]
    target = tmp_path_factory.mktemp("fixture") / "my_arm"
    shutil.copytree(description / "meshes", target / "panda_description" / "meshes")
    text = urdf.read_text(encoding="utf-8")
    # package://example-robot-data/robots/panda_description/... -> my_arm/panda_description/...
    text = re.sub(r"package://[^\"']*?/(panda_description/)", r"package://\1", text)
    (target / "panda.urdf").write_text(text, encoding="utf-8")
    return target


def _environment() -> dict[str, str]:
    env = dict(os.environ)
    bindir = str(Path(sys.executable).parent)  # the environment's pvfc command
    env["PATH"] = bindir + os.pathsep + env.get("PATH", "")
    # The source tree first, as for the tests themselves: the pvfc command runs this checkout.
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH")
                                      else "")
    env["MPLBACKEND"] = "Agg"
    env.pop("PVFC_DEBUG", None)
    return env


def _shell_code(block: Block) -> str:
    if block.lang != "console":
        return block.code
    cmds = [ln[2:] for ln in block.code.splitlines() if ln.startswith("$ ")]
    assert cmds, f"{block.where}: a console block without a '$ ' command line"
    return "\n".join(cmds) + "\n"


def _fail(block: Block, what: str, proc: subprocess.CompletedProcess | None = None) -> None:
    out = ""
    if proc is not None:
        out = (f"\n--- stdout (tail)\n{proc.stdout[-3000:]}\n--- stderr (tail)\n"
               f"{proc.stderr[-3000:]}")
    pytest.fail(f"{block.where} ({block.lang}): {what}\n--- block\n{block.code}{out}",
                pytrace=False)


def _children_cpu() -> float:
    import resource

    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def run_block(block: Block, cwd: Path, env: dict[str, str]) -> float | None:
    """Run one block in ``cwd``; return its CPU time [s] (None when not run)."""
    if block.skip is not None:
        return None
    if block.lang == "yaml":
        try:
            yaml.safe_load(block.code)
        except yaml.YAMLError as exc:
            _fail(block, f"not valid YAML: {exc}")
        if block.file:
            target = (cwd / block.file).resolve()
            assert target.is_relative_to(cwd.resolve()), f"{block.where}: {block.file}"
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(block.code, encoding="utf-8")
        return None
    if block.file:
        _fail(block, "a file marker belongs before a yaml block")
    if block.lang not in SHELLS | {"python", "py"}:
        return None  # output samples
    shell = block.lang in SHELLS
    if shell:
        cmd = ["bash", "-e", "-o", "pipefail", "-c", _shell_code(block)]
    else:
        script = cwd / f".snippet_{block.line}.py"
        script.write_text(block.code, encoding="utf-8")
        cmd = [sys.executable, str(script)]
    cpu0, wall0 = _children_cpu(), time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True,
                              timeout=WALL_LIMIT_S, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        _fail(block, f"still running after {WALL_LIMIT_S:.0f} s of wall time (a hang?)")
    cpu, wall = _children_cpu() - cpu0, time.perf_counter() - wall0
    if proc.returncode != 0:
        _fail(block, f"exit code {proc.returncode} (after {wall:.1f} s)", proc)
    if shell and cpu > SHELL_BUDGET_S:
        warnings.warn(f"{block.where}: took {cpu:.1f} s of CPU time ({wall:.1f} s of wall "
                      f"time), over the {SHELL_BUDGET_S:.0f} s guide of a shell block; shorten "
                      "it (--set simulation.duration=..., a --tiny form) or mark it "
                      "<!-- skip: reason -->", pytest.PytestWarning, stacklevel=1)
    return cpu


@pytest.mark.parametrize("page", pages(), ids=_rel)
def test_page_snippets_run(page, tmp_path, my_arm):
    blocks = parse_blocks(page.read_text(encoding="utf-8"), _rel(page))
    runnable = [b for b in blocks if b.skip is None]
    if not runnable:
        pytest.skip(f"{_rel(page)}: no code block to run")
    cwd = tmp_path / "page"
    cwd.mkdir()
    for name in ("fields", "robots"):
        (cwd / name).symlink_to(REPO / name, target_is_directory=True)
    (cwd / "my_arm").symlink_to(my_arm, target_is_directory=True)
    env = _environment()
    for block in blocks:
        run_block(block, cwd, env)


def test_skipped_blocks_are_listed(capsys):
    skipped = [b for page in pages()
               for b in parse_blocks(page.read_text(encoding="utf-8"), _rel(page))
               if b.skip is not None]
    for b in skipped:
        assert b.skip, f"{b.where}: a skip marker must give its reason"
    with capsys.disabled():
        print(f"\n{len(skipped)} documentation code blocks are not run:")
        for b in skipped:
            print(f"  {b.where} ({b.lang or 'no language'}): {b.skip}")
    # The listing is the point; the count only guards against skipping becoming the habit.
    total = sum(len(parse_blocks(p.read_text(encoding="utf-8"), _rel(p))) for p in pages())
    assert len(skipped) <= max(12, total // 3), (len(skipped), total)
