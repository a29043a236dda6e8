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
