"""DoggoBalance-v0: spaces, reward, termination, reproducibility, curriculum, errors."""

from __future__ import annotations

import math
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

from doggo_policy import contract
from doggo_sim import ENV_ID
from doggo_sim.learning.curriculum import CurriculumConfig, DisturbanceCurriculum
from doggo_sim.learning.env import REWARD_TERMS, DoggoBalanceEnv
from doggo_sim.learning.env_config import (
    DisturbanceConfig,
    EpisodeConfig,
    NoiseConfig,
    RandomizationConfig,
    RewardConfig,
)

QUIET = NoiseConfig(obs_noise=0.0, action_noise=0.0)
STILL = DisturbanceConfig(mode="off")


def test_registered_and_spaces():
    env = gym.make(ENV_ID, disturbance=DisturbanceConfig(delta_deg_s=80, epsilon_deg=45))
    try:
        obs, info = env.reset(seed=3)
        assert obs.shape == (contract.OBSERVATION_SIZE,)
        assert env.action_space.shape == (contract.ACTION_SIZE,)
        assert np.allclose(np.linalg.norm(obs[contract.OBS_QUATERNION]), 1.0, atol=1e-5)
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        for key in ("tilt_robot_rad", "tilt_bench_rad"):
            assert math.isfinite(info[key])
        assert r <= 1.0
    finally:
        env.close()


def test_same_seed_same_trajectory():
    def run(seed):
        env = DoggoBalanceEnv(episode=EpisodeConfig(seconds=1.0))
        obs, _ = env.reset(seed=seed)
        out = [obs]
        rng = np.random.default_rng(0)
        for _ in range(60):
            obs, *_ = env.step(rng.uniform(-1, 1, 8))
            out.append(obs)
        env.close()
        return np.array(out)

    a, b, c = run(5), run(5), run(6)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_termination_when_tipped():
    env = DoggoBalanceEnv(STILL, noise=QUIET)
    try:
        env.reset(seed=0)
        w = env.world
        pos, _ = w.trunk_pose()
        flipped = w.bullet.getQuaternionFromEuler((math.radians(120), 0, 0))
        w.bullet.resetBasePositionAndOrientation(w.robot, (pos[0], pos[1], pos[2] + 0.3), flipped)
        _, _, term, trunc, info = env.step(np.zeros(8))
        assert term and not trunc
        assert info["tilt_robot_rad"] >= math.pi / 2
    finally:
        env.close()


def test_reward_is_eq2_without_shaping():
    env = DoggoBalanceEnv(STILL, noise=QUIET)
    try:
        env.reset(seed=0)
        for _ in range(20):
            _, r, *_ = env.step(np.zeros(8))
        # Standing still on a still platform: no orientation or position change.
        assert r == pytest.approx(1.0, abs=1e-3)
        _, r_move, *_ = env.step(np.ones(8))
        assert r_move < r
    finally:
        env.close()


def test_tilt_weight_shapes_reward():
    e0 = DoggoBalanceEnv(noise=QUIET)
    e1 = DoggoBalanceEnv(noise=QUIET, reward=RewardConfig(tilt_weight=10.0))
    try:
        e0.reset(seed=1)
        e1.reset(seed=1)
        for _ in range(100):
            _, r0, *_ = e0.step(np.zeros(8))
            _, r1, _, _, info = e1.step(np.zeros(8))
        assert r1 == pytest.approx(r0 - 10.0 * info["tilt_robot_rad"], abs=1e-9)
    finally:
        e0.close()
        e1.close()


