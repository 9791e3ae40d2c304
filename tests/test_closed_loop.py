"""The ROS 2 node graph in simulation: sim_node, balance, tilt_monitor and record over real DDS.

Every node runs as its own process started from the colcon install space (what ``ros2 run``
starts; the root ``conftest.py``'s ``ros`` harness), each test in its own ROS domain.  Build
first: ``scripts/setup.sh``.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest

from doggo_policy import contract, metrics, ros_util

SIM_SECONDS = 20.0
PERIODS = int(round(SIM_SECONDS * contract.CONTROL_RATE_HZ))
PERIOD_NS = int(round(contract.CONTROL_PERIOD_S * 1e9))
#: Startup / shutdown edge tolerated on the recorded control periods.
EDGE = 5
SIM_TOPICS = ("clock", "joint_states", "imu", "bench_imu", "bench_joint_states", "diagnostics")


@pytest.fixture
def policy_path(make_random_policy) -> Path:
    """The bundled policy if one exists, else a small-random-weight actor (holds near nominal)."""
    from doggo_policy import policy_file

    bundled = policy_file.bundled_policy_path()
    if bundled.is_file():
        return bundled
    path, _ = make_random_policy(0, 0.02, "small_random_policy.pt", "small random weights")
    return path


def diag_values(msg) -> list[tuple[int, str, dict[str, str]]]:
    """(level, message, values) of the sim_node statuses in a DiagnosticArray."""
    return [
        (
            s.level[0] if isinstance(s.level, bytes) else int(s.level),
            s.message,
            {kv.key: kv.value for kv in s.values},
        )
        for s in msg.status
        if s.name.startswith("sim_node")
    ]


def stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _check_bag_records_every_period(bag: Path) -> None:
    """The bag: every topic the sim publishes, every control period on the control topics."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_JAZZY)
    stamps: dict[str, list[int]] = {}
    counts: dict[str, int] = {}
    with Reader(bag) as reader:
        topics = {c.topic for c in reader.connections}
        for key in (*SIM_TOPICS, "joint_commands"):
            assert contract.topic(key) in topics, (key, sorted(topics))
        wanted = [
            c
            for c in reader.connections
            if c.topic in (contract.topic("joint_states"), contract.topic("joint_commands"))
        ]
        for conn, _t, raw in reader.messages(connections=wanted):
            msg = typestore.deserialize_cdr(raw, conn.msgtype)
            stamps.setdefault(conn.topic, []).append(stamp_ns(msg.header.stamp))
        for c in reader.connections:
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
    for key in ("joint_states", "joint_commands"):
        st = np.array(sorted(stamps[contract.topic(key)]))
        assert PERIODS - EDGE <= len(st) <= PERIODS + 1 + EDGE, (key, len(st))
        assert len(np.unique(st)) == len(st), f"duplicate stamps on {key}"
        gaps = np.diff(st)
        assert np.all(gaps == PERIOD_NS), f"{key}: missing periods at {st[:-1][gaps != PERIOD_NS]}"
    for key in ("imu", "bench_imu", "bench_joint_states", "clock"):
        assert counts[contract.topic(key)] >= PERIODS - EDGE, (key, counts)


