"""Start-up made observable (issue 31 item 8), over real DDS with the nodes as processes.

``balance`` says what it waits for (log, /diagnostics ``waiting_for``) and publishes
``/balance/running`` (std_msgs/Bool, transient local); ``tilt_monitor`` with
``warmup_from:=running`` measures from the moment the policy runs, not from its first message.
"""

from __future__ import annotations

import json
import math
import signal
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Bool, Float64

from doggo_policy import contract, ros_util


def _imu(stamp_ns: int, tilt_rad: float, about_x: bool = True) -> Imu:
    msg = Imu()
    msg.header.stamp = Time(nanoseconds=stamp_ns).to_msg()
    s, c = math.sin(tilt_rad / 2.0), math.cos(tilt_rad / 2.0)
    msg.orientation.w = c
    if about_x:
        msg.orientation.x = s
    else:
        msg.orientation.y = s
    return msg


def _joints(stamp_ns: int) -> JointState:
    msg = JointState()
    msg.header.stamp = Time(nanoseconds=stamp_ns).to_msg()
    msg.name = list(contract.JOINT_NAMES)
    msg.position = [float(v) for v in contract.NOMINAL_POSITIONS]
    msg.velocity = [0.0] * contract.NUM_JOINTS
    msg.effort = [0.0] * contract.NUM_JOINTS
    return msg


def test_balance_reports_what_it_waits_for_and_when_the_policy_runs(ros) -> None:
    proc = ros.start("doggo_policy.balance_node", diagnostics_period_s=0.2, recover_periods=5)
    node, qos = ros.node, ros_util.CONTROL_QOS
    running: list[bool] = []
    waiting: list[str] = []

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name.startswith("balance"):
                waiting.extend(kv.value for kv in st.values if kv.key == "waiting_for")

    node.create_subscription(
        Bool, contract.RUNNING_TOPIC, lambda m: running.append(m.data), ros_util.LATCHED_QOS
    )
    node.create_subscription(DiagnosticArray, contract.topic("diagnostics"), on_diag, 50)
    imu_pub = node.create_publisher(Imu, contract.topic("imu"), qos)
    js_pub = node.create_publisher(JointState, contract.topic("joint_states"), qos)
    clock = node.get_clock()
    # Joints only, as on the rig while imu_node still estimates its gyro bias.
    end = time.monotonic() + 30.0
    while not (running and "no /imu/data received yet" in waiting):
        assert time.monotonic() < end, (running, waiting[-3:], proc.tail())
        js_pub.publish(_joints(clock.now().nanoseconds))
        ros.spin_for(0.01)
    assert running == [False] * len(running)
    assert "waiting to run the policy: no /imu/data received yet" in proc.log()
    # Healthy inputs: after recover_periods the policy runs, and /balance/running says so.
    end = time.monotonic() + 20.0
    while not running[-1]:
        assert time.monotonic() < end, (running[-5:], proc.tail())
        now = clock.now().nanoseconds
        imu_pub.publish(_imu(now, 0.0))
        js_pub.publish(_joints(now))
        ros.spin_for(0.01)
    # The IMU stops: safe hold, and running turns false again.
    end = time.monotonic() + 10.0
    while running[-1]:
        assert time.monotonic() < end, (running[-5:], proc.tail())
        js_pub.publish(_joints(clock.now().nanoseconds))
        ros.spin_for(0.01)
    # A late subscriber gets the current value at once (transient local).
    late: list[bool] = []
    node.create_subscription(
        Bool, contract.RUNNING_TOPIC, lambda m: late.append(m.data), ros_util.LATCHED_QOS
    )
    ros.spin_until(lambda: bool(late), timeout=5.0, what="latched /balance/running")
    assert late[0] is False
    assert proc.stop(signal.SIGINT).returncode == 0, proc.tail()


T0_NS = 50_000_000_000
DT_NS = 10_000_000


@pytest.mark.parametrize("bad_tilt_deg", [20.0])
def test_monitor_counts_its_warm_up_from_the_policy_running(
    ros, tmp_path: Path, bad_tilt_deg: float
) -> None:
    """Pairs before /balance/running (a slumped robot at 20 deg) and within warmup_s after it
    are skipped; the mean is that of the pairs after, exactly."""
    out = tmp_path / "summary.json"
    proc = ros.start(
        "doggo_policy.tilt_monitor", warmup_s=0.095, warmup_from="running", summary_json=str(out)
    )
    node = ros.node
    qos = QoSProfile(depth=500, reliability=ReliabilityPolicy.RELIABLE)
    pub_r = node.create_publisher(Imu, contract.topic("imu"), qos)
    pub_b = node.create_publisher(Imu, contract.topic("bench_imu"), qos)
    pub_run = node.create_publisher(Bool, contract.RUNNING_TOPIC, ros_util.LATCHED_QOS)
    tilts: list[float] = []
    node.create_subscription(
        Float64, contract.topic("tilt_robot"), lambda m: tilts.append(m.data), qos
    )
    ros.spin_until(
        lambda: pub_r.get_subscription_count() > 0 and pub_run.get_subscription_count() > 0,
        timeout=20.0,
        what="tilt_monitor discovery",
    )
    pub_run.publish(Bool(data=False))
    k = 0

    def pair(tilt_deg: float) -> None:
        nonlocal k
        stamp = T0_NS + DT_NS * k
        pub_b.publish(_imu(stamp, math.radians(4.0), about_x=False))
        pub_r.publish(_imu(stamp, math.radians(tilt_deg)))
        k += 1
        ros.spin_for(0.002)

    while not tilts:  # handshake: the monitor answers robot samples
        pair(bad_tilt_deg)
        assert k < 2000, proc.tail()
    for _ in range(50):
        pair(bad_tilt_deg)
    # Every sample so far processed before the start (topics are not ordered between them):
    # a last one with its own tilt, republished by the monitor.
    pair(bad_tilt_deg + 1.0)
    marker = math.radians(bad_tilt_deg + 1.0)
    ros.spin_until(lambda: abs(tilts[-1] - marker) < 1e-9, 10.0, "the pre-start samples")
    pub_run.publish(Bool(data=True))
    ros.spin_until(lambda: "warm-up starts" in proc.log(), 10.0, "the monitor's start line")
    n_before = k
    for _ in range(10):  # the warm-up: k - first <= 9 -> 90 ms < 95 ms
        pair(bad_tilt_deg)
    for _ in range(40):
        pair(1.0)
    one = math.radians(1.0)
    ros.spin_until(
        lambda: sum(abs(t - one) < 1e-9 for t in tilts) == 40, 10.0, "the last 40 robot tilts"
    )
    ros.spin_for(0.2)
    assert proc.stop(signal.SIGINT).returncode == 0, proc.tail()
    s = json.loads(out.read_text())
    assert s["warmup_from"] == "running"
    assert s["origin_stamp"] == pytest.approx((T0_NS + DT_NS * n_before) * 1e-9)
    assert s["pairs"] == 40
    assert s["mean_tilt_robot_deg"] == pytest.approx(1.0, abs=1e-6)
    assert s["eta_pf_percent"] == pytest.approx(75.0, abs=1e-4)
