"""Where a policy file came from: the record written into its metadata by the trainer."""

from __future__ import annotations

import hashlib
import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

#: Distributions whose versions decide what a training run computes.
TRAINING_PACKAGES = ("torch", "stable-baselines3", "gymnasium", "pybullet", "numpy")


def git_commit(where: Path | None = None) -> dict[str, Any] | None:
    """The commit of the checkout holding ``where`` (a file or a directory; this package by
    default) and whether its tracked files had changes; None outside a git checkout."""
    path = (where or Path(__file__)).resolve()
    cwd = str(path if path.is_dir() else path.parent)
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=cwd,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return {"commit": head, "dirty": bool(dirty)}


def versions(names: tuple[str, ...] = TRAINING_PACKAGES) -> dict[str, str | None]:
    """Installed versions of the given distributions (None where one is missing)."""
    out: dict[str, str | None] = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def file_sha256(path: Path) -> str:
    """SHA-256 of a file's bytes (hex)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def environment(lock: Path) -> dict[str, Any]:
    """The interpreter, the training packages' versions and ``lock``'s (``requirements.lock``)
    SHA-256: what a rerun needs to install the same libraries."""
    return {
        "python": platform.python_version(),
        "versions": versions(),
        "requirements_lock_sha256": file_sha256(lock),
    }


def training_provenance(step: int, selection_score: float | None) -> dict[str, Any]:
    """The trainer's record for a file exported at ``step`` with its selection score
    (eta_PF in percent: the worst case over the selection conditions)."""
    from doggo_sim.physics.world import SimConfig

    return {
        "training_step": int(step),
        "selection_score_eta_pf": None if selection_score is None else float(selection_score),
        "git": git_commit(),
        "versions": versions(),
        "sim_digest": SimConfig().digest(),
        "trained_by": "doggo_sim.learning.train (Stable-Baselines3 SAC)",
    }
