"""An emulated I2C bus holding an MPU9250 and its AK8963, at the ``smbus2.SMBus`` interface.

:class:`Mpu9250Emulator` implements ``read_byte_data``, ``write_byte_data``,
``read_i2c_block_data`` (and ``close``) with a register map for the MPU9250 (0x68 or 0x69)
and the AK8963 (0x0C, on the bus only while INT_PIN_CFG BYPASS_EN is set and USER_CTRL
I2C_MST_EN is clear).  Writes are honoured: H_RESET restores reset values, the full-scale
bits change the scaling of the raw counts, SLEEP freezes the data registers, SMPLRT_DIV /
DLPF_CFG set the rate at which they refresh, CNTL1 selects power-down / single / continuous
8 or 100 Hz / fuse-ROM (ASA readable only there) and 14/16-bit output, CNTL2 soft-resets;
ST1 DRDY/DOR and ST2 HOFL/BITM behave as in the datasheet (reading ST2 clears DRDY).
Digital low-pass filtering is not modelled.

Readings come from a motion: a callable ``t -> (q_xyzw, omega, accel)`` where ``q_xyzw`` is
the sensor frame's orientation in the world (ENU, z up), ``omega`` its angular velocity [rad/s]
in the sensor frame and ``accel`` its linear acceleration [m/s^2] in the **world** frame
(gravity excluded).  The accelerometer measures ``R^T (accel - gravity)``.  The world magnetic
field [T] is rotated into the sensor frame and then into the AK8963 axes (x and y swapped, z
inverted).  :class:`SensorErrors` adds biases, scale errors, hard/soft iron and noise.

Time comes from ``clock`` (e.g. ``time.monotonic`` or a simulator's clock); without one the
emulator keeps a virtual time that :meth:`Mpu9250Emulator.advance` moves on.

Faults: ``missing`` (every access raises ``OSError(121)``, what a real absent device gives),
I/O errors between t0 and t1 (optionally with a power-on reset when the window ends, as after
a brown-out), and a configurable WHO_AM_I value (register 0x75).  A clone (WHO_AM_I 0x70 or
0x75, an MPU-6500-class die sold as MPU9250) keeps the same accel/gyro register map but has no
AK8963: nothing answers at 0x0C even with bypass enabled (``ak8963`` overrides this).
"""

from __future__ import annotations

import errno as errno_mod
import itertools
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from doggo_hw import mpu9250 as reg
from doggo_hw.imu_math import quat_from_axis_angle, quat_from_rpy, quat_multiply, quat_to_matrix

#: Earth field used by default [T], ENU world: 20 µT north (y), 40 µT down.
DEFAULT_FIELD_WORLD_T = (0.0, 20e-6, -40e-6)
#: Fuse-ROM sensitivity adjustment values of the emulated AK8963 (typical spread).
DEFAULT_ASA = (0xB0, 0xB4, 0xA6)
AK_OVERFLOW_T = 4912e-6  #: |x|+|y|+|z| at which ST2 HOFL is set


class MotionState(NamedTuple):
    """Sensor motion at one instant (see module docstring for frames)."""

    quaternion_xyzw: tuple[float, float, float, float]
    angular_velocity: tuple[float, float, float]  #: rad/s, sensor frame
    linear_acceleration: tuple[float, float, float]  #: m/s^2, world frame, gravity excluded


Motion = Callable[[float], Sequence[Sequence[float]]]


