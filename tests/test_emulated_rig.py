"""The emulated rig: unchanged hardware nodes on device emulators whose physics is PyBullet.

1. Fast, in-process (no policy): the sim-backed ODrive plants and the real driver agree.  The
   robot is on a stand (trunk fixed, legs free); joint targets go out on /joint_commands
   through ``odrive_node`` (bridge, conversions, emulated fibre tree, plant) into the world;
   the world's joints must reach them, and /joint_states must report the world's positions
   and the sign and size of its link torques, for a config with directions -1 and non-zero
   zero offsets.  The same check run on deliberately broken plants (Iq sign flipped, command
   direction flipped) must fail: the check can tell.
2. Processes from the install space (the root ``conftest.py``'s ``ros`` harness), 30 s at
   delta = 100 deg/s, epsilon = 90 deg, twice: the same control path (``balance`` in timer
   mode at 100 Hz, as on the robot, and ``tilt_monitor``) against ``sim_node`` in real time,
   then against ``emulated_rig``; the rig's η_PF must be within 3 percentage points of
   sim_node's where the emulation kept real time (6 where load starved it: see the test).  The in-process
   lockstep figure (``doggo_sim.experiments.evaluate.run_one``, noise 0) is printed beside
   them.  Policy: ``$DOGGO_TEST_POLICY`` if set, else the bundled policy file; the test is
   skipped when neither exists.

Build first: ``scripts/setup.sh`` from the repository root.
"""

from __future__ import annotations

import json
import math
import os
import threading
import time
from pathlib import Path

import pytest

from conftest import ros_args
from doggo_policy import contract

SIGNED_JOINTS = ("front_left_alpha", "back_left_beta")  #: direction -1, offsets 0.37 / 0.8
MOVES = {"front_left_alpha": 0.30, "back_left_beta": -0.25, "front_right_alpha": 0.2}


# --------------------------------------------------------------------------------------------
# 1. Sim-backed ODrive plant vs driver
# --------------------------------------------------------------------------------------------
def _plant_vs_driver(tmp_path: Path, plant_cls) -> tuple[list[str], dict]:
    """Run the check; return (failures, figures)."""
    import rclpy
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    from doggo_hw.odrive_config import load_config
    from doggo_hw.odrive_node import create_node
    from doggo_policy.ros_util import CONTROL_QOS
    from doggo_sim.emulation.sim_devices import SimRig, odrive_rig, rig_config_yaml

    path = tmp_path / "odrive_rig.yaml"
    # One interpreter lock for physics, board threads and executor: a stall of the whole test
    # process (seen once in a full suite run) also stalls the emulated firmware and tripped
    # the 0.25 s watchdog, which is not what this test checks (the watchdog has its own tests).
    path.write_text(rig_config_yaml(watchdog_timeout_s=2.0))
    config = load_config(path)
    for j in SIGNED_JOINTS:
        ax = config.axis_for(j)
        assert ax.direction == -1 and ax.zero_offset_turns != 0.0, ax
    sim = SimRig(stand=True)
    boards = odrive_rig(sim, config, plant_cls)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = probe = executor = None
    try:
        sim.start()
        node = create_node(
            boards.finder, context=ctx, parameter_overrides=[Parameter("config", value=str(path))]
        )
        probe = rclpy.create_node("plant_probe", context=ctx)
        pub = probe.create_publisher(JointState, contract.topic("joint_commands"), CONTROL_QOS)
        latest: list[JointState] = []
        probe.create_subscription(
            JointState, contract.topic("joint_states"), latest.append, CONTROL_QOS
        )
        executor = MultiThreadedExecutor(num_threads=2, context=ctx)
        executor.add_node(node)
        executor.add_node(probe)
        threading.Thread(target=executor.spin, daemon=True).start()
        targets = list(contract.NOMINAL_POSITIONS)
        for j, d in MOVES.items():
            targets[contract.joint_index(j)] += d
        msg = JointState(name=list(contract.JOINT_NAMES), position=targets)
        t_end = time.monotonic() + 1.5
        while time.monotonic() < t_end:
            pub.publish(msg)
            time.sleep(0.02)
        n_before = len(latest)
        deadline = time.monotonic() + 1.0
        while len(latest) <= n_before and time.monotonic() < deadline:
            pub.publish(msg)
            time.sleep(0.02)
        assert len(latest) > n_before, "no /joint_states from odrive_node"
        js = latest[-1]
        snap = sim.snapshot()
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        for n in (node, probe):
            if n is not None:
                n.destroy_node()
        sim.stop()
        sim.world.close()
        rclpy.try_shutdown(context=ctx)
    return _compare(js, snap, targets)


