"""Emulated ODrive V3.5 boards with the odrive 0.5.x object tree, for tests and sim rigs.

An :class:`EmulatedBoard` is the hardware (two axes, their state machines, watchdogs and a
plant per axis); :meth:`EmulatedBoard.handle` gives the object a ``find_any`` would return
(:class:`EmulatedODrive`) with the firmware's attribute names (``Firmware/odrive-interface.yaml``
at fw-v0.5.4): ``serial_number``, ``error``, ``vbus_voltage``, ``config.brake_resistance /
enable_brake_resistor / dc_max_negative_current / dc_bus_overvoltage_trip_level``,
``clear_errors()``, ``save_configuration()``, ``reboot()``, ``axis0/axis1`` with
``requested_state``, ``current_state``, ``error``, ``watchdog_feed()``, ``config.*``
(:class:`AxisCfg`), ``motor.error / is_calibrated / current_control.Iq_measured / config.*``
(:class:`MotorCfg`), ``encoder.pos_estimate / vel_estimate / shadow_count / error / is_ready
/ index_found / config.*`` (:class:`EncoderCfg`), ``controller.error / input_pos / input_vel
/ config.*`` (:class:`ControllerCfg`).  The code lives in :mod:`doggo_hw.odrive_emulation`
(board, fibre object tree, discovery, state machine, controller, plant).

Behaviour and its source (fw-v0.5.4 in ``odriverobotics/ODrive``; ``Firmware/MotorControl/``
unless a path is given):

- requests: ``requested_state`` is picked up by the axis thread within 1 ms, not at the write
  (``axis.cpp`` ``Axis::run_idle_loop`` polls it with ``osDelay(1)``; until then
  ``current_state`` still reads the old state and ``requested_state`` the request), then
  reads back ``AXIS_STATE_UNDEFINED``.  The task chains, ``AXIS_ERROR_INVALID_STATE`` and
  "a failed state goes to IDLE" are ``Axis::run_state_machine_loop``.
- the controller (``controller.cpp`` ``Controller::update``, run every 1 ms of emulated time
  against a :class:`MotorPlant`): input stage (PASSTHROUGH, or POS_FILTER with
  ``update_filter_gains``), position loop ``pos_gain``, ``vel_limit`` clamp, the overspeed
  check (``|vel_estimate| > vel_limit_tolerance · vel_limit``: ``CONTROLLER_ERROR_OVERSPEED``,
  then ``MOTOR_ERROR_UNKNOWN_TORQUE | UNKNOWN_CURRENT_COMMAND`` and IDLE, ``motor.cpp``
  ``Motor::update`` / ``pwm_update_cb``), velocity loop ``vel_gain`` + integrator, torque
  clamp ``current_lim · torque_constant`` (``Motor::max_available_torque``).
  ``controller.config.control_mode`` is read at every iteration, so a change in closed loop
  takes effect at once: VELOCITY_CONTROL with ``input_vel`` 0 is a pure damper
  (torque = −vel_gain · vel_estimate, no position stiffness).  Details:
  :mod:`doggo_hw.odrive_emulation.controller` and ``.motion``.
- encoder: ``pos_estimate`` = counts / ``encoder.config.cpr``; the emulated AS5047P counts
  2000 per true turn (:data:`HARDWARE_CPR`) and the motor has 11 pole pairs
  (:data:`POLE_PAIRS`), whatever is configured.
- encoder offset calibration (``AXIS_STATE_ENCODER_OFFSET_CALIBRATION``, ``encoder.cpp``
  ``Encoder::run_offset_calibration``): needs ``motor.is_calibrated``; locks the rotor for
  1 s at electrical phase ``wrap_pm_pi(-calib_scan_distance / 2)`` (the rotor snaps to the
  nearest such angle), scans ``calib_scan_distance`` forward and back at
  ``calib_scan_omega`` (rad electrical, rad/s electrical): the rotor is driven along that
  path (:meth:`MotorPlant.follow`).  The encoder response after the forward scan sets
  ``encoder.config.direction`` (more than 8 counts up: +1, down: -1, else
  ``ENCODER_ERROR_NO_RESPONSE``), then the CPR check: counts seen vs
  ``calib_scan_distance / (pole_pairs · 2π / cpr)`` (configured values) off by more than
  ``calib_range`` (relative) is ``ENCODER_ERROR_CPR_POLEPAIRS_MISMATCH``; the end sets
  ``encoder.is_ready``.  Which way the rotor turns for a rising electrical phase is the
  emulated motor's ``wiring`` (+1/-1 per axis).
- motor calibration (``AXIS_STATE_MOTOR_CALIBRATION``, ``motor.cpp`` ``Motor::run_calibration``:
  ``measure_phase_resistance`` 3000 ms + ``measure_phase_inductance`` 1250 ms) sets
  ``motor.is_calibrated``; the rotor does not move in the emulation.
  ``AXIS_STATE_FULL_CALIBRATION_SEQUENCE`` chains motor calibration, the index search if
  ``encoder.config.use_index`` (``axis.cpp`` ``run_state_machine_loop``) and the offset
  calibration.
- index search (``encoder.cpp`` ``Encoder::run_index_search``, ``axis.cpp``
  ``run_lockin_spin`` with ``default_calibration``): sets ``use_index``, spins the rotor open
  loop (20 rad/s² up to 40 rad/s electrical); the emulated encoders give no index pulse
  (Doggo's are used without index), so it ends by distance after 100 electrical turns
  (9.1 motor turns) with ``index_found`` false, and the offset calibration that follows fails
  with ``ENCODER_ERROR_INDEX_NOT_FOUND_YET`` (``Encoder::run_offset_calibration``).
- boot requests ``AXIS_STATE_STARTUP_SEQUENCE`` (``axis.hpp`` ``requested_state_``): the chain of
  the ``config.startup_*`` flags (``axis.cpp`` ``run_state_machine_loop``; homing is not
  emulated and fails with ``AXIS_ERROR_INVALID_STATE``).
- closed loop (``axis.cpp`` ``run_state_machine_loop`` / ``start_closed_loop_control``): refused
  with ``AXIS_ERROR_INVALID_STATE`` unless ``motor.is_calibrated`` and
  ``encoder.config.direction != 0``; a motor, encoder or controller error left set does not
  stop it (``motor.cpp`` ``Motor::arm`` does not look at them), an axis error disarms it at
  once (``main.cpp`` ``control_loop_cb``: ``Axis::do_checks`` returns ``check_for_errors``,
  the axis's error word only); feeds the watchdog; in position control ``input_pos`` :=
  ``pos_setpoint`` := ``pos_estimate``; ``Motor::arm`` resets the controller
  (``Controller::reset``); ``motor.direction_`` := ``encoder.config.direction``.  Without
  ``encoder.is_ready`` the encoder gives no phase (``encoder.cpp`` ``Encoder::update``), so
  the current controller fails at once with ``MOTOR_ERROR_UNKNOWN_PHASE_ESTIMATE``
  (``foc.cpp`` ``FieldOrientedController::get_alpha_beta_output``, ``motor.cpp``
  ``pwm_update_cb``) and the axis drops to IDLE.  ``Iq_measured`` = ``direction_`` ×
  torque / ``torque_constant`` (``motor.cpp`` ``Motor::update``).
- brake resistor (``motor.cpp`` ``Motor::arm``): with ``config.enable_brake_resistor`` true but
  the resistor not armed, arming fails with ``MOTOR_ERROR_BRAKE_RESISTOR_DISARMED``; it is
  armed at boot (``low_level.cpp`` ``start_adc_pwm``) and by ``clear_errors()`` (``main.cpp``
  ``ODrive::clear_errors``).
- ``encoder.config.pre_calibrated`` setter (``encoder.cpp`` ``Encoder::check_pre_calibrated``):
  reset to false unless ``is_ready`` and, for an incremental encoder, the index was found;
  ``motor.config.pre_calibrated`` sets ``is_calibrated`` (``motor.hpp``).
- ``save_configuration()`` (``main.cpp`` ``ODrive::save_configuration``): returns False while
  any motor is armed (closed loop or a calibration); otherwise stores the configuration and
  reboots before replying, so the call raises ``ObjectLostError`` (as
  ``odrive/configuration.py`` ``restore_config`` of the odrive 0.5.4 package expects) and the
  handle is dead.  Boot (``main.cpp`` / ``*::apply_config``): saved configuration, no errors,
  IDLE, ``is_calibrated = motor.config.pre_calibrated``, ``is_ready`` false even with
  ``encoder.config.pre_calibrated`` saved (``encoder.cpp`` ``Encoder::apply_config`` makes
  only hall, sin/cos and ACIM set-ups ready at boot; an incremental encoder is ready only
  after an offset calibration, or at the index, ``enc_index_cb``), the incremental count
  restarts at 0 wherever the rotor is (``Encoder::setup`` starts the timer counter afresh),
  the watchdog starts fed (``Axis::apply_config``).
- watchdog (``axis.cpp`` ``Axis::watchdog_feed`` / ``watchdog_check``, ``main.cpp``
  ``control_loop_cb``): a feed loads the timer with the ``config.watchdog_timeout`` of that
  moment (no setter: writing the timeout does not reload it); once
  ``config.enable_watchdog`` is true it is checked in every state; expiry sets
  ``AXIS_ERROR_WATCHDOG_TIMER_EXPIRED`` and disarms the motor (closed loop or a calibration
  ends, IDLE).  An axis error present also disarms the motor (``Axis::do_checks``).
- USB: every property get / set and every call costs ``latency_s``, one request / response
  round trip of fibre.  The stated figure for the real link is
  :data:`USB_FULL_SPEED_ACCESS_S` = 1 ms: the V3.5 is a full-speed USB device (12 Mbit/s,
  1 ms frames), and a request goes out and its response comes back in separate transfers
  (one user measured about 5 ms for a read plus write of one axis with libusb,
  Factor-Robotics/odrive_ros2_control issue #19); 1 ms is an assumption of that order, not
  a measurement of Doggo's Pi, so the tests of the cycle rate set their own figure.
- kept from the earlier emulator, not checked against the firmware: an injected error idles
  the axis; fibre objects are sealed (unknown attributes cannot be set, read-only ones
  raise); after :meth:`EmulatedBoard.unplug` the handle raises ``ObjectLostError`` forever;
  :meth:`EmulatedBoard.stick_link` makes every access block until
  :meth:`~EmulatedBoard.unstick_link` or an unplug, like a libfibre read that never returns
  (ODrive issue #476: libfibre 0.5.4 has no timeout).

Time is advanced lazily at every access (no threads).  The motion of each axis comes from a
plant: by default :class:`MotorPlant` (rotor inertia, load, friction) under the emulated
firmware's torque; a physics simulator can pass its own :class:`AxisPlant` per axis, which
runs its own cascade and gets a position target.
"""

