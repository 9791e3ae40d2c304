"""The host <-> Arduino Due bench protocol, built from ``protocol_spec.json`` (the one definition).

Frame (all little-endian)::

    SOF0 SOF1 | LEN | MSG_ID | SEQ | PAYLOAD[LEN] | CRC16 (lo, hi)

CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over LEN, MSG_ID, SEQ and PAYLOAD.  See
``PROTOCOL.md``.  Pure Python (stdlib only), so the emulator, the node, the firmware-header
generator and the tests share it.
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

SPEC_PATH = Path(__file__).with_name("protocol_spec.json")
SPEC: dict[str, Any] = json.loads(SPEC_PATH.read_text(encoding="utf-8"))

PROTOCOL_VERSION: int = int(SPEC["protocol_version"])
SOF: bytes = bytes(SPEC["framing"]["sof"])
MAX_PAYLOAD: int = int(SPEC["framing"]["max_payload"])
HEADER_SIZE = len(SPEC["framing"]["header"])  # SOF0 SOF1 LEN ID SEQ
CRC_SIZE = 2
OVERHEAD = HEADER_SIZE + CRC_SIZE
MAX_FRAME = OVERHEAD + MAX_PAYLOAD
_CRC = SPEC["framing"]["crc"]
CRC_POLY: int = int(_CRC["poly"])
CRC_INIT: int = int(_CRC["init"])

TIMING: dict[str, int] = dict(SPEC["timing"])
LIMITS: dict[str, float] = {k: float(v) for k, v in SPEC["limits"].items()}
#: Rig mechanics [m]: switch positions from mid travel, clearance, soft-limit fault margin.
TRAVEL: dict[str, float] = {k: float(v) for k, v in SPEC["travel"].items() if k != "note"}
IMU: dict[str, Any] = dict(SPEC["imu"])
ENUMS: dict[str, dict[str, int]] = SPEC["enums"]
BITS: dict[str, dict[str, int]] = SPEC["bits"]

PROFILE_MODE = ENUMS["profile_mode"]
STATE = ENUMS["state"]
ERROR = ENUMS["error"]
STATUS = BITS["status"]
FAULT = BITS["fault"]
STATE_NAMES = {v: k for k, v in STATE.items()}
ERROR_NAMES = {v: k for k, v in ERROR.items()}

_TYPES = {"u8": "B", "i8": "b", "u16": "H", "i16": "h", "u32": "I", "i32": "i", "f32": "f"}


@dataclass(frozen=True)
class FieldSpec:
    """One payload field (``count`` > 1 is a fixed-size array)."""

    name: str
    type: str
    count: int = 1
    unit: str = ""


@dataclass(frozen=True)
class MessageSpec:
    """One message type of the spec with its struct layout."""

    name: str
    id: int
    direction: str
    fields: tuple[FieldSpec, ...]
    doc: str = ""
    fmt: str = field(init=False)
    size: int = field(init=False)

    def __post_init__(self) -> None:
        fmt = "<" + "".join(
            f"{f.count if f.count > 1 else ''}{_TYPES[f.type]}" for f in self.fields
        )
        object.__setattr__(self, "fmt", fmt)
        object.__setattr__(self, "size", struct.calcsize(fmt))


def _load_messages() -> dict[str, MessageSpec]:
    out: dict[str, MessageSpec] = {}
    for m in SPEC["messages"]:
        fields = tuple(
            FieldSpec(f["name"], f["type"], int(f.get("count", 1)), f.get("unit", ""))
            for f in m["fields"]
        )
        spec = MessageSpec(m["name"], int(m["id"]), m["direction"], fields, m.get("doc", ""))
        if spec.size > MAX_PAYLOAD:
            raise ValueError(f"{spec.name} payload {spec.size} > max {MAX_PAYLOAD}")
        out[spec.name] = spec
    if len({m.id for m in out.values()}) != len(out):
        raise ValueError("duplicate message ids in protocol_spec.json")
    return out


MESSAGES: dict[str, MessageSpec] = _load_messages()
MESSAGES_BY_ID: dict[int, MessageSpec] = {m.id: m for m in MESSAGES.values()}
MSG: dict[str, int] = {name: m.id for name, m in MESSAGES.items()}
PAYLOAD_SIZES: dict[int, int] = {m.id: m.size for m in MESSAGES.values()}


def crc16_ccitt(data: bytes | bytearray | memoryview, crc: int = CRC_INIT) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (poly 0x1021, init 0xFFFF, not reflected)."""
    for byte in bytes(data):
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ CRC_POLY) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


# Table-driven version used on the hot path (same result as crc16_ccitt).
_CRC_TABLE = [crc16_ccitt(bytes([i]), 0) for i in range(256)]


def crc16(data: bytes | bytearray | memoryview) -> int:
    """Fast table-driven CRC-16/CCITT-FALSE."""
    crc = CRC_INIT
    table = _CRC_TABLE
    for byte in bytes(data):
        crc = ((crc << 8) & 0xFFFF) ^ table[((crc >> 8) ^ byte) & 0xFF]
    return crc


