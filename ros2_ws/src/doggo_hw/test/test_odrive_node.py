"""odrive_node: command parsing, and the node over DDS with emulated boards."""

from __future__ import annotations

import math
import signal
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from odrive import enums
from sensor_msgs.msg import JointState

import doggo_hw
from doggo_hw.odrive_config import default_config_path
from doggo_hw.odrive_node import command_from_joint_state
from doggo_policy import contract

PKG = Path(doggo_hw.__file__).resolve().parents[1]  #: the doggo_hw under test
FAST = {
    "command_timeout_s": 0.2,
    "idle_after_s": 2.0,
    "watchdog_timeout_s": 0.5,  # the boards calibrate first: 3 s of feeding on a loaded machine
    "discovery_timeout_s": 0.5,
    "reconnect_period_s": 0.1,
}


def _msg(names, positions) -> JointState:
    m = JointState()
    m.name = list(names)
    m.position = [float(p) for p in positions]
    return m


def test_command_parsing_by_name_rejects_missing_and_nan() -> None:
    names = list(reversed(contract.JOINT_NAMES))
    values = [0.1 * i for i in range(8)]
    targets, why = command_from_joint_state(_msg(names, values))
    assert why == ""
    assert targets == list(reversed(values))  # mapped by name, not by order
    targets, why = command_from_joint_state(_msg(names[:-1], values[:-1]))
    assert targets is None and contract.JOINT_NAMES[0] in why
    bad = list(values)
    bad[2] = math.nan
    targets, why = command_from_joint_state(_msg(names, bad))
    assert targets is None and names[2] in why
    targets, why = command_from_joint_state(_msg(names, []))  # names but no positions
    assert targets is None


def _fast_config(tmp_path: Path, **overrides: float) -> Path:
    doc = yaml.safe_load(default_config_path().read_text())
    doc["odrive"].update(FAST, **overrides)
    path = tmp_path / "odrive_fast.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def _spin_until(executor, pred, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        executor.spin_once(timeout_sec=0.02)


def test_node_over_dds_follows_commands(ros, tmp_path: Path) -> None:
    """``odrive_node`` (main(), emulate:=true) in its own process: commands in, states out."""
    from diagnostic_msgs.msg import DiagnosticArray

    from doggo_policy.ros_util import CONTROL_QOS

    proc = ros.start("doggo_hw.odrive_node", emulate=True, config=str(_fast_config(tmp_path)))
    node = ros.node
    states: list[JointState] = []
    diags: list[DiagnosticArray] = []
    node.create_subscription(JointState, contract.topic("joint_states"), states.append, CONTROL_QOS)
    node.create_subscription(DiagnosticArray, contract.topic("diagnostics"), diags.append, 10)
    pub = node.create_publisher(JointState, contract.topic("joint_commands"), CONTROL_QOS)
    ros.spin_until(lambda: pub.get_subscription_count() > 0 and bool(states), 20.0, "node up")
    assert list(states[-1].name) == list(contract.JOINT_NAMES)
    target = [0.4, -0.3, 0.2, -0.1, 0.0, 0.1, 0.3, -0.4]
    names = list(contract.JOINT_NAMES)

    def near() -> bool:
        pub.publish(_msg(names, target))
        pos = list(states[-1].position)
        return (
            all(math.isfinite(p) for p in pos)
            and max(abs(p - t) for p, t in zip(pos, target, strict=True)) < 0.01
        )

    ros.spin_until(near, 15.0, "/joint_states to follow /joint_commands")
    n_diag = len(diags)

    def new_diagnostics() -> bool:
        pub.publish(_msg(names, target))  # keep the boards active meanwhile
        return len(diags) > n_diag

    ros.spin_until(new_diagnostics, 3.0, "diagnostics")
    boards = [s for s in diags[-1].status if "ODrive" in s.name]
    assert len(boards) == 4
    for st in boards:
        values = {kv.key: kv.value for kv in st.values}
        assert values["state"] == "active", values
        assert float(values["cycle_rate_hz"]) > 0.0
        print(f"{st.name}: {values['cycle_rate_hz']} Hz, io {values['io_time_ms']} ms")
    returncode, out, err = proc.stop()
    assert returncode == 0, err + out
    assert "emulated ODrive boards" in err + out


