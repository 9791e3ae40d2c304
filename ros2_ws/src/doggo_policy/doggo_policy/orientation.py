"""Quaternion helpers of the observation path (pure Python, ROS order x, y, z, w)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, TypeAlias

if TYPE_CHECKING:
    import numpy as np

    #: A quaternion (x, y, z, w): a tuple/list of floats or a numpy vector.
    QuatLike: TypeAlias = Sequence[float] | np.ndarray


def normalize(q: QuatLike) -> tuple[float, float, float, float]:
    """Unit quaternion with w >= 0; ValueError for zero or non-finite input."""
    x, y, z, w = map(float, q)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(n) or n < 1e-9:
        raise ValueError(f"invalid quaternion {tuple(q)}")
    if w < 0:
        n = -n
    return x / n, y / n, z / n, w / n


def multiply(a: QuatLike, b: QuatLike) -> tuple[float, float, float, float]:
    """Hamilton product a * b."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def from_rpy(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Quaternion of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


def to_rpy(q: QuatLike) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of a quaternion, R = Rz(yaw) Ry(pitch) Rx(roll)."""
    x, y, z, w = normalize(q)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def remove_yaw(q: QuatLike) -> tuple[float, float, float, float]:
    """The same attitude with yaw set to zero.

    Balance needs no heading, and the rig's IMU fuses without the magnetometer so its yaw
    drifts: the policy observes the yaw-free quaternion in sim and on the robot alike.
    """
    roll, pitch, _ = to_rpy(q)
    return from_rpy(roll, pitch, 0.0)
