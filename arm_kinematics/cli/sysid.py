"""
``arm-kinematics sysid``: identify the arm's dynamics from a log, predict with it, or record one.

``sysid fit LOG`` reads a rosbag2 (mcap or sqlite3; a directory or a file) or a CSV log. With
``--model per-joint`` (the default, doc/derivation.md's model) it prints per joint ``inertia`` [kg
m^2], ``damping`` [N m s/rad], ``gravity_cos`` and ``gravity_sin`` [N m] (and ``coulomb`` [N m]
with ``--coulomb``), each with its standard error, plus ``r2``, ``rmse`` [N m], the
cross-validated error and ``samples``, and a ``coupling:`` warning when other joints moved.
With ``--model rigid-body`` it fits the whole arm (every joint; the kinematics of ``--config``
or ``--urdf``) and prints its base parameters with standard errors and what each combines, the
condition number and r2, rmse per joint; ``--consistent`` constrains every link to a physical
body and ``--urdf-out`` then writes the URDF with the identified inertials. ``--save M.yaml``
writes the model, ``--validate LOG2`` predicts a second log and prints the torque error per
joint. ``--json`` prints the same as one JSON object; ``--plot out.png`` draws measured against
predicted torque per joint. ``sysid predict M.yaml LOG --csv OUT.csv`` writes the predicted
torque of every sample (``time,<joint>_effort,...``; NaN where no acceleration can be formed),
``--json`` the error against the log's effort. A bad log, model file or URDF, or options that
do not go with the model, exit 2 with a message naming the problem; nothing partial is printed.

``sysid record`` records a bag, optionally exciting the arm
(:mod:`arm_kinematics.cli.sysid_record`).

``sysid run`` drives the arm through sysid_node's experiments, a client of its action
(:mod:`arm_kinematics.cli.sysid_run`).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
from typing import Optional, Sequence

from arm_kinematics.cli import sysid_record, sysid_run
from arm_kinematics.cli.errors import EXIT_OK, EXIT_USAGE, UsageError
from arm_kinematics.core.registry import kind_name
from arm_kinematics.core.urdf import arm_urdf, replace_inertials
from arm_kinematics.identification import model_file, rigid_body as rb, transmission as tr
from arm_kinematics.identification.consistent import ConsistencyError
from arm_kinematics.identification.models import DEFAULT_MODEL, MODELS
from arm_kinematics.identification.per_joint import METHODS
from arm_kinematics.logs.joint_log import DEFAULT_EFFORT_TOPIC, DEFAULT_TOPIC, LogError, read_log

# Show a progress bar only for work that takes longer than this [s].
PROGRESS_AFTER_S = 2.0


def add_commands(commands, parents: Sequence[argparse.ArgumentParser] = ()) -> None:
    """Add ``sysid`` and its subcommands to the CLI's subparsers (``parents``: shared options)."""
    sysid = commands.add_parser('sysid', parents=list(parents),
                                help='identify joint dynamics from torque/state logs')
    actions = sysid.add_subparsers(dest='action', required=True, metavar='ACTION')
    fit = actions.add_parser('fit', parents=list(parents),
                             help='fit a rosbag2 (mcap, sqlite3) or CSV log')
    fit.add_argument('log', help='rosbag2 directory or file, or a .csv log')
    fit.add_argument('--joints', nargs='+', metavar='NAME', help='joints to fit (default: all)')
    fit.add_argument('--model', type=kind_name, choices=MODELS.names, default=DEFAULT_MODEL,
                     help='; '.join(f"'{kind.name}': {kind.summary}" for kind in MODELS)
                     + f' (default {DEFAULT_MODEL})')
    fit.add_argument('--method', choices=METHODS,
                     help="per-joint: 'ls' least squares over any motion (default); "
                          "'experiments' the derivation's hold / constant velocity / torque "
                          'step')
    fit.add_argument('--topic', default=DEFAULT_TOPIC, help='joint-state topic in a bag')
    fit.add_argument('--effort-from-command', action='store_true',
                     help=f'take the torque from {DEFAULT_EFFORT_TOPIC} instead of effort')
    fit.add_argument('--coulomb', action='store_true', help='also fit Coulomb friction')
    fit.add_argument('--robust', action='store_true', help='Huber weighting against outliers')
    fit.add_argument('--urdf', metavar='FILE',
                     help="rigid-body: this URDF's kinematics instead of --config's")
    fit.add_argument('--consistent', action='store_true',
                     help='rigid-body: constrain every link to a physical body')
    fit.add_argument('--transmission', metavar='FILE.yaml',
                     help='rigid-body: how actuators drive the joints (reduction matrix; '
                          "also read from --urdf's <ros2_control> transmissions)")
    fit.add_argument('--no-bias', action='store_true',
                     help='rigid-body: no constant torque bias per joint')
    fit.add_argument('--no-armature', action='store_true',
                     help='rigid-body: no rotor inertia (torque measured on the link side)')
    fit.add_argument('--save', metavar='MODEL.yaml',
                     help='write the fitted model (for sysid predict)')
    fit.add_argument('--urdf-out', metavar='FILE',
                     help='with --consistent: write the URDF with the identified inertials')
    fit.add_argument('--validate', metavar='LOG2',
                     help='predict a second log and report the torque errors')
    fit.add_argument('--json', action='store_true', help='machine-readable output')
    fit.add_argument('--plot', metavar='PNG', help='draw measured and predicted torque')
    fit.set_defaults(run=run_fit)
    predict = actions.add_parser('predict', parents=list(parents),
                                 help='predict the joint torques of a log with a saved model')
    predict.add_argument('model', metavar='MODEL.yaml', help='a model file of sysid fit --save')
    predict.add_argument('log', help='rosbag2 directory or file, or a .csv log')
    predict.add_argument('--csv', metavar='OUT.csv', required=True,
                         help='write time, <joint>_effort per sample (NaN: no prediction)')
    predict.add_argument('--json', action='store_true',
                         help="print RMSE and RMSE/RMS per joint against the log's effort")
    predict.add_argument('--topic', default=DEFAULT_TOPIC, help='joint-state topic in a bag')
    predict.add_argument('--effort-from-command', action='store_true',
                         help=f'take the torque from {DEFAULT_EFFORT_TOPIC} instead of effort')
    predict.set_defaults(run=run_predict)
    sysid_record.add_command(actions, parents)
    sysid_run.add_command(actions, parents)