@contextmanager
def _node_on_emulated_rig(path: Path) -> Iterator[tuple[Any, Any, Any, Any]]:
    """``create_node(finder)`` in-process on emulated boards configured by ``path``:
    (rig, node, a client node, context); the context is shut down afterwards."""
    import rclpy
    from rclpy.parameter import Parameter

    from doggo_hw.odrive_config import load_config
    from doggo_hw.odrive_emulator import EmulatedRig
    from doggo_hw.odrive_node import create_node

    rig = EmulatedRig(load_config(path).boards())
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = create_node(
            rig.finder, context=ctx, parameter_overrides=[Parameter("config", value=str(path))]
        )
        client_node = rclpy.create_node("clear_client", context=ctx)
        yield rig, node, client_node, ctx
    finally:
        rclpy.shutdown(context=ctx)


def test_clear_errors_service_with_injected_finder(ros_domain: int, tmp_path: Path) -> None:
    """create_node(finder) in-process: an injected fault shows in /diagnostics, then
    ~/clear_errors re-arms the board; destroy_node idles every axis."""
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    from doggo_hw.odrive_bridge import BoardState

    with _node_on_emulated_rig(_fast_config(tmp_path)) as (rig, node, client_node, ctx):
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(client_node)
        bridge = node.bridge
        _spin_until(  # each board runs its encoder offset calibration first (3 s)
            ex, lambda: all(s.state == BoardState.HOLD for s in bridge.status()), 10.0, "armed"
        )
        board = rig.boards[bridge.workers[2].serial]
        board.inject_error(0, axis_error=enums.AXIS_ERROR_OVER_TEMP)
        _spin_until(ex, lambda: bridge.status()[2].state == BoardState.FAULT, 2.0, "fault")
        client = client_node.create_client(Trigger, "/odrive_node/clear_errors")
        assert client.wait_for_service(timeout_sec=5.0)
        future = client.call_async(Trigger.Request())
        _spin_until(ex, future.done, 5.0, "service reply")
        assert future.result().success, future.result().message
        assert bridge.status()[2].state == BoardState.HOLD
        assert board.snapshot(0)["current_state"] == enums.AXIS_STATE_CLOSED_LOOP_CONTROL
        node.destroy_node()
        assert all(
            b.snapshot(a)["current_state"] == enums.AXIS_STATE_IDLE
            for b in rig.boards.values()
            for a in (0, 1)
        )


