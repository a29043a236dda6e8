"""The animation plays offline in a real browser: headless Chromium with the network blocked.

Marker ``browser``: skipped when Chromium is absent, unless ``PVFC_REQUIRE_BROWSER=1`` (CI),
then a missing browser fails. The stand-in robots and results come from ``test_viz``.
"""

from __future__ import annotations

import os
import re

import numpy as np
import pytest

from pvfc.viz import browser

pytestmark = pytest.mark.browser

# test_viz sits in the same folder (pytest puts it on sys.path): reuse its stand-ins.
from test_viz import (  # noqa: E402
    PaperCircleField,
    _decode_commands,
    _project,
    panda_result,
    planar_result,
    planar_robot,
)
from test_viz import panda as panda  # noqa: E402,F401  (the module-scoped fixture)


@pytest.fixture(scope="module")
def chromium():
    exe = browser.find_chromium()
    if exe is None:
        if os.environ.get("PVFC_REQUIRE_BROWSER") == "1":
            pytest.fail("PVFC_REQUIRE_BROWSER=1 but no Chromium found (apt-get install chromium)")
        pytest.skip("Chromium is not installed (apt-get install -y chromium)")
    return exe


def _rgb(path):
    from PIL import Image

    with Image.open(path) as img:
        return np.asarray(img.convert("RGB"), dtype=int)


def _status(dom: str) -> str:
    m = re.search(r'<body[^>]*data-pvfc-status="([^"]*)"', dom)
    return m.group(1) if m else "<no status>"


def test_offline_mode_blocks_the_network(chromium, tmp_path):
    # A page that loads an image from a web server on the loopback interface (the only place
    # a test may send traffic to). Online, the image loads; offline, the browser must not
    # even reach the server.
    import http.server
    import threading

    from PIL import Image

    Image.new("RGB", (4, 4), "red").save(tmp_path / "x.png")
    hits = []

    class Handler(http.server.SimpleHTTPRequestHandler):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, directory=str(tmp_path), **kwargs)

        def do_GET(self):  # noqa: N802 (the http.server API)
            hits.append(self.path)
            super().do_GET()

        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        page = tmp_path / "net.html"
        page.write_text(
            '<!DOCTYPE html><html><body data-img="pending">'
            f'<img src="http://127.0.0.1:{server.server_port}/x.png" '
            "onload=\"document.body.dataset.img='loaded'\" "
            "onerror=\"document.body.dataset.img='blocked'\"></body></html>"
        )
        online = browser.dump_dom(page, budget_ms=3000, offline=False)
        assert 'data-img="loaded"' in online and hits  # the check itself works
        hits.clear()
        offline = browser.dump_dom(page, budget_ms=3000)
        assert 'data-img="blocked"' in offline
        assert hits == []
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=5)


@pytest.fixture(scope="module")
def planar_page(tmp_path_factory):
    from pvfc.viz import write_animation

    folder = tmp_path_factory.mktemp("browser")
    robot = planar_robot(folder)
    return write_animation(planar_result(robot), robot, PaperCircleField(),
                           folder / "animation.html")


def test_animation_loads_offline(chromium, planar_page):
    dom = browser.dump_dom(planar_page, budget_ms=5000)
    assert _status(dom) == "ready"
    assert "<canvas" in dom  # the WebGL renderer's canvas is in the page


def _robot_pixels(shown, hidden, threshold=60):
    """Mask of pixels that change when the robot is hidden (sum of |dRGB| > threshold)."""
    return np.abs(shown - hidden).sum(axis=2) > threshold


def test_robot_is_drawn_and_moves(chromium, planar_page, tmp_path):
    shots = {}
    for name, fragment in (("start", "t=0"), ("hidden", "t=0&hide=pvfc/robot"),
                           ("end", "t=1.2")):
        shots[name] = _rgb(browser.screenshot(
            planar_page, tmp_path / f"{name}.png", fragment=fragment, width=960, height=600,
            budget_ms=5000))
    start, hidden, end = shots["start"], shots["hidden"], shots["end"]
    assert start.shape == (600, 960, 3)
    # Not a blank page: the background gradient, the grid, the curve and the path are drawn.
    assert hidden.std() > 5.0
    robot = _robot_pixels(start, hidden)
    # The stand-in arm covers several per cent of a 960 x 600 view (measured ~5 %); a page
    # that failed to draw it changes nothing.
    assert robot.mean() > 0.01, robot.mean()
    # Drawn in its URDF colours: link 1 is blue (0.1, 0.35, 0.8), link 2 green (0.1, 0.7, 0.2);
    # under Phong shading the dominant channel survives.
    r, g, b = (start[..., i][robot] for i in range(3))
    assert np.count_nonzero((b > r + 60) & (b > g + 30)) > 2000  # blue link pixels
    green = np.count_nonzero((g > r + 60) & (g > b + 30))
    assert green > 2000  # green link pixels
    # That green is the robot's: without it only a few edge pixels of the teal path qualify.
    hr, hg, hb = (hidden[..., i] for i in range(3))
    assert np.count_nonzero((hg > hr + 60) & (hg > hb + 30)) < 0.05 * green
    # At the end of the run the arm is elsewhere: its pixels differ from the start.
    moved = _robot_pixels(start, end) & robot
    assert moved.mean() > 0.3 * robot.mean()


