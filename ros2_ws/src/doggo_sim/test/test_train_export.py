"""Trainer plumbing: typed config, SB3 actor export equals SB3's deterministic policy, resume."""

from __future__ import annotations

import csv
import itertools
import math
import zipfile

import numpy as np
import pytest
import torch
import yaml

from doggo_policy import contract
from doggo_policy.policy_file import PolicyFileError, load_policy
from doggo_sim.learning.export import actor_from_sac
from doggo_sim.learning.sac_model import PrivilegedObservation
from doggo_sim.learning.selection import (
    EVAL_CSV_COLUMNS,
    best_eta_in_csv,
    evaluate_eta,
    selection_score,
)
from doggo_sim.learning.train import main, settings_not_applied
from doggo_sim.learning.train_config import (
    DEFAULT_CONFIG_PATH,
    WARM_START_CONFIG_PATH,
    TrainConfig,
    load_config,
)
from doggo_sim.learning.typed_config import ConfigError


def _tiny_overrides(tmp_path):
    cfg = {
        "total_steps": 300,
        "env": {"episode_seconds": 1.0},
        "sac": {
            "learning_starts": 100,
            "batch_size": 32,
            "buffer_size": 2000,
            "net_arch": [32, 32],
        },
        # No selection conditions, no kept files: each evaluation is one 0.5 s episode.
        "eval": {
            "every_steps": 200,
            "episodes": 1,
            "seconds": 0.5,
            "selection_conditions": [],
            "keep_policies": False,
            "max_drift_mm_s": None,  # a 300-step policy walks: any row may become the best
        },
        "checkpoint_every_steps": 200,
        "demonstrations": {
            "controller": "level",
            "steps": 150,
            "bc_steps": 5,
            "critic_warmup_steps": 5,  # the warm-up's own logger must not silence TensorBoard
        },
    }
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_defaults_are_the_committed_yaml():
    """One set of defaults: the dataclasses' equal the committed warm-start file, key for key,
    but for its demonstrations, which a config must name (none when it does not)."""
    committed = yaml.safe_load(WARM_START_CONFIG_PATH.read_text())
    assert committed["demonstrations"]["controller"] == "level"
    warm = TrainConfig().with_overrides({"demonstrations": {"controller": "level"}})
    assert load_config(WARM_START_CONFIG_PATH) == warm
    assert TrainConfig().demonstrations.controller is None

    def leaves(d, prefix=""):
        for k, v in d.items():
            yield from leaves(v, f"{prefix}{k}.") if isinstance(v, dict) else [(prefix + k, v)]

    defaults = dict(leaves(warm.as_dict()))
    for key, value in leaves(committed):
        assert defaults[key] == value, key


def test_train_without_a_config_runs_sac_from_scratch():
    """The default route is the bundled file's first stage: no demonstrations, no cloning."""
    from doggo_sim.learning.train import _parser

    assert _parser().parse_args([]).config == DEFAULT_CONFIG_PATH
    cfg = load_config(DEFAULT_CONFIG_PATH)
    assert DEFAULT_CONFIG_PATH.name == "scratch_rig.yaml"
    assert cfg.demonstrations.controller is None and cfg.demonstrations.bc_weight == 0.0


def test_a_config_extends_its_parent(tmp_path):
    """``extends``: the parent's settings (resolved in turn), then the file's own on top."""
    (tmp_path / "a.yaml").write_text("total_steps: 7\nsac: {gamma: 0.5, batch_size: 64}\n")
    (tmp_path / "b.yaml").write_text("extends: a.yaml\nsac: {gamma: 0.7}\n")
    (tmp_path / "c.yaml").write_text("extends: b.yaml\nseed: 3\n")
    cfg = load_config(tmp_path / "c.yaml")
    assert (cfg.total_steps, cfg.seed, cfg.sac.gamma, cfg.sac.batch_size) == (7, 3, 0.7, 64)
    assert "extends" not in cfg.as_dict()  # the run records the resolved config


