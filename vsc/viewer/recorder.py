"""An in-memory meshcat window and the self-contained HTML it renders.

:class:`SceneRecorder` stands in for meshcat's ZMQ window: ``meshcat.Visualizer(window=
SceneRecorder())`` accepts the usual ``set_object`` / ``set_transform`` / ``set_property`` /
``set_animation`` / ``delete`` calls and keeps the latest state of every scene-tree node,
exactly as meshcat's server does, without any socket. ``Visualizer.static_html()`` then
returns one HTML page with meshcat's viewer script and every command (meshes included)
inlined, so the file opens offline.
"""

from __future__ import annotations

import base64
import json
import os
from typing import Any

import umsgpack

_VIEWER_JS = os.path.join(os.path.dirname(__import__("meshcat").__file__), "viewer", "dist",
                          "main.min.js")


def viewer_script() -> str:
    """Return meshcat's three.js viewer (``main.min.js``), safe to inline in ``<script>``."""
    with open(_VIEWER_JS, encoding="utf-8") as handle:
        return handle.read().replace("</script", "<\\/script")


class SceneRecorder:
    """A meshcat window that records the scene in memory instead of sending it to a server.

    Attributes:
        overlay_html: HTML placed over the 3-D view in :meth:`get_scene` (e.g. a legend).
        extra_js: JavaScript run after the scene commands (``viewer`` is defined).
        web_url: Always ``""`` (there is no server).
    """

    web_url = ""

    def __init__(self) -> None:
        self._nodes: dict[str, dict[str, Any]] = {}
        self._animation: bytes | None = None
        self.overlay_html = ""
        self.extra_js = ""

    def _node(self, path: str) -> dict[str, Any]:
        path = "/" + "/".join(p for p in path.split("/") if p)
        if path not in self._nodes:
            self._nodes[path] = {"object": None, "properties": [], "transform": None}
        return self._nodes[path]

    def send(self, command: Any) -> None:
        """Record one meshcat command (the ``meshcat.commands`` objects).

        Args:
            command: A ``SetObject``, ``SetTransform``, ``SetProperty``, ``SetAnimation`` or
                ``Delete``.
        """
        data = command.lower()
        kind = data["type"]
        packed = umsgpack.packb(data)
        if kind == "set_animation":
            self._animation = packed
            return
        path = data["path"]
        if kind == "delete":
            clean = "/" + "/".join(p for p in path.split("/") if p)
            for key in list(self._nodes):
                if clean == "/" or key == clean or key.startswith(clean + "/"):
                    del self._nodes[key]
            return
        node = self._node(path)
        if kind == "set_object":
            node["object"] = packed
            node["properties"] = []
        elif kind == "set_transform":
            node["transform"] = packed
        elif kind == "set_property":
            node["properties"].append(packed)
        else:
            raise ValueError(f"unknown meshcat command {kind!r}")

    def commands(self) -> list[bytes]:
        """The msgpack-encoded commands that rebuild the scene, animation last."""
        out: list[bytes] = []
        for node in self._nodes.values():
            if node["object"] is not None:
                out.append(node["object"])
            out.extend(node["properties"])
            if node["transform"] is not None:
                out.append(node["transform"])
        if self._animation is not None:
            out.append(self._animation)
        return out

    def object_paths(self) -> list[str]:
        """The scene-tree paths that hold an object, in creation order."""
        return [p for p, node in self._nodes.items() if node["object"] is not None]

    def transform(self, path: str) -> list[float] | None:
        """The last 4×4 transform set at ``path`` (column-major list of 16), or None."""
        node = self._nodes.get("/" + "/".join(p for p in path.split("/") if p))
        if node is None or node["transform"] is None:
            return None
        return list(umsgpack.unpackb(node["transform"])["matrix"])

    def wait(self) -> str:
        """Nothing to wait for: the recorder has no browser."""
        return "ok"

    def get_scene(self) -> str:
        """The self-contained HTML page of the recorded scene (what ``static_html()`` returns)."""
        return static_html(self.commands(), overlay_html=self.overlay_html,
                           extra_js=self.extra_js)


def static_html(commands: list[bytes], *, title: str = "vsc", overlay_html: str = "",
                extra_js: str = "") -> str:
    """One HTML page that draws a meshcat scene offline.

    The page inlines meshcat's viewer script and decodes every command synchronously, in
    order; when done it sets ``window.vsc.loaded = true`` and records failing commands in
    ``window.vsc.errors`` (useful for automated checks).

    Args:
        commands: msgpack-encoded meshcat commands (see :meth:`SceneRecorder.commands`).
        title: The page title.
        overlay_html: HTML drawn over the 3-D view.
        extra_js: JavaScript run after the commands.

    Returns:
        The HTML text.
    """
    encoded = json.dumps([base64.b64encode(c).decode("ascii") for c in commands])
    title = (title.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;"))
    return f"""<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
  body {{ margin: 0; }}
  #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
  .vsc-overlay {{ position: absolute; left: 12px; top: 10px; font: 14px sans-serif;
    color: #111; background: rgba(255,255,255,0.8); padding: 8px 10px; border-radius: 6px; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
{overlay_html}
<script>
{viewer_script()}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
window.vsc = {{loaded: false, errors: [], commands: 0}};
(function () {{
  var commands = {encoded};
  for (var i = 0; i < commands.length; i++) {{
    try {{
      var raw = atob(commands[i]);
      var bytes = new Uint8Array(raw.length);
      for (var j = 0; j < raw.length; j++) bytes[j] = raw.charCodeAt(j);
      viewer.handle_command_bytearray(bytes);
      window.vsc.commands += 1;
    }} catch (e) {{
      window.vsc.errors.push(String(e));
    }}
  }}
  commands = null;
{extra_js}
  window.vsc.loaded = true;
}})();
</script>
</body>
</html>
"""