def test_slip_weight_charges_the_feet_slip_speed():
    fast = DisturbanceConfig(delta_deg_s=200.0)
    e0 = DoggoBalanceEnv(fast, noise=QUIET)
    e1 = DoggoBalanceEnv(fast, noise=QUIET, reward=RewardConfig(slip_weight=3.0))
    try:
        e0.reset(seed=1)
        e1.reset(seed=1)
        charged = 0.0
        rng = np.random.default_rng(0)
        for _ in range(100):
            a = 0.5 * rng.standard_normal(8)  # jerky commands make the feet slide
            _, r0, *_ = e0.step(a)
            _, r1, *_ = e1.step(a)
            slip = e1.world.foot_slip_speed()
            assert r1 == pytest.approx(r0 - 3.0 * slip, abs=1e-9)
            charged += 3.0 * slip
        assert charged > 1.0
    finally:
        e0.close()
        e1.close()
    with pytest.raises(ValueError, match="slip_weight"):
        RewardConfig(slip_weight=-1.0)


@pytest.mark.parametrize("ramp_slip_weight", [0.0, 1.5])
def test_ramp_episodes_charge_the_feet_slip_at_ramp_slip_weight(ramp_slip_weight):
    """On a ramp episode the slip costs ``ramp_slip_weight`` (default 0), not ``slip_weight``."""
    ramps = DisturbanceConfig(ramp_episode_fraction=1.0, ramp_episode_rate_deg_s=(5.0, 5.0))
    reward = RewardConfig(slip_weight=3.0, ramp_slip_weight=ramp_slip_weight)
    env = DoggoBalanceEnv(ramps, noise=QUIET, reward=reward)
    try:
        env.reset(seed=1)
        rng = np.random.default_rng(0)
        slid = 0.0
        for _ in range(100):
            *_, info = env.step(0.5 * rng.standard_normal(8))
            slip = env.world.foot_slip_speed()
            slid += slip
            assert info["reward_slip"] == pytest.approx(-ramp_slip_weight * slip, abs=1e-12)
        assert slid > 0.3  # the feet did slide: there was something to charge
    finally:
        env.close()
    with pytest.raises(ValueError, match="ramp_slip_weight"):
        RewardConfig(ramp_slip_weight=-1.0)


def test_fall_penalty_is_charged_once_on_the_step_that_ends_the_episode():
    """An episode that ends off the platform (here 3 cm from the centre) pays fall_penalty
    on its last step and only there; the terms in ``info`` still add up to the reward."""
    near = EpisodeConfig(max_drift_m=0.03)
    e0 = DoggoBalanceEnv(noise=QUIET, episode=near)
    e1 = DoggoBalanceEnv(noise=QUIET, episode=near, reward=RewardConfig(fall_penalty=100.0))
    rng = np.random.default_rng(0)
    try:
        e0.reset(seed=1)
        e1.reset(seed=1)
        ended_at = None
        for step in range(500):
            a = 0.5 * rng.standard_normal(8)  # jerky commands walk the trunk off the centre
            _, r0, t0, *_ = e0.step(a)
            _, r1, t1, _, info = e1.step(a)
            assert t0 == t1
            assert sum(info[k] for k in REWARD_TERMS) == pytest.approx(r1, abs=1e-12)
            if t1:
                assert info["off_platform"] and info["reward_fall"] == -100.0
                assert r1 == pytest.approx(r0 - 100.0, abs=1e-9)
                ended_at = step
                break
            assert r1 == r0 and info["reward_fall"] == 0.0
        assert ended_at, "the trunk never left the 3 cm disc (or left it on the first step)"
    finally:
        e0.close()
        e1.close()
    with pytest.raises(ValueError, match="fall_penalty"):
        RewardConfig(fall_penalty=-1.0)


