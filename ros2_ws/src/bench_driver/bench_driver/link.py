"""Host side of the bench link: pyserial port, framing, handshake, reconnect (no rclpy).

One reader thread owns the port: it opens it (never at 1200 baud), sends STOP before
anything else on every (re)connect, runs the HELLO handshake, pushes the profile, sends
heartbeats, decodes telemetry and sequences HOME / START while ``want_running`` is set.
Setpoints may be sent from any thread.  Telemetry older than ``telemetry_timeout_s`` on an
open port (a hung or half-dead Due) stops the setpoint stream: the link sends STOP and reports
it (``on_event``, ``counters.last_error``); fresh telemetry lets the sequencing go on.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import serial

from bench_driver import protocol as proto
from bench_driver.profiles import MODES, STROKE_LIMIT_M, ProfileConfig

#: Opening a Due port at this baud rate erases its flash (bootloader "1200 bps touch").
FORBIDDEN_BAUD = 1200
HOST_VERSION = (0, 1, 0)


def check_baud(baud: int) -> int:
    """Return ``baud`` if usable; ValueError for 1200 (erases the Due) or non-positive."""
    baud = int(baud)
    if baud == FORBIDDEN_BAUD:
        raise ValueError(
            "baud 1200 is refused: opening an Arduino Due port at 1200 baud triggers its "
            "bootloader erase (the '1200 bps touch'); use 115200"
        )
    if baud <= 0:
        raise ValueError(f"baud must be positive, got {baud}")
    return baud


@dataclass(frozen=True)
class Telemetry:
    """One decoded TELEMETRY frame, SI units."""

    stamp: float  #: host time.monotonic() at reception [s]
    due_time_us: int
    position_m: tuple[float, float, float]
    velocity_m_s: tuple[float, float, float]
    accel_m_s2: tuple[float, float, float]
    gyro_rad_s: tuple[float, float, float]
    state: int
    status: int
    faults: int
    rx_bad_frames: int
    last_setpoint_seq: int

    @property
    def state_name(self) -> str:
        return proto.STATE_NAMES.get(self.state, f"UNKNOWN({self.state})")

    @classmethod
    def from_fields(cls, f: dict[str, Any], stamp: float) -> Telemetry:
        """A decoded TELEMETRY payload received at ``stamp``, IMU in SI."""
        return cls(
            stamp=stamp,
            due_time_us=f["due_time_us"],
            position_m=f["position_m"],
            velocity_m_s=f["velocity_m_s"],
            accel_m_s2=proto.accel_from_raw(f["accel_raw"]),
            gyro_rad_s=proto.gyro_from_raw(f["gyro_raw"]),
            state=f["state"],
            status=f["status"],
            faults=f["faults"],
            rx_bad_frames=f["rx_bad_frames"],
            last_setpoint_seq=f["last_setpoint_seq"],
        )


@dataclass
class LinkCounters:
    """Host-side counters reported on /diagnostics."""

    connects: int = 0
    reconnects: int = 0
    disconnects: int = 0
    open_failures: int = 0
    tx_frames: int = 0
    tx_errors: int = 0
    telemetry: int = 0
    acks: int = 0
    nacks: int = 0
    unknown_msgs: int = 0
    setpoints_sent: int = 0
    telemetry_stale: int = 0  #: times the telemetry went silent on an open port
    last_nack: str = ""
    last_error: str = ""
    nack_log: list[str] = field(default_factory=list)


def profile_fields(cfg: ProfileConfig) -> dict[str, object]:
    """SET_PROFILE payload of a profile."""
    return {
        "mode": proto.PROFILE_MODE[cfg.mode.upper()],
        "delta_deg_s": cfg.delta_deg_s,
        "epsilon_deg": cfg.epsilon_deg,
        "amplitude_m": cfg.amplitude_m,
        "ramp_rate_deg_s": cfg.ramp_rate_deg_s,
        "ramp_limit_deg": cfg.ramp_limit_deg,
        "ramp_axis_deg": cfg.ramp_axis_deg,
        "random_tilt_deg": cfg.random_tilt_deg,
        "noise_m": cfg.noise_m,
        "seed": int(cfg.seed) & 0xFFFFFFFF,
    }


assert all(m.upper() in proto.PROFILE_MODE for m in MODES), "profile modes out of sync with spec"

Waiter = tuple[threading.Event, list]


class CommandAnswers:
    """The Due's ACK / NACK answers: the commands awaiting one (``BenchLink.command``), the
    sequencing's pending commands (retried after ``retry_s``), the NACK counters."""

    def __init__(self, counters: LinkCounters, retry_s: float) -> None:
        self.counters = counters
        self.retry_s = retry_s
        self.pending: dict[str, float] = {}  #: command -> when the sequencing sent it
        self.waiters: dict[tuple[int, int], Waiter] = {}  #: (id, seq) -> a command() call

    def due(self, name: str, now: float) -> bool:
        """The sequencing may send ``name`` now (not sent, or unanswered for ``retry_s``)."""
        t = self.pending.get(name)
        if t is not None and now - t <= self.retry_s:
            return False
        self.pending[name] = now
        return True

    def on_answer(self, msg: proto.Message) -> str:
        """An ACK or NACK: count it, wake its waiter; returns the reason ("ok" for an ACK)."""
        f, ok = msg.fields, msg.name == "ACK"
        acked = proto.MESSAGES_BY_ID.get(f["acked_id"])
        acked_name = acked.name if acked else str(f["acked_id"])
        self.pending.pop(acked_name, None)
        c = self.counters
        if ok:
            c.acks += 1
            reason = "ok"
        else:
            c.nacks += 1
            reason = proto.ERROR_NAMES.get(f["error"], str(f["error"]))
            c.last_nack = f"{acked_name}: {reason}"
            c.nack_log = [*c.nack_log[-9:], c.last_nack]
        waiter = self.waiters.pop((f["acked_id"], f["acked_seq"]), None)
        if waiter is not None:
            evt, box = waiter
            box[:] = [ok, reason]
            evt.set()
        return reason

    def fail_all(self, why: str) -> None:
        """The link is lost: every waiting command fails with ``why``."""
        for evt, box in list(self.waiters.values()):
            box[:] = [False, why]
            evt.set()
        self.waiters.clear()


