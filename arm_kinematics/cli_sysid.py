"""
``arm-kinematics sysid``: identify each joint's I, B and G from a log.

``sysid fit LOG`` reads a rosbag2 (mcap or sqlite3; a directory or a file) or a CSV log and
prints per joint ``inertia`` [kg m^2], ``damping`` [N m s/rad], ``gravity_cos`` and
``gravity_sin`` [N m] (and ``coulomb`` [N m] with ``--coulomb``), each with its standard error,
plus ``r2``, ``rmse`` [N m] and ``samples``. ``--json`` prints the same as one JSON object;
``--plot out.png`` draws measured against predicted torque per joint. A bad log exits 2 with a
message naming the problem; nothing partial is printed.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

from arm_kinematics.identification import fit_log, FitResult, METHODS, torque_prediction
from arm_kinematics.logs import DEFAULT_TOPIC, EFFORT_COMMAND_TOPIC, LogError, read_log

# Show a progress bar only for work that takes longer than this [s].
PROGRESS_AFTER_S = 2.0
PROGRESS_WIDTH = 30


def add_commands(commands) -> None:
    """Add ``sysid`` and its subcommands to the CLI's subparsers."""
    sysid = commands.add_parser('sysid', help='identify joint dynamics from torque/state logs')
    actions = sysid.add_subparsers(dest='action', required=True, metavar='ACTION')
    fit = actions.add_parser('fit', help='fit a rosbag2 (mcap, sqlite3) or CSV log')
    fit.add_argument('log', help='rosbag2 directory or file, or a .csv log')
    fit.add_argument('--joints', nargs='+', metavar='NAME', help='joints to fit (default: all)')
    fit.add_argument('--method', choices=METHODS, default='ls',
                     help="'ls': least squares over any motion (default); 'experiments': the "
                          "derivation's hold / constant velocity / torque step")
    fit.add_argument('--topic', default=DEFAULT_TOPIC, help='joint-state topic in a bag')
    fit.add_argument('--effort-from-command', action='store_true',
                     help=f'take the torque from {EFFORT_COMMAND_TOPIC} instead of effort')
    fit.add_argument('--coulomb', action='store_true', help='also fit Coulomb friction')
    fit.add_argument('--robust', action='store_true', help='Huber weighting against outliers')
    fit.add_argument('--json', action='store_true', help='machine-readable output')
    fit.add_argument('--plot', metavar='PNG', help='draw measured and predicted torque')
    fit.set_defaults(run=run_fit)


class Progress:
    """A progress bar on stderr that appears only once the work has taken a while."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.start = time.monotonic()
        self.shown = False

    def __call__(self, fraction: float) -> None:
        """Update the bar to ``fraction`` (0..1) of the work."""
        if not self.shown and time.monotonic() - self.start < PROGRESS_AFTER_S:
            return
        self.shown = True
        done = int(PROGRESS_WIDTH * min(max(fraction, 0.0), 1.0))
        bar = '#' * done + '.' * (PROGRESS_WIDTH - done)
        print(f'\r{self.label} [{bar}] {100 * fraction:5.1f} %', end='', file=sys.stderr,
              flush=True)

    def close(self) -> None:
        """End the bar's line, if it was shown."""
        if self.shown:
            print(file=sys.stderr)


def run_fit(args: argparse.Namespace, arm) -> int:
    """Fit a log and print the estimates."""
    from arm_kinematics.cli import EXIT_OK, EXIT_USAGE, UsageError

    options = {'topic': args.topic}
    if args.effort_from_command:
        options.update(effort_topic=EFFORT_COMMAND_TOPIC, command_joints=arm.joint_names)
    reading = Progress('reading')
    try:
        log = read_log(args.log, progress=reading, **options)
        reading.close()
        fitting = Progress('fitting')
        result = fit_log(log, method=args.method, joints=args.joints, coulomb=args.coulomb,
                         robust=args.robust, progress=fitting)
        fitting.close()
    except LogError as error:
        print(f'arm-kinematics sysid fit: {error}', file=sys.stderr)
        return EXIT_USAGE
    except (KeyError, ValueError) as error:
        raise UsageError(str(error)) from error
    if args.json:
        print(json.dumps(result.to_dict()))
    else:
        print_table(result)
    if args.plot:
        plot(result, log, args.plot)
    return EXIT_OK


def print_table(result: FitResult) -> None:
    """Print the estimates, one joint per block, with standard errors and warnings."""
    print(f'method: {result.method}')
    for warning in result.warnings:
        print(f'warning: {warning}')
    for fit in result.joints:
        print(f'{fit.joint}: r2 {fit.r2:.6f}, rmse {fit.rmse:.3g} N m, {fit.samples} samples')
        for name, estimate in fit.parameters.items():
            if math.isfinite(estimate.value):
                print(f'  {name:<12} {estimate.value: .6g} ± {estimate.stderr:.2g}')
            else:
                print(f'  {name:<12} not identifiable')
        for warning in fit.warnings:
            print(f'  warning: {warning}')


def plot(result: FitResult, log, path: str) -> None:
    """Write a PNG of measured and predicted torque per joint."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot

    times, measured, predicted = torque_prediction(result, log)
    figure, axes = pyplot.subplots(len(result.joints), 1, sharex=True, squeeze=False,
                                   figsize=(9, 2.2 * len(result.joints)))
    for j, fit in enumerate(result.joints):
        axis = axes[j][0]
        axis.plot(times, measured[:, j], label='measured', linewidth=1.0)
        axis.plot(times, predicted[:, j], label='predicted', linewidth=1.0, linestyle='--')
        axis.set_ylabel(f'{fit.joint}\n[N m]')
        axis.set_title(f'r2 {fit.r2:.4f}', fontsize=8, loc='right')
    axes[0][0].legend(loc='upper left', fontsize=8)
    axes[-1][0].set_xlabel('time [s]')
    figure.suptitle(f'torque, {result.method} fit (filtered as fitted)')
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    pyplot.close(figure)