@pytest.mark.parametrize(
    ("files", "match"),
    [
        ({"a.yaml": "extends: a.yaml\n"}, "loops back"),
        ({"a.yaml": "extends: b.yaml\n", "b.yaml": "extends: a.yaml\n"}, "loops back"),
        ({"a.yaml": "extends: nowhere.yaml\n"}, "not a file"),
        ({"a.yaml": "extends: [1]\n"}, "must name a config file"),
        ({"a.yaml": "extends: b.yaml\n", "b.yaml": "sac: {gama: 1}\n"}, "b.yaml: unknown"),
        ({"a.yaml": "sac: {gamma: 0.5\nseed: 1\n"}, r"not valid YAML \(line"),
    ],
)
def test_bad_extends_or_yaml_is_a_clear_error(tmp_path, files, match):
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_config(tmp_path / "a.yaml")


def test_train_on_a_yaml_syntax_error_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("sac: {gamma: 0.5\nseed: 1\n")
    assert main(["--config", str(bad), "--run-dir", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("train: error:") and "bad.yaml" in err and "Traceback" not in err


@pytest.mark.parametrize(
    "text, key",
    [
        ("learning_rat: 3\n", "learning_rat"),
        ("eval: {every_step: 5}\n", "eval.every_step"),
        ("demonstrations: {bc_step: 5}\n", "demonstrations.bc_step"),
        ("demonstrations: {level_gains: {kq: 1.0}}\n", "demonstrations.level_gains.kq"),
        ("sac: {gamma: high}\n", "sac.gamma"),
        ("randomization: {latency_steps: [0, 1, 2]}\n", "randomization.latency_steps"),
    ],
)
def test_config_rejects_unknown_keys_and_wrong_types_at_every_level(tmp_path, capsys, text, key):
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config(bad)
    # The console script exits 2 and names the key, before any training.
    assert main(["--config", str(bad), "--run-dir", str(tmp_path / "run"), "--no-progress"]) == 2
    assert key in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_actor_learning_rate_scale_is_per_model(tmp_path):
    """sac.actor_lr_scale is an argument of each model, not a class attribute changed for all."""
    from stable_baselines3.common.logger import configure

    from doggo_sim.learning.sac_model import new_model, training_env

    cfg = load_config(_tiny_overrides(tmp_path))
    env = training_env(cfg)
    a = new_model(cfg.with_overrides({"sac": {"actor_lr_scale": 0.5}}), env)
    b = new_model(cfg.with_overrides({"sac": {"actor_lr_scale": 0.1}}), env)
    for m in (a, b):
        m.set_logger(configure(None, []))  # SB3 logs the rate it sets
        m._update_learning_rate([m.actor.optimizer, m.critic.optimizer])
    lr = cfg.sac.learning_rate
    assert a.actor.optimizer.param_groups[0]["lr"] == pytest.approx(0.5 * lr)
    assert b.actor.optimizer.param_groups[0]["lr"] == pytest.approx(0.1 * lr)
    assert a.critic.optimizer.param_groups[0]["lr"] == pytest.approx(lr)
    env.close()


def test_train_export_resume(tmp_path):
    run = tmp_path / "run"
    cfg_path = _tiny_overrides(tmp_path)
    assert main(["--config", str(cfg_path), "--run-dir", str(run), "--no-progress"]) == 0
    for name in ("config.yaml", "eval.csv", "policy.pt", "summary.json"):
        assert (run / name).exists(), name
    assert list((run / "tb").rglob("events*")), "TensorBoard logs written"
    assert (run / "checkpoints" / "latest_model.zip").exists()
    rows = (run / "eval.csv").read_text().strip().splitlines()
    assert rows[0].startswith("steps,wall_s,eta_pf") and len(rows) >= 2

    policy = load_policy(run / "policy.pt")
    assert policy.metadata["training_config"]["total_steps"] == 300
    assert len(policy.metadata["training_config_sha256"]) == 64
    # Where the files came from: the step, the selection score, the code and the libraries.
    prov = policy.metadata["provenance"]
    assert prov["training_step"] == 300 and prov["selection_score_eta_pf"] is None
    assert prov["versions"]["torch"] == torch.__version__
    assert prov["versions"]["stable-baselines3"] and prov["sim_digest"]
    best = load_policy(run / "best_policy.pt").metadata["provenance"]
    with (run / "eval.csv").open() as f:
        scores = {int(r["steps"]): float(r["eta_pf_worst"]) for r in csv.DictReader(f)}
    assert best["selection_score_eta_pf"] == pytest.approx(scores[best["training_step"]], abs=1e-3)

    # The exported file equals SB3's own deterministic actor on many observations.
    from stable_baselines3 import SAC

    model = SAC.load(run / "checkpoints" / "latest_model.zip", device="cpu")
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(1000, contract.OBSERVATION_SIZE)).astype(np.float32)
    obs[:, contract.OBS_QUATERNION] = [0, 0, 0, 1]
    obs[:, :3] *= 0.1
    from doggo_policy.policy_file import observation_normalization

    off, sc = (np.asarray(v, dtype=np.float32) for v in observation_normalization())
    sb3_action, _ = model.predict((obs - off) / sc, deterministic=True)
    expected = contract.nominal_array() + np.array(contract.ACTION_SCALE_RAD) * sb3_action
    expected = np.clip(expected, contract.JOINT_LOWER_RAD, contract.JOINT_UPPER_RAD)
    with torch.inference_mode():
        got = policy.module(torch.as_tensor(obs)).numpy()
    assert np.max(np.abs(got - expected)) < 1e-5
    exported_now = actor_from_sac(model)
    with torch.inference_mode():
        assert torch.allclose(exported_now(torch.as_tensor(obs)), torch.as_tensor(got), atol=1e-6)

    # Resume continues from the checkpoint to a larger budget, and keeps the best file so far:
    # a fall-free evaluation better than any the tiny run can reach is on record before it.
    best_before = (run / "best_policy.pt").read_bytes()
    with (run / "eval.csv").open("a") as f:
        f.write("300,1.0,99.000,5.0,0.05,0,nan,99.000,0\n")
    assert main(["--run-dir", str(run), "--resume", "--total-steps", "400", "--no-progress"]) == 0
    import json

    summary = json.loads((run / "summary.json").read_text())
    assert summary["steps"] >= 400
    assert summary["best_eta_pf"] == pytest.approx(99.0)
    assert (run / "best_policy.pt").read_bytes() == best_before
    assert len((run / "eval.csv").read_text().strip().splitlines()) > len(rows) + 1
    # A run resumed at its budget only evaluates and exports (it crashed on that before).
    n_rows = len((run / "eval.csv").read_text().strip().splitlines())
    assert main(["--run-dir", str(run), "--resume", "--no-progress"]) == 0
    assert len((run / "eval.csv").read_text().strip().splitlines()) == n_rows + 1
    assert json.loads((run / "summary.json").read_text())["steps"] == summary["steps"]


def test_init_from_starts_a_new_stage_from_another_runs_checkpoint(tmp_path, capsys):
    """A stage: the first run's model, buffer and step count, trained on under a new config."""
    first, second = tmp_path / "first", tmp_path / "second"
    cfg_path = _tiny_overrides(tmp_path)
    assert main(["--config", str(cfg_path), "--run-dir", str(first), "--no-progress"]) == 0
    stage = yaml.safe_load(cfg_path.read_text())
    stage["total_steps"] = 500
    stage["env"]["ramp_episode_fraction"] = 1.0
    stage["sac"]["target_entropy"] = -12.0
    stage["sac"]["learning_rate"] = 0.0002
    stage_path = tmp_path / "stage.yaml"
    stage_path.write_text(yaml.safe_dump(stage))
    argv = ["--config", str(stage_path), "--run-dir", str(second), "--no-progress"]
    assert main([*argv, "--init-from", str(first)]) == 0
    import json

    assert json.loads((second / "summary.json").read_text())["steps"] == 500
    steps = [int(r.split(",")[0]) for r in (second / "eval.csv").read_text().splitlines()[1:]]
    assert steps[0] == 300, steps  # it went on from the first run's 300 steps (a fresh run: 0)
    assert (
        yaml.safe_load((second / "config.yaml").read_text())["env"]["ramp_episode_fraction"] == 1.0
    )
    # The new stage's SAC settings replace those saved with the first run's model.
    saved = json.loads(zipfile.ZipFile(second / "checkpoints" / "latest_model.zip").read("data"))
    assert (saved["target_entropy"], saved["learning_rate"]) == (-12.0, 0.0002)
    # A second stage into a run that has its own checkpoint, or from one without: exit 2.
    assert main([*argv, "--init-from", str(first)]) == 2
    assert "already has a checkpoint" in capsys.readouterr().err
    assert main([*argv[:-3], "--run-dir", str(tmp_path / "x"), "--init-from", str(tmp_path)]) == 2
    assert "no checkpoint" in capsys.readouterr().err


def test_foreign_file_refused(tmp_path):
    m = torch.jit.script(torch.nn.Linear(28, 8))
    path = tmp_path / "foreign.pt"
    torch.jit.save(m, str(path))
    with pytest.raises(PolicyFileError, match="not a Doggo policy file"):
        load_policy(path)


def test_bc_regularized_actor_step_pulls_toward_demonstrations(tmp_path):
    """With the behaviour-cloning term, one actor step on a zero SAC gradient moves the actor's
    mean toward the demonstrated actions; with weight 0 it changes nothing.  The wrapper is
    transparent to SB3 (learning rate schedule, state_dict)."""
    from stable_baselines3 import SAC

    from doggo_sim.learning.sac_model import NormalizedObservation, make_env
    from doggo_sim.learning.warm_start import BCRegularizedOptimizer

    cfg = load_config(_tiny_overrides(tmp_path))
    env = NormalizedObservation(make_env(cfg))
    model = SAC("MlpPolicy", env, seed=0, device="cpu", policy_kwargs={"net_arch": [32, 32]})
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(512, contract.OBSERVATION_SIZE)).astype(np.float32)
    demo = np.full((512, contract.NUM_JOINTS), 0.5, dtype=np.float32)

    def bc_error() -> float:
        with torch.no_grad():
            mean, _, _ = model.actor.get_action_dist_params(torch.as_tensor(obs))
            return float(torch.mean((torch.tanh(mean) - torch.as_tensor(demo)) ** 2))

    for weight, should_move in ((0.0, False), (50.0, True)):
        opt = BCRegularizedOptimizer(model, model.actor.optimizer, obs, demo, weight, 256)
        before = bc_error()
        for _ in range(60):
            opt.zero_grad()
            opt.step()
        after = bc_error()
        if should_move:
            assert after < 0.7 * before, (before, after)
            assert np.isfinite(opt.last_bc_loss)
        else:
            assert after == pytest.approx(before, abs=1e-9)
        assert opt.param_groups is model.actor.optimizer.param_groups
        assert "state" in opt.state_dict()
    env.close()


