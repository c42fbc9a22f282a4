"""The meshcat server process of :class:`vsc.viewer.LiveViewer`, bound to 127.0.0.1 only.

meshcat 0.3.2's ``ZMQWebSocketBridge`` binds its ZMQ socket to the host it is given but
starts its tornado web server with ``app.listen(port)``, i.e. on every interface. This
module runs the same bridge with the web server's ``listen`` bound to the loopback address,
tries successive ports when one is taken, and exits when its parent process is gone (so a
crashed or killed parent leaves no orphan server).

Run as a script, ``python .../vsc/viewer/_server.py --port 7000 --parent-pid PID`` (so
that vsc itself is not imported); it prints ``zmq_url=...`` and ``web_url=...`` on its
first two lines of standard output.
"""

from __future__ import annotations

import argparse
import os
import sys

#: The only address the server listens on.
HOST: str = "127.0.0.1"
#: How many successive ports are tried for the web server.
PORT_ATTEMPTS: int = 100


def _make_bridge(port: int):
    if __package__:
        from vsc.viewer._light import light_import
    else:
        from _light import light_import  # run as a script: this folder is sys.path[0]
    light_import()
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class LoopbackBridge(ZMQWebSocketBridge):
        """meshcat's bridge with its web server bound to :data:`HOST`, first free port."""

        def make_app(self):
            app = super().make_app()
            listen = app.listen

            def listen_loopback(first_port: int, **kwargs):
                errors = []
                for candidate in range(first_port, first_port + PORT_ATTEMPTS):
                    try:
                        server = listen(candidate, address=HOST, **kwargs)
                    except OSError as err:
                        errors.append(f"{candidate}: {err.strerror}")
                        continue
                    self.bound_port = candidate
                    return server
                raise OSError(f"no free port in [{first_port}, {first_port + PORT_ATTEMPTS})"
                              f" on {HOST}: " + "; ".join(errors[-3:]))

            app.listen = listen_loopback
            return app

    bridge = LoopbackBridge(zmq_url=None, host=HOST, port=port)
    bridge.fileserver_port = bridge.bound_port
    bridge.web_url = f"http://{HOST}:{bridge.bound_port}/static/"
    return bridge


def _parent_alive(pid: int) -> bool:
    if pid <= 0:
        return True
    if os.getppid() != pid:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def main(argv: list[str] | None = None) -> int:
    """Start the loopback meshcat server and serve until stopped or orphaned."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--port", type=int, default=7000, help="first web port to try")
    parser.add_argument("--parent-pid", type=int, default=0,
                        help="exit when this process is gone (0: never)")
    args = parser.parse_args(argv)
    bridge = _make_bridge(args.port)
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    # Anything printed later goes to stderr, so the parent never has to drain stdout.
    sys.stdout = sys.stderr

    import tornado.ioloop

    def check_parent() -> None:
        if not _parent_alive(args.parent_pid):
            bridge.ioloop.stop()

    tornado.ioloop.PeriodicCallback(check_parent, 250).start()
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
