"""Message timing of a bag: rates, late and missing messages, the control period, latency."""

from __future__ import annotations

from typing import Any

import numpy as np

from doggo_policy import contract
from doggo_sim.rig_data.bag_reader import BagData, BagError, Series

#: An interval longer than this many times the topic's median interval is a late message.
LATE_FACTOR = 1.5
#: Default longest tolerated interval of /imu/data and /bench/imu [s]: twice the balance
#: node's stale limit (``contract.STALE_AFTER_PERIODS`` periods; a loaded machine's emulated
#: rig stretches single intervals past the limit itself, which the node answers with a hold).
DEFAULT_MAX_GAP_S = 2 * contract.STALE_AFTER_PERIODS * contract.CONTROL_PERIOD_S
#: Topics whose timing is reported.
TIMED_TOPICS = ("imu", "joint_states", "joint_commands", "bench_imu", "bench_joint_states")


def _stats(values: np.ndarray) -> dict[str, float | None]:
    if len(values) == 0:
        return {"mean": None, "median": None, "p99": None, "max": None}
    return {
        "mean": float(np.mean(values)),
        "median": float(np.median(values)),
        "p99": float(np.percentile(values, 99)),
        "max": float(np.max(values)),
    }


def topic_timing(s: Series, window: tuple[float, float]) -> dict[str, Any]:
    """Rate [Hz], intervals [s], late messages and the longest gap of one topic in ``window``."""
    t = s.t[(s.t >= window[0]) & (s.t <= window[1])]
    dt = np.diff(t)
    if len(dt) == 0:
        return {"messages": int(len(t)), "rate_hz": None, "late": 0, "longest_gap_s": None}
    med = float(np.median(dt))
    late = dt > LATE_FACTOR * med
    return {
        "messages": int(len(t)),
        "rate_hz": float(1.0 / med) if med > 0 else None,
        "interval_s": _stats(dt),
        "late": int(np.count_nonzero(late)),
        #: messages the late intervals would have held at the median rate
        "missing_estimate": int(np.sum(np.round(dt[late] / med) - 1)) if med > 0 else 0,
        "longest_gap_s": float(dt.max()),
        "longest_gap_at_s": float(t[int(np.argmax(dt))]),
    }


def check_gaps(bag: BagData, window: tuple[float, float], max_gap_s: float) -> None:
    """BagError where /imu/data or /bench/imu goes silent longer than ``max_gap_s`` in the window."""
    for key in ("imu", "bench_imu"):
        s = bag.require(key)
        t = s.t[(s.t >= window[0]) & (s.t <= window[1])]
        if len(t) < 2:
            raise BagError(bag.path, f"fewer than 2 {contract.topic(key)} messages in the window")
        dt = np.diff(t)
        i = int(np.argmax(dt))
        if dt[i] > max_gap_s:
            raise BagError(
                bag.path,
                f"gap of {dt[i]:.3f} s in {contract.topic(key)} at {t[i]:.2f} s "
                f"(> --max-gap-s {max_gap_s:g})",
            )


def command_latency(bag: BagData, window: tuple[float, float]) -> np.ndarray:
    """Seconds from each /joint_states to the first /joint_commands received after it [s]."""
    js, cmd = bag.get("joint_states"), bag.get("joint_commands")
    if js is None or cmd is None or len(js) == 0 or len(cmd) == 0:
        return np.zeros(0)
    t = js.t[(js.t >= window[0]) & (js.t <= window[1])]
    idx = np.searchsorted(cmd.t, t, side="left")
    ok = idx < len(cmd.t)
    return cmd.t[idx[ok]] - t[ok]


def control_timing(bag: BagData, window: tuple[float, float]) -> dict[str, Any]:
    """The observed control period (between /joint_commands) and the command latency."""
    cmd = bag.get("joint_commands")
    periods = np.zeros(0)
    if cmd is not None:
        t = cmd.t[(cmd.t >= window[0]) & (cmd.t <= window[1])]
        periods = np.diff(t)
    latency = command_latency(bag, window)
    return {
        "period_s": _stats(periods),
        "nominal_period_s": contract.CONTROL_PERIOD_S,
        "latency_s": _stats(latency),
        "latency_samples": int(len(latency)),
    }


def timing_report(bag: BagData, window: tuple[float, float]) -> dict[str, Any]:
    """Timing of every present topic of :data:`TIMED_TOPICS`, and the control loop's."""
    topics = {
        contract.topic(k): topic_timing(s, window)
        for k in TIMED_TOPICS
        if (s := bag.get(k)) is not None
    }
    return {"topics": topics, "control": control_timing(bag, window)}
