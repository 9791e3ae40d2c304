"""Node ``record``: records contract topics to a rosbag2 MCAP bag without rosbag2.

Subscribes with ``raw=True`` (CDR bytes, no deserialisation) to every topic of
``contract.TOPICS`` (parameter ``topics``: contract keys or topic names to restrict) and writes
them with ``rosbags.rosbag2.Writer(output, version=9, storage_plugin=StoragePlugin.MCAP)``
(bag directory = parameter ``output``; it must not exist).  A topic's connection is added at its
first message, with the QoS profiles its publishers offer (from the ROS graph) as
``offered_qos_profiles``; a topic never received is not in the bag.  Timestamps are receive
times on the node's clock (sim time under ``use_sim_time``), like ``ros2 bag record``.

Stopping.  SIGINT / SIGTERM: the node stops spinning, drains what DDS has already delivered,
then closes the writer (last chunk, MCAP summary and footer, metadata.yaml).  Nothing received
is lost.

What survives a SIGKILL (checked by experiment with rosbags 0.11.9): rosbags' MCAP writer keeps
the current chunk in memory (up to 1 MiB uncompressed) and writes the summary, footer and
metadata.yaml only in ``close()``.  Killed, a bag directory has an ``.mcap`` holding the header
and the complete chunks written so far, no summary, no footer and no metadata.yaml (a kill
before the first chunk leaves a 0-byte file).  ``rosbags.rosbag2.Reader`` refuses such a bag
(no metadata.yaml; its MCAP reader also requires the footer magic), so it needs repair by a tool
that scans MCAP records without the summary (e.g. ``mcap recover`` of the mcap CLI; not tested
here).  To bound the loss, this node closes the pending chunk and flushes the file every
``flush_period_s`` (default 1 s; 0 = only at 1 MiB), so a SIGKILL loses at most about that much
data, plus what ``close()`` would have added.
"""

from __future__ import annotations

import importlib
import sys
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import rclpy
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from doggo_policy import contract, node_params, ros_util
from doggo_policy.node_params import param

NODE_NAME = "record"
#: Subscription depth: large so that a busy writer never drops a reliable sample.
RECORD_DEPTH = 1000


