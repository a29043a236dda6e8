"""Your own arm from a URDF file: inspect it, then run a circle placed for it.

The URDF here is written by the script (a three-link planar arm, pitch joints about y, with
its inertias and limits), so the example runs anywhere; replace ``URDF`` by the path of yours,
with ``package_dirs`` for its meshes and ``lock_joints`` for fingers. pvfc picks what the
scenario leaves out: the start posture, the gains K_v [N m] and A [1/s] from the model and the
period, the circle's centre (``center: auto``, in front of the arm, reachable); ``chosen`` in
the summary says what it picked::

    python examples/own_urdf.py                   # 2 s, nothing written
    python examples/own_urdf.py --out out/mine    # also the files of `pvfc run --out`
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import pvfc
from pvfc.robot import load_robot

URDF = """<?xml version="1.0"?>
<robot name="planar3">
  <link name="base"/>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>
    <limit lower="-2.9" upper="2.9" effort="60" velocity="3"/><dynamics damping="0.1"/></joint>
  <joint name="elbow" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>
    <limit lower="-2.9" upper="2.9" effort="40" velocity="3"/><dynamics damping="0.1"/></joint>
  <joint name="wrist" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0 0 0.25"/><axis xyz="0 1 0"/>
    <limit lower="-2.9" upper="2.9" effort="20" velocity="3"/><dynamics damping="0.05"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="l3"/><child link="tool"/>
    <origin xyz="0 0 0.15"/></joint>
  <link name="l1"><inertial><origin xyz="0 0 0.15"/><mass value="2.0"/>
    <inertia ixx="0.016" ixy="0" ixz="0" iyy="0.016" iyz="0" izz="0.002"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0 0 0.12"/><mass value="1.5"/>
    <inertia ixx="0.008" ixy="0" ixz="0" iyy="0.008" iyz="0" izz="0.001"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0 0 0.07"/><mass value="0.5"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.0002"/></inertial></link>
  <link name="tool"/>
</robot>
"""


def main(argv=None) -> int:
    """Load the arm, run the circle, print what pvfc chose and how well it went."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=2.0, help="simulated time [s]")
    p.add_argument("--out", default=None, help="write the run's files here")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        urdf = Path(tmp) / "planar3.urdf"
        urdf.write_text(URDF)
        robot = load_robot(urdf=urdf, ee_frame="tool", task="xz")  # what `pvfc inspect` loads
        print(f"{robot.name}: {robot.n} joints {', '.join(robot.joint_names)}; "
              f"units {', '.join(robot.joint_units)}")
        scenario = {
            "robot": {"urdf": str(urdf), "ee_frame": "tool", "task": "xz"},
            "field": {"type": "circle", "center": "auto", "radius": 0.06},
            "simulation": {"mode": "sampled", "duration": args.duration},
        }
        result = pvfc.run(scenario, out=args.out)
    s = result.summary
    for key, item in s["chosen"].items():
        print(f"  chosen {key} ({item['source']}): {item['value']}")
    print(f"ran {s['simulation']['samples']} samples; contour error RMS "
          f"{s['contour_error_rms'] * 1e3:.3g} mm, converged: {s['converged']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