def test_panda_meshes_render(chromium, panda, tmp_path):
    from pvfc.viz import write_animation

    res, field = panda_result(panda, duration=0.3)
    page = write_animation(res, panda, field, tmp_path / "panda.html")
    # Only the robot on the background: the background is a vertical gradient, uniform along
    # each row, so a pixel far from its row's median colour belongs to the robot.
    shot = _rgb(browser.screenshot(
        page, tmp_path / "panda.png", fragment="t=0&hide=Grid,pvfc/desired_curve,pvfc/path,pvfc/ee",
        width=800, height=500, budget_ms=15000))
    background = np.median(shot, axis=1, keepdims=True)
    robot = np.abs(shot - background).sum(axis=2) > 40
    robot[:110, :300] = False  # the info box in the upper left corner
    robot[:30, -260:] = False  # the viewer's control bar
    # The Collada meshes cover a large part of the view (measured ~20 %).
    assert robot.mean() > 0.05, robot.mean()
    # Their materials are white and black: both kinds of pixel appear in the robot.
    dark = shot.sum(axis=2) < 150
    light = shot.min(axis=2) > 200
    assert np.count_nonzero(dark & robot) > 500
    assert np.count_nonzero(light & robot) > 2000


# ------------------------------------------------------------------------------------------
# the poster frame: the whole path, drawn over the meshes in the legend's colours (issue 30)
# ------------------------------------------------------------------------------------------
def _page_config(page) -> dict:
    import json

    text = page.read_text(encoding="utf-8")
    m = re.search(r'<script id="pvfc-config" type="application/json">(.*?)</script>', text, re.S)
    return json.loads(m.group(1).replace("<\\/", "</"))


def _legend_colors(page) -> dict[str, np.ndarray]:
    """The legend's swatch colours (the page's own HTML), by what they stand for."""
    text = page.read_text(encoding="utf-8")
    path = re.search(r'class="sw" style="background:#([0-9a-f]{6})"></span>end-effector path',
                     text)
    ee = re.search(r'class="dot" style="background:#([0-9a-f]{6})"></span>end-effector<', text)
    assert path and ee, "the legend has no path or end-effector swatch"
    return {k: np.array([int(m.group(1)[i:i + 2], 16) for i in (0, 2, 4)])
            for k, m in (("path", path), ("ee", ee))}


def _near(mask: np.ndarray, uv: np.ndarray, radius: int) -> np.ndarray:
    """For each pixel position, whether ``mask`` holds within ``radius`` px of it."""
    h, w = mask.shape
    out = np.zeros(len(uv), dtype=bool)
    for i, (u, v) in enumerate(np.rint(uv).astype(int)):
        lo_u, hi_u, lo_v, hi_v = max(u - radius, 0), min(u + radius + 1, w), \
            max(v - radius, 0), min(v + radius + 1, h)
        out[i] = lo_u < hi_u and lo_v < hi_v and bool(mask[lo_v:hi_v, lo_u:hi_u].any())
    return out


