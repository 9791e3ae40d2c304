"""The bench firmware's state machine (``bench_due.ino``) on emulated steppers.

No pty, no thread: :class:`DueFirmware` answers decoded commands, runs the control step
with the firmware's motion law (:mod:`bench_driver.motion`) and builds TELEMETRY;
:class:`~bench_driver.due_emulator.DueEmulator` calls it from its firmware thread.

Homing and limit switches follow ``bench_due.ino`` (``homingStep``, ``controlStep``): the
emulated homing takes ``homing_time_s``; a lower switch that does not release after the
back-off (broken NC wire) or a triggered upper switch fails it (HOMING_FAILED +
LIMIT_SWITCH) when the firmware's back-off / first seek would have; while homed a switch hit
in its direction, or a stroke beyond the soft limit + margin, latches a fault.  The switches
and the e-stop are pins with bounce and glitches (:mod:`bench_driver.due_pins`), read through
the sketch's debouncing.

The hardware e-stop (``handleEstop``): once its input has read pressed for the debounce time
the step ISR brakes every axis at ``a_estop`` (in a hung loop too), ESTOP latches (FAULT) and
the telemetry's ESTOP_PRESSED status bit follows the button; HOME is refused until it is
released (and the steppers rest), and clears it.

While the loop spins in a hung USB write (:mod:`bench_driver.due_usb`) the firmware loop
stops (no commands read, no telemetry, no control step); the step ISR keeps the last rates
until its stall guard (``timing.control_stall_ms``) brakes at ``a_estop``, and the watchdog
(``timing.watchdog_ms``, quantised to 1/256 s as ``cores/arduino/watchdog.cpp``
``watchdogEnable`` does) resets the board: UNHOMED, configuration cleared
(:meth:`DueFirmware.stalled_isr`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from bench_driver import protocol as proto
from bench_driver.due_pins import DueInputs
from bench_driver.due_sample import REST_SAMPLE, BenchSample, MeasureFn, StepperDrivers
from bench_driver.motion import AxisLimits, AxisTracker, SetpointFollower
from bench_driver.profiles import MODES, STROKE_LIMIT_M

#: The WDT counts the slow clock SLCK / 128.  ArduinoCore-sam never selects the 32.768 kHz
#: crystal (``system_sam3xa.c`` ``SystemInit`` switches only the main clock; ``SUPC_CR_XTALSEL``
#: is never written), so SLCK is the internal RC oscillator: 32 kHz typical, 20-44 kHz
#: (SAM3X/SAM3A datasheet, Electrical Characteristics, 32 kHz RC oscillator).
SLOW_CLOCK_HZ = 32768.0  #: what ``watchdogEnable`` assumes (``watchdog.cpp``)
SLOW_RC_MIN_HZ, SLOW_RC_MAX_HZ = 20e3, 44e3


def watchdog_period_s(timeout_ms: int, slow_clock_hz: float = SLOW_CLOCK_HZ) -> float:
    """The period ``watchdogEnable(timeout_ms)`` sets (ArduinoCore-sam
    ``cores/arduino/watchdog.cpp``): counts of 128 slow-clock cycles (1/256 s at the
    32.768 kHz it assumes), 1..0xFFF; ``slow_clock_hz``: the RC oscillator's actual rate."""
    if not slow_clock_hz > 0.0:
        raise ValueError(f"slow_clock_hz must be > 0, got {slow_clock_hz}")
    counts = min(max(timeout_ms * 256 // 1000, 1), 0xFFF)
    return counts * 128.0 / slow_clock_hz


@dataclass
class FirmwareSettings:
    """The emulated firmware's timing [s], identity and motion limits (settable as it runs)."""

    homing_time_s: float = 0.3  #: the emulated homing's duration
    comm_timeout_s: float = proto.TIMING["comm_timeout_ms"] * 1e-3
    control_stall_s: float = proto.TIMING["control_stall_ms"] * 1e-3
    watchdog_s: float = watchdog_period_s(proto.TIMING["watchdog_ms"])
    firmware_version: tuple[int, int, int] = (1, 0, 0)
    protocol_version: int = proto.PROTOCOL_VERSION
    limits: AxisLimits = field(default_factory=AxisLimits)
    #: Step rate above which the motors lose steps (:class:`StepperDrivers`; None: never).
    max_step_rate_hz: float | None = None


class DueFirmware:
    """``bench_due.ino``: command handling, the control step, homing, limits and telemetry."""

    def __init__(self, measure: MeasureFn, settings: FirmwareSettings, homed: bool = False) -> None:
        self.measure = measure
        self.settings = settings
        self.inputs = DueInputs()  #: limit switches and e-stop (pins, debounced)
        self.stall_stop_s: float | None = None  #: last hang: seconds until the steppers rested
        self.axes = [AxisTracker(settings.limits) for _ in range(3)]
        self.drivers = StepperDrivers(settings.max_step_rate_hz)
        self._handlers: dict[str, Callable[[proto.Message, float], bytes | None]] = {
            "HELLO": self._on_hello,
            "HEARTBEAT": self._on_heartbeat,
            "SETPOINT": self._on_setpoint,
            "SET_PROFILE": self._on_set_profile,
            "STOP": self._on_stop,
            "HOME": self._on_home,
            "START": self._on_start,
        }
        self.reset(homed)

    def reset(self, homed: bool = False) -> None:
        """Power-on / watchdog reset of the firmware state (``homed``: a test shortcut at
        start-up); the actuators stay where they are."""
        for ax in self.axes:
            ax.vel = ax.acc = 0.0
        self.followers = [SetpointFollower() for _ in range(3)]
        self._stall_latched = False
        self._stall_moving = False
        self.estop_tripped = False  #: the ISR brakes: HOME after the release clears it
        self.inputs.power_on()
        self.state = proto.STATE["IDLE"] if homed else proto.STATE["UNHOMED"]
        self.homed = homed
        self.faults = 0
        self.profile_set = False
        self.profile: dict = {}
        self.clamped = False
        self.last_setpoint_seq = 0
        self.setpoints_received = 0
        self.setpoints_rejected = 0
        self.decoder = proto.StreamDecoder()
        self._unknown = 0
        self._seq = 0
        self._homing_until = 0.0
        self._homing_check = 0.0
        self._last_feed = 0.0
        self.last_rx = 0.0
        self.sample: BenchSample = REST_SAMPLE

    @property
    def lower_broken(self) -> set[int]:
        """Axes whose lower switch read triggered (debounced) at the last control step."""
        return {k for k, on in enumerate(self.inputs.low_now) if on}

    @property
    def upper_triggered(self) -> set[int]:
        """Axes whose upper switch read triggered (debounced) at the last control step."""
        return {k for k, on in enumerate(self.inputs.high_now) if on}

    @property
    def rx_bad_frames(self) -> int:
        """Bad frames the Due has seen (CRC, truncated, length, unknown id)."""
        return self.decoder.stats.bad_frames() + self._unknown

    # ------------------------------------------------------------------ commands
    def on_frame(self, fr: proto.Frame, now: float) -> tuple[proto.Message | None, bytes | None]:
        """One received frame: the message it holds (None: an unknown id) and the reply."""
        self.last_rx = now
        msg = proto.decode_frame(fr)
        if msg is None:
            self._unknown += 1
            return None, self._nack(fr.msg_id, fr.seq, "UNKNOWN_MSG")
        handler = self._handlers.get(msg.name)
        return msg, handler(msg, now) if handler is not None else None

    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFF
        return self._seq

    def _ack(self, msg: proto.Message) -> bytes:
        return proto.encode(
            "ACK", self._next_seq(), acked_id=proto.MSG[msg.name], acked_seq=msg.seq
        )

    def _nack(self, msg_id: int, seq: int, error: str) -> bytes:
        return proto.encode(
            "NACK", self._next_seq(), acked_id=msg_id, acked_seq=seq, error=proto.ERROR[error]
        )

    def _on_hello(self, msg: proto.Message, now: float) -> bytes:
        if msg.fields["protocol_version"] != self.settings.protocol_version:
            return self._nack(proto.MSG[msg.name], msg.seq, "BAD_VERSION")
        return proto.encode(
            "HELLO_REPLY",
            self._next_seq(),
            protocol_version=self.settings.protocol_version,
            firmware_version=self.settings.firmware_version,
            stroke_limit_m=self.settings.limits.stroke_limit,
            v_max_m_s=self.settings.limits.v_max,
            a_max_m_s2=self.settings.limits.a_max,
        )

    def _on_heartbeat(self, msg: proto.Message, now: float) -> None:
        self._last_feed = now

    def _on_setpoint(self, msg: proto.Message, now: float) -> None:
        if self.state != proto.STATE["RUNNING"]:
            self.setpoints_rejected += 1
            return
        f = msg.fields
        self._last_feed = now
        self.setpoints_received += 1
        self.last_setpoint_seq = msg.seq
        for k in range(3):
            v = f["stroke_m"][k]
            if not math.isfinite(v):
                self.setpoints_rejected += 1
                return
            if abs(v) > self.settings.limits.stroke_limit:
                self.clamped = True
            self.followers[k].update(v, f["host_time_us"], now)

    def _on_set_profile(self, msg: proto.Message, now: float) -> bytes:
        f = msg.fields
        vals = [v for k, v in f.items() if k not in ("mode", "seed")]
        ok = (
            f["mode"] < len(MODES)
            and all(math.isfinite(v) for v in vals)
            and 0.0 <= f["amplitude_m"] <= STROKE_LIMIT_M + 1e-6
            and f["noise_m"] >= 0.0
        )
        if not ok:
            return self._nack(proto.MSG[msg.name], msg.seq, "OUT_OF_RANGE")
        self.profile, self.profile_set = dict(f), True
        return self._ack(msg)

    def _on_stop(self, msg: proto.Message, now: float) -> bytes:
        S = proto.STATE
        if self.state == S["RUNNING"]:
            self.state = S["STOPPING"]
        elif self.state == S["HOMING"]:
            self.state, self.homed = S["STOPPING"], False
        for fo in self.followers:
            fo.reset()
        return self._ack(msg)

    def _on_home(self, msg: proto.Message, now: float) -> bytes:
        S = proto.STATE
        if self.state in (S["RUNNING"], S["STOPPING"]):
            return self._nack(proto.MSG[msg.name], msg.seq, "BUSY")
        at_rest = all(ax.vel == 0.0 for ax in self.axes)
        if self.estop_tripped and not (self.inputs.estop.released(now) and at_rest):
            return self._nack(proto.MSG[msg.name], msg.seq, "FAULT_LATCHED")
        self.estop_tripped = False  # released: HOME is the reset
        self.state, self.homed, self.faults = S["HOMING"], False, 0
        self._homing_until = now + self.settings.homing_time_s
        # The firmware's back-off (or first seek) takes HOME_BACKOFF_M at the fast speed.
        backoff_s = proto.TRAVEL["home_backoff_m"] / proto.LIMITS["homing_fast_m_s"]
        self._homing_check = now + min(backoff_s, self.settings.homing_time_s)
        return self._ack(msg)

    def _on_start(self, msg: proto.Message, now: float) -> bytes:
        S = proto.STATE
        if self.state == S["FAULT"]:
            return self._nack(proto.MSG[msg.name], msg.seq, "FAULT_LATCHED")
        if not self.homed:
            return self._nack(proto.MSG[msg.name], msg.seq, "NOT_HOMED")
        if self.state in (S["HOMING"], S["STOPPING"]):
            return self._nack(proto.MSG[msg.name], msg.seq, "BUSY")
        self.state = S["RUNNING"]
        self.faults &= ~proto.FAULT["COMM_TIMEOUT"]
        self._last_feed = now
        for fo in self.followers:
            fo.reset()
        return self._ack(msg)

    # ------------------------------------------------------------------ motion
    def measure_now(self, t: float, dt: float) -> None:
        """The strokes, velocities and Gyro B after this physics step: the platform where the
        motors are (lost steps included), the strokes as the step counters say."""
        vel = self.drivers.step([ax.vel for ax in self.axes], dt)
        lost = self.drivers.lost_m
        pos = [ax.pos - d for ax, d in zip(self.axes, lost, strict=True)]
        acc = [0.0 if v != ax.vel else ax.acc for ax, v in zip(self.axes, vel, strict=True)]
        s = self.measure(t, pos, vel, acc)
        counted = tuple(p + d for p, d in zip(s.position_m, lost, strict=True))
        self.sample = BenchSample(counted, s.velocity_m_s, s.accel_m_s2, s.gyro_rad_s)  # type: ignore[arg-type]  # three axes

    def stalled_isr(self, t: float, dt: float, blocked_since: float) -> bool:
        """The loop spins in UDD_Send since ``blocked_since``: the step ISR alone runs; True
        when the watchdog fires (the caller resets the board)."""
        stalled = t - blocked_since > self.settings.control_stall_s
        if stalled and not self._stall_latched:  # the guard trips: did anything move?
            self._stall_moving = any(ax.vel != 0.0 for ax in self.axes)
        self._stall_latched = self._stall_latched or stalled
        self._check_estop(t)
        for ax in self.axes:
            if self._stall_latched or self.estop_tripped:
                ax.stop(dt, emergency=True)  # stall guard: brake at a_estop
            else:
                ax.coast(dt)  # the last step rate
        rest = all(ax.vel == 0.0 for ax in self.axes)
        if self._stall_latched and rest and self.stall_stop_s is None:
            self.stall_stop_s = t + dt - blocked_since
        return t - blocked_since > self.settings.watchdog_s

    def control_step(self, t: float, dt: float) -> None:
        """The firmware's control step (bench_due.ino controlStep)."""
        S = proto.STATE
        self.inputs.sample(t)
        if self._check_estop(t):
            if self.state != S["FAULT"] or not self.faults & proto.FAULT["ESTOP"]:
                self._latch(proto.FAULT["ESTOP"])
            for ax in self.axes:
                ax.stop(dt, emergency=True)  # the step ISR brakes
            return
        if self._stall_latched:
            active = self.state in (S["RUNNING"], S["HOMING"], S["STOPPING"])
            if self._stall_moving or active:  # idle at rest: nothing endangered
                self._latch(proto.FAULT["CONTROL_STALL"])
            self._stall_latched = not all([ax.stop(dt, emergency=True) for ax in self.axes])
            return
        if self.homed and self.state != S["FAULT"]:
            fault = limit_fault(self)
            if fault:
                self._latch(fault)
        if self.state == S["RUNNING"] and t - self._last_feed > self.settings.comm_timeout_s:
            self.state = S["STOPPING"]
            self.faults |= proto.FAULT["COMM_TIMEOUT"]
            for fo in self.followers:
                fo.reset()
        if self.state == S["RUNNING"]:
            for ax, fo in zip(self.axes, self.followers, strict=True):
                if fo.value is None:
                    ax.stop(dt)
                else:
                    target, v_ff = fo.target(t)
                    ax.track(target, v_ff, dt)
        elif self.state == S["STOPPING"]:
            if all([ax.stop(dt) for ax in self.axes]):
                self.state = S["IDLE"] if self.homed else S["UNHOMED"]
        elif self.state == S["HOMING"]:
            self._homing(t)
        else:
            for ax in self.axes:
                ax.stop(dt, emergency=self.state == S["FAULT"])

    def _check_estop(self, t: float) -> bool:
        """The step ISR's e-stop test (``estopHeld``): True once tripped (latched)."""
        self.inputs.service(t)
        self.estop_tripped = self.estop_tripped or self.inputs.estop.held(t)
        return self.estop_tripped

    def _homing(self, t: float) -> None:
        """Timed homing with the firmware's switch checks (homingStep)."""
        if t >= self._homing_check and (self.lower_broken or self.upper_triggered):
            self.faults |= proto.FAULT["HOMING_FAILED"] | proto.FAULT["LIMIT_SWITCH"]
            self.state = proto.STATE["FAULT"]
            for ax in self.axes:
                ax.vel = ax.acc = 0.0
        elif t >= self._homing_until:
            for ax in self.axes:
                ax.pos, ax.vel, ax.acc = 0.0, 0.0, 0.0
            self.homed, self.state = True, proto.STATE["IDLE"]

    def _latch(self, bit: int) -> None:
        """bench_due.ino latchFault: fault bit, FAULT, the stream forgotten."""
        self.faults |= bit
        self.state = proto.STATE["FAULT"]
        for fo in self.followers:
            fo.reset()

    # ------------------------------------------------------------------ telemetry
    def telemetry_frame(self, now: float) -> bytes:
        """The TELEMETRY frame at ``now`` (clears the clamped flag, as the firmware does)."""
        s = self.sample
        fields = {
            "due_time_us": int(now * 1e6) & 0xFFFFFFFF,
            "position_m": s.position_m,
            "velocity_m_s": s.velocity_m_s,
            "accel_raw": proto.accel_to_raw(s.accel_m_s2),
            "gyro_raw": proto.gyro_to_raw(s.gyro_rad_s),
            "state": self.state,
            "status": status_bits(self, now),
            "faults": self.faults,
            "rx_bad_frames": min(self.rx_bad_frames, 0xFFFF),
            "last_setpoint_seq": self.last_setpoint_seq,
        }
        self.clamped = False
        return proto.encode("TELEMETRY", self._next_seq(), fields)


def status_bits(fw: DueFirmware, now: float) -> int:
    """TELEMETRY's status bits of the emulated firmware at ``now`` (bench_due.ino statusBits)."""
    S, B = proto.STATE, proto.STATUS
    bits = B["IMU_OK"]
    if fw.homed:
        bits |= B["HOMED"]
    if fw.state == S["HOMING"]:
        bits |= B["HOMING"]
    if fw.state == S["RUNNING"]:
        bits |= B["RUNNING"]
    if fw.state == S["STOPPING"]:
        bits |= B["STOPPING"]
    if now - fw.last_rx < fw.settings.comm_timeout_s:
        bits |= B["COMM_OK"]
    if fw.clamped:
        bits |= B["SETPOINT_CLAMPED"]
    if fw.profile_set:
        bits |= B["PROFILE_SET"]
    if fw.inputs.estop.held(now):
        bits |= B["ESTOP_PRESSED"]
    return bits


def limit_fault(fw: DueFirmware) -> int:
    """A switch hit in the direction of motion, or a stroke past the soft limit (controlStep)."""
    tr = proto.TRAVEL
    for k, ax in enumerate(fw.axes):
        low = fw.inputs.low_now[k] or ax.pos <= -tr["lower_switch_m"]
        high = fw.inputs.high_now[k] or ax.pos >= tr["upper_switch_m"]
        if (low and ax.vel < 0.0) or (high and ax.vel > 0.0):
            return proto.FAULT["LIMIT_SWITCH"]
        if abs(ax.pos) > fw.settings.limits.stroke_limit + tr["soft_limit_margin_m"]:
            return proto.FAULT["SOFT_LIMIT"]
    return 0
