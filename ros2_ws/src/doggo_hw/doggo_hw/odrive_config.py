"""ODrive bridge configuration (YAML) and the joint <-> motor unit conversions.

Pure Python plus PyYAML: no rclpy, no odrive import, so the conversions can be used anywhere.

Units: joint side rad, rad/s, N·m (link side, contract convention); motor side turns,
turns/s, A, as the ODrive 0.5.x firmware reports them.

    motor_turns = direction * joint_rad * gear_ratio / (2 pi) + zero_offset_turns
    effort_nm   = direction * encoder_direction * gear_ratio * Kt * Iq
    (Kt = contract.MOTOR_TORQUE_CONSTANT_NM_PER_A)

``zero_offset_turns`` is the motor position [turns] at the contract's joint zero (upper
links horizontal).  The V3.5 encoders are incremental and Doggo powers on in that pose, so
the offset is 0 unless the boards are re-zeroed elsewhere.  ``encoder_direction`` is the
board's ``encoder.config.direction`` (±1, found by the encoder offset calibration): the
firmware's Iq has the sign of ``direction × torque`` (fw-v0.5.4 ``motor.cpp``
``Motor::update``; ``axis.cpp`` ``start_closed_loop_control`` sets that direction from the
encoder's), so the torque in the encoder's frame is ``encoder_direction × Kt × Iq``.

The controller defaults (input mode, current limit) are ``doggo_policy.actuator.ODRIVE``'s.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from doggo_policy import contract
from doggo_policy.actuator import (
    CONTROL_MODE_POSITION_CONTROL,
    INPUT_MODE_PASSTHROUGH,
    INPUT_MODE_POS_FILTER,
    ODRIVE,
)

SUPPORTED_INPUT_MODES = (INPUT_MODE_PASSTHROUGH, INPUT_MODE_POS_FILTER)
#: Hardware ceiling of an unmodified ODrive V3.5 [A]; Doggo runs 40 A (50 A from the Teensy).
MAX_CURRENT_LIMIT_A = 60.0
HOLD_MODES = ("last", "nominal")
#: Pole pairs of Doggo's T-motor MN5212.
POLE_PAIRS = 11
#: ``encoder.config.calib_scan_distance`` [rad electrical] of the start-up offset calibration:
#: a quarter of the firmware's 16 pi (``encoder.hpp``), see :func:`offset_calibration_travel_deg`.
CALIB_SCAN_DISTANCE_RAD = 4.0 * math.pi
#: The firmware's defaults (``encoder.hpp``): ``calib_range`` 0.02 at a 16 pi scan.
FIRMWARE_CALIB_RANGE = 0.02
FIRMWARE_CALIB_SCAN_DISTANCE_RAD = 16.0 * math.pi
#: [rad electrical] How far the rotor's lag behind the scanning field may differ between the
#: scan's start and end (gravity on the hanging leg changing as the link turns, cogging, the
#: belt taking up slack) before the CPR check fails: what the firmware's defaults allow,
#: 0.02 x 16 pi = 1.01 rad (29 counts at 2000 CPR and 11 pole pairs).
CALIB_SLACK_ELEC_RAD = FIRMWARE_CALIB_RANGE * FIRMWARE_CALIB_SCAN_DISTANCE_RAD


def calib_range_for(
    scan_distance_rad: float, slack_elec_rad: float = CALIB_SLACK_ELEC_RAD
) -> float:
    """``encoder.config.calib_range`` that tolerates ``slack_elec_rad`` of lag change.

    fw-v0.5.4 ``encoder.cpp`` ``Encoder::run_offset_calibration`` fails with
    ``ENCODER_ERROR_CPR_POLEPAIRS_MISMATCH`` when the counts of the forward scan differ from
    ``scan / (pole_pairs · 2π / cpr)`` by more than ``calib_range`` of it.  A lag change of
    ``δ`` rad electrical is ``δ · cpr / (2π · pole_pairs)`` counts, so the relative error is
    ``δ / scan``, whatever the CPR and pole pairs: a 4x shorter scan needs a 4x wider range
    for the same slack.
    """
    return slack_elec_rad / scan_distance_rad


#: ``encoder.config.calib_range`` of the start-up scan: 0.08 at 4 pi (±29 counts of 364).  It
#: still catches a wrong pole-pair count (7 instead of 11: 57 % off) or a CPR 20 % off (2400
#: instead of 2000), not 2048 instead of 2000 (2.4 %): docs/hardware.md says how the encoder's
#: CPR is confirmed.
CALIB_RANGE = calib_range_for(CALIB_SCAN_DISTANCE_RAD)
#: ``motor.config.current_lim`` [A] in the damped safe state (zero stiffness, damping only):
#: link torque at most the gear ratio x 10 A x the torque constant (``actuator.ODRIVE``), about
#: 0.73 N·m, a leg a person can move.
DAMPED_CURRENT_LIMIT_A = 10.0
SAFE_STATES = ("damped", "idle")

#: Axis flags (path below ``axisN``) the rig depends on, all off (fw-v0.5.4 ``axis.hpp``,
#: ``encoder.hpp``): no index (``use_index`` adds an index search to the full calibration and
#: makes the offset calibration fail with INDEX_NOT_FOUND_YET, ``encoder.cpp``
#: ``run_offset_calibration``); nothing at boot (``axis.cpp`` ``run_state_machine_loop`` runs
#: the ``startup_*`` states at every power-up: a scan or closed loop under the standing robot);
#: no step/dir input and no sensorless mode (the host sends positions over USB).
RIG_FLAGS: dict[str, bool] = {
    "encoder.config.use_index": False,
    "config.startup_motor_calibration": False,
    "config.startup_encoder_index_search": False,
    "config.startup_encoder_offset_calibration": False,
    "config.startup_closed_loop_control": False,
    "config.startup_homing": False,
    "config.enable_step_dir": False,
    "config.step_dir_always_on": False,
    "config.enable_sensorless_mode": False,
}

_HEX = re.compile(r"^(0x)?[0-9A-Fa-f]+$")
_TOP_KEY = "odrive"


class ConfigError(ValueError):
    """The ODrive configuration is invalid (the message says where and why)."""


@dataclass(frozen=True)
class AxisConfig:
    """One contract joint driven by one ODrive axis."""

    joint: str
    serial: str  #: board serial number, upper-case hex without leading zeros (as odrivetool)
    axis: int  #: 0 or 1
    direction: int  #: +1 or -1: sign from joint angle to motor turns
    zero_offset_turns: float  #: motor position at joint zero [turns]
    gear_ratio: float = contract.GEAR_RATIO  #: motor turns per link turn


@dataclass(frozen=True)
class ODriveConfig:
    """Everything the bridge needs; ``axes`` is in contract joint order."""

    axes: tuple[AxisConfig, ...]
    command_timeout_s: float = 0.1  #: no command for this long -> hold
    idle_after_s: float = 1.0  #: holding for this long -> AXIS_STATE_IDLE
    watchdog_timeout_s: float = 0.25  #: firmware watchdog (axis.config.watchdog_timeout)
    control_mode: int = CONTROL_MODE_POSITION_CONTROL
    input_mode: int = ODRIVE.input_mode  #: controller.config.input_mode
    current_limit_a: float = ODRIVE.current_limit_a  #: motor.config.current_lim
    cycle_rate_hz: float = 2.0 * contract.CONTROL_RATE_HZ  #: per-board loop rate, 0 = free
    discovery_timeout_s: float = 3.0  #: one find_any attempt
    reconnect_period_s: float = 1.0  #: pause between discovery attempts
    arm_timeout_s: float = 1.0  #: wait for CLOSED_LOOP_CONTROL after requesting it
    rearm_ramp_s: float = 1.0  #: after a re-arm, ramp from the measured pose to the command
    error_check_period_s: float = 0.5  #: full error scan period while connected
    calib_scan_distance_rad: float = CALIB_SCAN_DISTANCE_RAD  #: offset calibration scan
    calib_range: float = CALIB_RANGE  #: encoder.config.calib_range of that scan
    hold_mode: str = "last"  #: "last" command (or pose at arming) or contract "nominal"
    safe_state: str = "damped"  #: after holding: "damped" (zero stiffness) or "idle" (limp)
    damped_current_limit_a: float = DAMPED_CURRENT_LIMIT_A  #: current_lim while damped
    serials_are_placeholders: bool = False  #: true in the shipped default file

    def boards(self) -> dict[str, tuple[AxisConfig, ...]]:
        """Serial -> its axes sorted by axis index, boards in order of first appearance."""
        out: dict[str, list[AxisConfig]] = {}
        for ax in self.axes:
            out.setdefault(ax.serial, []).append(ax)
        return {s: tuple(sorted(a, key=lambda x: x.axis)) for s, a in out.items()}

    def axis_for(self, joint: str) -> AxisConfig:
        """The AxisConfig of a contract joint."""
        return self.axes[contract.joint_index(joint)]


def expected_axis_settings() -> dict[str, float | int | bool]:
    """What every axis must hold (path below ``axisN``): the gains, limit and motor / encoder
    constants of ``doggo_policy.actuator.ODRIVE`` (what the policy was trained with), the
    motor's pole pairs and :data:`RIG_FLAGS`.  ``odrive_setup`` writes them; the bridge reads
    them back at connect."""
    return {
        "motor.config.pole_pairs": POLE_PAIRS,
        "motor.config.torque_constant": ODRIVE.torque_constant_nm_per_a,
        "encoder.config.cpr": ODRIVE.encoder_cpr,
        "controller.config.vel_limit": ODRIVE.vel_limit,
        "controller.config.pos_gain": ODRIVE.pos_gain,
        "controller.config.vel_gain": ODRIVE.vel_gain,
        "controller.config.vel_integrator_gain": ODRIVE.vel_integrator_gain,
        **RIG_FLAGS,
    }


def setting_matches(board_value: object, expected: float | int | bool) -> bool:
    """Whether a value read from a board is the expected one (floats travel as float32)."""
    if isinstance(expected, bool | int):
        return board_value == expected
    try:
        return math.isclose(float(board_value), expected, rel_tol=1e-6, abs_tol=1e-9)  # type: ignore[arg-type]  # non-numbers raise, caught below
    except (TypeError, ValueError):
        return False


# --------------------------------------------------------------------------------------------
# Conversions (pure)
# --------------------------------------------------------------------------------------------
def joint_to_motor_turns(joint_rad: float, ax: AxisConfig) -> float:
    """Joint angle [rad] -> motor position [turns]."""
    return ax.direction * joint_rad * ax.gear_ratio / (2.0 * math.pi) + ax.zero_offset_turns


def motor_turns_to_joint(turns: float, ax: AxisConfig) -> float:
    """Motor position [turns] -> joint angle [rad]."""
    return ax.direction * (turns - ax.zero_offset_turns) * 2.0 * math.pi / ax.gear_ratio


def motor_vel_to_joint(turns_per_s: float, ax: AxisConfig) -> float:
    """Motor velocity [turns/s] -> joint velocity [rad/s]."""
    return ax.direction * turns_per_s * 2.0 * math.pi / ax.gear_ratio


def motor_current_to_joint_effort(iq_a: float, ax: AxisConfig, encoder_direction: int) -> float:
    """Measured Iq [A] -> link-side joint torque [N·m] (8.27·Iq/KV, times gear ratio).

    ``encoder_direction``: the axis's ``encoder.config.direction`` (see the module docstring).
    """
    kt = contract.MOTOR_TORQUE_CONSTANT_NM_PER_A
    return ax.direction * encoder_direction * ax.gear_ratio * kt * iq_a


def offset_calibration_travel_deg(
    scan_distance_rad: float = CALIB_SCAN_DISTANCE_RAD,
    pole_pairs: int = POLE_PAIRS,
    gear_ratio: float = contract.GEAR_RATIO,
) -> float:
    """Link travel [deg] each way from its pose that an encoder offset calibration may need.

    fw-v0.5.4 ``encoder.cpp`` ``Encoder::run_offset_calibration`` first locks the rotor at
    electrical phase ``-scan/2`` (it snaps up to pi electrical rad either way), then turns it
    ``scan`` electrical rad forward and back; which way is forward depends on the motor
    wiring.  Electrical rad / pole pairs = motor rad; / gear ratio = link rad.
    """
    return math.degrees((scan_distance_rad + math.pi) / pole_pairs / gear_ratio)


def normalize_serial(serial: object, where: str = "serial") -> str:
    """Serial as odrive.find_any compares it: upper-case hex, no '0x', no leading zeros."""
    if not isinstance(serial, str):
        raise ConfigError(
            f"{where}: serial must be a quoted hex string (YAML reads 2087377E3548-like values "
            f"unquoted as numbers), got {serial!r}"
        )
    s = serial.strip()
    if not _HEX.match(s):
        raise ConfigError(f"{where}: serial {serial!r} is not a hex string")
    return format(int(s, 16), "X")


# --------------------------------------------------------------------------------------------
# Parsing / validation
# --------------------------------------------------------------------------------------------
def _number(raw: Mapping[str, Any], key: str, default: float, where: str) -> float:
    value = raw.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{where}.{key}: expected a finite number, got {value!r}")
    return float(value)


def _positive(raw: Mapping[str, Any], key: str, default: float, where: str) -> float:
    value = _number(raw, key, default, where)
    if value <= 0.0:
        raise ConfigError(f"{where}.{key}: must be > 0, got {value}")
    return value


def _parse_axis(joint: str, raw: object) -> AxisConfig:
    where = f"odrive.joints.{joint}"
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{where}: expected a mapping, got {raw!r}")
    unknown = set(raw) - {"serial", "axis", "direction", "zero_offset_turns", "gear_ratio"}
    if unknown:
        raise ConfigError(f"{where}: unknown keys {sorted(unknown)}")
    for key in ("serial", "axis", "direction"):
        if key not in raw:
            raise ConfigError(f"{where}: missing '{key}'")
    axis = raw["axis"]
    if isinstance(axis, bool) or axis not in (0, 1):
        raise ConfigError(f"{where}.axis: must be 0 or 1, got {axis!r}")
    direction = raw["direction"]
    if isinstance(direction, bool) or direction not in (1, -1):
        raise ConfigError(f"{where}.direction: must be +1 or -1, got {direction!r}")
    return AxisConfig(
        joint=joint,
        serial=normalize_serial(raw["serial"], f"{where}.serial"),
        axis=int(axis),
        direction=int(direction),
        zero_offset_turns=_number(raw, "zero_offset_turns", 0.0, where),
        gear_ratio=_positive(raw, "gear_ratio", contract.GEAR_RATIO, where),
    )


def _parse_joints(raw: Mapping[str, Any], where: str) -> tuple[AxisConfig, ...]:
    """``joints``: every contract joint mapped, each to its own board axis."""
    joints = raw.get("joints")
    if not isinstance(joints, Mapping):
        raise ConfigError(f"{where}.joints: expected a mapping joint name -> axis settings")
    extra = [j for j in joints if j not in contract.JOINT_NAMES]
    if extra:
        raise ConfigError(
            f"{where}.joints: {extra} are not contract joints {list(contract.JOINT_NAMES)}"
        )
    missing = [j for j in contract.JOINT_NAMES if j not in joints]
    if missing:
        raise ConfigError(f"{where}.joints: contract joints {missing} are not mapped")
    axes = tuple(_parse_axis(j, joints[j]) for j in contract.JOINT_NAMES)
    seen: dict[tuple[str, int], str] = {}
    for ax in axes:
        key = (ax.serial, ax.axis)
        if key in seen:
            raise ConfigError(
                f"{where}.joints: {seen[key]} and {ax.joint} both use board {ax.serial} "
                f"axis{ax.axis}"
            )
        seen[key] = ax.joint
    return axes


def _parse_modes(raw: Mapping[str, Any], defaults: ODriveConfig, where: str) -> tuple[int, int]:
    """``control_mode`` (position control only) and ``input_mode`` (passthrough or filter)."""
    control_mode = raw.get("control_mode", defaults.control_mode)
    if control_mode != CONTROL_MODE_POSITION_CONTROL:
        raise ConfigError(
            f"{where}.control_mode: only CONTROL_MODE_POSITION_CONTROL "
            f"({CONTROL_MODE_POSITION_CONTROL}) is supported, got {control_mode!r}"
        )
    input_mode = raw.get("input_mode", defaults.input_mode)
    if input_mode not in SUPPORTED_INPUT_MODES or isinstance(input_mode, bool):
        raise ConfigError(
            f"{where}.input_mode: must be PASSTHROUGH ({INPUT_MODE_PASSTHROUGH}) or "
            f"POS_FILTER ({INPUT_MODE_POS_FILTER}), got {input_mode!r}"
        )
    return int(control_mode), int(input_mode)


def _parse_safe_state(
    raw: Mapping[str, Any], defaults: ODriveConfig, current: float, where: str
) -> tuple[str, float]:
    """``safe_state`` and ``damped_current_limit_a`` (at most ``current_limit_a``)."""
    safe = raw.get("safe_state", defaults.safe_state)
    if safe not in SAFE_STATES:
        raise ConfigError(f"{where}.safe_state: must be one of {SAFE_STATES}, got {safe!r}")
    damped = _positive(raw, "damped_current_limit_a", defaults.damped_current_limit_a, where)
    if damped > current:
        raise ConfigError(
            f"{where}.damped_current_limit_a: {damped} A exceeds current_limit_a {current} A"
        )
    return str(safe), damped


def _parse_limits(
    raw: Mapping[str, Any], defaults: ODriveConfig, where: str
) -> tuple[float, str, float, bool]:
    """``current_limit_a``, ``hold_mode``, ``cycle_rate_hz`` and ``serials_are_placeholders``."""
    current = _positive(raw, "current_limit_a", defaults.current_limit_a, where)
    if current > MAX_CURRENT_LIMIT_A:
        raise ConfigError(f"{where}.current_limit_a: {current} A exceeds {MAX_CURRENT_LIMIT_A} A")
    hold_mode = raw.get("hold_mode", defaults.hold_mode)
    if hold_mode not in HOLD_MODES:
        raise ConfigError(f"{where}.hold_mode: must be one of {HOLD_MODES}, got {hold_mode!r}")
    cycle = _number(raw, "cycle_rate_hz", defaults.cycle_rate_hz, where)
    if cycle < 0.0:
        raise ConfigError(f"{where}.cycle_rate_hz: must be >= 0 (0 = unthrottled), got {cycle}")
    placeholders = raw.get("serials_are_placeholders", False)
    if not isinstance(placeholders, bool):
        raise ConfigError(f"{where}.serials_are_placeholders: expected true/false")
    return current, str(hold_mode), cycle, placeholders


def parse_config(data: Mapping[str, Any]) -> ODriveConfig:
    """Validate a loaded YAML document (top-level key ``odrive``) into an ODriveConfig."""
    if not isinstance(data, Mapping) or _TOP_KEY not in data:
        raise ConfigError(f"the configuration needs a top-level '{_TOP_KEY}:' mapping")
    raw = data[_TOP_KEY]
    if not isinstance(raw, Mapping):
        raise ConfigError(f"'{_TOP_KEY}' must be a mapping")
    where = _TOP_KEY
    defaults = ODriveConfig(axes=())
    known = set(ODriveConfig.__dataclass_fields__) - {"axes"} | {"joints"}
    unknown = set(raw) - known
    if unknown:
        raise ConfigError(f"{where}: unknown keys {sorted(unknown)}; known: {sorted(known)}")
    axes = _parse_joints(raw, where)
    control_mode, input_mode = _parse_modes(raw, defaults, where)
    current, hold_mode, cycle, placeholders = _parse_limits(raw, defaults, where)
    safe_state, damped_current = _parse_safe_state(raw, defaults, current, where)
    calib_range = _positive(raw, "calib_range", defaults.calib_range, where)
    if calib_range >= 1.0:
        raise ConfigError(f"{where}.calib_range: must be < 1 (relative), got {calib_range}")

    def pos(key: str) -> float:
        return _positive(raw, key, getattr(defaults, key), where)

    return ODriveConfig(
        axes=axes,
        command_timeout_s=pos("command_timeout_s"),
        idle_after_s=pos("idle_after_s"),
        watchdog_timeout_s=pos("watchdog_timeout_s"),
        control_mode=control_mode,
        input_mode=input_mode,
        current_limit_a=current,
        cycle_rate_hz=cycle,
        discovery_timeout_s=pos("discovery_timeout_s"),
        reconnect_period_s=pos("reconnect_period_s"),
        arm_timeout_s=pos("arm_timeout_s"),
        rearm_ramp_s=pos("rearm_ramp_s"),
        error_check_period_s=pos("error_check_period_s"),
        calib_scan_distance_rad=pos("calib_scan_distance_rad"),
        calib_range=calib_range,
        hold_mode=hold_mode,
        safe_state=safe_state,
        damped_current_limit_a=damped_current,
        serials_are_placeholders=placeholders,
    )


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate mapping keys (PyYAML silently keeps the last)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise ConfigError(f"duplicate key {key!r} (line {key_node.start_mark.line + 1})")
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def parse_yaml(text: str) -> ODriveConfig:
    """Validate a YAML document (duplicate keys are errors)."""
    return parse_config(yaml.load(text, Loader=_UniqueKeyLoader))


def load_config(path: str | Path) -> ODriveConfig:
    """Read and validate a YAML file (ConfigError names the file on failure)."""
    path = Path(path)
    try:
        text = path.read_text()
        data = yaml.load(text, Loader=_UniqueKeyLoader)
    except (OSError, yaml.YAMLError, ConfigError) as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from exc
    try:
        return parse_config(data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def default_config_path() -> Path:
    """The installed share/doggo_hw/config/odrive.yaml, else the source tree's copy."""
    try:
        from ament_index_python.packages import get_package_share_directory

        installed = Path(get_package_share_directory("doggo_hw")) / "config" / "odrive.yaml"
        if installed.is_file():
            return installed
    except Exception:  # PackageNotFoundError or no ament index at all
        pass
    return Path(__file__).resolve().parents[1] / "config" / "odrive.yaml"
