"""Start-up order (issue 31 item 8): armed boards hold their pose until the first command."""

from __future__ import annotations

import time

import pytest

from doggo_hw.odrive_bridge import BoardState


def test_boards_hold_the_pose_of_arming_until_the_first_command(bridge_tests) -> None:
    """No idle-on-no-command before the policy ever ran: 4 x idle_after_s without a command
    leaves every board armed (HOLD, closed loop); the first command makes them ACTIVE."""
    _T = bridge_tests
    CLOSED, TARGET, Rig, make_config = _T.CLOSED, _T.TARGET, _T.Rig, _T.make_config
    states, wait_until = _T.states, _T.wait_until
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
        # After the first command the old rule stands: a lost command stream ends in the
        # safe state (damped by default).
        wait_until(lambda: all(s == BoardState.DAMPED for s in states(r.bridge)), 2.0, "damped")
    finally:
        r.bridge.stop()
