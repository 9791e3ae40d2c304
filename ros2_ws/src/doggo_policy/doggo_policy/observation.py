"""Observation building and input-health checks of the balance node (pure: numpy, no rclpy).

The observation is the contract's 28 numbers (``contract.OBSERVATION_NAMES``): joint
positions, velocities and efforts in contract joint order, then the trunk quaternion x, y, z, w
with its yaw removed (:func:`doggo_policy.orientation.remove_yaw`).  The simulator's env builds
its observations with the same function, so sim and robot feed the policy identically.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from doggo_policy import contract, metrics
from doggo_policy.orientation import remove_yaw


def build_observation(
    positions: Sequence[float] | np.ndarray,
    velocities: Sequence[float] | np.ndarray,
    efforts: Sequence[float] | np.ndarray,
    quaternion: Sequence[float] | np.ndarray,
) -> np.ndarray:
    """Return the contract observation (float32, shape ``[28]``).

    ``positions``, ``velocities``, ``efforts`` are in contract joint order; ``quaternion`` is
    x, y, z, w (any heading: yaw is removed).  Raises ValueError on a wrong length.  Other
    values are copied as given (no checks; an invalid quaternion is copied unchanged so that
    :func:`input_fault` reports it).
    """
    parts = {
        "positions": (positions, contract.NUM_JOINTS),
        "velocities": (velocities, contract.NUM_JOINTS),
        "efforts": (efforts, contract.NUM_JOINTS),
        "quaternion": (quaternion, len(contract.QUATERNION_FIELDS)),
    }
    for label, (values, size) in parts.items():
        if len(values) != size:
            raise ValueError(f"{label}: expected {size} values, got {len(values)}")
    obs = np.empty(contract.OBSERVATION_SIZE, dtype=np.float32)
    obs[contract.OBS_POSITION] = positions
    obs[contract.OBS_VELOCITY] = velocities
    obs[contract.OBS_EFFORT] = efforts
    try:
        obs[contract.OBS_QUATERNION] = remove_yaw(quaternion)
    except ValueError:
        obs[contract.OBS_QUATERNION] = quaternion
    return obs


@dataclass(frozen=True)
class HealthLimits:
    """Thresholds of :func:`input_fault`."""

    period_s: float = contract.CONTROL_PERIOD_S
    stale_periods: float = contract.STALE_AFTER_PERIODS
    max_tilt_rad: float = math.radians(35.0)

    @property
    def stale_after_s(self) -> float:
        """Age [s] beyond which an input is stale."""
        return self.stale_periods * self.period_s


def _non_finite(values: Sequence[float]) -> list[int]:
    return [i for i, v in enumerate(values) if not math.isfinite(float(v))]


def stamp_fault(label: str, now_s: float, stamp_s: float | None, limit_s: float) -> str | None:
    """Reason if ``stamp_s`` is missing, older than ``limit_s`` or as far in the future."""
    if stamp_s is None:
        return f"no {label} received yet"
    age = now_s - stamp_s
    if not math.isfinite(age):
        return f"{label} stamp is not finite"
    if age > limit_s:
        return f"{label} stale: {age * 1e3:.1f} ms old > {limit_s * 1e3:.1f} ms"
    if age < -limit_s:
        return f"{label} stamp {-age * 1e3:.1f} ms in the future"
    return None


def joint_arrays_fault(num_names: int, num_pos: int, num_vel: int, num_eff: int) -> str | None:
    """Reason if a JointState's arrays are not all as long as its ``name`` array."""
    lengths = {"position": num_pos, "velocity": num_vel, "effort": num_eff}
    short = [f"{k} {v}" for k, v in lengths.items() if v != num_names]
    if short:
        return f"truncated /joint_states: {num_names} names but " + ", ".join(short)
    return None


def input_fault(
    now_s: float,
    joint_stamp_s: float | None,
    imu_stamp_s: float | None,
    joints: tuple[Sequence[float], Sequence[float], Sequence[float]] | None,
    quaternion: Sequence[float] | None,
    limits: HealthLimits = HealthLimits(),
    joint_msg_fault: str | None = None,
) -> str | None:
    """Return why the inputs are unfit for the policy, or None when healthy.

    ``joints`` is (positions, velocities, efforts) in contract order, or None when joints are
    missing from the last /joint_states; ``quaternion`` is x, y, z, w or None if no IMU yet.
    ``joint_msg_fault`` is a fault found in the raw message (:func:`joint_arrays_fault`).
    Checks, in order: staleness of both stamps (age > ``stale_periods`` × period, or that far
    in the future), missing joints, the raw message fault, array lengths, non-finite values, invalid quaternion and
    trunk tilt beyond ``max_tilt_rad``.
    """
    limit = limits.stale_after_s
    for label, stamp in (("/imu/data", imu_stamp_s), ("/joint_states", joint_stamp_s)):
        reason = stamp_fault(label, now_s, stamp, limit)
        if reason:
            return reason
    if joints is None:
        return "missing joints in /joint_states"
    if joint_msg_fault:
        return joint_msg_fault
    for label, values in zip(("position", "velocity", "effort"), joints, strict=True):
        if len(values) != contract.NUM_JOINTS:
            return f"joint {label}: {len(values)} values, expected {contract.NUM_JOINTS}"
        bad = _non_finite(values)
        if bad:
            names = ", ".join(contract.JOINT_NAMES[i] for i in bad)
            return f"non-finite joint {label}: {names}"
    if quaternion is None:
        return "no /imu/data received yet"
    if len(quaternion) != 4 or _non_finite(quaternion):
        return f"non-finite or malformed IMU orientation {tuple(quaternion)}"
    try:
        tilt = metrics.tilt_from_quaternion(quaternion)
    except ValueError:
        return f"invalid IMU orientation {tuple(quaternion)}"
    if tilt > limits.max_tilt_rad:
        return (
            f"trunk tilt {math.degrees(tilt):.1f} deg > limit "
            f"{math.degrees(limits.max_tilt_rad):.1f} deg"
        )
    return None


def output_fault(targets: Sequence[float], tolerance: float = 1e-6) -> str | None:
    """Reason if policy targets are not 8 finite values inside the contract joint limits."""
    if len(targets) != contract.NUM_JOINTS:
        return f"policy output has {len(targets)} values, expected {contract.NUM_JOINTS}"
    for i, v in enumerate(targets):
        name = contract.JOINT_NAMES[i]
        if not math.isfinite(v):
            return f"policy output non-finite for {name}"
        if (
            v < contract.JOINT_LOWER_RAD[i] - tolerance
            or v > contract.JOINT_UPPER_RAD[i] + tolerance
        ):
            return f"policy output {name} = {v:.3g} rad outside contract limits"
    return None
