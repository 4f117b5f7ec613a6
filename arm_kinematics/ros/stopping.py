"""
Stop signals of the nodes and ``arm-kinematics up``: the first one stops, later ones do nothing.

SIGINT and SIGTERM alike; "later" lasts until the process has exited.

No ROS import, nothing heavy: the console scripts come here first (:func:`node_entry`), so that
a signal arriving while rclpy and the node's modules still load (a second or more) is a clean
stop too: exit 0 at once, since nothing has started. Two root causes make "later ones are
ignored" a disposition of the process, SIG_IGN, rather than a Python handler that does nothing:

* a terminal's Ctrl-C reaches the whole foreground process group, and the launcher
  (``ros2 launch``, ``arm-kinematics up``) may send one more: a node gets two signals;
* CPython 3.11's finalization (``_PySignal_Fini``) resets every signal that has a Python-level
  handler to SIG_DFL, before module teardown and the DDS destructors run; a SIGINT then kills the
  process (exit -2). It leaves SIG_IGN as it is.

Both are handled even when the process started with them ignored (a non-interactive shell's
``cmd &`` ignores SIGINT), as rclpy's own handlers do: scripts stop nodes with ``kill -INT``.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import signal
import sys
import threading
from typing import Callable, NoReturn, Optional

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
# The node modules whose ``main`` the console scripts of the same name run.
NODES_PACKAGE = 'arm_kinematics.nodes'

_received: list[int] = []
_installed = False
_loading = False        # a console script is importing its node: nothing has started yet


def install() -> None:
    """Make SIGINT and SIGTERM request a stop; again is harmless (a request made is kept)."""
    global _installed
    if _installed:
        return
    _installed = True
    for signum in STOP_SIGNALS:
        signal.signal(signum, _on_signal)


def _on_signal(signum: int, _frame: object) -> None:
    # Runs in the main thread between two bytecodes; a second signal before this ran is folded
    # into the same call by CPython, one after it finds SIG_IGN.
    ignore()
    _received.append(signum)
    if _loading:        # no context, no DDS: nothing to stop, and the imports take seconds
        os._exit(0)


def ignore() -> None:
    """Ignore SIGINT and SIGTERM from now on, down to the process' disposition (SIG_IGN)."""
    for signum in STOP_SIGNALS:
        signal.signal(signum, signal.SIG_IGN)


def requested() -> Optional[int]:
    """Return the first stop signal received, or None."""
    return _received[0] if _received else None


def exit_now(code: int) -> NoReturn:
    """
    End the process with ``code`` once its threads are done, without the interpreter's teardown.

    By the time a node's main returns, its node is destroyed and the context shut down: the DDS
    participant and its threads are gone. What CPython's finalization would still do is tear
    down every module (numpy, scipy, Pinocchio: 0.1 s of CPU, 0.5 s on a loaded machine, four
    nodes at once under ``arm-kinematics up``) and wait for Fast DDS's shared-memory watchdog
    (up to 0.1 s). The threads it would join are joined here first: a sysid_node worker still
    writing its bag finishes.
    """
    for thread in threading.enumerate():
        if thread is not threading.current_thread() and not thread.daemon:
            thread.join()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass          # closed, or its reader gone: nothing more to say there
    os._exit(code)


def node_entry(name: str) -> Callable[[], int]:
    """
    Return the console-script entry of node ``name``: handlers first, then its module's main.

    setup.py names ``arm_kinematics.ros.stopping:<node>``; the attribute is made here on demand
    (module ``__getattr__``), so the node list stays where it is written.
    """
    def main() -> int:
        global _loading
        install()
        _loading = True
        module = importlib.import_module(f'{NODES_PACKAGE}.{name}')
        _loading = False
        exit_now(module.main())
    main.__name__ = main.__qualname__ = name
    main.__doc__ = f'Entry point of ``{name}``: stop signals handled, then {name}.main().'
    return main


def __getattr__(name: str) -> Callable[[], int]:
    """``stopping.<node>``: :func:`node_entry` of a module of arm_kinematics.nodes."""
    if name.startswith('_') or importlib.util.find_spec(f'{NODES_PACKAGE}.{name}') is None:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    return node_entry(name)
