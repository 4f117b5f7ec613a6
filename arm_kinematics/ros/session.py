"""
A private ROS session for the CLI, the demo, the browser view, the tests and the benchmarks.

One rclpy context of its own, one node and one executor: it calls services and actions, waits
for messages and reads parameters, standing in for ``ros2 service call``, ``ros2 action
send_goal``, ``ros2 topic echo`` and ``ros2 param get`` (no ros2cli wheels exist). Every wait
has a deadline. Calls spin with ``spin_once`` until the future is done (repeating
``spin_until_future_complete`` on one executor slows down call after call with this rclpy).
Or, for a process whose own threads are busy elsewhere (the browser view), the executor spins
in a daemon thread of its own (:meth:`RosSession.spin_in_thread`).
"""

from __future__ import annotations

import os
import threading
import time
from typing import Any, Callable, Optional, Sequence
import weakref

from arm_kinematics.ros.common import SERVICE_CLIENT_QOS
from rcl_interfaces.srv import GetParameters
import rclpy
from rclpy.action import ActionClient
from rclpy.action.client import ClientGoalHandle
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.signals import SignalHandlerOptions

# How long one spin_once may block while waiting [s].
SPIN_STEP_S = 0.05
# Default deadline of a wait [s].
DEADLINE_S = 10.0
# A client's first request still unanswered after this long [s] is sent once more (see call).
RESEND_AFTER_S = 2.0
# How long close() waits for the spinning thread, then for the executor [s].
THREAD_JOIN_S = 5.0
EXECUTOR_SHUTDOWN_S = 1.0


class ClientTimeout(Exception):
    """Nothing answered before the deadline; the message says what was awaited."""


