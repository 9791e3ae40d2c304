"""The real ODrive bridge against emulated 0.5.x boards (no mocks)."""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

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
    expected_axis_settings,
    joint_to_motor_turns,
    parse_config,
)
from doggo_hw.odrive_emulator import (
    HARDWARE_CPR,
    EmulatedBoard,
    EmulatedRig,
    MotorPlant,
    ObjectLostError,
)
from doggo_policy import contract
from doggo_policy.actuator import ODRIVE

FAST = {
    "command_timeout_s": 0.08,
    "idle_after_s": 0.25,
    "watchdog_timeout_s": 0.3,  # generous: a shared 2-core machine stalls threads
    "cycle_rate_hz": 200.0,
    "discovery_timeout_s": 0.3,
    "reconnect_period_s": 0.05,
    "arm_timeout_s": 0.3,
    "error_check_period_s": 0.1,
    "rearm_ramp_s": 0.01,  # re-arms follow at once here; test_odrive_rearm_ramp.py ramps
}
#: The start-up calibration tests wait 3 s in the bridge's feeding loop: a longer watchdog, as
#: the emulated firmware shares this (loaded) machine's CPU with the bridge.
CALIBRATION_WATCHDOG_S = 1.0
IDLE = enums.AXIS_STATE_IDLE
CLOSED = enums.AXIS_STATE_CLOSED_LOOP_CONTROL
OFFSET_CAL = enums.AXIS_STATE_ENCODER_OFFSET_CALIBRATION
PICKUP = 0.003  #: > the emulated firmware's 1 ms pickup of requested_state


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
        """Boards calibrated earlier in this power cycle unless ``encoder_ready=False``."""
        self.config = config
        rig_kw.setdefault("encoder_ready", True)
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
        plant_factory=lambda s, a: MotorPlant(pos=start_pos),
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


def test_missing_board_others_hold_then_damped() -> None:
    cfg = make_config()
    r = Rig(cfg)
    del r.rig.boards[r.serials[2]]  # never plugged in
    r.bridge.start()
    try:
        wait_until(lambda: states(r.bridge)[0] == BoardState.HOLD, 2.0)
        r.command_for(0.1, TARGET)
        assert r.board(0).snapshot(0)["input_pos"] == pytest.approx(0.0)  # commands ignored
        wait_until(lambda: states(r.bridge)[0] == BoardState.DAMPED, 1.0)
        assert r.axis_states(0) == [CLOSED, CLOSED]
        assert r.board(0).snapshot(0)["control_mode"] == enums.CONTROL_MODE_VELOCITY_CONTROL
        assert states(r.bridge)[2] == BoardState.SEARCHING
    finally:
        r.bridge.stop()


