"""Hostile input for issue 30's new keys and entry points: ``output.rosbag`` (its folder in
the output folder, its values, its library, its size) and the Python API's ``overrides`` and
scenarios. Each case: the exit code or the typed error, one line, and the file system after.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

import pvfc
from pvfc.cli import main
from pvfc.exceptions import ConfigError

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def bag_run(tmp_path_factory):
    pytest.importorskip("rosbags")
    out = tmp_path_factory.mktemp("bag") / "o"
    result = pvfc.run(None, {"simulation.mode": "sampled", "simulation.duration": 0.05,
                             "output.plots": False, "output.animation": False,
                             "output.rosbag": True}, out=out)
    return result, out


@pytest.mark.parametrize("overrides,expected", [
    ({1: 2.0}, "overrides: 1 is not a dotted scenario key"),
    ({"": 2.0}, "is not a dotted scenario key"),
    ({"controller..Kv": 2.0}, "is not a dotted scenario key"),
    ({"controller.Kv.x": 2.0}, "overrides controller.Kv.x: 'Kv' is not a section"),
    ({"controler.Kv": 2.0}, "controler: unknown key; did you mean 'controller'?"),
    ({"controller.Kv": "fast"}, "controller.Kv"),
    ({"controller.Kv": object()}, "controller.Kv"),
    ("controller.Kv=5", "overrides: 'controller.Kv=5' is one string"),
    ([1, 2], "give a mapping of dotted keys to values"),
])
def test_bad_overrides_are_typed_errors(overrides, expected):
    with pytest.raises(ConfigError, match=None) as exc:
        pvfc.load_scenario(None, overrides)
    assert expected in str(exc.value)


def test_bad_scenarios_are_typed_errors(tmp_path):
    with pytest.raises(ConfigError, match="scenario file not found"):
        pvfc.run(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match="is not a scenario"):
        pvfc.load_scenario(42)
    with pytest.raises(ConfigError, match="robot: required key missing"):
        pvfc.load_scenario({"field": {"type": "circle"}})


def test_a_rosbag_folder_pvfc_did_not_write_is_refused_and_kept(tmp_path, capsys):
    out = tmp_path / "o"
    (out / "rosbag").mkdir(parents=True)
    (out / "rosbag" / "mine.db3").write_text("a user's own bag")
    args = ["run", "--out", str(out), "--set", "simulation.mode=sampled",
            "--set", "simulation.duration=0.05", "--set", "output.plots=false"]
    assert main([*args, "--set", "output.rosbag=true"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "rosbag/ there was not written by pvfc" in err[0]
    assert sorted(p.name for p in out.iterdir()) == ["rosbag"]  # nothing written
    assert main([*args, "--quiet"]) == 3  # without a bag the folder is left alone
    assert (out / "rosbag" / "mine.db3").read_text() == "a user's own bag"


def test_a_rosbag_entry_that_is_a_file_or_a_symlink_is_refused(tmp_path, capsys):
    target = tmp_path / "elsewhere"
    target.mkdir()
    (target / "keep").write_text("x")
    for kind in ("file", "symlink"):
        out = tmp_path / kind
        out.mkdir()
        if kind == "file":
            (out / "rosbag").write_text("not a folder")
        else:
            (out / "rosbag").symlink_to(target)
        code = main(["run", "--out", str(out), "--set", "output.rosbag=true",
                     "--set", "simulation.mode=sampled", "--set", "simulation.duration=0.05"])
        assert code == 2
        assert "rosbag there is not a folder" in capsys.readouterr().err
    assert (target / "keep").read_text() == "x"


def test_a_listed_rosbag_symlink_is_unlinked_never_followed(bag_run, tmp_path, capsys):
    """A crafted summary lists rosbag and rosbag is a symlink to a user's folder: a run
    without a bag removes the link, not the folder it points to."""
    _, first = bag_run
    out = tmp_path / "o"
    shutil.copytree(first, out)
    shutil.rmtree(out / "rosbag")
    target = tmp_path / "precious"
    target.mkdir()
    (target / "data").write_text("keep me")
    (out / "rosbag").symlink_to(target)
    assert main(["run", "--out", str(out), "--quiet", "--set", "simulation.mode=sampled",
                 "--set", "simulation.duration=0.05", "--set", "output.plots=false",
                 "--set", "output.animation=false"]) == 3
    assert not (out / "rosbag").is_symlink() and not (out / "rosbag").exists()
    assert (target / "data").read_text() == "keep me"


def test_without_rosbags_the_scenario_is_refused_before_the_run(tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "rosbags.rosbag2", None)  # import fails
    out = tmp_path / "o"
    assert main(["run", "--out", str(out), "--set", "output.rosbag=true",
                 "--set", "simulation.mode=sampled", "--set", "simulation.duration=0.05"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'pvfc[rosbag]'" in err[0]
    assert not out.exists()


@pytest.mark.parametrize("value,expected", [
    ("yes please", "output.rosbag: must be true or false"),
    ("[true]", "output.rosbag: Input should be a valid boolean"),
    ("{a: 1}", "output.rosbag: Input should be a valid boolean"),
])
def test_bad_rosbag_values_are_exit_2(capsys, value, expected):
    assert main(["validate", str(ROOT / "fields" / "circle.yaml"),
                 "--set", f"output.rosbag={value}"]) == 2
    assert expected in capsys.readouterr().err


def test_a_bag_too_large_is_refused_before_the_run(capsys, tmp_path):
    out = tmp_path / "o"
    assert main(["run", "--out", str(out), "--set", "output.rosbag=true",
                 "--set", "simulation.mode=sampled",
                 "--set", "simulation.duration=600"]) == 2
    err = capsys.readouterr().err
    assert "more than the 5e+06 pvfc writes into a bag; raise output.log_every" in err
    assert not out.exists()


class Killed(BaseException):
    """Stands for SIGKILL at a point of write_outputs (not an Exception: nothing handles it)."""


@pytest.mark.parametrize("point", ["staged", "summary-removed", "stale-removed",
                                   "renamed:rosbag", "renamed:trajectory.csv", "done"])
def test_a_kill_around_the_bag_rename_leaves_a_folder_the_next_run_completes(
        bag_run, tmp_path, capsys, monkeypatch, point):
    """A kill at any point of write_outputs (the staging folder left behind, as a kill leaves
    it): the folder holds the old complete run, the new one, or an incomplete set without
    summary.json; the next run with a bag replaces whatever bag is there (pvfc's marker)."""
    import pvfc._outdir as outdir
    import pvfc.runner as runner

    _, first = bag_run
    out = tmp_path / "o"
    shutil.copytree(first, out)
    old_meta = (out / "rosbag" / "metadata.yaml").read_bytes()

    def hook(where):
        if where == point:
            raise Killed(where)

    args = ["run", "--out", str(out), "--quiet", "--set", "simulation.mode=sampled",
            "--set", "output.plots=false", "--set", "output.animation=false",
            "--set", "output.rosbag=true"]
    monkeypatch.setattr(runner, "_fault_hook", hook)
    real_rmtree = outdir.shutil.rmtree
    monkeypatch.setattr(outdir.shutil, "rmtree", lambda *a, **k: None)  # a kill cleans nothing
    with pytest.raises(Killed):
        main([*args, "--set", "simulation.duration=0.08"])
    if (out / "summary.json").exists():
        listed = json.loads((out / "summary.json").read_text())["outputs"]
        assert "rosbag" in listed and (out / "rosbag" / "metadata.yaml").is_file()
        meta = (out / "rosbag" / "metadata.yaml").read_bytes()
        assert (meta == old_meta) == (point == "staged")  # old run complete, or the new one
    monkeypatch.setattr(runner, "_fault_hook", None)
    monkeypatch.setattr(outdir.shutil, "rmtree", real_rmtree)
    assert main([*args, "--set", "simulation.duration=0.06"]) == 3
    capsys.readouterr()
    names = {p.name for p in out.iterdir()}
    assert not any(n.startswith(".pvfc") for n in names)
    assert b"message_count: 549" in (out / "rosbag" / "metadata.yaml").read_bytes()  # 61 x 9
    assert set(json.loads((out / "summary.json").read_text())["outputs"]) <= names
