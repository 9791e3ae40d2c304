"""The MuJoCo model is generated from the URDF's parameters; the contact mapping holds."""

from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from bench_driver.profiles import make_profile
from doggo_policy import contract
from doggo_sim.experiments.evaluate import main, results_json, sim_description
from doggo_sim.physics.engine import check_engine, make_world
from doggo_sim.physics.mujoco_model import foot_solref, scene_mjcf
from doggo_sim.physics.mujoco_world import compile_model
from doggo_sim.physics.robot_model import BenchParams, RobotParams
from doggo_sim.physics.world import SimConfig

NOMINAL = contract.nominal_array()


def _body(m: mujoco.MjModel, name: str) -> int:
    return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)


def test_model_follows_the_parameters():
    robot = RobotParams(trunk_mass_kg=3.0, upper_mass_kg=0.06)
    m = compile_model(scene_mjcf(robot, BenchParams(), 0.005))
    trunk = _body(m, "base_link")
    assert m.body_subtreemass[trunk] == pytest.approx(3.0 + 8 * 0.06 + 8 * 0.03)
    sx, sy, sz = robot.trunk_size_m
    assert m.body_inertia[trunk][0] == pytest.approx(3.0 * (sy * sy + sz * sz) / 12)
    assert m.body_mass[_body(m, "platform")] == pytest.approx(2.0)
    assert m.opt.timestep == pytest.approx(0.005)
    assert m.neq == 4 and m.npair == 5  # a closure per leg; four feet and the trunk
    leg = contract.LEG_NAMES[0]
    hip = m.body_pos[_body(m, f"{leg}_alpha_upper")]
    assert tuple(hip) == pytest.approx(robot.hip_position(leg))


def test_foot_mapping_gives_the_rubbers_static_stiffness():
    """Held on a still platform, each foot sinks by its normal force over K (27 kN/m)."""
    w = make_world(SimConfig(engine="mujoco"))
    w.reset(make_profile(mode="off"))
    for _ in range(200):
        w.step(NOMINAL)
    m, d = w.model, w.data
    mujoco.mj_forward(m, d)
    k = w.cfg.robot.foot_contact_stiffness_n_per_m
    assert d.ncon == 4
    total = 0.0
    for i in range(d.ncon):
        f = np.zeros(6)
        mujoco.mj_contactForce(m, d, i, f)
        total += f[0]
        assert -d.contact[i].dist == pytest.approx(f[0] / k, rel=0.05)
    assert total == pytest.approx(4.8 * 9.81, rel=0.02)  # the feet carry the robot


def test_foot_mapping_formula():
    mp = foot_solref(27000.0, 27.0, 9.0, 0.005)
    s0, s1 = -mp.solref[0], -mp.solref[1]
    assert s0 == pytest.approx(1.0 / 0.01**2)  # MuJoCo's rule: time constant 2 steps
    assert s0 / ((1.0 - mp.impedance) * 9.0) == pytest.approx(27000.0)  # the static K
    assert s1 == pytest.approx(2.0 * math.sqrt(s0))  # at least critically damped
    soft = foot_solref(100.0, 1.0, 9.0, 0.005)  # a soft contact: a pure penalty spring
    assert soft.impedance == pytest.approx(0.01)
    with pytest.raises(ValueError):
        foot_solref(0.0, 1.0, 9.0, 0.005)


def test_closures_hold_through_a_disturbed_run():
    w = make_world(SimConfig(engine="mujoco"))
    w.reset(make_profile(mode="sine", delta_deg_s=200, epsilon_deg=120))
    rng = np.random.default_rng(0)
    worst = 0.0
    for i in range(300):
        cmd = NOMINAL + 0.15 * np.sin(0.03 * i + np.arange(8)) + 0.02 * rng.standard_normal(8)
        w.step(cmd)
        worst = max(worst, w.constraint_error())
    assert worst < 1e-3, f"foot closure error {worst * 1000:.2f} mm"
    assert w.feet_in_contact() >= 3


def test_randomisation_setters_change_the_model():
    w = make_world(SimConfig(engine="mujoco"))
    (s0, _), (d0, *_) = w.foot_contact_mapping()
    w.set_foot_stiffness_scale(1.5)
    (s1, _), (d1, *_) = w.foot_contact_mapping()
    assert s1 / (1.0 - d1) == pytest.approx(1.5 * s0 / (1.0 - d0))  # K x 1.5
    w.set_trunk_mass(3.5)
    assert w.model.body_mass[w._trunk] == pytest.approx(3.5)
    w.set_friction(0.6)
    assert w.model.pair_friction[w._foot_pairs[0], 0] == pytest.approx(0.6 * 0.9)


def test_a_model_that_fails_to_compile_names_mujocos_message_and_the_file():
    with pytest.raises(ValueError, match=r"MuJoCo could not compile the scene \(/.*\.xml\)"):
        compile_model("<mujoco><worldbody><geom type='box'/></worldbody></mujoco>")
    bad = SimConfig(engine="mujoco", robot=RobotParams(lower_mass_kg=0.0))
    with pytest.raises(ValueError, match="mass and inertia of moving bodies") as err:
        make_world(bad)
    path = str(err.value).split("(", 1)[1].split(")", 1)[0]
    with open(path) as f:  # the file it was given, kept for reading
        assert f"{contract.LEG_NAMES[0]}_alpha_lower" in f.read()


def test_unknown_engine_is_refused(capsys):
    with pytest.raises(ValueError, match="unknown engine 'ode'; expected one of pybullet, mujoco"):
        check_engine("ode")
    with pytest.raises(ValueError, match="unknown engine"):
        SimConfig(engine="ode")
    assert main(["--engine", "ode", "--groups", "PF", "--duration-s", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["evaluate: error: unknown engine 'ode'; expected one of pybullet, mujoco"]


def test_the_sim_block_names_a_non_default_engine_only():
    assert "engine" not in sim_description()
    mj = sim_description("mujoco")
    assert mj["engine"] == "mujoco" and mj["engine_version"] == mujoco.__version__
    assert {k: v for k, v in mj.items() if not k.startswith("engine")} == sim_description()
    assert results_json([], "mujoco")["sim"]["engine"] == "mujoco"
    assert SimConfig().digest() != replace(SimConfig(), engine="mujoco").digest()


def test_both_worlds_have_the_seams_methods():
    from doggo_sim.physics.engine import World
    from doggo_sim.physics.mujoco_world import MujocoWorld
    from doggo_sim.physics.world import DoggoWorld

    names = [n for n in vars(World) if not n.startswith("_") and callable(getattr(World, n))]
    assert len(names) >= 15
    for cls in (DoggoWorld, MujocoWorld):
        missing = [n for n in names if not callable(getattr(cls, n, None))]
        assert not missing, (cls.__name__, missing)