def test_injected_axis_error_idles_board_and_is_decoded(rig: Rig) -> None:
    r = rig
    r.command_for(0.2, TARGET)
    r.board(1).inject_error(1, motor_error=enums.MOTOR_ERROR_CURRENT_LIMIT_VIOLATION)
    wait_until(lambda: states(r.bridge)[1] == BoardState.FAULT, 1.0, "fault")
    wait_until(lambda: r.axis_states(1) == [IDLE, IDLE], 0.1, "both axes idle")  # the healthy too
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
    assert r.board(0).snapshot(0)["input_pos"] == pytest.approx(others_frozen)  # ignored
    assert states(r.bridge)[0] == BoardState.DAMPED  # the others damped at once
    # clear_errors re-arms the board; then fresh commands reach everybody again
    result = r.bridge.clear_errors()
    assert result in ({r.serials[1]: "hold"}, {r.serials[1]: "active"})  # armed either way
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
    """fw-v0.5.4 axis.cpp: a feed loads the timer with the timeout of that moment (at boot: 0),
    watchdog_check runs in every state; a closed-loop request feeds it (run_state_machine_loop)
    but is refused while the error is set."""
    board = EmulatedRig(["7"], encoder_ready=True).boards["7"]
    axis = board.handle().axis0
    axis.config.watchdog_timeout = 0.05
    axis.config.enable_watchdog = True  # never fed since boot (timeout 0 then): expired at once
    time.sleep(0.01)
    assert axis.error == enums.AXIS_ERROR_WATCHDOG_TIMER_EXPIRED
    board.handle().clear_errors()  # cleared, but the still-expired watchdog trips again
    assert axis.error == enums.AXIS_ERROR_WATCHDOG_TIMER_EXPIRED
    axis.requested_state = CLOSED
    time.sleep(PICKUP)
    assert axis.current_state == IDLE  # refused while the error is set
    assert board.snapshot(0)["state_log"][-2:] == [CLOSED, IDLE]
    axis.watchdog_feed()  # feed first, then clear: the order the bridge uses
    board.handle().clear_errors()
    assert axis.error == 0
    axis.requested_state = CLOSED
    time.sleep(PICKUP)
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
    # fed every quarter of the 0.3 s timeout (a feed is a USB round trip), not every cycle
    fed = r.board(0).snapshot(0)["feeds"] - feeds
    assert 4 <= fed <= 0.5 / (0.25 * 0.3) + 1, fed
    assert r.board(0).snapshot(0)["error"] == 0
    r.board(3).latency_s = 0.4  # a stalled USB link: each access longer than the watchdog
    wait_until(lambda: r.axis_states(3) == [IDLE, IDLE], 2.0, "watchdog expiry")
    r.board(3).latency_s = 0.0
    wait_until(lambda: states(r.bridge)[3] == BoardState.FAULT, 2.0, "fault")
    assert any("AXIS_ERROR_WATCHDOG_TIMER_EXPIRED" in e for e in r.bridge.status()[3].errors)


@pytest.mark.parametrize("safe_state", ["damped", "idle"])
def test_command_timeout_hold_then_safe_state_then_rearm(safe_state: str) -> None:
    r = Rig(make_config(safe_state=safe_state))
    r.bridge.start()
    try:
        _hold_then_safe_state_then_rearm(r, safe_state)
    finally:
        r.bridge.stop()


def _hold_then_safe_state_then_rearm(r: Rig, safe_state: str) -> None:
    wait_until(lambda: all(s == BoardState.HOLD for s in states(r.bridge)), 3.0, "armed")
    r.command_until(r.all_active, TARGET, "all active")
    t_last = r.bridge.command().stamp
    wait_until(lambda: all(s == BoardState.HOLD for s in states(r.bridge)), 0.5, "hold")
    assert time.monotonic() - t_last >= 0.08
    held = r.board(2).snapshot(1)["input_pos"]
    assert held == pytest.approx(joint_to_motor_turns(TARGET[5], r.config.axes[5]))
    assert r.axis_states(2) == [CLOSED, CLOSED]
    safe = BoardState.DAMPED if safe_state == "damped" else BoardState.IDLE
    wait_until(lambda: all(s == safe for s in states(r.bridge)), 1.0, safe_state)
    assert time.monotonic() - t_last >= 0.08 + 0.25
    axis = CLOSED if safe_state == "damped" else IDLE  # damped: closed loop, velocity 0
    wait_until(lambda: all(r.axis_states(k) == [axis, axis] for k in range(4)), 0.1, "taken")
    modes = {r.board(k).snapshot(a)["control_mode"] for k in range(4) for a in (0, 1)}
    damped = {enums.CONTROL_MODE_VELOCITY_CONTROL}
    assert modes == (damped if safe_state == "damped" else {enums.CONTROL_MODE_POSITION_CONTROL})
    r.command_for(0.3, [0.0] * 8)
    r.command_until(r.all_active, [0.0] * 8, "all active")
    assert all(r.axis_states(k) == [CLOSED, CLOSED] for k in range(4))
    modes = {r.board(k).snapshot(a)["control_mode"] for k in range(4) for a in (0, 1)}
    assert modes == {enums.CONTROL_MODE_POSITION_CONTROL}
    assert r.board(0).snapshot(0)["current_lim"] == pytest.approx(r.config.current_limit_a)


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
    wait_until(lambda: states(r.bridge)[0] == BoardState.DAMPED, 1.0, "others damped")
    assert r.axis_states(0) == [CLOSED, CLOSED]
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
    r = Rig(cfg, plant_factory=lambda s, a: MotorPlant(load_torque_nm=load, pos=0.25 * a))
    r.bridge.start()
    try:
        wait_until(lambda: all(s == BoardState.HOLD for s in states(r.bridge)), 3.0, "armed")
        r.command_for(0.4, TARGET)
        snap = r.board(0).snapshot(1)
        assert snap["input_pos"] == pytest.approx(0.2 * 3 / (2 * math.pi) + 0.25)  # -(-0.2)
        assert snap["iq"] == pytest.approx(2.0556, abs=1e-3)
        pos, _, eff = r.bridge.feedback()
        # the firmware's cascade has no integrator (vel_integrator_gain 0): the load bends it
        # by load / (vel_gain · pos_gain) motor turns, against the joint's direction
        droop = load / (ODRIVE.vel_gain * ODRIVE.pos_gain) * 2 * math.pi / contract.GEAR_RATIO
        assert pos[0] == pytest.approx(TARGET[0] - droop, abs=2e-3)
        assert pos[1] == pytest.approx(-0.2 + droop, abs=2e-3)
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


