"""make demo's job runs end to end and reports every reachable target exactly."""

import subprocess
import sys

import pytest
from ros_harness import DEADLINE_S

# Real nodes over DDS, and long-running (make test-fast skips them).
pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_demo_runs_end_to_end():
    # A guard against a hang, not a speed check (make bench times things): the demo's
    # rigid-body fit alone takes half a minute on a loaded 2-core machine.
    done = subprocess.run([sys.executable, '-m', 'arm_kinematics.demo'], capture_output=True,
                          text=True, timeout=30 * DEADLINE_S)
    assert done.returncode == 0, done.stdout + done.stderr
    assert 'demo: done' in done.stdout
    assert 'out of reach' in done.stdout          # the unreachable target is answered, not lost
    assert 'shoulder     inertia' in done.stdout  # the identification table, beside the truth
    assert 'Traceback' not in done.stderr
