"""ODrive V3.5 (firmware 0.5.x, ``odrive==0.5.4``) joint bridge: one worker thread per board.

Start-up of a board (each time it is found):
  1. read and decode every error of odrv, axis, motor, encoder, controller; errors other than
     ``AXIS_ERROR_WATCHDOG_TIMER_EXPIRED`` (left by an earlier run or a USB loss) put the board
     in FAULT until ``clear_errors``; watchdog-only errors are cleared;
  2. per axis: ``motor.config.current_lim``, ``controller.config.control_mode`` (POSITION),
     ``controller.config.input_mode`` (with ``input_filter_bandwidth`` of
     ``doggo_policy.actuator.ODRIVE`` for POS_FILTER: the firmware default of 2/s would lag
     the 100 Hz commands by ~0.5 s), ``config.watchdog_timeout``, ``watchdog_feed()``, then
     ``config.enable_watchdog = True``; then it reads back every setting of
     ``odrive_config.expected_axis_settings`` (pole pairs, ``torque_constant``, ``cpr``,
     ``vel_limit``, ``pos_gain``, ``vel_gain``, ``vel_integrator_gain`` of
     ``doggo_policy.actuator.ODRIVE``, and ``use_index``, ``startup_*``, step/dir and
     sensorless all off): a mismatch is a FAULT naming the setting, the board's value and the
     expected one (``odrive_setup --apply`` writes them);
  3. CALIBRATING: the encoders are incremental without index, so after every power-up
     ``encoder.is_ready`` is false and closed loop would fail at once with
     ``MOTOR_ERROR_UNKNOWN_PHASE_ESTIMATE`` (fw-v0.5.4 ``foc.cpp``): every axis that is not
     ready gets ``encoder.config.calib_scan_distance`` (``calib_scan_distance_rad``) and
     ``AXIS_STATE_ENCODER_OFFSET_CALIBRATION``; both axes of the board run it together (the
     legs must be free: the README of doggo_hw says how much they move).  The bridge feeds
     the watchdog, waits until each request is taken (``requested_state`` reads UNDEFINED)
     and the axis is back in IDLE, with a timeout of twice the calibration's duration plus
     1 s; any error, or an encoder still not ready, is a FAULT.  Only before the board's
     first arming in this run of the node: a board that is not ready after that has
     rebooted (its count restarted at 0 wherever the legs were, fw-v0.5.4 ``encoder.cpp``
     ``Encoder::apply_config``), and the scan would turn the legs under the standing robot.
     That is the FAULT ``joint zero lost: re-home the robot``, latched for the run: its joint
     angles are published as NaN and ``clear_errors`` leaves it.  Re-homing: robot on the
     stand, links at joint zero, power-cycle the board there (its count restarts at the
     zero), then restart the node (a new run, which calibrates before its first arming);
  4. reads ``encoder.config.direction`` (±1) of each axis: Iq's sign follows it, and the
     published effort is corrected by it (``odrive_config.motor_current_to_joint_effort``);
  5. arm: ``controller.input_pos`` = the measured position (no jump), feed, request
     ``AXIS_STATE_CLOSED_LOOP_CONTROL`` and wait for ``current_state`` to report it (a request
     taken while the axis stays IDLE is a refusal: FAULT at once).  A re-arm (after IDLE, a
     clear or a reconnect) then ramps the targets linearly from that pose to the commands
     over ``rearm_ramp_s``, so a collapsed robot is not yanked to the command at the
     current limit.

Each cycle (``cycle_rate_hz``): per axis read ``encoder.pos_estimate``,
``encoder.vel_estimate``, ``motor.current_control.Iq_measured``, ``current_state``, call
``watchdog_feed()`` (in every state while connected: the watchdog only catches a dead host),
then write ``controller.input_pos`` (targets clamped to the contract limits).  Every
``error_check_period_s`` a full error scan runs.

Faults and safe states:
- before the first command of the run: HOLD the pose of arming, without a time limit (the
  policy may start later than the boards; going limp would drop the robot on the bench).
- no command for ``command_timeout_s`` after that: HOLD the last target (or nominal,
  ``hold_mode``); after a further ``idle_after_s``: IDLE.  A fresh command re-arms the board.
- an axis leaves closed loop or any error is set: both axes of that board IDLE, errors decoded,
  FAULT; no commands go to it until :meth:`ODriveBridge.clear_errors`, which clears the
  board's errors and runs steps 2-5 again (a fault at connect skipped them).
- a board that raises on access (dead fibre object after unplug / USB I/O error): LOST; the
  worker rediscovers it in the background (its firmware watchdog idles it meanwhile).
- health is judged by the age of a board's last completed cycle: a worker stuck in a libfibre
  read (no timeout in 0.5.4, ODrive issue #476) keeps its last state, but a board with no
  completed cycle (or state change) for ``watchdog_timeout_s`` is unhealthy (by then its
  firmware watchdog has idled it) and :attr:`BoardStatus.healthy` is false.
- while any board is lost, faulted, stuck or not yet armed, the other boards ignore commands
  and HOLD their last target; after ``idle_after_s`` of that they go IDLE.  When every board
  is healthy again, fresh commands re-arm them.
- :meth:`ODriveBridge.set_stopped` (the rig's stop): every armed board holds the pose
  measured at the stop, ignoring commands, without idling; on release commands ramp in.
- :meth:`ODriveBridge.stop`: every reachable axis to IDLE.
"""