# --------------------------------------------------------------------------------------------
# Rig hardening: start-up calibration, encoder direction, POS_FILTER, stuck links
# --------------------------------------------------------------------------------------------
class FakeClock:
    """A board clock the test advances by hand."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


@dataclass
class RecordingPlant(MotorPlant):
    """MotorPlant that remembers how far the rotor went from where it started."""

    start: float | None = None
    excursion: list[float] = field(default_factory=lambda: [0.0, 0.0])

    def step(self, dt, torque_nm, loaded):
        self.start = self.pos if self.start is None else self.start
        super().step(dt, torque_nm, loaded)
        d = self.pos - self.start
        self.excursion = [min(self.excursion[0], d), max(self.excursion[1], d)]


def test_emulated_offset_calibration_follows_firmware() -> None:
    """fw-v0.5.4: closed loop before the offset calibration fails with UNKNOWN_PHASE_ESTIMATE
    (foc.cpp); pre_calibrated does not stick without index (encoder.cpp check_pre_calibrated);
    the calibration locks 1 s, scans calib_scan_distance forward and back, finds the
    direction (run_offset_calibration); Iq follows it (motor.cpp); the save reboots."""
    clock = FakeClock()
    load = 0.05
    plants = (MotorPlant(load_torque_nm=load), MotorPlant(load_torque_nm=load))
    board = EmulatedBoard("1", clock=clock, wiring=(1, -1), plants=plants)
    h = board.handle()
    ax0, ax1 = h.axis0, h.axis1
    assert not ax0.encoder.is_ready
    ax0.encoder.config.pre_calibrated = True
    assert ax0.encoder.config.pre_calibrated is False
    ax0.requested_state = CLOSED
    assert (ax0.requested_state, ax0.current_state) == (CLOSED, IDLE)  # not taken yet
    clock.t += 0.002
    assert (ax0.requested_state, ax0.current_state) == (0, IDLE)
    assert ax0.motor.error == enums.MOTOR_ERROR_UNKNOWN_PHASE_ESTIMATE
    assert ax0.error == 0
    h.clear_errors()
    for ax in (ax0, ax1):
        ax.encoder.config.calib_scan_distance = 4 * math.pi  # 1 s each way at 4 pi rad/s
        ax.requested_state = enums.AXIS_STATE_ENCODER_OFFSET_CALIBRATION
    t0 = clock.t + 0.001  # taken 1 ms after the request
    clock.t = t0 + 2.0  # lock (1 s) + forward scan: 2 electrical turns = 2/11 motor turn
    positions = [ax0.encoder.pos_estimate, ax1.encoder.pos_estimate]
    assert positions == pytest.approx([2 / 11, -2 / 11], abs=1e-6)
    assert [ax0.encoder.config.direction, ax1.encoder.config.direction] == [1, -1]
    clock.t = t0 + 2.99
    assert ax0.current_state == enums.AXIS_STATE_ENCODER_OFFSET_CALIBRATION
    assert h.save_configuration() is False  # refused while a motor is armed
    clock.t = t0 + 3.01
    assert [ax0.current_state, ax1.current_state] == [IDLE, IDLE]
    assert ax0.encoder.is_ready and ax1.encoder.is_ready
    back = [ax0.encoder.pos_estimate, ax1.encoder.pos_estimate]
    assert back == pytest.approx([0, 0], abs=0.005)  # back at the lock angle (the PD lags)
    for ax in (ax0, ax1):
        ax.requested_state = CLOSED
    clock.t += 0.5
    iq = [ax0.motor.current_control.Iq_measured, ax1.motor.current_control.Iq_measured]
    kt = contract.MOTOR_TORQUE_CONSTANT_NM_PER_A
    assert iq == pytest.approx([load / kt, -load / kt], rel=1e-3)
    for ax in (ax0, ax1):
        ax.requested_state = IDLE
    clock.t += 0.01
    with pytest.raises(ObjectLostError):
        h.save_configuration()  # saves, then reboots before replying
    with pytest.raises(ObjectLostError):
        _ = ax0.current_state
    assert not board.available()
    clock.t += 1.0
    fresh = board.handle().axis1
    assert fresh.motor.is_calibrated and not fresh.encoder.is_ready
    assert fresh.encoder.config.direction == -1  # saved


def test_emulated_brake_resistor_must_be_armed() -> None:
    """motor.cpp Motor::arm: enabled but not armed -> BRAKE_RESISTOR_DISARMED;
    main.cpp ODrive::clear_errors arms it."""
    clock = FakeClock()
    board = EmulatedBoard("2", clock=clock)
    board.handle().config.enable_brake_resistor = False
    with pytest.raises(ObjectLostError):
        board.handle().save_configuration()  # boots with the resistor disabled
    clock.t += 1.0
    h = board.handle()
    h.axis0.requested_state = enums.AXIS_STATE_ENCODER_OFFSET_CALIBRATION
    clock.t += 3.1  # lock and scan: the encoder is ready
    assert h.axis0.encoder.is_ready and h.axis0.current_state == IDLE
    h.config.enable_brake_resistor = True
    h.axis0.requested_state = CLOSED
    clock.t += PICKUP
    assert h.axis0.current_state == IDLE
    assert h.axis0.motor.error == enums.MOTOR_ERROR_BRAKE_RESISTOR_DISARMED
    h.clear_errors()
    h.axis0.requested_state = CLOSED
    clock.t += PICKUP
    assert h.axis0.current_state == CLOSED


def test_emulated_reboot_loses_count_and_readiness() -> None:
    """fw-v0.5.4 encoder.cpp Encoder::apply_config: an incremental encoder is not ready at
    boot even if pre_calibrated was saved; its count restarts at 0 wherever the rotor is."""
    clock = FakeClock()
    board = EmulatedBoard("3", clock=clock, encoder_ready=True)
    board.saved["axes"][0]["encoder"].pre_calibrated = True  # cannot make it ready at boot
    h = board.handle()
    h.axis0.requested_state = CLOSED
    clock.t += PICKUP
    h.axis0.controller.input_pos = 0.2
    clock.t += 1.0
    assert h.axis0.encoder.pos_estimate == pytest.approx(0.2, abs=1e-3)
    board.reboot()
    clock.t += 1.0
    fresh = board.handle().axis0
    assert not fresh.encoder.is_ready and fresh.current_state == IDLE
    assert fresh.encoder.pos_estimate == pytest.approx(0.0, abs=1e-3)
    assert board.snapshot(0)["pos"] + board.axes[0].origin == pytest.approx(0.2, abs=1e-3)


def test_emulated_use_index_adds_index_search_and_fails_offset_calibration() -> None:
    """axis.cpp run_state_machine_loop: use_index adds ENCODER_INDEX_SEARCH to the full
    calibration; without an index pulse the lock-in spin ends by distance (axis.cpp
    default_calibration: 100 electrical turns), then encoder.cpp run_offset_calibration fails
    with ENCODER_ERROR_INDEX_NOT_FOUND_YET."""
    clock = FakeClock()
    board = EmulatedBoard("4", clock=clock, calibrated=False)
    h = board.handle()
    h.axis0.encoder.config.use_index = True
    h.axis0.requested_state = enums.AXIS_STATE_FULL_CALIBRATION_SEQUENCE
    clock.t += PICKUP + 4.3  # motor calibration (4.25 s)
    assert h.axis0.current_state == enums.AXIS_STATE_ENCODER_INDEX_SEARCH
    clock.t += 16.0  # 2 s ramp to 40 rad/s, 14.7 s at 40 rad/s
    assert h.axis0.current_state == enums.AXIS_STATE_ENCODER_INDEX_SEARCH
    clock.t += 1.0
    assert h.axis0.current_state == IDLE
    assert h.axis0.encoder.error == enums.ENCODER_ERROR_INDEX_NOT_FOUND_YET
    # it spun 100/11 turns; the firmware default cpr (8192) scales the 2000-count encoder
    spun = 100 / 11 * HARDWARE_CPR / 8192
    assert h.axis0.encoder.pos_estimate == pytest.approx(spun, rel=0.02)
    assert enums.AXIS_STATE_ENCODER_OFFSET_CALIBRATION in board.snapshot(0)["state_log"]


def test_emulated_closed_loop_checks_only_the_axis_error() -> None:
    """axis.cpp: closed loop needs motor.is_calibrated and a direction; a leftover motor error
    does not stop it (Motor::arm); an axis error disarms it (main.cpp control_loop_cb)."""
    clock = FakeClock()
    board = EmulatedBoard("5", clock=clock, encoder_ready=True)
    h = board.handle()
    board.axes[0].motor_error = enums.MOTOR_ERROR_DRV_FAULT
    board.axes[1].error = enums.AXIS_ERROR_ESTOP_REQUESTED
    h.axis0.requested_state = CLOSED
    h.axis1.requested_state = CLOSED
    clock.t += PICKUP
    assert [h.axis0.current_state, h.axis1.current_state] == [CLOSED, IDLE]


def test_emulated_boot_runs_the_startup_flags() -> None:
    """axis.hpp requested_state_ = STARTUP_SEQUENCE at boot; axis.cpp builds its chain from
    config.startup_*: a saved startup_encoder_offset_calibration scans at every boot."""
    clock = FakeClock()
    board = EmulatedBoard("6", clock=clock)
    board.saved["axes"][1]["config"].startup_encoder_offset_calibration = True
    board.reboot()
    clock.t += 0.6
    h = board.handle()
    assert h.axis1.current_state == enums.AXIS_STATE_ENCODER_OFFSET_CALIBRATION
    assert h.axis0.current_state == IDLE
    clock.t += 3.0
    assert h.axis1.encoder.is_ready and not h.axis0.encoder.is_ready


def test_power_up_runs_offset_calibration_then_arms(caplog) -> None:
    """Fault 1: boards just powered up (encoder not ready) calibrate at start, then arm."""
    plants: dict[tuple[str, int], RecordingPlant] = {}

    def factory(serial: str, axis: int) -> RecordingPlant:
        return plants.setdefault((serial, axis), RecordingPlant(pos=0.02))

    cfg = make_config(watchdog_timeout_s=CALIBRATION_WATCHDOG_S)
    wiring = {s: (1, -1) for s in cfg.boards()}
    r = Rig(cfg, encoder_ready=False, plant_factory=factory, wiring=wiring)
    caplog.set_level("INFO", logger="doggo_hw.odrive_bridge")
    r.bridge.start()
    try:
        settled = {BoardState.HOLD, BoardState.FAULT}
        wait_until(lambda: set(states(r.bridge)) <= settled, 10.0, "armed or faulted")
        assert states(r.bridge) == [BoardState.HOLD] * 4, [s.reason for s in r.bridge.status()]
        assert caplog.text.count("searching -> calibrating") == 4
        time.sleep(0.2)  # the rotors settle on the held pose
        scan_turns = 2 / 11  # 4 pi rad electrical at 11 pole pairs
        for k in range(4):
            for a in (0, 1):
                snap = r.board(k).snapshot(a)
                log = snap["state_log"]
                assert log.index(enums.AXIS_STATE_ENCODER_OFFSET_CALIBRATION) < log.index(CLOSED)
                assert snap["is_ready"] and snap["error"] == snap["motor_error"] == 0
                assert snap["calib_scan_distance"] == pytest.approx(4 * math.pi)
                assert snap["direction"] == (1, -1)[a]
                lo, hi = plants[(r.serials[k], a)].excursion
                moved = hi if a == 0 else -lo
                assert 0.8 * scan_turns < moved < 1.2 * scan_turns + 1 / 22, (k, a, lo, hi)
                assert snap["input_pos"] == pytest.approx(snap["pos"], abs=1e-3)  # no jump
        r.command_for(0.3, TARGET)
        r.command_until(r.all_active, TARGET, "all active")
        assert r.bridge.feedback()[0] == pytest.approx(TARGET, abs=0.01)
    finally:
        r.bridge.stop()


def test_failed_offset_calibration_is_a_decoded_fault() -> None:
    """Fault 1: an encoder that does not respond -> ENCODER_ERROR_NO_RESPONSE, FAULT, IDLE."""
    r = Rig(make_config(watchdog_timeout_s=CALIBRATION_WATCHDOG_S), encoder_ready=False)
    r.board(2).axes[1].encoder_connected = False
    r.bridge.start()
    try:
        wait_until(lambda: states(r.bridge)[2] == BoardState.FAULT, 10.0, "fault")
        st = r.bridge.status()[2]
        assert "offset calibration" in st.reason
        assert any("ENCODER_ERROR_NO_RESPONSE" in e for e in st.errors), st.errors
        wait_until(lambda: r.axis_states(2) == [IDLE, IDLE], 1.0, "idle")
        wait_until(lambda: states(r.bridge)[0] in (BoardState.HOLD, BoardState.DAMPED), 5.0)
    finally:
        r.bridge.stop()


def test_effort_follows_encoder_direction() -> None:
    """Fault 5: a motor wired the other way round (encoder.config.direction -1) reports Iq
    of the opposite sign; the published effort must still be the link torque."""
    load = 0.05  # N·m motor side in the encoder's frame: link side 3 x 0.05
    cfg = make_config()
    wiring = {cfg.axes[0].serial: (-1, 1)}
    r = Rig(cfg, wiring=wiring, plant_factory=lambda s, a: MotorPlant(load_torque_nm=load))
    r.bridge.start()
    try:
        wait_until(lambda: all(s == BoardState.HOLD for s in states(r.bridge)), 3.0, "armed")
        r.command_for(0.3, TARGET)
        assert r.board(0).snapshot(0)["iq"] == pytest.approx(-2.0556, abs=1e-3)
        _, _, eff = r.bridge.feedback()
        assert eff[:2] == pytest.approx([0.15, 0.15], abs=1e-3)
    finally:
        r.bridge.stop()


def test_pos_filter_mode_writes_input_filter_bandwidth() -> None:
    """Fault 11: POS_FILTER with the firmware's default bandwidth (2/s) lags by seconds."""
    r = Rig(make_config(input_mode=enums.INPUT_MODE_POS_FILTER))
    r.bridge.start()
    try:
        wait_until(lambda: all(s == BoardState.HOLD for s in states(r.bridge)), 3.0, "armed")
        snap = r.board(1).snapshot(0)
        assert snap["input_mode"] == enums.INPUT_MODE_POS_FILTER
        assert snap["input_filter_bandwidth"] == pytest.approx(ODRIVE.input_filter_bandwidth)
        r.command_for(0.3, TARGET)
        r.command_until(r.all_active, TARGET, "all active")
        assert r.bridge.feedback()[0] == pytest.approx(TARGET, abs=0.01)
    finally:
        r.bridge.stop()


