"""imu_node over DDS: the entry point with the emulated bus, and fault handling in-process."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu

from doggo_hw.imu_fusion import ImuCalibration
from doggo_hw.imu_math import quat_to_rpy
from doggo_hw.imu_node import DIAGNOSTIC_NAME, INTERFACE, ImuNode, ImuNodeConfig
from doggo_hw.mpu9250 import STANDARD_GRAVITY
from doggo_hw.mpu9250_emulator import Mpu9250Emulator, SensorErrors, still
from doggo_policy import contract
from doggo_policy.ros_util import CONTROL_QOS, ERROR, OK, stamp_to_sec

SRC = Path(__file__).resolve().parents[2]


class Probe:
    """A node recording /imu/data, /imu/data_raw and /diagnostics."""

    def __init__(self, context: object | None = None) -> None:
        self.node = Node("imu_probe", context=context)
        self.data: list[Imu] = []
        self.raw: list[Imu] = []
        self.diag: list[tuple[float, int, str]] = []
        self.node.create_subscription(Imu, contract.topic("imu"), self.data.append, CONTROL_QOS)
        self.node.create_subscription(Imu, contract.topic("imu_raw"), self.raw.append, CONTROL_QOS)
        self.node.create_subscription(
            DiagnosticArray, contract.topic("diagnostics"), self._on_diag, 10
        )

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name == DIAGNOSTIC_NAME:
                self.diag.append((time.monotonic(), st.level[0], st.message))


def spin_until(executor: SingleThreadedExecutor, cond: Callable[[], bool], timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
        if cond():
            return True
    return False


@pytest.fixture
def rclpy_default(ros_domain: int) -> Iterator[None]:
    """rclpy's default context in the test's domain (for the in-process node)."""
    rclpy.init()
    try:
        yield
    finally:
        rclpy.shutdown()


def test_node_subprocess_publishes_imu_data(ros) -> None:
    proc = ros.start(
        "doggo_hw.imu_node", emulate="tilted", bias_samples=20, diagnostics_period_s=0.2
    )
    probe = Probe(ros.context)
    ros.add(probe.node)
    ros.spin_until(
        lambda: len(probe.data) >= 50 and any(d[1] == OK for d in probe.diag),
        20.0,
        "50 /imu/data messages and an OK status on /diagnostics",
    )
    assert probe.node.count_publishers(contract.topic("imu_mag")) == 0  # use_mag off
    ros.assert_interface(INTERFACE)  # what the README's Interface section lists
    _, out, err = proc.stop()
    msg = probe.data[-1]
    assert msg.header.frame_id == contract.IMU_FRAME_ID
    q = np.array([msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w])
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-6)
    assert math.degrees(quat_to_rpy(q)[0]) == pytest.approx(10.0, abs=1.0)  # preset: 10° roll
    assert msg.linear_acceleration.z == pytest.approx(STANDARD_GRAVITY * math.cos(0.1745), abs=0.1)
    assert msg.orientation_covariance[0] > 0.0
    raw = probe.raw[-1]
    assert raw.orientation_covariance[0] == -1.0 and raw.header.frame_id == contract.IMU_FRAME_ID
    assert "initialised" in err + out, err + out


def test_node_faults_missing_device_io_errors_and_brownout(rclpy_default: None) -> None:
    t0 = time.monotonic()
    errors = SensorErrors(gyro_noise_std=0.001, accel_noise_std=0.01)
    emu = Mpu9250Emulator(still(), clock=lambda: time.monotonic() - t0, errors=errors, missing=True)
    opened: list[int] = []

    def factory(cfg: object) -> Mpu9250Emulator:
        opened.append(1)
        return emu

    params = [
        Parameter("rate_hz", value=100.0),
        Parameter("bias_samples", value=10),
        Parameter("retry_period_s", value=0.3),
        Parameter("diagnostics_period_s", value=0.1),
        Parameter("accel_range_g", value=8),
    ]
    node = ImuNode(factory, parameter_overrides=params)
    probe = Probe()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.add_node(probe.node)
    try:
        # 1. Missing at start: ERROR naming the errno, retries, nothing published.
        assert spin_until(executor, lambda: any(d[1] == ERROR for d in probe.diag), 5.0)
        assert "Errno 121" in probe.diag[-1][2]
        attempts = emu.transactions
        spin_until(executor, lambda: False, 0.7)
        assert emu.transactions > attempts  # retried
        assert probe.data == [] and node.state == "disconnected"
        # 2. Device appears: initialised, publishing, OK.
        emu.missing = False
        assert spin_until(executor, lambda: len(probe.data) >= 20, 5.0)
        assert spin_until(executor, lambda: probe.diag[-1][1] == OK, 2.0)
        # 3. Mid-run I/O errors for 0.3 s: samples dropped, ERROR, recovery without re-init.
        now = emu.now()
        emu.add_io_error(now, now + 0.3)
        n_before = len(probe.data)
        assert spin_until(executor, lambda: probe.diag[-1][1] == ERROR, 2.0)
        assert "I/O error" in probe.diag[-1][2]
        assert spin_until(executor, lambda: len(probe.data) >= n_before + 20, 3.0)
        assert spin_until(executor, lambda: probe.diag[-1][1] == OK, 2.0)
        assert node.io_errors > 0 and node.reinitializations == 0
        stamps = [stamp_to_sec(m.header.stamp) for m in probe.data]
        gap = max(np.diff(stamps))
        assert 0.25 < gap < 1.0  # nothing published during the outage
        # 4. Brown-out (registers back at reset values): detected and re-initialised.
        now = emu.now()
        emu.add_io_error(now, now + 0.2, power_loss=True)
        n_before = len(probe.data)
        assert spin_until(executor, lambda: node.reinitializations == 1, 3.0)
        assert spin_until(executor, lambda: len(probe.data) >= n_before + 20, 3.0)
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.node.destroy_node()
    # Never garbage: every published sample is a still IMU at the configured scale.
    acc = np.array(
        [
            [m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z]
            for m in probe.data
        ]
    )
    np.testing.assert_allclose(np.linalg.norm(acc, axis=1), STANDARD_GRAVITY, atol=0.1)
    assert all(m.header.frame_id == contract.IMU_FRAME_ID for m in probe.data)


def test_a_bad_parameter_is_refused_at_start(ros) -> None:
    """node_params.declare: a start value its check refuses ends the node with the reason."""
    proc = ros.start("doggo_hw.imu_node", emulate="still", gyro_range_dps=300)
    t0 = time.monotonic()
    while proc.running and time.monotonic() - t0 < 15.0:
        time.sleep(0.05)
    assert not proc.running
    assert "gyro_range_dps must be one of 250, 500, 1000, 2000, got 300" in proc.log()


def test_config_files_match_the_code() -> None:
    config = SRC / "doggo_hw" / "config"
    params = yaml.safe_load((config / "imu_node.yaml").read_text())["imu_node"]["ros__parameters"]
    assert set(params) == set(ImuNodeConfig.__dataclass_fields__)
    assert params["frame_id"] == contract.IMU_FRAME_ID
    for key, value in params.items():
        default = getattr(ImuNodeConfig(), key)
        assert value == (list(default) if isinstance(default, tuple) else default), key
    identity = ImuCalibration.load(config / "imu_calibration_identity.yaml")
    assert identity.to_dict() == ImuCalibration().to_dict()
