"""REF19 (table policy + MLP of the paper's reference [19]) and LEVEL's five-bar kinematics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from doggo_policy import contract
from doggo_policy.kinematics import foot_position, inverse_kinematics
from doggo_policy.orientation import from_rpy
from doggo_sim.control.level import LevelController
from doggo_sim.experiments import posture_q as ref19


def _obs(roll_deg: float = 0.0, pitch_deg: float = 0.0) -> np.ndarray:
    obs = np.zeros(contract.OBSERVATION_SIZE)
    obs[contract.OBS_POSITION] = contract.NOMINAL_POSITIONS
    obs[contract.OBS_QUATERNION] = from_rpy(math.radians(roll_deg), math.radians(pitch_deg), 0.0)
    return obs


@pytest.fixture(scope="module")
def model() -> ref19.Ref19Model:
    # A small but real budget: Q-learning in the sim, then the supervised MLP fit.
    return ref19.train(ref19.Ref19Config(episodes=2, episode_seconds=2.0, mlp_epochs=1000))


def test_table_and_mlp_agree_on_training_states(model):
    n = model.cfg.num_bins
    assert model.q.shape == (n * n, ref19.NUM_ACTIONS)
    assert model.visits.sum() == 2 * 200  # two 2 s episodes at 100 Hz, one update per period
    assert model.agreement() >= 0.95
    r, p, a = model.training_states()
    assert all(model.table_action(x, y) == int(t) for x, y, t in zip(r, p, a, strict=True))
    # The table is not trivial: several different actions are chosen.
    assert len(set(model.table.tolist())) >= 4


def test_q_learning_changes_the_kinematic_prior(model):
    prior = ref19.kinematic_prior(model.cfg)
    visited = model.visits > 0
    assert np.any(np.abs(model.q[visited] - prior[visited]) > 1e-6)
    assert np.allclose(model.q[~visited], prior[~visited])


def test_kinematic_prior_counters_the_tilt():
    cfg = ref19.Ref19Config()
    table = np.argmax(ref19.kinematic_prior(cfg), axis=1)
    c = ref19.bin_centres(cfg.bin_edges_deg)
    n, mid = cfg.num_bins, cfg.num_bins // 2
    assert table[(n - 1) * n + mid] == 0  # rolled left-up: lower the left pair (roll+)
    assert table[0 * n + mid] == 4  # rolled right-up: the opposite move
    assert table[mid * n + n - 1] == 2  # pitched nose-down: raise the front pair
    assert c[mid] == 0.0


def test_posture_actions_move_the_named_leg_pairs():
    act = ref19.PostureActuator(ref19.Ref19Config())
    for _ in range(20):
        act.apply(0)  # roll+: left pair down, right pair up
    fl, bl, br, fr = act.leg_lengths()
    assert fl < act.l0 < fr and bl < act.l0 < br
    act.reset()
    for _ in range(20):
        targets = act.apply(2)  # pitch+: front pair up
    fl, bl, br, fr = act.leg_lengths()
    assert fl > act.l0 > bl and fr > act.l0 > br
    for leg in range(4):  # the joint targets realise those leg lengths (five-bar FK)
        x, z = foot_position(targets[2 * leg], targets[2 * leg + 1])
        assert x == pytest.approx(0.0, abs=1e-9)
        assert -z == pytest.approx(act.leg_lengths()[leg], abs=1e-9)


def test_model_file_round_trip_and_controller(model, tmp_path):
    path = tmp_path / "ref19.npz"
    model.save(path)
    back = ref19.Ref19Model.load(path)
    assert back.cfg == model.cfg
    assert np.array_equal(back.table, model.table)
    assert back.agreement() == model.agreement()
    ctrl = ref19.Ref19Controller(back)
    out = ctrl(_obs(4.0, -2.0))
    assert out.shape == (contract.NUM_JOINTS,) and np.all(np.isfinite(out))
    assert ref19.load_or_train(path) == path  # an existing file is used, not retrained


@pytest.mark.parametrize("x", [-0.04, 0.0, 0.03])
@pytest.mark.parametrize("length", [0.10, 0.15, 0.20])
def test_level_inverse_kinematics_round_trips(x, length):
    z = -math.sqrt(length * length - x * x)
    ma, mb = inverse_kinematics(x, z)
    fx, fz = foot_position(ma, mb)
    assert fx == pytest.approx(x, abs=1e-9)
    assert fz == pytest.approx(z, abs=1e-9)


def test_level_controller_levels_through_the_kinematics():
    ctrl = LevelController()
    level = ctrl(_obs())
    for leg in range(4):
        x, z = foot_position(level[2 * leg], level[2 * leg + 1])
        assert (x, -z) == pytest.approx((0.0, ctrl.l0), abs=1e-9)
    ctrl.reset()
    out = ctrl(_obs(roll_deg=5.0))  # left side high: left legs shorten, right legs lengthen
    lengths = [-foot_position(out[2 * i], out[2 * i + 1])[1] for i in range(4)]
    fl, bl, br, fr = lengths
    assert fl < ctrl.l0 < fr and bl < ctrl.l0 < br