def test_selection_conditions_score_the_worst_condition(tmp_path):
    """With eval.selection_conditions the CSV's worst eta is the minimum over all conditions,
    recomputed here from the exported final policy, and the best file is chosen by it."""
    run = tmp_path / "run"
    cfg_path = _tiny_overrides(tmp_path)
    cfg = yaml.safe_load(cfg_path.read_text())
    cfg["eval"]["selection_conditions"] = [[50.0, 45.0], [200.0, 120.0]]
    cfg["eval"]["selection_latency_steps"] = [3]
    cfg["eval"]["selection_seconds"] = 0.5
    cfg_path.write_text(yaml.safe_dump(cfg))
    assert main(["--config", str(cfg_path), "--run-dir", str(run), "--no-progress"]) == 0
    import csv
    import json

    with (run / "eval.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        assert float(r["eta_pf_worst"]) <= float(r["eta_pf"]) + 1e-9
        assert int(r["falls_all"]) >= int(r["falls"])
    resolved = load_config(run / "config.yaml")
    final = load_policy(run / "policy.pt").module
    seed = resolved.seed
    etas = [float(rows[-1]["eta_pf"])]
    for cond in resolved.eval.selection_conditions:
        etas.append(evaluate_eta(final, resolved, seed, tuple(cond), 1, 0.5)["eta_pf"])
    etas.append(evaluate_eta(final, resolved, seed, None, 1, 0.5, latency_steps=3)["eta_pf"])
    assert float(rows[-1]["eta_pf_worst"]) == pytest.approx(min(etas), abs=2e-3)
    summary = json.loads((run / "summary.json").read_text())
    best = best_eta_in_csv(run / "eval.csv", resolved.eval.max_drift_mm_s)
    assert math.isfinite(best) and summary["best_eta_pf"] == pytest.approx(best, abs=2e-3)


def test_best_eta_in_csv_reads_files_without_selection_columns(tmp_path):
    path = tmp_path / "eval.csv"
    path.write_text(
        "steps,wall_s,eta_pf,tilt_bench_deg,tilt_robot_deg,falls,curriculum_level\n"
        "0,1.0,50.0,5.0,1.0,0,0.5\n"
        "100,2.0,70.0,5.0,1.0,1,0.5\n"
    )
    assert best_eta_in_csv(path) == pytest.approx(50.0)


def test_drift_limit_makes_rows_ineligible(tmp_path):
    path = tmp_path / "eval.csv"
    path.write_text(
        ",".join(EVAL_CSV_COLUMNS) + "\n"
        "0,1.0,80.0,5.0,1.0,0,0.5,78.0,0,0.4\n"
        "1500,2.0,90.0,5.0,1.0,0,0.5,88.0,0,3.5\n"
    )
    assert best_eta_in_csv(path) == pytest.approx(88.0)
    assert best_eta_in_csv(path, max_drift_mm_s=1.0) == pytest.approx(78.0)
    assert best_eta_in_csv(path, max_drift_mm_s=0.1) == -float("inf")


class _Jerky(torch.nn.Module):
    """Stand pose plus large random joint targets: the feet slide and the trunk wanders."""

    def __init__(self, amplitude: float) -> None:
        super().__init__()
        self.amplitude = amplitude
        self.nominal = torch.tensor(contract.nominal_array(), dtype=torch.float32)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.nominal + self.amplitude * torch.randn(obs.shape[0], 8)


def test_evaluation_measures_the_trunk_drift():
    torch.manual_seed(0)
    cfg = load_config(None, {"eval": {"episodes": 1, "seconds": 3.0}})
    held = evaluate_eta(_Jerky(0.0), cfg, seed=0)
    jerky = evaluate_eta(_Jerky(0.4), cfg, seed=0)
    assert held["drift_mm_s"] < 1.0, held
    assert jerky["drift_mm_s"] > 3.0 * max(held["drift_mm_s"], 0.3), (held, jerky)


def test_selection_latencies_enter_every_worst_case(tmp_path, monkeypatch):
    """Each periodic evaluation also runs the training condition at each listed delay, and the
    CSV's worst case is the minimum over exactly the episodes of that evaluation (the real
    evaluation runs; the wrapper only records what it returned)."""
    import csv

    from doggo_sim.learning import selection

    real = selection.evaluate_eta
    calls: list[tuple[int | None, float]] = []

    def recording(*args, **kwargs):
        res = real(*args, **kwargs)
        calls.append((kwargs.get("latency_steps"), res["eta_pf"]))
        return res

    monkeypatch.setattr(selection, "evaluate_eta", recording)
    cfg_path = _tiny_overrides(tmp_path)
    cfg = yaml.safe_load(cfg_path.read_text())
    cfg["eval"]["selection_latency_steps"] = [2, 5]
    cfg["eval"]["selection_seconds"] = 0.5
    cfg["eval"]["keep_policies"] = True
    cfg_path.write_text(yaml.safe_dump(cfg))
    run = tmp_path / "run"
    assert main(["--config", str(cfg_path), "--run-dir", str(run), "--no-progress"]) == 0
    with (run / "eval.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(calls) == 3 * len(rows)
    # keep_policies: one file per evaluation (the last two rows share the final step).
    kept = sorted(p.name for p in (run / "policies").iterdir())
    assert kept == sorted({f"step_{int(r['steps']):07d}.pt" for r in rows})
    final = load_policy(run / "policies" / kept[-1]).module
    obs = torch.randn(16, contract.OBSERVATION_SIZE)
    assert torch.equal(final(obs), load_policy(run / "policy.pt").module(obs))
    for i, row in enumerate(rows):
        group = calls[3 * i : 3 * i + 3]
        assert [lat for lat, _ in group] == [None, 2, 5]
        assert float(row["eta_pf_worst"]) == pytest.approx(min(e for _, e in group), abs=2e-3)


@pytest.mark.parametrize("bad", [[-1], [8], ["2"], [True], [1.5]])
def test_bad_selection_latencies_refused(tmp_path, bad):
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump({"eval": {"selection_latency_steps": bad}}))
    with pytest.raises(ValueError, match="selection_latency_steps"):
        load_config(path)


@pytest.mark.parametrize("bad", [[[100.0]], [[100.0, 190.0]], [["x", 90.0]], [[-5.0, 90.0]]])
def test_bad_selection_conditions_refused(tmp_path, bad):
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump({"eval": {"selection_conditions": bad}}))
    with pytest.raises(ValueError, match="selection_conditions"):
        load_config(path)


