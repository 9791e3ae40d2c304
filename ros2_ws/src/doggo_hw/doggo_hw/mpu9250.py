"""Register-level MPU9250 (accel/gyro/temperature) + AK8963 (magnetometer) driver over I2C.

The driver talks to any object with the three ``smbus2.SMBus`` methods it uses
(``read_byte_data``, ``write_byte_data``, ``read_i2c_block_data``): a real ``smbus2.SMBus(1)``
on the robot, or :class:`doggo_hw.mpu9250_emulator.Mpu9250Emulator` in tests and simulation.
Register values follow the InvenSense MPU-9250 Register Map (RM-MPU-9250A-00 rev 1.6) and the AKM AK8963 datasheet (summarised in docs/hardware.md).

Parts: a genuine MPU9250 (WHO_AM_I 0x71) or MPU9255 (0x73) carries the AK8963. Boards sold as
MPU9250 that answer 0x70 or 0x75 are MPU-6500-class dies without it: their accelerometer and
gyro work, so the driver accepts them with ``use_mag`` false and refuses them with ``use_mag``
true (the AK8963 is simply not on the bus).

Frames: every vector returned is in the accel/gyro sensor frame printed on the chip; the
magnetometer's own axes (x and y swapped, z inverted) are rotated into it here.
Units: m/s^2, rad/s, tesla, degrees Celsius.  I/O errors propagate as ``OSError``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

# --- MPU9250 registers -------------------------------------------------------------------------
SMPLRT_DIV = 0x19
CONFIG = 0x1A
GYRO_CONFIG = 0x1B
ACCEL_CONFIG = 0x1C
ACCEL_CONFIG2 = 0x1D
INT_PIN_CFG = 0x37
INT_ENABLE = 0x38
ACCEL_XOUT_H = 0x3B  #: first of the 14 data bytes: accel x,y,z, temp, gyro x,y,z
USER_CTRL = 0x6A
PWR_MGMT_1 = 0x6B
PWR_MGMT_2 = 0x6C
WHO_AM_I = 0x75

PWR_RESET = 0x80  #: PWR_MGMT_1 H_RESET
PWR_CLOCK_PLL = 0x01  #: PWR_MGMT_1 CLKSEL = auto-select PLL
INT_PIN_BYPASS_EN = 0x02  #: INT_PIN_CFG BYPASS_EN: AK8963 on the host bus
USER_CTRL_I2C_MST_EN = 0x20

#: Genuine parts (accel, gyro and the AK8963 magnetometer).
WHO_AM_I_ACCEPTED: dict[int, str] = {0x71: "MPU9250", 0x73: "MPU9255"}
#: MPU-6500-class parts sold as MPU9250: the MPU9250 register map for accel and gyro, but no
#: AK8963. Accepted only with ``use_mag`` false.
WHO_AM_I_CLONES: dict[int, str] = {
    0x70: "MPU-6500-class clone (MPU6500 die)",
    0x75: "MPU-6500-class clone",
}

MPU9250_ADDRESSES = (0x68, 0x69)  #: AD0 low / high

# --- AK8963 registers --------------------------------------------------------------------------
AK8963_ADDRESS = 0x0C
AK_WIA = 0x00
AK_WIA_VALUE = 0x48
AK_ST1 = 0x02
AK_HXL = 0x03  #: HXL..HZH then ST2: 7 bytes, little-endian
AK_ST2 = 0x09
AK_CNTL1 = 0x0A
AK_CNTL2 = 0x0B
AK_ASAX = 0x10  #: fuse-ROM sensitivity adjustment x, y, z

AK_MODE_POWER_DOWN = 0x00
AK_MODE_SINGLE = 0x01
AK_MODE_CONT_8HZ = 0x02
AK_MODE_CONT_100HZ = 0x06
AK_MODE_FUSE_ROM = 0x0F
AK_BIT_16 = 0x10  #: CNTL1 BIT: 16-bit output
AK_ST1_DRDY = 0x01
AK_ST1_DOR = 0x02
AK_ST2_HOFL = 0x08
AK_ST2_BITM = 0x10

# --- Scales ------------------------------------------------------------------------------------
STANDARD_GRAVITY = 9.80665  #: m/s^2 per g
#: Full-scale range -> (FS_SEL bits, LSB per unit).
ACCEL_RANGES_G: dict[int, tuple[int, float]] = {
    2: (0, 16384.0),
    4: (1, 8192.0),
    8: (2, 4096.0),
    16: (3, 2048.0),
}
GYRO_RANGES_DPS: dict[int, tuple[int, float]] = {
    250: (0, 131.0),
    500: (1, 65.5),
    1000: (2, 32.8),
    2000: (3, 16.4),
}
TEMP_SENSITIVITY_LSB_PER_C = 333.87
TEMP_OFFSET_C = 21.0
MAG_TESLA_PER_LSB_16BIT = 0.15e-6
MAG_TESLA_PER_LSB_14BIT = 0.6e-6

Vec3 = NDArray[np.float64]


class SMBusLike(Protocol):
    """The subset of ``smbus2.SMBus`` this driver uses."""

    def read_byte_data(self, i2c_addr: int, register: int, force: bool | None = None) -> int:
        """Read one register."""
        ...

    def write_byte_data(
        self, i2c_addr: int, register: int, value: int, force: bool | None = None
    ) -> None:
        """Write one register."""
        ...

    def read_i2c_block_data(
        self, i2c_addr: int, register: int, length: int, force: bool | None = None
    ) -> list[int]:
        """Read ``length`` consecutive registers."""
        ...


class Mpu9250Error(RuntimeError):
    """The device answered but is not what we expect (identity, configuration read-back)."""


@dataclass(frozen=True)
class Mpu9250Config:
    """Static configuration written at :meth:`Mpu9250.initialize`."""

    address: int = 0x68
    gyro_range_dps: int = 2000  #: 250, 500, 1000 or 2000
    accel_range_g: int = 8  #: 2, 4, 8 or 16
    dlpf_cfg: int = 3  #: CONFIG DLPF_CFG: 3 = gyro 41 Hz bandwidth, 1 kHz internal rate
    accel_dlpf_cfg: int = 3  #: ACCEL_CONFIG2 A_DLPFCFG: 3 = 44.8 Hz (A_FCHOICE_B = 0)
    sample_rate_divider: int = 4  #: SMPLRT_DIV: rate = 1 kHz / (1 + div) = 200 Hz
    use_mag: bool = True  #: enable bypass and configure the AK8963

    def __post_init__(self) -> None:
        if self.address not in MPU9250_ADDRESSES:
            raise ValueError(f"MPU9250 address must be 0x68 or 0x69, got {self.address:#04x}")
        if self.gyro_range_dps not in GYRO_RANGES_DPS:
            raise ValueError(
                f"gyro_range_dps {self.gyro_range_dps} not in {sorted(GYRO_RANGES_DPS)}"
            )
        if self.accel_range_g not in ACCEL_RANGES_G:
            raise ValueError(f"accel_range_g {self.accel_range_g} not in {sorted(ACCEL_RANGES_G)}")
        for name in ("dlpf_cfg", "accel_dlpf_cfg"):
            if not 0 <= getattr(self, name) <= 7:
                raise ValueError(f"{name} must be 0..7")
        if not 0 <= self.sample_rate_divider <= 255:
            raise ValueError("sample_rate_divider must be 0..255")

    @property
    def sample_rate_hz(self) -> float:
        """Output data rate set by SMPLRT_DIV (valid with DLPF_CFG 1..6)."""
        return 1000.0 / (1 + self.sample_rate_divider)

    def expected_registers(self) -> dict[int, int]:
        """MPU9250 register values :meth:`Mpu9250.initialize` writes (for read-back checks)."""
        regs = {
            PWR_MGMT_1: PWR_CLOCK_PLL,
            PWR_MGMT_2: 0x00,
            CONFIG: self.dlpf_cfg,
            SMPLRT_DIV: self.sample_rate_divider,
            GYRO_CONFIG: GYRO_RANGES_DPS[self.gyro_range_dps][0] << 3,
            ACCEL_CONFIG: ACCEL_RANGES_G[self.accel_range_g][0] << 3,
            ACCEL_CONFIG2: self.accel_dlpf_cfg,
        }
        if self.use_mag:
            regs[USER_CTRL] = 0x00
            regs[INT_PIN_CFG] = INT_PIN_BYPASS_EN
        return regs


@dataclass(frozen=True)
class ImuSample:
    """One accel/temperature/gyro reading in SI units, sensor frame."""

    accel: Vec3  #: specific force [m/s^2] (at rest, z up reads +9.81)
    gyro: Vec3  #: angular velocity [rad/s]
    temperature_c: float  #: die temperature [°C]


def decode_burst(data: list[int] | bytes) -> tuple[int, ...]:
    """Decode the 14 bytes from ACCEL_XOUT_H into 7 signed ints (ax, ay, az, t, gx, gy, gz)."""
    if len(data) != 14:
        raise ValueError(f"expected 14 bytes, got {len(data)}")
    out = []
    for i in range(0, 14, 2):
        v = (data[i] << 8) | data[i + 1]
        out.append(v - 0x10000 if v & 0x8000 else v)
    return tuple(out)


def ak8963_to_sensor_frame(v: Vec3) -> Vec3:
    """Rotate an AK8963-axes vector into the accel/gyro frame: x<->y swapped, z inverted."""
    return np.array([v[1], v[0], -v[2]], dtype=float)


class Mpu9250:
    """MPU9250 + AK8963 on one I2C bus.

    ``sleep`` is the delay function used between configuration steps (``time.sleep`` on
    hardware; an emulator may pass its virtual clock's ``advance``).
    """

    def __init__(
        self,
        bus: SMBusLike,
        config: Mpu9250Config | None = None,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.bus = bus
        self.config = config or Mpu9250Config()
        self._sleep = sleep
        self.who_am_i: int | None = None
        self.part: str | None = None  #: what WHO_AM_I identified, e.g. "MPU9250"
        self.mag_adjustment: Vec3 = np.ones(3)  #: (ASA - 128) / 256 + 1 per AK8963 axis
        self.mag_overflow_count = 0
        self.last_mag_overflow = False
        self._accel_scale = STANDARD_GRAVITY / ACCEL_RANGES_G[self.config.accel_range_g][1]
        self._gyro_scale = math.radians(1.0) / GYRO_RANGES_DPS[self.config.gyro_range_dps][1]

    # -- helpers --------------------------------------------------------------------------------
    def _write(self, reg: int, value: int) -> None:
        self.bus.write_byte_data(self.config.address, reg, value)

    def _read(self, reg: int) -> int:
        return self.bus.read_byte_data(self.config.address, reg)

    def _ak_write(self, reg: int, value: int) -> None:
        self.bus.write_byte_data(AK8963_ADDRESS, reg, value)

    def _ak_read(self, reg: int) -> int:
        return self.bus.read_byte_data(AK8963_ADDRESS, reg)

    # -- set-up ---------------------------------------------------------------------------------
    def check_identity(self) -> int:
        """Read WHO_AM_I and check the part fits the configuration.

        0x71 / 0x73 are accepted always; the MPU-6500-class clones 0x70 / 0x75 only with
        ``use_mag`` false (they have no AK8963). Anything else raises :class:`Mpu9250Error`.
        """
        value = self._read(WHO_AM_I)
        self.who_am_i = value
        addr = self.config.address
        if value in WHO_AM_I_ACCEPTED:
            self.part = WHO_AM_I_ACCEPTED[value]
            return value
        if value in WHO_AM_I_CLONES:
            if not self.config.use_mag:
                self.part = WHO_AM_I_CLONES[value]
                return value
            raise Mpu9250Error(
                f"WHO_AM_I at {addr:#04x} read {value:#04x}: an {WHO_AM_I_CLONES[value]}, not a "
                "genuine MPU9250 (0x71) / MPU9255 (0x73). Its accelerometer and gyro work, but "
                "it has no AK8963 magnetometer: set use_mag false to run without the "
                "magnetometer, or fit a genuine MPU9250 to use it"
            )
        raise Mpu9250Error(
            f"WHO_AM_I at {addr:#04x} read {value:#04x}, expected 0x71 (MPU9250) or 0x73 "
            "(MPU9255), or with use_mag false 0x70 / 0x75 (MPU-6500-class clones without a "
            "magnetometer)"
        )

    def initialize(self) -> None:
        """Identify, reset and configure the MPU9250 (and the AK8963 if ``use_mag``)."""
        cfg = self.config
        self.check_identity()
        self._write(PWR_MGMT_1, PWR_RESET)
        self._sleep(0.1)
        self._write(PWR_MGMT_1, PWR_CLOCK_PLL)
        self._sleep(0.05)
        self._write(PWR_MGMT_2, 0x00)
        self._write(CONFIG, cfg.dlpf_cfg)
        self._write(SMPLRT_DIV, cfg.sample_rate_divider)
        self._write(GYRO_CONFIG, GYRO_RANGES_DPS[cfg.gyro_range_dps][0] << 3)
        self._write(ACCEL_CONFIG, ACCEL_RANGES_G[cfg.accel_range_g][0] << 3)
        self._write(ACCEL_CONFIG2, cfg.accel_dlpf_cfg)
        if cfg.use_mag:
            self._write(USER_CTRL, 0x00)
            self._write(INT_PIN_CFG, INT_PIN_BYPASS_EN)
            self._sleep(0.01)
        bad = self.configuration_mismatches()
        if bad:
            raise Mpu9250Error(f"MPU9250 register read-back mismatch: {bad}")
        if cfg.use_mag:
            self._init_ak8963()
        # The data registers still hold a sample taken with the reset full-scale ranges until
        # the next sample; wait for a few samples (and the DLPF to settle) before reading.
        self._sleep(max(0.03, 5.0 / cfg.sample_rate_hz))

    def _init_ak8963(self) -> None:
        wia = self._ak_read(AK_WIA)
        if wia != AK_WIA_VALUE:
            raise Mpu9250Error(
                f"AK8963 WIA read {wia:#04x}, expected {AK_WIA_VALUE:#04x}: magnetometer "
                "missing or a clone board; set use_mag false to run without it"
            )
        self._ak_write(AK_CNTL1, AK_MODE_POWER_DOWN)
        self._sleep(0.01)
        self._ak_write(AK_CNTL1, AK_MODE_FUSE_ROM)
        self._sleep(0.01)
        asa = self.bus.read_i2c_block_data(AK8963_ADDRESS, AK_ASAX, 3)
        self.mag_adjustment = np.array([(a - 128) / 256.0 + 1.0 for a in asa])
        self._ak_write(AK_CNTL1, AK_MODE_POWER_DOWN)
        self._sleep(0.01)
        self._ak_write(AK_CNTL1, AK_BIT_16 | AK_MODE_CONT_100HZ)
        self._sleep(0.01)

    def configuration_mismatches(self) -> dict[str, tuple[int, int]]:
        """Registers whose value differs from the configuration: ``{reg: (read, expected)}``.

        Empty when configured; after a brown-out the registers are back at reset values.
        """
        bad = {}
        for reg, expected in self.config.expected_registers().items():
            value = self._read(reg)
            if value != expected:
                bad[f"{reg:#04x}"] = (value, expected)
        return bad

    # -- data -----------------------------------------------------------------------------------
    def read_raw(self) -> tuple[int, ...]:
        """One 14-byte burst from ACCEL_XOUT_H decoded to (ax, ay, az, temp, gx, gy, gz) counts."""
        return decode_burst(self.bus.read_i2c_block_data(self.config.address, ACCEL_XOUT_H, 14))

    def read(self) -> ImuSample:
        """Read accel, temperature and gyro in SI units (one consistent burst)."""
        ax, ay, az, t, gx, gy, gz = self.read_raw()
        return ImuSample(
            accel=np.array([ax, ay, az], dtype=float) * self._accel_scale,
            gyro=np.array([gx, gy, gz], dtype=float) * self._gyro_scale,
            temperature_c=t / TEMP_SENSITIVITY_LSB_PER_C + TEMP_OFFSET_C,
        )

    def read_mag(self) -> Vec3 | None:
        """New magnetometer reading [T] in the sensor frame, or None.

        None when ST1 reports no new data, or when ST2 flags a magnetic overflow (the sample is
        then invalid: ``last_mag_overflow`` is set and ``mag_overflow_count`` incremented).
        Reading ST2 ends the AK8963 read cycle, so the 7 bytes are always read together.
        """
        if not self.config.use_mag:
            return None
        st1 = self._ak_read(AK_ST1)
        if not st1 & AK_ST1_DRDY:
            return None
        data = self.bus.read_i2c_block_data(AK8963_ADDRESS, AK_HXL, 7)
        st2 = data[6]
        self.last_mag_overflow = bool(st2 & AK_ST2_HOFL)
        if self.last_mag_overflow:
            self.mag_overflow_count += 1
            return None
        raw = []
        for i in range(0, 6, 2):
            v = data[i] | (data[i + 1] << 8)
            raw.append(v - 0x10000 if v & 0x8000 else v)
        lsb = MAG_TESLA_PER_LSB_16BIT if st2 & AK_ST2_BITM else MAG_TESLA_PER_LSB_14BIT
        ak = np.array(raw, dtype=float) * self.mag_adjustment * lsb
        return ak8963_to_sensor_frame(ak)
