"""The emulated Due's inputs and motion law (issue 31 round 2): contact bounce and glitches on
the limit switches and the e-stop, read through the sketch's debouncing; the hardware e-stop
in the emulated firmware; the feedforward of a target clamped at the soft limit."""

from __future__ import annotations

import pytest

from bench_driver import protocol as proto
from bench_driver.due_firmware import DueFirmware, FirmwareSettings
from bench_driver.due_pins import HIGH, LOW, RISING, EstopDebounce, InputPin
from bench_driver.due_sample import KinematicBench
from bench_driver.motion import AxisTracker
from bench_driver.profiles import STROKE_LIMIT_M

S, F, ST = proto.STATUS, proto.FAULT, proto.STATE
DEBOUNCE_S = proto.TIMING["estop_debounce_ms"] * 1e-3
DT = 0.001


def test_a_bouncing_press_trips_after_its_last_edge_and_a_glitch_never() -> None:
    pin = InputPin(LOW)
    edges: list[tuple[float, int]] = []
    deb = EstopDebounce(pin)
    pin.attach_interrupt(lambda t, lv: (edges.append((t, lv)), deb._edge(t, lv)))
    pin.change(1.0, HIGH, bounce_s=0.003)
    pin.service(1.0025)
    assert pin.digital_read() == LOW  # mid-bounce: the old level again
    pin.service(1.003)
    assert len(edges) == 7 and edges[-1] == (1.003, HIGH)  # CHANGE: every edge
    assert not deb.held(1.003 + DEBOUNCE_S / 2) and deb.held(1.003 + DEBOUNCE_S)
    pin.pulse(2.0, LOW, 0.0015)  # a short release glitch, then pressed again
    pin.service(2.01)
    assert not deb.released(2.01)
    rising: list[float] = []
    pin.attach_interrupt(lambda t, lv: rising.append(t), RISING)
    pin.pulse(3.0, LOW, 0.001)
    pin.service(3.01)
    assert rising == [3.001]
    with pytest.raises(ValueError, match="bounce_s"):
        pin.change(4.0, LOW, bounce_s=-1.0)


def _running_firmware() -> tuple[DueFirmware, float]:
    fw = DueFirmware(KinematicBench(), FirmwareSettings(), homed=True)
    dec = proto.StreamDecoder()
    t = 10.0
    for fr in dec.feed(proto.encode("START", 1), t):
        fw.on_frame(fr, t)
    assert fw.state == ST["RUNNING"]
    return fw, t


def _follow(fw: DueFirmware, t: float, seconds: float, v: float) -> float:
    """Setpoints moving axis 0 at ``v`` [m/s] for ``seconds``, 1 kHz control steps."""
    dec = proto.StreamDecoder()
    for i in range(round(seconds / DT)):
        t += DT
        if i % 10 == 0:
            stroke = (fw.axes[0].pos + v * 0.02, 0.0, 0.0)
            fields = {"host_time_us": int(t * 1e6), "stroke_m": stroke}
            for fr in dec.feed(proto.encode("SETPOINT", i & 0xFF, fields), t):
                fw.on_frame(fr, t)
        fw.control_step(t, DT)
    return t


def test_a_switch_glitch_is_ignored_and_a_held_switch_faults() -> None:
    fw, t = _running_firmware()
    t = _follow(fw, t, 0.2, 0.05)
    assert fw.axes[0].vel > 0.0
    fw.inputs.pin("upper", 0).pulse(t, HIGH, 0.0015)  # EMI on the upper switch, moving up
    t = _follow(fw, t, 0.05, 0.05)
    assert fw.state == ST["RUNNING"] and fw.faults == 0
    fw.inputs.pin("upper", 0).change(t, HIGH, bounce_s=0.003)
    _follow(fw, t, 0.05, 0.05)
    assert fw.state == ST["FAULT"] and fw.faults & F["LIMIT_SWITCH"]


