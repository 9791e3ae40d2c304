"""The ROS messages ``bench_node`` builds from the Due's telemetry and its link's state.

``/bench/joint_states`` (actuator strokes m, m/s), ``/bench/imu`` (Gyro B; orientation from the
platform pose computed from the measured strokes, covariance[0] = -1 until homed) and the
``/diagnostics`` status of the Due link.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticStatus
from sensor_msgs.msg import Imu, JointState

from bench_driver import profiles
from bench_driver import protocol as proto
from bench_driver.link import BenchLink, Telemetry
from doggo_policy import contract
from doggo_policy.ros_util import ERROR, OK, WARN, diagnostic_status


def quaternion_from_roll_pitch(roll: float, pitch: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of R = Ry(pitch) Rx(roll), the convention of profiles.platform_pose."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    return (cp * sr, sp * cr, -sp * sr, cp * cr)


def _diag3(variance: float) -> list[float]:
    return [variance, 0.0, 0.0, 0.0, variance, 0.0, 0.0, 0.0, variance]


@dataclass(frozen=True)
class ImuVariances:
    """Variances of the bench IMU message (squared standard deviations, SI)."""

    orientation: float
    gyro: float
    accel: float


def joint_state(tel: Telemetry, stamp: object) -> JointState:
    """``/bench/joint_states`` from one TELEMETRY."""
    js = JointState()
    js.header.stamp = stamp
    js.name = list(contract.BENCH_ACTUATOR_NAMES)
    js.position = [float(v) for v in tel.position_m]
    js.velocity = [float(v) for v in tel.velocity_m_s]
    return js


def bench_imu(
    tel: Telemetry, stamp: object, geometry: profiles.BenchGeometry, var: ImuVariances
) -> Imu:
    """``/bench/imu`` (Gyro B) from one TELEMETRY; orientation only once homed (REP-145)."""
    imu = Imu()
    imu.header.stamp = stamp
    imu.header.frame_id = contract.BENCH_IMU_FRAME_ID
    if tel.status & proto.STATUS["HOMED"]:
        _z, roll, pitch = profiles.platform_pose(tel.position_m, geometry)
        x, y, z, w = quaternion_from_roll_pitch(roll, pitch)
        imu.orientation.x, imu.orientation.y, imu.orientation.z, imu.orientation.w = x, y, z, w
        # Yaw is fixed by the hinges; report it with the same small variance.
        imu.orientation_covariance = _diag3(var.orientation)
    else:
        imu.orientation.w = 1.0
        imu.orientation_covariance = [-1.0] + [0.0] * 8  # REP-145: not provided
    imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = tel.gyro_rad_s
    imu.linear_acceleration.x, imu.linear_acceleration.y, imu.linear_acceleration.z = tel.accel_m_s2
    imu.angular_velocity_covariance = _diag3(var.gyro)
    imu.linear_acceleration_covariance = _diag3(var.accel)
    return imu


def _link_values(link: BenchLink) -> dict[str, object]:
    """The link's state and counters, and the Due's state from its last telemetry."""
    st, c, tel = link.decoder.stats, link.counters, link.telemetry
    return {
        "link_state": link.state,
        "port": link.port,
        "baud": link.baud,
        "firmware_version": ".".join(map(str, link.firmware_version or ())) or "unknown",
        "protocol_version": proto.PROTOCOL_VERSION,
        "due_state": tel.state_name if tel else "unknown",
        "due_faults": ",".join(proto.flag_names(tel.faults, proto.FAULT)) if tel else "",
        "due_rx_bad_frames": tel.rx_bad_frames if tel else "",
        "telemetry_age_s": f"{time.monotonic() - tel.stamp:.3f}" if tel else "inf",
        "frames_ok": st.frames,
        "bad_crc": st.bad_crc,
        "truncated": st.truncated,
        "bad_length": st.bad_length,
        "garbage_bytes": st.garbage_bytes,
        "unknown_msgs": c.unknown_msgs,
        "connects": c.connects,
        "reconnects": c.reconnects,
        "disconnects": c.disconnects,
        "open_failures": c.open_failures,
        "nacks": c.nacks,
        "last_nack": c.last_nack,
        "setpoints_sent": c.setpoints_sent,
        "telemetry_stale_events": c.telemetry_stale,
        "last_error": c.last_error,
    }


def link_status(link: BenchLink, extra: dict[str, object], blocked: list[str]) -> DiagnosticStatus:
    """The Due link's ``/diagnostics`` status; ``blocked``: what keeps the bench from moving."""
    values = {**_link_values(link), **extra}
    tel = link.telemetry
    if link.state != BenchLink.READY:
        level, message = ERROR, f"link {link.state}"
    elif link.telemetry_stale:
        level, message = ERROR, "telemetry stale: setpoints stopped, STOP sent"
    elif tel is not None and tel.faults:
        level, message = WARN, "Due faults: " + ",".join(proto.flag_names(tel.faults, proto.FAULT))
    elif tel is None or time.monotonic() - tel.stamp > 0.5:
        level, message = WARN, "telemetry stale"
    elif blocked:
        level, message = WARN, f"interlock: {'; '.join(blocked)}"
    else:
        level, message = OK, f"Due {tel.state_name}"
    return diagnostic_status("bench_driver: Due link", level, message, values, link.port)
