"""Device emulators backed by the PyBullet world: the physics half of the emulated rig.

No rclpy here.  :class:`SimRig` owns a :class:`~doggo_sim.physics.world.DoggoWorld` and steps it in
real time, one control period (``world.cfg.control_dt``, i.e. ``physics_substeps`` physics
steps) per tick, in one thread.  The device emulators of ``doggo_hw`` and ``bench_driver``
(unchanged) are connected to it through their own injection points:

* MPU9250 (:class:`doggo_hw.mpu9250_emulator.Mpu9250Emulator`): its ``motion`` callable is
  :meth:`SimRig.imu_motion`: trunk orientation in the world, trunk angular velocity in the
  trunk frame, trunk linear acceleration in the world (the emulator adds gravity as
  ``R^T (a - g)``, so the chip reads +9.81 on z at rest).  IMU frame = trunk frame, or the
  trunk frame turned by ``imu_mount`` (an ``identify`` overlay's mount error, applied as the
  env's observation applies it: ``q_imu = q_trunk * q_mount``).
* ODrive boards (:class:`doggo_hw.odrive_emulator.EmulatedRig`): each axis's plant is a
  :class:`SimMotorPlant` (see there for the motor model and its sign conventions).
* Arduino Due (:class:`bench_driver.due_emulator.DueEmulator`): its ``measure`` callback is
  :meth:`SimRig.bench_measure`; it hands the firmware's planned stepper motion to the world
  (the platform follows those strokes, not a profile of its own) and returns what the Due
  measures from the simulated platform: strokes, stroke rates, Gyro B specific force and rate
  in the platform frame.

Consistency: commands (joint targets, bench strokes) go into a buffer under a lock; at each
tick the physics thread takes one copy of the buffer, steps, and publishes one immutable
:class:`Snapshot` of every quantity at the end of that period.  Every emulator reads the
latest snapshot, so the three devices always report the same physical instant, and the world
only advances on the physics thread.  Emulators never step physics themselves.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import yaml

from bench_driver.due_emulator import BenchSample
from bench_driver.profiles import BenchGeometry, strokes_for_pose
from doggo_policy import contract
from doggo_policy.orientation import multiply
from doggo_sim.emulation.shared_state import Snapshot
from doggo_sim.physics.bullet import pb
from doggo_sim.physics.engine import World
from doggo_sim.physics.frames import rotation_matrix
from doggo_sim.physics.world import DoggoWorld, SimConfig

#: Per-joint (direction, zero_offset_turns) of the rig's ODrive configuration: mixed signs and
#: non-zero offsets everywhere, so that any sign, offset or gear error shows in the dry run.
_RIG_SIGNS = (-1, 1, 1, -1, -1, 1, 1, -1)
_RIG_OFFSETS = (0.37, -1.25, 2.5, 0.8, -0.6, 0.15, -3.1, 1.7)
RIG_AXIS_SETTINGS: dict[str, tuple[int, float]] = {
    name: (sign, offset)
    for name, sign, offset in zip(contract.JOINT_NAMES, _RIG_SIGNS, _RIG_OFFSETS, strict=True)
}


def rig_config_yaml(
    base_path: str | Path | None = None,
    settings: dict[str, tuple[int, float]] | None = None,
    watchdog_timeout_s: float | None = None,
) -> str:
    """The shipped ``odrive.yaml`` with every joint's direction / zero offset replaced.

    Everything else (serials, axes, timeouts, limits) is kept, so the node runs on the same
    file format and values as on the robot, except ``watchdog_timeout_s`` when given: the
    emulated firmware shares the host's CPU, so a host stall on a loaded machine also stalls
    the "firmware" and trips the 0.25 s watchdog, which real boards would not do for a
    stall of the emulator itself.
    """
    from doggo_hw.odrive_config import default_config_path

    path = Path(base_path) if base_path else default_config_path()
    data = yaml.safe_load(path.read_text())
    settings = RIG_AXIS_SETTINGS if settings is None else settings
    if watchdog_timeout_s is not None:
        data["odrive"]["watchdog_timeout_s"] = float(watchdog_timeout_s)
    for joint, (direction, offset) in settings.items():
        data["odrive"]["joints"][joint]["direction"] = int(direction)
        data["odrive"]["joints"][joint]["zero_offset_turns"] = float(offset)
    return (
        "# Emulated rig: doggo_hw/config/odrive.yaml with non-trivial directions and offsets\n"
        + yaml.safe_dump(data, sort_keys=False)
    )


class ExternalStrokes:
    """A stand-in for ``DisturbanceProfile`` whose strokes are set from outside.

    The world asks ``strokes(t)`` once per period for the end of that period; this returns
    the Due's planned stroke extrapolated to that instant (set by :class:`SimRig`).
    """

    @dataclass(frozen=True)
    class _Cfg:
        mode: str = "external"

    def __init__(self) -> None:
        self.cfg = self._Cfg()
        self.value: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def strokes(self, _t: float) -> tuple[float, float, float]:
        return self.value


@dataclass
class RigStats:
    steps: int = 0
    late_ticks: int = 0  #: ticks that started more than one period late
    resyncs: int = 0  #: times the loop gave up catching up (more than 5 periods behind)
    max_lag_s: float = 0.0
    max_lag_at_s: float = 0.0  #: seconds after the start of real time when it happened
    step_time_s: float = 0.0  #: total time spent in world.step
    started: float = field(default_factory=time.monotonic)


class SimRig:
    """The world stepped in real time plus the device hooks (see the module docstring).

    ``stand``: the trunk is fixed ``stand_height_m`` above its standing height (the robot on a
    stand, legs free: a lab's first motor test).
    """

    def __init__(
        self,
        world: DoggoWorld | World | None = None,
        *,
        stand: bool = False,
        stand_height_m: float = 0.15,
        settle_s: float = 0.5,
        shared: Any = None,
        imu_mount: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0),
    ) -> None:
        self.world = world or DoggoWorld(SimConfig())
        #: The IMU's mount rotation in the trunk frame (x, y, z, w).
        self.imu_mount = imu_mount
        #: Optional :class:`~doggo_sim.emulation.shared_state.SharedRigState`: joint targets come
        #: from it and every snapshot goes to it (device processes of ``emulated_rig``).
        self.shared = shared
        self.dt = self.world.cfg.control_dt
        self.geometry: BenchGeometry = self.world.cfg.bench_geometry
        self.lock = threading.Lock()
        self.stats = RigStats()
        self._ext = ExternalStrokes()
        self._targets = list(contract.NOMINAL_POSITIONS)
        self._bench_cmd: tuple[tuple[float, ...], tuple[float, ...], float] = (
            (0.0, 0.0, 0.0),
            (0.0, 0.0, 0.0),
            time.monotonic(),
        )
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        w = self.world
        w.reset(profile=self._ext)  # type: ignore[arg-type]  # duck-typed profile
        if stand:
            if w.cfg.engine != "pybullet":
                raise ValueError(f"the stand needs the pybullet engine, not {w.cfg.engine}")
            bw = cast(DoggoWorld, w)  # the pybullet engine (checked above)
            p = bw.bullet
            pos, orn = p.getBasePositionAndOrientation(bw.robot)
            lifted = (pos[0], pos[1], pos[2] + stand_height_m)
            p.resetBasePositionAndOrientation(bw.robot, lifted, orn)
            p.createConstraint(bw.robot, -1, -1, -1, pb.JOINT_FIXED, (0, 0, 0), (0, 0, 0), lifted)
        for _ in range(int(round(settle_s / self.dt))):
            w.step(np.array(self._targets))
        self._prev_trunk_v = np.asarray(w.trunk_velocity()[0])
        self._prev_platform_v = np.asarray(w.platform_state()[2])
        self._prev_strokes = np.asarray(self._measured_strokes())
        self._snap = self._make_snapshot(first=True)
        if self.shared is not None:
            self.shared.publish(self._snap)

    # ------------------------------------------------------------------ commands
    def set_joint_target(self, index: int, joint_rad: float) -> None:
        """Position target [rad] of one contract joint for the next ticks."""
        with self.lock:
            self._targets[index] = float(joint_rad)

    def joint_targets(self) -> list[float]:
        with self.lock:
            return list(self._targets)

    def set_bench_command(self, pos: Any, vel: Any, stamp: float | None = None) -> None:
        """Planned stepper strokes [m] and rates [m/s] at ``stamp`` (time.monotonic())."""
        cmd = (tuple(float(v) for v in pos), tuple(float(v) for v in vel))
        with self.lock:
            self._bench_cmd = (*cmd, time.monotonic() if stamp is None else stamp)

    # ------------------------------------------------------------------ state
    def snapshot(self) -> Snapshot:
        with self.lock:
            return self._snap

    def _measured_strokes(self) -> tuple[float, float, float]:
        w = self.world
        z, pitch, roll = w.bench_joint_positions()  # type: ignore[attr-defined]  # DoggoWorld only
        return strokes_for_pose(z, roll, pitch, self.geometry)

    def _make_snapshot(self, first: bool = False) -> Snapshot:
        w = self.world
        p = getattr(w, "bullet", None)  # None: a world on another engine
        q, dq, tau = w.joint_states()
        _pos, quat = w.trunk_pose()
        if self.imu_mount != (0.0, 0.0, 0.0, 1.0):  # the IMU's frame, turned on its mount
            quat = multiply(quat, self.imu_mount)
        v_world, omega = w.trunk_velocity()
        rot = rotation_matrix(quat, p)
        v = np.asarray(v_world)
        acc = np.zeros(3) if first else (v - self._prev_trunk_v) / self.dt
        self._prev_trunk_v = v
        _ppos, porn, pv_world, pw = w.platform_state()
        prot = rotation_matrix(porn, p)
        pv = np.asarray(pv_world)
        pacc = np.zeros(3) if first else (pv - self._prev_platform_v) / self.dt
        self._prev_platform_v = pv
        strokes = np.asarray(self._measured_strokes())
        rates = np.zeros(3) if first else (strokes - self._prev_strokes) / self.dt
        self._prev_strokes = strokes
        f_platform = prot.T @ (pacc - np.array([0.0, 0.0, -9.81]))
        return Snapshot(
            step=self.stats.steps,
            sim_time_s=w.t,
            wall_time_s=time.monotonic(),
            q=tuple(q.tolist()),
            dq=tuple(dq.tolist()),
            tau=tuple(tau.tolist()),
            trunk_quat=tuple(quat),  # type: ignore[arg-type]  # a quaternion: four values
            trunk_omega_body=tuple((rot.T @ np.asarray(omega)).tolist()),
            trunk_accel_world=tuple(acc.tolist()),  # type: ignore[arg-type]  # three axes
            strokes=tuple(strokes.tolist()),
            stroke_rates=tuple(rates.tolist()),  # type: ignore[arg-type]  # three steppers
            platform_specific_force=tuple(f_platform.tolist()),
            platform_gyro=tuple((prot.T @ np.asarray(pw)).tolist()),
        )

    # ------------------------------------------------------------------ stepping
    def tick(self) -> Snapshot:
        """One control period: copy the commands, step the world, publish the snapshot."""
        now = time.monotonic()
        with self.lock:
            if self.shared is not None:
                self._targets = self.shared.joint_targets()
            targets = np.array(self._targets)
            pos, vel, stamp = self._bench_cmd
        # Strokes for the end of this period, from the Due's latest planned motion.
        ahead = min(max(now + self.dt - stamp, 0.0), 3.0 * self.dt)
        self._ext.value = tuple(p + v * ahead for p, v in zip(pos, vel, strict=True))  # type: ignore[assignment]  # three steppers
        t0 = time.perf_counter()
        self.world.step(targets)
        self.stats.step_time_s += time.perf_counter() - t0
        self.stats.steps += 1
        snap = self._make_snapshot()
        with self.lock:
            self._snap = snap
        if self.shared is not None:
            self.shared.publish(snap)
        return snap

    def start(self) -> SimRig:
        """Step in real time in a thread until :meth:`stop`."""
        self._thread = threading.Thread(target=self._run, name="sim_rig_physics", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        next_t = time.monotonic()
        self.stats.started = next_t
        while not self._stop.is_set():
            lag = time.monotonic() - next_t
            if lag > self.stats.max_lag_s:
                self.stats.max_lag_s = lag
                self.stats.max_lag_at_s = next_t - self.stats.started
            if lag > self.dt:
                self.stats.late_ticks += 1
            self.tick()
            next_t += self.dt
            delay = next_t - time.monotonic()
            if delay > 0.0:
                self._stop.wait(delay)
            elif delay < -5.0 * self.dt:
                self.stats.resyncs += 1
                next_t = time.monotonic()

    # ------------------------------------------------------------------ device hooks
    def imu_motion(self, _t: float) -> tuple[tuple[float, ...], ...]:
        """``Mpu9250Emulator`` motion: (q_xyzw, omega sensor frame, accel world)."""
        return self.snapshot().imu_motion()

    def bench_measure(self, _t: float, pos: Any, vel: Any, _acc: Any) -> BenchSample:
        """``DueEmulator`` measure: planned stepper motion in, simulated platform out."""
        self.set_bench_command(pos, vel)
        s = self.snapshot()
        return BenchSample(s.strokes, s.stroke_rates, s.platform_specific_force, s.platform_gyro)


class SimMotorPlant:
    """``AxisPlant`` of one ODrive axis whose motor is a PyBullet joint.

    The physical motor model, written out here independently of the driver's conversions
    (the driver's ``odrive_config`` functions must be its inverse, which is what the rig
    checks)::

        motor turns    = direction * joint_rad * gear / (2 pi) + zero_offset_turns
        motor turns/s  = direction * joint_rad_s * gear / (2 pi)
        Iq [A]         = direction * tau_link / (gear * Kt)      (clamped to current_lim)

    ``input_pos`` [turns] becomes the world's joint target ``direction * (input_pos -
    zero_offset) * 2 pi / gear`` while the axis is in closed loop.  An idle axis reports
    Iq = 0 (no current flows) and leaves the world's target where it was: the simulated
    actuators have no limp mode, so the robot keeps standing as if held by hand.
    """

    def __init__(self, rig: SimRig, axis_cfg: Any) -> None:
        self.rig = rig
        self.ax = axis_cfg
        self.index = contract.joint_index(axis_cfg.joint)
        self.turns_per_rad = axis_cfg.gear_ratio / (2.0 * math.pi)

    def advance(
        self, now: float, armed: bool, input_pos_turns: float, current_lim_a: float
    ) -> tuple[float, float, float]:
        ax, k = self.ax, self.turns_per_rad
        if armed:
            target = ax.direction * (input_pos_turns - ax.zero_offset_turns) / k
            self.rig.set_joint_target(self.index, target)
        s = self.rig.snapshot()
        pos = ax.direction * s.q[self.index] * k + ax.zero_offset_turns
        vel = ax.direction * s.dq[self.index] * k
        iq = 0.0
        if armed:
            iq = (
                ax.direction
                * s.tau[self.index]
                / (ax.gear_ratio * contract.MOTOR_TORQUE_CONSTANT_NM_PER_A)
            )
            iq = min(max(iq, -current_lim_a), current_lim_a)
        return pos, vel, iq


def odrive_rig(
    rig: SimRig,
    config: Any,
    plant_cls: type = SimMotorPlant,
    latency_s: float = 0.0,
    encoder_ready: bool = True,
):
    """An ``EmulatedRig`` with the config's boards, each axis a ``plant_cls(rig, axis_cfg)``.

    ``encoder_ready``: the encoders were offset-calibrated earlier in this power cycle; false:
    the boards are just powered up and ``odrive_node`` runs the calibration, which turns each
    simulated joint through the firmware's scan (``doggo_hw.odrive_emulator``).
    """
    from doggo_hw.odrive_emulator import EmulatedRig

    by_axis = {(ax.serial, ax.axis): ax for ax in config.axes}

    def plant_factory(serial: str, axis: int):
        ax = by_axis.get((serial, axis))
        if ax is None:
            raise ValueError(f"board {serial} axis{axis} is not in the ODrive configuration")
        return plant_cls(rig, ax)

    return EmulatedRig(
        config.boards().keys(),
        latency_s=latency_s,
        plant_factory=plant_factory,
        encoder_ready=encoder_ready,
    )
