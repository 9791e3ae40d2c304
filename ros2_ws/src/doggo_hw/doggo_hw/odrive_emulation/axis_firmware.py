"""One axis's state machine: fw-v0.5.4 ``axis.cpp``, ``encoder.cpp``, ``motor.cpp``.

The board (:class:`~.board.EmulatedBoard`) owns the axes and calls :meth:`AxisFirmware.run`
at every access; see ``doggo_hw.odrive_emulator`` for the behaviour list and its sources.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol, cast

from odrive import enums

from doggo_hw.odrive_emulation import motion
from doggo_hw.odrive_emulation.axis_sim import AxisSim, Scan, Spin, wrap_pm_pi
from doggo_hw.odrive_emulation.controller import POSITION
from doggo_hw.odrive_emulation.firmware_config import (
    ARMED_STATES,
    CLOSED,
    FULL_CAL,
    IDLE,
    INDEX_SEARCH,
    LOCKIN_ACCEL,
    LOCKIN_DISTANCE,
    LOCKIN_VEL,
    MOTOR_CAL,
    MOTOR_CALIBRATION_S,
    OFFSET_CAL,
    OFFSET_LOCK_S,
    STARTUP,
    STATE_PICKUP_S,
    WATCHDOG_ERROR,
    BoardCfg,
)


class BrakeHost(Protocol):
    """What an axis needs of its board: the brake resistor's configuration and state."""

    config: BoardCfg
    brake_armed: bool


def set_state(ax: AxisSim, state: int) -> None:
    """``current_state`` with a log of every change (the tests read it)."""
    if ax.current_state != state:
        ax.current_state = state
        ax.state_log.append(state)


def task_chain(ax: AxisSim, req: int) -> list[int]:
    """``axis.cpp`` ``run_state_machine_loop``: the states a request runs, in order.

    STARTUP_SEQUENCE (requested at boot, ``axis.hpp`` ``requested_state_``) runs the
    ``config.startup_*`` states; FULL_CALIBRATION_SEQUENCE adds the index search when
    ``encoder.config.use_index`` is set (the hall polarity step is not emulated).
    """
    cfg, use_index = ax.config, ax.encoder.use_index
    if req == STARTUP:
        steps = (
            (cfg.startup_motor_calibration, MOTOR_CAL),
            (cfg.startup_encoder_index_search and use_index, INDEX_SEARCH),
            (cfg.startup_encoder_offset_calibration, OFFSET_CAL),
            (cfg.startup_homing, enums.AXIS_STATE_HOMING),
            (cfg.startup_closed_loop_control, CLOSED),
        )
        return [state for on, state in steps if on] + [IDLE]
    if req == FULL_CAL:
        return [MOTOR_CAL, *([INDEX_SEARCH] if use_index else []), OFFSET_CAL, IDLE]
    return [req, IDLE]