def test_stuck_link_is_unhealthy_by_cycle_age(rig: Rig) -> None:
    """Fault 9: a worker stuck in a read keeps its state, but the age of its last cycle
    makes it unhealthy; the others hold; an unplug frees it and it comes back."""
    from doggo_hw.odrive_node import board_diagnostic
    from doggo_policy.ros_util import ERROR

    r = rig
    r.command_until(r.all_active, TARGET, "all active")
    r.board(2).stick_link()
    try:
        others = [0, 1, 3]
        r.command_until(
            lambda: all(states(r.bridge)[k] == BoardState.HOLD for k in others),
            TARGET,
            "the others hold",
        )
        assert not r.bridge.status()[2].healthy
        st = r.bridge.status()[2]
        assert st.state in (BoardState.ACTIVE, BoardState.HOLD)  # what the worker last knew
        assert st.last_cycle_age_s > r.config.watchdog_timeout_s
        diag = board_diagnostic(st, ["back_right"])
        assert diag.level[0] == ERROR and "stuck" in diag.message
        held = r.board(0).snapshot(0)["input_pos"]
        r.command_for(0.1, [-0.5] * 8)
        assert states(r.bridge)[0] == BoardState.HOLD
        assert r.board(0).snapshot(0)["input_pos"] == pytest.approx(held)  # commands ignored
        r.board(2).unplug()  # the blocked read now raises ObjectLostError
        wait_until(lambda: states(r.bridge)[2] == BoardState.SEARCHING, 1.0, "lost")
    finally:
        r.board(2).unstick_link()
    r.board(2).replug()
    wait_until(lambda: r.bridge.status()[2].healthy, 3.0, "back")
    r.command_for(0.3, TARGET)
    r.command_until(r.all_active, TARGET, "all active")


