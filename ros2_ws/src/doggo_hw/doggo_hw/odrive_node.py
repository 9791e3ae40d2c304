"""rclpy node ``odrive_node``: the 8 Doggo joints on 4 ODrive V3.5 boards.

Publishes ``/joint_states`` (contract joints by name: rad, rad/s, N·m link side; NaN for a
board that is not being read) and ``/diagnostics`` (one status per board: state, decoded
errors, achieved cycle rate, age of the last completed cycle: a board whose worker is stuck
in a USB read is ERROR however healthy its last state was; an armed board cycling slower than
``contract.CONTROL_RATE_HZ`` is at least WARN, naming its rate and USB round trips).  Subscribes ``/joint_commands``
(sensor_msgs/JointState position targets by name: a message missing a contract joint or
holding a non-finite position is rejected whole; values are clamped to the contract limits).
``/odrive_node/ready`` (std_msgs/Bool, transient local, ``contract.ODRIVE_READY_TOPIC``): true
while every board is armed (ACTIVE or HOLD) and healthy; published on every change and every
``ready_period_s`` (0.5 s); ``bench_node``'s interlock waits for it.  ``/rig/stop``
(std_msgs/Bool, ``contract.STOP_TOPIC``): true makes every armed board hold its measured pose,
ignoring commands (``ODriveBridge.set_stopped``), and ``ready`` false; false releases.
Service ``~/clear_errors`` (std_srvs/Trigger) clears the errors of faulted boards and runs
their start-up again (``odrive_bridge``); a board whose joint zero is lost (rebooted after
arming) stays FAULT until the robot is re-homed and the node restarted; it waits up to 2 s for the boards in its own callback group, so with the node's
multi-threaded executor (:func:`make_executor`) ``/joint_states`` keeps publishing.  Boards not found within ``discovery_timeout_s`` are named in a warning (what to check:
USB, udev rule, the serials in the config), repeated while they stay missing; the search goes
on in the background.

Parameters: :class:`ODriveNodeParams` (the package README's "Interface" lists them).

From Python, :func:`create_node` takes any finder (e.g. an ``EmulatedRig`` whose boards are
backed by a physics simulator).
"""

from __future__ import annotations

import math
import signal
import time
from collections.abc import Sequence
from dataclasses import dataclass

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from doggo_hw.odrive_bridge import BoardState, BoardStatus, Finder, ODriveBridge, usb_finder
from doggo_hw.odrive_config import ODriveConfig, default_config_path, load_config
from doggo_hw.odrive_emulator import EmulatedRig
from doggo_policy import contract
from doggo_policy import node_params as np_
from doggo_policy.node_params import param
from doggo_policy.ros_util import (
    CONTROL_QOS,
    ERROR,
    LATCHED_QOS,
    OK,
    WARN,
    diagnostic_status,
    joint_state_by_name,
    publish_diagnostics,
)

_LEVEL = {
    BoardState.ACTIVE: OK,
    BoardState.HOLD: WARN,
    BoardState.DAMPED: WARN,
    BoardState.IDLE: WARN,
    BoardState.SEARCHING: ERROR,
    BoardState.CALIBRATING: WARN,
    BoardState.FAULT: ERROR,
    BoardState.STOPPED: WARN,
}


def command_from_joint_state(msg: JointState) -> tuple[list[float] | None, str]:
    """Contract-order position targets from a JointState, or (None, why it is rejected)."""
    values = joint_state_by_name(msg, contract.JOINT_NAMES)
    if values is None:
        missing = [j for j in contract.JOINT_NAMES if j not in msg.name]
        return None, f"missing joints {missing}"
    positions = values[0]
    bad = [j for j, p in zip(contract.JOINT_NAMES, positions, strict=True) if not math.isfinite(p)]
    if bad:
        return None, f"non-finite or absent positions for {bad}"
    return list(positions), ""


#: Cycles a board must have completed before its rate is judged (the rate of a few is noise).
RATE_MIN_CYCLES = 20


def slow_cycle_message(st: BoardStatus, needed_hz: float = contract.CONTROL_RATE_HZ) -> str:
    """Why a connected, armed board's cycle is too slow for the policy, or ""."""
    armed = st.state in (BoardState.ACTIVE, BoardState.HOLD, BoardState.DAMPED)
    if not (st.connected and armed and st.cycles >= RATE_MIN_CYCLES and st.cycle_rate_hz > 0):
        return ""
    if st.cycle_rate_hz >= needed_hz:
        return ""
    return (
        f"cycle rate {st.cycle_rate_hz:.0f} Hz below the policy's {needed_hz:.0f} Hz "
        f"({st.accesses_per_cycle:.0f} USB round trips of {st.io_time_ms:.1f} ms in all)"
    )


