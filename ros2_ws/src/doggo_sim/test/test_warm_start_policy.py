"""Fine-tuning a finished file (``demonstrations.controller: policy``): the actor starts as the
file exactly, the buffer holds the file's own transitions, a file that does not fit is refused."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from doggo_policy import contract
from doggo_policy.policy_file import (
    DeterministicActor,
    bundled_policy_path,
    load_policy,
    save_policy,
)
from doggo_sim.learning.export import actor_from_sac
from doggo_sim.learning.sac_model import new_model, policy_observation, training_env
from doggo_sim.learning.train_config import DemonstrationSettings, TrainConfig
from doggo_sim.learning.warm_start import _collect, copy_actor_from_file


def _cfg(policy_file: str = "", steps: int = 60) -> TrainConfig:
    return TrainConfig().with_overrides(
        {
            "env": {"episode_seconds": 0.3},
            "sac": {"buffer_size": 1000, "batch_size": 32, "privileged_critic": True},
            "randomization": {"enabled": True, "latency_steps": [0, 3]},
            "demonstrations": {
                "controller": "policy",
                "policy_file": policy_file,
                "steps": steps,
                "action_noise": 0.0,
                "bc_steps": 0,
                "critic_warmup_steps": 0,
            },
        }
    )


def _observations(n: int) -> torch.Tensor:
    """Contract-unit observations around the stand pose."""
    rng = np.random.default_rng(3)
    x = np.zeros((n, contract.OBSERVATION_SIZE))
    x[:, contract.OBS_POSITION] = contract.NOMINAL_POSITIONS
    x += 0.2 * rng.standard_normal(x.shape)
    q = x[:, contract.OBS_QUATERNION]
    q[:, 3] += 1.0
    x[:, contract.OBS_QUATERNION] = q / np.linalg.norm(q, axis=1, keepdims=True)
    return torch.as_tensor(x, dtype=torch.float32)


@pytest.fixture(scope="module")
def model_and_env():
    cfg = _cfg()
    env = training_env(cfg)
    yield cfg, new_model(cfg, env), env
    env.close()


def test_the_actor_starts_as_the_file(model_and_env):
    """After the copy, the model's deterministic actor is the bundled file (float tolerance:
    the same operations on the same weights); before it, it is not."""
    _, model, _ = model_and_env
    file = load_policy(bundled_policy_path()).module
    x = _observations(64)
    with torch.no_grad():
        want = file(x)
        before = actor_from_sac(model)(x)
        copy_actor_from_file(model, bundled_policy_path())
        after = actor_from_sac(model)(x)
    assert float((before - want).abs().max()) > 1e-2
    assert float((after - want).abs().max()) < 1e-5


def test_the_buffer_holds_the_files_transitions(model_and_env):
    """The demonstrations are the file's actions on the env's observations (noise 0): the
    copied actor's deterministic action on each stored observation."""
    cfg, model, env = model_and_env
    copy_actor_from_file(model, bundled_policy_path())
    before = model.replay_buffer.size()
    observations, actions = _collect(model, env, cfg)
    assert model.replay_buffer.size() - before == cfg.demonstrations.steps == len(actions)
    obs = torch.as_tensor(np.array(observations), dtype=torch.float32)
    with torch.no_grad():
        mean, _, _ = model.actor.get_action_dist_params(obs)
        sac_actions = torch.tanh(mean).numpy()
    # Equal but where the file's targets met a joint limit (then the clamped target's action).
    close = np.abs(sac_actions - np.array(actions)) < 1e-4
    assert close.mean() > 0.95, close.mean()
    assert policy_observation(np.array(observations)).shape[1] == contract.OBSERVATION_SIZE


def test_a_file_that_does_not_fit_is_refused(model_and_env, tmp_path):
    _, model, _ = model_and_env
    small = tmp_path / "small.pt"
    save_policy(DeterministicActor((64, 64)), small, {}, {})
    with pytest.raises(ValueError, match="do not fit"):
        copy_actor_from_file(model, small)


def test_a_policy_file_needs_the_policy_controller():
    with pytest.raises(ValueError, match="needs controller: policy"):
        DemonstrationSettings(controller="level", policy_file="x.pt")
    with pytest.raises(ValueError, match="unknown demonstration controller"):
        DemonstrationSettings(controller="bundled")
    assert DemonstrationSettings(controller="policy").policy_file == ""
