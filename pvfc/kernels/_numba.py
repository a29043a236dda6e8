"""The switch, the cache folder and the numba import of :mod:`pvfc.kernels` (a leaf module).

The kernel modules import these from here, the package re-exports them (no import circle
between the package and its kernel modules).
"""

from __future__ import annotations

import hashlib
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["COMPILE_ESTIMATE_S", "NO_JIT_ENV", "cache_dir", "decorators", "entry", "jit_enabled",
           "kernel_cache_dir", "numba_module", "set_compile_reporter", "sources_digest"]

#: environment variable that selects the NumPy reference path (no numba import at all)
NO_JIT_ENV = "PVFC_NO_JIT"

_configured: Any = None


def jit_enabled() -> bool:
    """True unless ``PVFC_NO_JIT`` is set to a non-empty value other than ``0``."""
    flag = os.environ.get(NO_JIT_ENV, "").strip()
    return flag in ("", "0")


def cache_dir() -> Path:
    """The folder of numba's on-disk cache for pvfc's kernels (see the module docstring)."""
    env = os.environ.get("NUMBA_CACHE_DIR")
    if env:
        return Path(env)
    if sys.prefix != sys.base_prefix and os.access(sys.prefix, os.W_OK):
        return Path(sys.prefix) / "var" / "cache" / "pvfc-numba"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "pvfc" / "numba"


def sources_digest() -> str:
    """A digest of the kernel modules' sources (``pvfc/kernels/*.py``), 12 hex digits.

    numba checks a cached function against its own file only: a kernel that calls (or inlines)
    one from another module would keep the old callee's code after that module changed (e.g.
    after an upgrade). The compiled code is therefore kept per version of all the sources.
    """
    h = hashlib.sha1()
    for path in sorted(Path(__file__).resolve().parent.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:12]


def kernel_cache_dir() -> Path:
    """Where numba keeps pvfc's compiled kernels: :func:`cache_dir` / ``src-<digest>``."""
    return cache_dir() / f"src-{sources_digest()}"


def numba_module() -> Any:
    """Import numba with its cache pointed at :func:`cache_dir` (once); return the module.

    Raises:
        RuntimeError: ``PVFC_NO_JIT`` is set (the caller should have taken the NumPy path).
    """
    global _configured
    if _configured is not None:
        return _configured
    if not jit_enabled():
        raise RuntimeError(f"{NO_JIT_ENV} is set: the compiled kernels are disabled")
    import numba

    # the cache locator reads numba.config.CACHE_DIR when a cached function is decorated;
    # under NUMBA_CACHE_DIR too, the kernels' code is kept per version of their sources
    numba.config.CACHE_DIR = str(kernel_cache_dir())
    _configured = numba
    return numba


def decorators() -> tuple[Any, Any]:
    """The kernels' two ``njit`` decorators: (kernel, inlined helper).

    Both cache to :func:`kernel_cache_dir` and use NumPy's error model (no division checks).
    Small helpers are inlined by numba itself: a call boundary would reference-count every
    array argument that crosses it.
    """
    nb = numba_module()
    return (nb.njit(cache=True, error_model="numpy"),
            nb.njit(cache=True, error_model="numpy", inline="always"))


#: what compiling every kernel of a sampled run takes on a fresh cache [s]: 15-27 s measured by
#: benchmarks/bench_coldstart.py on this project's 2-core machine (the step's kernels, then the
#: fused period's); the notice quotes it as "~N s"
COMPILE_ESTIMATE_S = 30


def _stderr_reporter(text: str, end: str) -> None:
    sys.stderr.write(text + end)
    sys.stderr.flush()


_reporter: Callable[[str, str], None] | None = _stderr_reporter
_compiled_here = 0  # kernels compiled (not loaded from the cache) by this process


def set_compile_reporter(reporter: Callable[[str, str], None] | None) -> None:
    """Where the first compile's notice goes: ``reporter(text, end)``; ``None`` silences it.

    The default writes to standard error. ``end`` is a newline, or empty for a line that the
    next call completes (the kernel's name before its compile, its time after).
    """
    global _reporter
    _reporter = reporter


def _cached(dispatcher: Any, sig: tuple[Any, ...]) -> bool:
    """True if ``dispatcher`` has the overload in memory or an index in numba's disk cache.

    A missing index means a compile of seconds; a present one a load in milliseconds (or, for
    a signature the index lacks, a compile this notice does not announce).
    """
    if sig in getattr(dispatcher, "overloads", {}):
        return True
    try:
        return Path(dispatcher._cache._cache_file._index_path).is_file()
    except AttributeError:  # another numba release: no notice rather than a wrong one
        return True


def entry(dispatcher: Any, *args: Any) -> Any:
    """The compiled overload of a kernel for the types of ``args``, called without dispatch.

    A numba dispatcher types every argument on every call (~60 ns per argument); the hot
    loops (:mod:`pvfc.kernels.step`, :mod:`pvfc.kernels.period`) call the overload's entry
    point instead. It does not check its arguments' types: the caller passes, every time,
    arrays of exactly the dtype, dimensions and layout of ``args`` (its own persistent arrays,
    or what the same Pinocchio function returns), and ints / floats where ``args`` has them.

    Args:
        dispatcher: an ``njit`` function.
        args: sample arguments (values of the types the caller will pass).
    """
    global _compiled_here
    sig = tuple(dispatcher.typeof_pyval(a) for a in args)
    if _reporter is None or _cached(dispatcher, sig):
        return dispatcher.compile(sig)
    if _compiled_here == 0:
        _reporter(f"pvfc: compiling kernels (once, ~{COMPILE_ESTIMATE_S} s; later runs load "
                  f"them from {cache_dir()})", "\n")
    _compiled_here += 1
    name = getattr(dispatcher, "__name__", "kernel")
    _reporter(f"pvfc:   [{_compiled_here}] {name} ...", "")
    t0 = time.perf_counter()
    try:
        return dispatcher.compile(sig)
    finally:
        _reporter(f" {time.perf_counter() - t0:.1f} s", "\n")
