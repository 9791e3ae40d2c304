"""record: a bag written by a subprocess stopped with SIGINT / SIGTERM reads back complete."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64

from doggo_policy import contract, recorder
from doggo_policy.recorder import resolve_topics


def test_resolve_topics() -> None:
    assert [s.name for s in resolve_topics([])] == [s.name for s in contract.TOPICS.values()]
    assert [s.name for s in resolve_topics(["imu", "/joint_states"])] == [
        "/imu/data",
        "/joint_states",
    ]
    with pytest.raises(ValueError, match="unknown topic"):
        resolve_topics(["/nope"])


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_recorder_bag_reads_back(ros, tmp_path: Path, sig: int) -> None:
    bag = tmp_path / "bag"
    proc = ros.start("doggo_policy.recorder", output=str(bag))
    node = ros.node
    # Depth covers the whole burst: a reliable writer re-sends what the recorder's reader
    # discarded before it had matched the writer (discovery is not symmetric in time).
    qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(
        depth=200,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    pubs = {
        "imu": node.create_publisher(Imu, contract.topic("imu"), latched),
        "joint_states": node.create_publisher(JointState, contract.topic("joint_states"), qos),
        "tilt_robot": node.create_publisher(Float64, contract.topic("tilt_robot"), qos),
    }
    ros.spin_until(
        lambda: all(p.get_subscription_count() > 0 for p in pubs.values()),
        timeout=20.0,
        what="recorder discovery",
    )
    ros.assert_interface(recorder.INTERFACE)
    counts = {"imu": 40, "joint_states": 30, "tilt_robot": 20}
    for i in range(max(counts.values())):
        if i < counts["imu"]:
            m = Imu()
            m.header.stamp.sec = 1000 + i
            m.orientation.w = 1.0
            m.orientation.x = 0.001 * i
            pubs["imu"].publish(m)
        if i < counts["joint_states"]:
            js = JointState()
            js.header.stamp.sec = 2000 + i
            js.name = list(contract.JOINT_NAMES)
            js.position = [0.01 * i] * 8
            pubs["joint_states"].publish(js)
        if i < counts["tilt_robot"]:
            pubs["tilt_robot"].publish(Float64(data=0.5 * i))
        ros.spin_for(0.002)
    # The recorder's readers may match our writers after our side matched them (discovery is
    # not symmetric); a reliable writer re-sends then, so give that 0.5 s.  The stop itself
    # still comes while the recorder's executor may hold undrained messages.
    ros.spin_for(0.5)
    rc, _, err = proc.stop(sig)
    assert rc == 0, err

    ts = get_typestore(Stores.ROS2_JAZZY)
    assert (bag / "metadata.yaml").is_file()
    with Reader(bag) as reader:
        topics = {c.topic: c for c in reader.connections}
        assert set(topics) == {contract.topic(k) for k in counts}
        for key, n in counts.items():
            conn = topics[contract.topic(key)]
            assert conn.msgtype == contract.TOPICS[key].msg_type
            assert conn.msgcount == n
            (offered,) = conn.ext.offered_qos_profiles
            assert offered.reliability == QosReliability.RELIABLE
            # The graph carries reliability and durability of the publisher, not its history.
            durability = QosDurability.TRANSIENT_LOCAL if key == "imu" else QosDurability.VOLATILE
            assert offered.durability == durability
        got: dict[str, list] = {k: [] for k in counts}
        key_of = {contract.topic(k): k for k in counts}
        for conn, _t, raw in reader.messages():
            got[key_of[conn.topic]].append(ts.deserialize_cdr(raw, conn.msgtype))
    assert [m.header.stamp.sec for m in got["imu"]] == [1000 + i for i in range(40)]
    assert [round(m.orientation.x, 6) for m in got["imu"]] == [
        round(0.001 * i, 6) for i in range(40)
    ]
    assert [m.header.stamp.sec for m in got["joint_states"]] == [2000 + i for i in range(30)]
    assert list(got["joint_states"][-1].name) == list(contract.JOINT_NAMES)
    assert [m.data for m in got["tilt_robot"]] == [0.5 * i for i in range(20)]
