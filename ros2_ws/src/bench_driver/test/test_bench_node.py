"""bench_node over DDS with the in-process emulated Due (``emulate:=true``)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import Imu, JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from bench_driver import profiles  # noqa: E402
from bench_driver.bench_node import BenchNode, quaternion_from_roll_pitch  # noqa: E402
from doggo_policy import contract  # noqa: E402
from doggo_policy.metrics import tilt_from_euler, tilt_from_quaternion  # noqa: E402


def test_quaternion_matches_platform_tilt() -> None:
    for roll, pitch in [(0.0, 0.0), (0.05, -0.08), (-0.1, 0.12)]:
        q = quaternion_from_roll_pitch(roll, pitch)
        assert tilt_from_quaternion(q) == pytest.approx(tilt_from_euler(roll, pitch), abs=1e-12)
        assert math.fsum(c * c for c in q) == pytest.approx(1.0)


def test_node_refuses_1200_baud(ros) -> None:
    with pytest.raises(ValueError, match="1200"):
        BenchNode(context=ros.context, parameter_overrides=[Parameter("baud", value=1200)])


class _Probe:
    """A node on the bench topics, spun in one executor with the bench node under test."""

    def __init__(self, context: object, node: BenchNode) -> None:
        self.node = rclpy.create_node("bench_probe", context=context)
        self.js_msgs: list[JointState] = []
        self.imu_msgs: list[Imu] = []
        self.diags: list[DiagnosticArray] = []
        topic = contract.topic
        self.node.create_subscription(
            JointState, topic("bench_joint_states"), self.js_msgs.append, 10
        )
        self.node.create_subscription(Imu, topic("bench_imu"), self.imu_msgs.append, 10)
        self.node.create_subscription(DiagnosticArray, topic("diagnostics"), self.diags.append, 10)
        self.ex = SingleThreadedExecutor(context=context)
        self.ex.add_node(node)
        self.ex.add_node(self.node)

    def spin_until(self, cond: Callable[[], bool], timeout: float = 8.0) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end and not cond():
            self.ex.spin_once(timeout_sec=0.02)
        return cond()


def _check_topics(probe: _Probe) -> None:
    """Moving bench joint states, and Gyro B's orientation consistent with its accelerations."""
    js_msgs, imu_msgs = probe.js_msgs, probe.imu_msgs
    moving = lambda: any(max(abs(v) for v in m.velocity) > 1e-3 for m in js_msgs[-5:])  # noqa: E731
    assert probe.spin_until(lambda: len(imu_msgs) > 60 and moving()), (len(js_msgs), len(imu_msgs))
    js = js_msgs[-1]
    assert list(js.name) == list(contract.BENCH_ACTUATOR_NAMES)
    assert len(js.position) == 3 and len(js.velocity) == 3
    imu = imu_msgs[-1]
    assert imu.header.frame_id == contract.BENCH_IMU_FRAME_ID
    assert imu.orientation_covariance[0] > 0.0  # homed: orientation provided
    q = (imu.orientation.x, imu.orientation.y, imu.orientation.z, imu.orientation.w)
    # Specific force: |f| = g + z'' along the normal; z'' averages out over 20 samples.
    norms = [
        math.sqrt(
            m.linear_acceleration.x**2 + m.linear_acceleration.y**2 + m.linear_acceleration.z**2
        )
        for m in imu_msgs[-20:]
    ]
    assert sum(norms) / len(norms) == pytest.approx(9.81, abs=0.3)
    g = imu.linear_acceleration
    tilt_acc = math.acos(g.z / math.sqrt(g.x**2 + g.y**2 + g.z**2))
    assert tilt_from_quaternion(q) == pytest.approx(tilt_acc, abs=math.radians(1.0))


def _check_diagnostics(probe: _Probe) -> None:
    """The link's status on /diagnostics: ready, with the decoder's counters."""
    diags = probe.diags
    assert probe.spin_until(
        lambda: any(s.message.startswith("Due") for d in diags for s in d.status)
    )
    values = {kv.key: kv.value for kv in diags[-1].status[0].values}
    assert values["link_state"] == "ready" and "bad_crc" in values


