"""Read a rosbag2 bag (MCAP or sqlite3, through ``rosbags``) of the contract's topics into arrays.

Bags written by ``doggo_policy record`` or by ``ros2 bag record`` of the topics of
docs/rig.md.  Times are the bag's receive times [s] (``ros2 bag record``'s and ``record``'s
timestamps), relative to the first message of the bag; ``stamp`` holds the messages' header
stamps [s] (absolute).  Every failure to read is a :class:`BagError` naming the bag and what is
missing, for a one-line message.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from doggo_policy import contract

#: Topics every analysis needs.
REQUIRED_TOPICS = (contract.topic("imu"), contract.topic("bench_imu"))


class BagError(Exception):
    """A bag that cannot be analysed; ``str()`` is one line naming the bag and the reason."""

    def __init__(self, bag: Path | str, what: str) -> None:
        super().__init__(f"{bag}: {what}")
        self.bag = Path(bag)
        self.what = what


@dataclass
class Series:
    """Messages of one topic: receive time [s], header stamp [s] and values (one row each)."""

    t: np.ndarray
    stamp: np.ndarray
    values: np.ndarray  #: (n, k): a quaternion x,y,z,w, or positions in the contract's order

    def __len__(self) -> int:
        return len(self.t)


@dataclass(frozen=True)
class DiagnosticRecord:
    """One DiagnosticStatus of a /diagnostics message."""

    t: float
    name: str
    level: int
    message: str
    values: dict[str, str]


@dataclass
class BagData:
    """The contract topics of one bag."""

    path: Path
    counts: dict[str, int]  #: messages per topic (every topic of the bag)
    series: dict[str, Series] = field(default_factory=dict)  #: by contract key
    diagnostics: list[DiagnosticRecord] = field(default_factory=list)

    def get(self, key: str) -> Series | None:
        """The series of a contract key (``"imu"``, ``"joint_states"``, ...), or None."""
        return self.series.get(key)

    def require(self, key: str) -> Series:
        """The series of a contract key; BagError if the bag has none."""
        s = self.series.get(key)
        if s is None or len(s) == 0:
            raise BagError(
                self.path, f"no {contract.topic(key)} messages (topics: {self._topics()})"
            )
        return s

    def _topics(self) -> str:
        return ", ".join(sorted(self.counts)) or "none"


def _stamp(msg) -> float:
    return float(msg.header.stamp.sec) + 1e-9 * float(msg.header.stamp.nanosec)


def _quat(msg) -> list[float]:
    o = msg.orientation
    return [o.x, o.y, o.z, o.w]


def _by_name(names: tuple[str, ...]):
    """A JointState -> positions of ``names`` in that order (NaN where a name is missing)."""

    def read(msg) -> list[float]:
        pos = dict(zip(msg.name, msg.position, strict=False))
        return [float(pos.get(n, np.nan)) for n in names]

    return read


_READERS = {
    "imu": _quat,
    "bench_imu": _quat,
    "joint_states": _by_name(contract.JOINT_NAMES),
    "joint_commands": _by_name(contract.JOINT_NAMES),
    "bench_joint_states": _by_name(contract.BENCH_ACTUATOR_NAMES),
}


def _diagnostics(t: float, msg) -> list[DiagnosticRecord]:
    out = []
    for st in msg.status:
        level = st.level if isinstance(st.level, int) else int.from_bytes(bytes(st.level), "little")
        values = {kv.key: kv.value for kv in st.values}
        out.append(DiagnosticRecord(t, st.name, int(level), st.message, values))
    return out


def _open(path: Path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    if not path.exists():
        raise BagError(path, "no such bag")
    if path.is_dir() and not (path / "metadata.yaml").exists():
        raise BagError(
            path, "cannot be read: no metadata.yaml (unindexed, or the recorder was killed)"
        )
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY))
        reader.open()
    except Exception as exc:  # rosbags raises several types for unreadable bags
        raise BagError(path, f"cannot be read (truncated, empty or unindexed?): {exc}") from None
    return reader


def read_bag(path: Path | str) -> BagData:
    """All contract topics of the bag at ``path``; BagError for a bag that cannot be used."""
    path = Path(path)
    reader = _open(path)
    try:
        return _read(reader, path)
    except BagError:
        raise
    except Exception as exc:  # a chunk that cannot be decoded, a bad message ...
        raise BagError(path, f"cannot be read to the end (truncated?): {exc}") from None
    finally:
        reader.close()


def _read(reader, path: Path) -> BagData:
    by_topic = {spec.name: key for key, spec in contract.TOPICS.items()}
    counts: dict[str, int] = {}
    rows: dict[str, tuple[list[float], list[float], list[list[float]]]] = {}
    diags: list[DiagnosticRecord] = []
    t0: int | None = None
    for conn, t_ns, raw in reader.messages():
        counts[conn.topic] = counts.get(conn.topic, 0) + 1
        t0 = t_ns if t0 is None else t0
        key = by_topic.get(conn.topic)
        if key is None or (key not in _READERS and key != "diagnostics"):
            continue
        msg = reader.deserialize(raw, conn.msgtype)
        t = (t_ns - t0) * 1e-9
        if key == "diagnostics":
            diags.extend(_diagnostics(t, msg))
            continue
        ts, stamps, vals = rows.setdefault(key, ([], [], []))
        ts.append(t)
        stamps.append(_stamp(msg))
        vals.append(_READERS[key](msg))
    if not counts:
        raise BagError(path, "empty: no messages")
    data = BagData(path, counts, diagnostics=diags)
    for key, (ts, stamps, vals) in rows.items():
        order = np.argsort(np.asarray(ts), kind="stable")
        data.series[key] = Series(
            np.asarray(ts)[order], np.asarray(stamps)[order], np.asarray(vals, dtype=float)[order]
        )
    for name in REQUIRED_TOPICS:
        if counts.get(name, 0) == 0:
            raise BagError(path, f"no {name} messages (topics: {data._topics()})")
    return data
