"""
``arm-kinematics move X Y Z``: motion_node's ``move_to``, as a client of its action.

Sends a MoveTo goal (a PTP motion, or with ``--linear`` the tool point on a straight line;
``--pitch``, ``--roll``, ``--velocity-scaling`` and ``--acceleration-scaling`` in (0, 1]) and
prints the feedback on stderr (the share done, the measured tool point, the tracking error),
then the result: on stdout the outcome, the final position error and the duration (``--json``:
one JSON object: ``success``, ``status``, ``error_code``, ``error``, ``message``,
``feasible_fraction``, ``position_error``, ``duration``, NaN as null), and when it failed
the reason on stderr. The arm moves: clear its workspace first. Ctrl-C cancels the goal first:
the arm stops along its path. Exit 0 reached (the measured tool point within 1 mm, at rest); 1
refused or failed (the reason names why), the goal rejected (another one is active), or
motion_node not there within ``--timeout`` s or gone; 130 after Ctrl-C; 2 bad arguments.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
from typing import Sequence

from arm_kinematics.cli.errors import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, UsageError
from arm_kinematics.cli.sysid_run import follow, start_goal, status_name
from arm_kinematics.core.config import finite_or_none
from arm_kinematics.core.kinematics import TOOL_DOWN_PITCH
from arm_kinematics.core.names import MOVE_TO_ACTION

MOVE_TIMEOUT_S = 5.0      # default --timeout: motion_node found, the goal answered [s]
SPIN_STEP_S = 0.05        # the client looks at Ctrl-C and the server this often [s]
FEEDBACK_EVERY_S = 0.1    # at most one feedback line this often (wall time) [s]
PROG = 'arm-kinematics move'
CANCEL_NOTE = (f'{PROG}: cancelling: the arm stops along its path (Ctrl-C again: quit without '
               'waiting)')


def add_command(commands, parents: Sequence[argparse.ArgumentParser] = ()) -> None:
    """Add ``move`` to the subcommands."""
    move = commands.add_parser(
        'move', parents=list(parents),
        help=f'move the tool to X Y Z [m] through motion_node ({MOVE_TO_ACTION}; the arm moves)')
    move.add_argument('xyz', nargs=3, type=float, metavar='XYZ', help='tool position [m]')
    move.add_argument('--pitch', type=float, default=TOOL_DOWN_PITCH,
                      help='approach pitch [rad] (default pi/2: tool down)')
    move.add_argument('--roll', type=float, default=0.0, help='wrist roll [rad] (default 0)')
    move.add_argument('--linear', action='store_true',
                      help='LIN: the tool point on a straight line (default PTP, joint space)')
    move.add_argument('--velocity-scaling', type=float, default=1.0, metavar='S',
                      help='fraction of the velocity limits, in (0, 1] (default 1)')
    move.add_argument('--acceleration-scaling', type=float, default=1.0, metavar='S',
                      help='fraction of the acceleration limits, in (0, 1] (default 1)')
    move.add_argument('--timeout', type=float, default=MOVE_TIMEOUT_S,
                      help='seconds to wait for motion_node and its answers '
                           f'(default {MOVE_TIMEOUT_S:g})')
    move.add_argument('--json', action='store_true', help='machine-readable output')
    move.set_defaults(run=run_move)


def check_arguments(args: argparse.Namespace) -> None:
    """Raise UsageError naming a bad argument."""
    values = (*args.xyz, args.pitch, args.roll)
    if not all(math.isfinite(v) for v in values):
        raise UsageError(f'X Y Z, --pitch and --roll must be finite, got {list(values)}')
    for name in ('velocity_scaling', 'acceleration_scaling'):
        value = getattr(args, name)
        if not (math.isfinite(value) and 0.0 < value <= 1.0):
            raise UsageError(f'--{name.replace("_", "-")} must be in (0, 1], got {value}')
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        raise UsageError(f'--timeout must be > 0 s, got {args.timeout}')


def run_move(args: argparse.Namespace, arm) -> int:
    """Send the goal, show its feedback, print its result (see the module docstring)."""
    check_arguments(args)
    from arm_kinematics.ros.session import RosSession
    from arm_kinematics_interfaces.action import MoveTo
    from geometry_msgs.msg import Point

    x, y, z = args.xyz
    goal = MoveTo.Goal(target=Point(x=x, y=y, z=z), pitch=args.pitch, roll=args.roll,
                       motion=MoveTo.Goal.LIN if args.linear else MoveTo.Goal.PTP,
                       velocity_scaling=args.velocity_scaling,
                       acceleration_scaling=args.acceleration_scaling)
    interrupted: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, _: interrupted.append(signum))
    try:
        with RosSession('arm_kinematics_move', signal_handlers=False) as ros:
            client = ros.action_client(MoveTo, MOVE_TO_ACTION)
            handle = start_goal(ros, client, goal, FeedbackPrinter(), args.timeout,
                                interrupted, (PROG, MOVE_TO_ACTION),
                                'motion_node runs one goal at a time, and one is active')
            if isinstance(handle, int):
                return handle
            answer = follow(ros, client, handle, interrupted, args.timeout, CANCEL_NOTE)
    finally:
        signal.signal(signal.SIGINT, previous)
    if answer is None:
        print(f'{PROG}: motion_node went away before the goal ended', file=sys.stderr)
        return EXIT_FAILED
    report(answer, MoveTo.Result, args.json)
    if interrupted:
        return EXIT_INTERRUPTED
    return EXIT_OK if answer.result.success else EXIT_FAILED


class FeedbackPrinter:
    """Print a feedback line on stderr, at most every FEEDBACK_EVERY_S (and the last one)."""

    def __init__(self) -> None:
        self.printed = -math.inf

    def __call__(self, feedback) -> None:
        now = time.monotonic()
        if now - self.printed < FEEDBACK_EVERY_S and feedback.progress < 1.0:
            return
        self.printed = now
        p = feedback.tool_point
        print(f'{PROG}: {feedback.progress:6.1%}  tool ({p.x:+.4f}, {p.y:+.4f}, {p.z:+.4f}) m  '
              f'tracking {feedback.tracking_error * 1e3:.2f} mm', file=sys.stderr, flush=True)


def report(answer, result_type, as_json: bool) -> None:
    """Print the result on stdout (or JSON); when it failed, the code and reason on stderr."""
    from arm_kinematics.ros.messages import error_code_name

    result, status = answer.result, status_name(answer.status)
    name = error_code_name(result_type, result.error_code)
    if as_json:
        print(json.dumps({
            'success': result.success, 'status': status, 'error_code': result.error_code,
            'error': name, 'message': result.message,
            'feasible_fraction': finite_or_none(result.feasible_fraction),
            'position_error': finite_or_none(result.position_error),
            'duration': finite_or_none(result.duration)}))
    elif result.success:
        print(f'reached: position error {result.position_error * 1e3:.3f} mm after '
              f'{result.duration:.3f} s')
    else:
        print(f'{status}: {name}')
    if not result.success:
        extra = (f' (feasible fraction {result.feasible_fraction:.3f})'
                 if name == 'PATH_INFEASIBLE' else '')
        print(f'{PROG}: {status}: {name}: {result.message}{extra}', file=sys.stderr)
