"""Tests of pvfc.viz: the PNG plots and the offline meshcat animation.

The inputs are stand-ins built here, so the tests do not depend on the controller:

- a 2-link planar arm (the paper's Appendix B arm, written as a URDF into tmp_path) whose
  end-effector follows the paper's circle field through a first-order velocity lag; every
  series of the Result is computed from that motion (J, RNEA), so it is physically consistent;
- a 3-D task: example-robot-data's panda (fingers locked) following a tilted circle field by
  differential inverse kinematics;
- tiny field objects with the attributes of the field contract.
"""

from __future__ import annotations

import re
from pathlib import Path

import example_robot_data as erd  # runtime dependencies: missing means failing, not skipping
import numpy as np
import pinocchio as pin
import pytest

from pvfc.exceptions import VizError
from pvfc.result import Result

L1 = L2 = 0.26  # [m], paper Section 5

# ------------------------------------------------------------------------------------------
# stand-ins
# ------------------------------------------------------------------------------------------
PLANAR_URDF = """<?xml version="1.0"?>
<robot name="standin_2link">
  <material name="grey"><color rgba="0.4 0.4 0.45 1"/></material>
  <material name="blue"><color rgba="0.1 0.35 0.8 1"/></material>
  <material name="green"><color rgba="0.1 0.7 0.2 1"/></material>
  <link name="base">
    <visual><origin xyz="0 0.05 0.08"/><geometry><box size="0.08 0.04 0.2"/></geometry>
      <material name="grey"/></visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base"/><child link="link1"/><origin xyz="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-3.2" upper="3.2" effort="150" velocity="6"/>
  </joint>
  <link name="link1">
    <inertial><origin xyz="0 0 -0.0983"/><mass value="6.5225"/>
      <inertia ixx="0.1213" ixy="0" ixz="0" iyy="0.1213" iyz="0" izz="0.0012"/></inertial>
    <visual><origin xyz="0 0 -0.13"/><geometry><box size="0.04 0.02 0.26"/></geometry>
      <material name="blue"/></visual>
    <visual><origin xyz="0 0 -0.26" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.03" length="0.04"/></geometry><material name="grey"/></visual>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/><origin xyz="0 0 -0.26"/><axis xyz="0 -1 0"/>
    <limit lower="-3.2" upper="3.2" effort="15" velocity="6"/>
  </joint>
  <link name="link2">
    <inertial><origin xyz="0 0 -0.0229"/><mass value="2.0458"/>
      <inertia ixx="0.0116" ixy="0" ixz="0" iyy="0.0116" iyz="0" izz="0.0001"/></inertial>
    <visual><origin xyz="0 -0.02 -0.13"/><geometry><box size="0.03 0.02 0.26"/></geometry>
      <material name="green"/></visual>
  </link>
  <joint name="tip_joint" type="fixed">
    <parent link="link2"/><child link="tip"/><origin xyz="0 0 -0.26"/>
  </joint>
  <link name="tip">
    <visual><geometry><sphere radius="0.015"/></geometry><material name="grey"/></visual>
  </link>
</robot>
"""


class StandinTask:
    def __init__(self, axes):
        self.axes = tuple(axes)


class StandinRobot:
    """The robot contract: name, n, model, visual_model, to_config, task.axes, ee_frame."""

    def __init__(self, name, model, visual_model, ee_frame, axes):
        self.name = name
        self.model = model
        self.visual_model = visual_model
        self.n = model.nv
        self.ee_frame = ee_frame
        self.task = StandinTask(axes)
        self.joint_names = tuple(model.names[j] for j in range(1, model.njoints))

    def to_config(self, q):
        return np.asarray(q, dtype=float).copy()  # revolute joints only: nq == nv


class PaperCircleField:
    """The paper's circle field (Section 5): v = -k f grad f + c (rotated grad f)."""

    dim = 2
    kind = "position"
    type_name = "paper_circle"

    def __init__(self, center=(0.26, 0.0), r0=0.085, k0=0.65, v0=0.65, c=50.0, eps=0.00075):
        self.center = np.asarray(center, float)
        self.r0, self.k0, self.v0, self.c, self.eps = r0, k0, v0, c, eps
        self.nominal_speed = v0
        self.size = r0

    def velocity(self, y):
        d = np.asarray(y, float)[:2] - self.center
        f = d @ d - self.r0**2
        grad = 2.0 * d
        ng = np.linalg.norm(grad)
        if ng == 0.0:
            raise ValueError("undefined at the centre")
        k = self.k0 / (abs(f) * ng + self.eps)
        c = self.v0 * np.exp(-self.c * abs(f)) / ng
        return -k * f * grad + c * np.array([-grad[1], grad[0]])

    def distance(self, y):
        return abs(np.linalg.norm(np.asarray(y, float)[:2] - self.center) - self.r0)

    def curve_points(self, n):
        s = np.linspace(0, 2 * np.pi, n, endpoint=False)
        return self.center + self.r0 * np.column_stack([np.cos(s), np.sin(s)])

    def region(self):
        return {"center": self.center.copy(), "half_widths": np.array([0.2, 0.2])}


class TiltedCircleField:
    """A 3-D circle field: attraction to the circle plus the tangent at nominal speed."""

    dim = 3
    kind = "position"
    type_name = "circle3d"

    def __init__(self, center, radius=0.1, normal=(0.3, -0.2, 1.0), speed=0.3, gain=8.0):
        self.center = np.asarray(center, float)
        self.radius = radius
        n = np.asarray(normal, float)
        self.normal = n / np.linalg.norm(n)
        self.nominal_speed, self.size, self.gain = speed, radius, gain

    def _closest(self, p):
        d = np.asarray(p, float) - self.center
        inplane = d - (d @ self.normal) * self.normal
        ni = np.linalg.norm(inplane)
        if ni == 0.0:
            raise ValueError("undefined on the axis")
        return self.center + self.radius * inplane / ni, inplane / ni

    def velocity(self, y):
        closest, radial = self._closest(y)
        tangent = np.cross(self.normal, radial)
        err = closest - np.asarray(y, float)
        return self.gain * err + self.nominal_speed * tangent * np.exp(-50 * err @ err)

    def distance(self, y):
        return float(np.linalg.norm(self._closest(y)[0] - np.asarray(y, float)))

    def curve_points(self, n):
        e1 = np.cross(self.normal, [1.0, 0, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(self.normal, e1)
        s = np.linspace(0, 2 * np.pi, n, endpoint=False)
        return self.center + self.radius * (np.cos(s)[:, None] * e1 + np.sin(s)[:, None] * e2)

    def region(self):
        return {"center": self.center.copy(), "half_widths": np.full(3, 2.0 * self.radius)}


def planar_robot(tmp_path: Path) -> StandinRobot:
    urdf = tmp_path / "standin_2link.urdf"
    urdf.write_text(PLANAR_URDF)
    model = pin.buildModelFromUrdf(str(urdf))
    visual = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.VISUAL)
    return StandinRobot("standin_2link", model, visual, "tip", ("x", "z"))


def planar_result(robot: StandinRobot, duration=1.2, dt=0.002, lag=0.01) -> Result:
    """The arm's tip following the paper field through a first-order velocity lag [s].

    y' = ydot, ydot' = (v(y) - ydot) / lag, qd = J^-1 ydot, q by Euler; tau by RNEA.
    """
    field = PaperCircleField()
    model, data = robot.model, robot.model.createData()
    fid = model.getFrameId("tip")
    q = np.array([0.9, 0.9])  # tip at about (0.39, -0.24) m: outside the circle
    ydot = np.zeros(2)
    rows = []
    qd_prev = np.zeros(2)
    for k in range(int(round(duration / dt)) + 1):
        pin.framesForwardKinematics(model, data, q)
        p = data.oMf[fid].translation.copy()
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[[0, 2], :]
        y = p[[0, 2]]
        v = field.velocity(y)
        qd = np.linalg.solve(J, ydot)
        omega_d = np.linalg.solve(J, v)
        qdd = (qd - qd_prev) / dt
        tau = pin.rnea(model, data, q, qd, qdd) + np.array([0.2741, 0.1713]) * qd
        xi = np.tanh(omega_d - qd) * np.exp(-k * dt / 0.2)
        rows.append((k * dt, q.copy(), qd, q + 1e-4 * np.sin(37.0 * k), y, J @ qd, v, omega_d,
                     xi, tau, field.distance(y), p))
        ydot = ydot + dt * (v - ydot) / lag
        q = q + dt * np.linalg.solve(J, ydot)
        qd_prev = qd
    cols = list(zip(*rows, strict=True))
    return Result(
        t=np.array(cols[0]), q=np.array(cols[1]), qd=np.array(cols[2]), q_meas=np.array(cols[3]),
        y=np.array(cols[4]), ydot=np.array(cols[5]), v=np.array(cols[6]),
        omega_d=np.array(cols[7]), xi=np.array(cols[8]), tau=np.array(cols[9]),
        distance=np.array(cols[10]), p_world=np.array(cols[11]), robot=robot.name,
        joint_names=robot.joint_names, task_axes=("x", "z"), field_type=field.type_name,
    )


@pytest.fixture(scope="module")
def panda():
    full = erd.load("panda")
    lock = [full.model.getJointId(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
    model, (visual,) = pin.buildReducedModel(full.model, [full.visual_model], lock, full.q0)
    return StandinRobot("panda", model, visual, "panda_hand", ("x", "y", "z"))


def panda_result(robot: StandinRobot, duration=1.0, dt=0.004, lag=0.05, radius=0.1,
                 offset=(0.0, 0.12, 0.05)):
    """Panda's hand following a tilted circle by damped differential IK (3-D task).

    The circle's centre is ``offset`` [m] from the hand's start, its radius ``radius`` [m].
    """
    model, data = robot.model, robot.model.createData()
    fid = model.getFrameId(robot.ee_frame)
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    pin.framesForwardKinematics(model, data, q)
    p0 = data.oMf[fid].translation.copy()
    field = TiltedCircleField(center=p0 + np.asarray(offset, dtype=float), radius=radius)
    ydot = np.zeros(3)
    rows = []
    for k in range(int(round(duration / dt)) + 1):
        pin.framesForwardKinematics(model, data, q)
        p = data.oMf[fid].translation.copy()
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3, :]
        Jp = J.T @ np.linalg.inv(J @ J.T + 1e-6 * np.eye(3))
        v = field.velocity(p)
        qd = Jp @ ydot
        omega_d = Jp @ v
        tau = pin.computeGeneralizedGravity(model, data, q)
        rows.append((k * dt, q.copy(), qd, q, p, J @ qd, v, omega_d, 0.1 * (omega_d - qd),
                     tau, field.distance(p), p))
        ydot = ydot + dt * (v - ydot) / lag
        q = q + dt * qd
    cols = list(zip(*rows, strict=True))
    res = Result(
        t=np.array(cols[0]), q=np.array(cols[1]), qd=np.array(cols[2]), q_meas=np.array(cols[3]),
        y=np.array(cols[4]), ydot=np.array(cols[5]), v=np.array(cols[6]),
        omega_d=np.array(cols[7]), xi=np.array(cols[8]), tau=np.array(cols[9]),
        distance=np.array(cols[10]), p_world=np.array(cols[11]), robot="panda",
        joint_names=robot.joint_names, task_axes=("x", "y", "z"), field_type=field.type_name,
    )
    return res, field


def truncated(result: Result, n: int, nan_tail: int = 0) -> Result:
    """The first n samples of a result, the last ``nan_tail`` of them set to NaN."""
    kwargs = {}
    for name in Result.SERIES:
        arr = getattr(result, name)
        if arr is None:
            continue
        arr = np.array(arr[:n], dtype=float)
        if nan_tail and name != "t":
            arr[n - nan_tail:] = np.nan
        kwargs[name] = arr
    return Result(**kwargs, robot=result.robot, joint_names=result.joint_names,
                  task_axes=result.task_axes, field_type=result.field_type, diverged=bool(nan_tail),
                  message="diverged (test)" if nan_tail else "")


def image_stats(path: Path) -> tuple[tuple[int, int], float, int]:
    """(size, pixel standard deviation, number of distinct colours) of a PNG."""
    from PIL import Image

    with Image.open(path) as img:
        arr = np.asarray(img.convert("RGB"), dtype=np.int64)
    packed = (arr[..., 0] << 16) | (arr[..., 1] << 8) | arr[..., 2]
    colours = np.count_nonzero(np.bincount(packed.ravel(), minlength=1 << 24))
    return (arr.shape[1], arr.shape[0]), float(arr.std()), int(colours)


@pytest.fixture(scope="module")
def planar(tmp_path_factory):
    robot = planar_robot(tmp_path_factory.mktemp("planar"))
    return robot, planar_result(robot), PaperCircleField()


# ------------------------------------------------------------------------------------------
# the stand-ins are what they claim to be (so the plot tests test something)
# ------------------------------------------------------------------------------------------
def test_planar_standin_is_consistent(planar):
    robot, res, field = planar
    # h(q) of the paper (Section 5, misprint 1 corrected) against the Result's y.
    q1, q2 = res.q[:, 0], res.q[:, 1]
    h = np.column_stack([L1 * np.sin(q1) + L2 * np.sin(q1 + q2),
                         -L1 * np.cos(q1) - L2 * np.cos(q1 + q2)])
    np.testing.assert_allclose(res.y, h, atol=1e-12)  # same formula, rounding only
    np.testing.assert_allclose(res.p_world[:, [0, 2]], res.y, atol=1e-15)
    # The lag makes the field error decay from v(y0) (ydot = 0) to a small residual.
    assert res.field_error[0] > 0.3
    # Steady state on the circle: about v0 * (v0 / r0) * lag = 0.05 m/s, 8 % of the start.
    assert np.median(res.field_error[-100:]) < 0.15 * res.field_error[0]


# ------------------------------------------------------------------------------------------
# plots
# ------------------------------------------------------------------------------------------
PLOTS = ("field_path.png", "field_error.png", "torques.png", "estimator.png")
FAST_DPI = 40  # robustness tests need no resolution; drawing at 150 dpi costs ~4x the time


def _check_pngs(paths, out_dir):
    assert [p.name for p in paths] == list(PLOTS)
    for p in paths:
        assert p.parent == Path(out_dir) and p.is_file()
        size, std, ncolors = image_stats(p)
        # ~150 dpi figures are > 900 px wide; a blank or one-colour image has std ~0 and a
        # handful of colours, a real plot (lines, text, antialiasing) hundreds.
        assert size[0] > 900 and size[1] > 600, (p.name, size)
        assert std > 10.0 and ncolors > 200, (p.name, std, ncolors)
    assert not list(Path(out_dir).glob(".*"))  # no temporary files left behind


def test_plot_all_planar(planar, tmp_path):
    _, res, field = planar
    paths = [Path(p) for p in __import__("pvfc.viz", fromlist=["plot_all"]).plot_all(
        res, field, tmp_path)]
    _check_pngs(paths, tmp_path)


def test_plot_all_3d(panda, tmp_path):
    from pvfc.viz import plot_all

    res, field = panda_result(panda)
    _check_pngs(plot_all(res, field, tmp_path / "out"), tmp_path / "out")


@pytest.mark.parametrize("n, nan_tail", [(2, 0), (3, 1), (300, 120)])
def test_plots_survive_short_and_diverged_runs(planar, tmp_path, n, nan_tail):
    from pvfc.viz import plot_all

    _, res, field = planar
    short = truncated(res, n, nan_tail)
    blowup = short.tau.copy()
    if nan_tail:  # a blow-up before the NaNs: huge values must not squash the plots
        blowup[n - nan_tail - 5: n - nan_tail] = 1e9
        short.tau = blowup
    paths = plot_all(short, field, tmp_path, dpi=FAST_DPI)
    for p in paths:
        assert image_stats(p)[1] > 5.0, p.name


def test_plot_field_path_without_field_or_region(planar, tmp_path):
    from pvfc.viz import plot_field_path

    _, res, field = planar

    class NoRegion(PaperCircleField):
        region = None

    out = plot_field_path(res, NoRegion(), tmp_path / "a.png", dpi=FAST_DPI)
    assert image_stats(out)[1] > 10.0
    out = plot_field_path(res, None, tmp_path / "b.png", dpi=FAST_DPI)
    assert image_stats(out)[1] > 10.0


class AttractorField:
    """A point attractor: one curve point, and region() as an object (like pvfc's Region)."""

    dim = 2
    kind = "position"
    type_name = "attractor"
    nominal_speed = 0.0
    size = 0.05

    class Box:
        center = np.array([0.3, -0.2])
        half_widths = np.array([0.15, 0.15])

    def velocity(self, y):
        return -2.0 * (np.asarray(y, float) - self.Box.center)

    def distance(self, y):
        return float(np.linalg.norm(np.asarray(y, float) - self.Box.center))

    def curve_points(self, n):
        return self.Box.center[None, :].copy()

    def region(self):
        return self.Box()


def test_attractor_field_target_point(planar, tmp_path):
    from pvfc.viz import plot_field_path, write_animation

    robot, res, _ = planar
    out = plot_field_path(res, AttractorField(), tmp_path / "a.png", dpi=FAST_DPI)
    assert image_stats(out)[1] > 10.0
    page = write_animation(truncated(res, 50), robot, AttractorField(), tmp_path / "a.html")
    text = page.read_text("utf-8")
    info = re.search(r'<div id="pvfc-info">.*?</div>', text).group(0)
    assert "</span>target<br>" in info and "desired curve" not in info  # the legend
    (obj,) = [c["object"] for c in _decode_commands(text) if c["path"] == "/pvfc/desired_curve"]
    assert obj["geometries"][0]["type"] == "SphereGeometry"
    # Placed at the target in the task plane (x, z), y from the end-effector's start.
    matrix = np.array(obj["object"]["matrix"]).reshape(4, 4).T  # column-major
    np.testing.assert_allclose(matrix[:3, 3], [0.3, res.p_world[0, 1], -0.2], atol=1e-12)


def test_field_error_log_modes_and_bad_input(planar, tmp_path):
    from pvfc.viz import plot_field_error

    _, res, field = planar
    for mode in ("inset", "axis", "none"):
        out = plot_field_error(res, tmp_path / f"{mode}.png", log=mode, dpi=FAST_DPI)
        assert image_stats(out)[1] > 10
    valid = "valid: panel, inset, axis, none"
    with pytest.raises(VizError, match=f"log='loglog' is not a log mode; {valid}"):
        plot_field_error(res, tmp_path / "x.png", log="loglog")
    bad = truncated(res, 10)
    bad.tau = bad.tau[:9]
    with pytest.raises(VizError, match=r"Result.tau has 9 rows but Result.t has 10 samples"):
        plot_field_error(bad, tmp_path / "y.png")
    bad = truncated(res, 10)
    bad.p_world = bad.p_world[:, :2]
    with pytest.raises(VizError, match=r"Result.p_world has shape \(10, 2\); expected \(10, 3\)"):
        plot_field_error(bad, tmp_path / "z.png")


def test_pyplot_is_not_imported(planar, tmp_path):
    import subprocess
    import sys

    code = (
        "import sys, pvfc, pvfc.viz, pvfc.viz.plots, pvfc.viz.animation;"
        "assert 'matplotlib' not in sys.modules, 'matplotlib imported at import time';"
        "assert 'meshcat' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


# ------------------------------------------------------------------------------------------
# the animation
# ------------------------------------------------------------------------------------------
_URL_REFERENCE = re.compile(
    r"""(?:\b(?:src|href|action|poster|data)\s*=\s*["']?\s*|url\(\s*["']?|@import\s+["']?|"""
    r"""\bimport\s*\(\s*["']|\bimport\s+[^;"']*?from\s*["']|\bfetch\s*\(\s*["']|"""
    r"""\bimportScripts\s*\(\s*["']|\bnew\s+(?:Worker|WebSocket|EventSource)\s*\(\s*["'])"""
    r"""\s*(?:https?:|wss?:|ftp:|//)""",
    re.IGNORECASE,
)


def external_references(text: str) -> list[str]:
    """Fetchable references to other hosts in an HTML page (src/href/url()/import/fetch)."""
    return [m.group(0) for m in _URL_REFERENCE.finditer(text)]


def test_reference_scanner_finds_references():
    # The scanner used below must see each kind of external reference.
    for bad in ('<script src="https://x.org/a.js">', "<link href='http://x/y.css'>",
                "a{background:url(https://x/y.png)}", '@import "http://x/y.css";',
                'import("https://x/m.js")', 'import {a} from "https://x/m.js"',
                'fetch("http://x/data")', "new Worker('//x/w.js')", "<img src=//x/a.png>"):
        assert external_references(bad), bad
    for fine in ('createElementNS("http://www.w3.org/1999/xhtml","canvas")',
                 'src="data:image/png;base64,AAAA"', "url(data:image/gif;base64,R0lG)"):
        assert not external_references(fine), fine


@pytest.fixture(scope="module")
def planar_html(planar, tmp_path_factory):
    from pvfc.viz import write_animation

    robot, res, field = planar
    path = tmp_path_factory.mktemp("anim") / "animation.html"
    return write_animation(res, robot, field, path, fps=30)


def _decode_commands(text: str) -> list[dict]:
    """The meshcat commands inside a page written by write_animation."""
    import base64
    import gzip
    import json
    import struct

    import umsgpack

    m = re.search(r'<script id="pvfc-scene"[^>]*data-encoding="([^"]+)">(.*?)</script>', text,
                  re.S)
    assert m, "no scene block"
    if m.group(1) == "base64-list":
        blobs = [base64.b64decode(b) for b in json.loads(m.group(2))]
    else:
        stream = gzip.decompress(base64.b64decode("".join(m.group(2).split())))
        blobs, off = [], 0
        while off < len(stream):
            (n,) = struct.unpack(">I", stream[off:off + 4])
            blobs.append(stream[off + 4: off + 4 + n])
            off += 4 + n
    return [umsgpack.unpackb(b) for b in blobs]


def test_animation_is_self_contained(planar_html):
    from pvfc.viz.animation import viewer_bundle_path

    text = planar_html.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    assert external_references(text) == []
    # No other scheme than data:/blob: may be fetched: a CSP says so to the browser.
    assert "default-src 'none'" in text
    # The viewer bundle is inside, whole (its first and last 200 characters).
    bundle = viewer_bundle_path().read_text(encoding="utf-8")
    assert bundle[:200] in text and bundle.rstrip()[-200:] in text
    assert "new MeshCat.Viewer" in text
    assert 0.8e6 < planar_html.stat().st_size < 1.5e6  # bundle ~0.85 MB + a small scene


def test_animation_commands(planar, planar_html):
    robot, res, field = planar
    cmds = _decode_commands(planar_html.read_text(encoding="utf-8"))
    objects = {c["path"]: c for c in cmds if c["type"] == "set_object"}
    robot_paths = [p for p in objects if p.startswith("/pvfc/robot/")]
    assert len(robot_paths) == len(robot.visual_model.geometryObjects) == 5
    assert {"/pvfc/desired_curve", "/pvfc/ee"} <= set(objects)
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    assert cmds[-1] is anim  # after the objects it moves
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    assert set(robot_paths) <= set(clips)
    # The path grows: one chunk per frame interval (36), each shown from when it is reached.
    chunks = sorted(p for p in objects if re.fullmatch(r"/pvfc/path/\d+", p))
    assert len(chunks) == 36 and chunks[0] not in clips
    appear = []
    for p in chunks[1:]:
        (track,) = clips[p]["tracks"]
        assert track["name"] == ".visible" and track["values"] == [False, True]
        appear.append(np.frombuffer(track["times"].data, dtype=np.float32)[1] / 30.0)
    hidden_at_start = [c["path"] for c in cmds if c["type"] == "set_property"
                       and c["property"] == "visible" and c["value"] is False]
    # [0] is the viewer's axes; the whole path in full colour waits for the page to show it
    # (once played, or in the poster frame), its faint copy is there from the start
    assert hidden_at_start[1:] == ["/pvfc/path/full", *chunks[1:]]
    assert {"/pvfc/path/ghost", "/pvfc/path/full"} <= set(objects)
    assert "/pvfc/path/ghost" not in clips and "/pvfc/path/full" not in clips
    # The overlays (curve, path, marker) are unlit and drawn over the meshes, in this order
    order = {}
    for path in ("/pvfc/desired_curve", "/pvfc/path/ghost", chunks[0], "/pvfc/path/full",
                 "/pvfc/ee"):
        (material,) = objects[path]["object"]["materials"]
        assert material["type"] == "MeshBasicMaterial" and material["depthTest"] is False
        order[path] = objects[path]["object"]["object"]["renderOrder"]
    assert order["/pvfc/desired_curve"] < order["/pvfc/path/ghost"] < order[chunks[0]] \
        == order["/pvfc/path/full"] < order["/pvfc/ee"]
    (ghost,) = objects["/pvfc/path/ghost"]["object"]["materials"]
    assert 0 < ghost["opacity"] < 1
    # Chunk k (k >= 1) appears at the last logged sample before frame k: within one 2 ms step.
    np.testing.assert_allclose(appear, np.arange(1, 36) / 30.0, atol=0.002 + 1e-6)
    # 1.2 s at 30 fps: 37 keyframes; the tip's visual follows the Result's p_world.
    clip = clips[[p for p in robot_paths if p.endswith("tip_0")][0]]
    tip = np.frombuffer(clip["tracks"][0]["values"].data, dtype=np.float32).reshape(-1, 3)
    frames = np.frombuffer(clip["tracks"][0]["times"].data, dtype=np.float32)
    assert clip["fps"] == 30.0 and frames.size == 37
    np.testing.assert_allclose(frames, np.arange(37), atol=1e-5)
    expected = np.column_stack([np.interp(frames / 30.0, res.t, res.p_world[:, i])
                                for i in range(3)])
    # The keyframes interpolate q (then forward kinematics), this interpolates p: they differ
    # by the chord error v^2 dt^2 / (8 r) ~ 3e-6 m for 2 ms samples; float32 adds ~1e-7 m.
    np.testing.assert_allclose(tip, expected, atol=2e-5)
    # Quaternions are unit and continuous.
    quat = np.frombuffer(clip["tracks"][1]["values"].data, dtype=np.float32).reshape(-1, 4)
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-6)
    assert np.all(np.sum(quat[1:] * quat[:-1], axis=1) > 0)


def test_desired_curve_is_embedded_in_the_task_plane(planar, planar_html):
    _, res, field = planar
    cmds = _decode_commands(planar_html.read_text(encoding="utf-8"))
    (curve,) = [c for c in cmds if c["path"] == "/pvfc/desired_curve"]
    pos = curve["object"]["geometries"][0]["data"]["attributes"]["position"]["array"]
    verts = np.frombuffer(pos.data, dtype=np.float32).reshape(-1, 3)
    radius = 0.0035 * 0.8  # tube radius: 0.35 % of the scene size (< 0.8 m)
    # The tube surrounds the circle centre (0.26, *, 0) in the x-z plane at y = p_world[0].
    assert abs(np.mean(verts[:, 1]) - res.p_world[0, 1]) < 1e-6
    r = np.hypot(verts[:, 0] - 0.26, verts[:, 2])
    assert np.all(np.abs(r - 0.085) < 2 * radius)


def test_animation_uncompressed_and_resampled(planar, tmp_path):
    from pvfc.viz import write_animation

    robot, res, field = planar
    path = write_animation(res, robot, field, tmp_path / "a.html", fps=200, max_frames=50,
                           compress=False, loop=False)
    cmds = _decode_commands(path.read_text(encoding="utf-8"))
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    assert anim["options"] == {"play": True, "repetitions": 1}
    clip = anim["animations"][0]["clip"]
    frames = np.frombuffer(clip["tracks"][0]["times"].data, dtype=np.float32)
    # max_frames caps the keyframes: the rate drops to 49 / 1.2 s, playback stays real time.
    assert frames.size == 50 and clip["fps"] == pytest.approx(49 / 1.2)
    assert frames[-1] / clip["fps"] == pytest.approx(1.2, abs=1e-6)


def test_animation_of_a_diverged_run_and_no_visuals(planar, tmp_path):
    from pvfc.viz import write_animation

    robot, res, field = planar
    short = truncated(res, 200, nan_tail=50)
    short.p_world = None  # recomputed from q with the ee_frame
    bare = StandinRobot(robot.name, robot.model, None, "tip", ("x", "z"))
    path = write_animation(short, bare, field, tmp_path / "a.html")
    cmds = _decode_commands(path.read_text(encoding="utf-8"))
    sticks = [c["path"] for c in cmds
              if c["type"] == "set_object" and c["path"].startswith("/pvfc/robot/")]
    # A sphere per joint and a cylinder per link (shoulder->elbow, elbow->tip).
    assert len(sticks) == 4
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    frames = np.frombuffer(anim["animations"][0]["clip"]["tracks"][0]["times"].data, np.float32)
    # Animated up to the last finite sample: 149 samples x 2 ms = 0.298 s -> 9 frames + end.
    assert frames.size == 10


def test_animation_bad_input(planar, tmp_path):
    from pvfc.viz import write_animation

    robot, res, field = planar
    with pytest.raises(VizError, match="fps=0 must be a positive frame rate"):
        write_animation(res, robot, field, tmp_path / "a.html", fps=0)
    allnan = truncated(res, 5, nan_tail=5)
    with pytest.raises(VizError, match="no sample with finite joint positions"):
        write_animation(allnan, robot, field, tmp_path / "a.html")

    class WrongRobot(StandinRobot):
        def to_config(self, q):
            return np.zeros(3)

    wrong = WrongRobot(robot.name, robot.model, robot.visual_model, "tip", ("x", "z"))
    with pytest.raises(VizError, match=r"to_config gave shape \(3,\).*needs \(2,\)"):
        write_animation(res, wrong, field, tmp_path / "a.html")
    assert not (tmp_path / "a.html").exists()


def test_unreadable_mesh_falls_back_with_a_warning(planar, tmp_path, caplog):
    import coal

    from pvfc.viz import write_animation

    robot, res, field = planar
    visual = robot.visual_model.copy()
    # A missing file whose geometry Pinocchio had as a box: drawn as that box.
    missing = pin.GeometryObject(visual.geometryObjects[0])
    missing.name = "missing_mesh"
    missing.meshPath = str(tmp_path / "missing.dae")
    visual.addGeometryObject(missing)
    # A format meshcat cannot read (.ply) with the triangles Pinocchio loaded: drawn as those.
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(1, 3)
    bvh.addTriangle(np.zeros(3), np.array([0.1, 0, 0]), np.array([0, 0, 0.1]))
    bvh.endModel()
    ply = tmp_path / "tri.ply"
    ply.write_text("ply\n")
    tri = pin.GeometryObject("ply_mesh", 1, 0, pin.SE3.Identity(), bvh, str(ply))
    visual.addGeometryObject(tri)
    r2 = StandinRobot(robot.name, robot.model, visual, "tip", ("x", "z"))
    with caplog.at_level("WARNING", logger="pvfc.viz"):
        path = write_animation(truncated(res, 20), r2, field, tmp_path / "a.html")
    messages = [r.getMessage() for r in caplog.records]
    assert any("missing.dae of visual 'missing_mesh'" in m and "its primitive" in m
               for m in messages), messages
    assert any("tri.ply of visual 'ply_mesh'" in m and "triangles" in m for m in messages)
    objects = {c["path"]: c["object"] for c in _decode_commands(path.read_text("utf-8"))
               if c["type"] == "set_object"}
    assert objects["/pvfc/robot/missing_mesh"]["geometries"][0]["type"] == "BoxGeometry"
    geo = objects["/pvfc/robot/ply_mesh"]["geometries"][0]
    assert geo["type"] == "BufferGeometry"
    verts = np.frombuffer(geo["data"]["attributes"]["position"]["array"].data, np.float32)
    np.testing.assert_allclose(verts.reshape(-1, 3), [[0, 0, 0], [0.1, 0, 0], [0, 0, 0.1]],
                               atol=1e-7)


def test_panda_animation_inlines_meshes(panda, tmp_path):
    from pvfc.viz import write_animation

    res, field = panda_result(panda, duration=0.5)
    path = write_animation(res, panda, field, tmp_path / "panda.html")
    text = path.read_text(encoding="utf-8")
    assert external_references(text) == []
    cmds = _decode_commands(text)
    meshes = [c for c in cmds if c["type"] == "set_object" and c["path"].startswith("/pvfc/robot")]
    assert len(meshes) == len(panda.visual_model.geometryObjects) >= 10
    # Every visual of panda is a Collada file, inlined as text with its materials.
    assert all(c["object"]["object"]["type"] == "_meshfile_object" for c in meshes)
    assert all("<COLLADA" in c["object"]["object"]["data"] for c in meshes)
    assert 3e6 < path.stat().st_size < 8e6  # ~10.5 MB of Collada, gzip + base64: ~5.3 MB


def _project(points: np.ndarray, camera: dict, width: int, height: int,
             fov_deg: float = 75.0) -> np.ndarray:
    """Pixel coordinates (u right, v down) of world points [m] seen by the page's camera.

    The oracle is written here from the camera's position and target alone: meshcat's world
    is z-up and three.js's y-up ((x, y, z) -> (x, z, -y)), the camera looks at its target with
    y up, and its perspective has a vertical field of view of 75 degrees (meshcat's default).
    """
    p3 = np.column_stack([points[:, 0], points[:, 2], -points[:, 1]])
    eye, target = np.asarray(camera["position"]), np.asarray(camera["target"])
    fwd = (target - eye) / np.linalg.norm(target - eye)
    side = np.cross(fwd, [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side)
    up = np.cross(side, fwd)
    rel = p3 - eye
    depth = rel @ fwd
    t = np.tan(np.radians(fov_deg) / 2)
    x_ndc = (rel @ side) / (depth * t * width / height)
    y_ndc = (rel @ up) / (depth * t)
    return np.column_stack([(x_ndc + 1) / 2 * width, (1 - y_ndc) / 2 * height])


@pytest.mark.parametrize("axes", [("x", "y", "z"), ("x", "z"), ("y", "z"), ("x", "y")])
@pytest.mark.parametrize("seed", range(4))
def test_camera_fits_the_points_into_the_frame(axes, seed):
    # Issue 25, item 3: the camera frames every point it is given (the arm over the run, the
    # path, the curve) inside the frame that leaves the legend's top band free, and tightly:
    # the scene touches that frame (a camera far away would frame anything). Checked with the
    # projection oracle above (written from the camera's position and target alone), at the
    # narrowest window aspect the framing assumes (4:3) and at a wide one.
    from pvfc.viz import scene

    rng = np.random.default_rng(seed)
    # an elongated cloud (an arm reaching out) far from the origin, and a small one
    pts = rng.normal(size=(300, 3)) * rng.uniform(0.02, 1.0, size=3) + rng.uniform(-2, 2, 3)
    cam = scene._camera(pts, axes)
    for width, height in ((800, 600), (1600, 600)):
        uv = _project(pts, cam, width, height)
        x_ndc = 2 * uv[:, 0] / width - 1
        y_ndc = 1 - 2 * uv[:, 1] / height
        aspect = width / height
        xmax = scene._FRAME_X * scene._ASPECT / aspect  # the x bound scaled to this window
        tol = 1e-9
        assert np.all(np.abs(x_ndc) <= xmax + tol), np.abs(x_ndc).max()
        assert np.all(y_ndc <= scene._FRAME_Y[1] + tol) and np.all(y_ndc >= scene._FRAME_Y[0] - tol)
        if width == 800:  # tight at 4:3: one of the two directions reaches both of its bounds
            # (unless the eye is as near the scene as the camera allows: 0.2 x its radius in
            # front of the nearest point)
            eye = np.array([cam["position"][0], -cam["position"][2], cam["position"][1]])
            target = np.array([cam["target"][0], -cam["target"][2], cam["target"][1]])
            fwd = (target - eye) / np.linalg.norm(target - eye)
            radius = 0.5 * np.linalg.norm(np.ptp(pts, axis=0))
            if np.isclose(((pts - eye) @ fwd).min(), 0.2 * radius):
                continue
            tight_x = np.isclose(x_ndc.max(), xmax) and np.isclose(x_ndc.min(), -xmax)
            tight_y = np.isclose(y_ndc.max(), scene._FRAME_Y[1]) and np.isclose(
                y_ndc.min(), scene._FRAME_Y[0])
            assert tight_x or tight_y, (x_ndc.min(), x_ndc.max(), y_ndc.min(), y_ndc.max())


def test_real_paper_robot(tmp_path):
    from pvfc.robot import load_robot
    from pvfc.viz import write_animation

    robot = load_robot("paper_2link")  # a failure here is a failure, not a skip

    res = planar_result(StandinRobot(robot.name, robot.model, None, robot.ee_frame, ("x", "z")))
    path = write_animation(res, robot, PaperCircleField(), tmp_path / "animation.html")
    cmds = _decode_commands(path.read_text(encoding="utf-8"))
    n_vis = len(robot.visual_model.geometryObjects)
    assert sum(c["path"].startswith("/pvfc/robot/") for c in cmds
               if c["type"] == "set_object") == n_vis