def test_swing_weight_charges_the_legs_swing_from_the_stand_pose():
    from doggo_policy.kinematics import motors_to_leg

    e0 = DoggoBalanceEnv(noise=QUIET)
    e1 = DoggoBalanceEnv(noise=QUIET, reward=RewardConfig(swing_weight=20.0))
    nominal = contract.NOMINAL_POSITIONS
    stand = [motors_to_leg(nominal[2 * i], nominal[2 * i + 1])[0] for i in range(4)]
    # Each leg swung by turning both motors the same way (theta moves, gamma stays).
    a = np.tile([0.3, 0.3], 4)
    try:
        e0.reset(seed=1)
        e1.reset(seed=1)
        for _ in range(50):
            _, r0, *_ = e0.step(a)
            _, r1, *_ = e1.step(a)
        q = e1.world.joint_states()[0]
        swing = [motors_to_leg(q[2 * i], q[2 * i + 1])[0] - stand[i] for i in range(4)]
        assert r1 == pytest.approx(r0 - 20.0 * sum(t * t for t in swing), abs=1e-9)
        assert min(abs(t) for t in swing) > 0.05, swing
    finally:
        e0.close()
        e1.close()
    with pytest.raises(ValueError, match="swing_weight"):
        RewardConfig(swing_weight=float("nan"))


def test_reward_terms_in_info_add_up_to_the_reward():
    """Each term's signed contribution is in ``info`` (as Gymnasium's MuJoCo envs report
    theirs); they sum to the reward, and a term with weight 0 contributes exactly 0."""
    shaped = RewardConfig(tilt_weight=10.0, action_rate_weight=0.1, drift_weight=2.0,
                          slip_weight=1.0, swing_weight=20.0)  # fmt: skip
    env = DoggoBalanceEnv(noise=QUIET, reward=shaped)
    plain = DoggoBalanceEnv(noise=QUIET)
    rng = np.random.default_rng(0)
    try:
        env.reset(seed=2)
        plain.reset(seed=2)
        for _ in range(30):
            a = 0.3 * rng.standard_normal(8)
            _, r, _, _, info = env.step(a)
            _, r0, _, _, info0 = plain.step(a)
            assert sum(info[k] for k in REWARD_TERMS) == pytest.approx(r, abs=1e-12)
            assert all(info[k] < 0 for k in REWARD_TERMS[3:-1]), info
            assert info["reward_fall"] == 0.0  # no episode end yet
            assert info["reward_tilt"] == pytest.approx(-10.0 * info["tilt_robot_rad"])
            assert [info0[k] for k in REWARD_TERMS[3:]] == [0.0] * 6
            assert r0 == 1.0 + info0["reward_orientation"] + info0["reward_position"]
    finally:
        env.close()
        plain.close()


def test_episode_eta_is_a_percent_of_the_episode_so_far():
    from doggo_policy.metrics import RunningEta

    env = DoggoBalanceEnv(noise=QUIET)
    try:
        _, info = env.reset(seed=0)
        assert info["episode_eta_pf"] is None  # no step yet
        tilts = RunningEta()
        for _ in range(50):
            _, _, _, _, info = env.step(np.zeros(8))
            tilts.add(info["tilt_bench_rad"], info["tilt_robot_rad"])
        assert info["episode_eta_pf"] == tilts.eta_percent
        assert -100.0 < info["episode_eta_pf"] < 100.0
    finally:
        env.close()


def test_bad_settings_raise_clear_errors():
    with pytest.raises(ValueError, match="unknown disturbance"):
        DisturbanceConfig(mode="earthquake")
    with pytest.raises(ValueError, match="amplitude_m"):
        DoggoBalanceEnv(DisturbanceConfig(amplitude_m=-0.01))
    with pytest.raises(ValueError, match="seconds"):
        EpisodeConfig(seconds=-1.0)
    with pytest.raises(ValueError, match="obs_noise"):
        NoiseConfig(obs_noise=math.inf)
    env = DoggoBalanceEnv()
    try:
        env.reset(seed=0)
        with pytest.raises(ValueError, match="non-finite"):
            env.step(np.array([np.nan] * 8))
        with pytest.raises(ValueError, match="8 entries"):
            env.step(np.zeros(3))
    finally:
        env.close()


