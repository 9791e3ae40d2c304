"""``emulated_rig``: the real rig's three hardware nodes, unchanged, on emulated devices.

``ros2 run doggo_sim emulated_rig --duration-s 30 --delta-deg-s 100 --epsilon-deg 90``
(then ``balance`` with ``lockstep:=false`` and ``tilt_monitor`` as on the robot).

What runs, in this one process:

* a :class:`~doggo_sim.emulated_devices.SimRig`: one :class:`~doggo_sim.world.DoggoWorld`
  (the world itself, not ``DoggoBalanceEnv``: the hardware path has its own sensors, so there
  is no observation or action noise to switch off, and no env-side observation code is used)
  stepped in real time by one physics thread, one control period (``physics_substeps`` physics
  steps) per tick;
* ``imu_node`` (:class:`doggo_hw.imu_node.ImuNode`) with a bus factory returning an
  :class:`~doggo_hw.mpu9250_emulator.Mpu9250Emulator` whose motion is the simulated trunk
  (IMU frame = trunk frame), with a constant gyro bias and small noise so that the node's
  start-up bias estimation has something to remove;
* ``odrive_node`` (:func:`doggo_hw.odrive_node.create_node` with the finder of an
  :class:`~doggo_hw.odrive_emulator.EmulatedRig`) whose 8 axis plants are the simulated motor
  joints (:class:`~doggo_sim.emulated_devices.SimMotorPlant`), on a copy of the shipped
  ``odrive.yaml`` with mixed directions and non-zero zero offsets
  (:data:`~doggo_sim.emulated_devices.RIG_AXIS_SETTINGS`), passed as the node's ``config``
  parameter: the node parses it exactly as on the robot;
* ``bench_node`` (:class:`bench_driver.bench_node.BenchNode`, ``emulate:=false``) on the pty of
  a :class:`~bench_driver.due_emulator.DueEmulator` whose ``measure`` callback is the simulated
  platform.  The node streams its sine profile; the Due's firmware emulation plans the stepper
  motion; the world's platform follows those planned strokes; the Due reports the simulated
  platform's strokes and Gyro B.

Design: the physics thread is the only one that steps the world.  Emulators (called from the
ODrive bridge's board threads, the IMU node's timer, the Due emulator's firmware thread) write
commands into a buffer and read the latest immutable snapshot, both under one lock; at each
tick the physics thread copies the buffer once, steps, and publishes a new snapshot, so all
three devices always report the same physical instant.  The ROS nodes spin in one
``MultiThreadedExecutor`` in a background thread; the main thread supervises.

Sequence: the robot settles on the level platform (0.5 s, before real time starts); the nodes
start; once the IMU node has finished its gyro-bias estimate (it needs the robot still) and
every ODrive board is found and healthy (armed, or idle until commands come), the supervisor waits ``--hold-s`` and then sets the bench link's
``want_running`` (what the bench node's ``auto_start`` does at start-up; it is started false
here so the bench cannot shake the robot during the IMU's bias estimate).  The Due homes,
starts, and the node fades the profile in over ``fade_s``.  After ``--duration-s`` seconds of
streaming the process stops the bench (STOP), idles the ODrives and exits 0.  It exits 1 if
the devices did not come up within ``--startup-timeout-s``, 3 if a board faulted.

Flags: ``--duration-s`` (0 = until SIGINT / SIGTERM), ``--delta-deg-s``, ``--epsilon-deg``,
``--seed`` (IMU noise and the profile seed), ``--fade-s`` (bench node's fade-in),
``--hold-s``, ``--stand`` (trunk fixed on a stand, legs free, bench off: a motor check),
``--startup-timeout-s``, ``--watchdog-timeout-s`` (1.0 s instead of the robot's 0.25 s: the
emulated firmware shares the host's CPU, so a host stall on a loaded machine would trip it).
Exit codes: 0 done, 1 devices not ready, 3 an ODrive board faulted during the run.  Arguments after ``--ros-args`` go to rclpy (remaps, log levels).
"""

