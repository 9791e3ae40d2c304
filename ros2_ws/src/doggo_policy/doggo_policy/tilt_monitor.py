"""Node ``tilt_monitor``: tilt θz of robot and bench and the running balance efficiency η_PF.

Subscribes ``/imu/data`` (robot trunk) and ``/bench/imu`` (platform), publishes
``/balance/tilt_robot`` and ``/balance/tilt_bench`` (std_msgs/Float64, rad, one per IMU
message) and ``/balance/eta_pf`` (Eq. 11 from running means, a fraction, one per new pair).

Pairing: each robot sample is paired with the bench sample nearest in header stamp; it is
resolved once a bench sample at or after its stamp has arrived (or at shutdown), and dropped if
the nearest bench sample is more than ``max_pair_gap_s`` away.  Pairs whose robot stamp is
within ``warmup_s`` of the origin are skipped.  The origin (``warmup_from``) is the first
robot stamp (``first_message``, the default) or, with ``running``, the first robot sample
after ``balance`` reported that the policy runs (``/balance/running`` true, std_msgs/Bool,
transient local): until then every pair is skipped, so a start-up hold (or a robot that
slumped before the policy ran) never enters the means.  On SIGINT / SIGTERM the node prints
one summary line (mean tilts in degrees, η_PF in percent) and, if ``summary_json`` is set,
writes the same numbers to that JSON file.  ``executor``: ``events`` (default) or ``single``,
as for ``balance``.
"""

from __future__ import annotations

import bisect
import json
import math
import sys
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rclpy.node import Node
from sensor_msgs.msg import Imu
from std_msgs.msg import Bool, Float64

from doggo_policy import contract, metrics, node_params, ros_util
from doggo_policy.node_params import param

NODE_NAME = "tilt_monitor"
#: Values of the ``warmup_from`` parameter.
WARMUP_FROM = ("first_message", "running")


class TiltPairing:
    """Nearest-stamp pairing of robot and bench tilt samples feeding a RunningEta (no ROS)."""

    def __init__(
        self, warmup_s: float = 0.0, max_pair_gap_s: float = 0.05, wait_for_start: bool = False
    ) -> None:
        self.warmup_s = warmup_s
        self.max_pair_gap_s = max_pair_gap_s
        self.eta = metrics.RunningEta()
        self.first_stamp: float | None = None  #: origin of the warm-up
        self.wait_for_start = wait_for_start  #: origin: the first robot sample after start()
        self.started = not wait_for_start
        self.pending: deque[tuple[float, float]] = deque()  # robot (stamp, tilt)
        self.bench_stamps: list[float] = []
        self.bench_tilts: list[float] = []
        self.dropped = 0

    def start(self) -> None:
        """The policy runs: the next robot sample is the warm-up's origin (first call only)."""
        self.started = True

    def add_robot(self, stamp: float, tilt: float) -> int:
        """Add a robot sample; returns how many pairs were added to η."""
        if self.first_stamp is None and self.started:
            self.first_stamp = stamp
        self.pending.append((stamp, tilt))
        return self._resolve(final=False)

    def add_bench(self, stamp: float, tilt: float) -> int:
        """Add a bench sample (stamps increasing); returns how many pairs were added."""
        if self.bench_stamps and stamp < self.bench_stamps[-1]:
            return 0  # out of order: ignore
        self.bench_stamps.append(stamp)
        self.bench_tilts.append(tilt)
        return self._resolve(final=False)

    def finish(self) -> int:
        """Pair every pending robot sample with the nearest bench sample seen so far."""
        return self._resolve(final=True)

    def _nearest(self, stamp: float) -> int | None:
        i = bisect.bisect_left(self.bench_stamps, stamp)
        best = [j for j in (i - 1, i) if 0 <= j < len(self.bench_stamps)]
        if not best:
            return None
        return min(best, key=lambda j: abs(self.bench_stamps[j] - stamp))

    def _resolve(self, final: bool) -> int:
        added = 0
        while self.pending:
            stamp, tilt = self.pending[0]
            if not final and (not self.bench_stamps or self.bench_stamps[-1] < stamp):
                break
            self.pending.popleft()
            j = self._nearest(stamp)
            if j is None or abs(self.bench_stamps[j] - stamp) > self.max_pair_gap_s:
                self.dropped += 1
                continue
            if self.first_stamp is None or stamp - self.first_stamp < self.warmup_s:
                continue  # before the origin (waiting for start) or in the warm-up
            self.eta.add(self.bench_tilts[j], tilt)
            added += 1
        # Keep one bench sample before the oldest pending robot stamp.
        if self.pending:
            keep = max(0, bisect.bisect_left(self.bench_stamps, self.pending[0][0]) - 1)
        else:
            keep = max(0, len(self.bench_stamps) - 1)
        if keep > 1000:
            del self.bench_stamps[:keep], self.bench_tilts[:keep]
        return added

    def summary(self) -> dict[str, Any]:
        """Numbers of the summary line (degrees, percent)."""
        return {
            "pairs": self.eta.count,
            "dropped": self.dropped,
            "warmup_s": self.warmup_s,
            "warmup_from": "running" if self.wait_for_start else "first_message",
            "origin_stamp": self.first_stamp,
            "mean_tilt_robot_deg": math.degrees(self.eta.mean_robot) if self.eta.count else None,
            "mean_tilt_bench_deg": math.degrees(self.eta.mean_reference)
            if self.eta.count
            else None,
            "eta_pf_percent": self.eta.eta_percent,
        }


