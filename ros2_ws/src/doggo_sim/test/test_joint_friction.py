"""Joint friction (Coulomb, at the link) on both engines, and identify finding it in a bag.

The model has none by default; ``sim_params``' ``joint_friction_nm`` sets it: PyBullet's
velocity motor held at 0 with that largest force beside the cascade's torques, MuJoCo's
``dof_frictionloss``.  0.1 N·m changes how the standing robot moves, alike on both engines.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bench_driver.profiles import make_profile
from doggo_policy.metrics import tilt_from_quaternion
from doggo_sim.physics.engine import make_world
from doggo_sim.physics.world import DoggoWorld, SimConfig
from doggo_sim.rig_data.bag_writer import write_bag
from doggo_sim.rig_data.identify import main
from doggo_sim.rig_data.sim_params import SimParams, load_sim_params
from doggo_sim.rig_data.sim_run import policy_controller, run_sim

FRICTION_NM = 0.1


def _run(engine: str, friction_nm: float) -> tuple[np.ndarray, float]:
    """Joint positions [rad] and mean trunk tilt [deg] of 2 s of the bundled file at 100/90."""
    prof = make_profile(mode="sine", delta_deg_s=100.0, epsilon_deg=90.0)
    world = make_world(SimConfig(engine=engine))
    params = SimParams(joint_friction_nm=friction_nm)
    trace = run_sim(world, prof, params, policy_controller(), 2.0)
    tilts = [tilt_from_quaternion(tuple(x)) for x in trace.trunk_quat]
    return np.asarray(trace.q), math.degrees(float(np.mean(tilts)))


def test_the_engines_agree_on_what_joint_friction_does():
    """0.1 N·m at every joint moves the standing robot's joints by about 0.04 rad RMS and
    raises its mean tilt on both engines (measured: 0.039 / 0.040 rad, 0.48 -> 0.72 deg on
    PyBullet, 0.52 -> 0.79 on MuJoCo); the engines' effects agree within 25 %."""
    effect = {}
    for engine in ("pybullet", "mujoco"):
        (q0, tilt0), (q1, tilt1) = _run(engine, 0.0), _run(engine, FRICTION_NM)
        effect[engine] = float(np.sqrt(np.mean((q1 - q0) ** 2)))
        assert effect[engine] > 0.02, (engine, effect)
        assert tilt1 > tilt0 + 0.1, (engine, tilt0, tilt1)
    assert effect["mujoco"] == pytest.approx(effect["pybullet"], rel=0.25), effect


def test_identify_finds_the_joint_friction(tmp_path):
    truth = SimParams(joint_friction_nm=0.1)
    ctl = policy_controller()
    rec = run_sim(DoggoWorld(), make_profile(mode="random", seed=4), truth, ctl, 1.5)
    bag = write_bag(rec, tmp_path / "fit")
    out = tmp_path / "id"
    args = [str(bag), "--fit", "joint_friction_nm", "--restarts", "1", "--max-evals", "20",
            "--out-dir", str(out)]  # fmt: skip
    assert main(args) == 0
    best = load_sim_params(out / "sim_params.yaml")
    assert best.joint_friction_nm == pytest.approx(truth.joint_friction_nm, rel=0.1)
    doc = json.loads((out / "identify.json").read_text())
    (before,), (after,) = doc["gap_before_fitted"], doc["gap_after_fitted"]
    assert after["cost"] < 0.2 * before["cost"]
