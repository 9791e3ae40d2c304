"""``bench_node``'s ROS parameters, declared once (:mod:`doggo_policy.node_params`).

The disturbance parameters (``disturbance`` ... ``seed``) are writable and validated together
as a profile (:func:`profiles.validate`, :func:`profiles.check_rig_reach`) by the node;
``fade_s`` and ``interlock_grace_s`` apply live; every other parameter is read at start-up.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from bench_driver import profiles
from bench_driver.link import check_baud
from doggo_policy import contract
from doggo_policy import node_params as np_
from doggo_policy.node_params import param

#: The Due's udev name (docker/udev/99-doggo.rules): the ODrives are ``/dev/ttyACM*`` too, so
#: a ``ttyACM`` number can name an ODrive after a re-plug.
DEFAULT_PORT = "/dev/bench_due"
#: Node parameter -> ProfileConfig field.
PROFILE_PARAMS: dict[str, str] = {
    "disturbance": "mode",
    "delta_deg_s": "delta_deg_s",
    "epsilon_deg": "epsilon_deg",
    "amplitude_m": "amplitude_m",
    "ramp_rate_deg_s": "ramp_rate_deg_s",
    "ramp_limit_deg": "ramp_limit_deg",
    "ramp_axis_deg": "ramp_axis_deg",
    "random_tilt_deg": "random_tilt_deg",
    "noise_m": "noise_m",
    "seed": "seed",
}
#: The ready topics the bench waits for (``interlock_topics``' default).
INTERLOCK_TOPICS = (contract.ODRIVE_READY_TOPIC, contract.IMU_READY_TOPIC, contract.RUNNING_TOPIC)
_D = profiles.ProfileConfig()


def usable_baud(value: Any) -> str | None:
    """Refuses 1200 baud (it erases the Due) and anything but a positive integer."""
    try:
        check_baud(value)
    except (TypeError, ValueError) as exc:
        return f"is refused ({exc})"
    return None


def _profile(field: str, description: str, unit: str = "") -> Any:
    """A writable disturbance parameter (checked by the node, as one profile)."""
    return param(getattr(_D, field), description, unit=unit, read_only=False)


@dataclass(frozen=True)
class BenchNodeParams:
    """Every parameter of ``bench_node``."""

    port: str = param(DEFAULT_PORT, "serial port of the Due's native USB (its udev name)")
    baud: int = param(115200, "serial baud rate; never 1200 (erases the Due)", check=usable_baud)
    emulate: bool = param(False, "in-process pty Due emulator instead of port")
    setpoint_rate_hz: float = param(
        100.0, "SETPOINT stream rate", unit="Hz", check=np_.in_range(1.0, 500.0)
    )
    hinge_radius_m: float = param(
        _D.geometry.hinge_radius_m, "platform hinge radius", unit="m", check=np_.positive
    )
    disturbance: str = _profile("mode", "disturbance profile: sine, ramp, random or off")
    delta_deg_s: float = _profile("delta_deg_s", "sine phase rate delta", "deg/s")
    epsilon_deg: float = _profile("epsilon_deg", "sine phase interval epsilon", "deg")
    amplitude_m: float = _profile("amplitude_m", "stroke amplitude (<= the soft limit)", "m")
    ramp_rate_deg_s: float = _profile("ramp_rate_deg_s", "ramp tilt rate", "deg/s")
    ramp_limit_deg: float = _profile("ramp_limit_deg", "ramp tilt limit (reachable)", "deg")
    ramp_axis_deg: float = _profile("ramp_axis_deg", "ramp tilt axis", "deg")
    random_tilt_deg: float = _profile("random_tilt_deg", "random tilt RMS", "deg")
    noise_m: float = _profile("noise_m", "stroke noise", "m")
    seed: int = _profile("seed", "random profile seed")
    fade_s: float = param(
        1.0, "fade-in and cross-fade time", unit="s", read_only=False, check=np_.non_negative
    )
    auto_start: bool = param(True, "start after connecting, once the interlock allows")
    auto_home: bool = param(True, "home an unhomed Due before starting")
    resume_after_reconnect: bool = param(False, "keep running across a lost link")
    reconnect_period_s: float = param(0.5, "reconnect period", unit="s", check=np_.positive)
    telemetry_timeout_s: float = param(
        0.5, "older Due telemetry stops the setpoint stream", unit="s", check=np_.positive
    )
    diagnostics_period_s: float = param(1.0, "/diagnostics period", unit="s", check=np_.positive)
    orientation_stddev_rad: float = param(
        0.002, "bench IMU orientation stddev (assumed)", unit="rad", check=np_.non_negative
    )
    gyro_stddev_rad_s: float = param(
        0.0017, "bench IMU gyro stddev (assumed)", unit="rad/s", check=np_.non_negative
    )
    accel_stddev_m_s2: float = param(
        0.03, "bench IMU accel stddev (assumed)", unit="m/s^2", check=np_.non_negative
    )
    emulator_homing_s: float = param(
        0.5, "emulated homing duration", unit="s", check=np_.non_negative
    )
    interlock: bool = param(True, "home and start only while every interlock topic is true")
    interlock_topics: tuple[str, ...] = param(INTERLOCK_TOPICS, "the ready topics (std_msgs/Bool)")
    interlock_timeout_s: float = param(
        2.0, "a ready topic silent this long is not ready", unit="s", check=np_.positive
    )
    interlock_grace_s: float = param(
        0.5,
        "not ready this long stops the bench",
        unit="s",
        read_only=False,
        check=np_.non_negative,
    )
