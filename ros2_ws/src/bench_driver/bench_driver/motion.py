"""Actuator motion law of the bench, mirrored line by line in ``bench_due.ino``.

Each ball-screw axis follows a streamed target with velocity feedforward, a proportional
term capped by the stopping-distance speed ``sqrt(2 a |e|)``, and hard velocity and
acceleration limits (``protocol.LIMITS``).  Pure Python.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from bench_driver import protocol
from bench_driver.profiles import STROKE_LIMIT_M

#: Proportional gain of the position loop [1/s] (firmware ``BENCH_KP_PER_S``).
KP_PER_S = 40.0
#: Targets are extrapolated with the feedforward velocity for at most this long [s].
MAX_EXTRAPOLATION_S = 0.05


@dataclass
class AxisLimits:
    """Velocity / acceleration limits and soft stroke limit of one axis (SI)."""

    v_max: float = protocol.LIMITS["v_max_m_s"]
    a_max: float = protocol.LIMITS["a_max_m_s2"]
    a_estop: float = protocol.LIMITS["a_estop_m_s2"]
    stroke_limit: float = STROKE_LIMIT_M


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


class AxisTracker:
    """Planned position / velocity / acceleration of one axis."""

    def __init__(self, limits: AxisLimits | None = None, position: float = 0.0) -> None:
        self.limits = limits or AxisLimits()
        self.pos = position
        self.vel = 0.0
        self.acc = 0.0

    def track(self, target: float, v_ff: float, dt: float) -> None:
        """Move one step of ``dt`` toward ``target`` (soft-limited) with feedforward ``v_ff``:
        a clamped target drops its feedforward, and the speed toward a soft limit is capped by
        the speed ``a_max`` stops at it (else the feedforward overshoots into SOFT_LIMIT)."""
        lim = self.limits
        if abs(target) > lim.stroke_limit:  # clamped: no feedforward past the limit
            v_ff = 0.0
        target = _clamp(target, -lim.stroke_limit, lim.stroke_limit)
        e = target - self.pos
        v_fb = math.copysign(min(KP_PER_S * abs(e), math.sqrt(2.0 * lim.a_max * abs(e))), e)
        v_des = _clamp(v_ff, -lim.v_max, lim.v_max) + v_fb
        # Toward a soft limit no faster than a_max can stop at it (bench_due.ino limitSpeed).
        v_up = min(lim.v_max, math.sqrt(2.0 * lim.a_max * max(lim.stroke_limit - self.pos, 0.0)))
        v_down = min(lim.v_max, math.sqrt(2.0 * lim.a_max * max(lim.stroke_limit + self.pos, 0.0)))
        self._integrate(_clamp(v_des, -v_down, v_up), lim.a_max, dt)

    def stop(self, dt: float, emergency: bool = False) -> bool:
        """Decelerate toward rest; True once stopped."""
        lim = self.limits
        self._integrate(0.0, lim.a_estop if emergency else lim.a_max, dt)
        return self.vel == 0.0

    def coast(self, dt: float) -> None:
        """Keep the current velocity for ``dt`` (the step ISR at its last rate)."""
        self._integrate(self.vel, 0.0, dt)

    def _integrate(self, v_des: float, a: float, dt: float) -> None:
        dv = _clamp(v_des - self.vel, -a * dt, a * dt)
        v_new = self.vel + dv
        self.acc = dv / dt if dt > 0 else 0.0
        self.pos += 0.5 * (self.vel + v_new) * dt
        self.vel = v_new


class SetpointFollower:
    """Target of one axis from a setpoint stream: latest value + feedforward extrapolation."""

    def __init__(self) -> None:
        self.value: float | None = None
        self.v_ff = 0.0
        self._t_host_us: int | None = None
        self._t_rx = 0.0

    def update(self, value: float, t_host_us: int, t_rx_s: float) -> None:
        """A new setpoint ``value`` stamped ``t_host_us`` (u32, wraps) received at ``t_rx_s``."""
        if self.value is not None and self._t_host_us is not None:
            dt = ((t_host_us - self._t_host_us) & 0xFFFFFFFF) * 1e-6
            self.v_ff = (value - self.value) / dt if 1e-4 < dt < 0.5 else 0.0
        self.value, self._t_host_us, self._t_rx = value, t_host_us, t_rx_s

    def target(self, now_s: float) -> tuple[float, float]:
        """(target position, feedforward velocity) at ``now_s``."""
        if self.value is None:
            return 0.0, 0.0
        age = min(max(now_s - self._t_rx, 0.0), MAX_EXTRAPOLATION_S)
        return self.value + self.v_ff * age, self.v_ff

    def reset(self) -> None:
        """Forget the stream (after STOP or a timeout)."""
        self.__init__()  # type: ignore[misc]  # re-run the field defaults; no subclass exists
