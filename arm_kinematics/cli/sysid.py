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

``sysid record OUT`` records the joint states (``--topic``, default ``/joint_states``), the
ros2_control commands (``/forward_position_controller/commands``,
``/forward_effort_controller/commands``, ``/joint_trajectory_controller/joint_trajectory``) and
``/sysid/phase`` as they arrive, into a new rosbag2 with mcap storage: the bag directory OUT, or
with a name ending in ``.mcap`` that single file. Bag times are the receive times (system
clock); the joint states keep their header stamps. ``--seconds S`` stops after S seconds of the
stream (its stamps, so simulated seconds under sim time); without it Ctrl-C stops, which still
writes the bag whole. ``--excite`` first plays the Fourier excitation from the arm's pose over
``joint_trajectory_controller/joint_trajectory``, whole periods filling S (two without
``--seconds``, and then the recording ends with it), labelled ``excitation`` on the bag's
``/sysid/phase`` in stream time (written with the first joint state stamped at or after the
phase's begin, and '' with the first at its end, so load cannot shift a label): the whole arm's
excitation
(:func:`~arm_kinematics.identification.excitation.whole_arm_excitation`), its torque kept within
the limits by the nominal arm of ``--config`` (its inertials), never a truth. Exit 0 done, 1
no joint state within ``--timeout`` s (nothing is written), the stream stopping for that long
(what came is written) or nobody taking the excitation, 2 bad arguments or an existing OUT.

``sysid run`` drives the arm through sysid_node's experiments, a client of its action
(:mod:`arm_kinematics.cli.sysid_run`).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import math
import pathlib
import shutil
import signal
import struct
import sys
import tempfile
import time
from typing import Callable, Optional, Sequence

from arm_kinematics.cli import sysid_run
from arm_kinematics.cli.errors import EXIT_FAILED, EXIT_OK, EXIT_USAGE, UsageError
from arm_kinematics.core.names import absolute, NS_PER_S, POSITION_COMMAND_TOPIC, TRAJECTORY_TOPIC
from arm_kinematics.core.registry import kind_name
from arm_kinematics.core.urdf import arm_urdf, replace_inertials
from arm_kinematics.identification import model_file, rigid_body as rb, transmission as tr
from arm_kinematics.identification.consistent import ConsistencyError
from arm_kinematics.identification.models import DEFAULT_MODEL, MODELS
from arm_kinematics.identification.per_joint import METHODS
from arm_kinematics.logs.joint_log import (
    BAG_VERSION, COMMAND_TYPE, DEFAULT_EFFORT_TOPIC, DEFAULT_PHASE_TOPIC, DEFAULT_TOPIC,
    JOINT_STATE_TYPE, LogError, PHASE_TYPE, read_log, STORAGES, typestore)

# sysid record: the command topics recorded beside the joint states, and their types.
TRAJECTORY_TYPE = 'trajectory_msgs/msg/JointTrajectory'
RECORD_TOPICS = {absolute(POSITION_COMMAND_TOPIC): COMMAND_TYPE,
                 DEFAULT_EFFORT_TOPIC: COMMAND_TYPE,
                 absolute(TRAJECTORY_TOPIC): TRAJECTORY_TYPE,
                 DEFAULT_PHASE_TOPIC: PHASE_TYPE}
RECORD_TIMEOUT_S = 5.0        # default --timeout [s]
EXCITE_PERIODS = 2            # --excite without --seconds: periods of the excitation
RECORD_SPIN_S = 0.05          # one spin_once of the recorder at most [s]
STAMP_EPSILON_S = 1e-6        # stamps this close count as equal [s]
CDR_HEADER_BYTES = 4          # encapsulation header before a message's first field
CDR_LITTLE_ENDIAN = 1         # second header byte of little-endian CDR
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
    record = actions.add_parser('record', parents=list(parents),
                                help='record joint states and commands to a rosbag2 '
                                '(mcap), optionally exciting the arm')
    record.add_argument('out', metavar='OUT',
                        help='new bag directory, or a single file OUT.mcap')
    record.add_argument('--seconds', type=float, metavar='S',
                        help='stop after S seconds of the stream (default: Ctrl-C, or the end '
                             'of the excitation)')
    record.add_argument('--excite', action='store_true',
                        help='drive the arm with the Fourier excitation from where it stands')
    record.add_argument('--topic', default=DEFAULT_TOPIC, help='joint-state topic')
    record.add_argument('--seed', type=int, default=0, help='seed of the excitation design')
    record.add_argument('--timeout', type=float, default=RECORD_TIMEOUT_S,
                        help='give up after this many seconds without a joint state '
                             f'(default {RECORD_TIMEOUT_S:g})')
    record.set_defaults(run=run_record)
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
    described = tr.load_yaml(args.transmission) if args.transmission else None
    if args.urdf:
        try:
            text = pathlib.Path(args.urdf).read_text()
        except (OSError, UnicodeDecodeError) as error:
            raise ValueError(f'cannot read the URDF {args.urdf}: {error}') from None
        warnings: list[str] = []
        described = tr.merge(described, tr.from_urdf(text, args.urdf), warnings)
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


class BagRecorder:
    """
    The topics of ``sysid record`` written, as they come, into a rosbag2 (mcap) directory.

    Messages stay serialized (raw subscriptions); of a joint state only the header stamp is
    read from its CDR bytes, and the positions are decoded on demand (:meth:`latest_position`).
    """

    def __init__(self, ros, path: pathlib.Path, topic: str, joint_names) -> None:
        from arm_kinematics.ros.common import COMMAND_QOS, JOINT_STATE_QOS
        from rosbags.rosbag2 import Writer

        self.writer = Writer(path, version=BAG_VERSION, storage_plugin=STORAGES['mcap'])
        self.writer.open()
        store = typestore()
        self.joint_names = tuple(joint_names)
        self.states = 0
        self.first_stamp = self.latest_stamp = None
        self.latest_raw = None
        self.last_arrival = time.monotonic()
        self.phase_marks: list[tuple[float, str]] = []    # (stream time [s], label), in order
        message_types = ros_message_types()
        for name, msgtype in {topic: JOINT_STATE_TYPE, **RECORD_TOPICS}.items():
            connection = self.writer.add_connection(name, msgtype, typestore=store)
            if name == DEFAULT_PHASE_TOPIC:
                self.phase_connection = connection
            callback = self.on_joint_state if name == topic else self.on_message
            qos = JOINT_STATE_QOS if name == topic else COMMAND_QOS
            ros.node.create_subscription(
                message_types[msgtype], name,
                lambda raw, c=connection, f=callback: f(c, raw), qos, raw=True)

    def on_message(self, connection, raw: bytes, received: Optional[int] = None) -> None:
        """Write one message at its receive time [ns] (default now), whole (Ctrl-C waits)."""
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            self.writer.write(connection, time.time_ns() if received is None else received, raw)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)

    def on_joint_state(self, connection, raw: bytes) -> None:
        """Write one joint state, keep its stamp [s] (its CDR's first field), label by it."""
        from rclpy.serialization import serialize_message
        from std_msgs.msg import String

        received = time.time_ns()
        self.on_message(connection, raw, received)
        self.states += 1
        self.last_arrival = time.monotonic()
        self.latest_raw = raw
        order = '<' if raw[1] == CDR_LITTLE_ENDIAN else '>'
        sec, nanosec = struct.unpack_from(order + 'iI', raw, CDR_HEADER_BYTES)
        self.latest_stamp = sec + nanosec / NS_PER_S
        if self.first_stamp is None:
            self.first_stamp = self.latest_stamp
        # A phase's label goes in at this state's receive time: the bag's readers label the
        # states received from then on (logs.joint_log), so exactly those stamped from it on.
        while self.phase_marks and self.latest_stamp >= self.phase_marks[0][0]:
            label = self.phase_marks.pop(0)[1]
            self.on_message(self.phase_connection, serialize_message(String(data=label)),
                            received)

    def label_phases(self, windows) -> None:
        """Label the states stamped in each window [begin, end) [s] (stream time) its label."""
        marks = [(w.end, '') for w in windows] + [(w.begin, w.label) for w in windows]
        self.phase_marks = sorted(marks, key=lambda mark: mark[0])   # an end first at a tie

    def latest_position(self):
        """Return the latest joint state's positions [rad] in arm order, or None."""
        from arm_kinematics.core.joint_state import JointStateError, select_positions
        from rclpy.serialization import deserialize_message
        from sensor_msgs.msg import JointState

        if self.latest_raw is None:
            return None
        message = deserialize_message(self.latest_raw, JointState)
        try:
            return select_positions(message.name, message.position, self.joint_names)
        except JointStateError:
            return None

    def close(self) -> None:
        """Close the bag (writes its metadata)."""
        self.writer.close()


