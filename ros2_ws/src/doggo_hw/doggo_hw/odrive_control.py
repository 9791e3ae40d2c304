"""Commands, holds and the safe states of one board: a mixin of the worker.

See ``odrive_bridge``'s docstring ("Faults and safe states").
"""

from __future__ import annotations

import math
from typing import Any

from odrive import enums

from doggo_hw.odrive_board_state import (
    OTHER_FAULT,
    RIG_STOP,
    WAITING_FIRST_COMMAND,
    BoardState,
    Command,
    clamp_joint,
)
from doggo_hw.odrive_config import joint_to_motor_turns
from doggo_hw.odrive_startup import StartupSteps
from doggo_policy import contract


class ControlSteps(StartupSteps):
    """What a connected, armed board does with the commands each cycle."""

    state: BoardState
    reason: str
    _idle_seq: int
    _ramp_t0: float | None
    _ramp_from: list[float]

    def _safe_state(self, why: str) -> None:
        """After holding: DAMPED (``safe_state: damped``) or IDLE."""
        self._idle_seq = self.bridge.command().seq
        if self.cfg.safe_state == "damped":
            self._damp(why)
            return
        for ax_cfg in self.axes:
            getattr(self.odrv, f"axis{ax_cfg.axis}").requested_state = enums.AXIS_STATE_IDLE
        self._set_state(BoardState.IDLE, why)

    def _damp(self, why: str) -> None:
        """Zero stiffness, damping only, in closed loop: velocity control at ``input_vel`` 0
        (fw-v0.5.4 ``controller.cpp`` ``Controller::update``: torque = vel_gain × (0 −
        vel_estimate)), PASSTHROUGH input, ``damped_current_limit_a``."""
        for ax_cfg in self.axes:
            axis = getattr(self.odrv, f"axis{ax_cfg.axis}")
            axis.controller.input_vel = 0.0
            axis.controller.config.control_mode = enums.CONTROL_MODE_VELOCITY_CONTROL
            axis.controller.config.input_mode = enums.INPUT_MODE_PASSTHROUGH
            axis.motor.config.current_lim = self.cfg.damped_current_limit_a
        self._set_state(BoardState.DAMPED, why)

    def _undamp(self, odrv: Any) -> None:
        """Back to position control at the measured pose (the axes stay in closed loop);
        the commands then ramp in from there."""
        axes = self._axes(odrv)
        self._hold_measured(axes)
        for axis in axes:
            self._configure_control(axis)
        self._armed(BoardState.HOLD, "re-armed from damped")

    # ------------------------------------------------------------------ the cycle
    def _write_targets(self, odrv: Any, targets: list[float]) -> int:
        """``input_pos`` of every axis whose target changed; returns the writes made."""
        writes = 0
        for k, (ax_cfg, i) in enumerate(zip(self.axes, self.index, strict=True)):
            turns = joint_to_motor_turns(clamp_joint(targets[i], i), ax_cfg)
            if turns != self._written[k]:
                getattr(odrv, f"axis{ax_cfg.axis}").controller.input_pos = turns
                self._written[k] = turns
                writes += 1
        return writes

    def _hold_for_stop(self, odrv: Any, now: float) -> int:
        """The rig's stop: an armed board holds the pose measured when it came, ignores
        commands and never idles for lack of them; an idle or damped board stays so."""
        if self.state not in (BoardState.ACTIVE, BoardState.HOLD):
            return 0
        if self.reason != RIG_STOP:
            pos, _, _ = self.bridge.feedback()
            for i in self.index:
                if math.isfinite(pos[i]):
                    self._hold[i] = clamp_joint(pos[i], i)
            self._ramp_pending = True  # released: ramp from here to the commands
            self._set_state(BoardState.HOLD, RIG_STOP)
        self._hold_since = now
        return self._write_targets(odrv, self._hold)

    def _control(self, odrv: Any, now: float) -> int:
        """Commands, holds and safe states; returns the fibre writes it made."""
        if self.bridge.stopped:
            return self._hold_for_stop(odrv, now)
        cmd = self.bridge.command()
        degraded = self.bridge.degraded_since(self)
        fresh = now - cmd.stamp <= self.cfg.command_timeout_s
        if self.state in (BoardState.IDLE, BoardState.DAMPED):
            if degraded is not None or not fresh or cmd.seq <= self._idle_seq:
                return 0
            if self.state == BoardState.DAMPED:
                self._undamp(odrv)
            elif not self._arm(odrv):
                return 0
        targets = self._targets(now, cmd, degraded, fresh)
        return 0 if targets is None else self._write_targets(odrv, targets)

    def _targets(
        self, now: float, cmd: Command, degraded: float | None, fresh: bool
    ) -> list[float] | None:
        """This cycle's joint targets, or None once the board went to its safe state."""
        if degraded is not None:
            if self.cfg.safe_state == "damped" and self.bridge.other_fault(self):
                self._safe_state(OTHER_FAULT)  # a board dropped: the others sink, damped
                return None
            if now - max(degraded, self._hold_since) > self.cfg.idle_after_s:
                self._safe_state("another board is unhealthy")
                return None
            self._set_state(BoardState.HOLD, "another board is unhealthy")
            return self._hold
        if fresh:
            self._set_state(BoardState.ACTIVE, "following commands")
            targets = self._ramped(list(cmd.targets), now)
            for i in self.index:
                self._hold[i] = targets[i]
            self._hold_since = now
            return targets
        if cmd.seq == 0:  # start-up: hold the pose of arming until the policy runs
            self._set_state(BoardState.HOLD, WAITING_FIRST_COMMAND)
            return self._hold
        if (
            now - max(cmd.stamp + self.cfg.command_timeout_s, self._hold_since)
            > self.cfg.idle_after_s
        ):
            self._safe_state("no command")
            return None
        if self.state == BoardState.ACTIVE and self.cfg.hold_mode == "nominal":
            for i in self.index:
                self._hold[i] = contract.NOMINAL_POSITIONS[i]
        self._set_state(BoardState.HOLD, "no command")
        return self._hold

    def _ramped(self, targets: list[float], now: float) -> list[float]:
        """After a re-arm, blend from the held (measured) pose to the command over
        ``rearm_ramp_s`` instead of jumping to it at the current limit."""
        if self._ramp_pending:
            self._ramp_pending = False
            self._ramp_from, self._ramp_t0 = list(self._hold), now
        if self._ramp_t0 is None:
            return targets
        a = (now - self._ramp_t0) / self.cfg.rearm_ramp_s
        if a >= 1.0:
            self._ramp_t0 = None
            return targets
        out = list(targets)
        for i in self.index:
            out[i] = self._ramp_from[i] + a * (targets[i] - self._ramp_from[i])
        return out
