"""The bench's interlock: the bench may move only while every rig node says it is ready.

Each input is a std_msgs/Bool topic (transient local, republished by its node at least every
second): ``/odrive_node/ready`` (every board armed), ``/imu_node/ready`` (gyro bias estimated)
and ``/balance/running`` (the policy runs), by default.  An input is ready while its last
value is true and younger than ``timeout_s``; a missing, false or silent input is not.  No
ROS here: :class:`bench_driver.bench_node.BenchNode` feeds it and acts on it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field


@dataclass
class Interlock:
    """Latest value and receive time [s, monotonic] of each ready topic."""

    topics: Sequence[str]
    timeout_s: float = 2.0
    _last: dict[str, tuple[bool, float]] = field(default_factory=dict)

    def update(self, topic: str, value: bool, now_s: float) -> None:
        """A message on ``topic``."""
        self._last[topic] = (bool(value), now_s)

    def not_ready(self, now_s: float) -> list[str]:
        """Why the bench may not move: one entry per input that is not ready (empty: go)."""
        why = []
        for topic in self.topics:
            value, stamp = self._last.get(topic, (False, -math.inf))
            if stamp == -math.inf:
                why.append(f"{topic}: no message yet")
            elif now_s - stamp > self.timeout_s:
                why.append(f"{topic}: silent for {now_s - stamp:.1f} s")
            elif not value:
                why.append(f"{topic}: false")
        return why
