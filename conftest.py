"""Fixtures shared by every test in the repository (top-level tests/ and package test/ dirs)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent
INSTALL = REPO_ROOT / "ros2_ws" / "install"


@pytest.fixture
def ros_domain(monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """A ROS_DOMAIN_ID of this test's own (exported to child processes too)."""
    from domain_coordinator import domain_id

    with domain_id() as did:
        monkeypatch.setenv("ROS_DOMAIN_ID", str(did))
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        yield int(did)


def install_executable(package: str, executable: str) -> Path:
    """Path of ``install/PKG/lib/PKG/EXE`` (what ``ros2 run PKG EXE`` starts)."""
    path = INSTALL / package / "lib" / package / executable
    if not path.exists():
        pytest.fail(f"{path} missing: run scripts/setup.sh to build the workspace")
    return path


@pytest.fixture
def repo_root() -> Path:
    return REPO_ROOT


def child_env() -> dict[str, str]:
    """Environment for child processes started from the install space."""
    env = dict(os.environ)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env
