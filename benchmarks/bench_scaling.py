"""How the controller step's cost grows with the arm: planar n-link chains, 2-D task.

The script writes a URDF of a planar chain of n revolute joints (axes along world y, total
length 1 m, mass 1 kg, viscous damping 0.01 / n^2 N m s/rad per joint) into a temporary folder,
loads it with ``load_robot(urdf=..., ee_frame="tip", task="xz")`` and times the controller's
``step`` as ``bench_step.py`` does, for n in {2, 4, 8, 16, 32}, with a ``circle`` field near
the tip, over joint positions that follow the field exactly (:func:`kinematic_sequence`). Per n
it splits the median into

* ``pinocchio_us``: the bare Pinocchio calls of the step, timed alone;
* ``numpy_us``: the NumPy operations of the general path, replayed alone on arrays of the
  step's shapes (an estimate: the same calls in the same order);
* ``field_us`` and ``estimator_us``: the field evaluation and the estimator update alone;
* ``python_us``: the rest (interpreter work: calls, attribute look-ups, scalar math).

and fits the growth exponent b of median ~ n^b by least squares in log-log. ``path``:
``compiled`` (the shipped step, :mod:`pvfc.kernels`) and ``numpy`` (the NumPy reference that
``PVFC_NO_JIT=1`` runs; its ``numpy_us`` column is the replay estimate) at every n (the
hand-written scalar 2 x 2 path is retired: the compiled step was faster at n = 2).
``pinocchio_share`` = pinocchio_us / median_us; ``cpu_us``, ``pinocchio_cpu_us`` and
``pinocchio_share_cpu`` the same by the thread's CPU time (blind to waiting for a core).
A measurement whose wall-clock median exceeds its CPU time by more than 25 % waited for a core
and is repeated (``attempts``, at most 3, the closest kept: :func:`_common.undisturbed`).

Gate (issue 14): on the compiled path Pinocchio's share is >= 50 % of the median from n = 8 on.

Usage: ``python benchmarks/bench_scaling.py [--tiny] [--json FILE] [--compare OLD.json]``
"""

from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402
from bench_step import pinocchio_floor  # noqa: E402

COLUMNS = ("n", "path", "median_us", "p95_us", "pinocchio_us", "pinocchio_share", "cpu_us",
           "pinocchio_cpu_us", "pinocchio_share_cpu", "numpy_us", "field_us", "estimator_us",
           "python_us", "load_1min")
SHARE_LIMIT = 0.5
KEYS = ("n", "path")


def chain_urdf(n: int, length: float = 1.0, mass: float = 1.0) -> str:
    """URDF text of a planar n-link chain hanging along -z, joints about world y."""
    L, m = length / n, mass / n
    i_rod = m * L * L / 12.0
    damping = 0.01 / (n * n)  # scales with the distal joints' inertia (a non-stiff plant)
    parts = [f'<robot name="chain{n}">', '  <link name="base"/>']
    parent = "base"
    for i in range(1, n + 1):
        z = 0.0 if i == 1 else -L
        parts += [
            f'  <joint name="j{i}" type="revolute">',
            f'    <parent link="{parent}"/><child link="l{i}"/>',
            f'    <origin xyz="0 0 {z}" rpy="0 0 0"/><axis xyz="0 1 0"/>',
            '    <limit lower="-3.1416" upper="3.1416" effort="100" velocity="20"/>',
            f'    <dynamics damping="{damping}"/>',
            "  </joint>",
            f'  <link name="l{i}"><inertial><origin xyz="0 0 {-L / 2}"/><mass value="{m}"/>',
            f'    <inertia ixx="{i_rod}" iyy="{i_rod}" izz="{1e-6 * m}" ixy="0" ixz="0" '
            'iyz="0"/></inertial></link>',
        ]
        parent = f"l{i}"
    parts += [
        '  <joint name="tip_joint" type="fixed">',
        f'    <parent link="{parent}"/><child link="tip"/><origin xyz="0 0 {-L}"/>',
        "  </joint>",
        '  <link name="tip"/>',
        "</robot>",
    ]
    return "\n".join(parts) + "\n"


