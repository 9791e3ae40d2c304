"""The emulated rig's physical state in POSIX shared memory, for device processes.

On the robot the IMU, ODrive and bench nodes are separate processes; in ``emulated_rig`` they
are too, so that they do not share one interpreter lock with the physics.  The physics
process owns a :class:`~doggo_sim.emulation.sim_devices.SimRig` and publishes each tick's
:class:`Snapshot` here; the device processes read it and write
the ODrive axes' joint targets back.  No rclpy and no pybullet here.

Layout (float64 words): a sequence counter, the snapshot fields, the 8 joint targets and a
few status flags.  The snapshot has one writer (the physics thread) and is guarded by a
sequence lock: the writer makes the counter odd, writes, makes it even; a reader copies and
retries while the counter was odd or changed.  Every other word has one writer and is written
as one aligned 8-byte store, which x86-64 and AArch64 make atomic.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from multiprocessing import shared_memory

import numpy as np

from doggo_policy import contract


@dataclass(frozen=True)
class Snapshot:
    """Everything the devices measure, at the end of one physics tick (SI units)."""

    step: int
    sim_time_s: float
    wall_time_s: float  #: time.monotonic() when the snapshot was published
    q: tuple[float, ...]  #: joint positions [rad], contract order
    dq: tuple[float, ...]  #: joint velocities [rad/s]
    tau: tuple[float, ...]  #: link-side joint torques [N·m] (mean over the period)
    trunk_quat: tuple[float, float, float, float]  #: x, y, z, w in the world
    trunk_omega_body: tuple[float, float, float]  #: rad/s, trunk frame
    trunk_accel_world: tuple[float, float, float]  #: m/s^2, world frame, gravity excluded
    strokes: tuple[float, float, float]  #: measured actuator strokes [m]
    stroke_rates: tuple[float, float, float]  #: [m/s]
    platform_specific_force: tuple[float, float, float]  #: m/s^2, platform frame
    platform_gyro: tuple[float, float, float]  #: rad/s, platform frame

    def imu_motion(self) -> tuple[tuple[float, ...], ...]:
        """``Mpu9250Emulator`` motion: (q_xyzw, omega sensor frame, accel world)."""
        return self.trunk_quat, self.trunk_omega_body, self.trunk_accel_world


_N = contract.NUM_JOINTS
#: Snapshot fields in order, with their lengths.
_FIELDS: tuple[tuple[str, int], ...] = (
    ("step", 1),
    ("sim_time_s", 1),
    ("wall_time_s", 1),
    ("q", _N),
    ("dq", _N),
    ("tau", _N),
    ("trunk_quat", 4),
    ("trunk_omega_body", 3),
    ("trunk_accel_world", 3),
    ("strokes", 3),
    ("stroke_rates", 3),
    ("platform_specific_force", 3),
    ("platform_gyro", 3),
)
_SNAP_START = 1
_SNAP_LEN = sum(n for _, n in _FIELDS)
_TARGETS = _SNAP_START + _SNAP_LEN
#: Status words, each with one writer.
FLAGS = (
    "stop",  #: physics process -> devices: shut down now
    "imu_running",  #: IMU process: bias estimated, publishing
    "odrive_ready",  #: ODrive process: every board found and healthy
    "odrive_fault",  #: ODrive process: a board is in FAULT
    "bench_start",  #: physics process -> bench process: start streaming
    "bench_streaming",  #: bench process: the Due streams the profile
)
_FLAGS = _TARGETS + _N
_WORDS = _FLAGS + len(FLAGS)


class SharedRigState:
    """Snapshot, joint targets and status flags of the emulated rig in shared memory.

    ``SharedRigState.create()`` in the physics process; ``SharedRigState(name)`` in a device
    process.  Duck-types the parts of ``SimRig`` the device plants use:
    :meth:`snapshot`, :meth:`set_joint_target`, :meth:`imu_motion`.
    """

    def __init__(self, name: str, *, _shm: shared_memory.SharedMemory | None = None) -> None:
        # track=False: the creating process alone unlinks the segment (Python >= 3.13 has the
        # keyword; on 3.11 a reader's resource tracker would unlink it at the reader's exit).
        self._shm = _shm or _attach(name)
        self._owner = _shm is not None
        self._w = np.ndarray((_WORDS,), dtype=np.float64, buffer=self._shm.buf)
        self._cache: tuple[float, Snapshot] | None = None

    @classmethod
    def create(cls) -> SharedRigState:
        """A new zeroed segment with nominal joint targets (the physics process)."""
        shm = shared_memory.SharedMemory(create=True, size=_WORDS * 8)
        state = cls(shm.name, _shm=shm)
        state._w[:] = 0.0
        state._w[_TARGETS : _TARGETS + _N] = contract.NOMINAL_POSITIONS
        return state

    @property
    def name(self) -> str:
        """The segment's name (pass it to the device processes)."""
        return self._shm.name

    def close(self) -> None:
        """Detach; the creator also removes the segment."""
        del self._w
        self._shm.close()
        if self._owner:
            self._shm.unlink()

    # ------------------------------------------------------------------ snapshot
    def publish(self, snap: Snapshot) -> None:
        """Write one tick's snapshot (the physics thread only)."""
        values: list[float] = []
        for fname, n in _FIELDS:
            v = getattr(snap, fname)
            values.extend(v if n > 1 else (v,))
        w = self._w
        w[0] += 1.0  # odd: writing
        w[_SNAP_START:_TARGETS] = values
        w[0] += 1.0  # even: consistent

    def snapshot(self) -> Snapshot:
        """The latest consistent snapshot."""
        w = self._w
        while True:
            seq = w[0]
            cache = self._cache
            if cache is not None and cache[0] == seq:
                return cache[1]
            if seq % 2.0 == 0.0:
                values = w[_SNAP_START:_TARGETS].tolist()
                if w[0] == seq:
                    break
            time.sleep(0)
        fields: dict[str, object] = {}
        i = 0
        for fname, n in _FIELDS:
            fields[fname] = tuple(values[i : i + n]) if n > 1 else values[i]
            i += n
        fields["step"] = int(fields["step"])  # type: ignore[call-overload]  # a float from the segment
        snap = Snapshot(**fields)  # type: ignore[arg-type]  # fields laid out by _FIELDS
        self._cache = (seq, snap)
        return snap

    def has_snapshot(self) -> bool:
        """True once the physics process has published a tick."""
        return self._w[0] >= 2.0

    # ------------------------------------------------------------------ commands
    def set_joint_target(self, index: int, joint_rad: float) -> None:
        """Position target [rad] of one contract joint (the ODrive process)."""
        self._w[_TARGETS + index] = float(joint_rad)

    def joint_targets(self) -> list[float]:
        """The 8 joint targets [rad], contract order."""
        return self._w[_TARGETS : _TARGETS + _N].tolist()

    def imu_motion(self, _t: float) -> tuple[tuple[float, ...], ...]:
        """``Mpu9250Emulator`` motion: (q_xyzw, omega sensor frame, accel world)."""
        return self.snapshot().imu_motion()

    # ------------------------------------------------------------------ flags
    def flag(self, name: str) -> float:
        """Value of status word ``name`` (see :data:`FLAGS`)."""
        return float(self._w[_FLAGS + FLAGS.index(name)])

    def set_flag(self, name: str, value: float = 1.0) -> None:
        """Set status word ``name`` (each word has one writer)."""
        self._w[_FLAGS + FLAGS.index(name)] = float(value)


def _attach(name: str) -> shared_memory.SharedMemory:
    shm = shared_memory.SharedMemory(name=name)
    try:  # Python 3.11: stop this process's resource tracker from unlinking the creator's segment
        from multiprocessing import resource_tracker

        resource_tracker.unregister(shm._name, "shared_memory")  # type: ignore[attr-defined]  # private: Python 3.11's workaround
    except Exception:
        pass
    return shm
