"""The rig's stop reaches the ODrives (issue 31 item 7): ``/rig/stop`` true (published by the
test over real DDS) makes every armed board of ``odrive_node`` hold its measured pose in
closed loop, ignoring commands and never idling for lack of them (the robot does not drop),
and ``/odrive_node/ready`` false; released, the commands ramp back in."""

from __future__ import annotations

import copy
import time
from pathlib import Path

import pytest
import yaml
from odrive import enums
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from doggo_hw.odrive_bridge import BoardState
from doggo_hw.odrive_config import default_config_path, joint_to_motor_turns, load_config
from doggo_hw.odrive_emulator import EmulatedRig
from doggo_hw.odrive_node import create_node
from doggo_policy import contract, ros_util

TARGET = [0.3, -0.2, 0.1, 0.0, -0.4, 0.25, 0.5, -0.5]


def _config(tmp_path: Path) -> Path:
    doc = yaml.safe_load(default_config_path().read_text())
    odrv = copy.deepcopy(doc["odrive"])
    odrv.update(watchdog_timeout_s=0.5, idle_after_s=0.3, rearm_ramp_s=0.8)
    path = tmp_path / "odrive.yaml"
    path.write_text(yaml.safe_dump({"odrive": odrv}))
    return path


def _command(targets: list[float]) -> JointState:
    return JointState(name=list(contract.JOINT_NAMES), position=[float(t) for t in targets])


def test_rig_stop_holds_every_board_then_ramps_back(ros, tmp_path: Path) -> None:
    path = _config(tmp_path)
    cfg = load_config(path)
    rig = EmulatedRig(cfg.boards(), encoder_ready=True)
    node = ros.add(
        create_node(
            rig.finder,
            context=ros.context,
            parameter_overrides=[Parameter("config", value=str(path))],
        )
    )
    cmd = ros.node.create_publisher(
        JointState, contract.topic("joint_commands"), ros_util.CONTROL_QOS
    )
    stop = ros.node.create_publisher(Bool, contract.STOP_TOPIC, ros_util.CONTROL_QOS)
    ready: list[bool] = []
    ros.node.create_subscription(
        Bool, contract.ODRIVE_READY_TOPIC, lambda m: ready.append(m.data), ros_util.LATCHED_QOS
    )
    bridge = node.bridge

    def stream(targets: list[float], seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            cmd.publish(_command(targets))
            ros.spin_for(0.01)

    def input_pos(j: int) -> float:
        ax = cfg.axes[j]
        return rig.boards[ax.serial].snapshot(ax.axis)["input_pos"]

    ros.spin_until(
        lambda: all(s.state == BoardState.HOLD for s in bridge.status()), 10.0, "boards armed"
    )
    end = time.monotonic() + 10.0
    while not all(s.state == BoardState.ACTIVE for s in bridge.status()):
        assert time.monotonic() < end, bridge.status()
        stream(TARGET, 0.05)
    stream(TARGET, 0.3)
    stop.publish(Bool(data=True))
    ros.spin_until(lambda: bridge.stopped, 5.0, "the stop reaching odrive_node")
    stream([0.0] * 8, 0.3 + 0.5)  # commands are ignored, longer than idle_after_s
    assert all(
        s.state == BoardState.HOLD and s.reason.startswith("rig stop") for s in bridge.status()
    )
    for b in rig.boards.values():
        assert [b.snapshot(a)["current_state"] for a in (0, 1)] == [
            enums.AXIS_STATE_CLOSED_LOOP_CONTROL
        ] * 2
    for j in range(8):
        assert input_pos(j) == pytest.approx(joint_to_motor_turns(TARGET[j], cfg.axes[j]), abs=0.02)
    ros.spin_until(lambda: bool(ready) and not ready[-1], 3.0, "/odrive_node/ready false")
    stop.publish(Bool(data=False))
    ros.spin_until(lambda: not bridge.stopped, 5.0, "the release")
    stream([0.0] * 8, 0.05)
    j = 4  # TARGET -0.4 rad: ramps to 0, not a jump
    first = input_pos(j)
    assert abs(first) > 0.3 * abs(joint_to_motor_turns(TARGET[j], cfg.axes[j])), first
    stream([0.0] * 8, 1.1)
    assert input_pos(j) == pytest.approx(joint_to_motor_turns(0.0, cfg.axes[j]), abs=1e-6)
    assert all(s.state == BoardState.ACTIVE for s in bridge.status())
    bridge.stop()
