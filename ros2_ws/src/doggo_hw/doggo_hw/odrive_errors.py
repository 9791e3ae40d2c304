"""ODrive 0.5.x error words: reading them from a board and decoding them (``odrive.enums``)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from odrive import enums

#: Error tables: (attribute path below odrv, enum prefix in odrive.enums).
AXIS_ERROR_PATHS = (
    ("error", "AXIS_ERROR_"),
    ("motor.error", "MOTOR_ERROR_"),
    ("encoder.error", "ENCODER_ERROR_"),
    ("controller.error", "CONTROLLER_ERROR_"),
)
AXES = ("axis0", "axis1")


def _table(prefix: str) -> dict[int, str]:
    return {
        v: k
        for k, v in vars(enums).items()
        if k.startswith(prefix) and isinstance(v, int) and v != 0 and not k.endswith("_NONE")
    }


ERROR_TABLES: dict[str, dict[int, str]] = {
    p: _table(p)
    for p in ("ODRIVE_ERROR_", "AXIS_ERROR_", "MOTOR_ERROR_", "ENCODER_ERROR_", "CONTROLLER_ERROR_")
}


def decode_error(value: int, prefix: str) -> list[str]:
    """Names of the set bits of an error word (``prefix`` like ``"MOTOR_ERROR_"``)."""
    table = ERROR_TABLES[prefix]
    names = []
    for bit in range(64):
        flag = 1 << bit
        if value & flag:
            names.append(table.get(flag, f"{prefix}UNKNOWN_0x{flag:X}"))
    return names


def read_error_report(odrv: Any) -> dict[str, int]:
    """Every non-zero error word of a board: ``{"axis0.motor.error": 0x1000, ...}``."""
    report: dict[str, int] = {}
    value = int(odrv.error)
    if value:
        report["error"] = value
    for axis_name in AXES:
        axis = getattr(odrv, axis_name)
        for path, _ in AXIS_ERROR_PATHS:
            obj = axis
            for part in path.split("."):
                obj = getattr(obj, part)
            if int(obj):
                report[f"{axis_name}.{path}"] = int(obj)
    return report


def _prefix_of(path: str) -> str:
    if path == "error":
        return "ODRIVE_ERROR_"
    return dict(AXIS_ERROR_PATHS)[path.split(".", 1)[1]]


def format_error_report(report: Mapping[str, int]) -> list[str]:
    """Human-readable lines, e.g. ``axis1.motor.error=0x1000 MOTOR_ERROR_CURRENT_LIMIT_...``."""
    return [
        f"{path}=0x{value:X} {'|'.join(decode_error(value, _prefix_of(path)))}"
        for path, value in report.items()
    ]


def only_watchdog_errors(report: Mapping[str, int]) -> bool:
    """True if the only errors are axis-level watchdog expiries."""
    wd = enums.AXIS_ERROR_WATCHDOG_TIMER_EXPIRED
    return all(
        path in ("axis0.error", "axis1.error") and value == wd for path, value in report.items()
    )
