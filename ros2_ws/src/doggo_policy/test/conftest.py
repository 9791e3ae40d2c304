"""Fixtures of the doggo_policy tests: exported policy files.

Node processes and the test's own rclpy node: the root ``conftest.py`` (``ros``).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from doggo_policy import policy_file


@pytest.fixture
def random_policy(make_random_policy) -> tuple[Path, policy_file.DeterministicActor]:
    """A DeterministicActor with random weights exported to tmp_path, and the actor itself."""
    return make_random_policy(1234, 0.3, "random_policy.pt", "random weights")
