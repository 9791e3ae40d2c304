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
from typing import TYPE_CHECKING

from rclpy.duration import Duration

from doggo_policy import contract
from doggo_sim.node.summary import summary_line, write_summary_json

if TYPE_CHECKING:
    from doggo_sim.node.sim_node import SimNode

#: Longest single executor wait while waiting for a period or the controller [s].
SPIN_SLICE_S = 0.1
#: Executor wait while starting up and at the end [s].
SHORT_SLICE_S = 0.02
#: A real-time run this far behind the wall clock restarts its schedule (an overrun) [s].
MAX_LAG_S = 0.1


class SimLoop:
    """Runs a :class:`~doggo_sim.node.sim_node.SimNode` from start-up to its summary."""

    def __init__(self, node: SimNode) -> None:
        self.node = node

    # -- start-up -------------------------------------------------------------------------------
    def peers_ready(self) -> tuple[bool, str]:
        """Whether the controller (and every known subscriber) is matched; else what is missing."""
        node = self.node
        cmd = contract.topic("joint_commands")
        if node.cmd_sub.get_publisher_count() < 1:
            return False, f"no {cmd} publisher matched"
        controllers = {
            (i.node_namespace, i.node_name) for i in node.get_publishers_info_by_topic(cmd)
        }
        for topic in (contract.topic("joint_states"), contract.topic("imu")):
            subs = {
                (i.node_namespace, i.node_name) for i in node.get_subscriptions_info_by_topic(topic)
            }
            missing = controllers - subs
            if missing:
                return False, f"{sorted(missing)} not yet subscribed to {topic}"
        listeners = {
            i.node_name
            for pub in node.publishers_all
            for i in node.get_subscriptions_info_by_topic(pub.topic_name)
        }
        missing_nodes = [n for n in node.cfg.wait_for_nodes if n not in listeners]
        if missing_nodes:
            return False, f"nodes {missing_nodes} not yet subscribed to any sim topic"
        for pub in node.publishers_all:
            known = len(node.get_subscriptions_info_by_topic(pub.topic_name))
            if pub.get_subscription_count() < known:
                return False, f"{pub.topic_name}: {pub.get_subscription_count()}/{known} matched"
        return True, ""

    def wait_for_peers(self) -> bool:
        """Spin until :meth:`peers_ready` (at most ``startup_timeout_s``); log the outcome."""
        node, log = self.node, self.node.get_logger()
        t0 = time.monotonic()
        deadline = t0 + node.cfg.startup_timeout_s
        why = ""
        while not node.stop_requested and node.context.ok():
            ready, why = self.peers_ready()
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
        node, inbox = self.node, self.node.inbox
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
        node.stepper.advance(action)

    def _time_out(self) -> None:
        """Count a lockstep timeout; the run's first is logged and reported at once."""
        node, c = self.node, self.node.counters
        c.lockstep_timeouts += 1
        node.inbox.timed_out()
        if c.lockstep_timeouts == 1:
            pending_s = (node.inbox.pending_ns or 0) * 1e-9
            node.diagnostics.first_timeout(time.monotonic(), pending_s, node.cfg.lockstep_timeout_s)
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
        node.stepper.advance(node.inbox.latest_action)
        factor = node.cfg.real_time_factor
        if factor <= 0.0:
            return time.monotonic()
        nxt = next_wall + node.stepper.dt / factor
        if time.monotonic() - nxt > MAX_LAG_S:  # far behind: do not try to catch up
            node.counters.overruns += 1
            nxt = time.monotonic()
        return nxt

    # -- the run --------------------------------------------------------------------------------
    def run(self) -> int:
        """Wait for the controller, then step until ``duration_s`` or a stop request."""
        node, c = self.node, self.node.counters
        self.wait_for_peers()
        if node.stop_requested:
            return 0
        c.started = True
        c.wall_start = time.monotonic()
        node.publish_observation()
        node.publish_diagnostics()
        next_wall = time.monotonic()
        while not node.stop_requested and node.context.ok() and not node.stepper.done():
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
        if node.cfg.lockstep and node.stepper.done():
            end = time.monotonic() + min(node.cfg.lockstep_timeout_s, 1.0)
            while node.inbox.matched_action is None and time.monotonic() < end:
                node.spin_once(SHORT_SLICE_S)
        node.publish_diagnostics()
        for pub in node.publishers_all:
            try:
                pub.wait_for_all_acked(Duration(seconds=1.0))
            except Exception:  # publisher without matched readers or a backend quirk
                pass
        s = node.stats()
        node.get_logger().info(summary_line(s))
        if node.cfg.summary_json:
            write_summary_json(node.cfg.summary_json, s)
