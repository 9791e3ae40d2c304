"""The firmware's joint estimates and the fused drive both worlds step their joints with."""

from __future__ import annotations

import numpy as np
import pytest

from doggo_sim.physics.actuator_model import EncoderModel, LinkActuator
from doggo_sim.physics.joint_sensing import FirmwareEstimates
from doggo_sim.physics.sim_config import SimConfig

DT = SimConfig().physics_dt  #: [s] the worlds' physics step


def _states(rng: np.random.Generator) -> tuple[list[float], list[float], list[float]]:
    """Targets, positions [rad] and velocities [rad/s] wide enough to reach both clamps."""
    return (
        rng.uniform(-1.5, 1.5, 8).tolist(),
        rng.uniform(-1.5, 1.5, 8).tolist(),
        rng.uniform(-40.0, 40.0, 8).tolist(),
    )


@pytest.mark.parametrize("enabled", [True, False])
def test_drive_is_the_cascade_on_the_estimates_times_strength(enabled: bool) -> None:
    """``drive`` gives exactly what its two steps give (the same float operations) and keeps
    the same velocity history, over a run of steps that hits both clamps."""
    act, enc = LinkActuator.from_odrive(), EncoderModel.from_odrive()
    fused, split = FirmwareEstimates(enc, DT, enabled), FirmwareEstimates(enc, DT, enabled)
    rng = np.random.default_rng(3)
    clamped = {"velocity": 0, "torque": 0}
    for _ in range(50):
        t, q, dq = _states(rng)
        eq, edq = split.estimates(q, dq, advance=True)
        expected = [0.7 * x for x in act.torques(t, eq, edq)]
        assert fused.drive(act, t, q, dq, 0.7) == expected
        clamped["torque"] += sum(abs(x) >= 0.7 * act.torque_limit for x in expected)
        clamped["velocity"] += sum(
            abs(act.pos_gain * (a - b)) > act.vel_limit for a, b in zip(t, eq, strict=True)
        )
        assert fused.estimates(q, dq, advance=False) == split.estimates(q, dq, advance=False)
    assert clamped["velocity"] > 0 and clamped["torque"] > 0


def test_estimates_round_to_the_count_and_delay_the_velocity() -> None:
    """The position within half an encoder count; the velocity between the previous and the
    current one by the PLL delay's share of a physics step (2 / bandwidth = 2 ms of 5 ms)."""
    enc = EncoderModel.from_odrive()
    sense = FirmwareEstimates(enc, DT)
    q = [0.1234567] * 8
    sense.estimates(q, [1.0] * 8, advance=True)
    eq, edq = sense.estimates(q, [2.0] * 8, advance=False)
    assert abs(eq[0] - q[0]) <= 0.5 / enc.counts_per_link_rad
    assert eq[0] != q[0]
    w = enc.velocity_delay_s / DT
    assert w == pytest.approx(0.4)
    assert edq[0] == pytest.approx(2.0 + w * (1.0 - 2.0), rel=1e-12)
    sense.reset()
    assert sense.estimates(q, [2.0] * 8, advance=False)[1][0] == pytest.approx(2.0 * (1 - w))