class FramePort:
    """The pyserial port and the frames written to it (one lock: any thread may send)."""

    def __init__(self, counters: LinkCounters, answers: CommandAnswers) -> None:
        self.counters, self.answers = counters, answers
        self.ser: serial.Serial | None = None
        self.broken = False  #: a write failed: the reader thread reconnects
        self._lock = threading.Lock()
        self._seq = 0

    def attach(self, ser: serial.Serial) -> None:
        """A freshly opened port."""
        with self._lock:
            self.ser, self.broken = ser, False

    def send(
        self, name: str, fields: dict | None = None, waiter: Waiter | None = None
    ) -> int | None:
        """Write one frame; its seq, or None when not open or the write failed."""
        with self._lock:
            ser = self.ser
            if ser is None or self.broken:
                return None
            self._seq = seq = (self._seq + 1) & 0xFF
            frame = proto.encode(name, seq, fields)
            if waiter is not None:
                self.answers.waiters[(proto.MSG[name], seq)] = waiter
            try:
                ser.write(frame)
            except (serial.SerialException, OSError) as exc:
                self.counters.tx_errors += 1
                self.counters.last_error = f"write: {exc}"
                self.broken = True
                return None
            self.counters.tx_frames += 1
            return seq

    def close(self) -> None:
        """Close the port (errors of a vanished device ignored)."""
        with self._lock:
            ser, self.ser = self.ser, None
        if ser is not None:
            try:
                ser.close()
            except (serial.SerialException, OSError):
                pass


