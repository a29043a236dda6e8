"""Writing the animation's self-contained HTML page from a scene's encoded commands.

``meshcat.Visualizer`` normally sends its commands over ZeroMQ to a server, and its
``static_html()`` asks that server for a page holding the viewer bundle
(``meshcat/viewer/dist/main.min.js``) and the recorded commands replayed through
``viewer.handle_command_bytearray``. This module builds that page directly:

- the viewer bundle is inlined from the installed meshcat package (found without importing
  meshcat, so neither ZeroMQ nor IPython is loaded);
- the commands are length-prefixed msgpack messages, gzip-compressed and base64-encoded into
  the page (``compress=True``, decoded with the browser's ``DecompressionStream``), or one
  base64 string per command (``compress=False``, for old browsers);
- a Content-Security-Policy in the page forbids every fetch except ``data:``/``blob:``, so it
  plays offline from the file alone and references nothing outside itself;
- the file is written atomically (temporary file + ``os.replace``).
"""

from __future__ import annotations

import base64
import gzip
import html
import importlib.util
import json
import struct
from pathlib import Path
from typing import Any

from pvfc._atomic import atomic_open
from pvfc.exceptions import VizError

__all__ = ["viewer_bundle_path"]


def viewer_bundle_path() -> Path:
    """Locate meshcat's JavaScript viewer bundle ``meshcat/viewer/dist/main.min.js``.

    The package is found with ``importlib.util.find_spec`` (it is not imported).

    Raises:
        VizError: meshcat is not installed or its bundle is missing.
    """
    spec = importlib.util.find_spec("meshcat")
    if spec is None or not spec.submodule_search_locations:
        raise VizError("the meshcat package is not installed; it ships the 3-D viewer bundle")
    for location in spec.submodule_search_locations:
        bundle = Path(location) / "viewer" / "dist" / "main.min.js"
        if bundle.is_file():
            return bundle
    raise VizError(
        "meshcat's viewer bundle viewer/dist/main.min.js is missing from "
        f"{list(spec.submodule_search_locations)}; reinstall meshcat"
    )


# ------------------------------------------------------------------------------------------
# the page
# ------------------------------------------------------------------------------------------
_CSP = (
    "default-src 'none'; script-src 'unsafe-inline' 'unsafe-eval'; style-src 'unsafe-inline'; "
    "img-src data: blob:; connect-src data: blob:; worker-src blob:; media-src data: blob:"
)

_PAGE_JS = r"""
(function () {
  "use strict";
  var config = JSON.parse(document.getElementById("pvfc-config").textContent);
  var status = document.getElementById("pvfc-status");
  function report(text, isError) {
    document.body.setAttribute("data-pvfc-status", text);
    status.textContent = text;
    status.style.color = isError ? "#b00000" : "#444";
  }
  var viewer;
  try {
    viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
    window.viewer = viewer;
  } catch (e) {
    report("error: the 3-D viewer could not start (" + e + ")", true);
    return;
  }
  function bytesOf(b64) {
    var bin = atob(b64), out = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out;
  }
  function runStream(buffer) {
    var view = new DataView(buffer), off = 0, count = 0;
    while (off + 4 <= buffer.byteLength) {
      var len = view.getUint32(off);
      off += 4;
      viewer.handle_command_bytearray(new Uint8Array(buffer.slice(off, off + len)));
      off += len;
      count++;
    }
    return count;
  }
  function finish(count) {
    var cam = config.camera;
    viewer.camera.position.set(cam.position[0], cam.position[1], cam.position[2]);
    viewer.controls.target.set(cam.target[0], cam.target[1], cam.target[2]);
    viewer.controls.update();
    var params = new URLSearchParams(window.location.hash.replace(/^#/, ""));
    var animator = viewer.animator;
    // The whole path in full colour once the animation has played (its first loop, or its
    // end), and in the poster frame: the animation paused at its end.
    var wholeShown = false;
    function showWholePath() {
      if (wholeShown || !config.path_full) return;
      wholeShown = true;
      viewer.set_property(config.path_full.split("/"), "visible", true);
      viewer.set_dirty();
    }
    if (animator && animator.mixer && animator.mixer.addEventListener) {
      animator.mixer.addEventListener("loop", showWholePath);
      animator.mixer.addEventListener("finished", showWholePath);
    }
    if (params.has("hide")) {
      params.get("hide").split(",").forEach(function (p) {
        var parts = p.split("/").filter(function (x) { return x.length > 0; });
        if (parts.length) viewer.set_property(parts, "visible", false);
      });
    }
    // Seeking to the very end of a repeating clip wraps it to its start: stop 0.1 ms short.
    var last = Math.max(0, config.duration - 1e-4);
    if (params.has("poster") && animator) {
      animator.pause();
      animator.seek(last);
      showWholePath();
    } else if (params.has("t") && animator) {
      var t = parseFloat(params.get("t"));
      if (isFinite(t)) {
        animator.pause();
        animator.seek(Math.min(t, last));
        if (t >= last) showWholePath();
      }
    }
    viewer.set_dirty();
    report("ready", false);
    status.textContent = "";
  }
  try {
    var scene = document.getElementById("pvfc-scene");
    var encoding = scene.getAttribute("data-encoding");
    if (encoding === "base64-list") {
      var list = JSON.parse(scene.textContent), n = 0;
      list.forEach(function (b64) { viewer.handle_command_bytearray(bytesOf(b64)); n++; });
      finish(n);
    } else if (typeof DecompressionStream === "undefined") {
      report("error: this browser has no DecompressionStream; write the animation with " +
             "compress=False", true);
    } else {
      var packed = bytesOf(scene.textContent.replace(/\s+/g, ""));
      var stream = new Blob([packed]).stream().pipeThrough(new DecompressionStream("gzip"));
      new Response(stream).arrayBuffer().then(function (buf) {
        try { finish(runStream(buf)); } catch (e) { report("error: " + e, true); }
      }, function (e) { report("error: " + e, true); });
    }
  } catch (e) {
    report("error: " + e, true);
  }
})();
"""

