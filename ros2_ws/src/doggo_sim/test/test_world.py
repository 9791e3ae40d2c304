"""Physics of the simulated Doggo and bench (real PyBullet, no mocks)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench_driver.profiles import BenchGeometry, make_profile, platform_pose
from doggo_policy import contract
from doggo_policy.kinematics import foot_position
from doggo_sim.physics.world import DoggoWorld, SimConfig

NOMINAL = contract.nominal_array()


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
    for _ in range(200):  # the drop onto the rubber feet rings down in about 2 s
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


def _feet_world_speed(world: DoggoWorld) -> float:
    """Sum of the feet's speeds in the world frame (what the slip measure subtracts from)."""
    p, total = world.bullet, 0.0
    half = np.array([world.cfg.robot.lower_link_m / 2.0, 0.0, 0.0])
    for a, _ in world.leg_lower:
        s = p.getLinkState(world.robot, a, computeLinkVelocity=1, computeForwardKinematics=1)
        rot = np.array(p.getMatrixFromQuaternion(s[5])).reshape(3, 3)
        total += float(np.linalg.norm(np.asarray(s[6]) + np.cross(s[7], rot @ half)))
    return total


def test_foot_slip_is_motion_along_the_platform_not_with_it(world):
    """Feet standing on the moving platform barely slip although they move with it; a trunk
    shoved sideways drags all four feet along the surface at about its own speed."""
    world.reset(make_profile(mode="sine", delta_deg_s=200, epsilon_deg=90))
    for _ in range(50):
        world.step(NOMINAL)
    slip, carried = [], []
    for _ in range(300):
        world.step(NOMINAL)
        slip.append(world.foot_slip_speed())
        carried.append(_feet_world_speed(world))
    assert np.median(carried) > 0.05, "the platform carries the feet"
    assert np.median(slip) < 0.5 * np.median(carried), (np.median(slip), np.median(carried))
    world.reset(make_profile(mode="off"))
    for _ in range(100):
        world.step(NOMINAL)
    still = world.foot_slip_speed()
    p = world.bullet
    # Shove every link of the robot sideways at 0.3 m/s (one rigid-body velocity).
    p.resetBaseVelocity(world.robot, (0.0, 0.3, 0.0), (0.0, 0.0, 0.0))
    for j in range(p.getNumJoints(world.robot)):
        p.resetJointState(world.robot, j, p.getJointState(world.robot, j)[0], 0.0)
    shoved = world.foot_slip_speed()
    assert still < 0.02, still
    assert shoved == pytest.approx(4 * 0.3, rel=0.05)


def test_stance_on_platform_follows_the_feet_not_the_trunk(world):
    """The held robot rocks on the tilting platform (its trunk sways by centimetres) but its
    feet stay put; a robot slid across the platform moves its stance by that distance."""
    world.reset(make_profile(mode="sine", delta_deg_s=200, epsilon_deg=90))
    for _ in range(50):
        world.step(NOMINAL)
    s0, t0 = world.stance_on_platform(), world.trunk_pose()[0]
    stance_move = trunk_move = 0.0
    for _ in range(300):
        world.step(NOMINAL)
        s, t = world.stance_on_platform(), world.trunk_pose()[0]
        stance_move = max(stance_move, math.hypot(s[0] - s0[0], s[1] - s0[1]))
        trunk_move = max(trunk_move, math.hypot(t[0] - t0[0], t[1] - t0[1]))
    assert trunk_move > 0.01, trunk_move
    assert stance_move < 0.25 * trunk_move, (stance_move, trunk_move)
    world.reset(make_profile(mode="off"))
    for _ in range(200):  # the drop onto the rubber feet rings down in about 2 s
        world.step(NOMINAL)
    (x0, y0), p = world.stance_on_platform(), world.bullet
    pos, orn = p.getBasePositionAndOrientation(world.robot)
    p.resetBasePositionAndOrientation(world.robot, (pos[0] + 0.05, pos[1], pos[2]), orn)
    x1, y1 = world.stance_on_platform()
    assert math.hypot(x1 - x0 - 0.05, y1 - y0) < 1e-3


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
