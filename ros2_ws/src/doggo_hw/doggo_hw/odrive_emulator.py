"""Emulated ODrive V3.5 boards with the odrive 0.5.x object tree, for tests and sim rigs.

An :class:`EmulatedBoard` is the hardware (two axes, their state machines, watchdogs and a
plant per axis); :meth:`EmulatedBoard.handle` gives the object a ``find_any`` would return
(:class:`EmulatedODrive`) with the firmware's attribute names (``Firmware/odrive-interface.yaml``
at fw-v0.5.4): ``serial_number``, ``error``, ``vbus_voltage``, ``config.brake_resistance /
enable_brake_resistor / dc_max_negative_current``, ``clear_errors()``,
``save_configuration()``, ``reboot()``, ``axis0/axis1`` with ``requested_state``,
``current_state``, ``error``, ``watchdog_feed()``, ``config.*`` (:class:`AxisCfg`),
``motor.error / is_calibrated / current_control.Iq_measured / config.*`` (:class:`MotorCfg`),
``encoder.pos_estimate / vel_estimate / error / is_ready / index_found / config.*``
(:class:`EncoderCfg`), ``controller.error / input_pos / config.*`` (:class:`ControllerCfg`).

Behaviour and its source (fw-v0.5.4 in ``odriverobotics/ODrive``; ``Firmware/MotorControl/``
unless a path is given):

- requests: ``requested_state`` is picked up by the axis thread within 1 ms, not at the write
  (``axis.cpp`` ``Axis::run_idle_loop`` polls it with ``osDelay(1)``; until then
  ``current_state`` still reads the old state and ``requested_state`` the request), then
  reads back ``AXIS_STATE_UNDEFINED``.  The task chains, ``AXIS_ERROR_INVALID_STATE`` and
  "a failed state goes to IDLE" are ``Axis::run_state_machine_loop``.
- encoder offset calibration (``AXIS_STATE_ENCODER_OFFSET_CALIBRATION``, ``encoder.cpp``
  ``Encoder::run_offset_calibration``): needs ``motor.is_calibrated``; locks the rotor for
  1 s at electrical phase ``wrap_pm_pi(-calib_scan_distance / 2)`` (the rotor snaps to the
  nearest such angle), scans ``calib_scan_distance`` forward and back at
  ``calib_scan_omega`` (rad electrical, rad/s electrical): the plant is driven along that
  path.  The encoder response after the forward scan sets ``encoder.config.direction``
  (more than 8 counts up: +1, down: -1, else ``ENCODER_ERROR_NO_RESPONSE``); the end sets
  ``encoder.is_ready``.  Which way the rotor turns for a rising electrical phase is the
  emulated motor's ``wiring`` (+1/-1 per axis).  The CPR / pole-pair check is not emulated.
- motor calibration (``AXIS_STATE_MOTOR_CALIBRATION``, ``motor.cpp`` ``Motor::run_calibration``:
  ``measure_phase_resistance`` 3000 ms + ``measure_phase_inductance`` 1250 ms) sets
  ``motor.is_calibrated``; the rotor does not move in the emulation.
  ``AXIS_STATE_FULL_CALIBRATION_SEQUENCE`` chains motor calibration, the index search if
  ``encoder.config.use_index`` (``axis.cpp`` ``run_state_machine_loop``) and the offset
  calibration.
- index search (``encoder.cpp`` ``Encoder::run_index_search``, ``axis.cpp``
  ``run_lockin_spin`` with ``default_calibration``): sets ``use_index``, spins the rotor open
  loop (20 rad/s² up to 40 rad/s electrical); the emulated encoders give no index pulse
  (Doggo's are used without index), so it ends by distance after 100 electrical turns
  (9.1 motor turns) with ``index_found`` false, and the offset calibration that follows fails
  with ``ENCODER_ERROR_INDEX_NOT_FOUND_YET`` (``Encoder::run_offset_calibration``).
- boot requests ``AXIS_STATE_STARTUP_SEQUENCE`` (``axis.hpp`` ``requested_state_``): the chain of
  the ``config.startup_*`` flags (``axis.cpp`` ``run_state_machine_loop``; homing is not
  emulated and fails with ``AXIS_ERROR_INVALID_STATE``).
- closed loop (``axis.cpp`` ``run_state_machine_loop`` / ``start_closed_loop_control``): refused
  with ``AXIS_ERROR_INVALID_STATE`` unless ``motor.is_calibrated`` and
  ``encoder.config.direction != 0``; a motor, encoder or controller error left set does not
  stop it (``motor.cpp`` ``Motor::arm`` does not look at them), an axis error disarms it at
  once (``main.cpp`` ``control_loop_cb``: ``Axis::do_checks`` returns ``check_for_errors``,
  the axis's error word only); feeds the watchdog; ``input_pos`` := ``pos_estimate``;
  ``motor.direction_`` := ``encoder.config.direction``.  Without ``encoder.is_ready`` the
  encoder gives no phase (``encoder.cpp`` ``Encoder::update``), so the current controller
  fails at once with ``MOTOR_ERROR_UNKNOWN_PHASE_ESTIMATE`` (``foc.cpp``
  ``FieldOrientedController::get_alpha_beta_output``, ``motor.cpp`` ``pwm_update_cb``) and the
  axis drops to IDLE.  ``Iq_measured`` = ``direction_`` × torque / Kt (``motor.cpp``
  ``Motor::update``): the plant's current (torque in encoder frame / Kt) times the direction.
- ``INPUT_MODE_POS_FILTER``: the 2nd-order filter of ``controller.cpp`` ``Controller::update``
  with ``update_filter_gains`` (ki = 2·bw, kp = bw², bw <= 2 kHz) between ``input_pos`` and
  the plant's target.
- brake resistor (``motor.cpp`` ``Motor::arm``): with ``config.enable_brake_resistor`` true but
  the resistor not armed, arming fails with ``MOTOR_ERROR_BRAKE_RESISTOR_DISARMED``; it is
  armed at boot (``low_level.cpp`` ``start_adc_pwm``) and by ``clear_errors()`` (``main.cpp``
  ``ODrive::clear_errors``).
- ``encoder.config.pre_calibrated`` setter (``encoder.cpp`` ``Encoder::check_pre_calibrated``):
  reset to false unless ``is_ready`` and, for an incremental encoder, the index was found;
  ``motor.config.pre_calibrated`` sets ``is_calibrated`` (``motor.hpp``).
- ``save_configuration()`` (``main.cpp`` ``ODrive::save_configuration``): returns False while
  any motor is armed (closed loop or a calibration); otherwise stores the configuration and
  reboots before replying, so the call raises ``ObjectLostError`` (as
  ``odrive/configuration.py`` ``restore_config`` of the odrive 0.5.4 package expects) and the
  handle is dead.  Boot (``main.cpp`` / ``*::apply_config``): saved configuration, no errors,
  IDLE, ``is_calibrated = motor.config.pre_calibrated``, ``is_ready`` false even with
  ``encoder.config.pre_calibrated`` saved (``encoder.cpp`` ``Encoder::apply_config`` makes
  only hall, sin/cos and ACIM set-ups ready at boot; an incremental encoder is ready only
  after an offset calibration, or at the index, ``enc_index_cb``), the incremental count
  restarts at 0 wherever the rotor is (``Encoder::setup`` starts the timer counter afresh),
  the watchdog starts fed (``Axis::apply_config``).
- watchdog (``axis.cpp`` ``Axis::watchdog_feed`` / ``watchdog_check``, ``main.cpp``
  ``control_loop_cb``): a feed loads the timer with the ``config.watchdog_timeout`` of that
  moment (no setter: writing the timeout does not reload it); once
  ``config.enable_watchdog`` is true it is checked in every state; expiry sets
  ``AXIS_ERROR_WATCHDOG_TIMER_EXPIRED`` and disarms the motor (closed loop or a calibration
  ends, IDLE).  An axis error present also disarms the motor (``Axis::do_checks``).
- kept from the earlier emulator, not checked against the firmware: an injected error idles
  the axis;
  every property access costs ``latency_s``; fibre objects are sealed (unknown attributes
  cannot be set, read-only ones raise); after :meth:`EmulatedBoard.unplug` the handle raises
  ``ObjectLostError`` forever; :meth:`EmulatedBoard.stick_link` makes every access block
  until :meth:`~EmulatedBoard.unstick_link` or an unplug, like a libfibre read that never
  returns (ODrive issue #476: libfibre 0.5.4 has no timeout).

Time is advanced lazily at every access (no threads).  The motion of each axis comes from a
plant (:class:`AxisPlant`): by default :class:`PDMotorPlant`, a second-order position loop
with current limit; a physics simulator can pass its own plant per axis.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, cast

import odrive
from odrive import enums
from odrive.utils import Event

from doggo_policy import contract

#: The exception a dead fibre object raises on access (``fibre.libfibre.ObjectLostError``).
ObjectLostError: type[Exception] = odrive.fibre.ObjectLostError

#: The emulated hardware: T-motor MN5212 (11 pole pairs; AS5047P in ABI mode, 2000 CPR).
POLE_PAIRS = 11
#: ``axis.cpp`` ``run_idle_loop``: requested_state is polled every ``osDelay(1)``.
STATE_PICKUP_S = 0.001
#: ``encoder.cpp`` ``run_offset_calibration``: ``start_lock_duration``.
OFFSET_LOCK_S = 1.0
#: ``motor.cpp``: 3000 + 1250 iterations of ``osDelay(1)``.
MOTOR_CALIBRATION_S = 3.0 + 1.25
#: USB re-enumeration after a reboot (not from the firmware: a plausible figure).
BOOT_S = 0.5

IDLE = enums.AXIS_STATE_IDLE
CLOSED = enums.AXIS_STATE_CLOSED_LOOP_CONTROL
OFFSET_CAL = enums.AXIS_STATE_ENCODER_OFFSET_CALIBRATION
MOTOR_CAL = enums.AXIS_STATE_MOTOR_CALIBRATION
FULL_CAL = enums.AXIS_STATE_FULL_CALIBRATION_SEQUENCE
STARTUP = enums.AXIS_STATE_STARTUP_SEQUENCE
INDEX_SEARCH = enums.AXIS_STATE_ENCODER_INDEX_SEARCH
HOMING = enums.AXIS_STATE_HOMING
_ARMED_STATES = (CLOSED, OFFSET_CAL, MOTOR_CAL, INDEX_SEARCH)
#: ``axis.cpp`` ``Axis::default_calibration``: the lock-in spin of the index search
#: (10 A, 20 rad/s^2 up to 40 rad/s electrical, ends after 100 electrical turns).
LOCKIN_CURRENT_A = 10.0
LOCKIN_ACCEL = 20.0
LOCKIN_VEL = 40.0
LOCKIN_DISTANCE = 100.0 * 2.0 * math.pi
_WATCHDOG = enums.AXIS_ERROR_WATCHDOG_TIMER_EXPIRED


class AxisPlant(Protocol):
    """What moves one motor: called at every access of its board with the board's clock."""

    def advance(
        self, now: float, armed: bool, input_pos_turns: float, current_lim_a: float
    ) -> tuple[float, float, float]:
        """Bring the axis to time ``now`` [s]; return motor (pos [turns], vel [turns/s], Iq [A]).

        ``armed`` is true while current flows: in CLOSED_LOOP_CONTROL the plant should track
        ``input_pos_turns`` with at most ``current_lim_a``; during an encoder offset
        calibration ``input_pos_turns`` is the open-loop scan's rotor angle and
        ``current_lim_a`` the calibration current.  When false, no current flows.  Iq is the
        current in the encoder's frame (torque / Kt).  A physics-backed plant stores the
        target for its simulator and returns the latest simulated joint state in motor units.
        """
        ...


