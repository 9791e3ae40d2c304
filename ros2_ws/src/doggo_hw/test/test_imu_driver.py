"""The real MPU9250 driver against the register-level emulator (no mocks)."""

from __future__ import annotations

import errno
import math

import numpy as np
import pytest

from doggo_hw import mpu9250 as reg
from doggo_hw.imu_math import quat_from_rpy, quat_to_matrix
from doggo_hw.mpu9250 import Mpu9250, Mpu9250Config, Mpu9250Error, decode_burst
from doggo_hw.mpu9250_emulator import MotionState, Mpu9250Emulator, still

G = reg.STANDARD_GRAVITY


def make(emu: Mpu9250Emulator, **cfg: object) -> Mpu9250:
    driver = Mpu9250(emu, Mpu9250Config(**cfg), sleep=emu.advance)  # type: ignore[arg-type]  # cfg: Mpu9250Config fields
    driver.initialize()
    return driver


def constant_motion(rpy: tuple[float, float, float], omega: tuple[float, float, float]):
    q = tuple(quat_from_rpy(*rpy))
    return lambda _t: MotionState(q, omega, (0.0, 0.0, 0.0))  # type: ignore[arg-type]  # q: a 4-tuple


# --- initialisation --------------------------------------------------------------------------
def test_init_sequence_writes_the_configured_registers() -> None:
    emu = Mpu9250Emulator()
    emu.mpu[reg.INT_ENABLE] = 0xFF  # stale state a reset must clear (the driver never writes it)
    emu.mpu[reg.PWR_MGMT_1] = 0x40  # asleep
    cfg = dict(gyro_range_dps=500, accel_range_g=4, dlpf_cfg=2, accel_dlpf_cfg=5)
    driver = make(emu, sample_rate_divider=9, use_mag=True, **cfg)
    m = emu.mpu
    assert m[reg.INT_ENABLE] == 0x00
    assert m[reg.PWR_MGMT_1] == 0x01
    assert m[reg.PWR_MGMT_2] == 0x00
    assert m[reg.CONFIG] == 2
    assert m[reg.SMPLRT_DIV] == 9
    assert m[reg.GYRO_CONFIG] == 0x08  # FS_SEL 1 in bits 4:3
    assert m[reg.ACCEL_CONFIG] == 0x08
    assert m[reg.ACCEL_CONFIG2] == 5
    assert m[reg.USER_CTRL] == 0x00
    assert m[reg.INT_PIN_CFG] == 0x02
    assert emu.ak[reg.AK_CNTL1] == 0x16
    assert emu.sample_rate_hz == pytest.approx(100.0)
    # Order: reset, then PLL clock; AK8963: power-down, fuse ROM, power-down, continuous 100 Hz.
    mpu_writes = [(r, v) for a, r, v in emu.writes if a == 0x68]
    assert mpu_writes[:2] == [(reg.PWR_MGMT_1, 0x80), (reg.PWR_MGMT_1, 0x01)]
    cntl1 = [v for a, r, v in emu.writes if a == reg.AK8963_ADDRESS and r == reg.AK_CNTL1]
    assert cntl1 == [0x00, 0x0F, 0x00, 0x16]
    assert driver.who_am_i == 0x71
    assert driver.configuration_mismatches() == {}


def test_without_mag_the_ak8963_stays_off_the_bus() -> None:
    emu = Mpu9250Emulator()
    driver = make(emu, use_mag=False)
    assert not emu.bypass_enabled
    assert driver.read_mag() is None
    with pytest.raises(OSError) as info:
        emu.read_byte_data(reg.AK8963_ADDRESS, reg.AK_WIA)
    assert info.value.errno == errno.EREMOTEIO


def test_address_0x69_and_a_wrong_address() -> None:
    emu = Mpu9250Emulator(address=0x69)
    make(emu, address=0x69, use_mag=False)
    with pytest.raises(OSError) as info:
        make(Mpu9250Emulator(address=0x69), address=0x68)
    assert info.value.errno == errno.EREMOTEIO


def test_lost_configuration_is_detected() -> None:
    emu = Mpu9250Emulator()
    driver = make(emu, accel_range_g=16)
    emu.write_byte_data(0x68, reg.PWR_MGMT_1, 0x80)  # e.g. a brown-out
    bad = driver.configuration_mismatches()
    assert f"{reg.ACCEL_CONFIG:#04x}" in bad and f"{reg.INT_PIN_CFG:#04x}" in bad


# --- identity ---------------------------------------------------------------------------------
@pytest.mark.parametrize("who", [0x71, 0x73])
def test_genuine_who_am_i_accepted(who: int) -> None:
    assert make(Mpu9250Emulator(who_am_i=who)).who_am_i == who