def test_fixed_observation_latency_delays_observations_exactly():
    """latency_steps k: the observation at step t is the latency-free one of step t - k."""

    def run(k):
        env = DoggoBalanceEnv(noise=NoiseConfig(obs_noise=0.0, action_noise=0.0, latency_steps=k))
        try:
            obs = [env.reset(seed=3)[0]]
            for i in range(12):
                a = 0.3 * np.sin(0.7 * i + np.arange(8))  # the same open-loop actions
                obs.append(env.step(a)[0])
            return np.array(obs)
        finally:
            env.close()

    free, late = run(0), run(2)
    assert np.array_equal(late[5:], free[3:-2])
    assert not np.array_equal(late[5:], free[5:])
    for bad in (-1, 8, 1.5, True):
        with pytest.raises(ValueError, match="latency_steps"):
            NoiseConfig(latency_steps=bad)
    with pytest.raises(ValueError, match="latency_steps"):
        RandomizationConfig(enabled=True, latency_steps=(0, 9))


def test_privileged_state_holds_the_undelayed_measurement_and_episode_parameters():
    env = DoggoBalanceEnv(noise=QUIET, episode=EpisodeConfig(trunk_mass_kg=3.4))
    try:
        obs, _ = env.reset(seed=0)
        obs, *_ = env.step(np.zeros(8))
        priv = env.privileged_state()
        np.testing.assert_array_equal(priv[: contract.OBSERVATION_SIZE], obs)
        assert priv[contract.OBSERVATION_SIZE :].tolist() == pytest.approx(
            [0.0, 3.4, env.sim_cfg.robot.foot_friction, 1.0, 0.0, 0.0, 1.0]
        )
    finally:
        env.close()
    rnd = RandomizationConfig(enabled=True, latency_steps=(3, 3), trunk_mass_kg=(2.7, 2.7))
    env = DoggoBalanceEnv(randomization=rnd)
    try:
        env.reset(seed=0)
        delayed, *_ = env.step(np.zeros(8))
        priv = env.privileged_state()
        assert priv[contract.OBSERVATION_SIZE] == 3.0
        assert priv[contract.OBSERVATION_SIZE + 1] == pytest.approx(2.7)
        assert not np.array_equal(priv[: contract.OBSERVATION_SIZE], delayed)
    finally:
        env.close()


def test_curriculum_rises_as_policy_copes_and_is_deterministic():
    c = DisturbanceCurriculum(CurriculumConfig(start_level=0.2), seed=4)
    draws = [c.draw(100, 90)]
    assert c.update(fell=False, eta_pf=80.0) == pytest.approx(0.3)  # percent
    assert c.update(fell=False, eta_pf=10.0) == pytest.approx(0.3)
    assert c.update(fell=True, eta_pf=None) == pytest.approx(0.1)
    draws.append(c.draw(100, 90))
    c2 = DisturbanceCurriculum(CurriculumConfig(start_level=0.2), seed=4)
    again = [c2.draw(100, 90)]
    c2.update(False, 80.0)
    c2.update(False, 10.0)
    c2.update(True, None)
    again.append(c2.draw(100, 90))
    assert draws == again
    low = DisturbanceCurriculum(CurriculumConfig(start_level=0.0), seed=0).draw(100, 90)
    high = DisturbanceCurriculum(CurriculumConfig(start_level=1.0), seed=0).draw(100, 90)
    assert high.amplitude_scale > low.amplitude_scale


def test_env_curriculum_level_reported():
    env = DoggoBalanceEnv(
        curriculum=CurriculumConfig(), episode=EpisodeConfig(seconds=0.2), noise=QUIET
    )
    try:
        _, info = env.reset(seed=0)
        assert info["curriculum_level"] == pytest.approx(0.2)
    finally:
        env.close()


