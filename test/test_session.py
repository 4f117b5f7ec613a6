"""RosSession, the client of the CLI, the demo and the tests: what its calls do over DDS."""

import threading
import time

from arm_kinematics.ros import session as session_module
from arm_kinematics.ros.session import ClientTimeout
import pytest
import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from std_srvs.srv import Trigger

# Real nodes over DDS (make test-fast skips them).
pytestmark = pytest.mark.ros


class Server:
    """
    A Trigger server in a context of its own, answering 'answer N' to its N-th request.

    ``hold(N)`` says whether request N waits for ``release`` (10 s at most): a request held
    is an answer lost, as far as the client can tell. ``concurrent`` serves requests in
    parallel (reentrant, multi-threaded), else one after the other.
    """

    def __init__(self, name: str, hold, concurrent: bool) -> None:
        self.hold, self.requests = hold, 0
        self.release = threading.Event()
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('session_test_server', context=self.context)
        group = ReentrantCallbackGroup() if concurrent else None
        self.node.create_service(Trigger, name, self.on_request, callback_group=group)
        self.executor = MultiThreadedExecutor(num_threads=3, context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def on_request(self, _request, response):
        self.requests += 1
        count = self.requests
        if self.hold(count):
            self.release.wait(10.0)
        response.success, response.message = True, f'answer {count}'
        return response

    def close(self) -> None:
        self.release.set()
        rclpy.try_shutdown(context=self.context)
        self.thread.join(5.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()


@pytest.fixture
def server():
    """Make Server(...)s; each is closed at the end."""
    made = []

    def make(*args, **kwargs):
        made.append(Server(*args, **kwargs))
        return made[-1]

    yield make
    for one in made:
        one.close()


def test_a_first_answer_that_never_comes_is_asked_for_again_once(ros, server):
    """The first request lost: its resend after RESEND_AFTER_S is answered; no later resends."""
    slow = server('session_test/lost', hold=lambda n: n == 1, concurrent=True)
    client = ros.client(Trigger, 'session_test/lost')
    began = time.monotonic()
    assert ros.call(client, Trigger.Request()).message == 'answer 2'
    assert time.monotonic() - began >= session_module.RESEND_AFTER_S
    slow.hold = lambda n: n == 3        # the client has had an answer: this one is not resent
    threading.Timer(session_module.RESEND_AFTER_S + 1.0, slow.release.set).start()
    assert ros.call(client, Trigger.Request()).message == 'answer 3'
    assert slow.requests == 3


def test_a_slow_first_answer_is_taken_when_it_comes(ros, server):
    """Slower than RESEND_AFTER_S but on its way: that answer, not the resend's, is returned."""
    slow = server('session_test/slow', hold=lambda n: n == 1, concurrent=False)
    threading.Timer(session_module.RESEND_AFTER_S + 1.0, slow.release.set).start()
    client = ros.client(Trigger, 'session_test/slow')
    assert ros.call(client, Trigger.Request()).message == 'answer 1'
    assert ros.spin_until(lambda: slow.requests == 2)     # the resend, answered to nobody


def test_a_server_that_never_answers_times_out_after_one_resend(ros, server):
    """Both tries unanswered: ClientTimeout naming the service once the timeout has passed."""
    mute = server('session_test/mute', hold=lambda n: True, concurrent=True)
    client = ros.client(Trigger, 'session_test/mute')
    began = time.monotonic()
    with pytest.raises(ClientTimeout, match='no answer from /?session_test/mute within 4 s'):
        ros.call(client, Trigger.Request(), timeout=4.0)
    assert time.monotonic() - began >= 4.0
    assert mute.requests == 2