@dataclass
class PDMotorPlant:
    """Second-order position loop: the default emulated motor (motor-side units).

    Tracks the target with natural frequency ``omega_n`` and damping ``zeta``; the current is
    what that needs, ``Iq = (J·2π·acc + load) / Kt``, clamped to the current limit.  The load
    torque acts only while armed (the emulator has no joint stops); when idle, viscous
    friction stops the motor.
    """

    omega_n: float = 2.0 * math.pi * 10.0  #: [rad/s]
    zeta: float = 0.9
    inertia_kg_m2: float = 1.0e-4  #: rotor + reflected link inertia, motor side
    load_torque_nm: float = 0.0  #: constant motor-side load while armed
    idle_damping_per_s: float = 20.0
    pos: float = 0.0
    vel: float = 0.0
    iq: float = 0.0
    _t: float | None = None

    def _substep(self, dt: float, armed: bool, target: float, lim: float) -> None:
        kt = contract.MOTOR_TORQUE_CONSTANT_NM_PER_A
        j_turn = self.inertia_kg_m2 * 2.0 * math.pi  # N·m per turn/s²
        if armed:
            acc = self.omega_n**2 * (target - self.pos) - 2.0 * self.zeta * self.omega_n * self.vel
            self.iq = min(max((j_turn * acc + self.load_torque_nm) / kt, -lim), lim)
            acc = (kt * self.iq - self.load_torque_nm) / j_turn
        else:
            self.iq = 0.0
            acc = -self.idle_damping_per_s * self.vel
        self.vel += acc * dt
        self.pos += self.vel * dt

    def advance(
        self, now: float, armed: bool, input_pos_turns: float, current_lim_a: float
    ) -> tuple[float, float, float]:
        if self._t is None:
            self._t = now
        gap = now - self._t
        self._t = now
        settle_after = 0.2  # [s]: older history has settled; integrate only the last part
        if gap > settle_after:
            self.vel = 0.0
            if armed:
                self.pos = input_pos_turns
            gap = settle_after
        n = max(1, math.ceil(gap / 1.0e-3))
        dt = gap / n
        if dt > 0.0:
            for _ in range(n):
                self._substep(dt, armed, input_pos_turns, current_lim_a)
        return self.pos, self.vel, self.iq


