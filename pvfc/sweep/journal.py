r"""The sweep's journal: ``results.csv`` written one fsync'ed line per cell, read back typed.

The file is CSV in the standard module's ``excel`` dialect with ``\n`` line ends
(:class:`_Dialect`): :mod:`csv` does all quoting and splitting; this module turns values into
field texts and back (numbers, JSON lists and mappings, grid values as YAML scalars) and keeps
every row on one line, so a crash mid-write leaves at most a trailing line without its newline,
which the reader drops. Resuming reads the file (:func:`read_results`), reopens it for appending
under a folder lock (:class:`_ResultsFile`) and checks ``sweep.json`` (:func:`_check_manifest`).
"""

from __future__ import annotations

import csv
import fcntl
import io
import json
import logging
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from pvfc._atomic import atomic_open
from pvfc._limits import short
from pvfc.exceptions import SweepError
from pvfc.sweep.columns import (
    ADDED_COLUMNS,
    FIXED_COLUMNS,
    LIST_METRICS,
    LOCK_FILE,
    MANIFEST_FILE,
    RESULTS_FILE,
    SCALAR_METRICS,
    TAIL_COLUMNS,
)
from pvfc.sweep.grid import format_value, parse_value

log = logging.getLogger(__name__)

_INT_COLUMNS = {"cell", "combo", "sample", "seed"}
_FLOAT_COLUMNS = {"cell_time", "cpu_time", *SCALAR_METRICS}
_JSON_COLUMNS = {"overrides", "q0", *LIST_METRICS}


class _Dialect(csv.excel):
    r"""The CSV of ``results.csv``: Excel's (commas, minimal quoting, ``"`` doubled), ``\n``."""

    lineterminator = "\n"


def _format_cell(column: str, value: Any, grid_keys: set[str]) -> str:
    if column in grid_keys:
        return format_value(value)
    if value is None:
        return ""
    if column in _JSON_COLUMNS:
        return json.dumps(value, separators=(",", ":"), allow_nan=True)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return " ".join(str(value).split()) if isinstance(value, str) else str(value)


def _csv_line(fields_: Sequence[str]) -> str:
    """One CSV record as text, ending in its newline."""
    buf = io.StringIO()
    csv.writer(buf, _Dialect).writerow(fields_)
    return buf.getvalue()


def _encode_row(row: Mapping[str, Any], header: Sequence[str], grid_keys: set[str]) -> bytes:
    text = _csv_line([_format_cell(c, row.get(c), grid_keys) for c in header])
    if text.count("\n") != 1:  # _format_cell collapses whitespace; a newline here is a bug
        raise SweepError(f"row of cell {row.get('cell_id')} would span several lines")
    return text.encode()


def _decode_cell(column: str, text: str, grid_keys: set[str]) -> Any:
    if column in grid_keys:
        try:
            return parse_value(text)
        except SweepError:
            return text
    if text == "":
        return None
    try:
        if column in _INT_COLUMNS:
            return int(text)
        if column in _FLOAT_COLUMNS:
            return float(text)
        if column in _JSON_COLUMNS:
            return json.loads(text)
        if column in ("diverged", "converged", "passed"):
            return text == "true"
    except (ValueError, json.JSONDecodeError):
        return text
    return text


def _parse_line(line: str) -> list[str] | None:
    """The fields of one line of results.csv, or None for a line no pvfc run wrote.

    pvfc writes every row on one line (see the module docstring), so a line is parsed on its
    own: a corrupt line (a NUL byte, a field over the csv module's size limit, an unclosed
    quote) is not a row, and cannot swallow the lines after it.
    """
    if "\x00" in line or "\ufffd" in line:  # NUL, or bytes that are not UTF-8
        return None
    try:
        rows = list(csv.reader([line], _Dialect))
    except csv.Error:
        return None
    return rows[0] if len(rows) == 1 else None


def _read_raw(path: Path) -> tuple[list[str] | None, list[list[str]], int]:
    """Header, complete data lines and the byte length of the complete lines.

    Lines that are not CSV records (see :func:`_parse_line`) come back as empty lists (the
    readers drop them with a note, like lines with the wrong number of fields).

    Raises:
        SweepError: the header line itself is corrupt (the file is not a sweep's journal).
    """
    data = path.read_bytes() if path.exists() else b""
    end = data.rfind(b"\n") + 1  # a trailing line without newline is a crash mid-write
    lines = data[:end].decode(errors="replace").split("\n")[:-1]
    if not lines:
        return None, [], 0
    header = _parse_line(lines[0])
    if header is None or not header or header[0] != FIXED_COLUMNS[0]:
        raise SweepError(f"{path}: its first line is not the header of a pvfc sweep's "
                         f"results ({short(lines[0])}); move the file away or choose another "
                         "--out")
    return header, [_parse_line(line) or [] for line in lines[1:]], end