def summary_line(s: dict[str, Any]) -> str:
    """One human-readable line of a summary dict."""

    def f(v: float | None, unit: str) -> str:
        return "n/a" if v is None else f"{v:.3f}{unit}"

    return (
        f"{NODE_NAME}: pairs={s['pairs']} mean_tilt_robot={f(s['mean_tilt_robot_deg'], ' deg')} "
        f"mean_tilt_bench={f(s['mean_tilt_bench_deg'], ' deg')} "
        f"eta_pf={f(s['eta_pf_percent'], ' %')} (warmup {s['warmup_s']:g} s, "
        f"dropped {s['dropped']})"
    )


@dataclass(frozen=True)
class TiltMonitorParams:
    """The node's ROS parameters (:mod:`doggo_policy.node_params`)."""

    warmup_s: float = param(
        0.0,
        "pairs this soon after the origin are skipped",
        unit="s",
        check=node_params.non_negative,
    )
    max_pair_gap_s: float = param(
        0.05, "largest robot-bench stamp gap of a pair", unit="s", check=node_params.positive
    )
    summary_json: str = param("", "file the summary is written to at shutdown ('' for none)")
    warmup_from: str = param(
        "first_message",
        "origin of warmup_s: first_message, or running (/balance/running)",
        check=node_params.one_of(*WARMUP_FROM),
    )
    executor: str = node_params.executor_param()


INTERFACE = node_params.NodeInterface(
    name=NODE_NAME,
    parameters=TiltMonitorParams,
    subscribes={
        contract.topic("imu"): "sensor_msgs/msg/Imu",
        contract.topic("bench_imu"): "sensor_msgs/msg/Imu",
        contract.RUNNING_TOPIC: "std_msgs/msg/Bool (with warmup_from running)",
    },
    publishes={
        contract.topic("tilt_robot"): "std_msgs/msg/Float64",
        contract.topic("tilt_bench"): "std_msgs/msg/Float64",
        contract.topic("eta_pf"): "std_msgs/msg/Float64",
    },
)


class TiltMonitor(Node):
    """ROS wrapper of :class:`TiltPairing`."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        start = node_params.declare(self, TiltMonitorParams)
        self.executor_kind = start.executor
        self.pairing = TiltPairing(
            warmup_s=start.warmup_s,
            max_pair_gap_s=start.max_pair_gap_s,
            wait_for_start=start.warmup_from == "running",
        )
        self.summary_json = start.summary_json
        qos = ros_util.CONTROL_QOS
        self.pub_robot = self.create_publisher(Float64, contract.topic("tilt_robot"), qos)
        self.pub_bench = self.create_publisher(Float64, contract.topic("tilt_bench"), qos)
        self.pub_eta = self.create_publisher(Float64, contract.topic("eta_pf"), qos)
        self.create_subscription(Imu, contract.topic("imu"), self._on_robot, qos)
        self.create_subscription(Imu, contract.topic("bench_imu"), self._on_bench, qos)
        if self.pairing.wait_for_start:
            self.create_subscription(
                Bool, contract.RUNNING_TOPIC, self._on_running, ros_util.LATCHED_QOS
            )

    def _on_running(self, msg: Bool) -> None:
        if msg.data and self.pairing.first_stamp is None:
            if not self.pairing.started:
                self.get_logger().info("balance runs the policy: warm-up starts")
            self.pairing.start()

    @staticmethod
    def _tilt(msg: Imu) -> float | None:
        o = msg.orientation
        try:
            return metrics.tilt_from_quaternion((o.x, o.y, o.z, o.w))
        except ValueError:
            return None

    def _on_robot(self, msg: Imu) -> None:
        tilt = self._tilt(msg)
        if tilt is None:
            return
        self.pub_robot.publish(Float64(data=tilt))
        self._publish_eta(self.pairing.add_robot(ros_util.stamp_to_sec(msg.header.stamp), tilt))

    def _on_bench(self, msg: Imu) -> None:
        tilt = self._tilt(msg)
        if tilt is None:
            return
        self.pub_bench.publish(Float64(data=tilt))
        self._publish_eta(self.pairing.add_bench(ros_util.stamp_to_sec(msg.header.stamp), tilt))

    def _publish_eta(self, added: int) -> None:
        eta = self.pairing.eta.eta
        if added and eta is not None:
            self.pub_eta.publish(Float64(data=eta))

    def finish(self) -> dict[str, Any]:
        """Resolve pending samples; print the summary line and write the JSON if asked."""
        self.pairing.finish()
        s = self.pairing.summary()
        print(summary_line(s), flush=True)
        if self.summary_json:
            path = Path(self.summary_json)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(s, indent=1) + "\n")
        return s


def main(args: list[str] | None = None) -> int:
    """Entry point: spin until SIGINT/SIGTERM, then print the summary."""
    return ros_util.run_node(NODE_NAME, TiltMonitor, args, on_signal=TiltMonitor.finish)


if __name__ == "__main__":
    sys.exit(main())
