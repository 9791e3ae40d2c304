"""One device process of ``emulated_rig``: a hardware node, unchanged, on its emulated device.

``python -m doggo_sim.emulation.device_node {imu,odrive,bench} --shm NAME [options] [--ros-args ...]``
(started by ``emulated_rig``, not by users).  Each process is what runs on the robot, the
node of ``doggo_hw`` or ``bench_driver`` in its own interpreter, with the device below it
emulated at its lowest interface:

* ``imu``: :class:`doggo_hw.imu_node.ImuNode` on an :class:`~doggo_hw.mpu9250_emulator.
  Mpu9250Emulator` (SMBus register map) whose motion is the shared trunk state;
* ``odrive``: ``odrive_node`` on an :class:`~doggo_hw.odrive_emulator.EmulatedRig` (object
  tree of four boards) whose axis plants are :class:`~doggo_sim.emulation.sim_devices.
  SimMotorPlant` on the shared state (they write the joint targets back);
* ``bench``: :class:`bench_driver.bench_node.BenchNode` on the Due emulator's pseudo-terminal
  (``--port``), started when the physics process raises the ``bench_start`` flag, and then
  only once its interlock allows (``--interlock``: ``rig``, the robot's three ready topics;
  ``devices``, without ``/balance/running``, for a run without the policy; ``off``).

The process reports readiness through the shared status flags, ignores SIGINT (the physics
process orders the shutdown, so the bench stops and the ODrive axes go idle first) and exits,
destroying its node (bench: STOP; ODrive: every axis idle), when the ``stop`` flag is raised,
on SIGTERM, or when its parent process has gone.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from collections.abc import Callable

import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from bench_driver.profiles import DEFAULT_AMPLITUDE_M
from doggo_policy import contract
from doggo_policy.ros_util import EXECUTORS, make_executor
from doggo_sim.emulation.shared_state import SharedRigState

#: MPU9250 imperfections of the emulated chip (a constant gyro bias the node must remove).
IMU_ERRORS = dict(gyro_bias=(0.004, -0.006, 0.002), gyro_noise_std=0.001, accel_noise_std=0.01)
DEVICES = ("imu", "odrive", "bench")
#: ``--interlock``: the bench node's ready topics (None: interlock off).
INTERLOCKS: dict[str, list[str] | None] = {
    "rig": [contract.ODRIVE_READY_TOPIC, contract.IMU_READY_TOPIC, contract.RUNNING_TOPIC],
    "devices": [contract.ODRIVE_READY_TOPIC, contract.IMU_READY_TOPIC],
    "off": None,
}


def parse_args(argv: list[str]) -> argparse.Namespace:
    """The device process's command line (without ``--ros-args``)."""
    ap = argparse.ArgumentParser(prog="emulated_rig_device")
    ap.add_argument("device", choices=DEVICES)
    ap.add_argument("--shm", required=True, help="SharedRigState segment name")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--config", default="", help="odrive: the ODrive YAML")
    ap.add_argument("--port", default="", help="bench: the Due's serial port")
    ap.add_argument("--delta-deg-s", type=float, default=100.0)
    ap.add_argument("--epsilon-deg", type=float, default=90.0)
    ap.add_argument("--amplitude-m", type=float, default=DEFAULT_AMPLITUDE_M)
    ap.add_argument("--fade-s", type=float, default=1.0)
    ap.add_argument("--hinge-radius-m", type=float, default=0.0)
    ap.add_argument("--executor", choices=EXECUTORS, default="single")
    ap.add_argument("--interlock", choices=tuple(INTERLOCKS), default="rig")
    return ap.parse_args(argv)


#: A device's node and the ``status()`` callable that updates its shared flags.
_NodeAndStatus = tuple[Node, Callable[[], None]]


def _make_node(
    args: argparse.Namespace, shared: SharedRigState, context: rclpy.Context
) -> _NodeAndStatus:
    """The device's node and a ``status()`` callable that updates the shared flags."""
    makers = {"imu": _imu_node, "odrive": _odrive_node, "bench": _bench_node}
    return makers[args.device](args, shared, context)


def _imu_node(
    args: argparse.Namespace, shared: SharedRigState, context: rclpy.Context
) -> _NodeAndStatus:
    """``imu_node`` on an MPU9250 emulator whose motion is the shared trunk state."""
    from doggo_hw.imu_node import ImuNode
    from doggo_hw.mpu9250_emulator import Mpu9250Emulator, SensorErrors

    chip = Mpu9250Emulator(
        shared.imu_motion,
        clock=time.monotonic,
        errors=SensorErrors(**IMU_ERRORS),  # type: ignore[arg-type]  # IMU_ERRORS: SensorErrors fields
        seed=args.seed,
    )
    imu = ImuNode(  # the bias estimate starts once the boards hold the robot
        bus_factory=lambda _cfg: chip,
        context=context,
        parameter_overrides=[Parameter("bias_after", value=contract.ODRIVE_READY_TOPIC)],
    )

    def status() -> None:
        shared.set_flag("imu_running", float(imu.state == "running"))

    return imu, status


