"""fk_node over real DDS: poses for joint states, bad messages refused, the FK service."""

import io
import math
import xml.etree.ElementTree as ElementTree

from arm_kinematics.core.config import default_config
from arm_kinematics.core.kinematics import fk_base_to_tool, quaternion_to_matrix
from arm_kinematics.core.urdf import arm_urdf
from arm_kinematics.nodes.fk_node import FKNode
from arm_kinematics.ros.child import Child
from arm_kinematics.ros.common import JOINT_STATE_QOS
from arm_kinematics.view.ros_side import LATCHED_QOS
from arm_kinematics_interfaces.srv import ComputeFK
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest

from sensor_msgs.msg import JointState
from std_msgs.msg import String

# Real nodes over DDS (make test-fast skips them).
pytestmark = pytest.mark.ros

ARM = default_config()
NAMES = list(ARM.joint_names)


def joint_state(names, positions, stamp_ns=0):
    message = JointState(name=list(names), position=[float(v) for v in positions])
    message.header.stamp = Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    return message


def pose_matrix(pose):
    p, o = pose.position, pose.orientation
    matrix = np.eye(4)
    matrix[:3, :3] = quaternion_to_matrix((o.x, o.y, o.z, o.w))
    matrix[:3, 3] = (p.x, p.y, p.z)
    return matrix


def started_fk_node(ros):
    """fk_node in the harness, with the probe's joint_states publisher and ee_pose list matched."""
    node = ros.add_node(FKNode)
    poses = ros.collect(PoseStamped, 'ee_pose')
    publisher = ros.node.create_publisher(JointState, 'joint_states', JOINT_STATE_QOS)
    ros.wait_for_subscribers(publisher)
    ros.wait_for_subscribers(node.pose_publisher)
    return poses, publisher


def test_poses_equal_core_fk_with_any_joint_order_and_extra_joints(ros):
    poses, publisher = started_fk_node(ros)
    rng = np.random.default_rng(0)
    sent = []
    for index in range(60):
        q = rng.uniform(-math.pi, math.pi, 5)
        order = rng.permutation(5)
        names = [NAMES[i] for i in order] + ['gripper_finger']
        values = [q[i] for i in order] + [0.01]
        publisher.publish(joint_state(names, values, stamp_ns=10**9 + index))
        sent.append(q)
        assert ros.spin_until(lambda: len(poses) == index + 1), f'no pose for message {index}'
    for q, pose in zip(sent, poses):
        assert pose.header.frame_id == 'base_link'
        np.testing.assert_allclose(pose_matrix(pose.pose), fk_base_to_tool(q, ARM), atol=1e-12)
    assert [p.header.stamp.nanosec for p in poses] == list(range(60))


@pytest.mark.parametrize('bad', [
    joint_state(NAMES[:4], [0.0] * 4),                      # a joint missing
    joint_state(NAMES, [0.0] * 4),                          # lengths differ
    joint_state(NAMES, [0.0, math.nan, 0.0, 0.0, 0.0]),     # not finite
    joint_state(NAMES[:4] + [NAMES[0]], [0.0] * 5),         # a joint twice
])
def test_bad_joint_states_give_no_pose_and_the_node_goes_on(ros, bad):
    poses, publisher = started_fk_node(ros)
    publisher.publish(bad)
    publisher.publish(joint_state(NAMES, [0.0] * 5, stamp_ns=7))   # in order, after the bad one
    assert ros.spin_until(lambda: poses)
    assert len(poses) == 1 and poses[0].header.stamp.nanosec == 7   # the good one's pose only
    assert poses[0].pose.position.x == pytest.approx(0.48)


def test_compute_fk_service(ros):
    ros.add_node(FKNode)
    client = ros.node.create_client(ComputeFK, 'compute_fk')
    q = [0.3, -0.2, 0.5, 0.1, -0.4]
    request = ComputeFK.Request(joint_names=NAMES[::-1], positions=q[::-1])
    response = ros.call(client, request)
    assert response.success and response.message == ''
    assert response.pose.header.frame_id == 'base_link'
    np.testing.assert_allclose(pose_matrix(response.pose.pose), fk_base_to_tool(q, ARM),
                               atol=1e-12)
    response = ros.call(client, ComputeFK.Request(joint_names=NAMES[:3], positions=[0.0] * 3))
    assert not response.success and 'missing joint(s) wrist_pitch, wrist_roll' in response.message