def kinematic_sequence(ctrl: Any, q0: np.ndarray, duration: float,
                       period: float = 1e-3) -> np.ndarray:
    """Joint positions of the arm moving exactly along the field, q' = omega_d(q) (Euler, T).

    A closed-loop simulation of the long chains is not a fair source of motion (their distal
    joints, ~1e-5 kg m^2, make the sampled velocity loop and the plant stiff); this sequence
    gives the estimator realistic increments all the same. Shape (N, n) [rad].
    """
    steps = max(2, int(round(duration / period)))
    out = np.empty((steps + 1, q0.size))
    q = np.array(q0, dtype=float)
    for k in range(steps + 1):
        out[k] = q
        q = q + period * ctrl.desired_velocity(q)
    return out


def chain_setup(n: int, folder: Path) -> tuple[Any, Any, np.ndarray]:
    """(robot, field, q0) for the n-link chain: an arc of 1.5 rad total bend, a circle near it."""
    from pvfc import fields
    from pvfc.robot import load_robot

    path = folder / f"chain{n}.urdf"
    path.write_text(chain_urdf(n))
    q0 = np.full(n, 1.5 / n)
    robot = load_robot(urdf=path, ee_frame="tip", task="xz", q_ref=q0.tolist())
    y0 = robot.h(q0)
    field = fields.make({"type": "circle", "center": (y0 + [0.0, 0.06]).tolist(),
                         "radius": 0.05})
    return robot, field, q0


def numpy_ops(ctrl: Any, q: np.ndarray, k: Any, a: np.ndarray, xi: np.ndarray) -> list[Any]:
    """The NumPy operations of one general-path step (m = 2), as zero-argument calls."""
    ws = ctrl._ws
    J, G, v, Jv, u, wd = k.J, k.G, k.v, k.Jv, k.u, k.omega_d
    n = ctrl.n
    J6 = np.zeros((6, n))
    Jd6 = np.zeros((6, n))
    sel = ws._sel
    qp, y = ws._qp, ws._y
    tr = np.zeros(3)
    Jdot = Jd6[sel]
    JJt = J @ J.T
    ydot = J @ wd
    r = Jdot.T @ u
    s = Jv @ ydot
    t = G @ s
    tau_ff = a.copy()
    tau = np.tanh(xi)
    buf = np.empty_like(tau)
    Kv, Fv = ctrl.Kv, ctrl.F_v
    g = JJt.tolist()
    return [
        q.tolist,                                              # _check_q
        lambda: qp.__setitem__(slice(None), q),                # kinematics
        lambda: y.__setitem__(slice(None), tr[sel]),
        lambda: J6[sel],
        lambda: J @ J.T,                                       # damped_gram
        JJt.tolist,
        lambda: np.array((g[0][0], g[0][1], g[1][0], g[1][1])).reshape(2, 2),
        lambda: G @ v,                                         # resolve
        lambda: J.T @ u,
        lambda: Jd6[sel],                                      # desired_acceleration
        lambda: J @ wd,
        lambda: Jdot.T @ u,
        lambda: Jv @ ydot,
        lambda: Jdot @ wd,
        lambda: J @ r,
        lambda: s - t,
        lambda: s - t,
        lambda: G @ s,
        lambda: J.T @ t,
        lambda: r + r,
        lambda: np.tanh(xi),                                   # torque (in place: into buf)
        lambda: np.multiply(tau, Kv, out=buf),
        lambda: np.add(tau, tau_ff, out=buf),
        lambda: Fv * wd,
        lambda: np.add(tau, tau_ff, out=buf),
        tau.tolist,
        y.copy,                                                # step output
    ]