# ---------------------------------------------------------------------------------------
# Configuration (firmware defaults; saved by save_configuration, restored at boot)
# ---------------------------------------------------------------------------------------
@dataclass
class MotorCfg:
    """``motor.config`` (``motor.hpp`` ``Motor::Config_t`` defaults)."""

    pre_calibrated: bool = False
    pole_pairs: int = 7
    calibration_current: float = 10.0
    torque_constant: float = 0.04
    current_lim: float = 10.0
    motor_type: int = 0


@dataclass
class EncoderCfg:
    """``encoder.config`` (``encoder.hpp`` ``Encoder::Config_t`` defaults)."""

    mode: int = 0
    use_index: bool = False
    pre_calibrated: bool = False
    cpr: int = 8192
    direction: int = 0
    bandwidth: float = 1000.0
    calib_range: float = 0.02
    calib_scan_distance: float = 16.0 * math.pi
    calib_scan_omega: float = 4.0 * math.pi


@dataclass
class ControllerCfg:
    """``controller.config`` (``controller.hpp`` ``Controller::Config_t`` defaults)."""

    control_mode: int = enums.CONTROL_MODE_POSITION_CONTROL
    input_mode: int = enums.INPUT_MODE_PASSTHROUGH
    pos_gain: float = 20.0
    vel_gain: float = 1.0 / 6.0
    vel_integrator_gain: float = 2.0 / 6.0
    vel_limit: float = 2.0
    input_filter_bandwidth: float = 2.0


@dataclass
class AxisCfg:
    """``axis.config`` (``axis.hpp`` ``Axis::Config_t`` defaults)."""

    enable_watchdog: bool = False
    watchdog_timeout: float = 0.0
    startup_motor_calibration: bool = False
    startup_encoder_index_search: bool = False
    startup_encoder_offset_calibration: bool = False
    startup_closed_loop_control: bool = False
    startup_homing: bool = False
    enable_step_dir: bool = False
    step_dir_always_on: bool = False
    enable_sensorless_mode: bool = False


@dataclass
class BoardCfg:
    """``config`` of the board (``odrive_main.h``; 0.47 Ω: ``board.h`` for a 24 V V3.5)."""

    brake_resistance: float = 0.47
    enable_brake_resistor: bool = False
    dc_max_negative_current: float = -0.01


_SECTIONS = ("motor", "encoder", "controller", "config")
_SECTION_TYPES = (MotorCfg, EncoderCfg, ControllerCfg)


@dataclass
class _Scan:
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


@dataclass
class _Spin:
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


@dataclass
class _AxisSim:
    """Firmware state of one axis (no latency: this is the inside of the board)."""

    plant: AxisPlant
    wiring: int = 1  #: +1: a rising electrical phase turns the rotor to rising counts
    rotor_phase_rad: float = 0.0  #: rotor electrical angle at count 0
    encoder_connected: bool = True
    motor: MotorCfg = field(default_factory=MotorCfg)
    encoder: EncoderCfg = field(default_factory=EncoderCfg)
    controller: ControllerCfg = field(default_factory=ControllerCfg)
    config: AxisCfg = field(default_factory=AxisCfg)
    current_state: int = IDLE
    request: int | None = None
    request_t: float = 0.0
    chain: list[int] = field(default_factory=list)
    state_end: float | None = None
    scan: _Scan | _Spin | None = None
    error: int = 0
    motor_error: int = 0
    encoder_error: int = 0
    controller_error: int = 0
    input_pos: float = 0.0
    pos_setpoint: float = 0.0
    vel_setpoint: float = 0.0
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


