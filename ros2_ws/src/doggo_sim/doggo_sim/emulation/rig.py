"""``emulated_rig``: the real rig's three hardware nodes, unchanged, on emulated devices.

``ros2 run doggo_sim emulated_rig --duration-s 30 --delta-deg-s 100 --epsilon-deg 90``
(then ``balance`` with ``lockstep:=false`` and ``tilt_monitor`` as on the robot).

What runs, in four processes, as on the robot where every node is its own process:

* this process: a :class:`~doggo_sim.emulation.sim_devices.SimRig`, one
  :class:`~doggo_sim.physics.world.DoggoWorld` (the world itself, not ``DoggoBalanceEnv``: the
  hardware path has its own sensors, so there is no observation or action noise to switch
  off, and no env-side observation code is used) stepped in real time by one physics thread,
  one control period (``physics_substeps`` physics steps) per tick; and the
  :class:`~bench_driver.due_emulator.DueEmulator` on its pseudo-terminal, whose ``measure``
  callback is the simulated platform: the Due's firmware emulation plans the stepper motion,
  the world's platform follows those planned strokes, the Due reports the simulated
  platform's strokes and Gyro B;
* three device processes (:mod:`doggo_sim.emulation.device_node`): ``imu_node`` on an emulated
  MPU9250 register map whose motion is the simulated trunk (IMU frame = trunk frame, with a
  constant gyro bias and small noise that the node's start-up bias estimation must remove);
  ``odrive_node`` on an emulated object tree of four boards whose axis plants are the
  simulated motor joints, configured by a copy of the shipped ``odrive.yaml`` with mixed
  directions and non-zero zero offsets (:data:`~doggo_sim.emulation.sim_devices.
  RIG_AXIS_SETTINGS`), parsed by the node exactly as on the robot; ``bench_node`` on the
  Due's pty (``emulate:=false``).

The world's state crosses the process boundary through
:class:`~doggo_sim.emulation.shared_state.SharedRigState` (shared memory): each tick the physics
thread publishes one snapshot, so every device reports the same physical instant, and reads
the joint targets the ODrive plants wrote.  One process for everything (the first version)
shared one interpreter lock between physics, four board threads, the IMU timer and the pty
threads; on a 2-core machine the topics then fell to a third of their rates.  The device
processes spin their nodes with rclpy's EventsExecutor by default (``--device-executor``):
with the whole graph on two cores it left the IMU at its full 200 Hz (208 pairs/s against
194/s with the SingleThreadedExecutor) and cut the device processes' CPU by about a quarter.
The robot's own ``imu_node`` / ``odrive_node`` / ``bench_node`` mains spin with
``rclpy.spin``; only the emulation harness around the unchanged nodes differs.

Sequence: the robot settles on the level platform (0.5 s, before real time starts); the
device processes start; once the IMU node has finished its gyro-bias estimate (it needs the
robot still) and every ODrive board is found and healthy (armed, or idle until commands
come), the supervisor waits ``--hold-s`` and raises ``bench_start`` (the bench process then
does what the bench node's ``auto_start`` does at start-up; it starts false so the bench
cannot shake the robot during the IMU's bias estimate), and the bench node's interlock then
holds the bench until ``balance`` runs the policy (``--interlock``).  The Due homes, starts, and the node
fades the profile in over ``fade_s``.  After ``--duration-s`` seconds of streaming the
process raises ``stop``: the bench process sends STOP, the ODrive process idles every axis,
and the process exits 0.  It exits 1 if the devices did not come up within
``--startup-timeout-s`` (or a device process died), 3 if a board faulted.

Flags (the convention of :mod:`doggo_sim.cli`): ``--duration-s`` (omitted: until SIGINT /
SIGTERM), ``--delta-deg-s``, ``--epsilon-deg``, ``--amplitude-m``, ``--condition real10|real20``
(sets the three), ``--seed`` (IMU noise and the profile seed), ``--fade-s`` (bench node's
fade-in), ``--hold-s``, ``--stand`` (trunk fixed on a stand, legs free, bench off: a motor
check), ``--startup-timeout-s``, ``--watchdog-timeout-s`` (1.0 s instead of the robot's 0.25 s:
the emulated firmware shares the host's CPU, so a host stall on a loaded machine would trip it),
``--device-executor``, ``--interlock rig|devices|off`` (bench_node's interlock: ``rig``, the
default, waits for every board armed, the IMU's bias and ``balance`` running; ``devices``
leaves out ``balance``, for a run with the joints held), ``--engine pybullet|mujoco`` (the physics behind the devices; the stand
needs PyBullet), ``--sim-params FILE`` (an ``identify`` overlay: the world's trunk mass, motor
strength, feet and joint friction and the emulated IMU's mount; its ``latency_steps`` does not
apply, the rig's delay is its own device path's).  Exit codes: 0 done, 1 devices not ready, 3 an ODrive board faulted
during the run.  Arguments after ``--ros-args`` go to every node (remaps, log levels).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import rclpy

from bench_driver.due_emulator import DueEmulator
from bench_driver.profiles import DEFAULT_AMPLITUDE_M
from doggo_policy.orientation import from_rpy
from doggo_policy.ros_util import EXECUTORS
from doggo_sim import cli
from doggo_sim.emulation.device_node import DEVICES
from doggo_sim.emulation.shared_state import SharedRigState
from doggo_sim.emulation.sim_devices import SimRig, rig_config_yaml
from doggo_sim.experiments.conditions import NAMED_CONDITIONS
from doggo_sim.physics.engine import World
from doggo_sim.rig_data.sim_params import SimParams, apply_to_world

NODE_LOG = "emulated_rig"


DESCRIPTION = """\
An offline launcher, not a node: run like one (ros2 run doggo_sim emulated_rig), it takes
argparse flags, not ROS parameters. It starts the real rig's three hardware nodes (imu_node,
odrive_node, bench_node), unchanged, each in its own process on an emulated device whose
physics is PyBullet, and runs the bench for --duration-s seconds; then start balance
(lockstep:=false) and tilt_monitor as on the robot."""
EPILOG = """\
exit codes: 0 done, 1 devices not ready (or a device process died), 3 an ODrive board faulted.
Arguments after --ros-args go to every node (remaps, log levels)."""


def parse_args(argv: list[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog="emulated_rig",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    cli.add_duration(ap, None, "seconds of bench motion (default: until SIGINT / SIGTERM)")
    cli.add_condition(ap, named=tuple(NAMED_CONDITIONS))
    ap.add_argument(
        "--amplitude-m", type=float, default=DEFAULT_AMPLITUDE_M, help="bench stroke amplitude [m]"
    )
    cli.add_seed(ap)
    ap.add_argument("--fade-s", type=float, default=1.0, help="bench node's fade-in [s]")
    ap.add_argument(
        "--hold-s", type=float, default=0.5, help="wait between devices ready and bench start [s]"
    )
    ap.add_argument("--stand", action="store_true", help="trunk on a stand, bench off")
    ap.add_argument(
        "--startup-timeout-s", type=float, default=20.0, help="devices must be ready by then [s]"
    )
    ap.add_argument(
        "--watchdog-timeout-s",
        type=float,
        default=1.0,
        help="ODrive watchdog of the emulated boards [s] (the robot's file has 0.25 s)",
    )
    ap.add_argument(
        "--device-executor",
        choices=EXECUTORS,
        default="events",
        help="executor of the device processes' spin loops (events: rclpy's EventsExecutor)",
    )
    ap.add_argument(
        "--interlock",
        choices=("rig", "devices", "off"),
        default="rig",
        help="bench_node's interlock: rig (boards armed, IMU bias done, balance running), "
        "devices (without balance: a run with the joints held), off",
    )
    cli.add_engine(ap)
    cli.add_sim_params(ap, "the world's physics and the IMU mount (not its delay)")
    return _checked(ap, ap.parse_args(argv))


def _checked(ap: argparse.ArgumentParser, args: argparse.Namespace) -> argparse.Namespace:
    """The flags checked together (``ap.error``: one line, exit 2), the named condition's
    settings filled in and the ``--sim-params`` overlay loaded (``args.overlay``)."""
    from doggo_sim.physics.engine import check_engine
    from doggo_sim.rig_data.sim_params import load_overlay

    try:
        check_engine(args.engine)
        args.overlay = load_overlay(args.sim_params) if args.sim_params else None
    except ValueError as exc:
        ap.error(str(exc))
    if args.stand and args.engine != "pybullet":
        ap.error(f"--stand needs --engine pybullet, not {args.engine}")
    if args.condition:
        c = NAMED_CONDITIONS[args.condition]
        args.delta_deg_s, args.epsilon_deg, args.amplitude_m = (
            c.delta_deg_s,
            c.epsilon_deg,
            c.amplitude_m,
        )
    return args


def _world(engine: str, overlay: SimParams | None = None) -> World | None:
    """The world of ``--engine`` with the physics of ``--sim-params`` (None: SimRig's own
    default, the PyBullet world)."""
    if engine == "pybullet" and overlay is None:
        return None
    from doggo_sim.physics.engine import make_world
    from doggo_sim.physics.world import SimConfig

    world = make_world(SimConfig(engine=engine))
    if overlay is not None:
        apply_to_world(world, overlay)
    return world


def make_sim(args: argparse.Namespace, shared: SharedRigState | None = None) -> SimRig:
    """The physics of the flags: ``--engine``, ``--stand`` and ``--sim-params`` (``args.overlay``,
    loaded by :func:`parse_args`)."""
    overlay: SimParams | None = args.overlay
    mount = (0.0, 0.0, 0.0, 1.0)
    if overlay is not None:
        mount = from_rpy(overlay.imu_mount_roll_rad, overlay.imu_mount_pitch_rad, 0.0)
    world = _world(args.engine, overlay)
    return SimRig(world=world, stand=args.stand, shared=shared, imu_mount=mount)


class EmulatedRigProcess:
    """Builds and runs everything of the module docstring."""

    def __init__(self, args: argparse.Namespace, ros_args: list[str]) -> None:
        self.args = args
        self.log = rclpy.logging.get_logger(NODE_LOG)
        self._tmp = tempfile.TemporaryDirectory(prefix="emulated_rig_")
        cfg_path = Path(self._tmp.name) / "odrive_emulated_rig.yaml"
        cfg_path.write_text(rig_config_yaml(watchdog_timeout_s=args.watchdog_timeout_s))
        self.config_path = str(cfg_path)
        self.shared = SharedRigState.create()
        self.sim = make_sim(args, self.shared)
        if args.overlay is not None:
            self.log.info(
                f"sim params {args.sim_params}: {args.overlay.as_dict()} (delay: the rig's own)"
            )
        self.due = DueEmulator(self.sim.bench_measure, seed=args.seed).start()
        self.stop_event = threading.Event()
        common = ["--shm", self.shared.name, "--seed", str(args.seed)]
        common += ["--executor", args.device_executor, "--interlock", args.interlock]
        extra = {
            "imu": [],
            "odrive": ["--config", self.config_path],
            "bench": [
                "--port",
                self.due.port,
                "--delta-deg-s",
                str(args.delta_deg_s),
                "--epsilon-deg",
                str(args.epsilon_deg),
                "--amplitude-m",
                str(args.amplitude_m),
                "--fade-s",
                str(args.fade_s),
                "--hinge-radius-m",
                str(self.sim.geometry.hinge_radius_m),
            ],
        }
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
        self.sim.start()
        self.children: dict[str, subprocess.Popen] = {}
        for dev in DEVICES:
            cmd = [sys.executable, "-m", "doggo_sim.emulation.device_node", dev, *common]
            self.children[dev] = subprocess.Popen(cmd + extra[dev] + ros_args[1:], env=env)

    def _dead_children(self) -> list[str]:
        return [
            f"{d} (exit {p.returncode})" for d, p in self.children.items() if p.poll() is not None
        ]

    def devices_ready(self) -> bool:
        f = self.shared.flag
        return bool(f("imu_running")) and bool(f("odrive_ready")) and not f("odrive_fault")

    def run(self) -> int:
        a = self.args
        self.log.info(
            f"world at {1.0 / self.sim.dt:.0f} Hz x {self.sim.world.cfg.physics_substeps} "
            f"substeps; ODrive config {self.config_path}; Due at {self.due.port}; device "
            f"processes {', '.join(f'{d} {p.pid}' for d, p in self.children.items())}"
        )
        deadline = time.monotonic() + a.startup_timeout_s
        while not self.devices_ready():
            if self.stop_event.wait(0.02):
                return 0
            dead = self._dead_children()
            if dead or time.monotonic() > deadline:
                f = self.shared.flag
                self.log.error(
                    f"devices not ready: imu running {bool(f('imu_running'))}, odrive ready "
                    f"{bool(f('odrive_ready'))}, fault {bool(f('odrive_fault'))}; exited: {dead}"
                )
                return 1
        self.log.info("IMU running (gyro bias removed), every ODrive board found and healthy")
        if a.stand:
            return self._wait(a.duration_s)
        if self.stop_event.wait(a.hold_s):
            return 0
        self.shared.set_flag("bench_start")
        self.log.info(f"bench start requested (interlock {a.interlock}: bench_node waits for it)")
        while not self.shared.flag("bench_streaming"):
            if self.stop_event.wait(0.01):
                return 0
            if self._dead_children() or time.monotonic() > deadline + a.startup_timeout_s:
                self.log.error(
                    f"bench did not start (is balance running? interlock {a.interlock}); "
                    f"exited: {self._dead_children()}"
                )
                return 1
        self.log.info(
            f"bench streaming: sine delta {a.delta_deg_s:g} deg/s, epsilon {a.epsilon_deg:g} deg"
        )
        return self._wait(a.duration_s)

    def _wait(self, duration_s: float | None) -> int:
        t_end = time.monotonic() + duration_s if duration_s is not None else None
        while not self.stop_event.is_set():
            if t_end is not None and time.monotonic() >= t_end:
                break
            if self.shared.flag("odrive_fault"):
                self.log.error("ODrive fault during the run (see /diagnostics)")
                return 3
            dead = self._dead_children()
            if dead:
                self.log.error(f"device process exited during the run: {dead}")
                return 1
            self.stop_event.wait(0.05)
        return 0

    def close(self) -> None:
        self.stop_event.set()
        st = self.sim.stats
        elapsed = max(1e-9, time.monotonic() - st.started)
        self.log.info(
            f"physics: {st.steps} ticks in {elapsed:.1f} s ({st.steps * self.sim.dt / elapsed:.3f}"
            f" x real time), late {st.late_ticks}, resyncs {st.resyncs}, max lag "
            f"{st.max_lag_s * 1e3:.1f} ms (at {st.max_lag_at_s:.1f} s), mean step {1e3 * st.step_time_s / max(1, st.steps):.2f} ms"
        )
        # Devices first (bench STOP, ODrive axes idle), physics last: the plants keep reading
        # a live world until their nodes are gone.
        self.shared.set_flag("stop")
        for dev, proc in self.children.items():
            try:
                proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.log.warning(f"{dev} process did not stop: terminating")
                proc.terminate()
                try:
                    proc.wait(timeout=2.0)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        self.sim.stop()
        self.due.close()
        self.sim.world.close()
        self.shared.close()
        self._tmp.cleanup()


def main(argv: list[str] | None = None) -> int:
    """Console entry point ``emulated_rig``."""
    argv = list(sys.argv if argv is None else argv)
    ros_args = argv[:1]
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        ros_args, argv = argv[:1] + argv[i:], argv[:i]
    args = parse_args(argv[1:])
    rig: EmulatedRigProcess | None = None
    code = 1
    try:
        rig = EmulatedRigProcess(args, ros_args)
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, lambda *_: rig.stop_event.set())
        code = rig.run()
    finally:
        if rig is not None:
            rig.close()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
