"""Node ``sim_node``: the PyBullet Doggo-on-bench simulation as a ROS 2 node.

The node wraps one :class:`doggo_sim.learning.env.DoggoBalanceEnv`, built and seeded exactly as
:func:`doggo_sim.experiments.runner.run_one` builds it, so a closed loop over DDS with the ``balance``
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
name) become the env action ``contract.targets_to_actions(targets)`` (``(targets - NOMINAL) /
ACTION_SCALE`` clipped to [-1, 1]); a missing or non-finite joint holds nominal (action 0) and
is counted, logged and reported.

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
``engine`` (read-only): the physics engine, ``pybullet`` (default) or ``mujoco``; an unknown
name stops the node at start (exit 2).  ``sim_params`` (read-only): an ``identify`` overlay file
(``doggo_sim.rig_data.sim_params``), the plant of ``evaluate --sim-params`` (trunk mass, motor
strength, feet, frictions, IMU mount, delay); the summary JSON and /diagnostics show its file
and values; a bad file stops the node at start in one line (exit 2).

The pieces, one job each: :mod:`~doggo_sim.node.parameters` (the parameters, their defaults and
checks), :mod:`~doggo_sim.node.scheduling` (start-up, lockstep / real-time periods, the run's
end), :mod:`~doggo_sim.node.stepping` (the env, episodes and the sim clock),
:mod:`~doggo_sim.node.commands` (commands into actions, lockstep matching),
:mod:`~doggo_sim.node.messages` (the sensor messages), :mod:`~doggo_sim.node.diagnostics`
(/diagnostics) and :mod:`~doggo_sim.node.summary` (counters and the summary JSON); this module
holds the ROS side: parameters declared, publishers, subscription, service, executor.
"""

from __future__ import annotations

import signal
import sys
import time
from dataclasses import replace

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger

from bench_driver.profiles import DisturbanceProfile, ProfileConfig
from doggo_policy import contract, ros_util
from doggo_policy import node_params as np_
from doggo_sim.learning.env import DoggoBalanceEnv
from doggo_sim.node.commands import CommandInbox
from doggo_sim.node.diagnostics import SimDiagnostics
from doggo_sim.node.messages import SensorMessages
from doggo_sim.node.parameters import SimNodeConfig, bench_change
from doggo_sim.node.scheduling import SimLoop, peers_ready
from doggo_sim.node.stepping import EpisodeStepper, build_env, node_overlay
from doggo_sim.node.summary import RunCounters, run_summary
from doggo_sim.rig_data.sim_params import overlay_record

NODE_NAME = "sim_node"

INTERFACE = np_.NodeInterface(
    name=NODE_NAME,
    parameters=SimNodeConfig,
    subscribes={contract.topic("joint_commands"): "sensor_msgs/msg/JointState"},
    publishes={
        contract.topic("clock"): "rosgraph_msgs/msg/Clock",
        contract.topic("joint_states"): "sensor_msgs/msg/JointState",
        contract.topic("imu"): "sensor_msgs/msg/Imu",
        contract.topic("bench_imu"): "sensor_msgs/msg/Imu",
        contract.topic("bench_joint_states"): "sensor_msgs/msg/JointState",
        contract.topic("diagnostics"): "diagnostic_msgs/msg/DiagnosticArray",
    },
    services={f"/{NODE_NAME}/reset": "std_srvs/srv/Trigger"},
)


