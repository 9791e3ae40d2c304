"""The hardware nodes' ready topics (issue 31 item 6), read over real DDS.

``/odrive_node/ready``: true while every board is armed; ``/imu_node/ready``: true once the
gyro-bias estimate is done (never while the robot moves).  ``bench_node``'s interlock waits
for both (``bench_driver/test/test_bench_interlock.py``).
"""

from __future__ import annotations

import copy
from pathlib import Path

import yaml
from odrive import enums
from rclpy.parameter import Parameter
from std_msgs.msg import Bool

from doggo_hw.odrive_bridge import BoardState
from doggo_hw.odrive_config import default_config_path, load_config
from doggo_hw.odrive_emulator import EmulatedRig
from doggo_hw.odrive_node import create_node
from doggo_policy import contract, ros_util


def _config(tmp_path: Path) -> Path:
    doc = yaml.safe_load(default_config_path().read_text())
    odrv = copy.deepcopy(doc["odrive"])
    odrv.update(watchdog_timeout_s=0.5, discovery_timeout_s=0.5, reconnect_period_s=0.1)
    path = tmp_path / "odrive.yaml"
    path.write_text(yaml.safe_dump({"odrive": odrv}))
    return path


def _listen(ros, topic: str) -> list[bool]:
    values: list[bool] = []
    ros.node.create_subscription(Bool, topic, lambda m: values.append(m.data), ros_util.LATCHED_QOS)
    return values


def test_odrive_ready_follows_the_boards(ros, tmp_path: Path) -> None:
    path = _config(tmp_path)
    rig = EmulatedRig(load_config(path).boards(), encoder_ready=True)
    node = ros.add(
        create_node(
            rig.finder,
            context=ros.context,
            parameter_overrides=[Parameter("config", value=str(path))],
        )
    )
    ready = _listen(ros, contract.ODRIVE_READY_TOPIC)
    ros.spin_until(lambda: bool(ready) and ready[-1], 15.0, "/odrive_node/ready true")
    assert all(s.state == BoardState.HOLD for s in node.bridge.status())
    rig.boards[node.bridge.workers[1].serial].inject_error(0, axis_error=enums.AXIS_ERROR_OVER_TEMP)
    ros.spin_until(lambda: not ready[-1], 3.0, "/odrive_node/ready false after a fault")
    assert node.bridge.status()[1].state == BoardState.FAULT
    node.bridge.stop()


def test_imu_ready_only_after_the_bias_estimate(ros) -> None:
    still = ros.start("doggo_hw.imu_node", emulate="still", bias_samples=300)
    ready = _listen(ros, contract.IMU_READY_TOPIC)
    ros.spin_until(lambda: bool(ready) and ready[-1], 20.0, "/imu_node/ready true")
    _, out, err = still.stop()
    log = err + out
    assert log.index("gyro bias") < log.index(f"{contract.IMU_READY_TOPIC}: True"), log


def test_imu_not_ready_while_the_robot_moves(ros) -> None:
    ros.start("doggo_hw.imu_node", emulate="sway", bias_samples=100)
    ready = _listen(ros, contract.IMU_READY_TOPIC)
    ros.spin_until(lambda: len(ready) >= 8, 20.0, "8 /imu_node/ready messages")
    assert not any(ready), ready


def test_imu_bias_estimate_waits_for_the_boards(ros) -> None:
    """``bias_after:=/odrive_node/ready``: no estimate (so no ready) while the boards are not
    armed; it starts when they are (the test plays odrive_node's topic)."""
    proc = ros.start("doggo_hw.imu_node", emulate="still", bias_after=contract.ODRIVE_READY_TOPIC)
    boards = ros.node.create_publisher(Bool, contract.ODRIVE_READY_TOPIC, ros_util.LATCHED_QOS)
    ready = _listen(ros, contract.IMU_READY_TOPIC)
    boards.publish(Bool(data=False))
    ros.spin_until(lambda: len(ready) >= 6, 20.0, "6 /imu_node/ready messages")  # >= 2.5 s
    assert not any(ready), ready
    boards.publish(Bool(data=True))
    ros.spin_until(lambda: ready[-1], 10.0, "/imu_node/ready true once the boards are armed")
    proc.stop()
    assert "gyro-bias estimate starts" in proc.log()