def test_privileged_critic_actor_sees_only_the_contract_observation(tmp_path):
    """sac.privileged_critic: the critics see 63 numbers (observation, undelayed measurement,
    episode parameters), the actor and the exported file only the contract's 28."""
    from stable_baselines3 import SAC

    run = tmp_path / "run"
    cfg_path = _tiny_overrides(tmp_path)
    cfg = yaml.safe_load(cfg_path.read_text())
    cfg["sac"]["privileged_critic"] = True
    cfg["randomization"] = {"enabled": True, "latency_steps": [0, 3]}
    cfg_path.write_text(yaml.safe_dump(cfg))
    assert main(["--config", str(cfg_path), "--run-dir", str(run), "--no-progress"]) == 0
    model = SAC.load(run / "checkpoints" / "latest_model.zip", device="cpu")
    n = contract.OBSERVATION_SIZE
    assert model.observation_space.shape == (2 * n + len(PrivilegedObservation.HIDDEN_OFFSET),)
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(200, 2 * n + len(PrivilegedObservation.HIDDEN_OFFSET))).astype(
        np.float32
    )
    other = obs.copy()
    other[:, n:] = rng.normal(
        size=(200, n + len(PrivilegedObservation.HIDDEN_OFFSET))
    )  # only the privileged part differs
    a1, _ = model.predict(obs, deterministic=True)
    a2, _ = model.predict(other, deterministic=True)
    np.testing.assert_array_equal(a1, a2)
    with torch.no_grad():
        q1 = model.critic(torch.as_tensor(obs), torch.as_tensor(a1))[0]
        q2 = model.critic(torch.as_tensor(other), torch.as_tensor(a1))[0]
    assert not torch.allclose(q1, q2), "the critics must use the privileged state"
    # The exported file (28 inputs, contract units) equals the SB3 actor.
    from doggo_policy.policy_file import observation_normalization

    off, sc = (np.asarray(v, dtype=np.float32) for v in observation_normalization())
    raw = obs[:, :n] * sc + off
    expected = np.clip(
        contract.nominal_array() + np.array(contract.ACTION_SCALE_RAD) * a1,
        contract.JOINT_LOWER_RAD,
        contract.JOINT_UPPER_RAD,
    )
    with torch.inference_mode():
        got = load_policy(run / "policy.pt").module(torch.as_tensor(raw)).numpy()
    assert np.max(np.abs(got - expected)) < 1e-5
    # Resume rebuilds the asymmetric policy from the checkpoint.
    assert main(["--run-dir", str(run), "--resume", "--total-steps", "400", "--no-progress"]) == 0