def _check_live_profile_changes(node: BenchNode, probe: _Probe) -> None:
    """Invalid profile changes are refused with a reason, valid ones reach the Due."""
    for name, value, why in (
        ("amplitude_m", 0.15, "stroke limit"),  # beyond the switches' stroke
        ("random_tilt_deg", 20.0, "random_tilt_deg"),
        ("ramp_limit_deg", 45.0, "reach"),
    ):
        res = node.set_parameters([Parameter(name, value=value)])[0]
        assert not res.successful and why in res.reason, (name, res.reason)
    res = node.set_parameters([Parameter("disturbance", value="wobble")])[0]
    assert not res.successful and "mode" in res.reason
    res = node.set_parameters([Parameter("baud", value=1200)])[0]
    assert not res.successful
    res = node.set_parameters([Parameter("delta_deg_s", value=50.0)])[0]
    assert res.successful
    assert node.cfg.delta_deg_s == 50.0
    emu = node.emulator
    assert probe.spin_until(lambda: emu.profile.get("delta_deg_s") == pytest.approx(50.0), 2.0)


def _check_stop_service(node: BenchNode, probe: _Probe) -> None:
    """~/stop through the service brings the Due to IDLE."""
    cli = probe.node.create_client(Trigger, "/bench_node/stop")
    assert cli.wait_for_service(timeout_sec=2.0)
    fut = cli.call_async(Trigger.Request())
    # The service blocks on the Due's ACK, which the link thread delivers meanwhile.
    assert probe.spin_until(lambda: fut.done(), 3.0)
    assert fut.result().success, fut.result().message
    assert probe.spin_until(lambda: node.emulator.state == profiles_state("IDLE"), 2.0)


def _check_hung_due_is_an_error(node: BenchNode, probe: _Probe) -> None:
    """A Due whose loop hangs with the port open: telemetry stale is an ERROR."""
    emu = node.emulator
    emu.watchdog_s = 5.0  # keep it hung (no reset) for the check
    emu.stall_usb_in()

    def stale() -> bool:
        return any(
            s.level == DiagnosticStatus.ERROR and s.message.startswith("telemetry stale")
            for d in probe.diags[-2:]
            for s in d.status
        )

    assert probe.spin_until(stale, 3.0)


def test_node_publishes_bench_topics_over_dds(ros) -> None:
    node = BenchNode(
        context=ros.context,
        parameter_overrides=[
            Parameter("emulate", value=True),
            Parameter("emulator_homing_s", value=0.1),
            Parameter("fade_s", value=0.2),
            Parameter("diagnostics_period_s", value=0.2),
            Parameter("interlock", value=False),  # no rig: test_bench_interlock.py has one
        ],
    )
    probe = _Probe(ros.context, node)
    try:
        _check_topics(probe)
        _check_diagnostics(probe)
        _check_live_profile_changes(node, probe)
        _check_stop_service(node, probe)
        _check_hung_due_is_an_error(node, probe)
        # Link events of both severities (rclpy pins one severity per logging call site).
        node._on_link_event("telemetry back")
        node._on_link_event("lost telemetry from the test")
    finally:
        probe.ex.shutdown()
        node.destroy_node()
        probe.node.destroy_node()


def profiles_state(name: str) -> int:
    from bench_driver import protocol

    return protocol.STATE[name]


def test_setpoint_generator_fades_in_from_start_position() -> None:
    from bench_driver.bench_node import SetpointGenerator

    cfg = profiles.ProfileConfig()
    gen = SetpointGenerator(cfg, fade_s=1.0)
    gen.restart((0.01, 0.0, -0.01))
    assert gen.strokes(0.0) == pytest.approx((0.01, 0.0, -0.01))
    prof = profiles.DisturbanceProfile(cfg)
    assert gen.strokes(1.5) == pytest.approx(prof.strokes(1.5))
    gen.change(cfg.with_updates(amplitude_m=0.01), 2.0)
    assert gen.strokes(2.0) == pytest.approx(prof.strokes(2.0))
    new = profiles.DisturbanceProfile(cfg.with_updates(amplitude_m=0.01))
    assert gen.strokes(3.5) == pytest.approx(new.strokes(3.5))