class SimNode(Node):
    """The simulation node (see the module docstring); :meth:`run` is its main loop."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        #: The parameters now (replaced on a change); ValueError names a bad start value.
        self.cfg = np_.declare(self, SimNodeConfig)
        overlay = node_overlay(self.cfg)  # ValueError: a bad sim_params file
        self.overlay = None if overlay is None else overlay_record(self.cfg.sim_params, overlay)
        self.counters = RunCounters()
        self.stop_requested = False
        log = self.get_logger()
        self.stepper = EpisodeStepper(build_env(self.cfg, overlay), self.counters, self, log)
        self.stepper.set_duration(self.cfg.duration_s)
        self.messages = SensorMessages(self.stepper.dt)
        self.inbox = CommandInbox(self.counters, log)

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
        self.diagnostics = SimDiagnostics(NODE_NAME, self.diag_pub, log)
        self.cmd_sub = self.create_subscription(
            JointState, contract.topic("joint_commands"), self._on_command, qos
        )
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.add_on_set_parameters_callback(self._check_bench)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self._executor = ros_util.make_executor(self.cfg.executor, self.context)
        self._executor.add_node(self)
        self.loop = SimLoop(self, self.stepper, self.inbox, self.counters, self.diagnostics)
        self.stepper.reset(seed=self.cfg.seed, reason="start")
        self._log_start()

    @property
    def env(self) -> DoggoBalanceEnv:
        """The simulated robot on its bench."""
        return self.stepper.env

    def _log_start(self) -> None:
        cfg, prof = self.cfg, self.env.profile_cfg
        self.get_logger().info(
            f"{'lockstep' if cfg.lockstep else 'real-time'} sim at {1.0 / self.stepper.dt:g} Hz: "
            f"{prof.mode} delta={prof.delta_deg_s:g} deg/s eps={prof.epsilon_deg:g} deg "
            f"A={prof.amplitude_m:g} m, seed {cfg.seed}, obs_noise {self.env.obs_noise:g}, "
            f"action_noise {self.env.action_noise:g}, duration "
            f"{f'{cfg.duration_s:g} s' if self.stepper.duration_steps else 'unbounded'}"
        )

    # -- parameters -----------------------------------------------------------------------------
    def _check_bench(self, params: list[Parameter]) -> SetParametersResult:
        """Refuse a change whose bench parameters, together, make an impossible profile
        (each parameter's own check is node_params')."""
        try:
            bench_change(params, self.env.profile_cfg)
        except (TypeError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _on_parameters_set(self, params: list[Parameter]) -> None:
        """Apply a change that was accepted to the running sim."""
        self.cfg = np_.current(self, SimNodeConfig)
        profile = bench_change(params, self.env.profile_cfg)
        if profile is not None:
            self._apply_profile(profile)
        names = {p.name for p in params}
        if names & {"obs_noise", "action_noise"}:
            self.env.noise = replace(
                self.env.noise, obs_noise=self.cfg.obs_noise, action_noise=self.cfg.action_noise
            )
        if "duration_s" in names:
            self.stepper.set_duration(self.cfg.duration_s)
        fields = {f.name for f in np_.fields(SimNodeConfig)}
        changes = ", ".join(f"{p.name}={p.value}" for p in params if p.name in fields)
        if changes:
            self.get_logger().info(f"parameters changed: {changes}")
            self.counters.event(f"parameters changed: {changes}")

    def _apply_profile(self, cfg: ProfileConfig) -> None:
        """Swap the running world's profile; keeps the robot, the world time and the seed."""
        world = self.env.world
        seed = world.profile.cfg.seed
        self.env.profile_cfg = cfg  # the next reset draws a new seed for these settings
        world.profile = DisturbanceProfile(replace(cfg, seed=seed))

    # -- commands and services ------------------------------------------------------------------
    def _on_command(self, msg: JointState) -> None:
        self.inbox.receive(msg, time.monotonic(), self.cfg.lockstep)

    def _on_reset(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        try:
            self.stepper.reset(seed=None, reason="~/reset service")
        except Exception as exc:  # report, never crash the service
            response.success = False
            response.message = f"reset failed: {exc}"
            return response
        c = self.counters
        response.success = True
        response.message = (
            f"episode {c.episode} started at sim time {c.sim_ns * 1e-9:.3f} s ({c.resets} resets)"
        )
        return response

    # -- what the stepper and the loop call -----------------------------------------------------
    def episode_started(self) -> None:
        """A new episode holds nominal and starts the finite differences afresh; once running,
        its first observation goes out at once."""
        self.inbox.new_episode()
        self.messages.restart(self.env.world)
        if self.counters.started:
            self.publish_observation()

    def publish_observation(self) -> None:
        """Publish /clock and the four sensor topics of the current state, one stamp.

        Order: /clock, /imu/data, /joint_states (what the controller answers), then the bench:
        its messages go out while the controller computes (lockstep waits only for the answer
        to /joint_states).
        """
        assert self.stepper.obs is not None
        ns = self.counters.sim_ns
        sec, nanosec = divmod(ns, 1_000_000_000)
        world, m = self.env.world, self.messages
        obs = self.stepper.obs.astype(np.float64)
        self.clock_pub.publish(m.clock(sec, nanosec))
        self.imu_pub.publish(m.trunk_imu(world, obs, self.env.obs_noise, sec, nanosec))
        js = m.joint_states(obs, sec, nanosec)
        self.inbox.observation_sent(ns, time.monotonic())
        self.js_pub.publish(js)
        self.bench_imu_pub.publish(m.bench_imu(world, sec, nanosec))
        self.bench_js_pub.publish(m.bench_joint_states(world, sec, nanosec))

    def stats(self) -> dict[str, object]:
        """Counters and figures of the run so far (also the summary JSON)."""
        c = self.cfg
        return run_summary(self.counters, c.lockstep, self.env.profile_cfg, c.seed, self.overlay)

    def publish_diagnostics(self) -> None:
        """One /diagnostics status now."""
        world = self.env.world
        self.diagnostics.publish(
            self.stats(),
            self.counters,
            (world.tilt_robot(), world.tilt_bench()),
            {
                "real_time_factor": self.cfg.real_time_factor,
                "lockstep_timeout_s": self.cfg.lockstep_timeout_s,
            },
        )

    def maybe_diagnostics(self, now: float) -> None:
        """The periodic status and the throttled timeout warning, where due at wall time ``now``."""
        if self.diagnostics.due(now, self.cfg.diagnostics_period_s):
            self.publish_diagnostics()
        self.diagnostics.log_timeouts(
            now, self.counters.lockstep_timeouts, self.cfg.lockstep_timeout_s
        )

    def peers_ready(self) -> tuple[bool, str]:
        """Whether the controller and every known subscriber are matched; else what is missing."""
        return peers_ready(self, self.cmd_sub, self.publishers_all, self.cfg.wait_for_nodes)

    def flush(self, timeout_s: float) -> None:
        """Wait (at most ``timeout_s`` a publisher) for reliable data to be acknowledged."""
        for pub in self.publishers_all:
            try:
                pub.wait_for_all_acked(Duration(seconds=timeout_s))
            except Exception:  # publisher without matched readers or a backend quirk
                pass

    def spin_once(self, timeout_s: float) -> None:
        """Run the node's ready callbacks, waiting at most ``timeout_s``."""
        self._executor.spin_once(timeout_sec=timeout_s)

    def run(self) -> int:
        """Wait for the controller, then step until ``duration_s`` or a stop request."""
        return self.loop.run()

    def close(self) -> None:
        """Release the executor and the PyBullet client."""
        self._executor.shutdown()
        self.env.close()


def main(args: list[str] | None = None) -> int:
    """Entry point: exit 0 after ``duration_s`` or on SIGINT/SIGTERM, 2 on a bad parameter
    (its value refused by its check, or of the wrong type)."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = SimNode()
    except (ValueError, TypeError, ParameterException) as exc:  # a bad start value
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
