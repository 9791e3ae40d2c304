"""What a ``sim_node`` run counts (:class:`RunCounters`) and its summary: the dict that
``/diagnostics`` reports and ``summary_json`` holds, the closing log line and the JSON file.

The tilt means are the sim's ground truth (``info['tilt_robot_rad']`` / ``['tilt_bench_rad']``
of every control period), as ``evaluate`` computes them.
"""

from __future__ import annotations

import json
import math
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bench_driver.profiles import ProfileConfig
from doggo_policy.metrics import eta_percent

#: Command latencies kept for the percentiles (the most recent ones).
LATENCY_WINDOW = 5000
#: Events shown on /diagnostics (the most recent ones).
EVENTS_SHOWN = 5


@dataclass
class RunCounters:
    """The run's clock, counters and tilt sums (all episodes)."""

    sim_ns: int = 0  #: sim time of the current observation [ns]
    steps: int = 0  #: control periods stepped
    episode: int = 0
    episode_steps: int = 0
    falls: int = 0
    resets: int = 0
    commands: int = 0
    lockstep_timeouts: int = 0
    late_commands: int = 0
    unmatched_commands: int = 0
    bad_commands: int = 0
    last_bad: str = ""
    overruns: int = 0
    sum_robot: float = 0.0  #: sum of the robot's tilt over the periods [rad]
    sum_bench: float = 0.0  #: sum of the bench's tilt over the periods [rad]
    latencies_ms: deque[float] = field(default_factory=lambda: deque(maxlen=LATENCY_WINDOW))
    events: deque[str] = field(default_factory=lambda: deque(maxlen=EVENTS_SHOWN))
    started: bool = False  #: stepping began (the controller was waited for)
    wall_start: float = 0.0  #: monotonic wall time of the start [s]
    wall_end: float = 0.0  #: monotonic wall time of the end [s]; 0 while running

    def event(self, text: str) -> None:
        """Remember ``text`` at the current sim time for /diagnostics."""
        self.events.append(f"{self.sim_ns * 1e-9:.2f}s {text}")


def _percentiles(values: deque[float]) -> dict[str, float]:
    if not values:
        return {"p50": math.nan, "p99": math.nan, "max": math.nan}
    a = np.fromiter(values, dtype=float)
    return {
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
    }


def run_summary(
    c: RunCounters,
    lockstep: bool,
    profile: ProfileConfig,
    seed: int,
    sim_params: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Counters and figures of the run so far (the summary JSON's schema); ``sim_params``:
    the overlay's file and values (``sim_params.overlay_record``), None without one."""
    wall = (c.wall_end or time.monotonic()) - c.wall_start if c.started else 0.0
    n = max(1, c.steps)
    lat = _percentiles(c.latencies_ms)
    return {
        "mode": "lockstep" if lockstep else "real_time",
        "periods": c.steps,
        "sim_time_s": c.sim_ns * 1e-9,
        "wall_s": wall,
        "periods_per_s": c.steps / wall if wall > 0 else None,
        "episode": c.episode,
        "falls": c.falls,
        "resets": c.resets,
        "commands": c.commands,
        "lockstep_timeouts": c.lockstep_timeouts,
        "late_commands": c.late_commands,
        "unmatched_commands": c.unmatched_commands,
        "bad_commands": c.bad_commands,
        "overruns": c.overruns,
        "cmd_latency_p50_ms": lat["p50"],
        "cmd_latency_p99_ms": lat["p99"],
        "cmd_latency_max_ms": lat["max"],
        "latency_samples": len(c.latencies_ms),
        "mean_tilt_robot_deg": math.degrees(c.sum_robot / n),
        "mean_tilt_bench_deg": math.degrees(c.sum_bench / n),
        "eta_pf_percent": eta_percent(c.sum_bench / n, c.sum_robot / n),
        "disturbance": profile.mode,
        "delta_deg_s": profile.delta_deg_s,
        "epsilon_deg": profile.epsilon_deg,
        "amplitude_m": profile.amplitude_m,
        "noise_m": profile.noise_m,
        "seed": seed,
        "sim_params": sim_params,
    }


def summary_line(s: dict[str, Any]) -> str:
    """The run's closing log line of a :func:`run_summary`."""
    return (
        f"summary: {s['periods']} periods ({s['sim_time_s']:.2f} s sim) in "
        f"{s['wall_s']:.2f} s wall = {s['periods_per_s'] or 0.0:.0f} periods/s; "
        f"timeouts {s['lockstep_timeouts']}, late {s['late_commands']}, bad commands "
        f"{s['bad_commands']}, falls {s['falls']}, resets {s['resets']}; mean tilt robot "
        f"{s['mean_tilt_robot_deg']:.3f} deg, bench {s['mean_tilt_bench_deg']:.3f} deg; "
        f"command latency p50 {s['cmd_latency_p50_ms']:.2f} ms, "
        f"p99 {s['cmd_latency_p99_ms']:.2f} ms"
    )


def write_summary_json(path: str | Path, s: dict[str, Any]) -> None:
    """Write a :func:`run_summary` to ``path`` (its folder created)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(s, indent=1) + "\n")
