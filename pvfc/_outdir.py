"""The output folder of a run: checked before the run, staged writes, safe clean-up.

Rules (docs/security.md):

- the folder is checked *before* the simulation (:func:`check_output_dir`): an empty path, a
  path that is a file (``/dev/null``, the scenario itself), a folder pvfc cannot write in
  (read-only disk, ``/proc``) is bad input, exit 2, and nothing is created;
- outputs are written into a staging folder ``.pvfc-staging-*`` inside the output folder,
  locked (``flock`` on the folder) for the lifetime of the run that made it; a staging folder
  whose lock nobody holds was left by a killed run and is removed by the next run
  (:func:`clean_stale_staging`);
- an entry of ``outputs`` may be a folder (``rosbag``): it is staged whole and replaces the
  previous one as a unit (:func:`retire`); a folder of that name pvfc did not list is refused;
- pvfc deletes only the files that its own previous run's ``summary.json`` listed under
  ``outputs`` (``files`` in summaries before schema 2), and of those only the names a run can
  write (:func:`previous_outputs`): a user's own ``torques.png`` is never touched.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import stat
import tempfile
from collections.abc import Collection, Iterator
from pathlib import Path

from pvfc._limits import short
from pvfc.exceptions import ConfigError

STAGING_PREFIX = ".pvfc-staging-"
#: an empty file inside every folder entry pvfc writes (``rosbag/``): a run killed between its
#: renames leaves no summary listing the folder, and the next run still knows it as pvfc's
FOLDER_MARKER = ".pvfc-output"
#: largest summary.json read back to find the previous run's outputs [bytes]
MAX_SUMMARY_BYTES = 64 << 20


def check_output_file(path: str | os.PathLike[str], option: str = "--out") -> Path:
    """Check that ``path`` can become a new or replaced regular file, creating nothing.

    The rules of :func:`check_output_dir` for a single file (``pvfc learn --out``): the path is
    not empty, is not a folder and not a device or other special file (``/dev/null``); its
    folder exists and pvfc can create files in it (probed with an empty temporary folder).

    Raises:
        ConfigError: naming the option, the path and what is valid.
    """
    if str(path) == "":
        raise ConfigError(f"{option} '': an empty file name; give a file such as FIELD.npz")
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{option} {short(str(p))}: is a folder; give a file name inside it, "
                          "e.g. FOLDER/field.npz")
    if (p.exists() or p.is_symlink()) and not p.is_file():
        raise ConfigError(f"{option} {short(str(p))}: exists and is not a regular file; give "
                          "another file name")
    parent = p.absolute().parent
    if not parent.is_dir():
        raise ConfigError(f"{option} {short(str(p))}: the folder {short(str(parent))} does not "
                          "exist")
    try:
        os.rmdir(tempfile.mkdtemp(dir=parent, prefix=".pvfc-probe-"))
    except OSError as exc:
        raise ConfigError(f"{option} {short(str(p))}: cannot write in {short(str(parent))} "
                          f"({exc.strerror or exc})") from None
    return p


def check_output_dir(path: str | os.PathLike[str], names: Collection[str] = (),
                     option: str = "--out", folders: Collection[str] = ()) -> Path:
    """Check that ``path`` can receive a run's outputs, creating nothing; return it.

    The folder may not exist yet: then its nearest existing ancestor must be a folder pvfc can
    create folders in (tested by creating and removing an empty temporary folder, which also
    catches read-only disks whatever the permission bits say).

    Args:
        path: the output folder.
        names: file names the run may write: each must not exist as anything but a regular
            file or a symlink (a folder named ``summary.json`` would fail the final rename).
        option: the command-line option, for the message.
        folders: folder entries the run will write (e.g. ``rosbag``): each must be absent, or
            a folder (not a symlink) that the previous run's ``summary.json`` lists under
            ``outputs`` or that holds :data:`FOLDER_MARKER` (a folder pvfc did not write is
            never replaced).

    Raises:
        ConfigError: empty path, a path that exists and is not a folder, an ancestor that is a
            file, a folder that cannot be written.
    """
    if str(path) == "":
        raise ConfigError(f"{option} '': an empty output folder; give a folder, or leave "
                          f"{option} out for the default")
    p = Path(path)
    if p.exists() or p.is_symlink():
        if not p.is_dir():
            raise ConfigError(f"{option} {short(str(p))}: exists and is not a folder; give a "
                              "folder (it is created when missing)")
        probe = p
    else:
        probe = p.absolute().parent
        while not probe.exists() and probe != probe.parent:
            probe = probe.parent
        if not probe.is_dir():
            raise ConfigError(f"{option} {short(str(p))}: {probe} is not a folder")
    for name in names:
        q = p / name
        if q.exists() and not q.is_symlink() and not stat.S_ISREG(q.stat().st_mode):
            raise ConfigError(f"{option} {short(str(p))}: {name} there is not a regular file; "
                              "move it away or choose another folder")
    listed = set(previous_outputs(p, folders)) if folders and p.is_dir() else set()
    for name in folders:
        q = p / name
        if not (q.exists() or q.is_symlink()):
            continue
        if q.is_symlink() or not q.is_dir():
            raise ConfigError(f"{option} {short(str(p))}: {name} there is not a folder; move it "
                              "away or choose another folder")
        marker = q / FOLDER_MARKER
        if name not in listed and not (marker.is_file() and not marker.is_symlink()):
            raise ConfigError(f"{option} {short(str(p))}: {name}/ there was not written by pvfc "
                              "(the summary.json beside it does not list it); move it away or "
                              "choose another folder")
    try:
        os.rmdir(tempfile.mkdtemp(dir=probe, prefix=".pvfc-probe-"))
    except OSError as exc:
        raise ConfigError(f"{option} {short(str(p))}: cannot write in {probe} "
                          f"({exc.strerror or exc})") from None
    return p


def clean_stale_staging(out: Path) -> list[Path]:
    """Remove the staging folders in ``out`` that no live process holds; return them."""
    removed = []
    try:
        entries = list(out.iterdir())
    except OSError:
        return removed
    for d in entries:
        if not d.name.startswith(STAGING_PREFIX) or d.is_symlink() or not d.is_dir():
            continue
        try:
            fd = os.open(d, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:  # held: a run writing into this folder right now
            os.close(fd)
            continue
        try:
            shutil.rmtree(d, ignore_errors=True)
            removed.append(d)
        finally:
            os.close(fd)
    return removed


@contextlib.contextmanager
def staging(out: Path) -> Iterator[Path]:
    """Yield a new staging folder in ``out``, locked while it exists; removed on exit.

    Stale staging folders of killed runs are removed first.
    """
    clean_stale_staging(out)
    stage = Path(tempfile.mkdtemp(dir=out, prefix=STAGING_PREFIX))
    fd = os.open(stage, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        yield stage
    finally:
        shutil.rmtree(stage, ignore_errors=True)
        os.close(fd)


def previous_outputs(out: Path, allowed: Collection[str]) -> list[str]:
    """The files pvfc's previous run in ``out`` wrote, as listed by its ``summary.json``.

    Only plain names in ``allowed`` count; no readable summary means no file is known.
    """
    path = out / "summary.json"
    try:
        if not stat.S_ISREG(path.lstat().st_mode) or path.stat().st_size > MAX_SUMMARY_BYTES:
            return []
        data = json.loads(path.read_bytes())
    except (OSError, ValueError, RecursionError):
        return []
    if not isinstance(data, dict):
        return []
    names = data.get("outputs", data.get("files"))
    if not isinstance(names, list):
        return []
    return [n for n in names if isinstance(n, str) and n in allowed]


def retire(entry: Path, stage: Path) -> None:
    """Take a previous output ``entry`` out of the output folder.

    A file or a symlink is unlinked (a link is never followed); a folder is moved into
    ``stage``, which is removed with everything in it.
    """
    if entry.is_dir() and not entry.is_symlink():
        os.replace(entry, Path(tempfile.mkdtemp(dir=stage, prefix="old-")) / entry.name)
    else:
        entry.unlink(missing_ok=True)