def test_clear_errors_does_not_stall_the_joint_states(ros_domain: int, tmp_path: Path) -> None:
    """Fault 15: a clear that waits its full 2 s (a board stuck in a read) must not stop
    /joint_states: the node's executor (make_executor, as main spins it) serves the service
    beside the state timer."""
    import threading

    from std_srvs.srv import Trigger

    from doggo_hw.odrive_bridge import BoardState
    from doggo_hw.odrive_node import make_executor

    # A longer watchdog: the executor's threads share the interpreter with eight board threads.
    path = _fast_config(tmp_path, watchdog_timeout_s=2.0)
    with _node_on_emulated_rig(path) as (rig, node, client_node, ctx):
        stamps: list[float] = []
        client_node.create_subscription(
            JointState,
            contract.topic("joint_states"),
            lambda _m: stamps.append(time.monotonic()),
            10,
        )
        ex = make_executor(context=ctx)
        try:
            ex.add_node(node)
            ex.add_node(client_node)
            spin = threading.Thread(target=ex.spin, daemon=True)
            spin.start()
            bridge = node.bridge
            deadline = time.monotonic() + 30.0  # the offset calibration (3 s) on a loaded machine
            while not all(s.state == BoardState.HOLD for s in bridge.status()):
                assert time.monotonic() < deadline, "boards never armed"
                time.sleep(0.05)
            board = rig.boards[bridge.workers[2].serial]
            board.inject_error(0, axis_error=enums.AXIS_ERROR_OVER_TEMP)
            while bridge.status()[2].state != BoardState.FAULT:
                assert time.monotonic() < deadline + 2.0, "no fault"
                time.sleep(0.02)
            board.stick_link()  # its clear will never complete: the service waits its 2 s
            client = client_node.create_client(Trigger, "/odrive_node/clear_errors")
            assert client.wait_for_service(timeout_sec=5.0)
            t0 = time.monotonic()
            future = client.call_async(Trigger.Request())
            while not future.done():
                assert time.monotonic() - t0 < 6.0, "no service reply"
                time.sleep(0.02)
            t1 = time.monotonic()
            board.unstick_link()
            assert t1 - t0 > 1.5, "the clear did not wait: the test does not exercise the stall"
            assert not future.result().success
            during = [t for t in stamps if t0 <= t <= t1]
            gaps = np.diff([t0, *during, t1])
            # A stalled timer shows the clear's whole wait (> 1.5 s, checked above); 1 s leaves room
            # for scheduling on a loaded 2-core machine (one full-suite run saw a 0.55 s gap).
            assert gaps.max() < 1.0, f"/joint_states stalled {gaps.max():.2f} s during the clear"
        finally:
            ex.shutdown(timeout_sec=2.0)
            node.destroy_node()


def test_node_without_boards_names_them_and_stops_cleanly(ros, tmp_path: Path) -> None:
    """Fault 16: the real node (USB finder) with no board attached names the missing serials
    and what to check within a few seconds, keeps searching, and a SIGINT stops it with exit
    0 and no log after the context is gone."""
    doc = yaml.safe_load(default_config_path().read_text())
    doc["odrive"]["serials_are_placeholders"] = False  # as a configured robot's file
    doc["odrive"]["discovery_timeout_s"] = 1.0
    path = tmp_path / "odrive_real.yaml"
    path.write_text(yaml.safe_dump(doc))
    proc = ros.start("doggo_hw.odrive_node", config=str(path))
    t0 = time.monotonic()
    while "not found" not in proc.log():
        assert proc.running, proc.log()
        assert time.monotonic() - t0 < 10.0, "no missing-board message:\n" + proc.log()
        time.sleep(0.05)
    found_after = time.monotonic() - t0
    time.sleep(1.5)  # still searching
    returncode = proc.stop(signal.SIGINT).returncode
    text = proc.log()
    lines = text.splitlines()
    print(f"missing-board message {found_after:.1f} s after start\n{text}")
    warning = next(ln for ln in lines if "not found" in ln)
    for serial in ("FFFF00000000", "FFFF00000001", "FFFF00000002", "FFFF00000003"):
        assert serial in warning
    assert "USB" in warning and "udev" in warning and str(path) in warning
    assert returncode == 0, text
    assert "Failed to publish log message to rosout" not in text, text
    assert "searching -> stopped" in text


def test_emulated_node_has_its_interface_and_a_sigint_leaves_no_task_exception(ros) -> None:
    """The running node's graph is odrive_node.INTERFACE; on SIGINT the executor's callbacks
    finish before it is shut down and the node destroyed (before: "The following exception
    was never retrieved: cannot use Destroyable because destruction was requested", from a
    callback triggering the guard condition Executor.shutdown had destroyed)."""
    from doggo_hw.odrive_node import INTERFACE

    proc = ros.start("doggo_hw.odrive_node", emulate=True)
    ros.assert_interface(INTERFACE)
    t0 = time.monotonic()
    while "/odrive_node/ready: True" not in proc.log():  # every board armed
        assert proc.running and time.monotonic() - t0 < 15.0, proc.log()
        time.sleep(0.05)
    time.sleep(1.0)  # timers, subscriptions and the bridge all busy
    returncode = proc.stop(signal.SIGINT).returncode
    text = proc.log()
    assert returncode == 0, text
    assert "never retrieved" not in text, text
    assert "-> stopped" in text


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))
