"""Re-arming ramps (issue 31 item 7): after IDLE, a board goes from the measured pose to the
command over ``rearm_ramp_s`` instead of jumping to it at the current limit."""

from __future__ import annotations

import time

import pytest

from doggo_hw.odrive_bridge import BoardState
from doggo_hw.odrive_config import joint_to_motor_turns

RAMP_S = 0.6
J = 4  #: back_right_alpha: TARGET -0.4 rad, commanded 0 after the re-arm


def test_rearm_ramps_from_the_measured_pose_to_the_command(bridge_tests) -> None:
    _T = bridge_tests
    r = _T.Rig(_T.make_config(rearm_ramp_s=RAMP_S))
    r.bridge.start()
    try:
        _T.wait_until(lambda: _T.states(r.bridge) == [BoardState.HOLD] * 4, 3.0, "armed")
        r.command_until(r.all_active, _T.TARGET, "all active")
        r.command_for(0.2, _T.TARGET)
        _T.wait_until(lambda: _T.states(r.bridge) == [BoardState.DAMPED] * 4, 2.0, "damped")
        ax_cfg = r.config.axes[J]
        board, axis = r.rig.boards[ax_cfg.serial], ax_cfg.axis
        held = joint_to_motor_turns(_T.TARGET[J], ax_cfg)
        goal = joint_to_motor_turns(0.0, ax_cfg)
        samples: list[tuple[float, float]] = []
        t0 = time.monotonic()
        while time.monotonic() - t0 < RAMP_S + 0.6:  # commands 0: the board re-arms
            r.bridge.set_targets([0.0] * 8)
            if _T.states(r.bridge)[J // 2] == BoardState.ACTIVE:
                samples.append((time.monotonic(), board.snapshot(axis)["input_pos"]))
            time.sleep(0.01)
        assert samples, _T.states(r.bridge)
        t_active, first = samples[0]
        # At the start of the ramp the setpoint is still near the held pose, not the command.
        assert abs(first - held) < 0.25 * abs(goal - held), (first, held, goal)
        # Half-way through it is in between; at its end it is the command.
        mid = [p for t, p in samples if abs(t - t_active - RAMP_S / 2) < 0.05]
        assert mid and all(0.2 < (p - held) / (goal - held) < 0.8 for p in mid), mid
        assert samples[-1][1] == pytest.approx(goal, abs=1e-9)
    finally:
        r.bridge.stop()
