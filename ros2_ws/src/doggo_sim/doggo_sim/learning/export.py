"""What a training run writes: the deployable actor of an SB3 model, policy files, checkpoints."""

from __future__ import annotations

import json
from pathlib import Path

import torch
from stable_baselines3 import SAC

from doggo_policy.policy_file import DeterministicActor, save_policy
from doggo_sim.learning.provenance import training_provenance
from doggo_sim.learning.sac_model import mean_layer
from doggo_sim.learning.train_config import TrainConfig


def actor_from_sac(model: SAC) -> DeterministicActor:
    """Copy SB3's actor mean path (latent_pi -> mu) into a DeterministicActor."""
    widths = [m.out_features for m in model.actor.latent_pi if isinstance(m, torch.nn.Linear)]
    mu, clip = mean_layer(model)
    actor = DeterministicActor(tuple(widths), normalize=True, mean_clip=clip)
    src = [m for m in model.actor.latent_pi if isinstance(m, torch.nn.Linear)]
    dst = [m for m in actor.latent if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():
        for s, d in zip(src, dst, strict=True):
            d.weight.copy_(s.weight)
            d.bias.copy_(s.bias)
        actor.mu.weight.copy_(mu.weight)
        actor.mu.bias.copy_(mu.bias)
    return actor.eval()


def export_policy(
    actor: DeterministicActor, path: Path, cfg: TrainConfig, step: int, score: float | None
) -> None:
    """A policy file with the run's config and provenance (training step, selection score)."""
    save_policy(actor, path, cfg.as_dict(), training_provenance(step, score))


def save_checkpoint(model: SAC, run_dir: Path) -> Path:
    """Write model + replay buffer (``checkpoints/``) so that ``--resume`` continues the run."""
    ck = run_dir / "checkpoints"
    ck.mkdir(parents=True, exist_ok=True)
    model.save(ck / "latest_model.zip")
    model.save_replay_buffer(ck / "latest_buffer.pkl")
    (ck / "latest.json").write_text(json.dumps({"steps": int(model.num_timesteps)}))
    return ck / "latest_model.zip"
