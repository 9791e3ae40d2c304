"""tilt_monitor against hand-computed tilts, nearest-stamp pairs, warm-up and η_PF (Eq. 11)."""

from __future__ import annotations

import json
import math
import re
import signal
from pathlib import Path

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64

from doggo_policy import contract, ros_util, tilt_monitor
from doggo_policy.tilt_monitor import TiltPairing

T0_NS = 100_000_000_000
ROBOT_DT_NS = 10_000_000  # 100 Hz
BENCH_DT_NS = 20_000_000  # 50 Hz, offset 1 ms
BENCH_OFFSET_NS = 1_000_000
WARMUP_S = 0.095  # skips robot samples 0..9


def robot_tilt(k: int) -> float:
    return math.radians(30.0 if k < 10 else 1.0 + 0.02 * k)  # huge during warm-up


def bench_tilt(j: int) -> float:
    return math.radians(4.0 + 0.1 * j)


def imu_msg(stamp_ns: int, angle: float, axis: str) -> Imu:
    msg = Imu()
    msg.header.stamp = Time(nanoseconds=stamp_ns).to_msg()
    s, c = math.sin(angle / 2.0), math.cos(angle / 2.0)
    msg.orientation.w = c
    if axis == "x":
        msg.orientation.x = s
    else:
        msg.orientation.y = s
    return msg


def hand_eta(n_robot: int, n_bench: int) -> tuple[float, float, float]:
    """(mean robot deg, mean bench deg, eta %) by brute-force nearest stamps, after warm-up."""
    rob, ref = [], []
    for k in range(10, n_robot):
        t = T0_NS + ROBOT_DT_NS * k
        j = min(range(n_bench), key=lambda j: abs(T0_NS + BENCH_OFFSET_NS + BENCH_DT_NS * j - t))
        rob.append(robot_tilt(k))
        ref.append(bench_tilt(j))
    mr, mb = sum(rob) / len(rob), sum(ref) / len(ref)
    return math.degrees(mr), math.degrees(mb), 100.0 * (mb - mr) / mb


def test_pairing_unit() -> None:
    """Pure pairing: nearest stamp, waits for a bench sample at/after the robot stamp, gap."""
    p = TiltPairing(max_pair_gap_s=0.05)
    assert p.add_robot(1.000, 0.1) == 0  # no bench yet
    assert p.add_bench(0.990, 0.5) == 0  # before the robot stamp: keep waiting
    assert p.add_bench(1.004, 0.7) == 1  # nearest is 1.004 (4 ms) not 0.990 (10 ms)
    assert p.eta.mean_reference == 0.7 and p.eta.mean_robot == 0.1
    assert p.add_robot(2.0, 0.2) == 0
    assert p.finish() == 0 and p.dropped == 1  # nearest bench 996 ms away: dropped
    eta = p.eta.eta
    assert eta is not None and abs(eta - (0.7 - 0.1) / 0.7) < 1e-12


N_ROBOT, N_BENCH = 100, 50  #: the burst: 1 s of robot samples at 100 Hz, bench at 50 Hz
PROBE_TILT = 0.25  #: the handshake's bench tilt [rad] (not one of bench_tilt's)


def _subscribe_outputs(node, qos: QoSProfile) -> tuple[dict[str, list[float]], list]:
    """Subscriptions to the monitor's three outputs, each appending to its list."""
    got: dict[str, list[float]] = {"tilt_robot": [], "tilt_bench": [], "eta_pf": []}
    subs = [
        node.create_subscription(
            Float64, contract.topic(key), lambda m, v=values: v.append(m.data), qos
        )
        for key, values in got.items()
    ]
    return got, subs


def _handshake(ros, pub_bench, got: dict[str, list[float]]) -> None:
    """Bench samples 5 s before T0 (never nearest to a robot sample) until one is answered:
    the monitor's writers may match our readers later than ours match its readers."""
    probe = 0
    while not got["tilt_bench"]:
        pub_bench.publish(imu_msg(T0_NS - 5_000_000_000 + probe, PROBE_TILT, "y"))
        probe += 1
        ros.spin_for(0.02)
        assert probe < 500, "no answer from tilt_monitor"
    ros.spin_for(0.1)


