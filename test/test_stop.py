"""
Every node stops cleanly under load: SIGINT and SIGTERM, exit 0, no traceback, promptly.

A few tries per node and signal on every run, gone within DEADLINE_S: what this guards against
is a node that hangs or dies with a traceback (both seen before run_node's one shutdown path).
``make soak`` runs 100 per node and signal against the 1 s goal (test/soak_load.py).
"""

import signal

import pytest
import soak_load

# Real nodes over DDS (make test-fast skips them).
pytestmark = pytest.mark.ros
TRIES = 3
# Generous on a loaded 2-core machine (stops take 0.2-0.4 s); the 1 s goal is make soak's.
DEADLINE_S = 3.0


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
@pytest.mark.parametrize('executable', soak_load.STOP_NODES)
def test_a_node_under_load_stops_cleanly(ros, executable, signum):
    trials = (soak_load.stop_trial(ros, executable, signum, DEADLINE_S) for _ in range(TRIES))
    problems = [p for p in trials if p]
    assert not problems, problems