from __future__ import annotations

import enum
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import odrive
from odrive import enums
from odrive.utils import Event

from doggo_hw.odrive_config import (
    AxisConfig,
    ODriveConfig,
    expected_axis_settings,
    joint_to_motor_turns,
    motor_current_to_joint_effort,
    motor_turns_to_joint,
    motor_vel_to_joint,
    setting_matches,
)
from doggo_policy import contract
from doggo_policy.actuator import ODRIVE

#: ``encoder.cpp`` ``Encoder::run_offset_calibration`` (fw-v0.5.4): the 1 s lock before the scan.
OFFSET_CALIBRATION_LOCK_S = 1.0


def offset_calibration_s(scan_distance_rad: float, scan_omega_rad_s: float) -> float:
    """Duration [s] of an offset calibration: lock, then the scan forward and back."""
    return OFFSET_CALIBRATION_LOCK_S + 2.0 * scan_distance_rad / scan_omega_rad_s


#: The FAULT of a board whose encoder lost its count after it armed (a reboot mid-run).
ZERO_LOST = "joint zero lost: re-home the robot"

#: The HOLD reason of an armed board before the first command of the run: it holds the pose
#: of arming however long that takes (no idle-on-no-command before the policy ever ran).
WAITING_FIRST_COMMAND = "armed: holding the pose until the first command"

#: The HOLD reason of a board under the rig's stop (``ODriveBridge.set_stopped``).
RIG_STOP = "rig stop: holding the measured pose"

#: A finder: (serial hex string, cancellation token) -> board object, or None if cancelled.
Finder = Callable[[str, Event], Any]

#: Error tables: (attribute path below odrv, enum prefix in odrive.enums).
_AXIS_ERROR_PATHS = (
    ("error", "AXIS_ERROR_"),
    ("motor.error", "MOTOR_ERROR_"),
    ("encoder.error", "ENCODER_ERROR_"),
    ("controller.error", "CONTROLLER_ERROR_"),
)
_AXES = ("axis0", "axis1")


def usb_finder(serial: str, cancellation_token: Event) -> Any:
    """Real discovery: ``odrive.find_any`` over USB (returns None once the token is set)."""
    return odrive.find_any(serial_number=serial, cancellation_token=cancellation_token)


