"""
``arm-kinematics sysid record``: a rosbag2 of the arm as it runs, optionally excited.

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
the limits by the nominal arm of ``--config`` (its inertials), never a truth. It is sent once
the stream's pace is known (a second of it: under sim time at x10 the wait is ten seconds of
the stream, counted in S), stamped COMMAND_TRANSIT_S of wall time ahead at that pace; should it
come back (the recording subscribes to it too) only after its first point was due, a warning
says so: the arm then joined it in progress, and the recording is no excitation from rest.
Exit 0 done, 1 no joint state within ``--timeout`` s (nothing is written), the stream stopping
for that long (what came is written) or nobody taking the excitation, 2 bad arguments or an
existing OUT.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import math
import pathlib
import shutil
import signal
import sys
import tempfile
import time
from typing import Callable, Optional, Sequence

from arm_kinematics.cli.errors import EXIT_FAILED, EXIT_OK, UsageError
from arm_kinematics.core.joint_state import JointStateError, select_positions
from arm_kinematics.core.monitor import COMMAND_TRANSIT_S, StreamPace
from arm_kinematics.core.names import (
    absolute, POSITION_COMMAND_TOPIC, stamp_seconds, TRAJECTORY_TOPIC)
from arm_kinematics.identification import rigid_body as rb
from arm_kinematics.logs.joint_log import (
    BAG_VERSION, COMMAND_TYPE, DEFAULT_EFFORT_TOPIC, DEFAULT_PHASE_TOPIC, DEFAULT_TOPIC,
    JOINT_STATE_TYPE, PHASE_TYPE, STORAGES, typestore)

# sysid record: the command topics recorded beside the joint states, and their types.
TRAJECTORY_TYPE = 'trajectory_msgs/msg/JointTrajectory'
RECORD_TOPICS = {absolute(POSITION_COMMAND_TOPIC): COMMAND_TYPE,
                 DEFAULT_EFFORT_TOPIC: COMMAND_TYPE,
                 absolute(TRAJECTORY_TOPIC): TRAJECTORY_TYPE,
                 DEFAULT_PHASE_TOPIC: PHASE_TYPE}
RECORD_TIMEOUT_S = 5.0        # default --timeout [s]
EXCITE_PERIODS = 2            # --excite without --seconds: periods of the excitation
RECORD_SPIN_S = 0.05          # one spin_once of the recorder at most [s]
# Joint states queued for the recorder: a second of them in sim time at x10, so that a busy
# moment of this process (a loaded machine) loses none of the best-effort stream.
RECORD_DEPTH = 1000
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)     # each ends the recording, which is written
STAMP_EPSILON_S = 1e-6        # stamps this close count as equal [s]


def add_command(actions, parents: Sequence[argparse.ArgumentParser] = ()) -> None:
    """Add ``sysid record`` to sysid's actions (``parents``: shared options)."""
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


class BagRecorder:
    """
    The topics of ``sysid record`` written, as they come, into a rosbag2 (mcap) directory.

    Messages are written as they came (raw subscriptions); a joint state is also deserialized
    (rclpy's ``deserialize_message``) for its stamp and, on demand, its positions.
    """

    def __init__(self, ros, path: pathlib.Path, topic: str, joint_names,
                 interrupted: Sequence[int] = ()) -> None:
        from arm_kinematics.ros.common import COMMAND_QOS, JOINT_STATE_QOS
        from rclpy.qos import HistoryPolicy, QoSProfile
        from rosbags.rosbag2 import Writer

        self.writer = Writer(path, version=BAG_VERSION, storage_plugin=STORAGES['mcap'])
        self.writer.open()
        store = typestore()
        self.joint_names = tuple(joint_names)
        self.states = 0
        self.first_stamp = self.latest_stamp = None
        self.latest = None              # the latest joint state (sensor_msgs), deserialized
        self.last_arrival = time.monotonic()
        self.interrupted = interrupted      # the stop signals received, filled by the caller
        self.pace = StreamPace()        # stream time per wall time, for the excitation's start
        self.phase_marks: list[tuple[float, str]] = []    # (stream time [s], label), in order
        # The latest joint state's stamp [s] when a trajectory came in (the first one only).
        self.trajectory_seen_at: Optional[float] = None
        message_types = ros_message_types()
        for name, msgtype in {topic: JOINT_STATE_TYPE, **RECORD_TOPICS}.items():
            connection = self.writer.add_connection(name, msgtype, typestore=store)
            if name == DEFAULT_PHASE_TOPIC:
                self.phase_connection = connection
            callback = (self.on_joint_state if name == topic
                        else self.on_trajectory if name == absolute(TRAJECTORY_TOPIC)
                        else self.on_message)
            qos = COMMAND_QOS if name != topic else QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH,
                reliability=JOINT_STATE_QOS.reliability, durability=JOINT_STATE_QOS.durability)
            ros.node.create_subscription(
                message_types[msgtype], name,
                lambda raw, c=connection, f=callback: f(c, raw), qos, raw=True)

    def on_message(self, connection, raw: bytes, received: Optional[int] = None) -> None:
        """Write one message at its receive time [ns] (default now); a signal is only noted."""
        self.writer.write(connection, time.time_ns() if received is None else received, raw)

    def on_trajectory(self, connection, raw: bytes) -> None:
        """Write one trajectory; note the stream's time [s] when the first one came."""
        self.on_message(connection, raw)
        if self.trajectory_seen_at is None:
            self.trajectory_seen_at = self.latest_stamp

    def on_joint_state(self, connection, raw: bytes) -> None:
        """Write one joint state, keep its stamp [s], label the phases by it."""
        from rclpy.serialization import deserialize_message, serialize_message
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String

        received = time.time_ns()
        self.on_message(connection, raw, received)
        self.states += 1
        self.last_arrival = time.monotonic()
        self.latest = deserialize_message(raw, JointState)
        self.latest_stamp = stamp_seconds(self.latest.header.stamp)
        self.pace.arrived(self.latest_stamp, self.last_arrival)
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
        if self.latest is None:
            return None
        try:
            return select_positions(self.latest.name, self.latest.position, self.joint_names)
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