@dataclass(frozen=True)
class Frame:
    """A frame that passed framing and CRC checks."""

    msg_id: int
    seq: int
    payload: bytes


@dataclass(frozen=True)
class Message:
    """A decoded message: name, sequence number and its fields (arrays as tuples)."""

    name: str
    seq: int
    fields: dict[str, Any]

    def __getitem__(self, key: str) -> Any:
        return self.fields[key]


def frame_bytes(msg_id: int, seq: int, payload: bytes = b"") -> bytes:
    """Wrap a raw payload in a frame (no check of the payload against the spec)."""
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    body = bytes((len(payload), msg_id & 0xFF, seq & 0xFF)) + bytes(payload)
    return SOF + body + struct.pack("<H", crc16(body))


def pack_payload(name: str, fields: Mapping[str, Any] | None = None) -> bytes:
    """Payload bytes of message ``name``; missing fields are zero, unknown ones raise."""
    spec = MESSAGES[name]
    fields = dict(fields or {})
    unknown = set(fields) - {f.name for f in spec.fields}
    if unknown:
        raise ValueError(f"{name} has no fields {sorted(unknown)}")
    values: list[Any] = []
    for f in spec.fields:
        v = fields.get(f.name, (0,) * f.count if f.count > 1 else 0)
        items = list(v) if f.count > 1 else [v]
        if len(items) != f.count:
            raise ValueError(f"{name}.{f.name} needs {f.count} values, got {len(items)}")
        for item in items:
            if f.type == "f32":
                values.append(float(item))
            else:
                values.append(int(item))
    try:
        return struct.pack(spec.fmt, *values)
    except struct.error as exc:
        raise ValueError(f"{name}: {exc}") from None


def encode(name: str, seq: int = 0, fields: Mapping[str, Any] | None = None, **kw: Any) -> bytes:
    """A complete frame of message ``name`` (fields as a mapping and/or keywords)."""
    merged = dict(fields or {})
    merged.update(kw)
    return frame_bytes(MESSAGES[name].id, seq, pack_payload(name, merged))


def decode_frame(frame: Frame) -> Message | None:
    """Fields of a frame; None for an unknown id or a payload of the wrong size."""
    spec = MESSAGES_BY_ID.get(frame.msg_id)
    if spec is None or len(frame.payload) != spec.size:
        return None
    flat = struct.unpack(spec.fmt, frame.payload)
    out: dict[str, Any] = {}
    i = 0
    for f in spec.fields:
        if f.count > 1:
            out[f.name] = tuple(flat[i : i + f.count])
        else:
            out[f.name] = flat[i]
        i += f.count
    return Message(spec.name, frame.seq, out)


@dataclass
class DecoderStats:
    """Counters of the streaming decoder."""

    frames: int = 0  #: frames that passed the CRC
    bad_crc: int = 0  #: complete candidates whose CRC failed
    truncated: int = 0  #: candidates cut short (a new SOF inside, or timed out / flushed)
    bad_length: int = 0  #: LEN over the maximum or not the spec size of a known id
    garbage_bytes: int = 0  #: bytes skipped while hunting for SOF
    unknown_id: int = 0  #: valid-CRC frames whose id is not in the spec (set by the user)

    def bad_frames(self) -> int:
        """All dropped frames."""
        return self.bad_crc + self.truncated + self.bad_length