def test_installed_fk_node_runs_as_a_process_and_stops_cleanly(ros):
    node = Child.node('fk_node')
    try:
        client = ros.node.create_client(ComputeFK, 'compute_fk')
        response = ros.call(client, ComputeFK.Request(joint_names=NAMES, positions=[0.0] * 5))
        assert response.success
        assert response.pose.pose.position.x == pytest.approx(0.48)
        poses = ros.collect(PoseStamped, 'ee_pose')
        publisher = ros.node.create_publisher(JointState, 'joint_states', JOINT_STATE_QOS)
        assert ros.publish_until(publisher, joint_state(NAMES, [0.0] * 5), lambda: poses)
    finally:
        code = node.stop()
        err = node.stderr()
        print(f'fk_node stderr:\n{err}')      # shown if a call above failed
    assert code == 0, err
    assert 'Traceback' not in err


def test_stale_input_is_diagnosed_and_recovery_is_automatic(ros):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.parameter import Parameter
    settings = {'stale_timeout': 0.3, 'diagnostics_period': 0.1}
    node = ros.add_node(FKNode, parameter_overrides=[Parameter(k, value=v)
                                                     for k, v in settings.items()])
    reports = ros.collect(DiagnosticArray, '/diagnostics')
    publisher = ros.node.create_publisher(JointState, 'joint_states', JOINT_STATE_QOS)
    ros.wait_for_subscribers(publisher)
    ros.wait_for_subscribers(node.diagnostics_publisher)

    def latest():
        return reports[-1].status[0] if reports else None

    def stream_for(seconds):
        for _ in range(int(seconds / 0.02)):
            publisher.publish(joint_state(NAMES, [0.0] * 5))
            ros.spin_for(0.02)

    assert ros.spin_until(lambda: latest() and latest().level == DiagnosticStatus.WARN)
    assert 'no joint_states received yet' in latest().message
    stream_for(0.5)
    assert latest().level == DiagnosticStatus.OK and 'receiving joint_states' in latest().message
    assert ros.spin_until(lambda: latest().level == DiagnosticStatus.WARN)   # the input stops
    assert 'joint_states stale' in latest().message and latest().name.startswith('fk_node')
    stream_for(0.5)                                                           # and comes back
    assert latest().level == DiagnosticStatus.OK


def test_joint_state_qos_can_be_made_reliable_by_parameter(ros):
    from rclpy.parameter import Parameter
    from rclpy.qos import ReliabilityPolicy
    override = 'qos_overrides./joint_states.subscription.reliability'
    node = ros.add_node(FKNode, parameter_overrides=[Parameter(override, value='reliable')])
    assert ros.spin_until(lambda: ros.node.get_subscriptions_info_by_topic('/joint_states'))
    (info,) = [i for i in ros.node.get_subscriptions_info_by_topic('/joint_states')
               if i.node_name == node.get_name()]
    assert info.qos_profile.reliability == ReliabilityPolicy.RELIABLE


def test_robot_description_is_the_urdf_and_a_late_subscriber_gets_it(ros):
    ros.add_node(FKNode)
    ros.spin_for(1.0)     # up for a while: only a transient-local publisher still has it
    received = []
    ros.node.create_subscription(String, 'robot_description', received.append, LATCHED_QOS)
    assert ros.spin_until(lambda: received), 'no robot_description for a late subscriber'
    text = received[0].data
    assert text == arm_urdf(ARM)
    assert ElementTree.fromstring(text).tag == 'robot'
    import yourdfpy                  # an independent reader: it parses as the arm's URDF

    urdf = yourdfpy.URDF.load(io.StringIO(text), build_scene_graph=False, load_meshes=False)
    assert list(urdf.actuated_joint_names) == NAMES
    assert {'base_link', 'tool0'} <= {link.name for link in urdf.robot.links}
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    infos = [i for i in ros.node.get_publishers_info_by_topic('/robot_description')
             if i.node_name == 'fk_node']
    assert len(infos) == 1
    assert infos[0].qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert infos[0].qos_profile.reliability == ReliabilityPolicy.RELIABLE