def test_ramp_episodes_tilt_the_bench_steadily_and_leave_the_curriculum_alone():
    ramps = DisturbanceConfig(ramp_episode_fraction=1.0, ramp_episode_rate_deg_s=(4.0, 5.0))
    env = DoggoBalanceEnv(
        # promote_eta -1e9: any fall-free sine episode would raise the level.
        ramps,
        curriculum=CurriculumConfig(start_level=0.6, promote_eta=-1e9),
        episode=EpisodeConfig(seconds=3.0),
    )
    try:
        for seed in (0, None):  # the curriculum updates at the second reset
            _, info = env.reset(seed=seed)
            assert 4.0 <= info["ramp_rate_deg_s"] <= 5.0
            tilts = []
            for _ in range(300):
                *_, term, trunc, info = env.step(np.zeros(contract.ACTION_SIZE))
                tilts.append(math.degrees(info["tilt_bench_rad"]))
                if term or trunc:
                    break
            assert tilts[-1] == pytest.approx(info["ramp_rate_deg_s"] * 3.0, abs=1.5)
            assert info["curriculum_level"] == pytest.approx(0.6)
        sines = DoggoBalanceEnv(DisturbanceConfig(ramp_episode_fraction=0.0))
        try:
            assert "ramp_rate_deg_s" not in sines.reset(seed=0)[1]
        finally:
            sines.close()
    finally:
        env.close()
    with pytest.raises(ValueError, match="ramp_episode_fraction"):
        DisturbanceConfig(ramp_episode_fraction=1.5)
    with pytest.raises(ValueError, match="ramp_episode_rate_deg_s"):
        DisturbanceConfig(ramp_episode_rate_deg_s=(3.0, 1.0))


def test_domain_randomisation_changes_world():
    env = DoggoBalanceEnv(
        randomization=RandomizationConfig(enabled=True), episode=EpisodeConfig(seconds=0.2)
    )
    try:
        env.reset(seed=0)
        m1 = env.world.bullet.getDynamicsInfo(env.world.robot, -1)[0]
        env.reset(seed=1)
        m2 = env.world.bullet.getDynamicsInfo(env.world.robot, -1)[0]
        assert m1 != m2
        assert 2.6 <= m1 <= 3.6
    finally:
        env.close()


def test_randomised_sensor_scales_multiply_the_observed_velocities_and_torques():
    """Per-episode e_v / e_t factors: the same world state observed through the drawn factors;
    a degenerate range draws nothing, so older configs keep their random streams."""
    base = dict(enabled=True, latency_steps=(0, 0), imu_mount_error_deg=0.0)
    kw = dict(disturbance=STILL, noise=QUIET, episode=EpisodeConfig(seconds=0.5))
    plain = DoggoBalanceEnv(randomization=RandomizationConfig(**base), **kw)
    scaled = DoggoBalanceEnv(
        randomization=RandomizationConfig(
            **base, velocity_scale=(0.5, 2.0), torque_scale=(0.5, 2.0)
        ),
        **kw,
    )
    try:
        factors = []
        for seed in range(4):
            o_plain, _ = plain.reset(seed=seed)
            o_scaled, _ = scaled.reset(seed=seed)
            # The draws come after every other one: the worlds are the same.
            assert np.allclose(o_plain[contract.OBS_POSITION], o_scaled[contract.OBS_POSITION])
            ev, et = scaled._scales
            assert 0.5 <= ev <= 2.0 and 0.5 <= et <= 2.0
            tau_p, tau_s = o_plain[contract.OBS_EFFORT], o_scaled[contract.OBS_EFFORT]
            assert np.allclose(tau_s, et * tau_p, rtol=1e-5, atol=1e-6)
            factors.append((ev, et))
        assert len(set(factors)) == 4
        assert plain._scales == (1.0, 1.0)
    finally:
        plain.close()
        scaled.close()
    with pytest.raises(ValueError, match="torque_scale"):
        RandomizationConfig(enabled=True, torque_scale=(0.0, 2.0))