def test_the_estop_brakes_latches_and_home_waits_for_the_release() -> None:
    fw, t = _running_firmware()
    t = _follow(fw, t, 0.3, 0.12)
    v0 = fw.axes[0].vel
    fw.inputs.pin("estop", 0).change(t, HIGH, bounce_s=0.003)
    t_press = t
    while fw.axes[0].vel > 0.0:
        t = _follow(fw, t, DT, 0.12)
    stop_s = t - t_press
    a_estop = proto.LIMITS["a_estop_m_s2"]
    assert stop_s == pytest.approx(0.003 + DEBOUNCE_S + v0 / a_estop, abs=0.003)
    assert fw.state == ST["FAULT"] and fw.faults & F["ESTOP"]
    assert proto.decode_all(fw.telemetry_frame(t))[0].fields["status"] & S["ESTOP_PRESSED"]
    dec = proto.StreamDecoder()

    def home(seq: int) -> list[proto.Message]:
        (frame,) = dec.feed(proto.encode("HOME", seq), t)
        return proto.decode_all(fw.on_frame(frame, t)[1] or b"")

    assert home(2)[0].name == "NACK"
    fw.inputs.pin("estop", 0).change(t, LOW, bounce_s=0.003)
    t += 0.01
    fw.control_step(t, DT)
    assert home(3)[0].name == "ACK" and fw.state == ST["HOMING"] and not fw.estop_tripped


def test_a_target_clamped_at_the_soft_limit_stops_there() -> None:
    """Setpoints ramping past the soft limit at 0.12 m/s (feedforward 0.12 m/s): the axis stops
    at the limit, short of the SOFT_LIMIT fault at limit + margin."""
    ax = AxisTracker()
    peak = 0.0
    for i in range(2000):
        t = i * DT
        target = min(0.12 * t, 0.12)
        ax.track(target, 0.12 if target < 0.12 else 0.0, DT)
        peak = max(peak, ax.pos)
    assert peak == pytest.approx(STROKE_LIMIT_M, abs=2e-4)  # a step's overshoot (1 ms)
    assert peak < STROKE_LIMIT_M + proto.TRAVEL["soft_limit_margin_m"] / 4


def test_steps_beyond_the_drivers_rate_are_lost_unseen() -> None:
    """Open loop: with a 20 kHz driver limit, v_max (0.15 m/s = 24 kHz) loses steps; the step
    counters (telemetry) never see it, only the platform's IMU does."""
    from bench_driver.due_sample import STEPS_PER_M

    assert proto.LIMITS["v_max_m_s"] * STEPS_PER_M == pytest.approx(24_000)
    fw = DueFirmware(KinematicBench(), FirmwareSettings(max_step_rate_hz=20_000.0), homed=True)
    fw.state = ST["RUNNING"]
    for k, ax in enumerate(fw.axes):
        ax.vel = 0.15 if k == 0 else 0.0
    t = 0.0
    for _ in range(100):  # 0.1 s at 24 kHz on axis 0
        t += DT
        fw.axes[0].pos += 0.15 * DT
        fw.measure_now(t, DT)
    assert fw.drivers.lost_m[0] == pytest.approx(0.015)
    assert fw.sample.position_m[0] == pytest.approx(0.015)  # counted: looks like it moved
    assert fw.sample.accel_m_s2 == pytest.approx((0.0, 0.0, proto.G0))  # the platform did not
    fine = DueFirmware(KinematicBench(), FirmwareSettings(), homed=True)
    fine.axes[0].vel = 0.15
    fine.measure_now(DT, DT)
    assert fine.drivers.lost_m == [0.0, 0.0, 0.0]


def test_the_emulated_step_resolution_is_the_sketchs() -> None:
    import re

    from bench_driver import gen_firmware_header as gen
    from bench_driver.due_sample import STEPS_PER_M

    text = (gen.HEADER_PATH.parent / "bench_config.h").read_text(encoding="utf-8")
    num = {n: float(v) for n, v in re.findall(r"#define (\w+) ([0-9.]+)f", text)}
    assert num["MOTOR_STEPS_PER_REV"] * num["MICROSTEPS"] / num["SCREW_LEAD_M"] == STEPS_PER_M


def test_the_watchdog_on_the_slow_rc_stays_well_above_the_stall_guard() -> None:
    """The WDT runs off the internal slow RC (20-44 kHz, not the 32.768 kHz watchdogEnable
    assumes): 100 ms requested is 72.7-160 ms; the stall guard (5 ms) always brakes first."""
    from bench_driver.due_firmware import SLOW_RC_MAX_HZ, SLOW_RC_MIN_HZ, watchdog_period_s

    ms = proto.TIMING["watchdog_ms"]
    assert watchdog_period_s(ms) == pytest.approx(25 / 256)
    shortest, longest = watchdog_period_s(ms, SLOW_RC_MAX_HZ), watchdog_period_s(ms, SLOW_RC_MIN_HZ)
    assert shortest == pytest.approx(0.0727, abs=1e-4) and longest == pytest.approx(0.160)
    assert shortest > 10 * proto.TIMING["control_stall_ms"] * 1e-3
    with pytest.raises(ValueError, match="slow_clock_hz"):
        watchdog_period_s(ms, 0.0)
