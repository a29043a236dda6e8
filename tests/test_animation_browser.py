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
