"""doggo_hw's test helpers shared between test files."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest


@pytest.fixture(scope="session")
def bridge_tests() -> ModuleType:
    """The bridge tests' helpers (Rig, make_config, states, wait_until, TARGET, ...) of
    ``test_odrive_bridge.py``: pytest runs in importlib mode, so they are loaded by path."""
    path = Path(__file__).with_name("test_odrive_bridge.py")
    spec = importlib.util.spec_from_file_location("_odrive_bridge_tests", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module
