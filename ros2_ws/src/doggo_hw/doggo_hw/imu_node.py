"""ROS 2 node ``imu_node``: MPU9250 over I2C -> ``/imu/data``, ``/imu/data_raw``, ``/imu/mag``.

Topics (names from :func:`doggo_policy.contract.topic`, REP-145, frame ``imu_link`` by default):

- ``/imu/data`` (sensor_msgs/Imu): orientation of ``imu_link`` in the world (ENU, yaw free
  unless ``use_mag``), angular velocity [rad/s] with the start-up gyro bias removed, specific
  force [m/s^2] (+9.81 on z at rest), all after calibration and the ``mount_rpy`` rotation.
- ``/imu/data_raw`` (sensor_msgs/Imu): the same rates and accelerations, no orientation
  (``orientation_covariance[0] = -1``).
- ``/imu/mag`` (sensor_msgs/MagneticField, tesla): only when ``use_mag`` is true; with
  ``use_mag`` false the publisher is not created at all (nothing to mistake for a reading).
- ``/diagnostics``: one status "imu_node: MPU9250" every ``diagnostics_period_s``.
- ``/imu_node/ready`` (std_msgs/Bool, transient local, ``contract.IMU_READY_TOPIC``): true
  once the start-up gyro-bias estimate is done and samples are published (state
  ``running``), every 0.5 s; ``bench_node``'s interlock waits for it, so the bench stays
  still while the bias is estimated.

Covariances (diagonal, from the ``*_stddev`` parameters): angular velocity 0.005 rad/s,
linear acceleration 0.05 m/s^2 (noise plus calibration residual), magnetic field 1 µT,
orientation roll/pitch 0.02 rad; yaw (0.1 rad)^2 with the magnetometer, and
``YAW_FREE_VARIANCE`` = 1e6 rad^2 without (yaw is not observed).

Parameters: :class:`ImuNodeConfig` (the package README's "Interface" lists them).  With
``emulate`` set to a preset of :mod:`doggo_hw.mpu9250_emulator` ("still", "tilted", "sway",
"tumble", "missing") the node uses the emulated bus, on wall-clock time, instead of opening
``/dev/i2c-<bus>``, so it runs on a machine without the hardware:
``ros2 run doggo_hw imu_node --ros-args -p emulate:=still``.

Injection: :class:`ImuNode` and :func:`run` take a ``bus_factory(config) -> SMBus-like`` (e.g.
an emulator whose motion comes from a physics simulation).

Faults: no device at start -> error logged, retried every ``retry_period_s``, ERROR on
/diagnostics, node keeps running.  I/O error mid-run -> that sample is dropped (nothing is
published), ERROR on /diagnostics; when the bus answers again the configuration registers are
read back and the chip is re-initialised if they were lost (brown-out); errors lasting longer
than ``retry_period_s`` reopen the bus.  Re-initialisation blocks the node for about 0.2 s.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from std_msgs.msg import Bool

from doggo_hw.imu_fusion import (
    GyroBiasEstimator,
    ImuCalibration,
    ImuNotStillError,
    MountRotation,
    OrientationFilter,
)
from doggo_hw.imu_messages import YAW_FREE_VARIANCE, YAW_MAG_STDDEV, ImuPublishers
from doggo_hw.mpu9250 import Mpu9250, Mpu9250Config, Mpu9250Error, SMBusLike
from doggo_hw.mpu9250_emulator import PRESETS as EMULATOR_PRESETS
from doggo_policy import contract
from doggo_policy import node_params as np_
from doggo_policy.node_params import param
from doggo_policy.ros_util import (
    ERROR,
    LATCHED_QOS,
    OK,
    STALE,
    WARN,
    diagnostic_status,
    publish_diagnostics,
)

DIAGNOSTIC_NAME = "imu_node: MPU9250"
__all__ = [
    "DIAGNOSTIC_NAME",
    "INTERFACE",
    "YAW_FREE_VARIANCE",
    "YAW_MAG_STDDEV",
    "ImuNode",
    "ImuNodeConfig",
    "default_bus_factory",
    "main",
    "run",
]


def _three_angles(value: object) -> str | None:
    return None if len(value) == 3 else "needs 3 values [roll, pitch, yaw] rad"  # type: ignore[arg-type]  # a tuple of the ROS array


@dataclass(frozen=True)
class ImuNodeConfig:
    """The node's parameters (``config/imu_node.yaml`` is the launch's parameter file)."""

    bus: int = param(1, "I2C bus: /dev/i2c-<bus>", check=np_.non_negative)
    address: int = param(0x68, "I2C address (104 = 0x68; 105 = 0x69 with AD0 high)")
    rate_hz: float = param(
        200.0, "read and publish rate; also sets SMPLRT_DIV", unit="Hz", check=np_.positive
    )
    frame_id: str = param(contract.IMU_FRAME_ID, "frame of the messages")
    mount_rpy: tuple[float, float, float] = param(
        (0.0, 0.0, 0.0),
        "the chip's rotation in imu_link (roll, pitch, yaw); readings are rotated by it",
        unit="rad",
        check=_three_angles,
    )
    use_mag: bool = param(False, "use the AK8963 magnetometer (yaw) and publish /imu/mag")
    calibration_file: str = param("", "YAML from `calibrate_imu`; empty: none")
    gyro_range_dps: int = param(
        2000, "gyro full scale", unit="deg/s", check=np_.one_of(250, 500, 1000, 2000)
    )
    accel_range_g: int = param(
        8, "accelerometer full scale", unit="g", check=np_.one_of(2, 4, 8, 16)
    )
    emulate: str = param(
        "",
        "a doggo_hw.mpu9250_emulator preset: the emulated bus on wall-clock time instead of "
        "/dev/i2c-<bus>; empty: the real bus",
        check=np_.one_of("", *EMULATOR_PRESETS),
    )
    bias_samples: int = param(
        200,
        "samples of the start-up gyro-bias estimate (robot still); 0: the calibration file's bias",
        check=np_.non_negative,
    )
    bias_after: str = param(
        "",
        "a std_msgs/Bool topic (e.g. /odrive_node/ready) that must read true before the "
        "gyro-bias estimate starts; empty: at once",
    )
    filter_gain: float = param(0.5, "orientation filter gain", check=np_.non_negative)
    retry_period_s: float = param(
        1.0,
        "reconnect period; I/O errors longer than this reopen the bus",
        unit="s",
        check=np_.positive,
    )
    diagnostics_period_s: float = param(1.0, "/diagnostics period", unit="s", check=np_.positive)
    orientation_stddev: float = param(
        0.02, "roll / pitch standard deviation", unit="rad", check=np_.non_negative
    )
    angular_velocity_stddev: float = param(
        0.005, "angular velocity standard deviation", unit="rad/s", check=np_.non_negative
    )
    linear_acceleration_stddev: float = param(
        0.05,
        "specific force standard deviation (noise plus calibration residual)",
        unit="m/s^2",
        check=np_.non_negative,
    )
    magnetic_field_stddev: float = param(
        1e-6, "magnetic field standard deviation", unit="T", check=np_.non_negative
    )

    def driver_config(self) -> Mpu9250Config:
        """The chip configuration for this node configuration."""
        div = int(min(255, max(0, round(1000.0 / self.rate_hz) - 1)))
        return Mpu9250Config(
            address=self.address,
            gyro_range_dps=self.gyro_range_dps,
            accel_range_g=self.accel_range_g,
            sample_rate_divider=div,
            use_mag=self.use_mag,
        )


BusFactory = Callable[[ImuNodeConfig], SMBusLike]

#: The node's graph (README "## Interface").
INTERFACE = np_.NodeInterface(
    name="imu_node",
    parameters=ImuNodeConfig,
    subscribes={contract.ODRIVE_READY_TOPIC: "std_msgs/msg/Bool (the bias_after topic, when set)"},
    publishes={
        contract.topic("imu"): "sensor_msgs/msg/Imu",
        contract.topic("imu_raw"): "sensor_msgs/msg/Imu",
        contract.topic("imu_mag"): "sensor_msgs/msg/MagneticField (with use_mag:=true)",
        contract.topic("diagnostics"): "diagnostic_msgs/msg/DiagnosticArray",
        contract.IMU_READY_TOPIC: "std_msgs/msg/Bool",
    },
)


def default_bus_factory(config: ImuNodeConfig) -> SMBusLike:
    """``smbus2.SMBus(bus)``, or the emulator preset named by ``emulate``."""
    if config.emulate:
        from doggo_hw.mpu9250_emulator import from_preset

        t0 = time.monotonic()
        return from_preset(
            config.emulate, address=config.address, clock=lambda: time.monotonic() - t0
        )
    import smbus2

    return smbus2.SMBus(config.bus)


class ImuNode(Node):
    """Reads the MPU9250 at ``rate_hz``, fuses, publishes (see the module docstring)."""

    def __init__(self, bus_factory: BusFactory | None = None, **kwargs: object) -> None:
        super().__init__("imu_node", **kwargs)  # type: ignore[arg-type]  # Node's own keyword arguments
        self.cfg = self._read_parameters()
        self._bus_factory = bus_factory or default_bus_factory
        self._calibration = (
            ImuCalibration.load(self.cfg.calibration_file)
            if self.cfg.calibration_file
            else ImuCalibration()
        )
        self._mount = MountRotation(self.cfg.mount_rpy)
        self._period = 1.0 / self.cfg.rate_hz
        self._bus: SMBusLike | None = None
        self._driver: Mpu9250 | None = None
        self._filter: OrientationFilter | None = None
        self._bias_estimator = GyroBiasEstimator(max(2, self.cfg.bias_samples))
        self._gyro_bias = self._calibration.gyro_bias.copy()
        self.state = "disconnected"
        self.last_error = ""
        self._next_attempt = 0.0
        self._io_error_since: float | None = None
        self._last_sample_ns: int | None = None
        self._last_publish_mono: float | None = None
        self._last_mag: np.ndarray | None = None
        self._last_mag_mono = 0.0
        self._logged: tuple[str, float] = ("", 0.0)
        self.samples_published = 0
        self.io_errors = 0
        self.reinitializations = 0
        self._rate_window: list[float] = []

        self._pubs = ImuPublishers(self, self.cfg)
        self._pub_diag = self.create_publisher(DiagnosticArray, contract.topic("diagnostics"), 10)
        self._timer = self.create_timer(self._period, self._tick)
        self._pub_ready = self.create_publisher(Bool, contract.IMU_READY_TOPIC, LATCHED_QOS)
        self._bias_gate_open = not self.cfg.bias_after
        if self.cfg.bias_after:
            self.create_subscription(Bool, self.cfg.bias_after, self._on_bias_gate, LATCHED_QOS)
        self._ready: bool | None = None
        self.create_timer(0.5, self._publish_ready)
        self._diag_timer = self.create_timer(self.cfg.diagnostics_period_s, self._publish_diag)
        self.get_logger().info(
            f"MPU9250 at {self.cfg.address:#04x} on "
            + (f"emulated bus ({self.cfg.emulate})" if self.cfg.emulate else f"i2c-{self.cfg.bus}")
            + f", {self.cfg.rate_hz:.0f} Hz, use_mag={self.cfg.use_mag}, frame {self.cfg.frame_id}"
        )

    # -- parameters -----------------------------------------------------------------------------
    def _read_parameters(self) -> ImuNodeConfig:
        cfg = np_.declare(self, ImuNodeConfig)
        cfg.driver_config()  # validates address and ranges
        return cfg

    # -- helpers --------------------------------------------------------------------------------
    def _log_error(self, message: str, repeat_s: float = 10.0) -> None:
        """Log an error when it changes, else at most every ``repeat_s``."""
        now = time.monotonic()
        if message != self._logged[0] or now - self._logged[1] > repeat_s:
            self.get_logger().error(message)
            self._logged = (message, now)

    def _close_bus(self) -> None:
        close = getattr(self._bus, "close", None)
        if close is not None:
            try:
                close()
            except OSError:
                pass
        self._bus = None
        self._driver = None

    def _where(self) -> str:
        bus = f"emulated bus ({self.cfg.emulate})" if self.cfg.emulate else f"i2c-{self.cfg.bus}"
        return f"MPU9250 {self.cfg.address:#04x} on {bus}"

    # -- connection -----------------------------------------------------------------------------
    def _connect(self, now: float) -> None:
        self._next_attempt = now + self.cfg.retry_period_s
        try:
            if self._bus is None:
                self._bus = self._bus_factory(self.cfg)
            driver = Mpu9250(self._bus, self.cfg.driver_config())
            driver.initialize()
        except (OSError, Mpu9250Error) as exc:
            self.state = "disconnected"
            self.last_error = f"{self._where()}: {exc}"
            self._log_error(
                f"{self.last_error}; retrying every {self.cfg.retry_period_s:g} s"
                + (" (device missing or not wired?)" if isinstance(exc, OSError) else "")
            )
            return
        self._driver = driver
        self._io_error_since = None
        self._start_processing()
        self.get_logger().info(f"{self._where()}: initialised (WHO_AM_I {driver.who_am_i:#04x})")

    def _start_processing(self) -> None:
        self._filter = OrientationFilter(
            self.cfg.rate_hz,
            use_mag=self.cfg.use_mag,
            gain=self.cfg.filter_gain,
            gyro_range_dps=self.cfg.gyro_range_dps,
        )
        self._last_sample_ns = None
        self._bias_estimator.reset()
        self.state = "bias" if self.cfg.bias_samples > 0 else "running"

    def _on_io_error(self, exc: OSError, now: float) -> None:
        self.io_errors += 1
        if self._io_error_since is None:
            self._io_error_since = now
        self.state = "io_error"
        self.last_error = f"{self._where()}: I/O error: {exc}"
        self._log_error(f"{self.last_error}; sample dropped")
        if now - self._io_error_since > self.cfg.retry_period_s:
            self._close_bus()  # reopen and re-initialise from scratch
            self._next_attempt = now + self.cfg.retry_period_s

    def _recover(self, driver: Mpu9250, now: float) -> bool:
        """After I/O errors: check the configuration, re-initialise if it was lost."""
        bad = driver.configuration_mismatches()
        if bad:
            self.get_logger().warning(f"{self._where()}: configuration lost ({bad}), re-init")
            try:
                driver.initialize()
            except Mpu9250Error as exc:
                self.last_error = f"{self._where()}: re-initialisation failed: {exc}"
                self._log_error(self.last_error)
                self._close_bus()
                return False
            self.reinitializations += 1
            self._start_processing()
        else:
            self.state = (
                "bias" if not self._bias_estimator.done and self.cfg.bias_samples else "running"
            )
        self.get_logger().info(
            f"{self._where()}: recovered after {now - (self._io_error_since or now):.2f} s"
        )
        self._io_error_since = None
        self._last_sample_ns = None
        return True

    # -- the loop -------------------------------------------------------------------------------
    def _tick(self) -> None:
        now = time.monotonic()
        if self._driver is None:
            if now >= self._next_attempt:
                self._connect(now)
            return
        driver = self._driver
        try:
            if self._io_error_since is not None:
                self._recover(driver, now)
                return  # the next tick reads with a verified configuration
            sample = driver.read()
            mag = driver.read_mag() if self.cfg.use_mag else None
        except OSError as exc:
            self._on_io_error(exc, now)
            return
        self._process(sample.accel, sample.gyro, mag, now)

    def _process(
        self, accel_raw: np.ndarray, gyro_raw: np.ndarray, mag_raw: np.ndarray | None, now: float
    ) -> None:
        cal = self._calibration
        accel = cal.apply_accel(accel_raw)
        if not (np.all(np.isfinite(accel)) and np.all(np.isfinite(gyro_raw))):
            return
        if self.state == "bias":
            if not self._bias_gate_open:
                return  # the robot is not held yet: its samples are not for the estimate
            self._bias_estimator.add(gyro_raw, accel)
            if not self._bias_estimator.done:
                return
            try:
                self._gyro_bias = self._bias_estimator.estimate()
            except ImuNotStillError as exc:
                self.last_error = str(exc)
                self._log_error(str(exc), repeat_s=5.0)
                self._bias_estimator.reset()
                return
            self.last_error = ""
            self.state = "running"
            self.get_logger().info(f"gyro bias {np.round(self._gyro_bias, 5).tolist()} rad/s")
            return
        accel_l = self._mount.apply(accel)
        gyro_l = self._mount.apply(gyro_raw - self._gyro_bias)
        if mag_raw is not None:
            self._last_mag = self._mount.apply(cal.apply_mag(mag_raw))
            self._last_mag_mono = now
        mag_fresh = self._last_mag is not None and now - self._last_mag_mono < 0.1
        stamp = self.get_clock().now()
        assert self._filter is not None
        if self._last_sample_ns is None:
            self._filter.initialize_from_accel(accel_l)
            dt = self._period
        else:
            dt = min(
                max((stamp.nanoseconds - self._last_sample_ns) * 1e-9, 0.1 * self._period), 0.1
            )
        self._last_sample_ns = stamp.nanoseconds
        self._filter.update(gyro_l, accel_l, self._last_mag if mag_fresh else None, dt)
        self._pubs.publish(stamp.to_msg(), gyro_l, accel_l, self._filter.quaternion)
        if mag_raw is not None:
            self._pubs.publish_mag(stamp.to_msg(), self._last_mag)  # type: ignore[arg-type]  # set with mag_raw above
        self.samples_published += 1
        self._last_publish_mono = now
        self._rate_window.append(now)
        if len(self._rate_window) > 200:
            del self._rate_window[:-200]

    def diagnostic(self) -> tuple[int, str]:
        """Current (level, message) of the node's diagnostic status."""
        now = time.monotonic()
        if self.state in ("disconnected", "io_error"):
            return ERROR, self.last_error or "not connected"
        if self.state == "bias" and not self._bias_gate_open:
            return WARN, f"waiting for {self.cfg.bias_after} before the gyro-bias estimate"
        if self.state == "bias":
            msg = "estimating gyro bias: keep the robot still"
            return WARN, f"{msg} (last attempt: {self.last_error})" if self.last_error else msg
        stale_s = max(contract.STALE_AFTER_PERIODS * self._period, 0.05)
        if self._last_publish_mono is None or now - self._last_publish_mono > stale_s:
            return STALE, "no IMU sample published recently"
        if self._driver is not None and self._driver.last_mag_overflow:
            return WARN, "magnetometer overflow (magnetic field too strong near the IMU)"
        return OK, "publishing"

    def _publish_diag(self) -> None:
        level, message = self.diagnostic()
        w = self._rate_window
        rate = (len(w) - 1) / (w[-1] - w[0]) if len(w) > 1 and w[-1] > w[0] else 0.0
        values = {
            "state": self.state,
            "who_am_i": f"{self._driver.who_am_i:#04x}" if self._driver else "-",
            "samples_published": self.samples_published,
            "publish_rate_hz": f"{rate:.1f}",
            "io_errors": self.io_errors,
            "reinitializations": self.reinitializations,
            "gyro_bias_rad_s": np.round(self._gyro_bias, 5).tolist(),
            "mag_overflows": self._driver.mag_overflow_count if self._driver else 0,
            "use_mag": self.cfg.use_mag,
            "last_error": self.last_error,
        }
        bus = "emulated" if self.cfg.emulate else f"i2c-{self.cfg.bus}"
        hw = f"mpu9250@{bus}:{self.cfg.address:#04x}"
        status = diagnostic_status(DIAGNOSTIC_NAME, level, message, values, hardware_id=hw)
        publish_diagnostics(self, self._pub_diag, [status])

    def _on_bias_gate(self, msg: Bool) -> None:
        if msg.data and not self._bias_gate_open:
            self.get_logger().info(f"{self.cfg.bias_after} true: gyro-bias estimate starts")
        self._bias_gate_open = self._bias_gate_open or bool(msg.data)

    def _publish_ready(self) -> None:
        """``/imu_node/ready``: true once the gyro bias is estimated and samples flow."""
        ready = self.state == "running"
        if ready != self._ready:
            self.get_logger().info(f"{contract.IMU_READY_TOPIC}: {ready} ({self.state})")
            self._ready = ready
        self._pub_ready.publish(Bool(data=ready))

    def destroy_node(self) -> None:
        """Close the bus, then destroy the node."""
        self._close_bus()
        super().destroy_node()


def run(bus_factory: BusFactory | None = None, args: Sequence[str] | None = None) -> None:
    """Init rclpy, spin an :class:`ImuNode` with ``bus_factory`` until shutdown."""
    rclpy.init(args=None if args is None else list(args))
    node = None
    try:
        node = ImuNode(bus_factory)
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


def main(args: Sequence[str] | None = None) -> None:
    """Console entry point ``imu_node``."""
    run(None, args if args is not None else sys.argv)


if __name__ == "__main__":
    main()