def board_diagnostic(st: BoardStatus, leg_names: Sequence[str]):
    """DiagnosticStatus of one board (WARN at least when its cycle is slower than the policy's
    ``contract.CONTROL_RATE_HZ``)."""
    values = {
        "state": st.state.value,
        "reason": st.reason,
        "connected": st.connected,
        "errors": "; ".join(st.errors) or "none",
        "cycle_rate_hz": f"{st.cycle_rate_hz:.1f}",
        "needed_rate_hz": f"{contract.CONTROL_RATE_HZ:.1f}",
        "io_time_ms": f"{st.io_time_ms:.2f}",
        "accesses_per_cycle": f"{st.accesses_per_cycle:.1f}",
        "cycles": st.cycles,
        "reconnects": st.reconnects,
        "last_cycle_age_s": f"{st.last_cycle_age_s:.3f}",
        "healthy": st.healthy,
        "joints": ",".join(st.joints),
    }
    message = st.state.value + (f": {st.errors[0]}" if st.errors else f" ({st.reason})")
    level = _LEVEL[st.state]
    if st.connected and not st.healthy and level != ERROR:
        level = ERROR
        message = f"stuck: no completed cycle for {st.last_cycle_age_s:.1f} s (USB read blocked?)"
    slow = slow_cycle_message(st)
    if slow and level == OK:
        level, message = WARN, slow
    elif slow:
        message += f"; {slow}"
    legs = "/".join(leg_names)
    return diagnostic_status(
        f"odrive_node: ODrive {st.serial} ({legs})",
        level,
        message,
        values,
        hardware_id=st.serial,
    )


#: Repeat the missing-boards warning this often while boards stay missing [s].
MISSING_REPEAT_S = 30.0


def missing_boards_message(serials: Sequence[str], config_path: str) -> str:
    """One warning naming the boards not found and what to check."""
    return (
        f"ODrive board(s) {', '.join(serials)} not found; still searching. Check: the USB "
        "cable and the board's power; the udev rule (docker/udev/99-doggo.rules in "
        "/etc/udev/rules.d, the user in plugdev); that `lsusb` lists 1209:0d32 once per board; "
        f"that the serials in {config_path} are the boards' (odrivetool: "
        "format(odrv0.serial_number, 'X'))"
    )


@dataclass(frozen=True)
class ODriveNodeParams:
    """``odrive_node``'s parameters (the hardware settings are in the ODrive YAML)."""

    config: str = param(
        "",
        "ODrive YAML; empty: the installed share/doggo_hw/config/odrive.yaml (ament index), "
        "else the source tree's copy",
    )
    publish_rate_hz: float = param(
        contract.CONTROL_RATE_HZ, "/joint_states rate", unit="Hz", check=np_.positive
    )
    emulate: bool = param(
        False,
        "emulated boards (doggo_hw.odrive_emulator) with the config's serials instead of USB",
    )
    emulate_latency_s: float = param(
        0.0003,
        "time of one fibre access of the emulated boards (the real full-speed link: about "
        "odrive_emulator.USB_FULL_SPEED_ACCESS_S = 0.001 s, an assumption)",
        unit="s",
        check=np_.non_negative,
    )
    diagnostics_rate_hz: float = param(1.0, "/diagnostics rate", unit="Hz", check=np_.positive)
    ready_period_s: float = param(
        0.5, "republish period of /odrive_node/ready", unit="s", check=np_.positive
    )


#: The node's graph (README "## Interface").
INTERFACE = np_.NodeInterface(
    name="odrive_node",
    parameters=ODriveNodeParams,
    subscribes={
        contract.topic("joint_commands"): "sensor_msgs/msg/JointState",
        contract.STOP_TOPIC: "std_msgs/msg/Bool",
    },
    publishes={
        contract.topic("joint_states"): "sensor_msgs/msg/JointState",
        contract.topic("diagnostics"): "diagnostic_msgs/msg/DiagnosticArray",
        contract.ODRIVE_READY_TOPIC: "std_msgs/msg/Bool",
    },
    services={"/odrive_node/clear_errors": "std_srvs/srv/Trigger"},
)


