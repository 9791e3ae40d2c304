"""Emulated ODrive V3.5 boards with the odrive 0.5.x object tree, for tests and sim rigs.

An :class:`EmulatedBoard` is the hardware (two axes, their state machines, watchdogs and a
plant per axis); :meth:`EmulatedBoard.handle` gives the object a ``find_any`` would return
(:class:`EmulatedODrive`), with the firmware's attribute names: ``serial_number``, ``error``,
``clear_errors()``, ``axis0/axis1`` with ``requested_state``, ``current_state``, ``error``,
``watchdog_feed()``, ``config.enable_watchdog/watchdog_timeout``, ``motor.error``,
``motor.is_calibrated``, ``motor.config.current_lim``, ``motor.current_control.Iq_measured``,
``encoder.pos_estimate/vel_estimate/error/is_ready``, ``controller.error``,
``controller.input_pos``, ``controller.config.control_mode/input_mode``.

Behaviour copied from the 0.5.x firmware's documented semantics:
- every property access costs ``latency_s`` (one USB round trip); sub-object access is free;
- unknown attributes cannot be set (fibre objects are sealed), read-only ones raise;
- once ``config.enable_watchdog`` is true the watchdog is checked in every state: expiry sets
  ``AXIS_ERROR_WATCHDOG_TIMER_EXPIRED`` and drops the axis to IDLE;
- a closed-loop request with any error present leaves the axis in IDLE;
- any injected error drops the axis to IDLE;
- after :meth:`EmulatedBoard.unplug` every access to that handle raises
  ``fibre.ObjectLostError`` forever (as a dead fibre object does); :meth:`replug` makes a new
  handle, which the finder then returns.  The board itself keeps running while unplugged.

Time is advanced lazily at every access (no threads).  The motion of each axis comes from a
plant (:class:`AxisPlant`): by default :class:`PDMotorPlant`, a second-order position loop
with current limit; a physics simulator can pass its own plant per axis.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol

import odrive
from odrive import enums
from odrive.utils import Event

from doggo_policy import contract

#: The exception a dead fibre object raises on access (``fibre.ObjectLostError``).
ObjectLostError: type[Exception] = odrive.fibre.ObjectLostError


class AxisPlant(Protocol):
    """What moves one motor: called at every access of its board with the board's clock."""

    def advance(
        self, now: float, armed: bool, input_pos_turns: float, current_lim_a: float
    ) -> tuple[float, float, float]:
        """Bring the axis to time ``now`` [s]; return motor (pos [turns], vel [turns/s], Iq [A]).

        ``armed`` is true in CLOSED_LOOP_CONTROL, when the plant should track
        ``input_pos_turns`` with at most ``current_lim_a``; when false, no current flows.
        A physics-backed plant stores the target for its simulator and returns the latest
        simulated joint state converted to motor units.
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


@dataclass
class _AxisSim:
    """Firmware state of one axis (no latency: this is the inside of the board)."""

    plant: AxisPlant
    current_state: int = enums.AXIS_STATE_IDLE
    requested_state: int = enums.AXIS_STATE_UNDEFINED
    error: int = 0
    motor_error: int = 0
    encoder_error: int = 0
    controller_error: int = 0
    input_pos: float = 0.0
    control_mode: int = enums.CONTROL_MODE_POSITION_CONTROL
    input_mode: int = enums.INPUT_MODE_PASSTHROUGH
    current_lim: float = 10.0  # firmware default
    enable_watchdog: bool = False
    watchdog_timeout: float = 0.0
    last_feed: float = 0.0
    is_ready: bool = True  # encoder offset calibrated
    is_calibrated: bool = True  # motor calibrated
    pos: float = 0.0
    vel: float = 0.0
    iq: float = 0.0
    feeds: int = 0
    state_log: list[int] = field(default_factory=list)

    def any_error(self) -> bool:
        return bool(self.error or self.motor_error or self.encoder_error or self.controller_error)


class EmulatedBoard:
    """One emulated ODrive V3.5 (firmware 0.5.x) with two axes."""

    def __init__(
        self,
        serial: str,
        *,
        latency_s: float = 0.0,
        plants: tuple[AxisPlant, AxisPlant] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.serial = format(int(serial, 16), "X")
        self.latency_s = latency_s
        self.clock = clock
        self.lock = threading.RLock()
        self.odrv_error = 0
        self.plugged = True
        self.generation = 0
        self.accesses = 0
        plants = plants or (PDMotorPlant(), PDMotorPlant())
        self.axes = [_AxisSim(plant=p) for p in plants]
        self._t = clock()
        self._handle: EmulatedODrive | None = None

    # ------------------------------------------------------------------ firmware behaviour
    def _step(self) -> None:
        """Advance watchdogs and plants to now (caller holds the lock)."""
        now = self.clock()
        for ax in self.axes:
            armed = ax.current_state == enums.AXIS_STATE_CLOSED_LOOP_CONTROL
            if ax.enable_watchdog and now - ax.last_feed > ax.watchdog_timeout:
                expiry = ax.last_feed + ax.watchdog_timeout
                if armed and expiry > self._t:
                    self._advance(ax, expiry, True)
                ax.error |= enums.AXIS_ERROR_WATCHDOG_TIMER_EXPIRED
                self._set_state(ax, enums.AXIS_STATE_IDLE)
                armed = False
            self._advance(ax, now, armed)
        self._t = now

    @staticmethod
    def _advance(ax: _AxisSim, t: float, armed: bool) -> None:
        ax.pos, ax.vel, ax.iq = ax.plant.advance(t, armed, ax.input_pos, ax.current_lim)

    @staticmethod
    def _set_state(ax: _AxisSim, state: int) -> None:
        if ax.current_state != state:
            ax.current_state = state
            ax.state_log.append(state)

    def _request_state(self, ax: _AxisSim, state: int) -> None:
        ax.requested_state = enums.AXIS_STATE_UNDEFINED  # consumed by the state machine
        if state == enums.AXIS_STATE_CLOSED_LOOP_CONTROL:
            if not (ax.is_ready and ax.is_calibrated):
                ax.error |= enums.AXIS_ERROR_INVALID_STATE
            if ax.any_error():
                self._set_state(ax, enums.AXIS_STATE_IDLE)
                return
            self._set_state(ax, state)
        elif state == enums.AXIS_STATE_IDLE:
            self._set_state(ax, state)
        else:
            ax.error |= enums.AXIS_ERROR_INVALID_STATE
            self._set_state(ax, enums.AXIS_STATE_IDLE)

    def _access(self, generation: int) -> None:
        """One USB round trip of the handle of ``generation``: latency, liveness, time."""
        if self.latency_s > 0.0:
            time.sleep(self.latency_s)
        self._check(generation)
        with self.lock:
            self.accesses += 1
            self._step()

    def _check(self, generation: int) -> None:
        if not self.plugged or generation != self.generation:
            raise ObjectLostError()

    # ------------------------------------------------------------------ test / sim controls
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
        """USB back: a new handle; ``reboot`` also resets errors, states and the watchdog."""
        with self.lock:
            self._step()
            self.generation += 1
            self.plugged = True
            if reboot:
                self.odrv_error = 0
                for ax in self.axes:
                    ax.error = ax.motor_error = ax.encoder_error = ax.controller_error = 0
                    ax.enable_watchdog = False
                    self._set_state(ax, enums.AXIS_STATE_IDLE)

    def inject_error(
        self,
        axis: int,
        *,
        axis_error: int = 0,
        motor_error: int = 0,
        encoder_error: int = 0,
        controller_error: int = 0,
    ) -> None:
        """Raise firmware errors on one axis (it drops to IDLE, as the firmware does)."""
        with self.lock:
            self._step()
            ax = self.axes[axis]
            ax.error |= axis_error
            ax.motor_error |= motor_error
            ax.encoder_error |= encoder_error
            ax.controller_error |= controller_error
            if ax.any_error():
                self._set_state(ax, enums.AXIS_STATE_IDLE)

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
                "enable_watchdog": ax.enable_watchdog,
                "watchdog_timeout": ax.watchdog_timeout,
                "feeds": ax.feeds,
                "control_mode": ax.control_mode,
                "input_mode": ax.input_mode,
                "current_lim": ax.current_lim,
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


class _CurrentControl(_Node):
    Iq_measured = _Prop("iq", writable=False)


class _MotorConfig(_Node):
    current_lim = _Prop("current_lim", cast=float)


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


class _ControllerConfig(_Node):
    control_mode = _Prop("control_mode", cast=int)
    input_mode = _Prop("input_mode", cast=int)


class _Controller(_Node):
    error = _Prop("controller_error", cast=int)
    input_pos = _Prop("input_pos", cast=float)
    config = _Child(lambda p: p._child(_ControllerConfig))


class _AxisConfigNode(_Node):
    enable_watchdog = _Prop("enable_watchdog", cast=bool)
    watchdog_timeout = _Prop("watchdog_timeout", cast=float)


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
            ax.last_feed = self._board.clock()
            ax.feeds += 1


class EmulatedODrive(_Node):
    """What ``odrive.find_any`` returns, for an :class:`EmulatedBoard`."""

    error = _Prop("odrv_error", cast=int)
    serial_number = _Prop("serial_int", writable=False)
    vbus_voltage = _Prop("vbus", writable=False)
    axis0 = _Child(lambda p: _Axis(p._board, p._gen, 0))
    axis1 = _Child(lambda p: _Axis(p._board, p._gen, 1))

    def _target(self) -> Any:
        return _BoardView(self._board)

    def _on_write(self, attr: str, value: Any) -> None:
        setattr(self._board, attr, value)

    def clear_errors(self) -> None:
        """Clear the errors of the board and of both axes (and their sub-modules)."""
        self._board._access(self._gen)
        with self._board.lock:
            self._board.odrv_error = 0
            for ax in self._board.axes:
                ax.error = ax.motor_error = ax.encoder_error = ax.controller_error = 0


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
    """A set of emulated boards plus a finder with the bridge's discovery signature."""

    def __init__(
        self,
        serials: Iterable[str],
        *,
        latency_s: float = 0.0,
        plant_factory: Callable[[str, int], AxisPlant] | None = None,
        clock: Callable[[], float] = time.monotonic,
        poll_s: float = 0.01,
    ) -> None:
        self.boards: dict[str, EmulatedBoard] = {}
        for s in serials:
            key = format(int(s, 16), "X")
            plants = (plant_factory(key, 0), plant_factory(key, 1)) if plant_factory else None
            self.boards[key] = EmulatedBoard(key, latency_s=latency_s, plants=plants, clock=clock)
        self.poll_s = poll_s

    def finder(self, serial: str, cancellation_token: Event) -> EmulatedODrive | None:
        """Block until board ``serial`` is plugged (its handle) or the token is set (None).

        Same contract as ``odrive.find_any(serial_number=..., cancellation_token=...)``.
        """
        key = format(int(serial, 16), "X")
        while not cancellation_token.is_set():
            board = self.boards.get(key)
            if board is not None and board.plugged:
                return board.handle()
            time.sleep(self.poll_s)
        return None

    def set_latency(self, latency_s: float) -> None:
        """Per-access latency of every board [s]."""
        for b in self.boards.values():
            b.latency_s = latency_s