# --------------------------------------------------------------------------------------------
# Rig safety, round 2 (issue 31)
# --------------------------------------------------------------------------------------------
def test_reboot_mid_run_is_a_zero_lost_fault_not_a_calibration() -> None:
    """Item 1: a board that reboots after arming restarts its count at 0 wherever the legs
    are (encoder.cpp apply_config); the bridge must not run the offset scan under the
    standing robot nor arm with that zero: FAULT until the node restarts."""
    held = [0.4] * contract.NUM_JOINTS
    r = Rig(make_config(watchdog_timeout_s=CALIBRATION_WATCHDOG_S))
    r.bridge.start()
    try:
        wait_until(lambda: all(s == BoardState.HOLD for s in states(r.bridge)), 3.0, "armed")
        r.command_until(r.all_active, held, "all active")
        r.command_for(0.3, held)
        assert r.bridge.feedback()[0] == pytest.approx(held, abs=0.01)
        board = r.board(1)
        logged = [len(board.snapshot(a)["state_log"]) for a in (0, 1)]
        board.reboot()
        r.command_for(0.2, held)
        wait_until(lambda: board.available(), 2.0, "rebooted")
        r.command_for(1.5, held)  # time to rediscover, and for a scan to start if it would
        st = r.bridge.status()[1]
        assert st.state == BoardState.FAULT, (st.state, st.reason)
        assert "joint zero lost: re-home the robot" in st.reason
        for a in (0, 1):
            snap = board.snapshot(a)
            assert snap["current_state"] == IDLE
            assert OFFSET_CAL not in snap["state_log"][logged[a] :]
        pos = r.bridge.feedback()[0]
        assert all(math.isnan(p) for p in pos[2:4]), pos  # no joint angle from a lost zero
        assert r.bridge.clear_errors()[r.serials[1]] == "fault"  # a person must re-home
        assert "joint zero lost" in r.bridge.status()[1].reason
        assert OFFSET_CAL not in board.snapshot(0)["state_log"][logged[0] :]
        wait_until(lambda: states(r.bridge)[0] == BoardState.DAMPED, 3.0, "the others damped")
        assert r.axis_states(0) == [CLOSED, CLOSED]
    finally:
        r.bridge.stop()