class AxisFirmware:
    """The state machine of the axes of one board (board-level inputs: the brake resistor)."""

    def __init__(self, board: BrakeHost) -> None:
        self.board = board

    # ------------------------------------------------------------------ time
    def run(self, ax: AxisSim, now: float) -> None:
        """Run the due events of an axis, moving it between them, up to ``now``."""
        t, event = self._next_event(ax, now)
        while event is not None:
            t = max(t, ax.t if ax.t is not None else t)
            motion.move(ax, t, self.fail)
            event(ax, t)
            t, event = self._next_event(ax, now)
        motion.move(ax, now, self.fail)

    def _next_event(self, ax: AxisSim, now: float) -> tuple[float, Callable | None]:
        """The earliest due event of an axis: watchdog expiry, request pickup, state timer."""
        best_t, best = now, None
        if ax.config.enable_watchdog and not ax.error & WATCHDOG_ERROR and ax.wd_deadline <= best_t:
            best_t, best = ax.wd_deadline, self._watchdog_expired
        if ax.request is not None and ax.request_t + STATE_PICKUP_S <= best_t:
            best_t, best = ax.request_t + STATE_PICKUP_S, self._pickup
        if ax.state_end is not None and ax.state_end <= best_t:
            best_t, best = ax.state_end, self._state_timer
        return best_t, best

    # ------------------------------------------------------------------ transitions
    def _watchdog_expired(self, ax: AxisSim, t: float) -> None:
        ax.error |= WATCHDOG_ERROR
        if ax.current_state in ARMED_STATES:
            self.fail(ax)

    def _pickup(self, ax: AxisSim, t: float) -> None:
        """``axis.cpp`` ``run_state_machine_loop``: load the task chain of the request."""
        req, ax.request = ax.request, None
        ax.error &= ~enums.AXIS_ERROR_INVALID_STATE
        ax.chain = task_chain(ax, cast(int, req))
        self.enter(ax, t)

    def fail(self, ax: AxisSim, invalid: bool = False) -> None:
        """A state failed: the chain is dropped and the axis goes IDLE."""
        if invalid:
            ax.error |= enums.AXIS_ERROR_INVALID_STATE
        ax.chain, ax.scan, ax.state_end = [], None, None
        set_state(ax, IDLE)

    def _done(self, ax: AxisSim, t: float) -> None:
        """A state succeeded: on to the next of the chain."""
        ax.scan, ax.state_end = None, None
        ax.chain = ax.chain[1:]
        self.enter(ax, t)

    def enter(self, ax: AxisSim, t: float) -> None:
        """Start the first state of the axis's chain."""
        state = ax.chain[0] if ax.chain else IDLE
        ax.state_end = None
        if state != IDLE and state not in ARMED_STATES:
            self.fail(ax, invalid=True)  # not emulated (homing, ...)
            return
        set_state(ax, state)
        if state == IDLE:
            ax.chain = []
        elif state == CLOSED:
            self._enter_closed_loop(ax, t)
        elif not ax.is_calibrated and state in (OFFSET_CAL, INDEX_SEARCH):
            self.fail(ax, invalid=True)
        elif not self._arm_motor(ax):
            self.fail(ax)
        elif state == MOTOR_CAL:
            ax.state_end = t + MOTOR_CALIBRATION_S
        elif state == INDEX_SEARCH:
            self._start_index_search(ax, t)
        else:
            self._start_scan(ax, t)

    def _arm_motor(self, ax: AxisSim) -> bool:
        """``motor.cpp`` ``Motor::arm`` (brake resistor, ``Controller::reset``) and the disarm
        of ``control_loop_cb`` on an axis error."""
        if self.board.config.enable_brake_resistor and not self.board.brake_armed:
            ax.motor_error |= enums.MOTOR_ERROR_BRAKE_RESISTOR_DISARMED
            return False
        ax.ctrl.reset()
        return ax.error == 0

    def _enter_closed_loop(self, ax: AxisSim, t: float) -> None:
        """``axis.cpp`` ``start_closed_loop_control``: refused (INVALID_STATE) only without
        ``motor.is_calibrated`` or with ``encoder.config.direction`` 0; a motor, encoder or
        controller error left from before does not stop it (``Motor::arm`` does not look at
        them); an axis error disarms it at once (``main.cpp`` ``control_loop_cb``:
        ``Axis::do_checks`` is ``check_for_errors``, the axis's own error word only).  In
        position control the setpoint starts at the measured position."""
        if not ax.is_calibrated or ax.encoder.direction == 0:
            self.fail(ax, invalid=True)
            return
        ax.wd_deadline = t + ax.config.watchdog_timeout
        if ax.controller.control_mode >= POSITION:
            ax.ctrl.input_pos = ax.ctrl.pos_setpoint = ax.pos
        ax.ctrl.vel_integrator_torque = 0.0
        ax.motor_direction = ax.encoder.direction
        if not self._arm_motor(ax):
            self.fail(ax)
        elif not ax.is_ready:
            ax.motor_error |= enums.MOTOR_ERROR_UNKNOWN_PHASE_ESTIMATE
            self.fail(ax)

    # ------------------------------------------------------------------ calibrations
    def _start_index_search(self, ax: AxisSim, t: float) -> None:
        """``encoder.cpp`` ``Encoder::run_index_search``: sets ``use_index``, clears
        ``index_found`` and spins the rotor open loop (``Axis::default_calibration``); with no
        index pulse it ends, successfully, after the lock-in's finish distance."""
        ax.encoder.use_index = True
        ax.index_found = False
        sign = ax.wiring * ax.rotor_turns_per_elec_rad()
        p0 = ax.pos / ax.estimate_per_turn
        ax.scan = Spin(t0=t, p0=p0, accel=sign * LOCKIN_ACCEL, vel=sign * LOCKIN_VEL)
        ramp = LOCKIN_VEL / LOCKIN_ACCEL
        ax.state_end = t + ramp + (LOCKIN_DISTANCE - 0.5 * LOCKIN_VEL * ramp) / LOCKIN_VEL

    def _start_scan(self, ax: AxisSim, t: float) -> None:
        """``Encoder::run_offset_calibration``: lock at ``wrap_pm_pi(-scan / 2)``."""
        enc = ax.encoder
        if enc.use_index and not ax.index_found:
            ax.encoder_error |= enums.ENCODER_ERROR_INDEX_NOT_FOUND_YET
            self.fail(ax)
            return
        per_rad = ax.rotor_turns_per_elec_rad()
        rotor = ax.pos / ax.estimate_per_turn  # true turns since boot
        theta0 = wrap_pm_pi(-enc.calib_scan_distance / 2.0)
        angle = ax.wiring * 2.0 * math.pi * ax.hw_pole_pairs * rotor + ax.rotor_phase_rad
        p_lock = rotor + ax.wiring * wrap_pm_pi(theta0 - angle) * per_rad
        omega = enc.calib_scan_omega
        duration = enc.calib_scan_distance / omega if omega > 0.0 else math.inf
        ax.scan = Scan(t0=t, p_lock=p_lock, speed=ax.wiring * omega * per_rad, duration=duration)
        ax.state_end = t + OFFSET_LOCK_S

    def _state_timer(self, ax: AxisSim, t: float) -> None:
        if ax.current_state == MOTOR_CAL:
            ax.is_calibrated = True  # motor.cpp Motor::run_calibration
            self._done(ax, t)
            return
        if ax.current_state == INDEX_SEARCH:  # finish_on_distance; the index never came
            self._done(ax, t)
            return
        scan = cast(Scan, ax.scan)  # the offset scan: the other timed states returned above
        scan.phase += 1
        if scan.phase == 1:  # end of the lock: scan forward
            scan.init_count = ax.count
            ax.state_end = t + scan.duration
        elif scan.phase == 2:  # end of the forward scan: direction, then the CPR check
            if self._check_forward_scan(ax, scan):
                ax.state_end = t + scan.duration
            else:
                self.fail(ax)
        else:
            ax.is_ready = True
            self._done(ax, t)

    @staticmethod
    def _check_forward_scan(ax: AxisSim, scan: Scan) -> bool:
        """``Encoder::run_offset_calibration`` after the forward scan: the response sets the
        direction (more than 8 counts), then the CPR / pole-pair check: the counts seen must
        be within ``calib_range`` (relative) of ``calib_scan_distance / (pole_pairs · 2π /
        cpr)``, with the configured ``motor.config.pole_pairs`` and ``encoder.config.cpr``."""
        count = ax.count
        if abs(count - scan.init_count) <= 8:
            ax.encoder_error |= enums.ENCODER_ERROR_NO_RESPONSE
            return False
        ax.encoder.direction = 1 if count > scan.init_count else -1
        elec_rad_per_enc = ax.motor.pole_pairs * 2.0 * math.pi / ax.encoder.cpr
        expected = ax.encoder.calib_scan_distance / elec_rad_per_enc
        response = abs(count - scan.init_count)
        if abs(response - expected) / expected > ax.encoder.calib_range:
            ax.encoder_error |= enums.ENCODER_ERROR_CPR_POLEPAIRS_MISMATCH
            return False
        return True