def ros_message_types() -> dict:
    """Return the rclpy message class of each type ``sysid record`` records."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, String
    from trajectory_msgs.msg import JointTrajectory

    return {JOINT_STATE_TYPE: JointState, COMMAND_TYPE: Float64MultiArray,
            TRAJECTORY_TYPE: JointTrajectory, PHASE_TYPE: String}


class RecordError(Exception):
    """The recording failed; the message says why (exit 1)."""


def run_record(args: argparse.Namespace, arm) -> int:
    """Record the joint states and commands into a new mcap bag (see the module docstring)."""
    from arm_kinematics.ros.session import RosSession
    from rclpy.executors import ExternalShutdownException
    from rosbags.rosbag2 import WriterError

    out = pathlib.Path(args.out)
    if out.exists():
        raise UsageError(f'{out} exists already (the recording never overwrites)')
    if not out.parent.is_dir():
        raise UsageError(f'{out.parent} is not a directory')
    for name in ('seconds', 'timeout'):
        value = getattr(args, name)
        if value is not None and not (math.isfinite(value) and value > 0):
            raise UsageError(f'--{name} must be > 0 s, got {value}')
    # A single file is recorded as a bag in a hidden staging directory beside it, then moved.
    staging = (pathlib.Path(tempfile.mkdtemp(prefix='.sysid-record-', dir=out.parent))
               if out.suffix == '.mcap' else None)
    bag = out if staging is None else staging / out.stem
    recorder, problem = None, None
    try:
        with RosSession('arm_kinematics_sysid_record') as ros:
            try:
                recorder = BagRecorder(ros, bag, args.topic, arm.joint_names)
                print(f'recording {args.topic} and the commands to {out} (Ctrl-C stops)',
                      file=sys.stderr)
                record(ros, recorder, args, arm)
            except RecordError as error:
                problem = str(error)
            except (KeyboardInterrupt, ExternalShutdownException):
                pass
            except (WriterError, OSError) as error:
                problem = f'cannot write {out}: {error}'
            finally:
                if recorder is not None:
                    recorder.close()
    except KeyboardInterrupt:
        pass
    states = recorder.states if recorder is not None else 0
    if states and staging is not None:
        (bag / f'{bag.name}.mcap').rename(out)
    elif not states:
        shutil.rmtree(bag, ignore_errors=True)
    if staging is not None:
        shutil.rmtree(staging, ignore_errors=True)
    if states:
        span = recorder.latest_stamp - recorder.first_stamp
        print(f'{states} joint states over {span:.3f} s written to {out}', file=sys.stderr)
    if problem or not states:
        print(f'arm-kinematics sysid record: '
              f'{problem or f"no joint state on {args.topic}; nothing written"}',
              file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def record(ros, recorder: BagRecorder, args: argparse.Namespace, arm) -> None:
    """Spin until the stream covers --seconds (or the excitation); RecordError on a stall."""
    if not ros.spin_until(lambda: recorder.states > 0, args.timeout):
        raise RecordError(f'no joint state on {args.topic} within {args.timeout:g} s: is the '
                          'arm (mock_hardware) running?')
    end = args.seconds
    if args.excite:
        plan = excite(ros, recorder, args, arm)
        if end is None:
            end = plan.end - recorder.first_stamp
        recorder.label_phases(plan.phases)

    def done() -> bool:
        return (end is not None
                and recorder.latest_stamp - recorder.first_stamp >= end - STAMP_EPSILON_S)

    follow_stream(ros, recorder, args, done)


def follow_stream(ros, recorder: BagRecorder, args: argparse.Namespace,
                  predicate: Callable[[], bool]) -> None:
    """Spin until ``predicate()``; RecordError when no joint state comes for --timeout s."""
    while not predicate():
        if time.monotonic() - recorder.last_arrival > args.timeout:
            raise RecordError(f'the joint states on {args.topic} stopped for {args.timeout:g} '
                              f's; {recorder.states} were recorded')
        ros.executor.spin_once(timeout_sec=RECORD_SPIN_S)


def excite(ros, recorder: BagRecorder, args: argparse.Namespace, arm):
    """Send the Fourier excitation from the arm's pose; returns its plan."""
    from arm_kinematics.identification import experiments
    from arm_kinematics.identification.excitation import default_cache, whole_arm_excitation
    from arm_kinematics.ros.common import COMMAND_QOS
    from arm_kinematics.ros.messages import trajectory_message
    from trajectory_msgs.msg import JointTrajectory

    start = recorder.latest_position()
    if start is None:
        raise RecordError(f'the joint states on {args.topic} do not name every joint of the '
                          f'arm ({", ".join(arm.joint_names)})')
    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as worker:   # keep spinning
        designing = worker.submit(whole_arm_excitation, rb.arm_model(arm), seed=args.seed,
                                  start=start, cache=default_cache())
        follow_stream(ros, recorder, args, designing.done)
    try:
        design = designing.result()
    except ValueError as error:
        raise RecordError(f'cannot excite from this pose: {error}') from None
    publisher = ros.node.create_publisher(JointTrajectory, TRAJECTORY_TOPIC, COMMAND_QOS)
    if not ros.spin_until(lambda: publisher.get_subscription_count() > 0, args.timeout):
        raise RecordError(f'nothing subscribes to {TRAJECTORY_TOPIC} within {args.timeout:g} '
                          's: is the arm (mock_hardware) running?')
    settings = experiments.ExperimentSettings()
    periods = EXCITE_PERIODS
    if args.seconds is not None:
        room = (args.seconds - (recorder.latest_stamp - recorder.first_stamp)
                - settings.lead_time - settings.settle_time)
        periods = math.floor(room / design.period)
        if periods < 1:
            raise RecordError(f'--seconds {args.seconds:g} leaves no room for one period of '
                              f'the excitation ({design.period:g} s, plus '
                              f'{settings.lead_time + settings.settle_time:g} s to start and '
                              'stop)')
    settings = experiments.ExperimentSettings(excitation_seconds=periods * design.period)
    plan = experiments.excitation_plan(design, settings, recorder.latest_stamp)
    publisher.publish(trajectory_message(plan, arm.joint_names))
    return plan