# -------------------------------------------------------------------------------------------
# (a) the closed loop reproduces evaluate's EG group, and the bag is complete
# -------------------------------------------------------------------------------------------
def test_closed_loop_matches_evaluate_and_records_every_period(ros, policy_path, tmp_path):
    from doggo_sim.experiments.evaluate import RunSpec, run_one

    seed = 0
    bag = tmp_path / "bag"
    tm_json = tmp_path / "tilt_monitor.json"
    sim_json = tmp_path / "sim_node.json"
    recorder = ros.start("doggo_policy", "record", output=str(bag), use_sim_time=True)
    ros.start("doggo_policy", "tilt_monitor", summary_json=str(tm_json), warmup_s=0.0)
    ros.start(
        "doggo_policy",
        "balance",
        policy=str(policy_path),
        lockstep=True,
        use_sim_time=True,
        recover_periods=1,  # no extra nominal periods at start: the same actions as evaluate
    )
    # sim_node cannot see whether the recorder has matched balance's /joint_commands publisher
    # (with a fixed 1 s delay instead, a fresh-clone CI run lost the first 330 commands): the
    # recorder logs its matches, so the sim starts only after that one.
    deadline = time.monotonic() + 60.0
    matched = f"matched {contract.topic('joint_commands')}: 1 publisher(s)"
    while matched not in recorder.log():
        assert time.monotonic() < deadline, recorder.log()[-3000:]
        time.sleep(0.05)
    sim = ros.start(
        "doggo_sim",
        "sim_node",
        delta_deg_s=100.0,
        epsilon_deg=90.0,
        seed=seed,
        lockstep=True,
        duration_s=SIM_SECONDS,
        startup_timeout_s=30.0,
        wait_for_nodes=["balance", "record", "tilt_monitor"],
        start_delay_s=0.5,  # balance -> recorder is matched (above); the sim's own topics too
        summary_json=str(sim_json),
    )
    # The in-process reference runs while the node processes start up.
    ref = run_one(RunSpec(100.0, 90.0, "EG", seed, SIM_SECONDS, policy=str(policy_path)))
    assert sim.wait(timeout=90.0) == 0, sim.tail()
    for p in ros.processes[:3]:
        assert p.stop().returncode == 0, p.tail()

    s = json.loads(sim_json.read_text())
    assert s["periods"] == PERIODS and s["falls"] == 0, s
    assert s["lockstep_timeouts"] == 0 and s["bad_commands"] == 0, s
    # Ground truth inside the sim: the same trajectory as evaluate (same noise, same actions).
    assert s["mean_tilt_robot_deg"] == pytest.approx(ref.mean_tilt_deg, rel=0.02), (s, ref)
    assert s["mean_tilt_bench_deg"] == pytest.approx(ref.mean_bench_tilt_deg, rel=1e-3)
    # eta_PF over DDS (tilt_monitor from /imu/data + /bench/imu) vs evaluate in-process.
    tm = json.loads(tm_json.read_text())
    assert tm["pairs"] >= PERIODS - EDGE, tm
    assert ref.eta_pf is not None and tm["eta_pf_percent"] is not None
    print(
        f"eta_PF over DDS {tm['eta_pf_percent']:.3f} % vs in-process EG {ref.eta_pf:.3f} %; "
        f"robot tilt in-sim {s['mean_tilt_robot_deg']:.6f} deg vs {ref.mean_tilt_deg:.6f} deg; "
        f"{s['periods_per_s']:.0f} lockstep periods/s"
    )
    assert abs(tm["eta_pf_percent"] - ref.eta_pf) < 2.0, (tm, ref)

    _check_bag_records_every_period(bag)
    _check_the_rig_loop_reads_the_bag(bag, policy_path, tm, ref, tmp_path)


