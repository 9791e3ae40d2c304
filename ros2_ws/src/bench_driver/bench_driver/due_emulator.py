"""A pseudo-terminal Arduino Due that speaks the bench protocol (no hardware needed).

The emulator plugs an emulated USB port (:mod:`bench_driver.due_usb`: a pty published as a
stable symlink, ``port``, that the driver opens with pyserial exactly like ``/dev/ttyACM0``)
into an emulated firmware (:mod:`bench_driver.due_firmware`: ``bench_due.ino``'s state
machine with the same motion law, :mod:`bench_driver.motion`).  One thread reads commands,
runs the firmware and writes TELEMETRY at the spec's period.

Gyro B is computed from the platform pose (:func:`profiles.platform_pose`) by
:class:`KinematicBench`; a physics simulator can replace it with any ``measure`` callable
``(t, positions, velocities, accelerations) -> BenchSample`` (planned stepper motion in,
measured strokes / velocities / platform IMU out; :mod:`bench_driver.due_sample`).

Fault injection: :meth:`inject_garbage`, :meth:`inject_truncated`, :meth:`inject_bad_crc`,
:meth:`disappear` (the cable pulled: the pty and its port go), :meth:`reappear` (plugged
back), :meth:`stall_usb_in` / :meth:`resume_usb_in` (the host stops / resumes taking IN
packets, the port staying open), :meth:`break_lower_switch_wire` / :meth:`trigger_upper_switch`
/ :meth:`glitch_switch` (limit switches), :meth:`press_estop` / :meth:`release_estop` /
:meth:`glitch_estop` (the hardware e-stop), with contact bounce (:mod:`bench_driver.due_pins`).

A pulled cable or a host that takes no IN packets hangs the firmware loop in a USB write
(ArduinoCore-sam ``UDD_Send``, see :mod:`bench_driver.due_usb`): then only the step ISR runs
(its stall guard brakes the steppers) until the watchdog (``timing.watchdog_ms``, quantised as
``cores/arduino/watchdog.cpp`` ``watchdogEnable`` does) resets the board: UNHOMED,
configuration cleared (the core attaches again from ``main.cpp``), so with the cable still out
later writes are dropped, and with it in the host sees the device re-enumerate (a fresh pty).
"""

from __future__ import annotations

import operator
import os
import queue
import random
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

from bench_driver import protocol as proto
from bench_driver.due_firmware import DueFirmware, FirmwareSettings, watchdog_period_s
from bench_driver.due_pins import TRIGGERED
from bench_driver.due_sample import BenchSample, KinematicBench, MeasureFn, Vec3
from bench_driver.due_usb import EPX_SIZE, IN_BANKS, UsbCdcPort
from bench_driver.motion import AxisLimits

__all__ = [
    "EPX_SIZE",
    "IN_BANKS",
    "BenchSample",
    "DueEmulator",
    "FirmwareSettings",
    "KinematicBench",
    "MeasureFn",
    "RxRecord",
    "Vec3",
    "watchdog_period_s",
]


@dataclass
class RxRecord:
    """One valid command the emulator received."""

    t: float
    connection: int  #: 1 for the first pty, +1 after each reappear
    name: str
    seq: int
    fields: dict


class _PartAttribute:
    """An attribute of one of the emulator's parts (``firmware``, ``firmware.settings`` or
    ``usb``), read and set as the emulator's own."""

    def __init__(self, part: str) -> None:
        self._part = operator.attrgetter(part)
        self._name = ""

    def __set_name__(self, owner: type, name: str) -> None:
        self._name = name

    def __get__(self, obj: object, owner: type | None = None) -> Any:
        if obj is None:
            return self
        return getattr(self._part(obj), self._name)

    def __set__(self, obj: object, value: object) -> None:
        setattr(self._part(obj), self._name, value)


