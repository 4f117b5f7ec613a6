"""
Helpers for node tests: a private rclpy context, an executor and a probe node.

Every wait has a deadline; nothing sleeps and hopes. Service calls spin the executor with
``spin_once`` until the future is done (``spin_until_future_complete`` repeated on one executor
slows down call after call with this rclpy).
"""

from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import time
from typing import Any, Callable, Optional

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

# Deadline for discovery, answers and messages in tests [s].
DEADLINE_S = 10.0
REPO = pathlib.Path(__file__).resolve().parents[1]
INSTALL_LIB = REPO / 'install' / 'arm_kinematics' / 'lib' / 'arm_kinematics'


class RosHarness:
    """One private context with an executor and a probe node for publishing and calling."""

    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.probe = self.node(Node, 'test_probe')

    def node(self, node_class: Callable[..., Node], *args: Any, **kwargs: Any) -> Node:
        """Create a node in this context and add it to the executor."""
        node = node_class(*args, context=self.context, **kwargs)
        self.executor.add_node(node)
        return node

    def spin_until(self, predicate: Callable[[], bool], timeout: float = DEADLINE_S) -> bool:
        """Spin until ``predicate()`` holds or the deadline passes; returns the predicate."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def spin_for(self, seconds: float) -> None:
        """Spin for a fixed time (to show that something does *not* arrive)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def call(self, client, request, timeout: float = DEADLINE_S):
        """Call a service (waiting for it first) and return the response; fails on timeout."""
        assert client.wait_for_service(timeout_sec=timeout), f'{client.srv_name} not available'
        future = client.call_async(request)
        assert self.spin_until(future.done, timeout), f'no answer from {client.srv_name}'
        return future.result()

    def collect(self, message_type, topic: str, qos=10) -> list:
        """Subscribe the probe to ``topic``; the returned list fills as messages arrive."""
        received: list = []
        self.probe.create_subscription(message_type, topic, received.append, qos)
        return received

    def wait_for_subscribers(self, publisher, count: int = 1,
                             timeout: float = DEADLINE_S) -> None:
        """Spin until ``publisher`` has matched ``count`` subscriptions."""
        assert self.spin_until(lambda: publisher.get_subscription_count() >= count, timeout), (
            f'nobody subscribed to {publisher.topic_name}')

    def publish_until(self, publisher, message, predicate: Callable[[], bool],
                      period: float = 0.1, timeout: float = DEADLINE_S) -> bool:
        """Publish ``message`` every ``period`` s until ``predicate()`` holds (for discovery)."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            publisher.publish(message)
            self.spin_until(predicate, period)
        return True

    def close(self) -> None:
        """Destroy every node and shut the context down."""
        for node in list(self.executor.get_nodes()):
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()
        rclpy.shutdown(context=self.context)


class NodeProcess:
    """An installed node executable run as its own process (as ``ros2 run`` would)."""

    def __init__(self, executable: str, *ros_args: str) -> None:
        path = INSTALL_LIB / executable
        assert path.is_file(), f'{path} is not installed (run make setup)'
        self.process = subprocess.Popen(
            [str(path), '--ros-args', *ros_args], stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True, env=os.environ.copy())

    def stop(self) -> tuple[Optional[int], str]:
        """Ctrl-C the node; returns (exit code, stderr)."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
        try:
            _, err = self.process.communicate(timeout=DEADLINE_S)
        except subprocess.TimeoutExpired:
            self.process.kill()
            _, err = self.process.communicate()
        return self.process.returncode, err
