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
        "sim_params": "",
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
        "sim_params",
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
        ({"sim_params": "/no/such/sim_params.yaml"}, "sim_params: [Errno 2] No such file"),
    ],
)
def test_a_bad_start_value_stops_the_node_with_its_reason(ros, params, reason):
    proc = ros.start(MODULE, **params)
    assert proc.wait(60.0) == 2
    assert reason in proc.stderr()


def test_a_bad_sim_params_file_stops_the_node_in_one_line(ros, tmp_path):
    bad = tmp_path / "sim_params.yaml"
    bad.write_text("motor_strenght: 0.9\n")
    proc = ros.start(MODULE, sim_params=str(bad))
    assert proc.wait(60.0) == 2
    lines = proc.stderr().strip().splitlines()
    assert lines[-1].startswith("sim_node: cannot start: sim_params: "), lines
    assert "unknown parameters ['motor_strenght']" in lines[-1]


@pytest.mark.parametrize("engine", ["pybullet", "mujoco"])
def test_sim_params_is_the_plant_and_the_summary_names_it(ros, tmp_path, engine):
    """Two seconds with no controller (the joints held at nominal): the overlay's plant
    tilts the robot otherwise; the summary JSON and /diagnostics hold the overlay's file and
    values (seen from a third run, until stopped)."""
    import json

    from diagnostic_msgs.msg import DiagnosticArray

    from doggo_policy import contract
    from doggo_sim.rig_data.sim_params import SimParams, save_sim_params

    params = SimParams(trunk_mass_kg=5.5, motor_strength=0.6, foot_stiffness_scale=0.7)
    overlay = save_sim_params(params, tmp_path / "sim_params.yaml")
    statuses: list[dict[str, str]] = []
    ros.node.create_subscription(
        DiagnosticArray,
        contract.topic("diagnostics"),
        lambda m: statuses.extend({kv.key: kv.value for kv in st.values} for st in m.status),
        50,
    )
    summaries = []
    for name, extra in (("plain", {}), ("overlay", {"sim_params": str(overlay)})):
        out = tmp_path / f"{name}.json"
        proc = ros.start(MODULE, lockstep=False, real_time_factor=0.0, duration_s=2.0,
                         startup_timeout_s=0.2, summary_json=str(out), engine=engine, **extra)  # fmt: skip
        assert proc.wait(90.0) == 0, proc.tail()
        proc.stop()  # ended as asked: the spin below is not to fail on it
        summaries.append(json.loads(out.read_text()))
    # The overlay run's own statuses may still arrive: drain them, so that the status waited
    # for is the third run's (else the wait ends at once and SIGINT meets a process that has
    # not yet installed its handler: exit -2).
    ros.spin_for(0.5)
    statuses.clear()
    running = ros.start(MODULE, lockstep=False, startup_timeout_s=0.2, diagnostics_period_s=0.2,
                        sim_params=str(overlay), engine=engine)  # fmt: skip
    ros.spin_until(lambda: any("sim_params.file" in v for v in statuses), 30.0, "a status")
    assert running.stop().returncode == 0, running.tail()
    plain, with_overlay = summaries
    assert plain["sim_params"] is None
    assert with_overlay["sim_params"] == {"file": str(overlay), **params.as_dict()}
    assert plain["periods"] == with_overlay["periods"] == 200
    assert with_overlay["mean_tilt_robot_deg"] != pytest.approx(
        plain["mean_tilt_robot_deg"], rel=1e-3
    )
    shown = next(v for v in statuses if "sim_params.file" in v)
    assert shown["sim_params.file"] == str(overlay) and shown["sim_params.motor_strength"] == "0.6"
