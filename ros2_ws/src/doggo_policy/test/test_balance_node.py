"""The balance node over real DDS: a fake-physics publisher in the test, the node as a process."""

from __future__ import annotations

import math
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.time import Time
from sensor_msgs.msg import Imu, JointState
from torch import nn

from doggo_policy import balance_node, contract, policy_file, ros_util
from doggo_policy.orientation import remove_yaw

MODULE = "doggo_policy.balance_node"
NOMINAL = contract.nominal_array()
LOWER = np.array(contract.JOINT_LOWER_RAD)
UPPER = np.array(contract.JOINT_UPPER_RAD)


class TrapActor(nn.Module):
    """A random DeterministicActor whose output leaves the limits when effort[0] > 1000."""

    def __init__(self, actor: nn.Module) -> None:
        super().__init__()
        self.actor = actor

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        e = obs[:, 16:17]
        gate = (e > 1000.0).to(obs.dtype)
        return self.actor(obs) + gate * e * 1e10


class FakePhysics:
    """Publishes /imu/data + /joint_states, collects /joint_commands and /diagnostics."""

    def __init__(self, ros) -> None:
        self.ros = ros
        node = ros.node
        qos = ros_util.CONTROL_QOS
        self.imu_pub = node.create_publisher(Imu, contract.topic("imu"), qos)
        self.js_pub = node.create_publisher(JointState, contract.topic("joint_states"), qos)
        self.commands: list[JointState] = []
        self.by_stamp: dict[int, np.ndarray] = {}
        self.diagnostics: list[tuple[int, str, dict[str, str]]] = []
        self.subs = [
            node.create_subscription(JointState, contract.topic("joint_commands"), self._cmd, qos),
            node.create_subscription(
                DiagnosticArray, contract.topic("diagnostics"), self._diag, 50
            ),
        ]
        rng = np.random.default_rng(7)
        self.positions = NOMINAL + rng.uniform(-0.2, 0.2, 8)
        self.velocities = rng.uniform(-2.0, 2.0, 8)
        self.efforts = rng.uniform(-1.5, 1.5, 8)
        a = math.radians(5.0)
        self.quat = np.array([math.sin(a / 2) * 0.6, math.sin(a / 2) * 0.8, 0.0, math.cos(a / 2)])

    def _cmd(self, msg: JointState) -> None:
        self.commands.append(msg)
        key = Time.from_msg(msg.header.stamp).nanoseconds
        self.by_stamp[key] = np.array(msg.position)

    def _diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name.startswith("balance"):
                values = {kv.key: kv.value for kv in st.values}
                self.diagnostics.append((st.level[0], st.message, values))

    def wait_connected(self) -> None:
        self.ros.spin_until(
            lambda: (
                self.imu_pub.get_subscription_count() > 0
                and self.js_pub.get_subscription_count() > 0
                and all(sub.get_publisher_count() > 0 for sub in self.subs)
            ),
            timeout=20.0,
            what="balance node discovery",
        )
        # Handshake: the node's writers may match our readers later than ours match its readers.
        # Stale pairs keep the node in safe hold; wait for a command and a diagnostics message.
        end = time.monotonic() + 20.0
        while not (self.commands and self.diagnostics):
            assert time.monotonic() < end, "no command / diagnostics from the balance node"
            self.publish(age_s=1.0)
            self.ros.spin_for(0.02)
        self.ros.spin_for(0.05)

    def publish(
        self,
        *,
        age_s: float = 0.0,
        positions: np.ndarray | None = None,
        velocities: np.ndarray | None = None,
        efforts: np.ndarray | None = None,
        quat: np.ndarray | None = None,
        names: list[str] | None = None,
    ) -> int:
        """Publish one IMU + JointState pair; joints in reversed order. Returns stamp ns."""
        now = self.ros.node.get_clock().now().nanoseconds - int(age_s * 1e9)
        stamp = Time(nanoseconds=now).to_msg()
        imu = Imu()
        imu.header.stamp = stamp
        imu.header.frame_id = contract.IMU_FRAME_ID
        q = self.quat if quat is None else quat
        imu.orientation.x, imu.orientation.y, imu.orientation.z, imu.orientation.w = map(float, q)
        js = JointState()
        js.header.stamp = stamp
        order = list(reversed(range(8)))
        arrays = [
            self.positions if positions is None else positions,
            self.velocities if velocities is None else velocities,
            self.efforts if efforts is None else efforts,
        ]
        js.name = [contract.JOINT_NAMES[i] for i in order] if names is None else names
        js.position, js.velocity, js.effort = (
            [float(a[i]) for i in order if i < len(a)] for a in arrays
        )
        self.imu_pub.publish(imu)
        self.js_pub.publish(js)
        return now

    def exchange(self, **kwargs) -> np.ndarray:
        """Lockstep: publish one pair and wait for the command stamped like it."""
        stamp = self.publish(**kwargs)
        self.ros.spin_until(lambda: stamp in self.by_stamp, timeout=5.0, what="lockstep command")
        return self.by_stamp[stamp]

    def expected(self, policy, **overrides) -> np.ndarray:
        p = overrides.get("positions", self.positions)
        v = overrides.get("velocities", self.velocities)
        e = overrides.get("efforts", self.efforts)
        q = overrides.get("quat", self.quat)
        obs = np.concatenate([p, v, e, remove_yaw(q)]).astype(np.float32)
        return np.array(contract.clamp_joint_targets(policy(obs.tolist())))

    def wait_diag(self, level: int, text: str, start: int = 0) -> dict[str, str]:
        def found() -> bool:
            return any(lv == level and text in m for lv, m, _ in self.diagnostics[start:])

        self.ros.spin_until(found, timeout=5.0, what=f"diagnostics level {level} '{text}'")
        return next(v for lv, m, v in self.diagnostics[start:] if lv == level and text in m)

    def assert_all_commands_safe(self) -> None:
        assert self.commands, "no command received"
        for msg in self.commands:
            assert list(msg.name) == list(contract.JOINT_NAMES)
            pos = np.array(msg.position)
            assert pos.shape == (8,)
            assert np.all(np.isfinite(pos)), pos
            assert np.all(pos >= LOWER) and np.all(pos <= UPPER), pos