def test_clear_after_a_fault_at_connect_runs_the_skipped_start_up() -> None:
    """Item 2: errors at connect stop the start-up before configure / calibrate / directions;
    clear_errors must run them: a just-powered board calibrates, then arms; a ready board
    wired the other way arms with direction -1 and its watchdog on."""
    load = 0.05  # N·m motor side, encoder frame: the published effort is 3 x 0.05 N·m
    cfg = make_config(watchdog_timeout_s=CALIBRATION_WATCHDOG_S)
    wiring = {cfg.axes[0].serial: (-1, -1)}
    plant = lambda s, a: MotorPlant(load_torque_nm=load)  # noqa: E731
    r = Rig(cfg, wiring=wiring, plant_factory=plant)
    r.board(1).axes[0].is_ready = False  # board 1 was just powered up
    for k in (0, 1):
        r.board(k).inject_error(1, motor_error=enums.MOTOR_ERROR_DRV_FAULT)
    r.bridge.start()
    try:
        wait_until(lambda: states(r.bridge)[:2] == [BoardState.FAULT] * 2, 3.0, "faults")
        assert "errors present at connect" in r.bridge.status()[0].reason
        r.bridge.clear_errors(timeout_s=0.1)
        done = {BoardState.HOLD, BoardState.DAMPED, BoardState.FAULT}
        wait_until(lambda: set(states(r.bridge)[:2]) <= done, 8.0, "armed or faulted")
        reasons = [s.reason for s in r.bridge.status()]
        assert BoardState.FAULT not in states(r.bridge), reasons
        assert OFFSET_CAL in r.board(1).snapshot(0)["state_log"]
        r.command_until(r.all_active, TARGET, "all active")
        for k in (0, 1):
            for a in (0, 1):
                snap = r.board(k).snapshot(a)
                assert snap["enable_watchdog"] and snap["current_lim"] == cfg.current_limit_a
        r.command_for(0.3, TARGET)
        _, _, eff = r.bridge.feedback()
        assert eff[:2] == pytest.approx([0.15, 0.15], abs=1e-3)
    finally:
        r.bridge.stop()


@pytest.mark.parametrize(
    ("path", "value"),
    [
        ("controller.config.pos_gain", 20.0),  # the firmware default (controller.hpp)
        ("motor.config.pole_pairs", 7),
        ("encoder.config.use_index", True),
    ],
)
def test_settings_differing_from_the_project_are_a_named_fault(path: str, value: object) -> None:
    """Item 4: the gains and constants are read back at connect; a board left with another
    value faults, naming the setting, the board's value and the expected one."""
    r = Rig(make_config())
    board = r.board(3)
    *parents, leaf = path.split(".")
    section = getattr(board.axes[1], parents[0])
    setattr(section, leaf, value)
    expected = expected_axis_settings()[path]
    r.bridge.start()
    try:
        wait_until(lambda: states(r.bridge)[3] == BoardState.FAULT, 3.0, "fault")
        reason = r.bridge.status()[3].reason
        assert f"axis1.{path} = {value!r} on the board, expected {expected!r}" in reason, reason
        assert "axis0" not in reason
        assert r.axis_states(3) == [IDLE, IDLE]
        assert CLOSED not in board.snapshot(1)["state_log"]
    finally:
        r.bridge.stop()