from __future__ import annotations

import argparse
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path

import rclpy
from rclpy.executors import MultiThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from bench_driver.bench_node import BenchNode
from bench_driver.due_emulator import DueEmulator
from doggo_hw.imu_node import ImuNode
from doggo_hw.mpu9250_emulator import Mpu9250Emulator, SensorErrors
from doggo_hw.odrive_bridge import BoardState
from doggo_hw.odrive_config import load_config
from doggo_hw.odrive_node import GIL_SWITCH_INTERVAL_S as ODRIVE_GIL_SWITCH_INTERVAL_S
from doggo_hw.odrive_node import create_node
from doggo_sim.emulated_devices import SimRig, odrive_rig, rig_config_yaml

NODE_LOG = "emulated_rig"
#: MPU9250 imperfections of the emulated chip (a constant gyro bias the node must remove).
IMU_ERRORS = dict(gyro_bias=(0.004, -0.006, 0.002), gyro_noise_std=0.001, accel_noise_std=0.01)


def parse_args(argv: list[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="emulated_rig", description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration-s", type=float, default=0.0, help="seconds of bench motion")
    ap.add_argument("--delta-deg-s", type=float, default=100.0)
    ap.add_argument("--epsilon-deg", type=float, default=90.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--fade-s", type=float, default=1.0)
    ap.add_argument("--hold-s", type=float, default=0.5)
    ap.add_argument("--stand", action="store_true", help="trunk on a stand, bench off")
    ap.add_argument("--startup-timeout-s", type=float, default=20.0)
    ap.add_argument(
        "--watchdog-timeout-s",
        type=float,
        default=1.0,
        help="ODrive watchdog of the emulated boards (the robot's file has 0.25 s)",
    )
    return ap.parse_args(argv)


#: Python thread switch interval of the rig process [s] (default 0.005), as odrive_node uses.
GIL_SWITCH_INTERVAL_S = ODRIVE_GIL_SWITCH_INTERVAL_S


class EmulatedRigProcess:
    """Builds and runs everything of the module docstring."""

    def __init__(self, args: argparse.Namespace, context) -> None:
        self.args = args
        self.log = rclpy.logging.get_logger(NODE_LOG)
        self._tmp = tempfile.TemporaryDirectory(prefix="emulated_rig_")
        cfg_path = Path(self._tmp.name) / "odrive_emulated_rig.yaml"
        cfg_path.write_text(rig_config_yaml(watchdog_timeout_s=args.watchdog_timeout_s))
        self.config_path = str(cfg_path)
        self.sim = SimRig(stand=args.stand)
        self.odrives = odrive_rig(self.sim, load_config(cfg_path))
        self.due = DueEmulator(self.sim.bench_measure, seed=args.seed).start()
        self.imu_chip = Mpu9250Emulator(
            self.sim.imu_motion,
            clock=time.monotonic,
            errors=SensorErrors(**IMU_ERRORS),  # type: ignore[arg-type]
            seed=args.seed,
        )
        self.imu = ImuNode(bus_factory=lambda _cfg: self.imu_chip, context=context)
        self.odrive = create_node(
            self.odrives.finder,
            context=context,
            parameter_overrides=[Parameter("config", value=self.config_path)],
        )
        self.bench = BenchNode(
            context=context,
            parameter_overrides=[
                Parameter("port", value=self.due.port),
                Parameter("auto_start", value=False),
                Parameter("delta_deg_s", value=float(args.delta_deg_s)),
                Parameter("epsilon_deg", value=float(args.epsilon_deg)),
                Parameter("seed", value=int(args.seed)),
                Parameter("fade_s", value=float(args.fade_s)),
                Parameter("hinge_radius_m", value=float(self.sim.geometry.hinge_radius_m)),
            ],
        )
        self.sim.start()  # after the nodes' set-up, which holds the GIL for a while
        self.executor = MultiThreadedExecutor(num_threads=4, context=context)
        for n in (self.imu, self.odrive, self.bench):
            self.executor.add_node(n)
        self._spin = threading.Thread(target=self._spin_executor, name="rig_executor", daemon=True)
        self.stop_event = threading.Event()

    def _spin_executor(self) -> None:
        try:
            self.executor.spin()
        except Exception as exc:  # context shut down under us
            if not self.stop_event.is_set():
                self.log.error(f"executor stopped: {exc!r}")

    def devices_ready(self) -> bool:
        boards_ok = all(
            st.connected and st.state in (BoardState.ACTIVE, BoardState.HOLD, BoardState.IDLE)
            for st in self.odrive.bridge.status()
        )
        return self.imu.state == "running" and boards_ok

    def run(self) -> int:
        a = self.args
        self._spin.start()
        self.log.info(
            f"world at {1.0 / self.sim.dt:.0f} Hz x {self.sim.world.cfg.physics_substeps} "
            f"substeps; ODrive config {self.config_path}; Due at {self.due.port}"
        )
        deadline = time.monotonic() + a.startup_timeout_s
        while not self.devices_ready():
            if self.stop_event.wait(0.02):
                return 0
            if time.monotonic() > deadline:
                states = [s.state.value for s in self.odrive.bridge.status()]
                self.log.error(f"devices not ready: imu {self.imu.state}, odrive {states}")
                return 1
        self.log.info("IMU running (gyro bias removed), every ODrive board found and healthy")
        if a.stand:
            return self._wait(a.duration_s)
        if self.stop_event.wait(a.hold_s):
            return 0
        self.bench.link.want_running = True  # deferred auto_start
        while not self.bench.link.streaming:
            if self.stop_event.wait(0.01):
                return 0
            if time.monotonic() > deadline + 10.0:
                self.log.error(f"bench did not start (link {self.bench.link.state})")
                return 1
        self.log.info(
            f"bench streaming: sine delta {a.delta_deg_s:g} deg/s, epsilon {a.epsilon_deg:g} deg"
        )
        return self._wait(a.duration_s)

    def _wait(self, duration_s: float) -> int:
        t_end = time.monotonic() + duration_s if duration_s > 0 else None
        while not self.stop_event.is_set():
            if t_end is not None and time.monotonic() >= t_end:
                break
            faulted = [s for s in self.odrive.bridge.status() if s.state == BoardState.FAULT]
            if faulted:
                self.log.error(
                    "ODrive fault during the run: "
                    + "; ".join(f"{s.serial}: {', '.join(s.errors)}" for s in faulted)
                )
                return 3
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
        self.bench.link.want_running = False
        self.executor.shutdown(timeout_sec=1.0)
        if self._spin.is_alive():
            self._spin.join(timeout=2.0)
        for n in (self.bench, self.odrive, self.imu):
            try:
                n.destroy_node()  # bench: STOP + close; odrive: idle every axis
            except Exception as exc:
                self.log.warning(f"{n.get_name()}: {exc!r}")
        self.sim.stop()
        self.due.close()
        self.sim.world.close()
        self._tmp.cleanup()


def main(argv: list[str] | None = None) -> int:
    """Console entry point ``emulated_rig``."""
    # Physics, four board threads, the Due's pty thread and the executor threads share one
    # GIL: with the default 5 ms switch interval a thread waiting for the GIL can stall a
    # whole control period, and the topics drop to a fraction of their rate.
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    argv = list(sys.argv if argv is None else argv)
    ros_args = argv[:1]
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        ros_args, argv = argv[:1] + argv[i:], argv[:i]
    args = parse_args(argv[1:])
    context = rclpy.Context()
    rclpy.init(args=ros_args, context=context, signal_handler_options=SignalHandlerOptions.NO)
    rig: EmulatedRigProcess | None = None
    code = 1
    try:
        rig = EmulatedRigProcess(args, context)
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, lambda *_: rig.stop_event.set())  # type: ignore[union-attr]
        code = rig.run()
    finally:
        if rig is not None:
            rig.close()
        rclpy.try_shutdown(context=context)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
