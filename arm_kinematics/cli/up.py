"""
``arm-kinematics up``: the bring-up on the PyPI stack.

It starts what ``ros2 launch arm_kinematics arm.launch.py`` starts on a ROS install (both read
:mod:`arm_kinematics.bringup`).

Starts every node as its own process, their output on this terminal. Ctrl-C (or SIGTERM)
stops them all and exits 0 when every node stopped cleanly; a node that exits on its own
stops the rest and exits 1.

A terminal's Ctrl-C reaches every process of its foreground group: this one and each node. So
on a signal, each node that has it already (pending, or ignoring more: it is stopping, see
:mod:`arm_kinematics.ros.stopping`) is left alone and the others get it now, all at once; then
one deadline for all of them. A node that took the terminal's signal but has not yet run its
handler looks like one that did not get it and gets a second, which it ignores. From the first
signal on this process ignores further ones as the nodes do, and never restores the handlers:
a late Ctrl-C cannot kill it with a traceback while it reaps the nodes. Once they are reaped it
exits at once (:func:`arm_kinematics.ros.stopping.exit_now`), as each node does.
"""

from __future__ import annotations

import argparse
import pathlib
import signal
import sys
import time
from typing import NoReturn, Sequence

from arm_kinematics import bringup
from arm_kinematics.cli.errors import EXIT_FAILED, EXIT_OK
from arm_kinematics.core.names import JOINT_STATES_TOPIC
from arm_kinematics.ros import stopping

# How often the children are looked at [s].
POLL_S = 0.1
# How long the nodes get to stop before SIGKILL [s]: sysid_node may spend FINISH_TIMEOUT_S (5 s)
# ending a run, writing its bag and fitting; as ros2 launch's SIGTERM then SIGKILL, 5 s each.
STOP_TIMEOUT_S = 10.0


def add_command(commands, parents: Sequence[argparse.ArgumentParser] = ()) -> None:
    """Add ``up`` to the CLI's subparsers (``parents``: shared options such as --config)."""
    up = commands.add_parser(
        'up', parents=list(parents),
        help='start the bring-up (mock arm, fk_node, ik_node, sysid_node); Ctrl-C stops it')
    up.add_argument('--use-sim-time', action='store_true',
                    help=bringup.ARGUMENTS['use_sim_time'][1])
    up.add_argument('--namespace', default='', help=bringup.ARGUMENTS['namespace'][1])
    up.add_argument('--no-mock', action='store_true',
                    help=f'do not start mock_hardware (a real arm provides {JOINT_STATES_TOPIC})')
    up.set_defaults(run=run_up)


def run_up(args: argparse.Namespace, arm) -> NoReturn:
    """Start the nodes, wait for a signal or a node's exit, stop them all; exit the process."""
    stopping.install()
    from ament_index_python.packages import get_package_share_directory
    from arm_kinematics.ros.child import Child

    share = pathlib.Path(get_package_share_directory(bringup.PACKAGE))
    children = []
    try:
        for spec in bringup.nodes(use_mock=not args.no_mock):
            if stopping.requested():
                break
            arguments = bringup.ros_arguments(spec, share, args.use_sim_time, args.namespace,
                                              getattr(args, 'config', None))
            children.append(Child.node(spec.executable, *arguments, terminal=True))
        print('arm-kinematics up: ' + ', '.join(c.label for c in children) +
              ' (Ctrl-C stops them)', file=sys.stderr, flush=True)
        failed = []
        while not failed:
            time.sleep(POLL_S)
            # A signal first: the terminal's Ctrl-C reaches the nodes too, and one of them may
            # be gone before this process (loaded, or asleep) ran its handler.
            if stopping.requested():
                break
            failed = [c for c in children if not c.alive()]
        if stopping.requested():
            code = stop(children, stopping.requested())
        else:
            stopping.ignore()
            for child in failed:
                print(f'arm-kinematics up: {child.label} exited with {child.returncode}; '
                      'stopping the others', file=sys.stderr)
            stop(children, signal.SIGINT)
            code = EXIT_FAILED
    finally:
        stopping.ignore()
        for child in children:
            if child.alive():
                child.kill()
    stopping.exit_now(code)     # every node reaped: nothing left for the interpreter's teardown


def stop(children: list, signum: int) -> int:
    """Give ``signum`` to each child that lacks it, at once; one deadline; EXIT_OK if all 0."""
    for child in children:
        if child.alive() and not has_signal(child.pid, signum):
            child.process.send_signal(signum)
    deadline = time.monotonic() + STOP_TIMEOUT_S
    for child in children:
        if not child.wait(max(0.0, deadline - time.monotonic())):
            child.kill()
    bad = [f'{c.label} ({c.returncode})' for c in children if c.returncode != 0]
    if bad:
        print(f'arm-kinematics up: not stopped cleanly: {", ".join(bad)}', file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def has_signal(pid: int, signum: int) -> bool:
    """
    Return whether process ``pid`` has ``signum`` pending or ignores it (/proc/<pid>/status).

    A node ignores its stop signals once it is stopping; a gone process counts as having it.
    """
    bit = 1 << (signum - 1)
    try:
        with open(f'/proc/{pid}/status') as status:
            masks = dict(line.split(':', 1) for line in status if line.startswith('Sig')
                         or line.startswith('ShdPnd'))
    except OSError:
        return True
    return any(int(masks[key], 16) & bit for key in ('SigPnd', 'ShdPnd', 'SigIgn'))
