"""One-time ODrive V3.5 configuration for Doggo (firmware 0.5.x, ``odrive==0.5.4``).

``ros2 run doggo_hw odrive_setup --serial 2061377C3548 [--apply] [--calibrate]
[--brake-resistance OHM | --no-brake-resistor]`` (``scripts/ros2run doggo_hw odrive_setup ...``
without ros2cli)

Without ``--apply`` it only prints the settings it would write (a dry run).  With ``--apply``
it writes them to the board found by serial number and saves the configuration (the board
reboots).  ``--calibrate`` (legs hanging free) first runs the full calibration on both axes:
motor resistance and inductance (4.25 s, the rotor stays put), then the encoder offset
calibration (the rotor turns: see ``odrive_config.offset_calibration_travel_deg``); it waits
until each axis has taken the request (``requested_state`` reads UNDEFINED) and is IDLE
again, checks every error, and marks the motor as pre-calibrated.  The encoder is not marked:
without an index the firmware resets ``encoder.config.pre_calibrated`` (fw-v0.5.4
``encoder.cpp`` ``Encoder::check_pre_calibrated``), so ``odrive_node`` runs the offset
calibration after every power-up.

Brake resistor: ``config.enable_brake_resistor`` is set (its change takes effect after the
reboot of the save; for ``--calibrate`` ``clear_errors()`` arms it first, fw-v0.5.4
``main.cpp`` ``ODrive::clear_errors``, else every motor refuses to arm with
``MOTOR_ERROR_BRAKE_RESISTOR_DISARMED``).  ``config.brake_resistance`` is left at the board's
own default unless ``--brake-resistance`` is given: the firmware's default is the resistor
the board ships with (``Firmware/Board/v3/Inc/board.h``: 2.0 Ω for a V3.5 48/56 V board,
0.47 Ω for a 24 V board).  Give the value of a resistor you fitted yourself; a value below
the true resistance lets regenerated current into the supply, above it heats the resistor
more than needed.  ``--no-brake-resistor`` for a board with no resistor connected (enabling
it without one can break the power supply).

Flags: every flag the rig depends on is written off and read back
(``odrive_config.RIG_FLAGS``): a leftover ``encoder.config.use_index`` would add an index
search (the rotor spins 100 electrical turns) to the full calibration and make its offset
calibration fail with ``ENCODER_ERROR_INDEX_NOT_FOUND_YET``; a ``startup_*`` flag would run its
state at every boot (fw-v0.5.4 ``axis.cpp`` ``run_state_machine_loop``).  Every written value
is read back before the calibration; a difference is exit code 5 and nothing is saved.

Regenerated current: ``config.dc_max_negative_current`` = -5 A.  fw-v0.5.4 ``low_level.cpp``
``update_brake_current`` disarms everything with ``ODRIVE_ERROR_DC_BUS_OVER_REGEN_CURRENT``
when the bus current (the motors' plus the brake resistor's) goes below it; the firmware's
-0.01 A (``odrive_main.h``) trips on any regeneration the resistor does not absorb.  -5 A
lets up to 5 A flow back into a supply that can sink it (a battery); on a bench supply that
cannot, set it back to -0.01 A so that the resistor takes it all.  Regeneration raises the
bus voltage: ``ODrive::do_fast_checks`` (``main.cpp``) trips ``ODRIVE_ERROR_DC_BUS_OVER_VOLTAGE``
above ``config.dc_bus_overvoltage_trip_level``, 1.07 × the board's rating (25.68 V on a 24 V
board), only 0.48 V above a full 6S pack (6 × 4.2 V = 25.2 V).  With ``--apply`` the tool
reads ``vbus_voltage`` and the trip level and warns when the margin is below
:data:`OVERVOLTAGE_MARGIN_V`.

``--serial`` accepts the serial as odrivetool prints it or with a ``0x`` prefix, in either
case, with or without leading zeros (``odrive_config.normalize_serial``).

Exit codes: 0 done (or dry run), 1 board not found, 2 calibration failed, 3
``save_configuration`` refused (an axis is armed), 4 board lost during the set-up, 5 a value
read back differs from the one written.

Values: T-motor MN5212 (11 pole pairs, KV 340), AS5047P in ABI mode (2000 counts per motor
turn), and the controller settings of ``doggo_policy.actuator.ODRIVE`` (the same values the
simulator derives its actuator from).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from typing import Any

from doggo_hw.odrive_config import (
    CALIB_RANGE,
    CALIB_SCAN_DISTANCE_RAD,
    ConfigError,
    expected_axis_settings,
    normalize_serial,
    setting_matches,
)
from doggo_policy.actuator import CONTROL_MODE_POSITION_CONTROL, ODRIVE

CALIBRATION_CURRENT_A = 10.0
#: odrive.enums values (checked against the package in test_odrive_setup).
AXIS_STATE_UNDEFINED = 0
AXIS_STATE_IDLE = 1
AXIS_STATE_FULL_CALIBRATION_SEQUENCE = 3
EXIT_NOT_FOUND, EXIT_CALIBRATION, EXIT_SAVE_REFUSED, EXIT_LOST, EXIT_READBACK = 1, 2, 3, 4, 5
#: [A] ``config.dc_max_negative_current`` (see the module docstring).
DC_MAX_NEGATIVE_CURRENT_A = -5.0
#: [V] Warn when the bus is closer than this to the over-voltage trip: 5 A of regeneration
#: into a pack of 0.1 ohm internal resistance (an assumed figure for a small 6S LiPo) lifts
#: the bus by 0.5 V, and a fully charged pack sits 0.48 V below a 24 V board's trip.
OVERVOLTAGE_MARGIN_V = 1.0


def plan(brake_resistance: float | None = None, brake_resistor: bool = True) -> dict[str, Any]:
    """Attribute path -> value for one board (both axes); see the module docstring."""
    settings: dict[str, Any] = {"config.enable_brake_resistor": brake_resistor}
    if brake_resistance is not None:
        settings["config.brake_resistance"] = brake_resistance
    settings["config.dc_max_negative_current"] = DC_MAX_NEGATIVE_CURRENT_A
    for axis in ("axis0", "axis1"):
        settings.update(
            {
                f"{axis}.motor.config.current_lim": ODRIVE.current_limit_a,
                f"{axis}.motor.config.calibration_current": CALIBRATION_CURRENT_A,
                f"{axis}.motor.config.motor_type": 0,  # MOTOR_TYPE_HIGH_CURRENT
                f"{axis}.encoder.config.bandwidth": ODRIVE.encoder_bandwidth,
                f"{axis}.encoder.config.mode": 0,  # ENCODER_MODE_INCREMENTAL (ABI)
                f"{axis}.encoder.config.calib_scan_distance": CALIB_SCAN_DISTANCE_RAD,
                f"{axis}.encoder.config.calib_range": CALIB_RANGE,  # sized for that scan
                f"{axis}.controller.config.control_mode": CONTROL_MODE_POSITION_CONTROL,
                f"{axis}.controller.config.input_mode": ODRIVE.input_mode,
                f"{axis}.controller.config.input_filter_bandwidth": ODRIVE.input_filter_bandwidth,
                f"{axis}.config.enable_watchdog": False,  # the bridge arms it at start-up
            }
        )
        # pole pairs, Kt, CPR, vel_limit, the gains (0.5.x units: pos_gain (turn/s)/turn,
        # vel_gain N·m/(turn/s), vel_integrator_gain N·m/((turn/s)·s)) and every flag
        # (use_index, startup_*, step/dir, sensorless) off: what the bridge checks
        settings.update({f"{axis}.{k}": v for k, v in expected_axis_settings().items()})
    return settings


def _set(obj: Any, path: str, value: Any) -> None:
    *parents, leaf = path.split(".")
    for p in parents:
        obj = getattr(obj, p)
    setattr(obj, leaf, value)


def apply(odrv: Any, settings: dict[str, Any]) -> None:
    """Write settings to a connected board (any object with the 0.5.x attribute tree)."""
    for path, value in settings.items():
        _set(odrv, path, value)


def _get(obj: Any, path: str) -> Any:
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj


def verify(odrv: Any, settings: dict[str, Any]) -> list[str]:
    """Read every setting back; one line per value the board does not hold."""
    wrong = []
    for path, value in settings.items():
        got = _get(odrv, path)
        if not setting_matches(got, value):
            wrong.append(f"{path} = {got!r}, wrote {value!r}")
    return wrong


def wait_idle(axes: Sequence[Any], timeout_s: float, poll_s: float = 0.1) -> bool:
    """Until every axis has taken its request and is IDLE again (False on timeout).

    Right after a request ``current_state`` may still read IDLE: the axis thread takes
    ``requested_state`` within a millisecond and then resets it to UNDEFINED (fw-v0.5.4
    ``axis.cpp`` ``run_idle_loop`` / ``run_state_machine_loop``).
    """
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        states = [(ax.requested_state, ax.current_state) for ax in axes]
        if all(s == (AXIS_STATE_UNDEFINED, AXIS_STATE_IDLE) for s in states):
            return True
        time.sleep(poll_s)
    return False


def calibrate(odrv: Any, timeout_s: float) -> str:
    """Full calibration of both axes; returns "" or why it failed (one line)."""
    from doggo_hw.odrive_errors import format_error_report, read_error_report

    odrv.clear_errors()  # also arms the brake resistor (see the module docstring)
    axes = (odrv.axis0, odrv.axis1)
    for axis in axes:
        axis.requested_state = AXIS_STATE_FULL_CALIBRATION_SEQUENCE
    if not wait_idle(axes, timeout_s):
        for axis in axes:
            axis.requested_state = AXIS_STATE_IDLE
        return f"calibration did not finish within {timeout_s:g} s"
    errors = format_error_report(read_error_report(odrv))
    if errors:
        return "calibration failed: " + "; ".join(errors)
    for name, axis in zip(("axis0", "axis1"), axes, strict=True):
        if not (axis.motor.is_calibrated and axis.encoder.is_ready):
            return f"calibration failed: {name} motor or encoder not calibrated (no error set)"
        axis.motor.config.pre_calibrated = True
    return ""


def save(odrv: Any) -> bool:
    """``save_configuration()``; True once the board saved (and rebooted), False if refused.

    fw-v0.5.4 ``main.cpp`` ``ODrive::save_configuration`` returns false while any motor is
    armed; otherwise it reboots before replying, which the odrive package reports as
    ``ObjectLostError`` (as its own ``configuration.restore_config`` expects).
    """
    try:
        return bool(odrv.save_configuration())
    except _lost_error():
        return True


def _lost_error() -> type[Exception]:
    """``fibre.libfibre.ObjectLostError`` (importing odrive puts its own fibre on sys.path)."""
    import odrive

    return odrive.fibre.ObjectLostError


def overvoltage_warning(vbus_v: float, trip_v: float) -> str:
    """A warning when the bus is within :data:`OVERVOLTAGE_MARGIN_V` of the trip, else ""."""
    margin = trip_v - vbus_v
    if margin >= OVERVOLTAGE_MARGIN_V:
        return ""
    return (
        f"vbus {vbus_v:.2f} V is {margin:.2f} V below dc_bus_overvoltage_trip_level "
        f"{trip_v:.2f} V: regeneration (up to {-DC_MAX_NEGATIVE_CURRENT_A:g} A into the supply) "
        "may trip ODRIVE_ERROR_DC_BUS_OVER_VOLTAGE; charge the pack less (e.g. 4.1 V per cell) "
        "or use a 48 V board"
    )


def _serial(text: str) -> str:
    try:
        return normalize_serial(text, "--serial")
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _positive_ohm(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"brake resistance must be > 0 ohm, got {text}")
    return value


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """Command line (see the module docstring)."""
    ap = argparse.ArgumentParser(prog="odrive_setup", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--serial", required=True, type=_serial, help="board serial number (hex, any case, 0x ok)"
    )
    ap.add_argument("--apply", action="store_true", help="write, save and reboot")
    ap.add_argument("--calibrate", action="store_true", help="run motor + encoder calibration")
    ap.add_argument("--timeout", type=float, default=10.0, help="discovery timeout [s]")
    ap.add_argument("--calibration-timeout", type=float, default=30.0, help="[s]")
    brake = ap.add_mutually_exclusive_group()
    brake.add_argument(
        "--brake-resistance",
        type=_positive_ohm,
        default=None,
        metavar="OHM",
        help="config.brake_resistance; default: keep the board's own (2.0 ohm on a 48/56 V "
        "V3.5, 0.47 ohm on a 24 V board: the resistor each ships with)",
    )
    brake.add_argument(
        "--no-brake-resistor", action="store_true", help="no brake resistor is connected"
    )
    return ap.parse_args(argv)


def _fail(code: int, message: str) -> int:
    print(f"odrive_setup: {message}", file=sys.stderr)
    return code


def main(argv: list[str] | None = None, finder: Any = None) -> int:
    """Console tool; see the module docstring.  ``finder``: the bridge's discovery signature."""
    args = parse_args(argv)
    settings = plan(args.brake_resistance, not args.no_brake_resistor)
    for k, v in settings.items():
        print(f"{k} = {v}")
    if args.brake_resistance is None and not args.no_brake_resistor:
        print("config.brake_resistance: the board's own default (see --brake-resistance)")
    if not args.apply:
        print("(dry run: nothing written; add --apply)")
        return 0
    from doggo_hw.odrive_discovery import discover, usb_finder

    odrv = discover(args.serial, finder or usb_finder, args.timeout)
    if odrv is None:
        return _fail(EXIT_NOT_FOUND, f"no board with serial {args.serial} within {args.timeout} s")
    try:
        warning = overvoltage_warning(
            float(odrv.vbus_voltage), float(odrv.config.dc_bus_overvoltage_trip_level)
        )
        if warning:
            print(f"odrive_setup: WARNING: {warning}", file=sys.stderr)
        apply(odrv, settings)
        wrong = verify(odrv, settings)
        if wrong:
            return _fail(
                EXIT_READBACK, "read-back differs: " + "; ".join(wrong) + "; nothing saved"
            )
        why = calibrate(odrv, args.calibration_timeout) if args.calibrate else ""
        if why:
            return _fail(EXIT_CALIBRATION, f"{why}; nothing saved")
        if not save(odrv):
            return _fail(EXIT_SAVE_REFUSED, "save_configuration refused: an axis is armed")
    except _lost_error():
        return _fail(EXIT_LOST, f"board {args.serial} lost during the set-up (USB?)")
    print("saved; the board reboots")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
