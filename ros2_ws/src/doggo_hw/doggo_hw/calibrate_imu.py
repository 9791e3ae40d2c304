"""IMU calibration: six-position accelerometer, gyro bias, magnetometer hard/soft iron.

Procedure (no prompts, nothing to type: start it and move the IMU)::

    ros2 run doggo_hw calibrate_imu --bus 1 --duration 60 --output imu_calibration.yaml

(``scripts/ros2run doggo_hw calibrate_imu ...`` without ros2cli).

While it records, turn the IMU (or the whole robot) so that each of its six faces points up
in turn (+z, -z, +x, -x, +y, -y), holding each pose still for about 2 s, and turn it through
other orientations in between for the magnetometer.  The recording is cut into windows; a still
window is classified by the axis gravity falls on.  Per axis, ``offset = (up + down) / 2`` and
``scale = 2 g / (up - down)`` of the still means; the gyro bias is the mean rate over all still
windows; the magnetometer hard iron and (diagonal) soft iron come from a least-squares
axis-aligned ellipsoid fit, the soft iron normalised to the geometric mean radius.
The result is written as YAML (:class:`doggo_hw.imu_fusion.ImuCalibration`) for ``imu_node``'s
``calibration_file`` parameter.  ``--emulate tumble`` runs the same thing against the emulator
(virtual time, so it takes well under a second).
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from doggo_hw.imu_fusion import ImuCalibration
from doggo_hw.mpu9250 import STANDARD_GRAVITY, Mpu9250, Mpu9250Config, SMBusLike

LOG = logging.getLogger("doggo_hw.calibrate_imu")
POSES = ("+x", "-x", "+y", "-y", "+z", "-z")
T = TypeVar("T")


class CalibrationError(RuntimeError):
    """The recording does not allow a calibration (missing poses, poor coverage)."""


@dataclass
class Recording:
    """Raw samples in the sensor frame (m/s^2, rad/s, T)."""

    rate_hz: float
    accel: list[NDArray[np.float64]] = field(default_factory=list)
    gyro: list[NDArray[np.float64]] = field(default_factory=list)
    mag: list[NDArray[np.float64]] = field(default_factory=list)


def record(
    driver: Mpu9250,
    duration_s: float,
    rate_hz: float = 100.0,
    sleep: Callable[[float], None] = time.sleep,
) -> Recording:
    """Read the IMU (and the magnetometer, if enabled) at ``rate_hz`` for ``duration_s``."""
    rec = Recording(rate_hz=rate_hz)
    n = round(duration_s * rate_hz)
    for i in range(n):
        s = driver.read()
        rec.accel.append(s.accel)
        rec.gyro.append(s.gyro)
        m = driver.read_mag()
        if m is not None:
            rec.mag.append(m)
        if i % int(max(1, 5 * rate_hz)) == 0:
            LOG.info("recording: %.0f s of %.0f s", i / rate_hz, duration_s)
        sleep(1.0 / rate_hz)
    return rec


def still_windows(
    rec: Recording,
    window_s: float = 0.5,
    accel_std_max: float = 0.1,
    gyro_std_max: float = 0.02,
    gyro_mean_max: float = 0.2,
) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """(mean accel, mean gyro) of every window in which the IMU was still."""
    w = max(2, int(window_s * rec.rate_hz))
    acc = np.array(rec.accel)
    gyr = np.array(rec.gyro)
    out = []
    for start in range(0, len(acc) - w + 1, w):
        a = acc[start : start + w]
        g = gyr[start : start + w]
        if (
            a.std(axis=0).max() < accel_std_max
            and g.std(axis=0).max() < gyro_std_max
            and np.abs(g.mean(axis=0)).max() < gyro_mean_max
        ):
            out.append((a.mean(axis=0), g.mean(axis=0)))
    return out


def solve_accel(
    windows: Sequence[tuple[NDArray[np.float64], NDArray[np.float64]]],
    alignment: float = 0.9,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], dict[str, int]]:
    """Accel offset, accel scale, gyro bias and the number of windows found per pose."""
    by_pose: dict[str, list[NDArray[np.float64]]] = {p: [] for p in POSES}
    for a, _ in windows:
        axis = int(np.argmax(np.abs(a)))
        if abs(a[axis]) < alignment * np.linalg.norm(a):
            continue  # not close enough to a face-up pose
        by_pose[("+" if a[axis] > 0 else "-") + "xyz"[axis]].append(a)
    counts = {p: len(v) for p, v in by_pose.items()}
    missing = [p for p, c in counts.items() if c == 0]
    if missing:
        raise CalibrationError(
            f"no still window with the {', '.join(missing)} axis up: hold each face up still "
            f"for 2 s (found {counts})"
        )
    offset = np.zeros(3)
    scale = np.ones(3)
    for i, name in enumerate("xyz"):
        up = float(np.mean([a[i] for a in by_pose["+" + name]]))
        down = float(np.mean([a[i] for a in by_pose["-" + name]]))
        offset[i] = (up + down) / 2.0
        scale[i] = 2.0 * STANDARD_GRAVITY / (up - down)
    gyro_bias = np.mean([g for _, g in windows], axis=0)
    return offset, scale, gyro_bias, counts


def fit_mag(
    mag: Sequence[NDArray[np.float64]], min_samples: int = 50
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Hard iron [T] and diagonal soft-iron matrix from an axis-aligned ellipsoid fit."""
    if len(mag) < min_samples:
        raise CalibrationError(f"only {len(mag)} magnetometer samples (need {min_samples})")
    m = np.array(mag) * 1e6  # µT for conditioning
    design = np.column_stack([m**2, m])
    p, *_ = np.linalg.lstsq(design, np.ones(len(m)), rcond=None)
    quad, lin = p[:3], p[3:]
    if np.any(quad <= 0):
        raise CalibrationError(
            "magnetometer samples do not span an ellipsoid: turn the IMU through more orientations"
        )
    center = -lin / (2.0 * quad)
    gain = 1.0 + float(np.sum(quad * center**2))
    radii = np.sqrt(gain / quad)
    coverage = np.ptp(m - center, axis=0) / (2.0 * radii)
    if np.any(coverage < 0.5):
        raise CalibrationError(
            f"magnetometer coverage per axis {np.round(coverage, 2).tolist()} is too small: "
            "turn the IMU through more orientations"
        )
    soft = np.diag(float(np.prod(radii) ** (1.0 / 3.0)) / radii)
    return center * 1e-6, soft


