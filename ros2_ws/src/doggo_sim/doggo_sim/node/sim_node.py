"""Node ``sim_node``: the PyBullet Doggo-on-bench simulation as a ROS 2 node.

The node wraps one :class:`doggo_sim.learning.env.DoggoBalanceEnv`, built and seeded exactly as
:func:`doggo_sim.experiments.evaluate.run_one` builds it, so a closed loop over DDS with the ``balance``
node reproduces ``evaluate --groups EG`` for the same policy and seed: the policy sees the
env's own (noisy) observations and the env adds its own action noise.

Every control period it publishes, all stamped with the same sim time:

* ``/clock`` (rosgraph_msgs/Clock): the node is the time source of a ``use_sim_time`` graph;
* ``/joint_states``: the observation's 8 positions [rad], velocities [rad/s] and link-side
  efforts [N·m] by contract joint name;
* ``/imu/data`` (frame ``contract.IMU_FRAME_ID``): orientation = the observation's quaternion
  (x, y, z, w, yaw removed, observation noise included); angular velocity = trunk angular
  velocity in the body frame [rad/s]; linear acceleration = specific force in the body frame
  [m/s^2] from the finite-differenced trunk velocity plus gravity (+9.81 on z at rest);
* ``/bench/imu`` (frame ``contract.BENCH_IMU_FRAME_ID``): the platform's orientation, body-frame
  angular velocity and specific force;
* ``/bench/joint_states``: the 3 bench actuators (``contract.BENCH_ACTUATOR_NAMES``), strokes
  [m] and finite-differenced velocities [m/s];
* ``/diagnostics`` (every ``diagnostics_period_s`` of wall time and at once on events).

Covariances (REP-145): the sim's rates and accelerations are exact, so their covariance is a
tiny diagonal (1e-9), not the all-zero "unknown"; the trunk orientation carries the
observation noise model (multiplicative ``obs_noise`` on the quaternion: variance
``(obs_noise * angle)^2`` on roll and pitch) and a huge yaw variance because yaw is removed.

Commands: ``/joint_commands`` (sensor_msgs/JointState, absolute position targets [rad] by
name) become the env action ``(targets - NOMINAL) / ACTION_SCALE`` clipped to [-1, 1]; a
missing or non-finite joint holds nominal (action 0) and is counted, logged and reported.

Stepping modes:

* ``lockstep`` (default): after publishing an observation stamped ``t``, the next period runs
  as soon as a /joint_commands with ``header.stamp == t`` arrives, or after
  ``lockstep_timeout_s`` of wall time; then the previous command is applied again and the
  timeout is counted, logged (WARN, throttled) and reported on /diagnostics.
* real time (``lockstep:=false``): periods follow the wall clock scaled by
  ``real_time_factor`` (0 = as fast as possible) and apply the latest command received.

Start-up waits (at most ``startup_timeout_s`` of wall time) until a /joint_commands publisher
is matched, every node publishing /joint_commands subscribes /joint_states and /imu/data,
every node named in ``wait_for_nodes`` subscribes one of the node's topics, and every subscriber the
graph shows on the node's topics is matched, so the controller sees the first period; then it
waits ``start_delay_s`` more (default 0), so that a recorder can match the controller's
/joint_commands publisher too (a match this node cannot observe).

Falls (env termination, trunk tilt >= 90 deg) and episode ends (``episode_seconds``, 0 =
none) are logged, reported and followed by an env reset (new episode; sim time keeps running
and jumps by the settle time).  ``~/reset`` (std_srvs/Trigger) does the same on request.

Bench parameters (``disturbance``, ``delta_deg_s``, ``epsilon_deg``, ``amplitude_m``,
``noise_m``) can be changed while running; they are validated with
:func:`bench_driver.profiles.validate` and applied to the running world without resetting the
robot.  The profile time is kept continuous: the new profile is evaluated at the world's
current profile time (for ``sine`` a change of delta or epsilon therefore changes the phase at
once and the platform moves to the new pose within the next period, limited by its motor
forces); the next env reset also uses the new settings.

``duration_s`` > 0 stops the node after that much sim time (control periods stepped) and
exits 0; SIGINT / SIGTERM stop it at any time (exit 0).  ``summary_json`` writes the run's
counters and the in-sim tilt means (ground-truth tilts, as ``evaluate`` computes them).
``executor`` (read-only): ``events`` (default, rclpy's C++ EventsExecutor) or ``single``.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import time
from collections import OrderedDict, deque
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger

from bench_driver.profiles import DEFAULT_AMPLITUDE_M, DisturbanceProfile, validate
from doggo_policy import contract, ros_util
from doggo_sim.experiments.evaluate import RunSpec
from doggo_sim.learning.env import DoggoBalanceEnv

NODE_NAME = "sim_node"
GRAVITY_M_S2 = 9.81
#: Parameters of the bench profile that may change while running.
BENCH_PARAMETERS = ("disturbance", "delta_deg_s", "epsilon_deg", "amplitude_m", "noise_m")
#: Covariance diagonal of exact simulated quantities (REP-145: known, not "unknown" zeros).
EXACT_VARIANCE = 1e-9
#: Yaw variance of the trunk orientation: yaw is removed from the observation.
YAW_VARIANCE = 1e6
#: Episode length used when ``episode_seconds`` is 0 (no truncation) [s].
NO_TRUNCATION_S = 1e7
LATENCY_WINDOW = 5000

_NOMINAL = contract.nominal_array()
_SCALE = np.array(contract.ACTION_SCALE_RAD)
_DEFAULTS = RunSpec(100.0, 90.0, "EG", 0, 30.0)


def disturbance_mode(value: object) -> str:
    """Parameter value -> profile mode; ``true`` / ``false`` (launch files) mean sine / off."""
    if isinstance(value, bool):
        return "sine" if value else "off"
    text = str(value).strip().lower()
    if text in ("true", "false"):
        return "sine" if text == "true" else "off"
    return text


def command_to_action(
    msg: JointState,
) -> tuple[np.ndarray, list[str]]:
    """JointState command -> env action in [-1, 1]^8 and the joints that had to hold nominal.

    Targets are matched by name; a contract joint missing from the message, without a
    position entry or with a non-finite target holds its nominal position (action 0).
    """
    index = {n: i for i, n in enumerate(msg.name)}
    targets = _NOMINAL.copy()
    bad: list[str] = []
    for j, name in enumerate(contract.JOINT_NAMES):
        i = index.get(name)
        if i is None or i >= len(msg.position) or not math.isfinite(msg.position[i]):
            bad.append(name)
            continue
        targets[j] = msg.position[i]
    return np.clip((targets - _NOMINAL) / _SCALE, -1.0, 1.0), bad


def _rotation(bullet, quat: tuple[float, ...]) -> np.ndarray:
    return np.array(bullet.getMatrixFromQuaternion(quat)).reshape(3, 3)


def _exact_covariance() -> list[float]:
    """3x3 row-major diagonal covariance of an exact simulated quantity."""
    v = EXACT_VARIANCE
    return [v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, v]


def _stamp(ns: int) -> TimeMsg:
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _stamp_ns(stamp: TimeMsg) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _percentiles(values: deque[float]) -> dict[str, float]:
    if not values:
        return {"p50": math.nan, "p99": math.nan, "max": math.nan}
    a = np.fromiter(values, dtype=float)
    return {
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
    }


class SimNode(Node):
    """The simulation node (see module docstring); :meth:`run` is its main loop."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        dyn = ParameterDescriptor(dynamic_typing=True)
        ro = ParameterDescriptor(dynamic_typing=True, read_only=True)
        d = _DEFAULTS
        self.declare_parameter("delta_deg_s", d.delta_deg_s, dyn)
        self.declare_parameter("epsilon_deg", d.epsilon_deg, dyn)
        self.declare_parameter("disturbance", d.disturbance, dyn)
        self.declare_parameter("amplitude_m", DEFAULT_AMPLITUDE_M, dyn)
        self.declare_parameter("noise_m", 0.0, dyn)
        self.declare_parameter("seed", d.seed, ro)
        self.declare_parameter("obs_noise", d.obs_noise, dyn)
        self.declare_parameter("action_noise", d.action_noise, dyn)
        self.declare_parameter("lockstep", True)
        self.declare_parameter("lockstep_timeout_s", 1.0, dyn)
        self.declare_parameter("real_time_factor", 1.0, dyn)
        self.declare_parameter("duration_s", 0.0, dyn)
        self.declare_parameter("episode_seconds", 0.0, ro)
        self.declare_parameter("startup_timeout_s", 10.0, dyn)
        self.declare_parameter("start_delay_s", 0.0, ro)
        self.declare_parameter(
            "wait_for_nodes", Parameter.Type.STRING_ARRAY, ParameterDescriptor(read_only=True)
        )
        self.declare_parameter("diagnostics_period_s", 1.0, dyn)
        self.declare_parameter("summary_json", "", ro)

        p = self.get_parameter
        self.seed = int(p("seed").value)
        episode_s = float(p("episode_seconds").value)
        if not (math.isfinite(episode_s) and episode_s >= 0.0):
            raise ValueError(f"episode_seconds must be >= 0, got {episode_s}")
        self.lockstep = bool(p("lockstep").value)
        self.lockstep_timeout_s = self._positive(
            "lockstep_timeout_s", p("lockstep_timeout_s").value
        )
        self.real_time_factor = self._non_negative("real_time_factor", p("real_time_factor").value)
        self.duration_s = self._non_negative("duration_s", p("duration_s").value)
        self.startup_timeout_s = self._non_negative(
            "startup_timeout_s", p("startup_timeout_s").value
        )
        self.start_delay_s = self._non_negative("start_delay_s", p("start_delay_s").value)
        self.diagnostics_period_s = self._positive(
            "diagnostics_period_s", p("diagnostics_period_s").value
        )
        try:
            self.wait_for_nodes = [str(n) for n in (p("wait_for_nodes").value or [])]
        except Exception:  # uninitialised string array
            self.wait_for_nodes = []
        self.summary_json = str(p("summary_json").value)

        # The env exactly as evaluate.run_one builds it for the EG group.
        self.env = DoggoBalanceEnv(
            delta_deg_s=float(p("delta_deg_s").value),
            epsilon_deg=float(p("epsilon_deg").value),
            disturbance=disturbance_mode(p("disturbance").value),
            amplitude_m=float(p("amplitude_m").value),
            noise_m=float(p("noise_m").value),
            ramp_rate_deg_s=d.ramp_rate_deg_s,
            episode_seconds=episode_s if episode_s > 0 else NO_TRUNCATION_S,
            obs_noise=self._non_negative("obs_noise", p("obs_noise").value),
            action_noise=self._non_negative("action_noise", p("action_noise").value),
            trunk_mass_kg=d.trunk_mass_kg,
            velocity_scale=d.velocity_scale,
            torque_scale=d.torque_scale,
        )
        self.dt = self.env.sim_cfg.control_dt
        self.period_ns = int(round(self.dt * 1e9))
        self.settle_ns = self.env.settle_steps * self.period_ns
        self.duration_steps = int(round(self.duration_s / self.dt)) if self.duration_s > 0 else 0

        # State of the loop.
        self.sim_ns = 0
        self.steps = 0  #: control periods stepped (all episodes)
        self.episode = 0
        self.episode_steps = 0
        self.obs: np.ndarray | None = None
        self.pending_ns: int | None = None  #: stamp of the observation awaiting its command
        self.pending_wall = 0.0
        self.matched_action: np.ndarray | None = None
        self.latest_action = np.zeros(contract.ACTION_SIZE)  #: last received command
        self.have_command = False
        self.published_at: OrderedDict[int, float] = OrderedDict()  # stamp ns -> wall time
        self.timed_out: OrderedDict[int, None] = OrderedDict()
        self._prev_trunk_vel = np.zeros(3)
        self._prev_platform_vel = np.zeros(3)
        self._prev_strokes = np.zeros(3)
        self._make_messages()
        self.stop_requested = False
        # Counters.
        self.lockstep_timeouts = 0
        self.late_commands = 0
        self.unmatched_commands = 0
        self.commands = 0
        self.bad_commands = 0
        self.last_bad = ""
        self.falls = 0
        self.resets = 0
        self.overruns = 0
        self.latencies_ms: deque[float] = deque(maxlen=LATENCY_WINDOW)
        self.sum_robot = 0.0
        self.sum_bench = 0.0
        self.wall_start = 0.0
        self.wall_end = 0.0
        self.started = False
        self._diag_due = 0.0
        self._diag_counts = (0, 0, 0)
        self._timeout_log_due = 0.0
        self._timeouts_logged = 0
        self._bad_log_due = 0.0
        self.events: deque[str] = deque(maxlen=5)

        qos = ros_util.CONTROL_QOS
        self.clock_pub = self.create_publisher(Clock, contract.topic("clock"), qos)
        self.js_pub = self.create_publisher(JointState, contract.topic("joint_states"), qos)
        self.imu_pub = self.create_publisher(Imu, contract.topic("imu"), qos)
        self.bench_imu_pub = self.create_publisher(Imu, contract.topic("bench_imu"), qos)
        self.bench_js_pub = self.create_publisher(
            JointState, contract.topic("bench_joint_states"), qos
        )
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.topic("diagnostics"), 10)
        self.publishers_all = [
            self.clock_pub,
            self.js_pub,
            self.imu_pub,
            self.bench_imu_pub,
            self.bench_js_pub,
            self.diag_pub,
        ]
        self.cmd_sub = self.create_subscription(
            JointState, contract.topic("joint_commands"), self._on_command, qos
        )
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.executor_ = ros_util.make_executor(
            ros_util.declare_executor_parameter(self), self.context
        )
        self.executor_.add_node(self)
        self._reset_env(seed=self.seed, reason="start")
        cfg = self.env.profile_cfg
        self.get_logger().info(
            f"{'lockstep' if self.lockstep else 'real-time'} sim at {1.0 / self.dt:g} Hz: "
            f"{cfg.mode} delta={cfg.delta_deg_s:g} deg/s eps={cfg.epsilon_deg:g} deg "
            f"A={cfg.amplitude_m:g} m, seed {self.seed}, obs_noise {self.env.obs_noise:g}, "
            f"action_noise {self.env.action_noise:g}, duration "
            f"{f'{self.duration_s:g} s' if self.duration_steps else 'unbounded'}"
        )

    # ---------------------------------------------------------------------------------------
    # Parameters
    # ---------------------------------------------------------------------------------------
    @staticmethod
    def _number(name: str, value: object) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{name} must be a number, got {value!r}")
        v = float(value)
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite, got {value!r}")
        return v

    def _positive(self, name: str, value: object) -> float:
        v = self._number(name, value)
        if v <= 0.0:
            raise ValueError(f"{name} must be > 0, got {v}")
        return v

    def _non_negative(self, name: str, value: object) -> float:
        v = self._number(name, value)
        if v < 0.0:
            raise ValueError(f"{name} must be >= 0, got {v}")
        return v

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate a parameter change as a whole, then apply it to the running sim."""
        bench: dict[str, object] = {}
        other: dict[str, object] = {}
        try:
            for prm in params:
                name, value = prm.name, prm.value
                if name in BENCH_PARAMETERS:
                    if name == "disturbance":
                        bench["mode"] = disturbance_mode(value)
                    else:
                        bench[name] = self._number(name, value)
                elif name in ("lockstep_timeout_s", "diagnostics_period_s"):
                    other[name] = self._positive(name, value)
                elif name in ("real_time_factor", "duration_s", "obs_noise", "action_noise"):
                    other[name] = self._non_negative(name, value)
                elif name == "lockstep":
                    if not isinstance(value, bool):
                        raise ValueError(f"lockstep must be a bool, got {value!r}")
                    other[name] = value
                elif name == "startup_timeout_s":
                    other[name] = self._non_negative(name, value)
            new_cfg = None
            if bench:
                new_cfg = replace(self.env.profile_cfg, **bench)  # type: ignore[arg-type]
                validate(new_cfg)
        except (TypeError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        if new_cfg is not None:
            self._apply_profile(new_cfg)
        for name, value in other.items():
            if name in ("obs_noise", "action_noise"):
                setattr(self.env, name, value)
            elif name == "duration_s":
                self.duration_s = float(value)  # type: ignore[arg-type]
                self.duration_steps = int(round(self.duration_s / self.dt)) if value else 0
            else:
                setattr(self, name, value)
        if bench or other:
            changes = ", ".join(f"{k}={v}" for k, v in {**bench, **other}.items())
            self.get_logger().info(f"parameters changed: {changes}")
            self._event(f"parameters changed: {changes}")
        return SetParametersResult(successful=True)

    def _apply_profile(self, cfg) -> None:
        """Swap the running world's profile; keeps the robot, the world time and the seed."""
        world = self.env.world
        seed = world.profile.cfg.seed
        self.env.profile_cfg = cfg  # the next reset draws a new seed for these settings
        world.profile = DisturbanceProfile(replace(cfg, seed=seed))

    # ---------------------------------------------------------------------------------------
    # Commands and services
    # ---------------------------------------------------------------------------------------
    def _on_command(self, msg: JointState) -> None:
        now = time.monotonic()
        action, bad = command_to_action(msg)
        self.commands += 1
        if bad:
            self.bad_commands += 1
            self.last_bad = "missing or non-finite: " + ", ".join(bad)
            if now >= self._bad_log_due:
                self.get_logger().warning(
                    f"/joint_commands {self.last_bad} -> held at nominal "
                    f"({self.bad_commands} bad commands so far)"
                )
                self._bad_log_due = now + 1.0
        self.latest_action = action
        self.have_command = True
        ns = _stamp_ns(msg.header.stamp)
        sent = self.published_at.get(ns)
        if sent is not None:
            self.latencies_ms.append((now - sent) * 1e3)
        if self.pending_ns is not None and ns == self.pending_ns:
            self.matched_action = action
        elif ns in self.timed_out:
            self.late_commands += 1
        elif self.lockstep:
            self.unmatched_commands += 1

    def _on_reset(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        try:
            self._reset_env(seed=None, reason="~/reset service")
        except Exception as exc:  # report, never crash the service
            response.success = False
            response.message = f"reset failed: {exc}"
            return response
        response.success = True
        response.message = (
            f"episode {self.episode} started at sim time {self.sim_ns * 1e-9:.3f} s "
            f"({self.resets} resets)"
        )
        return response

    # ---------------------------------------------------------------------------------------
    # Simulation
    # ---------------------------------------------------------------------------------------
    def _reset_env(self, seed: int | None, reason: str) -> None:
        """Start a new episode (settle included); publishes its first observation if running."""
        self.obs, _ = self.env.reset(seed=seed)
        if self.episode > 0:
            self.resets += 1
            self.sim_ns += self.settle_ns
            self.get_logger().info(
                f"reset ({reason}): episode {self.episode + 1} at sim time "
                f"{self.sim_ns * 1e-9:.3f} s"
            )
            self._event(f"reset: {reason}")
        self.episode += 1
        self.episode_steps = 0
        self.latest_action = np.zeros(contract.ACTION_SIZE)
        self.have_command = False
        self._prev_trunk_vel = np.asarray(self.env.world.trunk_velocity()[0], dtype=float)
        self._prev_platform_vel = np.asarray(self.env.world.platform_state()[2], dtype=float)
        self._prev_strokes = np.asarray(self.env.world.bench_strokes(), dtype=float)
        if self.started:
            self._publish_observation()

    def _advance(self, action: np.ndarray) -> None:
        """Step one control period, publish its observation; reset after a fall."""
        obs, _, terminated, truncated, info = self.env.step(action)
        self.obs = obs
        self.steps += 1
        self.episode_steps += 1
        self.sim_ns += self.period_ns
        self.sum_robot += info["tilt_robot_rad"]
        self.sum_bench += info["tilt_bench_rad"]
        self._publish_observation()
        if terminated:
            self.falls += 1
            msg = (
                f"FALL: trunk tilt {math.degrees(info['tilt_robot_rad']):.1f} deg at episode "
                f"time {info['time_s']:.2f} s (fall {self.falls}); resetting"
            )
            self.get_logger().error(msg)
            self._event(msg)
            self._publish_diagnostics()
        elif truncated:
            self.get_logger().info(f"episode {self.episode} ended after {info['time_s']:.2f} s")
        if (terminated or truncated) and not self._done():
            self._reset_env(seed=None, reason="fall" if terminated else "episode end")

    def _done(self) -> bool:
        return bool(self.duration_steps) and self.steps >= self.duration_steps

    # ---------------------------------------------------------------------------------------
    # Publishing
    # ---------------------------------------------------------------------------------------
    def _make_messages(self) -> None:
        """The five per-period messages, built once (rosidl constructors are slow): each
        period only their stamps and values change.  ``publish`` serialises synchronously,
        so reusing them after it returns is safe."""
        exact = _exact_covariance()
        self._clock_msg = Clock()
        self._imu_msg = Imu()
        self._imu_msg.header.frame_id = contract.IMU_FRAME_ID
        self._bench_imu_msg = Imu()
        self._bench_imu_msg.header.frame_id = contract.BENCH_IMU_FRAME_ID
        self._bench_imu_msg.orientation_covariance = exact
        for m in (self._imu_msg, self._bench_imu_msg):
            m.angular_velocity_covariance = exact
            m.linear_acceleration_covariance = exact
        self._js_msg = JointState()
        self._js_msg.name = list(contract.JOINT_NAMES)
        self._bench_js_msg = JointState()
        self._bench_js_msg.name = list(contract.BENCH_ACTUATOR_NAMES)

    def _publish_observation(self) -> None:
        """Publish /clock and the four sensor topics of the current state, one stamp.

        Order: /clock, /imu/data, /joint_states (what the controller answers), then the bench.
        """
        assert self.obs is not None
        sec, nanosec = divmod(self.sim_ns, 1_000_000_000)
        world = self.env.world
        obs = self.obs.astype(np.float64)

        clock = self._clock_msg.clock
        clock.sec, clock.nanosec = sec, nanosec
        self.clock_pub.publish(self._clock_msg)

        # Trunk IMU: the observation's quaternion, true rates and specific force.
        _, t_quat = world.trunk_pose()
        t_lin, t_ang = world.trunk_velocity()
        t_lin = np.asarray(t_lin, dtype=float)
        imu = self._imu_msg
        imu.header.stamp.sec, imu.header.stamp.nanosec = sec, nanosec
        qx, qy, qz, qw = (float(v) for v in obs[contract.OBS_QUATERNION])
        o = imu.orientation
        o.x, o.y, o.z, o.w = qx, qy, qz, qw
        self._fill_vectors(imu, _rotation(world.bullet, t_quat), t_ang, t_lin, self._prev_trunk_vel)
        roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
        pitch = math.asin(max(-1.0, min(1.0, 2.0 * (qw * qy - qz * qx))))
        sigma = self.env.obs_noise
        imu.orientation_covariance = [
            (sigma * roll) ** 2 + EXACT_VARIANCE,
            0.0,
            0.0,
            0.0,
            (sigma * pitch) ** 2 + EXACT_VARIANCE,
            0.0,
            0.0,
            0.0,
            YAW_VARIANCE,
        ]
        self._prev_trunk_vel = t_lin
        self.imu_pub.publish(imu)

        js = self._js_msg
        js.header.stamp.sec, js.header.stamp.nanosec = sec, nanosec
        js.position = obs[contract.OBS_POSITION].tolist()
        js.velocity = obs[contract.OBS_VELOCITY].tolist()
        js.effort = obs[contract.OBS_EFFORT].tolist()

        now = time.monotonic()
        self.pending_ns = self.sim_ns
        self.pending_wall = now
        self.matched_action = None
        self.published_at[self.sim_ns] = now
        while len(self.published_at) > 200:
            self.published_at.popitem(last=False)
        self.js_pub.publish(js)
        # The bench after the controller's inputs: its messages go out while the controller
        # computes (lockstep waits only for the answer to /joint_states).
        self._publish_bench(sec, nanosec)

    def _publish_bench(self, sec: int, nanosec: int) -> None:
        """/bench/imu and /bench/joint_states of the current state."""
        world = self.env.world
        _, p_quat, p_lin, p_ang = world.platform_state()
        p_lin = np.asarray(p_lin, dtype=float)
        bench = self._bench_imu_msg
        bench.header.stamp.sec, bench.header.stamp.nanosec = sec, nanosec
        q = bench.orientation
        q.x, q.y, q.z, q.w = (float(v) for v in p_quat)
        self._fill_vectors(
            bench, _rotation(world.bullet, p_quat), p_ang, p_lin, self._prev_platform_vel
        )
        self._prev_platform_vel = p_lin
        self.bench_imu_pub.publish(bench)

        strokes = np.asarray(world.bench_strokes(), dtype=float)
        bjs = self._bench_js_msg
        bjs.header.stamp.sec, bjs.header.stamp.nanosec = sec, nanosec
        bjs.position = strokes.tolist()
        bjs.velocity = ((strokes - self._prev_strokes) / self.dt).tolist()
        self._prev_strokes = strokes
        self.bench_js_pub.publish(bjs)

    def _fill_vectors(
        self,
        msg: Imu,
        rot: np.ndarray,
        ang_world: tuple[float, float, float],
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

    def _event(self, text: str) -> None:
        self.events.append(f"{self.sim_ns * 1e-9:.2f}s {text}")

    def stats(self) -> dict[str, Any]:
        """Counters and figures of the run so far (also the summary JSON)."""
        wall = (self.wall_end or time.monotonic()) - self.wall_start if self.started else 0.0
        n = max(1, self.steps)
        lat = _percentiles(self.latencies_ms)
        mean_b = self.sum_bench / n
        cfg = self.env.profile_cfg
        return {
            "mode": "lockstep" if self.lockstep else "real_time",
            "periods": self.steps,
            "sim_time_s": self.sim_ns * 1e-9,
            "wall_s": wall,
            "periods_per_s": self.steps / wall if wall > 0 else None,
            "episode": self.episode,
            "falls": self.falls,
            "resets": self.resets,
            "commands": self.commands,
            "lockstep_timeouts": self.lockstep_timeouts,
            "late_commands": self.late_commands,
            "unmatched_commands": self.unmatched_commands,
            "bad_commands": self.bad_commands,
            "overruns": self.overruns,
            "cmd_latency_p50_ms": lat["p50"],
            "cmd_latency_p99_ms": lat["p99"],
            "cmd_latency_max_ms": lat["max"],
            "latency_samples": len(self.latencies_ms),
            "mean_tilt_robot_deg": math.degrees(self.sum_robot / n),
            "mean_tilt_bench_deg": math.degrees(mean_b),
            "eta_pf_percent": 100.0 * (self.sum_bench - self.sum_robot) / self.sum_bench
            if self.sum_bench > 0
            else None,
            "disturbance": cfg.mode,
            "delta_deg_s": cfg.delta_deg_s,
            "epsilon_deg": cfg.epsilon_deg,
            "amplitude_m": cfg.amplitude_m,
            "noise_m": cfg.noise_m,
            "seed": self.seed,
        }

    def _publish_diagnostics(self) -> None:
        s = self.stats()
        counts = (self.lockstep_timeouts, self.bad_commands, self.falls)
        new_timeouts = counts[0] - self._diag_counts[0]
        new_bad = counts[1] - self._diag_counts[1]
        new_falls = counts[2] - self._diag_counts[2]
        self._diag_counts = counts
        problems = []
        if new_timeouts:
            problems.append(f"{new_timeouts} lockstep timeouts (no /joint_commands in time)")
        if new_bad:
            problems.append(f"{new_bad} bad commands ({self.last_bad})")
        if new_falls:
            problems.append(f"{new_falls} falls")
        if not self.started:
            level, message = ros_util.WARN, "waiting for the controller to connect"
        elif problems:
            level, message = ros_util.WARN, "; ".join(problems)
        else:
            level, message = ros_util.OK, f"running ({s['mode']})"
        values: dict[str, object] = {}
        for k, v in s.items():
            values[k] = f"{v:.4g}" if isinstance(v, float) else v
        values["tilt_robot_deg"] = f"{math.degrees(self.env.world.tilt_robot()):.3f}"
        values["tilt_bench_deg"] = f"{math.degrees(self.env.world.tilt_bench()):.3f}"
        values["real_time_factor"] = self.real_time_factor
        values["lockstep_timeout_s"] = self.lockstep_timeout_s
        values["recent_events"] = " | ".join(self.events)
        status = ros_util.diagnostic_status(f"{NODE_NAME}: simulation", level, message, values)
        msg = DiagnosticArray()
        msg.header.stamp = _stamp(self.sim_ns)
        msg.status = [status]
        self.diag_pub.publish(msg)

    def _maybe_diagnostics(self, now: float) -> None:
        if now >= self._diag_due:
            self._diag_due = now + self.diagnostics_period_s
            self._publish_diagnostics()
        if self.lockstep_timeouts > self._timeouts_logged and now >= self._timeout_log_due:
            new = self.lockstep_timeouts - self._timeouts_logged
            self.get_logger().warning(
                f"lockstep: {new} period(s) without a matching /joint_commands within "
                f"{self.lockstep_timeout_s:g} s; applied the previous command "
                f"({self.lockstep_timeouts} timeouts in total)"
            )
            self._timeouts_logged = self.lockstep_timeouts
            self._timeout_log_due = now + 1.0

    # ---------------------------------------------------------------------------------------
    # Main loop
    # ---------------------------------------------------------------------------------------
    def _peers_ready(self) -> tuple[bool, str]:
        """Whether the controller (and every known subscriber) is matched; else what is missing."""
        cmd = contract.topic("joint_commands")
        if self.cmd_sub.get_publisher_count() < 1:
            return False, f"no {cmd} publisher matched"
        controllers = {
            (i.node_namespace, i.node_name) for i in self.get_publishers_info_by_topic(cmd)
        }
        for topic in (contract.topic("joint_states"), contract.topic("imu")):
            subs = {
                (i.node_namespace, i.node_name) for i in self.get_subscriptions_info_by_topic(topic)
            }
            missing = controllers - subs
            if missing:
                return False, f"{sorted(missing)} not yet subscribed to {topic}"
        listeners = {
            i.node_name
            for pub in self.publishers_all
            for i in self.get_subscriptions_info_by_topic(pub.topic_name)
        }
        missing_nodes = [n for n in self.wait_for_nodes if n not in listeners]
        if missing_nodes:
            return False, f"nodes {missing_nodes} not yet subscribed to any sim topic"
        for pub in self.publishers_all:
            known = len(self.get_subscriptions_info_by_topic(pub.topic_name))
            if pub.get_subscription_count() < known:
                return False, f"{pub.topic_name}: {pub.get_subscription_count()}/{known} matched"
        return True, ""

    def wait_for_peers(self) -> bool:
        """Spin until :meth:`_peers_ready` (at most ``startup_timeout_s``); log the outcome."""
        t0 = time.monotonic()
        deadline = t0 + self.startup_timeout_s
        why = ""
        while not self.stop_requested and self.context.ok():
            ready, why = self._peers_ready()
            if ready:
                self.get_logger().info(
                    f"controller matched after {time.monotonic() - t0:.2f} s; starting"
                    + (f" in {self.start_delay_s:g} s" if self.start_delay_s > 0 else "")
                )
                # Third-party subscribers (a recorder) must also match the controller's own
                # publishers, which this node cannot observe: give discovery that time.
                t_start = time.monotonic() + self.start_delay_s
                while time.monotonic() < t_start and not self.stop_requested:
                    self.executor_.spin_once(timeout_sec=min(0.02, t_start - time.monotonic()))
                return True
            now = time.monotonic()
            if now >= deadline:
                break
            self._maybe_diagnostics(now)
            self.executor_.spin_once(timeout_sec=min(0.02, deadline - now))
        if not self.stop_requested:
            self.get_logger().warning(
                f"starting after {self.startup_timeout_s:g} s without a complete controller "
                f"connection ({why})"
            )
        return False

    def _lockstep_period(self) -> None:
        while self.matched_action is None and not self.stop_requested:
            now = time.monotonic()
            remaining = self.pending_wall + self.lockstep_timeout_s - now
            if remaining <= 0.0:
                break
            self._maybe_diagnostics(now)
            self.executor_.spin_once(timeout_sec=min(remaining, 0.1))
            if not self.lockstep:
                return
        if self.stop_requested:
            return
        if self.matched_action is not None:
            action = self.matched_action
        else:
            self.lockstep_timeouts += 1
            if self.pending_ns is not None:
                self.timed_out[self.pending_ns] = None
                while len(self.timed_out) > 200:
                    self.timed_out.popitem(last=False)
            if self.lockstep_timeouts == 1:
                self.get_logger().warning(
                    f"lockstep timeout: no /joint_commands stamped "
                    f"{(self.pending_ns or 0) * 1e-9:.3f} s within {self.lockstep_timeout_s:g} s "
                    "wall time; applying the previous command"
                )
                self._timeouts_logged = 1
                self._timeout_log_due = time.monotonic() + 1.0
                self._event("first lockstep timeout")
                self._publish_diagnostics()
            action = self.latest_action
        self._advance(action)

    def _real_time_period(self, next_wall: float) -> float:
        """One real-time period; returns the wall time of the next one."""
        now = time.monotonic()
        self.executor_.spin_once(timeout_sec=0.0)
        while now < next_wall and not self.stop_requested:
            self._maybe_diagnostics(now)
            self.executor_.spin_once(timeout_sec=min(next_wall - now, 0.1))
            now = time.monotonic()
            if self.lockstep:
                return now
        if self.stop_requested:
            return next_wall
        self._advance(self.latest_action)
        if self.real_time_factor <= 0.0:
            return time.monotonic()
        nxt = next_wall + self.dt / self.real_time_factor
        if time.monotonic() - nxt > 0.1:  # more than 100 ms behind: do not try to catch up
            self.overruns += 1
            nxt = time.monotonic()
        return nxt

    def run(self) -> int:
        """Wait for the controller, then step until ``duration_s`` or a stop request."""
        self.wait_for_peers()
        if self.stop_requested:
            return 0
        self.started = True
        self.wall_start = time.monotonic()
        self._publish_observation()
        self._publish_diagnostics()
        next_wall = time.monotonic()
        while not self.stop_requested and self.context.ok() and not self._done():
            if self.lockstep:
                self._lockstep_period()
                next_wall = time.monotonic()
            else:
                next_wall = self._real_time_period(next_wall)
            self._maybe_diagnostics(time.monotonic())
        self.wall_end = time.monotonic()
        self._finish()
        return 0

    def _finish(self) -> None:
        """Let the last command arrive, flush reliable data, report and write the summary."""
        if self.lockstep and self._done():
            end = time.monotonic() + min(self.lockstep_timeout_s, 1.0)
            while self.matched_action is None and time.monotonic() < end:
                self.executor_.spin_once(timeout_sec=0.02)
        self._publish_diagnostics()
        for pub in self.publishers_all:
            try:
                pub.wait_for_all_acked(Duration(seconds=1.0))
            except Exception:  # publisher without matched readers or a backend quirk
                pass
        s = self.stats()
        self.get_logger().info(
            f"summary: {s['periods']} periods ({s['sim_time_s']:.2f} s sim) in "
            f"{s['wall_s']:.2f} s wall = {s['periods_per_s'] or 0.0:.0f} periods/s; "
            f"timeouts {s['lockstep_timeouts']}, late {s['late_commands']}, bad commands "
            f"{s['bad_commands']}, falls {s['falls']}, resets {s['resets']}; mean tilt robot "
            f"{s['mean_tilt_robot_deg']:.3f} deg, bench {s['mean_tilt_bench_deg']:.3f} deg; "
            f"command latency p50 {s['cmd_latency_p50_ms']:.2f} ms, "
            f"p99 {s['cmd_latency_p99_ms']:.2f} ms"
        )
        if self.summary_json:
            path = Path(self.summary_json)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(s, indent=1) + "\n")

    def close(self) -> None:
        """Release the executor and the PyBullet client."""
        self.executor_.shutdown()
        self.env.close()


def main(args: list[str] | None = None) -> int:
    """Entry point: exit 0 after ``duration_s`` or on SIGINT/SIGTERM, 2 on a bad parameter."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = SimNode()
    except (ValueError, TypeError) as exc:
        print(f"{NODE_NAME}: cannot start: {exc}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2

    def _stop(_signum: int, _frame: object) -> None:
        node.stop_requested = True

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _stop)
    try:
        return node.run()
    finally:
        node.close()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