@pytest.mark.parametrize("executor", ros_util.EXECUTORS)
def test_lockstep_commands_match_policy(ros, random_policy, executor: str) -> None:
    """Each /joint_states gets one command with its stamp = clamp(policy(obs by name))."""
    path, actor = random_policy
    policy = policy_file.load_policy(path)
    ros.start(
        MODULE,
        policy=path,
        lockstep=True,
        recover_periods=3,
        diagnostics_period_s=0.2,
        executor=executor,
    )
    phys = FakePhysics(ros)
    phys.wait_connected()
    for _ in range(2):  # the node starts in safe hold and needs 3 healthy periods
        np.testing.assert_allclose(phys.exchange(), NOMINAL, atol=1e-9)
    expected = phys.expected(policy)
    assert np.max(np.abs(expected - NOMINAL)) > 1e-3  # the random policy is not a no-op
    eager = actor(
        torch.tensor(
            np.concatenate([phys.positions, phys.velocities, phys.efforts, remove_yaw(phys.quat)]),
            dtype=torch.float32,
        ).reshape(1, -1)
    )
    np.testing.assert_allclose(expected, eager.detach().numpy().reshape(-1), atol=1e-5)
    rng = np.random.default_rng(3)
    for _ in range(5):
        phys.positions = NOMINAL + rng.uniform(-0.3, 0.3, 8)
        got = phys.exchange()
        np.testing.assert_allclose(got, phys.expected(policy), atol=1e-5)
    values = phys.wait_diag(ros_util.OK, "running policy")
    assert values["state"] == "RUN"
    ros.spin_until(
        lambda: any(math.isfinite(float(v["latency_p50_ms"])) for *_, v in phys.diagnostics),
        timeout=5.0,
        what="latency in diagnostics",
    )
    lat = next(v for *_, v in reversed(phys.diagnostics) if v["latency_p50_ms"] != "nan")
    assert 0.0 < float(lat["latency_p50_ms"]) <= float(lat["latency_p99_ms"]) < 1000.0
    phys.assert_all_commands_safe()
    rc, _, err = ros.processes[0].stop(signal.SIGINT)
    assert rc == 0, err