class DueEmulator:
    """Pty peer implementing the Due firmware's protocol, state machine and motion limits."""

    # The firmware's settings (FirmwareSettings) and state (DueFirmware), the port's (UsbCdcPort).
    measure = _PartAttribute("firmware")
    homing_time_s = _PartAttribute("firmware.settings")
    comm_timeout_s = _PartAttribute("firmware.settings")
    control_stall_s = _PartAttribute("firmware.settings")
    watchdog_s = _PartAttribute("firmware.settings")
    firmware_version = _PartAttribute("firmware.settings")
    protocol_version = _PartAttribute("firmware.settings")
    limits = _PartAttribute("firmware.settings")
    drivers = _PartAttribute("firmware")
    axes = _PartAttribute("firmware")
    followers = _PartAttribute("firmware")
    state = _PartAttribute("firmware")
    homed = _PartAttribute("firmware")
    faults = _PartAttribute("firmware")
    profile_set = _PartAttribute("firmware")
    profile = _PartAttribute("firmware")
    clamped = _PartAttribute("firmware")
    last_setpoint_seq = _PartAttribute("firmware")
    setpoints_received = _PartAttribute("firmware")
    setpoints_rejected = _PartAttribute("firmware")
    sample = _PartAttribute("firmware")
    lower_broken = _PartAttribute("firmware")
    upper_triggered = _PartAttribute("firmware")
    stall_stop_s = _PartAttribute("firmware")
    estop_tripped = _PartAttribute("firmware")
    rx_bad_frames = _PartAttribute("firmware")
    port = _PartAttribute("usb")
    connection = _PartAttribute("usb")
    blocked_since = _PartAttribute("usb")

    def __init__(
        self,
        measure: MeasureFn | None = None,
        *,
        port_path: str | os.PathLike[str] | None = None,
        telemetry_period_s: float = proto.TIMING["telemetry_period_ms"] * 1e-3,
        physics_dt_s: float = 0.002,
        homing_time_s: float = FirmwareSettings.homing_time_s,
        start_homed: bool = False,
        comm_timeout_s: float = FirmwareSettings.comm_timeout_s,
        control_stall_s: float = FirmwareSettings.control_stall_s,
        watchdog_s: float = FirmwareSettings.watchdog_s,
        firmware_version: tuple[int, int, int] = FirmwareSettings.firmware_version,
        protocol_version: int = FirmwareSettings.protocol_version,
        limits: AxisLimits | None = None,
        max_step_rate_hz: float | None = None,
        seed: int = 0,
    ) -> None:
        if port_path is None:
            self._tmpdir: tempfile.TemporaryDirectory[str] | None = tempfile.TemporaryDirectory(
                prefix="bench_due_"
            )
            port_path = Path(self._tmpdir.name) / "ttyBENCH"
        else:
            self._tmpdir = None
        self.usb = UsbCdcPort(str(port_path))
        settings = FirmwareSettings(
            homing_time_s=homing_time_s,
            comm_timeout_s=comm_timeout_s,
            control_stall_s=control_stall_s,
            watchdog_s=watchdog_s,
            firmware_version=firmware_version,
            protocol_version=protocol_version,
            limits=limits or AxisLimits(),
            max_step_rate_hz=max_step_rate_hz,
        )
        self.firmware = DueFirmware(measure or KinematicBench(), settings, homed=start_homed)
        self.telemetry_period_s = telemetry_period_s
        self.physics_dt_s = physics_dt_s
        self._rng = random.Random(seed)
        self._lock = threading.Lock()
        self._cmds: queue.Queue[tuple[str, object, threading.Event]] = queue.Queue()
        self._thread: threading.Thread | None = None
        self._stop_evt = threading.Event()
        self.received: list[RxRecord] = []
        self.watchdog_resets = 0

    def _reset_board(self, homed: bool = False) -> None:
        """Power-on / watchdog reset: the firmware's state, the USB configuration."""
        self.firmware.reset(homed)
        self.usb.board_reset()  # enumerated again if plugged in

    # ------------------------------------------------------------------ life cycle
    def start(self) -> DueEmulator:
        """Open the pty, publish ``port`` and start the firmware thread."""
        self._plug_in()
        self._thread = threading.Thread(target=self._run, name="due_emulator", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop the thread and remove the pty."""
        self._stop_evt.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.usb.unplug()
        if self._tmpdir is not None:
            self._tmpdir.cleanup()
            self._tmpdir = None

    def __enter__(self) -> DueEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _plug_in(self) -> None:
        """A fresh pty (enumeration); the firmware's parser starts over."""
        self.usb.plug_in()
        self.firmware.decoder.reset()

    # ------------------------------------------------------------------ fault injection
    def _command(self, kind: str, arg: object = None, timeout: float = 2.0) -> None:
        done = threading.Event()
        self._cmds.put((kind, arg, done))
        done.wait(timeout)

    def inject_garbage(self, n: int = 64) -> bytes:
        """Write ``n`` random bytes (SOF bytes included on purpose); returns them."""
        data = bytearray(self._rng.randrange(256) for _ in range(n))
        for i in range(0, n, 16):
            data[i] = proto.SOF[0]
        self._command("write", bytes(data))
        return bytes(data)

    def inject_truncated(self) -> None:
        """Write the first half of a TELEMETRY frame."""
        frame = self._telemetry_frame(time.monotonic())
        self._command("write", frame[: len(frame) // 2])

    def inject_bad_crc(self) -> None:
        """Write a TELEMETRY frame with a corrupted CRC."""
        frame = bytearray(self._telemetry_frame(time.monotonic()))
        frame[-1] ^= 0x5A
        self._command("write", bytes(frame))

    def disappear(self) -> None:
        """Pull the USB cable: the port goes; the Due keeps its configuration (no bus reset)."""
        self._command("disappear")

    def reappear(self, reset: bool = False) -> None:
        """Plug the cable back (a fresh pty at the same port); ``reset`` = it lost power too."""
        self._command("reappear", reset)

    def stall_usb_in(self) -> None:
        """The host stops taking IN packets (e.g. it hangs) with the port left open."""
        self._command("stall_in")

    def resume_usb_in(self) -> None:
        """The host takes IN packets again: a write spinning in UDD_Send returns."""
        self._command("resume_in")

    def break_lower_switch_wire(self, axis: int) -> None:
        """Axis ``axis``'s normally-closed lower switch reads triggered from now on."""
        self._pin("lower", axis, TRIGGERED)

    def trigger_upper_switch(self, axis: int, bounce_s: float = 0.0) -> None:
        """Axis ``axis``'s upper switch reads triggered from now on (stuck or miswired),
        its contact chattering for ``bounce_s`` first."""
        self._pin("upper", axis, TRIGGERED, bounce_s=bounce_s)

    def glitch_switch(self, which: str, axis: int, width_s: float) -> None:
        """A ``width_s`` pulse (EMI) on axis ``axis``'s ``"lower"`` / ``"upper"`` switch."""
        self._pin(which, axis, TRIGGERED, glitch_s=width_s)

    def press_estop(self, bounce_s: float = 0.0) -> None:
        """Press the e-stop button (its NC contact opens), chattering for ``bounce_s``."""
        self._pin("estop", 0, TRIGGERED, bounce_s=bounce_s)

    def release_estop(self, bounce_s: float = 0.0) -> None:
        """Release the e-stop button."""
        self._pin("estop", 0, 1 - TRIGGERED, bounce_s=bounce_s)

    def glitch_estop(self, width_s: float) -> None:
        """A ``width_s`` pulse (EMI) on the e-stop input."""
        self._pin("estop", 0, TRIGGERED, glitch_s=width_s)

    def _pin(
        self, which: str, axis: int, level: int, bounce_s: float = 0.0, glitch_s: float = 0.0
    ) -> None:
        self.firmware.inputs.pin(which, axis)  # a bad pin raises here, not in the thread
        self._command("pin", (which, axis, level, bounce_s, glitch_s))

    def stepper_velocities(self) -> Vec3:
        """Velocities [m/s] the steppers move at now (the step ISR's rates)."""
        with self._lock:
            return tuple(ax.vel for ax in self.firmware.axes)  # type: ignore[return-value]  # three axes

    def messages(self, connection: int | None = None) -> list[RxRecord]:
        """Received commands (optionally of one connection), oldest first."""
        with self._lock:
            return [r for r in self.received if connection is None or r.connection == connection]

    # ------------------------------------------------------------------ thread
    def _run(self) -> None:
        now = time.monotonic()
        next_phys, next_tel = now, now
        while not self._stop_evt.is_set():
            self._do_commands()
            now = time.monotonic()
            timeout = max(0.0, min(next_phys, next_tel) - now)
            if not self.usb.plugged_in or self.usb.blocked_since is not None:
                time.sleep(min(timeout, 0.005) or 0.001)  # a hung loop reads nothing
            else:
                self._read_port(timeout)
            now = time.monotonic()
            with self._lock:
                while next_phys <= now:
                    self._physics(next_phys, self.physics_dt_s)
                    next_phys += self.physics_dt_s
                self.firmware.decoder.poll(now)
            if next_tel <= now:
                next_tel = max(next_tel + self.telemetry_period_s, now)
                if self.usb.blocked_since is None:
                    self._write(self._telemetry_frame(now))

    def _read_port(self, timeout: float) -> None:
        try:
            data = self.usb.read(timeout)
            if data is not None:
                self._on_bytes(data, time.monotonic())
        except (OSError, ValueError):
            pass  # the node closed the slave or we are swapping ptys

    def _do_commands(self) -> None:
        while True:
            try:
                kind, arg, done = self._cmds.get_nowait()
            except queue.Empty:
                return
            with self._lock:
                self._do_command(kind, arg)
            done.set()

    def _do_command(self, kind: str, arg: object) -> None:
        if kind == "write":
            self.usb.raw_write(cast(bytes, arg))
        elif kind == "disappear":
            self.usb.pull_cable()
        elif kind == "reappear" and not self.usb.plugged_in:
            if arg:
                self._reset_board()
            self._plug_in()
            self.usb.unblock()
        elif kind in ("stall_in", "resume_in"):
            self.usb.set_host_takes_in(kind == "resume_in")
        elif kind == "pin":
            which, axis, level, bounce_s, glitch_s = cast(tuple[str, int, int, float, float], arg)
            pin = self.firmware.inputs.pin(which, axis)
            if glitch_s > 0.0:
                pin.pulse(time.monotonic(), level, glitch_s)
            else:
                pin.change(time.monotonic(), level, bounce_s)

    def _write(self, data: bytes) -> None:
        """The firmware's SerialUSB.write; a write that starts a hang starts its record."""
        if self.usb.write(data):
            self.firmware.stall_stop_s = None

    def _on_bytes(self, data: bytes, now: float) -> None:
        with self._lock:
            replies = []
            for fr in self.firmware.decoder.feed(data, now):
                msg, reply = self.firmware.on_frame(fr, now)
                if msg is not None:
                    self.received.append(
                        RxRecord(now, self.usb.connection, msg.name, msg.seq, msg.fields)
                    )
                if reply:
                    replies.append(reply)
        for r in replies:
            self._write(r)

    def _physics(self, t: float, dt: float) -> None:
        """One physics step: the control step, or the step ISR alone while the loop hangs."""
        blocked_since = self.usb.blocked_since
        if blocked_since is None:
            self.firmware.control_step(t, dt)
        elif self.firmware.stalled_isr(t, dt, blocked_since):
            self._watchdog_reset()
        self.firmware.measure_now(t, dt)

    def _watchdog_reset(self) -> None:
        """The watchdog resets the board; plugged in, the host sees it re-enumerate."""
        self.watchdog_resets += 1
        self._reset_board()
        if self.usb.plugged_in:
            self.usb.unplug()
            self._plug_in()

    def _telemetry_frame(self, now: float) -> bytes:
        with self._lock:
            return self.firmware.telemetry_frame(now)
