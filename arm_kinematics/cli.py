"""
``arm-kinematics``: the command line of the package.

Subcommands: ``fk`` (tool pose for five joint angles), ``ik`` (joint angles for a tool
position), ``urdf`` (the configured arm as URDF). Units: metres and radians, frame base_link.
Exit codes: 0 success, 1 no solution / the request failed, 2 bad arguments (a message names
the problem on stderr).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Optional, Sequence

from arm_kinematics import kinematics
from arm_kinematics.config import ArmConfig, ConfigError, default_config
from arm_kinematics.urdf import arm_urdf

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2


class UsageError(Exception):
    """A command-line value is invalid; the message names it."""


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the CLI; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        arm = ArmConfig.from_yaml(args.config) if args.config else default_config()
        return args.run(args, arm)
    except (ConfigError, UsageError) as error:
        print(f'arm-kinematics {args.command}: error: {error}', file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return 130


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog='arm-kinematics',
        description='Kinematics of the 5-joint arm (metres, radians, frame base_link).')
    parser.add_argument('--config', metavar='YAML',
                        help='arm parameter file (default: the packaged config/arm.yaml)')
    commands = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')

    fk = commands.add_parser('fk', help='tool pose in base_link for joint angles [rad]')
    fk.add_argument('q', nargs=5, type=float, metavar='Q',
                    help='joint angles base_yaw shoulder elbow wrist_pitch wrist_roll [rad]')
    fk.add_argument('--json', action='store_true', help='machine-readable output')
    fk.set_defaults(run=run_fk)

    ik = commands.add_parser('ik', help='joint angles [rad] that put the tool at X Y Z [m]')
    ik.add_argument('xyz', nargs=3, type=float, metavar='XYZ', help='tool position X Y Z [m]')
    ik.add_argument('--pitch', type=float, default=kinematics.TOOL_DOWN_PITCH,
                    help='approach pitch shoulder+elbow+wrist_pitch [rad] (default pi/2: down)')
    ik.add_argument('--roll', type=float, default=0.0, help='wrist roll [rad] (default 0)')
    ik.add_argument('--seed', nargs=5, type=float, metavar='Q',
                    help='configuration to stay near [rad]: solutions nearest first')
    ik.add_argument('--all', action='store_true', help='print every solution branch')
    ik.add_argument('--json', action='store_true', help='machine-readable output')
    ik.set_defaults(run=run_ik)

    urdf = commands.add_parser('urdf', help='print the URDF of the configured arm')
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
            'frame_id': 'base_link',
            'joint_names': list(arm.joint_names),
            'joint_positions': list(args.q),
            'position': dict(zip('xyz', position.tolist())),
            'orientation': dict(zip('xyzw', quat.tolist())),
            'matrix': pose.tolist(),
        }))
        return EXIT_OK
    print('tool pose in base_link')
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


def run_urdf(args: argparse.Namespace, arm: ArmConfig) -> int:
    """Print (or write) the URDF."""
    text = arm_urdf(arm)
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
