"""ROS 2 node ``bench_node``: drives the vibration bench's Arduino Due over USB serial.

Streams setpoints from :class:`profiles.DisturbanceProfile` at ``setpoint_rate_hz``, publishes
``/bench/joint_states`` and ``/bench/imu`` (Gyro B) from the Due's telemetry and
``/diagnostics`` (link state and counters).  Services ``~/home``, ``~/stop``, ``~/start``.
With ``emulate:=true`` an in-process pty emulator of the Due (:mod:`due_emulator`) stands in
for the hardware and ``port`` is ignored.

Interlock (``interlock``, default true; :mod:`bench_driver.interlock`): the bench homes and
starts (``auto_start``, ``~/home``, ``~/start``) only while every topic of
``interlock_topics`` (std_msgs/Bool; default ``/odrive_node/ready``, ``/imu_node/ready``,
``/balance/running``) is true and younger than ``interlock_timeout_s``; ``~/home`` and
``~/start`` are refused otherwise, naming what is not ready.  When one of them has been
not ready for ``interlock_grace_s`` while the bench runs (or homes), the node sends STOP and
the bench stays stopped until ``~/start``.

Rig stop (``/rig/stop``, std_msgs/Bool, ``contract.STOP_TOPIC``, obeyed with or without the
interlock): true sends STOP at once and refuses ``~/home`` and ``~/start`` until it reads
false; the bench then stays stopped until ``~/start``.  The Due's hardware e-stop (its ESTOP
fault) is published on ``/rig/stop`` (true), so it reaches every rig node
(:mod:`bench_driver.rig_guard`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger

if TYPE_CHECKING:
    from bench_driver.due_emulator import DueEmulator
    from bench_driver.interlock import Interlock

from bench_driver import bench_messages, profiles
from bench_driver.bench_messages import ImuVariances, quaternion_from_roll_pitch
from bench_driver.bench_params import (
    DEFAULT_PORT,
    INTERLOCK_TOPICS,
    PROFILE_PARAMS,
    BenchNodeParams,
)
from bench_driver.link import BenchLink, Telemetry
from bench_driver.rig_guard import RigGuard
from doggo_policy import contract
from doggo_policy import node_params as np_
from doggo_policy.ros_util import CONTROL_QOS, publish_diagnostics

__all__ = [
    "DEFAULT_PORT",
    "INTERFACE",
    "INTERLOCK_TOPICS",
    "BenchNode",
    "BenchNodeParams",
    "SetpointGenerator",
    "main",
    "quaternion_from_roll_pitch",
    "smoothstep",
]

#: The node's graph (README "## Interface", checked against the running node).
INTERFACE = np_.NodeInterface(
    name="bench_node",
    parameters=BenchNodeParams,
    subscribes={
        contract.STOP_TOPIC: "std_msgs/msg/Bool",
        **{
            t: "std_msgs/msg/Bool (interlock_topics, with interlock:=true)"
            for t in INTERLOCK_TOPICS
        },
    },
    publishes={
        contract.topic("bench_joint_states"): "sensor_msgs/msg/JointState",
        contract.topic("bench_imu"): "sensor_msgs/msg/Imu",
        contract.topic("diagnostics"): "diagnostic_msgs/msg/DiagnosticArray",
        contract.STOP_TOPIC: "std_msgs/msg/Bool",
    },
    services={
        "/bench_node/home": "std_srvs/srv/Trigger",
        "/bench_node/start": "std_srvs/srv/Trigger",
        "/bench_node/stop": "std_srvs/srv/Trigger",
    },
)


def smoothstep(x: float) -> float:
    """0 -> 1 with zero slope at both ends."""
    x = min(1.0, max(0.0, x))
    return x * x * (3.0 - 2.0 * x)


class SetpointGenerator:
    """Profile strokes with a smooth fade-in from the start position and cross-fades."""

    def __init__(self, cfg: profiles.ProfileConfig, fade_s: float) -> None:
        self.profile = profiles.DisturbanceProfile(cfg)
        self.fade_s = fade_s
        self._old: profiles.DisturbanceProfile | None = None
        self._change_t = 0.0
        self._start_pos: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def restart(self, start_pos: Sequence[float]) -> None:
        """The bench (re)entered RUNNING at ``start_pos``: fade in from there at t = 0."""
        self._start_pos = tuple(start_pos)  # type: ignore[assignment]  # three strokes
        self._old = None

    def change(self, cfg: profiles.ProfileConfig, t: float) -> None:
        """Switch to a new profile at profile time ``t`` (cross-fade over ``fade_s``)."""
        self._old, self._change_t = self.profile, t
        self.profile = profiles.DisturbanceProfile(cfg)

    def strokes(self, t: float) -> tuple[float, float, float]:
        """Strokes [m] at profile time ``t`` [s] since the bench started running."""
        new = self.profile.strokes(t)
        fade = self.fade_s
        if self._old is not None:
            w = smoothstep((t - self._change_t) / fade) if fade > 0 else 1.0
            old = self._old.strokes(t)
            new = tuple((1 - w) * o + w * n for o, n in zip(old, new, strict=True))  # type: ignore[assignment]  # still three strokes
            if w >= 1.0:
                self._old = None
        w0 = smoothstep(t / fade) if fade > 0 else 1.0
        return tuple(  # type: ignore[return-value]  # still three strokes
            (1 - w0) * s + w0 * n for s, n in zip(self._start_pos, new, strict=True)
        )


class BenchNode(Node):
    """rclpy node around :class:`BenchLink`."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("bench_node", **kwargs)  # type: ignore[arg-type]  # Node's own keyword arguments
        try:
            self.params = p = np_.declare(self, BenchNodeParams)
            self._read_startup_parameters()
        except ValueError:
            super().destroy_node()  # nothing was opened; main() reports the reason
            raise
        self._var = ImuVariances(
            p.orientation_stddev_rad**2, p.gyro_stddev_rad_s**2, p.accel_stddev_m_s2**2
        )
        self.gen = SetpointGenerator(self.cfg, p.fade_s)
        self._lock = threading.Lock()
        self._profile_t0: float | None = None

        self.emulator: DueEmulator | None = None
        port = self._start_emulator() if p.emulate else p.port

        self.pub_js = self.create_publisher(
            JointState, contract.topic("bench_joint_states"), CONTROL_QOS
        )
        self.pub_imu = self.create_publisher(Imu, contract.topic("bench_imu"), CONTROL_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.topic("diagnostics"), 10)
        self.link = self._make_link(port, p.baud)
        topics = list(p.interlock_topics) if p.interlock else None
        self.guard = RigGuard(self, self.link, topics, p.interlock_timeout_s, p.interlock_grace_s)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_service(Trigger, "~/home", self._srv("HOME"))
        self.create_service(Trigger, "~/stop", self._srv("STOP"))
        self.create_service(Trigger, "~/start", self._srv("START"))
        self.create_timer(1.0 / p.setpoint_rate_hz, self._on_setpoint_timer)
        self.create_timer(p.diagnostics_period_s, self._on_diagnostics)
        self.link.start()

    def _read_startup_parameters(self) -> None:
        """The geometry and the profile from the parameters (sets ``geometry`` and ``cfg``);
        ValueError names what is wrong."""
        p = self.params
        self.geometry = profiles.BenchGeometry(hinge_radius_m=p.hinge_radius_m)
        self.cfg = self._profile_from(
            {name: getattr(p, name) for name in PROFILE_PARAMS},
            profiles.ProfileConfig(geometry=self.geometry),
        )

    def _start_emulator(self) -> str:
        """Start the in-process Due emulator (``emulate:=true``); returns its port."""
        from bench_driver.due_emulator import DueEmulator, KinematicBench

        self.emulator = emulator = DueEmulator(
            KinematicBench(self.geometry),
            homing_time_s=self.params.emulator_homing_s,
        ).start()
        port = emulator.port
        self.get_logger().info(f"emulate: using the in-process Due emulator at {port}")
        return port

    def _make_link(self, port: str, baud: int) -> BenchLink:
        """The Due link with the parameters' reconnect and telemetry settings (not started)."""
        p = self.params
        link = BenchLink(
            port,
            baud,
            profile=self.cfg,
            on_telemetry=self._on_telemetry,
            on_event=self._on_link_event,
            auto_home=p.auto_home,
            resume_after_reconnect=p.resume_after_reconnect,
            reconnect_period_s=p.reconnect_period_s,
            telemetry_timeout_s=p.telemetry_timeout_s,
        )
        link.want_running = p.auto_start
        return link

    # ------------------------------------------------------------------ guard
    @property
    def interlock(self) -> Interlock | None:
        """The ready topics' interlock (None: ``interlock:=false``)."""
        return self.guard.interlock

    @property
    def rig_stopped(self) -> bool:
        """``/rig/stop`` (or the Due's e-stop) holds the bench."""
        return self.guard.rig_stopped

    def interlock_reasons(self) -> list[str]:
        """What keeps the bench from moving (empty: free to move)."""
        return self.guard.reasons()

    def request_start(self) -> None:
        """What ``auto_start`` does: start as soon as the interlock allows it."""
        self.guard.request_start()

    def _on_link_event(self, message: str) -> None:
        # One call site per severity: rclpy refuses a call site whose severity changes.
        if message.startswith(("lost", "cannot", "protocol", "firmware stroke")):
            self.get_logger().warning(message)
        else:
            self.get_logger().info(message)

    # ------------------------------------------------------------------ parameters
    @staticmethod
    def _profile_from(
        values: dict[str, object], base: profiles.ProfileConfig
    ) -> profiles.ProfileConfig:
        changes: dict[str, object] = {}
        for pname, value in values.items():
            fname = PROFILE_PARAMS[pname]
            if fname == "mode":
                changes[fname] = str(value)
            elif fname == "seed":
                changes[fname] = int(value)  # type: ignore[call-overload]  # a parameter value: an int here
            else:
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise ValueError(f"{pname} must be a number, got {value!r}")
                changes[fname] = float(value)
        cfg = base.with_updates(**changes)  # validates through profiles.validate
        profiles.check_rig_reach(cfg)  # and the ramp must stay within the bench's stroke
        return cfg

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        changes = {}
        for p in params:  # read-only ones ROS refuses itself (node_params descriptors)
            if p.name in ("fade_s", "interlock_grace_s"):
                if np_.non_negative(p.value) is not None:
                    return SetParametersResult(
                        successful=False, reason=f"{p.name} must be a finite number >= 0"
                    )
                if p.name == "fade_s":
                    self.gen.fade_s = float(p.value)
                else:
                    self.guard.grace_s = float(p.value)
            if p.name in PROFILE_PARAMS:
                changes[p.name] = p.value
        if not changes:
            return SetParametersResult(successful=True)
        try:
            new = self._profile_from(changes, self.cfg)
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        with self._lock:
            self.cfg = new
            t = self._profile_time()
            self.gen.change(new, t if t is not None else 0.0)
        self.link.set_profile(new)
        self.get_logger().info(f"disturbance profile changed: {changes}")
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ setpoints
    def _profile_time(self) -> float | None:
        return None if self._profile_t0 is None else time.monotonic() - self._profile_t0

    def _on_setpoint_timer(self) -> None:
        link = self.link
        if not link.streaming:
            self._profile_t0 = None
            return
        with self._lock:
            if self._profile_t0 is None:
                tel = link.telemetry
                self._profile_t0 = time.monotonic()
                self.gen.restart(tel.position_m if tel else (0.0, 0.0, 0.0))
            strokes = self.gen.strokes(time.monotonic() - self._profile_t0)
        link.send_setpoint(strokes)

    # ------------------------------------------------------------------ telemetry
    def _on_telemetry(self, tel: Telemetry) -> None:
        """The link thread's telemetry: the e-stop relay first, then the bench topics."""
        self.guard.on_telemetry(tel)
        stamp = self.get_clock().now().to_msg()
        self.pub_js.publish(bench_messages.joint_state(tel, stamp))
        self.pub_imu.publish(bench_messages.bench_imu(tel, stamp, self.geometry, self._var))

    # ------------------------------------------------------------------ services
    def _srv(self, name: str):
        def handler(_req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
            why = self.interlock_reasons() if name != "STOP" else []
            if why:
                resp.success, resp.message = False, f"{name} refused: interlock: {'; '.join(why)}"
                return resp
            ok, reason = self.link.command(name)
            resp.success, resp.message = ok, f"{name}: {reason}"
            return resp

        return handler

    # ------------------------------------------------------------------ diagnostics
    def _on_diagnostics(self) -> None:
        why = self.interlock_reasons()
        extra = {
            "disturbance": self.cfg.mode,
            "interlock": "; ".join(why) or ("ready" if self.interlock else "off"),
            "rig_stop": self.rig_stopped,
            "estop_relayed": self.guard.estop_relayed,
        }
        status = bench_messages.link_status(self.link, extra, why)
        publish_diagnostics(self, self.pub_diag, [status])

    def destroy_node(self) -> None:
        """Stop the bench, close the link and the emulator."""
        self.link.close()
        if self.emulator is not None:
            self.emulator.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run bench_driver bench_node``."""
    rclpy.init(args=args)
    try:
        node = BenchNode()
    except ValueError as exc:
        rclpy.logging.get_logger("bench_node").fatal(str(exc))
        rclpy.try_shutdown()
        raise SystemExit(2) from None
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