def _compare(js, snap, targets: list[float]) -> tuple[list[str], dict]:
    """The driver's /joint_states against the sim's joints: (failures, figures)."""
    by_name = dict(zip(js.name, zip(js.position, js.effort, strict=True), strict=True))
    failures = []
    figures = {}
    for i, j in enumerate(contract.JOINT_NAMES):
        pos, eff = by_name[j]
        q, tau = snap.q[i], snap.tau[i]
        figures[j] = {"target": targets[i], "sim_q": q, "js_q": pos, "sim_tau": tau, "js_eff": eff}
        if not (math.isfinite(pos) and math.isfinite(eff)):  # NaN compares False below
            failures.append(f"{j}: /joint_states position {pos} rad, effort {eff} N·m")
        if abs(q - targets[i]) > 0.02:
            failures.append(f"{j}: sim joint {q:.4f} rad, target {targets[i]:.4f}")
        if abs(pos - q) > 0.005:
            failures.append(f"{j}: /joint_states position {pos:.4f} rad, sim {q:.4f}")
        if abs(tau) > 0.01 and math.copysign(1.0, eff) != math.copysign(1.0, tau):
            failures.append(f"{j}: /joint_states effort {eff:+.4f} N·m, sim torque {tau:+.4f}")
        if abs(eff - tau) > 0.02:
            failures.append(f"{j}: effort {eff:+.4f} N·m differs from sim torque {tau:+.4f}")
    return failures, figures


@pytest.fixture(autouse=True)
def _fast_gil_switching():
    """The in-process check runs physics, board and executor threads under one GIL, as
    odrive_node's board threads do: use odrive_node's switch interval."""
    import sys

    from doggo_hw.odrive_node import GIL_SWITCH_INTERVAL_S

    old = sys.getswitchinterval()
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    yield
    sys.setswitchinterval(old)


#: Real-time runs of several processes on a 2-core machine: a run starved by other load (late
#: messages, a fall) fails although nothing is wrong; seen in CI rehearsals on a slow machine
#: (2026-12-22), each passing when rerun alone. One rerun, no more: a real defect fails twice.
REAL_TIME_RERUN = pytest.mark.flaky(reruns=1, reruns_delay=2)


@REAL_TIME_RERUN
def test_sim_odrive_plant_and_driver_agree(ros_domain, tmp_path):
    from doggo_sim.emulation.sim_devices import SimMotorPlant

    failures, figures = _plant_vs_driver(tmp_path, SimMotorPlant)
    assert not failures, failures
    # The check is not vacuous: the signed joints carry a clear torque and really moved.
    for j in SIGNED_JOINTS:
        f = figures[j]
        assert abs(f["sim_tau"]) > 0.01, f
        assert abs(f["sim_q"] - contract.NOMINAL_POSITIONS[contract.joint_index(j)]) > 0.2, f


