"""
``arm-kinematics up``: the bring-up on the PyPI stack.

It starts what ``ros2 launch arm_kinematics arm.launch.py`` starts on a ROS install (both read
:mod:`arm_kinematics.bringup`).

Starts every node as its own process, their output on this terminal. Ctrl-C (or SIGTERM)
stops them all and exits 0 when every node stopped cleanly; a node that exits on its own
stops the rest and exits 1.
"""

from __future__ import annotations

import argparse
import pathlib
import signal
import sys
import time
from typing import Sequence

from arm_kinematics import bringup
from arm_kinematics.cli.errors import EXIT_FAILED, EXIT_OK
from arm_kinematics.core.names import JOINT_STATES_TOPIC

# How often the children are looked at [s]; how long they get to stop before SIGKILL [s].
POLL_S = 0.1
STOP_TIMEOUT_S = 5.0
# After a Ctrl-C at the terminal the children got it too; signal them only if still up then.
GRACE_S = 0.5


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


def run_up(args: argparse.Namespace, arm) -> int:
    """Start the nodes, wait for a signal or a node's exit, stop them all."""
    from ament_index_python.packages import get_package_share_directory
    from arm_kinematics.ros.child import Child

    share = pathlib.Path(get_package_share_directory(bringup.PACKAGE))
    received: list[int] = []
    previous = {s: signal.signal(s, lambda signum, _: received.append(signum))
                for s in (signal.SIGINT, signal.SIGTERM)}
    children = []
    try:
        for spec in bringup.nodes(use_mock=not args.no_mock):
            arguments = bringup.ros_arguments(spec, share, args.use_sim_time, args.namespace,
                                              getattr(args, 'config', None))
            children.append(Child.node(spec.executable, *arguments, terminal=True))
        print('arm-kinematics up: ' + ', '.join(c.label for c in children) +
              ' (Ctrl-C stops them)', file=sys.stderr, flush=True)
        failed = []
        while not received and not failed:
            time.sleep(POLL_S)
            failed = [c for c in children if not c.alive()]
        if not failed:
            return stop(children, received)
        for child in failed:
            print(f'arm-kinematics up: {child.label} exited with {child.returncode}; '
                  'stopping the others', file=sys.stderr)
        stop(children, [signal.SIGINT])
        return EXIT_FAILED
    finally:
        for child in children:
            if child.alive():
                child.kill()
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def stop(children: list, received: list[int]) -> int:
    """Stop every child with the signal received; EXIT_OK if each exited 0."""
    signum = received[0] if received else signal.SIGINT
    if signum == signal.SIGINT:       # a terminal's Ctrl-C reached the whole process group
        deadline = time.monotonic() + GRACE_S
        while time.monotonic() < deadline and any(c.alive() for c in children):
            time.sleep(POLL_S / 10)
    codes = [child.stop(signum, STOP_TIMEOUT_S) for child in children]
    bad = [f'{c.label} ({code})' for c, code in zip(children, codes) if code != 0]
    if bad:
        print(f'arm-kinematics up: not stopped cleanly: {", ".join(bad)}', file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK
