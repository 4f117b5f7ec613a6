"""StreamMonitor: fresh, stale, refused, and times that jump."""

from arm_kinematics.core.monitor import OK, StreamMonitor, WARN
import pytest


def test_fresh_then_stale_then_fresh():
    monitor = StreamMonitor('joint_states', stale_after_s=0.5)
    assert monitor.report(0.0).level == WARN and monitor.is_stale(0.0)
    for tick in range(10):
        monitor.good(1.0 + 0.01 * tick)
    report = monitor.report(1.1)
    assert report.level == OK and report.values['received'] == '10'
    assert monitor.report(1.7).level == WARN
    assert 'none for 0.62 s' in monitor.report(1.71).message
    monitor.good(2.0)
    assert monitor.report(2.1).level == OK


def test_refused_messages_are_counted_with_the_last_reason():
    monitor = StreamMonitor('joint_states', stale_after_s=1.0)
    monitor.refused('missing joint(s) elbow')
    monitor.refused('position of shoulder is not finite')
    report = monitor.report(0.0)
    assert report.values['refused'] == '2'
    assert report.values['last_problem'] == 'position of shoulder is not finite'


def test_a_bad_limit_is_refused():
    with pytest.raises(ValueError, match='stale_after_s must be > 0'):
        StreamMonitor('x', 0.0)