def test_poster_frame_shows_the_whole_path_over_the_meshes(chromium, panda, tmp_path):
    from pvfc.viz import write_animation

    # A small circle (3 cm) 4 cm from the hand: inside the last links' meshes, where a
    # depth-tested path was hidden.
    res, field = panda_result(panda, duration=1.2, radius=0.03, offset=(0.0, 0.04, 0.0))
    page = write_animation(res, panda, field, tmp_path / "panda.html")
    width, height = 900, 600
    poster = _rgb(browser.screenshot(page, tmp_path / "poster.png", fragment="poster",
                                     width=width, height=height, budget_ms=15000))
    colors = _legend_colors(page)

    def colored(img, rgb, tol=24):  # the unlit overlays are drawn in exactly their colour
        return np.abs(img - rgb[None, None, :]).sum(axis=2) <= tol

    path_px = colored(poster, colors["path"])
    uv = _project(np.asarray(res.p_world, dtype=float), _page_config(page)["camera"],
                  width, height)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < width) & (uv[:, 1] >= 0) & (uv[:, 1] < height)
    assert inside.mean() > 0.99  # the camera frames the path
    covered = _near(path_px, uv[inside], radius=3)
    assert covered.mean() >= 0.9, covered.mean()
    # The path's colour is used by nothing else: without the path, (almost) no such pixel.
    hidden = _rgb(browser.screenshot(page, tmp_path / "nopath.png",
                                     fragment="poster&hide=pvfc/path", width=width,
                                     height=height, budget_ms=15000))
    # (the legend's own swatch has that colour too: the info box in the upper left is left out)
    scene_only = np.ones(path_px.shape, dtype=bool)
    scene_only[:120, :420] = False
    assert colored(hidden, colors["path"])[scene_only].sum() < 0.02 * path_px[scene_only].sum()
    # The end-effector marker (at the run's end in the poster) has the legend's colour.
    end = np.rint(uv[inside][-1]).astype(int)
    tip = poster[end[1] - 2:end[1] + 3, end[0] - 2:end[0] + 3].reshape(-1, 3)
    assert (np.abs(tip - colors["ee"]).sum(axis=1) <= 24).mean() > 0.8, (tip, colors["ee"])


def test_whole_path_only_after_playing(chromium, planar_page, tmp_path):
    # At t = 0 only the faint copy of the path is there; at the end, the whole path in full
    # colour; the poster frame is the end.
    colors = _legend_colors(planar_page)
    shots = {name: _rgb(browser.screenshot(planar_page, tmp_path / f"{name}.png",
                                           fragment=frag, width=960, height=600,
                                           budget_ms=5000))
             for name, frag in (("start", "t=0"), ("poster", "poster"))}

    def count(img):
        return int((np.abs(img - colors["path"][None, None, :]).sum(axis=2) <= 24).sum())

    assert count(shots["poster"]) > 2000
    assert count(shots["start"]) < 0.2 * count(shots["poster"])


# ------------------------------------------------------------------------------------------
# a user's URDF without its meshes: the stand-in figure and the field in view (issue 25)
# ------------------------------------------------------------------------------------------
def _standin_urdf(path):
    """A 3-joint arm whose links name mesh files that are not there (a vendor URDF copied
    without its meshes folder): pvfc draws its stick figure."""
    def link(name, m, length):
        i = m * length ** 2 / 12 + 1e-4
        return (f'<link name="{name}"><inertial><origin xyz="0 0 {length / 2}"/>'
                f'<mass value="{m}"/><inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" '
                f'izz="1e-4"/></inertial><visual><geometry>'
                f'<mesh filename="meshes/{name}.obj"/></geometry></visual></link>')

    def joint(name, parent, child, z, axis):
        return (f'<joint name="{name}" type="revolute"><parent link="{parent}"/>'
                f'<child link="{child}"/><origin xyz="0 0 {z}"/><axis xyz="{axis}"/>'
                '<limit lower="-2.5" upper="2.5" effort="50" velocity="3"/></joint>')

    path.write_text("\n".join([
        '<robot name="no_meshes">', '<link name="base"/>',
        link("l1", 2.0, 0.3), joint("j1", "base", "l1", 0.1, "0 0 1"),
        link("l2", 1.5, 0.3), joint("j2", "l1", "l2", 0.3, "1 0 0"),
        link("l3", 1.0, 0.3), joint("j3", "l2", "l3", 0.3, "1 0 0"),
        '<link name="tcp"/><joint name="tcp_fix" type="fixed"><parent link="l3"/>'
        '<child link="tcp"/><origin xyz="0 0 0.39"/></joint>', "</robot>"]))
    return path


def _overlay_boxes(shot: np.ndarray) -> list[tuple[int, int, int, int]]:
    """The page's overlays (the legend, upper left; the viewer's control bar, upper right) as
    (u0, v0, u1, v1) pixel boxes, found in a screenshot with every scene object hidden: the
    background is a vertical gradient, uniform along each row."""
    off = np.abs(shot - np.median(shot, axis=1, keepdims=True)).sum(axis=2) > 30
    boxes = []
    half = shot.shape[1] // 2
    for lo, hi in ((0, half), (half, shot.shape[1])):
        vs, us = np.nonzero(off[:, lo:hi])
        if vs.size:
            boxes.append((lo + us.min(), vs.min(), lo + us.max() + 1, vs.max() + 1))
    return boxes