def _wrap_pm_pi(x: float) -> float:
    return (x + math.pi) % (2.0 * math.pi) - math.pi


class EmulatedBoard:
    """One emulated ODrive V3.5 (firmware 0.5.x) with two axes.

    ``calibrated``: the stored configuration is what ``odrive_setup --apply --calibrate``
    leaves (its ``plan()``, ``motor.config.pre_calibrated``, ``encoder.config.direction`` =
    the wiring); false: firmware defaults.  ``encoder_ready``: an
    offset calibration already ran in this power cycle (a host restart without a reboot);
    false: just powered up.  ``wiring``: per axis, +1 or -1 (phase order vs encoder).
    """

    def __init__(
        self,
        serial: str,
        *,
        latency_s: float = 0.0,
        plants: tuple[AxisPlant, AxisPlant] | None = None,
        clock: Callable[[], float] = time.monotonic,
        wiring: tuple[int, int] = (1, 1),
        calibrated: bool = True,
        encoder_ready: bool = False,
    ) -> None:
        self.serial = format(int(serial, 16), "X")
        self.latency_s = latency_s
        self.clock = clock
        self.lock = threading.RLock()
        self.odrv_error = 0
        self.plugged = True
        self.generation = 0
        self.accesses = 0
        self.reboots = 0
        self.boot_until = -math.inf
        self._unstuck = threading.Event()
        self._unstuck.set()
        plants = plants or (PDMotorPlant(), PDMotorPlant())
        self.axes = [_AxisSim(plant=p, wiring=w) for p, w in zip(plants, wiring, strict=True)]
        self.config = BoardCfg()
        self.brake_armed = False
        if calibrated:
            self._set_up()
        self.saved = self._config_copy()
        self._t = clock()
        self._boot(first=True)
        for ax in self.axes:
            ax.is_ready = encoder_ready
        self._handle: EmulatedODrive | None = None

    # ------------------------------------------------------------------ configuration
    def _set_up(self) -> None:
        """What ``odrive_setup --apply --calibrate`` stores: its plan, the motor calibrated
        (``motor.config.pre_calibrated``) and the direction its offset calibration found."""
        from doggo_hw.odrive_setup import plan

        for path, value in plan().items():
            *parents, leaf = path.split(".")
            obj: Any = self
            for part in parents:
                if part.startswith("axis"):
                    obj = self.axes[int(part[-1])]
                elif not (part == "config" and isinstance(obj, _SECTION_TYPES)):
                    obj = getattr(obj, part)  # motor.config is the _AxisSim's motor section
            if not hasattr(obj, leaf):
                raise AttributeError(f"the emulated board has no {path}")
            setattr(obj, leaf, type(getattr(obj, leaf))(value))
        for ax in self.axes:
            ax.motor.pre_calibrated = True
            ax.encoder.direction = ax.wiring

    def _config_copy(self) -> dict[str, Any]:
        return {
            "board": copy.deepcopy(self.config),
            "axes": [{s: copy.deepcopy(getattr(ax, s)) for s in _SECTIONS} for ax in self.axes],
        }

    def _boot(self, first: bool = False) -> None:
        """Power-up: stored configuration, fresh RAM state (see the module docstring)."""
        now = self._t
        self.config = copy.deepcopy(self.saved["board"])
        self.brake_armed = self.config.enable_brake_resistor
        self.odrv_error = 0
        for ax, saved in zip(self.axes, self.saved["axes"], strict=True):
            for s in _SECTIONS:
                setattr(ax, s, copy.deepcopy(saved[s]))
            ax.error = ax.motor_error = ax.encoder_error = ax.controller_error = 0
            ax.request, ax.chain, ax.state_end, ax.scan = None, [], None, None
            self._set_state(ax, IDLE)
            ax.is_calibrated = ax.motor.pre_calibrated
            ax.is_ready = ax.index_found = False
            ax.wd_deadline = now + ax.config.watchdog_timeout
            if not first:
                ax.origin += ax.pos
                ax.pos = 0.0
            ax.input_pos = ax.pos_setpoint = ax.pos
            ax.chain = self._task_chain(ax, STARTUP)  # axis.hpp: requested at boot
            self._enter(ax, now)

    def _write_config(self, ax: _AxisSim, section: str, attr: str, value: Any) -> None:
        """A configuration write, with the firmware's custom setters."""
        setattr(getattr(ax, section), attr, value)
        if section == "encoder" and attr == "pre_calibrated":
            # encoder.cpp Encoder::check_pre_calibrated (motor_type != ACIM)
            if not ax.is_ready or (ax.encoder.mode == 0 and not ax.index_found):
                ax.encoder.pre_calibrated = False
        elif section == "motor" and attr == "pre_calibrated":
            ax.is_calibrated = ax.is_calibrated or bool(value)  # motor.hpp set_pre_calibrated

    # ------------------------------------------------------------------ firmware behaviour
    def _step(self) -> None:
        """Advance every axis (events, plant) to now (caller holds the lock)."""
        now = self.clock()
        for ax in self.axes:
            self._run_axis(ax, now)
        self._t = now

    def _run_axis(self, ax: _AxisSim, now: float) -> None:
        t, event = self._next_event(ax, now)
        while event is not None:
            t = max(t, ax.t if ax.t is not None else t)
            self._move(ax, t)
            event(ax, t)
            t, event = self._next_event(ax, now)
        self._move(ax, now)

    def _next_event(self, ax: _AxisSim, now: float) -> tuple[float, Callable | None]:
        """The earliest due event of an axis: watchdog expiry, request pickup, state timer."""
        best_t, best = now, None
        if ax.config.enable_watchdog and not ax.error & _WATCHDOG and ax.wd_deadline <= best_t:
            best_t, best = ax.wd_deadline, self._watchdog_expired
        if ax.request is not None and ax.request_t + STATE_PICKUP_S <= best_t:
            best_t, best = ax.request_t + STATE_PICKUP_S, self._pickup
        if ax.state_end is not None and ax.state_end <= best_t:
            best_t, best = ax.state_end, self._state_timer
        return best_t, best

    def _move(self, ax: _AxisSim, t: float) -> None:
        """Advance the input filter and the plant of one axis to ``t``."""
        closed = ax.current_state == CLOSED
        lim = ax.motor.current_lim
        if ax.scan is not None:
            scan_a = ax.scan.current_a
            lim = ax.motor.calibration_current if scan_a is None else scan_a
            armed, target = True, ax.scan.target(t)
        elif closed:
            self._filter(ax, t)
            armed, target = True, ax.pos_setpoint
        else:
            armed, target = False, ax.input_pos
        pos, vel, iq = ax.plant.advance(t, armed, target + ax.origin, lim)
        if ax.encoder_connected:
            ax.pos, ax.vel = pos - ax.origin, vel
        ax.iq = ax.motor_direction * iq if closed else 0.0
        ax.t = t

    @staticmethod
    def _filter(ax: _AxisSim, t: float) -> None:
        """``controller.cpp`` ``Controller::update``: INPUT_MODE_POS_FILTER (else passthrough)."""
        if ax.controller.input_mode != enums.INPUT_MODE_POS_FILTER:
            ax.pos_setpoint, ax.vel_setpoint = ax.input_pos, 0.0
            return
        bw = min(ax.controller.input_filter_bandwidth, 0.25 * 8000.0)
        ki, kp = 2.0 * bw, bw * bw
        gap = t - ax.t if ax.t is not None else 0.0
        n = min(math.ceil(gap / 1.0e-3), 5000)
        dt = gap / n if n > 0 else 0.0
        for _ in range(n):
            accel = kp * (ax.input_pos - ax.pos_setpoint) - ki * ax.vel_setpoint
            ax.vel_setpoint += dt * accel
            ax.pos_setpoint += dt * ax.vel_setpoint

    @staticmethod
    def _set_state(ax: _AxisSim, state: int) -> None:
        if ax.current_state != state:
            ax.current_state = state
            ax.state_log.append(state)

    def _watchdog_expired(self, ax: _AxisSim, t: float) -> None:
        ax.error |= _WATCHDOG
        if ax.current_state in _ARMED_STATES:
            self._fail(ax)

    def _pickup(self, ax: _AxisSim, t: float) -> None:
        """``axis.cpp`` ``run_state_machine_loop``: load the task chain of the request."""
        req, ax.request = ax.request, None
        ax.error &= ~enums.AXIS_ERROR_INVALID_STATE
        ax.chain = self._task_chain(ax, cast(int, req))  # picked up only while a request is set
        self._enter(ax, t)

    @staticmethod
    def _task_chain(ax: _AxisSim, req: int) -> list[int]:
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
                (cfg.startup_homing, HOMING),
                (cfg.startup_closed_loop_control, CLOSED),
            )
            return [state for on, state in steps if on] + [IDLE]
        if req == FULL_CAL:
            return [MOTOR_CAL, *([INDEX_SEARCH] if use_index else []), OFFSET_CAL, IDLE]
        return [req, IDLE]

    def _fail(self, ax: _AxisSim, invalid: bool = False) -> None:
        """A state failed: the chain is dropped and the axis goes IDLE."""
        if invalid:
            ax.error |= enums.AXIS_ERROR_INVALID_STATE
        ax.chain, ax.scan, ax.state_end = [], None, None
        self._set_state(ax, IDLE)

    def _done(self, ax: _AxisSim, t: float) -> None:
        """A state succeeded: on to the next of the chain."""
        ax.scan, ax.state_end = None, None
        ax.chain = ax.chain[1:]
        self._enter(ax, t)

    def _enter(self, ax: _AxisSim, t: float) -> None:
        state = ax.chain[0] if ax.chain else IDLE
        ax.state_end = None
        if state != IDLE and state not in _ARMED_STATES:
            self._fail(ax, invalid=True)  # not emulated (index search, homing, ...)
            return
        self._set_state(ax, state)
        if state == IDLE:
            ax.chain = []
        elif state == CLOSED:
            self._enter_closed_loop(ax, t)
        elif not ax.is_calibrated and state in (OFFSET_CAL, INDEX_SEARCH):
            self._fail(ax, invalid=True)
        elif not self._arm_motor(ax):
            self._fail(ax)
        elif state == MOTOR_CAL:
            ax.state_end = t + MOTOR_CALIBRATION_S
        elif state == INDEX_SEARCH:
            self._start_index_search(ax, t)
        else:
            self._start_scan(ax, t)

    def _arm_motor(self, ax: _AxisSim) -> bool:
        """``motor.cpp`` ``Motor::arm`` (brake resistor) and the disarm of ``control_loop_cb``."""
        if self.config.enable_brake_resistor and not self.brake_armed:
            ax.motor_error |= enums.MOTOR_ERROR_BRAKE_RESISTOR_DISARMED
            return False
        return ax.error == 0

    def _enter_closed_loop(self, ax: _AxisSim, t: float) -> None:
        """``axis.cpp``: refused (INVALID_STATE) only without ``motor.is_calibrated`` or with
        ``encoder.config.direction`` 0; a motor, encoder or controller error left from before
        does not stop it (``Motor::arm`` does not look at them); an axis error disarms it at
        once (``main.cpp`` ``control_loop_cb``: ``Axis::do_checks`` is ``check_for_errors``,
        the axis's own error word only)."""
        if not ax.is_calibrated or ax.encoder.direction == 0:
            self._fail(ax, invalid=True)
            return
        ax.wd_deadline = t + ax.config.watchdog_timeout
        ax.input_pos = ax.pos_setpoint = ax.pos
        ax.vel_setpoint = 0.0
        ax.motor_direction = ax.encoder.direction
        if not self._arm_motor(ax):
            self._fail(ax)
        elif not ax.is_ready:
            ax.motor_error |= enums.MOTOR_ERROR_UNKNOWN_PHASE_ESTIMATE
            self._fail(ax)

    def _start_index_search(self, ax: _AxisSim, t: float) -> None:
        """``encoder.cpp`` ``Encoder::run_index_search``: sets ``use_index``, clears
        ``index_found`` and spins the rotor open loop (``Axis::default_calibration``); with no
        index pulse it ends, successfully, after the lock-in's finish distance."""
        ax.encoder.use_index = True
        ax.index_found = False
        per_rad = 1.0 / (2.0 * math.pi * POLE_PAIRS)  # rotor turns per electrical rad
        sign = ax.wiring * per_rad
        ax.scan = _Spin(t0=t, p0=ax.pos, accel=sign * LOCKIN_ACCEL, vel=sign * LOCKIN_VEL)
        ramp = LOCKIN_VEL / LOCKIN_ACCEL
        ax.state_end = t + ramp + (LOCKIN_DISTANCE - 0.5 * LOCKIN_VEL * ramp) / LOCKIN_VEL

    def _start_scan(self, ax: _AxisSim, t: float) -> None:
        enc = ax.encoder
        if enc.use_index and not ax.index_found:
            ax.encoder_error |= enums.ENCODER_ERROR_INDEX_NOT_FOUND_YET
            self._fail(ax)
            return
        per_rad = 1.0 / (2.0 * math.pi * POLE_PAIRS)  # rotor turns per electrical rad
        theta0 = _wrap_pm_pi(-enc.calib_scan_distance / 2.0)
        angle = ax.wiring * 2.0 * math.pi * POLE_PAIRS * ax.pos + ax.rotor_phase_rad
        p_lock = ax.pos + ax.wiring * _wrap_pm_pi(theta0 - angle) * per_rad
        omega = enc.calib_scan_omega
        duration = enc.calib_scan_distance / omega if omega > 0.0 else math.inf
        speed = ax.wiring * omega * per_rad
        ax.scan = _Scan(t0=t, p_lock=p_lock, speed=speed, duration=duration)
        ax.state_end = t + OFFSET_LOCK_S

    def _state_timer(self, ax: _AxisSim, t: float) -> None:
        if ax.current_state == MOTOR_CAL:
            ax.is_calibrated = True  # motor.cpp Motor::run_calibration
            self._done(ax, t)
            return
        if ax.current_state == INDEX_SEARCH:  # finish_on_distance; the index never came
            self._done(ax, t)
            return
        scan = cast(_Scan, ax.scan)  # the offset scan: the other timed states returned above
        count = ax.pos * ax.encoder.cpr
        scan.phase += 1
        if scan.phase == 1:  # end of the lock: scan forward
            scan.init_count = count
            ax.state_end = t + scan.duration
        elif scan.phase == 2:  # end of the forward scan: check the response and direction
            if abs(count - scan.init_count) <= 8:
                ax.encoder_error |= enums.ENCODER_ERROR_NO_RESPONSE
                self._fail(ax)
                return
            ax.encoder.direction = 1 if count > scan.init_count else -1
            ax.state_end = t + scan.duration
        else:
            ax.is_ready = True
            self._done(ax, t)

    def _request_state(self, ax: _AxisSim, state: int) -> None:
        if state != enums.AXIS_STATE_UNDEFINED:
            ax.request, ax.request_t = state, self._t

    def _access(self, generation: int) -> None:
        """One USB round trip of the handle of ``generation``: latency, liveness, time."""
        if self.latency_s > 0.0:
            time.sleep(self.latency_s)
        while not self._unstuck.is_set():  # stuck link: wait for unstick_link() or an unplug
            self._check(generation)
            self._unstuck.wait(0.01)
        self._check(generation)
        with self.lock:
            self.accesses += 1
            self._step()

    def _check(self, generation: int) -> None:
        if not self.plugged or generation != self.generation:
            raise ObjectLostError()

    def _save(self) -> bool:
        """``main.cpp`` ``ODrive::save_configuration``: refused while armed, else reboot."""
        if any(ax.current_state in _ARMED_STATES for ax in self.axes):
            return False
        self.saved = self._config_copy()
        self.reboot()
        return True

    def _clear_errors(self) -> None:
        """``main.cpp`` ``ODrive::clear_errors`` (also arms the brake resistor if enabled)."""
        self.odrv_error = 0
        for ax in self.axes:
            ax.error = ax.motor_error = ax.encoder_error = ax.controller_error = 0
        if self.config.enable_brake_resistor:
            self.brake_armed = True

    # ------------------------------------------------------------------ test / sim controls
    def available(self) -> bool:
        """Whether a finder would see the board now (plugged and booted)."""
        return self.plugged and self.clock() >= self.boot_until

    def handle(self) -> EmulatedODrive:
        """The live fibre-like object (None-equivalent is :attr:`plugged` false)."""
        with self.lock:
            if self._handle is None or self._handle._gen != self.generation:
                self._handle = EmulatedODrive(self, self.generation)
            return self._handle

    def unplug(self) -> None:
        """USB gone: the current handle is dead for good; the firmware keeps running."""
        with self.lock:
            self._step()
            self.plugged = False

    def replug(self, reboot: bool = False) -> None:
        """USB back: a new handle; ``reboot`` also power-cycles the board (see ``_boot``)."""
        with self.lock:
            self._step()
            self.generation += 1
            self.plugged = True
            if reboot:
                self._boot()

    def reboot(self) -> None:
        """The firmware resets: handle lost, configuration reloaded, back after ``BOOT_S``."""
        with self.lock:
            self._step()
            self.generation += 1
            self.reboots += 1
            self.boot_until = self.clock() + BOOT_S
            self._boot()

    def stick_link(self) -> None:
        """Every access from now on blocks (a libfibre read that never returns)."""
        self._unstuck.clear()

    def unstick_link(self) -> None:
        """Blocked accesses complete again."""
        self._unstuck.set()

    def inject_error(
        self,
        axis: int,
        *,
        axis_error: int = 0,
        motor_error: int = 0,
        encoder_error: int = 0,
        controller_error: int = 0,
    ) -> None:
        """Raise firmware errors on one axis (it drops to IDLE)."""
        with self.lock:
            self._step()
            ax = self.axes[axis]
            ax.error |= axis_error
            ax.motor_error |= motor_error
            ax.encoder_error |= encoder_error
            ax.controller_error |= controller_error
            if ax.any_error():
                self._fail(ax)

    def snapshot(self, axis: int) -> dict[str, Any]:
        """Inside view of one axis now (no latency, works while unplugged)."""
        with self.lock:
            self._step()
            ax = self.axes[axis]
            return {
                "current_state": ax.current_state,
                "error": ax.error,
                "motor_error": ax.motor_error,
                "encoder_error": ax.encoder_error,
                "controller_error": ax.controller_error,
                "input_pos": ax.input_pos,
                "pos": ax.pos,
                "vel": ax.vel,
                "iq": ax.iq,
                "enable_watchdog": ax.config.enable_watchdog,
                "watchdog_timeout": ax.config.watchdog_timeout,
                "feeds": ax.feeds,
                "control_mode": ax.controller.control_mode,
                "input_mode": ax.controller.input_mode,
                "input_filter_bandwidth": ax.controller.input_filter_bandwidth,
                "current_lim": ax.motor.current_lim,
                "is_ready": ax.is_ready,
                "is_calibrated": ax.is_calibrated,
                "direction": ax.encoder.direction,
                "calib_scan_distance": ax.encoder.calib_scan_distance,
                "state_log": list(ax.state_log),
            }


