"""theta_z and eta formulas (Eq. 5-12) and five-bar kinematics against hand-computed values."""

from __future__ import annotations

import math

import pytest

from doggo_policy import contract
from doggo_policy.kinematics import (
    foot_position,
    gamma_for_length,
    inverse_kinematics,
    leg_length,
    leg_to_motors,
    motors_to_leg,
)
from doggo_policy.metrics import (
    RunningEta,
    eta_percent,
    tilt_from_euler,
    tilt_from_quaternion,
)
from doggo_policy.orientation import from_rpy, remove_yaw, to_rpy


def test_tilt_of_simple_rotations():
    assert tilt_from_quaternion((0, 0, 0, 1)) == 0.0
    s = math.sin(math.radians(10) / 2)
    c = math.cos(math.radians(10) / 2)
    assert math.degrees(tilt_from_quaternion((s, 0, 0, c))) == pytest.approx(10.0)
    # A pure yaw does not tilt the z axis.
    assert tilt_from_quaternion((0, 0, s, c)) == pytest.approx(0.0, abs=1e-9)
    # Unnormalised input is fine.
    assert math.degrees(tilt_from_quaternion((2 * s, 0, 0, 2 * c))) == pytest.approx(10.0)
    with pytest.raises(ValueError):
        tilt_from_quaternion((0, 0, 0, 0))
    with pytest.raises(ValueError):
        tilt_from_quaternion((math.nan, 0, 0, 1))


def test_tilt_from_euler_matches_quaternion_path():
    for roll, pitch, yaw in [(0.1, 0.0, 0.0), (0.0, -0.2, 1.0), (0.05, 0.07, -2.0)]:
        q = from_rpy(roll, pitch, yaw)
        assert tilt_from_euler(roll, pitch, yaw) == pytest.approx(tilt_from_quaternion(q), abs=1e-9)
    # Hand value: roll a, pitch b -> cos(theta) = cos a cos b.
    a, b = math.radians(3), math.radians(4)
    assert tilt_from_euler(a, b) == pytest.approx(math.acos(math.cos(a) * math.cos(b)))


def test_eta_formulas_by_hand():
    assert eta_percent(5.25, 1.55) == pytest.approx(100 * (5.25 - 1.55) / 5.25)
    assert eta_percent(2.0, 3.0) == pytest.approx(-50.0)  # robot worse than the bench
    # One rule for "undefined": a zero reference or a non-finite value gives None.
    assert eta_percent(0.0, 1.0) is None
    assert eta_percent(math.nan, 1.0) is None and eta_percent(1.0, math.inf) is None
    # Eq. 11 uses means, not the mean of per-sample ratios.
    ref, rob = [1.0, 3.0], [0.5, 0.5]
    run = RunningEta()
    assert run.eta_percent is None and run.eta is None
    for a, b in zip(ref, rob, strict=True):
        run.add(a, b)
    run.add(math.nan, 1.0)  # ignored
    assert run.eta_percent == pytest.approx(75.0)
    per_sample = [100 * (a - b) / a for a, b in zip(ref, rob, strict=True)]
    assert run.eta_percent != pytest.approx(sum(per_sample) / 2)  # 75, not 66.7
    assert run.eta == pytest.approx(0.75)  # the /balance/eta_pf topic's fraction
    assert run.count == 2
    assert (run.mean_reference, run.mean_robot) == (2.0, 0.5)
    # The running value is the function of the means, bit for bit.
    assert run.eta_percent == eta_percent(run.mean_reference, run.mean_robot)


def test_yaw_removal_keeps_tilt():
    q = from_rpy(0.1, -0.05, 2.5)
    q0 = remove_yaw(q)
    r, p, y = to_rpy(q0)
    assert (r, p, y) == pytest.approx((0.1, -0.05, 0.0), abs=1e-12)
    assert tilt_from_quaternion(q0) == pytest.approx(tilt_from_quaternion(q))


def test_leg_coordinates_of_the_calibration_pose():
    theta, gamma = motors_to_leg(0.0, 0.0)
    assert theta == pytest.approx(0.0) and gamma == pytest.approx(math.pi / 2)
    x, z = foot_position(0.0, 0.0)
    L1, L2 = contract.UPPER_LINK_M, contract.LOWER_LINK_M
    assert x == pytest.approx(0.0, abs=1e-12)
    assert z == pytest.approx(-math.sqrt(L2**2 - L1**2))


def test_nominal_stand_is_015_m():
    m = contract.NOMINAL_POSITIONS
    x, z = foot_position(m[0], m[1])
    assert x == pytest.approx(0.0, abs=1e-12)
    assert -z == pytest.approx(0.15, abs=0.002)


def test_ik_round_trips_fk():
    for x, z in [(0.0, -0.15), (0.03, -0.17), (-0.04, -0.12), (0.01, -0.22)]:
        ma, mb = inverse_kinematics(x, z)
        assert foot_position(ma, mb) == pytest.approx((x, z), abs=1e-9)
    for gamma in (0.5, 1.0, 1.41, 2.0, 2.6):
        assert gamma_for_length(leg_length(gamma)) == pytest.approx(gamma)
    assert motors_to_leg(*leg_to_motors(0.2, 1.3)) == pytest.approx((0.2, 1.3))
    with pytest.raises(ValueError, match="outside"):
        gamma_for_length(0.3)


def test_joint_limits_keep_the_five_bar_valid():
    lo, hi = contract.JOINT_LOWER_RAD[0], contract.JOINT_UPPER_RAD[0]
    for ma in (lo, 0.0, hi):
        for mb in (lo, 0.0, hi):
            _, gamma = motors_to_leg(ma, mb)
            assert 0.0 < gamma < math.pi
            assert 0.072 < leg_length(gamma) < 0.252
