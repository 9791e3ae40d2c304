"""``replay``: a bag's bench motion drives the sim; the replay of a sim bag on the physics that
wrote it reproduces it, on other physics it does not; ``evaluate --sim-params`` takes the overlay."""

from __future__ import annotations

import json
import math

import pytest

from bench_driver.profiles import make_profile
from doggo_sim.experiments.evaluate import main as evaluate_main
from doggo_sim.physics.world import DoggoWorld
from doggo_sim.rig_data.bag_writer import write_bag
from doggo_sim.rig_data.replay import main
from doggo_sim.rig_data.sim_params import SimParams, save_sim_params
from doggo_sim.rig_data.sim_run import policy_controller, run_sim

#: The physics the bag is recorded on (not the sim's defaults: 4.16 kg, 1.0, 0 periods).
TRUTH = SimParams(trunk_mass_kg=4.5, motor_strength=0.9, latency_steps=3)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    d = tmp_path_factory.mktemp("replay")
    prof = make_profile(mode="random", seed=4)
    bag = write_bag(run_sim(DoggoWorld(), prof, TRUTH, policy_controller(), 2.0), d / "bag")
    return bag, save_sim_params(TRUTH, d / "truth.yaml")


def _replay(tmp_path, *args) -> dict:
    out = tmp_path / "r.json"
    assert main([*map(str, args), "--json", str(out)]) == 0
    return json.loads(out.read_text())["replays"][0]


def test_replay_on_the_recording_physics_reproduces_it(recorded, tmp_path):
    bag, truth = recorded
    same = _replay(tmp_path, bag, "--sim-params", truth)
    assert same["tilt_rms_diff_rad"] < math.radians(0.01) and same["tilt_correlation"] > 0.999
    assert same["joint_rms_rad"] < 1e-3 and same["best_lag_s"] == 0.0
    assert abs(same["eta_pf_diff_pp"]) < 0.1
    other = _replay(tmp_path, bag)  # the sim's own model: 4.16 kg, strength 1, no delay
    assert other["joint_rms_rad"] > 10 * same["joint_rms_rad"]
    assert other["tilt_rms_diff_rad"] > 10 * same["tilt_rms_diff_rad"]
    imu = _replay(tmp_path, bag, "--sim-params", truth, "--bench-source", "imu")
    assert imu["tilt_correlation"] > 0.9  # tilt from /bench/imu alone (no heave) still follows


def test_a_held_run_is_replayed_held(recorded, tmp_path):
    """A bag whose commands are all the nominal pose replays with the joints held."""
    _, truth = recorded
    prof = make_profile(mode="sine", delta_deg_s=100.0, epsilon_deg=90.0)
    bag = write_bag(run_sim(DoggoWorld(), prof, TRUTH, None, 1.5), tmp_path / "held")
    held = _replay(tmp_path, bag, "--sim-params", truth)
    assert held["tilt_rms_diff_rad"] < math.radians(0.01) and held["joint_rms_rad"] < 1e-3


def test_replay_of_a_bad_bag_is_one_line(tmp_path, capsys):
    assert main([str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no such bag" in err


def test_evaluate_takes_the_overlay_and_shows_it_in_the_sim_block(recorded, tmp_path):
    _, truth = recorded
    runs = []
    for extra in ([], ["--sim-params", str(truth)]):
        out = tmp_path / f"e{len(extra)}.json"
        args = ["--conditions", "100:90", "--groups", "EG", "--duration-s", "1", "--workers", "1",
                "--no-progress", "--json", str(out), *extra]  # fmt: skip
        assert evaluate_main(args) == 0
        runs.append(json.loads(out.read_text()))
    plain, overlaid = runs
    assert "sim_params" not in plain["sim"]
    assert overlaid["sim"]["sim_params"]["motor_strength"] == 0.9
    assert overlaid["sim"]["trunk_mass_kg"] == 4.5
    assert overlaid["results"][0]["mean_tilt_deg"] != plain["results"][0]["mean_tilt_deg"]


@pytest.mark.parametrize("engine", ["pybullet", "mujoco"])
def test_the_overlay_sets_the_feet_friction_and_keeps_it_over_resets(engine, tmp_path):
    from doggo_sim.learning.env import DoggoBalanceEnv
    from doggo_sim.physics.world import SimConfig
    from doggo_sim.rig_data.sim_params import apply_to_env

    env = DoggoBalanceEnv(sim_config=SimConfig(engine=engine))
    apply_to_env(env, SimParams(foot_friction=0.35))
    env.reset(seed=1)
    w = env.world
    if engine == "pybullet":
        found = [w._p.getDynamicsInfo(w.robot, a)[1] for a, _ in w.leg_lower]
        assert found == pytest.approx([0.35] * 4)
    else:
        mu = 0.35 * w.cfg.bench.friction
        assert w.model.pair_friction[w._foot_pairs, :2] == pytest.approx(mu)
    env.close()
