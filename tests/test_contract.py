"""The robot contract: layout, names, limits, purity, and that nobody else restates it."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from doggo_policy import contract

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "ros2_ws" / "src"
PACKAGES = ("doggo_policy", "doggo_sim", "doggo_hw", "bench_driver")


def test_observation_layout_is_the_papers_28():
    names = contract.OBSERVATION_NAMES
    assert len(names) == contract.OBSERVATION_SIZE == 28
    j = contract.JOINT_NAMES
    assert names[contract.OBS_POSITION] == tuple(f"position/{n}" for n in j)
    assert names[contract.OBS_VELOCITY] == tuple(f"velocity/{n}" for n in j)
    assert names[contract.OBS_EFFORT] == tuple(f"effort/{n}" for n in j)
    assert names[contract.OBS_QUATERNION] == tuple(f"orientation/{c}" for c in "xyzw")
    assert len(set(names)) == 28


def test_joint_names_unique_and_in_doggo_leg_order():
    j = contract.JOINT_NAMES
    assert len(j) == contract.NUM_JOINTS == 8 and len(set(j)) == 8
    assert contract.LEG_NAMES == ("front_left", "back_left", "back_right", "front_right")
    for i, leg in enumerate(contract.LEG_NAMES):
        assert j[2 * i : 2 * i + 2] == (f"{leg}_alpha", f"{leg}_beta")
    assert contract.joint_index("back_right_beta") == 5
    with pytest.raises(ValueError, match="unknown joint"):
        contract.joint_index("tail")


def test_limits_scaling_and_rates_are_consistent():
    for i in range(8):
        lo, hi = contract.JOINT_LOWER_RAD[i], contract.JOINT_UPPER_RAD[i]
        nom, phi = contract.NOMINAL_POSITIONS[i], contract.ACTION_SCALE_RAD[i]
        assert lo < nom - phi and nom + phi < hi, "the whole action range is inside the limits"
    assert contract.CONTROL_PERIOD_S == pytest.approx(0.01)
    # Link-side torque limit: 3 x 8.27/340 N·m/A x 40 A.
    assert contract.JOINT_TORQUE_LIMIT_NM == pytest.approx(3 * 8.27 / 340 * 40)


def test_action_mapping_and_clamping():
    assert contract.action_to_targets([0.0] * 8) == pytest.approx(list(contract.NOMINAL_POSITIONS))
    top = contract.action_to_targets([1.0] * 8)
    assert top == pytest.approx(
        [n + s for n, s in zip(contract.NOMINAL_POSITIONS, contract.ACTION_SCALE_RAD, strict=True)]
    )
    clamped = contract.clamp_joint_targets([9.0, -9.0, math.nan, math.inf, 0, 0, 0, 0])
    assert clamped[0] == contract.JOINT_UPPER_RAD[0]
    assert clamped[1] == contract.JOINT_LOWER_RAD[1]
    assert clamped[2] == contract.NOMINAL_POSITIONS[2]
    assert clamped[3] == contract.NOMINAL_POSITIONS[3]
    with pytest.raises(ValueError):
        contract.clamp_joint_targets([0.0] * 7)


def test_topics_use_standard_messages_and_unique_names():
    names = [t.name for t in contract.TOPICS.values()]
    assert len(names) == len(set(names))
    for t in contract.TOPICS.values():
        pkg = t.msg_type.split("/")[0]
        assert pkg in {"sensor_msgs", "std_msgs", "rosgraph_msgs", "diagnostic_msgs"}
    assert contract.topic("imu") == "/imu/data"
    assert contract.topic("joint_commands") == "/joint_commands"


def test_contract_is_pure_python_at_import():
    code = (
        "import sys; import doggo_policy.contract; "
        "bad = [m for m in ('torch', 'rclpy', 'numpy', 'pybullet') if m in sys.modules]; "
        "print(','.join(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def _sources() -> list[Path]:
    files = []
    for pkg in PACKAGES:
        files += [p for p in (SRC / pkg / pkg).rglob("*.py") if p.name != "contract.py"]
    return files


def test_no_module_restates_the_contract():
    """Joint names, the observation size and the control rate live only in contract.py."""
    patterns = [
        re.compile(r"['\"](front|back)_(left|right)_(alpha|beta)['\"]"),
        re.compile(
            r"^\s*(JOINT_NAMES|OBSERVATION_NAMES|CONTROL_RATE_HZ|NOMINAL_POSITIONS)\s*[:=]", re.M
        ),
        re.compile(r"8\.27\s*/\s*340"),
    ]
    offenders = []
    for path in _sources():
        text = path.read_text()
        for pat in patterns:
            if pat.search(text):
                offenders.append(f"{path.relative_to(ROOT)}: {pat.pattern}")
    assert not offenders, "contract values restated:\n" + "\n".join(offenders)


def test_every_package_reads_the_contract():
    for pkg in PACKAGES:
        texts = [p.read_text() for p in (SRC / pkg / pkg).rglob("*.py")]
        assert any(
            re.search(r"from doggo_policy(\.contract)? import .*contract|doggo_policy\.contract", t)
            for t in texts
        ), f"{pkg} never imports doggo_policy.contract"
