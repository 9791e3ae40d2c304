"""An ``identify`` overlay (``sim_params.yaml``) on every entry point that takes it: one loader
(a bad file is one line), the same plant on both engines, and the overlay named in each
tool's record: ``report`` (its runs and its JSON's ``sim`` block), ``train`` (``env.sim_params``:
the training and evaluation envs, ``config.yaml``), ``emulated_rig`` (its world and IMU).
``sim_node``'s parameter: test_sim_node_interface.py; the command lines' exit 2:
test_cli_errors.py."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from doggo_sim.rig_data.sim_params import SimParams, load_overlay, save_sim_params

#: Far enough from the sim's own model that a second of held stance differs.
OVERLAY = SimParams(
    trunk_mass_kg=5.5,
    motor_strength=0.6,
    latency_steps=2,
    foot_stiffness_scale=0.7,
    imu_mount_roll_rad=0.03,
    imu_mount_pitch_rad=-0.02,
    foot_friction=0.7,
    joint_friction_nm=0.05,
)


@pytest.fixture
def overlay(tmp_path: Path) -> Path:
    return save_sim_params(OVERLAY, tmp_path / "sim_params.yaml")


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        (None, "No such file"),
        ("trunk_mass_kg: [1, 2\n", "while parsing"),
        ("trunk_mas_kg: 4.0\n", "unknown parameters ['trunk_mas_kg']"),
        ("motor_strength: -1\n", "motor_strength must be > 0"),
        ("latency_steps: fast\n", "latency_steps"),
        ("- 1\n- 2\n", "expected a mapping"),
    ],
)
def test_a_bad_overlay_is_one_line_naming_the_flag(tmp_path, text, reason):
    path = tmp_path / "bad.yaml"
    if text is not None:
        path.write_text(text)
    with pytest.raises(ValueError) as err:
        load_overlay(path, "--sim-params")
    message = str(err.value)
    assert message.startswith("--sim-params: ") and "\n" not in message, message
    assert reason in message, message


def _held_tilts(env, steps: int = 100) -> np.ndarray:
    """The robot's tilt over ``steps`` control periods with the joints held at nominal."""
    env.reset(seed=0)
    out = []
    for _ in range(steps):
        _obs, _r, _term, _trunc, info = env.step(np.zeros(env.action_space.shape))
        out.append(info["tilt_robot_rad"])
    env.close()
    return np.array(out)


@pytest.mark.parametrize("engine", ["pybullet", "mujoco"])
def test_train_config_sets_the_plant_of_the_training_and_evaluation_envs(overlay, engine):
    from doggo_sim.learning.sac_model import make_env
    from doggo_sim.learning.train_config import load_config

    off = {"randomization": {"enabled": False}, "env": {"engine": engine, "curriculum": False}}
    plain = load_config(None, off)
    cfg = load_config(None, {**off, "env": {**off["env"], "sim_params": str(overlay)}})
    assert cfg.env.sim_params == str(overlay.resolve())
    assert cfg.env.sim_params_values == OVERLAY
    env = make_env(cfg)
    assert env.noise.latency_steps == 2 and env.episode.trunk_mass_kg == 5.5
    assert env.world._strength == pytest.approx(0.6)
    assert env._mount != (0.0, 0.0, 0.0, 1.0)
    with_overlay, without = _held_tilts(env), _held_tilts(make_env(plain))
    assert np.abs(with_overlay - without).max() > 1e-4
    # The periodic evaluations run on the same plant (their delay stays eval.latency_steps).
    from doggo_sim.control.level import LevelController
    from doggo_sim.learning.selection import controller_eta

    level = LevelController()
    short = {"episodes": 1, "seconds": 1.0}
    on, base = controller_eta(level, cfg, 0, **short), controller_eta(level, plain, 0, **short)
    assert on["tilt_robot_deg"] != pytest.approx(base["tilt_robot_deg"], rel=1e-6)


def test_train_config_records_the_overlay_and_refuses_randomisation(overlay, tmp_path):
    from doggo_sim.learning.train_config import TrainConfig, load_config
    from doggo_sim.learning.typed_config import ConfigError

    with pytest.raises(ConfigError, match=r"randomization\.enabled false"):
        load_config(None, {"env": {"sim_params": str(overlay)}})  # randomised by default
    cfg = load_config(
        None, {"env": {"sim_params": str(overlay)}, "randomization": {"enabled": False}}
    )
    # config.yaml (and the policy file's training_config) hold the file and its values ...
    written = tmp_path / "config.yaml"
    written.write_text(yaml.safe_dump(cfg.as_dict(), sort_keys=True))
    env = yaml.safe_load(written.read_text())["env"]
    assert env["sim_params"] == str(overlay.resolve())
    assert env["sim_params_values"] == OVERLAY.as_dict()
    assert load_config(written) == cfg  # ... and a resumed run reads the same plant
    # Without the file the recorded values are the overlay; without either, none.
    inline = dict(env, sim_params=None)
    again = load_config(None, {"env": inline, "randomization": {"enabled": False}})
    assert again.env.sim_params_values == OVERLAY
    assert TrainConfig().env.sim_params is None and TrainConfig().env.sim_params_values is None
    with pytest.raises(ConfigError, match=r"sim_params: .*No such file"):
        load_config(None, {"env": {"sim_params": str(tmp_path / "gone.yaml")}})


