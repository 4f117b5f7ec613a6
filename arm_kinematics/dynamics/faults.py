"""
Fault injection on the mock arm's published samples: drops, freezes and latency (no ROS).

Apart from the physics (:mod:`~arm_kinematics.dynamics.simulation`): the faults act on what
mock_hardware publishes, never on the simulated arm.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import Any, Deque

import numpy as np

# Fault-injection draws come from their own stream, so faults never shift the noise sequence.
FAULT_STREAM = 1


@dataclasses.dataclass
class PublishFaults:
    """
    Fault injection on published samples: drops, freezes and latency (all off by default).

    Each offered item is dropped with probability ``drop_fraction`` (a seeded draw per item, made
    even when off, so the sequence repeats), dropped while ``frozen`` or before
    ``frozen_until`` [s], else released ``latency`` [s] after its time.
    """

    seed: int = 0
    drop_fraction: float = 0.0
    latency: float = 0.0            # [s]
    frozen: bool = False
    frozen_until: float = -math.inf  # [s]
    dropped: int = 0
    _pending: Deque[tuple[float, Any]] = dataclasses.field(default_factory=collections.deque)

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng([self.seed, FAULT_STREAM])

    def freeze_for(self, now: float, duration: float) -> None:
        """Drop every item from ``now`` [s] for ``duration`` [s]."""
        self.frozen_until = now + duration

    def offer(self, time: float, item: Any) -> None:
        """Queue an item of time ``time`` [s] for release, unless a fault drops it."""
        draw = self._rng.random()
        if self.frozen or time < self.frozen_until or draw < self.drop_fraction:
            self.dropped += 1
            return
        self._pending.append((time + self.latency, item))

    def release(self, now: float) -> list[Any]:
        """Return, oldest first, the queued items due at ``now`` [s]."""
        due = []
        while self._pending and self._pending[0][0] <= now:
            due.append(self._pending.popleft()[1])
        return due