def test_bad_inputs_enter_and_leave_safe_hold(ros, tmp_path: Path) -> None:
    """Every bad input -> nominal hold + ERROR with the reason; N healthy periods -> policy again."""
    torch.manual_seed(5)
    path = tmp_path / "trap.pt"
    policy_file.save_policy(TrapActor(policy_file.DeterministicActor(hidden=(32,))), path)
    policy = policy_file.load_policy(path)
    n_recover = 3
    ros.start(
        MODULE,
        policy=path,
        lockstep=True,
        recover_periods=n_recover,
        max_tilt_deg=35.0,
        diagnostics_period_s=0.2,
    )
    phys = FakePhysics(ros)
    phys.wait_connected()
    for _ in range(n_recover):
        phys.exchange()
    np.testing.assert_allclose(phys.exchange(), phys.expected(policy), atol=1e-5)

    nan_pos = phys.positions.copy()
    nan_pos[2] = math.nan
    inf_vel = phys.velocities.copy()
    inf_vel[5] = math.inf
    a = math.radians(50.0)
    names = [contract.JOINT_NAMES[i] for i in reversed(range(8))]
    injections = [
        ("non-finite joint position", {"positions": nan_pos}),
        ("non-finite joint velocity", {"velocities": inf_vel}),
        ("stale", {"age_s": 0.5}),
        ("in the future", {"age_s": -0.5}),
        ("missing joints", {"names": names[:-1]}),
        ("truncated /joint_states", {"efforts": np.array([])}),
        ("truncated /joint_states", {"positions": phys.positions[:4]}),
        ("trunk tilt 50.0 deg", {"quat": np.array([math.sin(a / 2), 0, 0, math.cos(a / 2)])}),
        ("orientation", {"quat": np.array([math.nan, 0.0, 0.0, 1.0])}),
        ("outside contract limits", {"efforts": np.r_[5000.0, phys.efforts[1:]]}),
        ("non-finite", {"efforts": np.r_[1e30, phys.efforts[1:]]}),
    ]
    for reason, bad in injections:
        start = len(phys.diagnostics)
        np.testing.assert_allclose(phys.exchange(**bad), NOMINAL, atol=1e-9, err_msg=reason)
        values = phys.wait_diag(ros_util.ERROR, reason, start)
        assert values["state"] == "HOLD"
        for _ in range(n_recover - 1):  # healthy but still holding
            np.testing.assert_allclose(phys.exchange(), NOMINAL, atol=1e-9, err_msg=reason)
        phys.wait_diag(ros_util.WARN, "recovering", start)
        np.testing.assert_allclose(phys.exchange(), phys.expected(policy), atol=1e-5)
        phys.wait_diag(ros_util.OK, "running policy", start)
    phys.assert_all_commands_safe()
    rc, _, err = ros.processes[0].stop(signal.SIGTERM)
    assert rc == 0, err


@pytest.mark.parametrize("executor", ros_util.EXECUTORS)
def test_timer_mode_holds_when_inputs_stop(ros, random_policy, executor: str) -> None:
    """Timer mode publishes at the control rate; inputs that stop -> hold; back -> policy."""
    path, _ = random_policy
    policy = policy_file.load_policy(path)
    ros.start(MODULE, policy=path, recover_periods=5, diagnostics_period_s=0.2, executor=executor)
    phys = FakePhysics(ros)
    phys.wait_connected()
    expected = phys.expected(policy)
    timer = ros.node.create_timer(contract.CONTROL_PERIOD_S, lambda: phys.publish())

    def last_is(target: np.ndarray) -> bool:
        return bool(phys.commands) and np.allclose(phys.commands[-1].position, target, atol=1e-5)

    ros.spin_until(lambda: last_is(expected), timeout=5.0, what="policy commands")
    n0, t0 = len(phys.commands), time.monotonic()
    ros.spin_for(0.5)
    rate = (len(phys.commands) - n0) / (time.monotonic() - t0)
    assert 50.0 < rate < 150.0, rate  # nominal 100 Hz, loose for a loaded machine
    start = len(phys.diagnostics)
    timer.cancel()
    ros.spin_until(lambda: last_is(NOMINAL), timeout=2.0, what="safe hold after inputs stop")
    phys.wait_diag(ros_util.ERROR, "stale", start)
    timer.reset()
    ros.spin_until(lambda: last_is(expected), timeout=5.0, what="policy after recovery")
    phys.assert_all_commands_safe()
    rc, _, err = ros.processes[0].stop(signal.SIGINT)
    assert rc == 0, err


