"""RosSession, the client of the CLI, the demo and the tests: what its calls do over DDS."""

import threading
import time

from arm_kinematics.ros import session as session_module
from arm_kinematics.ros.session import ClientTimeout, RosSession
import pytest
from std_srvs.srv import Trigger

# Real nodes over DDS (make test-fast skips them).
pytestmark = pytest.mark.ros


class SlowFirstServer:
    """A Trigger server in a session of its own, spun in a thread; answers 'answer N'."""

    def __init__(self, name: str, first_delay: float) -> None:
        self.requests = 0
        self.first_delay = first_delay
        self.session = RosSession('slow_first_server')
        self.session.node.create_service(Trigger, name, self.on_request)
        self.session.spin_in_thread()

    def on_request(self, _request, response):
        self.requests += 1
        count = self.requests
        if count == 1:
            time.sleep(self.first_delay)   # as if this answer were lost
        response.success, response.message = True, f'answer {count}'
        return response


def test_a_first_answer_that_does_not_come_is_asked_for_again_once(ros):
    """The first request of a client is resent after RESEND_AFTER_S; later ones never are."""
    server = SlowFirstServer('session_test/slow', first_delay=session_module.RESEND_AFTER_S + 1.0)
    try:
        client = ros.client(Trigger, 'session_test/slow')
        answer = ros.call(client, Trigger.Request(), timeout=10.0)
        # The resend is queued behind the slow first request, then answered.
        assert answer.message == 'answer 2'
        assert ros.call(client, Trigger.Request()).message == 'answer 3'
        assert server.requests == 3          # the client had an answer: no more resends
    finally:
        server.session.close()


def test_a_server_that_never_answers_times_out_after_one_resend(ros):
    """Both tries unanswered: ClientTimeout naming the service, within the timeout."""
    gate = threading.Event()
    server = RosSession('mute_server')

    def mute(_request, response):
        gate.wait(10.0)
        return response

    server.node.create_service(Trigger, 'session_test/mute', mute)
    server.spin_in_thread()
    try:
        client = ros.client(Trigger, 'session_test/mute')
        began = time.monotonic()
        with pytest.raises(ClientTimeout, match='no answer from /?session_test/mute within 4 s'):
            ros.call(client, Trigger.Request(), timeout=4.0)
        assert time.monotonic() - began >= 4.0       # waited out the whole timeout
    finally:
        gate.set()
        server.close()
