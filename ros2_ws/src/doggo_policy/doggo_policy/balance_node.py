"""Node ``balance``: runs a TorchScript balance policy on /imu/data + /joint_states.

Publishes ``/joint_commands`` (sensor_msgs/JointState, the 8 contract joints, position targets
in rad) and ``/diagnostics``.  Needs only torch, numpy, rclpy and standard messages.

Modes
  * timer (default): one command per period at ``rate_hz`` from the latest inputs; header stamp
    = the node's clock (sim time from /clock when ``use_sim_time`` is true).
  * ``lockstep:=true``: one command per new /joint_states message, as soon as an IMU sample
    with a stamp >= the joint stamp has arrived (or, failing that, after ``stale_periods``
    periods of wall time); the command's header.stamp equals the answered /joint_states stamp.

Safety.  Inputs older than ``stale_periods`` periods by message stamp (node clock) or by
receive wall time, non-finite values, missing joints or empty arrays, an invalid quaternion, a
trunk tilt beyond ``max_tilt_deg``, or a policy output that is non-finite or outside the
contract limits put the node in SAFE HOLD: it publishes ``contract.NOMINAL_POSITIONS`` and
reports ERROR (fault present) or WARN (recovering) on /diagnostics.  It leaves safe hold after
``recover_periods`` consecutive healthy periods.  It also starts in safe hold.  Every command
goes through ``contract.clamp_joint_targets`` (finite, inside limits).

Start-up.  Until the policy runs for the first time the node logs what it waits for (every
2 s, e.g. ``no /imu/data received yet``: imu_node publishes only after its gyro-bias
estimate) and /diagnostics carries it as ``waiting_for``.  ``/balance/running``
(std_msgs/Bool, transient local, ``contract.RUNNING_TOPIC``) is true while the policy runs
(not in safe hold), published on every change and with every /diagnostics message:
``tilt_monitor`` counts its warm-up from it and ``bench_node``'s interlock waits for it.

Parameters (:class:`BalanceParams`; typed: a value of another type is refused, except an
integer for a float).  Read-only, fixed at start (a
``ros2 param set`` is refused): ``policy`` (file; '' or unset: the bundled one), ``rate_hz``,
``lockstep``, ``hold_pose`` (publish the nominal pose while the policy still runs and is
checked: the held-joints run of a CG measurement), ``diagnostics_period_s``, ``executor``
(``events``, the default: rclpy's C++ EventsExecutor; ``single``: SingleThreadedExecutor).  Applied on set, validated (a bad value is
refused with the reason): ``max_tilt_deg``, ``stale_periods``, ``recover_periods``,
``wall_timeout_s`` (receive-age guard; 0 = ``stale_periods`` periods, or 1 s under sim time).
"""

from __future__ import annotations

import math
import sys
import time
from collections import deque
from dataclasses import dataclass

import numpy as np
import torch
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Bool

from doggo_policy import contract, node_params, observation, policy_file, ros_util
from doggo_policy.node_params import param

NODE_NAME = "balance"
DEFAULT_MAX_TILT_DEG = 35.0
DEFAULT_RECOVER_PERIODS = 10
LATENCY_WINDOW = 2000


def _tilt_limit(value: float) -> str | None:
    return None if 0.0 < value <= 90.0 else "must be in (0, 90] deg"


@dataclass(frozen=True)
class BalanceParams:
    """The node's ROS parameters (:mod:`doggo_policy.node_params`)."""

    policy: str = param("", "TorchScript file ('': the bundled one)")
    rate_hz: float = param(
        contract.CONTROL_RATE_HZ, "timer-mode rate", unit="Hz", check=node_params.positive
    )
    lockstep: bool = param(False, "one command per /joint_states message")
    hold_pose: bool = param(
        False, "publish the nominal pose instead of the policy's targets (a CG run, joints held)"
    )
    diagnostics_period_s: float = param(
        1.0, "/diagnostics period", unit="s", check=node_params.positive
    )
    executor: str = node_params.executor_param()
    max_tilt_deg: float = param(
        DEFAULT_MAX_TILT_DEG, "safe-hold trunk tilt", unit="deg", read_only=False, check=_tilt_limit
    )
    stale_periods: float = param(
        float(contract.STALE_AFTER_PERIODS),
        "inputs older than this many control periods are stale",
        read_only=False,
        check=node_params.positive,
    )
    recover_periods: int = param(
        DEFAULT_RECOVER_PERIODS,
        "healthy periods before leaving safe hold",
        read_only=False,
        check=node_params.at_least(1),
    )
    wall_timeout_s: float = param(
        0.0,
        "receive-age guard (0: stale_periods periods, or 1 s under sim time)",
        unit="s",
        read_only=False,
        check=node_params.non_negative,
    )


