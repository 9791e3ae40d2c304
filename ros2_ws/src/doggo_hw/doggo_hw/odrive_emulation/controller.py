"""The firmware's controller: fw-v0.5.4 ``Firmware/MotorControl/controller.cpp``.

:func:`controller_update` is ``Controller::update`` for what the rig can reach: the input
modes PASSTHROUGH and POS_FILTER (``update_filter_gains``: ki = 2·bw, kp = ki²/4, bw capped at
a quarter of the 8 kHz loop), the control modes TORQUE, VELOCITY and POSITION, then

    vel_des = vel_setpoint + pos_gain · (pos_setpoint − pos_estimate)      (POSITION only)
    vel_des = clamp(vel_des, ±vel_limit)                                    (enable_vel_limit)
    |vel_estimate| > vel_limit_tolerance · vel_limit  ->  ERROR_OVERSPEED   (enable_overspeed_error)
    torque  = torque_setpoint + vel_gain · (vel_des − vel_estimate) + vel_integrator_torque
    torque  = clamp(torque, ±current_lim · torque_constant)   (``Motor::max_available_torque``)
    vel_integrator_torque: ×0.99 while limited, else += vel_integrator_gain · dt · v_err,
    clamped to ±vel_integrator_limit; reset to 0 below VELOCITY control.

In TORQUE control the torque is limited by ``limitVel`` (``enable_torque_mode_vel_limit``).
Not emulated (never used by the rig, all off by default): anticogging, gain scheduling,
circular setpoints, step/dir, the other input modes (``INVALID_INPUT_MODE``), mirroring,
the spinout check.

``doggo_sim.physics.actuator_model.LinkActuator`` is the same law at the link (the sim's hot
path, no integrator); ``doggo_hw`` may not import ``doggo_sim``, so the motor-side law is here.
"""

from __future__ import annotations

from dataclasses import dataclass

from odrive import enums

from doggo_hw.odrive_emulation.firmware_config import CURRENT_MEAS_HZ, ControllerCfg

VELOCITY = enums.CONTROL_MODE_VELOCITY_CONTROL
POSITION = enums.CONTROL_MODE_POSITION_CONTROL


@dataclass
class ControllerState:
    """The controller's RAM state (``controller.hpp`` members)."""

    input_pos: float = 0.0  #: [turn]
    input_vel: float = 0.0  #: [turn/s]
    input_torque: float = 0.0  #: [N·m]
    pos_setpoint: float = 0.0
    vel_setpoint: float = 0.0
    torque_setpoint: float = 0.0
    vel_integrator_torque: float = 0.0
    torque_output: float = 0.0

    def reset(self) -> None:
        """``Controller::reset`` (called by ``Motor::arm``): pos_setpoint is left alone."""
        self.vel_setpoint = self.vel_integrator_torque = self.torque_setpoint = 0.0


def _update_input(cfg: ControllerCfg, st: ControllerState, dt: float) -> int:
    """The input stage of ``Controller::update``; returns controller error bits."""
    if cfg.input_mode == enums.INPUT_MODE_INACTIVE:
        return 0
    if cfg.input_mode == enums.INPUT_MODE_PASSTHROUGH:
        st.pos_setpoint, st.vel_setpoint = st.input_pos, st.input_vel
        st.torque_setpoint = st.input_torque
        return 0
    if cfg.input_mode == enums.INPUT_MODE_POS_FILTER:
        bw = min(cfg.input_filter_bandwidth, 0.25 * CURRENT_MEAS_HZ)  # update_filter_gains
        ki = 2.0 * bw
        kp = 0.25 * ki * ki
        accel = kp * (st.input_pos - st.pos_setpoint) + ki * (st.input_vel - st.vel_setpoint)
        st.torque_setpoint = 0.0  # accel × config.inertia, whose default is 0
        st.vel_setpoint += dt * accel
        st.pos_setpoint += dt * st.vel_setpoint
        return 0
    return enums.CONTROLLER_ERROR_INVALID_INPUT_MODE


def controller_update(
    cfg: ControllerCfg,
    st: ControllerState,
    pos_estimate: float,
    vel_estimate: float,
    torque_limit: float,
    dt: float,
) -> int:
    """One ``Controller::update`` of ``dt`` seconds; sets ``st.torque_output``.

    Returns the controller error bits it raised (0: ok; then ``torque_output`` is valid).
    """
    err = _update_input(cfg, st, dt)
    if err:
        return err
    vel_des = st.vel_setpoint
    if cfg.control_mode >= POSITION:
        vel_des += cfg.pos_gain * (st.pos_setpoint - pos_estimate)
    if cfg.enable_vel_limit:
        vel_des = min(max(vel_des, -cfg.vel_limit), cfg.vel_limit)
    if cfg.enable_overspeed_error and abs(vel_estimate) > cfg.vel_limit_tolerance * cfg.vel_limit:
        return enums.CONTROLLER_ERROR_OVERSPEED
    torque = st.torque_setpoint
    v_err = 0.0
    if cfg.control_mode >= VELOCITY:
        v_err = vel_des - vel_estimate
        torque += cfg.vel_gain * v_err + st.vel_integrator_torque
    elif cfg.enable_torque_mode_vel_limit:  # limitVel
        t_max = (cfg.vel_limit - vel_estimate) * cfg.vel_gain
        t_min = (-cfg.vel_limit - vel_estimate) * cfg.vel_gain
        torque = min(max(torque, t_min), t_max)
    limited = abs(torque) > torque_limit
    torque = min(max(torque, -torque_limit), torque_limit)
    if cfg.control_mode < VELOCITY:
        st.vel_integrator_torque = 0.0
    else:
        if limited:  # 0.99 per 8 kHz iteration
            st.vel_integrator_torque *= 0.99 ** (dt * CURRENT_MEAS_HZ)
        else:
            st.vel_integrator_torque += cfg.vel_integrator_gain * dt * v_err
        lim = cfg.vel_integrator_limit
        st.vel_integrator_torque = min(max(st.vel_integrator_torque, -lim), lim)
    st.torque_output = torque
    return 0
