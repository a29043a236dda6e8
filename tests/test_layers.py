"""The core parts import none of each other: objects are passed in, the runner wires them.

The parts are the robot model (``pvfc/robot``), the field library (``pvfc/fields``), the control
law with its estimators (``pvfc/controller.py``, ``pvfc/estimators``) and the simulation
(``pvfc/sim``). Every import statement of their modules -- at module level, inside functions,
under ``TYPE_CHECKING`` -- is read with :mod:`ast` (nothing is imported), and an import of
another part, or of the layer above that wires them (runner, config, CLI, ...), fails the
test unless :data:`ALLOWED` lists it. Shared lower modules (``pvfc.exceptions``,
``pvfc.capabilities``, ``pvfc.kernels``, ``pvfc.dls``, ``pvfc.limits``, ...) are not parts.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PVFC = ROOT / "pvfc"

#: part -> the module prefixes that belong to it
PARTS = {
    "robot": ("pvfc.robot",),
    "fields": ("pvfc.fields",),
    "control": ("pvfc.controller", "pvfc.estimators"),
    "sim": ("pvfc.sim",),
}
#: the layer above the parts: it builds their objects from a scenario and passes them on
WIRING = ("pvfc.runner", "pvfc._scenario", "pvfc.config", "pvfc.cli", "pvfc.__main__",
          "pvfc.api", "pvfc.rosbag", "pvfc.auto", "pvfc.reach", "pvfc.sweep", "pvfc.tuning",
          "pvfc.inspection", "pvfc.viz", "pvfc.arm_runs")

#: the edges that remain, (importing module, imported module), each with why; remove an entry
#: when its edge goes (a stale entry fails too, so the list stays the true state)
ALLOWED: set[tuple[str, str]] = set()  # none remain


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PVFC.rglob("*.py")):
        if "__pycache__" in path.parts:
            continue
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _resolve(name: str) -> str:
    """The module (or package) an imported dotted name lives in."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name


def imports_of(module: str) -> set[str]:
    """Every pvfc module ``module`` imports, anywhere in its source."""
    path = MODULES[module]
    return imports_in(path.read_text(), module, path.name == "__init__.py")


def imports_in(source: str, module: str, is_package: bool = False) -> set[str]:
    """The pvfc modules imported by ``source``, the text of ``module``."""
    package = module.split(".") if is_package else module.split(".")[:-1]
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package[: len(package) - (node.level - 1)]
                base = ".".join([*up, base] if base else up)
            # `from pvfc import fields` imports the module pvfc.fields, not only the package
            names = [base] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            if name.split(".")[0] == "pvfc" and (target := _resolve(name)) != module:
                found.add(target)
    return found


def part_of(module: str) -> str | None:
    for part, prefixes in PARTS.items():
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return part
    return None


def _in(module: str, prefixes: tuple[str, ...]) -> bool:
    return any(module == p or module.startswith(p + ".") for p in prefixes)


def cross_edges() -> set[tuple[str, str]]:
    """(importer, imported) for every import from one part into another or into the wiring."""
    edges = set()
    for module in MODULES:
        part = part_of(module)
        if part is None:
            continue
        for target in imports_of(module):
            other = part_of(target)
            if (other is not None and other != part) or _in(target, WIRING):
                edges.add((module, target))
    return edges


def test_the_import_reader_sees_every_kind_of_import():
    assert "pvfc.robot.model" in imports_of("pvfc.robot.loader")  # module level
    assert "pvfc.viz.plots" in imports_of("pvfc.runner")  # inside write_outputs
    assert {"pvfc.robot", "pvfc.fields"} <= imports_of("pvfc._scenario")
    source = (
        "import pvfc.sim.loop\n"
        "from pvfc import fields\n"
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from pvfc.robot.model import Robot\n"
        "def f():\n    from ..controller import VelocityFieldController\n"
        "    from .base import Estimator\n"
    )
    assert imports_in(source, "pvfc.estimators.simple") == {
        "pvfc", "pvfc.sim.loop", "pvfc.fields", "pvfc.robot.model", "pvfc.controller",
        "pvfc.estimators.base"}
    assert part_of("pvfc.estimators.filter") == "control" and part_of("pvfc.kernels") is None


def test_core_parts_import_none_of_each_other():
    new = sorted(cross_edges() - ALLOWED)
    assert not new, (
        "a core part imports another part (or the runner's layer); pass the object in instead, "
        "or add the edge to ALLOWED with the reason: " + ", ".join(f"{a} -> {b}" for a, b in new)
    )


def test_allowed_edges_still_exist():
    stale = sorted(ALLOWED - cross_edges())
    assert not stale, "these edges are gone: remove them from ALLOWED: " + ", ".join(
        f"{a} -> {b}" for a, b in stale)


def test_no_import_circle():
    """No cycle in pvfc's import graph (module-level and function-local imports alike)."""
    graph = {m: imports_of(m) & set(MODULES) for m in MODULES}
    state: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(module: str, path: list[str]) -> list[str] | None:
        state[module] = 1
        for target in sorted(graph[module]):
            if state.get(target) == 1:
                return [*path, module, target]
            if target not in state and (cycle := visit(target, [*path, module])):
                return cycle
        state[module] = 2
        return None

    for module in sorted(graph):
        if module not in state and (cycle := visit(module, [])):
            start = cycle.index(cycle[-1])
            raise AssertionError("import circle: " + " -> ".join(cycle[start:]))
