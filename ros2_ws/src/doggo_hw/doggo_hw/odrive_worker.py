"""One board's worker thread: discovery, the cycle, commands, safe states, faults.

The start-up steps are :class:`~doggo_hw.odrive_startup.StartupSteps`; the behaviour is
described in ``odrive_bridge``'s docstring.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Mapping
from typing import Any

from odrive import enums

from doggo_hw.odrive_board_state import (
    CLOSED_LOOP,
    HEALTHY,
    ZERO_LOST,
    BoardHost,
    BoardState,
    BoardStatus,
)
from doggo_hw.odrive_config import (
    AxisConfig,
    motor_current_to_joint_effort,
    motor_turns_to_joint,
    motor_vel_to_joint,
)
from doggo_hw.odrive_control import ControlSteps
from doggo_hw.odrive_discovery import discover
from doggo_hw.odrive_errors import format_error_report, read_error_report
from doggo_policy import contract

#: The watchdog is fed every this fraction of its timeout (not every cycle: a feed is a USB
#: round trip, and 4 feeds per timeout leave 3 to spare).
FEED_FRACTION = 0.25
#: Fibre reads of an axis in every cycle: pos_estimate, vel_estimate, Iq_measured, current_state.
READS_PER_AXIS = 4


class BoardWorker(ControlSteps):
    """One board: discovery, start-up, the cycle, fault handling (runs in its own thread)."""

    def __init__(self, bridge: BoardHost, serial: str, axes: tuple[AxisConfig, ...]) -> None:
        self.bridge = bridge
        self.cfg = bridge.config
        self.serial = serial
        self.axes = axes
        self.index = [contract.joint_index(a.joint) for a in axes]
        self.log = bridge.log
        self.odrv: Any = None
        self.state = BoardState.SEARCHING
        self.unhealthy_since: float | None = time.monotonic()
        self.errors: list[str] = []
        self.reason = "not found yet"
        self.reconnects = 0
        self.cycles = 0
        self._enc_dir = [1] * len(axes)  #: encoder.config.direction per axis
        self._armed_once = False  #: armed in this run of the node: its joint zero is in use
        self._zero_lost = False  #: latched: not ready after arming (cleared by a node restart)
        self._ramp_pending = False  #: re-armed: the next command starts a ramp
        self._ramp_t0: float | None = None  #: start of the re-arm ramp [s, monotonic]
        self._ramp_from: list[float] = list(contract.NOMINAL_POSITIONS)
        self._progress = time.monotonic()  #: last completed cycle or state change
        self._times: deque[float] = deque(maxlen=200)
        self._io: deque[float] = deque(maxlen=200)
        self._ops: deque[int] = deque(maxlen=200)
        self._hold: list[float] = list(contract.NOMINAL_POSITIONS)  # per contract index
        self._hold_since = 0.0
        self._idle_seq = 0
        self._last_scan = 0.0
        self._last_feed = -math.inf
        self._written: list[float | None] = [None] * len(axes)  #: input_pos last written
        self._clear_request = threading.Event()
        self._clear_done = threading.Event()
        self.thread = threading.Thread(target=self._run, name=f"odrive-{serial}", daemon=True)

    # ------------------------------------------------------------------ state bookkeeping
    def _set_state(self, state: BoardState, reason: str = "") -> None:
        with self.bridge.lock:
            if state != self.state:
                self.log.info(f"ODrive {self.serial}: {self.state.value} -> {state.value} {reason}")
            self.state = state
            self.reason = reason
            self._progress = time.monotonic()
            if state in HEALTHY:
                self.unhealthy_since = None
            elif self.unhealthy_since is None:
                self.unhealthy_since = time.monotonic()

    def unhealthy_from(self, now: float) -> float | None:
        """Since when this board is unhealthy (None: healthy); a stuck worker counts too."""
        with self.bridge.lock:
            if self.unhealthy_since is not None:
                return self.unhealthy_since
            stale_at = self._progress + self.cfg.watchdog_timeout_s
            return stale_at if now > stale_at else None

    def status(self) -> BoardStatus:
        with self.bridge.lock:
            now = time.monotonic()
            times, io, ops = list(self._times), list(self._io), list(self._ops)
            rate = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 2 else 0.0
            if times and now - times[-1] > 1.0:
                rate = 0.0
            return BoardStatus(
                serial=self.serial,
                joints=tuple(a.joint for a in self.axes),
                state=self.state,
                connected=self.odrv is not None,
                errors=list(self.errors),
                reason=self.reason,
                cycle_rate_hz=rate,
                io_time_ms=1000.0 * sum(io) / len(io) if io else 0.0,
                accesses_per_cycle=sum(ops) / len(ops) if ops else 0.0,
                cycles=self.cycles,
                reconnects=self.reconnects,
                last_cycle_age_s=now - self._progress,
                healthy=self.unhealthy_from(now) is None,
            )

    # ------------------------------------------------------------------ thread body
    def _run(self) -> None:
        stop = self.bridge.stop_event
        period = 1.0 / self.cfg.cycle_rate_hz if self.cfg.cycle_rate_hz > 0 else 0.0
        next_t = time.monotonic()
        while not stop.is_set():
            if self.odrv is None:
                if not self._connect():
                    stop.wait(self.cfg.reconnect_period_s)
                next_t = time.monotonic()
                continue
            try:
                self._cycle()
            except Exception as exc:  # dead fibre object, USB I/O error
                self._lost(exc)
                continue
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0.0:
                stop.wait(delay)
            else:
                next_t = time.monotonic()
        self._shutdown()

    def _connect(self) -> bool:
        self._set_state(BoardState.SEARCHING, "discovering")
        try:
            odrv = discover(
                self.serial,
                self.bridge.finder,
                self.cfg.discovery_timeout_s,
                self.bridge.stop_event,
            )
        except Exception as exc:
            self.reason = f"finder failed: {exc!r}"
            self.log.warning(f"ODrive {self.serial}: {self.reason}")
            return False
        if odrv is None:
            self.reason = f"not found within {self.cfg.discovery_timeout_s:.1f} s"
            return False
        self._written = [None] * len(self.axes)
        try:
            self._startup(odrv)
        except Exception as exc:
            self._lost(exc)
            return False
        return True

    def _lost(self, exc: BaseException) -> None:
        was_connected = self.odrv is not None
        self.odrv = None
        self._set_state(BoardState.SEARCHING, f"lost: {type(exc).__name__}: {exc}")
        if was_connected:
            self.reconnects += 1
            self.log.error(f"ODrive {self.serial} lost ({exc!r}); reconnecting in the background")

    # ------------------------------------------------------------------ board actions
    def _feed(self, odrv: Any) -> None:
        for ax_cfg in self.axes:
            getattr(odrv, f"axis{ax_cfg.axis}").watchdog_feed()
        self._last_feed = time.monotonic()

    def _fault(self, odrv: Any, report: Mapping[str, int], why: str) -> None:
        for ax_cfg in self.axes:
            getattr(odrv, f"axis{ax_cfg.axis}").requested_state = enums.AXIS_STATE_IDLE
        self.errors = format_error_report(report)
        self._set_state(BoardState.FAULT, why)
        self.log.error(f"ODrive {self.serial} FAULT ({why}): {'; '.join(self.errors) or '-'}")

    def _cycle(self) -> None:
        odrv = self.odrv
        t0 = time.monotonic()
        ops = READS_PER_AXIS * len(self.axes)
        fb = []
        for ax_cfg in self.axes:
            axis = getattr(odrv, f"axis{ax_cfg.axis}")
            enc = axis.encoder
            fb.append(
                (
                    ax_cfg,
                    enc.pos_estimate,
                    enc.vel_estimate,
                    axis.motor.current_control.Iq_measured,
                    axis.current_state,
                )
            )
        if t0 - self._last_feed >= FEED_FRACTION * self.cfg.watchdog_timeout_s:
            self._feed(odrv)  # in every state while connected: it only catches a dead host
            ops += len(self.axes)
        rows = []
        for i, d, (a, p, v, q, _) in zip(self.index, self._enc_dir, fb, strict=True):
            angle = math.nan if self._zero_lost else motor_turns_to_joint(p, a)
            rows.append(
                (i, angle, motor_vel_to_joint(v, a), motor_current_to_joint_effort(q, a, d))
            )
        self.bridge.store_feedback(rows)
        now = time.monotonic()
        if self.state in CLOSED_LOOP and any(
            s != enums.AXIS_STATE_CLOSED_LOOP_CONTROL for *_, s in fb
        ):
            self._fault(odrv, read_error_report(odrv), "axis left closed loop")
        elif now - self._last_scan >= self.cfg.error_check_period_s:
            self._last_scan = now
            if self.state != BoardState.FAULT:
                report = read_error_report(odrv)
                ops += 9
                if report:
                    self._fault(odrv, report, "error flags set")
        if self._clear_request.is_set():
            self._clear(odrv)
        elif self.state != BoardState.FAULT:
            ops += self._control(odrv, now)
        with self.bridge.lock:
            self._times.append(now)
            self._io.append(time.monotonic() - t0)
            self._ops.append(ops)
            self._progress = time.monotonic()
            self.cycles += 1

    def _clear(self, odrv: Any) -> None:
        self._clear_request.clear()
        if self._zero_lost:  # not for clear_errors: a person re-homes, then restarts the node
            self.log.error(f"ODrive {self.serial}: {ZERO_LOST}, then restart odrive_node")
            self._clear_done.set()
            return
        try:
            self._feed(odrv)
            odrv.clear_errors()
            report = read_error_report(odrv)
            if report:
                self._fault(odrv, report, "errors persist after clear_errors")
            else:
                self.errors = []
                self.log.info(f"ODrive {self.serial}: errors cleared, start-up again")
                self._bring_up(odrv)
        finally:
            self._clear_done.set()

    def _shutdown(self) -> None:
        odrv = self.odrv
        if odrv is not None:
            try:
                axes = self._axes(odrv)
                for axis in axes:
                    axis.requested_state = enums.AXIS_STATE_IDLE
                self._wait_idle(odrv, axes, 0.2, stoppable=False)
            except Exception as exc:
                self.log.warning(f"ODrive {self.serial}: could not idle at shutdown: {exc!r}")
        self._set_state(BoardState.STOPPED, "shut down")