def discover(
    serial: str, finder: Finder, timeout_s: float, stop: threading.Event | None = None
) -> Any:
    """Run ``finder`` in a thread; return its board, or None after ``timeout_s`` (or ``stop``).

    The token is set on timeout, which is the only way to stop a 0.5.4 ``find_any`` (its own
    ``timeout`` argument never fires).  Finder exceptions are re-raised.
    """
    token = Event()
    result: dict[str, Any] = {}
    done = threading.Event()

    def run() -> None:
        try:
            result["odrv"] = finder(serial, token)
        except BaseException as exc:  # handed to the caller
            result["exc"] = exc
        finally:
            done.set()

    threading.Thread(target=run, name=f"odrive-find-{serial}", daemon=True).start()
    deadline = time.monotonic() + timeout_s
    while not done.wait(min(0.05, max(0.0, deadline - time.monotonic()))):
        if time.monotonic() >= deadline or (stop is not None and stop.is_set()):
            token.set()
            return None
    if "exc" in result:
        raise result["exc"]
    return result.get("odrv")


# --------------------------------------------------------------------------------------------
# Error decoding
# --------------------------------------------------------------------------------------------
def _table(prefix: str) -> dict[int, str]:
    return {
        v: k
        for k, v in vars(enums).items()
        if k.startswith(prefix) and isinstance(v, int) and v != 0 and not k.endswith("_NONE")
    }


ERROR_TABLES: dict[str, dict[int, str]] = {
    p: _table(p)
    for p in ("ODRIVE_ERROR_", "AXIS_ERROR_", "MOTOR_ERROR_", "ENCODER_ERROR_", "CONTROLLER_ERROR_")
}


def decode_error(value: int, prefix: str) -> list[str]:
    """Names of the set bits of an error word (``prefix`` like ``"MOTOR_ERROR_"``)."""
    table = ERROR_TABLES[prefix]
    names = []
    for bit in range(64):
        flag = 1 << bit
        if value & flag:
            names.append(table.get(flag, f"{prefix}UNKNOWN_0x{flag:X}"))
    return names


def read_error_report(odrv: Any) -> dict[str, int]:
    """Every non-zero error word of a board: ``{"axis0.motor.error": 0x1000, ...}``."""
    report: dict[str, int] = {}
    value = int(odrv.error)
    if value:
        report["error"] = value
    for axis_name in _AXES:
        axis = getattr(odrv, axis_name)
        for path, _ in _AXIS_ERROR_PATHS:
            obj = axis
            for part in path.split("."):
                obj = getattr(obj, part)
            if int(obj):
                report[f"{axis_name}.{path}"] = int(obj)
    return report


def _prefix_of(path: str) -> str:
    if path == "error":
        return "ODRIVE_ERROR_"
    return dict(_AXIS_ERROR_PATHS)[path.split(".", 1)[1]]


def format_error_report(report: Mapping[str, int]) -> list[str]:
    """Human-readable lines, e.g. ``axis1.motor.error=0x1000 MOTOR_ERROR_CURRENT_LIMIT_...``."""
    return [
        f"{path}=0x{value:X} {'|'.join(decode_error(value, _prefix_of(path)))}"
        for path, value in report.items()
    ]


def only_watchdog_errors(report: Mapping[str, int]) -> bool:
    """True if the only errors are axis-level watchdog expiries."""
    wd = enums.AXIS_ERROR_WATCHDOG_TIMER_EXPIRED
    return all(
        path in ("axis0.error", "axis1.error") and value == wd for path, value in report.items()
    )


# --------------------------------------------------------------------------------------------
# Board worker
# --------------------------------------------------------------------------------------------
class BoardState(enum.Enum):
    """What a board's worker is doing."""

    SEARCHING = "searching"  #: not found yet / being rediscovered
    CALIBRATING = "calibrating"  #: encoder offset calibration at start-up
    ACTIVE = "active"  #: closed loop, following commands
    HOLD = "hold"  #: closed loop, holding (no fresh command, or another board unhealthy)
    IDLE = "idle"  #: AXIS_STATE_IDLE after holding; re-armed by a fresh command
    FAULT = "fault"  #: error seen; axes IDLE until clear_errors
    STOPPED = "stopped"  #: bridge shut down


