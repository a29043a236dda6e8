"""Headless Chromium: screenshots (and the DOM) of a local HTML file, optionally offline.

A helper of the tests and of anyone who wants a picture of ``animation.html`` without a
display. It runs Debian's ``chromium`` (``/usr/bin/chromium``; found on ``PATH`` or through the
environment variable ``PVFC_CHROMIUM`` too) as a child process with a fresh, temporary profile,
WebGL through the SwiftShader software rasterizer (``--use-angle=swiftshader
--enable-unsafe-swiftshader``: there is no GPU here; ``--use-gl=swiftshader`` alone gives no
WebGL in current Chromium), and ``--virtual-time-budget`` so that the page's scripts run before
the picture is taken.

With ``offline=True`` (the default) every way out is closed: host names resolve to nothing
(``--host-resolver-rules=MAP * ~NOTFOUND``), the proxy is a dead port on the loopback interface
(``127.0.0.1:9``), and background networking, component updates, sync and QUIC are off. A page
that renders in this mode needs nothing but its own file.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

from pvfc.exceptions import VizError

__all__ = ["chromium_command", "dump_dom", "find_chromium", "screenshot"]

_CANDIDATES = ("/usr/bin/chromium", "chromium", "chromium-browser", "google-chrome")

_BASE_FLAGS = (
    "--headless",
    "--no-sandbox",  # we run as root in a container; Chromium's sandbox refuses root
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--disable-default-apps",
    "--disable-dev-shm-usage",
    "--hide-scrollbars",
    "--mute-audio",
    "--force-device-scale-factor=1",
)

_OFFLINE_FLAGS = (
    "--host-resolver-rules=MAP * ~NOTFOUND",
    "--proxy-server=127.0.0.1:9",
    "--proxy-bypass-list=<-loopback>",
    "--disable-features=NetworkTimeServiceQuerying,OptimizationHints,MediaRouter",
)


def find_chromium() -> Path | None:
    """Return the Chromium executable, or ``None`` if there is none.

    Looks at ``$PVFC_CHROMIUM``, then ``/usr/bin/chromium`` and the usual names on ``PATH``.
    """
    env = os.environ.get("PVFC_CHROMIUM")
    for name in ((env,) if env else ()) + _CANDIDATES:
        found = shutil.which(name) if not os.path.isabs(name) else (
            name if os.access(name, os.X_OK) else None)
        if found:
            return Path(found)
    return None


def chromium_command(
    url: str, profile_dir: str | os.PathLike[str], *, offline: bool = True,
    budget_ms: int = 10000, width: int = 1280, height: int = 800,
    extra_args: tuple[str, ...] = (), chromium: str | os.PathLike[str] | None = None,
) -> list[str]:
    """The Chromium command line used by :func:`screenshot` and :func:`dump_dom`.

    Args:
        url: the page (``file://...``, optionally with a ``#fragment``).
        profile_dir: an empty directory for the temporary browser profile.
        offline: close every network route (see the module docstring).
        budget_ms: virtual time the page gets before the picture [ms].
        width: window width [px].
        height: window height [px].
        extra_args: more flags (e.g. ``--screenshot=...`` or ``--dump-dom``).
        chromium: the executable; default :func:`find_chromium`.

    Raises:
        VizError: no Chromium, or a non-positive size or budget.
    """
    exe = Path(chromium) if chromium is not None else find_chromium()
    if exe is None:
        raise VizError(
            "Chromium is not installed (looked at $PVFC_CHROMIUM, /usr/bin/chromium and PATH); "
            "on Debian: apt-get install -y chromium"
        )
    if width <= 0 or height <= 0 or budget_ms <= 0:
        raise VizError(
            f"window {width}x{height} px and budget {budget_ms} ms must be positive"
        )
    cmd = [str(exe), *_BASE_FLAGS, f"--user-data-dir={profile_dir}",
           f"--window-size={int(width)},{int(height)}",
           f"--virtual-time-budget={int(budget_ms)}"]
    if offline:
        cmd += list(_OFFLINE_FLAGS)
    return cmd + list(extra_args) + [url]


def _file_url(html_path: Path, fragment: str) -> str:
    if not html_path.is_file():
        raise VizError(f"no HTML file at {html_path}")
    url = html_path.resolve().as_uri()
    return url + ("#" + fragment.lstrip("#") if fragment else "")


def _run(
    cmd_for_profile: Callable[[str], list[str]], timeout: float,
) -> subprocess.CompletedProcess[bytes]:
    """Run Chromium with a fresh profile that is removed afterwards; kill it on a timeout."""
    profile = tempfile.mkdtemp(prefix="pvfc-chromium-")
    try:
        cmd = cmd_for_profile(profile)
        proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
            start_new_session=True,  # its own process group: helpers die with it
        )
        try:
            out, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired as exc:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
            raise VizError(
                f"Chromium did not finish within {timeout} s: {' '.join(cmd)}"
            ) from exc
        finally:
            try:  # leftover helpers of our own process group (renderer, GPU process)
                os.killpg(proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        return subprocess.CompletedProcess(cmd, proc.returncode, out, err)
    finally:
        shutil.rmtree(profile, ignore_errors=True)


def screenshot(
    html_path: str | os.PathLike[str], png_path: str | os.PathLike[str], *,
    fragment: str = "", width: int = 1280, height: int = 800, budget_ms: int = 10000,
    offline: bool = True, timeout: float = 120.0, chromium: str | os.PathLike[str] | None = None,
) -> Path:
    """Take a headless screenshot of a local HTML file.

    Args:
        html_path: the page.
        png_path: the PNG to write (overwritten).
        fragment: URL fragment to append (e.g. ``"t=0&hide=pvfc/robot"`` for an animation
            written by :func:`pvfc.viz.write_animation`).
        width: window width [px].
        height: window height [px].
        budget_ms: virtual time the page gets before the picture [ms].
        offline: block every network route (see the module docstring).
        timeout: wall-clock limit of the browser run [s].
        chromium: the executable; default :func:`find_chromium`.

    Returns:
        ``png_path`` as a :class:`~pathlib.Path`.

    Raises:
        VizError: no Chromium, no such HTML file, or no screenshot was produced.
    """
    page = Path(html_path)
    target = Path(png_path).resolve()
    url = _file_url(page, fragment)
    target.parent.mkdir(parents=True, exist_ok=True)
    if target.exists():
        target.unlink()
    proc = _run(lambda profile: chromium_command(
        url, profile, offline=offline, budget_ms=budget_ms, width=width, height=height,
        extra_args=(f"--screenshot={target}",), chromium=chromium), timeout)
    if not target.is_file() or target.stat().st_size == 0:
        tail = proc.stderr.decode(errors="replace")[-2000:]
        raise VizError(f"Chromium wrote no screenshot of {page} (exit {proc.returncode}): {tail}")
    return target


def dump_dom(
    html_path: str | os.PathLike[str], *, fragment: str = "", budget_ms: int = 10000,
    offline: bool = True, timeout: float = 120.0, chromium: str | os.PathLike[str] | None = None,
    width: int = 1280, height: int = 800,
) -> str:
    """Return the page's DOM (serialized HTML) after its scripts ran in headless Chromium.

    Useful to read state that a page writes into its DOM, e.g. ``data-pvfc-status`` of an
    animation written by :func:`pvfc.viz.write_animation`.

    Args:
        html_path: the page.
        fragment: URL fragment to append.
        budget_ms: virtual time the page gets before the DOM is read [ms].
        offline: block every network route (see the module docstring).
        timeout: wall-clock limit of the browser run [s].
        chromium: the executable; default :func:`find_chromium`.
        width: window width [px].
        height: window height [px].

    Returns:
        The serialized DOM.

    Raises:
        VizError: no Chromium, no such HTML file, or Chromium printed no DOM.
    """
    page = Path(html_path)
    url = _file_url(page, fragment)
    proc = _run(lambda profile: chromium_command(
        url, profile, offline=offline, budget_ms=budget_ms, width=width, height=height,
        extra_args=("--dump-dom",), chromium=chromium), timeout)
    text = proc.stdout.decode("utf-8", errors="replace")
    if proc.returncode != 0 or not text.strip():
        tail = proc.stderr.decode(errors="replace")[-2000:]
        raise VizError(f"Chromium dumped no DOM of {page} (exit {proc.returncode}): {tail}")
    return text
