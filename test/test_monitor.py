"""StreamMonitor: fresh, stale, refused, times that jump; StreamPace: a command's lead."""

from arm_kinematics.core.monitor import OK, StreamMonitor, StreamPace, WARN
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


def test_the_pace_is_stream_time_per_wall_time_over_its_span():
    pace = StreamPace(span_s=1.0)
    assert not pace.measured and pace.pace() == 1.0 and pace.lead(0.5) == 0.5   # real time
    for k in range(300):            # sim time at x10 for 3 s of wall time, then at x2
        pace.arrived(k * 0.1, k * 0.01)
    assert pace.measured and pace.pace() == pytest.approx(10.0) and pace.lead(0.5) == \
        pytest.approx(5.0)
    for k in range(1, 201):
        pace.arrived(29.9 + k * 0.02, 2.99 + k * 0.01)
    assert pace.pace() == pytest.approx(2.0)       # only the latest second counts


def test_the_pace_starts_again_when_stream_time_goes_back():
    pace = StreamPace(span_s=1.0)
    for k in range(100):
        pace.arrived(100.0 + k * 0.1, k * 0.01)
    pace.arrived(0.0, 1.0)                         # sim time reset: one mark, unmeasured
    assert not pace.measured and pace.pace() == 1.0
    pace.arrived(0.05, 1.01)                       # a burst of two is no pace
    assert not pace.measured and pace.pace() == 1.0
    pace.arrived(2.5, 1.5)
    assert pace.measured and pace.pace() == pytest.approx(5.0)


def test_a_bad_span_is_refused():
    with pytest.raises(ValueError, match='span_s'):
        StreamPace(span_s=0.0)
