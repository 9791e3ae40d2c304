"""What lets ``bench_node`` move the bench: the interlock, the rig's stop and the Due's e-stop.

:class:`RigGuard` (part of :class:`bench_driver.bench_node.BenchNode`):

* **Interlock** (``interlock``, :class:`bench_driver.interlock.Interlock`): the bench homes and
  starts only while every ``interlock_topics`` topic (std_msgs/Bool) is true and fresh; after
  ``interlock_grace_s`` of not ready while it runs, STOP, and stopped until ``~/start``.
* **Rig stop** (``/rig/stop``, std_msgs/Bool, ``contract.STOP_TOPIC``, obeyed with or without
  the interlock): true sends STOP at once and refuses ``~/home`` and ``~/start`` until false.
* **Hardware e-stop**: the Due's ESTOP fault (its e-stop input, debounced in the sketch) makes
  the guard publish ``/rig/stop`` true, so the stop reaches every rig node (the ODrive node
  holds the boards' pose); republished every ``ESTOP_REPUBLISH_S`` while the Due reads the
  button pressed (``ESTOP_PRESSED``), so a node that starts later, or an early release, still
  sees it.  Releasing: the button, then ``/rig/stop`` false, then ``~/home`` and ``~/start``.
"""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING

from std_msgs.msg import Bool

from bench_driver import protocol as proto
from bench_driver.interlock import Interlock
from doggo_policy import contract
from doggo_policy.ros_util import CONTROL_QOS, LATCHED_QOS

if TYPE_CHECKING:
    from rclpy.node import Node

    from bench_driver.link import BenchLink, Telemetry

#: While the Due reads its e-stop pressed, ``/rig/stop`` true is published again this often [s].
ESTOP_REPUBLISH_S = 1.0


class RigGuard:
    """The interlock, the rig stop and the e-stop relay of one bench node."""

    def __init__(
        self,
        node: Node,
        link: BenchLink,
        topics: list[str] | None,
        timeout_s: float,
        grace_s: float,
    ) -> None:
        """``topics`` None: no interlock (the rig stop and the e-stop relay still work)."""
        self.node, self.link, self.grace_s = node, link, grace_s
        self.interlock: Interlock | None = None
        self.rig_stopped = False
        self.start_pending = False
        self.estop_relayed = 0  #: times the Due's e-stop was relayed to /rig/stop
        self._blocked_since: float | None = None
        self._estop_latched = False
        self._estop_sent = -float("inf")
        self.pub_stop = node.create_publisher(Bool, contract.STOP_TOPIC, CONTROL_QOS)
        node.create_subscription(Bool, contract.STOP_TOPIC, self.on_rig_stop, CONTROL_QOS)
        if topics is None:
            return
        self.interlock = Interlock(topics, timeout_s)
        for topic in topics:
            node.create_subscription(
                Bool,
                topic,
                lambda m, t=topic: self._on_ready(t, m),  # type: ignore[misc]  # t: per-topic binding
                LATCHED_QOS,
            )
        self.start_pending, link.want_running = link.want_running, False
        node.create_timer(0.05, self.check)
        node.get_logger().info(f"interlock: the bench moves only while {topics} are true")

    def _on_ready(self, topic: str, msg: Bool) -> None:
        assert self.interlock is not None
        self.interlock.update(topic, msg.data, time.monotonic())

    def reasons(self) -> list[str]:
        """What keeps the bench from moving (empty: free to move)."""
        why = [f"{contract.STOP_TOPIC}: true"] if self.rig_stopped else []
        if self.interlock is not None:
            why += self.interlock.not_ready(time.monotonic())
        return why

    def _stop_bench(self) -> None:
        """Nothing starts by itself; STOP (from a thread: the link waits for the ACK)."""
        self.start_pending = False
        self.link.want_running = False
        threading.Thread(target=self.link.command, args=("STOP",), daemon=True).start()

    def on_rig_stop(self, msg: Bool) -> None:
        """The rig's stop: STOP now, nothing starts until released and ``~/start``."""
        log = self.node.get_logger()
        if msg.data and not self.rig_stopped:
            log.error(f"{contract.STOP_TOPIC}: STOP, bench stopped")
            self._stop_bench()
        elif not msg.data and self.rig_stopped:
            log.info(f"{contract.STOP_TOPIC} released: ~/start restarts the bench")
        self.rig_stopped = bool(msg.data)

    def on_telemetry(self, tel: Telemetry) -> None:
        """Relay the Due's hardware e-stop to ``/rig/stop`` (link thread)."""
        latched = bool(tel.faults & proto.FAULT["ESTOP"])
        pressed = bool(tel.status & proto.STATUS["ESTOP_PRESSED"])
        now = time.monotonic()
        rising = latched and not self._estop_latched
        self._estop_latched = latched
        if not (rising or (pressed and now - self._estop_sent >= ESTOP_REPUBLISH_S)):
            return
        self._estop_sent = now
        if rising:
            self.estop_relayed += 1
            self.node.get_logger().error(
                f"Due e-stop: bench braked; {contract.STOP_TOPIC} true sent to the rig"
            )
        self.on_rig_stop(Bool(data=True))  # at once, not only through DDS
        self.pub_stop.publish(Bool(data=True))

    def request_start(self) -> None:
        """What ``auto_start`` does: start as soon as the interlock allows it."""
        if self.interlock is None:
            self.link.want_running = True
        else:
            self.start_pending = True

    def check(self) -> None:
        """The interlock's timer: start when ready, STOP after ``grace_s`` of not ready."""
        why, now = self.reasons(), time.monotonic()
        log = self.node.get_logger()
        if not why:
            self._blocked_since = None
            if self.start_pending:
                self.start_pending = False
                self.link.want_running = True
                log.info("interlock: every rig node ready, starting the bench")
            return
        if self._blocked_since is None:
            self._blocked_since = now
        if self.start_pending:
            log.info(f"interlock: waiting for {'; '.join(why)}", throttle_duration_sec=2.0)
        if self.link.want_running and now - self._blocked_since >= self.grace_s:
            log.error(f"interlock: STOP, bench stopped ({'; '.join(why)})")
            self.link.want_running = False
            threading.Thread(target=self.link.command, args=("STOP",), daemon=True).start()