def _check_the_rig_loop_reads_the_bag(bag: Path, policy: Path, tm: dict, ref, tmp: Path) -> None:
    """The recorder's bag, written over DDS, through the rig-data loop (docs/rig.md, section 8):
    ``analyze`` gives the tilts the monitor saw over DDS and evaluate saw in process (0.05 deg:
    the issue's bound), and ``replay`` on the sim's own model stays near the recorded trunk.
    The run's 5 % observation noise is not replayed, and at 0.27 deg of mean tilt the trunk's
    wiggle is mostly that noise's (correlation about 0.5 here), so the bound is on the size of
    the difference (0.12 deg RMS and 0.6 pp seen) rather than on its shape."""
    from doggo_sim.rig_data.analyze import main as analyze
    from doggo_sim.rig_data.bag_reader import read_bag
    from doggo_sim.rig_data.replay import replay_report
    from doggo_sim.rig_data.sim_params import SimParams
    from doggo_sim.rig_data.sim_run import policy_controller

    out = tmp / "analysis"
    assert analyze([str(bag), "--skip-s", "0", "--out-dir", str(out), "--no-figures"]) == 0
    tilts = json.loads((out / "analysis.json").read_text())["bags"][0]["tilts"]
    assert tilts["robot"]["mean_deg"] == pytest.approx(tm["mean_tilt_robot_deg"], abs=0.05)
    assert tilts["robot"]["mean_deg"] == pytest.approx(ref.mean_tilt_deg, abs=0.05)
    assert tilts["bench"]["mean_deg"] == pytest.approx(ref.mean_bench_tilt_deg, abs=0.05)
    gap = replay_report(read_bag(bag), SimParams(), policy_controller(str(policy)), 0.5)
    assert gap["tilt_rms_diff_rad"] < math.radians(0.25), gap
    assert abs(gap["eta_pf_diff_pp"]) < 2.0, gap


# -------------------------------------------------------------------------------------------
# (b) lockstep without a controller: timeouts are counted and reported, never silent
# -------------------------------------------------------------------------------------------
def test_lockstep_timeouts_are_reported(ros):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    statuses: list[tuple[int, str, dict[str, str]]] = []
    js_stamps: list[int] = []
    ros.node.create_subscription(
        DiagnosticArray,
        contract.topic("diagnostics"),
        lambda m: statuses.extend(diag_values(m)),
        50,
    )
    ros.node.create_subscription(
        JointState,
        contract.topic("joint_states"),
        lambda m: js_stamps.append(stamp_ns(m.header.stamp)),
        ros_util.CONTROL_QOS,
    )
    sim = ros.start(
        "doggo_sim",
        "sim_node",
        lockstep=True,
        lockstep_timeout_s=0.05,
        startup_timeout_s=0.5,
        diagnostics_period_s=0.2,
    )

    def reported() -> bool:
        return any(
            lvl == ros_util.WARN and "lockstep timeouts" in msg and int(v["lockstep_timeouts"]) >= 5
            for lvl, msg, v in statuses
        )

    ros.spin_until(reported, 30.0, "a WARN status with lockstep timeouts on /diagnostics")
    # This node's /joint_states subscription may match after the sim started: see 5 periods.
    ros.spin_until(lambda: len(js_stamps) >= 5, 10.0, "5 /joint_states periods")
    assert sim.stop().returncode == 0, sim.tail()
    # The sim kept going one period per timeout, applying the previous (here: nominal) command.
    st = np.array(js_stamps)
    assert len(st) >= 5 and np.all(np.diff(st) == PERIOD_NS)
    assert "lockstep timeout" in sim.log()


# -------------------------------------------------------------------------------------------
# (c) bench parameters change while running (what `ros2 param set` does)
# -------------------------------------------------------------------------------------------
def test_epsilon_change_at_run_time_changes_the_bench_tilt(ros):
    from sensor_msgs.msg import Imu, JointState

    tilts: list[tuple[int, float]] = []
    js_stamps: list[int] = []

    def on_bench(m: Imu) -> None:
        o = m.orientation
        tilts.append((stamp_ns(m.header.stamp), metrics.tilt_from_quaternion((o.x, o.y, o.z, o.w))))

    ros.node.create_subscription(Imu, contract.topic("bench_imu"), on_bench, ros_util.CONTROL_QOS)
    ros.node.create_subscription(
        JointState,
        contract.topic("joint_states"),
        lambda m: js_stamps.append(stamp_ns(m.header.stamp)),
        ros_util.CONTROL_QOS,
    )
    # epsilon = 0: the three actuators move in phase, the platform only heaves (no tilt).
    ros.start("doggo_sim", "sim_node", lockstep=False, epsilon_deg=0.0, startup_timeout_s=0.5)
    ros.spin_until(lambda: len(tilts) >= 80, 30.0, "bench IMU samples at epsilon 0")
    before = max(t for _, t in tilts[-60:])
    assert math.degrees(before) < 0.5, math.degrees(before)

    (bad,) = ros.set_parameters("sim_node", amplitude_m=0.5)  # beyond the stroke limit: refused
    assert not bad.successful and "stroke limit" in bad.reason
    (res,) = ros.set_parameters("sim_node", epsilon_deg=90.0)
    assert res.successful, res.reason
    changed_at = max(s for s, _ in tilts)
    ros.spin_until(
        lambda: sum(1 for s, _ in tilts if s > changed_at) >= 150, 30.0, "samples at epsilon 90"
    )
    after = [t for s, t in tilts if s > changed_at + 20 * PERIOD_NS]
    assert math.degrees(float(np.mean(after))) > 3.0, math.degrees(float(np.mean(after)))
    # Applied to the running world: sim time continuous, no reset (no settle jump).
    st = np.array(sorted(set(js_stamps)))
    assert np.all(np.diff(st) == PERIOD_NS)


