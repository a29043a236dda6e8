"""``results.csv`` is a user file: folders written by earlier versions read and resume unchanged.

The fixtures in ``tests/data/sweep_v1/`` were written by ``pvfc/sweep.py`` as it was before the
module became a package (commit b3802dd), with what that version's :func:`read_results` returned
beside them:

- ``sweep_results.csv``: a real sweep folder's file (paper example, ``QUICK`` below, grid
  ``controller.Kv=2.0,5.0`` x ``sensor.encoder_counts=4096,null``, one random initial state,
  seed 3), read back as ``sweep_results.expected.json``;
- ``codec_results.csv``: the rows of ``codec_rows.json`` appended through the writer (strings
  that look like YAML, quotes, commas, newlines, non-ASCII, NaN and infinities, booleans, lists,
  a repeated cell id), read back as ``codec_results.expected.json``.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from pvfc.sweep import read_results, run_sweep
from pvfc.sweep.journal import _ResultsFile

DATA = Path(__file__).resolve().parent / "data" / "sweep_v1"
QUICK = ["simulation.mode=sampled", "simulation.duration=0.2", "output.plots=false",
         "output.animation=false"]
GRID = {"controller.Kv": [2.0, 5.0], "sensor.encoder_counts": [4096, None]}


def _same(a, b) -> bool:
    """Equal rows, key order and types included (ints stay ints), NaN equal to NaN."""
    return json.dumps(a, ensure_ascii=False) == json.dumps(b, ensure_ascii=False)


def _expected(name: str) -> list[dict]:
    return json.loads((DATA / name).read_text(encoding="utf-8"))


def _mk(path: Path) -> Path:
    path.mkdir()
    return path


def _write(tmp_path: Path, header_keys: list[str], rows: list[dict]) -> bytes:
    f = _ResultsFile(tmp_path, header_keys)
    try:
        for row in rows:
            f.append(row)
    finally:
        f.close()
    return (tmp_path / "results.csv").read_bytes()


def test_results_written_by_the_first_version_read_back_identically():
    for csv_name, expected in (("sweep_results.csv", "sweep_results.expected.json"),
                               ("codec_results.csv", "codec_results.expected.json")):
        rows = read_results(DATA / csv_name)
        assert _same(rows, _expected(expected)), csv_name


#: columns added after the fixtures were written (issue 26): last in the header, empty in
#: the fixtures' rows
LATER_COLUMNS = ("passed", "verdict")


def _with_later_columns(data: bytes) -> bytes:
    lines = data.decode().split("\n")
    head = ",".join([lines[0], *LATER_COLUMNS])
    return "\n".join([head] + [ln + "," * len(LATER_COLUMNS) if ln else ln
                                for ln in lines[1:]]).encode()


def test_the_writer_writes_the_same_bytes(tmp_path):
    keys = ["estimator.type", "robot.q0", "x.flag", "sensor.encoder_counts", "controller.Kv"]
    rows = json.loads((DATA / "codec_rows.json").read_text(encoding="utf-8"))
    assert _write(_mk(tmp_path / "a"), keys, rows) == _with_later_columns(
        (DATA / "codec_results.csv").read_bytes())
    # the typed rows read back encode to the very same lines (plus the later, empty columns)
    old = (DATA / "sweep_results.csv").read_bytes()
    assert _write(_mk(tmp_path / "b"), list(GRID), read_results(DATA / "sweep_results.csv")) \
        == _with_later_columns(old)


def test_an_old_sweep_folder_resumes_without_running_anything(tmp_path):
    shutil.copy(DATA / "sweep_results.csv", tmp_path / "results.csv")
    before = (tmp_path / "results.csv").read_bytes()
    report = run_sweep(None, GRID, base_overrides=QUICK, samples=1, seed=3, out_dir=tmp_path)
    assert report.counts["total"] == 4 and report.counts["skipped"] == 4
    assert report.counts["ran"] == 0 and report.counts["ok"] == 4
    assert (tmp_path / "results.csv").read_bytes() == before
    assert _same(report.rows, _expected("sweep_results.expected.json"))
