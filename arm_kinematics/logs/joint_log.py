"""
Joint logs for system identification: one data structure and its file formats (no ROS install).

A :class:`JointLog` holds N samples of J joints in ``joint_names`` order: ``times`` [s] (N,),
``position`` [rad], ``velocity`` [rad/s] (None when the log has none) and ``effort`` (the motor
torque) [N m], each (N, J), and optionally a ``phase`` label per sample (the experiment a sample
belongs to, '' for none; see :mod:`arm_kinematics.identification.per_joint`).

Formats:

* rosbag2, both storage formats (mcap and sqlite3), read and written with the pure-Python
  ``rosbags`` library. ``sensor_msgs/msg/JointState`` on ``/joint_states`` (by default): its
  header stamps are the times; only when every stamp is zero are the bag's receive times used
  instead, and the log's ``notes`` say so. The torque is JointState.effort or, with
  ``effort_topic``, the commanded effort (``std_msgs/msg/Float64MultiArray`` on
  ``/forward_effort_controller/commands``, values in ``command_joints`` order) matched by
  zero-order hold: each sample takes the latest command received at or before it, the samples
  before the first command are dropped (noted). Phases are ``std_msgs/msg/String`` messages on
  ``/sysid/phase``, each naming the phase of the samples received from then on.
* CSV, one row per sample after a header row ``time,<joint>_position,<joint>_velocity,
  <joint>_effort,...`` (the three columns per joint, joints in order). The ``_velocity``
  columns may be left out for every joint (no velocity); an optional last column ``phase``
  holds the labels. Times in seconds, SI units, ``.`` decimals; see :func:`write_csv`.

Bad input raises :class:`LogError` naming the problem, never a partial log: a missing file,
topic or effort, the wrong message type, unsorted or duplicate stamps, NaN or infinite values,
fewer than MIN_SAMPLES samples, a truncated or corrupt file.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import io
import pathlib
import sqlite3
import struct
from typing import Callable, Optional, Sequence

from arm_kinematics.core.names import (
    absolute, EFFORT_COMMAND_TOPIC, JOINT_STATES_TOPIC, NS_PER_S, stamp_ns, SYSID_PHASE_TOPIC)
import numpy as np
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer, WriterError
from rosbags.serde import SerdeError
from rosbags.typesys import get_typestore, Stores

# Where a log holds the joint states, the effort commands and the experiment phases by default.
DEFAULT_TOPIC = absolute(JOINT_STATES_TOPIC)
DEFAULT_EFFORT_TOPIC = absolute(EFFORT_COMMAND_TOPIC)
DEFAULT_PHASE_TOPIC = absolute(SYSID_PHASE_TOPIC)
JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
COMMAND_TYPE = 'std_msgs/msg/Float64MultiArray'
PHASE_TYPE = 'std_msgs/msg/String'
STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
BAG_VERSION = 9               # rosbag2 metadata version written (Jazzy's)
MIN_SAMPLES = 10              # a log with fewer samples is refused
PROGRESS_EVERY = 10_000       # read_bag calls progress(fraction) after this many messages
CSV_FLOAT_FORMAT = '%.17g'    # round-trips every float64
FIELDS = ('position', 'velocity', 'effort')
# Errors the rosbags reader and deserializer raise on a truncated or corrupt file.
_READ_ERRORS = (ReaderError, SerdeError, OSError, sqlite3.Error, struct.error, IndexError,
                KeyError, TypeError, ValueError)


class LogError(ValueError):
    """A log cannot be used whole; the message names the problem (and the file, when read)."""


@dataclasses.dataclass(frozen=True)
class JointLog:
    """
    Samples of the joints' state and torque, validated on construction.

    times [s] (N,) strictly increasing; position [rad], velocity [rad/s] or None, effort [N m],
    each (N, J) in joint_names order; phase (N,) labels or None; notes: how the log was read.
    """

    times: np.ndarray
    joint_names: tuple[str, ...]
    position: np.ndarray
    velocity: Optional[np.ndarray]
    effort: Optional[np.ndarray]
    phase: Optional[np.ndarray] = None
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        names = tuple(self.joint_names)
        if not names or not all(isinstance(n, str) and n for n in names):
            raise LogError(f'joint names must be non-empty strings, got {names!r}')
        if len(set(names)) != len(names):
            raise LogError(f'joint names must be unique, got {names!r}')
        object.__setattr__(self, 'joint_names', names)
        times = np.array(self.times, dtype=float)
        if times.ndim != 1:
            raise LogError(f'times must have shape (N,), got {times.shape}')
        if len(times) < MIN_SAMPLES:
            raise LogError(f'too few samples: {len(times)} (at least {MIN_SAMPLES} needed)')
        _check_finite('time', times[:, None], ('',), times)
        _check_increasing(times)
        object.__setattr__(self, 'times', times)
        if self.effort is None:
            raise LogError('missing effort: the log has no torque')
        for field in FIELDS:
            values = getattr(self, field)
            if values is None:
                continue
            values = np.array(values, dtype=float)
            if values.shape != (len(times), len(names)):
                raise LogError(f'{field} must have shape ({len(times)}, {len(names)}), '
                               f'got {values.shape}')
            _check_finite(field, values, names, times)
            object.__setattr__(self, field, values)
        if self.phase is not None:
            phase = np.array(self.phase, dtype=str)
            if phase.shape != times.shape:
                raise LogError(f'phase must have shape {times.shape}, got {phase.shape}')
            bad = [p for p in np.unique(phase) if any(c in p for c in ',\r\n"')]
            if bad:
                raise LogError(f'phase labels cannot hold commas, quotes or newlines: {bad[0]!r}')
            object.__setattr__(self, 'phase', phase)
        object.__setattr__(self, 'notes', tuple(self.notes))

    def __len__(self) -> int:
        return len(self.times)

    def column(self, joint: str) -> int:
        """Return the column of ``joint``; LogError when the log does not have it."""
        try:
            return self.joint_names.index(joint)
        except ValueError:
            raise LogError(f'joint {joint!r} is not in the log '
                           f'(it has {", ".join(self.joint_names)})') from None

    def select(self, joints: Sequence[str]) -> 'JointLog':
        """Return the log of ``joints`` only, columns in that order."""
        columns = [self.column(joint) for joint in joints]
        return dataclasses.replace(
            self, joint_names=tuple(joints), position=self.position[:, columns],
            velocity=None if self.velocity is None else self.velocity[:, columns],
            effort=self.effort[:, columns])

    def rows(self, index: slice | np.ndarray) -> 'JointLog':
        """Return the samples ``index`` (a slice or an index/boolean array) as a new log."""
        def take(values: Optional[np.ndarray]) -> Optional[np.ndarray]:
            return None if values is None else values[index]

        return dataclasses.replace(
            self, times=self.times[index], position=self.position[index],
            velocity=take(self.velocity), effort=self.effort[index], phase=take(self.phase))


def _check_finite(field: str, values: np.ndarray, names: Sequence[str],
                  times: np.ndarray) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        what = f'{field} of {names[col]}' if names[col] else field
        raise LogError(f'{what} is {values[row, col]} (NaN or infinite) at sample {row} '
                       f'(t = {times[row]!r} s); {int(bad.sum())} such value(s) in all')


def _check_increasing(stamps: np.ndarray, item: str = 'sample', unit: str = 's') -> None:
    """Raise LogError naming the first ``item`` whose stamp does not follow the one before."""
    steps = np.diff(stamps)
    if (steps <= 0).any():
        row = int(np.argmax(steps <= 0)) + 1
        kind = 'duplicate stamp' if steps[row - 1] == 0 else 'unsorted stamps'
        raise LogError(f'{kind}: {item} {row} is stamped {stamps[row]} {unit} after '
                       f'{stamps[row - 1]} {unit} (stamps must increase strictly)')


# ---------------------------------------------------------------------------------------------
# rosbag2
# ---------------------------------------------------------------------------------------------

@functools.lru_cache(maxsize=1)
def typestore():
    """Return the rosbags type store of ROS 2 Jazzy (message definitions of the bags)."""
    return get_typestore(Stores.ROS2_JAZZY)


def read_log(path: str | pathlib.Path, **options) -> JointLog:
    """Read a ``.csv`` file with :func:`read_csv`, anything else with :func:`read_bag`."""
    path = pathlib.Path(path)
    if path.suffix.lower() == '.csv':
        return read_csv(path)
    return read_bag(path, **options)


def read_bag(path: str | pathlib.Path, *, topic: str = DEFAULT_TOPIC,
             effort_topic: Optional[str] = None, joint_names: Optional[Sequence[str]] = None,
             command_joints: Optional[Sequence[str]] = None,
             phase_topic: str = DEFAULT_PHASE_TOPIC,
             progress: Optional[Callable[[float], None]] = None) -> JointLog:
    """
    Read a rosbag2 (a bag directory, or its ``.mcap`` / ``.db3`` file) into a JointLog.

    joint_names: the joints to take, in this order (default: those of the first JointState).
    effort_topic: take the torque from this Float64MultiArray command topic instead of
    JointState.effort; its values are in ``command_joints`` order (default: joint_names).
    progress(fraction read) is called every PROGRESS_EVERY messages, for a progress bar.
    """
    path = pathlib.Path(path)
    if not path.exists():
        raise LogError(f'{path}: no such file or directory')
    try:
        with Reader(path) as reader:
            return _read_open_bag(reader, topic, effort_topic, joint_names, command_joints,
                                  phase_topic, progress)
    except LogError as error:
        raise LogError(f'{path}: {error}') from None
    except _READ_ERRORS as error:
        raise LogError(f'{path}: cannot read the bag, truncated or corrupt file: '
                       f'{type(error).__name__}: {error}') from error


def _connections(reader: Reader, topic: str, msgtype: str, required: bool) -> list:
    found = [c for c in reader.connections if c.topic == topic]
    if not found and required:
        topics = ', '.join(sorted({c.topic for c in reader.connections})) or 'none'
        raise LogError(f'no topic {topic!r} in the bag (topics: {topics})')
    for connection in found:
        if connection.msgtype != msgtype:
            raise LogError(f'topic {topic!r} has type {connection.msgtype}, not {msgtype}')
    return found


def _read_open_bag(reader: Reader, topic: str, effort_topic: Optional[str],
                   joint_names: Optional[Sequence[str]], command_joints: Optional[Sequence[str]],
                   phase_topic: str, progress: Optional[Callable[[float], None]]) -> JointLog:
    states = _connections(reader, topic, JOINT_STATE_TYPE, True)
    commands = (_connections(reader, effort_topic, COMMAND_TYPE, True)
                if effort_topic else [])
    phases = _connections(reader, phase_topic, PHASE_TYPE, False)
    expected = sum(c.msgcount for c in states)
    total = max(1, sum(c.msgcount for c in states + commands + phases))
    store, state_ids = typestore(), {c.id for c in states}
    command_ids, phase_ids = {c.id for c in commands}, {c.id for c in phases}
    columns: dict[tuple, np.ndarray] = {}
    stamps, received, rows = [], [], {field: [] for field in FIELDS}
    command_times, command_rows, phase_times, phase_labels = [], [], [], []
    for count, (connection, timestamp, raw) in enumerate(
            reader.messages(states + commands + phases), 1):
        if progress and count % PROGRESS_EVERY == 0:
            progress(min(1.0, count / total))
        message = store.deserialize_cdr(raw, connection.msgtype)
        if connection.id in command_ids:
            command_times.append(timestamp)
            command_rows.append(np.asarray(message.data, dtype=float))
        elif connection.id in phase_ids:
            phase_times.append(timestamp)
            phase_labels.append(message.data)
        elif connection.id in state_ids:
            names = tuple(message.name)
            if joint_names is None:
                joint_names = names
            if names not in columns:
                columns[names] = _columns(names, joint_names, len(stamps))
            index = len(stamps)
            stamps.append(stamp_ns(message.header.stamp))
            received.append(timestamp)
            for field in FIELDS:
                rows[field].append(_field(message, field, names, columns[names], index,
                                          effort_topic is not None))
    if len(stamps) != expected:
        raise LogError(f'truncated file: the metadata lists {expected} messages on {topic!r}, '
                       f'{len(stamps)} were read')
    if not stamps:
        raise LogError(f'too few samples: no message on {topic!r}')
    notes = []
    stamps, received = np.array(stamps, dtype=np.int64), np.array(received, dtype=np.int64)
    if not stamps.any():
        stamps = received
        notes.append('every JointState header stamp is zero: times are the bag receive times')
    velocity = None
    if all(len(row) for row in rows['velocity']):
        velocity = np.array(rows['velocity'])
        if np.isnan(velocity).all():
            velocity = None
            notes.append('JointState.velocity is NaN throughout: no velocity in the log')
    else:
        notes.append('JointState.velocity is empty in some messages: no velocity in the log')
    effort = np.array(rows['effort']) if effort_topic is None else None
    keep = slice(None)
    if effort_topic is not None:
        effort, keep, note = _command_effort(received, command_times, command_rows,
                                             tuple(command_joints or joint_names), joint_names,
                                             effort_topic)
        notes += note
    _check_increasing(stamps[keep], item='JointState', unit='ns')
    phase = None
    if phase_times:
        which = np.searchsorted(np.array(phase_times), received[keep], side='right') - 1
        phase = np.where(which >= 0, np.array(phase_labels + [''])[which], '')
    return JointLog(stamps[keep] / NS_PER_S, tuple(joint_names), np.array(rows['position'])[keep],
                    None if velocity is None else velocity[keep], effort, phase, tuple(notes))


def _columns(names: tuple, joint_names: Sequence[str], index: int) -> np.ndarray:
    if len(set(names)) != len(names):
        raise LogError(f'JointState {index} names a joint twice: {", ".join(names)}')
    missing = [name for name in joint_names if name not in names]
    if missing:
        raise LogError(f'JointState {index} has no joint(s) {", ".join(missing)} '
                       f'(it has {", ".join(names) or "no names"})')
    return np.array([names.index(name) for name in joint_names])


def _field(message, field: str, names: tuple, columns: np.ndarray, index: int,
           effort_elsewhere: bool) -> np.ndarray:
    values = getattr(message, field)
    if len(values) == len(names):
        return np.asarray(values, dtype=float)[columns]
    if len(values) == 0 and field == 'velocity':
        return values
    if len(values) == 0 and field == 'effort':
        if effort_elsewhere:
            return values
        raise LogError(f'missing effort: JointState {index} has an empty effort array '
                       '(record the effort, or take it from the command topic)')
    raise LogError(f'JointState {index} has {len(names)} names but {len(values)} {field} values')


def _command_effort(received: np.ndarray, times: list, rows: list, command_joints: tuple,
                    joint_names: Sequence[str], topic: str):
    if not times:
        raise LogError(f'missing effort: no message on {topic!r}')
    lengths = {len(row) for row in rows}
    if lengths != {len(command_joints)}:
        raise LogError(f'{topic!r} commands have {sorted(lengths)} values, expected '
                       f'{len(command_joints)} ({", ".join(command_joints)})')
    missing = [name for name in joint_names if name not in command_joints]
    if missing:
        raise LogError(f'{topic!r} does not command joint(s) {", ".join(missing)}')
    which = np.searchsorted(np.array(times), received, side='right') - 1
    keep = which >= 0
    columns = [command_joints.index(name) for name in joint_names]
    effort = np.array(rows)[which[keep]][:, columns]
    notes = []
    if not keep.all():
        notes.append(f'{int((~keep).sum())} samples before the first command on {topic} '
                     'dropped (no torque known)')
    return effort, keep, notes


def write_bag(log: JointLog, path: str | pathlib.Path, *, storage: str = 'mcap',
              topic: str = DEFAULT_TOPIC, effort_topic: Optional[str] = None,
              phase_topic: str = DEFAULT_PHASE_TOPIC) -> None:
    """
    Write the log as a new rosbag2 directory ``path`` (storage ``mcap`` or ``sqlite3``).

    Each sample is a JointState stamped (header and bag time) at its time; with effort_topic,
    its effort is also written there as a Float64MultiArray command (joint_names order) just
    before it; phase labels go to phase_topic as String messages where they change.
    """
    if storage not in STORAGES:
        raise LogError(f'unknown storage {storage!r} (use one of {", ".join(STORAGES)})')
    if log.times[0] < 0.0:
        raise LogError(f'cannot stamp negative times in a bag (first t = {log.times[0]} s)')
    store = typestore()
    types = store.types
    stamps = np.round(log.times * NS_PER_S).astype(np.int64)
    empty = np.zeros(0)
    try:
        with Writer(pathlib.Path(path), version=BAG_VERSION,
                    storage_plugin=STORAGES[storage]) as writer:
            states = writer.add_connection(topic, JOINT_STATE_TYPE, typestore=store)
            commands = (writer.add_connection(effort_topic, COMMAND_TYPE, typestore=store)
                        if effort_topic else None)
            phases = (writer.add_connection(phase_topic, PHASE_TYPE, typestore=store)
                      if log.phase is not None else None)
            layout = types['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0)
            label = None
            for i, stamp in enumerate(stamps):
                if phases is not None and log.phase[i] != label:
                    label = str(log.phase[i])
                    writer.write(phases, int(stamp), store.serialize_cdr(
                        types[PHASE_TYPE](data=label), PHASE_TYPE))
                if commands is not None:
                    writer.write(commands, int(stamp), store.serialize_cdr(
                        types[COMMAND_TYPE](layout=layout, data=log.effort[i]), COMMAND_TYPE))
                header = types['std_msgs/msg/Header'](
                    stamp=types['builtin_interfaces/msg/Time'](
                        sec=int(stamp // NS_PER_S), nanosec=int(stamp % NS_PER_S)),
                    frame_id='')
                message = types[JOINT_STATE_TYPE](
                    header=header, name=list(log.joint_names), position=log.position[i],
                    velocity=empty if log.velocity is None else log.velocity[i],
                    effort=log.effort[i])
                writer.write(states, int(stamp), store.serialize_cdr(message, JOINT_STATE_TYPE))
    except (WriterError, OSError) as error:
        raise LogError(f'{path}: cannot write the bag: {error}') from error


# ---------------------------------------------------------------------------------------------
# CSV
# ---------------------------------------------------------------------------------------------

def csv_header(joint_names: Sequence[str], velocity: bool = True, phase: bool = False) -> list:
    """Return the CSV column names: time, then per joint position[, velocity], effort."""
    fields = FIELDS if velocity else ('position', 'effort')
    return (['time'] + [f'{joint}_{field}' for joint in joint_names for field in fields]
            + (['phase'] if phase else []))


def write_csv(log: JointLog, path: str | pathlib.Path) -> None:
    """Write the log as CSV (schema: the module docstring); floats round-trip exactly."""
    columns = [log.times[:, None]]
    for j in range(len(log.joint_names)):
        columns += [log.position[:, j:j + 1]]
        if log.velocity is not None:
            columns += [log.velocity[:, j:j + 1]]
        columns += [log.effort[:, j:j + 1]]
    buffer = io.StringIO()
    np.savetxt(buffer, np.hstack(columns), fmt=CSV_FLOAT_FORMAT, delimiter=',')
    lines = buffer.getvalue().splitlines()
    if log.phase is not None:
        lines = [f'{line},{label}' for line, label in zip(lines, log.phase)]
    header = csv_header(log.joint_names, log.velocity is not None, log.phase is not None)
    try:
        pathlib.Path(path).write_text('\n'.join([','.join(header)] + lines) + '\n')
    except OSError as error:
        raise LogError(f'{path}: cannot write: {error}') from error


def read_csv(path: str | pathlib.Path) -> JointLog:
    """Read a CSV log written by :func:`write_csv` or by hand in its schema."""
    path = pathlib.Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as error:
        raise LogError(f'{path}: cannot read: {error}') from error
    lines = text.splitlines()
    if not lines:
        raise LogError(f'{path}: empty file (no header row)')
    try:
        joints, velocity, phase_column = _parse_header(lines[0].strip().split(','))
    except LogError as error:
        raise LogError(f'{path}: {error}') from None
    width = len(csv_header(joints, velocity, phase_column))
    rows = list(csv.reader(lines[1:]))
    short = [i for i, row in enumerate(rows) if len(row) != width]
    if short:
        raise LogError(f'{path}: truncated or corrupt file: row {short[0] + 2} has '
                       f'{len(rows[short[0]])} fields, the header {width}')
    numeric = width - phase_column
    try:
        data = np.array([row[:numeric] for row in rows], dtype=float).reshape(-1, numeric)
    except ValueError as error:
        raise LogError(f'{path}: corrupt file, a value is not a number: {error}') from None
    per_joint = 3 if velocity else 2
    block = data[:, 1:].reshape(len(data), len(joints), per_joint)
    try:
        return JointLog(data[:, 0], joints, block[:, :, 0],
                        block[:, :, 1] if velocity else None, block[:, :, -1],
                        np.array([row[-1] for row in rows]) if phase_column else None)
    except LogError as error:
        raise LogError(f'{path}: {error}') from None


def _parse_header(columns: list) -> tuple[tuple, bool, bool]:
    if not columns or columns[0] != 'time':
        raise LogError(f'the header must start with "time", got {",".join(columns)!r}')
    phase = columns[-1] == 'phase'
    joints = []
    for column in columns[1:len(columns) - phase]:
        joint, _, field = column.rpartition('_')
        if not joint or field not in FIELDS:
            raise LogError(f'unknown column {column!r} (expected <joint>_position, '
                           '<joint>_velocity, <joint>_effort or a last column phase)')
        if joint not in joints:
            joints.append(joint)
    if not joints:
        raise LogError('the header names no joint columns')
    for velocity in (True, False):
        if columns == csv_header(joints, velocity, phase):
            return tuple(joints), velocity, phase
    missing = [c for c in csv_header(joints, True, phase) if c not in columns]
    if missing == [f'{joint}_effort' for joint in joints]:
        raise LogError('missing effort: the header has no <joint>_effort columns')
    raise LogError(f'header columns out of schema (missing or misplaced: '
                   f'{", ".join(missing) or "order"}); expected '
                   f'{",".join(csv_header(joints, True, phase))}')
