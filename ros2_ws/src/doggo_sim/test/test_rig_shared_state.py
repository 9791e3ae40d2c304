"""SharedRigState: snapshots, joint targets and flags cross a real process boundary intact."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import threading

from doggo_policy import contract
from doggo_sim.emulation.shared_state import SharedRigState, Snapshot


def _snap(k: int) -> Snapshot:
    f = float(k)
    return Snapshot(
        step=k,
        sim_time_s=0.01 * f,
        wall_time_s=100.0 + f,
        q=tuple(f + i for i in range(8)),
        dq=tuple(-f - i for i in range(8)),
        tau=tuple(0.1 * f * i for i in range(8)),
        trunk_quat=(f, f, f, f),
        trunk_omega_body=(f, 2 * f, 3 * f),
        trunk_accel_world=(f, f, f),
        strokes=(f, f, f),
        stroke_rates=(f, f, f),
        platform_specific_force=(f, f, f),
        platform_gyro=(f, f, f),
    )


def test_snapshot_targets_and_flags_round_trip():
    state = SharedRigState.create()
    try:
        assert not state.has_snapshot()
        assert state.joint_targets() == list(contract.NOMINAL_POSITIONS)
        state.publish(_snap(7))
        assert state.has_snapshot()
        assert state.snapshot() == _snap(7)
        state.publish(_snap(8))
        assert state.snapshot() == _snap(8)  # the cache follows the sequence counter
        state.set_joint_target(3, 0.25)
        assert state.joint_targets()[3] == 0.25
        state.set_flag("bench_start")
        assert state.flag("bench_start") == 1.0 and state.flag("stop") == 0.0
        q, omega, acc = state.imu_motion(0.0)
        assert q == (8.0,) * 4 and omega == (8.0, 16.0, 24.0)
    finally:
        state.close()


def test_other_process_reads_consistent_snapshots_and_writes_targets():
    """A reader process checks every snapshot it sees is one tick's (no torn reads) while
    this process publishes as fast as it can; it writes a joint target and raises a flag."""
    state = SharedRigState.create()
    state.publish(_snap(0))
    code = textwrap.dedent(
        f"""
        import sys
        from doggo_sim.emulation.shared_state import SharedRigState
        s = SharedRigState({state.name!r})
        seen = set()
        while len(seen) < 200:
            snap = s.snapshot()
            k = snap.step
            assert snap.q == tuple(float(k + i) for i in range(8)), snap
            assert snap.platform_gyro == (float(k),) * 3, snap
            seen.add(k)
        s.set_joint_target(5, -0.5)
        s.set_flag("imu_running")
        s.close()
        """
    )
    stop = threading.Event()

    def writer() -> None:
        k = 1
        while not stop.is_set():
            state.publish(_snap(k))
            k += 1

    t = threading.Thread(target=writer, daemon=True)
    t.start()
    try:
        proc = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=60
        )
    finally:
        stop.set()
        t.join()
    try:
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert state.joint_targets()[5] == -0.5
        assert state.flag("imu_running") == 1.0
    finally:
        state.close()
