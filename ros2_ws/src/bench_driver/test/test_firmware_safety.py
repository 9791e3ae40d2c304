"""Safety of the real sketch on the host harness: a stalled loop, homing switches, the bench
IMU's bring-up and the stepper DIR timing (faults of the "Rig hardening" issue); the hardware
e-stop (issue 31 item 7), debounced inputs and the clamped feedforward (issue 31 round 2).

The e-stop input has an edge interrupt (``attachInterrupt(..., CHANGE)``) that the harness runs
at each edge's time; ``bounce_us`` makes every contact change chatter before it settles and
``glitch_us`` injects a short triggered pulse (EMI) on the e-stop or a lower switch."""

from __future__ import annotations

import bisect
import math
import re
from collections.abc import Callable
from typing import Any

import pytest

from bench_driver import gen_firmware_header as gen
from bench_driver import protocol as proto
from bench_driver.profiles import STROKE_LIMIT_M

CONFIG = gen.HEADER_PATH.parent / "bench_config.h"
START_STEPS = 2000  #: harness: each motor starts this many steps above its lower switch
DIR_SETUP_US = 5  #: TB6600 / DM542 datasheets: DIR >= 5 us ahead of the PUL edge
S, F, ST, T, LIM = proto.STATUS, proto.FAULT, proto.STATE, proto.TIMING, proto.LIMITS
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


BOUNCE_US = 3000  #: a mushroom button's contact bounce, settled within 3 ms


def replies(run: Any, name: str) -> list[tuple[str, int]]:
    """(ACK / NACK, error) answers to ``name``, in order."""
    mid = proto.MSG[name]
    return [
        (m.name, m.fields.get("error", 0))
        for m in run.msgs
        if m.name in ("ACK", "NACK") and m.fields["acked_id"] == mid
    ]


def test_estop_brakes_the_steppers_and_home_clears_it_after_release(run_firmware: Run) -> None:
    """Pressed while running (bouncing): the step ISR brakes at a_estop, ESTOP latches and is
    reported while pressed; HOME is refused until the button is released, then accepted."""
    recs = running_records(5600)
    recs += [(6100, proto.encode("HOME", 200)), (6500, proto.encode("HOME", 201))]
    run = run_firmware(6800, recs, estop_ms=5600, estop_release_ms=6200, bounce_us=BOUNCE_US)
    t0 = run.summary["t0_us"]
    press = t0 + 5_600_000
    steps = [t for t in all_steps(run) if t < t0 + 6_500_000]  # before the second HOME
    assert sum(press - 20_000 <= t < press for t in steps) > 100  # moving fast when pressed
    brake_us = 1e6 * LIM["v_max_m_s"] / LIM["a_estop_m_s2"]
    tripped_by = press + BOUNCE_US + 1000 * T["estop_debounce_ms"] + 20  # last edge + hold
    assert press + BOUNCE_US < steps[-1] <= tripped_by + brake_us + 1000  # braked, not cut
    assert all(run.summary[f"pos {k}"] == run.summary[f"count {k}"] for k in range(3))
    assert run.summary["driver_enable_level"] == 0  # drivers kept enabled, holding
    tel = run.telemetry()
    pressed = [t for t in tel if tripped_by + 1000 < t["due_time_us"] < t0 + 6_100_000]
    assert pressed and all(t["state"] == ST["FAULT"] for t in pressed)
    assert all(t["faults"] & F["ESTOP"] and t["status"] & S["ESTOP_PRESSED"] for t in pressed)
    assert pressed[-1]["velocity_m_s"] == (0.0, 0.0, 0.0)
    assert replies(run, "HOME")[-2:] == [("NACK", proto.ERROR["FAULT_LATCHED"]), ("ACK", 0)]
    after = [t for t in tel if t["due_time_us"] > t0 + 6_510_000]
    assert after and all(t["state"] == ST["HOMING"] for t in after)
    assert not any(t["status"] & S["ESTOP_PRESSED"] for t in after)


def test_a_glitch_on_the_estop_input_is_ignored(run_firmware: Run) -> None:
    """A 1.5 ms pulse (< the debounce time) on the e-stop input does not stop the bench."""
    run = run_firmware(6000, running_records(6000), estop_glitch_ms=5600, glitch_us=1500)
    tel = [t for t in run.telemetry() if t["due_time_us"] > run.summary["t0_us"] + 5_100_000]
    assert tel and all(t["state"] == ST["RUNNING"] for t in tel)
    assert not any(t["faults"] & F["ESTOP"] for t in tel)


