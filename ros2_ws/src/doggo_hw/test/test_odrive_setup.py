"""The one-time ODrive configuration plan: values from the contract, applied through the tree."""

from __future__ import annotations

import time
import types

import pytest
from odrive import enums

from doggo_hw import odrive_setup
from doggo_hw.odrive_emulator import EmulatedRig
from doggo_policy import contract


def _tree() -> types.SimpleNamespace:
    def ns(**kw):
        return types.SimpleNamespace(**kw)

    def axis():
        return ns(
            motor=ns(config=ns()), encoder=ns(config=ns()), controller=ns(config=ns()), config=ns()
        )

    board_config = ns(dc_bus_overvoltage_trip_level=1.07 * 24.0)
    return ns(config=board_config, vbus_voltage=24.0, axis0=axis(), axis1=axis())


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
    assert f"axis1.motor.config.current_lim = {contract.MOTOR_CURRENT_LIMIT_A}" in out
    assert "dry run" in out


def test_enum_values_match_odrive_package():
    assert odrive_setup.AXIS_STATE_UNDEFINED == enums.AXIS_STATE_UNDEFINED
    assert odrive_setup.AXIS_STATE_IDLE == enums.AXIS_STATE_IDLE
    assert odrive_setup.AXIS_STATE_FULL_CALIBRATION_SEQUENCE == (
        enums.AXIS_STATE_FULL_CALIBRATION_SEQUENCE
    )


def test_brake_resistor_enabled_and_resistance_configurable(capsys):
    """Fault 10: enable_brake_resistor is written; the resistance stays the board's own
    default (board.h: the resistor it ships with) unless given; it must be > 0."""
    plan = odrive_setup.plan()
    assert plan["config.enable_brake_resistor"] is True
    assert "config.brake_resistance" not in plan
    assert odrive_setup.plan(0.47)["config.brake_resistance"] == 0.47
    assert odrive_setup.plan(None, brake_resistor=False)["config.enable_brake_resistor"] is False
    odrive_setup.main(["--serial", "1", "--brake-resistance", "0.47"])
    assert "config.brake_resistance = 0.47" in capsys.readouterr().out
    for bad in ("0", "-2", "nan"):
        with pytest.raises(SystemExit):
            odrive_setup.main(["--serial", "1", "--brake-resistance", bad])
    with pytest.raises(SystemExit):
        odrive_setup.main(["--serial", "1", "--brake-resistance", "2", "--no-brake-resistor"])


def _board(**kw):
    """One emulated board whose clock runs 10x fast (a full calibration takes 0.7 s)."""
    rig = EmulatedRig(["ABC"], clock=lambda: 10.0 * time.monotonic(), **kw)
    return rig, rig.boards["ABC"]


def test_calibrate_waits_checks_and_saves_through_the_reboot(capsys):
    """Fault 6: a factory-fresh board: the calibration is waited for (not polled too early),
    the save happens with every axis idle, and the reboot's ObjectLostError is success."""
    rig, board = _board(calibrated=False, wiring={"ABC": (1, -1)})
    argv = ["--serial", "abc", "--apply", "--calibrate"]
    assert odrive_setup.main(argv, finder=rig.finder) == 0
    assert capsys.readouterr().err == ""
    assert board.reboots == 1
    saved = board.saved
    assert [a["motor"].pre_calibrated for a in saved["axes"]] == [True, True]
    assert [a["encoder"].direction for a in saved["axes"]] == [1, -1]
    assert [a["encoder"].pre_calibrated for a in saved["axes"]] == [False, False]  # no index
    assert saved["board"].enable_brake_resistor is True
    for a in (0, 1):
        assert enums.AXIS_STATE_ENCODER_OFFSET_CALIBRATION in board.snapshot(a)["state_log"]


def test_apply_without_calibration_survives_the_reboot(capsys):
    """Fault 6: save_configuration reboots before replying (ObjectLostError): exit 0."""
    rig, board = _board()
    assert odrive_setup.main(["--serial", "abc", "--apply"], finder=rig.finder) == 0
    assert "saved" in capsys.readouterr().out
    assert board.reboots == 1


def test_failed_calibration_exits_2_and_saves_nothing(capsys):
    """Fault 6: errors after the calibration are reported in one line; nothing saved."""
    rig, board = _board(calibrated=False)
    board.axes[1].encoder_connected = False
    argv = ["--serial", "abc", "--apply", "--calibrate"]
    assert odrive_setup.main(argv, finder=rig.finder) == odrive_setup.EXIT_CALIBRATION
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "axis1.encoder.error" in err and "NO_RESPONSE" in err, err
    assert board.reboots == 0


def test_save_refused_while_armed_exits_3(capsys):
    """Fault 6: save_configuration returns False while an axis is armed."""
    rig, board = _board(encoder_ready=True)
    axis = board.handle().axis0
    axis.requested_state = enums.AXIS_STATE_CLOSED_LOOP_CONTROL
    time.sleep(0.01)
    assert axis.current_state == enums.AXIS_STATE_CLOSED_LOOP_CONTROL
    assert odrive_setup.main(["--serial", "abc", "--apply"], finder=rig.finder) == 3
    assert "refused" in capsys.readouterr().err
    assert board.reboots == 0


