"""Atomic file writes: a temporary file in the target's folder, then one ``os.replace``.

A reader never sees a half-written file: either the old one (or none) or the complete new one.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any


@contextlib.contextmanager
def atomic_open(
    path: str | os.PathLike[str], mode: str = "w", *, newline: str | None = None,
    fsync: bool = False,
) -> Iterator[IO[Any]]:
    """Open ``path`` for writing so that it appears only complete.

    Args:
        path: the final file.
        mode: ``"w"`` (text) or ``"wb"`` (binary).
        newline: passed to ``open`` for text mode.
        fsync: flush the data to disk before the rename (for files that must survive a crash).

    Yields:
        The open temporary file; on normal exit it is renamed to ``path`` (mode 0644), on an
        exception it is removed and ``path`` is left as it was.
    """
    target = Path(path)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, newline=newline) as fh:
            yield fh
            if fsync:
                fh.flush()
                os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; outputs are ordinary shared files
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
