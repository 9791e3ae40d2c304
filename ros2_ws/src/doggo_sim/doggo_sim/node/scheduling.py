"""When ``sim_node`` steps (:class:`SimLoop`): the start-up wait for the controller, lockstep
or real-time periods, and the run's end.

* lockstep: the next period runs as soon as the command stamped with the pending observation
  arrives, or after ``lockstep_timeout_s`` of wall time with the previous command (counted,
  logged and reported);
* real time: periods follow the wall clock scaled by ``real_time_factor`` (0 = as fast as
  possible) and apply the latest command.

Between periods the node's executor spins (commands, services, parameter changes).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Protocol

from rclpy.context import Context
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription

from doggo_policy import contract
from doggo_sim.node.commands import CommandInbox
from doggo_sim.node.diagnostics import SimDiagnostics
from doggo_sim.node.parameters import SimNodeConfig
from doggo_sim.node.stepping import EpisodeStepper
from doggo_sim.node.summary import RunCounters, summary_line, write_summary_json

#: Longest single executor wait while waiting for a period or the controller [s].
SPIN_SLICE_S = 0.1
#: Executor wait while starting up and at the end [s].
SHORT_SLICE_S = 0.02
#: A real-time run this far behind the wall clock restarts its schedule (an overrun) [s].
MAX_LAG_S = 0.1


def peers_ready(
    node: Node, cmd_sub: Subscription, publishers: Sequence[Publisher], wait_for: Sequence[str]
) -> tuple[bool, str]:
    """Whether the controller (and every known subscriber) is matched; else what is missing.

    The controller: every node publishing /joint_commands (``cmd_sub`` has a publisher
    matched) subscribes /joint_states and /imu/data; every node named in ``wait_for``
    subscribes one of ``publishers``' topics, and each of ``publishers`` has matched every
    subscriber the graph shows on its topic.
    """
    cmd = contract.topic("joint_commands")
    if cmd_sub.get_publisher_count() < 1:
        return False, f"no {cmd} publisher matched"
    controllers = {(i.node_namespace, i.node_name) for i in node.get_publishers_info_by_topic(cmd)}
    for topic in (contract.topic("joint_states"), contract.topic("imu")):
        subs = {
            (i.node_namespace, i.node_name) for i in node.get_subscriptions_info_by_topic(topic)
        }
        missing = controllers - subs
        if missing:
            return False, f"{sorted(missing)} not yet subscribed to {topic}"
    listeners = {
        i.node_name
        for pub in publishers
        for i in node.get_subscriptions_info_by_topic(pub.topic_name)
    }
    missing_nodes = [n for n in wait_for if n not in listeners]
    if missing_nodes:
        return False, f"nodes {missing_nodes} not yet subscribed to any sim topic"
    for pub in publishers:
        known = len(node.get_subscriptions_info_by_topic(pub.topic_name))
        if pub.get_subscription_count() < known:
            return False, f"{pub.topic_name}: {pub.get_subscription_count()}/{known} matched"
    return True, ""


class LoopHost(Protocol):
    """What :class:`SimLoop` needs of its node (:class:`~doggo_sim.node.sim_node.SimNode`)."""

    @property
    def cfg(self) -> SimNodeConfig:
        """The parameters now (a change replaces them)."""

    @property
    def stop_requested(self) -> bool:
        """SIGINT / SIGTERM asked the node to stop."""

    @property
    def context(self) -> Context:
        """The node's ROS context (``ok()`` until shutdown)."""

    def get_logger(self) -> RcutilsLogger:
        """The node's logger."""

    def peers_ready(self) -> tuple[bool, str]:
        """:func:`peers_ready` on the node's graph."""

    def spin_once(self, timeout_s: float) -> None:
        """Run the node's ready callbacks, waiting at most ``timeout_s``."""

    def maybe_diagnostics(self, now: float) -> None:
        """The periodic status and the throttled timeout warning, where due at ``now``."""

    def publish_observation(self) -> None:
        """Publish the current state (one stamp)."""

    def publish_diagnostics(self) -> None:
        """One /diagnostics status now."""

    def flush(self, timeout_s: float) -> None:
        """Wait (at most ``timeout_s`` a publisher) for reliable data to be acknowledged."""

    def stats(self) -> dict[str, object]:
        """The run's counters and figures (the summary)."""


