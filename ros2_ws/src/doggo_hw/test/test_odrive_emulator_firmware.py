"""The emulated ODrive runs the firmware's controller (fw-v0.5.4 controller.cpp) and its
encoder CPR check (encoder.cpp run_offset_calibration), not a generic plant."""

from __future__ import annotations

import math

import pytest
from odrive import enums

from doggo_hw.odrive_emulator import EmulatedBoard, MotorPlant
from doggo_policy import contract

CLOSED = enums.AXIS_STATE_CLOSED_LOOP_CONTROL
IDLE = enums.AXIS_STATE_IDLE
KT = contract.MOTOR_TORQUE_CONSTANT_NM_PER_A


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def armed_board(load: float = 0.0, **cfg: float) -> tuple[EmulatedBoard, FakeClock, object]:
    """A calibrated, ready board with axis0 in closed loop under ``cfg`` controller gains."""
    clock = FakeClock()
    plants = (MotorPlant(load_torque_nm=load), MotorPlant(load_torque_nm=load))
    board = EmulatedBoard("A1", clock=clock, plants=plants, encoder_ready=True)
    ax = board.handle().axis0
    for name, value in cfg.items():
        setattr(ax.controller.config, name, value)
    ax.requested_state = CLOSED
    clock.t += 0.01
    assert ax.current_state == CLOSED
    return board, clock, ax


def run_for(clock: FakeClock, ax, seconds: float, step: float = 0.004) -> list[float]:
    """Advance in access-sized steps (the emulation integrates between accesses)."""
    vels = []
    for _ in range(round(seconds / step)):
        clock.t += step
        vels.append(ax.encoder.vel_estimate)
    return vels


@pytest.mark.parametrize(("pos_gain", "vel_gain"), [(50.0, 0.08), (20.0, 0.04)])
def test_the_load_bends_the_cascade_by_its_gains(pos_gain: float, vel_gain: float) -> None:
    """Without an integrator the steady position error is load / (vel_gain · pos_gain)."""
    load = 0.05
    board, clock, ax = armed_board(
        load, pos_gain=pos_gain, vel_gain=vel_gain, vel_integrator_gain=0.0
    )
    run_for(clock, ax, 1.0)
    droop = load / (vel_gain * pos_gain)
    assert ax.encoder.pos_estimate == pytest.approx(-droop, rel=0.02)
    assert ax.motor.current_control.Iq_measured == pytest.approx(load / KT, rel=0.01)


def test_the_integrator_removes_the_droop() -> None:
    board, clock, ax = armed_board(0.05, vel_integrator_gain=0.5)
    run_for(clock, ax, 3.0)
    assert abs(ax.encoder.pos_estimate) < 1e-3


def test_vel_limit_clamps_the_velocity_setpoint() -> None:
    """A 2-turn step at vel_limit 1 turn/s: vel_des is clamped to 1 turn/s, and the P-only
    velocity loop against the plant's friction b runs at vel_gain / (vel_gain + b) of it."""
    board, clock, ax = armed_board(vel_limit=1.0, vel_gain=0.08)
    ax.controller.input_pos = 2.0
    vels = run_for(clock, ax, 1.0)
    plant = board.axes[0].plant
    b = plant.friction_per_s * plant.j_turn
    assert max(vels) == pytest.approx(0.08 / (0.08 + b), rel=0.01)


def test_current_limit_clamps_the_torque() -> None:
    board, clock, ax = armed_board(0.5)  # a load above 10 A x Kt = 0.24 N·m
    ax.motor.config.current_lim = 10.0
    run_for(clock, ax, 0.2)
    assert ax.motor.current_control.Iq_measured == pytest.approx(10.0, rel=1e-6)