def test_rgb_render():
    env = DoggoBalanceEnv(render_mode="rgb_array", episode=EpisodeConfig(seconds=0.1))
    try:
        env.reset(seed=0)
        img = env.render()
        assert img.shape == (240, 320, 3) and img.std() > 1
    finally:
        env.close()


def test_ramp_episodes_hold_at_a_drawn_limit():
    """``ramp_episode_limit_deg``: the bench stops at a tilt drawn from the range and holds it."""
    ramps = DisturbanceConfig(
        ramp_episode_fraction=1.0,
        ramp_episode_rate_deg_s=(5.0, 5.0),
        ramp_episode_limit_deg=(6.0, 8.0),
    )
    env = DoggoBalanceEnv(ramps, noise=QUIET, episode=EpisodeConfig(seconds=2.5))
    try:
        limits = set()
        for seed in (0, 1):
            _, info = env.reset(seed=seed)
            limit = info["ramp_limit_deg"]
            assert 6.0 <= limit <= 8.0
            limits.add(limit)
            tilts = []
            for _ in range(250):
                *_, term, trunc, info = env.step(np.zeros(contract.ACTION_SIZE))
                tilts.append(math.degrees(info["tilt_bench_rad"]))
                if term or trunc:
                    break
            # 5 deg/s reaches the limit by 1.6 s; the last 0.8 s hold it.
            assert max(tilts) == pytest.approx(limit, abs=0.2)
            assert tilts[-1] == pytest.approx(limit, abs=0.2)
        assert len(limits) == 2
    finally:
        env.close()
    with pytest.raises(ValueError, match="ramp_episode_limit_deg"):
        DisturbanceConfig(ramp_episode_limit_deg=(40.0, 30.0))


def test_reward_is_each_named_term_times_its_scale_summed_by_name():
    """``_reward_<name>`` by name, scaled by the config's weight of that name; a zero scale
    skips its term (the slip speed, whose weight is 0 here, is never read)."""
    from doggo_sim.learning.rewards import REWARD_NAMES, RewardStep, RewardTerms

    def no_slip_read() -> float:
        raise AssertionError("the slip term was computed at weight 0")

    weights = RewardConfig(k=0.5, tilt_weight=2.0, drift_weight=3.0, fall_penalty=7.0)
    step = RewardStep(
        action=np.full(contract.ACTION_SIZE, 0.5),
        prev_action=np.zeros(contract.ACTION_SIZE),
        positions=((0.0, 0.0, 0.3), (0.03, 0.04, 0.3)),
        eulers=((0.0, 0.0, math.pi - 0.01), (0.0, 0.02, -math.pi + 0.01)),  # yaw wraps
        tilt=0.1,
        q=contract.nominal_array(),
        ended=True,
        foot_slip_speed=no_slip_read,
    )
    reward, terms = RewardTerms(weights).compute(step, ramp_episode=False)
    assert tuple(terms) == REWARD_TERMS == tuple(f"reward_{n}" for n in REWARD_NAMES)
    expected = {
        "reward_survive": 1.0,
        "reward_orientation": -math.hypot(0.02, 0.02),
        "reward_position": -0.5 * 0.05,
        "reward_tilt": -2.0 * 0.1,
        "reward_action_rate": 0.0,  # weight 0
        "reward_drift": -3.0 * 0.05,
        "reward_slip": 0.0,
        "reward_swing": 0.0,
        "reward_fall": -7.0,
    }
    assert terms == pytest.approx(expected, abs=1e-12)
    assert reward == pytest.approx(sum(expected.values()), abs=1e-12)
    # On a ramp episode the slip's scale is ramp_slip_weight's (0 here: still not read).
    assert RewardTerms(weights).compute(step, ramp_episode=True)[1] == terms
    slipping = RewardTerms(RewardConfig(ramp_slip_weight=4.0))
    ramp_terms = slipping.compute(replace(step, foot_slip_speed=lambda: 0.25), ramp_episode=True)[1]
    assert ramp_terms["reward_slip"] == -1.0
