"""The rig quick start, repeated (issue 31 item 8): the same figure every time.

The README's dry run, three times in a row, each 8 s of bench motion at 100 deg/s, 90 deg:
``balance`` (``lockstep:=false``), ``tilt_monitor`` (``warmup_s:=2.0``,
``warmup_from:=running``) and ``emulated_rig`` started together, as the quick start's ``&``
lines do, so nothing waits for anything but the rig's own start-up order: the boards hold the
pose of arming until balance's first command (no ``idle no command`` on the way), the bench
moves only after its interlock (boards armed, IMU bias done, ``/balance/running``), and the
monitor measures from the policy's start.  Before that order, two runs of the 30 s quick
start gave 66.1 % and 93.6 %.  Bound: every run's eta_PF within ``SPREAD_PP`` of the others.

A run starved by other work on the machine is not a run of the rig: its physics fell behind
real time (``emulated_rig``'s closing line, below ``MIN_REAL_TIME``), or ``balance`` went to
safe hold more than ``MAX_HOLDS`` times after the policy ran (an input older than 50 ms: on a
loaded 2-core machine each such hold costs 1-10 pp).  Such a run is repeated,
``EXTRA_ATTEMPTS`` times at most; without ``RUNS`` clean runs the test is skipped, naming
the load, and prints every run's figures.
"""

from __future__ import annotations

import json
import re

import pytest

from doggo_policy import policy_file

RUNS = 3
SECONDS = 8.0
#: max - min of the runs' eta_PF [percentage points].  Quiet machine: 93.57 / 93.54 %; at a
#: load average of 12-13 on 2 cores, real-time runs with one hold: 92.54 / 90.75 / 89.27 %
#: and 91.78 / 92.74 / 84.24 % (the control path's own latency grows with the load).  The
#: start-up race it guards against cost 27.5 pp (66.1 against 93.6 %).
SPREAD_PP = 10.0
MAX_HOLDS = 1
MIN_REAL_TIME = 0.97  #: the rig's physics over the run, as a fraction of real time
EXTRA_ATTEMPTS = 5


def _real_time_factor(rig_log: str) -> float:
    m = re.search(r"physics: \d+ ticks in [\d.]+ s \(([\d.]+) x real time\)", rig_log)
    assert m, rig_log[-3000:]
    return float(m.group(1))


def _quick_start(ros, k: int) -> dict:
    """One run of the quick start's three commands; the monitor's summary and the rig's log."""
    summary = ros.log_dir / f"tilt_{k}.json"
    balance = ros.start("doggo_policy", "balance", lockstep=False)
    tilt = ros.start(
        "doggo_policy",
        "tilt_monitor",
        warmup_s=2.0,
        warmup_from="running",
        summary_json=str(summary),
    )
    rig = ros.start(
        "doggo_sim",
        "emulated_rig",
        "--duration-s",
        str(SECONDS),
        "--delta-deg-s",
        "100",
        "--epsilon-deg",
        "90",
    )
    try:
        rc = rig.wait(timeout=SECONDS + 90.0)
        assert rc == 0, rig.tail()
    finally:
        for p in (rig, tilt, balance):
            p.stop()
    s = json.loads(summary.read_text())
    s["rig_log"], s["tilt_log"], s["balance_log"] = rig.log(), tilt.log(), balance.log()
    return s


def _holds_after_start(balance_log: str) -> int:
    """Safe-hold entries of ``balance`` after the policy first ran."""
    start = balance_log.find("policy running")
    assert start >= 0, balance_log[-2000:]
    return balance_log[start:].count("SAFE HOLD:")


def test_quick_start_gives_the_same_figure_each_time(ros) -> None:
    if not policy_file.bundled_policy_path().exists():
        pytest.skip("no bundled policy file")
    runs, slow = [], []
    for k in range(RUNS + EXTRA_ATTEMPTS):
        s = _quick_start(ros, k)
        factor = _real_time_factor(s["rig_log"])
        holds = _holds_after_start(s["balance_log"])
        (runs if factor >= MIN_REAL_TIME and holds <= MAX_HOLDS else slow).append(s)
        print(
            f"run {k}: eta_PF {s['eta_pf_percent']:.2f} %, physics {factor:.3f} x real time, "
            f"{holds} safe holds"
        )
        if len(runs) == RUNS:
            break
    if len(runs) < RUNS:
        pytest.skip(f"{len(slow)} of {len(slow) + len(runs)} runs starved: machine too loaded")
    etas = [s["eta_pf_percent"] for s in runs]
    print("quick start x3, eta_PF %: " + ", ".join(f"{e:.2f}" for e in etas))
    for s in runs:
        assert "bench streaming" in s["rig_log"], s["rig_log"][-3000:]
        assert "-> idle" not in s["rig_log"], s["rig_log"][-3000:]  # never limp on the bench
        assert "warm-up starts" in s["tilt_log"], s["tilt_log"][-2000:]
        assert s["pairs"] > 0.2 * (SECONDS - 2.0) * 100, s["pairs"]
        assert s["mean_tilt_robot_deg"] < s["mean_tilt_bench_deg"], s
    assert max(etas) - min(etas) <= SPREAD_PP, etas
