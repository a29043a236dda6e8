"""Ctrl-C and SIGTERM, handled alike by the CLI (exit 130 and 143; docs/CONTRACTS.md).

:func:`handled` installs handlers for SIGINT and SIGTERM that raise :class:`Interrupted`, a
:class:`KeyboardInterrupt` subclass carrying the signal's number: every place that keeps its data
on Ctrl-C (the simulation loops, the sweep closing its cluster) keeps it on SIGTERM too.
:func:`deferred` holds both signals back over a stretch that must finish (writing the outputs of
an interrupted run); the signal is recorded, and :func:`received` tells the command's exit code.
Handlers are installed only in the main thread (elsewhere both are no-ops).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

#: exit code per handled signal: 128 + the signal's number, the shell's convention
EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}
NAMES = {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated"}

_state: dict[str, object] = {"received": None, "defer": 0}


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived (``signum``).

    A :class:`KeyboardInterrupt`, so Ctrl-C's paths (keep what was computed, close the
    cluster) serve both.
    """

    def __init__(self, signum: int = signal.SIGINT) -> None:
        super().__init__(NAMES.get(signum, "interrupted"))
        self.signum = signum


def _handler(signum: int, frame) -> None:  # noqa: ARG001 - the signal module's signature
    _state["received"] = signum
    if not _state["defer"]:
        raise Interrupted(signum)


def received() -> int | None:
    """The last SIGINT/SIGTERM received under :func:`handled` (None: none)."""
    return _state["received"]  # type: ignore[return-value]


def exit_code(default: int = 130) -> int:
    """130 after SIGINT (Ctrl-C), 143 after SIGTERM; ``default`` when neither arrived."""
    sig = received()
    return EXIT_CODES.get(sig, default) if sig is not None else default


def name() -> str:
    """"interrupted" (SIGINT, or none) or "terminated" (SIGTERM), for the one stderr line."""
    sig = received()
    return NAMES.get(sig, "interrupted") if sig is not None else "interrupted"


@contextlib.contextmanager
def handled() -> Iterator[None]:
    """SIGINT and SIGTERM raise :class:`Interrupted` inside the block (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.getsignal(s) for s in EXIT_CODES}
    _state["received"], _state["defer"] = None, 0
    for s in EXIT_CODES:
        signal.signal(s, _handler)
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Inside the block a SIGINT/SIGTERM is recorded (:func:`received`), not raised."""
    _state["defer"] = int(_state["defer"]) + 1  # type: ignore[call-overload]
    try:
        yield
    finally:
        _state["defer"] = int(_state["defer"]) - 1  # type: ignore[call-overload]
