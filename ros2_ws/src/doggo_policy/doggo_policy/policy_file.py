"""TorchScript policy files: the deterministic SAC actor plus the contract it was trained for.

A policy file is one ``torch.jit`` archive.  Its ``forward`` maps a batch of contract
observations ``[N, 28]`` to absolute joint position targets ``[N, 8]`` in rad (contract order):
``nominal + phi * tanh(mu(obs))``.  The archive carries ``extra/metadata.json`` with the
contract (:func:`doggo_policy.contract.metadata`), the training config and its hash.
:func:`load_policy` refuses any file whose contract differs from the running one.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch
from torch import nn

from doggo_policy import contract

if TYPE_CHECKING:
    import numpy as np

METADATA_NAME = "metadata.json"
FILE_FORMAT = "doggo-policy/1"


class PolicyFileError(RuntimeError):
    """A policy file is missing, corrupt, foreign or made for another contract."""


def observation_normalization() -> tuple[list[float], list[float]]:
    """Fixed (offset, scale) of the policy's input: ``x = (obs - offset) / scale``.

    Joint positions around the stand pose over phi, velocities over 4 rad/s, torques over
    1 N·m, quaternion x, y, z over 0.1 and w - 1 over 0.01, so every input is O(1).
    """
    n = contract.NUM_JOINTS
    offset = list(contract.NOMINAL_POSITIONS) + [0.0] * n + [0.0] * n + [0.0, 0.0, 0.0, 1.0]
    scale = list(contract.ACTION_SCALE_RAD) + [4.0] * n + [1.0] * n + [0.1, 0.1, 0.1, 0.01]
    return offset, scale


class DeterministicActor(nn.Module):
    """SAC actor mean path: normalise -> MLP -> tanh -> phi scaling + nominal offset (Eq. 3)."""

    # Buffers made by register_buffer (nn.Module's __getattr__ would type them Tensor | Module);
    # for the type checker only: TorchScript cannot resolve these class annotations.
    if TYPE_CHECKING:
        obs_offset: torch.Tensor
        obs_scale: torch.Tensor
        nominal: torch.Tensor
        scale: torch.Tensor
        lower: torch.Tensor
        upper: torch.Tensor

    def __init__(
        self, hidden: tuple[int, ...] = (256, 256), normalize: bool = True, mean_clip: float = 0.0
    ) -> None:
        super().__init__()
        self.mean_clip = float(mean_clip)  #: clip of the Gaussian mean before tanh (0 = none)
        offset, scale = observation_normalization()
        if not normalize:
            offset, scale = [0.0] * len(offset), [1.0] * len(scale)
        self.register_buffer("obs_offset", torch.tensor(offset, dtype=torch.float32))
        self.register_buffer("obs_scale", torch.tensor(scale, dtype=torch.float32))
        layers: list[nn.Module] = []
        last = contract.OBSERVATION_SIZE
        for width in hidden:
            layers += [nn.Linear(last, width), nn.ReLU()]
            last = width
        self.latent = nn.Sequential(*layers)
        self.mu = nn.Linear(last, contract.ACTION_SIZE)
        self.register_buffer(
            "nominal", torch.tensor(contract.NOMINAL_POSITIONS, dtype=torch.float32)
        )
        self.register_buffer("scale", torch.tensor(contract.ACTION_SCALE_RAD, dtype=torch.float32))
        self.register_buffer("lower", torch.tensor(contract.JOINT_LOWER_RAD, dtype=torch.float32))
        self.register_buffer("upper", torch.tensor(contract.JOINT_UPPER_RAD, dtype=torch.float32))

    def gaussian_mean(self, obs: torch.Tensor) -> torch.Tensor:
        """The Gaussian head's mean, before the clip and the tanh."""
        return self.mu(self.latent((obs - self.obs_offset) / self.obs_scale))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        mean = self.gaussian_mean(obs)
        if self.mean_clip > 0.0:
            mean = torch.clamp(mean, -self.mean_clip, self.mean_clip)
        action = torch.tanh(mean)
        return torch.clamp(self.nominal + self.scale * action, self.lower, self.upper)


