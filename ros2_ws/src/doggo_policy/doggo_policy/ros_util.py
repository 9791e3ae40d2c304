"""Small rclpy helpers shared by every node: diagnostics, message conversion, QoS.

Imports rclpy and message packages: use only from node modules, never from the contract.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

OK = 0
WARN = 1
ERROR = 2
STALE = 3

#: QoS of the control topics: reliable, keep last 10.
CONTROL_QOS = QoSProfile(
    depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE
)


def diagnostic_status(
    name: str,
    level: int,
    message: str,
    values: Mapping[str, object] | None = None,
    hardware_id: str = "",
) -> DiagnosticStatus:
    """Build one DiagnosticStatus with its key/values as strings."""
    st = DiagnosticStatus()
    st.name = name
    st.level = bytes([level])
    st.message = message
    st.hardware_id = hardware_id
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in (values or {}).items()]
    return st


def publish_diagnostics(node: Node, publisher, statuses: Sequence[DiagnosticStatus]) -> None:
    """Publish statuses on /diagnostics stamped with the node's clock."""
    msg = DiagnosticArray()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.status = list(statuses)
    publisher.publish(msg)


def joint_state_by_name(
    msg: JointState, names: Sequence[str]
) -> tuple[list[float], list[float], list[float]] | None:
    """Positions, velocities, efforts of ``names`` from a JointState; None if any is missing.

    Missing velocity / effort arrays (empty, as the message allows) yield NaN entries so the
    caller's finiteness check decides what to do.
    """
    index = {n: i for i, n in enumerate(msg.name)}
    if any(n not in index for n in names):
        return None
    pos, vel, eff = [], [], []
    for n in names:
        i = index[n]
        pos.append(msg.position[i] if i < len(msg.position) else math.nan)
        vel.append(msg.velocity[i] if i < len(msg.velocity) else math.nan)
        eff.append(msg.effort[i] if i < len(msg.effort) else math.nan)
    return pos, vel, eff


def stamp_to_sec(stamp) -> float:
    """builtin_interfaces/Time -> float seconds."""
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


#: Executors a node can be spun with (parameter ``executor``).
EXECUTORS = ("events", "single")


def make_executor(kind: str, context: Context) -> Executor:
    """An executor for ``context``: ``"events"`` or ``"single"``; ValueError for other names.

    ``events`` is rclpy's C++ EventsExecutor (``rclpy.experimental``): in the lockstep sim
    loop it gave about 1.3x the control periods per second of ``single``
    (``SingleThreadedExecutor``, whose Python wait-set rebuild dominates a 100 Hz node's
    CPU time).  ``single`` stays available as the fallback.
    """
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if kind == "single":
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)
    raise ValueError(f"executor must be one of {', '.join(EXECUTORS)}, got {kind!r}")


def declare_executor_parameter(node: Node) -> str:
    """Declare the read-only ``executor`` parameter (default ``events``); return its value.

    ValueError names the choices when the value is not one of :data:`EXECUTORS`.
    """
    from rcl_interfaces.msg import ParameterDescriptor

    value = node.declare_parameter("executor", "events", ParameterDescriptor(read_only=True)).value
    if value not in EXECUTORS:
        raise ValueError(f"executor must be one of {', '.join(EXECUTORS)}, got {value!r}")
    return str(value)


def spin_until_signal(
    node: Node,
    signals: Sequence[int] = (2, 15),
    poll_s: float = 0.05,
    executor: str = "single",
) -> int:
    """Spin ``node`` until one of ``signals`` (default SIGINT, SIGTERM) arrives; return it.

    Installs Python handlers for ``signals``: start rclpy with
    ``rclpy.init(signal_handler_options=SignalHandlerOptions.NO)`` so that the context stays
    valid after the signal and the node can still flush, publish or close files.
    """
    import signal

    received: list[int] = []

    def _handler(signum: int, _frame: object) -> None:
        received.append(signum)

    previous = {s: signal.signal(s, _handler) for s in signals}
    ex = make_executor(executor, node.context)
    ex.add_node(node)
    try:
        while not received and node.context.ok():
            ex.spin_once(timeout_sec=poll_s)
    finally:
        ex.remove_node(node)
        ex.shutdown()
        for s, h in previous.items():
            signal.signal(s, h)
    return received[0] if received else 0