def _odrive_node(
    args: argparse.Namespace, shared: SharedRigState, context: rclpy.Context
) -> _NodeAndStatus:
    """``odrive_node`` on four emulated boards whose axis plants run on the shared state."""
    from doggo_hw.odrive_bridge import BoardState
    from doggo_hw.odrive_config import load_config
    from doggo_hw.odrive_node import GIL_SWITCH_INTERVAL_S, create_node
    from doggo_sim.emulation.sim_devices import odrive_rig

    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)  # as odrive_node's own main does
    # The bench run follows the stand check (docs/rig.md, step 6), so the
    # encoders were offset-calibrated earlier in this power cycle: a calibration here
    # would turn the legs under the robot standing on the platform, during imu_node's
    # gyro-bias estimate (which refuses a moving robot).
    config = load_config(args.config)
    boards = odrive_rig(shared, config, encoder_ready=True)  # type: ignore[arg-type]  # SharedRigState stands in for a SimRig
    odrive = create_node(
        boards.finder,
        context=context,
        parameter_overrides=[Parameter("config", value=args.config)],
    )
    # DAMPED is what IDLE was before the damped safe state: armed, waiting for commands.
    healthy = (BoardState.ACTIVE, BoardState.HOLD, BoardState.IDLE, BoardState.DAMPED)

    def odrive_status() -> None:
        st = odrive.bridge.status()
        shared.set_flag("odrive_ready", float(all(s.connected and s.state in healthy for s in st)))
        shared.set_flag("odrive_fault", float(any(s.state == BoardState.FAULT for s in st)))

    return odrive, odrive_status


def _bench_node(
    args: argparse.Namespace, shared: SharedRigState, context: rclpy.Context
) -> _NodeAndStatus:
    """``bench_node`` on the Due emulator's port, started when ``bench_start`` is raised."""
    from bench_driver.bench_node import BenchNode

    overrides = [
        Parameter("port", value=args.port),
        Parameter("auto_start", value=False),
        Parameter("delta_deg_s", value=float(args.delta_deg_s)),
        Parameter("epsilon_deg", value=float(args.epsilon_deg)),
        Parameter("amplitude_m", value=float(args.amplitude_m)),
        Parameter("seed", value=int(args.seed)),
        Parameter("fade_s", value=float(args.fade_s)),
    ]
    if args.hinge_radius_m > 0:
        overrides.append(Parameter("hinge_radius_m", value=float(args.hinge_radius_m)))
    topics = INTERLOCKS[args.interlock]
    overrides.append(Parameter("interlock", value=topics is not None))
    if topics is not None:
        overrides.append(Parameter("interlock_topics", value=topics))
    bench = BenchNode(context=context, parameter_overrides=overrides)
    requested: list[bool] = []

    def bench_status() -> None:
        if shared.flag("bench_start") and not requested:
            bench.request_start()  # what auto_start does, deferred; the interlock still rules
            requested.append(True)
        shared.set_flag("bench_streaming", float(bench.link.streaming))

    return bench, bench_status


def run(argv: list[str]) -> int:
    """Run one device process until the stop flag, SIGTERM or the parent's exit."""
    ros_args = argv[:1]
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        ros_args, argv = argv[:1] + argv[i:], argv[:i]
    args = parse_args(argv[1:])
    parent = os.getppid()
    terminated: list[int] = []
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, lambda s, _f: terminated.append(s))
    shared = SharedRigState(args.shm)
    context = rclpy.Context()
    rclpy.init(args=ros_args, context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node, status = _make_node(args, shared, context)
        executor = make_executor(args.executor, context)
        executor.add_node(node)
        next_status = 0.0
        while not terminated and not shared.flag("stop") and os.getppid() == parent:
            executor.spin_once(timeout_sec=0.01)
            now = time.monotonic()
            if now >= next_status:
                status()
                next_status = now + 0.02
        executor.remove_node(node)
        return 0
    finally:
        if node is not None:
            node.destroy_node()  # bench: STOP and close; odrive: every axis idle
        rclpy.try_shutdown(context=context)
        shared.close()


if __name__ == "__main__":
    raise SystemExit(run(sys.argv))
