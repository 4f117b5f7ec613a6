"""
End to end over real DDS: mock_hardware + fk_node + ik_node + motion_node, in sim time.

A point on ``clicked_point`` (ik_node with ``command_on_click``) becomes a PTP ``move_to`` goal,
motion_node plans it and sends the trajectory, mock_hardware moves the arm, fk_node turns its
joint states into ``ee_pose``; the arm has arrived when the pose is within 1 mm of the point.
Every wait is a wall-clock deadline (the harness's); the simulation runs as fast as it can, so
seconds of motion take a fraction of that.
"""

import math

from arm_kinematics.core.names import NS_PER_S, stamp_seconds
from arm_kinematics.nodes.fk_node import FKNode
from arm_kinematics.nodes.ik_node import IKNode
from arm_kinematics.nodes.mock_hardware import MockHardware
from arm_kinematics.nodes.motion_node import MotionNode
from arm_kinematics.ros.child import Child
from geometry_msgs.msg import Point, PointStamped, PoseStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from ros_harness import DEADLINE_S

# Real nodes over DDS (make test-fast skips them).
pytestmark = pytest.mark.ros

ARRIVED_M = 1e-3                  # the tolerance on the tool position [m]
HOLD_S = 1.0                      # simulated time the arm must then stay there [s]
SIM_EPOCH_LIMIT_S = 1000.0        # sim time starts at 0: stamps below this are not wall time [s]
# Re-click until the arm arrives: discovery may drop one, and motion_node rejects a click
# while the previous goal still runs [s].
CLICK_PERIOD_S = 0.5
TARGETS = [(0.25, 0.05, 0.05), (0.2, -0.1, 0.12), (0.15, 0.2, 0.08)]


def click(x, y, z):
    message = PointStamped(point=Point(x=float(x), y=float(y), z=float(z)))
    message.header.frame_id = 'base_link'
    return message


def distance(pose, target):
    p = pose.pose.position
    return math.dist((p.x, p.y, p.z), target)


def stamp_s(pose):
    return stamp_seconds(pose.header.stamp)


def move_to(ros, clicks, poses, target):
    """Click target until ee_pose is within ARRIVED_M of it, then check it stays HOLD_S."""
    arrived = ros.publish_until(clicks, click(*target),
                                lambda: bool(poses) and distance(poses[-1], target) < ARRIVED_M,
                                period=CLICK_PERIOD_S, timeout=3 * DEADLINE_S)
    assert arrived, f'ee_pose {poses[-1].pose.position if poses else None} never reached {target}'
    since = stamp_s(poses[-1])
    assert ros.spin_until(lambda: stamp_s(poses[-1]) >= since + HOLD_S)
    assert all(distance(p, target) < ARRIVED_M for p in poses if stamp_s(p) >= since)
    assert since < SIM_EPOCH_LIMIT_S                        # stamped in simulated time


def test_clicked_points_move_the_simulated_arm_there_in_one_process(ros):
    sim_time = Parameter('use_sim_time', value=True)
    # Reliable joint_states (as ros2_control's broadcaster) reach best-effort and reliable
    # subscriptions alike, whatever QoS overrides other tests of this session left behind.
    ros.add_node(MockHardware, parameter_overrides=[
        sim_time, Parameter('real_time_factor', value=0.0),
        Parameter('qos_overrides./joint_states.publisher.reliability', value='reliable')])
    ros.add_node(FKNode, parameter_overrides=[sim_time])
    ik_node = ros.add_node(IKNode, parameter_overrides=[
        sim_time, Parameter('command_on_click', value=True)])
    ros.add_node(MotionNode, parameter_overrides=[sim_time])
    poses = ros.collect(PoseStamped, 'ee_pose')
    clicks = ros.node.create_publisher(PointStamped, 'clicked_point', 10)
    ros.wait_for_subscribers(clicks)
    for target in TARGETS:
        move_to(ros, clicks, poses, target)
    assert ik_node.get_clock().now().nanoseconds < SIM_EPOCH_LIMIT_S * NS_PER_S  # on /clock


def test_clicked_point_moves_the_arm_with_each_node_in_its_own_process(ros):
    nodes = [
        Child.node('mock_hardware', '-p', 'use_sim_time:=true', '-p', 'real_time_factor:=0.0'),
        Child.node('fk_node', '-p', 'use_sim_time:=true'),
        Child.node('ik_node', '-p', 'use_sim_time:=true', '-p', 'command_on_click:=true'),
        Child.node('motion_node', '-p', 'use_sim_time:=true'),
    ]
    try:
        poses = ros.collect(PoseStamped, 'ee_pose')
        clicks = ros.node.create_publisher(PointStamped, 'clicked_point', 10)
        ros.wait_for_subscribers(clicks)
        move_to(ros, clicks, poses, TARGETS[0])
    finally:
        results = [(node.stop(), node.stderr()) for node in nodes]
    for code, err in results:
        assert code == 0, err
        assert 'Traceback' not in err
    assert np.isfinite([stamp_s(p) for p in poses]).all()
