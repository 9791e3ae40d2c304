"""Start-up of one board (steps 1-5 of ``odrive_bridge``'s docstring), a mixin of the worker."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Mapping, Sequence
from typing import Any

from odrive import enums

from doggo_hw.odrive_board_state import (
    ZERO_LOST,
    BoardHost,
    BoardState,
    clamp_joint,
    offset_calibration_s,
    taken,
)
from doggo_hw.odrive_config import (
    AxisConfig,
    ODriveConfig,
    expected_axis_settings,
    joint_to_motor_turns,
    motor_turns_to_joint,
    setting_matches,
)
from doggo_hw.odrive_errors import only_watchdog_errors, read_error_report
from doggo_policy.actuator import ODRIVE


class StartupSteps:
    """Discovery hand-over, settings, read-back, calibration, directions, arming."""

    # Provided by the worker (odrive_worker.BoardWorker).
    bridge: BoardHost
    cfg: ODriveConfig
    serial: str
    axes: tuple[AxisConfig, ...]
    index: list[int]
    log: logging.Logger
    odrv: Any
    _enc_dir: list[int]
    _armed_once: bool
    _zero_lost: bool
    _ramp_pending: bool
    _hold: list[float]
    _hold_since: float
    _written: list[float | None]

    def _set_state(self, state: BoardState, reason: str = "") -> None:
        raise NotImplementedError

    def _fault(self, odrv: Any, report: Mapping[str, int], why: str) -> None:
        raise NotImplementedError

    def _feed(self, odrv: Any) -> None:
        raise NotImplementedError

    # ------------------------------------------------------------------ steps
    def _startup(self, odrv: Any) -> None:
        """Step 1: errors left from before; then :meth:`_bring_up`."""
        report = read_error_report(odrv)
        self.odrv = odrv
        self.log.info(f"ODrive {self.serial} found")
        if self._zero_lost:
            self._fault(odrv, report, ZERO_LOST)
            return
        if report and not only_watchdog_errors(report):
            self._fault(odrv, report, "errors present at connect")
            return
        if report:  # an expired watchdog re-trips at once unless fed before the clear
            self._feed(odrv)
            odrv.clear_errors()
        self._bring_up(odrv)

    def _bring_up(self, odrv: Any) -> bool:
        """Steps 2-5: at connect and after every clear_errors, so a board that faulted at
        connect gets every step it skipped."""
        for axis in self._axes(odrv):
            self._configure(axis)
        steps = (self._check_settings, self._calibrate, self._read_directions, self._arm)
        return all(step(odrv) for step in steps)

    def _check_settings(self, odrv: Any) -> bool:
        """Read back what the project expects of every axis (step 2b); a mismatch is a FAULT."""
        wrong = []
        expected = expected_axis_settings()
        for ax_cfg, axis in zip(self.axes, self._axes(odrv), strict=True):
            for path, want in expected.items():
                obj = axis
                for part in path.split("."):
                    obj = getattr(obj, part)
                if not setting_matches(obj, want):
                    wrong.append(
                        f"axis{ax_cfg.axis}.{path} = {obj!r} on the board, expected {want!r}"
                    )
        if not wrong:
            return True
        why = "settings differ from doggo_policy.actuator.ODRIVE / odrive_config (run odrive_setup --apply): "
        self._fault(odrv, read_error_report(odrv), why + "; ".join(wrong))
        return False

    def _axes(self, odrv: Any) -> list[Any]:
        return [getattr(odrv, f"axis{a.axis}") for a in self.axes]

    def _configure_control(self, axis: Any) -> None:
        """Position control with the configured input mode and current limit (also what
        leaves the damped state)."""
        axis.motor.config.current_lim = self.cfg.current_limit_a
        axis.controller.config.input_mode = self.cfg.input_mode
        axis.controller.config.control_mode = self.cfg.control_mode

    def _configure(self, axis: Any) -> None:
        """Controller settings and the watchdog of one axis (step 2)."""
        self._configure_control(axis)
        if self.cfg.input_mode == enums.INPUT_MODE_POS_FILTER:
            axis.controller.config.input_filter_bandwidth = ODRIVE.input_filter_bandwidth
        axis.config.watchdog_timeout = self.cfg.watchdog_timeout_s
        axis.watchdog_feed()
        axis.config.enable_watchdog = True

    def _calibrate(self, odrv: Any) -> bool:
        """Encoder offset calibration of every axis that is not ready (step 3)."""
        pairs = zip(self.axes, self._axes(odrv), strict=True)
        todo = [(a, ax) for a, ax in pairs if not ax.encoder.is_ready]
        if not todo:
            return True
        names = ", ".join(f"axis{a.axis}" for a, _ in todo)
        if self._armed_once:  # rebooted since: the count restarted wherever the legs were
            self._zero_lost = True
            self._fault(odrv, read_error_report(odrv), f"{ZERO_LOST} ({names} not ready)")
            return False
        if not all(ax.motor.is_calibrated for _, ax in todo):
            why = "motor not calibrated: run odrive_setup --apply --calibrate"
            self._fault(odrv, read_error_report(odrv), why)
            return False
        self._set_state(BoardState.CALIBRATING, f"encoder offset calibration of {names}")
        timeout = max(self._start_offset_calibration(ax) for _, ax in todo)
        done = self._wait_idle(odrv, [ax for _, ax in todo], timeout)
        if self.bridge.stop_event.is_set():
            return False
        report = read_error_report(odrv)
        unready = [f"axis{a.axis}" for a, ax in todo if not ax.encoder.is_ready]
        if done and not report and not unready:
            self.log.info(f"ODrive {self.serial}: encoder offset calibration of {names} done")
            return True
        result = "failed" if done else "timed out"
        self._fault(odrv, report, f"offset calibration {result} (not ready: {unready or '-'})")
        return False

    def _start_offset_calibration(self, axis: Any) -> float:
        """Request the offset calibration on one axis; returns its timeout [s]."""
        scan = self.cfg.calib_scan_distance_rad
        axis.encoder.config.calib_scan_distance = scan
        axis.encoder.config.calib_range = self.cfg.calib_range
        omega = axis.encoder.config.calib_scan_omega
        axis.watchdog_feed()
        axis.requested_state = enums.AXIS_STATE_ENCODER_OFFSET_CALIBRATION
        return 2.0 * offset_calibration_s(scan, omega) + 1.0

    def _wait_idle(
        self, odrv: Any, axes: Sequence[Any], timeout_s: float, stoppable: bool = True
    ) -> bool:
        """Feed the watchdog until every axis has taken its request and is back in IDLE."""
        deadline = time.monotonic() + timeout_s
        stop = self.bridge.stop_event if stoppable else threading.Event()
        while not stop.is_set() and time.monotonic() < deadline:
            self._feed(odrv)
            if all(taken(ax) and ax.current_state == enums.AXIS_STATE_IDLE for ax in axes):
                return True
            stop.wait(0.01)
        return False

    def _read_directions(self, odrv: Any) -> bool:
        """``encoder.config.direction`` of each axis (step 4); 0 is a FAULT."""
        dirs = [int(ax.encoder.config.direction) for ax in self._axes(odrv)]
        if any(d not in (1, -1) for d in dirs):
            self._fault(odrv, read_error_report(odrv), f"encoder.config.direction {dirs}")
            return False
        self._enc_dir = dirs
        return True

    def _hold_measured(self, axes: Sequence[Any]) -> None:
        """Targets := the measured pose, written as ``input_pos`` (no jump)."""
        for k, (ax_cfg, i, axis) in enumerate(zip(self.axes, self.index, axes, strict=True)):
            self._hold[i] = clamp_joint(motor_turns_to_joint(axis.encoder.pos_estimate, ax_cfg), i)
            self._written[k] = joint_to_motor_turns(self._hold[i], ax_cfg)
            axis.controller.input_pos = self._written[k]

    def _arm(self, odrv: Any) -> bool:
        """Hold the measured pose (no jump: input_pos first), feed, request closed loop, wait."""
        axes = self._axes(odrv)
        self._hold_measured(axes)
        for axis in axes:
            axis.watchdog_feed()
            axis.requested_state = enums.AXIS_STATE_CLOSED_LOOP_CONTROL
        deadline = time.monotonic() + self.cfg.arm_timeout_s
        while True:
            states = []
            for axis in axes:
                axis.watchdog_feed()
                states.append(axis.current_state if taken(axis) else enums.AXIS_STATE_UNDEFINED)
            if all(s == enums.AXIS_STATE_CLOSED_LOOP_CONTROL for s in states):
                break
            if enums.AXIS_STATE_IDLE in states or time.monotonic() > deadline:
                self._fault(odrv, read_error_report(odrv), f"closed loop refused (states {states})")
                return False
            time.sleep(0.005)
        self._armed(BoardState.HOLD, "armed")
        return True

    def _armed(self, state: BoardState, why: str) -> None:
        """Bookkeeping of an arming: a re-arm ramps from the held pose to the commands."""
        self._hold_since = time.monotonic()
        self._ramp_pending = self._armed_once
        self._armed_once = True
        self._set_state(state, why)
