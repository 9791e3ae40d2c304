"""policy_file: export / reload fidelity and clear errors for bad files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from torch import nn

from doggo_policy import contract, policy_file
from doggo_policy.policy_file import PolicyFileError, load_policy, save_policy


def _realistic_observations(n: int) -> torch.Tensor:
    """Random observations in the ranges the robot produces (quaternions are unit, small tilt)."""
    obs = torch.empty(n, contract.OBSERVATION_SIZE)
    obs[:, contract.OBS_POSITION] = torch.tensor(contract.NOMINAL_POSITIONS) + 0.5 * torch.randn(
        n, contract.NUM_JOINTS
    )
    obs[:, contract.OBS_VELOCITY] = 4.0 * torch.randn(n, contract.NUM_JOINTS)
    obs[:, contract.OBS_EFFORT] = torch.randn(n, contract.NUM_JOINTS)
    q = torch.cat([0.1 * torch.randn(n, 3), torch.ones(n, 1)], dim=1)
    obs[:, contract.OBS_QUATERNION] = q / q.norm(dim=1, keepdim=True)
    return obs


def test_roundtrip_matches_eager_actor(random_policy) -> None:
    path, actor = random_policy
    loaded = load_policy(path)
    torch.manual_seed(0)
    obs = _realistic_observations(1000)
    with torch.no_grad():
        ref = actor(obs)
        batch = loaded.module(obs)
    assert float((batch - ref).abs().max()) < 1e-5
    singles = torch.tensor([loaded(o.tolist()) for o in obs])
    assert float((singles - ref).abs().max()) < 1e-5
    assert float((ref - torch.tensor(contract.NOMINAL_POSITIONS)).abs().max()) > 1e-2  # not trivial
    assert loaded.metadata["joint_names"] == list(contract.JOINT_NAMES)
    assert loaded.metadata["training_config"] == {"test": "random weights"}


def test_corrupt_file(tmp_path: Path) -> None:
    path = tmp_path / "corrupt.pt"
    path.write_bytes(bytes(range(256)) * 40)
    with pytest.raises(PolicyFileError, match="not a readable TorchScript archive"):
        load_policy(path)


def test_truncated_file(random_policy, tmp_path: Path) -> None:
    good, _ = random_policy
    data = good.read_bytes()
    path = tmp_path / "truncated.pt"
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(PolicyFileError, match=r"truncated\.pt is not a readable TorchScript"):
        load_policy(path)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(PolicyFileError, match="does not exist"):
        load_policy(tmp_path / "nope.pt")


def test_foreign_torchscript_without_metadata(tmp_path: Path) -> None:
    path = tmp_path / "foreign.pt"
    torch.jit.save(torch.jit.script(nn.Linear(28, 8)), str(path))
    with pytest.raises(PolicyFileError, match=r"has no metadata\.json: not a Doggo policy file"):
        load_policy(path)


def test_other_joint_order_is_refused(random_policy, tmp_path: Path) -> None:
    good, actor = random_policy
    meta = policy_file.read_metadata(good)
    meta["joint_names"] = list(reversed(contract.JOINT_NAMES))
    path = tmp_path / "reordered.pt"
    torch.jit.save(
        torch.jit.script(actor.eval()),
        str(path),
        _extra_files={policy_file.METADATA_NAME: json.dumps(meta)},
    )
    with pytest.raises(PolicyFileError, match="made for another robot contract") as info:
        load_policy(path)
    assert "joint_names" in str(info.value)
    assert "observation_names" not in str(info.value)  # names only what differs


def test_save_is_atomic_and_metadata_complete(random_policy) -> None:
    path, actor = random_policy
    assert not path.with_name(path.name + ".tmp").exists()
    meta = policy_file.read_metadata(path)
    assert meta["format"] == policy_file.FILE_FORMAT
    assert meta["parameters"] == sum(p.numel() for p in actor.parameters())
    assert meta["training_config_sha256"] == policy_file.config_hash({"test": "random weights"})
    save_policy(actor, path.with_name("again.pt"), {"test": "random weights"})
