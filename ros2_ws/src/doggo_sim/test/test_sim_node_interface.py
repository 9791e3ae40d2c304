"""sim_node as a process: its graph is its INTERFACE, its parameters are checked at start and
on set (each by its own check, the bench ones together as a profile), and a change applies.
(The README's Interface section against INTERFACE: tests/test_node_interfaces.py.)"""

from __future__ import annotations

import pytest

from doggo_policy import node_params
from doggo_sim.node import sim_node
from doggo_sim.node.parameters import SimNodeConfig

MODULE = "doggo_sim.node.sim_node"


def test_the_parameters_keep_their_names_and_defaults():
    """The parameters sim_node had before the shared declaration, with the same defaults."""
    from bench_driver.profiles import DEFAULT_AMPLITUDE_M

    defaults = {f.name: f.default for f in node_params.fields(SimNodeConfig)}
    assert defaults == {
        "delta_deg_s": 100.0,
        "epsilon_deg": 90.0,
        "disturbance": "sine",
        "amplitude_m": DEFAULT_AMPLITUDE_M,
        "noise_m": 0.0,
        "seed": 0,
        "obs_noise": 0.05,
        "action_noise": 0.05,
        "lockstep": True,
        "lockstep_timeout_s": 1.0,
        "real_time_factor": 1.0,
        "duration_s": 0.0,
        "episode_seconds": 0.0,
        "startup_timeout_s": 10.0,
        "start_delay_s": 0.0,
        "wait_for_nodes": (),
        "diagnostics_period_s": 1.0,
        "summary_json": "",
        "engine": "pybullet",
        "executor": "events",
    }
    read_only = {f.name for f in node_params.fields(SimNodeConfig) if node_params.info(f).read_only}
    assert read_only == {
        "seed",
        "episode_seconds",
        "start_delay_s",
        "wait_for_nodes",
        "summary_json",
        "engine",
        "executor",
    }


def test_graph_matches_interface_and_parameter_sets_are_checked(ros):
    proc = ros.start(MODULE, lockstep=False, startup_timeout_s=0.5, real_time_factor=1.0)
    ros.assert_interface(sim_node.INTERFACE)
    (neg,) = ros.set_parameters("sim_node", obs_noise=-0.1)
    assert not neg.successful and "obs_noise must be a finite number >= 0" in neg.reason
    (mode,) = ros.set_parameters("sim_node", disturbance="earthquake")
    assert not mode.successful and "one of" in mode.reason  # the modes named
    (far,) = ros.set_parameters("sim_node", amplitude_m=0.5)
    assert not far.successful and "stroke limit" in far.reason
    (fixed,) = ros.set_parameters("sim_node", seed=3)
    assert not fixed.successful
    for ok in ros.set_parameters("sim_node", epsilon_deg=45.0, obs_noise=0.0):
        assert ok.successful, ok.reason
    assert ros.get_parameters("sim_node", "epsilon_deg", "obs_noise") == [45.0, 0.0]
    ros.spin_until(lambda: "parameters changed: epsilon_deg=45.0" in proc.log(), 10.0, "the log")
    assert proc.running, proc.tail()


@pytest.mark.parametrize(
    ("params", "reason"),
    [
        ({"lockstep_timeout_s": 0.0}, "lockstep_timeout_s must be a finite number > 0, got 0.0"),
        ({"engine": "ode"}, "engine must be one of pybullet, mujoco, got 'ode'"),
        ({"executor": "multi"}, "executor must be one of events, single, got 'multi'"),
        ({"seed": 1.5}, "seed"),  # of the wrong type: rclpy's own refusal
    ],
)
def test_a_bad_start_value_stops_the_node_with_its_reason(ros, params, reason):
    proc = ros.start(MODULE, **params)
    assert proc.wait(60.0) == 2
    assert reason in proc.stderr()
