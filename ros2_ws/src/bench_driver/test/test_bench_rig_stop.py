"""The rig's stop reaches the bench (issue 31 item 7): ``/rig/stop`` true (std_msgs/Bool, the
test publishes it over real DDS as an operator would) stops ``bench_node`` (a process, on its
Due emulator) at once, refuses ``~/start`` until released, and nothing restarts by itself."""

from __future__ import annotations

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
