"""The real ODrive bridge against emulated 0.5.x boards (no mocks)."""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Iterator

import pytest
import yaml
from odrive import enums

from doggo_hw.odrive_bridge import (
    BoardState,
    ODriveBridge,
    decode_error,
    discover,
    format_error_report,
    read_error_report,
    usb_finder,
)
from doggo_hw.odrive_config import (
    ODriveConfig,
    default_config_path,
    joint_to_motor_turns,
    parse_config,
)
from doggo_hw.odrive_emulator import EmulatedRig, ObjectLostError, PDMotorPlant
from doggo_policy import contract

FAST = {
    "command_timeout_s": 0.08,
    "idle_after_s": 0.25,
    "watchdog_timeout_s": 0.3,  # generous: a shared 2-core machine stalls threads
    "cycle_rate_hz": 200.0,
    "discovery_timeout_s": 0.3,
    "reconnect_period_s": 0.05,
    "arm_timeout_s": 0.3,
    "error_check_period_s": 0.1,
}
IDLE = enums.AXIS_STATE_IDLE
CLOSED = enums.AXIS_STATE_CLOSED_LOOP_CONTROL


def make_config(**overrides) -> ODriveConfig:
    doc = yaml.safe_load(default_config_path().read_text())
    odrv = copy.deepcopy(doc["odrive"])
    joints = overrides.pop("joints", {})
    odrv.update(FAST, **overrides)
    for name, values in joints.items():
        odrv["joints"][name].update(values)
    return parse_config({"odrive": odrv})


def wait_until(pred: Callable[[], bool], timeout: float = 2.0, what: str = "") -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what or pred}")
        time.sleep(0.005)


def states(bridge: ODriveBridge) -> list[BoardState]:
    return [s.state for s in bridge.status()]


class Rig:
    """Bridge + emulated boards, with a command stream helper."""

    def __init__(self, config: ODriveConfig, latency_s: float = 0.0, **rig_kw) -> None:
        self.config = config
        self.rig = EmulatedRig(config.boards(), latency_s=latency_s, **rig_kw)
        self.serials = list(config.boards())
        self.bridge = ODriveBridge(config, self.rig.finder)

    def board(self, k: int):
        return self.rig.boards[self.serials[k]]

    def axis_states(self, k: int) -> list[int]:
        return [self.board(k).snapshot(a)["current_state"] for a in (0, 1)]

    def command_until(self, pred: Callable[[], bool], targets: list[float], what: str) -> None:
        """Keep commanding until ``pred`` holds (1.5 s at most: the machine may be loaded)."""
        deadline = time.monotonic() + 1.5
        while not pred():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out waiting for {what}: {states(self.bridge)}")
            self.bridge.set_targets(targets)
            time.sleep(0.01)

    def all_active(self) -> bool:
        return states(self.bridge) == [BoardState.ACTIVE] * 4

    def command_for(self, seconds: float, targets: list[float]) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.bridge.set_targets(targets)
            time.sleep(0.01)


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = Rig(make_config())
    r.bridge.start()
    wait_until(lambda: all(s == BoardState.HOLD for s in states(r.bridge)), 3.0, "armed")
    yield r
    r.bridge.stop()


TARGET = [0.3, -0.2, 0.1, 0.0, -0.4, 0.25, 0.5, -0.5]


def test_startup_reaches_closed_loop_with_watchdog_and_no_jump() -> None:
    start_pos = 0.05  # motor turns at power-on: the bridge must hold it, not jump to 0
    r = Rig(
        make_config(input_mode=3, current_limit_a=35.0),
        plant_factory=lambda s, a: PDMotorPlant(pos=start_pos),
    )
    r.bridge.start()
    try:
        wait_until(lambda: all(s == BoardState.HOLD for s in states(r.bridge)), 3.0, "armed")
        for k in range(4):
            for a in (0, 1):
                snap = r.board(k).snapshot(a)
                assert snap["current_state"] == CLOSED
                assert snap["enable_watchdog"] is True
                assert snap["watchdog_timeout"] == pytest.approx(0.3)
                assert snap["error"] == 0
                assert snap["control_mode"] == enums.CONTROL_MODE_POSITION_CONTROL
                assert snap["input_mode"] == enums.INPUT_MODE_POS_FILTER
                assert snap["current_lim"] == pytest.approx(35.0)
                assert snap["input_pos"] == pytest.approx(start_pos)
                assert snap["feeds"] > 0
        pos, _, _ = r.bridge.feedback()
        expected = start_pos * 2 * math.pi / contract.GEAR_RATIO
        assert pos == pytest.approx([expected] * 8)
        r.command_for(0.4, TARGET)
        r.command_until(r.all_active, TARGET, "all active")
        pos, _, _ = r.bridge.feedback()
        assert pos == pytest.approx(TARGET, abs=0.01)
    finally:
        r.bridge.stop()


