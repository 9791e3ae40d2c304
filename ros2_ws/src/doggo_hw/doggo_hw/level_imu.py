"""IMU levelling: measure the chip's roll / pitch mount error and write the corrected ``mount_rpy``.

A chip glued 1-2 degrees off makes ``imu_node`` report a tilted trunk while the trunk is level,
and the policy then holds the trunk tilted by that much.  Procedure (after ``calibrate_imu``)::

    ros2 run doggo_hw level_imu --bus 1 --duration 5 --calibration imu_calibration.yaml \\
        --mount-rpy 0 0 0 --output imu_mount.yaml

with the robot standing in its stand pose on the bench platform at home (level) and nothing
moving.  The mean calibrated specific force over the still recording, rotated by the current
``mount_rpy``, gives the link's apparent roll and pitch; the new ``mount_rpy`` composes their
correction with the current mount, so the level robot reads level (yaw is kept: gravity does not
observe it).  The output is a ROS 2 parameter file for ``imu_node``
(``--ros-args --params-file imu_mount.yaml``).  It refuses a recording in which the IMU moved
and an apparent tilt above ``--max-tilt-deg`` (the robot or the platform is not level, or the
nominal mount rotation is wrong).  The residual error after levelling is what the training
randomises (``randomization.imu_mount_error_deg`` in ``doggo_sim/config/train.yaml``).
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import yaml

from doggo_hw.calibrate_imu import CalibrationError, record, run_on_bus, still_windows, tool_parser
from doggo_hw.imu_fusion import ImuCalibration, MountRotation
from doggo_hw.imu_math import Vec, quat_from_rpy, quat_multiply, quat_to_rpy
from doggo_hw.mpu9250 import Mpu9250, Mpu9250Config, SMBusLike

LOG = logging.getLogger("doggo_hw.level_imu")


def apparent_tilt(specific_force_link: Vec) -> tuple[float, float]:
    """Roll and pitch [rad] of ``imu_link`` from a still specific force in it (z up: +g)."""
    fx, fy, fz = (float(v) for v in specific_force_link)
    if not all(math.isfinite(v) for v in (fx, fy, fz)) or math.hypot(fx, fy, fz) < 1.0:
        raise CalibrationError(f"no usable gravity reading: {[fx, fy, fz]} m/s^2")
    return math.atan2(fy, fz), math.atan2(-fx, math.hypot(fy, fz))


def levelled_mount(
    mean_accel_sensor: Sequence[float], mount_rpy: Sequence[float]
) -> tuple[tuple[float, float, float], tuple[float, float]]:
    """New ``mount_rpy`` [rad] and the measured (roll, pitch) error [rad] it removes."""
    f_link = MountRotation(mount_rpy).apply(np.asarray(mean_accel_sensor, dtype=float))
    roll, pitch = apparent_tilt(f_link)
    q = quat_multiply(
        quat_from_rpy(roll, pitch, 0.0), quat_from_rpy(*(float(v) for v in mount_rpy))
    )
    return quat_to_rpy(q), (roll, pitch)


def level(
    driver: Mpu9250,
    duration_s: float,
    calibration: ImuCalibration,
    mount_rpy: Sequence[float],
    rate_hz: float = 100.0,
    sleep: Callable[[float], None] = time.sleep,
    max_tilt_deg: float = 10.0,
) -> tuple[tuple[float, float, float], tuple[float, float]]:
    """Record still samples and return (new mount_rpy, removed roll / pitch error) [rad]."""
    rec = record(driver, duration_s, rate_hz, sleep)
    n = len(rec.accel)
    window_s = min(0.5, duration_s / 2.0)
    windows = still_windows(rec, window_s=window_s)
    w = max(2, int(window_s * rec.rate_hz))  # still_windows' window length in samples
    if len(windows) < max(1, n // w):
        raise CalibrationError(
            f"the IMU moved: {len(windows)} of {n // w} windows were still; keep the robot and "
            "the platform still for the whole recording"
        )
    mean = np.mean([calibration.apply_accel(a) for a in rec.accel], axis=0)
    new_rpy, (roll, pitch) = levelled_mount(mean, mount_rpy)
    tilt = math.degrees(math.hypot(roll, pitch))
    if tilt > max_tilt_deg:
        raise CalibrationError(
            f"apparent tilt {tilt:.1f} deg exceeds {max_tilt_deg:.1f} deg: is the platform at "
            "home and the robot in its stand pose, and is the nominal mount_rpy right?"
        )
    return new_rpy, (roll, pitch)


def write_params(path: str | Path, mount_rpy: Sequence[float], node: str = "imu_node") -> None:
    """A ROS 2 parameter file setting ``mount_rpy`` of ``node``."""
    data = {node: {"ros__parameters": {"mount_rpy": [float(v) for v in mount_rpy]}}}
    Path(path).write_text(yaml.safe_dump(data, sort_keys=False))


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    p = tool_parser("level_imu", __doc__)
    p.add_argument("--duration", type=float, default=5.0, help="recording length [s]")
    p.add_argument("--calibration", default="", help="calibrate_imu's YAML (default: none)")
    p.add_argument(
        "--mount-rpy",
        type=float,
        nargs=3,
        default=(0.0, 0.0, 0.0),
        metavar=("ROLL", "PITCH", "YAW"),
        help="imu_node's current mount_rpy [rad]",
    )
    p.add_argument("--max-tilt-deg", type=float, default=10.0)
    p.add_argument("--output", required=True, help="ROS 2 parameter file to write")
    return p.parse_args(argv)


def main(
    argv: Sequence[str] | None = None, bus_factory: Callable[[int], SMBusLike] | None = None
) -> int:
    """CLI entry point; ``bus_factory(bus_number)`` replaces ``smbus2.SMBus`` when given."""
    args = _parse(argv)

    def task(
        bus: SMBusLike, sleep: Callable[[float], None]
    ) -> tuple[tuple[float, float, float], tuple[float, float]]:
        cal = ImuCalibration.load(args.calibration) if args.calibration else ImuCalibration()
        driver = Mpu9250(bus, Mpu9250Config(address=args.address, use_mag=False), sleep=sleep)
        driver.initialize()
        return level(
            driver, args.duration, cal, args.mount_rpy, args.rate, sleep, args.max_tilt_deg
        )

    result = run_on_bus(args, bus_factory, task, LOG, "levelling")
    if result is None:
        return 1
    new_rpy, (roll, pitch) = result
    write_params(args.output, new_rpy)
    LOG.info(
        "mount error roll %.3f deg, pitch %.3f deg; wrote mount_rpy %s to %s",
        math.degrees(roll),
        math.degrees(pitch),
        [round(v, 6) for v in new_rpy],
        args.output,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
