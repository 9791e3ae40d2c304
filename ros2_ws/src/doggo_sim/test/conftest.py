"""Fixtures shared by doggo_sim's tests."""

from __future__ import annotations

import pytest
import torch

from doggo_policy.policy_file import DeterministicActor, save_policy
from doggo_sim.experiments import posture_q as ref19


@pytest.fixture(scope="session")
def report_files(tmp_path_factory) -> tuple[str, str]:
    """A seeded random EG policy file and a small REF19 model (no bundled files needed)."""
    d = tmp_path_factory.mktemp("report_files")
    torch.manual_seed(0)
    policy = d / "policy.pt"
    save_policy(DeterministicActor(hidden=(16, 16)), policy, {"test": True})
    model = d / "ref19.npz"
    ref19.train(ref19.Ref19Config(episodes=1, episode_seconds=1.0, mlp_epochs=300)).save(model)
    return str(policy), str(model)