def test_discovery_timeout_really_returns() -> None:
    rig = EmulatedRig(["ABC"])
    t0 = time.monotonic()
    assert discover("123456", rig.finder, 0.3) is None
    assert 0.28 <= time.monotonic() - t0 < 0.6
    assert discover("abc", rig.finder, 0.3) is rig.boards["ABC"].handle()
    # the real odrive.find_any (0.5.4), whose own timeout never fires, stopped by the token
    t0 = time.monotonic()
    assert discover("DEADBEEF0000", usb_finder, 0.3) is None
    assert time.monotonic() - t0 < 0.8


def test_missing_board_others_hold_then_idle() -> None:
    cfg = make_config()
    r = Rig(cfg)
    del r.rig.boards[r.serials[2]]  # never plugged in
    r.bridge.start()
    try:
        wait_until(lambda: states(r.bridge)[0] == BoardState.HOLD, 2.0)
        r.command_for(0.1, TARGET)
        assert r.board(0).snapshot(0)["input_pos"] == pytest.approx(0.0)  # commands ignored
        wait_until(lambda: states(r.bridge)[0] == BoardState.IDLE, 1.0)
        assert r.axis_states(0) == [IDLE, IDLE]
        assert states(r.bridge)[2] == BoardState.SEARCHING
    finally:
        r.bridge.stop()


def test_injected_axis_error_idles_board_and_is_decoded(rig: Rig) -> None:
    r = rig
    r.command_for(0.2, TARGET)
    r.board(1).inject_error(1, motor_error=enums.MOTOR_ERROR_CURRENT_LIMIT_VIOLATION)
    wait_until(lambda: states(r.bridge)[1] == BoardState.FAULT, 1.0, "fault")
    assert r.axis_states(1) == [IDLE, IDLE]  # the healthy axis of that board too
    st = r.bridge.status()[1]
    assert any(
        "axis1.motor.error=0x1000" in e and "MOTOR_ERROR_CURRENT_LIMIT_VIOLATION" in e
        for e in st.errors
    ), st.errors
    frozen = r.board(1).snapshot(0)["input_pos"]
    others_frozen = r.board(0).snapshot(0)["input_pos"]
    new = [-0.6] * 8
    r.command_for(0.15, new)
    assert r.board(1).snapshot(0)["input_pos"] == frozen  # nothing sent to the faulted board
    assert r.board(0).snapshot(0)["input_pos"] == pytest.approx(others_frozen)  # others hold
    assert states(r.bridge)[0] == BoardState.HOLD
    # clear_errors re-arms the board; then fresh commands reach everybody again
    result = r.bridge.clear_errors()
    assert result == {r.serials[1]: "hold"}
    assert r.axis_states(1) == [CLOSED, CLOSED]
    r.command_for(0.3, new)
    r.command_until(r.all_active, new, "all active")
    assert r.bridge.feedback()[0] == pytest.approx(new, abs=0.01)


def test_decoding_tables() -> None:
    value = enums.AXIS_ERROR_WATCHDOG_TIMER_EXPIRED | enums.AXIS_ERROR_INVALID_STATE
    assert decode_error(value, "AXIS_ERROR_") == [
        "AXIS_ERROR_INVALID_STATE",
        "AXIS_ERROR_WATCHDOG_TIMER_EXPIRED",
    ]
    assert decode_error(1 << 40, "CONTROLLER_ERROR_") == ["CONTROLLER_ERROR_UNKNOWN_0x10000000000"]
    rig = EmulatedRig(["1"])
    board = rig.boards["1"]
    board.inject_error(
        0,
        encoder_error=enums.ENCODER_ERROR_NO_RESPONSE,
        controller_error=enums.CONTROLLER_ERROR_OVERSPEED,
    )
    board.odrv_error = enums.ODRIVE_ERROR_DC_BUS_UNDER_VOLTAGE
    lines = format_error_report(read_error_report(board.handle()))
    assert lines == [
        "error=0x2 ODRIVE_ERROR_DC_BUS_UNDER_VOLTAGE",
        "axis0.encoder.error=0x4 ENCODER_ERROR_NO_RESPONSE",
        "axis0.controller.error=0x1 CONTROLLER_ERROR_OVERSPEED",
    ]