def test_board_not_found_exits_1(capsys):
    rig, _ = _board()
    argv = ["--serial", "DEF", "--apply", "--timeout", "0.2"]
    assert odrive_setup.main(argv, finder=rig.finder) == 1
    assert "no board with serial DEF" in capsys.readouterr().err


def test_leftover_index_and_startup_flags_are_written_off(capsys):
    """Item 3: a board left with use_index (the index search joins the full calibration, then
    the offset calibration fails with INDEX_NOT_FOUND_YET) and startup flags set (run at every
    boot): --apply --calibrate writes every rig flag off, reads it back, and calibrates."""
    rig, board = _board(calibrated=False)
    boot = ("startup_encoder_offset_calibration", "startup_closed_loop_control", "enable_step_dir")
    for ax in board.axes:
        ax.encoder.use_index = True
        for flag in boot:
            setattr(ax.config, flag, True)
    argv = ["--serial", "abc", "--apply", "--calibrate", "--calibration-timeout", "3"]
    assert odrive_setup.main(argv, finder=rig.finder) == 0, capsys.readouterr().err
    assert board.reboots == 1
    for a in board.saved["axes"]:
        assert a["encoder"].use_index is False
        for flag in boot:
            assert getattr(a["config"], flag) is False, flag
    for a in (0, 1):
        assert enums.AXIS_STATE_ENCODER_INDEX_SEARCH not in board.snapshot(a)["state_log"]


class _DeafConfig(types.SimpleNamespace):
    """A config object that ignores writes of one attribute (a write the board did not take)."""

    def __setattr__(self, key, value):
        if key != "use_index":
            super().__setattr__(key, value)


def test_read_back_difference_exits_5_and_saves_nothing(capsys):
    """Item 3: every written value is read back; a difference names it and saves nothing."""
    tree = _tree()
    tree.axis1.encoder.config = _DeafConfig(use_index=True)
    tree.save_configuration = lambda: pytest.fail("saved")

    def finder(serial, token):
        return tree

    assert odrive_setup.main(["--serial", "abc", "--apply"], finder=finder) == 5
    err = capsys.readouterr().err
    assert "axis1.encoder.config.use_index = True, wrote False" in err, err
    assert "axis0" not in err


@pytest.mark.parametrize("spelled", ["0xABC", "abc", "0ABC", "0x0abc", " ABC "])
def test_serial_is_normalised_before_discovery(spelled: str, capsys) -> None:
    """odrive.find_any compares upper-case hex without 0x or leading zeros: every spelling of
    the board's serial must find it (the old .upper() missed '0xabc', '0ABC')."""
    rig, board = _board()
    argv = ["--serial", spelled, "--apply", "--timeout", "1.0"]
    assert odrive_setup.main(argv, finder=rig.finder) == 0, capsys.readouterr().err
    assert board.reboots == 1


def test_a_serial_that_is_not_hex_is_a_one_line_error(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        odrive_setup.main(["--serial", "20G1"])
    assert exc.value.code == 2
    assert "not a hex string" in capsys.readouterr().err


def test_plan_sizes_calib_range_for_the_short_scan() -> None:
    """encoder.cpp run_offset_calibration: the CPR check's tolerance is relative to the scan;
    at 4 pi the firmware's 0.02 would allow 7 counts, a quarter of its 29 at 16 pi."""
    from doggo_hw.odrive_config import CALIB_SCAN_DISTANCE_RAD, calib_range_for

    settings = odrive_setup.plan()
    for axis in ("axis0", "axis1"):
        assert settings[f"{axis}.encoder.config.calib_range"] == pytest.approx(0.02 * 4)
    assert calib_range_for(16 * 3.141592653589793) == pytest.approx(0.02)
    counts = CALIB_SCAN_DISTANCE_RAD * 2000 / (2 * 3.141592653589793 * 11)  # 363.6
    assert counts * settings["axis0.encoder.config.calib_range"] == pytest.approx(29.1, abs=0.1)


def test_a_full_pack_near_the_overvoltage_trip_is_warned(capsys) -> None:
    """main.cpp do_fast_checks: vbus above dc_bus_overvoltage_trip_level (1.07 x 24 V) trips;
    a full 6S pack (25.2 V) leaves 0.48 V for regeneration."""
    rig, board = _board()
    board.vbus = 25.2
    assert odrive_setup.main(["--serial", "abc", "--apply"], finder=rig.finder) == 0
    err = capsys.readouterr().err
    assert "WARNING" in err and "25.20 V" in err and "25.68 V" in err, err
    rig, board = _board()
    board.vbus = 24.0
    assert odrive_setup.main(["--serial", "abc", "--apply"], finder=rig.finder) == 0
    assert "WARNING" not in capsys.readouterr().err
