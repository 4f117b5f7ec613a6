"""
Joint logs: rosbag2 (mcap and sqlite3) and CSV round trips, and every bad log named.

Bags are real rosbag2 directories written in tmp_path with the rosbags writer, either by
logs.write_bag or, for the malformed ones, message by message below.
"""

import math
import pathlib
import shutil

from arm_kinematics.logs import joint_log as logs
from arm_kinematics.logs.joint_log import JointLog, LogError
import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

JOINTS = ('base_yaw', 'shoulder', 'elbow', 'wrist_pitch', 'wrist_roll')
STORAGES = ['mcap', 'sqlite3']
STORE = get_typestore(Stores.ROS2_JAZZY)
TYPES = STORE.types
COUNT = 200
RATE = 100.0


def sample_log(count=COUNT, velocity=True, phase=False, start=1.5):
    rng = np.random.default_rng(count)
    shape = (count, len(JOINTS))
    return JointLog(start + np.arange(count) / RATE, JOINTS, rng.standard_normal(shape),
                    rng.standard_normal(shape) if velocity else None,
                    rng.standard_normal(shape),
                    np.where(np.arange(count) < count // 2, 'hold', '') if phase else None)


def joint_state(stamp_ns, names=JOINTS, position=None, velocity=None, effort=None):
    size = len(names)
    header = TYPES['std_msgs/msg/Header'](
        stamp=TYPES['builtin_interfaces/msg/Time'](sec=int(stamp_ns // 10**9),
                                                   nanosec=int(stamp_ns % 10**9)),
        frame_id='')
    return TYPES[logs.JOINT_STATE_TYPE](
        header=header, name=list(names),
        position=np.zeros(size) if position is None else np.asarray(position, dtype=float),
        velocity=np.zeros(size) if velocity is None else np.asarray(velocity, dtype=float),
        effort=np.ones(size) if effort is None else np.asarray(effort, dtype=float))


def write_messages(path, storage, messages):
    """Write [(topic, msgtype, bag time [ns], message)] as a rosbag2 directory."""
    plugin = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}[storage]
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        connections = {}
        for topic, msgtype, stamp, message in messages:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=STORE)
            writer.write(connections[topic], stamp, STORE.serialize_cdr(message, msgtype))
    return path


def states(count=COUNT, **fields):
    """Return JointState messages 10 ms apart from 1 s, received 1 ms after their stamp."""
    return [(logs.DEFAULT_TOPIC, logs.JOINT_STATE_TYPE, 10**9 + i * 10**7 + 10**6,
             joint_state(10**9 + i * 10**7, position=np.full(5, float(i)), **fields))
            for i in range(count)]


def assert_same(a, b):
    assert a.joint_names == b.joint_names
    np.testing.assert_allclose(a.times, b.times, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(a.position, b.position)
    np.testing.assert_array_equal(a.effort, b.effort)
    if a.velocity is None:
        assert b.velocity is None
    else:
        np.testing.assert_array_equal(a.velocity, b.velocity)
    if a.phase is None:
        assert b.phase is None
    else:
        np.testing.assert_array_equal(a.phase, b.phase)


# ---------------------------------------------------------------------------------------------
# Round trips
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize('storage', STORAGES)
@pytest.mark.parametrize('velocity, phase', [(True, False), (False, True)])
def test_bag_round_trip(storage, velocity, phase, tmp_path):
    log = sample_log(velocity=velocity, phase=phase)
    logs.write_bag(log, tmp_path / 'run', storage=storage)
    storage_file = next(p for p in (tmp_path / 'run').iterdir() if p.suffix in ('.mcap', '.db3'))
    for path in (tmp_path / 'run', storage_file):
        back = logs.read_log(path)          # the directory, or its storage file alone
        assert_same(log, back)
    if not velocity:
        assert any('velocity' in note for note in back.notes)


@pytest.mark.parametrize('storage', STORAGES)
def test_effort_from_the_command_topic_by_zero_order_hold(storage, tmp_path):
    messages = states(effort=np.zeros(0))                  # JointState without effort
    commands = [(logs.DEFAULT_EFFORT_TOPIC, logs.COMMAND_TYPE, 10**9 + k * 3 * 10**7 + 5 * 10**5,
                 TYPES[logs.COMMAND_TYPE](layout=TYPES['std_msgs/msg/MultiArrayLayout'](
                     dim=[], data_offset=0), data=np.arange(5.0) + 10 * k))
                for k in range(1, COUNT // 3)]
    path = write_messages(tmp_path / 'run', storage, messages + commands)
    with pytest.raises(LogError, match='missing effort'):
        logs.read_bag(path)
    log = logs.read_bag(path, effort_topic=logs.DEFAULT_EFFORT_TOPIC)
    # The first command arrives at 1.0305 s: the states received before it are dropped.
    assert log.times[0] == pytest.approx(1.03) and len(log) == COUNT - 3
    assert any('dropped' in note for note in log.notes)
    received = log.times + 1e-3
    latest = np.minimum(np.floor((received - 1.0005) / 0.03 + 1e-9), COUNT // 3 - 1)
    np.testing.assert_allclose(log.effort[:, 0], 10 * latest)
    np.testing.assert_allclose(log.effort[:, 4], 10 * latest + 4)
    reordered = logs.read_bag(path, effort_topic=logs.DEFAULT_EFFORT_TOPIC,
                              command_joints=JOINTS[::-1])
    np.testing.assert_allclose(reordered.effort[:, 0], log.effort[:, 4])


def test_read_bag_reports_progress(tmp_path, monkeypatch):
    monkeypatch.setattr(logs, 'PROGRESS_EVERY', 50)
    logs.write_bag(sample_log(), tmp_path / 'run')
    fractions = []
    logs.read_bag(tmp_path / 'run', progress=fractions.append)
    assert fractions == [0.25, 0.5, 0.75, 1.0]


def test_write_bag_with_the_command_topic_reads_back(tmp_path):
    log = sample_log()
    logs.write_bag(log, tmp_path / 'run', effort_topic=logs.DEFAULT_EFFORT_TOPIC)
    assert_same(log, logs.read_bag(tmp_path / 'run', effort_topic=logs.DEFAULT_EFFORT_TOPIC))
    with pytest.raises(LogError, match='exists already'):
        logs.write_bag(log, tmp_path / 'run')


def test_joints_are_matched_by_name_and_selected(tmp_path):
    shuffled = ('gripper',) + JOINTS[::-1]
    messages = [(logs.DEFAULT_TOPIC, logs.JOINT_STATE_TYPE, 10**9 + i * 10**7,
                 joint_state(10**9 + i * 10**7, names=shuffled, position=np.arange(6.0) + i,
                             velocity=np.zeros(6), effort=np.zeros(6)))
                for i in range(COUNT)]
    path = write_messages(tmp_path / 'run', 'mcap', messages)
    log = logs.read_bag(path, joint_names=JOINTS)
    assert log.joint_names == JOINTS
    np.testing.assert_array_equal(log.position[0], [5, 4, 3, 2, 1])
    assert logs.read_bag(path).joint_names == shuffled
    np.testing.assert_array_equal(log.select(['elbow', 'base_yaw']).position[0], [3, 5])
    with pytest.raises(LogError, match="joint 'hand' is not in the log"):
        log.select(['hand'])


def test_velocity_that_is_nan_throughout_is_no_velocity(tmp_path):
    path = write_messages(tmp_path / 'run', 'mcap', states(velocity=np.full(5, math.nan)))
    log = logs.read_bag(path)
    assert log.velocity is None and any('NaN throughout' in note for note in log.notes)
    messages = states()
    messages[3][3].velocity[0] = math.nan
    with pytest.raises(LogError, match='velocity of base_yaw is nan'):
        logs.read_bag(write_messages(tmp_path / 'partial', 'mcap', messages))


def test_zero_stamps_fall_back_to_receive_times(tmp_path):
    messages = [(topic, msgtype, stamp, joint_state(0)) for topic, msgtype, stamp, _ in states()]
    log = logs.read_bag(write_messages(tmp_path / 'run', 'sqlite3', messages))
    assert log.times[0] == pytest.approx(1.001)
    assert any('receive times' in note for note in log.notes)


@pytest.mark.parametrize('velocity, phase', [(True, True), (False, False)])
def test_csv_round_trip_is_exact(velocity, phase, tmp_path):
    log = sample_log(velocity=velocity, phase=phase)
    logs.write_csv(log, tmp_path / 'run.csv')
    header = (tmp_path / 'run.csv').read_text().splitlines()[0]
    assert header.startswith('time,base_yaw_position,' + ('base_yaw_velocity,' if velocity
                                                          else '') + 'base_yaw_effort,')
    assert header.endswith(',phase') == phase
    assert_same(log, logs.read_log(tmp_path / 'run.csv'))


def test_csv_written_by_hand(tmp_path):
    rows = ['time,a_position,a_effort,b_position,b_effort']
    rows += [f'{i / 100},{i},{2 * i},{-i},0.5' for i in range(20)]
    (tmp_path / 'hand.csv').write_text('\n'.join(rows) + '\n')
    log = logs.read_csv(tmp_path / 'hand.csv')
    assert log.joint_names == ('a', 'b') and log.velocity is None
    np.testing.assert_array_equal(log.effort[:, 1], 0.5)


# ---------------------------------------------------------------------------------------------
# Bad logs: a LogError naming the problem, never a partial log
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize('storage', STORAGES)
@pytest.mark.parametrize('case, words', [
    ('missing effort', 'missing effort: JointState 0 has an empty effort array'),
    ('unsorted', 'unsorted stamps: JointState 100'),
    ('duplicate', 'duplicate stamp: JointState 100'),
    ('nan', 'position of elbow is nan (NaN or infinite) at sample 7'),
    ('absent topic', "no topic '/joint_states' in the bag (topics: /other)"),
    ('wrong type', "topic '/joint_states' has type std_msgs/msg/String, not sensor_msgs"),
    ('too few', 'too few samples: 5'),
    ('no messages', "too few samples: no message on '/joint_states'"),
    ('missing joint', 'JointState 0 has no joint(s) wrist_roll'),
    ('length', 'JointState 0 has 5 names but 4 velocity values'),
])
def test_bad_bags_are_named(storage, case, words, tmp_path):
    messages = states()
    if case == 'missing effort':
        messages = states(effort=np.zeros(0))
    elif case in ('unsorted', 'duplicate'):
        topic, msgtype, stamp, _ = messages[100]
        late = 10**9 + (98 if case == 'unsorted' else 99) * 10**7
        messages[100] = (topic, msgtype, stamp, joint_state(late))
    elif case == 'nan':
        messages[7][3].position[2] = math.nan
    elif case == 'absent topic':
        messages = [('/other',) + m[1:] for m in messages]
    elif case == 'wrong type':
        messages = [(logs.DEFAULT_TOPIC, 'std_msgs/msg/String', 10**9,
                     TYPES['std_msgs/msg/String'](data='hello'))]
    elif case == 'too few':
        messages = messages[:5]
    elif case == 'no messages':
        messages = [('/other',) + messages[0][1:]]
        path = tmp_path / 'run'
        with Writer(path, version=9, storage_plugin={'mcap': StoragePlugin.MCAP, 'sqlite3':
                                                     StoragePlugin.SQLITE3}[storage]) as writer:
            writer.add_connection(logs.DEFAULT_TOPIC, logs.JOINT_STATE_TYPE, typestore=STORE)
        messages = None
    elif case == 'missing joint':
        messages = [(t, m, s, joint_state(s, names=JOINTS[:4], position=np.zeros(4),
                                          velocity=np.zeros(4), effort=np.zeros(4)))
                    for t, m, s, _ in messages]
    elif case == 'length':
        messages = states(velocity=np.zeros(4))
    path = tmp_path / 'run' if messages is None else write_messages(tmp_path / 'run', storage,
                                                                    messages)
    with pytest.raises(LogError) as info:
        logs.read_bag(path, joint_names=JOINTS)
    assert words in str(info.value) and str(path) in str(info.value)


def test_absent_command_topic_and_wrong_command_width(tmp_path):
    path = write_messages(tmp_path / 'run', 'mcap', states())
    with pytest.raises(LogError, match="no topic '/forward_effort_controller/commands'"):
        logs.read_bag(path, effort_topic=logs.DEFAULT_EFFORT_TOPIC)
    command = TYPES[logs.COMMAND_TYPE](
        layout=TYPES['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0), data=np.zeros(3))
    path = write_messages(tmp_path / 'short', 'mcap', [(
        logs.DEFAULT_EFFORT_TOPIC, logs.COMMAND_TYPE, 10**8, command)] + states())
    with pytest.raises(LogError, match=r'commands have \[3\] values, expected 5'):
        logs.read_bag(path, effort_topic=logs.DEFAULT_EFFORT_TOPIC)


@pytest.mark.parametrize('storage', STORAGES)
@pytest.mark.parametrize('damage', ['truncated', 'garbage', 'no metadata'])
def test_truncated_or_corrupt_bags_are_named(storage, damage, tmp_path):
    logs.write_bag(sample_log(count=2000), tmp_path / 'run', storage=storage)
    data_file = next(p for p in (tmp_path / 'run').iterdir() if p.suffix in ('.mcap', '.db3'))
    content = data_file.read_bytes()
    if damage == 'truncated':
        data_file.write_bytes(content[:len(content) * 2 // 3])
    elif damage == 'garbage':
        data_file.write_bytes(b'\x00not a bag\xff' * 1000)
    else:
        (tmp_path / 'run' / 'metadata.yaml').unlink()
    with pytest.raises(LogError, match='truncated or corrupt'):
        logs.read_bag(tmp_path / 'run')


def test_a_bag_missing_messages_its_metadata_lists_is_truncated(tmp_path):
    logs.write_bag(sample_log(), tmp_path / 'run', storage='mcap')
    copy = tmp_path / 'copy'
    shutil.copytree(tmp_path / 'run', copy)
    metadata = copy / 'metadata.yaml'
    metadata.write_text(metadata.read_text().replace(f'message_count: {COUNT}',
                                                     f'message_count: {COUNT + 50}'))
    with pytest.raises(LogError, match=f'lists {COUNT + 50} messages'):
        logs.read_bag(copy)


def test_missing_file():
    with pytest.raises(LogError, match='no such file'):
        logs.read_log(pathlib.Path('/nonexistent/run'))
    with pytest.raises(LogError, match='cannot read'):
        logs.read_log(pathlib.Path('/nonexistent/run.csv'))


@pytest.mark.parametrize('text, words', [
    ('', 'empty file'),
    ('t,a_position,a_effort\n0,1,2\n', 'the header must start with "time"'),
    ('time,a_position,a_speed\n', "unknown column 'a_speed'"),
    ('time,a_position,a_velocity\n0,1,2\n', 'missing effort'),
    ('time,a_position,a_effort,b_position\n', 'header columns out of schema'),
    ('time,a_position,a_effort\n' + ''.join(f'{i},0,0\n' for i in range(5)), 'too few samples'),
    ('time,a_position,a_effort\n' + ''.join(f'{i},0,0\n' for i in range(20)) + '20,0',
     'truncated or corrupt file: row 22 has 2 fields'),
    ('time,a_position,a_effort\n' + ''.join(f'{i},0,x\n' for i in range(20)), 'not a number'),
    ('time,a_position,a_effort\n' + ''.join(f'{i},0,nan\n' for i in range(20)),
     'effort of a is nan (NaN or infinite) at sample 0'),
    ('time,a_position,a_effort\n' + ''.join(f'{i % 15},0,0\n' for i in range(20)),
     'unsorted stamps: sample 15'),
    ('time,a_position,a_effort\n' + ''.join(f'{min(i, 12)},0,0\n' for i in range(20)),
     'duplicate stamp: sample 13'),
])
def test_bad_csv_is_named(text, words, tmp_path):
    path = tmp_path / 'bad.csv'
    path.write_text(text)
    with pytest.raises(LogError) as info:
        logs.read_csv(path)
    assert words in str(info.value) and str(path) in str(info.value)


def test_joint_log_validates_itself():
    log = sample_log()
    with pytest.raises(LogError, match='missing effort'):
        JointLog(log.times, JOINTS, log.position, None, None)
    with pytest.raises(LogError, match=r'position must have shape \(200, 5\)'):
        JointLog(log.times, JOINTS, log.position[:, :4], None, log.effort)
    with pytest.raises(LogError, match='joint names must be unique'):
        JointLog(log.times, ('a',) * 5, log.position, None, log.effort)
    with pytest.raises(LogError, match='velocity of shoulder is inf'):
        velocity = log.velocity.copy()
        velocity[3, 1] = math.inf
        JointLog(log.times, JOINTS, log.position, velocity, log.effort)
    with pytest.raises(LogError, match='phase labels cannot hold commas'):
        JointLog(log.times, JOINTS, log.position, None, log.effort, np.full(COUNT, 'a,b'))
    part = log.rows(slice(10, 50))
    assert len(part) == 40 and part.times[0] == log.times[10]