# ---------------------------------------------------------------------------------------
# The fibre-like object tree
# ---------------------------------------------------------------------------------------
class _Prop:
    """A remote property: each get/set is one round trip to the board."""

    def __init__(self, attr: str, *, writable: bool = True, cast: Callable | None = None) -> None:
        self.attr = attr
        self.writable = writable
        self.cast = cast

    def __get__(self, obj: _Node | None, owner: type) -> Any:
        if obj is None:
            return self
        obj._board._access(obj._gen)
        with obj._board.lock:
            return getattr(obj._target(), self.attr)

    def __set__(self, obj: _Node, value: Any) -> None:
        obj._board._access(obj._gen)
        if not self.writable:
            raise AttributeError("this attribute cannot be written to")
        value = self.cast(value) if self.cast else value
        with obj._board.lock:
            obj._on_write(self.attr, value)


class _Child:
    """A sub-object: free to access, but dead once the handle is lost."""

    def __init__(self, factory: Callable[[_Node], _Node]) -> None:
        self.factory = factory
        self.name = ""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = "_child_" + name

    def __get__(self, obj: _Node | None, owner: type) -> Any:
        if obj is None:
            return self
        obj._board._check(obj._gen)
        child = obj.__dict__.get(self.name)
        if child is None:
            child = self.factory(obj)
            obj.__dict__[self.name] = child
        return child

    def __set__(self, obj: _Node, value: Any) -> None:
        raise AttributeError("this attribute cannot be written to")


