"""The one-time ODrive configuration plan: values from the contract, applied through the tree."""

from __future__ import annotations

import types

import pytest

from doggo_hw import odrive_setup
from doggo_policy import contract


def _tree() -> types.SimpleNamespace:
    def ns(**kw):
        return types.SimpleNamespace(**kw)

    def axis():
        return ns(
            motor=ns(config=ns()), encoder=ns(config=ns()), controller=ns(config=ns()), config=ns()
        )

    return ns(config=ns(), axis0=axis(), axis1=axis())


def test_plan_uses_contract_values_on_both_axes():
    plan = odrive_setup.plan()
    for axis in ("axis0", "axis1"):
        assert plan[f"{axis}.motor.config.current_lim"] == contract.MOTOR_CURRENT_LIMIT_A
        assert plan[f"{axis}.motor.config.torque_constant"] == pytest.approx(8.27 / 340)
        assert plan[f"{axis}.motor.config.pole_pairs"] == 11
        assert plan[f"{axis}.encoder.config.cpr"] == 2000
        assert plan[f"{axis}.controller.config.control_mode"] == 3


def test_apply_writes_every_attribute():
    tree = _tree()
    plan = odrive_setup.plan()
    odrive_setup.apply(tree, plan)
    for path, value in plan.items():
        obj = tree
        for part in path.split("."):
            obj = getattr(obj, part)
        assert obj == value, path


def test_dry_run_prints_and_writes_nothing(capsys):
    assert odrive_setup.main(["--serial", "2061377C3548"]) == 0
    out = capsys.readouterr().out
    assert "axis1.motor.config.current_lim = 40.0" in out and "dry run" in out