def calibrate(
    driver: Mpu9250,
    duration_s: float,
    rate_hz: float = 100.0,
    sleep: Callable[[float], None] = time.sleep,
    window_s: float = 0.5,
) -> ImuCalibration:
    """Record and solve; the driver must be initialised (``use_mag`` decides the mag part)."""
    rec = record(driver, duration_s, rate_hz, sleep)
    windows = still_windows(rec, window_s)
    offset, scale, gyro_bias, counts = solve_accel(windows)
    LOG.info("still windows per pose: %s", counts)
    cal = ImuCalibration(accel_offset=offset, accel_scale=scale, gyro_bias=gyro_bias)
    if driver.config.use_mag:
        cal.mag_hard_iron, cal.mag_soft_iron = fit_mag(rec.mag)
    return cal


def tool_parser(prog: str, description: str | None) -> argparse.ArgumentParser:
    """The flags of the IMU command-line tools (``calibrate_imu``, ``level_imu``): the bus, the
    chip's address, the sample rate, the output file and ``--emulate``."""
    p = argparse.ArgumentParser(
        prog=prog, description=description, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--bus", type=int, default=1, help="I2C bus number (/dev/i2c-N)")
    p.add_argument("--address", type=lambda s: int(s, 0), default=0x68, help="0x68 or 0x69")
    p.add_argument("--rate", type=float, default=100.0, help="sample rate [Hz]")
    p.add_argument(
        "--emulate",
        default="",
        help="run against the emulator preset (e.g. 'tumble') instead of /dev/i2c-N",
    )
    return p


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    p = tool_parser("calibrate_imu", __doc__)
    p.add_argument("--duration", type=float, default=60.0, help="recording length [s]")
    p.add_argument("--window", type=float, default=0.5, help="still-detection window [s]")
    p.add_argument("--gyro-range-dps", type=int, default=2000)
    p.add_argument("--accel-range-g", type=int, default=8)
    p.add_argument("--no-mag", action="store_true", help="skip the magnetometer calibration")
    p.add_argument("--output", required=True, help="YAML file to write")
    return p.parse_args(argv)


def open_bus(
    bus_number: int,
    address: int,
    emulate: str = "",
    bus_factory: Callable[[int], SMBusLike] | None = None,
) -> tuple[SMBusLike, Callable[[float], None]]:
    """The I2C bus of the command-line tools and the sleep to pace them with.

    ``emulate``: an emulator preset on virtual time; else ``bus_factory(bus_number)`` when
    given; else ``smbus2.SMBus(bus_number)`` on real time.
    """
    if emulate:
        from doggo_hw.mpu9250_emulator import from_preset

        emu = from_preset(emulate, address=address)
        return emu, emu.advance
    if bus_factory is not None:
        return bus_factory(bus_number), time.sleep
    import smbus2

    return smbus2.SMBus(bus_number), time.sleep


def run_on_bus(
    args: argparse.Namespace,
    bus_factory: Callable[[int], SMBusLike] | None,
    task: Callable[[SMBusLike, Callable[[float], None]], T],
    log: logging.Logger,
    what: str,
) -> T | None:
    """``task(bus, sleep)`` on the tools' bus (:func:`open_bus`), which is closed afterwards.

    None, with one error line ``WHAT failed: ...``, when the task raises OSError, RuntimeError
    or ValueError (a missing chip, a calibration the recording does not allow).
    """
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    bus, sleep = open_bus(args.bus, args.address, args.emulate, bus_factory)
    try:
        return task(bus, sleep)
    except (OSError, RuntimeError, ValueError) as exc:
        log.error("%s failed: %s", what, exc)
        return None
    finally:
        close = getattr(bus, "close", None)
        if close is not None:
            close()


def main(
    argv: Sequence[str] | None = None, bus_factory: Callable[[int], SMBusLike] | None = None
) -> int:
    """CLI entry point; ``bus_factory(bus_number)`` replaces ``smbus2.SMBus`` when given."""
    args = _parse(argv)
    config = Mpu9250Config(
        address=args.address,
        gyro_range_dps=args.gyro_range_dps,
        accel_range_g=args.accel_range_g,
        use_mag=not args.no_mag,
    )

    def task(bus: SMBusLike, sleep: Callable[[float], None]) -> ImuCalibration:
        driver = Mpu9250(bus, config, sleep=sleep)
        driver.initialize()
        return calibrate(driver, args.duration, args.rate, sleep, args.window)

    cal = run_on_bus(args, bus_factory, task, LOG, "calibration")
    if cal is None:
        return 1
    cal.save(args.output)
    LOG.info("wrote %s", args.output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
