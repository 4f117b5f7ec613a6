"""
``arm-kinematics``: the command line of the package.

Subcommands: ``fk`` (tool pose for five joint angles), ``ik`` (joint angles for a tool
position), ``urdf`` (the configured arm as URDF), ``mock-params`` (the mock arm's true
dynamics), ``sysid fit`` (joint dynamics from a log,
see :mod:`arm_kinematics.cli.sysid`); and, talking to running nodes over ROS (in
place of ``ros2 service call`` / ``ros2 topic echo`` / ``ros2 action send_goal``): ``call-ik``,
``echo-pose``, ``move`` (motion_node's planned motions, :mod:`arm_kinematics.cli.move`) and
``sysid run`` (sysid_node's experiments, :mod:`arm_kinematics.cli.sysid_run`).
Units: metres and radians, frame base_link.
Exit codes: 0 success, 1 no solution / the request failed, 2 bad arguments (a message names
the problem on stderr).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Optional, Sequence

from arm_kinematics.cli import (
    move as cli_move, sysid as cli_sysid, up as cli_up, view as cli_view)
from arm_kinematics.cli.errors import (
    EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE, UsageError)
from arm_kinematics.core import kinematics
from arm_kinematics.core.config import ArmConfig, ConfigError, default_config
from arm_kinematics.core.names import (
    absolute, BASE_FRAME, EE_POSE_TOPIC, MOCK_HARDWARE_NODE, SOLVE_IK_SERVICE, stamp_seconds)
from arm_kinematics.core.urdf import arm_urdf

# Default wait for a service and its answer [s].
DEFAULT_TIMEOUT_S = 5.0


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the CLI; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        arm = ArmConfig.from_yaml(args.config) if args.config else default_config()
        return args.run(args, arm)
    except (ConfigError, UsageError) as error:
        command = ' '.join(filter(None, (args.command, getattr(args, 'action', None))))
        print(f'arm-kinematics {command}: error: {error}', file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog='arm-kinematics',
        description=f'Kinematics of the 5-joint arm (metres, radians, frame {BASE_FRAME}).')
    config_help = 'arm parameter file (default: the packaged config/arm.yaml)'
    parser.add_argument('--config', metavar='YAML', help=config_help)
    # Every command takes --config too, after its name; SUPPRESS keeps the top-level value
    # when the command is not given one.
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument('--config', metavar='YAML', default=argparse.SUPPRESS, help=config_help)
    commands = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')

    fk = commands.add_parser(
        'fk', parents=[common], help=f'tool pose in {BASE_FRAME} for joint angles [rad]')
    fk.add_argument('q', nargs=5, type=float, metavar='Q',
                    help='joint angles base_yaw shoulder elbow wrist_pitch wrist_roll [rad]')
    fk.add_argument('--json', action='store_true', help='machine-readable output')
    fk.set_defaults(run=run_fk)

    ik = commands.add_parser(
        'ik', parents=[common], help='joint angles [rad] that put the tool at X Y Z [m]')
    ik.add_argument('xyz', nargs=3, type=float, metavar='XYZ', help='tool position X Y Z [m]')
    ik.add_argument('--pitch', type=float, default=kinematics.TOOL_DOWN_PITCH,
                    help='approach pitch shoulder+elbow+wrist_pitch [rad] (default pi/2: down)')
    ik.add_argument('--roll', type=float, default=0.0, help='wrist roll [rad] (default 0)')
    ik.add_argument('--seed', nargs=5, type=float, metavar='Q',
                    help='configuration to stay near [rad]: solutions nearest first')
    ik.add_argument('--all', action='store_true', help='print every solution branch')
    ik.add_argument('--json', action='store_true', help='machine-readable output')
    ik.set_defaults(run=run_ik)

    call_ik = commands.add_parser(
        'call-ik', parents=[common],
        help=f'call the running ik_node ({absolute(SOLVE_IK_SERVICE)})')
    call_ik.add_argument('xyz', nargs=3, type=float, metavar='XYZ', help='tool position [m]')
    call_ik.add_argument('--pitch', type=float, default=kinematics.TOOL_DOWN_PITCH,
                         help='approach pitch [rad] (default pi/2: tool down)')
    call_ik.add_argument('--roll', type=float, default=0.0, help='wrist roll [rad]')
    call_ik.add_argument('--all', action='store_true',
                         help='also print every other solution (all_solutions in the request)')
    call_ik.add_argument('--service', default=SOLVE_IK_SERVICE,
                         help=f'service name (default {SOLVE_IK_SERVICE})')
    call_ik.add_argument('--timeout', type=float, default=DEFAULT_TIMEOUT_S,
                         help=f'seconds to wait for the service and its answer '
                              f'(default {DEFAULT_TIMEOUT_S:g})')
    call_ik.add_argument('--json', action='store_true', help='machine-readable output')
    call_ik.set_defaults(run=run_call_ik)

    echo = commands.add_parser(
        'echo-pose', parents=[common],
        help=f'print tool poses from {absolute(EE_POSE_TOPIC)} (fk_node)')
    echo.add_argument('--count', type=int, default=0,
                      help='stop after N poses (default 0: until Ctrl-C)')
    echo.add_argument('--topic', default=EE_POSE_TOPIC,
                      help=f'topic (default {EE_POSE_TOPIC})')
    echo.add_argument('--timeout', type=float, default=None,
                      help='give up (exit 1) after this many seconds without a pose')
    echo.add_argument('--json', action='store_true', help='one JSON object per line')
    echo.set_defaults(run=run_echo_pose)

    truth = commands.add_parser(
        'mock-params', parents=[common],
        help="the mock arm's true dynamics (ground truth for identification)")
    truth.add_argument('--from-file', metavar='YAML', nargs='?', const='',
                       help='read a parameter file instead of asking the running mock '
                            '(default file: the packaged config/mock_hardware.yaml)')
    truth.add_argument('--node', default=absolute(MOCK_HARDWARE_NODE), help='the mock node to ask')
    truth.add_argument('--timeout', type=float, default=DEFAULT_TIMEOUT_S,
                       help=f'seconds to wait for the node (default {DEFAULT_TIMEOUT_S:g})')
    truth.add_argument('--json', action='store_true', help='machine-readable output')
    truth.set_defaults(run=run_mock_params)

    cli_move.add_command(commands, parents=[common])
    cli_sysid.add_commands(commands, parents=[common])
    cli_up.add_command(commands, parents=[common])
    cli_view.add_command(commands, parents=[common])

    urdf = commands.add_parser(
        'urdf', parents=[common], help='print the URDF of the configured arm')
    urdf.add_argument('--output', '-o', metavar='FILE', help='write to FILE instead of stdout')
    urdf.set_defaults(run=run_urdf)
    return parser


def run_fk(args: argparse.Namespace, arm: ArmConfig) -> int:
    """Print the tool pose for the given joint angles."""
    if not all(map(math.isfinite, args.q)):
        raise UsageError(f'joint angles must be finite, got {args.q}')
    pose = kinematics.fk_base_to_tool(args.q, arm)
    position, quat = kinematics.fk_position_quaternion(args.q, arm)
    if args.json:
        print(json.dumps({
            'frame_id': BASE_FRAME,
            'joint_names': list(arm.joint_names),
            'joint_positions': list(args.q),
            'position': dict(zip('xyz', position.tolist())),
            'orientation': dict(zip('xyzw', quat.tolist())),
            'matrix': pose.tolist(),
        }))
        return EXIT_OK
    print(f'tool pose in {BASE_FRAME}')
    print('  position [m]:             ' + _numbers(position))
    print('  orientation (x y z w):    ' + _numbers(quat))
    print('  T_base_tool:')
    for row in pose:
        print('    ' + _numbers(row))
    return EXIT_OK


def run_ik(args: argparse.Namespace, arm: ArmConfig) -> int:
    """Print the joint solutions for a tool position."""
    if args.seed is not None and not all(map(math.isfinite, args.seed)):
        raise UsageError(f'--seed must be 5 finite joint angles, got {args.seed}')
    result = kinematics.ik(args.xyz, arm, pitch=args.pitch, roll=args.roll, seed=args.seed)
    solutions = result.solutions if args.all else result.solutions[:1]
    if args.json:
        print(json.dumps({
            'success': result.ok,
            'status': result.status.name,
            'error_code': int(result.status),
            'message': result.message,
            'joint_names': list(arm.joint_names),
            'solutions': [{'branch': s.branch.name, 'positions': s.q.tolist()} for s in solutions],
        }))
    elif not result.ok:
        print(f'arm-kinematics ik: {result.status.name}: {result.message}', file=sys.stderr)
    else:
        width = max(map(len, arm.joint_names))
        for solution in solutions:
            print(f'{solution.branch.name}:')
            for name, value in zip(arm.joint_names, solution.q):
                print(f'  {name:<{width}} {value: .12f} rad')
    return EXIT_OK if result.ok else EXIT_FAILED


def run_call_ik(args: argparse.Namespace, arm: ArmConfig) -> int:
    """Call /solve_ik of a running ik_node and print its answer."""
    from arm_kinematics.ros.messages import error_code_name
    from arm_kinematics.ros.session import ClientTimeout, RosSession
    from arm_kinematics_interfaces.srv import SolveIK
    from geometry_msgs.msg import Point

    if not args.timeout > 0:
        raise UsageError(f'--timeout must be > 0 s, got {args.timeout}')
    x, y, z = args.xyz
    request = SolveIK.Request(target=Point(x=x, y=y, z=z), pitch=args.pitch, roll=args.roll,
                              all_solutions=args.all)
    with RosSession('arm_kinematics_call_ik') as ros:
        try:
            response = ros.call(ros.client(SolveIK, args.service), request, args.timeout)
        except ClientTimeout as error:
            print(f'arm-kinematics call-ik: {error}', file=sys.stderr)
            return EXIT_FAILED
    code_name = error_code_name(SolveIK.Response, response.error_code)
    if args.json:
        print(json.dumps({
            'success': response.success,
            'error_code': response.error_code,
            'status': code_name,
            'message': response.message,
            'joint_names': list(response.joint_names),
            'positions': list(response.positions),
            'alternatives': [list(a.position) for a in response.alternatives],
        }))
    elif response.success:
        solutions = [(a.name, a.position) for a in response.alternatives] or [
            (response.joint_names, response.positions)]
        for index, (names, positions) in enumerate(solutions):
            if args.all:
                print('solution:' if index == 0 else f'alternative {index}:')
            for name, value in zip(names, positions):
                print(f'{"  " * args.all}{name:<12} {value: .12f} rad')
    else:
        print(f'arm-kinematics call-ik: {code_name}: {response.message}', file=sys.stderr)
    return EXIT_OK if response.success else EXIT_FAILED


def run_echo_pose(args: argparse.Namespace, arm: ArmConfig) -> int:
    """Print poses from the pose topic, one per line."""
    from arm_kinematics.ros.session import RosSession
    from geometry_msgs.msg import PoseStamped

    if args.count < 0:
        raise UsageError(f'--count must be >= 0, got {args.count}')

    def show(message: PoseStamped) -> None:
        p, o = message.pose.position, message.pose.orientation
        stamp = stamp_seconds(message.header.stamp)
        if args.json:
            print(json.dumps({'stamp': stamp, 'frame_id': message.header.frame_id,
                              'position': {'x': p.x, 'y': p.y, 'z': p.z},
                              'orientation': {'x': o.x, 'y': o.y, 'z': o.z, 'w': o.w}}),
                  flush=True)
        else:
            print(f'{stamp:.6f} {message.header.frame_id} position [m] '
                  f'{p.x: .6f} {p.y: .6f} {p.z: .6f} orientation (x y z w) '
                  f'{o.x: .6f} {o.y: .6f} {o.z: .6f} {o.w: .6f}', flush=True)

    with RosSession('arm_kinematics_echo_pose') as ros:
        poses = ros.collect(PoseStamped, args.topic, callback=show)
        while args.count == 0 or len(poses) < args.count:
            seen = len(poses)
            if not ros.spin_until(lambda: len(poses) > seen,
                                  args.timeout if args.timeout else float('inf')):
                print(f'arm-kinematics echo-pose: no pose on {args.topic} within '
                      f'{args.timeout:g} s', file=sys.stderr)
                return EXIT_FAILED
    return EXIT_OK


def run_mock_params(args: argparse.Namespace, arm: ArmConfig) -> int:
    """Print the true dynamics of the running mock (or of a parameter file)."""
    from arm_kinematics.dynamics.per_joint import load_dynamics, PARAMETER_NAMES
    from arm_kinematics.dynamics.rigid_body import load_true_inertials
    from arm_kinematics.dynamics.report import format_ground_truth
    from arm_kinematics.dynamics.simulation import load_plant_model
    from arm_kinematics.ros.mock_truth import MockTruth

    if args.from_file is not None:
        path = args.from_file or None
        truth = MockTruth(load_plant_model(path), load_dynamics(path), load_true_inertials(path))
    else:
        from arm_kinematics.ros.mock_truth import read_truth
        from arm_kinematics.ros.session import RosSession

        try:
            with RosSession('arm_kinematics_mock_params') as ros:
                truth = read_truth(ros, arm, target=args.node, timeout=args.timeout)
        except ConfigError as error:
            print(f'arm-kinematics mock-params: {error}', file=sys.stderr)
            return EXIT_FAILED
    if args.json:
        per_joint = truth.per_joint(arm)
        print(json.dumps({
            'joint_names': list(arm.joint_names), 'model': truth.model,
            **{name: list(getattr(truth.dynamics, name)) for name in PARAMETER_NAMES},
            'inertials': truth.inertials.to_parameters(),
            'per_joint_at_hold_pose': {name: list(getattr(per_joint, name))
                                       for name in PARAMETER_NAMES}}))
    else:
        print(format_ground_truth(truth.dynamics, arm, inertials=truth.inertials,
                                  model=truth.model))
    return EXIT_OK


def run_urdf(args: argparse.Namespace, arm: ArmConfig) -> int:
    """Print (or write) the URDF: --config's arm, with its inertials (default: the packaged)."""
    from arm_kinematics.core.inertials import load_inertials

    text = arm_urdf(arm, load_inertials(args.config) if args.config else None)
    if args.output:
        try:
            with open(args.output, 'w') as stream:
                stream.write(text)
        except OSError as error:
            raise UsageError(f'cannot write {args.output}: {error}') from error
    else:
        sys.stdout.write(text)
    return EXIT_OK


def _numbers(values: Sequence[float]) -> str:
    return ' '.join(f'{v: .12f}' for v in values)


if __name__ == '__main__':
    sys.exit(main())