def test_overspeed_is_a_controller_error_and_idles_the_axis() -> None:
    """controller.cpp: |vel_estimate| > vel_limit_tolerance · vel_limit -> ERROR_OVERSPEED;
    no torque reaches the motor (Motor::update UNKNOWN_TORQUE, FOC UNKNOWN_CURRENT_COMMAND)."""
    board, clock, ax = armed_board(vel_limit=2.0)
    board.axes[0].plant.vel = 3.0  # the leg is pushed faster than 1.2 x 2 turn/s
    clock.t += 0.002
    assert ax.current_state == IDLE
    assert ax.controller.error == enums.CONTROLLER_ERROR_OVERSPEED
    motor = enums.MOTOR_ERROR_UNKNOWN_TORQUE | enums.MOTOR_ERROR_UNKNOWN_CURRENT_COMMAND
    assert ax.motor.error == motor
    assert ax.error == 0


def test_velocity_control_at_zero_is_a_damper_without_stiffness() -> None:
    """CONTROL_MODE_VELOCITY_CONTROL, input_vel 0, written while in closed loop: the torque is
    −vel_gain · vel (controller.cpp reads control_mode every iteration); a displaced rotor
    stays where it was pushed."""
    board, clock, ax = armed_board(vel_gain=0.08)
    ax.controller.input_vel = 0.0
    ax.controller.config.control_mode = enums.CONTROL_MODE_VELOCITY_CONTROL
    plant = board.axes[0].plant
    plant.vel = 1.0  # a push
    vels = run_for(clock, ax, 0.05, step=0.001)
    rate = 0.08 / plant.j_turn + plant.friction_per_s  # [1/s]
    assert vels[19] == pytest.approx(math.exp(-rate * 0.020), abs=0.02)
    where = ax.encoder.pos_estimate
    assert where == pytest.approx((1 - math.exp(-rate * 0.05)) / rate, rel=0.05)
    run_for(clock, ax, 0.5)
    assert ax.encoder.pos_estimate == pytest.approx(where, abs=1e-3)  # no spring back
    assert ax.current_state == CLOSED


# --------------------------------------------------------------------------------------------
# encoder.cpp run_offset_calibration: the CPR / pole-pair check
# --------------------------------------------------------------------------------------------
def offset_calibration(calib_range: float, **config: int) -> EmulatedBoard:
    clock = FakeClock()
    board = EmulatedBoard("B2", clock=clock)
    ax = board.handle().axis0
    ax.encoder.config.calib_scan_distance = 4 * math.pi
    ax.encoder.config.calib_range = calib_range
    for path, value in config.items():
        section, name = path.split("__")
        setattr(getattr(ax, section).config, name, value)
    ax.requested_state = enums.AXIS_STATE_ENCODER_OFFSET_CALIBRATION
    clock.t += 3.1  # 1 s lock, 1 s each way
    return board


def test_cpr_check_passes_with_the_true_cpr_and_pole_pairs() -> None:
    board = offset_calibration(0.02)
    snap = board.snapshot(0)
    assert snap["is_ready"] and snap["encoder_error"] == 0


@pytest.mark.parametrize(
    ("config", "calib_range", "fails"),
    [
        ({"motor__pole_pairs": 7}, 0.08, True),  # 57 % off
        ({"encoder__cpr": 2400}, 0.08, True),  # 20 % off
        ({"encoder__cpr": 2048}, 0.02, True),  # 2.4 % off: the firmware default catches it
        ({"encoder__cpr": 2048}, 0.08, False),  # ... a wider range does not
    ],
)
def test_cpr_check_fails_with_cpr_polepairs_mismatch(
    config: dict[str, int], calib_range: float, fails: bool
) -> None:
    board = offset_calibration(calib_range, **config)
    snap = board.snapshot(0)
    if fails:
        assert snap["encoder_error"] == enums.ENCODER_ERROR_CPR_POLEPAIRS_MISMATCH
        assert snap["current_state"] == IDLE and not snap["is_ready"]
    else:
        assert snap["encoder_error"] == 0 and snap["is_ready"]