class Progress:
    """A tqdm bar on stderr for work reported as a fraction done; shown only if it takes long."""

    def __init__(self, label: str) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=1.0, desc=label, delay=PROGRESS_AFTER_S, file=sys.stderr,
                        bar_format='{desc} {bar} {percentage:5.1f} %', leave=False)

    def __call__(self, fraction: float) -> None:
        """Move the bar to ``fraction`` (0..1) of the work."""
        self.bar.update(min(max(fraction, 0.0), 1.0) - self.bar.n)

    def close(self) -> None:
        """Remove the bar."""
        self.bar.close()


def read_options(args: argparse.Namespace, arm) -> dict:
    """Return read_log's options of --topic and --effort-from-command."""
    options = {'topic': args.topic}
    if args.effort_from_command:
        options.update(effort_topic=DEFAULT_EFFORT_TOPIC, command_joints=arm.joint_names)
    return options


def read_with_progress(path: str, options: dict):
    """Read a log with a progress bar (LogError as read_log)."""
    reading = Progress('reading')
    try:
        return read_log(path, progress=reading, **options)
    finally:
        reading.close()


# sysid fit's options that some models take and others refuse (ModelKind.options).
MODEL_OPTIONS = ('method', 'joints', 'urdf', 'consistent', 'transmission', 'no_bias',
                 'no_armature')


def check_fit_options(args: argparse.Namespace) -> None:
    """Raise UsageError for options that do not go with --model (the README's table)."""
    kind = MODELS.get(args.model)
    for option in MODEL_OPTIONS:
        if getattr(args, option) and option not in kind.options:
            takers = [k.name for k in MODELS if option in k.options]
            raise UsageError(f'--{option.replace("_", "-")} applies to --model '
                             f'{" or ".join(takers)} only, not '
                             f'to {kind.name} ({kind.summary})')
    if args.urdf_out and not args.consistent:
        raise UsageError('--urdf-out needs --consistent: base parameters alone do not fix '
                         'the inertials of each link')