def test_emulated_watchdog_semantics() -> None:
    board = EmulatedRig(["7"]).boards["7"]
    axis = board.handle().axis0
    axis.config.watchdog_timeout = 0.05
    axis.config.enable_watchdog = True  # never fed: expired at once, even in IDLE
    time.sleep(0.01)
    assert axis.error == enums.AXIS_ERROR_WATCHDOG_TIMER_EXPIRED
    axis.requested_state = CLOSED
    assert axis.current_state == IDLE  # refused while the error is set
    board.handle().clear_errors()  # cleared, but the still-expired watchdog trips again
    assert axis.error == enums.AXIS_ERROR_WATCHDOG_TIMER_EXPIRED
    axis.watchdog_feed()  # feed first, then clear: the order the bridge uses
    board.handle().clear_errors()
    assert axis.error == 0
    axis.requested_state = CLOSED
    assert axis.current_state == CLOSED
    time.sleep(0.08)  # not fed
    assert axis.current_state == IDLE
    assert axis.error == enums.AXIS_ERROR_WATCHDOG_TIMER_EXPIRED
    with pytest.raises(AttributeError):
        axis.config.enable_watchdogs = True  # sealed object, like fibre's


def test_bridge_feeds_watchdog_and_usb_stall_trips_it(rig: Rig) -> None:
    r = rig
    feeds = r.board(0).snapshot(0)["feeds"]
    r.command_for(0.5, TARGET)  # well past one watchdog period
    assert r.board(0).snapshot(0)["feeds"] > feeds + 20
    assert r.board(0).snapshot(0)["error"] == 0
    r.board(3).latency_s = 0.4  # a stalled USB link: each access longer than the watchdog
    wait_until(lambda: r.axis_states(3) == [IDLE, IDLE], 2.0, "watchdog expiry")
    r.board(3).latency_s = 0.0
    wait_until(lambda: states(r.bridge)[3] == BoardState.FAULT, 2.0, "fault")
    assert any("AXIS_ERROR_WATCHDOG_TIMER_EXPIRED" in e for e in r.bridge.status()[3].errors)


def test_command_timeout_hold_then_idle_then_rearm(rig: Rig) -> None:
    r = rig
    r.command_until(r.all_active, TARGET, "all active")
    t_last = r.bridge.command().stamp
    wait_until(lambda: all(s == BoardState.HOLD for s in states(r.bridge)), 0.5, "hold")
    assert time.monotonic() - t_last >= 0.08
    held = r.board(2).snapshot(1)["input_pos"]
    assert held == pytest.approx(joint_to_motor_turns(TARGET[5], r.config.axes[5]))
    assert r.axis_states(2) == [CLOSED, CLOSED]
    wait_until(lambda: all(s == BoardState.IDLE for s in states(r.bridge)), 1.0, "idle")
    assert time.monotonic() - t_last >= 0.08 + 0.25
    assert all(r.axis_states(k) == [IDLE, IDLE] for k in range(4))
    r.command_for(0.3, [0.0] * 8)
    r.command_until(r.all_active, [0.0] * 8, "all active")
    assert all(r.axis_states(k) == [CLOSED, CLOSED] for k in range(4))


def test_unplug_one_board_others_safe_then_reconnect(rig: Rig) -> None:
    r = rig
    r.command_for(0.2, TARGET)
    dead = r.board(1).handle()
    r.board(1).unplug()
    with pytest.raises(ObjectLostError):
        _ = dead.axis0.encoder.pos_estimate
    wait_until(lambda: states(r.bridge)[1] == BoardState.SEARCHING, 1.0, "lost")
    others = [0, 2, 3]
    wait_until(lambda: all(states(r.bridge)[k] == BoardState.HOLD for k in others), 0.2, "hold")
    held = r.board(0).snapshot(0)["input_pos"]
    r.command_for(0.1, [-0.7] * 8)
    assert r.board(0).snapshot(0)["input_pos"] == pytest.approx(held)  # commands ignored
    wait_until(lambda: states(r.bridge)[0] == BoardState.IDLE, 1.0, "others idle")
    assert r.axis_states(0) == [IDLE, IDLE]
    # its own firmware watchdog idles the unplugged board
    wait_until(lambda: r.axis_states(1) == [IDLE, IDLE], 1.0, "watchdog idles lost board")
    assert math.isnan(r.bridge.feedback()[0][2])
    r.board(1).replug()
    wait_until(lambda: states(r.bridge)[1] == BoardState.HOLD, 2.0, "reconnected")
    assert r.bridge.status()[1].reconnects == 1
    assert r.bridge.status()[1].errors == []  # the watchdog expiry was cleared at connect
    r.command_for(0.3, [-0.7] * 8)
    r.command_until(r.all_active, [-0.7] * 8, "all active")
    assert r.bridge.feedback()[0] == pytest.approx([-0.7] * 8, abs=0.01)