class Interrupted(Exception):
    """Ctrl-C (or SIGTERM) ended the recording: what came is written (exit 0)."""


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
    # Signals only noted, looked at between spins: rclpy's handlers, or a KeyboardInterrupt,
    # would break off whatever runs (a message's conversion) with a traceback and exit 1.
    interrupted: list[int] = []
    previous = {signum: signal.signal(signum, lambda number, _: interrupted.append(number))
                for signum in STOP_SIGNALS}
    try:
        with RosSession('arm_kinematics_sysid_record', signal_handlers=False) as ros:
            try:
                recorder = BagRecorder(ros, bag, args.topic, arm.joint_names, interrupted)
                print(f'recording {args.topic} and the commands to {out} (Ctrl-C stops)',
                      file=sys.stderr)
                record(ros, recorder, args, arm)
            except RecordError as error:
                problem = str(error)
            except (Interrupted, KeyboardInterrupt, ExternalShutdownException):
                pass
            except (WriterError, OSError) as error:
                problem = f'cannot write {out}: {error}'
            finally:
                if recorder is not None:
                    recorder.close()
    except KeyboardInterrupt:
        pass
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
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
    if not ros.spin_until(lambda: recorder.states > 0 or recorder.interrupted, args.timeout):
        raise RecordError(f'no joint state on {args.topic} within {args.timeout:g} s: is the '
                          'arm (mock_hardware) running?')
    if recorder.interrupted:
        raise Interrupted()
    end = args.seconds
    unchecked = []                  # the excitation, until it came back
    if args.excite:
        plan = excite(ros, recorder, args, arm)
        if end is None:
            end = plan.end - recorder.first_stamp
        recorder.label_phases(plan.phases)
        unchecked.append(plan)

    def done() -> bool:
        if unchecked and recorder.trajectory_seen_at is not None:
            warn_if_late(recorder.trajectory_seen_at, unchecked.pop())
        return (end is not None
                and recorder.latest_stamp - recorder.first_stamp >= end - STAMP_EPSILON_S)

    follow_stream(ros, recorder, args, done)


def warn_if_late(seen_at: float, plan) -> None:
    """Warn when the excitation came back at stream time ``seen_at`` [s], after its first point."""
    late = seen_at - plan.start
    if late < 0.0:
        return
    joined = seen_at - plan.phases[0].begin
    print(f'warning: the excitation came back {late:.3g} s (stream time) after its first point'
          + (f', {joined:.3g} s into the excitation itself: the arm joined it in progress, so '
             'the recording is no excitation from rest (a busy machine? record again)'
             if joined >= 0.0 else ', still before the excitation began (the arm held still)'),
          file=sys.stderr)


def follow_stream(ros, recorder: BagRecorder, args: argparse.Namespace,
                  predicate: Callable[[], bool]) -> None:
    """Spin until ``predicate()``; RecordError when no joint state comes for --timeout s."""
    while not predicate():
        if recorder.interrupted:
            raise Interrupted()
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
        # Meanwhile the stream's pace is measured: before that StreamPace takes real time, and
        # in sim time at x10 its lead would be a tenth of COMMAND_TRANSIT_S of wall time.
        follow_stream(ros, recorder, args, lambda: designing.done() and recorder.pace.measured)
    try:
        design = designing.result()
    except ValueError as error:
        raise RecordError(f'cannot excite from this pose: {error}') from None
    publisher = ros.node.create_publisher(JointTrajectory, TRAJECTORY_TOPIC, COMMAND_QOS)
    if not ros.spin_until(lambda: publisher.get_subscription_count() > 0, args.timeout):
        raise RecordError(f'nothing subscribes to {TRAJECTORY_TOPIC} within {args.timeout:g} '
                          's: is the arm (mock_hardware) running?')
    # Still measured, unless a sim-time reset meanwhile started the measurement again.
    follow_stream(ros, recorder, args, lambda: recorder.pace.measured)
    settings = experiments.ExperimentSettings()
    # From COMMAND_TRANSIT_S of wall time on, in stream time: in sim time at x10 that is ten
    # times as much stream time, which a lead of stream time alone would not cover.
    start = recorder.latest_stamp + recorder.pace.lead(COMMAND_TRANSIT_S)
    periods = EXCITE_PERIODS
    if args.seconds is not None:
        overhead = start - recorder.latest_stamp + settings.lead_time + settings.settle_time
        room = args.seconds - (recorder.latest_stamp - recorder.first_stamp) - overhead
        periods = math.floor(room / design.period)
        if periods < 1:
            raise RecordError(f'--seconds {args.seconds:g} leaves no room for one period of '
                              f'the excitation ({design.period:g} s, plus {overhead:.3g} s to '
                              'start and stop)')
    settings = experiments.ExperimentSettings(excitation_seconds=periods * design.period)
    plan = experiments.excitation_plan(design, settings, start)
    publisher.publish(trajectory_message(plan, arm.joint_names))
    return plan