@pytest.mark.parametrize("who", [0x70, 0x75], ids=hex)
def test_clone_who_am_i_accepted_without_the_magnetometer(who: int) -> None:
    """MPU-6500-class clones: accel and gyro work, so use_mag false runs on them."""
    omega = (0.2, -0.4, 1.1)
    emu = Mpu9250Emulator(constant_motion((0.0, 0.0, 0.0), omega), who_am_i=who)
    driver = make(emu, use_mag=False, accel_range_g=4, gyro_range_dps=500)
    assert driver.who_am_i == who and driver.part == reg.WHO_AM_I_CLONES[who]
    assert driver.configuration_mismatches() == {}
    s = driver.read()
    np.testing.assert_allclose(s.accel, (0.0, 0.0, G), atol=0.01)
    np.testing.assert_allclose(s.gyro, omega, atol=1e-3)
    assert driver.read_mag() is None
    assert not [w for w in emu.writes if w[0] == reg.AK8963_ADDRESS]


@pytest.mark.parametrize("who", [0x70, 0x75], ids=hex)
def test_clone_who_am_i_refused_when_the_magnetometer_is_used(who: int) -> None:
    emu = Mpu9250Emulator(who_am_i=who)
    with pytest.raises(Mpu9250Error) as info:
        make(emu, use_mag=True)
    text = str(info.value)
    assert f"{who:#04x}" in text and "clone" in text
    assert "no AK8963 magnetometer" in text and "set use_mag false" in text
    assert not emu.writes  # refused before anything is written


@pytest.mark.parametrize("who", [0x70, 0x75], ids=hex)
def test_emulated_clone_has_no_ak8963_on_the_bypass_bus(who: int) -> None:
    emu = Mpu9250Emulator(who_am_i=who)
    assert reg.WHO_AM_I == 0x75 and emu.read_byte_data(0x68, 0x75) == who
    emu.write_byte_data(0x68, reg.INT_PIN_CFG, reg.INT_PIN_BYPASS_EN)
    assert emu.bypass_enabled
    with pytest.raises(OSError) as info:
        emu.read_byte_data(reg.AK8963_ADDRESS, reg.AK_WIA)
    assert info.value.errno == errno.EREMOTEIO
    # A genuine part answers there once bypass is on.
    genuine = Mpu9250Emulator(who_am_i=0x71)
    genuine.write_byte_data(0x68, reg.INT_PIN_CFG, reg.INT_PIN_BYPASS_EN)
    assert genuine.read_byte_data(reg.AK8963_ADDRESS, reg.AK_WIA) == reg.AK_WIA_VALUE


def test_unknown_who_am_i_names_the_value() -> None:
    emu = Mpu9250Emulator(who_am_i=0x12)
    with pytest.raises(Mpu9250Error, match="0x12") as info:
        make(emu)
    assert "0x71" in str(info.value)
    assert not [w for w in emu.writes if w[1] == reg.PWR_MGMT_1]  # nothing written to a stranger
    with pytest.raises(Mpu9250Error, match="0x12"):
        make(Mpu9250Emulator(who_am_i=0x12), use_mag=False)  # unknown parts: never accepted


def test_wrong_ak8963_wia_rejected() -> None:
    emu = Mpu9250Emulator()
    emu.ak[reg.AK_WIA] = 0x00
    with pytest.raises(Mpu9250Error, match="AK8963 WIA read 0x00"):
        make(emu, use_mag=True)


# --- scaling and decoding ---------------------------------------------------------------------
@pytest.mark.parametrize(
    ("gyro_dps", "accel_g"), [(250, 2), (500, 4), (1000, 8), (2000, 16), (250, 16), (2000, 2)]
)
def test_scaling_at_each_full_scale_range(gyro_dps: int, accel_g: int) -> None:
    rpy = (math.radians(20.0), math.radians(-35.0), 0.4)
    omega = (0.5, -1.2, 2.0)  # rad/s, within ±250 °/s
    emu = Mpu9250Emulator(constant_motion(rpy, omega))
    driver = make(emu, gyro_range_dps=gyro_dps, accel_range_g=accel_g, use_mag=False)
    accel_lsb = reg.ACCEL_RANGES_G[accel_g][1]
    gyro_lsb = reg.GYRO_RANGES_DPS[gyro_dps][1]
    assert emu.accel_lsb_per_g == accel_lsb and emu.gyro_lsb_per_dps == gyro_lsb
    expected_f = quat_to_matrix(quat_from_rpy(*rpy)).T @ np.array([0.0, 0.0, G])
    raw = driver.read_raw()
    assert raw[2] == round(expected_f[2] / G * accel_lsb)  # counts scale with the range
    s = driver.read()
    np.testing.assert_allclose(s.accel, expected_f, atol=G / accel_lsb)
    np.testing.assert_allclose(s.gyro, omega, atol=math.radians(1.0 / gyro_lsb))
    assert s.temperature_c == pytest.approx(25.0, abs=0.01)


def test_gyro_saturates_at_full_scale() -> None:
    emu = Mpu9250Emulator(constant_motion((0.0, 0.0, 0.0), (6.0, -6.0, 0.0)))  # 344 °/s
    s = make(emu, gyro_range_dps=250, use_mag=False).read()
    assert math.degrees(s.gyro[0]) == pytest.approx(32767 / 131.0)
    assert math.degrees(s.gyro[1]) == pytest.approx(-32767 / 131.0)


