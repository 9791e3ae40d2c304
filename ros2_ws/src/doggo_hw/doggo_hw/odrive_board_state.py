"""What a board's worker reports: its states, the status snapshot, the reasons it names."""

from __future__ import annotations

import enum
import logging
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from odrive import enums

from doggo_policy import contract

#: ``encoder.cpp`` ``Encoder::run_offset_calibration`` (fw-v0.5.4): the 1 s lock before the scan.
OFFSET_CALIBRATION_LOCK_S = 1.0

#: The FAULT of a board whose encoder lost its count after it armed (a reboot mid-run).
ZERO_LOST = "joint zero lost: re-home the robot"

#: The HOLD reason of an armed board before the first command of the run: it holds the pose
#: of arming however long that takes (no idle-on-no-command before the policy ever ran).
WAITING_FIRST_COMMAND = "armed: holding the pose until the first command"

#: The HOLD reason of a board under the rig's stop (``ODriveBridge.set_stopped``).
RIG_STOP = "rig stop: holding the measured pose"

#: The DAMPED reason of a healthy board while another board is in FAULT.
OTHER_FAULT = "another board is in FAULT"


class BoardState(enum.Enum):
    """What a board's worker is doing."""

    SEARCHING = "searching"  #: not found yet / being rediscovered
    CALIBRATING = "calibrating"  #: encoder offset calibration at start-up
    ACTIVE = "active"  #: closed loop, following commands
    HOLD = "hold"  #: closed loop, holding (no fresh command, or another board unhealthy)
    DAMPED = "damped"  #: closed loop, velocity control at 0: damping, no stiffness
    IDLE = "idle"  #: AXIS_STATE_IDLE after holding; re-armed by a fresh command
    FAULT = "fault"  #: error seen; axes IDLE until clear_errors
    STOPPED = "stopped"  #: bridge shut down


HEALTHY = (BoardState.ACTIVE, BoardState.HOLD, BoardState.DAMPED, BoardState.IDLE)
#: States in which both axes must read CLOSED_LOOP_CONTROL.
CLOSED_LOOP = (BoardState.ACTIVE, BoardState.HOLD, BoardState.DAMPED)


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
    io_time_ms: float  #: USB time of a cycle [ms]
    accesses_per_cycle: float  #: fibre round trips of a cycle (reads, writes, calls)
    cycles: int
    reconnects: int
    last_cycle_age_s: float  #: since the last completed cycle or state change [s]
    healthy: bool  #: armed or idle, and cycling (see the bridge's docstring)


@dataclass
class Command:
    """The latest joint command: sequence number, arrival [s, monotonic], targets [rad]."""

    seq: int = 0
    stamp: float = -math.inf
    targets: tuple[float, ...] = contract.NOMINAL_POSITIONS


class BoardHost(Protocol):
    """What a board's worker needs of the bridge that owns it (``ODriveBridge``)."""

    config: Any  #: the ODriveConfig
    finder: Callable[..., Any]
    log: logging.Logger
    lock: threading.RLock
    stop_event: threading.Event
    stopped: bool

    def command(self) -> Command: ...

    def degraded_since(self, me: object = None) -> float | None: ...

    def other_fault(self, me: object) -> bool: ...

    def feedback(
        self, max_age_s: float | None = None
    ) -> tuple[list[float], list[float], list[float]]: ...

    def store_feedback(self, rows: list[tuple[int, float, float, float]]) -> None: ...


def offset_calibration_s(scan_distance_rad: float, scan_omega_rad_s: float) -> float:
    """Duration [s] of an offset calibration: lock, then the scan forward and back."""
    return OFFSET_CALIBRATION_LOCK_S + 2.0 * scan_distance_rad / scan_omega_rad_s


def taken(axis: object) -> bool:
    """Whether the axis's state machine has taken the last request (fw-v0.5.4 ``axis.cpp``
    ``run_state_machine_loop`` resets ``requested_state`` to UNDEFINED when it loads it)."""
    return axis.requested_state == enums.AXIS_STATE_UNDEFINED  # type: ignore[attr-defined]  # a fibre axis


def clamp_joint(value: float, i: int) -> float:
    """A joint target [rad] inside the contract's limits of joint ``i``."""
    return min(max(value, contract.JOINT_LOWER_RAD[i]), contract.JOINT_UPPER_RAD[i])
