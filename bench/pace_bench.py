"""
Pace benchmark: wall-clock figures that the tests once asserted as ratios (load moves them).

Figures, not asserts. Two rows:

* The installed ``mock_hardware`` in sim time, started at ``real_time_factor`` 1, then set to 4
  at run time (SetParameters, as a user would with ``ros2 param set``): simulated seconds per
  wall second over PACE_MEASURE_S each, from the stamps of the ``joint_states`` this process
  receives (test_mock_hardware checks that the factor is taken and the stream goes on).
* Sequential ``/solve_ik`` calls to an ik_node spun in this process's executor (as the node
  tests host it), RosSession.call one after another, CALLS in all: the median round trip of
  the first and of the last CALLS_COMPARED, and their ratio. A pile-up of done callbacks
  slowed calls down call after call with rclpy's ``spin_until_future_complete``; the tests
  check that nothing piles up (test_ik_node), this row what it would cost.

Our processes use ROS_DOMAIN_ID DOMAIN_ID (1..9: apart from the tests', the other benches' and
42) with discovery on localhost. Run alone: ``. tools/env.sh && python bench/pace_bench.py``.
"""

from __future__ import annotations

import math
import os
import platform
import sys
import time
from typing import Optional

from arm_kinematics.core.names import JOINT_STATES_TOPIC, NS_PER_S
from arm_kinematics.ros.child import Child
import numpy as np

DOMAIN_ID = 1 + os.getpid() % 9          # ROS_DOMAIN_ID of our processes: 1..9
DISCOVERY_S = 20.0                       # deadline for the mock's first message [s]
PACE_WARMUP_S = 0.5                      # after a start or a change, before measuring [s]
PACE_MEASURE_S = 3.0                     # wall seconds measured per factor [s]
FACTORS = (1.0, 4.0)                     # real_time_factor at start, then set at run time
CALLS = 3000                             # sequential /solve_ik calls
CALLS_COMPARED = 1000                    # the first and the last this many are compared
STOP_S = 5.0                             # SIGINT, then this long before SIGKILL [s]
MS = 1e3


def session(name: str):
    from arm_kinematics.ros.session import RosSession

    return RosSession(name, domain_id=DOMAIN_ID, signal_handlers=False)


def mock_paces() -> list[float]:
    """Return the installed mock's simulated seconds per wall second at each of FACTORS."""
    from arm_kinematics.ros.common import JOINT_STATE_QOS
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from sensor_msgs.msg import JointState

    stamps: list[tuple[float, int]] = []
    paces = []
    with session('pace_bench') as ros:
        ros.node.create_subscription(JointState, JOINT_STATES_TOPIC, lambda m: stamps.append(
            (time.monotonic(), m.header.stamp.sec * NS_PER_S + m.header.stamp.nanosec)),
            JOINT_STATE_QOS)
        child = Child.node('mock_hardware', '-p', 'use_sim_time:=true', '-p',
                           f'real_time_factor:={FACTORS[0]}',
                           env=dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID)))
        try:
            if not ros.spin_until(lambda: bool(stamps), DISCOVERY_S):
                raise RuntimeError(f'no {JOINT_STATES_TOPIC} within {DISCOVERY_S:g} s')
            client = ros.node.create_client(SetParameters, '/mock_hardware/set_parameters')
            for index, factor in enumerate(FACTORS):
                if index:
                    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                           double_value=factor)
                    answer = ros.call(client, SetParameters.Request(
                        parameters=[Parameter(name='real_time_factor', value=value)]))
                    if not answer.results[0].successful:
                        raise RuntimeError(f'real_time_factor {factor}: {answer.results[0]}')
                ros.spin_for(PACE_WARMUP_S)
                first = stamps[-1]
                ros.spin_for(PACE_MEASURE_S)
                last = stamps[-1]
                paces.append((last[1] - first[1]) / NS_PER_S / (last[0] - first[0]))
            child.check_alive()
        finally:
            child.stop(timeout=STOP_S)
            child.close()
    return paces


def call_drift() -> tuple[float, float]:
    """Median round trip [s] of the first and the last CALLS_COMPARED of CALLS calls."""
    from arm_kinematics.nodes.ik_node import IKNode
    from arm_kinematics_interfaces.srv import SolveIK
    from geometry_msgs.msg import Point

    with session('pace_bench_ik') as ros:
        ros.add_node(IKNode)
        client = ros.node.create_client(SolveIK, 'solve_ik')
        message = SolveIK.Request(target=Point(x=0.25, y=0.0, z=0.05), pitch=math.pi / 2)
        durations = []
        for _ in range(CALLS):
            start = time.perf_counter()
            ros.call(client, message)
            durations.append(time.perf_counter() - start)
    return (float(np.median(durations[:CALLS_COMPARED])),
            float(np.median(durations[-CALLS_COMPARED:])))


def main(argv: Optional[list[str]] = None) -> None:
    """Run the pace benchmark and print its rows."""
    print('== Pace benchmark (bench/pace_bench.py) ==')
    print(f'python {platform.python_version()}, {os.cpu_count()} CPUs, load average '
          + ' '.join(f'{load:.2f}' for load in os.getloadavg()))
    if os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') not in ('LOCALHOST', 'OFF'):
        print('note: skipped: source tools/env.sh (DDS discovery on localhost only)')
        return
    paces = mock_paces()
    print('mock_hardware, real_time_factor set at run time: '
          + ', '.join(f'{factor:g} -> {pace:.2f} sim s per wall s'
                      for factor, pace in zip(FACTORS, paces)))
    first, last = call_drift()
    print(f'/solve_ik, {CALLS} sequential calls on one executor: median {first * MS:.3f} ms '
          f'(first {CALLS_COMPARED}), {last * MS:.3f} ms (last {CALLS_COMPARED}), '
          f'{last / first:.2f}x (a pile-up would grow it call after call)')


if __name__ == '__main__':
    main(sys.argv[1:])