class RosSession:
    """
    One private context with its node (``node``) and executor; use as a context manager.

    ``domain_id`` overrides ROS_DOMAIN_ID for this context only. ``signal_handlers=False``
    leaves SIGINT to Python (a KeyboardInterrupt), as a process that handles its own signals
    needs; by default rclpy's handlers are installed, as ``rclpy.init()`` does. ``node_class``
    makes ``node``: called as ``node_class(node_name, context=...)``, the name being ``name``
    and the process id (several sessions may run at once), e.g. a ``functools.partial`` of a
    Node subclass that takes more arguments.
    """

    def __init__(self, name: str = 'arm_kinematics_client', domain_id: Optional[int] = None,
                 signal_handlers: bool = True,
                 node_class: Callable[..., Node] = Node) -> None:
        self.context = rclpy.Context()
        options = SignalHandlerOptions.ALL if signal_handlers else SignalHandlerOptions.NO
        rclpy.init(context=self.context, domain_id=domain_id, signal_handler_options=options)
        try:
            self.executor = SingleThreadedExecutor(context=self.context)
            self.node = self.add_node(node_class, f'{name}_{os.getpid()}')
        except BaseException:
            rclpy.try_shutdown(context=self.context)
            raise
        # Destroying a node leaves its action clients, which would keep DDS running.
        self.action_clients: list[ActionClient] = []
        # Clients that have had an answer (call resends only a client's first request).
        self._answered_clients: weakref.WeakSet = weakref.WeakSet()
        # spin_in_thread(): the thread, its stop request and what ended it early.
        self.spin_error: Optional[BaseException] = None
        self._stop_spinning = threading.Event()
        self._thread: Optional[threading.Thread] = None

    def __enter__(self) -> 'RosSession':
        return self

    def __exit__(self, *_: Any) -> None:
        self.close()

    def add_node(self, node_class: Callable[..., Node], *args: Any, **kwargs: Any) -> Node:
        """Create a node of ``node_class`` in this context and spin it with the others."""
        node = node_class(*args, context=self.context, **kwargs)
        self.executor.add_node(node)
        return node

    def close(self) -> None:
        """Stop the spinning thread, destroy every action client and node, shut down."""
        self.stop_spinning()
        for client in self.action_clients:
            client.destroy()
        for node in list(self.executor.get_nodes()):
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown(timeout_sec=EXECUTOR_SHUTDOWN_S)
        rclpy.try_shutdown(context=self.context)

    # --- spinning in a thread --------------------------------------------------------------------

    def spin_in_thread(self, thread_name: str = 'ros-session') -> threading.Thread:
        """
        Spin the executor in a daemon thread until :meth:`stop_spinning` or :meth:`close`.

        Meanwhile only that thread spins: the waits below (spin_until, call, ...) are not for
        use. The thread reacts to a stop within about ``SPIN_STEP_S``; an exception that ends
        it is kept in ``spin_error`` (see :meth:`spinning`).
        """
        if self._thread is not None:
            raise RuntimeError('the session already spins in a thread')
        self._thread = threading.Thread(target=self._spin, name=thread_name, daemon=True)
        self._thread.start()
        return self._thread

    def spinning(self) -> bool:
        """Return True while the thread of :meth:`spin_in_thread` spins."""
        return self._thread is not None and self._thread.is_alive()

    def stop_spinning(self, timeout: float = THREAD_JOIN_S) -> None:
        """Stop the thread of :meth:`spin_in_thread` (if any) and wait for it."""
        self._stop_spinning.set()
        if self._thread is not None and self._thread.is_alive():
            self._thread.join(timeout=timeout)

    def _spin(self) -> None:
        try:
            while not self._stop_spinning.is_set():
                self.executor.spin_once(timeout_sec=SPIN_STEP_S)
        except Exception as error:   # noqa: B902 - kept for the owner, which reports it
            if not self._stop_spinning.is_set():
                self.spin_error = error

    # --- waiting ---------------------------------------------------------------------------------

    def spin_until(self, predicate: Callable[[], bool], timeout: float = DEADLINE_S) -> bool:
        """Spin until ``predicate()`` is true or ``timeout`` [s] passes; returns it."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() >= deadline:
                return False
            self.executor.spin_once(timeout_sec=SPIN_STEP_S)
        return True

    def spin_for(self, seconds: float) -> None:
        """Spin for a fixed time [s] (to show that something does *not* arrive)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(SPIN_STEP_S, deadline - time.monotonic()))

    # --- services ------------------------------------------------------------------------------

    def client(self, service_type: Any, name: str):
        """Create a client of ``name`` (deep history: see SERVICE_CLIENT_QOS)."""
        return self.node.create_client(service_type, name, qos_profile=SERVICE_CLIENT_QOS)

    def call(self, client, request: Any, timeout: float = DEADLINE_S) -> Any:
        """
        Wait for the service, call it and return the response; ClientTimeout if none.

        A client's first request unanswered after RESEND_AFTER_S is sent once more, and the
        first answer to either is taken. Right after discovery the server may not yet have
        matched this client's response reader: rmw waits 100 ms for it, then drops the answer
        (rcl_send_response: timeout; the server logs "failed to send response"), which a
        loaded machine can outlast. A server that is only slow then runs the request twice,
        once per client at most; the services called here have no effect beyond their answer
        (and sysid/fit's republished estimates).
        """
        deadline = time.monotonic() + timeout
        if not self.spin_until(client.service_is_ready, timeout):
            raise ClientTimeout(f'service {client.srv_name} is not available '
                                f'(waited {timeout:g} s): is its node running?')
        futures = [client.call_async(request)]
        if client not in self._answered_clients:
            first_wait = min(RESEND_AFTER_S, max(0.0, deadline - time.monotonic()))
            if not self.spin_until(futures[0].done, first_wait) and time.monotonic() < deadline:
                futures.append(client.call_async(request))
        answered = self.spin_until(lambda: any(f.done() for f in futures),
                                   max(0.0, deadline - time.monotonic()))
        for future in futures:
            if not future.done():
                client.remove_pending_request(future)
        if not answered:
            raise ClientTimeout(f'no answer from {client.srv_name} within {timeout:g} s')
        self._answered_clients.add(client)
        return next(f for f in futures if f.done()).result()

    # --- actions -------------------------------------------------------------------------------

    def action_client(self, action_type: Any, name: str) -> ActionClient:
        """Create a client of the action ``name`` (destroyed by :meth:`close`)."""
        client = ActionClient(self.node, action_type, name)
        self.action_clients.append(client)
        return client

    def send_goal(self, client: ActionClient, goal: Any,
                  feedback: Optional[Callable[[Any], None]] = None,
                  timeout: float = DEADLINE_S) -> ClientGoalHandle:
        """
        Wait for the action server and send ``goal``; return its handle (``accepted`` or not).

        ``feedback(message)`` gets each feedback (the action's Feedback). ClientTimeout when no
        server or no answer comes within ``timeout`` [s].
        """
        deadline = time.monotonic() + timeout
        if not self.spin_until(client.server_is_ready, timeout):
            raise ClientTimeout(f'the action server is not available (waited {timeout:g} s): '
                                'is its node running?')
        future = client.send_goal_async(
            goal, feedback_callback=None if feedback is None else (
                lambda message: feedback(message.feedback)))
        if not self.spin_until(future.done, max(0.0, deadline - time.monotonic())):
            raise ClientTimeout(f'the action server did not answer the goal within {timeout:g} s')
        return future.result()

    def call_action(self, client: ActionClient, goal: Any,
                    feedback: Optional[Callable[[Any], None]] = None,
                    timeout: float = DEADLINE_S) -> Optional[Any]:
        """
        Send ``goal`` and wait for its end: the answer's ``status`` (GoalStatus) and ``result``.

        None when the goal is rejected; ClientTimeout when it has not ended within ``timeout``.
        """
        deadline = time.monotonic() + timeout
        handle = self.send_goal(client, goal, feedback, timeout)
        if not handle.accepted:
            return None
        future = handle.get_result_async()
        if not self.spin_until(future.done, max(0.0, deadline - time.monotonic())):
            raise ClientTimeout(f'the goal has not ended within {timeout:g} s')
        return future.result()

    # --- parameters ------------------------------------------------------------------------------

    def get_parameters(self, node_name: str, names: Sequence[str],
                       timeout: float = DEADLINE_S) -> dict[str, Any]:
        """Read parameters of a running node (``ros2 param get``): {name: Python value}."""
        client = self.node.create_client(GetParameters, f'{node_name}/get_parameters')
        try:
            response = self.call(client, GetParameters.Request(names=list(names)), timeout)
        finally:
            self.node.destroy_client(client)
        return {name: parameter_value_to_python(value)
                for name, value in zip(names, response.values)}

    # --- topics --------------------------------------------------------------------------------

    def collect(self, message_type: Any, topic: str, qos: Any = 10,
                callback: Optional[Callable[[Any], None]] = None) -> list:
        """Subscribe to ``topic``; the returned list fills as messages arrive."""
        received: list = []

        def on_message(message: Any) -> None:
            received.append(message)
            if callback is not None:
                callback(message)

        self.node.create_subscription(message_type, topic, on_message, qos)
        return received

    def wait_for_subscribers(self, publisher, count: int = 1,
                             timeout: float = DEADLINE_S) -> None:
        """Spin until ``publisher`` has matched ``count`` subscriptions; ClientTimeout if not."""
        if not self.spin_until(lambda: publisher.get_subscription_count() >= count, timeout):
            raise ClientTimeout(f'nobody subscribed to {publisher.topic_name} '
                                f'within {timeout:g} s')

    def publish_until(self, publisher, message: Any, predicate: Callable[[], bool],
                      period: float = 0.1, timeout: float = DEADLINE_S) -> bool:
        """Publish ``message`` every ``period`` s until ``predicate()`` holds (for discovery)."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            publisher.publish(message)
            self.spin_until(predicate, period)
        return True
