"""A run's warnings: collected while the CLI works, written into ``summary.json`` (``warnings``).

``pvfc`` prints exactly one line when it refuses an input (exit 2), so the warnings logged on
the way there (a joint without an effort limit, a mesh not found, Pinocchio's own parser
messages) must not reach stderr first: the CLI collects every warning of the ``pvfc`` loggers
(:func:`collecting`), drops them on a refusal, and after a run lists them in ``summary.json``
and counts them in one stderr line. Used as a library (no collector active), pvfc logs as
usual.

:func:`captured_stderr` turns what C/C++ code (urdfdom inside Pinocchio) writes straight to the
process's stderr (file descriptor 2) into warnings.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import tempfile
from collections.abc import Iterator

__all__ = ["WarningCollector", "collecting", "collected", "captured_stderr", "MAX_WARNINGS"]

#: at most this many warnings are kept (a hostile URDF could log one per joint of thousands)
MAX_WARNINGS = 100
#: at most this many bytes of a C++ library's stderr are read
MAX_STDERR_BYTES = 20_000

_active: list[WarningCollector] = []


class WarningCollector(logging.Handler):
    """A logging handler that keeps each warning as one line (at most :data:`MAX_WARNINGS`)."""

    def __init__(self) -> None:
        super().__init__(level=logging.WARNING)
        self.records: list[str] = []
        self.dropped = 0

    def emit(self, record: logging.LogRecord) -> None:  # noqa: D102
        text = " ".join(record.getMessage().split())
        if text in self.records:
            return
        if len(self.records) < MAX_WARNINGS:
            self.records.append(text)
        else:
            self.dropped += 1


@contextlib.contextmanager
def collecting() -> Iterator[WarningCollector]:
    """Collect the ``pvfc`` loggers' warnings instead of printing them (the CLI's scope)."""
    col = WarningCollector()
    log = logging.getLogger("pvfc")
    old = log.propagate
    log.addHandler(col)
    log.propagate = False
    _active.append(col)
    try:
        yield col
    finally:
        _active.remove(col)
        log.removeHandler(col)
        log.propagate = old


def collected() -> list[str]:
    """The warnings collected so far in the active scope ([] when none is active)."""
    if not _active:
        return []
    col = _active[-1]
    return list(col.records) + ([f"... and {col.dropped} more"] if col.dropped else [])


@contextlib.contextmanager
def captured_stderr(logger: logging.Logger, prefix: str) -> Iterator[list[str]]:
    """Log what C/C++ code writes to file descriptor 2 inside the block, one warning a line.

    Yields the list the lines are put in (filled when the block ends), so that a caller
    raising an error can put the library's reason into its one line instead. Lines of a
    block that raised are not logged (the caller's error says it).
    """
    lines: list[str] = []
    fd = 2  # the process's stderr, whatever sys.stderr is (pytest replaces it)
    sys.stderr.flush()
    saved = os.dup(fd)
    failed = False
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), fd)
        try:
            yield lines
        except BaseException:
            failed = True
            raise
        finally:
            os.dup2(saved, fd)
            os.close(saved)
            tmp.seek(0)
            text = tmp.read(MAX_STDERR_BYTES).decode("utf-8", "replace")
            lines += dict.fromkeys(" ".join(x.split()) for x in text.splitlines() if x.strip())
            if not failed:
                for line in lines:
                    logger.warning("%s: %s", prefix, line)