def test_an_estop_pressed_in_a_hung_loop_still_brakes(run_firmware: Run) -> None:
    """The e-stop is decided in the step ISR: pressed while loop() spins in a USB write."""
    run = run_firmware(
        5700, running_records(5700), in_stall_ms=5600, in_stall_for_ms=1000, estop_ms=5601
    )
    block = run.times("B")[0]
    assert all_steps(run)[-1] <= block + 1e6 * LIM["v_max_m_s"] / LIM["a_estop_m_s2"] + 6000


def test_homing_ignores_a_switch_glitch_and_bounce(run_firmware: Run) -> None:
    """A 1.5 ms glitch on a lower switch during the fast seek, and bouncing contacts: homing
    still ends at mid travel, zeroed at the switch's first contact."""
    run = run_firmware(
        5000,
        [(0, HELLO), (4, proto.encode("HOME", 2))],
        low_glitch_ms=200,
        glitch_us=1500,
        bounce_us=BOUNCE_US,
    )
    last = run.telemetry()[-1]
    assert last["state"] == ST["IDLE"] and last["status"] & S["HOMED"], last
    assert last["faults"] == 0
    for k in range(3):  # mid travel, and the counter agrees with the motor to within a step
        assert abs(run.summary[f"pos {k}"] - run.summary[f"count {k}"]) <= 1
        assert abs(last["position_m"][k]) < 1e-5


def test_a_target_clamped_at_the_soft_limit_drops_its_feedforward(run_firmware: Run) -> None:
    """Setpoints ramping past the soft limit at 0.12 m/s: the axis stops at the limit (the
    feedforward once carried it v_ff / KP = 3 mm past it: SOFT_LIMIT)."""
    recs = [(0, HELLO), (4, proto.encode("HOME", 2)), (5000, proto.encode("START", 3))]
    for i, t in enumerate(range(5010, 7000, 10)):
        s = min(0.12 * (t - 5010) / 1000, 0.12)
        fields = {"host_time_us": t * 1000, "stroke_m": (s, 0.0, 0.0)}
        recs.append((t, proto.encode("SETPOINT", (4 + i) & 0xFF, fields)))
    tel = run_firmware(7000, recs).telemetry()
    run_tel = [t for t in tel if t["due_time_us"] > 5_100_000]
    assert run_tel and all(t["state"] == ST["RUNNING"] for t in run_tel)
    assert not any(t["faults"] & F["SOFT_LIMIT"] for t in tel)
    peak = max(t["position_m"][0] for t in run_tel)
    assert math.isclose(peak, STROKE_LIMIT_M, abs_tol=2e-4)


def test_a_stuck_i2c_bus_stalls_the_loop_once_and_the_bench_runs_on(run_firmware: Run) -> None:
    """The SAM Wire library's waits count polls (about 10 ms each on a stuck bus): the first
    one in motion trips the 5 ms stall guard (braked, CONTROL_STALL); then Wire is left alone
    while the bench may move, and a probe's stall at rest latches nothing: HOME and START work
    and the bench runs without Gyro B (IMU_FAIL), never reset by the watchdog."""
    recs = running_records(5600)
    recs += [(6100, proto.encode("HOME", 200)), (15000, proto.encode("START", 201))]
    for i, t in enumerate(range(15010, 16000, 10)):
        fields = {"host_time_us": t * 1000, "stroke_m": (0.005, -0.005, 0.0)}
        recs.append((t, proto.encode("SETPOINT", (i + 10) & 0xFF, fields)))
    run = run_firmware(16000, recs, i2c_stuck_ms=5500)
    t0 = run.summary["t0_us"]
    tel = run.telemetry()
    stalled = [t for t in tel if t0 + 5_600_000 < t["due_time_us"] < t0 + 6_100_000]
    assert stalled and all(t["faults"] & F["CONTROL_STALL"] for t in stalled)
    assert run.times("R") == []  # no watchdog reset
    homed = next(t for t in tel if t["due_time_us"] > t0 + 6_200_000 and t["state"] == ST["IDLE"])
    assert homed["status"] & S["HOMED"] and not homed["faults"] & F["CONTROL_STALL"]
    running = [t for t in tel if t["due_time_us"] > t0 + 15_100_000]
    assert running and all(t["state"] == ST["RUNNING"] for t in running)
    assert all(t["faults"] == F["IMU_FAIL"] and not t["status"] & S["IMU_OK"] for t in running)
    assert running[-1]["position_m"][0] == pytest.approx(0.005, abs=2e-4)
