"""``/joint_commands`` into env actions, and the lockstep matching of each command to the
observation it answers (:class:`CommandInbox`)."""

from __future__ import annotations

import math
from collections import OrderedDict

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from rclpy.impl.rcutils_logger import RcutilsLogger
from sensor_msgs.msg import JointState

from doggo_policy import contract
from doggo_sim.node.summary import RunCounters

#: Stamps remembered for the latency and late-command accounting.
STAMPS_KEPT = 200


def command_to_action(msg: JointState) -> tuple[np.ndarray, list[str]]:
    """JointState command -> env action in [-1, 1]^8 and the joints that had to hold nominal.

    Targets are matched by name; a contract joint missing from the message, without a
    position entry or with a non-finite target holds its nominal position (action 0).
    """
    index = {n: i for i, n in enumerate(msg.name)}
    targets = contract.nominal_array()
    bad: list[str] = []
    for j, name in enumerate(contract.JOINT_NAMES):
        i = index.get(name)
        if i is None or i >= len(msg.position) or not math.isfinite(msg.position[i]):
            bad.append(name)
            continue
        targets[j] = msg.position[i]
    return contract.targets_to_actions(targets), bad


def stamp_ns(stamp: TimeMsg) -> int:
    """A message stamp in integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _remember(stamps: OrderedDict, ns: int, value: object) -> None:
    stamps[ns] = value
    while len(stamps) > STAMPS_KEPT:
        stamps.popitem(last=False)


class CommandInbox:
    """The commands received: the latest one, the one answering the pending observation
    (lockstep), and their accounting in :class:`RunCounters`."""

    def __init__(self, counters: RunCounters, logger: RcutilsLogger) -> None:
        self._counters = counters
        self._logger = logger
        self.pending_ns: int | None = None  #: stamp of the observation awaiting its command
        self.pending_wall = 0.0  #: monotonic wall time it was published [s]
        self.matched_action: np.ndarray | None = None  #: the command stamped ``pending_ns``
        self.latest_action = np.zeros(contract.ACTION_SIZE)  #: last received command
        self._published_at: OrderedDict[int, float] = OrderedDict()  # stamp ns -> wall time
        self._timed_out: OrderedDict[int, None] = OrderedDict()
        self._bad_log_due = 0.0

    def new_episode(self) -> None:
        """Forget the last command: a new episode holds nominal until commanded."""
        self.latest_action = np.zeros(contract.ACTION_SIZE)

    def observation_sent(self, ns: int, now: float) -> None:
        """The observation stamped ``ns`` is going out at wall time ``now``: await its answer."""
        self.pending_ns = ns
        self.pending_wall = now
        self.matched_action = None
        _remember(self._published_at, ns, now)

    def timed_out(self) -> None:
        """The pending observation got no answer in time (a later one counts as late)."""
        if self.pending_ns is not None:
            _remember(self._timed_out, self.pending_ns, None)

    def receive(self, msg: JointState, now: float, lockstep: bool) -> None:
        """One /joint_commands message at wall time ``now``."""
        c = self._counters
        action, bad = command_to_action(msg)
        c.commands += 1
        if bad:
            c.bad_commands += 1
            c.last_bad = "missing or non-finite: " + ", ".join(bad)
            if now >= self._bad_log_due:
                self._logger.warning(
                    f"/joint_commands {c.last_bad} -> held at nominal "
                    f"({c.bad_commands} bad commands so far)"
                )
                self._bad_log_due = now + 1.0
        self.latest_action = action
        ns = stamp_ns(msg.header.stamp)
        sent = self._published_at.get(ns)
        if sent is not None:
            c.latencies_ms.append((now - sent) * 1e3)
        if self.pending_ns is not None and ns == self.pending_ns:
            self.matched_action = action
        elif ns in self._timed_out:
            c.late_commands += 1
        elif lockstep:
            c.unmatched_commands += 1
