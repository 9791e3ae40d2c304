"""Issue 31 item 7: on a fault the healthy boards go to a damped soft state (closed loop,
velocity control at 0: zero stiffness, positive damping, fw-v0.5.4 controller.cpp), not
limp; the faulted board is IDLE (an axis in error cannot be in closed loop)."""

from __future__ import annotations

import math
import time

import pytest
from odrive import enums

from doggo_hw.odrive_bridge import BoardState

CLOSED = enums.AXIS_STATE_CLOSED_LOOP_CONTROL
IDLE = enums.AXIS_STATE_IDLE
VELOCITY = enums.CONTROL_MODE_VELOCITY_CONTROL


def test_a_fault_mid_run_damps_the_healthy_boards_within_1_s(bridge_tests) -> None:
    _T = bridge_tests
    # idle_after_s 2 s: the damped state must come from the fault, not from a hold timeout
    r = _T.Rig(_T.make_config(idle_after_s=2.0, damped_current_limit_a=8.0))
    r.bridge.start()
    try:
        _T.wait_until(lambda: _T.states(r.bridge) == [BoardState.HOLD] * 4, 3.0, "armed")
        r.command_until(r.all_active, _T.TARGET, "all active")
        r.board(1).inject_error(0, motor_error=enums.MOTOR_ERROR_CURRENT_LIMIT_VIOLATION)
        t_fault = time.monotonic()
        healthy = [0, 2, 3]

        def damped() -> bool:
            st = _T.states(r.bridge)
            return st[1] == BoardState.FAULT and all(st[k] == BoardState.DAMPED for k in healthy)

        while not damped():
            r.bridge.set_targets(_T.TARGET)  # the policy keeps commanding
            assert time.monotonic() - t_fault < 1.0, _T.states(r.bridge)
            time.sleep(0.01)
        assert r.bridge.status()[0].reason == "another board is in FAULT"
        _T.wait_until(lambda: r.axis_states(1) == [IDLE, IDLE], 0.2, "the faulted board idle")
        for k in healthy:
            for a in (0, 1):
                snap = r.board(k).snapshot(a)
                assert snap["current_state"] == CLOSED  # not limp
                assert snap["control_mode"] == VELOCITY and snap["input_vel"] == 0.0
                assert snap["current_lim"] == pytest.approx(8.0)
        _check_the_legs_are_damped(r.board(2))
    finally:
        r.bridge.stop()


def _check_the_legs_are_damped(board) -> None:
    """A push on a damped leg dies out at (vel_gain / J + friction), far faster than an idle
    axis's friction alone, and the leg stays where it was pushed (no stiffness)."""
    plant = board.axes[0].plant
    with board.lock:
        board.step()
        plant.vel = 1.0  # [turn/s] someone pushes the leg
    time.sleep(0.05)
    snap = board.snapshot(0)
    rate_damped = 0.08 / plant.j_turn + plant.friction_per_s  # vel_gain of ODRIVE
    assert abs(snap["vel"]) < 0.1  # exp(-147 x 0.05) = 6e-4 of the push left
    assert math.exp(-plant.friction_per_s * 0.05) > 0.3  # what IDLE would have left
    moved = snap["pos"]
    time.sleep(0.3)
    assert board.snapshot(0)["pos"] == pytest.approx(moved, abs=1e-3)  # no spring back
    assert rate_damped > 100.0
