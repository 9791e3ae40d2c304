"""Write a :class:`~doggo_sim.rig_data.trace.Trace` as a rosbag2 bag in the recorder's format.

The same as ``doggo_policy record`` writes (``rosbags.rosbag2.Writer``, version 9, MCAP by
default, ``sqlite3`` on request), with the contract's topic names and types: ``/imu/data``,
``/joint_states``, ``/joint_commands``, ``/bench/imu``, ``/bench/joint_states`` every period and
``/diagnostics`` once a second (the run's settings as a status's values).  Receive timestamps
are the trace's times; a command is written at the time of the sample it answers.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from doggo_policy import contract
from doggo_sim.rig_data.trace import Trace

DIAGNOSTICS_PERIOD_S = 1.0
#: Receive time of the trace's t = 0 [ns since the epoch] (an arbitrary absolute time).
START_NS = 1_767_225_600_000_000_000
#: The status the writer files the run's settings under.
SETTINGS_STATUS = "rig_data: run settings"


class _Messages:
    """Builds the contract's messages with the rosbags typestore (no rclpy needed)."""

    def __init__(self) -> None:
        from rosbags.typesys import Stores, get_typestore

        self.ts = get_typestore(Stores.ROS2_JAZZY)
        self.T = self.ts.types

    def header(self, t_ns: int, frame: str):
        sec, nanosec = divmod(t_ns, 1_000_000_000)
        stamp = self.T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
        return self.T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def imu(self, t_ns: int, frame: str, quat: np.ndarray):
        T, zeros = self.T, np.zeros(9)
        q = T["geometry_msgs/msg/Quaternion"](*(float(v) for v in quat))
        v = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        return T["sensor_msgs/msg/Imu"](self.header(t_ns, frame), q, zeros, v, zeros, v, zeros)

    def joints(self, t_ns: int, names, pos, vel=(), eff=()):
        return self.T["sensor_msgs/msg/JointState"](
            header=self.header(t_ns, ""),
            name=list(names),
            position=np.asarray(pos, dtype=float),
            velocity=np.asarray(vel, dtype=float),
            effort=np.asarray(eff, dtype=float),
        )

    def diagnostics(self, t_ns: int, settings: dict[str, str]):
        T = self.T
        values = [T["diagnostic_msgs/msg/KeyValue"](key=k, value=v) for k, v in settings.items()]
        status = T["diagnostic_msgs/msg/DiagnosticStatus"](
            level=0, name=SETTINGS_STATUS, message="recorded", hardware_id="", values=values
        )
        return T["diagnostic_msgs/msg/DiagnosticArray"](self.header(t_ns, ""), [status])


def _period_messages(m: _Messages, trace: Trace, i: int, t_ns: int) -> list[tuple[str, object]]:
    return [
        ("imu", m.imu(t_ns, contract.IMU_FRAME_ID, trace.trunk_quat[i])),
        ("bench_imu", m.imu(t_ns, contract.BENCH_IMU_FRAME_ID, trace.bench_quat[i])),
        (
            "joint_states",
            m.joints(t_ns, contract.JOINT_NAMES, trace.q[i], trace.dq[i], trace.tau[i]),
        ),
        ("bench_joint_states", m.joints(t_ns, contract.BENCH_ACTUATOR_NAMES, trace.strokes[i])),
        ("joint_commands", m.joints(t_ns, contract.JOINT_NAMES, trace.command[i])),
    ]


def write_bag(
    trace: Trace, path: Path | str, storage: str = "mcap", skip: tuple[str, ...] = ()
) -> Path:
    """Write ``trace`` to the bag directory ``path`` (must not exist); ``skip``: contract keys
    not to write (a bag with missing topics)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
    m, path = _Messages(), Path(path)
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conns: dict[str, Any] = {}  # rosbags Connections

        def put(key: str, t_ns: int, msg) -> None:
            if key in skip:
                return
            if key not in conns:
                spec = contract.TOPICS[key]
                conns[key] = writer.add_connection(spec.name, spec.msg_type, typestore=m.ts)
            writer.write(conns[key], t_ns, m.ts.serialize_cdr(msg, contract.TOPICS[key].msg_type))

        next_diag = 0.0
        for i, t in enumerate(trace.t):
            t_ns = START_NS + int(round(float(t) * 1e9))
            for key, msg in _period_messages(m, trace, i, t_ns):
                put(key, t_ns, msg)
            if trace.settings and t >= next_diag:
                put("diagnostics", t_ns, m.diagnostics(t_ns, trace.settings))
                next_diag += DIAGNOSTICS_PERIOD_S
    return path
