"""Orientation fusion, gyro bias, mount rotation and calibration, driver + emulator end to end."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from doggo_hw.calibrate_imu import CalibrationError, calibrate
from doggo_hw.imu_fusion import (
    GyroBiasEstimator,
    ImuCalibration,
    ImuNotStillError,
    MountRotation,
    OrientationFilter,
)
from doggo_hw.imu_math import quat_from_rpy, quat_to_rpy, tilt_angle
from doggo_hw.mpu9250 import STANDARD_GRAVITY, Mpu9250, Mpu9250Config
from doggo_hw.mpu9250_emulator import (
    TUMBLE_ERRORS,
    MotionState,
    Mpu9250Emulator,
    SensorErrors,
    still,
    sway,
    tumble,
)

PKG = Path(__file__).resolve().parents[1]
RATE = 200.0
NOISY = dict(gyro_noise_std=0.002, accel_noise_std=0.03, mag_noise_std=0.3e-6)


def driver_for(emu: Mpu9250Emulator, use_mag: bool = False) -> Mpu9250:
    d = Mpu9250(emu, Mpu9250Config(use_mag=use_mag), sleep=emu.advance)
    d.initialize()
    return d


def run_filter(
    emu: Mpu9250Emulator,
    driver: Mpu9250,
    seconds: float,
    filt: OrientationFilter,
    bias: np.ndarray | None = None,
    error_after_s: float | None = None,
) -> float:
    """Feed the filter at RATE; return the worst orientation error [rad] after error_after_s."""
    worst = 0.0
    mag = None
    t_start = emu.now()
    for _ in range(int(seconds * RATE)):
        s = driver.read()
        m = driver.read_mag()
        mag = m if m is not None else mag
        filt.update(s.gyro - (0.0 if bias is None else bias), s.accel, mag, 1.0 / RATE)
        if error_after_s is not None and emu.now() - t_start >= error_after_s:
            truth = emu.motion(emu.now())[0]
            err = np.array(quat_to_rpy(filt.quaternion)[:2]) - quat_to_rpy(truth)[:2]
            worst = max(worst, float(np.abs(err).max()))
        emu.advance(1.0 / RATE)
    return worst


def test_fusion_converges_to_a_held_tilt() -> None:
    roll, pitch = math.radians(10.0), math.radians(-4.0)
    emu = Mpu9250Emulator(still(roll, pitch, 0.7), errors=SensorErrors(**NOISY), seed=1)
    driver = driver_for(emu)
    filt = OrientationFilter(RATE)  # starts at identity: must converge by itself
    run_filter(emu, driver, 3.0, filt)
    q = filt.quaternion
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-9)
    r, p, _ = quat_to_rpy(q)
    assert abs(r - roll) < math.radians(1.0) and abs(p - pitch) < math.radians(1.0)
    assert math.degrees(tilt_angle(q)) == pytest.approx(10.77, abs=1.0)


def test_fusion_tracks_motion_after_bias_removal() -> None:
    bias = np.array([0.03, -0.02, 0.01])  # rad/s: would drift the tilt if not removed
    errors = SensorErrors(gyro_bias=tuple(bias), **NOISY)  # type: ignore[arg-type]  # NOISY: float fields
    emu = Mpu9250Emulator(still(), errors=errors, seed=2)
    driver = driver_for(emu)
    est = GyroBiasEstimator(200)
    while not est.done:
        s = driver.read()
        est.add(s.gyro, s.accel)
        emu.advance(1.0 / RATE)
    estimate = est.estimate()
    np.testing.assert_allclose(estimate, bias, atol=0.001)  # 1 LSB at ±2000 °/s is 0.001 rad/s
    # Then a 6° sway at 0.8 Hz: gyro integration (units, signs) must follow it within 1°.
    emu.motion = sway(math.radians(6.0), 0.8)
    filt = OrientationFilter(RATE, gain=0.1)
    filt.initialize_from_accel(driver.read().accel)
    worst = run_filter(emu, driver, 3.0, filt, bias=estimate, error_after_s=0.5)
    assert worst < math.radians(1.0)


def test_fusion_with_magnetometer_gives_rep103_yaw() -> None:
    yaw = math.radians(30.0)  # x axis 30° north of east
    emu = Mpu9250Emulator(still(0.05, 0.0, yaw), errors=SensorErrors(**NOISY), seed=3)
    driver = driver_for(emu, use_mag=True)
    filt = OrientationFilter(RATE, use_mag=True)
    run_filter(emu, driver, 4.0, filt)
    assert quat_to_rpy(filt.quaternion)[2] == pytest.approx(yaw, abs=math.radians(2.0))


def test_bias_estimation_refuses_motion() -> None:
    emu = Mpu9250Emulator(sway(math.radians(5.0), 1.0), errors=SensorErrors(**NOISY))
    driver = driver_for(emu)
    est = GyroBiasEstimator(100)
    for _ in range(100):
        s = driver.read()
        est.add(s.gyro, s.accel)
        emu.advance(1.0 / RATE)
    with pytest.raises(ImuNotStillError, match=r"not still.*gyro std"):
        est.estimate()


def test_bias_estimation_refuses_steady_turning() -> None:
    q = tuple(quat_from_rpy(0.0, 0.0, 0.0))
    emu = Mpu9250Emulator(lambda _t: MotionState(q, (0.0, 0.0, 0.5), (0.0, 0.0, 0.0)))  # type: ignore[arg-type]  # q: a 4-tuple
    driver = driver_for(emu)
    est = GyroBiasEstimator(20)
    for _ in range(20):
        s = driver.read()
        est.add(s.gyro, s.accel)
    with pytest.raises(ImuNotStillError, match="mean rate"):
        est.estimate()


def test_mount_rotation_upside_down_chip() -> None:
    emu = Mpu9250Emulator(still(math.pi, 0.0, 0.0))
    s = driver_for(emu).read()
    assert s.accel[2] < -9.0
    np.testing.assert_allclose(
        MountRotation((math.pi, 0.0, 0.0)).apply(s.accel), (0, 0, STANDARD_GRAVITY), atol=0.01
    )


def test_calibration_file_round_trip(tmp_path: Path) -> None:
    cal = ImuCalibration(
        accel_offset=[0.1, -0.2, 0.3],
        accel_scale=[1.01, 0.99, 1.02],
        gyro_bias=[0.001, 0.002, -0.003],
        mag_hard_iron=[1e-5, -2e-5, 3e-6],
        mag_soft_iron=[[1.1, 0.01, 0.0], [0.01, 0.9, 0.0], [0.0, 0.0, 1.0]],
    )
    path = tmp_path / "imu.yaml"
    cal.save(path)
    back = ImuCalibration.load(path)
    for name in ("accel_offset", "accel_scale", "gyro_bias", "mag_hard_iron", "mag_soft_iron"):
        np.testing.assert_array_equal(getattr(back, name), getattr(cal, name))
    np.testing.assert_allclose(back.apply_accel(np.array([1.1, 0.8, 10.3])), [1.01, 0.99, 10.2])
    path.write_text(path.read_text().replace("version: 1", "version: 7"))
    with pytest.raises(ValueError, match="version 7"):
        ImuCalibration.load(path)


def test_calibration_routine_recovers_injected_errors() -> None:
    errors = SensorErrors(
        accel_bias=(-0.3, 0.2, -0.1),
        accel_scale=(0.97, 1.03, 1.0),
        hard_iron=(-15e-6, 5e-6, 9e-6),
        soft_iron=((0.9, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.15)),
        **NOISY,  # type: ignore[arg-type]  # float fields
    )
    emu = Mpu9250Emulator(tumble(), errors=errors, seed=4)
    driver = driver_for(emu, use_mag=True)
    cal = calibrate(driver, 26.0, 100.0, sleep=emu.advance)
    np.testing.assert_allclose(cal.accel_offset, errors.accel_bias, atol=0.02)
    np.testing.assert_allclose(cal.accel_scale, 1.0 / np.array(errors.accel_scale), rtol=0.003)
    np.testing.assert_allclose(cal.mag_hard_iron, errors.hard_iron, atol=0.5e-6)
    # Corrected field magnitude is the same whatever the orientation (soft iron removed).
    norms = []
    for rpy in [(0, 0, 0), (math.pi / 2, 0, 0), (0, math.pi / 2, 1.0), (2.0, -0.5, 0.3)]:
        emu.motion = still(*rpy)
        emu.advance(0.02)
        m = driver.read_mag()
        assert m is not None
        norms.append(np.linalg.norm(cal.apply_mag(m)))
    assert np.ptp(norms) < 0.02 * np.mean(norms)


def test_calibration_refuses_missing_poses() -> None:
    emu = Mpu9250Emulator(still(), errors=SensorErrors(**NOISY))
    with pytest.raises(CalibrationError, match=r"\-z"):
        calibrate(driver_for(emu), 3.0, 100.0, sleep=emu.advance)


def test_calibration_cli_against_emulator(tmp_path: Path) -> None:
    out = tmp_path / "imu_calibration.yaml"
    cmd = [sys.executable, "-m", "doggo_hw.calibrate_imu", "--emulate", "tumble"]
    cmd += ["--duration", "26", "--output", str(out)]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(PKG), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60, env=env, cwd=PKG)
    assert proc.returncode == 0, proc.stderr
    cal = ImuCalibration.load(out)
    np.testing.assert_allclose(cal.accel_offset, TUMBLE_ERRORS.accel_bias, atol=0.02)
    np.testing.assert_allclose(cal.gyro_bias, TUMBLE_ERRORS.gyro_bias, atol=0.002)
    np.testing.assert_allclose(cal.mag_hard_iron, TUMBLE_ERRORS.hard_iron, atol=0.5e-6)
    soft = np.diag(cal.mag_soft_iron) * np.diag(np.asarray(TUMBLE_ERRORS.soft_iron))
    np.testing.assert_allclose(soft / soft.mean(), 1.0, atol=0.01)  # inverse up to a scale
