"""Configuration sections of an emulated board and the firmware constants they rely on.

Defaults are the firmware's (fw-v0.5.4 ``Firmware/MotorControl/*.hpp`` ``Config_t``); the
emulated hardware is Doggo's: T-motor MN5212 (11 pole pairs) with an AS5047P in ABI mode at
2000 counts per turn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import odrive
from odrive import enums

#: The exception a dead fibre object raises on access (``fibre.libfibre.ObjectLostError``).
ObjectLostError: type[Exception] = odrive.fibre.ObjectLostError

#: The emulated motor's pole pairs (T-motor MN5212).
POLE_PAIRS = 11
#: The emulated encoder's true counts per motor turn (AS5047P ABI set to 2000 steps).
HARDWARE_CPR = 2000
#: ``axis.cpp`` ``run_idle_loop``: requested_state is polled every ``osDelay(1)``.
STATE_PICKUP_S = 0.001
#: ``encoder.cpp`` ``run_offset_calibration``: ``start_lock_duration``.
OFFSET_LOCK_S = 1.0
#: ``motor.cpp``: 3000 + 1250 iterations of ``osDelay(1)``.
MOTOR_CALIBRATION_S = 3.0 + 1.25
#: USB re-enumeration after a reboot (not from the firmware: a plausible figure).
BOOT_S = 0.5
#: The firmware's control period (``current_meas_period``, 8 kHz on a V3.5: ``board.h``).
CURRENT_MEAS_HZ = 8000.0

IDLE = enums.AXIS_STATE_IDLE
CLOSED = enums.AXIS_STATE_CLOSED_LOOP_CONTROL
OFFSET_CAL = enums.AXIS_STATE_ENCODER_OFFSET_CALIBRATION
MOTOR_CAL = enums.AXIS_STATE_MOTOR_CALIBRATION
FULL_CAL = enums.AXIS_STATE_FULL_CALIBRATION_SEQUENCE
STARTUP = enums.AXIS_STATE_STARTUP_SEQUENCE
INDEX_SEARCH = enums.AXIS_STATE_ENCODER_INDEX_SEARCH
HOMING = enums.AXIS_STATE_HOMING
ARMED_STATES = (CLOSED, OFFSET_CAL, MOTOR_CAL, INDEX_SEARCH)
#: ``axis.cpp`` ``Axis::default_calibration``: the lock-in spin of the index search
#: (10 A, 20 rad/s^2 up to 40 rad/s electrical, ends after 100 electrical turns).
LOCKIN_CURRENT_A = 10.0
LOCKIN_ACCEL = 20.0
LOCKIN_VEL = 40.0
LOCKIN_DISTANCE = 100.0 * 2.0 * math.pi
WATCHDOG_ERROR = enums.AXIS_ERROR_WATCHDOG_TIMER_EXPIRED


@dataclass
class MotorCfg:
    """``motor.config`` (``motor.hpp`` ``Motor::Config_t`` defaults)."""

    pre_calibrated: bool = False
    pole_pairs: int = 7
    calibration_current: float = 10.0
    torque_constant: float = 0.04
    current_lim: float = 10.0
    motor_type: int = 0


@dataclass
class EncoderCfg:
    """``encoder.config`` (``encoder.hpp`` ``Encoder::Config_t`` defaults)."""

    mode: int = 0
    use_index: bool = False
    pre_calibrated: bool = False
    cpr: int = 8192
    direction: int = 0
    bandwidth: float = 1000.0
    calib_range: float = 0.02
    calib_scan_distance: float = 16.0 * math.pi
    calib_scan_omega: float = 4.0 * math.pi


@dataclass
class ControllerCfg:
    """``controller.config`` (``controller.hpp`` ``Controller::Config_t`` defaults)."""

    control_mode: int = enums.CONTROL_MODE_POSITION_CONTROL
    input_mode: int = enums.INPUT_MODE_PASSTHROUGH
    pos_gain: float = 20.0
    vel_gain: float = 1.0 / 6.0
    vel_integrator_gain: float = 2.0 / 6.0
    vel_integrator_limit: float = math.inf
    vel_limit: float = 2.0
    vel_limit_tolerance: float = 1.2
    enable_vel_limit: bool = True
    enable_overspeed_error: bool = True
    enable_torque_mode_vel_limit: bool = True
    input_filter_bandwidth: float = 2.0


@dataclass
class AxisCfg:
    """``axis.config`` (``axis.hpp`` ``Axis::Config_t`` defaults)."""

    enable_watchdog: bool = False
    watchdog_timeout: float = 0.0
    startup_motor_calibration: bool = False
    startup_encoder_index_search: bool = False
    startup_encoder_offset_calibration: bool = False
    startup_closed_loop_control: bool = False
    startup_homing: bool = False
    enable_step_dir: bool = False
    step_dir_always_on: bool = False
    enable_sensorless_mode: bool = False


@dataclass
class BoardCfg:
    """``config`` of the board (``odrive_main.h``; 0.47 Ω: ``board.h`` for a 24 V V3.5)."""

    brake_resistance: float = 0.47
    enable_brake_resistor: bool = False
    dc_max_negative_current: float = -0.01
    #: ``odrive_main.h``: 1.07 × HW_VERSION_VOLTAGE, 25.68 V on a 24 V board.
    dc_bus_overvoltage_trip_level: float = 1.07 * 24.0


SECTIONS = ("motor", "encoder", "controller", "config")
SECTION_TYPES = (MotorCfg, EncoderCfg, ControllerCfg)