def message_class(msg_type: str) -> type:
    """``sensor_msgs/msg/Imu`` -> the rclpy message class."""
    pkg, kind, name = msg_type.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _qos_time(duration) -> QosTime:
    ns = int(duration.nanoseconds)
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def to_bag_qos(profile: QoSProfile) -> Qos:
    """rclpy QoSProfile -> rosbags Qos (offered_qos_profiles entry)."""

    def enum(cls, value):
        try:
            return cls[value.name]
        except KeyError:
            return cls.UNKNOWN

    return Qos(
        history=enum(QosHistory, profile.history),
        depth=int(profile.depth),
        reliability=enum(QosReliability, profile.reliability),
        durability=enum(QosDurability, profile.durability),
        deadline=_qos_time(profile.deadline),
        lifespan=_qos_time(profile.lifespan),
        liveliness=enum(QosLiveliness, profile.liveliness),
        liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def resolve_topics(requested: list[str]) -> list[contract.TopicSpec]:
    """Contract topics named by key or topic name (all when ``requested`` is empty)."""
    if not requested:
        return list(contract.TOPICS.values())
    by_name = {spec.name: spec for spec in contract.TOPICS.values()}
    out = []
    for item in requested:
        spec = contract.TOPICS.get(item) or by_name.get(item) or by_name.get("/" + item)
        if spec is None:
            raise ValueError(f"unknown topic {item!r}; contract topics: {sorted(by_name)}")
        out.append(spec)
    return out


@dataclass(frozen=True)
class RecorderParams:
    """The node's ROS parameters (:mod:`doggo_policy.node_params`)."""

    output: str = param("", "bag directory, must not exist ('': doggo_bag_<date>_<time>)")
    topics: tuple[str, ...] = param(
        (),
        "contract keys or topic names to record (empty: every contract topic)",
        ros_type="string_array",
    )
    flush_period_s: float = param(
        1.0,
        "close the pending chunk this often (0: only at 1 MiB)",
        unit="s",
        check=node_params.non_negative,
    )


INTERFACE = node_params.NodeInterface(
    name=NODE_NAME,
    parameters=RecorderParams,
    subscribes={spec.name: spec.msg_type for spec in contract.TOPICS.values()},
)


class Recorder(Node):
    """Raw subscriptions -> rosbags MCAP writer."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        start = node_params.declare(self, RecorderParams)
        self.specs = resolve_topics(list(start.topics))
        output = start.output or datetime.now().strftime("doggo_bag_%Y%m%d_%H%M%S")
        self.path = Path(output)
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self.writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.connections: dict[str, Connection] = {}
        self.sub_qos: dict[str, QoSProfile] = {}
        self.count = 0
        for spec in self.specs:
            qos = QoSProfile(
                depth=RECORD_DEPTH,
                history=HistoryPolicy.KEEP_LAST,
                # /clock is often best effort (rclpy's own TimeSource subscribes so).
                reliability=ReliabilityPolicy.BEST_EFFORT
                if spec.name == contract.topic("clock")
                else ReliabilityPolicy.RELIABLE,
            )
            self.sub_qos[spec.name] = qos
            self.create_subscription(
                message_class(spec.msg_type),
                spec.name,
                lambda data, s=spec: self._on_message(s, data),  # type: ignore[misc]  # s: per-topic binding
                qos,
                raw=True,
                event_callbacks=SubscriptionEventCallbacks(
                    matched=lambda st, topic=spec.name: self._on_matched(topic, st)  # type: ignore[misc]  # per-topic binding
                ),
            )
        if start.flush_period_s > 0.0:
            self.create_timer(start.flush_period_s, self.flush_chunk)
        self.get_logger().info(
            f"recording {len(self.specs)} topics to {self.path} (MCAP, rosbag2 v9)"
        )

    def _on_matched(self, topic: str, status: Any) -> None:
        """Log each change of a topic's matched publishers: until a publisher is matched, its
        messages cannot reach the bag (a launch or test can wait for this line)."""
        self.get_logger().info(f"matched {topic}: {status.current_count} publisher(s)")

    def _connection(self, spec: contract.TopicSpec) -> Connection:
        conn = self.connections.get(spec.name)
        if conn is None:
            infos = self.get_publishers_info_by_topic(spec.name)
            profiles = [to_bag_qos(i.qos_profile) for i in infos] or [
                to_bag_qos(self.sub_qos[spec.name])
            ]
            conn = self.writer.add_connection(
                spec.name, spec.msg_type, typestore=self.typestore, offered_qos_profiles=profiles
            )
            self.connections[spec.name] = conn
        return conn

    def _on_message(self, spec: contract.TopicSpec, data: bytes) -> None:
        self.writer.write(self._connection(spec), self.get_clock().now().nanoseconds, data)
        self.count += 1

    def flush_chunk(self) -> None:
        """Close the pending MCAP chunk and flush it to disk (rosbags 0.11 McapWriter)."""
        storage: Any = self.writer.storage  # McapWriter internals, probed below
        chunk = getattr(storage, "chunk", None)
        if chunk is None or not hasattr(storage, "close_chunk"):
            return
        if chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()

    def drain(self, quiet_s: float = 0.15, max_s: float = 3.0) -> None:
        """Spin until no message arrived for ``quiet_s`` (at most ``max_s``)."""
        end = time.monotonic() + max_s
        last_count, last_change = self.count, time.monotonic()
        while time.monotonic() < end:
            rclpy.spin_once(self, timeout_sec=0.02)
            if self.count != last_count:
                last_count, last_change = self.count, time.monotonic()
            elif time.monotonic() - last_change > quiet_s:
                break

    def close(self) -> None:
        """Finish the bag (summary, footer, metadata.yaml)."""
        if self.writer.storage is not None:
            self.writer.close()
        self.get_logger().info(f"wrote {self.count} messages to {self.path}")


def main(args: list[str] | None = None) -> int:
    """Entry point: record until SIGINT/SIGTERM, then drain and close the bag."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = Recorder()
    except Exception as exc:  # bad parameter, existing output directory, ...
        print(f"{NODE_NAME}: cannot start: {exc}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    try:
        ros_util.spin_until_signal(node)
        node.drain()
    finally:
        node.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
