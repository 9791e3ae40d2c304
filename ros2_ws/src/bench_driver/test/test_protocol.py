"""Frame encoding / decoding of the bench protocol and the streaming decoder."""

from __future__ import annotations

import math
import random
import struct

import pytest

from bench_driver import protocol as proto


def sample_fields(spec: proto.MessageSpec, rng: random.Random) -> dict:
    ranges = {"u8": (0, 255), "u16": (0, 65535), "i16": (-32768, 32767), "u32": (0, 2**32 - 1)}
    out: dict = {}
    for f in spec.fields:
        if f.type == "f32":
            vals = [
                struct.unpack("<f", struct.pack("<f", rng.uniform(-1, 1)))[0]
                for _ in range(f.count)
            ]
        else:
            lo, hi = ranges[f.type]
            vals = [rng.randint(lo, hi) for _ in range(f.count)]
        out[f.name] = tuple(vals) if f.count > 1 else vals[0]
    return out


def test_crc_known_answer() -> None:
    assert proto.crc16_ccitt(b"123456789") == 0x29B1
    assert proto.crc16(b"123456789") == 0x29B1
    assert proto.SPEC["framing"]["crc"]["check_value"] == 0x29B1
    assert proto.crc16(b"") == 0xFFFF


def test_crc_fast_matches_bitwise() -> None:
    rng = random.Random(1)
    for _ in range(200):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(40)))
        assert proto.crc16(data) == proto.crc16_ccitt(data)


@pytest.mark.parametrize("name", list(proto.MESSAGES))
def test_round_trip_every_message(name: str) -> None:
    rng = random.Random(name)
    spec = proto.MESSAGES[name]
    fields = sample_fields(spec, rng)
    frame = proto.encode(name, 201, fields)
    assert (
        frame[:2] == proto.SOF and frame[2] == spec.size and frame[3] == spec.id and frame[4] == 201
    )
    assert len(frame) == proto.OVERHEAD + spec.size
    msgs = proto.decode_all(frame)
    assert len(msgs) == 1
    assert msgs[0].name == name and msgs[0].seq == 201
    assert msgs[0].fields == fields


def test_encode_rejects_bad_fields() -> None:
    with pytest.raises(ValueError):
        proto.encode("SETPOINT", 0, stroke_m=(0.0, 0.0))  # wrong count
    with pytest.raises(ValueError):
        proto.encode("SETPOINT", 0, bogus=1)
    with pytest.raises(ValueError):
        proto.encode("ACK", 0, acked_id=300)  # does not fit a u8


def test_telemetry_units() -> None:
    a = (0.5, -1.0, 9.80665)
    w = (0.1, -0.2, 0.3)
    assert proto.accel_from_raw(proto.accel_to_raw(a)) == pytest.approx(a, abs=2e-3)
    assert proto.gyro_from_raw(proto.gyro_to_raw(w)) == pytest.approx(w, abs=3e-4)
    assert proto.accel_to_raw((0, 0, 9.80665))[2] == 8192
    assert proto.accel_to_raw((1e9, -1e9, math.nan)) == (32767, -32768, 0)


def test_decoder_counts_bad_frames() -> None:
    good = proto.encode("HEARTBEAT", 1, host_time_us=5)
    bad_crc = bytearray(proto.encode("HEARTBEAT", 2, host_time_us=6))
    bad_crc[-2] ^= 0xFF
    truncated = proto.encode("TELEMETRY", 3)[:20]
    bad_len = proto.frame_bytes(proto.MSG["ACK"], 4, b"\x00" * 5)  # ACK must carry 2 bytes
    stream = b"xx" + bytes(bad_crc) + truncated + good + bad_len + b"\x00\xa5" + good
    dec = proto.StreamDecoder()
    msgs = []
    for i in range(0, len(stream), 7):  # arbitrary chunking
        msgs += [proto.decode_frame(f) for f in dec.feed(stream[i : i + 7])]
    msgs += [proto.decode_frame(f) for f in dec.flush()]
    assert [m.seq for m in msgs] == [1, 1]
    assert dec.stats.bad_crc == 1
    assert dec.stats.truncated == 1
    assert dec.stats.bad_length == 1
    assert dec.stats.garbage_bytes > 0


def test_partial_frame_times_out_as_truncated() -> None:
    dec = proto.StreamDecoder(frame_timeout_s=0.05)
    frame = proto.encode("HEARTBEAT", 9, host_time_us=1)
    assert dec.feed(frame[:6], now=0.0) == []
    assert dec.poll(0.01) == []
    assert dec.poll(0.2) == []
    assert dec.stats.truncated == 1
    assert len(dec.feed(frame, now=0.3)) == 1


def test_partial_frame_completed_in_time_is_kept() -> None:
    dec = proto.StreamDecoder(frame_timeout_s=0.05)
    frame = proto.encode("HEARTBEAT", 9, host_time_us=1)
    dec.feed(frame[:6], now=0.0)
    assert dec.poll(0.04) == []
    assert len(dec.feed(frame[6:], now=0.045)) == 1
    assert dec.stats.truncated == 0


def test_unknown_id_with_valid_crc_is_framed_but_not_decoded() -> None:
    dec = proto.StreamDecoder()
    frames = dec.feed(proto.frame_bytes(0x77, 1, b"abc"))
    assert len(frames) == 1 and proto.decode_frame(frames[0]) is None
    assert proto.decode_all(proto.frame_bytes(0x77, 1, b"abc")) == []


def test_protocol_doc_lists_every_message() -> None:
    from pathlib import Path

    doc = (Path(__file__).parents[1] / "PROTOCOL.md").read_text(encoding="utf-8")
    for m in proto.MESSAGES.values():
        row = next(
            (ln for ln in doc.splitlines() if ln.startswith(f"| 0x{m.id:02X} | {m.name} ")), ""
        )
        assert f"0x{m.id:02X}" in row and f"({m.size})" in row, m.name
    assert "0x29B1" in doc and f"version {proto.PROTOCOL_VERSION}" in doc