def bench_chain(n: int, robot: Any, field: Any, seq: np.ndarray, repeats: int,
                general: bool, period: float = 1e-3, path: str = "compiled") -> dict[str, Any]:
    """One row: the step median over ``seq`` and where its time goes.

    ``path``: "compiled" (the shipped step), "numpy" (the reference) or, with
    ``general=False`` at n = 2, the NumPy-only scalar 2 x 2 path.
    """
    ctrl = C.make_controller(robot, field)
    scalar = bool(getattr(ctrl, "_scalar2", False)) and not general
    if general:
        ctrl._scalar2 = False  # benchmark only: time the general path at n = 2 as well
    compiled = path == "compiled" and general
    qs = list(seq[1:])

    def reset() -> None:
        ctrl.reset(seq[0])
        if not compiled:
            ctrl._compiled = None

    def step(q: np.ndarray) -> None:
        ctrl.step(q, period)

    C.time_each(step, qs, 1, reset)
    _, stats, step_cpu, attempts = C.undisturbed(step, qs, repeats, reset)
    reset()
    for q in qs[: len(qs) // 2]:
        out = ctrl.step(q, period)
    qm = qs[len(qs) // 2]
    k = ctrl.resolve(qm)
    a = ctrl.desired_acceleration(qm, k)
    pin_us = sum(pinocchio_floor(ctrl, qm, k.omega_d, a).values())
    pin_cpu = sum(pinocchio_floor(ctrl, qm, k.omega_d, a, timer=C.cpu_call).values())
    y = k.y.copy()
    field_us = C.time_call(lambda: field.velocity_and_jacobian(y))
    est, wd = ctrl.estimator, out.omega_d
    est_us = C.time_call(lambda: est.update(qm, wd, period))
    np_us = None
    # the NumPy replay, minus the cost of calling as many empty lambdas (its own loop)
    if not scalar and not compiled:
        ops = numpy_ops(ctrl, qm, k, a, out.xi)
        empty = [lambda: None] * len(ops)
        np_us = max(C.time_sequence(ops) - C.time_sequence(empty), 0.0)
    # on the compiled path the field and the estimator run inside the kernels: their columns
    # are the Python methods' costs (reference) and python_us is the rest of the median
    inside = 0.0 if compiled else field_us + est_us
    rest = stats["median_us"] - pin_us - inside - (np_us or 0.0)
    load = C._loadavg()
    return {
        "robot": f"chain{n}", "dof": n, "n": n, "m": 2,
        "path": "scalar 2x2" if scalar else ("compiled" if compiled else "numpy"),
        **stats,
        "pinocchio_us": pin_us, "pinocchio_share": pin_us / stats["median_us"],
        "cpu_us": step_cpu, "pinocchio_cpu_us": pin_cpu, "pinocchio_share_cpu": pin_cpu / step_cpu,
        "numpy_us": np_us, "field_us": field_us,
        "estimator_us": est_us, "python_us": rest,
        "load_1min": None if load is None else load[0],
        "attempts": attempts,
    }


def growth_exponent(ns: list[int], ts: list[float]) -> float | None:
    """Least-squares slope b of log t = a + b log n."""
    if len(ns) < 2:
        return None
    x, y = np.log(np.asarray(ns, float)), np.log(np.asarray(ts, float))
    return float(np.polyfit(x, y, 1)[0])


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the benchmark; return the JSON payload."""
    args = C.parse(__doc__.splitlines()[0], argv)
    info = C.machine_info()
    sizes, duration, repeats = ((2, 4), 0.02, 1) if args.tiny else ((2, 4, 8, 16, 32), 0.3, 5)
    rows = []
    with tempfile.TemporaryDirectory(prefix="pvfc-chain-") as tmp:
        for n in sizes:
            robot, field, q0 = chain_setup(n, Path(tmp))
            seq = kinematic_sequence(C.make_controller(robot, field), q0, duration)
            C.log(f"scaling: n = {n} ({len(seq)} samples)")
            rows.append(bench_chain(n, robot, field, seq, repeats, general=True,
                                    path="compiled"))
            rows.append(bench_chain(n, robot, field, seq, repeats, general=True, path="numpy"))
    fits = {}
    for path in ("compiled", "numpy"):
        gen = [r for r in rows if r["path"] == path]
        ns = [r["n"] for r in gen]
        for key in ("median_us", "pinocchio_us", "numpy_us", "python_us"):
            if all(r[key] is not None and r[key] > 0 for r in gen):
                fits[f"{path} {key}"] = growth_exponent(ns, [r[key] for r in gen])
    targets = [
        C.target(f"Pinocchio share of the compiled step median, n = {r['n']}",
                 r["pinocchio_share"], f">= {SHARE_LIMIT:g}",
                 r["pinocchio_share"] >= SHARE_LIMIT)
        for r in rows if r["path"] == "compiled" and r["n"] >= 8
    ] + [
        C.target(f"the same by CPU time, n = {r['n']}", r["pinocchio_share_cpu"],
                 f">= {SHARE_LIMIT:g}", r["pinocchio_share_cpu"] >= SHARE_LIMIT)
        for r in rows if r["path"] == "compiled" and r["n"] >= 8
    ]
    print("growth exponents (median ~ n^b):", {k: None if v is None else round(v, 3)
                                               for k, v in fits.items()})
    if not all(math.isfinite(v) for v in fits.values() if v is not None):
        fits = {}
    return C.finish(args, "scaling", rows, COLUMNS, KEYS,
                    {"growth_exponent": fits, "targets": targets}, info)


if __name__ == "__main__":
    main()