from __future__ import annotations

from doggo_hw.odrive_emulation.axis_sim import AxisSim
from doggo_hw.odrive_emulation.board import (
    USB_FULL_SPEED_ACCESS_S,
    EmulatedBoard,
    ObjectLostError,
)
from doggo_hw.odrive_emulation.controller import ControllerState, controller_update
from doggo_hw.odrive_emulation.discovery import EmulatedRig
from doggo_hw.odrive_emulation.fibre import EmulatedODrive
from doggo_hw.odrive_emulation.firmware_config import (
    BOOT_S,
    HARDWARE_CPR,
    POLE_PAIRS,
    AxisCfg,
    BoardCfg,
    ControllerCfg,
    EncoderCfg,
    MotorCfg,
)
from doggo_hw.odrive_emulation.plant import CONTROL_DT_S, AxisPlant, MotorPlant

__all__ = [
    "BOOT_S",
    "CONTROL_DT_S",
    "HARDWARE_CPR",
    "POLE_PAIRS",
    "USB_FULL_SPEED_ACCESS_S",
    "AxisCfg",
    "AxisPlant",
    "AxisSim",
    "BoardCfg",
    "ControllerCfg",
    "ControllerState",
    "EmulatedBoard",
    "EmulatedODrive",
    "EmulatedRig",
    "EncoderCfg",
    "MotorCfg",
    "MotorPlant",
    "ObjectLostError",
    "controller_update",
]
