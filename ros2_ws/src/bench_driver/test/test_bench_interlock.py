"""The bench's interlock (issue 31 item 6): ``bench_node`` (a process, on its Due emulator)
homes and starts only while the rig's ready topics are true, and stops when one turns false.

The test plays the rig's nodes over real DDS: it publishes ``/odrive_node/ready``,
``/imu_node/ready`` and ``/balance/running`` (std_msgs/Bool, transient local) as they would,
and reads the Due's state from the node's ``/diagnostics``.
"""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from doggo_policy import contract, ros_util

READY_TOPICS = (contract.ODRIVE_READY_TOPIC, contract.IMU_READY_TOPIC, contract.RUNNING_TOPIC)
NAMES = dict(zip(("odrive", "imu", "running"), READY_TOPICS, strict=True))


class FakeRig:
    """The ready topics, republished every 0.2 s while the test spins, and the bench's state."""

    def __init__(self, ros) -> None:
        self.ros = ros
        self.pubs = {
            t: ros.node.create_publisher(Bool, t, ros_util.LATCHED_QOS) for t in READY_TOPICS
        }
        self.values = dict.fromkeys(READY_TOPICS, False)
        self.due_state = ""
        self.interlock = ""
        self._sent = 0.0
        ros.node.create_subscription(
            DiagnosticArray, contract.topic("diagnostics"), self._on_diag, 50
        )

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name.startswith("bench_driver"):
                values = {kv.key: kv.value for kv in st.values}
                self.due_state = values.get("due_state", "")
                self.interlock = values.get("interlock", "")

    def set(self, **values: bool) -> None:
        """``odrive=``, ``imu=``, ``running=``: the value each node would publish."""
        for name, value in values.items():
            self.values[NAMES[name]] = value
        self._publish()

    def _publish(self) -> None:
        for topic, pub in self.pubs.items():
            pub.publish(Bool(data=self.values[topic]))
        self._sent = time.monotonic()

    def spin(self, seconds: float) -> list[str]:
        """Spin (publishing); the Due states seen."""
        seen, end = [], time.monotonic() + seconds
        while time.monotonic() < end:
            self.step()
            seen.append(self.due_state)
        return seen

    def step(self) -> None:
        if time.monotonic() - self._sent > 0.2:
            self._publish()
        self.ros.spin_for(0.02)

    def wait_state(self, state: str, timeout: float) -> None:
        end = time.monotonic() + timeout
        while self.due_state != state:
            assert time.monotonic() < end, (state, self.due_state, self.ros.logs())
            self.step()


def test_bench_moves_only_while_the_rig_is_ready(ros) -> None:
    ros.start(
        "bench_driver.bench_node",
        emulate=True,
        emulator_homing_s=0.1,
        fade_s=0.2,
        diagnostics_period_s=0.1,
        interlock_grace_s=0.3,
    )
    rig = FakeRig(ros)
    start = ros._client(Trigger, "/bench_node/start")
    # Boards armed and the IMU ready, but the policy does not run yet: no homing, no start.
    rig.set(odrive=True, imu=True, running=False)
    rig.wait_state("UNHOMED", 30.0)
    seen = rig.spin(2.0)
    assert set(seen) == {"UNHOMED"}, seen
    assert rig.interlock == f"{contract.RUNNING_TOPIC}: false"
    answer = ros.call(start, Trigger.Request())
    assert not answer.success and "interlock" in answer.message, answer.message
    # The policy runs: auto_home, then auto_start.
    rig.set(running=True)
    rig.wait_state("RUNNING", 15.0)
    assert rig.interlock == "ready"
    # A board faults: the bench stops, and stays stopped when the board is back.
    rig.set(odrive=False)
    rig.wait_state("IDLE", 5.0)
    rig.set(odrive=True)
    seen = rig.spin(1.5)
    assert "RUNNING" not in seen, seen
    # Until ~/start, now accepted.
    answer = ros.call(start, Trigger.Request())
    assert answer.success, answer.message
    rig.wait_state("RUNNING", 5.0)
    # A silent node (its process died) counts as not ready after interlock_timeout_s (2 s).
    for pub in rig.pubs.values():
        ros.node.destroy_publisher(pub)
    rig.pubs = {}
    rig.wait_state("IDLE", 8.0)
    assert "silent" in rig.interlock, rig.interlock
