"""Disturbance profiles of the 3-DoF bench, shared by the simulator and the real bench driver.

Pure Python.  The bench has three vertical actuators under a platform, attached through
spherical hinges at points on a circle of radius ``hinge_radius_m`` around the platform centre.
A profile gives the three actuator strokes (metres above their mid position) as a function of
time; :func:`platform_pose` turns three strokes into the platform's z / roll / pitch (the plane
through the three hinge points), and :func:`strokes_for_pose` is its inverse.

Modes (paper Section 2.2):

* ``sine``: actuator velocities are sines, positions cosines, at phase rate ``delta_deg_s``,
  actuator k lagging by ``k * epsilon_deg``: ``s_k(t) = A cos(delta t - k eps)``.
* ``ramp``: the platform tilts about a fixed horizontal axis at ``ramp_rate_deg_s`` until
  ``ramp_limit_deg`` (boundary tests, Figs. 11-12).
* ``random``: smooth random roll and pitch, each a sum of sines with seeded random frequencies
  and phases, scaled to ``random_tilt_deg`` RMS tilt (Table 5).
* ``off``: the platform stays level.

Seeded Gaussian stroke noise (``noise_m``) is added on top when non-zero.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

from bench_driver import protocol

MODES = ("sine", "ramp", "random", "off")

#: Stroke amplitude [m] calibrated so the platform's mean tilt at delta = 100 deg/s,
#: epsilon = 90 deg is the paper's 5.25 deg (Table 1) for the default hinge radius.
#: ``bench/calibrate_bench.py`` recomputes it.
DEFAULT_AMPLITUDE_M = 0.024785
DEFAULT_HINGE_RADIUS_M = 0.25


def stroke_limit_from_travel(
    travel: Mapping[str, float] = protocol.TRAVEL, limits: Mapping[str, float] = protocol.LIMITS
) -> float:
    """Soft stroke limit [m] each side of mid travel that the rig's limit switches allow.

    From the nearer switch less its clearance, the soft-limit fault margin and the emergency
    stopping distance ``v_max^2 / (2 a_estop)`` (a fault at limit + margin stops before the
    clearance), floored to whole millimetres.
    """
    stop = limits["v_max_m_s"] ** 2 / (2.0 * limits["a_estop_m_s2"])
    room = min(travel["lower_switch_m"], travel["upper_switch_m"])
    room -= travel["switch_clearance_m"] + travel["soft_limit_margin_m"] + stop
    if room <= 0.0:
        raise ValueError(f"the switches leave no stroke: {dict(travel)}")
    return math.floor(room * 1000.0 + 1e-9) / 1000.0


#: Soft stroke limit of the bench [m] (each side of mid position), from the switch positions of
#: ``protocol_spec.json`` ``travel``: the firmware (``BENCH_STROKE_LIMIT_M``), the emulator, the
#: node and the simulator's profiles all clamp to it.
STROKE_LIMIT_M = stroke_limit_from_travel()


@dataclass(frozen=True)
class BenchGeometry:
    """Where the three hinges sit on the platform (angles from the platform's +x axis)."""

    hinge_radius_m: float = DEFAULT_HINGE_RADIUS_M
    hinge_angles_deg: tuple[float, float, float] = (0.0, 120.0, 240.0)

    def hinge_xy(self) -> list[tuple[float, float]]:
        """Hinge points (x, y) in the platform frame [m]."""
        r = self.hinge_radius_m
        return [
            (r * math.cos(math.radians(a)), r * math.sin(math.radians(a)))
            for a in self.hinge_angles_deg
        ]


@dataclass(frozen=True)
class ProfileConfig:
    """Settings of one disturbance profile; validated by :func:`make_profile`."""

    mode: str = "sine"
    delta_deg_s: float = 100.0
    epsilon_deg: float = 90.0
    amplitude_m: float = DEFAULT_AMPLITUDE_M
    ramp_rate_deg_s: float = 1.0
    ramp_limit_deg: float = 15.0  #: reachable about every axis (see :func:`max_ramp_tilt_deg`)
    ramp_axis_deg: float = 0.0  #: 0 = tilt about x (roll), 90 = about y (pitch)
    random_tilt_deg: float = 5.0
    noise_m: float = 0.0
    seed: int = 0
    geometry: BenchGeometry = field(default_factory=BenchGeometry)
    #: Soft stroke limit [m] the strokes are clamped to: the rig's by default; the simulator's
    #: bench (``doggo_sim.physics.robot_model.BenchParams``) has its own, for the paper's ramp tests.
    stroke_limit_m: float = STROKE_LIMIT_M

    def with_updates(self, **changes: object) -> ProfileConfig:
        """A copy with some fields changed (validated)."""
        new = replace(self, **changes)  # type: ignore[arg-type]  # replace() checks the field names
        validate(new)
        return new


def validate(cfg: ProfileConfig) -> None:
    """Raise ValueError with a clear message if a setting is impossible."""
    if cfg.mode not in MODES:
        raise ValueError(f"unknown disturbance mode {cfg.mode!r}; expected one of {MODES}")
    for name in (
        "delta_deg_s",
        "epsilon_deg",
        "amplitude_m",
        "ramp_rate_deg_s",
        "ramp_limit_deg",
        "ramp_axis_deg",
        "random_tilt_deg",
        "noise_m",
    ):
        value = getattr(cfg, name)
        if not isinstance(value, int | float) or not math.isfinite(value):
            raise ValueError(f"{name} must be a finite number, got {value!r}")
    if cfg.amplitude_m < 0:
        raise ValueError(f"amplitude_m must be >= 0, got {cfg.amplitude_m}")
    if not (math.isfinite(cfg.stroke_limit_m) and cfg.stroke_limit_m > 0):
        raise ValueError(f"stroke_limit_m must be > 0, got {cfg.stroke_limit_m}")
    if cfg.amplitude_m > cfg.stroke_limit_m:
        raise ValueError(
            f"amplitude_m {cfg.amplitude_m} exceeds the stroke limit {cfg.stroke_limit_m}"
        )
    if cfg.delta_deg_s < 0:
        raise ValueError(f"delta_deg_s must be >= 0, got {cfg.delta_deg_s}")
    if cfg.noise_m < 0:
        raise ValueError(f"noise_m must be >= 0, got {cfg.noise_m}")
    if cfg.ramp_rate_deg_s < 0 or not 0 <= cfg.ramp_limit_deg < 80:
        raise ValueError("ramp_rate_deg_s must be >= 0 and ramp_limit_deg in [0, 80)")
    if cfg.geometry.hinge_radius_m <= 0:
        raise ValueError("hinge_radius_m must be > 0")
    top = max_random_tilt_deg(cfg.geometry, cfg.stroke_limit_m)
    if not 0 <= cfg.random_tilt_deg <= top:
        raise ValueError(
            f"random_tilt_deg must be in [0, {top:.2f}]: its peaks would pass the stroke limit"
        )


def check_rig_reach(cfg: ProfileConfig) -> None:
    """ValueError if the ramp's limit tilt needs strokes beyond :data:`STROKE_LIMIT_M`.

    For the rig (``bench_node``); the simulator lets a ramp top out at the stroke limit.
    """
    top = max_ramp_tilt_deg(cfg.geometry, cfg.ramp_axis_deg)
    if cfg.ramp_limit_deg > top:
        raise ValueError(
            f"ramp_limit_deg {cfg.ramp_limit_deg} is beyond the bench's reach about "
            f"{cfg.ramp_axis_deg} deg ({top:.2f} deg at the stroke limit {STROKE_LIMIT_M} m)"
        )


def _largest(fits: Callable[[float], bool], hi: float, tol: float = 1e-6) -> float:
    """Largest x in [0, hi] with ``fits(x)`` for a predicate that holds below a threshold."""
    lo = 0.0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fits(mid) else (lo, mid)
    return lo


def max_ramp_tilt_deg(
    geometry: BenchGeometry, axis_deg: float, limit_m: float = STROKE_LIMIT_M
) -> float:
    """Largest ramp tilt [deg] about ``axis_deg`` whose strokes stay within the stroke limit."""
    ax = math.radians(axis_deg)

    def fits(tilt: float) -> bool:
        s = strokes_for_pose(0.0, tilt * math.cos(ax), tilt * math.sin(ax), geometry)
        return max(abs(v) for v in s) <= limit_m

    return math.degrees(_largest(fits, math.radians(80.0)))


def max_random_tilt_deg(geometry: BenchGeometry, limit_m: float = STROKE_LIMIT_M) -> float:
    """Largest ``random_tilt_deg`` (RMS) whose strokes can never pass the stroke limit.

    Each of roll and pitch is a unit-RMS sum of four sines (peak at most 2 sqrt(2)) scaled by
    RMS / sqrt(2), so it peaks at 2 RMS; both may peak at once.
    """

    def fits(peak: float) -> bool:
        t = math.tan(peak)
        worst = max(abs(x) * t + abs(y) * t / math.cos(peak) for x, y in geometry.hinge_xy())
        return worst <= limit_m

    return math.degrees(_largest(fits, math.radians(80.0))) / 2.0


def platform_pose(strokes: Sequence[float], geometry: BenchGeometry) -> tuple[float, float, float]:
    """Three actuator strokes [m] -> platform (z [m], roll [rad], pitch [rad]).

    The platform is the plane through the three hinge points; z is its height above the
    centre, roll and pitch are the X-Y Euler angles (R = Ry(pitch) Rx(roll)) whose z axis is
    the plane's normal.
    """
    (x0, y0), (x1, y1), (x2, y2) = geometry.hinge_xy()
    h0, h1, h2 = (float(s) for s in strokes)
    # Solve h = z + gx x + gy y through three points.
    det = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    gx = ((h1 - h0) * (y2 - y0) - (h2 - h0) * (y1 - y0)) / det
    gy = ((x1 - x0) * (h2 - h0) - (x2 - x0) * (h1 - h0)) / det
    z = h0 - gx * x0 - gy * y0
    # Normal n ~ (-gx, -gy, 1).  Ry(p) Rx(r) z_hat = (cos r sin p, -sin r, cos r cos p).
    norm = math.sqrt(gx * gx + gy * gy + 1.0)
    nx, ny, nz = -gx / norm, -gy / norm, 1.0 / norm
    roll = math.asin(max(-1.0, min(1.0, -ny)))
    pitch = math.atan2(nx, nz)
    return z, roll, pitch


def strokes_for_pose(
    z: float, roll: float, pitch: float, geometry: BenchGeometry
) -> tuple[float, float, float]:
    """Inverse of :func:`platform_pose`: strokes that put the plane at z / roll / pitch."""
    nx = math.cos(roll) * math.sin(pitch)
    ny = -math.sin(roll)
    nz = math.cos(roll) * math.cos(pitch)
    gx, gy = -nx / nz, -ny / nz
    h = [z + gx * x + gy * y for x, y in geometry.hinge_xy()]
    return h[0], h[1], h[2]


class DisturbanceProfile:
    """Actuator strokes as a function of time for one :class:`ProfileConfig`."""

    def __init__(self, cfg: ProfileConfig) -> None:
        validate(cfg)
        self.cfg = cfg
        self._rng = random.Random(cfg.seed)
        self._noise_rng = random.Random(cfg.seed + 7919)
        # Random mode: 4 sines per axis, 0.05-0.6 Hz, unit-RMS sum scaled to the target tilt.
        self._random_terms: list[list[tuple[float, float, float]]] = []
        for _axis in range(2):
            terms = []
            for _ in range(4):
                terms.append(
                    (
                        self._rng.uniform(0.05, 0.6) * 2.0 * math.pi,
                        self._rng.uniform(0.0, 2.0 * math.pi),
                        self._rng.uniform(0.5, 1.0),
                    )
                )
            self._random_terms.append(terms)

    def strokes(self, t: float) -> tuple[float, float, float]:
        """Actuator strokes [m] at time t [s] (noise included)."""
        s = self.clean_strokes(t)
        if self.cfg.noise_m > 0.0:
            n = self.cfg.noise_m
            s = tuple(v + self._noise_rng.gauss(0.0, n) for v in s)  # type: ignore[assignment]  # still three strokes
        lim = self.cfg.stroke_limit_m
        return tuple(min(lim, max(-lim, v)) for v in s)  # type: ignore[return-value]  # still three strokes

    def clean_strokes(self, t: float) -> tuple[float, float, float]:
        """Actuator strokes [m] at time t [s] without noise."""
        cfg = self.cfg
        if cfg.mode == "off":
            return (0.0, 0.0, 0.0)
        if cfg.mode == "sine":
            phase = math.radians(cfg.delta_deg_s) * t
            eps = math.radians(cfg.epsilon_deg)
            a = cfg.amplitude_m
            return tuple(a * math.cos(phase - k * eps) for k in range(3))  # type: ignore[return-value]  # k in range(3)
        roll, pitch = self.target_attitude(t)
        return strokes_for_pose(0.0, roll, pitch, cfg.geometry)

    def target_attitude(self, t: float) -> tuple[float, float]:
        """Commanded (roll, pitch) [rad] of the ramp and random modes."""
        cfg = self.cfg
        if cfg.mode == "ramp":
            tilt = math.radians(min(cfg.ramp_rate_deg_s * t, cfg.ramp_limit_deg))
            ax = math.radians(cfg.ramp_axis_deg)
            return tilt * math.cos(ax), tilt * math.sin(ax)
        if cfg.mode == "random":
            out = []
            for terms in self._random_terms:
                norm = math.sqrt(sum(a * a for _, _, a in terms) / 2.0)
                v = sum(a * math.sin(w * t + p) for w, p, a in terms) / norm
                out.append(v)
            scale = math.radians(cfg.random_tilt_deg) / math.sqrt(2.0)
            return out[0] * scale, out[1] * scale
        z, roll, pitch = platform_pose(self.clean_strokes(t), cfg.geometry)
        return roll, pitch

    def pose(self, t: float) -> tuple[float, float, float]:
        """Platform (z, roll, pitch) at time t (noise included)."""
        return platform_pose(self.strokes(t), self.cfg.geometry)


def make_profile(**kwargs: object) -> DisturbanceProfile:
    """Build a profile from keyword settings of :class:`ProfileConfig`."""
    return DisturbanceProfile(ProfileConfig(**kwargs))  # type: ignore[arg-type]  # ProfileConfig checks the names