def test_burst_decoding_big_endian_signed() -> None:
    data = [0x00, 0x01, 0xFF, 0xFE, 0x80, 0x00, 0x7F, 0xFF, 0x12, 0x34, 0xFF, 0xFF, 0xED, 0xCC]
    assert decode_burst(data) == (1, -2, -32768, 32767, 0x1234, -1, -0x1234)
    with pytest.raises(ValueError):
        decode_burst(data[:12])


def test_negative_readings_end_to_end() -> None:
    emu = Mpu9250Emulator(constant_motion((math.pi, 0.0, 0.0), (-0.3, -2.0, -0.01)))
    s = make(emu, use_mag=False).read()
    assert s.accel[2] == pytest.approx(-G, abs=0.01)  # upside down
    np.testing.assert_allclose(s.gyro, (-0.3, -2.0, -0.01), atol=1e-3)


def test_sleeping_chip_freezes_data() -> None:
    emu = Mpu9250Emulator()
    driver = make(emu, use_mag=False)
    emu.write_byte_data(0x68, reg.PWR_MGMT_1, 0x40)
    emu.motion = constant_motion((0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    emu.advance(0.1)
    assert driver.read().gyro[0] == 0.0


# --- magnetometer -----------------------------------------------------------------------------
@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, -30.0])
def test_mag_adjustment_and_axis_alignment(yaw_deg: float) -> None:
    field_world = np.array([5e-6, 22e-6, -41e-6])
    rpy = (math.radians(15.0), 0.0, math.radians(yaw_deg))
    emu = Mpu9250Emulator(still(*rpy), magnetic_field_world=field_world, asa=(0xB0, 0x60, 0x80))
    driver = make(emu, use_mag=True)
    np.testing.assert_allclose(
        driver.mag_adjustment, [(0xB0 - 128) / 256 + 1, (0x60 - 128) / 256 + 1, 1.0]
    )
    emu.advance(0.011)
    m = driver.read_mag()
    assert m is not None
    expected = quat_to_matrix(quat_from_rpy(*rpy)).T @ field_world
    np.testing.assert_allclose(m, expected, atol=0.2e-6)
    # The AK8963's own x register holds the sensor-frame y component (axes swapped).
    hx = int.from_bytes(bytes(emu.ak[reg.AK_HXL : reg.AK_HXL + 2]), "little", signed=True)
    assert hx * 0.15e-6 * driver.mag_adjustment[0] == pytest.approx(expected[1], abs=0.2e-6)


def test_mag_data_ready_and_overflow() -> None:
    emu = Mpu9250Emulator()
    driver = make(emu, use_mag=True)
    emu.advance(0.011)
    assert driver.read_mag() is not None
    assert driver.read_mag() is None  # ST2 read cleared DRDY; no new sample yet
    emu.advance(0.010)
    assert driver.read_mag() is not None
    emu.magnetic_field_world = np.array([0.0, 0.0, -5e-3])  # 5 mT: over the AK8963 range
    emu.advance(0.010)
    assert driver.read_mag() is None
    assert driver.last_mag_overflow and driver.mag_overflow_count == 1


def test_mag_14_bit_output_scaled_from_st2() -> None:
    emu = Mpu9250Emulator(magnetic_field_world=(0.0, 30e-6, -30e-6))
    driver = make(emu, use_mag=True)
    emu.write_byte_data(reg.AK8963_ADDRESS, reg.AK_CNTL1, 0x06)  # 14-bit, 100 Hz
    emu.advance(0.011)
    m = driver.read_mag()
    assert m is not None
    np.testing.assert_allclose(m, (0.0, 30e-6, -30e-6), atol=0.7e-6)


# --- faults ------------------------------------------------------------------------------------
def test_missing_device_raises_errno_121() -> None:
    emu = Mpu9250Emulator(missing=True)
    with pytest.raises(OSError) as info:
        make(emu)
    assert info.value.errno == 121


def test_io_error_window_then_recovery() -> None:
    emu = Mpu9250Emulator()
    driver = make(emu, use_mag=False)
    t = emu.now()
    emu.add_io_error(t + 0.1, t + 0.2)
    driver.read()
    emu.advance(0.15)
    with pytest.raises(OSError):
        driver.read()
    emu.advance(0.1)
    assert driver.read().accel[2] == pytest.approx(G, abs=0.01)
    assert driver.configuration_mismatches() == {}


def test_power_loss_window_resets_the_chip() -> None:
    emu = Mpu9250Emulator()
    driver = make(emu, use_mag=False, accel_range_g=8)
    t = emu.now()
    emu.add_io_error(t, t + 0.1, power_loss=True)
    with pytest.raises(OSError):
        driver.read()
    emu.advance(0.2)
    assert driver.configuration_mismatches()
    driver.initialize()
    emu.advance(0.01)
    assert driver.read().accel[2] == pytest.approx(G, abs=0.01)