def test_standin_arm_and_field_are_framed(chromium, tmp_path):
    # A run of a URDF whose meshes are missing: the animation draws the stick figure, and its
    # camera (fitted to the arm over the run, the path and the curve) shows the whole arm and
    # the path, none of it under the legend or the viewer's control bar. Before the camera was
    # fitted (a sphere around the scene's bounding box at a fixed distance factor) the arm's
    # upper joint sat under the legend and the path at the top edge (issue 25, item 3).
    import pinocchio as pin

    from pvfc import api

    urdf = _standin_urdf(tmp_path / "arm.urdf")
    out = tmp_path / "out"
    res = api.run({"robot": {"urdf": str(urdf)},
                   "field": {"type": "circle3d", "center": "auto", "radius": 0.04,
                             "normal": [0, 0, 1]},
                   "simulation": {"mode": "sampled", "control_period": 0.002, "duration": 1.0},
                   "output": {"plots": False, "animation": True}}, out=out)
    page = out / "animation.html"
    drawn = {c["path"] for c in _decode_commands(page.read_text(encoding="utf-8"))
             if c["type"] == "set_object"}
    assert {"/pvfc/robot/joint_j1", "/pvfc/robot/joint_j3"} <= drawn  # the stick figure
    width, height = 900, 600
    shots = {name: _rgb(browser.screenshot(page, tmp_path / f"{name}.png", fragment=frag,
                                           width=width, height=height, budget_ms=8000))
             for name, frag in (("poster", "poster"),
                                ("norobot", "poster&hide=pvfc/robot"),
                                ("empty", "poster&hide=pvfc/robot,pvfc/path,pvfc/ee,"
                                 "pvfc/desired_curve,Grid"))}
    boxes = _overlay_boxes(shots["empty"])
    assert len(boxes) == 2, boxes  # the legend and the control bar

    def visible(uv):
        ok = (uv[:, 0] >= 0) & (uv[:, 0] < width) & (uv[:, 1] >= 0) & (uv[:, 1] < height)
        for u0, v0, u1, v1 in boxes:
            ok &= ~((uv[:, 0] >= u0) & (uv[:, 0] < u1) & (uv[:, 1] >= v0) & (uv[:, 1] < v1))
        return ok

    camera = _page_config(page)["camera"]
    # The arm's link origins (every joint and the tip) over the run, by Pinocchio's forward
    # kinematics of the run's joint positions on the robot pvfc loaded.
    from pvfc.robot import load_robot

    robot = load_robot(urdf=str(urdf))
    model, data = robot.model, robot.model.createData()
    tip = model.getFrameId(robot.ee_frame)
    origins, end = [], None
    for k in range(0, len(res.t), 10):
        pin.framesForwardKinematics(model, data, robot.to_config(res.q[k]))
        pts = [data.oMi[j].translation.copy() for j in range(1, model.njoints)]
        pts.append(data.oMf[tip].translation.copy())
        origins += pts
    pin.framesForwardKinematics(model, data, robot.to_config(res.q[-1]))
    end = np.array([data.oMi[j].translation for j in range(1, model.njoints)]
                   + [data.oMf[tip].translation])
    uv_arm = _project(np.array(origins), camera, width, height)
    assert visible(uv_arm).mean() >= 0.9, visible(uv_arm).mean()
    uv_path = _project(np.asarray(res.p_world, dtype=float), camera, width, height)
    assert visible(uv_path).mean() >= 0.99, visible(uv_path).mean()
    # The scene fills the view (a camera far away would pass the checks above): the arm and
    # the path span at least half the frame's height.
    span = np.ptp(np.vstack([uv_arm, uv_path])[:, 1])
    assert span >= 0.5 * height, span

    # In the picture: the arm is drawn at its final link origins (the poster is the run's end),
    # the path where the oracle puts it, and the arm is not cut by the frame's edges.
    robot_px = _robot_pixels(shots["poster"], shots["norobot"])
    uv_end = _project(end, camera, width, height)
    assert _near(robot_px, uv_end[:-1], radius=4).all(), uv_end  # every joint
    colors = _legend_colors(page)
    u, v = np.rint(uv_end[-1]).astype(int)  # the tip, under the end-effector marker
    marker = shots["poster"][v - 2:v + 3, u - 2:u + 3].reshape(-1, 3)
    assert (np.abs(marker - colors["ee"]).sum(axis=1) <= 24).mean() > 0.8, marker
    path_px = np.abs(shots["poster"] - colors["path"][None, None, :]).sum(axis=2) <= 24
    assert _near(path_px, uv_path, radius=3).mean() >= 0.9
    border = np.concatenate([robot_px[:3].ravel(), robot_px[-3:].ravel(),
                             robot_px[:, :3].ravel(), robot_px[:, -3:].ravel()])
    assert border.mean() < 0.005, border.mean()
