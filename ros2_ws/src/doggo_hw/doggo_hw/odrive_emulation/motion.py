"""Advancing one axis in time: the firmware's control loop driving its plant.

With a :class:`~.plant.MotorPlant` every :data:`~.plant.CONTROL_DT_S` runs what
``main.cpp`` ``ODrive::control_loop_cb`` runs for the axis: the encoder estimate, then in
closed loop ``Controller::update`` (:func:`~.controller.controller_update`) and the motor's
torque (``Motor::update``: ``direction × torque_output``, which in the encoder's frame is
``torque_output × direction × wiring``), in the open-loop states the field's drag
(:meth:`~.plant.MotorPlant.follow`).  ``Iq_measured`` = direction × torque_output /
torque_constant.  A controller error ends closed loop: ``ERROR_OVERSPEED`` (or another)
leaves ``torque_output`` unset, so ``Motor::update`` sets ``MOTOR_ERROR_UNKNOWN_TORQUE`` and
no current command reaches the FOC, which disarms with
``MOTOR_ERROR_UNKNOWN_CURRENT_COMMAND`` (``foc.cpp`` ``get_alpha_beta_output``,
``motor.cpp`` ``pwm_update_cb``); the axis drops to IDLE.

The physical torque is the commanded one scaled by the true torque constant
(``contract.MOTOR_TORQUE_CONSTANT_NM_PER_A``) over the configured one.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from odrive import enums

from doggo_hw.odrive_emulation.axis_sim import AxisSim
from doggo_hw.odrive_emulation.controller import POSITION, _update_input, controller_update
from doggo_hw.odrive_emulation.firmware_config import CLOSED
from doggo_hw.odrive_emulation.plant import CONTROL_DT_S, SETTLE_S, MotorPlant
from doggo_policy import contract

#: What a controller error adds to the motor's error word (see the module docstring).
CONTROLLER_FAILED_MOTOR_ERRORS = (
    enums.MOTOR_ERROR_UNKNOWN_TORQUE | enums.MOTOR_ERROR_UNKNOWN_CURRENT_COMMAND
)


def _kt_ratio(ax: AxisSim) -> float:
    """True torque per commanded torque."""
    return contract.MOTOR_TORQUE_CONSTANT_NM_PER_A / ax.motor.torque_constant


def _read_encoder(ax: AxisSim, plant_pos: float, plant_vel: float) -> None:
    if ax.encoder_connected:
        k = ax.estimate_per_turn
        ax.pos, ax.vel = (plant_pos - ax.origin) * k, plant_vel * k


def _settle(ax: AxisSim, p: MotorPlant, t_from: float, prefix: float) -> None:
    """A long gap: the input filter runs over its first part, the rotor is at rest at the
    target it had settled on (open-loop field angle or position setpoint)."""
    p.vel = 0.0
    closed = ax.current_state == CLOSED
    if closed:
        n = min(max(1, math.ceil(prefix / CONTROL_DT_S)), 5000)
        for _ in range(n):
            _update_input(ax.controller, ax.ctrl, prefix / n)
    k = ax.estimate_per_turn
    if ax.scan is not None:
        p.pos = ax.scan.target(t_from) + ax.origin
    elif closed and ax.controller.control_mode >= POSITION:
        p.pos = ax.ctrl.pos_setpoint / k + ax.origin


def _closed_loop_torque(ax: AxisSim, dt: float, fail: Callable[[AxisSim], None]) -> float:
    """One controller step; the torque in the encoder's frame [N·m] (0 after a failure)."""
    lim = ax.motor.current_lim * ax.motor.torque_constant  # Motor::max_available_torque
    err = controller_update(ax.controller, ax.ctrl, ax.pos, ax.vel, lim, dt)
    if err:
        ax.controller_error |= err
        ax.motor_error |= CONTROLLER_FAILED_MOTOR_ERRORS
        ax.iq = 0.0
        fail(ax)
        return 0.0
    ax.iq = ax.motor_direction * ax.ctrl.torque_output / ax.motor.torque_constant
    return ax.ctrl.torque_output * ax.motor_direction * ax.wiring * _kt_ratio(ax)


def move_motor(ax: AxisSim, p: MotorPlant, t: float, fail: Callable[[AxisSim], None]) -> None:
    """Advance a :class:`MotorPlant` axis to ``t`` in control steps."""
    t0 = ax.t if ax.t is not None else t
    gap = t - t0
    if gap > SETTLE_S:
        _settle(ax, p, t - SETTLE_S, gap - SETTLE_S)
        t0, gap = t - SETTLE_S, SETTLE_S
        _read_encoder(ax, p.pos, p.vel)
    n = math.ceil(gap / CONTROL_DT_S)
    dt = gap / n if n else 0.0
    for i in range(n):
        ti = t0 + i * dt  # the step's start: the torque is computed from the state there
        if ax.scan is not None:
            lim = ax.motor.calibration_current if ax.scan.current_a is None else ax.scan.current_a
            target = ax.scan.target(ti) + ax.origin  # true rotor turns
            limit = lim * contract.MOTOR_TORQUE_CONSTANT_NM_PER_A
            p.step(dt, p.follow(target, ax.scan.target_vel(ti), limit), True)
        elif ax.current_state == CLOSED:
            torque = _closed_loop_torque(ax, dt, fail)
            p.step(dt, torque, ax.current_state == CLOSED)
        else:
            p.step(dt, 0.0, False)
        _read_encoder(ax, p.pos, p.vel)
    if ax.current_state != CLOSED:
        ax.iq = 0.0


def move_target(ax: AxisSim, t: float, fail: Callable[[AxisSim], None]) -> None:
    """Advance an :class:`~.plant.AxisPlant` axis (a simulator with its own cascade) to ``t``."""
    closed = ax.current_state == CLOSED
    k = ax.estimate_per_turn
    lim = ax.motor.current_lim
    if ax.scan is not None:
        scan_a = ax.scan.current_a
        lim = ax.motor.calibration_current if scan_a is None else scan_a
        armed, target = True, ax.scan.target(t)
    elif closed:
        gap = t - ax.t if ax.t is not None else 0.0
        n = min(math.ceil(gap / CONTROL_DT_S), 5000)
        for _ in range(n):
            _update_input(ax.controller, ax.ctrl, gap / n)
        position = ax.controller.control_mode >= POSITION
        armed, target = True, (ax.ctrl.pos_setpoint if position else ax.pos) / k
    else:
        armed, target = False, ax.ctrl.input_pos / k
    pos, vel, iq = ax.plant.advance(t, armed, target + ax.origin, lim)  # type: ignore[union-attr]  # an AxisPlant here
    _read_encoder(ax, pos, vel)
    ax.iq = ax.motor_direction * iq if closed else 0.0
    cfg = ax.controller
    if (
        closed
        and cfg.enable_overspeed_error
        and abs(ax.vel) > cfg.vel_limit_tolerance * cfg.vel_limit
    ):
        ax.controller_error |= enums.CONTROLLER_ERROR_OVERSPEED
        ax.motor_error |= CONTROLLER_FAILED_MOTOR_ERRORS
        fail(ax)


def move(ax: AxisSim, t: float, fail: Callable[[AxisSim], None]) -> None:
    """Advance one axis to ``t`` (``fail`` ends its state: the board's ``_fail``)."""
    if isinstance(ax.plant, MotorPlant):
        move_motor(ax, ax.plant, t, fail)
    else:
        move_target(ax, t, fail)
    ax.t = t
