"""Packaging: every subpackage is listed, and bundled data is found from an installed copy.

The installed-copy test skips in an editable install (a developer's checkout) unless
``PVFC_REQUIRE_PACKAGING=1`` (set by ``.ci/run``), which turns that skip into a failure.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_every_subpackage_is_in_pyproject():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    listed = set(cfg["tool"]["setuptools"]["packages"])
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for p in (ROOT / "pvfc").rglob("__init__.py")
        if "__pycache__" not in p.parts
    }
    assert found - listed == set(), "add these to [tool.setuptools] packages"
    # A data folder is a package too: setuptools treats every importable folder (an identifier
    # name, __init__.py or not) as one, and a build whose package-data names a folder that is
    # absent from `packages` prints ~40 lines of "Package would be ignored" (issue 30).
    folders = {
        ".".join(p.relative_to(ROOT).parts)
        for p in (ROOT / "pvfc").rglob("*")
        if p.is_dir() and "__pycache__" not in p.parts and p.name.isidentifier()
        and any(f.is_file() for f in p.iterdir())
    }
    assert folders - listed == set(), "add these data folders to [tool.setuptools] packages"
    for owner in cfg["tool"]["setuptools"]["package-data"]:
        for pattern in cfg["tool"]["setuptools"]["package-data"][owner]:
            assert "/" not in pattern or owner in ("pvfc._robots",), (
                f"package-data {owner!r}: {pattern!r} reaches into a sub-folder; list that "
                "folder as a package with its own package-data")
    assert {"pvfc._robots", "pvfc._fields"} <= listed
    assert cfg["tool"]["setuptools"]["package-dir"]["pvfc._robots"] == "robots"


def test_scenarios_ship_as_data_not_as_a_package():
    """fields/ is data: no __init__.py; setuptools maps the folder to pvfc/_fields/ in the wheel."""
    st = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert not (ROOT / "fields" / "__init__.py").exists()
    assert not (ROOT / "robots" / "__init__.py").exists()  # robots/ likewise (pvfc/_robots/)
    assert not list((ROOT / "fields").glob("*.py")), "fields/ holds scenario files, not code"
    assert st["package-dir"]["pvfc._fields"] == "fields"
    assert st["package-data"]["pvfc._fields"] == ["*.yaml"]
    import pvfc
    from pvfc._resources import data_dir

    if Path(pvfc.__file__).resolve().is_relative_to(ROOT / "pvfc"):
        # from the source tree (PYTHONPATH / editable): the top-level folder itself
        assert data_dir("fields") == ROOT / "fields"
    else:  # an installed copy: its plain folder pvfc/_fields/
        assert data_dir("fields").name == "_fields"


def test_bundled_data_from_the_installed_package(tmp_path):
    """Run outside the source tree: the installed pvfc must carry its URDFs and scenarios."""
    code = (
        "import pvfc, json; from pvfc._resources import data_dir; "
        "from pvfc.config import bundled_scenarios; from pvfc.robot import load_robot; "
        "r = load_robot('paper_2link'); "
        "print(json.dumps({'file': pvfc.__file__, 'robots': str(data_dir('robots')), "
        "'fields': str(data_dir('fields')), "
        "'urdf': str(r.urdf_path), 'scenarios': [p.name for p in bundled_scenarios()]}))"
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    import json

    info = json.loads(proc.stdout.strip().splitlines()[-1])
    # (the environment itself may live inside the checkout, as CI's .venv-ci does)
    if Path(info["file"]).resolve().is_relative_to(ROOT / "pvfc"):
        msg = "pvfc is installed in editable mode here; CI installs it with `pip install .`"
        if os.environ.get("PVFC_REQUIRE_PACKAGING") == "1":  # .ci/run: this test must run
            pytest.fail(f"{msg}, but PVFC_REQUIRE_PACKAGING=1 requires the installed copy")
        pytest.skip(msg)
    assert "paper_circle.yaml" in info["scenarios"]
    # every scenario of the checkout, from the installed copy's plain folder pvfc/_fields/
    assert info["scenarios"] == sorted(p.name for p in (ROOT / "fields").glob("*.yaml"))
    fields_dir = Path(info["fields"]).resolve()
    assert fields_dir.name == "_fields" and fields_dir.parent.name == "pvfc"
    assert not fields_dir.is_relative_to(ROOT / "fields")  # (a venv may sit in the checkout)
    assert not (fields_dir / "__init__.py").exists()
    assert not Path(info["urdf"]).resolve().is_relative_to(ROOT / "robots")
    assert Path(info["robots"]).resolve().parent.name == "pvfc"
    assert Path(info["urdf"]).name == "paper_2link.urdf"


def test_constraints_pin_every_dependency_within_its_range():
    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name

    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, sep, version = line.partition("==")
            assert sep and version, f"constraints.txt: {line!r} is not an exact pin"
            pins[canonicalize_name(name)] = version
    project = cfg["project"]
    reqs = [*project["dependencies"]]
    for extra in project.get("optional-dependencies", {}).values():
        reqs += [r for r in extra if not r.startswith("pvfc")]
    for text in reqs:
        req = Requirement(text)
        name = canonicalize_name(req.name)
        assert name in pins, f"constraints.txt has no pin for {req.name}"
        assert req.specifier.contains(pins[name], prereleases=True), (text, pins[name])
    assert "pvfc" not in pins
