"""A small visualizer over any meshcat "window" (a server connection or a recorder).

:class:`Visualizer` is the part of ``meshcat.Visualizer`` vsc uses (path indexing,
``set_object``, ``set_transform``, ``set_property``, ``set_animation``, ``delete``,
``static_html``) over either a :class:`ZmqWindow` (a running meshcat server) or a
:class:`vsc.viewer.recorder.SceneRecorder` (in memory). Unlike ``meshcat.Visualizer`` it
needs neither IPython nor PIL (see :func:`vsc.viewer.light_import`).
"""

from __future__ import annotations

from typing import Any

import meshcat.commands as _commands
import umsgpack
import zmq
from meshcat.path import Path as _Path


class ZmqWindow:
    """A connection to a meshcat server's ZMQ socket (one request, one reply).

    Args:
        zmq_url: The server's address, e.g. ``tcp://127.0.0.1:6000``.
        timeout_ms: How long to wait for each reply in [ms].

    Attributes:
        zmq_url: The address.
    """

    def __init__(self, zmq_url: str, timeout_ms: int = 30000):
        self.zmq_url = zmq_url
        self._context = zmq.Context.instance()
        self.zmq_socket = self._context.socket(zmq.REQ)
        self.zmq_socket.setsockopt(zmq.RCVTIMEO, int(timeout_ms))
        self.zmq_socket.setsockopt(zmq.SNDTIMEO, int(timeout_ms))
        self.zmq_socket.setsockopt(zmq.LINGER, 0)
        self.zmq_socket.connect(zmq_url)

    def send(self, command: Any) -> None:
        """Send one meshcat command and wait for the server's reply.

        Raises:
            zmq.error.Again: If the server does not answer in time.
        """
        data = command.lower()
        self.zmq_socket.send_multipart([data["type"].encode("utf-8"),
                                        data["path"].encode("utf-8"), umsgpack.packb(data)])
        self.zmq_socket.recv()

    def get_scene(self) -> str:
        """The server's static HTML of the current scene."""
        self.zmq_socket.send(b"get_scene")
        return self.zmq_socket.recv().decode("utf-8")

    def close(self) -> None:
        """Close the socket."""
        self.zmq_socket.close(linger=0)


class Visualizer:
    """A meshcat scene-tree path on a window (the subset of ``meshcat.Visualizer`` vsc uses).

    Args:
        window: A :class:`ZmqWindow` or a :class:`~vsc.viewer.recorder.SceneRecorder`.
        path: The path, as a ``meshcat.path.Path``; default ``/meshcat``.
    """

    def __init__(self, window: Any, path: _Path | None = None):
        self.window = window
        self.path = path if path is not None else _Path(("meshcat",))

    def __getitem__(self, path: str) -> Visualizer:
        """The visualizer of a sub-path (a leading ``/`` makes it absolute)."""
        return Visualizer(self.window, self.path.append(path))

    def set_object(self, geometry: Any, material: Any = None) -> None:
        """Set the object at this path (a meshcat ``Object``, or geometry + material)."""
        self.window.send(_commands.SetObject(geometry, material, self.path))

    def set_transform(self, matrix: Any) -> None:
        """Set the 4×4 transform of this path relative to its parent."""
        self.window.send(_commands.SetTransform(matrix, self.path))

    def set_property(self, key: str, value: Any) -> None:
        """Set a property (``color``, ``position``, ``visible``, ...) of this path."""
        self.window.send(_commands.SetProperty(key, value, self.path))

    def set_animation(self, animation: Any, play: bool = True, repetitions: float = 1) -> None:
        """Load a ``meshcat.animation.Animation`` (and start it if ``play``)."""
        self.window.send(_commands.SetAnimation(animation, play=play, repetitions=repetitions))

    def delete(self) -> None:
        """Delete this path and everything below it."""
        self.window.send(_commands.Delete(self.path))

    def static_html(self) -> str:
        """The whole scene as one self-contained HTML page."""
        return self.window.get_scene()
