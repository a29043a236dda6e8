"""The two libfranka protocol simulators, started and stopped as subprocesses (tests, benchmark).

Each lives in its own environment (they pin other numpy / MuJoCo versions than pvfc), made once
by ``.ci/sims`` under :func:`sims_root` (``$PVFC_SIMS``, default ``~/.cache/pvfc-sims``):

* ``franky`` -- franky-sim 1.0.4 (MuJoCo FR3 with the hand, joint armature, damping and Coulomb
  friction), served on 127.0.0.1 by :mod:`pvfc.drivers._franky_server` from a chosen posture.
  It never waits for the client: its clock advances 1 ms per tick, a late client shows as a gap.
* ``franka`` -- franka-sim 1.1.7 (``run-franka-sim-server --physics mujoco --no-gripper
  --enforce-comm-constraints --enforce-motion-limits``: the FCI's reflexes on). It binds every
  interface (no loopback option) and reads its FR3 MuJoCo model from ``$FR3_MJCF`` (set here to
  the copy ``.ci/sims`` makes; otherwise it would download one).

Both take port 1337 (libfranka's), so one runs at a time. :class:`Simulator` starts one,
waits until the port accepts, and stops it by its PID: SIGINT, then SIGKILL after 5 s.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from pathlib import Path

#: the simulators pvfc's hardware tests know
NAMES = ("franky", "franka")
#: libfranka's command port
PORT = 1337


def sims_root() -> Path:
    """Where ``.ci/sims`` made the environments (``$PVFC_SIMS``, default ``~/.cache/pvfc-sims``)."""
    env = os.environ.get("PVFC_SIMS")
    return Path(env) if env else Path.home() / ".cache" / "pvfc-sims"


def python_of(name: str) -> Path:
    """The Python of simulator ``name``'s environment."""
    return sims_root() / name / "bin" / "python"


def available(name: str) -> bool:
    """True when the simulator's environment exists (and, for franka, its MJCF copy)."""
    ok = python_of(name).is_file()
    if name == "franka":
        ok = ok and (sims_root() / "fr3-mjcf" / "fr3.xml").is_file()
    return ok


def franky_assets() -> Path:
    """franky-sim's installed ``assets`` folder (``fr3.urdf``, ``fr3.xml``, meshes), in place."""
    lib = sims_root() / "franky" / "lib"
    found = sorted(lib.glob("python3*/site-packages/franky_sim/assets"))
    if not found:
        raise FileNotFoundError(f"franky-sim is not installed under {sims_root()}: run .ci/sims")
    return found[-1]


def port_open(host: str = "127.0.0.1", port: int = PORT, timeout: float = 0.5) -> bool:
    """True when something accepts TCP connections on host:port."""
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return True
    except OSError:
        return False


class Simulator:
    """One simulator as a subprocess (a context manager).

    Args:
        name: ``franky`` or ``franka``.
        q0: franky-sim's start posture (7,) [rad] (None: its default,
            [0, 0, 0, -1.57, 0, 1.57, 0.785], which is also franka-sim's).
        log: file the simulator's output goes to (default: discarded).
        ready_timeout: longest wait for the port [s].
    """

    def __init__(self, name: str, q0=None, log: Path | None = None,
                 ready_timeout: float = 90.0) -> None:
        if name not in NAMES:
            raise ValueError(f"unknown simulator {name!r}; valid: {', '.join(NAMES)}")
        if name == "franka" and q0 is not None:
            raise ValueError("franka-sim starts at its own posture (no q0)")
        self.name, self.q0, self.log = name, q0, log
        self.ready_timeout = float(ready_timeout)
        self.proc: subprocess.Popen | None = None

    def command(self) -> tuple[list[str], dict[str, str]]:
        """The command line and environment that start it."""
        env = dict(os.environ)
        py = str(python_of(self.name))
        if self.name == "franky":
            cmd = [py, str(Path(__file__).with_name("_franky_server.py")),
                   "--hostname", "127.0.0.1"]
            if self.q0 is not None:
                cmd += ["--q0", ",".join(f"{float(v):.17g}" for v in self.q0)]
        else:
            env["FR3_MJCF"] = str(sims_root() / "fr3-mjcf" / "fr3.xml")
            cmd = [py, "-m", "franka_sim.run_server", "--physics", "mujoco", "--no-gripper",
                   "--enforce-comm-constraints", "--enforce-motion-limits"]
        return cmd, env

    def start(self) -> Simulator:
        """Start it and wait until port 1337 accepts (RuntimeError if it does not)."""
        if port_open():
            raise RuntimeError(f"port {PORT} is already taken: another simulator or robot "
                               "server runs on this machine")
        cmd, env = self.command()
        out = open(self.log, "wb") if self.log else subprocess.DEVNULL  # noqa: SIM115
        try:
            self.proc = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL)
        finally:
            if self.log:
                out.close()
        end = time.monotonic() + self.ready_timeout
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                raise RuntimeError(f"{self.name}-sim exited with {self.proc.returncode} before "
                                   f"listening (log: {self.log})")
            if _listening(PORT) and _answers(end):
                return self
            time.sleep(0.2)
        self.stop()
        raise RuntimeError(f"{self.name}-sim did not listen on port {PORT} within "
                           f"{self.ready_timeout:g} s")

    def stop(self) -> int | None:
        """Stop it by PID: SIGINT, then SIGKILL after 5 s. Returns its exit status."""
        p = self.proc
        if p is None or p.poll() is not None:
            return None if p is None else p.returncode
        p.send_signal(signal.SIGINT)
        try:
            return p.wait(5.0)
        except subprocess.TimeoutExpired:
            p.kill()
            return p.wait(5.0)

    def __enter__(self) -> Simulator:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def _answers(deadline: float) -> bool:
    """True once a libfranka client connects and reads a state.

    The simulators bind the port seconds before their loop runs (franky-sim's first
    connection took 7-8 s here).
    """
    try:
        import pylibfranka
    except ImportError:  # no client library: the port must do
        time.sleep(1.0)
        return True
    while time.monotonic() < deadline:
        try:
            robot = pylibfranka.Robot("127.0.0.1", pylibfranka.RealtimeConfig.kIgnore)
            robot.read_once()
            del robot
            return True
        except Exception:  # noqa: BLE001 - not ready yet (a NetworkException)
            time.sleep(0.5)
    return False


def _listening(port: int) -> bool:
    """True when a socket on this machine listens on ``port``.

    Read from /proc, without a connection (a probe would take the simulators' accept slot).
    """
    want = f":{port:04X}"
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            with open(table) as fh:
                next(fh)
                for line in fh:
                    parts = line.split()
                    if parts[1].endswith(want) and parts[3] == "0A":  # 0A = LISTEN
                        return True
        except OSError:
            continue
    return False
