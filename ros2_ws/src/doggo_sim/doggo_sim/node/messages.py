"""The per-period messages of ``sim_node``: ``/clock``, ``/imu/data``, ``/joint_states``,
``/bench/imu`` and ``/bench/joint_states`` of the env's current state (:class:`SensorMessages`).

The five messages are built once (rosidl constructors are slow): each period only their stamps
and values change.  ``publish`` serialises synchronously, so reusing them after it returns is
safe.  Rates and specific forces are in the body frame; the specific force is the
finite-differenced velocity plus gravity (+9.81 on z at rest).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from doggo_policy import contract
from doggo_sim.physics.frames import rotation_matrix

if TYPE_CHECKING:
    from doggo_sim.physics.engine import World

GRAVITY_M_S2 = 9.81
#: Covariance diagonal of exact simulated quantities (REP-145: known, not "unknown" zeros).
EXACT_VARIANCE = 1e-9
#: Yaw variance of the trunk orientation: yaw is removed from the observation.
YAW_VARIANCE = 1e6


def _rotation(bullet, quat: tuple[float, ...]) -> np.ndarray:
    """The rotation matrix of quaternion (x, y, z, w): PyBullet's where the world has one."""
    return rotation_matrix(quat, bullet)


def _exact_covariance() -> list[float]:
    """3x3 row-major diagonal covariance of an exact simulated quantity."""
    v = EXACT_VARIANCE
    return [v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, v]


def _orientation_covariance(quat: tuple[float, ...], obs_noise: float) -> list:
    """The observation noise model on roll and pitch (multiplicative ``obs_noise``), yaw free."""
    qx, qy, qz, qw = quat
    roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (qw * qy - qz * qx))))
    return [
        (obs_noise * roll) ** 2 + EXACT_VARIANCE,
        0.0,
        0.0,
        0.0,
        (obs_noise * pitch) ** 2 + EXACT_VARIANCE,
        0.0,
        0.0,
        0.0,
        YAW_VARIANCE,
    ]


class SensorMessages:
    """The five messages of a period, filled from the world and the observation in turn.

    Holds the previous period's trunk and platform velocities and bench strokes for the
    finite differences; :meth:`restart` takes them from the world after a reset.
    """

    def __init__(self, dt: float) -> None:
        self.dt = dt
        exact = _exact_covariance()
        self._clock = Clock()
        self._imu = Imu()
        self._imu.header.frame_id = contract.IMU_FRAME_ID
        self._bench_imu = Imu()
        self._bench_imu.header.frame_id = contract.BENCH_IMU_FRAME_ID
        self._bench_imu.orientation_covariance = exact
        for m in (self._imu, self._bench_imu):
            m.angular_velocity_covariance = exact
            m.linear_acceleration_covariance = exact
        self._js = JointState()
        self._js.name = list(contract.JOINT_NAMES)
        self._bench_js = JointState()
        self._bench_js.name = list(contract.BENCH_ACTUATOR_NAMES)
        self._prev_trunk_vel: np.ndarray = np.zeros(3)
        self._prev_platform_vel: np.ndarray = np.zeros(3)
        self._prev_strokes = np.zeros(3)

    def restart(self, world: World) -> None:
        """Start the finite differences from the world's current state (a new episode)."""
        self._prev_trunk_vel = np.asarray(world.trunk_velocity()[0], dtype=float)
        self._prev_platform_vel = np.asarray(world.platform_state()[2], dtype=float)
        self._prev_strokes = np.asarray(world.bench_strokes(), dtype=float)

    def clock(self, sec: int, nanosec: int) -> Clock:
        """``/clock`` at the stamp."""
        clock = self._clock.clock
        clock.sec, clock.nanosec = sec, nanosec
        return self._clock

    def trunk_imu(
        self, world: World, obs: np.ndarray, obs_noise: float, sec: int, nanosec: int
    ) -> Imu:
        """``/imu/data``: the observation's quaternion (noise included), true rates and force."""
        _, t_quat = world.trunk_pose()
        t_lin_world, t_ang = world.trunk_velocity()
        t_lin = np.asarray(t_lin_world, dtype=float)
        imu = self._imu
        imu.header.stamp.sec, imu.header.stamp.nanosec = sec, nanosec
        quat = tuple(float(v) for v in obs[contract.OBS_QUATERNION])
        o = imu.orientation
        o.x, o.y, o.z, o.w = quat
        self._fill_vectors(
            imu,
            _rotation(getattr(world, "bullet", None), t_quat),
            t_ang,
            t_lin,
            self._prev_trunk_vel,
        )
        imu.orientation_covariance = _orientation_covariance(quat, obs_noise)
        self._prev_trunk_vel = t_lin
        return imu

    def joint_states(self, obs: np.ndarray, sec: int, nanosec: int) -> JointState:
        """``/joint_states``: the observation's positions, velocities and link-side efforts."""
        js = self._js
        js.header.stamp.sec, js.header.stamp.nanosec = sec, nanosec
        js.position = obs[contract.OBS_POSITION].tolist()
        js.velocity = obs[contract.OBS_VELOCITY].tolist()
        js.effort = obs[contract.OBS_EFFORT].tolist()
        return js

    def bench_imu(self, world: World, sec: int, nanosec: int) -> Imu:
        """``/bench/imu``: the platform's orientation, body-frame rates and specific force."""
        _, p_quat, p_lin_world, p_ang = world.platform_state()
        p_lin = np.asarray(p_lin_world, dtype=float)
        bench = self._bench_imu
        bench.header.stamp.sec, bench.header.stamp.nanosec = sec, nanosec
        q = bench.orientation
        q.x, q.y, q.z, q.w = (float(v) for v in p_quat)
        self._fill_vectors(
            bench,
            _rotation(getattr(world, "bullet", None), p_quat),
            p_ang,
            p_lin,
            self._prev_platform_vel,
        )
        self._prev_platform_vel = p_lin
        return bench

    def bench_joint_states(self, world: World, sec: int, nanosec: int) -> JointState:
        """``/bench/joint_states``: the 3 actuator strokes [m] and their velocities [m/s]."""
        strokes = np.asarray(world.bench_strokes(), dtype=float)
        bjs = self._bench_js
        bjs.header.stamp.sec, bjs.header.stamp.nanosec = sec, nanosec
        bjs.position = strokes.tolist()
        bjs.velocity = ((strokes - self._prev_strokes) / self.dt).tolist()
        self._prev_strokes = strokes
        return bjs

    def _fill_vectors(
        self,
        msg: Imu,
        rot: np.ndarray,
        ang_world: tuple[float, ...],
        lin_world: np.ndarray,
        prev_lin_world: np.ndarray,
    ) -> None:
        """Body-frame angular velocity and specific force (finite difference + gravity)."""
        w = rot.T @ np.asarray(ang_world, dtype=float)
        acc = (lin_world - prev_lin_world) / self.dt
        f = rot.T @ (acc + np.array([0.0, 0.0, GRAVITY_M_S2]))
        av, la = msg.angular_velocity, msg.linear_acceleration
        av.x, av.y, av.z = (float(v) for v in w)
        la.x, la.y, la.z = (float(v) for v in f)