class _Node:
    """Base of every emulated remote object (sealed like fibre's RemoteObject)."""

    # Set through object.__setattr__ (the node is sealed); declared here for the type checker.
    # ``_axis`` is None only on the board-level nodes, which never index ``_board.axes``.
    _board: EmulatedBoard
    _gen: int
    _axis: int

    def __init__(self, board: EmulatedBoard, gen: int, axis: int | None = None) -> None:
        object.__setattr__(self, "_board", board)
        object.__setattr__(self, "_gen", gen)
        object.__setattr__(self, "_axis", axis)

    def __setattr__(self, key: str, value: Any) -> None:
        if not isinstance(getattr(type(self), key, None), _Prop | _Child):
            raise AttributeError(f"Attribute {key} not found")
        object.__setattr__(self, key, value)

    def _target(self) -> Any:
        return self._board.axes[self._axis]

    def _on_write(self, attr: str, value: Any) -> None:
        setattr(self._target(), attr, value)

    def _call(self) -> _AxisSim:
        self._board._access(self._gen)
        return self._board.axes[self._axis]

    def _child(self, cls: type[_Node]) -> _Node:
        return cls(self._board, self._gen, self._axis)


class _ConfigNode(_Node):
    """An axis ``*.config`` object: one property per field of its section's dataclass."""

    _section = ""

    def _target(self) -> Any:
        return getattr(self._board.axes[self._axis], self._section)

    def _on_write(self, attr: str, value: Any) -> None:
        self._board._write_config(self._board.axes[self._axis], self._section, attr, value)