def still(roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0) -> Motion:
    """A sensor held still at a fixed roll/pitch/yaw [rad]."""
    q = tuple(quat_from_rpy(roll, pitch, yaw))

    def motion(_t: float) -> MotionState:
        return MotionState(q, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    return motion


def sway(amplitude_rad: float = math.radians(5.0), frequency_hz: float = 0.5) -> Motion:
    """Roll oscillating as ``A sin(2 pi f t)`` about the sensor x axis."""
    w = 2.0 * math.pi * frequency_hz

    def motion(t: float) -> MotionState:
        roll = amplitude_rad * math.sin(w * t)
        rate = amplitude_rad * w * math.cos(w * t)
        return MotionState(tuple(quat_from_rpy(roll, 0.0, 0.0)), (rate, 0.0, 0.0), (0.0, 0.0, 0.0))

    return motion


def keyframes(
    orientations: Sequence[Sequence[float]], hold_s: float = 1.5, move_s: float = 1.0
) -> Motion:
    """Hold each orientation (x, y, z, w) ``hold_s``, turning between them in ``move_s``.

    Each turn is a constant-rate rotation about a fixed body axis, so the angular velocity is
    consistent with the orientation.  After the last keyframe the sensor stays still.
    """
    qs = [np.asarray(q, dtype=float) / np.linalg.norm(q) for q in orientations]
    segment = hold_s + move_s
    moves = []
    for a, b in itertools.pairwise(qs):
        a_inv = np.array([-a[0], -a[1], -a[2], a[3]])
        d = quat_multiply(a_inv, b)
        if d[3] < 0:
            d = -d
        angle = 2.0 * math.acos(min(1.0, d[3]))
        s = math.sqrt(max(0.0, 1.0 - d[3] ** 2))
        axis = d[:3] / s if s > 1e-12 else np.array([1.0, 0.0, 0.0])
        moves.append((axis, angle))

    def motion(t: float) -> MotionState:
        zero = (0.0, 0.0, 0.0)
        i = int(t // segment) if t > 0 else 0
        if i >= len(moves):
            return MotionState(tuple(qs[-1]), zero, zero)
        tau = t - i * segment
        if tau < hold_s:
            return MotionState(tuple(qs[i]), zero, zero)
        axis, angle = moves[i]
        frac = (tau - hold_s) / move_s
        q = quat_multiply(qs[i], quat_from_axis_angle(axis, angle * frac))
        return MotionState(tuple(q), tuple(axis * angle / move_s), zero)

    return motion


#: The six faces up (+z, -z, +x, -x, +y, -y), with intermediate diagonal poses for the
#: magnetometer fit: what a 6-position accelerometer calibration asks the user to do.
TUMBLE_ORIENTATIONS: tuple[tuple[float, ...], ...] = tuple(
    tuple(quat_from_rpy(*rpy))
    for rpy in (
        (0.0, 0.0, 0.0),  # z up
        (math.pi / 2, 0.0, 0.0),  # y up
        (math.pi, 0.0, 0.0),  # z down
        (-math.pi / 2, 0.0, 0.0),  # y down
        (0.0, 0.0, math.pi / 2),  # z up, turned
        (0.0, -math.pi / 2, 0.0),  # x up
        (0.0, -math.pi / 2, math.pi / 2),
        (0.0, math.pi / 2, 0.0),  # x down
        (0.0, math.pi / 2, -math.pi / 2),
        (0.0, 0.0, 0.0),
    )
)


def tumble(hold_s: float = 1.5, move_s: float = 1.0) -> Motion:
    """Keyframe motion through :data:`TUMBLE_ORIENTATIONS` (for calibration)."""
    return keyframes(TUMBLE_ORIENTATIONS, hold_s, move_s)


@dataclass
class SensorErrors:
    """Imperfections added to the ideal readings (sensor frame, SI units).

    accel measured = accel_scale * true + accel_bias; mag measured = soft_iron @ true + hard_iron.
    """

    gyro_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)  #: rad/s
    accel_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)  #: m/s^2
    accel_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    hard_iron: tuple[float, float, float] = (0.0, 0.0, 0.0)  #: T
    soft_iron: Sequence[Sequence[float]] = field(default_factory=lambda: np.eye(3).tolist())
    gyro_noise_std: float = 0.0  #: rad/s per sample
    accel_noise_std: float = 0.0  #: m/s^2 per sample
    mag_noise_std: float = 0.0  #: T per sample


#: Errors of the ``tumble`` preset, so that a calibration run has something to find.
TUMBLE_ERRORS = SensorErrors(
    gyro_bias=(0.01, -0.02, 0.005),
    accel_bias=(0.25, -0.15, 0.4),
    accel_scale=(1.02, 0.98, 1.01),
    hard_iron=(12e-6, -8e-6, 20e-6),
    soft_iron=((1.1, 0.0, 0.0), (0.0, 0.92, 0.0), (0.0, 0.0, 1.0)),
    gyro_noise_std=0.002,
    accel_noise_std=0.02,
    mag_noise_std=0.3e-6,
)


def _i16_bytes_be(v: int) -> tuple[int, int]:
    v &= 0xFFFF
    return (v >> 8) & 0xFF, v & 0xFF


def _clamp(v: float, lim: int) -> int:
    return int(max(-lim, min(lim, round(v))))


