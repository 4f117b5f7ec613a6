"""The RViz config in share/: it names this package's topics, frame and compatible QoS."""

from arm_kinematics.core.names import (
    BASE_FRAME, CLICKED_POINT_TOPIC, EE_POSE_TOPIC, ROBOT_DESCRIPTION_TOPIC)
from arm_kinematics.nodes.fk_node import DESCRIPTION_QOS
from rclpy.qos import DurabilityPolicy
from ros_harness import REPO
import yaml

CONFIG = yaml.safe_load((REPO / 'rviz' / 'arm.rviz').read_text())
MANAGER = CONFIG['Visualization Manager']


def display(kind: str) -> dict:
    return next(d for d in MANAGER['Displays'] if d['Class'] == f'rviz_default_plugins/{kind}')


def test_rviz_shows_the_robot_description_fk_node_latches():
    topic = display('RobotModel')['Description Topic']
    assert topic['Value'] == '/' + ROBOT_DESCRIPTION_TOPIC
    assert DESCRIPTION_QOS.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert topic['Durability Policy'] == 'Transient Local'    # else it misses the latched URDF


def test_rviz_shows_the_tool_pose_and_clicks_points_for_ik_node():
    assert display('Pose')['Topic']['Value'] == '/' + EE_POSE_TOPIC
    # best effort takes fk_node's reliable poses, and never backs up a 1 kHz stream
    assert display('Pose')['Topic']['Reliability Policy'] == 'Best Effort'
    publish = next(t for t in MANAGER['Tools'] if t['Class'].endswith('/PublishPoint'))
    assert publish['Topic']['Value'] == '/' + CLICKED_POINT_TOPIC
    assert MANAGER['Global Options']['Fixed Frame'] == BASE_FRAME
