"""Hostile input and faults (issue 16): one case per item of the issue, each asserting the exit
code, one stderr line and the file system before and after.

Faults are injected, not timed: a writer raising ENOSPC/EROFS, RLIMIT_FSIZE in a subprocess
(CI runs as root, so permission bits prove nothing), and the kill windows of ``write_outputs``
through :data:`pvfc.runner._fault_hook`. Subprocesses only where the process boundary is the
point (a time limit, a real SIGKILL, a real file-size limit, what a terminal-less stderr shows).
"""

from __future__ import annotations

import base64
import errno
import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path
from types import SimpleNamespace

import pytest

import pvfc.runner as runner
from pvfc.cli import main

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
ENV = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}

GOOD = """\
robot: {name: paper_2link, q0: [0.5, 1.2]}
field: {type: paper_circle}
simulation: {mode: sampled, duration: 0.05}
output: {plots: false, animation: false}
"""
NO_FILES = ["--set", "output.plots=false", "--set", "output.animation=false"]
QUICK = ["--set", "simulation.mode=sampled", "--set", "simulation.duration=0.05", *NO_FILES]
#: a QUICK run ends long before the verdict's 0.5 s convergence window: it runs to the end and
#: writes its outputs, with exit 3 (verdict failed: not converged)
RAN = 3


def tree(path: Path) -> dict[str, tuple]:
    """Every entry under ``path`` (hidden ones included) with its type, size and content hash."""
    import hashlib

    out = {}
    if not path.exists():
        return out
    for p in sorted(path.rglob("*")):
        rel = str(p.relative_to(path))
        if p.is_symlink():
            out[rel] = ("link", os.readlink(p))
        elif p.is_dir():
            out[rel] = ("dir",)
        else:
            out[rel] = ("file", hashlib.sha256(p.read_bytes()).hexdigest())
    return out


def cli(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def one_line(err: str, prefix: str = "pvfc: error:") -> bool:
    return err.count("\n") == 1 and err.startswith(prefix)


def write(tmp: Path, text: str, name: str = "s.yaml") -> Path:
    p = tmp / name
    p.write_text(textwrap.dedent(text))
    return p


def refused(capsys, tmp_path, args, expected, *, code=2):
    """Run the CLI, assert exit code, one stderr line holding ``expected``, tmp_path unchanged."""
    before = tree(tmp_path)
    got, _, err = cli(capsys, *args)
    assert got == code, err
    assert one_line(err), err
    assert expected in err, err
    assert tree(tmp_path) == before
    return err


# --- 1. the scenario name is not a path -----------------------------------------------------
@pytest.mark.parametrize("name", ["/ABS", "../../x", "..", ".", "a/b", "x" * 65, "sp ace", "é"])
def test_a_scenario_name_that_is_a_path_is_refused(tmp_path, capsys, monkeypatch, name):
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "torques.png").write_text("the user's file")
    name = name.replace("/ABS", str(victim))
    work = tmp_path / "work" / "deeper"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    s = write(tmp_path, GOOD + f"name: {json.dumps(name)}\n")
    refused(capsys, tmp_path, ["run", str(s)], "not a valid scenario name")


def test_a_scenario_file_name_that_is_not_a_valid_name_needs_name_or_out(tmp_path, capsys,
                                                                         monkeypatch):
    monkeypatch.chdir(tmp_path)
    s = write(tmp_path, GOOD, name="...yaml")  # its stem is ".."
    refused(capsys, tmp_path, ["run", str(s)], "not a valid scenario name")
    code, _, err = cli(capsys, "run", str(s), "--out", str(tmp_path / "o"))
    assert code == RAN, err
    assert (tmp_path / "o" / "summary.json").exists()


