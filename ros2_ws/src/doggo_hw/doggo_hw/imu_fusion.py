"""IMU processing between the driver and the messages: calibration, gyro bias, orientation.

Pipeline per sample (all SI, sensor frame until the mount rotation):

1. :class:`ImuCalibration` corrects the accelerometer (``scale * (a - offset)``) and the
   magnetometer (``soft_iron @ (m - hard_iron)``); the file is YAML (see :meth:`save`).
2. :class:`GyroBiasEstimator` averages N samples taken at start while the robot is still and
   refuses (:class:`ImuNotStillError`) if it moved.
3. :class:`MountRotation` rotates readings from the chip's axes into ``imu_link``.
4. :class:`OrientationFilter` (``imufusion`` AHRS, ENU convention) turns them into the
   orientation of ``imu_link`` in the world, ROS order (x, y, z, w).  Without the
   magnetometer (the default) yaw is free and drifts; roll and pitch are referenced to gravity.
   With it, yaw follows REP-103 (0 = x axis east, magnetic east: no declination applied).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import imufusion
import numpy as np
import yaml
from numpy.typing import NDArray

from doggo_hw.imu_math import quat_from_rpy, quat_multiply, rpy_to_matrix
from doggo_hw.mpu9250 import STANDARD_GRAVITY

Vec3 = NDArray[np.float64]
CALIBRATION_VERSION = 1
_WORLD_FIX = quat_from_rpy(0.0, 0.0, math.pi / 2)  #: imufusion world -> REP-103 ENU (mag on)


class ImuNotStillError(ValueError):
    """The IMU moved while a still-only step (gyro bias estimation) was running."""


@dataclass
class ImuCalibration:
    """Sensor-frame corrections, applied before the mount rotation.

    ``accel = accel_scale * (raw - accel_offset)``; ``mag = mag_soft_iron @ (raw - mag_hard_iron)``;
    ``gyro_bias`` [rad/s] is used only when the start-up estimation is disabled.
    """

    accel_offset: Vec3 = field(default_factory=lambda: np.zeros(3))  #: m/s^2
    accel_scale: Vec3 = field(default_factory=lambda: np.ones(3))
    gyro_bias: Vec3 = field(default_factory=lambda: np.zeros(3))  #: rad/s
    mag_hard_iron: Vec3 = field(default_factory=lambda: np.zeros(3))  #: T
    mag_soft_iron: NDArray[np.float64] = field(default_factory=lambda: np.eye(3))

    def __post_init__(self) -> None:
        self.accel_offset = np.asarray(self.accel_offset, dtype=float).reshape(3)
        self.accel_scale = np.asarray(self.accel_scale, dtype=float).reshape(3)
        self.gyro_bias = np.asarray(self.gyro_bias, dtype=float).reshape(3)
        self.mag_hard_iron = np.asarray(self.mag_hard_iron, dtype=float).reshape(3)
        self.mag_soft_iron = np.asarray(self.mag_soft_iron, dtype=float).reshape(3, 3)
        values = [self.accel_offset, self.accel_scale, self.gyro_bias, self.mag_hard_iron]
        if not all(np.all(np.isfinite(v)) for v in [*values, self.mag_soft_iron]):
            raise ValueError("calibration contains non-finite values")

    def apply_accel(self, accel: Vec3) -> Vec3:
        """Corrected specific force [m/s^2]."""
        return self.accel_scale * (np.asarray(accel) - self.accel_offset)

    def apply_mag(self, mag: Vec3) -> Vec3:
        """Corrected magnetic field [T]."""
        return self.mag_soft_iron @ (np.asarray(mag) - self.mag_hard_iron)

    def to_dict(self) -> dict[str, object]:
        """YAML-ready mapping (units in the key names)."""
        return {
            "version": CALIBRATION_VERSION,
            "frame": "sensor (MPU9250 accel/gyro axes, before mount_rpy)",
            "accel_offset_m_s2": self.accel_offset.tolist(),
            "accel_scale": self.accel_scale.tolist(),
            "gyro_bias_rad_s": self.gyro_bias.tolist(),
            "mag_hard_iron_t": self.mag_hard_iron.tolist(),
            "mag_soft_iron": self.mag_soft_iron.tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, object]) -> ImuCalibration:
        """Inverse of :meth:`to_dict`; missing keys take the identity values."""
        version = data.get("version", CALIBRATION_VERSION)
        if version != CALIBRATION_VERSION:
            raise ValueError(f"calibration file version {version}, expected {CALIBRATION_VERSION}")
        default = cls()
        return cls(
            accel_offset=data.get("accel_offset_m_s2", default.accel_offset),  # type: ignore[arg-type]  # JSON lists: __post_init__ makes arrays
            accel_scale=data.get("accel_scale", default.accel_scale),  # type: ignore[arg-type]  # as above
            gyro_bias=data.get("gyro_bias_rad_s", default.gyro_bias),  # type: ignore[arg-type]  # as above
            mag_hard_iron=data.get("mag_hard_iron_t", default.mag_hard_iron),  # type: ignore[arg-type]  # as above
            mag_soft_iron=data.get("mag_soft_iron", default.mag_soft_iron),  # type: ignore[arg-type]  # as above
        )

    def save(self, path: str | Path) -> None:
        """Write the calibration as YAML."""
        text = "# MPU9250 calibration written by doggo_hw.calibrate_imu (SI units)\n"
        text += yaml.safe_dump(self.to_dict(), sort_keys=False)
        Path(path).write_text(text)

    @classmethod
    def load(cls, path: str | Path) -> ImuCalibration:
        """Read a calibration YAML written by :meth:`save`."""
        data = yaml.safe_load(Path(path).read_text())
        if not isinstance(data, dict):
            raise ValueError(f"{path}: not a calibration mapping")
        return cls.from_dict(data)


class GyroBiasEstimator:
    """Mean gyro rate over ``n_samples`` taken while still.

    Still means: per-axis gyro standard deviation below ``gyro_std_max`` [rad/s], per-axis
    accelerometer standard deviation below ``accel_std_max`` [m/s^2], mean |gyro| below
    ``bias_max`` [rad/s] (larger than any MPU9250 zero-rate offset, ±5 °/s per datasheet) and
    a mean accelerometer norm within ``gravity_tolerance`` of g.
    """

    def __init__(
        self,
        n_samples: int = 200,
        gyro_std_max: float = 0.01,
        accel_std_max: float = 0.15,
        bias_max: float = math.radians(8.0),
        gravity_tolerance: float = 0.15 * STANDARD_GRAVITY,
    ) -> None:
        if n_samples < 2:
            raise ValueError("n_samples must be >= 2")
        self.n_samples = n_samples
        self.gyro_std_max = gyro_std_max
        self.accel_std_max = accel_std_max
        self.bias_max = bias_max
        self.gravity_tolerance = gravity_tolerance
        self._gyro: list[Vec3] = []
        self._accel: list[Vec3] = []

    @property
    def done(self) -> bool:
        """True once ``n_samples`` have been added."""
        return len(self._gyro) >= self.n_samples

    def reset(self) -> None:
        """Forget the samples (start again)."""
        self._gyro.clear()
        self._accel.clear()

    def add(self, gyro: Vec3, accel: Vec3) -> None:
        """Add one sample (rad/s, m/s^2)."""
        self._gyro.append(np.asarray(gyro, dtype=float))
        self._accel.append(np.asarray(accel, dtype=float))

    def estimate(self) -> Vec3:
        """The bias [rad/s]; raises :class:`ImuNotStillError` if the samples show motion."""
        if not self.done:
            raise RuntimeError(f"need {self.n_samples} samples, have {len(self._gyro)}")
        g = np.array(self._gyro)
        a = np.array(self._accel)
        g_std = float(g.std(axis=0).max())
        a_std = float(a.std(axis=0).max())
        mean = g.mean(axis=0)
        a_norm = float(np.linalg.norm(a.mean(axis=0)))
        problems = []
        if g_std > self.gyro_std_max:
            problems.append(f"gyro std {g_std:.4f} rad/s > {self.gyro_std_max:.4f}")
        if a_std > self.accel_std_max:
            problems.append(f"accel std {a_std:.3f} m/s^2 > {self.accel_std_max:.3f}")
        if float(np.abs(mean).max()) > self.bias_max:
            problems.append(
                f"mean rate {np.abs(mean).max():.3f} rad/s > {self.bias_max:.3f} (turning?)"
            )
        if abs(a_norm - STANDARD_GRAVITY) > self.gravity_tolerance:
            problems.append(f"|accel| {a_norm:.2f} m/s^2 is not g (being moved or dropped?)")
        if problems:
            raise ImuNotStillError(
                f"IMU not still during gyro bias estimation over {len(g)} samples: "
                + "; ".join(problems)
                + ". Keep the robot still and restart (or retry)."
            )
        return mean


class MountRotation:
    """Rotation of the chip in ``imu_link``: ``v_link = R @ v_sensor``, R from roll/pitch/yaw."""

    def __init__(self, rpy: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        if len(rpy) != 3:
            raise ValueError(f"mount_rpy needs 3 angles, got {list(rpy)}")
        self.matrix = rpy_to_matrix(float(rpy[0]), float(rpy[1]), float(rpy[2]))

    def apply(self, v: Vec3) -> Vec3:
        """A sensor-frame vector expressed in ``imu_link``."""
        return self.matrix @ np.asarray(v, dtype=float)


class OrientationFilter:
    """``imufusion.Ahrs`` in SI units with quaternions in ROS order.

    ``gain`` is the Madgwick-type feedback gain; ``acceleration_rejection`` [deg] ignores the
    accelerometer while it disagrees with the estimate by more than this (vibration, impacts).
    The filter's own start-up phase (high gain for 3 s) converges from any initial attitude.
    """

    def __init__(
        self,
        sample_rate_hz: float,
        use_mag: bool = False,
        gain: float = 0.5,
        gyro_range_dps: float = 2000.0,
        acceleration_rejection_deg: float = 10.0,
        magnetic_rejection_deg: float = 10.0,
        rejection_timeout_s: float = 5.0,
    ) -> None:
        self.use_mag = use_mag
        self.sample_period = 1.0 / sample_rate_hz
        self._ahrs = imufusion.Ahrs()
        self._ahrs.set_settings(
            imufusion.AhrsSettings(
                sample_rate=float(sample_rate_hz),
                convention=imufusion.CONVENTION_ENU,
                gain=gain,
                gyroscope_range=gyro_range_dps,
                acceleration_rejection=acceleration_rejection_deg,
                magnetic_rejection=magnetic_rejection_deg,
                rejection_timeout=rejection_timeout_s,  # seconds in imufusion 1.3
            )
        )
        self._ahrs.set_sample_period(self.sample_period)
        self.updates = 0

    def update(
        self, gyro: Vec3, accel: Vec3, mag: Vec3 | None = None, dt: float | None = None
    ) -> None:
        """One step with rad/s, m/s^2 and (if ``use_mag`` and given) tesla."""
        if dt is not None and dt > 0.0 and abs(dt - self.sample_period) > 1e-9:
            self.sample_period = dt
            self._ahrs.set_sample_period(dt)
        gyro_dps = np.degrees(np.asarray(gyro, dtype=float))
        accel_g = np.asarray(accel, dtype=float) / STANDARD_GRAVITY
        if self.use_mag and mag is not None:
            self._ahrs.update(gyro_dps, accel_g, np.asarray(mag, dtype=float) * 1e6)  # µT
        else:
            self._ahrs.update_no_magnetometer(gyro_dps, accel_g)
        self.updates += 1

    @property
    def quaternion(self) -> NDArray[np.float64]:
        """Orientation of the sensor in the world (ENU), ROS order (x, y, z, w), unit norm."""
        w, x, y, z = self._ahrs.get_quaternion()
        q = np.array([x, y, z, w], dtype=float)
        if self.use_mag:
            # imufusion's "ENU" heading puts magnetic north on its x axis; REP-103 ENU has x
            # east and y north: rotate the world by +90° about z.
            q = quat_multiply(_WORLD_FIX, q)
        return q / np.linalg.norm(q)

    @property
    def initialising(self) -> bool:
        """True during the filter's start-up phase."""
        return bool(self._ahrs.get_flags().startup)

    def initialize_from_accel(self, accel: Vec3) -> None:
        """Start at the roll/pitch gravity gives (yaw 0) and skip the start-up phase.

        Used without the magnetometer, so the first published orientations are already right;
        with the magnetometer the start-up phase is kept so that yaw converges quickly.
        """
        a = np.asarray(accel, dtype=float)
        roll = math.atan2(a[1], a[2])
        pitch = math.atan2(-a[0], math.hypot(a[1], a[2]))
        x, y, z, w = quat_from_rpy(roll, pitch, 0.0)
        self._ahrs.set_quaternion(np.array([w, x, y, z]))
        if not self.use_mag:
            self._ahrs.skip_startup()

    def reset(self) -> None:
        """Restart from the identity (start-up phase again)."""
        self._ahrs.restart()