INTERFACE = node_params.NodeInterface(
    name=NODE_NAME,
    parameters=BalanceParams,
    subscribes={
        contract.topic("imu"): "sensor_msgs/msg/Imu",
        contract.topic("joint_states"): "sensor_msgs/msg/JointState",
    },
    publishes={
        contract.topic("joint_commands"): "sensor_msgs/msg/JointState",
        contract.topic("diagnostics"): "diagnostic_msgs/msg/DiagnosticArray",
        contract.RUNNING_TOPIC: "std_msgs/msg/Bool",
    },
)


class BalanceNode(Node):
    """Policy runner with input checks and safe hold; raises PolicyFileError at start."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        start = node_params.declare(self, BalanceParams)
        self.executor_kind = start.executor
        self.rate_hz = start.rate_hz
        self.period_s = 1.0 / self.rate_hz
        self.lockstep = start.lockstep
        self.hold_pose = start.hold_pose
        self._apply_parameters()

        torch.set_num_threads(1)  # a small MLP: one thread is faster and has less jitter
        self.policy = policy_file.load_policy(start.policy or policy_file.bundled_policy_path())
        if self.rate_hz != contract.CONTROL_RATE_HZ:
            self.get_logger().warning(
                f"rate_hz {self.rate_hz} differs from the trained {contract.CONTROL_RATE_HZ} Hz"
            )

        # Latest inputs.
        self.joints: tuple[list[float], list[float], list[float]] | None = None
        self.joint_msg_fault: str | None = None
        self.joint_stamp: float | None = None
        self.joint_recv: float | None = None
        self.quat: list[float] | None = None
        self.imu_stamp: float | None = None
        self.imu_recv: float | None = None
        self.pending_stamp = None  # lockstep: stamp msg of an unanswered /joint_states
        self.pending_since = 0.0

        # Safe-hold state.
        self.in_hold = True
        self.healthy_count = 0
        self.fault: str | None = "starting"
        self.last_fault = "starting"
        self.hold_entries = 1
        self.commands = 0
        self.latencies_ms: deque[float] = deque(maxlen=LATENCY_WINDOW)
        self.cycles = 0

        qos = ros_util.CONTROL_QOS
        self.cmd_pub = self.create_publisher(JointState, contract.topic("joint_commands"), qos)
        self._cmd_msg = JointState(name=list(contract.JOINT_NAMES))
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.topic("diagnostics"), 10)
        self.running_pub = self.create_publisher(Bool, contract.RUNNING_TOPIC, ros_util.LATCHED_QOS)
        self.ran_once = False  #: the policy has run (left the start-up safe hold)
        self.create_subscription(Imu, contract.topic("imu"), self._on_imu, qos)
        self.create_subscription(JointState, contract.topic("joint_states"), self._on_joints, qos)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.lockstep:
            self.create_timer(self.period_s, self._lockstep_fallback, clock=steady)
        else:
            self.create_timer(self.period_s, self._on_timer)
        diag_period = max(0.05, start.diagnostics_period_s)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self.create_timer(diag_period, self._publish_diagnostics, clock=steady)
        self._publish_running()
        self.get_logger().info(
            f"policy {self.policy.path} loaded; {'lockstep' if self.lockstep else 'timer'} mode "
            f"at {self.rate_hz:g} Hz, stale after {self.limits.stale_after_s * 1e3:.0f} ms, "
            f"max tilt {math.degrees(self.limits.max_tilt_rad):.1f} deg"
        )

    # ---------------------------------------------------------------------------------------
    # Parameters
    # ---------------------------------------------------------------------------------------
    def _apply_parameters(self) -> None:
        """Take the applied-on-set parameters' current values into the safety checks."""
        now = node_params.current(self, BalanceParams)
        self.limits = observation.HealthLimits(
            period_s=self.period_s,
            stale_periods=now.stale_periods,
            max_tilt_rad=math.radians(now.max_tilt_deg),
        )
        self.recover_periods = now.recover_periods
        wall = now.wall_timeout_s
        if wall <= 0.0:
            stale = self.limits.stale_after_s
            wall = max(stale, 1.0) if bool(self.get_parameter("use_sim_time").value) else stale
        self.wall_timeout_s = wall

    def _on_parameters_set(self, params: list[Parameter]) -> None:
        self._apply_parameters()
        for changed in params:
            self.get_logger().info(f"{changed.name} = {changed.value} (applied)")

    # ---------------------------------------------------------------------------------------
    # Inputs
    # ---------------------------------------------------------------------------------------
    def _on_imu(self, msg: Imu) -> None:
        o = msg.orientation
        self.quat = [o.x, o.y, o.z, o.w]
        self.imu_stamp = ros_util.stamp_to_sec(msg.header.stamp)
        self.imu_recv = time.monotonic()
        if self.pending_stamp is not None and self.imu_stamp >= ros_util.stamp_to_sec(
            self.pending_stamp
        ):
            self._answer_pending()

    def _on_joints(self, msg: JointState) -> None:
        self.joints = ros_util.joint_state_by_name(msg, contract.JOINT_NAMES)
        self.joint_msg_fault = observation.joint_arrays_fault(
            len(msg.name), len(msg.position), len(msg.velocity), len(msg.effort)
        )
        self.joint_stamp = ros_util.stamp_to_sec(msg.header.stamp)
        self.joint_recv = time.monotonic()
        if not self.lockstep:
            return
        self.pending_stamp = msg.header.stamp
        self.pending_since = self.joint_recv
        if self.imu_stamp is not None and self.imu_stamp >= self.joint_stamp:
            self._answer_pending()

    def _answer_pending(self) -> None:
        stamp, self.pending_stamp = self.pending_stamp, None
        self._step(stamp)

    def _lockstep_fallback(self) -> None:
        """Answer a /joint_states whose matching IMU never came, so a lockstep sim never stalls."""
        if self.pending_stamp is not None and (
            time.monotonic() - self.pending_since > self.limits.stale_after_s
        ):
            self._answer_pending()

    def _on_timer(self) -> None:
        self._step(self.get_clock().now().to_msg())

    # ---------------------------------------------------------------------------------------
    # Control step
    # ---------------------------------------------------------------------------------------
    def _input_fault(self) -> str | None:
        now_s = self.get_clock().now().nanoseconds * 1e-9
        reason = observation.input_fault(
            now_s,
            self.joint_stamp,
            self.imu_stamp,
            self.joints,
            self.quat,
            self.limits,
            self.joint_msg_fault,
        )
        if reason:
            return reason
        wall_now = time.monotonic()
        for label, recv in (("/imu/data", self.imu_recv), ("/joint_states", self.joint_recv)):
            if recv is not None and wall_now - recv > self.wall_timeout_s:
                return (
                    f"{label} not received for {(wall_now - recv) * 1e3:.0f} ms "
                    f"> {self.wall_timeout_s * 1e3:.0f} ms (wall time)"
                )
        return None

    def _infer(self) -> tuple[list[float] | None, str | None]:
        assert self.joints is not None and self.quat is not None
        t0 = time.perf_counter()
        obs = observation.build_observation(*self.joints, self.quat)
        try:
            targets = self.policy(obs)
        except Exception as exc:  # a scripted module may raise at run time
            return None, f"policy raised: {ros_util.one_line(exc)}"
        finally:
            self.latencies_ms.append((time.perf_counter() - t0) * 1e3)
            self.cycles += 1
        return targets, observation.output_fault(targets)

    def _step(self, stamp) -> None:
        fault = self._input_fault()
        targets = None
        if fault is None:
            targets, fault = self._infer()
        was_hold, was_fault = self.in_hold, self.fault
        if fault is not None:
            if not self.in_hold:
                self.hold_entries += 1
                self.get_logger().error(f"SAFE HOLD: {fault}")
            self.in_hold, self.healthy_count = True, 0
            self.fault = self.last_fault = fault
        else:
            self.fault = None
            if self.in_hold:
                self.healthy_count += 1
                if self.healthy_count >= self.recover_periods:
                    self.in_hold = False
                    self.get_logger().info(
                        f"leaving safe hold after {self.healthy_count} healthy periods"
                        + ("" if self.ran_once else ": policy running")
                    )
                    self.ran_once = True
        if not self.ran_once and fault is not None:
            self.get_logger().info(f"waiting to run the policy: {fault}", throttle_duration_sec=2.0)
        if self.in_hold or targets is None or self.hold_pose:
            command = list(contract.NOMINAL_POSITIONS)
        else:
            command = targets
        self._publish_command(stamp, contract.clamp_joint_targets(command))
        if was_hold != self.in_hold or (was_fault is None) != (self.fault is None):
            self._publish_diagnostics()

    def _publish_running(self) -> None:
        """``/balance/running``: true while the policy's targets are commanded."""
        self.running_pub.publish(Bool(data=not self.in_hold))

    def _publish_command(self, stamp, positions: list[float]) -> None:
        # One message reused (publish serialises synchronously; rosidl constructors are slow).
        msg = self._cmd_msg
        msg.header.stamp = stamp
        msg.position = positions
        self.cmd_pub.publish(msg)
        self.commands += 1

    # ---------------------------------------------------------------------------------------
    # Diagnostics
    # ---------------------------------------------------------------------------------------
    def latency_stats(self) -> dict[str, float]:
        """p50 / p99 / max of recent inference latencies [ms] (NaN before the first)."""
        if not self.latencies_ms:
            return {"p50": math.nan, "p99": math.nan, "max": math.nan}
        a = np.fromiter(self.latencies_ms, dtype=float)
        return {
            "p50": float(np.percentile(a, 50)),
            "p99": float(np.percentile(a, 99)),
            "max": float(a.max()),
        }

    def _publish_diagnostics(self) -> None:
        lat = self.latency_stats()
        if not self.in_hold:
            level, message = ros_util.OK, "running policy"
        elif self.fault is not None:
            level, message = ros_util.ERROR, f"SAFE HOLD: {self.fault}"
        else:
            level = ros_util.WARN
            message = (
                f"SAFE HOLD: recovering, {self.healthy_count}/{self.recover_periods} healthy "
                f"periods (last fault: {self.last_fault})"
            )
        values = {
            "state": "HOLD" if self.in_hold else "RUN",
            "fault": self.fault or "",
            "waiting_for": "" if self.ran_once else (self.fault or "recovery periods"),
            "last_fault": self.last_fault,
            "hold_entries": self.hold_entries,
            "commands": self.commands,
            "inference_cycles": self.cycles,
            "latency_p50_ms": f"{lat['p50']:.3f}",
            "latency_p99_ms": f"{lat['p99']:.3f}",
            "latency_max_ms": f"{lat['max']:.3f}",
            "mode": "lockstep" if self.lockstep else "timer",
            "hold_pose": self.hold_pose,
            "rate_hz": self.rate_hz,
            "policy": str(self.policy.path),
            "policy_config_sha256": self.policy.metadata.get("training_config_sha256", ""),
        }
        status = ros_util.diagnostic_status(f"{NODE_NAME}: policy", level, message, values)
        ros_util.publish_diagnostics(self, self.diag_pub, [status])
        self._publish_running()


def main(args: list[str] | None = None) -> int:
    """Entry point: exit 0 on SIGINT/SIGTERM, 2 with one stderr line if the node cannot start."""
    return ros_util.run_node(
        NODE_NAME,
        BalanceNode,
        args,
        start_errors=(policy_file.PolicyFileError, ValueError),
        any_start_error=True,
    )


if __name__ == "__main__":
    sys.exit(main())
