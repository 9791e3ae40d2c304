"""The sim's joints run the controller the rig's ODrives are configured with.

``doggo_hw.odrive_setup`` writes the boards, ``doggo_sim`` derives its actuator; both must read
``doggo_policy.actuator.ODRIVE``.  This fails when either side restates a gain.
"""

from __future__ import annotations

import math

import pytest

from doggo_hw.odrive_setup import plan
from doggo_policy import contract
from doggo_sim.physics.world import SimConfig

#: odrive_setup attribute (per axis) -> ODriveSettings field the sim uses.
FIELDS = {
    "controller.config.pos_gain": "pos_gain",
    "controller.config.vel_gain": "vel_gain",
    "controller.config.vel_integrator_gain": "vel_integrator_gain",
    "controller.config.vel_limit": "vel_limit",
    "controller.config.input_mode": "input_mode",
    "controller.config.input_filter_bandwidth": "input_filter_bandwidth",
    "motor.config.current_lim": "current_limit_a",
    "motor.config.torque_constant": "torque_constant_nm_per_a",
    "encoder.config.cpr": "encoder_cpr",
    "encoder.config.bandwidth": "encoder_bandwidth",
}


@pytest.mark.parametrize("axis", ["axis0", "axis1"])
@pytest.mark.parametrize("attr", sorted(FIELDS))
def test_odrive_setup_writes_what_the_sim_simulates(axis, attr):
    written = plan()[f"{axis}.{attr}"]
    assert written == getattr(SimConfig().odrive, FIELDS[attr]), attr


def test_sim_link_gains_are_the_written_cascade_through_the_belt():
    w = plan()
    g = SimConfig().robot.gear_ratio
    assert g == contract.GEAR_RATIO
    vg, pg = w["axis0.controller.config.vel_gain"], w["axis0.controller.config.pos_gain"]
    act = SimConfig().actuator
    assert act.stiffness == pytest.approx(g * g * vg * pg / (2 * math.pi))
    assert act.damping == pytest.approx(g * g * vg / (2 * math.pi))
    lim = w["axis0.motor.config.current_lim"] * w["axis0.motor.config.torque_constant"]
    assert act.torque_limit == pytest.approx(g * lim)