def test_shutdown_idles_every_axis(rig: Rig) -> None:
    r = rig
    r.command_for(0.1, TARGET)
    r.bridge.stop()
    assert all(not w.thread.is_alive() for w in r.bridge.workers)
    assert all(r.axis_states(k) == [IDLE, IDLE] for k in range(4))
    assert states(r.bridge) == [BoardState.STOPPED] * 4


def test_commands_clamped_and_nan_rejected(rig: Rig) -> None:
    r = rig
    big = [5.0, -5.0] * 4
    clamped = r.bridge.set_targets(big)
    assert clamped == [contract.JOINT_UPPER_RAD[0], contract.JOINT_LOWER_RAD[1]] * 4
    with pytest.raises(ValueError, match="front_left_beta"):
        r.bridge.set_targets([0.0, math.nan] + [0.0] * 6)
    with pytest.raises(ValueError):
        r.bridge.set_targets([0.0] * 7)
    with pytest.raises(ValueError, match="missing"):
        r.bridge.set_targets_by_name({"front_left_alpha": 0.1})
    r.command_for(0.1, big)
    snap = r.board(0).snapshot(0)
    upper = joint_to_motor_turns(contract.JOINT_UPPER_RAD[0], r.config.axes[0])
    assert snap["input_pos"] == pytest.approx(upper)
    assert r.bridge.command().targets == tuple(clamped)  # the NaN command left no trace


def test_sign_offset_and_effort_through_the_bridge() -> None:
    load = 0.05  # N·m motor side: Iq = 0.05 / (8.27/340) = 2.0556 A; link side 3 x 0.05
    cfg = make_config(joints={"front_left_beta": {"direction": -1, "zero_offset_turns": 0.25}})
    r = Rig(cfg, plant_factory=lambda s, a: PDMotorPlant(load_torque_nm=load, pos=0.25 * a))
    r.bridge.start()
    try:
        wait_until(lambda: all(s == BoardState.HOLD for s in states(r.bridge)), 3.0, "armed")
        r.command_for(0.4, TARGET)
        snap = r.board(0).snapshot(1)
        assert snap["input_pos"] == pytest.approx(0.2 * 3 / (2 * math.pi) + 0.25)  # -(-0.2)
        assert snap["iq"] == pytest.approx(2.0556, abs=1e-3)
        pos, _, eff = r.bridge.feedback()
        assert pos[1] == pytest.approx(-0.2, abs=0.01)
        assert eff[0] == pytest.approx(0.15, abs=1e-3)
        assert eff[1] == pytest.approx(-0.15, abs=1e-3)
    finally:
        r.bridge.stop()


def test_cycle_rate_with_usb_latency(record_property) -> None:
    r = Rig(make_config(cycle_rate_hz=0.0), latency_s=0.0003)  # unthrottled: what USB allows
    r.bridge.start()
    try:
        wait_until(lambda: all(s == BoardState.HOLD for s in states(r.bridge)), 3.0, "armed")
        r.command_for(0.6, TARGET)
        rates = [s.cycle_rate_hz for s in r.bridge.status()]
        io = [s.io_time_ms for s in r.bridge.status()]
        record_property("cycle_rate_hz", rates)
        print(
            f"\nunthrottled, 0.3 ms/access: rates {[f'{x:.0f}' for x in rates]} Hz, "
            f"io {[f'{x:.2f}' for x in io]} ms/cycle"
        )
        assert all(x > 10.0 for x in rates)  # sanity only: a benchmark, not a bound
        r.command_until(r.all_active, TARGET, "all active")
    finally:
        r.bridge.stop()
