"""The inside of one emulated axis: its RAM state and the open-loop scans' paths."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from odrive import enums

from doggo_hw.odrive_emulation.controller import ControllerState
from doggo_hw.odrive_emulation.firmware_config import (
    HARDWARE_CPR,
    IDLE,
    LOCKIN_CURRENT_A,
    OFFSET_LOCK_S,
    POLE_PAIRS,
    AxisCfg,
    ControllerCfg,
    EncoderCfg,
    MotorCfg,
)
from doggo_hw.odrive_emulation.plant import AxisPlant, MotorPlant


@dataclass
class Scan:
    """A running encoder offset calibration (``encoder.cpp`` ``run_offset_calibration``)."""

    t0: float
    p_lock: float  #: rotor position [turns] of the lock phase
    speed: float  #: [turns/s] rotor speed of the scan, signed by the wiring
    duration: float  #: [s] one scan direction
    phase: int = 0  #: 0 lock, 1 forward scan, 2 backward scan
    init_count: float = 0.0
    current_a: float | None = None  #: None: ``motor.config.calibration_current``

    def target(self, t: float) -> float:
        """Rotor angle [turns] the open-loop field holds at time ``t``."""
        s = t - self.t0 - OFFSET_LOCK_S
        if s <= 0.0:
            return self.p_lock
        s = min(s, 2.0 * self.duration)
        return self.p_lock + self.speed * (s if s <= self.duration else 2.0 * self.duration - s)

    def target_vel(self, t: float) -> float:
        """Speed [turns/s] of the field at time ``t``."""
        s = t - self.t0 - OFFSET_LOCK_S
        if s <= 0.0 or s >= 2.0 * self.duration:
            return 0.0
        return self.speed if s <= self.duration else -self.speed


@dataclass
class Spin:
    """A lock-in spin (``axis.cpp`` ``Axis::run_lockin_spin``): phase ramped at ``accel``."""

    t0: float
    p0: float  #: rotor position [turns] at the start
    accel: float  #: [turns/s^2], signed by the wiring
    vel: float  #: [turns/s] top speed, signed by the wiring
    current_a: float = LOCKIN_CURRENT_A

    def target(self, t: float) -> float:
        """Rotor angle [turns] the open-loop field holds at time ``t``."""
        s = max(0.0, t - self.t0)
        ramp = self.vel / self.accel
        if s <= ramp:
            return self.p0 + 0.5 * self.accel * s * s
        return self.p0 + 0.5 * self.vel * ramp + self.vel * (s - ramp)

    def target_vel(self, t: float) -> float:
        """Speed [turns/s] of the field at time ``t``."""
        s = max(0.0, t - self.t0)
        return min(self.accel * s, self.vel) if self.vel > 0 else max(self.accel * s, self.vel)


@dataclass
class AxisSim:
    """Firmware state of one axis (no latency: this is the inside of the board).

    ``pos`` / ``vel`` are the encoder's estimates in turns of the configured ``cpr``; the
    plant moves in true rotor turns (``hw_cpr`` counts each).
    """

    plant: AxisPlant | MotorPlant
    wiring: int = 1  #: +1: a rising electrical phase turns the rotor to rising counts
    rotor_phase_rad: float = 0.0  #: rotor electrical angle at count 0
    encoder_connected: bool = True
    hw_cpr: int = HARDWARE_CPR  #: the encoder's true counts per turn
    hw_pole_pairs: int = POLE_PAIRS  #: the motor's true pole pairs
    motor: MotorCfg = field(default_factory=MotorCfg)
    encoder: EncoderCfg = field(default_factory=EncoderCfg)
    controller: ControllerCfg = field(default_factory=ControllerCfg)
    config: AxisCfg = field(default_factory=AxisCfg)
    ctrl: ControllerState = field(default_factory=ControllerState)
    current_state: int = IDLE
    request: int | None = None
    request_t: float = 0.0
    chain: list[int] = field(default_factory=list)
    state_end: float | None = None
    scan: Scan | Spin | None = None
    error: int = 0
    motor_error: int = 0
    encoder_error: int = 0
    controller_error: int = 0
    is_ready: bool = False
    is_calibrated: bool = False
    index_found: bool = False
    motor_direction: int = 0
    wd_deadline: float = 0.0  #: feed time + the watchdog_timeout at that feed
    origin: float = 0.0  #: plant position at the last boot (count 0)
    t: float | None = None
    pos: float = 0.0
    vel: float = 0.0
    iq: float = 0.0
    feeds: int = 0
    state_log: list[int] = field(default_factory=list)

    def any_error(self) -> bool:
        return bool(self.error or self.motor_error or self.encoder_error or self.controller_error)

    @property
    def requested_state(self) -> int:
        return enums.AXIS_STATE_UNDEFINED if self.request is None else self.request

    @property
    def input_pos(self) -> float:
        return self.ctrl.input_pos

    @input_pos.setter
    def input_pos(self, value: float) -> None:
        self.ctrl.input_pos = value

    @property
    def input_vel(self) -> float:
        return self.ctrl.input_vel

    @input_vel.setter
    def input_vel(self, value: float) -> None:
        self.ctrl.input_vel = value

    @property
    def estimate_per_turn(self) -> float:
        """Encoder estimate [turns of the configured cpr] per true rotor turn."""
        return self.hw_cpr / self.encoder.cpr

    @property
    def count(self) -> float:
        """The encoder count since boot (continuous: the emulation's exact rotor angle)."""
        return self.pos * self.encoder.cpr

    @property
    def shadow_count(self) -> int:
        """``encoder.shadow_count``: the integer count since boot."""
        return math.floor(self.count + 1e-9)

    def rotor_turns_per_elec_rad(self) -> float:
        """True rotor turns per electrical radian of the field."""
        return 1.0 / (2.0 * math.pi * self.hw_pole_pairs)


def wrap_pm_pi(x: float) -> float:
    """``utils.hpp`` ``wrap_pm_pi``."""
    return (x + math.pi) % (2.0 * math.pi) - math.pi