# -------------------------------------------------------------------------------------------
# (d) ~/reset starts a new episode from the nominal pose
# -------------------------------------------------------------------------------------------
def test_reset_service_restarts_the_episode(ros):
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger

    nominal = contract.nominal_array()
    offset = np.array([0.25, -0.25] * len(contract.LEG_NAMES))  # legs extended: gamma + 0.25
    states: list[tuple[int, np.ndarray]] = []
    ros.node.create_subscription(
        JointState,
        contract.topic("joint_states"),
        lambda m: states.append((stamp_ns(m.header.stamp), np.array(m.position))),
        ros_util.CONTROL_QOS,
    )
    cmd_pub = ros.node.create_publisher(
        JointState, contract.topic("joint_commands"), ros_util.CONTROL_QOS
    )
    ros.start("doggo_sim", "sim_node", lockstep=False, startup_timeout_s=10.0)
    ros.spin_until(lambda: len(states) > 5, 30.0, "/joint_states")
    rest = states[-1][1]  # the settled stand, before any command

    target = nominal + offset
    deadline = time.monotonic() + 20.0

    def send() -> None:
        msg = JointState(name=list(contract.JOINT_NAMES), position=target.tolist())
        msg.header.stamp = ros.node.get_clock().now().to_msg()
        cmd_pub.publish(msg)

    while np.abs(states[-1][1] - target).mean() > 0.08:
        assert time.monotonic() < deadline, f"joints never reached the command: {states[-1][1]}"
        send()
        ros.spin_for(0.02)
    assert np.abs(states[-1][1] - nominal).mean() > 0.15
    ros.spin_for(0.3)  # let the last commands land before the reset request

    client = ros.node.create_client(Trigger, "/sim_node/reset")
    last_before = states[-1][0]
    res = ros.call(client, Trigger.Request())
    assert res.success, res.message
    ros.spin_until(
        lambda: sum(1 for s, _ in states if s > last_before) >= 40, 30.0, "states after reset"
    )
    st = np.array([s for s, _ in states])
    jumps = np.flatnonzero(np.diff(st) != PERIOD_NS)
    # A new episode: sim time jumped once, by the settle period, and the robot stands at
    # nominal, holding it (the old command is not carried into the new episode).
    assert len(jumps) == 1 and st[jumps[0] + 1] - st[jumps[0]] >= 0.4e9, np.diff(st)[jumps]
    before, after = states[: jumps[0] + 1], states[jumps[0] + 1 :]
    assert np.abs(before[-1][1] - nominal).mean() > 0.15
    assert len(after) >= 30
    # Holding nominal, the legs sag under the robot's weight (the rig's 5.73 N·m/rad joints: up to
    # 0.12 rad per joint): the new episode stands as the first one did before any command.
    for _, q in after:
        assert np.abs(q - rest).mean() < 0.03, (q, rest)