def test_evaluation_latency_is_applied(tmp_path):
    """eval.latency_steps delays what the evaluated policy sees: with k periods of delay its
    first k + 1 inputs are all the reset's measurement; without, every one is new (noise)."""
    cfg = load_config(_tiny_overrides(tmp_path), {"eval": {"seconds": 0.2}})

    class Recorder(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.inputs: list[np.ndarray] = []

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            self.inputs.append(obs.numpy().reshape(-1).copy())
            return torch.as_tensor([contract.NOMINAL_POSITIONS], dtype=torch.float32)

    def first_inputs(latency: int) -> list[np.ndarray]:
        actor = Recorder()
        evaluate_eta(actor, cfg.with_overrides({"eval": {"latency_steps": latency}}), 0)
        return actor.inputs[:5]

    fresh, late = first_inputs(0), first_inputs(3)
    assert all(not np.array_equal(a, b) for a, b in itertools.pairwise(fresh))
    assert all(np.array_equal(late[0], x) for x in late[1:4])
    assert not np.array_equal(late[3], late[4])


def test_init_from_names_the_settings_the_checkpoint_keeps(tmp_path):
    """A stage's ``sac.ent_coef`` or ``buffer_size`` that differs from the source run's is
    not applied (the checkpoint's carry on): the trainer says so instead of ignoring it."""
    (tmp_path / "config.yaml").write_text(yaml.safe_dump({"sac": {"ent_coef": "auto"}}))
    same = load_config(None, {"sac": {"ent_coef": "auto"}})
    assert settings_not_applied(tmp_path, same) == []
    fixed = load_config(None, {"sac": {"ent_coef": 0.002, "buffer_size": 1000}})
    notices = settings_not_applied(tmp_path, fixed)
    assert len(notices) == 2
    assert notices[1].startswith("sac.ent_coef 0.002 is not applied: the checkpoint's carries on")
    assert "'auto'" in notices[1]
    assert notices[0].startswith("sac.buffer_size 1000 is not applied")


def test_selection_trunk_mass_scores_a_robot_of_that_mass():
    """A (delta, epsilon, mass) selection row runs that condition on a robot of that trunk
    mass, and its eta_PF enters the worst case (the held stance tilts more when heavier: at
    100/45 about -6 % at 3 kg, -8 % at the model's 4.16 kg, -10 % at 5 kg)."""
    held = _Jerky(0.0)
    cfg = load_config(
        None,
        {
            "eval": {
                "episodes": 1,
                "seconds": 2.0,
                "selection_seconds": 2.0,
                "selection_conditions": [],
                "selection_trunk_mass": [[100.0, 45.0, 5.0]],
            }
        },
    )
    by_mass = {
        m: evaluate_eta(held, cfg, cfg.seed, (100.0, 45.0), 1, 2.0, trunk_mass_kg=m)["eta_pf"]
        for m in (None, 3.0, 5.0)
    }
    assert by_mass[3.0] > by_mass[None] + 1.0 and by_mass[5.0] < by_mass[None] - 0.5, by_mass
    res = selection_score(held, cfg)
    assert res["eta_pf_worst"] < res["eta_pf"] - 0.5, res
    assert res["eta_pf_worst"] == pytest.approx(by_mass[5.0], abs=1e-9)


@pytest.mark.parametrize(
    "bad", [[[100.0, 45.0]], [[100.0, 45.0, 0.0]], [[100.0, 200.0, 3.0]], [[-1.0, 45.0, 3.0]]]
)
def test_bad_selection_trunk_mass_refused(tmp_path, bad):
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump({"eval": {"selection_trunk_mass": bad}}))
    with pytest.raises(ValueError, match="selection_trunk_mass"):
        load_config(path)