_CASTS = {"bool": bool, "int": int, "float": float}


def _config_node(name: str, section: str, cfg: type) -> type[_Node]:
    """A config node class with a cast property per field of the dataclass ``cfg``."""
    props = {f.name: _Prop(f.name, cast=_CASTS[str(f.type)]) for f in dataclasses.fields(cfg)}
    return type(name, (_ConfigNode,), {"_section": section, **props})


_MotorConfig = _config_node("_MotorConfig", "motor", MotorCfg)
_EncoderConfig = _config_node("_EncoderConfig", "encoder", EncoderCfg)
_ControllerConfig = _config_node("_ControllerConfig", "controller", ControllerCfg)
_AxisConfigNode = _config_node("_AxisConfigNode", "config", AxisCfg)


class _CurrentControl(_Node):
    Iq_measured = _Prop("iq", writable=False)


class _Motor(_Node):
    error = _Prop("motor_error", cast=int)
    is_calibrated = _Prop("is_calibrated", writable=False)
    current_control = _Child(lambda p: p._child(_CurrentControl))
    config = _Child(lambda p: p._child(_MotorConfig))


class _Encoder(_Node):
    error = _Prop("encoder_error", cast=int)
    pos_estimate = _Prop("pos", writable=False)
    vel_estimate = _Prop("vel", writable=False)
    is_ready = _Prop("is_ready", writable=False)
    index_found = _Prop("index_found", writable=False)
    config = _Child(lambda p: p._child(_EncoderConfig))


