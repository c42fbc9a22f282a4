"""A live meshcat viewer on 127.0.0.1 that plays simulation results in real time.

:class:`LiveViewer` starts its own meshcat server in a subprocess (see
:mod:`vsc.viewer._server`): web server and ZMQ socket listen on 127.0.0.1 only, the first
free port from the one asked for is taken, and the process is stopped by :meth:`close`,
by the context manager, at interpreter exit, or by itself when its parent is gone.
"""

from __future__ import annotations

import atexit
import contextlib
import math
import os
import selectors
import subprocess
import sys
import tempfile
import time
import webbrowser
from collections.abc import Callable
from typing import Any

import numpy as np
import zmq

from vsc.exceptions import ParameterError, ViewerError
from vsc.viewer._data import joint_kinds, resolve_arm, trajectory
from vsc.viewer._meshcat import Visualizer, ZmqWindow
from vsc.viewer.animation import default_scale
from vsc.viewer.markers import StiffnessScale
from vsc.viewer.scene import RobotScene

_SERVER_SCRIPT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "_server.py")

#: Seconds to wait for the server process to print its URLs.
START_TIMEOUT: float = 60.0
#: Milliseconds to wait for the server to answer one command.
REPLY_TIMEOUT_MS: int = 30000


class LiveViewer:
    """A meshcat server on 127.0.0.1 and a visualizer connected to it.

    Use it as a context manager (or call :meth:`close`) so the server stops::

        with LiveViewer() as viewer:
            viewer.load(arm, scale)
            viewer.play(results)

    Args:
        port: The first web port to try; taken ports are skipped (the next free one is used).
        verbose: Whether to print the URL when the server is up.
        on_url: Called with the URL when the server is up (instead of printing it).

    Attributes:
        url: The page to open, ``http://127.0.0.1:<port>/static/``.
        port: The web port actually used.
        zmq_url: The server's ZMQ address (``tcp://127.0.0.1:<port>``).
        pid: The server process id.
        visualizer: The connected ``meshcat.Visualizer``.
        scene: The loaded :class:`RobotScene`, or None.

    Raises:
        ParameterError: If ``port`` is not in [1, 65535].
        ViewerError: If the server does not start.
    """

    def __init__(self, port: int = 7000, *, verbose: bool = True,
                 on_url: Callable[[str], None] | None = None):
        if not (isinstance(port, (int, np.integer)) and 1 <= int(port) <= 65535):
            raise ParameterError("port", port, "an integer TCP port in [1, 65535]")
        self._closed = False
        #: Whether a Ctrl-C stopped the last :meth:`play`.
        self.interrupted = False
        self._log = tempfile.TemporaryFile()
        env = dict(os.environ)
        # The server runs as a plain script (vsc itself is not imported there).
        self._proc = subprocess.Popen(
            [sys.executable, "-u", _SERVER_SCRIPT, "--port", str(int(port)),
             "--parent-pid", str(os.getpid())],
            stdout=subprocess.PIPE, stderr=self._log, stdin=subprocess.DEVNULL, env=env,
            start_new_session=True)
        self.pid: int = self._proc.pid
        atexit.register(self.close)
        try:
            lines = self._read_urls()
            self.zmq_url = lines["zmq_url"]
            self.url = lines["web_url"]
            self.port = int(self.url.rsplit(":", 1)[1].split("/")[0])
            self.visualizer = Visualizer(ZmqWindow(self.zmq_url, REPLY_TIMEOUT_MS))
        except BaseException:
            self.close()
            raise
        self.scene: RobotScene | None = None
        if on_url is not None:
            on_url(self.url)
        elif verbose:
            print(f"vsc viewer: open {self.url}", flush=True)

    def _server_log(self) -> str:
        self._log.seek(0)
        return self._log.read().decode("utf-8", "replace")[-2000:]

    def _read_urls(self) -> dict[str, str]:
        found: dict[str, str] = {}
        deadline = time.monotonic() + START_TIMEOUT
        selector = selectors.DefaultSelector()
        selector.register(self._proc.stdout, selectors.EVENT_READ)
        buffer = b""
        try:
            while len(found) < 2:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise ViewerError("the meshcat server did not start within "
                                      f"{START_TIMEOUT:.0f} s", self._server_log())
                if not selector.select(timeout=min(remaining, 0.5)):
                    if self._proc.poll() is not None:
                        raise ViewerError(f"the meshcat server exited with code "
                                          f"{self._proc.returncode}", self._server_log())
                    continue
                chunk = os.read(self._proc.stdout.fileno(), 4096)
                if not chunk:
                    self._proc.wait(timeout=5)
                    raise ViewerError(f"the meshcat server exited with code "
                                      f"{self._proc.returncode}", self._server_log())
                buffer += chunk
                while b"\n" in buffer:
                    line, buffer = buffer.split(b"\n", 1)
                    key, _, value = line.decode("utf-8", "replace").strip().partition("=")
                    if key in ("zmq_url", "web_url"):
                        found[key] = value
        finally:
            selector.close()
        return found

    # -- lifecycle ------------------------------------------------------------------------

    @property
    def closed(self) -> bool:
        """Whether the server has been stopped."""
        return self._closed

    def close(self) -> None:
        """Stop the server process and wait for it (idempotent)."""
        if self._closed:
            return
        self._closed = True
        window = getattr(getattr(self, "visualizer", None), "window", None)
        if window is not None:
            with contextlib.suppress(Exception):
                window.close()
        proc = self._proc
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)
        if proc.stdout is not None:
            proc.stdout.close()
        self._log.close()
        with contextlib.suppress(Exception):
            atexit.unregister(self.close)

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 (interpreter shutdown: modules may be gone)
            pass

    def _check_open(self) -> None:
        if self._closed:
            raise ViewerError("the viewer is closed", "")

    def open_browser(self) -> None:
        """Open :attr:`url` in the default web browser."""
        webbrowser.open(self.url, new=2)

    # -- drawing --------------------------------------------------------------------------

    def _send(self, action, *args: Any) -> None:
        self._check_open()
        try:
            action(*args)
        except zmq.error.Again as err:
            raise ViewerError("the meshcat server did not answer within "
                              f"{REPLY_TIMEOUT_MS / 1000:.0f} s", self._server_log()) from err

    def load(self, arm: Any, scale: StiffnessScale | tuple[float, float] | None = None, *,
             ghost: bool = True, joint_kinds: Any = None) -> RobotScene:
        """Draw an arm (replacing what was drawn before).

        Args:
            arm: A :class:`vsc.arm.Arm`.
            scale: Stiffness colour/size map, a ``(low, high)`` range in [N m/rad], or None
                (no markers).
            ghost: Whether to draw the translucent desired pose.
            joint_kinds: Each joint's kind, "variable", "elastic" or "rigid" (see
                :class:`RobotScene`); None: every joint variable.

        Returns:
            The :class:`RobotScene`.
        """
        self._check_open()
        scene = RobotScene(arm, scale, ghost=ghost, joint_kinds=joint_kinds)
        vis = self.visualizer
        self._send(vis["/vsc"].delete)
        self._send(scene.load, vis)
        self._send(scene.show, vis, np.zeros(scene.n), None, None)
        self.scene = scene
        return scene

    def show(self, q: np.ndarray, k: np.ndarray | None = None,
             q_des: np.ndarray | None = None) -> None:
        """Pose the loaded arm at q, markers at stiffness k, ghost at q_des.

        Raises:
            ViewerError: If nothing is loaded or the viewer is closed.
        """
        if self.scene is None:
            raise ViewerError("nothing is loaded: call load(arm) first", "")
        self._send(self.scene.show, self.visualizer, q, k, q_des)

    def play(self, results: Any, *, speed: float = 1.0, loop: bool | int = False,
             fps: float = 60.0, max_time: float | None = None) -> int:
        """Play a run in real time (times ``speed``), blocking until done.

        Frames are sent at most ``fps`` times per second of wall-clock time; each shows the
        sample at the current playback time, so slow drawing drops frames instead of slowing
        down. Ctrl-C stops the playback (the server keeps running) and sets
        :attr:`interrupted`.

        Args:
            results: A :class:`vsc.simulation.Results` of the loaded arm.
            speed: Playback speed (1 = real time).
            loop: False plays once; True repeats until interrupted; an int repeats that often.
            fps: Highest number of frames sent per second.
            max_time: Stop after this many seconds of wall-clock time (None: no limit).

        Returns:
            The number of frames sent.

        Raises:
            ParameterError: If ``speed`` or ``fps`` is not positive, or the results have
                another number of joints than the loaded arm.
            ViewerError: If nothing is loaded or the viewer is closed.
        """
        if self.scene is None:
            raise ViewerError("nothing is loaded: call load(arm) first", "")
        for name, value in (("speed", speed), ("fps", fps)):
            if not (np.isfinite(value) and value > 0):
                raise ParameterError(name, value, "a positive number")
        traj = trajectory(results)
        if traj.q.shape[1] != self.scene.n:
            raise ParameterError("results.q", f"{traj.q.shape[1]} joints",
                                 f"{self.scene.n} joints, as the loaded arm")
        repeats = math.inf if loop is True else max(1, int(loop) if loop else 1)
        deadline = math.inf if max_time is None else time.monotonic() + float(max_time)
        duration = float(traj.t[-1] - traj.t[0])
        frames = 0
        done = 0
        try:
            while done < repeats:
                start = time.perf_counter()
                while True:
                    elapsed = (time.perf_counter() - start) * speed
                    last = elapsed >= duration
                    i = traj.t.size - 1 if last else int(
                        np.searchsorted(traj.t, traj.t[0] + elapsed, side="right") - 1)
                    k = traj.k[i] if np.all(np.isfinite(traj.k[i])) else None
                    self.show(traj.q[i], k, traj.q_des[i])
                    frames += 1
                    if last or time.monotonic() >= deadline:
                        break
                    wait = 1.0 / fps - (time.perf_counter() - start - elapsed / speed)
                    if wait > 0:
                        time.sleep(wait)
                done += 1
                if time.monotonic() >= deadline:
                    break
        except KeyboardInterrupt:
            self.interrupted = True
        return frames

    def static_html(self) -> str:
        """The server's current scene as one self-contained HTML page (meshcat's export)."""
        self._check_open()
        try:
            return self.visualizer.static_html()
        except zmq.error.Again as err:
            raise ViewerError("the meshcat server did not answer", self._server_log()) from err


