"""
``arm-kinematics sysid run``: sysid_node's experiments, as a client of its action.

Sends a RunExperiments goal to ``sysid/run_experiments`` (``--joints``, default every joint;
``--excitation``; ``--record PATH``, a new rosbag2 that sysid_node writes, the path made
absolute here) and prints each feedback on stderr (the phase, ``-`` between phases, the share
of the planned schedule, the stream seconds and samples so far), then the result: the
experiments' and the least-squares table, or with ``--json`` one JSON object (``success``,
``status``, ``message``, and per table ``method`` and ``joints`` by name, each parameter's
``value`` and ``stderr``, NaN as null; a table not fitted is null). The arm moves: clear its
workspace first. Ctrl-C cancels the goal first: the arm holds where it is, and what was
recorded so far is printed. Exit 0 the run succeeded; 1 it failed or was aborted (the reason
on stderr), the goal was rejected (a run is going on), or sysid_node was not there within
``--timeout`` s or went away; 130 after Ctrl-C; 2 bad arguments.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import signal
import sys
import time
from typing import Optional, Sequence

from arm_kinematics.cli.errors import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, UsageError
from arm_kinematics.core.config import finite_or_none
from arm_kinematics.core.names import SYSID_RUN_ACTION
from arm_kinematics.dynamics.per_joint import PARAMETER_NAMES

RUN_TIMEOUT_S = 5.0       # default --timeout: sysid_node found, the goal answered [s]
SPIN_STEP_S = 0.05        # the client looks at Ctrl-C and the server this often [s]
PROG = 'arm-kinematics sysid run'


def add_command(actions, parents: Sequence[argparse.ArgumentParser] = ()) -> None:
    """Add ``run`` to the subcommands of ``sysid``."""
    run = actions.add_parser('run', parents=list(parents),
                             help="drive the arm through sysid_node's experiments (the arm "
                                  'moves) and print both tables')
    run.add_argument('--joints', nargs='+', metavar='NAME',
                     help='joints to identify (default: all)')
    run.add_argument('--excitation', action='store_true',
                     help='also drive a Fourier excitation, fitted by least squares')
    run.add_argument('--record', metavar='PATH',
                     help='keep the recording as a new rosbag2 (mcap) at PATH')
    run.add_argument('--timeout', type=float, default=RUN_TIMEOUT_S,
                     help='seconds to wait for sysid_node and its answers '
                          f'(default {RUN_TIMEOUT_S:g})')
    run.add_argument('--json', action='store_true', help='machine-readable output')
    run.set_defaults(run=run_experiments)


def run_experiments(args: argparse.Namespace, arm) -> int:
    """Send the goal, show its feedback, print its result (see the module docstring)."""
    from arm_kinematics.ros.session import RosSession
    from arm_kinematics_interfaces.action import RunExperiments

    if not (math.isfinite(args.timeout) and args.timeout > 0):
        raise UsageError(f'--timeout must be > 0 s, got {args.timeout}')
    goal = RunExperiments.Goal(
        joints=args.joints or [], excitation=args.excitation,
        record_path=str(pathlib.Path(args.record).absolute()) if args.record else '')
    interrupted: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, _: interrupted.append(signum))
    try:
        with RosSession('arm_kinematics_sysid_run', signal_handlers=False) as ros:
            client = ros.action_client(RunExperiments, SYSID_RUN_ACTION)
            handle = start_goal(ros, client, goal, show_feedback, args.timeout, interrupted,
                                (PROG, SYSID_RUN_ACTION),
                                'sysid_node runs one goal at a time, and one is going on')
            if isinstance(handle, int):
                return handle
            answer = follow(ros, client, handle, interrupted, args.timeout)
    finally:
        signal.signal(signal.SIGINT, previous)
    if answer is None:
        print(f'{PROG}: sysid_node went away before the run ended', file=sys.stderr)
        return EXIT_FAILED
    report(answer, args.json)
    if interrupted:
        return EXIT_INTERRUPTED
    return EXIT_OK if answer.result.success else EXIT_FAILED


def start_goal(ros, client, goal, feedback, timeout: float, interrupted: list,
               who: tuple[str, str], busy: str):
    """
    Send a goal; return its handle, or the exit code after saying why there is none.

    ``who``: the program and the action, to name in the messages; ``busy`` says why a goal
    was rejected.
    """
    prog, action = who
    from arm_kinematics.ros.session import ClientTimeout

    try:
        handle = ros.send_goal(client, goal, feedback, timeout)
    except ClientTimeout as error:
        print(f'{prog}: {action}: {error}', file=sys.stderr)
        return EXIT_INTERRUPTED if interrupted else EXIT_FAILED
    if not handle.accepted:
        print(f'{prog}: goal rejected: {busy}', file=sys.stderr)
        return EXIT_FAILED
    return handle


CANCEL_NOTE = (f'{PROG}: cancelling the run: the arm holds (Ctrl-C again: quit without '
               'waiting for what was recorded)')


def follow(ros, client, handle, interrupted: list, timeout: float, note: str = CANCEL_NOTE):
    """
    Spin until the goal's result (status and result); the first Ctrl-C cancels the goal.

    ``note`` is said on stderr when it does. A second Ctrl-C stops waiting
    (KeyboardInterrupt). None when the server is gone for ``timeout`` s.
    """
    result = handle.get_result_async()
    cancelling = False
    seen = time.monotonic()
    while not result.done():
        if interrupted and not cancelling:
            print(note, file=sys.stderr, flush=True)
            handle.cancel_goal_async()
            cancelling = True
            signal.signal(signal.SIGINT, signal.default_int_handler)
        if client.server_is_ready():
            seen = time.monotonic()
        elif time.monotonic() - seen > timeout:
            return None
        ros.executor.spin_once(timeout_sec=SPIN_STEP_S)
    return result.result()


def show_feedback(feedback) -> None:
    """Print one feedback line on stderr: the phase, the share done, stream seconds, samples."""
    print(f'{PROG}: {feedback.phase or "-":<12} {feedback.progress:6.1%}  '
          f'{feedback.elapsed:7.2f} s  {feedback.samples} samples', file=sys.stderr, flush=True)


def status_name(status: int) -> str:
    """Name a goal's final status (action_msgs/GoalStatus)."""
    from action_msgs.msg import GoalStatus

    return {GoalStatus.STATUS_SUCCEEDED: 'succeeded', GoalStatus.STATUS_CANCELED: 'cancelled',
            GoalStatus.STATUS_ABORTED: 'aborted'}.get(status, f'status {status}')