class SimLoop:
    """Runs a :class:`LoopHost` (``sim_node``) from start-up to its summary: ``stepper``,
    ``inbox``, ``counters`` and ``diagnostics`` are the node's own."""

    def __init__(
        self,
        node: LoopHost,
        stepper: EpisodeStepper,
        inbox: CommandInbox,
        counters: RunCounters,
        diagnostics: SimDiagnostics,
    ) -> None:
        self.node = node
        self.stepper, self.inbox, self.counters = stepper, inbox, counters
        self.diagnostics = diagnostics

    # -- start-up -------------------------------------------------------------------------------
    def wait_for_peers(self) -> bool:
        """Spin until the node's ``peers_ready()`` (at most ``startup_timeout_s``); log the outcome."""
        node, log = self.node, self.node.get_logger()
        t0 = time.monotonic()
        deadline = t0 + node.cfg.startup_timeout_s
        why = ""
        while not node.stop_requested and node.context.ok():
            ready, why = node.peers_ready()
            if ready:
                delay = node.cfg.start_delay_s
                log.info(
                    f"controller matched after {time.monotonic() - t0:.2f} s; starting"
                    + (f" in {delay:g} s" if delay > 0 else "")
                )
                # Third-party subscribers (a recorder) must also match the controller's own
                # publishers, which this node cannot observe: give discovery that time.
                t_start = time.monotonic() + delay
                while time.monotonic() < t_start and not node.stop_requested:
                    node.spin_once(min(SHORT_SLICE_S, t_start - time.monotonic()))
                return True
            now = time.monotonic()
            if now >= deadline:
                break
            node.maybe_diagnostics(now)
            node.spin_once(min(SHORT_SLICE_S, deadline - now))
        if not node.stop_requested:
            log.warning(
                f"starting after {node.cfg.startup_timeout_s:g} s without a complete controller "
                f"connection ({why})"
            )
        return False

    # -- periods --------------------------------------------------------------------------------
    def lockstep_period(self) -> None:
        """Wait for the pending observation's command (or the timeout), then step with it."""
        node, inbox = self.node, self.inbox
        while inbox.matched_action is None and not node.stop_requested:
            now = time.monotonic()
            remaining = inbox.pending_wall + node.cfg.lockstep_timeout_s - now
            if remaining <= 0.0:
                break
            node.maybe_diagnostics(now)
            node.spin_once(min(remaining, SPIN_SLICE_S))
            if not node.cfg.lockstep:
                return
        if node.stop_requested:
            return
        if inbox.matched_action is not None:
            action = inbox.matched_action
        else:
            self._time_out()
            action = inbox.latest_action
        self.stepper.advance(action)

    def _time_out(self) -> None:
        """Count a lockstep timeout; the run's first is logged and reported at once."""
        node, c = self.node, self.counters
        c.lockstep_timeouts += 1
        self.inbox.timed_out()
        if c.lockstep_timeouts == 1:
            pending_s = (self.inbox.pending_ns or 0) * 1e-9
            self.diagnostics.first_timeout(time.monotonic(), pending_s, node.cfg.lockstep_timeout_s)
            c.event("first lockstep timeout")
            node.publish_diagnostics()

    def real_time_period(self, next_wall: float) -> float:
        """One real-time period due at wall time ``next_wall``; returns when the next is due."""
        node = self.node
        now = time.monotonic()
        node.spin_once(0.0)
        while now < next_wall and not node.stop_requested:
            node.maybe_diagnostics(now)
            node.spin_once(min(next_wall - now, SPIN_SLICE_S))
            now = time.monotonic()
            if node.cfg.lockstep:
                return now
        if node.stop_requested:
            return next_wall
        self.stepper.advance(self.inbox.latest_action)
        factor = node.cfg.real_time_factor
        if factor <= 0.0:
            return time.monotonic()
        nxt = next_wall + self.stepper.dt / factor
        if time.monotonic() - nxt > MAX_LAG_S:  # far behind: do not try to catch up
            self.counters.overruns += 1
            nxt = time.monotonic()
        return nxt

    # -- the run --------------------------------------------------------------------------------
    def run(self) -> int:
        """Wait for the controller, then step until ``duration_s`` or a stop request."""
        node, c = self.node, self.counters
        self.wait_for_peers()
        if node.stop_requested:
            return 0
        c.started = True
        c.wall_start = time.monotonic()
        node.publish_observation()
        node.publish_diagnostics()
        next_wall = time.monotonic()
        while not node.stop_requested and node.context.ok() and not self.stepper.done():
            if node.cfg.lockstep:
                self.lockstep_period()
                next_wall = time.monotonic()
            else:
                next_wall = self.real_time_period(next_wall)
            node.maybe_diagnostics(time.monotonic())
        c.wall_end = time.monotonic()
        self.finish()
        return 0

    def finish(self) -> None:
        """Let the last command arrive, flush reliable data, report and write the summary."""
        node = self.node
        if node.cfg.lockstep and self.stepper.done():
            end = time.monotonic() + min(node.cfg.lockstep_timeout_s, 1.0)
            while self.inbox.matched_action is None and time.monotonic() < end:
                node.spin_once(SHORT_SLICE_S)
        node.publish_diagnostics()
        node.flush(1.0)
        s = node.stats()
        node.get_logger().info(summary_line(s))
        if node.cfg.summary_json:
            write_summary_json(node.cfg.summary_json, s)
