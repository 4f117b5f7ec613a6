"""
A program run as a child process: an installed node (as ``ros2 run`` starts it) or any command.

Its stdout and stderr go to temporary files, never to pipes read at the end (a chatty child
would fill a pipe and block). The kernel kills it if this process dies (PR_SET_PDEATHSIG).
"""

from __future__ import annotations

import ctypes
import os
import pathlib
import signal
import subprocess
import tempfile
from typing import Optional, Sequence

# How long stop() waits for the child to exit before SIGKILL [s].
STOP_TIMEOUT_S = 10.0
_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:   # runs in the child between fork and exec
    ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    # A parent that is stopping ignores its stop signals (ros.stopping); exec would pass that on.
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, signal.SIG_DFL)


def node_executable(name: str, package: str = 'arm_kinematics') -> pathlib.Path:
    """Return the installed executable ``name`` of ``package`` (``lib/<package>/<name>``)."""
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError

    try:
        prefix = pathlib.Path(get_package_prefix(package))
    except PackageNotFoundError:
        raise RuntimeError(f'{package} is not installed (run make setup, '
                           f'then . tools/env.sh)') from None
    path = prefix / 'lib' / package / name
    if not path.is_file():
        raise RuntimeError(f'{path} is not installed (run make setup)')
    return path


class Child:
    """
    A child process; ``stdout()``/``stderr()`` return what it wrote so far.

    ``terminal=True`` lets it write to this process' stdout and stderr instead (as
    ``ros2 launch`` shows its nodes' output); ``stdout()`` and ``stderr()`` are then empty.
    """

    def __init__(self, argv: Sequence[str], env: Optional[dict] = None,
                 stdin: bool = False, label: Optional[str] = None,
                 terminal: bool = False) -> None:
        self.argv = [str(a) for a in argv]
        self.label = label or pathlib.Path(self.argv[0]).name
        self._out = None if terminal else tempfile.TemporaryFile(mode='w+')
        self._err = None if terminal else tempfile.TemporaryFile(mode='w+')
        self.process = subprocess.Popen(
            self.argv, stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
            stdout=self._out, stderr=self._err, env=env if env is not None else os.environ.copy(),
            text=True, preexec_fn=_die_with_parent)

    @classmethod
    def node(cls, executable: str, *ros_args: str, env: Optional[dict] = None,
             prefix: Sequence[str] = (), terminal: bool = False) -> 'Child':
        """Start an installed node with ``--ros-args``; ``prefix`` e.g. ``ip netns exec NAME``."""
        argv = [*prefix, str(node_executable(executable)), '--ros-args', *ros_args]
        return cls(argv, env=env, label=executable, terminal=terminal)

    @property
    def pid(self) -> int:
        """Return the process id (the node's own: the wheels' bootstrap re-executes in place)."""
        return self.process.pid

    @property
    def returncode(self) -> Optional[int]:
        """Return the exit code, or None while it runs."""
        return self.process.poll()

    def alive(self) -> bool:
        """Return True while the process runs."""
        return self.process.poll() is None

    def stdout(self) -> str:
        """Return everything the child printed so far."""
        return _read(self._out)

    def stderr(self) -> str:
        """Return everything the child wrote on stderr so far."""
        return _read(self._err)

    def check_alive(self) -> None:
        """Raise RuntimeError, with the end of its stderr, if the child has exited."""
        if not self.alive():
            raise RuntimeError(f'{self.label} exited with {self.process.returncode}:\n'
                               f'{self.stderr()[-2000:]}')

    def cpu_seconds(self) -> float:
        """Return the child's user + system CPU time so far [s] (0 once it is gone)."""
        try:
            with open(f'/proc/{self.pid}/stat') as file:
                fields = file.read().rsplit(')', 1)[1].split()
        except OSError:
            return 0.0
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')

    def kill(self) -> None:
        """SIGKILL the child (kill -9) and reap it."""
        if self.alive():
            self.process.kill()
        self.process.wait(timeout=STOP_TIMEOUT_S)

    def stop(self, signum: int = signal.SIGINT, timeout: float = STOP_TIMEOUT_S) -> Optional[int]:
        """Send ``signum`` (Ctrl-C), SIGKILL after ``timeout`` [s]; returns the exit code."""
        if self.alive():
            self.process.send_signal(signum)
        if not self.wait(timeout):
            self.kill()
        return self.process.returncode

    def wait(self, timeout: float) -> bool:
        """Wait up to ``timeout`` [s] for the child to exit; returns True if it did."""
        try:
            self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return False
        return True

    def close(self) -> None:
        """Kill the child if it still runs and close its output files."""
        self.kill()
        for output in (self._out, self._err):
            if output is not None:
                output.close()


def _read(output) -> str:
    if output is None:
        return ''
    output.seek(0)
    return output.read()