def view_results(results: Any, arm: Any = None, open_browser: bool = False, *,
                 port: int = 7000, loop: bool | int = False, speed: float = 1.0,
                 ghost: bool = True, scale: StiffnessScale | None = None,
                 block: bool = True, duration: float | None = None,
                 on_url: Callable[[str], None] | None = None) -> LiveViewer:
    """Show a run in a live meshcat viewer on 127.0.0.1.

    Args:
        results: A :class:`vsc.simulation.Results`.
        arm: The arm; by default loaded from ``results.meta["robot"]``.
        open_browser: Whether to open the page in the default browser.
        port: The first web port to try.
        loop: Passed to :meth:`LiveViewer.play`.
        speed: Playback speed (1 = real time).
        ghost: Whether to draw the translucent desired pose.
        scale: The stiffness colour/size map (default: the range the variable joints' σ and
            σ_des span, else the device's range from the metadata; see
            :func:`vsc.viewer.animation.default_scale`).
        block: If True, play, then keep serving until Ctrl-C (or ``duration``), then stop
            the server. If False, return the open viewer right after loading (the caller
            plays and closes it).
        duration: With ``block``, stop playing and serving after this many seconds of
            wall-clock time (None: until Ctrl-C).
        on_url: Called with the page URL once the server is up (default: print it).

    Returns:
        The :class:`LiveViewer` (closed when ``block``).

    Raises:
        ParameterError: If the arm cannot be resolved or does not match the results.
        ViewerError: If the server does not start.
    """
    arm = resolve_arm(results, arm)
    start = time.monotonic()
    viewer = LiveViewer(port, on_url=on_url)
    try:
        probe = RobotScene(arm, None, ghost=False)
        kinds = joint_kinds(results, probe.n)
        if scale is None:
            scale = default_scale(results, probe.length, kinds)
        traj = trajectory(results)
        viewer.load(arm, scale, ghost=ghost and bool(np.isfinite(traj.q_des).any()),
                    joint_kinds=kinds)
        viewer.show(traj.q[0], traj.k[0] if np.all(np.isfinite(traj.k[0])) else None,
                    traj.q_des[0])
        if open_browser:
            viewer.open_browser()
        if not block:
            return viewer
        left = None if duration is None else max(0.0, start + duration - time.monotonic())
        viewer.play(results, speed=speed, loop=loop, max_time=left)
        if viewer.interrupted:  # one Ctrl-C during the replay stops the viewer
            viewer.close()
            return viewer
        if duration is None:
            print("vsc viewer: playback done; press Ctrl-C to stop the server", flush=True)
        with contextlib.suppress(KeyboardInterrupt):
            while duration is None or time.monotonic() < start + duration:
                time.sleep(0.1)
    except BaseException:
        viewer.close()
        raise
    viewer.close()
    return viewer
