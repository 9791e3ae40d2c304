"""Physics of the simulated Doggo and bench (real PyBullet, no mocks)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench_driver.profiles import BenchGeometry, make_profile, platform_pose
from doggo_policy import contract
from doggo_policy.kinematics import foot_position
from doggo_sim.world import DoggoWorld, SimConfig

NOMINAL = np.array(contract.NOMINAL_POSITIONS)


@pytest.fixture(scope="module")
def world():
    w = DoggoWorld()
    yield w
    w.close()


def test_closed_chains_hold_through_disturbed_run(world):
    world.reset(make_profile(mode="sine", delta_deg_s=200, epsilon_deg=120))
    rng = np.random.default_rng(0)
    worst = 0.0
    for i in range(600):
        # Held pose plus a moving command: the chains must close while the legs work.
        cmd = NOMINAL + 0.15 * np.sin(0.03 * i + np.arange(8)) + 0.02 * rng.standard_normal(8)
        world.step(cmd)
        worst = max(worst, world.constraint_error())
    assert worst < 1e-3, f"foot constraint error {worst * 1000:.2f} mm"


def test_stands_on_still_platform_for_10_s_without_drift(world):
    world.reset(make_profile(mode="off"))
    for _ in range(50):
        world.step(NOMINAL)
    p0 = np.array(world.trunk_pose()[0])
    dq_sq = 0.0
    for _ in range(1000):
        world.step(NOMINAL)
        dq_sq += float(np.mean(world.joint_states()[1] ** 2))
    p1 = np.array(world.trunk_pose()[0])
    # An unconverged solver shows up as joint chatter (~0.6 rad/s rms at 20-30 iterations).
    assert math.sqrt(dq_sq / 1000) < 0.01, f"joints chatter: {math.sqrt(dq_sq / 1000):.3f} rad/s"
    assert np.linalg.norm(p1 - p0) < 2e-3, f"drift {p1 - p0}"
    assert math.degrees(world.tilt_robot()) < 0.3
    assert world.feet_in_contact() == 4
    q, _, tau = world.joint_states()
    assert np.all(np.abs(q - NOMINAL) < 0.1), "PD holds the stand pose"
    assert np.all(np.abs(tau) > 0.05), "the legs carry the trunk's weight"


def test_stand_height_matches_leg_kinematics(world):
    world.reset(make_profile(mode="off"))
    for _ in range(100):
        world.step(NOMINAL)
    q, _, _ = world.joint_states()
    depth = -foot_position(q[0], q[1])[1]
    z_trunk = world.trunk_pose()[0][2]
    top = world.cfg.bench.pivot_height_m + world.cfg.bench.platform_size_m[2] / 2
    assert z_trunk - top == pytest.approx(depth + world.cfg.robot.foot_radius_m, abs=3e-3)


def test_platform_pose_matches_actuator_heights(world):
    world.reset(make_profile(mode="sine", delta_deg_s=160, epsilon_deg=90))
    geo = BenchGeometry()
    worst_tilt = worst_z = 0.0
    for i in range(300):
        world.step(NOMINAL)
        if i < 5:
            continue
        z, roll, pitch = platform_pose(world.bench_strokes(), geo)
        pos, quat = world.platform_state()[:2]
        from doggo_policy.metrics import tilt_from_euler, tilt_from_quaternion

        worst_tilt = max(worst_tilt, abs(tilt_from_quaternion(quat) - tilt_from_euler(roll, pitch)))
        top_z = world.cfg.bench.pivot_height_m + z
        worst_z = max(worst_z, abs(pos[2] - top_z))
    assert math.degrees(worst_tilt) < 0.1
    assert worst_z < 1e-3


def test_robot_feels_platform_motion(world):
    """The platform is dynamic: the uncontrolled robot tilts more than the bench (inertia)."""
    world.reset(make_profile(mode="sine"))
    tr, tb = [], []
    for _ in range(720):
        world.step(NOMINAL)
        tr.append(world.tilt_robot())
        tb.append(world.tilt_bench())
    assert np.mean(tr) > np.mean(tb) > 0.05


def test_torques_respect_current_limit():
    w = DoggoWorld(SimConfig())
    try:
        w.reset(make_profile(mode="off"))
        far = np.array(contract.JOINT_UPPER_RAD)
        peak = 0.0
        for _ in range(20):
            w.step(far)
            peak = max(peak, float(np.max(np.abs(w.torques))))
        assert peak <= contract.JOINT_TORQUE_LIMIT_NM + 1e-9
        assert peak > 0.9 * contract.JOINT_TORQUE_LIMIT_NM
    finally:
        w.close()


def test_bad_targets_raise(world):
    with pytest.raises(ValueError, match="non-finite"):
        world.step([math.nan] * 8)
    with pytest.raises(ValueError, match="8 joint targets"):
        world.step([0.0] * 7)


def test_bad_sim_config_raises():
    with pytest.raises(ValueError, match="physics_substeps"):
        SimConfig(physics_substeps=0)
    with pytest.raises(ValueError, match="control_rate_hz"):
        SimConfig(control_rate_hz=-1)
