"""The engine reaches every entry point: env (and so train), evaluate, report, sim_node."""

from __future__ import annotations

import numpy as np
import pytest

from doggo_sim.experiments.report.plan import plan
from doggo_sim.learning.env import DoggoBalanceEnv
from doggo_sim.learning.env_config import EpisodeConfig, RandomizationConfig
from doggo_sim.learning.train_config import load_config
from doggo_sim.learning.typed_config import ConfigError
from doggo_sim.physics.mujoco_world import MujocoWorld
from doggo_sim.physics.world import DoggoWorld, SimConfig


def test_env_runs_on_mujoco_with_randomisation():
    env = DoggoBalanceEnv(
        randomization=RandomizationConfig(enabled=True),
        episode=EpisodeConfig(seconds=0.5),
        sim_config=SimConfig(engine="mujoco"),
    )
    try:
        assert isinstance(env.world, MujocoWorld)
        obs, _ = env.reset(seed=3)
        assert obs.shape == (28,) and np.all(np.isfinite(obs))
        for _ in range(20):
            obs, reward, term, _, info = env.step(np.zeros(8))
        assert np.all(np.isfinite(obs)) and not term
        assert info["tilt_bench_rad"] > 0.0
        assert len(env.privileged_state()) == 35
    finally:
        env.close()


def test_default_env_stays_on_pybullet():
    env = DoggoBalanceEnv(episode=EpisodeConfig(seconds=0.1))
    try:
        assert isinstance(env.world, DoggoWorld)
    finally:
        env.close()


def test_training_config_names_the_engine():
    assert load_config(None).env.engine == "pybullet"
    cfg = load_config(None, {"env": {"engine": "mujoco"}})
    assert cfg.env.sim_config().engine == "mujoco"
    with pytest.raises(ConfigError, match="unknown engine 'ode'"):
        load_config(None, {"env": {"engine": "ode"}})


def test_report_plans_every_run_on_the_engine():
    runs = [s for specs in plan(1.0, 0, None, True, engine="mujoco").values() for s in specs]
    assert runs and {s.engine for s in runs} == {"mujoco"}
    default = [s for specs in plan(1.0, 0, None, True).values() for s in specs]
    assert {s.engine for s in default} == {"pybullet"}


def test_sim_node_parameter_engine(ros_domain):
    """``engine`` is a read-only sim_node parameter, default pybullet; an unknown engine is
    refused at declaration with the choices."""
    import rclpy
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from doggo_policy import node_params
    from doggo_sim.node.parameters import SimNodeConfig

    (engine,) = [f for f in node_params.fields(SimNodeConfig) if f.name == "engine"]
    assert node_params.info(engine).read_only
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        for value, expected in ((None, "pybullet"), ("mujoco", "mujoco")):
            overrides = [] if value is None else [Parameter("engine", value=value)]
            node = Node("sim_node_params", context=context, parameter_overrides=overrides)
            assert node_params.declare(node, SimNodeConfig).engine == expected
            node.destroy_node()
        node = Node(
            "sim_node_params",
            context=context,
            parameter_overrides=[Parameter("engine", value="ode")],
        )
        with pytest.raises(ValueError, match="engine must be one of pybullet, mujoco, got 'ode'"):
            node_params.declare(node, SimNodeConfig)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_emulated_rigs_physics_runs_on_mujoco():
    from doggo_sim.emulation.rig import parse_args
    from doggo_sim.emulation.sim_devices import SimRig
    from doggo_sim.physics.engine import make_world

    rig = SimRig(world=make_world(SimConfig(engine="mujoco")), settle_s=0.2)
    assert isinstance(rig.world, MujocoWorld)
    rig.set_bench_command((0.01, 0.0, -0.01), (0.0, 0.0, 0.0))
    for _ in range(20):
        snap = rig.tick()
    assert np.all(np.isfinite(snap.q)) and np.all(np.isfinite(snap.platform_specific_force))
    assert snap.strokes[0] > 0.005 > -0.005 > snap.strokes[2]  # the platform took the strokes
    with pytest.raises(ValueError, match="the stand needs the pybullet engine"):
        SimRig(world=make_world(SimConfig(engine="mujoco")), stand=True)
    assert parse_args(["--engine", "mujoco"]).engine == "mujoco"
    for bad in (["--engine", "ode"], ["--engine", "mujoco", "--stand"]):
        with pytest.raises(SystemExit) as exit_:
            parse_args(bad)
        assert exit_.value.code == 2
