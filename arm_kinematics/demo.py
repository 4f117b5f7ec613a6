"""
``make demo``: the arm's nodes end to end, over real DDS on this machine.

Starts fk_node and ik_node as their own processes (the installed executables, as ``ros2 run``
would), asks ``/solve_ik`` for a few targets, publishes each solution as a JointState and prints
the pose fk_node answers on ``/ee_pose`` beside the target, with the error in millimetres.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time

from ament_index_python.packages import get_package_prefix
from arm_kinematics.ros_client import ClientTimeout, RosClient
from arm_kinematics.ros_common import JOINT_STATE_QOS
from arm_kinematics_interfaces.srv import SolveIK
from geometry_msgs.msg import Point, PoseStamped

# Tool targets in base_link [m] and approach pitches [rad]; the last one is out of reach.
TARGETS = (
    ((0.25, 0.05, 0.05), math.pi / 2),
    ((0.15, -0.20, 0.10), math.pi / 2),
    ((-0.20, 0.15, 0.02), math.pi / 2),
    ((0.30, 0.00, 0.25), 0.0),
    ((0.80, 0.00, 0.10), math.pi / 2),
)
NODES = ('fk_node', 'ik_node')
# Deadlines [s]: nodes up and answering, one pose after a joint state, a node's clean exit.
START_TIMEOUT_S = 15.0
POSE_TIMEOUT_S = 5.0
STOP_TIMEOUT_S = 5.0


def start_node(executable: str) -> subprocess.Popen:
    """Start an installed executable of this package, as ``ros2 run arm_kinematics <exe>``."""
    path = f'{get_package_prefix("arm_kinematics")}/lib/arm_kinematics/{executable}'
    return subprocess.Popen([path], stderr=subprocess.PIPE, text=True)


def stop_nodes(processes: list[subprocess.Popen]) -> None:
    """Ctrl-C each node and wait for it; kill what does not stop."""
    for process in processes:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
    for process in processes:
        try:
            process.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            process.kill()


def run(ros: RosClient) -> int:
    """Solve each target, publish the solution, compare fk_node's pose; returns failures."""
    from sensor_msgs.msg import JointState

    solve = ros.client(SolveIK, 'solve_ik')
    joint_states = ros.node.create_publisher(JointState, 'joint_states', JOINT_STATE_QOS)
    poses = ros.collect(PoseStamped, 'ee_pose')
    if not ros.spin_until(lambda: joint_states.get_subscription_count() > 0, START_TIMEOUT_S):
        raise ClientTimeout('fk_node did not subscribe to /joint_states')
    print(f'{"target [m]":>24} {"pitch":>6}  {"solution [rad]":<44} {"/ee_pose [m]":>24} '
          f'{"error":>9}')
    failures = 0
    for index, (target, pitch) in enumerate(TARGETS):
        request = SolveIK.Request(target=Point(x=target[0], y=target[1], z=target[2]),
                                  pitch=pitch)
        response = ros.call(solve, request, START_TIMEOUT_S)
        where = ' '.join(f'{v:7.3f}' for v in target)
        if not response.success:
            print(f'{where:>24} {pitch:6.3f}  no solution: {response.message}')
            continue
        state = JointState(name=list(response.solution.name),
                           position=list(response.solution.position))
        state.header.stamp.sec = index + 1   # to match the pose fk_node answers with
        matching = [p for p in poses if p.header.stamp.sec == index + 1]
        deadline = time.monotonic() + POSE_TIMEOUT_S
        while not matching and time.monotonic() < deadline:
            joint_states.publish(state)
            ros.spin_until(lambda: any(p.header.stamp.sec == index + 1 for p in poses), 0.2)
            matching = [p for p in poses if p.header.stamp.sec == index + 1]
        if not matching:
            print(f'{where:>24} {pitch:6.3f}  no pose from fk_node within {POSE_TIMEOUT_S} s')
            failures += 1
            continue
        p = matching[0].pose.position
        error_mm = 1e3 * math.dist((p.x, p.y, p.z), target)
        solution = ' '.join(f'{v:7.3f}' for v in response.solution.position)
        reached = ' '.join(f'{v:7.3f}' for v in (p.x, p.y, p.z))
        print(f'{where:>24} {pitch:6.3f}  {solution:<44} {reached:>24} {error_mm:6.1e} mm')
        failures += error_mm > 1e-6
    return failures


def main() -> int:
    """Run the demo; exit 0 when every reachable target came back exactly."""
    print('arm_kinematics demo: fk_node + ik_node over DDS (localhost only)')
    processes = [start_node(name) for name in NODES]
    try:
        with RosClient('arm_kinematics_demo') as ros:
            failures = run(ros)
    except ClientTimeout as error:
        print(f'demo: {error}', file=sys.stderr)
        failures = 1
    except KeyboardInterrupt:
        failures = 1
    finally:
        stop_nodes(processes)
    for name, process in zip(NODES, processes):
        errors = process.stderr.read() if process.stderr else ''
        if process.returncode not in (0, None) or 'Traceback' in errors:
            print(f'demo: {name} exited with {process.returncode}:\n{errors}', file=sys.stderr)
            failures += 1
    print('demo: done' if not failures else f'demo: {failures} problem(s)')
    return 1 if failures else 0


if __name__ == '__main__':
    sys.exit(main())