class Mpu9250Emulator:
    """Emulated SMBus with an MPU9250 + AK8963, or a clone without it (module docstring)."""

    def __init__(
        self,
        motion: Motion | None = None,
        address: int = 0x68,
        clock: Callable[[], float] | None = None,
        gravity: float = reg.STANDARD_GRAVITY,
        errors: SensorErrors | None = None,
        magnetic_field_world: Sequence[float] = DEFAULT_FIELD_WORLD_T,
        asa: Sequence[int] = DEFAULT_ASA,
        temperature_c: float = 25.0,
        who_am_i: int = 0x71,
        ak8963: bool | None = None,
        missing: bool = False,
        io_errno: int = errno_mod.EREMOTEIO,
        seed: int = 0,
    ) -> None:
        if address not in reg.MPU9250_ADDRESSES:
            raise ValueError("MPU9250 address must be 0x68 or 0x69")
        self.motion: Motion = motion or still()
        self.address = address
        self._clock = clock
        self.time = 0.0  #: virtual time [s] used when no clock is given
        self.gravity = gravity
        self.errors = errors or SensorErrors()
        self.magnetic_field_world = np.asarray(magnetic_field_world, dtype=float)
        self.asa = tuple(int(a) for a in asa)
        self.temperature_c = temperature_c
        self.who_am_i = who_am_i
        #: Whether an AK8963 sits behind the bypass (default: not on the 0x70 / 0x75 clones).
        self.ak8963 = who_am_i not in reg.WHO_AM_I_CLONES if ak8963 is None else ak8963
        self.missing = missing
        self.io_errno = io_errno
        #: (t0, t1, power_loss): accesses with t0 <= t < t1 fail; power_loss resets the chips.
        self.io_error_windows: list[tuple[float, float, bool]] = []
        self.writes: list[tuple[int, int, int]] = []  #: log of (address, register, value)
        self.transactions = 0
        self.closed = False
        self._rng = np.random.default_rng(seed)
        self._pending_power_loss = False
        self._power_on_reset()

    # -- time and faults ------------------------------------------------------------------------
    def now(self) -> float:
        """Current emulator time [s]."""
        return self._clock() if self._clock is not None else self.time

    def advance(self, dt: float) -> None:
        """Move the virtual time on by ``dt`` [s] (usable as the driver's ``sleep``)."""
        if self._clock is not None:
            raise RuntimeError("advance() needs the emulator's virtual clock (clock=None)")
        self.time += dt

    def add_io_error(self, t0: float, t1: float, power_loss: bool = False) -> None:
        """Fail every access with t0 <= t < t1; with ``power_loss`` the chips reset after."""
        self.io_error_windows.append((t0, t1, power_loss))

    def _fail(self, addr: int) -> None:
        raise OSError(self.io_errno, f"{os.strerror(self.io_errno)} (emulated, addr {addr:#04x})")

    def _begin(self, addr: int) -> float:
        self.transactions += 1
        t = self.now()
        if self.missing:
            self._fail(addr)
        for t0, t1, power_loss in self.io_error_windows:
            if t0 <= t < t1:
                if power_loss:
                    self._pending_power_loss = True
                self._fail(addr)
        if self._pending_power_loss:
            self._pending_power_loss = False
            self._power_on_reset()
        if addr == self.address:
            self._refresh_mpu(t)
        elif addr == reg.AK8963_ADDRESS and self.ak8963 and self.bypass_enabled:
            self._refresh_ak(t)
        else:
            raise OSError(errno_mod.EREMOTEIO, f"no device at {addr:#04x} (emulated)")
        return t

    # -- register state -------------------------------------------------------------------------
    def _power_on_reset(self) -> None:
        self._reset_mpu()
        self._reset_ak()

    def _reset_mpu(self) -> None:
        self.mpu = bytearray(128)
        self.mpu[reg.PWR_MGMT_1] = 0x01
        self.mpu[reg.WHO_AM_I] = self.who_am_i & 0xFF
        self._mpu_sample_t: float | None = None

    def _reset_ak(self) -> None:
        self.ak = bytearray(0x13)
        self.ak[reg.AK_WIA] = reg.AK_WIA_VALUE
        self.ak[0x01] = 0x9A  # INFO
        self._ak_mode_t0 = 0.0
        self._ak_index = -1

    @property
    def bypass_enabled(self) -> bool:
        """True while the AK8963 is on the host bus."""
        return bool(self.mpu[reg.INT_PIN_CFG] & reg.INT_PIN_BYPASS_EN) and not (
            self.mpu[reg.USER_CTRL] & reg.USER_CTRL_I2C_MST_EN
        )

    @property
    def sample_rate_hz(self) -> float:
        """Data register refresh rate set by DLPF_CFG and SMPLRT_DIV."""
        dlpf = self.mpu[reg.CONFIG] & 0x07
        base = 1000.0 if 1 <= dlpf <= 6 else 8000.0
        return base / (1 + self.mpu[reg.SMPLRT_DIV])

    @property
    def accel_lsb_per_g(self) -> float:
        """Accelerometer sensitivity from ACCEL_CONFIG bits 4:3."""
        fs = (self.mpu[reg.ACCEL_CONFIG] >> 3) & 0x03
        return 16384.0 / (1 << fs)

    @property
    def gyro_lsb_per_dps(self) -> float:
        """Gyro sensitivity from GYRO_CONFIG bits 4:3."""
        fs = (self.mpu[reg.GYRO_CONFIG] >> 3) & 0x03
        return (131.0, 65.5, 32.8, 16.4)[fs]

    def ak_adjustment(self) -> np.ndarray:
        """Sensitivity adjustment of the emulated AK8963 per axis."""
        return np.array([(a - 128) / 256.0 + 1.0 for a in self.asa])

    def _state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q, omega, accel = self.motion(t)
        return quat_to_matrix(q), np.asarray(omega, float), np.asarray(accel, float)

    def _refresh_mpu(self, t: float) -> None:
        if self.mpu[reg.PWR_MGMT_1] & 0x40:  # SLEEP: data registers frozen
            return
        rate = self.sample_rate_hz
        ts = math.floor(t * rate) / rate
        if ts == self._mpu_sample_t:
            return
        self._mpu_sample_t = ts
        rot, omega, accel_world = self._state(ts)
        e = self.errors
        gravity_world = np.array([0.0, 0.0, -self.gravity])
        f = rot.T @ (accel_world - gravity_world)
        f = np.asarray(e.accel_scale) * f + np.asarray(e.accel_bias)
        g = omega + np.asarray(e.gyro_bias)
        if e.accel_noise_std:
            f = f + self._rng.normal(0.0, e.accel_noise_std, 3)
        if e.gyro_noise_std:
            g = g + self._rng.normal(0.0, e.gyro_noise_std, 3)
        a_counts = [_clamp(v / reg.STANDARD_GRAVITY * self.accel_lsb_per_g, 32767) for v in f]
        g_counts = [_clamp(math.degrees(v) * self.gyro_lsb_per_dps, 32767) for v in g]
        temp = _clamp(
            (self.temperature_c - reg.TEMP_OFFSET_C) * reg.TEMP_SENSITIVITY_LSB_PER_C, 32767
        )
        data: list[int] = []
        for v in (*a_counts, temp, *g_counts):
            data.extend(_i16_bytes_be(v))
        self.mpu[reg.ACCEL_XOUT_H : reg.ACCEL_XOUT_H + 14] = bytes(data)

    def _ak_measure(self, t: float) -> None:
        rot, _, _ = self._state(t)
        e = self.errors
        b = rot.T @ self.magnetic_field_world
        b = np.asarray(e.soft_iron, float) @ b + np.asarray(e.hard_iron, float)
        if e.mag_noise_std:
            b = b + self._rng.normal(0.0, e.mag_noise_std, 3)
        ak = np.array([b[1], b[0], -b[2]])  # sensor frame -> AK8963 axes
        bit16 = bool(self.ak[reg.AK_CNTL1] & reg.AK_BIT_16)
        lsb = reg.MAG_TESLA_PER_LSB_16BIT if bit16 else reg.MAG_TESLA_PER_LSB_14BIT
        lim = 32760 if bit16 else 8190
        counts = [
            _clamp(v / (lsb * adj), lim) for v, adj in zip(ak, self.ak_adjustment(), strict=True)
        ]
        for i, c in enumerate(counts):
            c &= 0xFFFF
            self.ak[reg.AK_HXL + 2 * i] = c & 0xFF
            self.ak[reg.AK_HXL + 2 * i + 1] = c >> 8
        st2 = reg.AK_ST2_BITM if bit16 else 0
        if float(np.sum(np.abs(ak))) >= AK_OVERFLOW_T:
            st2 |= reg.AK_ST2_HOFL
        self.ak[reg.AK_ST2] = st2
        if self.ak[reg.AK_ST1] & reg.AK_ST1_DRDY:
            self.ak[reg.AK_ST1] |= reg.AK_ST1_DOR
        self.ak[reg.AK_ST1] |= reg.AK_ST1_DRDY

    def _refresh_ak(self, t: float) -> None:
        mode = self.ak[reg.AK_CNTL1] & 0x0F
        rate = {reg.AK_MODE_CONT_8HZ: 8.0, reg.AK_MODE_CONT_100HZ: 100.0}.get(mode)
        if rate is None:
            return
        k = math.floor((t - self._ak_mode_t0) * rate)
        if k > self._ak_index:
            self._ak_index = k
            self._ak_measure(self._ak_mode_t0 + k / rate)

    def _read_reg(self, addr: int, register: int) -> int:
        if addr == self.address:
            return self.mpu[register & 0x7F]
        if register == reg.AK_ST2:  # reading ST2 ends the read cycle
            value = self.ak[reg.AK_ST2]
            self.ak[reg.AK_ST1] &= ~(reg.AK_ST1_DRDY | reg.AK_ST1_DOR) & 0xFF
            return value
        if reg.AK_ASAX <= register <= reg.AK_ASAX + 2:
            fuse = (self.ak[reg.AK_CNTL1] & 0x0F) == reg.AK_MODE_FUSE_ROM
            return self.asa[register - reg.AK_ASAX] if fuse else 0x00
        return self.ak[register] if register < len(self.ak) else 0x00

    def _write_reg(self, addr: int, register: int, value: int, t: float) -> None:
        value &= 0xFF
        self.writes.append((addr, register, value))
        if addr == self.address:
            if register == reg.PWR_MGMT_1 and value & reg.PWR_RESET:
                self._reset_mpu()
            elif register == reg.WHO_AM_I or reg.ACCEL_XOUT_H <= register < 0x49:
                pass  # read-only
            else:
                self.mpu[register & 0x7F] = value
            return
        if register == reg.AK_CNTL1:
            self.ak[reg.AK_CNTL1] = value & 0x1F
            mode = value & 0x0F
            self._ak_mode_t0 = t
            self._ak_index = 0 if mode in (reg.AK_MODE_CONT_8HZ, reg.AK_MODE_CONT_100HZ) else -1
            if mode == reg.AK_MODE_SINGLE:
                self._ak_measure(t)
                self.ak[reg.AK_CNTL1] &= 0x10  # back to power-down
        elif register == reg.AK_CNTL2 and value & 0x01:
            self._reset_ak()
        elif register == 0x0C:  # ASTC
            self.ak[register] = value

    # -- smbus2.SMBus interface -----------------------------------------------------------------
    def read_byte_data(self, i2c_addr: int, register: int, force: bool | None = None) -> int:
        """Read one register (smbus2 signature)."""
        self._begin(i2c_addr)
        return self._read_reg(i2c_addr, register)

    def write_byte_data(
        self, i2c_addr: int, register: int, value: int, force: bool | None = None
    ) -> None:
        """Write one register (smbus2 signature)."""
        t = self._begin(i2c_addr)
        self._write_reg(i2c_addr, register, value, t)

    def read_i2c_block_data(
        self, i2c_addr: int, register: int, length: int, force: bool | None = None
    ) -> list[int]:
        """Read ``length`` consecutive registers from one consistent snapshot."""
        if not 0 < length <= 32:
            raise ValueError("Desired block length over 32 bytes")
        self._begin(i2c_addr)
        return [self._read_reg(i2c_addr, register + i) for i in range(length)]

    def close(self) -> None:
        """Mark the bus closed (accesses still work, like reopening)."""
        self.closed = True

    def __enter__(self) -> Mpu9250Emulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


#: Named presets for ``emulate`` parameters: motion and errors.
PRESETS: dict[str, Callable[[], tuple[Motion, SensorErrors]]] = {
    "still": lambda: (still(), SensorErrors(gyro_noise_std=0.001, accel_noise_std=0.01)),
    "tilted": lambda: (
        still(roll=math.radians(10.0)),
        SensorErrors(gyro_noise_std=0.001, accel_noise_std=0.01),
    ),
    "sway": lambda: (sway(), SensorErrors(gyro_noise_std=0.001, accel_noise_std=0.01)),
    "tumble": lambda: (tumble(), TUMBLE_ERRORS),
}


def from_preset(
    name: str, address: int = 0x68, clock: Callable[[], float] | None = None, seed: int = 0
) -> Mpu9250Emulator:
    """An emulator for a preset name: "still", "tilted", "sway", "tumble" or "missing"."""
    if name == "missing":
        return Mpu9250Emulator(address=address, clock=clock, missing=True, seed=seed)
    if name not in PRESETS:
        raise ValueError(f"unknown emulation preset {name!r}; use {[*PRESETS, 'missing']}")
    motion, errors = PRESETS[name]()
    return Mpu9250Emulator(motion, address=address, clock=clock, errors=errors, seed=seed)
