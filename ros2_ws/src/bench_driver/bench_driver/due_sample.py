"""What the emulated Due measures each physics step, and the default way to compute it.

:class:`BenchSample` holds the actuator strokes and velocities and Gyro B's readings;
a ``measure`` callable (:data:`MeasureFn`) turns the planned stepper motion into one.
:class:`KinematicBench` (the default) computes Gyro B from the platform pose
(:func:`profiles.platform_pose`); a physics simulator can stand in with any ``measure``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from bench_driver import protocol as proto
from bench_driver.profiles import BenchGeometry, platform_pose

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class BenchSample:
    """What the Due measures: actuator strokes [m], velocities [m/s], Gyro B in SI."""

    position_m: Vec3
    velocity_m_s: Vec3
    accel_m_s2: Vec3  #: specific force in the platform frame (at rest (0, 0, +g))
    gyro_rad_s: Vec3  #: platform angular velocity in the platform frame


#: ``(t, positions, velocities, accelerations) -> BenchSample``: planned stepper motion in,
#: measured strokes / velocities / platform IMU out.
MeasureFn = Callable[[float, Sequence[float], Sequence[float], Sequence[float]], BenchSample]

#: The sample before the first physics step: at rest, level.
REST_SAMPLE = BenchSample((0.0,) * 3, (0.0,) * 3, (0.0, 0.0, proto.G0), (0.0,) * 3)


class KinematicBench:
    """Default ``measure``: rigid platform on ideal steppers (strokes = planned strokes)."""

    def __init__(self, geometry: BenchGeometry | None = None, g: float = proto.G0) -> None:
        self.geometry = geometry or BenchGeometry()
        self.g = g

    def __call__(
        self, t: float, pos: Sequence[float], vel: Sequence[float], acc: Sequence[float]
    ) -> BenchSample:
        geo = self.geometry
        _z, roll, pitch = platform_pose(pos, geo)
        # Pose rates by a central difference along the actuator velocities.
        h = 1e-4
        _, r1, p1 = platform_pose([p + v * h for p, v in zip(pos, vel, strict=True)], geo)
        _, r0, p0 = platform_pose([p - v * h for p, v in zip(pos, vel, strict=True)], geo)
        rdot, pdot = (r1 - r0) / (2 * h), (p1 - p0) / (2 * h)
        # R = Ry(pitch) Rx(roll): body rates (rdot, pdot cos r, -pdot sin r).
        gyro = (rdot, pdot * math.cos(roll), -pdot * math.sin(roll))
        zdd = platform_pose(acc, geo)[0]  # z of the plane is linear in the strokes
        c = self.g + zdd
        accel = (
            -c * math.sin(pitch),
            c * math.sin(roll) * math.cos(pitch),
            c * math.cos(roll) * math.cos(pitch),
        )
        return BenchSample(tuple(pos), tuple(vel), accel, gyro)  # type: ignore[arg-type]  # three steppers: 3-tuples


#: The sketch's step resolution (``bench_config.h``: ``MOTOR_STEPS_PER_REV * MICROSTEPS /
#: SCREW_LEAD_M`` = 200 * 4 / 0.005 m), steps per metre of stroke.
STEPS_PER_M = 200.0 * 4.0 / 0.005


class StepperDrivers:
    """The step/dir drivers and motors behind the step ISR, open loop: above
    ``max_step_rate_hz`` a motor loses its steps (it stalls while the pulses go on), and the
    firmware, which counts pulses, never knows.  ``None``: no limit (the sketch's driver is an
    assumed TB6600 / DM542 class, whose pulse-rate limit the project has no datasheet for)."""

    def __init__(self, max_step_rate_hz: float | None = None) -> None:
        if max_step_rate_hz is not None and not max_step_rate_hz > 0.0:
            raise ValueError(f"max_step_rate_hz must be > 0 or None, got {max_step_rate_hz}")
        self.max_step_rate_hz = max_step_rate_hz
        self.lost_m = [0.0, 0.0, 0.0]  #: counted minus moved stroke per axis [m]

    def step(self, vel: Sequence[float], dt: float) -> list[float]:
        """One physics step at the planned velocities; the motors' velocities."""
        out = []
        for k, v in enumerate(vel):
            over = (
                self.max_step_rate_hz is not None and abs(v) * STEPS_PER_M > self.max_step_rate_hz
            )
            if over:
                self.lost_m[k] += v * dt
            out.append(0.0 if over else float(v))
        return out