def _broken_plants():
    from doggo_sim.emulation.sim_devices import SimMotorPlant

    class IqSignFlipped(SimMotorPlant):
        def advance(self, now, armed, input_pos_turns, current_lim_a):
            pos, vel, iq = super().advance(now, armed, input_pos_turns, current_lim_a)
            return pos, vel, -iq if self.ax.direction < 0 else iq

    class CommandDirectionIgnored(SimMotorPlant):
        def advance(self, now, armed, input_pos_turns, current_lim_a):
            pos, vel, iq = super().advance(now, armed, input_pos_turns, current_lim_a)
            if armed and self.ax.direction < 0:
                target = (input_pos_turns - self.ax.zero_offset_turns) / self.turns_per_rad
                self.rig.set_joint_target(self.index, target)
            return pos, vel, iq

    return {"iq_sign": IqSignFlipped, "command_direction": CommandDirectionIgnored}


@pytest.mark.parametrize("kind", ["iq_sign", "command_direction"])
def test_check_catches_a_wrong_sign_in_the_plant(ros_domain, tmp_path, kind):
    failures, _ = _plant_vs_driver(tmp_path, _broken_plants()[kind])
    wanted = "effort" if kind == "iq_sign" else "target"
    hit = [f for f in failures if wanted in f and f.split(":")[0] in SIGNED_JOINTS]
    assert hit, f"a {kind} error went unnoticed: {failures}"


# --------------------------------------------------------------------------------------------
# 2. The whole rig against the simulator
# --------------------------------------------------------------------------------------------
DELTA, EPSILON, SEED, SECONDS = 100.0, 90.0, 0, 30.0
#: Pair rate [1/s] at which the emulated IMU kept its 200 Hz (207/s on a quiet machine here).
KEPT_UP_PAIRS_PER_S = 195.0
#: Bound [pp] where load starved the emulation (gaps 3.49 / 4.66 pp at 181 / 170 pairs/s).
STARVED_GAP_PP = 6.0


def _policy_or_skip() -> Path:
    env = os.environ.get("DOGGO_TEST_POLICY")
    if env:
        return Path(env)
    from doggo_policy.policy_file import bundled_policy_path

    path = bundled_policy_path()
    if not path.is_file():
        pytest.skip(
            f"no policy file: {path} does not exist (train one with doggo_sim train, or set "
            "DOGGO_TEST_POLICY)"
        )
    return path


def _monitored_run(ros, tag: str, policy: Path, plant: tuple[str, ...]) -> dict:
    """``balance`` (timer mode, 100 Hz, as on the robot) + ``tilt_monitor`` + one plant process
    (``emulated_rig`` or ``sim_node`` in real time) until the plant exits; the monitor's summary.

    warmup_s 2: skip the pairs before the rig's bench starts (level bench, about 0.9 s after
    the first /imu/data) and its bench node's 1 s fade-in; the same window for both plants.
    """
    summary = ros.log_dir / f"tilt_{tag}.json"
    sim_time = plant[1] == "sim_node"
    balance = ros.start(
        "doggo_policy", "balance", policy=str(policy), lockstep=False, use_sim_time=sim_time
    )
    tilt = ros.start("doggo_policy", "tilt_monitor", summary_json=str(summary), warmup_s=2.0)
    proc = None
    try:
        time.sleep(2.0)  # balance loads torch; tilt_monitor discovers
        proc = ros.start(*plant)
        rc = proc.wait(timeout=SECONDS + 60.0)
        plant_log = proc.log()
        assert rc == 0, proc.tail()
    finally:
        for p in (proc, tilt, balance):
            if p is not None:
                p.stop()
    assert summary.exists(), tilt.tail(2000)
    s = json.loads(summary.read_text())
    s["plant_log"] = plant_log
    # /imu/data (200 Hz on the rig, 100 Hz from sim_node) paired with /bench/imu after the
    # warm-up.  The pair rate depends on the machine's load, so only enough pairs for
    # meaningful means are required (20/s).
    assert s["pairs"] > 0.2 * (SECONDS - 2.0) * 100, s
    return s


