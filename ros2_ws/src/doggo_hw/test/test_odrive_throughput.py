"""Issue 31 item 10: a bridge cycle costs one USB round trip per fibre access; the cycle
reads no more than it needs, reports its rate, and odrive_node warns when it is below the
policy's rate (contract.CONTROL_RATE_HZ).  The figures do not depend on the emulator's
stated 1 ms per access: each test sets its own."""

from __future__ import annotations

import time

import pytest

from doggo_hw.odrive_bridge import BoardState
from doggo_hw.odrive_node import board_diagnostic
from doggo_policy import contract
from doggo_policy.ros_util import OK, WARN


def test_a_cycle_costs_at_most_ten_round_trips_per_board(bridge_tests) -> None:
    """4 reads per axis every cycle; the watchdog fed every quarter of its timeout and
    input_pos written only when it changed (before: 6 accesses per axis, 12 per board)."""
    _T = bridge_tests
    r = _T.Rig(_T.make_config(error_check_period_s=10.0))  # no error scan in the window
    r.bridge.start()
    try:
        _T.wait_until(lambda: _T.states(r.bridge) == [BoardState.HOLD] * 4, 3.0, "armed")
        r.command_until(r.all_active, _T.TARGET, "all active")
        board, worker = r.board(0), r.bridge.workers[0]
        a0, c0 = board.accesses, worker.cycles
        r.command_for(0.5, _T.TARGET)  # commands at 100 Hz, the bridge cycles at 200 Hz
        per_cycle = (board.accesses - a0) / (worker.cycles - c0)
        assert 8.0 <= per_cycle <= 10.0, per_cycle
        reported = r.bridge.status()[0].accesses_per_cycle
        assert reported == pytest.approx(per_cycle, abs=1.0)
    finally:
        r.bridge.stop()


def test_a_slow_usb_access_makes_the_diagnostics_warn_with_the_cycle_rate(bridge_tests) -> None:
    _T = bridge_tests
    access_s = 0.003  # 3 ms per round trip: about 35 Hz at 8-10 accesses a cycle
    r = _T.Rig(_T.make_config(cycle_rate_hz=0.0), latency_s=access_s)
    r.bridge.start()
    try:
        _T.wait_until(lambda: _T.states(r.bridge) == [BoardState.HOLD] * 4, 5.0, "armed")
        r.command_for(1.0, _T.TARGET)
        st = r.bridge.status()[0]
        assert 0 < st.cycle_rate_hz < contract.CONTROL_RATE_HZ
        assert st.io_time_ms == pytest.approx(1000 * access_s * st.accesses_per_cycle, rel=0.5)
        diag = board_diagnostic(st, ["front_left"])
        values = {kv.key: kv.value for kv in diag.values}
        assert diag.level == bytes([WARN]), diag.message
        assert f"cycle rate {st.cycle_rate_hz:.0f} Hz below the policy's 100 Hz" in diag.message
        assert values["cycle_rate_hz"] == f"{st.cycle_rate_hz:.1f}"
        assert values["needed_rate_hz"] == "100.0"
    finally:
        r.bridge.stop()


def test_a_fast_link_is_ok(bridge_tests) -> None:
    _T = bridge_tests
    r = _T.Rig(_T.make_config())
    r.bridge.start()
    try:
        _T.wait_until(lambda: _T.states(r.bridge) == [BoardState.HOLD] * 4, 3.0, "armed")
        r.command_until(r.all_active, _T.TARGET, "all active")
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            r.bridge.set_targets(_T.TARGET)
            time.sleep(0.01)
        st = r.bridge.status()[0]
        assert st.state == BoardState.ACTIVE and st.cycle_rate_hz > contract.CONTROL_RATE_HZ
        assert board_diagnostic(st, ["front_left"]).level == bytes([OK])
    finally:
        r.bridge.stop()
