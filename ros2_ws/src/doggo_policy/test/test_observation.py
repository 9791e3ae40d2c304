"""observation: the 28-number layout and the input-health checker."""

from __future__ import annotations

import math

import numpy as np
import pytest

from doggo_policy import contract, metrics
from doggo_policy.observation import (
    HealthLimits,
    build_observation,
    input_fault,
    joint_arrays_fault,
    output_fault,
)
from doggo_policy.orientation import remove_yaw, to_rpy

POS = [0.1 * i for i in range(8)]
VEL = [1.0 + i for i in range(8)]
EFF = [-0.5 * i for i in range(8)]
QUAT = [0.0, 0.0, 0.0, 1.0]
LIMITS = HealthLimits(period_s=0.01, stale_periods=5, max_tilt_rad=math.radians(35.0))


def test_layout_follows_contract_names() -> None:
    obs = build_observation(POS, VEL, EFF, [0.1, 0.2, 0.3, 0.9])
    assert obs.shape == (contract.OBSERVATION_SIZE,) and obs.dtype == np.float32
    by_name = dict(zip(contract.OBSERVATION_NAMES, obs.tolist(), strict=True))
    for i, j in enumerate(contract.JOINT_NAMES):
        assert by_name[f"position/{j}"] == pytest.approx(POS[i])
        assert by_name[f"velocity/{j}"] == pytest.approx(VEL[i])
        assert by_name[f"effort/{j}"] == pytest.approx(EFF[i])
    # The quaternion is normalised and its yaw removed; its tilt is kept.
    q = [by_name[f"orientation/{c}"] for c in "xyzw"]
    assert q == pytest.approx(list(remove_yaw([0.1, 0.2, 0.3, 0.9])), abs=1e-6)
    assert to_rpy(q)[2] == pytest.approx(0.0, abs=1e-6)
    assert metrics.tilt_from_quaternion(q) == pytest.approx(
        metrics.tilt_from_quaternion([0.1, 0.2, 0.3, 0.9]), abs=1e-6
    )


@pytest.mark.parametrize("bad", ["positions", "velocities", "efforts", "quaternion"])
def test_wrong_length_raises(bad: str) -> None:
    args = {"positions": POS, "velocities": VEL, "efforts": EFF, "quaternion": QUAT}
    args[bad] = args[bad][:-1]
    with pytest.raises(ValueError, match=bad):
        build_observation(**args)


def fault(now: float = 10.0, js: float | None = 10.0, imu: float | None = 10.0, **kw):
    joints = kw.pop("joints", (POS, VEL, EFF))
    quat = kw.pop("quat", QUAT)
    return input_fault(now, js, imu, joints, quat, LIMITS, **kw)


def test_healthy_inputs() -> None:
    assert fault() is None
    assert fault(now=10.0499) is None  # just under 5 periods old: still fresh
    a = math.radians(34.0)
    assert fault(quat=[math.sin(a / 2), 0, 0, math.cos(a / 2)]) is None


@pytest.mark.parametrize(
    ("kwargs", "reason"),
    [
        ({"now": 10.0501}, "/imu/data stale"),
        ({"imu": 10.0, "js": 9.9, "now": 10.0}, "/joint_states stale"),
        ({"now": 9.9}, "in the future"),
        ({"imu": None}, "no /imu/data"),
        ({"js": None}, "no /joint_states"),
        ({"joints": None}, "missing joints"),
        ({"joint_msg_fault": "truncated /joint_states: x"}, "truncated"),
        ({"joints": (POS, VEL, EFF[:7])}, "joint effort: 7 values"),
        (
            {"joints": ([math.nan, *POS[1:]], VEL, EFF)},
            "non-finite joint position: front_left_alpha",
        ),
        (
            {"joints": (POS, [*VEL[:7], math.inf], EFF)},
            "non-finite joint velocity: front_right_beta",
        ),
        ({"quat": [0.0, math.nan, 0.0, 1.0]}, "orientation"),
        ({"quat": [0.0, 0.0, 0.0, 0.0]}, "invalid IMU orientation"),
        ({"quat": [math.sin(math.radians(18)), 0, 0, math.cos(math.radians(18))]}, "tilt 36.0 deg"),
    ],
)
def test_faults(kwargs: dict, reason: str) -> None:
    got = fault(**kwargs)
    assert got is not None and reason in got, got


def test_joint_arrays_fault() -> None:
    assert joint_arrays_fault(8, 8, 8, 8) is None
    assert "effort 0" in joint_arrays_fault(8, 8, 8, 0)
    assert "position 4" in joint_arrays_fault(8, 4, 8, 8)


def test_output_fault() -> None:
    assert output_fault(list(contract.NOMINAL_POSITIONS)) is None
    assert "non-finite" in output_fault([math.nan, *list(contract.NOMINAL_POSITIONS[1:])])
    assert "outside" in output_fault([contract.JOINT_UPPER_RAD[0] + 0.01] + [0.0] * 7)
    assert "7 values" in output_fault([0.0] * 7)