@REAL_TIME_RERUN
def test_emulated_rig_eta_matches_sim(ros):
    """The rig balances within 3 pp of sim_node's eta_PF on the same condition and control
    path: balance in timer mode and tilt_monitor on both; sim_node in real time (what a
    wall-clock controller can do), without its noise model (the rig has sensor noise)."""
    policy = _policy_or_skip()
    condition = ("--delta-deg-s", str(DELTA), "--epsilon-deg", str(EPSILON), "--seed", str(SEED))
    sim_node = ros_args(
        {
            "lockstep": False,
            "duration_s": SECONDS,
            "delta_deg_s": DELTA,
            "epsilon_deg": EPSILON,
            "seed": SEED,
            "obs_noise": 0.0,
            "action_noise": 0.0,
            "wait_for_nodes": ["balance", "tilt_monitor"],
            "startup_timeout_s": 30.0,
        }
    )
    sim = _monitored_run(ros, "sim", policy, ("doggo_sim", "sim_node", *sim_node))
    rig = _monitored_run(
        ros,
        "rig",
        policy,
        ("doggo_sim", "emulated_rig", "--duration-s", str(SECONDS), *condition),
    )
    assert "bench streaming" in rig["plant_log"], rig["plant_log"][-3000:]

    from doggo_sim.experiments.evaluate import RunSpec, run_one

    ref = run_one(
        RunSpec(
            DELTA, EPSILON, "EG", SEED, SECONDS, policy=str(policy), obs_noise=0.0, action_noise=0.0
        )
    )

    def line(label: str, s: dict) -> str:
        rate = s["pairs"] / (SECONDS - 2.0)
        return (
            f"{label}: eta_PF {s['eta_pf_percent']:.2f} % (robot {s['mean_tilt_robot_deg']:.3f} "
            f"deg, bench {s['mean_tilt_bench_deg']:.3f} deg, {s['pairs']} pairs = {rate:.0f}/s)"
        )

    print(
        f"{line('emulated rig', rig)}; {line('sim_node real time', sim)}; in-process lockstep "
        f"run_one: eta_PF {ref.eta_pf:.2f} % (robot {ref.mean_tilt_deg:.3f} deg)"
    )
    assert not ref.fell
    # Sign, unit, gear and offset errors make the robot fall (robot tilt 26-40 deg, eta_PF far
    # below -100 %, when we had them): the rig must balance, and as well as sim_node.
    assert rig["eta_pf_percent"] > 0.0, rig
    assert rig["mean_tilt_robot_deg"] < rig["mean_tilt_bench_deg"], rig
    # The bound: 3 pp. The bundled file holds at 0-3 periods of observation delay
    # (docs/training.md), so the rig's 2-3 periods, varying with the machine's load, cost it
    # little: 94.25 % against 95.21 % here (207 pairs/s).  The bound holds where the emulation
    # kept real time, which the robot's devices always do (they do not share its CPU): the
    # emulated IMU at its 200 Hz, seen as the pair rate.  Where other load starved the seven
    # processes on two cores, the devices' own timing is wrong, not the drivers: a CI machine
    # gave 181 and 170 pairs/s and gaps of 3.49 and 4.66 pp (robot 0.43 / 0.49 deg, balanced).
    # There the bound is STARVED_GAP_PP, sized from those runs; a sign or unit error still
    # fails it by far (the robot falls, above).
    rate = rig["pairs"] / (SECONDS - 2.0)
    kept_up = rate >= KEPT_UP_PAIRS_PER_S
    bound = 3.0 if kept_up else STARVED_GAP_PP
    gap = sim["eta_pf_percent"] - rig["eta_pf_percent"]
    physics = [ln for ln in rig["plant_log"].splitlines() if "physics:" in ln]
    assert gap <= bound, (
        f"rig {gap:.2f} pp below sim_node (bound {bound:g} pp: IMU pairs {rate:.0f}/s, "
        f"{'kept' if kept_up else 'did not keep'} real time; {physics[-1:] or 'no physics line'})"
    )
