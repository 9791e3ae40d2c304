"""The IMU node's messages: ``/imu/data``, ``/imu/data_raw``, ``/imu/mag`` (REP-145).

Covariances are diagonal, from the node's ``*_stddev`` parameters; yaw's variance is
:data:`YAW_MAG_STDDEV` squared with the magnetometer and :data:`YAW_FREE_VARIANCE` without
(yaw is not observed).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from sensor_msgs.msg import Imu, MagneticField

from doggo_policy import contract
from doggo_policy.ros_util import CONTROL_QOS

YAW_FREE_VARIANCE = 1e6  #: rad^2, orientation yaw variance when the magnetometer is off
YAW_MAG_STDDEV = 0.1  #: rad, yaw standard deviation with the magnetometer


def diagonal(var: Sequence[float]) -> list[float]:
    """A row-major 3x3 covariance with ``var`` on its diagonal."""
    return [var[0], 0.0, 0.0, 0.0, var[1], 0.0, 0.0, 0.0, var[2]]


class ImuPublishers:
    """The node's IMU publishers and how it fills their messages.

    ``cfg`` is the node's parameter set (``frame_id``, ``use_mag`` and the ``*_stddev``);
    the magnetometer's publisher exists only with ``use_mag`` (nothing to mistake for a
    reading otherwise).
    """

    def __init__(self, node: Any, cfg: Any) -> None:
        self.cfg = cfg
        topic = contract.topic
        self.data = node.create_publisher(Imu, topic("imu"), CONTROL_QOS)
        self.raw = node.create_publisher(Imu, topic("imu_raw"), CONTROL_QOS)
        self.mag = (
            node.create_publisher(MagneticField, topic("imu_mag"), CONTROL_QOS)
            if cfg.use_mag
            else None
        )

    def _imu_msg(self, stamp: Any, gyro: np.ndarray, accel: np.ndarray) -> Imu:
        msg = Imu()
        msg.header.stamp = stamp
        msg.header.frame_id = self.cfg.frame_id
        msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = map(float, gyro)
        a = msg.linear_acceleration
        a.x, a.y, a.z = map(float, accel)
        msg.angular_velocity_covariance = diagonal([self.cfg.angular_velocity_stddev**2] * 3)
        msg.linear_acceleration_covariance = diagonal([self.cfg.linear_acceleration_stddev**2] * 3)
        return msg

    def publish(self, stamp: Any, gyro: np.ndarray, accel: np.ndarray, q: np.ndarray) -> None:
        """``/imu/data_raw`` (no orientation) and ``/imu/data`` (orientation ``q``, xyzw)."""
        raw = self._imu_msg(stamp, gyro, accel)
        raw.orientation_covariance = [-1.0] + [0.0] * 8
        self.raw.publish(raw)
        data = self._imu_msg(stamp, gyro, accel)
        o = data.orientation
        o.x, o.y, o.z, o.w = map(float, q)
        tilt_var = self.cfg.orientation_stddev**2
        yaw_var = YAW_MAG_STDDEV**2 if self.cfg.use_mag else YAW_FREE_VARIANCE
        data.orientation_covariance = diagonal([tilt_var, tilt_var, yaw_var])
        self.data.publish(data)

    def publish_mag(self, stamp: Any, field: np.ndarray) -> None:
        """``/imu/mag`` [T] (only with ``use_mag``)."""
        if self.mag is None:
            return
        msg = MagneticField()
        msg.header.stamp = stamp
        msg.header.frame_id = self.cfg.frame_id
        msg.magnetic_field.x, msg.magnetic_field.y, msg.magnetic_field.z = map(float, field)
        msg.magnetic_field_covariance = diagonal([self.cfg.magnetic_field_stddev**2] * 3)
        self.mag.publish(msg)