def report(answer, as_json: bool) -> None:
    """Print the result: both tables (or JSON) on stdout, the outcome and message on stderr."""
    result, status = answer.result, status_name(answer.status)
    tables = {'experiments': result.experiments, 'least_squares': result.least_squares}
    if as_json:
        print(json.dumps({'success': result.success, 'status': status,
                          'message': result.message,
                          **{name: table_dict(t) for name, t in tables.items()}}))
    else:
        for estimates in tables.values():
            if estimates.joints:
                print_estimates(estimates)
    print(f'{PROG}: {status}: {result.message}', file=sys.stderr)


def table_dict(estimates) -> Optional[dict]:
    """Return a DynamicsEstimates message as JSON (None when it holds no joint)."""
    if not estimates.joints:
        return None
    return {'method': estimates.method, 'joints': {
        joint.joint_name: {
            **{name: {'value': finite_or_none(getattr(joint, name)),
                      'stderr': finite_or_none(getattr(joint, name + '_stderr'))}
               for name in PARAMETER_NAMES},
            'r2': finite_or_none(joint.r2), 'rmse': finite_or_none(joint.rmse),
            'samples': joint.samples,
            'warnings': list(joint.warnings)}
        for joint in estimates.joints}}


def print_estimates(estimates) -> None:
    """Print a DynamicsEstimates message: a block per joint, as ``sysid fit`` prints a fit."""
    print(f'method: {estimates.method}')
    for joint in estimates.joints:
        print(f'{joint.joint_name}: r2 {joint.r2:.6f}, rmse {joint.rmse:.3g} N m, '
              f'{joint.samples} samples')
        for name in PARAMETER_NAMES:
            value, stderr = getattr(joint, name), getattr(joint, name + '_stderr')
            if math.isfinite(value):
                print(f'  {name:<12} {value: .6g} ± {stderr:.2g}')
            elif name != 'coulomb':             # Coulomb: NaN when not fitted
                print(f'  {name:<12} not identifiable')
        for warning in joint.warnings:
            print(f'  warning: {warning}')
