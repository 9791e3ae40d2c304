"""bench_node's parameters through the shared declaration (issue 32 item 1): the same names
and defaults as before, bad start values refused with their reason, the running graph is
its INTERFACE, and the README's ``## Interface`` section is rendered from it."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench_driver import bench_node
from bench_driver.bench_params import BenchNodeParams
from bench_driver.profiles import DEFAULT_AMPLITUDE_M
from doggo_policy import contract, node_params

MODULE = "bench_driver.bench_node"


def test_the_parameters_keep_their_names_and_defaults() -> None:
    defaults = {f.name: f.default for f in node_params.fields(BenchNodeParams)}
    assert defaults == {
        "port": "/dev/bench_due",
        "baud": 115200,
        "emulate": False,
        "setpoint_rate_hz": 100.0,
        "hinge_radius_m": 0.25,
        "disturbance": "sine",
        "delta_deg_s": 100.0,
        "epsilon_deg": 90.0,
        "amplitude_m": DEFAULT_AMPLITUDE_M,
        "ramp_rate_deg_s": 1.0,
        "ramp_limit_deg": 15.0,
        "ramp_axis_deg": 0.0,
        "random_tilt_deg": 5.0,
        "noise_m": 0.0,
        "seed": 0,
        "fade_s": 1.0,
        "auto_start": True,
        "auto_home": True,
        "resume_after_reconnect": False,
        "reconnect_period_s": 0.5,
        "telemetry_timeout_s": 0.5,
        "diagnostics_period_s": 1.0,
        "orientation_stddev_rad": 0.002,
        "gyro_stddev_rad_s": 0.0017,
        "accel_stddev_m_s2": 0.03,
        "emulator_homing_s": 0.5,
        "interlock": True,
        "interlock_topics": (
            contract.ODRIVE_READY_TOPIC,
            contract.IMU_READY_TOPIC,
            contract.RUNNING_TOPIC,
        ),
        "interlock_timeout_s": 2.0,
        "interlock_grace_s": 0.5,
    }
    writable = {
        f.name for f in node_params.fields(BenchNodeParams) if not node_params.info(f).read_only
    }
    assert writable == {*bench_node.PROFILE_PARAMS, "fade_s", "interlock_grace_s"}


def test_graph_matches_interface_and_sets_are_checked(ros) -> None:
    ros.start(MODULE, emulate=True, emulator_homing_s=0.1)
    ros.assert_interface(bench_node.INTERFACE)
    (fixed,) = ros.set_parameters("bench_node", baud=9600)
    assert not fixed.successful  # read-only
    (neg,) = ros.set_parameters("bench_node", fade_s=-1.0)
    assert not neg.successful and "fade_s must be a finite number >= 0" in neg.reason
    (far,) = ros.set_parameters("bench_node", amplitude_m=0.5)
    assert not far.successful and "stroke limit" in far.reason
    (ok,) = ros.set_parameters("bench_node", interlock_grace_s=0.2)
    assert ok.successful, ok.reason


@pytest.mark.parametrize(
    ("params", "reason"),
    [
        ({"baud": 1200}, "baud is refused (baud 1200 is refused"),
        ({"setpoint_rate_hz": 0.0}, "setpoint_rate_hz must be in [1, 500], got 0.0"),
        ({"amplitude_m": 0.5}, "stroke limit"),
    ],
)
def test_a_bad_start_value_stops_the_node_with_its_reason(ros, params, reason) -> None:
    proc = ros.start(MODULE, emulate=True, **params)
    assert proc.wait(60.0) == 2
    assert reason in proc.stderr()


def test_readme_interface_is_the_declared_one() -> None:
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    section = readme.split("\n## Interface\n\n", 1)[1].split("\n## ", 1)[0]
    assert section.rstrip() == node_params.interface_markdown(bench_node.INTERFACE).rstrip()
