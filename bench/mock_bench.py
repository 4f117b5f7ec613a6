"""
Mock arm benchmark: physics steps per second of the simulation core, and /joint_states timing.

Figures, not asserts. Two parts:

* Core (no ROS; rclpy is not even imported): :class:`ArmSimulation` on the packaged arm at
  1 kHz, both plants (rigid body, per joint), one scenario per row (holding still, a position
  move, an effort command, the shoulder under effort with the rest held, Hermite and linear
  trajectories, Coulomb friction on). Each row times ``step(CORE_STEPS)`` CORE_REPEAT
  times and reports the median as steps per second; ``x real time`` is that over the physics
  rate.
* Node (real DDS): the installed ``mock_hardware`` runs as its own process (discovery on
  localhost, a private ROS_DOMAIN_ID); this process subscribes ``joint_states`` with the nodes'
  JOINT_STATE_QOS and notes ``time.monotonic()`` at the start of each callback. After
  NODE_WARMUP_S, NODE_MEASURE_S of arrivals give the interval p50/p99/max [ms] (the jitter
  users see, our executor included) at publish_rate 100 Hz and 1 kHz in real time, and the
  stamps' intervals (the node stamps each sample's own time, so these should be exact). Lost:
  stamps missing in the received span. Node CPU: the process' CPU time over the wall time
  (/proc/<pid>/stat). A last row runs the mock in sim time as fast as it can
  (``use_sim_time``, ``real_time_factor`` 0) and reports simulated seconds per wall second.

Run alone: ``. tools/env.sh && python bench/mock_bench.py``.
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import time
from typing import Callable, NamedTuple, Optional

from arm_kinematics.core.config import default_config
from arm_kinematics.core.names import JOINT_STATES_TOPIC, NS_PER_S
from arm_kinematics.dynamics.per_joint import ArmDynamics, load_dynamics
from arm_kinematics.dynamics.rigid_body import load_true_inertials
from arm_kinematics.dynamics.simulation import (
    ArmSimulation, PHYSICS_RATE_HZ, PLANT_MODELS, RIGID_BODY)
from arm_kinematics.ros.child import Child
import numpy as np

CORE_STEPS = 20_000          # physics steps per timed core run
CORE_REPEAT = 5              # timed runs per core row (median)
STEPS_GOAL = 50_000.0        # physics steps per second (50x real time at 1 kHz)
DOMAIN_ID = 200 + os.getpid() % 30     # our processes' ROS_DOMAIN_ID: 200..229, never 42
DISCOVERY_S = 20.0           # deadline for the node to start and its first message [s]
NODE_WARMUP_S = 1.0          # arrivals ignored after the first message [s]
NODE_MEASURE_S = 5.0         # arrivals measured per row [s]
STOP_S = 5.0                 # SIGINT, then this long before SIGKILL [s]
SPIN_STEP_S = 0.01           # spin_once timeout of our subscriber [s]
PUBLISH_RATES_HZ = (100.0, 1000.0)
MS = 1e3


# ---------------------------------------------------------------------------------------------
# Core
# ---------------------------------------------------------------------------------------------

def core_scenarios() -> list[tuple[str, Callable[[], ArmSimulation]]]:
    """Return (name, make) per plant and scenario; make() returns a simulation, commanded."""
    arm, dynamics, inertials = default_config(), load_dynamics(), load_true_inertials()
    names = arm.joint_names
    free = arm.replace(lower=(-1e6,) * 5, upper=(1e6,) * 5)   # long runs stay off the limits
    rows = []
    for model in PLANT_MODELS:
        def sim(config=arm, model=model, coulomb=0.0):
            return ArmSimulation(
                config, ArmDynamics(**{**vars(dynamics), 'coulomb': (coulomb,) * 5}),
                model=model, inertials=inertials.replace(friction=(coulomb,) * 5))

        def hold(sim=sim):
            return sim()

        def move(sim=sim):
            made = sim(free)
            made.command_positions([1e5] * 5)     # the reference keeps moving for the whole run
            return made

        def effort(sim=sim, coulomb=0.0):
            made = sim(free, coulomb=coulomb)
            made.command_efforts([0.5, 2.0, 1.0, 0.2, 0.05])
            return made

        def shoulder(sim=sim):
            made = sim(free)
            made.command_efforts([1.0], joints=['shoulder'])   # the others held
            return made

        def trajectory(velocities: bool, sim=sim):
            def make():
                made = sim()
                times = np.linspace(0.1, CORE_STEPS / PHYSICS_RATE_HZ, 50)
                positions = np.sin(times)[:, None] * np.ones(5)
                slopes = np.cos(times)[:, None] * np.ones(5) if velocities else [[]] * len(times)
                made.command_trajectory(names, times, positions, slopes)
                return made
            return make

        rows += [(f'{model}: {name}', make) for name, make in (
            ('position, holding still', hold), ('position, moving', move), ('effort', effort),
            ('shoulder effort, rest held', shoulder),
            ('trajectory, cubic Hermite', trajectory(True)),
            ('trajectory, linear', trajectory(False)),
            ('effort, Coulomb friction', lambda effort=effort: effort(coulomb=0.02)))]
    return rows


def core_rows() -> list[tuple[str, float]]:
    """Return (scenario, steps per second) for every scenario."""
    rows = []
    for name, make in core_scenarios():
        times = []
        for _ in range(CORE_REPEAT):
            sim = make()
            start = time.perf_counter()
            sim.step(CORE_STEPS)
            times.append(time.perf_counter() - start)
        rows.append((name, CORE_STEPS / statistics.median(times)))
    return rows


# ---------------------------------------------------------------------------------------------
# Node
# ---------------------------------------------------------------------------------------------

class NodeRow(NamedTuple):
    """One node row: arrival and stamp intervals [s], loss, CPU share, sim speed."""

    mode: str
    received: int
    arrival: tuple[float, float, float]     # p50, p99, max
    stamp: tuple[float, float, float]
    lost: int
    cpu: float                              # node CPU seconds per wall second
    sim_speed: float                        # simulated seconds per wall second


def interval_stats(values: np.ndarray) -> tuple[float, float, float]:
    """Return p50, p99 and max of the intervals (nan if none)."""
    if len(values) == 0:
        return (float('nan'),) * 3
    p50, p99 = np.percentile(values, (50, 99))
    return float(p50), float(p99), float(values.max())


def measure_node(mode: str, ros_args: list[str]) -> NodeRow:
    """Run mock_hardware with ros_args, record joint_states arrivals, and summarise them."""
    from arm_kinematics.ros.common import JOINT_STATE_QOS
    from arm_kinematics.ros.session import RosSession
    from sensor_msgs.msg import JointState

    arrivals: list[tuple[float, int]] = []
    with RosSession('mock_bench', domain_id=DOMAIN_ID, signal_handlers=False) as ros:
        ros.node.create_subscription(
            JointState, JOINT_STATES_TOPIC,
            lambda m: arrivals.append((time.monotonic(),
                                       m.header.stamp.sec * NS_PER_S + m.header.stamp.nanosec)),
            JOINT_STATE_QOS)
        child = Child.node('mock_hardware', *ros_args,
                           env=dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID)))
        try:
            deadline = time.monotonic() + DISCOVERY_S
            while not arrivals:
                child.check_alive()
                if time.monotonic() > deadline:
                    raise RuntimeError(f'no {JOINT_STATES_TOPIC} within {DISCOVERY_S:g} s')
                ros.executor.spin_once(timeout_sec=SPIN_STEP_S)
            ros.spin_for(NODE_WARMUP_S)
            arrivals.clear()
            cpu_start, wall_start = child.cpu_seconds(), time.monotonic()
            ros.spin_for(NODE_MEASURE_S)
            cpu = (child.cpu_seconds() - cpu_start) / (time.monotonic() - wall_start)
            child.check_alive()
        finally:
            child.stop(timeout=STOP_S)
            child.close()
    wall = np.array([a for a, _ in arrivals])
    stamps = np.array([s for _, s in arrivals])
    stamp_steps = np.diff(stamps) / NS_PER_S
    expected = round((stamps[-1] - stamps[0]) / NS_PER_S / np.median(stamp_steps)) + 1 if len(
        stamps) > 1 else len(stamps)
    return NodeRow(mode, len(arrivals), interval_stats(np.diff(wall)),
                   interval_stats(stamp_steps), expected - len(set(stamps.tolist())), cpu,
                   (stamps[-1] - stamps[0]) / NS_PER_S / (wall[-1] - wall[0]))


def node_rows() -> list[NodeRow]:
    """Real time at each of PUBLISH_RATES_HZ, then sim time as fast as possible."""
    rows = [measure_node(f'real time, {rate:g} Hz', ['-p', f'publish_rate:={rate}'])
            for rate in PUBLISH_RATES_HZ]
    rows.append(measure_node('sim time, factor 0 (fastest)',
                             ['-p', 'use_sim_time:=true', '-p', 'real_time_factor:=0.0']))
    return rows


# ---------------------------------------------------------------------------------------------
# Output
# ---------------------------------------------------------------------------------------------

def core_table(rows: list[tuple[str, float]]) -> str:
    """Format the core rows."""
    lines = [f'{"core scenario (1 kHz physics)":<46}{"steps/s":>10}{"us/step":>9}'
             f'{"x real time":>13}']
    for name, rate in rows:
        lines.append(f'{name:<46}{rate:>10.0f}{1e6 / rate:>9.1f}{rate / PHYSICS_RATE_HZ:>13.1f}')
    controlled = [rate for name, rate in rows if name.startswith(RIGID_BODY) and any(
        kind in name for kind in ('position', 'trajectory', 'rest held'))]
    slowest = min(controlled)
    verdict = 'met' if slowest >= STEPS_GOAL else 'NOT met'
    lines.append(f'goal: >= {STEPS_GOAL:.0f} steps/s on the rigid body with the controllers '
                 f'running; slowest {slowest:.0f}: {verdict}')
    return '\n'.join(lines)


def node_table(rows: list[NodeRow]) -> str:
    """Format the node rows (intervals in ms)."""
    lines = [f'{"node run":<30}{"recv":>6}{"arrival p50/p99/max ms":>25}'
             f'{"stamp p50/p99/max ms":>23}{"lost":>6}{"CPU":>6}{"sim s/s":>9}']
    for row in rows:
        arrival = '/'.join(f'{MS * v:.2f}' for v in row.arrival)
        stamp = '/'.join(f'{MS * v:.2f}' for v in row.stamp)
        lines.append(f'{row.mode:<30}{row.received:>6}{arrival:>25}{stamp:>23}{row.lost:>6}'
                     f'{100 * row.cpu:>5.0f}%{row.sim_speed:>9.1f}')
    return '\n'.join(lines)


def main(argv: Optional[list[str]] = None) -> None:
    """Run the mock arm benchmark and print its tables."""
    start = time.perf_counter()
    print('== Mock arm benchmark (bench/mock_bench.py) ==')
    print(f'python {platform.python_version()}, numpy {np.__version__}, {os.cpu_count()} CPUs, '
          'load average ' + ' '.join(f'{load:.2f}' for load in os.getloadavg()))
    print(core_table(core_rows()))
    if os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') not in ('LOCALHOST', 'OFF'):
        print('note: node rows skipped: source tools/env.sh (DDS discovery on localhost only)')
        return
    print(node_table(node_rows()))
    print(f'arrival: interval between our callbacks for consecutive {JOINT_STATES_TOPIC}, over '
          f'{NODE_MEASURE_S:g} s after {NODE_WARMUP_S:g} s of warm-up; stamp: interval of their '
          'header stamps.\nCPU: CPU time of the node process per wall second; sim s/s: '
          f'stamps per wall second (1 in real time). Took {time.perf_counter() - start:.0f} s.')


if __name__ == '__main__':
    main(sys.argv[1:])