_HEALTHY = (BoardState.ACTIVE, BoardState.HOLD, BoardState.IDLE)


@dataclass
class BoardStatus:
    """A snapshot of one board for diagnostics."""

    serial: str
    joints: tuple[str, ...]
    state: BoardState
    connected: bool
    errors: list[str]
    reason: str
    cycle_rate_hz: float
    io_time_ms: float
    cycles: int
    reconnects: int
    last_cycle_age_s: float  #: since the last completed cycle or state change [s]
    healthy: bool  #: armed or idle, and cycling (see the module docstring)


@dataclass
class _Command:
    seq: int = 0
    stamp: float = -math.inf
    targets: tuple[float, ...] = contract.NOMINAL_POSITIONS


@dataclass
class _Feedback:
    position: list[float] = field(default_factory=lambda: [math.nan] * contract.NUM_JOINTS)
    velocity: list[float] = field(default_factory=lambda: [math.nan] * contract.NUM_JOINTS)
    effort: list[float] = field(default_factory=lambda: [math.nan] * contract.NUM_JOINTS)


class _BoardWorker:
    """One board: discovery, start-up, the cycle, fault handling (runs in its own thread)."""

    def __init__(self, bridge: ODriveBridge, serial: str, axes: tuple[AxisConfig, ...]) -> None:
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
        self._hold: list[float] = list(contract.NOMINAL_POSITIONS)  # per contract index
        self._hold_since = 0.0
        self._idle_seq = 0
        self._last_scan = 0.0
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
            if state in _HEALTHY:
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
            times = list(self._times)
            io = list(self._io)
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

    def _startup(self, odrv: Any) -> None:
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
        """Steps 2-5 of the module docstring: at connect and after every clear_errors, so a
        board that faulted at connect gets every step it skipped."""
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

    def _configure(self, axis: Any) -> None:
        """Controller settings and the watchdog of one axis (step 2 of the module docstring)."""
        axis.motor.config.current_lim = self.cfg.current_limit_a
        axis.controller.config.control_mode = self.cfg.control_mode
        axis.controller.config.input_mode = self.cfg.input_mode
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
        if self._armed_once:  # rebooted since: the count restarted wherever the legs were
            self._zero_lost = True
            names = ", ".join(f"axis{a.axis}" for a, _ in todo)
            self._fault(odrv, read_error_report(odrv), f"{ZERO_LOST} ({names} not ready)")
            return False
        if not all(ax.motor.is_calibrated for _, ax in todo):
            why = "motor not calibrated: run odrive_setup --apply --calibrate"
            self._fault(odrv, read_error_report(odrv), why)
            return False
        names = ", ".join(f"axis{a.axis}" for a, _ in todo)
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
            if all(_taken(ax) and ax.current_state == enums.AXIS_STATE_IDLE for ax in axes):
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

    def _arm(self, odrv: Any) -> bool:
        """Hold the measured pose (no jump: input_pos first), feed, request closed loop, wait."""
        axes = self._axes(odrv)
        for ax_cfg, i, axis in zip(self.axes, self.index, axes, strict=True):
            turns = axis.encoder.pos_estimate
            self._hold[i] = _clamp(motor_turns_to_joint(turns, ax_cfg), i)
            axis.controller.input_pos = joint_to_motor_turns(self._hold[i], ax_cfg)
            axis.watchdog_feed()
            axis.requested_state = enums.AXIS_STATE_CLOSED_LOOP_CONTROL
        deadline = time.monotonic() + self.cfg.arm_timeout_s
        while True:
            states = []
            for axis in axes:
                axis.watchdog_feed()
                states.append(axis.current_state if _taken(axis) else enums.AXIS_STATE_UNDEFINED)
            if all(s == enums.AXIS_STATE_CLOSED_LOOP_CONTROL for s in states):
                break
            if enums.AXIS_STATE_IDLE in states or time.monotonic() > deadline:
                self._fault(odrv, read_error_report(odrv), f"closed loop refused (states {states})")
                return False
            time.sleep(0.005)
        self._hold_since = time.monotonic()
        self._ramp_pending = self._armed_once  # a re-arm: ramp from this pose to the command
        self._armed_once = True
        self._set_state(BoardState.HOLD, "armed")
        return True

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

    def _feed(self, odrv: Any) -> None:
        for ax_cfg in self.axes:
            getattr(odrv, f"axis{ax_cfg.axis}").watchdog_feed()

    def _fault(self, odrv: Any, report: Mapping[str, int], why: str) -> None:
        for ax_cfg in self.axes:
            getattr(odrv, f"axis{ax_cfg.axis}").requested_state = enums.AXIS_STATE_IDLE
        self.errors = format_error_report(report)
        self._set_state(BoardState.FAULT, why)
        self.log.error(f"ODrive {self.serial} FAULT ({why}): {'; '.join(self.errors) or '-'}")

    def _idle(self, why: str) -> None:
        for ax_cfg in self.axes:
            getattr(self.odrv, f"axis{ax_cfg.axis}").requested_state = enums.AXIS_STATE_IDLE
        self._idle_seq = self.bridge.command().seq
        self._set_state(BoardState.IDLE, why)

    def _cycle(self) -> None:
        odrv = self.odrv
        t0 = time.monotonic()
        fb = []
        for ax_cfg in self.axes:
            axis = getattr(odrv, f"axis{ax_cfg.axis}")
            enc = axis.encoder
            pos = enc.pos_estimate
            vel = enc.vel_estimate
            iq = axis.motor.current_control.Iq_measured
            st = axis.current_state
            axis.watchdog_feed()
            fb.append((ax_cfg, pos, vel, iq, st))
        rows = []
        for i, d, (a, p, v, q, _) in zip(self.index, self._enc_dir, fb, strict=True):
            angle = math.nan if self._zero_lost else motor_turns_to_joint(p, a)
            joint = (angle, motor_vel_to_joint(v, a))
            rows.append((i, *joint, motor_current_to_joint_effort(q, a, d)))
        self.bridge._store_feedback(rows)
        now = time.monotonic()
        armed = self.state in (BoardState.ACTIVE, BoardState.HOLD)
        if armed and any(s != enums.AXIS_STATE_CLOSED_LOOP_CONTROL for *_, s in fb):
            self._fault(odrv, read_error_report(odrv), "axis left closed loop")
        elif now - self._last_scan >= self.cfg.error_check_period_s:
            self._last_scan = now
            if self.state != BoardState.FAULT:
                report = read_error_report(odrv)
                if report:
                    self._fault(odrv, report, "error flags set")
        if self._clear_request.is_set():
            self._clear(odrv)
        elif self.state != BoardState.FAULT:
            self._control(odrv, now)
        with self.bridge.lock:
            self._times.append(now)
            self._io.append(time.monotonic() - t0)
            self._progress = time.monotonic()
            self.cycles += 1

    def _hold_for_stop(self, odrv: Any, now: float) -> None:
        """The rig's stop: an armed board holds the pose measured when it came, ignores
        commands and never idles for lack of them; an idle board stays idle."""
        if self.state not in (BoardState.ACTIVE, BoardState.HOLD):
            return
        if self.reason != RIG_STOP:
            pos, _, _ = self.bridge.feedback()
            for i in self.index:
                if math.isfinite(pos[i]):
                    self._hold[i] = _clamp(pos[i], i)
            self._ramp_pending = True  # released: ramp from here to the commands
            self._set_state(BoardState.HOLD, RIG_STOP)
        self._hold_since = now
        for ax_cfg, i in zip(self.axes, self.index, strict=True):
            turns = joint_to_motor_turns(self._hold[i], ax_cfg)
            getattr(odrv, f"axis{ax_cfg.axis}").controller.input_pos = turns

    def _control(self, odrv: Any, now: float) -> None:
        if self.bridge.stopped:
            self._hold_for_stop(odrv, now)
            return
        cmd = self.bridge.command()
        degraded = self.bridge.degraded_since(self)
        fresh = now - cmd.stamp <= self.cfg.command_timeout_s
        if self.state == BoardState.IDLE:
            if degraded is None and fresh and cmd.seq > self._idle_seq:
                if not self._arm(odrv):
                    return
            else:
                return
        if degraded is not None:
            since = max(degraded, self._hold_since)
            if now - since > self.cfg.idle_after_s:
                self._idle("another board is unhealthy")
                return
            self._set_state(BoardState.HOLD, "another board is unhealthy")
            targets = self._hold
        elif fresh:
            self._set_state(BoardState.ACTIVE, "following commands")
            targets = self._ramped(list(cmd.targets), now)
            for i in self.index:
                self._hold[i] = targets[i]
            self._hold_since = now
        elif cmd.seq == 0:  # start-up: hold the pose of arming until the policy runs
            self._set_state(BoardState.HOLD, WAITING_FIRST_COMMAND)
            targets = self._hold
        else:
            since = max(cmd.stamp + self.cfg.command_timeout_s, self._hold_since)
            if now - since > self.cfg.idle_after_s:
                self._idle("no command")
                return
            if self.state == BoardState.ACTIVE and self.cfg.hold_mode == "nominal":
                for i in self.index:
                    self._hold[i] = contract.NOMINAL_POSITIONS[i]
            self._set_state(BoardState.HOLD, "no command")
            targets = self._hold
        for ax_cfg, i in zip(self.axes, self.index, strict=True):
            turns = joint_to_motor_turns(_clamp(targets[i], i), ax_cfg)
            getattr(odrv, f"axis{ax_cfg.axis}").controller.input_pos = turns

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


