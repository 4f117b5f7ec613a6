"""
A short-lived ROS client for the CLI and the demo: call a service, wait for messages.

Stands in for ``ros2 service call`` / ``ros2 topic echo`` (no ros2cli wheels exist). Every wait
has a deadline; calls spin with ``spin_once`` until the future is done (repeating
``spin_until_future_complete`` on one executor slows down call after call with this rclpy).
"""

from __future__ import annotations

import os
import time
from typing import Any, Callable, Optional

from arm_kinematics.ros.common import SERVICE_CLIENT_QOS
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

# How long one spin_once may block while waiting [s].
SPIN_STEP_S = 0.05


class ClientTimeout(Exception):
    """Nothing answered before the deadline; the message says what was awaited."""


class RosClient:
    """One private context, node and executor; use as a context manager."""

    def __init__(self, name: str = 'arm_kinematics_client') -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node(f'{name}_{os.getpid()}', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def __enter__(self) -> 'RosClient':
        return self

    def __exit__(self, *_: Any) -> None:
        self.close()

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Spin until ``predicate()`` is true or ``timeout`` [s] passes; returns it."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() >= deadline:
                return False
            self.executor.spin_once(timeout_sec=SPIN_STEP_S)
        return True

    def client(self, service_type: Any, name: str):
        """Create a client of ``name`` (deep history: see SERVICE_CLIENT_QOS)."""
        return self.node.create_client(service_type, name, qos_profile=SERVICE_CLIENT_QOS)

    def call(self, client, request: Any, timeout: float) -> Any:
        """Wait for the service, call it and return the response; ClientTimeout if none."""
        deadline = time.monotonic() + timeout
        if not self.spin_until(client.service_is_ready, timeout):
            raise ClientTimeout(f'service {client.srv_name} is not available '
                                f'(waited {timeout:g} s): is its node running?')
        future = client.call_async(request)
        if not self.spin_until(future.done, max(0.0, deadline - time.monotonic())):
            client.remove_pending_request(future)
            raise ClientTimeout(f'no answer from {client.srv_name} within {timeout:g} s')
        return future.result()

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
