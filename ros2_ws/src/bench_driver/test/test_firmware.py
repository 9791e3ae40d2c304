"""The Due firmware: generated header in sync with the spec, sketch uses it, host run works."""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from bench_driver import gen_firmware_header as gen
from bench_driver import protocol as proto

SKETCH = gen.HEADER_PATH.parent
INO = SKETCH / "bench_due.ino"
HARNESS = Path(__file__).parent / "firmware_host" / "harness.cpp"


def sketch_files() -> list[Path]:
    """The sketch's tabs: the main .ino first, then the others as the Arduino builder orders
    them (alphabetically), then its own headers (not the generated one)."""
    tabs = sorted(p for p in SKETCH.glob("*.ino") if p != INO)
    headers = sorted(p for p in SKETCH.glob("*.h") if p != gen.HEADER_PATH)
    return [INO, *tabs, *headers]


def sketch_text() -> str:
    """Every tab of the sketch, concatenated."""
    return "\n".join(p.read_text(encoding="utf-8") for p in sketch_files())


def ino_code() -> str:
    """The sketch without comments."""
    text = sketch_text()
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return re.sub(r"//[^\n]*", "", text)


def test_committed_header_matches_spec() -> None:
    assert gen.HEADER_PATH.read_text(encoding="utf-8") == gen.generate_header(), (
        "protocol_generated.h drifted: run ros2 run bench_driver gen_firmware_header"
    )
    assert gen.main(["--check"]) == 0


def test_check_mode_detects_drift(tmp_path: Path) -> None:
    stale = tmp_path / "protocol_generated.h"
    stale.write_text(
        gen.generate_header().replace("BENCH_MAX_PAYLOAD 96u", "BENCH_MAX_PAYLOAD 64u")
    )
    assert gen.main(["--check", "--output", str(stale)]) == 1
    assert gen.main(["--output", str(stale)]) == 0
    assert gen.main(["--check", "--output", str(stale)]) == 0


def test_header_carries_every_message_and_constant() -> None:
    h = gen.HEADER_PATH.read_text(encoding="utf-8")
    for m in proto.MESSAGES.values():
        assert f"#define BENCH_MSG_{m.name} 0x{m.id:02X}u" in h
        assert f"#define BENCH_LEN_{m.name} {m.size}u" in h
    assert f"#define BENCH_CRC_CHECK_VALUE 0x{proto.crc16(b'123456789'):04X}u" in h
    assert f"#define BENCH_SOF0 0x{proto.SOF[0]:02X}u" in h


def test_sketch_uses_generated_protocol() -> None:
    code = ino_code()
    assert '#include "protocol_generated.h"' in code
    for m in proto.MESSAGES.values():
        if m.direction == "host_to_due":
            assert re.search(rf"case\s+BENCH_MSG_{m.name}\s*:", code), f"no handler for {m.name}"
        else:
            assert re.search(rf"sendFrame\(\s*BENCH_MSG_{m.name}\b", code), f"never sends {m.name}"
            if m.fields:
                assert f"BENCH_LEN_{m.name}" in code
    for const in (
        "BENCH_COMM_TIMEOUT_MS",
        "BENCH_TELEMETRY_PERIOD_MS",
        "BENCH_V_MAX_M_S",
        "BENCH_A_MAX_M_S2",
        "BENCH_A_ESTOP_M_S2",
        "BENCH_STROKE_LIMIT_M",
        "BENCH_HOMING_TIMEOUT_MS",
        "BENCH_CONTROL_STALL_MS",
        "BENCH_WATCHDOG_MS",
        "BENCH_FAULT_CONTROL_STALL",
        "BENCH_LOWER_SWITCH_M",
        "BENCH_UPPER_SWITCH_M",
        "BENCH_MAX_PAYLOAD",
        "bench_crc16",
        "bench_expected_len",
        "BENCH_CRC_CHECK_VALUE",
    ):
        assert const in code, const
    # No protocol number restated by hand, and never 1200 baud.
    assert not re.search(r"0x[aA]5|0x5[aA]|\b165\b", code)
    assert "1200" not in code
    for define in ("PIN_STEP_0", "PIN_DIR_0", "PIN_LIMIT_LOW_0", "PIN_ESTOP", "STEPS_PER_M",
                   "SCREW_LEAD_M", "HOME_OFFSET_M", "STEP_ISR_HZ"):  # fmt: skip
        assert re.search(rf"#define\s+{define}\b", sketch_text()), define


