"""franky-sim's MuJoCo server on one loopback address, from a chosen start posture.

Run with the Python of franky-sim's own environment (it imports franky_sim only, never pvfc)::

    ~/.cache/pvfc-sims/franky/bin/python _franky_server.py --hostname 127.0.0.1 [--q0 Q1,...,Q7]

``franky-sim -s mujoco --hostname 127.0.0.1`` does the same from franky-sim's default posture;
a start posture needs its Python API (``MujocoSimulator.add_robot(initial_q=...)``). Prints
``ready`` once the server listens; SIGINT stops it.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys


def main() -> None:
    """Parse the options, start the simulator and serve until SIGINT."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--hostname", default="127.0.0.1")
    p.add_argument("--q0", default=None, help="start posture, 7 comma-separated angles [rad]")
    args = p.parse_args()
    # franky-sim's own shutdown joins its client threads and can hang: SIGINT ends the
    # process at once (the operating system closes the sockets)
    signal.signal(signal.SIGINT, lambda *_: os._exit(0))
    import franky_sim
    from franky_sim.mujoco_simulator import MujocoSimulator

    kwargs = {}
    if args.q0:
        q0 = [float(v) for v in args.q0.split(",")]
        if len(q0) != 7:
            sys.exit("--q0: 7 angles [rad] needed")
        kwargs["initial_q"] = q0
    with MujocoSimulator(enable_visualization=False) as sim:
        sim.add_robot(**kwargs)
        with franky_sim.SimulationServer(sim, hostname_candidates=[args.hostname]) as server:
            print("ready", flush=True)
            server.run_forever()


if __name__ == "__main__":
    main()