def _taken(axis: Any) -> bool:
    """Whether the axis's state machine has taken the last request (fw-v0.5.4 ``axis.cpp``
    ``run_state_machine_loop`` resets ``requested_state`` to UNDEFINED when it loads it)."""
    return axis.requested_state == enums.AXIS_STATE_UNDEFINED


def _clamp(value: float, i: int) -> float:
    return min(max(value, contract.JOINT_LOWER_RAD[i]), contract.JOINT_UPPER_RAD[i])


# --------------------------------------------------------------------------------------------
# The bridge
# --------------------------------------------------------------------------------------------
class ODriveBridge:
    """All boards of the robot behind one joint-space interface (contract order, SI units)."""

    def __init__(
        self,
        config: ODriveConfig,
        finder: Finder = usb_finder,
        logger: Any = None,
    ) -> None:
        self.config = config
        self.finder = finder
        self.log = logger or logging.getLogger("doggo_hw.odrive_bridge")
        self.lock = threading.RLock()
        self.stop_event = threading.Event()
        self._cmd = _Command()
        self.stopped = False  #: the rig's stop (set_stopped)
        self._fb = _Feedback()
        self._fb_stamp = [math.nan] * contract.NUM_JOINTS
        self.workers = [_BoardWorker(self, s, a) for s, a in config.boards().items()]

    def start(self) -> None:
        """Start one worker thread per board (discovery runs in the background)."""
        for w in self.workers:
            w.thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        """Idle every reachable axis and join the workers."""
        self.stop_event.set()
        for w in self.workers:
            if w.thread.is_alive():
                w.thread.join(timeout_s)
            if w.thread.is_alive():
                self.log.warning(f"ODrive {w.serial}: worker did not stop (stuck in a USB read?)")

    # ------------------------------------------------------------------ commands
    def set_targets(self, positions: Sequence[float]) -> list[float]:
        """New joint position targets [rad] in contract order; returns them clamped.

        Raises ValueError (and keeps the previous command) on a wrong length or any
        non-finite value.
        """
        if len(positions) != contract.NUM_JOINTS:
            raise ValueError(f"expected {contract.NUM_JOINTS} targets, got {len(positions)}")
        values = [float(v) for v in positions]
        bad = [contract.JOINT_NAMES[i] for i, v in enumerate(values) if not math.isfinite(v)]
        if bad:
            raise ValueError(f"non-finite targets for {bad}")
        clamped = contract.clamp_joint_targets(values)
        with self.lock:
            self._cmd = _Command(self._cmd.seq + 1, time.monotonic(), tuple(clamped))
        return clamped

    def set_targets_by_name(self, targets: Mapping[str, float]) -> list[float]:
        """Like :meth:`set_targets` from a name -> rad mapping holding every contract joint."""
        missing = [j for j in contract.JOINT_NAMES if j not in targets]
        if missing:
            raise ValueError(f"missing joints {missing}")
        return self.set_targets([targets[j] for j in contract.JOINT_NAMES])

    def command(self) -> _Command:
        with self.lock:
            return self._cmd

    def set_stopped(self, stopped: bool) -> None:
        """The rig's stop (``/rig/stop``): true: armed boards hold their measured pose and
        ignore commands; false: commands ramp back in (``rearm_ramp_s``)."""
        if bool(stopped) != self.stopped:
            self.log.info(f"rig stop {'ON: holding' if stopped else 'released'}")
        self.stopped = bool(stopped)

    # ------------------------------------------------------------------ feedback / status
    def _store_feedback(self, rows: list[tuple[int, float, float, float]]) -> None:
        now = time.monotonic()
        with self.lock:
            for i, p, v, e in rows:
                self._fb.position[i] = p
                self._fb.velocity[i] = v
                self._fb.effort[i] = e
                self._fb_stamp[i] = now

    def feedback(
        self, max_age_s: float | None = None
    ) -> tuple[list[float], list[float], list[float]]:
        """Latest joint (position rad, velocity rad/s, effort N·m), contract order.

        Joints of boards not read within ``max_age_s`` (default: 5 control periods) are NaN.
        """
        max_age = contract.STALE_AFTER_PERIODS * contract.CONTROL_PERIOD_S
        max_age = max_age if max_age_s is None else max_age_s
        now = time.monotonic()
        with self.lock:
            ok = [now - t <= max_age for t in self._fb_stamp]
            return tuple(  # type: ignore[return-value]  # three arrays in, three lists out
                [x if good else math.nan for x, good in zip(arr, ok, strict=True)]
                for arr in (self._fb.position, self._fb.velocity, self._fb.effort)
            )

    def status(self) -> list[BoardStatus]:
        """One snapshot per board, in configuration order."""
        return [w.status() for w in self.workers]

    def degraded_since(self, me: _BoardWorker | None = None) -> float | None:
        """Since when some board other than ``me`` is unhealthy (None if all are healthy)."""
        now = time.monotonic()
        times = [w.unhealthy_from(now) for w in self.workers if w is not me]
        since = [t for t in times if t is not None]
        return min(since) if since else None

    def clear_errors(self, timeout_s: float = 2.0) -> dict[str, str]:
        """Clear errors on every FAULT board and re-arm it; returns serial -> resulting state."""
        pending = [w for w in self.workers if w.state == BoardState.FAULT and w.odrv is not None]
        for w in pending:
            w._clear_done.clear()
            w._clear_request.set()
        deadline = time.monotonic() + timeout_s
        for w in pending:
            w._clear_done.wait(max(0.0, deadline - time.monotonic()))
        return {w.serial: w.state.value for w in pending}