class BenchLink:
    """Serial link to the Due with handshake, heartbeat, auto HOME/START and reconnect."""

    DISCONNECTED = "disconnected"
    HANDSHAKE = "handshake"
    READY = "ready"
    VERSION_MISMATCH = "version_mismatch"

    def __init__(
        self,
        port: str,
        baud: int = 115200,
        *,
        profile: ProfileConfig | None = None,
        on_telemetry: Callable[[Telemetry], None] | None = None,
        on_event: Callable[[str], None] | None = None,
        auto_home: bool = True,
        resume_after_reconnect: bool = False,
        reconnect_period_s: float = 0.5,
        handshake_timeout_s: float = 0.3,
        command_retry_s: float = 0.5,
        telemetry_timeout_s: float = 0.5,
        serial_factory: Callable[..., serial.Serial] = serial.Serial,
    ) -> None:
        self.port = port
        self.baud = check_baud(baud)
        self.profile = profile or ProfileConfig()
        self.on_telemetry = on_telemetry
        self.on_event = on_event or (lambda _msg: None)
        self.auto_home = auto_home
        self.resume_after_reconnect = resume_after_reconnect
        self.reconnect_period_s = reconnect_period_s
        self.handshake_timeout_s = handshake_timeout_s
        self.telemetry_timeout_s = telemetry_timeout_s
        self._serial_factory = serial_factory
        self.decoder = proto.StreamDecoder()
        self.counters = LinkCounters()
        self.state = self.DISCONNECTED
        self.firmware_version: tuple[int, int, int] | None = None
        self.due_limits: dict[str, float] = {}
        self.telemetry: Telemetry | None = None
        self.want_running = False
        self.running_since: float | None = None
        self.answers = CommandAnswers(self.counters, command_retry_s)
        self.io = FramePort(self.counters, self.answers)
        self._closed = threading.Event()
        self._thread: threading.Thread | None = None
        self._ever_connected = False
        self._hello_sent = 0.0
        self._last_heartbeat = 0.0
        self._last_open_log = -math.inf
        self._stale = False

    # ------------------------------------------------------------------ public API
    def start(self) -> BenchLink:
        """Start the reader / reconnect thread."""
        self._thread = threading.Thread(target=self._run, name="bench_link", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        """Send STOP if connected, stop the thread and close the port."""
        if self.state == self.READY:
            self._send("STOP")
        self._closed.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._close_port()

    @property
    def connected(self) -> bool:
        return self.state == self.READY

    @property
    def telemetry_stale(self) -> bool:
        """True while the port is open but its telemetry stopped ``telemetry_timeout_s`` ago."""
        t = self.telemetry
        if self.state == self.DISCONNECTED or t is None:
            return False
        return time.monotonic() - t.stamp > self.telemetry_timeout_s

    @property
    def streaming(self) -> bool:
        """True while the Due follows setpoints (and says so in fresh telemetry)."""
        t = self.telemetry
        running = t is not None and t.state == proto.STATE["RUNNING"]
        return self.connected and running and not self.telemetry_stale

    def set_profile(self, cfg: ProfileConfig) -> None:
        """Remember the profile and push it to the Due when connected."""
        self.profile = cfg
        if self.connected:
            self._send("SET_PROFILE", profile_fields(cfg))

    def send_setpoint(self, strokes: Sequence[float], host_time_s: float | None = None) -> bool:
        """Send one SETPOINT (strokes [m]); False if not streaming or not finite."""
        if not self.streaming or len(strokes) != 3 or not all(math.isfinite(s) for s in strokes):
            return False
        t_us = int((time.monotonic() if host_time_s is None else host_time_s) * 1e6) & 0xFFFFFFFF
        ok = self._send("SETPOINT", {"host_time_us": t_us, "stroke_m": tuple(strokes)}) is not None
        if ok:
            self.counters.setpoints_sent += 1
        return ok

    def command(self, name: str, timeout_s: float = 1.0) -> tuple[bool, str]:
        """Send STOP / HOME / START and wait for the Due's ACK or NACK."""
        if name not in ("STOP", "HOME", "START"):
            raise ValueError(f"not a command: {name}")
        if name == "STOP":
            self.want_running = False
        elif name in ("START", "HOME"):
            self.want_running = name == "START" or self.want_running
        if not self.connected:
            return False, f"bench link {self.state}"
        evt = threading.Event()
        box: list[Any] = []
        seq = self._send(name, waiter=(evt, box))
        if seq is None:
            return False, "write failed"
        if not evt.wait(timeout_s):
            return False, f"no answer to {name} within {timeout_s} s"
        return box[0], box[1]

    # ------------------------------------------------------------------ internals
    def _send(
        self, name: str, fields: dict | None = None, waiter: Waiter | None = None
    ) -> int | None:
        return self.io.send(name, fields, waiter)

    def _close_port(self) -> None:
        self.io.close()

    def _open(self) -> bool:
        check_baud(self.baud)  # never open at 1200, even if someone changed the attribute
        try:
            ser = self._serial_factory(
                self.port, self.baud, timeout=0.01, write_timeout=0.2, exclusive=True
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            self.counters.open_failures += 1
            self.counters.last_error = f"open {self.port}: {exc}"
            now = time.monotonic()
            if now - self._last_open_log > 10.0:  # throttled; counted on /diagnostics
                self._last_open_log = now
                self.on_event(f"cannot open {self.port}: {exc}; retrying")
            return False
        self.io.attach(ser)
        self.decoder.reset()
        with_err = False
        try:
            ser.reset_input_buffer()
        except (serial.SerialException, OSError):
            with_err = True
        if with_err:
            self._close_port()
            return False
        self.state = self.HANDSHAKE
        self.telemetry = None
        self._stale = False
        self.running_since = None
        self.answers.pending.clear()
        self.counters.connects += 1
        if self._ever_connected:
            self.counters.reconnects += 1
            self.want_running = self.want_running and self.resume_after_reconnect
        # Safety first: whatever the Due was doing, stop it before anything else.
        self._send("STOP")
        self._send_hello()
        self.on_event(f"opened {self.port} at {self.baud} baud; STOP sent")
        return True

    def _send_hello(self) -> None:
        self._hello_sent = time.monotonic()
        self._send(
            "HELLO", {"protocol_version": proto.PROTOCOL_VERSION, "host_version": HOST_VERSION}
        )

    def _run(self) -> None:
        while not self._closed.is_set():
            if self.io.ser is None:
                if not self._open():
                    self._closed.wait(self.reconnect_period_s)
                    continue
            try:
                self._service()
            except (serial.SerialException, OSError, TypeError) as exc:
                # TypeError: pyserial on a vanished fd can raise it from select/os.read.
                self._lost(str(exc))

    def _lost(self, why: str) -> None:
        if self.state != self.DISCONNECTED:
            self.counters.disconnects += 1
        self.counters.last_error = f"link lost: {why}"
        self._close_port()
        self._ever_connected = self._ever_connected or self.counters.connects > 0
        self.state = self.DISCONNECTED
        self.running_since = None
        self.answers.fail_all("link lost")
        self.on_event(f"lost {self.port}: {why}; reconnecting every {self.reconnect_period_s} s")
        self._closed.wait(self.reconnect_period_s)

    def _service(self) -> None:
        ser = self.io.ser
        if ser is None or self.io.broken:
            raise serial.SerialException(self.counters.last_error or "port broken")
        data = ser.read(max(1, min(ser.in_waiting, 4096)))
        now = time.monotonic()
        frames = self.decoder.feed(data, now) if data else self.decoder.poll(now)
        for fr in frames:
            msg = proto.decode_frame(fr)
            if msg is None:
                self.counters.unknown_msgs += 1
                self.decoder.stats.unknown_id += 1
                continue
            self._dispatch(msg, now)
        if self.state == self.HANDSHAKE and now - self._hello_sent > self.handshake_timeout_s:
            self._send_hello()
        if now - self._last_heartbeat > proto.TIMING["heartbeat_period_ms"] * 1e-3:
            self._last_heartbeat = now
            self._send("HEARTBEAT", {"host_time_us": int(now * 1e6) & 0xFFFFFFFF})
        self._check_stale()

    def _check_stale(self) -> None:
        """On silent telemetry: no more setpoints (``streaming`` is False), STOP, report."""
        stale = self.telemetry_stale
        if stale == self._stale:
            return
        self._stale = stale
        if not stale:
            self.on_event("telemetry back")
            return
        self.counters.telemetry_stale += 1
        self.counters.last_error = (
            f"telemetry stale (none for {self.telemetry_timeout_s} s): setpoints stopped, STOP sent"
        )
        self._send("STOP")
        self.on_event(f"lost telemetry from {self.port}: setpoints stopped, STOP sent")

    def _dispatch(self, msg: proto.Message, now: float) -> None:
        if msg.name == "HELLO_REPLY":
            self._on_hello_reply(msg.fields)
        elif msg.name in ("ACK", "NACK"):
            reason = self.answers.on_answer(msg)
            acked = proto.MESSAGES_BY_ID.get(msg.fields["acked_id"])
            if acked is not None and acked.name == "HELLO" and reason == "BAD_VERSION":
                self.state = self.VERSION_MISMATCH
        elif msg.name == "TELEMETRY":
            self._on_telemetry(Telemetry.from_fields(msg.fields, now), now)

    def _on_hello_reply(self, f: dict[str, Any]) -> None:
        """The handshake's answer: versions, the Due's limits; READY and SET_PROFILE."""
        self.firmware_version = tuple(f["firmware_version"])
        self.due_limits = {k: f[k] for k in ("stroke_limit_m", "v_max_m_s", "a_max_m_s2")}
        if f["protocol_version"] != proto.PROTOCOL_VERSION:
            self.state = self.VERSION_MISMATCH
            self.on_event(f"protocol {f['protocol_version']} != {proto.PROTOCOL_VERSION}")
            return
        if abs(f["stroke_limit_m"] - STROKE_LIMIT_M) > 1e-6:
            self.on_event(
                f"firmware stroke limit {f['stroke_limit_m']:.4f} m != host {STROKE_LIMIT_M} m:"
                " reflash the Due"
            )
        if self.state == self.HANDSHAKE:
            self.state = self.READY
            self._ever_connected = True
            self._send("SET_PROFILE", profile_fields(self.profile))
            self.on_event(f"Due firmware {self.firmware_version} ready")

    def _on_telemetry(self, tel: Telemetry, now: float) -> None:
        self.telemetry = tel
        self.counters.telemetry += 1
        if tel.state == proto.STATE["RUNNING"]:
            if self.running_since is None:
                self.running_since = now
        else:
            self.running_since = None
        if self.state == self.READY:
            self._sequence(tel, now)
        if self.on_telemetry is not None:
            self.on_telemetry(tel)

    def _maybe(self, name: str, now: float) -> None:
        if self.answers.due(name, now):
            self._send(name)

    def _sequence(self, tel: Telemetry, now: float) -> None:
        S = proto.STATE
        if self.want_running:
            if tel.state == S["UNHOMED"] and self.auto_home:
                self._maybe("HOME", now)
            elif tel.state == S["IDLE"] and tel.status & proto.STATUS["HOMED"]:
                self._maybe("START", now)
        elif tel.state == S["RUNNING"]:
            self._maybe("STOP", now)  # e.g. a Due that kept running across a reconnect
