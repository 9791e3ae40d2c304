"""Small rclpy helpers shared by every node: diagnostics, message conversion, QoS.

Imports rclpy and message packages: use only from node modules, never from the contract.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import TypeVar

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from doggo_policy.node_params import EXECUTORS

OK = 0
WARN = 1
ERROR = 2
STALE = 3

#: QoS of the control topics: reliable, keep last 10.
CONTROL_QOS = QoSProfile(
    depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE
)

#: QoS of the rig's state topics (``/balance/running``, ``~/ready``): reliable, keep last 1,
#: transient local, so a node that starts later gets the current value at once.
LATCHED_QOS = QoSProfile(
    depth=1,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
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


def one_line(exc: BaseException) -> str:
    """First non-empty line of an exception's text (torch errors carry C++ traces)."""
    for line in str(exc).splitlines():
        if line.strip():
            return line.strip()[:400]
    return type(exc).__name__


N = TypeVar("N", bound=Node)


def run_node(
    name: str,
    make_node: Callable[[], N],
    args: list[str] | None = None,
    start_errors: tuple[type[BaseException], ...] = (ValueError,),
    any_start_error: bool = False,
    on_signal: Callable[[N], object] | None = None,
) -> int:
    """A node's ``main``: build it, spin until SIGINT / SIGTERM, ``on_signal(node)``, close.

    Returns 0, or 2 with one stderr line ``NAME: cannot start: ...`` (no traceback) when
    ``make_node`` raises one of ``start_errors`` (or, with ``any_start_error``, any Exception,
    named by its type).  The node's ``executor_kind`` attribute, if any, picks the executor.
    """
    import sys

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    catch = (Exception,) if any_start_error else start_errors
    try:
        node = make_node()
    except catch as exc:
        why = one_line(exc)
        if not isinstance(exc, start_errors):
            why = f"{type(exc).__name__}: {why}"
        print(f"{name}: cannot start: {why}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    try:
        spin_until_signal(node, executor=getattr(node, "executor_kind", "single"))
        if on_signal is not None:
            on_signal(node)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
