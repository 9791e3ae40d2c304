"""The simulated actuator is the rig's ODrive cascade (fw-v0.5.4 ``controller.cpp``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench_driver.profiles import make_profile
from doggo_policy import contract
from doggo_policy.actuator import ODRIVE
from doggo_sim.physics.actuator_model import EncoderModel, LinkActuator
from doggo_sim.physics.world import DoggoWorld, SimConfig

NOMINAL = contract.nominal_array()


def _firmware_torque(target_rad: float, q_rad: float, dq_rad_s: float) -> float:
    """``Controller::update`` in motor units (turns, turn/s, N·m), mapped to the link."""
    g, s = contract.GEAR_RATIO, ODRIVE
    pos_err = g * (target_rad - q_rad) / (2 * math.pi)  # motor turns
    vel_des = min(max(s.pos_gain * pos_err, -s.vel_limit), s.vel_limit)
    vel_est = g * dq_rad_s / (2 * math.pi)
    torque = s.vel_gain * (vel_des - vel_est)
    lim = s.current_limit_a * s.torque_constant_nm_per_a
    return g * min(max(torque, -lim), lim)


@pytest.mark.parametrize(
    "target,q,dq",
    [(0.1, 0.0, 0.0), (0.0, 0.0, 3.0), (1.0, -1.0, 0.0), (0.02, 0.01, -0.5), (-0.5, 0.5, 40.0)],
)
def test_link_law_is_the_firmware_cascade_through_the_belt(target, q, dq):
    act = LinkActuator.from_odrive()
    assert act.torque(target, q, dq) == pytest.approx(_firmware_torque(target, q, dq), rel=1e-12)


def test_link_gains_and_limits_follow_the_settings():
    act = LinkActuator.from_odrive()
    g2 = contract.GEAR_RATIO**2
    assert act.stiffness == pytest.approx(g2 * ODRIVE.vel_gain * ODRIVE.pos_gain / (2 * math.pi))
    assert act.damping == pytest.approx(g2 * ODRIVE.vel_gain / (2 * math.pi))
    assert act.torque_limit == pytest.approx(contract.JOINT_TORQUE_LIMIT_NM)
    # A large error saturates the velocity setpoint at vel_limit (at the link), then the torque.
    vl = ODRIVE.vel_limit * 2 * math.pi / contract.GEAR_RATIO
    assert act.velocity_error(3.0, 0.0, 0.0) == pytest.approx(vl)
    assert act.velocity_error(-3.0, 0.0, 2.0) == pytest.approx(-vl - 2.0)
    assert act.torque(3.0, 0.0, 0.0) == pytest.approx(min(act.damping * vl, act.torque_limit))


def test_encoder_model_rounds_to_the_count_and_delays_by_the_pll():
    enc = EncoderModel.from_odrive()
    count = 2 * math.pi / (ODRIVE.encoder_cpr * contract.GEAR_RATIO)  # 6000 per link turn
    assert enc.counts_per_link_rad == pytest.approx(1 / count)
    assert enc.position(0.3 * count) == 0.0
    assert enc.position(0.7 * count) == pytest.approx(count)
    assert enc.velocity_delay_s == pytest.approx(2.0 / ODRIVE.encoder_bandwidth)


def test_reported_torque_is_the_controllers_not_the_motors():
    """A stronger motor (real torque constant above the configured one) pushes harder, but the
    firmware reports Iq times the configured constant: the controller's own output."""
    world = DoggoWorld(SimConfig(motor_strength=1.1))
    try:
        world.reset(make_profile(mode="off"))
        for _ in range(5):
            world.step(NOMINAL + 0.05)
        q, dq, tau = world.joint_states()
        law = world.cfg.actuator.torque
        expected = [law(t, a, b) for t, a, b in zip(world.targets, q, dq, strict=True)]
        np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-12)
    finally:
        world.close()


def _cg_run(substeps: int, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """Tilt [deg] and trunk height [m] of the held robot at 100 deg/s, 90 deg."""
    world = DoggoWorld(SimConfig(physics_substeps=substeps))
    try:
        world.reset(make_profile(mode="sine", delta_deg_s=100, epsilon_deg=90), frozen=True)
        for _ in range(100):
            world.step(NOMINAL)
        world.start_disturbance()
        tilt, z = [], []
        for _ in range(int(seconds * contract.CONTROL_RATE_HZ)):
            world.step(NOMINAL)
            tilt.append(math.degrees(world.tilt_robot()))
            z.append(world.trunk_pose()[0][2])
        return np.array(tilt), np.array(z)
    finally:
        world.close()


@pytest.mark.slow
def test_physics_rate_cascade_matches_the_firmware_rate_reference():
    """The cascade evaluated at the physics rate (200 Hz) against the same world stepped at
    the firmware's 8 kHz: the held robot's tilt and height agree.  (Joint angles are not
    compared: how four legs share the weight is statically indeterminate, and the two rates
    settle into different but equivalent shares, up to 0.03 rad apart per joint.)"""
    tilt, z = _cg_run(2, 3.0)
    ref_tilt, ref_z = _cg_run(int(ODRIVE.control_rate_hz / contract.CONTROL_RATE_HZ), 3.0)
    assert tilt.mean() == pytest.approx(ref_tilt.mean(), rel=0.01)
    assert np.sqrt(np.mean((tilt - ref_tilt) ** 2)) < 0.05 * ref_tilt.mean()
    assert np.abs(z - ref_z).max() < 2e-3