def test_parameters_are_read_only_or_applied_on_set(ros, random_policy) -> None:
    """What ``ros2 param set`` does, over DDS: a read-only parameter is refused; an applied one
    takes effect at once, and a bad value or type for it is refused with the reason."""
    path, _ = random_policy
    policy = policy_file.load_policy(path)
    ros.start(MODULE, policy=path, lockstep=True, recover_periods=1, diagnostics_period_s=0.2)
    phys = FakePhysics(ros)
    phys.wait_connected()
    ros.assert_interface(balance_node.INTERFACE)
    np.testing.assert_allclose(phys.exchange(), phys.expected(policy), atol=1e-5)
    read_only = {
        "policy": "/no/such.pt",
        "rate_hz": 50.0,
        "lockstep": False,
        "diagnostics_period_s": 0.5,
        "executor": "single",
    }
    for name, value in read_only.items():
        (res,) = ros.set_parameters("balance", **{name: value})
        assert not res.successful and "read-only" in res.reason, (name, res.reason)
    assert ros.get_parameters("balance", "rate_hz", "lockstep") == [contract.CONTROL_RATE_HZ, True]
    refused = {
        "max_tilt_deg": (120.0, "max_tilt_deg must be in (0, 90] deg"),
        "recover_periods": (0, "recover_periods must be >= 1"),
        "stale_periods": (-1.0, "stale_periods must be a finite number > 0"),
        "wall_timeout_s": (math.nan, "wall_timeout_s must be a finite number >= 0"),
    }
    for name, (value, why) in refused.items():
        (res,) = ros.set_parameters("balance", **{name: value})
        assert not res.successful and why in res.reason, (name, res.reason)
    (res,) = ros.set_parameters("balance", max_tilt_deg="3")  # a STRING for a number
    assert not res.successful and "max_tilt_deg must be a number" in res.reason, res.reason
    # Nothing refused changed anything: the 5 deg trunk still runs the policy.
    np.testing.assert_allclose(phys.exchange(), phys.expected(policy), atol=1e-5)

    start = len(phys.diagnostics)
    (res,) = ros.set_parameters("balance", max_tilt_deg=3)  # an integer is taken for a float
    assert res.successful, res.reason
    assert ros.get_parameters("balance", "max_tilt_deg") == [3]
    np.testing.assert_allclose(phys.exchange(), NOMINAL, atol=1e-9)  # 5 deg > 3 deg: hold
    phys.wait_diag(ros_util.ERROR, "trunk tilt 5.0 deg", start)
    results = ros.set_parameters("balance", max_tilt_deg=35.0, recover_periods=3)
    assert all(r.successful for r in results), [r.reason for r in results]
    for _ in range(2):  # healthy again, but 3 periods to recover now
        np.testing.assert_allclose(phys.exchange(), NOMINAL, atol=1e-9)
    np.testing.assert_allclose(phys.exchange(), phys.expected(policy), atol=1e-5)
    phys.assert_all_commands_safe()
    rc, _, err = ros.processes[0].stop(signal.SIGINT)
    assert rc == 0, err
    assert "max_tilt_deg = 3 (applied)" in err


@pytest.mark.parametrize("kind", ["corrupt", "missing"])
def test_bad_policy_file_exits_with_one_line(ros, tmp_path: Path, kind: str) -> None:
    """A policy that cannot load -> exit code 2 and one clear stderr line, no traceback."""
    path = tmp_path / "bad.pt"
    if kind == "corrupt":
        path.write_bytes(b"PK\x03\x04 definitely not a torch archive" * 50)
    line = _start_fails_with_one_line(ros, policy=path)
    assert line.startswith("balance: cannot start:")
    assert str(path) in line
    assert ("does not exist" if kind == "missing" else "not a readable TorchScript") in line


def test_unknown_executor_exits_with_one_line(ros) -> None:
    """executor:=bogus -> exit code 2 and one line naming the choices."""
    line = _start_fails_with_one_line(ros, executor="bogus")
    assert "executor must be one of events, single" in line and "'bogus'" in line


@pytest.mark.parametrize(
    ("param", "why"),
    [
        ({"max_tilt_deg": "steep"}, "max_tilt_deg must be a number, got 'steep'"),
        ({"recover_periods": 0}, "recover_periods must be >= 1, got 0"),
        ({"rate_hz": 0.0}, "rate_hz must be a finite number > 0, got 0.0"),
    ],
)
def test_bad_parameter_at_start_exits_with_one_line(ros, param: dict, why: str) -> None:
    """A start value of the wrong type or refused by the check -> exit code 2, one line."""
    line = _start_fails_with_one_line(ros, **param)
    assert line.startswith("balance: cannot start:") and why in line, line


def _start_fails_with_one_line(ros, **params: object) -> str:
    """Start the node with ``params``; assert exit code 2 and one stderr line; return it."""
    proc = ros.start(MODULE, **params)
    assert proc.wait(timeout=30) == 2, proc.tail()
    err = proc.stop().stderr
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def test_hold_pose_publishes_nominal_while_the_policy_would_move(ros, random_policy) -> None:
    """``hold_pose:=true`` (the held-joints CG run): healthy inputs, RUN, the nominal pose only."""
    path, _ = random_policy
    policy = policy_file.load_policy(path)
    ros.start(MODULE, policy=path, lockstep=True, recover_periods=1, diagnostics_period_s=0.2,
              hold_pose=True)  # fmt: skip
    phys = FakePhysics(ros)
    phys.wait_connected()
    for _ in range(5):
        np.testing.assert_allclose(phys.exchange(), NOMINAL, atol=1e-12)
    assert np.max(np.abs(phys.expected(policy) - NOMINAL)) > 1e-3  # not a no-op policy
    values = phys.wait_diag(ros_util.OK, "running policy")
    assert values["hold_pose"] == "True" and values["state"] == "RUN"