class _Controller(_Node):
    error = _Prop("controller_error", cast=int)
    input_pos = _Prop("input_pos", cast=float)
    config = _Child(lambda p: p._child(_ControllerConfig))


class _Axis(_Node):
    error = _Prop("error", cast=int)
    current_state = _Prop("current_state", writable=False)
    requested_state = _Prop("requested_state", cast=int)
    motor = _Child(lambda p: p._child(_Motor))
    encoder = _Child(lambda p: p._child(_Encoder))
    controller = _Child(lambda p: p._child(_Controller))
    config = _Child(lambda p: p._child(_AxisConfigNode))

    def _on_write(self, attr: str, value: Any) -> None:
        ax = self._target()
        if attr == "requested_state":
            self._board._request_state(ax, value)
        else:
            setattr(ax, attr, value)

    def watchdog_feed(self) -> None:
        """Reset this axis's watchdog timer."""
        ax = self._call()
        with self._board.lock:
            ax.wd_deadline = self._board.clock() + ax.config.watchdog_timeout
            ax.feeds += 1


class _BoardConfigNode(_Node):
    brake_resistance = _Prop("brake_resistance", cast=float)
    enable_brake_resistor = _Prop("enable_brake_resistor", cast=bool)
    dc_max_negative_current = _Prop("dc_max_negative_current", cast=float)

    def _target(self) -> Any:
        return self._board.config


class EmulatedODrive(_Node):
    """What ``odrive.find_any`` returns, for an :class:`EmulatedBoard`."""

    error = _Prop("odrv_error", cast=int)
    serial_number = _Prop("serial_int", writable=False)
    vbus_voltage = _Prop("vbus", writable=False)
    config = _Child(lambda p: _BoardConfigNode(p._board, p._gen))
    axis0 = _Child(lambda p: _Axis(p._board, p._gen, 0))
    axis1 = _Child(lambda p: _Axis(p._board, p._gen, 1))

    def _target(self) -> Any:
        return _BoardView(self._board)

    def _on_write(self, attr: str, value: Any) -> None:
        setattr(self._board, attr, value)

    def clear_errors(self) -> None:
        """Clear the errors of the board and of both axes (and arm the brake resistor)."""
        self._board._access(self._gen)
        with self._board.lock:
            self._board._clear_errors()

    def save_configuration(self) -> bool:
        """False while armed; otherwise the board saves and reboots: ObjectLostError."""
        self._board._access(self._gen)
        with self._board.lock:
            if not self._board._save():
                return False
        raise ObjectLostError()

    def reboot(self) -> None:
        """Reboot the board (the call never returns: ObjectLostError)."""
        self._board._access(self._gen)
        self._board.reboot()
        raise ObjectLostError()


@dataclass
class _BoardView:
    board: EmulatedBoard

    @property
    def odrv_error(self) -> int:
        return self.board.odrv_error

    @property
    def serial_int(self) -> int:
        return int(self.board.serial, 16)

    @property
    def vbus(self) -> float:
        return 24.0


# ---------------------------------------------------------------------------------------
# Discovery
# ---------------------------------------------------------------------------------------
class EmulatedRig:
    """A set of emulated boards plus a finder with the bridge's discovery signature.

    ``wiring``: serial -> per-axis wiring (default +1, +1); ``board_kw`` go to every
    :class:`EmulatedBoard` (``calibrated``, ``encoder_ready``).
    """

    def __init__(
        self,
        serials: Iterable[str],
        *,
        latency_s: float = 0.0,
        plant_factory: Callable[[str, int], AxisPlant] | None = None,
        clock: Callable[[], float] = time.monotonic,
        poll_s: float = 0.01,
        wiring: Mapping[str, tuple[int, int]] | None = None,
        **board_kw: Any,
    ) -> None:
        self.boards: dict[str, EmulatedBoard] = {}
        wiring = {format(int(k, 16), "X"): v for k, v in (wiring or {}).items()}
        for s in serials:
            key = format(int(s, 16), "X")
            plants = (plant_factory(key, 0), plant_factory(key, 1)) if plant_factory else None
            self.boards[key] = EmulatedBoard(
                key,
                latency_s=latency_s,
                plants=plants,
                clock=clock,
                wiring=wiring.get(key, (1, 1)),
                **board_kw,
            )
        self.poll_s = poll_s

    def finder(self, serial: str, cancellation_token: Event) -> EmulatedODrive | None:
        """Block until board ``serial`` is plugged (its handle) or the token is set (None).

        Same contract as ``odrive.find_any(serial_number=..., cancellation_token=...)``.
        """
        key = format(int(serial, 16), "X")
        while not cancellation_token.is_set():
            board = self.boards.get(key)
            if board is not None and board.available():
                return board.handle()
            time.sleep(self.poll_s)
        return None

    def set_latency(self, latency_s: float) -> None:
        """Per-access latency of every board [s]."""
        for b in self.boards.values():
            b.latency_s = latency_s
