"""``sim_node``'s ``/diagnostics`` status (every ``diagnostics_period_s`` of wall time and at
once on events) and its throttled warning about lockstep timeouts (:class:`SimDiagnostics`)."""

from __future__ import annotations

import math
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.publisher import Publisher

from doggo_policy import ros_util
from doggo_sim.node.summary import RunCounters

#: Seconds between two warnings about lockstep timeouts.
TIMEOUT_LOG_PERIOD_S = 1.0


def _problems(new_timeouts: int, new_bad: int, new_falls: int, last_bad: str) -> list[str]:
    problems = []
    if new_timeouts:
        problems.append(f"{new_timeouts} lockstep timeouts (no /joint_commands in time)")
    if new_bad:
        problems.append(f"{new_bad} bad commands ({last_bad})")
    if new_falls:
        problems.append(f"{new_falls} falls")
    return problems


class SimDiagnostics:
    """Publishes the sim's status; WARN while waiting for the controller and when timeouts,
    bad commands or falls happened since the previous status, else OK."""

    def __init__(self, name: str, publisher: Publisher, logger: RcutilsLogger) -> None:
        self._name = f"{name}: simulation"
        self._pub = publisher
        self._logger = logger
        self._due = 0.0
        self._counts = (0, 0, 0)  #: timeouts, bad commands and falls at the previous status
        self._timeout_log_due = 0.0
        self._timeouts_logged = 0

    def publish(
        self,
        summary: dict[str, Any],
        c: RunCounters,
        tilts_rad: tuple[float, float],
        settings: dict[str, object],
    ) -> None:
        """One status of the run's :func:`~doggo_sim.node.summary.run_summary`, the current
        robot and bench tilts and the node's ``settings`` (name -> value), stamped sim time."""
        counts = (c.lockstep_timeouts, c.bad_commands, c.falls)
        new_timeouts, new_bad, new_falls = (
            n - o for n, o in zip(counts, self._counts, strict=True)
        )
        problems = _problems(new_timeouts, new_bad, new_falls, c.last_bad)
        self._counts = counts
        if not c.started:
            level, message = ros_util.WARN, "waiting for the controller to connect"
        elif problems:
            level, message = ros_util.WARN, "; ".join(problems)
        else:
            level, message = ros_util.OK, f"running ({summary['mode']})"
        values: dict[str, object] = {}
        for k, v in summary.items():
            if isinstance(v, dict):  # the sim_params overlay: one key a value
                values.update({f"{k}.{name}": x for name, x in v.items()})
            else:
                values[k] = f"{v:.4g}" if isinstance(v, float) else v
        values["tilt_robot_deg"] = f"{math.degrees(tilts_rad[0]):.3f}"
        values["tilt_bench_deg"] = f"{math.degrees(tilts_rad[1]):.3f}"
        values.update(settings)
        values["recent_events"] = " | ".join(c.events)
        msg = DiagnosticArray()
        sec, nanosec = divmod(c.sim_ns, 1_000_000_000)
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        msg.status = [ros_util.diagnostic_status(self._name, level, message, values)]
        self._pub.publish(msg)

    def due(self, now: float, period_s: float) -> bool:
        """Whether the periodic status is due at wall time ``now`` (then the next is scheduled)."""
        if now < self._due:
            return False
        self._due = now + period_s
        return True

    def first_timeout(self, now: float, pending_s: float, timeout_s: float) -> None:
        """Warn at once about the run's first lockstep timeout (the observation at ``pending_s``)."""
        self._logger.warning(
            f"lockstep timeout: no /joint_commands stamped {pending_s:.3f} s within "
            f"{timeout_s:g} s wall time; applying the previous command"
        )
        self._timeouts_logged = 1
        self._timeout_log_due = now + TIMEOUT_LOG_PERIOD_S

    def log_timeouts(self, now: float, timeouts: int, timeout_s: float) -> None:
        """Warn about the timeouts since the last warning, at most every second."""
        if timeouts > self._timeouts_logged and now >= self._timeout_log_due:
            self._logger.warning(
                f"lockstep: {timeouts - self._timeouts_logged} period(s) without a matching "
                f"/joint_commands within {timeout_s:g} s; applied the previous command "
                f"({timeouts} timeouts in total)"
            )
            self._timeouts_logged = timeouts
            self._timeout_log_due = now + TIMEOUT_LOG_PERIOD_S
