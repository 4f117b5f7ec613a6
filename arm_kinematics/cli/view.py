"""
``arm-kinematics view``: a live 3D view of the arm in the browser (viser), with its controls.

Serves a local page on ``--host`` (127.0.0.1: this machine only) and ``--port`` and prints its
URL. A taken port exits 2 with a message; it never moves to another one (``--port 0`` asks for
any free port). The page's ROS side is one rclpy node in this process, in a thread of its own
(:mod:`arm_kinematics.view.ros_side`). Ctrl-C or SIGTERM stops it: exit 0.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import io
import logging
import signal
import socket
import sys
import threading
from typing import Sequence

from arm_kinematics.cli.errors import EXIT_FAILED, EXIT_OK, UsageError

DEFAULT_PORT = 8080
DEFAULT_HOST = '127.0.0.1'
DEFAULT_FPS = 30.0
MAX_FPS = 120.0
# How often the main thread looks at the drawing and ROS threads [s].
POLL_S = 0.1
# Time given to the web server to close its pages' connections at exit [s]: a browser busy
# drawing can take seconds to answer the close handshake; past this the process exits anyway
# (the kernel closes the sockets, and the pages reconnect to the next server).
SERVER_STOP_S = 0.5


def add_command(commands, parents: Sequence[argparse.ArgumentParser] = ()) -> None:
    """Add ``view`` to the CLI's subparsers (``parents``: shared options such as --config)."""
    view = commands.add_parser(
        'view', parents=list(parents),
        help='a live 3D view of the arm in the browser: targets, joint sliders, estimates')
    view.add_argument('--port', type=int, default=DEFAULT_PORT,
                      help=f'TCP port to serve on (default {DEFAULT_PORT}; 0: any free port); '
                           'a taken port exits 2')
    view.add_argument('--host', default=DEFAULT_HOST,
                      help=f'address to bind (default {DEFAULT_HOST}: this machine only)')
    view.add_argument('--fps', type=float, default=DEFAULT_FPS,
                      help=f'display rate [frames/s] (default {DEFAULT_FPS:g}, at most '
                           f'{MAX_FPS:g}); joint states are decimated to it')
    view.set_defaults(run=run_view)


def check_port_free(host: str, port: int) -> None:
    """Raise UsageError when ``host:port`` cannot be bound (taken, or not this machine's)."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except socket.gaierror as error:
        raise UsageError(f'--host {host}: {error.strerror}') from None
    for family, kind, proto, _, address in infos:
        with socket.socket(family, kind, proto) as probe:
            # As the server's own socket: a port in TIME_WAIT is free to take.
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                probe.bind(address)
            except OSError as error:
                if error.errno != errno.EADDRINUSE:      # e.g. not one of this machine's
                    raise UsageError(f'--host {host}: cannot bind: {error.strerror}') from None
                raise UsageError(f'port {port} on {host} is not free ({error.strerror}): '
                                 'give another with --port (0: any free port)') from None


def run_view(args: argparse.Namespace, arm) -> int:
    """Serve the page until Ctrl-C or SIGTERM; exit 0 then."""
    if not 0 <= args.port <= 65535:
        raise UsageError(f'--port must be 0..65535, got {args.port}')
    if not 1.0 <= args.fps <= MAX_FPS:
        raise UsageError(f'--fps must be 1..{MAX_FPS:g}, got {args.fps}')
    check_port_free(args.host, args.port)
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT,
                                                                     signal.SIGTERM)}
    parts: list = []
    try:
        return _serve(args, arm, stop, parts)
    finally:
        for part in reversed(parts):
            if part is parts[0]:                               # the web server
                stopping = threading.Thread(target=part.stop, name='view-stop', daemon=True)
                with contextlib.redirect_stdout(io.StringIO()):   # viser's "Server stopped"
                    stopping.start()
                    stopping.join(SERVER_STOP_S)
            else:
                part.stop()
        for signum, handler in previous.items():
            signal.signal(signum, handler)


class _DropAbortedHandshakes(logging.Filter):
    """Drop websockets' report of a connection closed before its request (a browser's spare)."""

    def filter(self, record: logging.LogRecord) -> bool:   # noqa: A003 - logging's name
        return record.getMessage() != 'opening handshake failed'


def _serve(args: argparse.Namespace, arm, stop: threading.Event, parts: list) -> int:
    # Imported here: viser and rclpy take a while, and the other commands need neither.
    from arm_kinematics.core.urdf import arm_urdf
    from arm_kinematics.view.app import ViewApp
    from arm_kinematics.view.ros_side import RosThread
    import viser

    logging.getLogger('websockets.server').addFilter(_DropAbortedHandshakes())
    with contextlib.redirect_stdout(io.StringIO()):          # viser prints a banner
        server = viser.ViserServer(host=args.host, port=args.port, verbose=False)
    parts.append(server)
    port = server.get_port()
    if args.port not in (0, port):      # taken in the meantime: viser moved on; we do not
        raise UsageError(f'port {args.port} on {args.host} was taken while starting: '
                         'give another with --port (0: any free port)')
    ros = RosThread(arm)
    parts.append(ros)
    app = ViewApp(server, ros.node, arm, arm_urdf(arm), fps=args.fps)
    parts.append(app)
    ros.start()
    app.start()
    host = f'[{args.host}]' if ':' in args.host else args.host
    print(f'arm-kinematics view: serving http://{host}:{port}/ (Ctrl-C stops it)', flush=True)
    if args.host not in ('127.0.0.1', 'localhost', '::1'):
        print(f'arm-kinematics view: warning: --host {args.host} may let other machines open '
              'the page and move the arm', file=sys.stderr, flush=True)
    while not stop.wait(POLL_S):
        for part, label in ((ros, 'ROS thread'), (app, 'drawing thread')):
            if not part.alive():
                print(f'arm-kinematics view: the {label} stopped: {part.error!r}',
                      file=sys.stderr)
                return EXIT_FAILED
    return EXIT_OK