def _publish_burst(ros, pub_robot, pub_bench) -> None:
    """The robot and bench samples, interleaved in stamp order."""
    events = [(T0_NS + ROBOT_DT_NS * k, "r", k) for k in range(N_ROBOT)]
    events += [(T0_NS + BENCH_OFFSET_NS + BENCH_DT_NS * j, "b", j) for j in range(N_BENCH)]
    for stamp, kind, i in sorted(events):
        if kind == "r":
            pub_robot.publish(imu_msg(stamp, robot_tilt(i), "x"))
        else:
            pub_bench.publish(imu_msg(stamp, bench_tilt(i), "y"))
        ros.spin_for(0.001)


def _check_published_tilts(ros, got: dict[str, list[float]]) -> None:
    """Every tilt republished as computed by hand; the running η_PF of the resolved pairs."""

    def bench_values() -> list[float]:
        return [v for v in got["tilt_bench"] if abs(v - PROBE_TILT) > 1e-9]  # without the probes

    ros.spin_until(
        lambda: len(got["tilt_robot"]) == N_ROBOT and len(bench_values()) == N_BENCH,
        timeout=10.0,
        what=f"all tilt messages ({ {k: len(v) for k, v in got.items()} })",
    )
    for k, v in enumerate(got["tilt_robot"]):
        assert abs(v - robot_tilt(k)) < 1e-9
    for j, v in enumerate(bench_values()):
        assert abs(v - bench_tilt(j)) < 1e-9
    # The last robot sample (100.99 s) has no bench sample after it: resolved only at shutdown.
    *_, eta_before_last = hand_eta(N_ROBOT - 1, N_BENCH)
    ros.spin_until(
        lambda: bool(got["eta_pf"]) and abs(100.0 * got["eta_pf"][-1] - eta_before_last) < 1e-9,
        timeout=5.0,
        what="running eta_pf of the pairs resolved before shutdown",
    )


def _check_summary(out: str, out_json: Path) -> None:
    """The one summary line and the JSON summary at shutdown, against the hand η_PF."""
    mean_rob, mean_ref, eta = hand_eta(N_ROBOT, N_BENCH)
    lines = [line for line in out.splitlines() if line.startswith("tilt_monitor:")]
    assert len(lines) == 1, out
    pattern = r"mean_tilt_robot=([\d.]+) deg mean_tilt_bench=([\d.]+) deg eta_pf=([-\d.]+) %"
    m = re.search(pattern, lines[0])
    assert m, lines[0]
    assert abs(float(m.group(1)) - mean_rob) < 1e-3
    assert abs(float(m.group(2)) - mean_ref) < 1e-3
    assert abs(float(m.group(3)) - eta) < 1e-3
    summary = json.loads(out_json.read_text())
    assert summary["pairs"] == N_ROBOT - 10
    assert abs(summary["mean_tilt_robot_deg"] - mean_rob) < 1e-9
    assert abs(summary["mean_tilt_bench_deg"] - mean_ref) < 1e-9
    assert abs(summary["eta_pf_percent"] - eta) < 1e-9


@pytest.mark.parametrize("executor", ros_util.EXECUTORS)
def test_tilt_monitor_numbers(ros, tmp_path: Path, executor: str) -> None:
    out_json = tmp_path / "summary.json"
    proc = ros.start(
        "doggo_policy.tilt_monitor",
        warmup_s=WARMUP_S,
        summary_json=str(out_json),
        executor=executor,
    )
    node = ros.node
    # Depth covers the whole burst (a reliable writer re-sends to a reader that matched late).
    qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
    pub_robot = node.create_publisher(Imu, contract.topic("imu"), qos)
    pub_bench = node.create_publisher(Imu, contract.topic("bench_imu"), qos)
    got, subs = _subscribe_outputs(node, qos)
    ros.spin_until(
        lambda: (
            pub_robot.get_subscription_count() > 0
            and pub_bench.get_subscription_count() > 0
            and all(sub.get_publisher_count() > 0 for sub in subs)
        ),
        timeout=20.0,
        what="tilt_monitor discovery",
    )
    ros.assert_interface(tilt_monitor.INTERFACE)
    _handshake(ros, pub_bench, got)
    _publish_burst(ros, pub_robot, pub_bench)
    _check_published_tilts(ros, got)
    rc, out, err = proc.stop(signal.SIGINT)
    assert rc == 0, err
    _check_summary(out, out_json)