class ODriveNode(Node):
    """The ROS face of :class:`~doggo_hw.odrive_bridge.ODriveBridge`."""

    def __init__(self, finder: Finder | None = None, **node_kwargs) -> None:
        super().__init__("odrive_node", **node_kwargs)
        self.params = np_.declare(self, ODriveNodeParams)
        path = self.params.config or str(default_config_path())
        self.config: ODriveConfig = load_config(path)
        self.rig: EmulatedRig | None = None
        finder = self._finder(finder, path)
        self.get_logger().info(f"ODrive config {path}: boards {list(self.config.boards())}")
        self.config_path = path
        self._started = time.monotonic()
        self._missing: tuple[str, ...] = ()
        self._missing_logged = -math.inf
        self.rejected = 0
        self.bridge = ODriveBridge(self.config, finder, logger=self.get_logger())
        self._ready: bool | None = None
        self._ready_sent = -math.inf
        self._legs = {
            s: sorted({a.joint.rsplit("_", 1)[0] for a in axes})
            for s, axes in self.config.boards().items()
        }
        self._make_interfaces()
        self.bridge.start()

    def _finder(self, finder: Finder | None, path: str) -> Finder:
        """The given finder, the emulated rig's (``emulate``) or USB."""
        if finder is not None:
            return finder
        if self.params.emulate:
            self.rig = EmulatedRig(
                self.config.boards().keys(), latency_s=self.params.emulate_latency_s
            )
            self.get_logger().info("emulate:=true: using emulated ODrive boards")
            return self.rig.finder
        if self.config.serials_are_placeholders:
            self.get_logger().warning(
                f"{path} still has placeholder serials: no real board will match"
            )
        return usb_finder

    def _make_interfaces(self) -> None:
        """Publishers, subscriptions, the service and the timers (``INTERFACE``)."""
        self.state_pub = self.create_publisher(
            JointState, contract.topic("joint_states"), CONTROL_QOS
        )
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.topic("diagnostics"), 10)
        self.ready_pub = self.create_publisher(Bool, contract.ODRIVE_READY_TOPIC, LATCHED_QOS)
        self.create_subscription(
            JointState, contract.topic("joint_commands"), self._on_command, CONTROL_QOS
        )
        self.create_subscription(Bool, contract.STOP_TOPIC, self._on_rig_stop, CONTROL_QOS)
        # Its own callback group: a clear waits up to 2 s for the boards, and with the
        # executor of make_executor() the state timer keeps publishing meanwhile.
        self.create_service(
            Trigger,
            "~/clear_errors",
            self._on_clear_errors,
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        self.create_timer(1.0 / self.params.publish_rate_hz, self._publish_states)
        self.create_timer(1.0 / self.params.diagnostics_rate_hz, self._publish_diagnostics)
        self.create_timer(0.5, self._report_missing)
        self.create_timer(0.05, self._publish_ready)

    def _on_command(self, msg: JointState) -> None:
        targets, why = command_from_joint_state(msg)
        if targets is None:
            self.rejected += 1
            self.get_logger().warning(f"rejected /joint_commands: {why}", throttle_duration_sec=1.0)
            return
        self.bridge.set_targets(targets)

    def _publish_states(self) -> None:
        pos, vel, eff = self.bridge.feedback()
        msg = JointState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.name = list(contract.JOINT_NAMES)
        msg.position, msg.velocity, msg.effort = pos, vel, eff
        self.state_pub.publish(msg)

    def _publish_diagnostics(self) -> None:
        statuses = [board_diagnostic(st, self._legs[st.serial]) for st in self.bridge.status()]
        statuses.append(
            diagnostic_status(
                "odrive_node: commands",
                OK,
                f"{self.rejected} rejected",
                {"rejected": self.rejected},
            )
        )
        publish_diagnostics(self, self.diag_pub, statuses)

    def boards_ready(self) -> bool:
        """Every board armed (ACTIVE or HOLD) and healthy, and no rig stop: what the bench
        may move on."""
        armed = (BoardState.ACTIVE, BoardState.HOLD)
        ok = all(st.state in armed and st.healthy for st in self.bridge.status())
        return ok and not self.bridge.stopped

    def _on_rig_stop(self, msg: Bool) -> None:
        if msg.data and not self.bridge.stopped:
            self.get_logger().error(f"{contract.STOP_TOPIC}: STOP, boards hold their pose")
        self.bridge.set_stopped(msg.data)

    def _publish_ready(self) -> None:
        """``/odrive_node/ready`` on every change and every ``ready_period_s``."""
        ready, now = self.boards_ready(), time.monotonic()
        if ready != self._ready or now - self._ready_sent >= self.params.ready_period_s:
            if self._ready is not None and ready != self._ready:
                self.get_logger().info(f"{contract.ODRIVE_READY_TOPIC}: {ready}")
            self.ready_pub.publish(Bool(data=ready))
            self._ready, self._ready_sent = ready, now

    def _report_missing(self) -> None:
        """Warn about boards not found (after one discovery attempt) and when that changes."""
        now = time.monotonic()
        if now - self._started < self.config.discovery_timeout_s:
            return
        missing = tuple(
            st.serial
            for st in self.bridge.status()
            if st.state == BoardState.SEARCHING and not st.connected
        )
        repeat = missing and now - self._missing_logged >= MISSING_REPEAT_S
        if missing != self._missing or repeat:
            if missing:
                self.get_logger().warning(missing_boards_message(missing, self.config_path))
            else:
                self.get_logger().info("every ODrive board found")
            self._missing_logged = now
        self._missing = missing

    def _on_clear_errors(self, request: Trigger.Request, response: Trigger.Response):
        result = self.bridge.clear_errors()
        response.success = all(v != BoardState.FAULT.value for v in result.values())
        response.message = (
            ", ".join(f"{s}: {v}" for s, v in result.items()) if result else "no board in fault"
        )
        return response

    def stop_tasks(self) -> None:
        """Stop the bridge's worker threads (every axis idle) before the node is destroyed."""
        self.bridge.stop()

    def destroy_node(self) -> None:
        """Idle every axis, then destroy the node."""
        self.stop_tasks()
        super().destroy_node()


def create_node(finder: Finder | None = None, **node_kwargs) -> ODriveNode:
    """Build the node with a given finder (None: USB, or emulated with ``emulate:=true``)."""
    return ODriveNode(finder, **node_kwargs)


#: Python thread switch interval of the node [s]: four board threads and the executor share
#: one GIL; with Python's default 5 ms a thread waiting for it can miss a whole control period.
GIL_SWITCH_INTERVAL_S = 0.001


#: Signals received (SIGINT / SIGTERM): the spin loop of :func:`main` ends on the first.
_STOP_SIGNALS: list[int] = []
#: How often the spin loop of :func:`main` looks for a stop signal [s].
_STOP_POLL_S = 0.05


def _interrupt(signum: int, _frame: object) -> None:
    """Only record the signal. Raising KeyboardInterrupt here could land while the main thread
    holds the executor's thread-pool semaphore; a worker thread then waits on it for ever and
    the process never exits (2 of 24 runs of a test that stops it; py-spy: a pool worker in
    Semaphore.release, the main thread joining it at exit)."""
    _STOP_SIGNALS.append(signum)


def make_executor(context=None) -> MultiThreadedExecutor:
    """Threads for the service's callback group beside the node's timers and subscription."""
    return MultiThreadedExecutor(num_threads=4, context=context)


def main(args: list[str] | None = None) -> None:
    """Entry point ``odrive_node``.

    SIGINT / SIGTERM end the spin while the context is still valid (rclpy's own handler would
    shut it down first), so the bridge idles the axes and logs before the shutdown. The handler
    only records the signal; the loop looks for it every ``_STOP_POLL_S``.
    """
    import sys

    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
    node = create_node()
    executor = make_executor()
    executor.add_node(node)
    try:
        while not _STOP_SIGNALS and rclpy.ok():
            executor.spin_once(timeout_sec=_STOP_POLL_S)
    except ExternalShutdownException:
        pass
    finally:
        stop_executor(executor, node)
        node.destroy_node()
        rclpy.try_shutdown()


def stop_executor(executor: MultiThreadedExecutor, node: ODriveNode) -> None:
    """Wait for the callbacks still queued or running in the executor's threads, then shut
    the executor down and stop the bridge.  ``Executor.shutdown`` (rclpy Jazzy
    ``executors.py``) destroys the executor's guard condition without waiting for them (its
    wait is skipped once it has set ``_is_shutdown`` itself), and a callback's handler then
    triggers that guard: "The following exception was never retrieved: cannot use
    Destroyable because destruction was requested".  The thread pool of a
    ``MultiThreadedExecutor`` (``_executor``) is what runs them; nothing spins any more, so no
    new callback is queued meanwhile."""
    pool = getattr(executor, "_executor", None)
    if pool is not None:
        pool.shutdown(wait=True)
    executor.shutdown(timeout_sec=2.0)
    node.stop_tasks()


if __name__ == "__main__":
    main()
