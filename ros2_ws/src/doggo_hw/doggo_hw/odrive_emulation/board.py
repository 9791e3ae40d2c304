"""One emulated ODrive V3.5 board: configuration, boot, the USB link, test controls."""

from __future__ import annotations

import copy
import math
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from odrive import enums

from doggo_hw.odrive_emulation.axis_firmware import AxisFirmware, set_state, task_chain
from doggo_hw.odrive_emulation.axis_sim import AxisSim
from doggo_hw.odrive_emulation.firmware_config import (
    ARMED_STATES,
    BOOT_S,
    IDLE,
    SECTION_TYPES,
    SECTIONS,
    STARTUP,
    BoardCfg,
    ObjectLostError,
)
from doggo_hw.odrive_emulation.plant import AxisPlant, MotorPlant

if TYPE_CHECKING:
    from doggo_hw.odrive_emulation.fibre import EmulatedODrive

#: A stated figure for one fibre access over full-speed USB [s] (see ``odrive_emulator``).
USB_FULL_SPEED_ACCESS_S = 1.0e-3


class EmulatedBoard:
    """One emulated ODrive V3.5 (firmware 0.5.x) with two axes.

    ``calibrated``: the stored configuration is what ``odrive_setup --apply --calibrate``
    leaves (its ``plan()``, ``motor.config.pre_calibrated``, ``encoder.config.direction`` =
    the wiring); false: firmware defaults.  ``encoder_ready``: an offset calibration already
    ran in this power cycle (a host restart without a reboot); false: just powered up.
    ``wiring``: per axis, +1 or -1 (phase order vs encoder).  ``latency_s``: the time every
    property access or call takes (one USB round trip; 0 for fast tests,
    :data:`USB_FULL_SPEED_ACCESS_S` for the rig's order of magnitude).
    """

    def __init__(
        self,
        serial: str,
        *,
        latency_s: float = 0.0,
        plants: tuple[AxisPlant | MotorPlant, AxisPlant | MotorPlant] | None = None,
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
        self.vbus = 24.0  #: [V] the supply (``vbus_voltage``)
        self.plugged = True
        self.generation = 0
        self.accesses = 0  #: fibre round trips so far (each costs ``latency_s``)
        self.reboots = 0
        self.boot_until = -math.inf
        self._unstuck = threading.Event()
        self._unstuck.set()
        plants = plants or (MotorPlant(), MotorPlant())
        self.axes = [AxisSim(plant=p, wiring=w) for p, w in zip(plants, wiring, strict=True)]
        self.firmware = AxisFirmware(self)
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
                elif not (part == "config" and isinstance(obj, SECTION_TYPES)):
                    obj = getattr(obj, part)  # motor.config is the AxisSim's motor section
            if not hasattr(obj, leaf):
                raise AttributeError(f"the emulated board has no {path}")
            setattr(obj, leaf, type(getattr(obj, leaf))(value))
        for ax in self.axes:
            ax.motor.pre_calibrated = True
            ax.encoder.direction = ax.wiring

    def _config_copy(self) -> dict[str, Any]:
        return {
            "board": copy.deepcopy(self.config),
            "axes": [{s: copy.deepcopy(getattr(ax, s)) for s in SECTIONS} for ax in self.axes],
        }

    def _boot(self, first: bool = False) -> None:
        """Power-up: stored configuration, fresh RAM state (see ``odrive_emulator``)."""
        now = self._t
        self.config = copy.deepcopy(self.saved["board"])
        self.brake_armed = self.config.enable_brake_resistor
        self.odrv_error = 0
        for ax, saved in zip(self.axes, self.saved["axes"], strict=True):
            for s in SECTIONS:
                setattr(ax, s, copy.deepcopy(saved[s]))
            ax.error = ax.motor_error = ax.encoder_error = ax.controller_error = 0
            ax.request, ax.chain, ax.state_end, ax.scan = None, [], None, None
            set_state(ax, IDLE)
            ax.is_calibrated = ax.motor.pre_calibrated
            ax.is_ready = ax.index_found = False
            ax.wd_deadline = now + ax.config.watchdog_timeout
            if not first:
                ax.origin += ax.pos / ax.estimate_per_turn
                ax.pos = 0.0
            ax.ctrl.input_pos = ax.ctrl.pos_setpoint = ax.pos
            ax.ctrl.input_vel = 0.0
            ax.chain = task_chain(ax, STARTUP)  # axis.hpp: requested at boot
            self.firmware.enter(ax, now)

    def write_config(self, ax: AxisSim, section: str, attr: str, value: Any) -> None:
        """A configuration write, with the firmware's custom setters."""
        setattr(getattr(ax, section), attr, value)
        if section == "encoder" and attr == "pre_calibrated":
            # encoder.cpp Encoder::check_pre_calibrated (motor_type != ACIM)
            if not ax.is_ready or (ax.encoder.mode == 0 and not ax.index_found):
                ax.encoder.pre_calibrated = False
        elif section == "motor" and attr == "pre_calibrated":
            ax.is_calibrated = ax.is_calibrated or bool(value)  # motor.hpp set_pre_calibrated

    # ------------------------------------------------------------------ the link
    def step(self) -> None:
        """Advance every axis (events, plant) to now (caller holds the lock)."""
        now = self.clock()
        for ax in self.axes:
            self.firmware.run(ax, now)
        self._t = now

    def request_state(self, ax: AxisSim, state: int) -> None:
        """A write of ``requested_state`` (picked up by the axis thread later)."""
        if state != enums.AXIS_STATE_UNDEFINED:
            ax.request, ax.request_t = state, self._t

    def access(self, generation: int) -> None:
        """One USB round trip of the handle of ``generation``: latency, liveness, time."""
        if self.latency_s > 0.0:
            time.sleep(self.latency_s)
        while not self._unstuck.is_set():  # stuck link: wait for unstick_link() or an unplug
            self.check(generation)
            self._unstuck.wait(0.01)
        self.check(generation)
        with self.lock:
            self.accesses += 1
            self.step()

    def check(self, generation: int) -> None:
        """Raise ``ObjectLostError`` for a handle that is not the live one."""
        if not self.plugged or generation != self.generation:
            raise ObjectLostError()

    def save(self) -> bool:
        """``main.cpp`` ``ODrive::save_configuration``: refused while armed, else reboot."""
        if any(ax.current_state in ARMED_STATES for ax in self.axes):
            return False
        self.saved = self._config_copy()
        self.reboot()
        return True

    def clear_errors(self) -> None:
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
        """The live fibre-like object."""
        from doggo_hw.odrive_emulation.fibre import EmulatedODrive

        with self.lock:
            if self._handle is None or self._handle._gen != self.generation:
                self._handle = EmulatedODrive(self, self.generation)
            return self._handle

    def unplug(self) -> None:
        """USB gone: the current handle is dead for good; the firmware keeps running."""
        with self.lock:
            self.step()
            self.plugged = False

    def replug(self, reboot: bool = False) -> None:
        """USB back: a new handle; ``reboot`` also power-cycles the board (see ``_boot``)."""
        with self.lock:
            self.step()
            self.generation += 1
            self.plugged = True
            if reboot:
                self._boot()

    def reboot(self) -> None:
        """The firmware resets: handle lost, configuration reloaded, back after ``BOOT_S``."""
        with self.lock:
            self.step()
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
            self.step()
            ax = self.axes[axis]
            ax.error |= axis_error
            ax.motor_error |= motor_error
            ax.encoder_error |= encoder_error
            ax.controller_error |= controller_error
            if ax.any_error():
                self.firmware.fail(ax)

    def snapshot(self, axis: int) -> dict[str, Any]:
        """Inside view of one axis now (no latency, works while unplugged)."""
        with self.lock:
            self.step()
            ax = self.axes[axis]
            names = "current_state error motor_error encoder_error controller_error input_pos"
            names += " input_vel pos vel iq feeds is_ready is_calibrated"
            out: dict[str, Any] = {n: getattr(ax, n) for n in names.split()}
            c = ax.controller
            out.update(
                enable_watchdog=ax.config.enable_watchdog,
                watchdog_timeout=ax.config.watchdog_timeout,
                control_mode=c.control_mode,
                input_mode=c.input_mode,
                input_filter_bandwidth=c.input_filter_bandwidth,
                vel_gain=c.vel_gain,
                current_lim=ax.motor.current_lim,
                direction=ax.encoder.direction,
                calib_scan_distance=ax.encoder.calib_scan_distance,
                calib_range=ax.encoder.calib_range,
                state_log=list(ax.state_log),
            )
            return out