def config_hash(config: dict[str, Any]) -> str:
    """SHA-256 of a config's canonical JSON."""
    blob = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def save_policy(
    actor: nn.Module,
    path: str | os.PathLike[str],
    training_config: dict[str, Any] | None = None,
    provenance: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Script ``actor`` and write it with its metadata to ``path``; returns the metadata.

    ``provenance``: where the file came from (training step, selection score, git commit,
    library versions), stored as the metadata's ``"provenance"``.
    """
    training_config = dict(training_config or {})
    meta: dict[str, Any] = {
        "format": FILE_FORMAT,
        **contract.metadata(),
        "training_config": training_config,
        "training_config_sha256": config_hash(training_config),
        "parameters": int(sum(p.numel() for p in actor.parameters())),
    }
    if provenance is not None:
        meta["provenance"] = dict(provenance)
    _write_scripted(torch.jit.script(actor.eval()), Path(path), meta)
    return meta


def _write_scripted(scripted: torch.jit.ScriptModule, path: Path, meta: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.jit.save(scripted, str(tmp), _extra_files={METADATA_NAME: json.dumps(meta, indent=1)})
    os.replace(tmp, path)


def copy_with_provenance(
    src: str | os.PathLike[str], dst: str | os.PathLike[str], provenance: dict[str, Any]
) -> dict[str, Any]:
    """Copy a valid policy file to ``dst`` with ``provenance`` added to its metadata."""
    loaded = load_policy(src)
    meta = {
        **loaded.metadata,
        "provenance": {**loaded.metadata.get("provenance", {}), **provenance},
    }
    _write_scripted(loaded.module, Path(dst), meta)
    return meta


@dataclass
class LoadedPolicy:
    """A validated policy file ready for inference."""

    module: torch.jit.ScriptModule
    metadata: dict[str, Any]
    path: Path

    def __call__(self, obs: Sequence[float] | np.ndarray) -> list[float]:
        """One observation (28 numbers) -> 8 joint targets [rad]."""
        with torch.inference_mode():
            out = self.module(torch.as_tensor(obs, dtype=torch.float32).reshape(1, -1))
        return out.reshape(-1).tolist()


def read_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read the metadata of a policy file without validating it against the contract."""
    path = Path(path)
    if not path.is_file():
        raise PolicyFileError(f"policy file {path} does not exist")
    extra = {METADATA_NAME: ""}
    try:
        torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
    except Exception as exc:  # torch raises RuntimeError / ValueError variants
        raise PolicyFileError(f"{path} is not a readable TorchScript archive: {exc}") from exc
    if not extra[METADATA_NAME]:
        raise PolicyFileError(f"{path} has no {METADATA_NAME}: not a Doggo policy file")
    try:
        meta = json.loads(extra[METADATA_NAME])
    except json.JSONDecodeError as exc:
        raise PolicyFileError(f"{path}: metadata is not valid JSON: {exc}") from exc
    if not isinstance(meta, dict) or meta.get("format") != FILE_FORMAT:
        raise PolicyFileError(f"{path}: metadata format is not {FILE_FORMAT!r}")
    return meta


def load_policy(path: str | os.PathLike[str]) -> LoadedPolicy:
    """Load and validate a policy file; raises :class:`PolicyFileError` with the reason."""
    path = Path(path)
    meta = read_metadata(path)
    expected = contract.metadata()
    mismatched = [k for k, v in expected.items() if meta.get(k) != v]
    if mismatched:
        details = "; ".join(
            f"{k}: file {meta.get(k)!r} != contract {expected[k]!r}" for k in mismatched
        )
        raise PolicyFileError(f"{path} was made for another robot contract ({details})")
    module = torch.jit.load(str(path), map_location="cpu")
    module.eval()
    probe = torch.zeros(1, contract.OBSERVATION_SIZE)
    probe[0, contract.OBS_QUATERNION.stop - 1] = 1.0
    probe[0, contract.OBS_POSITION] = torch.tensor(contract.NOMINAL_POSITIONS)
    try:
        with torch.inference_mode():
            out = module(probe)
    except Exception as exc:
        raise PolicyFileError(f"{path}: the module fails on a contract observation: {exc}") from exc
    if tuple(out.shape) != (1, contract.ACTION_SIZE):
        raise PolicyFileError(
            f"{path}: output shape {tuple(out.shape)} != (1, {contract.ACTION_SIZE})"
        )
    if not all(math.isfinite(v) for v in out.reshape(-1).tolist()):
        raise PolicyFileError(f"{path}: non-finite output on a contract observation")
    return LoadedPolicy(module=module, metadata=meta, path=path)


def bundled_policy_path() -> Path:
    """Path of the policy shipped with this package (install space or source tree)."""
    here = Path(__file__).resolve().parent
    candidates = [here.parent / "policies" / "doggo_balance.pt"]
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.insert(
            0, Path(get_package_share_directory("doggo_policy")) / "policies" / "doggo_balance.pt"
        )
    except Exception:  # ament index unavailable or package not installed
        pass
    for c in candidates:
        if c.is_file():
            return c
    return candidates[-1]
