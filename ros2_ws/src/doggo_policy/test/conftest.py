"""Fixtures of the doggo_policy tests: exported policy files.

Node processes and the test's own rclpy node: the root ``conftest.py`` (``ros``).
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from doggo_policy import policy_file


@pytest.fixture
def random_policy(tmp_path: Path) -> tuple[Path, policy_file.DeterministicActor]:
    """A DeterministicActor with random weights exported to tmp_path, and the actor itself."""
    torch.manual_seed(1234)
    actor = policy_file.DeterministicActor(hidden=(64, 64))
    with torch.no_grad():
        for p in actor.parameters():
            p.normal_(0.0, 0.3)
    path = tmp_path / "random_policy.pt"
    policy_file.save_policy(actor, path, {"test": "random weights"})
    return path, actor
