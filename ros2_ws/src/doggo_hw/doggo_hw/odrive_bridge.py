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
     ready gets ``encoder.config.calib_scan_distance`` (``calib_scan_distance_rad``),
     ``encoder.config.calib_range`` (``calib_range``: the CPR check's tolerance, sized for
     the short scan, ``odrive_config.calib_range_for``) and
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
``encoder.vel_estimate``, ``motor.current_control.Iq_measured``, ``current_state``; call
``watchdog_feed()`` every quarter of ``watchdog_timeout_s`` (in every state while connected:
the watchdog only catches a dead host); write ``controller.input_pos`` of an axis whose
target changed (targets clamped to the contract limits).  Each read, write or call is one
fibre round trip over USB, so a cycle costs 8 to 10 of them per board (12 before the
feeds and writes were thinned) and runs at about 1 / (10 × round trip): on full-speed USB
(1 ms frames) that is of the order of 100 Hz, not 200.  :attr:`BoardStatus.cycle_rate_hz`,
``io_time_ms`` and ``accesses_per_cycle`` report what a board achieves; ``odrive_node``
warns when the rate is below ``contract.CONTROL_RATE_HZ``.  Every ``error_check_period_s`` a
full error scan runs (9 reads).

Faults and safe states:
- before the first command of the run: HOLD the pose of arming, without a time limit (the
  policy may start later than the boards; going limp would drop the robot on the bench).
- the safe state (``safe_state``): DAMPED (default) keeps the axes in closed loop with
  ``control_mode`` VELOCITY_CONTROL, ``input_vel`` 0, PASSTHROUGH input and
  ``damped_current_limit_a``: fw-v0.5.4 ``controller.cpp`` ``Controller::update`` then
  commands torque = vel_gain × (0 − vel_estimate), damping without stiffness, so the robot
  sinks instead of dropping; ``safe_state: idle`` goes to AXIS_STATE_IDLE (limp) instead.
  A board leaves DAMPED on a fresh command while every board is healthy: ``input_pos`` :=
  the measured pose, position control and the current limit back, the targets ramping in.
- no command for ``command_timeout_s`` after that: HOLD the last target (or nominal,
  ``hold_mode``); after a further ``idle_after_s``: the safe state.  A fresh command re-arms.
- an axis leaves closed loop or any error is set: both axes of that board IDLE (an axis in
  error cannot be in closed loop), errors decoded, FAULT; every other armed board goes
  DAMPED at once (``safe_state: idle``: holds, then IDLE after ``idle_after_s``).  No
  commands go to the faulted board until :meth:`ODriveBridge.clear_errors`, which clears the
  board's errors and runs steps 2-5 again (a fault at connect skipped them).
- a board that raises on access (dead fibre object after unplug / USB I/O error): LOST; the
  worker rediscovers it in the background (its firmware watchdog idles it meanwhile).
- health is judged by the age of a board's last completed cycle: a worker stuck in a libfibre
  read (no timeout in 0.5.4, ODrive issue #476) keeps its last state, but a board with no
  completed cycle (or state change) for ``watchdog_timeout_s`` is unhealthy (by then its
  firmware watchdog has idled it) and :attr:`BoardStatus.healthy` is false.
- while any board is lost, stuck or not yet armed, the other boards ignore commands and
  HOLD their last target; after ``idle_after_s`` of that they go to the safe state.  When
  every board is healthy again, fresh commands re-arm them.
- :meth:`ODriveBridge.set_stopped` (the rig's stop): every armed board holds the pose
  measured at the stop, ignoring commands, without idling; on release commands ramp in.
- :meth:`ODriveBridge.stop`: every reachable axis to IDLE.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from doggo_hw.odrive_board_state import (
    OFFSET_CALIBRATION_LOCK_S,
    OTHER_FAULT,
    RIG_STOP,
    WAITING_FIRST_COMMAND,
    ZERO_LOST,
    BoardState,
    BoardStatus,
    Command,
    offset_calibration_s,
)
from doggo_hw.odrive_config import ODriveConfig
from doggo_hw.odrive_discovery import Finder, discover, usb_finder
from doggo_hw.odrive_errors import (
    ERROR_TABLES,
    decode_error,
    format_error_report,
    only_watchdog_errors,
    read_error_report,
)
from doggo_hw.odrive_worker import BoardWorker
from doggo_policy import contract

#: Kept for callers of the earlier single module.
_Command = Command

__all__ = [
    "ERROR_TABLES",
    "OFFSET_CALIBRATION_LOCK_S",
    "OTHER_FAULT",
    "RIG_STOP",
    "WAITING_FIRST_COMMAND",
    "ZERO_LOST",
    "BoardState",
    "BoardStatus",
    "BoardWorker",
    "Command",
    "Finder",
    "ODriveBridge",
    "decode_error",
    "discover",
    "format_error_report",
    "offset_calibration_s",
    "only_watchdog_errors",
    "read_error_report",
    "usb_finder",
]


@dataclass
class _Feedback:
    position: list[float] = field(default_factory=lambda: [math.nan] * contract.NUM_JOINTS)
    velocity: list[float] = field(default_factory=lambda: [math.nan] * contract.NUM_JOINTS)
    effort: list[float] = field(default_factory=lambda: [math.nan] * contract.NUM_JOINTS)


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
        self._cmd = Command()
        self.stopped = False  #: the rig's stop (set_stopped)
        self._fb = _Feedback()
        self._fb_stamp = [math.nan] * contract.NUM_JOINTS
        self.workers = [BoardWorker(self, s, a) for s, a in config.boards().items()]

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
            self._cmd = Command(self._cmd.seq + 1, time.monotonic(), tuple(clamped))
        return clamped

    def set_targets_by_name(self, targets: Mapping[str, float]) -> list[float]:
        """Like :meth:`set_targets` from a name -> rad mapping holding every contract joint."""
        missing = [j for j in contract.JOINT_NAMES if j not in targets]
        if missing:
            raise ValueError(f"missing joints {missing}")
        return self.set_targets([targets[j] for j in contract.JOINT_NAMES])

    def command(self) -> Command:
        with self.lock:
            return self._cmd

    def set_stopped(self, stopped: bool) -> None:
        """The rig's stop (``/rig/stop``): true: armed boards hold their measured pose and
        ignore commands; false: commands ramp back in (``rearm_ramp_s``)."""
        if bool(stopped) != self.stopped:
            self.log.info(f"rig stop {'ON: holding' if stopped else 'released'}")
        self.stopped = bool(stopped)

    # ------------------------------------------------------------------ feedback / status
    def store_feedback(self, rows: list[tuple[int, float, float, float]]) -> None:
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

    def degraded_since(self, me: object = None) -> float | None:
        """Since when some board other than ``me`` is unhealthy (None if all are healthy)."""
        now = time.monotonic()
        times = [w.unhealthy_from(now) for w in self.workers if w is not me]
        since = [t for t in times if t is not None]
        return min(since) if since else None

    def other_fault(self, me: object) -> bool:
        """Whether a board other than ``me`` is in FAULT."""
        return any(w.state == BoardState.FAULT for w in self.workers if w is not me)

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