def test_sketch_is_split_into_tabs_the_harness_builds() -> None:
    """Issue 32 item 3: the sketch's seams are tabs (state machine, motion, USB/protocol, IMU),
    each under 300 lines, every function under 60; the host harness includes every tab."""
    names = [p.name for p in sketch_files()]
    for tab in ("state_machine.ino", "motion.ino", "usb_protocol.ino", "imu.ino"):
        assert tab in names
    harness = HARNESS.read_text(encoding="utf-8")
    includes = re.findall(r'#include "(\w+\.ino)"', harness)
    assert includes == [p.name for p in sketch_files() if p.suffix == ".ino"]
    for path in sketch_files():
        lines = path.read_text(encoding="utf-8").splitlines()
        assert len(lines) < 300, path.name
        start = None
        for i, line in enumerate(lines):
            if re.match(r"^(static |void |bool |int |uint)\S.*\)\s*\{\s*$", line):
                start = i
            elif line == "}" and start is not None:
                assert i - start + 1 <= 60, (path.name, lines[start])
                start = None


def test_sketch_on_host_homes_follows_and_times_out(run_firmware: Callable[..., Any]) -> None:
    """The real sketch (host stubs for pins / serial / I2C): handshake, faults, motion."""
    bad = bytearray(proto.encode("HEARTBEAT", 9, host_time_us=0))
    bad[-1] ^= 0xFF
    inp = [(0, proto.encode("HELLO", 1, protocol_version=proto.PROTOCOL_VERSION))]
    inp += [(1, proto.encode("START", 2))]  # not homed yet
    inp += [(2, bytes(bad) + b"\x00\x11garbage" + proto.frame_bytes(0x55, 3))]
    inp += [(3, proto.encode("SET_PROFILE", 4, mode=0, amplitude_m=0.5))]  # beyond the stroke
    inp += [(4, proto.encode("HOME", 5)), (5000, proto.encode("START", 6))]
    sent = {}
    for i in range(100):  # 1 s of a 1 Hz sine at 100 Hz
        t = 5010 + 10 * i
        s = 0.01 * math.sin(2 * math.pi * (t - 5010) / 1000)
        sent[t] = (s, -s, 0.005)
        inp += [(t, proto.encode("SETPOINT", 7 + i, host_time_us=t * 1000, stroke_m=sent[t]))]
    msgs = run_firmware(6800, inp).msgs
    replies = [(m.name, m.fields.get("acked_id"), m.fields.get("error")) for m in msgs
               if m.name != "TELEMETRY"]  # fmt: skip
    E, M = proto.ERROR, proto.MSG
    assert replies[0][0] == "HELLO_REPLY"
    assert ("NACK", M["START"], E["NOT_HOMED"]) in replies
    assert ("NACK", 0x55, E["UNKNOWN_MSG"]) in replies
    assert ("NACK", M["SET_PROFILE"], E["OUT_OF_RANGE"]) in replies
    assert ("ACK", M["HOME"], None) in replies and ("ACK", M["START"], None) in replies
    tel = [m.fields for m in msgs if m.name == "TELEMETRY"]
    assert len(tel) == pytest.approx(680, abs=5)  # BENCH_TELEMETRY_PERIOD_MS
    assert tel[-1]["rx_bad_frames"] == 2  # bad CRC + unknown id
    imu = [t for t in tel if t["status"] & proto.STATUS["IMU_OK"]]
    assert imu and imu[0]["due_time_us"] < 150_000  # reset + configuration: ~100 ms
    assert all(t["accel_raw"][2] == 8192 for t in imu)  # chip-down, rotated to platform +z
    assert not any(t["faults"] & proto.FAULT["IMU_FAIL"] for t in tel)
    by_ms = {t["due_time_us"] // 1000: t for t in tel}
    assert (
        by_ms[4000]["state"] == proto.STATE["IDLE"]
        and by_ms[4000]["status"] & proto.STATUS["HOMED"]
    )
    assert by_ms[4000]["position_m"] == pytest.approx((0, 0, 0), abs=1e-5)
    # Following: after the start transient, within 0.5 mm of the latest setpoint.
    errs = [max(abs(a - b) for a, b in zip(by_ms[t]["position_m"], sent[t], strict=True))
            for t in range(5300, 6000, 10) if t in by_ms]  # fmt: skip
    assert errs and max(errs) < 5e-4
    assert all(
        by_ms[t]["state"] == proto.STATE["RUNNING"] for t in range(5100, 6000, 50) if t in by_ms
    )
    # Stream ends at 6000 ms: stopped by the comm watchdog within timeout + braking.
    last = tel[-1]
    assert last["state"] == proto.STATE["IDLE"]
    assert last["faults"] & proto.FAULT["COMM_TIMEOUT"]
    assert last["velocity_m_s"] == (0.0, 0.0, 0.0)
