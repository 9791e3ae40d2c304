"""IMU levelling against the register-level MPU9250 emulator: the written mount_rpy makes a
chip mounted off-level read level, and bad recordings are refused."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from doggo_hw import level_imu
from doggo_hw.imu_fusion import ImuCalibration, MountRotation
from doggo_hw.mpu9250_emulator import Mpu9250Emulator, SensorErrors, still, sway

NOISE = SensorErrors(accel_noise_std=0.02, gyro_noise_std=0.001)


def _run(tmp_path, emu: Mpu9250Emulator, *extra: str) -> tuple[int, dict | None]:
    out = tmp_path / "mount.yaml"
    rc = level_imu.main(
        ["--duration", "3", "--output", str(out), *extra], bus_factory=lambda _bus: emu
    )
    return rc, yaml.safe_load(out.read_text()) if out.exists() else None


@pytest.mark.parametrize(
    ("roll_deg", "pitch_deg", "mount"),
    [(1.5, -1.0, (0.0, 0.0, 0.0)), (-0.7, 2.2, (0.0, 0.0, math.pi / 2)), (0.0, 0.0, (0, 0, 0))],
)
def test_written_mount_makes_the_level_robot_read_level(
    tmp_path, monkeypatch, roll_deg, pitch_deg, mount
):
    # imu_link is level; the chip's axes are the link's turned by the nominal mount and then
    # by a small error: v_link = R v_sensor, so the chip's orientation in the world is R.
    from doggo_hw.imu_math import quat_from_rpy, quat_multiply, quat_to_rpy

    err = quat_from_rpy(math.radians(roll_deg), math.radians(pitch_deg), 0.0)
    r, p, y = quat_to_rpy(quat_multiply(err, quat_from_rpy(*mount)))
    emu = Mpu9250Emulator(still(r, p, y), errors=NOISE, seed=3)
    monkeypatch.setattr(level_imu.time, "sleep", emu.advance)
    rc, params = _run(tmp_path, emu, "--mount-rpy", *(str(v) for v in mount))
    assert rc == 0
    new = params["imu_node"]["ros__parameters"]["mount_rpy"]
    # Applying the new mount to the chip's gravity reading gives +z within 0.05 deg.
    g_sensor = _gravity_in_sensor(emu)
    g_link = MountRotation(new).apply(g_sensor)
    tilt = math.degrees(math.atan2(math.hypot(g_link[0], g_link[1]), g_link[2]))
    assert tilt < 0.05, (tilt, new)
    assert new[2] == pytest.approx(mount[2], abs=1e-3), "yaw is kept"


def _gravity_in_sensor(emu: Mpu9250Emulator) -> np.ndarray:
    """The ideal still specific force in the chip frame (no noise)."""
    from doggo_hw.imu_math import quat_to_matrix

    q = emu.motion(0.0).quaternion_xyzw
    return quat_to_matrix(q).T @ np.array([0.0, 0.0, emu.gravity])


def test_accelerometer_calibration_is_applied_first(tmp_path, monkeypatch):
    # A 0.3 m/s^2 x offset alone looks like a 1.75 deg pitch; with its calibration it is none.
    errors = SensorErrors(accel_bias=(0.3, 0.0, 0.0), accel_noise_std=0.01)
    cal = tmp_path / "cal.yaml"
    ImuCalibration(accel_offset=np.array([0.3, 0.0, 0.0])).save(cal)
    emu = Mpu9250Emulator(still(), errors=errors, seed=1)
    monkeypatch.setattr(level_imu.time, "sleep", emu.advance)
    rc, params = _run(tmp_path, emu, "--calibration", str(cal))
    assert rc == 0
    new = params["imu_node"]["ros__parameters"]["mount_rpy"]
    assert max(abs(v) for v in new) < math.radians(0.05)
    emu2 = Mpu9250Emulator(still(), errors=errors, seed=1)
    monkeypatch.setattr(level_imu.time, "sleep", emu2.advance)
    rc, params = _run(tmp_path, emu2)
    assert rc == 0
    pitch = params["imu_node"]["ros__parameters"]["mount_rpy"][1]
    assert abs(math.degrees(pitch)) == pytest.approx(
        math.degrees(math.atan(0.3 / 9.80665)), abs=0.05
    )


def test_moving_imu_and_large_tilt_are_refused_without_output(tmp_path, monkeypatch, caplog):
    emu = Mpu9250Emulator(sway(), errors=NOISE, seed=2)
    monkeypatch.setattr(level_imu.time, "sleep", emu.advance)
    rc, params = _run(tmp_path, emu)
    assert rc == 1 and params is None
    assert "moved" in caplog.text
    emu = Mpu9250Emulator(still(roll=math.radians(15.0)), errors=NOISE, seed=2)
    monkeypatch.setattr(level_imu.time, "sleep", emu.advance)
    rc, params = _run(tmp_path, emu)
    assert rc == 1 and params is None
    assert "exceeds" in caplog.text


def test_missing_chip_is_a_clear_error(tmp_path, monkeypatch, caplog):
    emu = Mpu9250Emulator(missing=True)
    monkeypatch.setattr(level_imu.time, "sleep", emu.advance)
    rc, params = _run(tmp_path, emu)
    assert rc == 1 and params is None
    assert "levelling failed" in caplog.text


def test_apparent_tilt_rejects_non_finite_and_zero_readings():
    with pytest.raises(level_imu.CalibrationError):
        level_imu.apparent_tilt([float("nan"), 0.0, 9.8])
    with pytest.raises(level_imu.CalibrationError):
        level_imu.apparent_tilt([0.0, 0.0, 0.0])
