"""The ROS 2 node graph in simulation: sim_node, balance, tilt_monitor and record over real DDS.

Every node runs as its own process started from the colcon install space (what ``ros2 run``
starts), each test in its own ROS domain.  Build first: ``scripts/setup.sh``.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from conftest import child_env, install_executable
from doggo_policy import contract, metrics, ros_util

SIM_SECONDS = 20.0
PERIODS = int(round(SIM_SECONDS * contract.CONTROL_RATE_HZ))
PERIOD_NS = int(round(contract.CONTROL_PERIOD_S * 1e9))
#: Startup / shutdown edge tolerated on the recorded control periods.
EDGE = 5
SIM_TOPICS = ("clock", "joint_states", "imu", "bench_imu", "bench_joint_states", "diagnostics")


def _arg(value: object) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, list | tuple):
        return "[" + ",".join(_arg(v) for v in value) + "]"
    return str(value)


class NodeProc:
    """One node process from the install space; output goes to a log file."""

    def __init__(self, pkg: str, exe: str, params: dict[str, object], log_dir: Path) -> None:
        args = [str(install_executable(pkg, exe)), "--ros-args"]
        for k, v in params.items():
            args += ["-p", f"{k}:={_arg(v)}"]
        self.name = exe
        self.log_path = log_dir / f"{exe}.log"
        self._log = self.log_path.open("w")
        self.proc = subprocess.Popen(
            args, env=child_env(), stdout=self._log, stderr=subprocess.STDOUT, cwd=log_dir
        )

    def log(self) -> str:
        """Everything the process printed so far."""
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def wait(self, timeout: float) -> int:
        """Wait for exit; fail the test (with the log) if it runs past ``timeout``."""
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.stop()
            pytest.fail(f"{self.name} still running after {timeout} s:\n{self.log()[-3000:]}")

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT, then SIGKILL if it does not exit within ``timeout``."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode


class Graph:
    """The test's own rclpy node in the test's domain, plus the node processes it started."""

    def __init__(self, domain: int, log_dir: Path) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("closed_loop_test", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.log_dir = log_dir
        self.procs: list[NodeProc] = []

    def start(self, pkg: str, exe: str, **params: object) -> NodeProc:
        proc = NodeProc(pkg, exe, params, self.log_dir)
        self.procs.append(proc)
        return proc

    def spin_until(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        """Spin until ``predicate()``; fail with the node logs after ``timeout`` s."""
        end = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > end:
                logs = "\n".join(f"--- {p.name}:\n{p.log()[-2000:]}" for p in self.procs)
                pytest.fail(f"timed out after {timeout} s waiting for {what}\n{logs}")
            for p in self.procs:
                if p.proc.poll() is not None:
                    pytest.fail(f"{p.name} exited rc={p.proc.returncode}:\n{p.log()[-3000:]}")
            self.executor.spin_once(timeout_sec=0.01)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def call(self, client, request, timeout: float = 10.0):
        """Call a service and spin until the answer comes."""
        self.spin_until(lambda: client.service_is_ready(), timeout, f"service {client.srv_name}")
        future = client.call_async(request)
        self.spin_until(future.done, timeout, f"answer of {client.srv_name}")
        return future.result()

    def close(self) -> None:
        for p in self.procs:
            p.stop(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


@pytest.fixture
def graph(ros_domain: int, tmp_path: Path) -> Iterator[Graph]:
    g = Graph(ros_domain, tmp_path)
    try:
        yield g
    finally:
        g.close()


@pytest.fixture
def policy_path(tmp_path: Path) -> Path:
    """The bundled policy if one exists, else a small-random-weight actor (holds near nominal)."""
    from doggo_policy import policy_file

    bundled = policy_file.bundled_policy_path()
    if bundled.is_file():
        return bundled
    import torch

    torch.manual_seed(0)
    actor = policy_file.DeterministicActor(hidden=(64, 64))
    with torch.no_grad():
        for prm in actor.parameters():
            prm.normal_(0.0, 0.02)
    path = tmp_path / "small_random_policy.pt"
    policy_file.save_policy(actor, path, {"test": "small random weights"})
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


# -------------------------------------------------------------------------------------------
# (a) the closed loop reproduces evaluate's EG group, and the bag is complete
# -------------------------------------------------------------------------------------------
def test_closed_loop_matches_evaluate_and_records_every_period(graph, policy_path, tmp_path):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    from doggo_sim.experiments.evaluate import RunSpec, run_one

    seed = 0
    bag = tmp_path / "bag"
    tm_json = tmp_path / "tilt_monitor.json"
    sim_json = tmp_path / "sim_node.json"
    recorder = graph.start("doggo_policy", "record", output=str(bag), use_sim_time=True)
    graph.start("doggo_policy", "tilt_monitor", summary_json=str(tm_json), warmup_s=0.0)
    graph.start(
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
    sim = graph.start(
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
    assert sim.wait(timeout=90.0) == 0, sim.log()[-3000:]
    for p in graph.procs[:3]:
        assert p.stop() == 0, p.log()[-3000:]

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

    # The bag: every topic the sim publishes, every control period on the control topics.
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
# (b) lockstep without a controller: timeouts are counted and reported, never silent
# -------------------------------------------------------------------------------------------
def test_lockstep_timeouts_are_reported(graph):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    statuses: list[tuple[int, str, dict[str, str]]] = []
    js_stamps: list[int] = []
    graph.node.create_subscription(
        DiagnosticArray,
        contract.topic("diagnostics"),
        lambda m: statuses.extend(diag_values(m)),
        50,
    )
    graph.node.create_subscription(
        JointState,
        contract.topic("joint_states"),
        lambda m: js_stamps.append(stamp_ns(m.header.stamp)),
        ros_util.CONTROL_QOS,
    )
    sim = graph.start(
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

    graph.spin_until(reported, 30.0, "a WARN status with lockstep timeouts on /diagnostics")
    # This node's /joint_states subscription may match after the sim started: see 5 periods.
    graph.spin_until(lambda: len(js_stamps) >= 5, 10.0, "5 /joint_states periods")
    assert sim.stop() == 0
    # The sim kept going one period per timeout, applying the previous (here: nominal) command.
    st = np.array(js_stamps)
    assert len(st) >= 5 and np.all(np.diff(st) == PERIOD_NS)
    assert "lockstep timeout" in sim.log()


# -------------------------------------------------------------------------------------------
# (c) bench parameters change while running (what `ros2 param set` does)
# -------------------------------------------------------------------------------------------
def test_epsilon_change_at_run_time_changes_the_bench_tilt(graph):
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from sensor_msgs.msg import Imu, JointState

    tilts: list[tuple[int, float]] = []
    js_stamps: list[int] = []

    def on_bench(m: Imu) -> None:
        o = m.orientation
        tilts.append((stamp_ns(m.header.stamp), metrics.tilt_from_quaternion((o.x, o.y, o.z, o.w))))

    graph.node.create_subscription(Imu, contract.topic("bench_imu"), on_bench, ros_util.CONTROL_QOS)
    graph.node.create_subscription(
        JointState,
        contract.topic("joint_states"),
        lambda m: js_stamps.append(stamp_ns(m.header.stamp)),
        ros_util.CONTROL_QOS,
    )
    # epsilon = 0: the three actuators move in phase, the platform only heaves (no tilt).
    graph.start("doggo_sim", "sim_node", lockstep=False, epsilon_deg=0.0, startup_timeout_s=0.5)
    graph.spin_until(lambda: len(tilts) >= 80, 30.0, "bench IMU samples at epsilon 0")
    before = max(t for _, t in tilts[-60:])
    assert math.degrees(before) < 0.5, math.degrees(before)

    client = graph.node.create_client(SetParameters, "/sim_node/set_parameters")

    def set_param(name: str, value: float):
        req = SetParameters.Request()
        req.parameters = [
            ParameterMsg(
                name=name,
                value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value),
            )
        ]
        return graph.call(client, req).results[0]

    bad = set_param("amplitude_m", 0.5)  # beyond the stroke limit: rejected with the reason
    assert not bad.successful and "stroke limit" in bad.reason
    res = set_param("epsilon_deg", 90.0)
    assert res.successful, res.reason
    changed_at = max(s for s, _ in tilts)
    graph.spin_until(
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
def test_reset_service_restarts_the_episode(graph):
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger

    nominal = contract.nominal_array()
    offset = np.array([0.25, -0.25] * len(contract.LEG_NAMES))  # legs extended: gamma + 0.25
    states: list[tuple[int, np.ndarray]] = []
    graph.node.create_subscription(
        JointState,
        contract.topic("joint_states"),
        lambda m: states.append((stamp_ns(m.header.stamp), np.array(m.position))),
        ros_util.CONTROL_QOS,
    )
    cmd_pub = graph.node.create_publisher(
        JointState, contract.topic("joint_commands"), ros_util.CONTROL_QOS
    )
    graph.start("doggo_sim", "sim_node", lockstep=False, startup_timeout_s=10.0)
    graph.spin_until(lambda: len(states) > 5, 30.0, "/joint_states")
    rest = states[-1][1]  # the settled stand, before any command

    target = nominal + offset
    deadline = time.monotonic() + 20.0

    def send() -> None:
        msg = JointState(name=list(contract.JOINT_NAMES), position=target.tolist())
        msg.header.stamp = graph.node.get_clock().now().to_msg()
        cmd_pub.publish(msg)

    while np.abs(states[-1][1] - target).mean() > 0.08:
        assert time.monotonic() < deadline, f"joints never reached the command: {states[-1][1]}"
        send()
        graph.spin_for(0.02)
    assert np.abs(states[-1][1] - nominal).mean() > 0.15
    graph.spin_for(0.3)  # let the last commands land before the reset request

    client = graph.node.create_client(Trigger, "/sim_node/reset")
    last_before = states[-1][0]
    res = graph.call(client, Trigger.Request())
    assert res.success, res.message
    graph.spin_until(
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