_PAGE_CSS = """
body { margin: 0; font-family: sans-serif; }
#meshcat-pane { width: 100vw; height: 100vh; overflow: hidden; }
#pvfc-info { position: absolute; left: 10px; top: 8px; padding: 6px 10px; font-size: 13px;
  color: #222; background: rgba(255, 255, 255, 0.78); border-radius: 4px; line-height: 1.45;
  pointer-events: none; }
#pvfc-info .sw { display: inline-block; width: 18px; height: 4px; margin: 0 6px 3px 0;
  vertical-align: middle; }
#pvfc-info .dot { display: inline-block; width: 9px; height: 9px; border-radius: 50%;
  margin: 0 6px 0 4px; vertical-align: middle; }
#pvfc-status { font-size: 12px; }
"""


def _render_page(commands: list[bytes], config: dict[str, Any], compress: bool) -> str:
    bundle = viewer_bundle_path().read_text(encoding="utf-8")
    bundle = bundle.replace("</script", "<\\/script")  # cannot end the inline script early
    if compress:
        stream = b"".join(struct.pack(">I", len(c)) + c for c in commands)
        payload = base64.b64encode(gzip.compress(stream, compresslevel=6, mtime=0)).decode()
        lines = [payload[i:i + 4096] for i in range(0, len(payload), 4096)]
        scene_block = ('<script id="pvfc-scene" type="application/octet-stream" '
                       'data-encoding="gzip-base64">\n' + "\n".join(lines) + "\n</script>")
    else:
        payload = json.dumps([base64.b64encode(c).decode() for c in commands])
        scene_block = ('<script id="pvfc-scene" type="application/json" '
                       'data-encoding="base64-list">' + payload + "</script>")
    config_json = json.dumps(config).replace("</", "<\\/")
    colors = config["colors"]
    legend = [f"<b>{html.escape(config['title'])}</b>"]
    if config.get("has_curve"):
        legend.append(f'<span class="sw" style="background:{colors["curve"]}"></span>'
                      + html.escape(config.get("curve_label", "desired curve")))
    if config.get("has_path"):
        legend.append(f'<span class="sw" style="background:{colors["path"]}"></span>'
                      "end-effector path (faint: the whole run)"
                      f'<span class="dot" style="background:{colors["ee"]}"></span>end-effector')
    legend.append(f"{config['duration']:.2f} s, {config['frames']} frames at "
                  f"{config['fps']:.3g} fps" + (", diverged" if config.get("diverged") else ""))
    info = "<br>".join(legend)
    return "\n".join([
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        f'<meta http-equiv="Content-Security-Policy" content="{_CSP}">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(config['title'])}</title>",
        f"<style>{_PAGE_CSS}</style>",
        "</head>",
        '<body data-pvfc-status="loading">',
        '<div id="meshcat-pane"></div>',
        f'<div id="pvfc-info">{info}<br><span id="pvfc-status">loading...</span></div>',
        f'<script id="pvfc-config" type="application/json">{config_json}</script>',
        scene_block,
        "<script>", bundle, "</script>",
        "<script>", _PAGE_JS, "</script>",
        "</body>",
        "</html>",
        "",
    ])


def _write_atomic(target: Path, data: bytes) -> None:
    """Write ``data`` to ``target`` through a temporary file in the same folder."""
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with atomic_open(target, "wb") as fh:
            fh.write(data)
    except OSError as exc:
        raise VizError(f"cannot write the animation {target}: {exc}") from exc
