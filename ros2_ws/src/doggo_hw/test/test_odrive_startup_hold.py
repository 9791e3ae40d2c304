"""Start-up order (issue 31 item 8): armed boards hold their pose until the first command."""

from __future__ import annotations

import importlib.util
import sys
import time
from pathlib import Path

import pytest

from doggo_hw.odrive_bridge import BoardState


def _bridge_tests():
    """The bridge tests' helpers (Rig, make_config, ...): pytest runs in importlib mode."""
    path = Path(__file__).with_name("test_odrive_bridge.py")
    spec = importlib.util.spec_from_file_location("_odrive_bridge_tests", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


_T = _bridge_tests()
CLOSED, TARGET, Rig, make_config = _T.CLOSED, _T.TARGET, _T.Rig, _T.make_config
states, wait_until = _T.states, _T.wait_until


def test_boards_hold_the_pose_of_arming_until_the_first_command() -> None:
    """No idle-on-no-command before the policy ever ran: 4 x idle_after_s without a command
    leaves every board armed (HOLD, closed loop); the first command makes them ACTIVE."""
    cfg = make_config()
    r = Rig(cfg)
    r.bridge.start()
    try:
        wait_until(lambda: all(s == BoardState.HOLD for s in states(r.bridge)), 3.0, "armed")
        held = [r.board(k).snapshot(a)["input_pos"] for k in range(4) for a in (0, 1)]
        time.sleep(cfg.command_timeout_s + 4 * cfg.idle_after_s)
        assert states(r.bridge) == [BoardState.HOLD] * 4
        assert all("first command" in s.reason for s in r.bridge.status())
        assert all(r.axis_states(k) == [CLOSED, CLOSED] for k in range(4))
        now = [r.board(k).snapshot(a)["input_pos"] for k in range(4) for a in (0, 1)]
        assert now == pytest.approx(held)
        r.command_until(r.all_active, TARGET, "all active")
        # After the first command the old rule stands: a lost command stream idles the boards.
        wait_until(lambda: all(s == BoardState.IDLE for s in states(r.bridge)), 2.0, "idle")
    finally:
        r.bridge.stop()
