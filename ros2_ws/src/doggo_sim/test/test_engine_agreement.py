"""PyBullet and MuJoCo, the same robot from the same parameters, agree without a policy.

Each figure beside the other engine's (docs/simulation.md, "MuJoCo"): the bench's motion, the
held robot's CG/PF, its standing pose, one joint's step response, a drop onto the platform.
"""

from __future__ import annotations

import numpy as np
import pytest

from bench_driver.profiles import make_profile
from doggo_policy import contract
from doggo_sim.experiments.conditions import parse_conditions
from doggo_sim.experiments.evaluate import evaluate
from doggo_sim.physics.engine import ENGINES, make_world
from doggo_sim.physics.world import SimConfig

NOMINAL = contract.nominal_array()


@pytest.fixture(scope="module")
def worlds():
    ws = {e: make_world(SimConfig(engine=e)) for e in ENGINES}
    yield ws
    for w in ws.values():
        w.close()


@pytest.fixture(scope="module")
def held_runs():
    """PF and CG at 100/90, real10, real20 (10 s, seed 0) on each engine."""
    out = {}
    for engine in ENGINES:
        rows = evaluate(
            parse_conditions("100:90,real10,real20"),
            ["PF", "CG"],
            seconds=10.0,
            workers=1,
            progress=False,
            engine=engine,
        )
        out[engine] = {(r.condition or f"{r.delta_deg_s:g}", r.group): r for r in rows}
    return out


def _stand(world, steps: int = 200) -> None:
    world.reset(make_profile(mode="off"))
    for _ in range(steps):
        world.step(NOMINAL)


def _raise_trunk(world, dz: float) -> None:
    """Lift the trunk (legs with it) by dz [m], engine by engine."""
    if world.cfg.engine == "mujoco":
        world.data.qpos[world._fq + 2] += dz
        world._refresh()
    else:
        p = world.bullet
        pos, orn = p.getBasePositionAndOrientation(world.robot)
        p.resetBasePositionAndOrientation(world.robot, (pos[0], pos[1], pos[2] + dz), orn)


def test_the_bench_moves_the_same(held_runs):
    for key, pb_row in held_runs["pybullet"].items():
        if key[1] == "PF":
            mj = held_runs["mujoco"][key].mean_tilt_deg
            assert abs(mj - pb_row.mean_tilt_deg) < 1e-3, (key, mj, pb_row.mean_tilt_deg)


def test_held_robot_cg_over_pf_agrees(held_runs):
    for cond in ("100", "real10", "real20"):
        ratio = {
            e: held_runs[e][(cond, "CG")].mean_tilt_deg / held_runs[e][(cond, "PF")].mean_tilt_deg
            for e in ENGINES
        }
        assert abs(ratio["mujoco"] - ratio["pybullet"]) < 0.03, (cond, ratio)


def test_standing_pose_agrees(worlds):
    pose = {}
    for e, w in worlds.items():
        _stand(w)
        pose[e] = (w.trunk_pose()[0][2], w.true_joint_state()[0] - NOMINAL)
    (z_pb, sag_pb), (z_mj, sag_mj) = pose["pybullet"], pose["mujoco"]
    assert abs(z_mj - z_pb) < 2e-3, (z_pb, z_mj)
    assert np.max(np.abs(np.degrees(sag_mj - sag_pb))) < 0.5, (sag_pb, sag_mj)
    assert np.all(np.abs(sag_mj) > 0.05), "the legs sag under the weight"


def _step_response(world, joint: int, amp: float) -> tuple[float, float]:
    """Rise time 10-90 % [s] (crossings interpolated) and overshoot of one joint's step."""
    _stand(world)
    q0 = world.true_joint_state()[0][joint]
    target = NOMINAL.copy()
    target[joint] += amp
    xs = [0.0]
    for _ in range(80):
        world.step(target)
        xs.append(world.true_joint_state()[0][joint] - q0)
    x = np.array(xs)
    final = float(x[-20:].mean())

    def cross(level: float) -> float:
        i = int(np.argmax(x >= level))
        return (i - 1 + (level - x[i - 1]) / (x[i] - x[i - 1])) * world.cfg.control_dt

    return cross(0.9 * final) - cross(0.1 * final), (float(x.max()) - final) / final


@pytest.mark.parametrize("joint,amp", [(0, 0.05), (1, 0.1)])
def test_one_joint_step_response_agrees(worlds, joint, amp):
    res = {e: _step_response(w, joint, amp) for e, w in worlds.items()}
    (rise_pb, over_pb), (rise_mj, over_mj) = res["pybullet"], res["mujoco"]
    assert abs(rise_mj - rise_pb) < 0.1 * rise_pb, res
    assert abs(over_mj - over_pb) < 0.1 * over_pb, res
    assert over_pb > 0.05, "a step that overshoots (the test could not tell otherwise)"


def test_dropped_from_5_cm_settles_to_the_standing_pose(worlds):
    pose = {}
    for e, w in worlds.items():
        w.reset(make_profile(mode="off"))
        _raise_trunk(w, 0.05)
        z_start = w.trunk_pose()[0][2]
        for _ in range(300):
            w.step(NOMINAL)
        pose[e] = (w.trunk_pose()[0][2], w.true_joint_state()[0] - NOMINAL)
        assert z_start - pose[e][0] > 0.045, "it fell the 5 cm"
        assert w.feet_in_contact() == 4
    (z_pb, sag_pb), (z_mj, sag_mj) = pose["pybullet"], pose["mujoco"]
    assert abs(z_mj - z_pb) < 2e-3, (z_pb, z_mj)
    assert np.max(np.abs(np.degrees(sag_mj - sag_pb))) < 0.5, (sag_pb, sag_mj)
