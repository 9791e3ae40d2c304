"""The rig's stop reaches the bench (issue 31 item 7): ``/rig/stop`` true (std_msgs/Bool, the
test publishes it over real DDS as an operator would) stops ``bench_node`` (a process, on its
Due emulator) at once, refuses ``~/start`` until released, and nothing restarts by itself."""

from __future__ import annotations

import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from doggo_policy import contract, ros_util


def test_rig_stop_stops_the_bench_until_released_and_started(ros) -> None:
    ros.start(
        "bench_driver.bench_node",
        emulate=True,
        emulator_homing_s=0.1,
        fade_s=0.2,
        diagnostics_period_s=0.1,
        interlock=False,  # the stop is obeyed without the interlock too
    )
    state = {"due": ""}

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name.startswith("bench_driver"):
                state["due"] = {kv.key: kv.value for kv in st.values}.get("due_state", "")

    ros.node.create_subscription(DiagnosticArray, contract.topic("diagnostics"), on_diag, 50)
    stop = ros.node.create_publisher(Bool, contract.STOP_TOPIC, ros_util.CONTROL_QOS)
    start = ros._client(Trigger, "/bench_node/start")
    ros.spin_until(lambda: state["due"] == "RUNNING", 30.0, "bench running (auto_start)")
    ros.spin_until(lambda: stop.get_subscription_count() > 0, 10.0, "bench_node on /rig/stop")
    t0 = time.monotonic()
    stop.publish(Bool(data=True))
    ros.spin_until(lambda: state["due"] in ("STOPPING", "IDLE"), 5.0, "bench stopping")
    assert time.monotonic() - t0 < 3.0
    answer = ros.call(start, Trigger.Request())
    assert not answer.success and contract.STOP_TOPIC in answer.message, answer.message
    stop.publish(Bool(data=False))
    ros.spin_until(lambda: state["due"] == "IDLE", 5.0, "bench idle")
    ros.spin_for(1.0)
    assert state["due"] == "IDLE"  # released: no restart by itself
    end = time.monotonic() + 5.0
    while not (answer := ros.call(start, Trigger.Request())).success:
        assert time.monotonic() < end, answer.message  # the release may still be in flight
        ros.spin_for(0.1)
    ros.spin_until(lambda: state["due"] == "RUNNING", 5.0, "bench running after ~/start")


def test_the_due_estop_reaches_the_rig_stop_and_stops_the_bench(ros) -> None:
    """Issue 31 item 7: the Due's hardware e-stop (pressed with contact bounce on the emulated
    Due) brakes the steppers and ``bench_node`` publishes ``/rig/stop`` true for every rig node;
    the stop holds while the button is pressed, and the bench comes back only after the release,
    ``/rig/stop`` false, ``~/home`` and ``~/start``."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from bench_driver import protocol as proto
    from bench_driver.bench_node import BenchNode

    node = BenchNode(
        context=ros.context,
        parameter_overrides=[
            Parameter("emulate", value=True),
            Parameter("emulator_homing_s", value=0.1),
            Parameter("fade_s", value=0.2),
            Parameter("interlock", value=False),
        ],
    )
    probe = rclpy.create_node("estop_probe", context=ros.context)
    ex = SingleThreadedExecutor(context=ros.context)
    ex.add_node(node)
    ex.add_node(probe)
    stops: list[bool] = []
    probe.create_subscription(
        Bool, contract.STOP_TOPIC, lambda m: stops.append(m.data), ros_util.CONTROL_QOS
    )
    release = probe.create_publisher(Bool, contract.STOP_TOPIC, ros_util.CONTROL_QOS)
    emu, S = node.emulator, proto.STATE
    assert emu is not None

    def spin_until(cond, timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while not cond():
            assert time.monotonic() < end, what
            ex.spin_once(timeout_sec=0.02)

    def call(name: str) -> tuple[bool, str]:
        box: list = []
        threading.Thread(target=lambda: box.append(node.link.command(name)), daemon=True).start()
        spin_until(lambda: bool(box), 3.0, f"{name} answered")
        return box[0]

    try:
        spin_until(lambda: emu.state == S["RUNNING"], 20.0, "bench running (auto_start)")
        spin_until(lambda: max(map(abs, emu.stepper_velocities())) > 1e-3, 5.0, "moving")
        t0 = time.monotonic()
        emu.press_estop(bounce_s=0.003)
        spin_until(lambda: True in stops, 2.0, "/rig/stop true from the Due's e-stop")
        spin_until(lambda: emu.stepper_velocities() == (0.0, 0.0, 0.0), 1.0, "steppers braked")
        assert time.monotonic() - t0 < 1.0
        assert emu.state == S["FAULT"] and emu.faults & proto.FAULT["ESTOP"]
        assert node.rig_stopped and node.guard.estop_relayed == 1
        # Released over /rig/stop while the button is still pressed: the stop comes back.
        release.publish(Bool(data=False))
        spin_until(lambda: not node.rig_stopped, 2.0, "released over /rig/stop")
        spin_until(lambda: node.rig_stopped, 3.0, "the pressed e-stop republished")
        assert not call("HOME")[0]  # the Due refuses HOME while pressed
        emu.release_estop(bounce_s=0.003)
        spin_until(lambda: not node.link.telemetry.status & proto.STATUS["ESTOP_PRESSED"], 2.0,
                   "released button")  # fmt: skip
        release.publish(Bool(data=False))
        spin_until(lambda: not node.rig_stopped, 2.0, "released")
        assert call("HOME")[0]
        spin_until(lambda: emu.state == S["IDLE"] and emu.homed, 5.0, "homed again")
        assert call("START")[0]
        spin_until(lambda: emu.state == S["RUNNING"], 5.0, "running after ~/start")
    finally:
        ex.shutdown()
        node.destroy_node()
        probe.destroy_node()