def read_results(path: str | Path, grid_keys: Iterable[str] | None = None) -> list[dict]:
    """Read a sweep's ``results.csv`` into typed rows, one per cell id (the last wins).

    A trailing line without its newline (a write cut by a crash) and lines with the wrong number
    of fields are dropped. Numbers become ``int``/``float``, JSON columns lists/mappings,
    ``diverged`` a bool, empty fields ``None``; grid-key columns are parsed as YAML scalars.

    Args:
        path: the CSV file (or the sweep folder holding it).
        grid_keys: the grid-key columns; by default the columns between ``overrides`` and
            ``q0``.
    """
    p = Path(path)
    if p.is_dir():
        p = p / RESULTS_FILE
    header, lines, _ = _read_raw(p)
    if header is None:
        return []
    keys = set(grid_keys) if grid_keys is not None else set(_grid_columns(header))
    by_id: dict[str, dict] = {}
    for fields_ in lines:
        if len(fields_) != len(header):
            log.warning("%s: dropping a malformed or corrupt line (%d fields, %d expected); "
                        "its cell runs again", p, len(fields_), len(header))
            continue
        row = {c: _decode_cell(c, t, keys) for c, t in zip(header, fields_, strict=True)}
        if row.get("cell_id"):
            by_id.pop(row["cell_id"], None)
            by_id[row["cell_id"]] = row
    return list(by_id.values())


def _grid_columns(header: Sequence[str]) -> list[str]:
    try:
        return list(header[header.index("overrides") + 1: header.index("q0")])
    except ValueError:
        return []


class _ResultsFile:
    """``results.csv`` opened for appending one fsync'ed line per row, under an flock."""

    def __init__(self, out: Path, grid_keys: Sequence[str]) -> None:
        self.path = out / RESULTS_FILE
        self.grid_keys = set(grid_keys)
        self._lock_fd = os.open(out / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._lock_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(self._lock_fd)
            raise SweepError(f"{out}: another sweep is writing to this folder; wait for it or "
                             "choose another --out") from None
        self._fd = -1
        try:
            self._open(list(grid_keys))
        except BaseException:
            self.close()
            raise

    def _open(self, grid_keys: list[str]) -> None:
        wanted = [*FIXED_COLUMNS, *grid_keys, *TAIL_COLUMNS]
        header, lines, end = _read_raw(self.path)
        if header is not None and not lines and header != wanted:
            header, end = None, 0  # a header without rows: start the file afresh
        if header is not None and header != wanted:
            old = set(header) < set(wanted) and set(wanted) - set(header) <= ADDED_COLUMNS
            if set(header) != set(wanted) and not old:
                had = _grid_columns(header)
                if sorted(had) == sorted(grid_keys):  # same keys: other columns differ
                    odd = sorted(set(header) ^ set(wanted))
                    raise SweepError(
                        f"{self.path}: its header has other columns than pvfc writes "
                        f"({short(', '.join(odd))}); move the file away or choose another "
                        "--out")
                raise SweepError(
                    f"{self.path}: holds a sweep over the grid keys "
                    f"{', '.join(had) or '(none)'}, not "
                    f"{', '.join(grid_keys) or '(none)'}; use the same keys or another --out")
            wanted = header  # same keys, other order: keep the file's columns
        self.header = wanted
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        if os.fstat(self._fd).st_size != end:  # drop a partial last line (crash mid-write)
            os.ftruncate(self._fd, end)
        if header is None:
            os.ftruncate(self._fd, 0)
            self._write(_csv_line(self.header).encode())

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
        os.fsync(self._fd)

    def append(self, row: Mapping[str, Any]) -> None:
        """Append one row as one line and fsync it."""
        self._write(_encode_row(row, self.header, self.grid_keys))

    def close_file(self) -> None:
        """Close the file (the folder stays locked)."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def close(self) -> None:
        """Close the file and release the folder's lock."""
        self.close_file()
        if self._lock_fd >= 0:
            fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
            os.close(self._lock_fd)
            self._lock_fd = -1


def _compact(path: Path) -> None:
    """Rewrite results.csv atomically when it holds duplicate ids or malformed lines."""
    header, lines, _ = _read_raw(path)
    if header is None:
        return
    good = [f for f in lines if len(f) == len(header) and f[0]]
    ids = [f[0] for f in good]
    if len(good) == len(lines) and len(set(ids)) == len(ids):
        return
    last = {cid: i for i, cid in enumerate(ids)}
    keep = [f for i, f in enumerate(good) if last[f[0]] == i]
    with atomic_open(path, newline="", fsync=True) as fh:
        w = csv.writer(fh, _Dialect)
        w.writerow(header)
        w.writerows(keep)


def _atomic_json(path: Path, data: Mapping[str, Any]) -> None:
    with atomic_open(path) as fh:
        json.dump(data, fh, indent=2)
        fh.write("\n")


def _check_manifest(out: Path, manifest: dict[str, Any], resuming: bool) -> None:
    path = out / MANIFEST_FILE
    if resuming and path.exists():
        try:
            old = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            old = {}
        fp = old.get("base_fingerprint")
        if fp is not None and fp != manifest["base_fingerprint"]:
            raise SweepError(
                f"{out}: holds a sweep of another base scenario (file content or --set "
                f"overrides differ from {old.get('scenario') or 'the paper example'} with "
                f"{old.get('base_overrides')}); choose another --out or delete {path.parent}")
    _atomic_json(path, manifest)