def test_a_valid_name_writes_under_out(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    s = write(tmp_path, GOOD + "name: my_task-1.0\n")
    code, _, err = cli(capsys, "run", str(s), "--quiet")
    assert code == RAN, err
    assert {p.name for p in (tmp_path / "out" / "my_task-1.0").iterdir()} == {
        "summary.json", "trajectory.csv"}


# --- 2. pvfc deletes only files its previous run listed -------------------------------------
def test_out_never_deletes_files_pvfc_did_not_write(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    for name in runner.OUTPUT_FILES:
        if name != "summary.json":
            (out / name).write_text(f"user's {name}")
    (out / "notes.txt").write_text("mine")
    code, _, err = cli(capsys, "run", "--out", str(out), "--quiet", *QUICK)
    assert code == RAN, err
    for name in runner.OUTPUT_FILES:
        if name not in ("summary.json", "trajectory.csv"):
            assert (out / name).read_text() == f"user's {name}"
    assert (out / "notes.txt").read_text() == "mine"


def test_a_crafted_summary_cannot_make_pvfc_delete_other_files(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    outside = tmp_path / "outside.txt"
    outside.write_text("keep")
    (out / "notes.txt").write_text("keep")
    (out / "summary.json").write_text(json.dumps(
        {"outputs": [str(outside), "../outside.txt", "notes.txt", "torques.png", 3, None]}))
    (out / "torques.png").write_text("listed by that summary: pvfc may delete it")
    code, _, err = cli(capsys, "run", "--out", str(out), "--quiet", *QUICK)
    assert code == RAN, err
    assert outside.read_text() == "keep" and (out / "notes.txt").read_text() == "keep"
    assert not (out / "torques.png").exists()  # an output name the summary listed


# --- 3. textures and meshes come only from the URDF's folders -------------------------------
PNG = b"\x89PNG\r\n\x1a\n" + b"\0" * 8


def _collada(*images: str) -> str:
    inits = "".join(f'<image id="i{k}"><init_from>{name}</init_from></image>'
                    for k, name in enumerate(images))
    return ('<?xml version="1.0"?><COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema"'
            f' version="1.4.1"><library_images>{inits}</library_images></COLLADA>')


@pytest.fixture
def package(tmp_path):
    """A package folder with a mesh and a good texture; a secret file beside it."""
    pkg = tmp_path / "pkgs" / "arm" / "meshes"
    pkg.mkdir(parents=True)
    (pkg / "good.png").write_bytes(PNG + b"GOOD-TEXTURE")
    secret = tmp_path / "secret.png"
    secret.write_bytes(PNG + b"SECRET-BYTES-0123456789")
    (pkg / "link.png").symlink_to(secret)
    (pkg / "fake.png").write_text("not an image at all")
    return SimpleNamespace(root=tmp_path / "pkgs", meshes=pkg, secret=secret)


def test_a_texture_outside_the_package_is_not_embedded(package, caplog):
    from pvfc.viz.animation import _GREY_PNG, _collada_resources

    names = ["good.png", "../../../secret.png", str(package.secret), f"file://{package.secret}",
             "link.png", "fake.png", "missing.png"]
    dae = package.meshes / "link.dae"
    dae.write_text(_collada(*names))
    with caplog.at_level(logging.WARNING):
        res = _collada_resources(dae.read_text(), dae, (package.root,))
    secret64 = base64.b64encode(package.secret.read_bytes()).decode()
    assert base64.b64decode(res["good.png"].split(",", 1)[1]).endswith(b"GOOD-TEXTURE")
    for name in names[1:]:
        assert res[name] == _GREY_PNG, name
    assert all(secret64 not in v for v in res.values())
    assert "not a file inside" in caplog.text and "not the kind of file" in caplog.text
    # without roots: the mesh's own folder only
    res = _collada_resources(dae.read_text(), dae)
    assert res["good.png"] != _GREY_PNG and res["../../../secret.png"] == _GREY_PNG


def test_a_mesh_outside_the_package_is_drawn_as_a_box(package, tmp_path):
    from pvfc.viz.animation import _visual_object

    outside = tmp_path / "elsewhere.stl"
    outside.write_bytes(b"solid secret\nendsolid\n")
    inside = package.meshes / "ok.stl"
    inside.write_bytes(b"solid ok\nendsolid\n")
    link = package.meshes / "link.stl"
    link.symlink_to(outside)
    liar = package.meshes / "liar.stl"
    liar.write_bytes(b"PRIVATE KEY, not an STL" * 10)

    def visual(path):
        return SimpleNamespace(meshPath=str(path), name="v", geometry=None,
                               meshColor=[1, 0, 0, 1], meshScale=[1, 1, 1],
                               overrideMaterial=False)

    ok = _visual_object(visual(inside), (package.root,))
    assert ok["geometries"][0]["type"] == "_meshfile_geometry"
    for path in (outside, link, liar):
        obj = _visual_object(visual(path), (package.root,))
        assert obj["geometries"][0]["type"] == "BoxGeometry", path


def test_a_mesh_over_the_size_cap_is_drawn_as_a_box(package, caplog):
    from pvfc.viz.animation import MAX_RESOURCE_BYTES, _visual_object

    big = package.meshes / "big.stl"
    with big.open("wb") as fh:  # sparse: the cap is checked on the size before any read
        fh.write(b"solid big\n")
        fh.truncate(MAX_RESOURCE_BYTES + 1)
    gobj = SimpleNamespace(meshPath=str(big), name="v", geometry=None, meshColor=[1, 0, 0, 1],
                           meshScale=[1, 1, 1], overrideMaterial=False)
    with caplog.at_level(logging.WARNING):
        obj = _visual_object(gobj, (package.root,))
    assert obj["geometries"][0]["type"] == "BoxGeometry"
    assert f"larger than {MAX_RESOURCE_BYTES} bytes" in caplog.text


def test_a_loaded_robot_confines_resources_to_its_urdf_and_package_folders():
    from pvfc.robot import load_robot
    from pvfc.viz.animation import _resource_roots

    robot = load_robot("paper_2link")
    roots = _resource_roots(robot)
    assert roots[0] == robot.urdf_path.resolve().parent
    assert set(roots[1:]) == {p.resolve() for p in robot.package_dirs}


# --- 4. alias bombs and huge files ----------------------------------------------------------
def bomb(levels: int = 9) -> str:
    lines = ['l0: &l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, levels):
        lines.append(f"l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * 9) + "]")
    return "\n".join(lines) + "\n"


BOMB_KEYS = {
    "name": "name: *l8", "robot.q0": "robot: {name: paper_2link, q0: *l8}",
    "field.radius": "field: {type: paper_circle, radius: *l8}", "description": "description: *l8",
    "controller.Kv": "controller: {Kv: *l8}", "robot.task": "robot: {name: paper_2link, task: *l8}",
}


@pytest.mark.parametrize("key", sorted(BOMB_KEYS))
def test_an_alias_bomb_is_refused_at_once(tmp_path, capsys, key):
    text = "x-bomb:\n" + textwrap.indent(bomb(), "  ") + BOMB_KEYS[key] + "\n"
    if not key.startswith("robot"):
        text += "robot: {name: paper_2link}\n"
    if not key.startswith("field"):
        text += "field: {type: paper_circle}\n"
    s = write(tmp_path, text.replace("x-bomb:\n", "").replace("  l", "l"))
    assert len(s.read_bytes()) < 2000
    err = refused(capsys, tmp_path, ["run", str(s), "--out", str(tmp_path / "o")],
                  "expands to more than")
    assert len(err) < 400


def test_an_alias_bomb_is_refused_within_the_subprocess_time_limit(tmp_path):
    s = write(tmp_path, bomb() + "name: *l8\nrobot: {name: paper_2link}\n"
              "field: {type: paper_circle}\n")
    before = tree(tmp_path)
    proc = subprocess.run([PY, "-m", "pvfc", "run", str(s), "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=60, env=ENV, cwd=tmp_path)
    assert proc.returncode == 2 and one_line(proc.stderr), proc.stderr
    assert "expands to more than" in proc.stderr
    assert tree(tmp_path) == before


@pytest.mark.parametrize("text,expected", [
    ("a: &a [*a]\n", "contains itself"),
    ("robot: {name: paper_2link, q0: " + "[" * 100 + "]" * 100 + "}\n", "nested deeper"),
    ("sensor: {seed: " + "9" * 5000 + "}\n", "cannot be read"),
    ("".join(f"k{i}: &a{i} 1\n" for i in range(200)) + "".join(f"j{i}: *a{i}\n"
                                                                for i in range(200)),
     "more than 100 YAML aliases"),
    ("robot: !!python/object/apply:os.system ['true']\n", "malformed YAML"),
])
def test_hostile_yaml_constructs_are_refused(tmp_path, capsys, text, expected):
    s = write(tmp_path, text)
    refused(capsys, tmp_path, ["validate", str(s)], expected)


def test_a_scenario_over_the_size_cap_is_refused_without_reading_it_all(tmp_path, capsys):
    from pvfc._limits import MAX_SCENARIO_BYTES

    s = tmp_path / "big.yaml"
    s.write_bytes(GOOD.encode() + b"#" * MAX_SCENARIO_BYTES)
    refused(capsys, tmp_path, ["run", str(s), "--out", str(tmp_path / "o")], "larger than")


def test_long_values_are_cut_in_messages(tmp_path, capsys):
    s = write(tmp_path, GOOD.replace("q0: [0.5, 1.2]", "q0: " + json.dumps(["x" * 500] * 40)))
    err = refused(capsys, tmp_path, ["validate", str(s)], "characters)")
    assert len(err) < 500


# --- 5. bounded work ------------------------------------------------------------------------
@pytest.mark.parametrize("override,expected", [
    ("simulation.substeps=1.0e+12", "plant steps"),
    ("plant.friction_coulomb=1e300", "friction is unphysically large"),
    ("plant.friction_viscous=1e300", "friction is unphysically large"),
    ("simulation.duration=1.0e+6 --set output.log_every=10000000", "plant steps"),
    ("simulation.duration=1.0e+6", "raise output.log_every"),
])
def test_unbounded_work_is_refused_before_the_run(tmp_path, capsys, override, expected):
    sets = [a for item in override.split(" --set ") for a in ("--set", item)]
    refused(capsys, tmp_path, ["run", "--out", str(tmp_path / "o"), *QUICK, *sets,
                               "--set", "simulation.check_reach=false"], expected)


# --- 6. no traceback: bad files and output locations ----------------------------------------
@pytest.mark.parametrize("data,expected", [
    (GOOD.encode("utf-16"), "looks like UTF-16"),
    (b"name: caf\xe9\n" + GOOD.encode(), "not UTF-8 text"),
    (b"\xff\xfe\x00\x01\x80", "not UTF-8 text"),
    (b"robot: {name: \x00}\n", "malformed YAML"),
    (b"\x1b[31m: 1", "malformed YAML"),
    (b"- 1\n- 2\n", "must be a mapping"),
    (b"", "empty"),
])
def test_undecodable_scenario_files_are_exit_2(tmp_path, capsys, data, expected):
    s = tmp_path / "s.yaml"
    s.write_bytes(data)
    refused(capsys, tmp_path, ["run", str(s), "--out", str(tmp_path / "o")], expected)


@pytest.mark.parametrize("where", ["file", "devnull", "scenario", "proc", "under_file", "empty",
                                   "dir_named_summary"])
def test_an_unusable_output_location_is_exit_2_before_the_run(tmp_path, capsys, monkeypatch,
                                                              where):
    s = write(tmp_path, GOOD)
    (tmp_path / "afile").write_text("x")
    (tmp_path / "o2" / "summary.json").mkdir(parents=True)
    out = {"file": str(tmp_path / "afile"), "devnull": os.devnull, "scenario": str(s),
           "proc": "/proc/pvfc-out", "under_file": str(tmp_path / "afile" / "o"), "empty": "",
           "dir_named_summary": str(tmp_path / "o2")}[where]
    ran = []
    monkeypatch.setattr(runner, "simulate_setup", lambda *a, **k: ran.append(1))
    refused(capsys, tmp_path, ["run", str(s), "--out", out], "--out")
    assert not ran  # refused before the simulation


def test_a_read_only_output_disk_is_exit_2_before_the_run(tmp_path, capsys, monkeypatch):
    import pvfc._outdir as outdir

    def erofs(*args, **kwargs):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    monkeypatch.setattr(outdir.tempfile, "mkdtemp", erofs)
    refused(capsys, tmp_path, ["run", "--out", str(tmp_path / "o"), *QUICK],
            "Read-only file system")


def _first_run(capsys, out):
    code, _, err = cli(capsys, "run", "--out", str(out), "--quiet", *QUICK)
    assert code == RAN, err
    return tree(out)


@pytest.mark.parametrize("target", ["timeseries", "summary"])
def test_a_full_disk_while_writing_is_exit_4_and_keeps_the_previous_run(tmp_path, capsys,
                                                                        monkeypatch, target):
    import pvfc._atomic as atomic

    out = tmp_path / "o"
    before = _first_run(capsys, out)

    def enospc(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    if target == "timeseries":
        monkeypatch.setattr(runner, "write_timeseries", enospc)
    else:
        monkeypatch.setattr(atomic.os, "fdopen", enospc)
    code, _, err = cli(capsys, "run", "--out", str(out), "--quiet", *QUICK,
                       "--set", "simulation.duration=0.08")
    assert code == 4 and one_line(err), err
    assert "No space left on device" in err and str(out) in err
    assert tree(out) == before  # the previous run, complete; no staging folder left


def test_a_file_size_limit_in_a_real_process_is_exit_4(tmp_path):
    """RLIMIT_FSIZE (SIGXFSZ ignored, so write() fails with EFBIG) while writing the CSV."""
    import resource

    out = tmp_path / "o"

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))

    proc = subprocess.run(
        [PY, "-m", "pvfc", "run", "--out", str(out), "--quiet", *QUICK,
         "--set", "simulation.duration=0.5"],
        capture_output=True, text=True, timeout=120, env=ENV, cwd=tmp_path, preexec_fn=limit)
    assert proc.returncode == 4 and one_line(proc.stderr), proc.stderr
    assert "File too large" in proc.stderr
    assert [p.name for p in out.iterdir()] == []  # nothing partial, no staging folder


@pytest.mark.parametrize("override,expected", [
    ("sensor.seed=-1", "sensor.seed"),
    ("simulation.method=NOPE", "simulation.method"),
    ("controller.Kv=true", "controller.Kv: must be a number"),
    ("controller.A=[true, 3]", "controller.A: must be a number"),
    ("simulation.control_period=0.1", "longer than duration"),
    ("name=[unclosed", "--set name: malformed YAML"),
    # issue 28: the armature (model and plant), the Coulomb friction and its compensation
    ("robot.armature=-0.1", "robot.armature: must be finite and >= 0"),
    ("robot.armature=.nan", "robot.armature"),
    ("robot.armature=[0.1, 0.2, 0.3]", "armature must have shape (2,)"),
    ("robot.armature=[0.1, x]", "robot.armature"),
    ("robot.friction_coulomb=[-1, 0]", "robot.friction_coulomb: must be finite and >= 0"),
    ("plant.armature=[1e-3, -1e-3]", "plant.armature: must be finite and >= 0"),
    ("plant.armature=[0.1, 0.2, 0.3]", "plant.armature: needs 1 or 2 values"),
    ("plant.mismatch.armature=-0.5", "plant.mismatch.armature"),
    ("controller.coulomb=[0.1, -0.1]", "controller.coulomb must be finite and >= 0"),
    ("controller.coulomb_smoothing=0", "controller.coulomb_smoothing"),
])
def test_bad_values_that_ran_before_are_exit_2(tmp_path, capsys, override, expected):
    refused(capsys, tmp_path, ["run", "--out", str(tmp_path / "o"), *QUICK, "--set", override],
            expected)


def test_control_period_longer_than_duration_is_refused_in_continuous_mode_too(tmp_path,
                                                                               capsys):
    refused(capsys, tmp_path, ["run", "--out", str(tmp_path / "o"), *NO_FILES, "--set",
                               "simulation.mode=continuous", "--set", "simulation.duration=0.01",
                               "--set", "simulation.control_period=0.02"],
            "longer than duration")


def test_grid_and_set_reject_the_same_malformed_text(capsys):
    from pvfc.config import apply_overrides
    from pvfc.exceptions import ConfigError, SweepError
    from pvfc.sweep import parse_grid

    with pytest.raises(ConfigError, match="malformed YAML"):
        apply_overrides({}, ["name=[unclosed"])
    with pytest.raises(SweepError, match="not valid YAML"):
        parse_grid(["name=[unclosed"])


# --- 6. models: the URDF reader and the controllable-model check ----------------------------
def _urdf(tmp_path: Path, old: str, new: str) -> Path:
    from pvfc._resources import data_dir

    text = (data_dir("robots") / "paper_2link.urdf").read_text()
    assert old in text
    p = tmp_path / "arm.urdf"
    p.write_text(text.replace(old, new, 1))
    return p


LINK2_MASS = '<mass value="2.0458"/>'
LINK2_INERTIA = '<inertia ixx="0.0116" ixy="0" ixz="0" iyy="0.0116" iyz="0" izz="0.000116"/>'


@pytest.mark.parametrize("old,new,expected", [
    (LINK2_MASS, '<mass value="nan"/>', "<mass value> is 'nan'"),
    (LINK2_MASS, '<mass value="2.0 kg"/>', "<mass value> is '2.0 kg'"),
    (LINK2_MASS, '<mass value="inf"/>', "<mass value> is 'inf'"),
    (LINK2_MASS, '<mass/>', "<mass value> is None"),
    (LINK2_MASS, '', "has no <mass"),
    (LINK2_MASS, '<mass value="-2"/>', "a mass is >= 0"),
    (LINK2_INERTIA, '', "has no <inertia"),
    (LINK2_INERTIA, LINK2_INERTIA.replace('iyy="0.0116"', 'iyy="1e"'), "<inertia iyy>"),
    (LINK2_INERTIA, LINK2_INERTIA.replace(' izz="0.000116"', ''), "<inertia izz>"),
    ('<origin xyz="0 0 -0.0229" rpy="0 0 0"/>', '<origin xyz="0 nan -0.0229"/>', "<origin xyz>"),
    (LINK2_MASS, '<mass value="0"/>', "mass 0 kg (must be finite and > 0)"),
    (LINK2_INERTIA, LINK2_INERTIA.replace('ixx="0.0116"', 'ixx="-0.0116"'), "inertia"),
    (LINK2_INERTIA, LINK2_INERTIA.replace('izz="0.000116"', 'izz="0.5"'), "triangle"),
])
def test_an_invalid_inertial_is_refused_at_load(tmp_path, capsys, old, new, expected):
    urdf = _urdf(tmp_path, old, new)
    s = write(tmp_path, GOOD.replace("name: paper_2link", f"urdf: {urdf}, ee_frame: tip"))
    err = refused(capsys, tmp_path, ["run", str(s), "--out", str(tmp_path / "o")], expected)
    assert "link2" in err or "joint2" in err


def test_a_massless_fixed_frame_is_fine(tmp_path, capsys):
    """The tip link has no <inertial>; an explicit zero-mass inertial on it is fine too."""
    urdf = _urdf(tmp_path, '<link name="tip">',
                 '<link name="tip"><inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" '
                 'iyy="0" iyz="0" izz="0"/></inertial>')
    s = write(tmp_path, GOOD.replace("name: paper_2link", f"urdf: {urdf}, ee_frame: tip"))
    code, out, err = cli(capsys, "validate", str(s))
    assert code == 0 and "ok" in out, err


def test_a_massless_moving_link_is_refused(tmp_path, capsys):
    import re

    from pvfc._resources import data_dir

    text = (data_dir("robots") / "paper_2link.urdf").read_text()
    text = re.sub(r'(<link name="link2">)\s*<inertial>.*?</inertial>', r"\1", text, flags=re.S)
    (tmp_path / "arm.urdf").write_text(text)
    s = write(tmp_path, GOOD.replace("name: paper_2link",
                                     f"urdf: {tmp_path / 'arm.urdf'}, ee_frame: tip"))
    refused(capsys, tmp_path, ["run", str(s), "--out", str(tmp_path / "o")], "joint2")


# --- 7. wrong results reported as success ---------------------------------------------------
def test_a_field_calling_sys_exit_is_a_stopped_run_not_success(tmp_path, capsys, monkeypatch):
    mod = tmp_path / "exiting_field.py"
    mod.write_text(textwrap.dedent("""
        import sys
        from pvfc.fields.examples import vortex
        calls = [0]
        def v(y, **kw):
            calls[0] += 1
            if calls[0] > 20:
                sys.exit(0)
            return vortex(y, **kw)
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    s = write(tmp_path, """
        robot: {name: paper_2link, q0: [0.22, 2.03]}
        field:
          type: python
          target: exiting_field:v
          jacobian: pvfc.fields.examples:vortex_jacobian
          distance: pvfc.fields.examples:vortex_distance
          dim: 2
          params: {center: [0.26, 0.0], radius: 0.07, speed: 0.2, gain: 2.0}
          size: 0.07
          nominal_speed: 0.2
          center: [0.26, 0.0]
        simulation: {mode: sampled, duration: 0.1}
        output: {plots: false, animation: false}
    """)
    out = tmp_path / "o"
    code, _, err = cli(capsys, "run", str(s), "--out", str(out), "--quiet", "--allow-python")
    assert code == 1 and one_line(err, "pvfc: run diverged:"), err
    assert "SystemExit" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["diverged"] is True and "SystemExit" in summary["message"]


def test_sys_exit_elsewhere_in_the_run_is_exit_4(tmp_path, capsys, monkeypatch):
    def exits(*args, **kwargs):
        sys.exit(0)

    monkeypatch.setattr(runner, "simulate_setup", exits)
    refused(capsys, tmp_path, ["run", "--out", str(tmp_path / "o"), *QUICK], "sys.exit(0)",
            code=4)


def test_an_internal_error_is_exit_4_and_ctrl_c_is_130(tmp_path, capsys, monkeypatch):
    def bug(*args, **kwargs):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(runner, "simulate_setup", bug)
    err = refused(capsys, tmp_path, ["run", "--out", str(tmp_path / "o"), *QUICK],
                  "internal error during the run: ZeroDivisionError", code=4)
    assert "--debug" in err
    with pytest.raises(ZeroDivisionError):
        main(["--debug", "run", "--out", str(tmp_path / "o"), *QUICK])

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "simulate_setup", interrupt)
    capsys.readouterr()
    code, _, err = cli(capsys, "run", "--out", str(tmp_path / "o"), *QUICK)
    assert code == 130 and one_line(err, "pvfc: interrupted"), err


# --- 8. crash windows -----------------------------------------------------------------------
class Killed(BaseException):
    """Stands for SIGKILL: not an Exception, so nothing in pvfc handles it."""


POINTS = ["staged", "summary-removed", "stale-removed", "renamed:trajectory.csv", "done"]


@pytest.fixture(scope="module")
def old_run(tmp_path_factory):
    """A complete earlier run that wrote trajectory.npz (a file a re-run with CSV must delete)."""
    out = tmp_path_factory.mktemp("old") / "o"
    code = main(["run", "--out", str(out), "--quiet", *QUICK, "--set", "output.csv=false"])
    assert code == RAN
    return out


def consistent(out: Path, old: dict, new_csv: bytes | None = None) -> str:
    """'old' (the earlier run, complete), 'new' (complete) or 'incomplete' (no summary.json)."""
    if not (out / "summary.json").exists():
        return "incomplete"
    summary = json.loads((out / "summary.json").read_text())
    listed = set(summary["outputs"])
    assert all((out / n).is_file() for n in listed)
    if tree(out).get("summary.json") == old["summary.json"]:
        now = tree(out)
        assert all(now[n] == old[n] for n in listed)  # every listed file is the old run's
        return "old"
    assert (out / "trajectory.csv").read_bytes() == new_csv
    return "new"


@pytest.mark.parametrize("point", POINTS)
def test_a_kill_between_the_renames_leaves_a_consistent_folder(tmp_path, capsys, monkeypatch,
                                                               old_run, point):
    import pvfc._outdir as outdir

    out = tmp_path / "o"
    shutil.copytree(old_run, out)
    old = tree(out)

    def hook(where):
        if where == point:
            raise Killed(where)

    monkeypatch.setattr(runner, "_fault_hook", hook)
    real_rmtree = outdir.shutil.rmtree
    monkeypatch.setattr(outdir.shutil, "rmtree", lambda *a, **k: None)  # a kill cleans nothing
    with pytest.raises(Killed):
        main(["run", "--out", str(out), "--quiet", *QUICK, "--set", "simulation.duration=0.08"])
    stale = [p for p in out.iterdir() if p.name.startswith(".pvfc-staging-")]
    assert len(stale) == 1
    new_csv = stale[0] / "trajectory.csv"  # the new run's, still staged or renamed
    staged_csv = (new_csv if new_csv.exists() else out / "trajectory.csv").read_bytes()
    state = consistent(out, old, staged_csv)
    assert state == {"staged": "old", "done": "new"}.get(point, "incomplete")
    # the next run removes the staging folder nobody owns and leaves a complete folder
    monkeypatch.setattr(runner, "_fault_hook", None)
    monkeypatch.setattr(outdir.shutil, "rmtree", real_rmtree)
    code, _, err = cli(capsys, "run", "--out", str(out), "--quiet", *QUICK)
    assert code == RAN, err
    names = {p.name for p in out.iterdir()}
    assert not any(n.startswith(".pvfc") for n in names)
    assert set(json.loads((out / "summary.json").read_text())["outputs"]) <= names


def test_a_staging_folder_of_a_live_run_is_left_alone(tmp_path):
    import fcntl

    from pvfc._outdir import STAGING_PREFIX, clean_stale_staging

    live, dead = tmp_path / f"{STAGING_PREFIX}live", tmp_path / f"{STAGING_PREFIX}dead"
    live.mkdir()
    dead.mkdir()
    (dead / "x").write_text("left by a killed run")
    (tmp_path / "keep").mkdir()
    fd = os.open(live, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        assert clean_stale_staging(tmp_path) == [dead]
        assert live.is_dir() and (tmp_path / "keep").is_dir() and not dead.exists()
    finally:
        os.close(fd)


def test_a_real_sigkill_between_renames_then_a_clean_rerun(tmp_path, capsys, old_run):
    out = tmp_path / "o"
    shutil.copytree(old_run, out)
    code = textwrap.dedent(f"""
        import os, signal, sys
        import pvfc.runner as r
        from pvfc.cli import main
        def hook(point):
            if point == "renamed:trajectory.csv":
                os.kill(os.getpid(), signal.SIGKILL)
        r._fault_hook = hook
        sys.exit(main({["run", "--out", str(out), "--quiet", *QUICK]!r}))
    """)
    proc = subprocess.run([PY, "-c", code], capture_output=True, text=True, timeout=120,
                          env=ENV, cwd=tmp_path)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    names = {p.name for p in out.iterdir()}
    assert "summary.json" not in names  # visibly incomplete
    assert any(n.startswith(".pvfc-staging-") for n in names)
    code, _, err = cli(capsys, "run", "--out", str(out), "--quiet", *QUICK)
    assert code == RAN, err
    assert not any(p.name.startswith(".pvfc") for p in out.iterdir())


# --- 9. noise -------------------------------------------------------------------------------
def test_no_numpy_warnings_before_a_one_line_error(tmp_path, capsys):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code, _, err = cli(capsys, "run", "--out", str(tmp_path / "o"), *QUICK,
                           "--set", "plant.friction_coulomb=1e308",
                           "--set", "plant.friction_viscous=1e308")
    assert code == 2 and one_line(err), err
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)]


def test_stderr_without_a_terminal_has_no_progress_bar(tmp_path):
    """A continuous-mode divergence: the one stderr line is the message, not glued to a bar."""
    out = tmp_path / "o"
    proc = subprocess.run(
        [PY, "-m", "pvfc", "run", "--out", str(out), *NO_FILES, "--set",
         "simulation.mode=continuous", "--set", "simulation.duration=0.3", "--set",
         "simulation.max_joint_speed=0.01"],
        capture_output=True, text=True, timeout=120, env=ENV, cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    assert one_line(proc.stderr, "pvfc: run diverged:"), proc.stderr
    assert "\r" not in proc.stderr and "simulating" not in proc.stderr


def test_sweep_faults_are_one_line_and_leave_nothing(tmp_path, capsys, monkeypatch):
    import functools

    import pvfc.sweep.execution as execution

    grid = ["--grid", "controller.Kv=4,5"]
    # results.csv that is a folder: exit 2 before any cluster starts
    out = tmp_path / "sw"
    (out / "results.csv").mkdir(parents=True)
    refused(capsys, tmp_path, ["sweep", *grid, "--out", str(out), "--quiet"], "results.csv")
    assert logging.getLogger("distributed.nanny").level == logging.ERROR  # --quiet
    logging.getLogger("distributed.nanny").setLevel(logging.NOTSET)
    # a malformed or unreachable scheduler: exit 2, nothing created in --out
    monkeypatch.setattr(execution, "_connect",
                        functools.partial(execution._connect, timeout="1s"))
    for address in ("tcp://:notaport", "nope://x", "tcp://127.0.0.1:9"):
        refused(capsys, tmp_path, ["sweep", *grid, "--out", str(tmp_path / "new"),
                                   "--scheduler", address], "--scheduler")
    refused(capsys, tmp_path, ["sweep", *grid, "--out", ""], "--out ''")


def test_a_full_disk_during_a_sweep_is_exit_4(tmp_path, capsys, monkeypatch):
    import pvfc.sweep as sweep
    from pvfc.sweep.journal import _ResultsFile

    def enospc(self, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(_ResultsFile, "_write", enospc)
    out = tmp_path / "sw"
    code, _, err = cli(capsys, "sweep", "--grid", "controller.Kv=4,5", "--out", str(out),
                       "--quiet")
    assert code == 4 and one_line(err), err
    assert "No space left on device" in err
    assert sweep.read_results(out / "results.csv") == []  # no partial row


# --- the suite's own guard: the repository tree is unchanged after the tests ----------------
def test_the_tree_check_sees_hidden_and_ignored_files_but_not_caches(tmp_path):
    from conftest import tree_changes, tree_snapshot

    (tmp_path / "kept.txt").write_text("x")
    before = tree_snapshot(tmp_path)
    (tmp_path / ".hypothesis" / "examples").mkdir(parents=True)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "summary.json").write_text("{}")
    (tmp_path / "__pycache__").mkdir()
    (tmp_path / "__pycache__" / "m.pyc").write_bytes(b"")
    (tmp_path / ".venv-ci").mkdir()
    (tmp_path / "kept.txt").write_text("changed")
    changes = tree_changes(before, tree_snapshot(tmp_path))
    assert changes == ["+ .hypothesis", "+ .hypothesis/examples", "~ kept.txt", "+ out",
                       "+ out/summary.json"]


# --- files a user hands pvfc in later features: size caps, no pickles -----------------------
def test_numpy_files_are_read_without_pickles_and_with_a_size_cap(tmp_path):
    import numpy as np

    from pvfc._limits import load_npz
    from pvfc.exceptions import ConfigError

    good = tmp_path / "demo.npz"
    np.savez(good, t=np.arange(3.0), y=np.ones((3, 2)))
    data = load_npz(good, 1 << 20, "demonstration")
    assert data["y"].shape == (3, 2) and data["t"][-1] == 2.0
    pickled = tmp_path / "evil.npy"
    np.save(pickled, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(ConfigError, match="without pickles"):
        load_npz(pickled, 1 << 20, "demonstration")
    with pytest.raises(ConfigError, match="at most 100 bytes"):
        load_npz(good, 100, "demonstration")
    (tmp_path / "junk.npz").write_bytes(b"not numpy")
    with pytest.raises(ConfigError, match="not a NumPy file"):
        load_npz(tmp_path / "junk.npz", 1 << 20, "demonstration")


def test_a_urdf_over_the_size_cap_is_refused(tmp_path, capsys, monkeypatch):
    import pvfc.robot.urdf as urdf_mod

    urdf = _urdf(tmp_path, "<robot ", "<!-- padding -->\n<robot ")
    monkeypatch.setattr(urdf_mod, "MAX_URDF_BYTES", 1000)
    s = write(tmp_path, GOOD.replace("name: paper_2link", f"urdf: {urdf}, ee_frame: tip"))
    refused(capsys, tmp_path, ["validate", str(s)], "more than the 1000 pvfc reads")


# --- issue 28: the dynamics file (robot.dynamics) --------------------------------------------
_DYN_OK = """\
format: pvfc-dynamics-1
joints:
  joint1: {armature: {value: 0.01, std_error: 0.001}, viscous: 0.27, coulomb: 0.1}
  joint2: {armature: 0.0, viscous: 0.17, coulomb: {value: 0.05}}
"""


@pytest.mark.parametrize("text,expected", [
    (_DYN_OK.replace("pvfc-dynamics-1", "pvfc-dynamics-9"), "this pvfc reads 'pvfc-dynamics-1'"),
    (_DYN_OK.replace("joint2:", "joint9:"), "joints.'joint9': not a joint of"),
    (_DYN_OK.replace("  joint2: {armature: 0.0, viscous: 0.17, coulomb: {value: 0.05}}\n", ""),
     "joint2 missing"),
    (_DYN_OK.replace("viscous: 0.27", "viscous: -0.27"), "joints.joint1.viscous = -0.27"),
    (_DYN_OK.replace("viscous: 0.27", "viscous: .nan"), "joints.joint1.viscous: must be finite"),
    (_DYN_OK.replace("viscous: 0.27", "viscous: [1, 2]"), "joints.joint1.viscous: must be a num"),
    (_DYN_OK.replace("viscous: 0.27", "viscous: true"), "joints.joint1.viscous: must be a num"),
    (_DYN_OK.replace("viscous: 0.27, ", ""), "joints.joint1.viscous: missing"),
    (_DYN_OK.replace("coulomb: 0.1", "coulomb: 0.1, stiction: 2"), "'stiction': unknown key"),
    (_DYN_OK.replace("{value: 0.05}", "{val: 0.05}"), "needs a 'value'"),
    (_DYN_OK + "links: {link9: {m: 1.0}}\n", "links.'link9': not a moving link"),
    (_DYN_OK + "links: {link2: {m: 0.0}}\n", "links.link2.m = 0 kg"),
    (_DYN_OK + "links: {link2: {Ixx: -5.0}}\n", "has no controllable model"),
    (_DYN_OK + "coulomb_smoothing: -1\n", "coulomb_smoothing = -1 rad/s"),
    ("- 1\n- 2\n", "a dynamics file is a mapping"),
    ("format: [unclosed\n", "malformed YAML"),
    ("a: &a [*a]\n", "contains itself"),
])
def test_a_bad_dynamics_file_is_exit_2(tmp_path, capsys, text, expected):
    dyn = tmp_path / "dynamics.yaml"
    dyn.write_text(text)
    s = write(tmp_path, GOOD)
    refused(capsys, tmp_path, ["validate", str(s), "--set", f"robot.dynamics={dyn}"], expected)


def test_a_dynamics_file_over_the_cap_or_missing_is_exit_2(tmp_path, capsys):
    from pvfc.identify.dynfile import MAX_BYTES

    dyn = tmp_path / "dynamics.yaml"
    dyn.write_bytes(_DYN_OK.encode() + b"#" * MAX_BYTES)
    s = write(tmp_path, GOOD)
    refused(capsys, tmp_path, ["validate", str(s), "--set", f"robot.dynamics={dyn}"],
            "larger than")
    refused(capsys, tmp_path, ["validate", str(s), "--set",
                               f"robot.dynamics={tmp_path / 'nope.yaml'}"], "is not a file")


def test_a_good_dynamics_file_is_read_relative_to_the_scenario(tmp_path, capsys):
    (tmp_path / "dyn.yaml").write_text(_DYN_OK)
    s = write(tmp_path, GOOD.replace("q0: [0.5, 1.2]}", "q0: [0.5, 1.2], dynamics: dyn.yaml}"))
    code, _, err = cli(capsys, "validate", str(s))
    assert code == 0, err
    from pvfc.config import load_scenario
    from pvfc.runner import build

    setup = build(load_scenario(s))
    assert list(setup.robot.armature) == [0.01, 0.0]
    assert list(setup.robot.F_c) == [0.1, 0.05]
    assert list(setup.plant.robot.armature) == [0.0, 0.0]  # the plant stays the URDF's


@pytest.mark.parametrize("args,expected", [
    (["--duration", "0"], "--duration"),
    (["--duration", "1e9"], "--duration"),
    (["--set", "plant.armature=[1, 2, 3]"], "plant.armature: needs 1 or 2 values"),
])
def test_bad_identify_input_is_exit_2_and_writes_nothing(tmp_path, capsys, args, expected):
    s = write(tmp_path, GOOD)
    refused(capsys, tmp_path, ["identify", str(s), "--out", str(tmp_path / "o"), *args],
            expected)