def run_fit(args: argparse.Namespace, arm) -> int:
    """Fit a log and print the estimates."""
    check_fit_options(args)
    options = read_options(args, arm)
    kind = MODELS.get(args.model)
    try:
        kinematics = kind.kinematics(arm, args.urdf)
        log = read_with_progress(args.log, options)
        second = read_with_progress(args.validate, options) if args.validate else None
        drives = drive_options(args)
        fitting = Progress('fitting')
        try:
            result = kind.fit(log, kinematics, method=args.method, joints=args.joints,
                              coulomb=args.coulomb, robust=args.robust,
                              consistent=args.consistent, progress=fitting, **drives)
        finally:
            fitting.close()
        identified = kind.identified(result, kinematics)
        checked = None
        if second is not None:
            predicted = identified.predict(second)
            checked = model_file.validation(
                predicted, second.select(identified.joint_names).effort,
                identified.joint_names)
    except (LogError, ConsistencyError) as error:
        print(f'arm-kinematics sysid fit: {error}', file=sys.stderr)
        return EXIT_USAGE
    except (KeyError, ValueError) as error:
        raise UsageError(str(error)) from error
    if args.save:
        model_file.save_model(args.save, identified)
    if args.urdf_out:
        write_urdf(args.urdf_out, result, kinematics, args.urdf, arm)
    if args.json:
        out = result.to_dict()
        if checked is not None:
            out['validation'] = {'log': args.validate, 'joints': checked}
        print(json.dumps(out))
    else:
        print('\n'.join(kind.table(result)))
        if checked is not None:
            print_validation(args.validate, checked)
    if args.plot:
        plot(result, identified, log, args.plot)
    return EXIT_OK


def drive_options(args: argparse.Namespace) -> dict:
    """
    Return the rigid-body fit's drive options of --transmission, --urdf, --no-bias, --no-armature.

    The transmission is --transmission's file and --urdf's ros2_control transmissions; where
    both describe a joint the file wins (a warning on stderr). TransmissionError (ValueError).
    """
    out = {}
    if args.no_bias:
        out['bias'] = False
    if args.no_armature:
        out['armature'] = False
    warnings: list[str] = []
    described = tr.load(args.transmission, args.urdf, warnings)
    for warning in warnings:
        print(f'warning: {warning}', file=sys.stderr)
    if described is not None:
        out['transmission'] = described
    return out


def run_predict(args: argparse.Namespace, arm) -> int:
    """Predict the torques of a log with a model file; write the CSV (and print errors)."""
    try:
        identified = model_file.load_model(args.model)
        log = read_with_progress(args.log, read_options(args, arm))
        predicted = identified.predict(log)
    except (LogError, model_file.ModelFileError) as error:
        print(f'arm-kinematics sysid predict: {error}', file=sys.stderr)
        return EXIT_USAGE
    header = 'time,' + ','.join(f'{j}_effort' for j in identified.joint_names)
    with open(args.csv, 'w', encoding='utf-8') as out:
        out.write(header + '\n')
        for t, row in zip(log.times, predicted):
            out.write(repr(float(t)) + ',' + ','.join(repr(float(v)) for v in row) + '\n')
    if args.json:
        measured = log.select(identified.joint_names).effort
        print(json.dumps({'model': identified.kind, 'log': args.log,
                          'joints': model_file.validation(predicted, measured,
                                                          identified.joint_names)}))
    return EXIT_OK


def write_urdf(path: str, result, kinematics, urdf: Optional[str], arm) -> None:
    """Write the URDF (--urdf's, or the arm's) with the consistent fit's inertials."""
    text = pathlib.Path(urdf).read_text() if urdf else arm_urdf(arm)
    theta, joints = result.standard, len(result.joint_names)
    links = dict(zip(rb.link_names(kinematics), rb.link_inertials(theta, joints)))
    armature, damping, friction = rb.joint_side_drives(result, theta)
    dynamics = {name: (damping[j], friction[j], armature[j])
                for j, name in enumerate(result.joint_names)}
    pathlib.Path(path).write_text(replace_inertials(text, links, dynamics))


def print_validation(path: str, checked: dict) -> None:
    """Print the prediction errors on a second log."""
    print(f'validation on {path} (predicted against measured effort):')
    for joint, e in checked.items():
        ratio = 'n/a' if e['ratio'] is None else f'{e["ratio"]:.3%}'
        print(f'  {joint:<12} rmse {e["rmse"]:.3g} N m, {ratio} of its RMS '
              f'({e["rms"]:.3g} N m), {e["samples"]} samples')


def plot(result, identified, log, path: str) -> None:
    """Write a PNG of measured and predicted torque per joint."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot

    times, measured, predicted, title, scores = MODELS.get(identified.kind).torque(
        result, identified, log)
    names = identified.joint_names
    figure, axes = pyplot.subplots(len(names), 1, sharex=True, squeeze=False,
                                   figsize=(9, 2.2 * len(names)))
    for j, name in enumerate(names):
        axis = axes[j][0]
        axis.plot(times, measured[:, j], label='measured', linewidth=1.0)
        axis.plot(times, predicted[:, j], label='predicted', linewidth=1.0, linestyle='--')
        axis.set_ylabel(f'{name}\n[N m]')
        axis.set_title(scores[j], fontsize=8, loc='right')
    axes[0][0].legend(loc='upper left', fontsize=8)
    axes[-1][0].set_xlabel('time [s]')
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    pyplot.close(figure)