class StreamDecoder:
    """Incremental frame decoder: resynchronises after garbage and never raises on bad input.

    On any failed candidate it drops one byte and hunts for the next SOF, so a valid frame
    hidden behind a bogus header is still found.  A partial candidate older than
    ``frame_timeout_s`` (pass ``now`` to :meth:`feed` / :meth:`poll`) counts as truncated.
    """

    def __init__(
        self,
        expected_sizes: Mapping[int, int] | None = None,
        frame_timeout_s: float = 0.05,
        max_buffer: int = 4096,
    ) -> None:
        self.expected_sizes = dict(PAYLOAD_SIZES if expected_sizes is None else expected_sizes)
        self.frame_timeout_s = frame_timeout_s
        self.max_buffer = max_buffer
        self.stats = DecoderStats()
        self._buf = bytearray()
        self._pending_since: float | None = None
        self._consumed = 0  # bytes dropped from the head so far

    def reset(self) -> None:
        """Forget buffered bytes (after a reconnect); counters are kept."""
        self._buf.clear()
        self._pending_since = None

    def feed(self, data: bytes | bytearray | memoryview, now: float | None = None) -> list[Frame]:
        """Add bytes; return the frames completed by them."""
        try:
            self._buf += bytes(data)
        except TypeError:
            return []
        before = self._consumed
        frames = self._parse(final=False)
        if len(self._buf) > self.max_buffer:  # cannot happen with MAX_FRAME << max_buffer
            self.stats.garbage_bytes += len(self._buf)
            self._buf.clear()
        if not self._buf:
            self._pending_since = None
        elif self._consumed != before or self._pending_since is None:
            self._pending_since = now  # a new partial candidate starts its clock
        return frames

    def poll(self, now: float) -> list[Frame]:
        """Expire a partial frame older than the timeout; return frames found behind it."""
        if self._pending_since is not None and now - self._pending_since > self.frame_timeout_s:
            return self.flush()
        return []

    def flush(self) -> list[Frame]:
        """End of stream: resolve any partial candidate (counted truncated), return frames."""
        frames = self._parse(final=True)
        self._pending_since = None
        return frames

    def _drop(self, n: int) -> None:
        del self._buf[:n]
        self._consumed += n

    def _parse(self, final: bool) -> list[Frame]:
        frames: list[Frame] = []
        buf = self._buf
        s0, s1 = SOF[0], SOF[1]
        while buf:
            # Hunt for SOF0 SOF1.
            idx = buf.find(SOF)
            if idx < 0:
                keep = 1 if buf[-1] == s0 and not final else 0
                self.stats.garbage_bytes += len(buf) - keep
                self._drop(len(buf) - keep)
                break
            if idx > 0:
                self.stats.garbage_bytes += idx
                self._drop(idx)
            if len(buf) < HEADER_SIZE:
                if final:
                    self.stats.truncated += 1
                    self._drop(1)
                    continue
                break
            length, msg_id = buf[2], buf[3]
            expected = self.expected_sizes.get(msg_id)
            if length > MAX_PAYLOAD or (expected is not None and length != expected):
                self.stats.bad_length += 1
                self._drop(1)
                continue
            total = OVERHEAD + length
            if len(buf) < total:
                if final:
                    self.stats.truncated += 1
                    self._drop(1)
                    continue
                break
            body = bytes(buf[2 : HEADER_SIZE + length])
            crc_rx = buf[total - 2] | (buf[total - 1] << 8)
            if crc16(body) == crc_rx:
                frames.append(Frame(msg_id, buf[4], bytes(buf[HEADER_SIZE : HEADER_SIZE + length])))
                self.stats.frames += 1
                self._drop(total)
                continue
            # A new SOF inside the candidate means this frame was cut short.
            inner = buf.find(SOF, 1, total)
            if inner > 0 or (buf[total - 1] == s0 and len(buf) > total and buf[total] == s1):
                self.stats.truncated += 1
            else:
                self.stats.bad_crc += 1
            self._drop(1)
        return frames


def decode_all(data: bytes, decoder: StreamDecoder | None = None) -> list[Message]:
    """Decode every known message in ``data`` (a convenience for tests and tools)."""
    dec = decoder or StreamDecoder()
    out = []
    for fr in dec.feed(data) + dec.flush():
        msg = decode_frame(fr)
        if msg is None:
            dec.stats.unknown_id += 1
        else:
            out.append(msg)
    return out


# ------------------------------------------------------------------------------------------
# Unit conversions of the payloads
# ------------------------------------------------------------------------------------------
G0 = float(IMU["standard_gravity_m_s2"])
ACCEL_LSB_PER_M_S2 = float(IMU["accel_lsb_per_g"]) / G0
GYRO_LSB_PER_RAD_S = float(IMU["gyro_lsb_per_deg_s"]) * 180.0 / math.pi


def _sat16(v: float) -> int:
    if not math.isfinite(v):
        return 0
    return max(-32768, min(32767, round(v)))


def accel_to_raw(a: Iterable[float]) -> tuple[int, int, int]:
    """Specific force [m/s²] -> MPU9250 counts (±4 g range)."""
    return tuple(_sat16(v * ACCEL_LSB_PER_M_S2) for v in a)  # type: ignore[return-value]  # three axes in, three out


def gyro_to_raw(w: Iterable[float]) -> tuple[int, int, int]:
    """Angular rate [rad/s] -> MPU9250 counts (±500 deg/s range)."""
    return tuple(_sat16(v * GYRO_LSB_PER_RAD_S) for v in w)  # type: ignore[return-value]  # three axes in, three out


def accel_from_raw(raw: Iterable[int]) -> tuple[float, float, float]:
    """MPU9250 counts -> specific force [m/s²]."""
    return tuple(v / ACCEL_LSB_PER_M_S2 for v in raw)  # type: ignore[return-value]  # three axes in, three out


def gyro_from_raw(raw: Iterable[int]) -> tuple[float, float, float]:
    """MPU9250 counts -> angular rate [rad/s]."""
    return tuple(v / GYRO_LSB_PER_RAD_S for v in raw)  # type: ignore[return-value]  # three axes in, three out


def flag_names(value: int, table: Mapping[str, int]) -> list[str]:
    """Names of the bits set in ``value``."""
    return [name for name, bit in table.items() if value & bit]