def test_a_train_run_records_the_overlay_in_config_and_policy(overlay, tmp_path):
    """A 60-step run of ``train`` on the overlay: config.yaml and the exported file's
    training_config hold its file and values."""
    from doggo_policy.policy_file import load_policy
    from doggo_sim.learning.train import main as train
    from doggo_sim.learning.train_config import CONFIG_DIR

    cfg = {
        "extends": str(CONFIG_DIR / "scratch_rig.yaml"),
        "total_steps": 60,
        "env": {"sim_params": str(overlay), "episode_seconds": 1.0},
        "randomization": {"enabled": False},
        "sac": {"learning_starts": 20, "buffer_size": 1000},
        "eval": {"every_steps": 60, "episodes": 1, "seconds": 0.5, "selection_conditions": []},
    }
    path = tmp_path / "overlay.yaml"
    path.write_text(yaml.safe_dump(cfg))
    run = tmp_path / "run"
    assert train(["--config", str(path), "--run-dir", str(run), "--no-progress"]) == 0
    written = yaml.safe_load((run / "config.yaml").read_text())["env"]
    recorded = load_policy(run / "policy.pt").metadata["training_config"]["env"]
    for env in (written, recorded):
        assert env["sim_params"] == str(overlay.resolve())
        assert env["sim_params_values"] == OVERLAY.as_dict()


@pytest.fixture(scope="module")
def policy_files(tmp_path_factory):
    from doggo_policy.policy_file import DeterministicActor, save_policy
    from doggo_sim.experiments import posture_q as ref19

    d = tmp_path_factory.mktemp("files")
    torch.manual_seed(0)
    save_policy(DeterministicActor(hidden=(16, 16)), d / "policy.pt", {"test": True})
    cfg = ref19.Ref19Config(episodes=1, episode_seconds=1.0, mlp_epochs=300)
    ref19.train(cfg).save(d / "ref19.npz")
    return str(d / "policy.pt"), str(d / "ref19.npz")


def test_report_runs_every_experiment_on_the_overlay(overlay, policy_files, tmp_path):
    from doggo_sim.experiments import report
    from doggo_sim.experiments.runner import run_one

    exps = report.plan(5.0, 0, None, quick=True, latency_steps=0, sim_params=str(overlay))
    specs = [s for runs in exps.values() for s in runs]
    assert all(s.sim_params == str(overlay) and s.latency_steps == 2 for s in specs)
    masses = {s.trunk_mass_kg for s in specs}
    assert masses == {5.5, 3.0, 5.0}  # Fig. 10's mass variants keep their own
    policy, model = policy_files
    out = tmp_path / "rep"
    argv = ["--out-dir", str(out), "--duration-s", "0.3", "--quick", "--policy", policy]
    argv += ["--ref19-model", model, "--workers", "2", "--no-progress"]
    assert report.main([*argv, "--sim-params", str(overlay)]) == 0
    doc = json.loads((out / "report.json").read_text())
    assert doc["settings"]["sim_params"] == str(overlay)
    assert doc["sim"]["sim_params"] == {"file": str(overlay), **OVERLAY.as_dict()}
    assert doc["sim"]["trunk_mass_kg"] == 5.5
    runs = json.loads((out / "runs.json").read_text())
    assert runs["sim"]["sim_params"]["file"] == str(overlay)
    assert "the overlay" in (out / "summary.md").read_text()
    # The planned runs do run on it: a CG run differs from the same one on the sim's model.
    cg = next(s for s in exps["table"] if s.group == "CG")
    cg = replace(cg, seconds=1.0)
    on = run_one(cg)
    off = run_one(replace(cg, sim_params=None, trunk_mass_kg=None, latency_steps=0))
    assert on.mean_tilt_deg != pytest.approx(off.mean_tilt_deg, rel=1e-4)


@pytest.mark.parametrize("engine", ["pybullet", "mujoco"])
def test_emulated_rig_puts_the_overlay_into_its_world_and_imu(overlay, engine):
    from doggo_policy.orientation import to_rpy
    from doggo_sim.emulation.rig import make_sim, parse_args

    def trunk_after(argv: list[str]) -> tuple[tuple[float, ...], tuple[float, ...]]:
        sim = make_sim(parse_args(argv))
        try:
            for _ in range(50):
                snap = sim.tick()
            return snap.trunk_quat, sim.world.trunk_pose()[1]
        finally:
            sim.world.close()

    plain_imu, plain_trunk = trunk_after(["--engine", engine])
    imu, trunk = trunk_after(["--engine", engine, "--sim-params", str(overlay)])
    assert not np.allclose(trunk, plain_trunk, atol=1e-6)  # the world's physics
    # The IMU reads the trunk turned by the mount error (roll 0.03, pitch -0.02 rad).
    roll, pitch, _ = np.subtract(to_rpy(imu), to_rpy(trunk))
    assert roll == pytest.approx(0.03, abs=2e-3) and pitch == pytest.approx(-0.02, abs=2e-3)
    plain_roll, plain_pitch, _ = np.subtract(to_rpy(plain_imu), to_rpy(plain_trunk))
    assert abs(plain_roll) < 1e-12 and abs(plain_pitch) < 1e-12
