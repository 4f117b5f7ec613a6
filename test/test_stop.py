"""
Every node stops cleanly under load: SIGINT and SIGTERM, exit 0, no traceback, promptly.

One try per node and signal on every run, gone within DEADLINE_S: what this guards against
is a node that hangs or dies with a traceback (both seen before run_node's one shutdown path).
Then what a terminal's Ctrl-C does (test/terminal_stop.py): SIGINT to a whole process group,
often twice, to ``arm-kinematics up`` and to each node's console script, running under load or
still loading its modules. ``make soak`` runs 100 of each against the 1 s goals.
"""

import signal

from arm_kinematics.core.config import ConfigError
from arm_kinematics.nodes.fk_node import FKNode
from arm_kinematics.nodes.ik_node import IKNode
from arm_kinematics.nodes.mock_hardware import MockHardware
from arm_kinematics.nodes.sysid_node import SysIdNode
from arm_kinematics.ros.common import EXECUTOR_VARIABLE, make_executor
import pytest
import rclpy
from rclpy.signals import SignalHandlerOptions
import soak_load
import terminal_stop

# Real nodes over DDS (make test-fast skips them).
pytestmark = pytest.mark.ros
TRIES = 1                     # per node and signal; make soak runs 100
# Generous on a loaded 2-core machine (stops take 0.2-0.4 s); the 1 s goal is make soak's.
DEADLINE_S = 3.0


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
@pytest.mark.parametrize('executable', soak_load.STOP_NODES)
def test_a_node_under_load_stops_cleanly(ros, executable, signum):
    trials = (soak_load.stop_trial(ros, executable, signum, DEADLINE_S) for _ in range(TRIES))
    problems = [p for p in trials if p]
    assert not problems, problems


# A group SIGINT's stop on a busy 2-core machine, up's four nodes at once (idle: under 1 s).
GROUP_DEADLINE_S = 5.0


@pytest.mark.parametrize('second_after, stream', [(None, False), (0.1, False), (0.4, True)],
                         ids=['once', 'twice-0.1s', 'twice-0.4s-joint-state-stream'])
def test_up_stops_cleanly_on_a_terminal_ctrl_c(ros, second_after, stream):
    trial = terminal_stop.up_trial(ros, second_after, stream, GROUP_DEADLINE_S)
    assert trial.problem is None, trial.problem


@pytest.mark.parametrize('executable', soak_load.STOP_NODES)
def test_a_node_under_load_survives_two_group_sigints(ros, executable):
    trials = [terminal_stop.node_trial(ros, executable, after, GROUP_DEADLINE_S)
              for after in (0.05, 0.5)]
    problems = [t.problem for t in trials if t.problem]
    assert not problems, problems


@pytest.mark.parametrize('executable', soak_load.STOP_NODES)
def test_a_node_signalled_while_its_modules_load_exits_0(executable):
    trials = [terminal_stop.early_trial(executable, after, GROUP_DEADLINE_S)
              for after in (None, 0.1)]
    problems = [t.problem for t in trials if t.problem]
    assert not problems, problems


@pytest.mark.parametrize('choice', [None, 'events', 'single'])
def test_each_node_is_spun_by_the_executor_it_declares(monkeypatch, choice):
    """The events executor for fk_node, ik_node, mock_hardware; for sysid_node or if asked not."""
    if choice is None:
        monkeypatch.delenv(EXECUTOR_VARIABLE, raising=False)
    else:
        monkeypatch.setenv(EXECUTOR_VARIABLE, choice)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    try:
        for node_class in (FKNode, IKNode, MockHardware, SysIdNode):
            executor = make_executor(getattr(node_class, 'EVENTS_EXECUTOR', False))
            expected = ('EventsExecutor' if node_class is not SysIdNode and choice != 'single'
                        else 'SingleThreadedExecutor')
            assert type(executor).__name__ == expected, node_class.NODE_NAME
            executor.shutdown()
    finally:
        rclpy.try_shutdown()
    monkeypatch.setenv(EXECUTOR_VARIABLE, 'multi')
    with pytest.raises(ConfigError, match=EXECUTOR_VARIABLE):
        make_executor(True)
