"""Safety of the real sketch on the host harness: a stalled loop, homing switches, the bench
IMU's bring-up and the stepper DIR timing (faults of the "Rig hardening" issue)."""

from __future__ import annotations

import bisect
import math
import re
from collections.abc import Callable
from typing import Any

import pytest

from bench_driver import gen_firmware_header as gen
from bench_driver import protocol as proto

CONFIG = gen.HEADER_PATH.parent / "bench_config.h"
START_STEPS = 2000  #: harness: each motor starts this many steps above its lower switch
DIR_SETUP_US = 5  #: TB6600 / DM542 datasheets: DIR >= 5 us ahead of the PUL edge
S, F, ST, T = proto.STATUS, proto.FAULT, proto.STATE, proto.TIMING
HELLO = proto.encode("HELLO", 1, protocol_version=proto.PROTOCOL_VERSION)
Run = Callable[..., Any]


def running_records(until_ms: int, amp: float = 0.02, hz: float = 1.5) -> list[tuple[int, bytes]]:
    """Handshake, HOME, START at 5 s, then a sine setpoint stream at 100 Hz until ``until_ms``."""
    recs = [(0, HELLO), (4, proto.encode("HOME", 2)), (5000, proto.encode("START", 3))]
    for i, t in enumerate(range(5010, until_ms, 10)):
        s = amp * math.sin(2 * math.pi * hz * (t - 5010) / 1000)
        fields = {"host_time_us": t * 1000, "stroke_m": (s, -s, 0.0)}
        recs.append((t, proto.encode("SETPOINT", (4 + i) & 0xFF, fields)))
    return recs


def all_steps(run: Any) -> list[int]:
    """Times [us] of every STEP edge, all axes."""
    return sorted(run.times("S"))


def brake_bound_us() -> float:
    """Stall detection plus braking from v_max at a_estop, +1 ms."""
    lim = proto.LIMITS
    return (T["control_stall_ms"] + 1e3 * lim["v_max_m_s"] / lim["a_estop_m_s2"] + 1.0) * 1e3


def test_unplugged_usb_stops_the_steppers_and_the_watchdog_resets(run_firmware: Run) -> None:
    """Fault 2: the SAM core's write spins for ever on a pulled cable; the steps stop anyway."""
    run = run_firmware(6500, running_records(6500), unplug_ms=5600)
    block = run.times("B")[0] - run.summary["t0_us"]  # the write that found both banks full
    assert 0 < block - 5_600_000 < 5_000 * T["telemetry_period_ms"]
    block += run.summary["t0_us"]
    steps = all_steps(run)
    assert sum(block - 20_000 <= t < block for t in steps) > 100  # moving fast when it hung
    assert steps[-1] <= block + brake_bound_us()
    moved = [abs(run.summary[f"pos {k}"] - run.summary[f"count {k}"]) for k in range(3)]
    assert moved == [0, 0, 0]  # the brake kept the step counter right
    (enabled,) = [v for k, v in run.events if k == "W"]
    assert enabled[0] == 0 and enabled[1] <= 1000 * T["watchdog_ms"]  # in watchdogSetup()
    assert 0 < run.summary["wdt_max_gap_us"] <= 1000  # fed by every loop()
    (reset,) = run.times("R")
    assert reset - block <= enabled[1] + 1000


def test_a_loop_stalled_for_a_moment_latches_control_stall(run_firmware: Run) -> None:
    """The host stops taking IN packets for 50 ms (< watchdog): brake, then a latched fault."""
    run = run_firmware(6000, running_records(6000), in_stall_ms=5600, in_stall_for_ms=50)
    block = run.times("B")[0]
    assert all_steps(run)[-1] <= block + brake_bound_us()
    after = [t for t in run.telemetry() if t["due_time_us"] > block + 60_000]
    assert after and all(t["state"] == ST["FAULT"] for t in after)
    assert all(t["faults"] & F["CONTROL_STALL"] for t in after)
    assert after[-1]["velocity_m_s"] == (0.0, 0.0, 0.0)
    assert run.times("R") == []


@pytest.mark.parametrize("option", [{"low_broken": 1}, {"high_stuck": 2}])
def test_homing_fails_on_a_switch_that_reads_triggered(run_firmware: Run, option: dict) -> None:
    """Fault 8: a lower switch that never releases (broken NC wire) or a triggered upper one."""
    run = run_firmware(3000, [(0, HELLO), (4, proto.encode("HOME", 2))], **option)
    tel = run.telemetry()
    assert not any(t["status"] & S["HOMED"] for t in tel)
    fault = next(t for t in tel if t["state"] == ST["FAULT"])
    assert fault["faults"] & F["HOMING_FAILED"] and fault["faults"] & F["LIMIT_SWITCH"]
    assert fault["due_time_us"] < 1_000_000  # within the back-off, not at the 30 s timeout
    assert all_steps(run)[-1] < fault["due_time_us"]
    assert all(t["state"] == ST["FAULT"] for t in tel[tel.index(fault) :])


def test_imu_missing_at_boot_is_configured_before_its_data_is_used(run_firmware: Run) -> None:
    """Fault 13: the MPU9250 answers only from 1 s: no data until WHO_AM_I, reset, config."""
    run = run_firmware(2500, [(0, HELLO)], imu_from_ms=1000)
    tel = run.telemetry()
    early = [t for t in tel if t["due_time_us"] < 1_000_000]
    assert early and all(
        not t["status"] & S["IMU_OK"] and t["faults"] & F["IMU_FAIL"] for t in early
    )
    ok = [t for t in tel if t["status"] & S["IMU_OK"]]
    assert ok and ok[0]["due_time_us"] < 1_700_000
    assert all(t["accel_raw"][2] == 8192 for t in ok)  # +-4 g, not the +-2 g power-on scale
    reads = [v for k, v in run.events if k == "I"]  # (t, ACCEL_CONFIG, GYRO_CONFIG) per read
    assert reads and all(v[1:] == (0x08, 0x08) for v in reads)


def test_imu_with_a_wrong_who_am_i_is_never_configured_or_used(run_firmware: Run) -> None:
    run = run_firmware(1500, [(0, HELLO)], imu_who=0x00)
    tel = run.telemetry()
    assert tel and all(not t["status"] & S["IMU_OK"] and t["faults"] & F["IMU_FAIL"] for t in tel)
    assert run.times("C") == [] and run.times("I") == []  # no register written, no data read


def test_dir_is_set_up_before_every_step(run_firmware: Run) -> None:
    """Fault 14: reversals at speed, the timer interrupt right after each DIR write of loop()."""
    run = run_firmware(300, jerk_ms=2, preempt_dir=1)
    dirs, steps = run.times("D", 0), run.times("S", 0)
    assert len(dirs) > 100 and len(steps) > 1000
    gaps = [t - dirs[i - 1] for t in steps if (i := bisect.bisect_right(dirs, t)) > 0]
    assert min(gaps) >= DIR_SETUP_US
    assert run.summary["count 0"] == run.summary["pos 0"] - START_STEPS  # no +-1 step errors
    m = re.search(r"#define DIR_SETUP_US (\d+)u", CONFIG.read_text())
    assert m and int(m.group(1)) >= DIR_SETUP_US
