"""Rotation helpers for the IMU code.  Quaternions are in ROS order (x, y, z, w).

A quaternion ``q`` here is the rotation of a frame relative to its parent (sensor in world):
``v_parent = quat_to_matrix(q) @ v_child``.  Roll/pitch/yaw are REP-103 fixed-axis X-Y-Z
angles: ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

Quat = NDArray[np.float64]
#: What the helpers accept: a list/tuple of floats or a numpy vector (e.g. a returned ``Quat``).
Vec = Sequence[float] | NDArray[np.floating]


def quat_from_rpy(roll: float, pitch: float, yaw: float) -> Quat:
    """Quaternion (x, y, z, w) of fixed-axis roll, pitch, yaw [rad]."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ]
    )


def quat_to_rpy(q: Vec) -> tuple[float, float, float]:
    """Roll, pitch, yaw [rad] of a quaternion (x, y, z, w)."""
    x, y, z, w = (float(v) for v in q)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def quat_to_matrix(q: Vec) -> NDArray[np.float64]:
    """3x3 rotation matrix of a quaternion (x, y, z, w); normalises first."""
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> NDArray[np.float64]:
    """Rotation matrix ``Rz(yaw) @ Ry(pitch) @ Rx(roll)``."""
    return quat_to_matrix(quat_from_rpy(roll, pitch, yaw))


def quat_multiply(a: Vec, b: Vec) -> Quat:
    """Hamilton product ``a ⊗ b`` of two (x, y, z, w) quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def quat_from_axis_angle(axis: Vec, angle: float) -> Quat:
    """Quaternion (x, y, z, w) of a rotation by ``angle`` [rad] about ``axis``."""
    a = np.asarray(axis, dtype=float)
    n = np.linalg.norm(a)
    if n == 0.0 or angle == 0.0:
        return np.array([0.0, 0.0, 0.0, 1.0])
    s = math.sin(angle / 2) / n
    return np.array([a[0] * s, a[1] * s, a[2] * s, math.cos(angle / 2)])


def quat_angle_between(a: Vec, b: Vec) -> float:
    """Angle [rad] of the rotation taking orientation ``a`` to ``b``."""
    d = abs(float(np.dot(np.asarray(a) / np.linalg.norm(a), np.asarray(b) / np.linalg.norm(b))))
    return 2.0 * math.acos(min(1.0, d))


def tilt_angle(q: Vec) -> float:
    """Angle [rad] between the frame's z axis and the parent's z axis (yaw-free tilt)."""
    return math.acos(max(-1.0, min(1.0, float(quat_to_matrix(q)[2, 2]))))
